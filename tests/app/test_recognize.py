"""End to end: the recognize task's recording holds what the README lists for it.

The store is made in seconds: the small worlds' 2 x 2 push skills, a 40-word vocabulary and an object database of
presegmented views of two catalogue objects (``xperience bench recognition`` makes the full ones).
The scene's box is in neither, so the task may call it unknown: this test reads the recording, it
does not score recognition (the bench does).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from app.coaching.recognition_db import FirstNeedVocabulary, catalogue, ensure_vocabulary, presegmented_views, save_database
from app.run import run_world
from app.telemetry.readback import read_rows, read_times
from app.world import load_world
from behaviours.explore import load_vocabulary
from skills.learning.bag_of_features import ObjectDatabase
from tests.app.conftest import copy_push_skills, small_explore_world_text
from tests.recording_checks import assert_task_recording

pytestmark = [pytest.mark.sim, pytest.mark.filterwarnings("ignore::DeprecationWarning")]


@pytest.fixture(scope="module")
def recognize_world(tmp_path_factory, small_push_skills) -> Path:
    folder = tmp_path_factory.mktemp("recognize")
    store = folder / "store"
    text = small_explore_world_text(store).replace('name = "explore"', 'name = "recognize"').replace("max_sim_s = 90.0", "max_sim_s = 20.0")
    path = folder / "recognize_small.toml"
    path.write_text(text, encoding="utf-8")
    copy_push_skills(small_push_skills[0], store)
    params = load_world(path).params
    ensure_vocabulary(store, params, FirstNeedVocabulary(words=40, images=1, features=1500, kmeans_iterations=3))
    vocabulary = load_vocabulary(store)
    database = ObjectDatabase(params.bag_of_features)
    for obj in catalogue(count=2):
        for view in presegmented_views(obj, vocabulary, params, views=2):
            database.add(view)
    save_database(database, store, {"test": "two catalogue objects, two views each"})
    return path


@pytest.fixture(scope="module")
def recognize_run(recognize_world: Path, tmp_path_factory):
    return run_world(recognize_world, out=tmp_path_factory.mktemp("recognize_run") / "recognize.rrd")


def test_the_recognize_recording_holds_what_the_readme_lists(recognize_run):
    result = recognize_run
    s = result.summary
    assert s["status"] == "SUCCESS", (s.get("failed_behaviour"), s.get("failure_reason"))
    assert s["pushes"] == 1
    assert [r["pushes"] for r in s["recognitions"]] == [0, 1]  # the initial hypothesis, then after the push
    assert_task_recording(result.recording, "recognize", pushes=1)
    assert read_rows(result.recording)["/log/recognize"] == 2


def test_the_cameras_images_keep_coming_while_the_arm_pushes(recognize_world: Path, recognize_run):
    result = recognize_run
    world = load_world(recognize_world)
    times = read_times(result.recording, "/world/camera/left/image")
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert len(times) >= result.summary["sim_s"] * world.robot.stereo.viewer_hz / 2
    # no stale frame for longer than the viewer period (plus one tick) during the push
    assert max(gaps) <= 1.0 / world.robot.stereo.viewer_hz + 1.0 / world.run.tick_hz + 1e-6, max(gaps)
