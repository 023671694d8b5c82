"""End to end: coach a small push skill for the right arm, then one exploratory push in PyBullet.

Short on purpose (a 2 x 2 coaching grid, quicker coached movements, one push); the full run is
``xperience run worlds/explore.toml``.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from app.world import WORLDS_DIR
from tests.app.conftest import copy_push_skills, small_explore_world_text

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def small_world(tmp_path_factory, small_push_skills) -> Path:
    folder = tmp_path_factory.mktemp("explore")
    data = tomllib.loads((WORLDS_DIR / "explore.toml").read_text(encoding="utf-8"))
    store = folder / "store"
    lines = small_explore_world_text(store).replace('max_sim_s = 90.0', 'max_sim_s = 20.0')
    path = folder / "explore_small.toml"
    path.write_text(lines, encoding="utf-8")
    assert data["task"]["name"] == "explore"
    source, summaries = small_push_skills
    for summary in summaries.values():
        assert summary["n_demonstrations"] == 4
        assert summary["push_end_error_mm_max"] < 10.0
    copy_push_skills(source, store)
    # a tiny first-need vocabulary (seconds), so the snapshots hold word histograms
    from app.coaching.recognition_db import FirstNeedVocabulary, ensure_vocabulary
    from app.world import load_world

    ensure_vocabulary(store, load_world(path).params, FirstNeedVocabulary(words=40, images=1, features=1500, kmeans_iterations=3))
    return path


def test_one_push_of_the_object_right_of_the_target_with_the_right_arm(small_world: Path, tmp_path: Path):
    from app.run import run_world

    result = run_world(small_world, out=tmp_path / "explore.rrd")
    s = result.summary
    assert s["status"] == "SUCCESS", (s.get("failed_behaviour"), s.get("failure_reason"))
    assert s["arms"] == ["right"] and s["moved"] == [True] and s["pushes"] == 1
    assert "right of the target point" in s["arm_reasons"][0]
    assert s["object"] == "tea_box" and s["confirmed_features"][0] >= 4
    assert s["confirmed_on_object_frac"] >= 0.9
    assert s["histograms"][0]["color_bins"] > 0
    assert s["histograms"][0]["accumulated_words"] > 0  # the vocabulary's words
    # the box went past the target point (y = 0) towards the left
    pose = np.array(s["final_object_poses"]["tea_box"]).reshape(3, 4)
    assert pose[1, 3] > 0.0
    written = json.loads(result.summary_path.read_text())
    assert written["pushes"] == 1
    from app.telemetry.readback import read_entity_paths

    paths = read_entity_paths(result.recording)
    for expected in ("/world/motion", "/world/object/features", "/histograms/color", "/log/explore/arm", "/world/camera/left/features"):
        assert expected in paths, expected
    from tests.recording_checks import assert_task_recording

    assert_task_recording(result.recording, "explore", pushes=1)


def test_push_waypoints_follow_the_push_line_on_the_arms_own_side():
    from app.coaching.push import grid_positions, palm_yaw, push_waypoints, sweep_waypoints
    from behaviours.ports import ArmSide
    from behaviours.push import PushParams, push_direction, push_end, sweep_direction

    p = PushParams()
    right, left = grid_positions(ArmSide.RIGHT, p), grid_positions(ArmSide.LEFT, p)
    assert np.all(right[:, 1] <= p.target_point_m[1]) and np.all(left[:, 1] >= p.target_point_m[1])
    assert len(right) == len(p.grid_x_m) * len(p.grid_lateral_m)
    for side, xy in ((ArmSide.RIGHT, np.array([0.6, -0.1])), (ArmSide.LEFT, np.array([0.47, 0.2]))):
        above, start, end = push_waypoints(xy, side, 0.72, p)
        d = push_direction(xy, side, p)
        assert np.allclose(start[:2], xy - d * p.approach_m) and np.isclose(above[2] - start[2], p.lift_m)
        assert np.isclose(start[2], 0.72 + p.hand_height_m) and np.isclose(end[2], start[2])
        # the palm ends object_ahead_m short of where the object is predicted to end
        assert np.allclose(push_end(xy, side, p) - end[:2], d * (p.object_ahead_m + p.end_slip_m))
    # an object already past the target is still pushed forward, never pulled back
    _, start, end = push_waypoints(np.array([0.6, 0.05]), ArmSide.RIGHT, 0.72, p)
    assert end[1] >= 0.05
    # a sweep starts behind the object on the line to the target point
    xy = np.array([0.36, -0.05])
    _, start, end = sweep_waypoints(xy, 0.72, p)
    assert np.allclose(start[:2], xy - sweep_direction(xy, p) * p.approach_m) and end[0] > xy[0]
    home = np.eye(4)
    home[:3, 0] = [-0.435, -0.9, 0.0]
    for d in (np.array([0.0, 1.0]), push_direction(np.array([0.45, -0.2]), ArmSide.RIGHT, p)):
        yaw = palm_yaw(home, d)
        turned = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]) @ home[:3, 0]
        assert np.allclose(turned[:2] / np.linalg.norm(turned[:2]), -d, atol=1e-6)  # the hand's x against the push
