"""Re-finding a gaze's target among a frame's sightings (:func:`behaviours.perception.reacquire`): frame to frame, and
anchored to the target as the gaze began (:func:`behaviours.perception.reacquire_anchored`), on hand-made sightings."""

from __future__ import annotations

import numpy as np

from behaviours.perception import reacquire, reacquire_anchored
from skills.vision.segmentation import Sighting

RADIUS = 0.02


def sighting(points) -> Sighting:
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    uv = points[:, :2] * 1000.0  # any image coordinates, one per point
    return Sighting(uv, points, np.median(points, axis=0), uv.mean(axis=0), points.mean(axis=0))


def grid(x0: float, y0: float, n: int, step: float = 0.01) -> np.ndarray:
    """n x n points on a vertical face at x0, from y0 along +y, 0.8 m high and up."""
    return np.array([[x0, y0 + i * step, 0.8 + j * step] for i in range(n) for j in range(n)])


BOX = grid(0.6, 0.0, 6)  # a box face 5 cm wide, y 0..0.05
NEIGHBOUR = grid(0.6, 0.075, 6)  # a neighbour 2.5 cm beyond its edge, y 0.075..0.125


def test_a_small_piece_nearest_the_target_wins_frame_to_frame_but_the_piece_with_most_of_it_wins_anchored():
    piece = sighting(BOX[:4])  # 4 of the box's points, at distance 0
    chain = sighting(BOX[4:] + 0.003)  # the rest of the box, 3 mm off
    target = sighting(BOX)
    assert reacquire([chain, piece], target, RADIUS) is piece
    found = reacquire_anchored([chain, piece], target, RADIUS)
    assert len(found) == len(BOX) - 4
    assert reacquire([chain, piece], target, RADIUS, anchor=target).points_base.shape == found.points_base.shape


def test_a_chain_that_joined_a_neighbour_is_cut_down_to_the_objects_points():
    joined = sighting(np.vstack([BOX, NEIGHBOUR]))
    found = reacquire_anchored([joined], sighting(BOX), RADIUS)
    assert len(found) == len(BOX)
    assert np.all(found.points_base[:, 1] <= 0.05 + 1e-9)
    assert abs(found.centroid_base[1] - BOX[:, 1].mean()) < 1e-9  # the gaze centres the box, not the pair
    assert abs(joined.centroid_base[1] - BOX[:, 1].mean()) > 0.03


def test_frame_to_frame_the_target_drifts_onto_the_neighbour_anchored_it_stays():
    # each frame the box's chain reaches 1 cm farther into the neighbour's face while the box's own points fade
    target, anchor = sighting(BOX), sighting(BOX)
    tracked = anchored = target
    for k in range(1, 7):
        frame = [sighting(np.vstack([BOX[6 * k:], NEIGHBOUR[:6 * k]])), sighting(NEIGHBOUR[6 * k:])] if k < 6 else \
            [sighting(NEIGHBOUR)]
        tracked = reacquire(frame, tracked, RADIUS) or tracked
        anchored = reacquire(frame, anchored, RADIUS, anchor=anchor)
        if k < 6:
            assert anchored is not None and np.all(anchored.points_base[:, 1] <= 0.05 + RADIUS)
    assert tracked.centroid_base[1] > 0.075  # it followed the chain onto the neighbour
    assert anchored is None  # the box is out of view: lost, not replaced by its neighbour


def test_nothing_within_the_radius_of_the_anchor_is_no_target():
    assert reacquire_anchored([sighting(NEIGHBOUR + [0.0, 0.05, 0.0])], sighting(BOX), RADIUS) is None
    assert reacquire_anchored([], sighting(BOX), RADIUS) is None
