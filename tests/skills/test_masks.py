"""convex_hull_mask: the region a set of image features spans."""

from __future__ import annotations

import numpy as np

from skills.vision.masks import convex_hull_mask


def test_a_square_of_points_fills_the_square_border_included():
    uv = np.array([[10.0, 20.0], [30.0, 20.0], [30.0, 40.0], [10.0, 40.0], [20.0, 30.0]])
    mask = convex_hull_mask((60, 50), uv)
    assert mask.shape == (60, 50) and mask.dtype == bool
    assert mask.sum() == 21 * 21
    assert mask[20, 10] and mask[40, 30] and mask[30, 20]  # rows are v, columns u
    assert not mask[19, 10] and not mask[30, 31]


def test_random_points_inside_their_hull_are_in_the_mask_and_far_ones_are_not():
    rng = np.random.default_rng(7)
    uv = rng.uniform([40, 30], [120, 90], size=(25, 2))
    mask = convex_hull_mask((120, 160), uv)
    for u, v in np.round(uv).astype(int):
        assert mask[v, u]
    assert not mask[:25].any() and not mask[:, :35].any() and not mask[:, 125:].any()


def test_fewer_than_three_points_give_no_region():
    assert not convex_hull_mask((20, 20), np.array([[5.0, 5.0], [10.0, 10.0]])).any()
    assert not convex_hull_mask((20, 20), np.zeros((0, 2))).any()
