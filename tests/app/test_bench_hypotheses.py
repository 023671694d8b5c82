"""The ``hypotheses`` study: generated scenes, ground-truth labels, one-scene smoke run with its recording."""

from __future__ import annotations

import numpy as np
import pytest

from app.bench.hypotheses import OBJECTS, label_hypotheses, paper_params, run_hypotheses_benchmark, scene_world
from app.bench.studies import STUDIES
from app.params import Params
from skills.vision.surfaces import Hypothesis, HypothesisSet, Plane

PLANE = Plane(np.array([0.0, 0.0, 1.0]), 0.0)


def hypotheses(*index_lists):
    return HypothesisSet(tuple(Hypothesis("plane", PLANE, np.array(i), np.zeros((len(i), 3))) for i in index_lists))


def test_labels_follow_the_written_definitions():
    # 20 points on object a (10 on its top, 10 on its front), 10 on b, 5 on no object
    labels = np.array(["a"] * 20 + ["b"] * 10 + [""] * 5, dtype=object)
    surfaces = np.array(["a/top"] * 10 + ["a/+x"] * 10 + ["b/side"] * 10 + [""] * 5, dtype=object)
    found = hypotheses(
        list(range(0, 12)),  # 12 of a's 20 points: coverage 0.6 -> good
        list(range(12, 20)) + [20],  # 8 of a + 1 of b: purity 0.89, coverage 0.4 -> part
        list(range(20, 27)) + [0, 1, 2],  # 7 of b + 3 of a: purity 0.7 -> wrong
        list(range(30, 35)),  # no object at all -> wrong
    )
    assert label_hypotheses(found, labels) == ["good", "part", "wrong", "wrong"]
    # against one visible surface: the first holds all of a/top -> good; the second 8 of a/+x's 10 -> good
    assert label_hypotheses(found, labels, surfaces) == ["good", "good", "wrong", "wrong"]


def test_scenes_are_deterministic_cluttered_and_valid():
    first, again, other = scene_world(3), scene_world(3), scene_world(4)
    assert first == again and first != other
    for world in (first, other):
        assert OBJECTS[0] <= len(world.objects) <= OBJECTS[1]
        assert {obj.shape for obj in world.objects} <= {"box", "cylinder"}
        xy = np.array([obj.position for obj in world.objects])
        nearest = np.sort(np.linalg.norm(xy[:, None] - xy[None], axis=2), axis=1)[:, 1]
        assert nearest.max() < 0.2  # packed close together


def test_joined_faces_are_labelled_by_their_points_and_the_paper_configuration_joins_none():
    labels = np.array(["a"] * 20 + ["b"] * 10, dtype=object)
    top, front = (Hypothesis("plane", PLANE, np.array(i), np.zeros((len(i), 3))) for i in (range(0, 8), range(8, 16)))
    joined = Hypothesis("plane", PLANE, np.arange(16), np.zeros((16, 3)), parts=(top, front))
    # each face alone covers 8 of a's 20 points (part); joined they cover 16 (good)
    assert label_hypotheses(HypothesisSet((top, front)), labels) == ["part", "part"]
    assert label_hypotheses(HypothesisSet((joined,)), labels) == ["good"]
    paper = paper_params(Params())
    assert not paper.hypotheses.merge_faces and not paper.plane_ransac.reuse_samples
    assert Params().hypotheses.merge_faces


def test_the_study_is_registered():
    assert "hypotheses" in STUDIES


@pytest.mark.sim
def test_one_scene_runs_end_to_end_and_records(tmp_path):
    from app.telemetry.readback import read_entity_paths, verify_recording

    record = tmp_path / "hypotheses.rrd"
    figures = run_hypotheses_benchmark(scenes=1, record=record)
    for key in (
        "scenes", "hypotheses", "good_frac", "part_frac", "wrong_frac", "points_median", "planes_ms_median",
        "cylinder_ms_median", "all_ms_median", "peer_plane_ms_median", "plane_ms_median",
    ):
        assert key in figures, key
    assert figures["scenes"] == 1 and figures["hypotheses"] >= 3
    assert figures["good_frac"] + figures["part_frac"] + figures["wrong_frac"] == pytest.approx(1.0, abs=0.01)
    assert figures["points_median"] > 200
    assert figures["all_ms_median"] > 0
    passed, output = verify_recording(record)
    assert passed, output
    paths = read_entity_paths(record)
    for path in ("/world/camera/left/image", "/world/camera/right/image", "/world/camera/left/features", "/world/camera/left/matches",
                 "/world/points", "/world/hypotheses/0", "/world/hypotheses/0/surface"):
        assert path in paths, (path, sorted(paths))
