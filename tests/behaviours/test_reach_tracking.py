"""The reach's tracking of a box whose few stereo points make no sighting (bench reach: a sliding box lost for most of its slide)."""

from __future__ import annotations

import numpy as np

from behaviours.perception import Observation
from behaviours.reach import loose_sighting
from skills.vision.segmentation import Sighting
from skills.vision.stereo import StereoMatches


def observation(points: np.ndarray, candidates: np.ndarray) -> Observation:
    n = len(points)
    uv = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    matches = StereoMatches(uv, uv.copy(), np.zeros((n, 128), np.float32), points.copy(), points.copy())
    return Observation(None, matches, candidates, [])


def previous_target() -> Sighting:
    points = np.array([[0.58, -0.04, 0.80], [0.58, -0.03, 0.80], [0.58, -0.04, 0.81], [0.58, -0.03, 0.81]])
    return Sighting(np.zeros((4, 2)), points, np.median(points, axis=0), np.zeros(2), np.median(points, axis=0))


def test_the_box_own_candidate_points_near_its_last_points_are_its_sighting():
    moved = previous_target().points_base[:3] + np.array([0.0, 0.005, 0.0])  # three points, 5 mm on: too few for a sighting
    arm = np.array([[0.45, -0.25, 1.05], [0.46, -0.25, 1.05]])  # candidates elsewhere (the arm passing)
    table = np.array([[0.58, -0.035, 0.805]])  # near, but not a candidate (e.g. within the hand clearance)
    points = np.vstack([moved, arm, table])
    sighting = loose_sighting(observation(points, np.array([True] * 5 + [False])), previous_target(), 0.04, 3)
    assert sighting is not None and len(sighting) == 3
    assert np.allclose(sighting.points_base, moved)
    assert np.allclose(sighting.position_base, np.median(moved, axis=0))


def test_fewer_near_points_than_the_tracker_pairs_are_no_sighting():
    points = previous_target().points_base[:2]
    assert loose_sighting(observation(points, np.ones(2, bool)), previous_target(), 0.04, 3) is None
    far = previous_target().points_base + np.array([0.0, 0.1, 0.0])
    assert loose_sighting(observation(far, np.ones(4, bool)), previous_target(), 0.04, 3) is None
