"""The feature tracker pairs a box's stereo points by their texture feature, not by the nearest point."""

from __future__ import annotations

import numpy as np

from skills.vision.feature_tracking import FeatureDisplacementTracker, pair_features
from skills.vision.tracking import DisplacementTracker

SPACING_M = 0.01  # the small box's features lie about 1 cm apart


def box_features(seed: int = 0):
    """A 4 x 4 grid of feature points on a box face (16, 3) and their descriptors (16, 128)."""
    rng = np.random.default_rng(seed)
    grid = np.array([[0.58, -0.04 + SPACING_M * i, 0.80 + SPACING_M * j] for i in range(4) for j in range(4)])
    return grid, rng.uniform(0.0, 255.0, size=(len(grid), 128)).astype(np.float32)


def test_a_slide_of_one_and_a_half_feature_spacings_is_measured_where_nearest_points_alias():
    points, descriptors = box_features()
    shift = np.array([0.0, 1.5 * SPACING_M, 0.0])
    seen = np.arange(0, 16, 2)  # another subset of the features is matched in the new frame
    nearest = DisplacementTracker(window=1, match_m=0.01, min_pairs=3)
    features = FeatureDisplacementTracker(window=1, search_m=0.03, min_pairs=3, ratio=0.8)
    nearest.update(points, points.mean(axis=0))
    features.update(points, descriptors, points.mean(axis=0))
    origin = points.mean(axis=0)

    by_nearest, _ = nearest.update(points[seen] + shift, (points[seen] + shift).mean(axis=0))
    by_feature, pairs = features.update(points[seen] + shift, descriptors[seen], (points[seen] + shift).mean(axis=0))

    assert pairs == len(seen)
    assert np.allclose(by_feature - origin, shift, atol=1e-9)
    assert abs((by_nearest - origin)[1] - shift[1]) > 0.004, "the old pairing: each point takes its neighbour's feature"


def test_pairs_are_mutual_nearest_descriptors_within_the_gate():
    points, descriptors = box_features()
    far = points + np.array([0.0, 0.05, 0.0])  # beyond the 3 cm gate: no pair, however alike the descriptors
    new, ref = pair_features(far, descriptors, points, descriptors, 0.03, 0.8)
    assert len(new) == 0 and len(ref) == 0
    new, ref = pair_features(points[:5], descriptors[:5], points, descriptors, 0.03, 0.8)
    assert list(new) == list(range(5)) and list(ref) == list(range(5))


def test_an_ambiguous_feature_fails_the_ratio_test():
    points, descriptors = box_features()
    twins = descriptors.copy()
    twins[1] = twins[0] + 10.0  # two reference features that look alike
    seen = descriptors[:1] + 5.0  # a new point as like one as the other
    new, _ = pair_features(points[:1], seen, points, twins, 0.03, 0.8)
    assert len(new) == 0
    new, ref = pair_features(points[:1], descriptors[:1] + 1.0, points, twins, 0.03, 0.8)
    assert list(ref) == [0], "clearly nearer one of them: paired"


def test_too_few_pairs_give_no_position_until_a_window_of_them_makes_a_new_reference():
    points, descriptors = box_features()
    tracker = FeatureDisplacementTracker(window=2, search_m=0.03, min_pairs=3, ratio=0.8)
    for _ in range(2):
        tracker.update(points, descriptors, points.mean(axis=0))
    assert tracker.has_reference
    other = np.random.default_rng(7).uniform(0.0, 255.0, size=(4, 128)).astype(np.float32)  # features never seen before
    position, pairs = tracker.update(points[:4], other, np.array([0.6, 0.0, 0.8]))
    assert position is None and pairs == 0
    position, pairs = tracker.update(points[:4], other, np.array([0.6, 0.0, 0.8]))
    assert np.allclose(position, [0.6, 0.0, 0.8]) and pairs == 0, "a window of unpaired sightings makes the latest the reference"
