"""Issue 18: the recognition descriptor's region term (region histograms beside the words and the colour)."""

from __future__ import annotations

import numpy as np
import pytest

from skills.learning.bag_of_features import BagOfFeaturesParams, ObjectDatabase, View, chi2_distance
from skills.vision.regions import RegionParams, region_histogram
from tests.skills.test_regions import SIZE, box_corners, box_pose, render

BINS = RegionParams().histogram_hue_bins * RegionParams().histogram_shape_bins


def onehot(n: int, *hot: int) -> np.ndarray:
    v = np.zeros(n)
    v[list(hot)] = 1.0
    return v / v.sum()


def test_views_without_region_histograms_are_compared_as_before_and_a_uniform_view_lies_apart_from_a_textured_query():
    params = BagOfFeaturesParams(idf_weighting=False)  # the raw chi-squared of the words, as before idf
    rng = np.random.default_rng(0)
    views = [View(f"o{k}", rng.dirichlet(np.ones(20)), rng.dirichlet(np.ones(8))) for k in range(6)]
    database = ObjectDatabase(params, list(views))
    bof, color = rng.dirichlet(np.ones(20)), rng.dirichlet(np.ones(8))
    before = np.array([chi2_distance(v.bof, bof) + params.color_weight * chi2_distance(v.color, color) for v in views])
    assert np.allclose(database.distances(bof, color), before)  # no view and no query with regions: the old distance
    database.add(View("uniform", bof, color, regions=onehot(BINS, 3)))  # the query's own words and colour, but uniform
    distance = database.distances(bof, color)
    assert np.allclose(distance[:6], before)
    assert distance[6] == pytest.approx(params.region_weight * params.region_absent_distance)
    assert database.distances(bof, color, onehot(BINS, 3))[6] == pytest.approx(0.0)


def test_two_uniform_objects_of_one_colour_are_told_apart_by_their_regions():
    params = BagOfFeaturesParams()
    words, colour = onehot(20, 1, 2, 3), onehot(8, 5)  # uniform edges: the same few words; the same colour
    database = ObjectDatabase(params)
    for k in range(3):
        database.add(View("tall", words, colour, regions=onehot(BINS, 0, 1)))  # elongated faces
        database.add(View("cube", words, colour, regions=onehot(BINS, 3)))  # square faces
    assert database.recognise(words, colour, onehot(BINS, 0, 1)).label == "tall"
    assert database.recognise(words, colour, onehot(BINS, 3)).label == "cube"
    without = ObjectDatabase(params.model_copy(update={"region_weight": 0.0}), list(database.views))
    assert np.ptp(without.distances(words, colour, onehot(BINS, 3))) == 0.0  # without the term every view is as near


def test_region_histograms_survive_storage_and_old_files_without_them_load():
    params = BagOfFeaturesParams()
    database = ObjectDatabase(params, [View("a", onehot(4, 0), onehot(2, 0), "presegmented"), View("b", onehot(4, 1), onehot(2, 1),
                                                                                                   regions=onehot(BINS, 2))])
    arrays = database.to_arrays()
    back = ObjectDatabase.from_arrays(arrays, params)
    assert back.views[0].regions is None and np.allclose(back.views[1].regions, onehot(BINS, 2))
    old = {k: v for k, v in arrays.items() if k != "regions"}
    assert all(v.regions is None for v in ObjectDatabase.from_arrays(old, params).views)
    with pytest.raises(ValueError, match="region histogram size"):
        database.add(View("c", onehot(4, 2), onehot(2, 0), regions=onehot(BINS + 1, 0)))


def test_the_region_histogram_of_a_rendered_uniform_box_is_its_faces_and_none_outside_it():
    params = RegionParams()
    corners = box_corners(SIZE, box_pose(20.0))
    image = render(corners, (40, 110, 200), 0.0, np.random.default_rng(2))
    # the box's image region: where it differs from the background
    vs, us = np.nonzero(np.abs(image.astype(int) - image[5, 5].astype(int)).sum(axis=2) > 60)
    uv = np.column_stack([us, vs]).astype(float)
    histogram = region_histogram(image, uv, params)
    assert histogram is not None and histogram.shape == (BINS,) and histogram.sum() == pytest.approx(1.0)
    hues = histogram.reshape(params.histogram_hue_bins, params.histogram_shape_bins).sum(axis=1)
    blue = int(107 / 180 * params.histogram_hue_bins)  # OpenCV hue of (40, 110, 200): 107 of 180
    assert hues[blue] > 0.9  # the faces are one hue
    # the same box seen from another yaw: the same hue, the faces' shapes differ a little
    other = render(box_corners(SIZE, box_pose(50.0)), (40, 110, 200), 0.0, np.random.default_rng(3))
    vs, us = np.nonzero(np.abs(other.astype(int) - other[5, 5].astype(int)).sum(axis=2) > 60)
    again = region_histogram(other, np.column_stack([us, vs]).astype(float), params)
    assert again is not None and float(chi2_distance(histogram, again)) < 0.6
    assert region_histogram(image, np.array([[5.0, 5.0], [40.0, 5.0], [5.0, 30.0]]), params) is None  # the background corner


def test_a_query_holding_a_region_histogram_is_not_pushed_away_from_its_own_views_that_hold_none():
    # issue 18: a uniform object's learned views mostly hold no region histogram (no detected region lies mostly inside
    # their features' hull); a query that holds one (a region re-seeded snapshot) is its object's by words and colour
    words, colour = onehot(20, 1, 2, 3), onehot(8, 5)
    views = [View("uni", words, colour) for _ in range(3)] + [View("other", onehot(20, 7, 8), onehot(8, 1))]
    query, seen = onehot(BINS, 3), onehot(20, 1, 9)  # uniform edges' words: 0.6 from the views' (chi-squared)
    accumulated = [(seen, colour, query), (seen, colour, None)]  # a later push's query accumulated with it
    old = ObjectDatabase(BagOfFeaturesParams(idf_weighting=False, region_absent_view_distance=1.0), list(views))
    new = ObjectDatabase(BagOfFeaturesParams(idf_weighting=False), list(views))
    assert old.distances(seen, colour, query)[0] == pytest.approx(1.6)
    assert old.recognise_all(accumulated).label == "unknown"  # 1 farther than reject_distance 1.55 allows
    assert new.distances(seen, colour, query)[0] == pytest.approx(0.6)
    assert new.recognise_all(accumulated).label == "uni"
    # the other way round (a query holding none against a uniform view holding one) keeps region_absent_distance
    uniform_view = ObjectDatabase(BagOfFeaturesParams(), [View("uni", words, colour, regions=query)])
    assert uniform_view.distances(words, colour)[0] == pytest.approx(BagOfFeaturesParams().region_absent_distance)
