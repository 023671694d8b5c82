"""The colour region of a recognition view or query after a push (issue 13, test scenes 17 and 33)."""

from __future__ import annotations

import numpy as np

from behaviours.explore import Scene, take_snapshot
from skills.learning.accumulation import AccumulationParams, FeatureSet, FeatureState, ObjectModel
from skills.learning.bag_of_features import BagOfFeaturesParams, chi2_distance, color_histogram
from skills.vision.masks import convex_hull_mask
from skills.vision.rigid_motion import RigidMotionParams


def _model_and_scene():
    image = np.zeros((100, 100, 3), np.uint8)
    image[:, :] = (200, 180, 80)  # the table
    image[10:40, 60:90] = (40, 60, 220)  # the object, pushed to the right
    uv = np.array([[62.0, 12.0], [88.0, 12.0], [88.0, 38.0], [62.0, 38.0], [15.0, 25.0]])  # the last: where it was before the push
    points = np.column_stack([np.linspace(0.6, 0.64, 5), np.zeros(5), np.full(5, 0.8)])
    features = FeatureSet(points, uv, np.zeros((5, 128), np.float32))
    model = ObjectModel.from_hypothesis(features, AccumulationParams(), RigidMotionParams())
    for f in model.features:
        f.state = FeatureState.CONFIRMED
    model.features[-1].observed = False  # matched somewhere the push's motion does not explain: visible, its uv the old one
    return model, Scene(features, image), image, uv


def test_the_colour_region_after_a_push_leaves_out_features_not_seen_where_the_motion_puts_them_only_with_the_flag_on():
    model, scene, image, uv = _model_and_scene()
    off = take_snapshot(model, scene, None, BagOfFeaturesParams())
    on = take_snapshot(model, scene, None, BagOfFeaturesParams(color_observed_only=True))
    params = BagOfFeaturesParams()
    object_only = color_histogram(image, convex_hull_mask(image.shape[:2], uv[:4]), params)
    np.testing.assert_allclose(on.color, object_only)
    np.testing.assert_allclose(off.color, color_histogram(image, convex_hull_mask(image.shape[:2], uv), params))  # session 9
    assert chi2_distance(off.color, object_only) > 0.2  # the hull back to the old position is mostly table
    assert len(on.visible_descriptors) == len(off.visible_descriptors) == 5  # only the colour region changes



def test_a_model_reseeded_by_region_is_described_by_its_visible_features_only_with_the_region_features_and_the_flag_on():
    from behaviours.explore import snapshot_features
    from skills.vision.regions import RegionParams

    _, scene, image, uv = _model_and_scene()
    reseeded = ObjectModel.from_hypothesis(scene.features, AccumulationParams(), RigidMotionParams())  # none confirmed yet
    reseeded.features[-1].visible = False
    regions_on = RegionParams(enabled=True, reseeded_query=True)
    assert [f.uv.tolist() for f in snapshot_features(reseeded, regions_on)] == uv[:4].tolist()
    assert snapshot_features(reseeded, RegionParams(reseeded_query=True)) == []  # region features off (a textured run)
    assert snapshot_features(reseeded, RegionParams(enabled=True)) == snapshot_features(reseeded, regions_on)  # the default (session 13)
    assert snapshot_features(reseeded, RegionParams(enabled=True, reseeded_query=False)) == []
    snapshot = take_snapshot(reseeded, scene, None, BagOfFeaturesParams(), regions=regions_on)
    assert len(snapshot.visible_descriptors) == 4 and len(snapshot.accumulated_descriptors) == 0  # nothing accumulated yet
    np.testing.assert_allclose(snapshot.color, color_histogram(image, convex_hull_mask(image.shape[:2], uv[:4]), BagOfFeaturesParams()))
    empty = take_snapshot(reseeded, scene, None, BagOfFeaturesParams(), regions=RegionParams(enabled=True, reseeded_query=False))
    assert empty.color is None and len(empty.visible_descriptors) == 0  # session 11's empty query


def test_a_model_with_visible_confirmed_features_is_described_by_them_whatever_the_flag():
    from behaviours.explore import snapshot_features
    from skills.vision.regions import RegionParams

    model, _, _, _ = _model_and_scene()
    model.features[0].state = FeatureState.CANDIDATE
    for regions in (RegionParams(), RegionParams(enabled=True, reseeded_query=True)):
        assert snapshot_features(model, regions) == model.features[1:]
