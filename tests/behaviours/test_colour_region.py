"""The colour region of a recognition view or query (issue 13, scenes 17 and 33): the hull of the largest linked group of features."""

from __future__ import annotations

import numpy as np

from behaviours.explore import region_color
from skills.learning.bag_of_features import BagOfFeaturesParams, chi2_distance

PARAMS = BagOfFeaturesParams()



def test_region_color_leaves_an_outlying_feature_out_of_the_hull_only_with_the_link_on():
    image = np.zeros((100, 100, 3), np.uint8)
    image[:, :] = (200, 180, 80)  # the table
    image[10:40, 10:40] = (40, 60, 220)  # the object
    uv = np.array([[12.0, 12.0], [38.0, 12.0], [38.0, 38.0], [12.0, 38.0], [90.0, 90.0]])  # the last on the table, far away
    points = np.array([[0.6, 0.0, 0.8], [0.63, 0.0, 0.8], [0.63, 0.03, 0.8], [0.6, 0.03, 0.8], [0.8, 0.2, 0.75]])
    on = BagOfFeaturesParams(color_link_m=0.05)
    clean, plain = region_color(image, uv, on, points), region_color(image, uv, PARAMS, points)
    only_object = region_color(image, uv[:4], PARAMS)
    np.testing.assert_allclose(clean, only_object)
    assert chi2_distance(plain, only_object) > 0.2  # the hull to the far point is mostly table
    np.testing.assert_allclose(region_color(image, uv, on), plain)  # no 3-D points given: the plain hull
