"""DisplacementTracker: an object's displacement from changing subsets of its stereo points."""

from __future__ import annotations

import numpy as np
import pytest

from skills.vision.tracking import DisplacementTracker

RNG_SEED = 11
BOX = np.random.default_rng(0).uniform([-0.03, -0.03, 0.0], [0.03, 0.03, 0.06], size=(30, 3)) + np.array([0.6, 0.0, 0.75])


def _sighting(rng, shift, keep=0.5, noise=0.0005):
    """A random subset of the box's points, moved by ``shift``, with stereo noise; its own (biased) centre."""
    chosen = BOX[rng.random(len(BOX)) < keep] + shift
    points = chosen + rng.normal(0, noise, chosen.shape)
    return points, points.mean(axis=0)


def test_the_reference_is_the_median_of_the_first_window_and_the_nearest_sighting():
    tracker = DisplacementTracker(window=3, match_m=0.01, min_pairs=3)
    positions = [np.array([0.0, 0.0, 0.0]), np.array([0.01, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])]
    points = [BOX + p for p in positions]
    first, pairs = tracker.update(points[0], positions[0])
    assert first == pytest.approx(positions[0]) and pairs == 0 and not tracker.has_reference
    second, _ = tracker.update(points[1], positions[1])
    assert second == pytest.approx([0.005, 0.0, 0.0])
    third, pairs = tracker.update(points[2], positions[2])
    assert tracker.has_reference
    assert third == pytest.approx(positions[1]) and pairs == len(BOX), "the sighting nearest the median makes the reference"


def test_a_moved_object_is_followed_without_the_bias_of_which_points_are_seen():
    rng = np.random.default_rng(RNG_SEED)
    tracker = DisplacementTracker(window=3, match_m=0.01, min_pairs=3)
    for _ in range(3):
        points, centre = _sighting(rng, np.zeros(3))
        origin, _ = tracker.update(points, centre)
    errors_tracked, errors_centre = [], []
    shift = np.zeros(3)
    for _ in range(20):
        shift = shift + np.array([0.0, 0.002, 0.0])  # slid 2 mm per frame: within the pairing distance
        points, centre = _sighting(rng, shift)
        position, pairs = tracker.update(points, centre)
        assert position is not None and pairs >= 3
        truth = origin + shift
        errors_tracked.append(np.linalg.norm(position - truth))
        errors_centre.append(np.linalg.norm(centre - (BOX.mean(axis=0) + shift)))
    assert max(errors_tracked) < 0.002
    assert np.median(errors_tracked) < 0.5 * np.median(errors_centre), "the pairs' median beats the subset's centre"


def test_too_few_pairs_give_no_position_until_a_window_of_them_makes_a_new_reference():
    rng = np.random.default_rng(RNG_SEED)
    tracker = DisplacementTracker(window=2, match_m=0.005, min_pairs=4)
    for _ in range(2):
        tracker.update(*_sighting(rng, np.zeros(3), keep=1.0))
    far = BOX + np.array([0.3, 0.0, 0.0])  # nothing pairs: another object, or the object jumped
    position, pairs = tracker.update(far, far.mean(axis=0))
    assert position is None and pairs == 0
    position, pairs = tracker.update(far, far.mean(axis=0))
    assert position == pytest.approx(far.mean(axis=0)) and pairs == 0, "the second in a row is the new reference"
    moved = far + np.array([0.0, 0.003, 0.0])
    position, pairs = tracker.update(moved, moved.mean(axis=0))
    assert pairs == len(BOX) and position == pytest.approx(far.mean(axis=0) + [0.0, 0.003, 0.0])


def test_reset_forgets_the_reference():
    tracker = DisplacementTracker(window=1, match_m=0.01, min_pairs=1)
    tracker.update(BOX, BOX.mean(axis=0))
    assert tracker.has_reference
    tracker.reset()
    assert not tracker.has_reference
