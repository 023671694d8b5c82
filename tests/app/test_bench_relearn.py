"""``bench recognition --relearn`` and ``--learn-yaws``: learning scenes at several yaws, and re-scoring the saved queries
against views learned again (sound because a recognize tree's pushes never depend on the database)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest

import app.bench.recognition as R
from app.bench.studies import parse_yaws
from app.params import Params
from app.storage import InputError
from behaviours.recognize import RESULTS, Recognize, create_recognize_subtree
from skills.learning.bag_of_features import View
from skills.vision.segmentation import TableRegion

TABLE = TableRegion((0.62, 0.0, 0.72), (0.6, 1.0))


def test_pushes_are_shared_out_over_the_learning_scenes_the_first_taking_the_remainder():
    assert R.split_pushes(8, 1) == [8]
    assert R.split_pushes(8, 2) == [4, 4]
    assert R.split_pushes(8, 3) == [3, 3, 2]
    assert R.split_pushes(1, 2) == [1, 0]


def test_the_yaw_spread_is_the_circle_less_its_widest_gap():
    assert R.yaw_spread_deg([0.0]) == 0.0
    assert R.yaw_spread_deg([-22.0, -6.8, 17.5]) == 39.5
    assert R.yaw_spread_deg([170.0, -170.0]) == 20.0  # across +-180
    assert R.yaw_spread_deg([0.0, 90.0, 180.0, 270.0]) == 270.0


def test_the_yaw_cover_is_the_circle_within_the_half_width_of_a_learned_yaw():
    assert R.yaw_cover_deg([]) == 0.0
    assert R.yaw_cover_deg([0.0], 20.0) == 40.0
    assert R.yaw_cover_deg([0.0, 10.0], 20.0) == 50.0  # overlapping
    assert R.yaw_cover_deg([0.0, 180.0], 20.0) == 80.0 and R.yaw_spread_deg([0.0, 180.0]) == 180.0
    assert R.yaw_cover_deg([175.0, -175.0], 20.0) == 50.0  # across +-180


def test_the_learning_scenes_at_other_yaws_share_no_world_seed_with_any_scene():
    from app.coaching.recognition_db import catalogue

    study, objects = R.RecognitionStudy(), catalogue()
    assert study.learn_yaws_deg == (0.0, 120.0, 240.0)
    seeds = R.learning_seeds(study, objects[:15], R.uniform_catalogue())
    assert len(seeds) == 60 == len(set(seeds))
    scenes = [t.spec.seed for t in R.scene_tasks(study, objects, objects[:15])[0] + R.validation_scene_tasks(study, objects, objects[:15])]
    assert not set(seeds) & set(scenes)


def test_learn_yaws_option_parses_degrees_and_names_itself_when_wrong():
    assert parse_yaws("0,90") == (0.0, 90.0) and parse_yaws("0") == (0.0,)
    for bad in ("", "x,90"):
        with pytest.raises(InputError, match="--learn-yaws"):
            parse_yaws(bad)


def test_learning_at_two_yaws_numbers_the_pushes_on_and_adds_up_the_figures(monkeypatch):
    calls = []

    def fake(obj, vocabulary, params, pushes, seed, timed_pushes=5, yaw_deg=0.0, first_push=1):
        calls.append((pushes, seed, timed_pushes, yaw_deg, first_push))
        views = [View("a", np.zeros(2), np.zeros(2), "initial")] + [
            View("a", np.zeros(2), np.zeros(2), f"push{first_push + k}") for k in range(pushes) for _ in range(2)]
        return views, {"status": "SUCCESS", "moved": pushes, "attempts": pushes, "verified_by_attempt": [True] * pushes,
                       "wall_s": 10.0, "cpu_s": 5.0, f"wall_s_to_{timed_pushes}": 2.0 * timed_pushes if timed_pushes <= pushes else None,
                       f"cpu_s_to_{timed_pushes}": 1.0 * timed_pushes if timed_pushes <= pushes else None,
                       "yaws_deg": [yaw_deg] + [yaw_deg + k + 1 for k in range(pushes)]}

    monkeypatch.setattr(R, "learn_by_pushing", fake)
    one, info_one = R.learn_at_yaws("obj", None, None, 8, 7)
    assert calls == [(8, 7, 5, 0.0, 1)] and info_one["wall_s_to_5"] == 10.0  # one yaw: learn_by_pushing as it was
    calls.clear()
    views, info = R.learn_at_yaws("obj", None, None, 8, 7, (0.0, 90.0))
    assert calls == [(4, 7, 5, 0.0, 1), (4, 7 + R.LEARN_YAW_SEED, 1, 90.0, 5)]
    assert [v.source for v in views] == ["initial"] + [f"push{k}" for k in range(1, 9) for _ in range(2)]  # one initial view
    assert info["moved"] == 8 and info["attempts"] == 8 and len(info["verified_by_attempt"]) == 8
    assert info["wall_s"] == 20.0 and info["wall_s_to_5"] == 12.0 and info["cpu_s_to_5"] == 6.0  # the first scene whole, then 1 push
    assert info["yaws_deg"] == [0, 1, 2, 3, 4, 90, 91, 92, 93, 94] and info["learn_yaws_deg"] == [0.0, 90.0]
    assert not any(k.startswith("wall_s_to_") and k != "wall_s_to_5" for k in info)


def _keys(behaviour) -> tuple[set[str], set[str]]:
    read, write = set(), set()
    for client in behaviour.blackboards:
        read |= {k for k in client.read}
        write |= {k for k in client.write} | {k for k in client.exclusive}
    return read, write


def test_no_behaviour_of_the_recognize_tree_but_recognize_reads_or_writes_its_results():
    """Why --relearn may re-score saved queries: the recognition's result enters no decision of the tree (only the
    Recognize nodes touch RESULTS, and they succeed whatever the label, tests/behaviours/test_recognize_evidence.py)."""
    py_trees.blackboard.Blackboard.clear()
    root = create_recognize_subtree("Recognize", Params(), TABLE)
    recognizers = 0
    for behaviour in root.iterate():
        read, write = _keys(behaviour)
        if isinstance(behaviour, Recognize):
            recognizers += 1
            assert write == {RESULTS}
        else:
            assert RESULTS not in read | write, behaviour.name
    assert recognizers == 2


def test_relearning_replaces_the_relearned_objects_views_in_the_store_and_scores_the_saved_queries_again(tmp_path, monkeypatch):
    from tests.app.test_bench_recognition import _rescore_store

    study, _ = _rescore_store(tmp_path, None)  # objects a, b learned (a: words 0 then 1), c presegmented; queries on a and x
    study = dataclasses.replace(study, n_pushed=1, n_uniform=0, learn_pushes=2, learn_yaws_deg=(0.0,))
    monkeypatch.setattr(R, "catalogue", lambda *a, **k: [SimpleNamespace(name="a")])
    monkeypatch.setattr(R, "uniform_catalogue", lambda *a, **k: [])
    monkeypatch.setattr(R, "learn_vocabulary", lambda *a, **k: None)

    def fake(obj, vocabulary, params, pushes, seed, timed_pushes=5, yaw_deg=0.0, first_push=1):
        word = np.eye(8)[5]  # a learned again shows only word 5: its saved queries (word 0) no longer match it
        views = [View(obj.name, word, np.full(4, 0.25), s) for s in ["initial"] + [f"push{first_push + k}" for k in range(pushes) for _ in range(2)]]
        return views, {"status": "SUCCESS", "moved": pushes, "attempts": pushes, "verified_by_attempt": [True] * pushes,
                       "wall_s": 1.0, "cpu_s": 1.0, "yaws_deg": [yaw_deg, yaw_deg + 10.0]}

    monkeypatch.setattr(R, "learn_by_pushing", fake)
    figures = R.run_relearn(study)
    assert figures["relearned"] == ["a"] and "validation" not in figures
    assert figures["before"]["test"]["rate_by_pushes"]["0"] == 100.0 and figures["before"]["test"]["wrong_after_5"] == []
    assert figures["test"]["rate_by_pushes"]["0"] == 0.0  # the same saved query against the new views
    assert figures["views_per_object"] == {"a": 4} and figures["learn_yaw_spread_deg"] == {"a": 10.0}
    assert figures["learn_yaw_cover_deg"] == {"a": 50.0}
    _, learned = R._saved_learned(study.store_root)
    assert [v.source for v in learned["a"]] == ["initial", "push1", "push1", "push2", "push2"]
    assert all(v.bof[5] == 1.0 for v in learned["a"]) and all(v.bof[2] == 1.0 for v in learned["b"])  # b kept as saved
    assert R.rescore_study(study)["rate_by_pushes"]["0"] == 0.0  # the database and the queries file are one study's
    with pytest.raises(InputError, match="--relearn --validation"):  # choosing on validation needs its saved queries
        R.run_relearn(study, validation_only=True)


def test_relearn_without_a_saved_study_names_the_option(tmp_path):
    from tests.app.conftest import small_explore_world_text

    world = tmp_path / "world.toml"
    world.write_text(small_explore_world_text(tmp_path / "empty"), encoding="utf-8")
    with pytest.raises(InputError, match="--relearn"):
        R.run_relearn(R.RecognitionStudy(world=world, store_root=tmp_path / "empty"))
