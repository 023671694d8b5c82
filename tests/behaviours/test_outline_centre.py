"""Issue 18: the push query's centre of an object outlined by region edge points (ExploreParams.outline_centre).

A uniformly coloured object's points are its region edge points: its silhouette, its top's rim and faces. Their
median lies near its centre already, so the push skill's query takes only the share of the points that are point
features (on the camera-facing surface) ``PushParams.surface_to_centre_m`` behind it. Through the real ``explore``
tree with the rendered uniform box of tests/behaviours/test_untextured_tree.py, its scenes carrying the region labels
the robot's perception gives them.
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from behaviours.push import PushParams
from skills.learning.accumulation import FeatureSet
from skills.transforms import transform_points
from skills.vision.regions import RegionParams
from skills.vision.segmentation import SegmentationParams, on_table, with_region_labels
from skills.vision.stereo import match_stereo
from tests.behaviours.test_explore_tree import TABLE, ScriptedPush, build, first, read, trace
from tests.behaviours.test_untextured_tree import RenderedPerception, UniformBox
from tests.skills.test_regions import BASELINE_M, COLOUR, SIZE, box_corners, render


class LabelledPerception(RenderedPerception):
    """The rendered uniform box's scenes with their region labels (-1 a point feature, else the region outlined)."""

    def capture(self) -> explore.Scene:
        self.captures += 1
        rng = np.random.default_rng(self.captures)
        corners = transform_points(np.linalg.inv(self.cam2base), box_corners(SIZE, self.box.pose_base()))
        left, right = render(corners, COLOUR, 0.0, rng), render(corners, COLOUR, BASELINE_M, rng)
        points = match_stereo(left, right, self.calibration, self.stereo)
        matches, labels = with_region_labels(left, right, self.calibration, points, self.segmentation, self.stereo)
        keep = on_table(matches.points_base, TABLE, self.segmentation)
        m = matches.subset(keep)
        return explore.Scene(FeatureSet(m.points_base, m.uv_left, m.descriptors), left, self.camera_position.copy(),
                             region_labels=np.asarray(labels)[keep])


def test_object_centre_xy_cuts_the_shift_by_the_outline_share():
    camera = np.array([0.0, 0.0])
    median = np.array([0.6, 0.0, 0.8])
    assert np.allclose(explore.object_centre_xy(median, camera, 0.03), [0.63, 0.0])  # point features: the whole shift
    assert np.allclose(explore.object_centre_xy(median, camera, 0.03, 1.0), [0.6, 0.0])  # an outline: none
    assert np.allclose(explore.object_centre_xy(median, camera, 0.03, 0.5), [0.615, 0.0])
    features = FeatureSet(np.zeros((4, 3)), np.zeros((4, 2)), np.zeros((4, 128), np.float32))
    scene = explore.Scene(features, region_labels=np.array([-1, 3, 3, 4]))
    assert explore.outline_share(scene, np.arange(4)) == pytest.approx(0.75)
    assert explore.outline_share(scene, np.array([0])) == 0.0
    assert explore.outline_share(explore.Scene(features), np.arange(4)) == 0.0  # labels unknown: point features


def push_uniform_box(pushes: int, push_type: type = ScriptedPush, **explore_flags):
    """The explore tree (region features on) run on the rendered uniform box pushed ``pushes`` times by a ``push_type``
    stand-in; returns the root, the lanes of hypotheses, push and verification, the push and the perception."""
    box = UniformBox(-0.06)
    perception = LabelledPerception(box)
    push = push_type(box, throw_m=0.08)
    params = Params(explore=ExploreParams(pushes=pushes, **explore_flags),
                    segmentation=SegmentationParams(regions=RegionParams(enabled=True)))
    root, robot, _ = build([box], perception, push, params=params)
    lanes = trace(root, robot, ["Find hypotheses", "Push", "Verify and accumulate"])
    return root, lanes, push, perception


def push_once(outline_centre: bool):
    return push_uniform_box(1, outline_centre=outline_centre, outline_footprint=False)


@pytest.mark.parametrize("outline_centre", [True, False])
def test_a_uniform_box_is_pushed_from_its_outline_s_median_only_with_the_flag_on(outline_centre):
    root, lanes, push, perception = push_once(outline_centre)
    assert root.status == Status.SUCCESS  # hypothesis, push, verification: tick by tick as without the flag
    assert Status.FAILURE not in lanes["Find hypotheses"]
    assert first(lanes["Find hypotheses"], Status.SUCCESS) < first(lanes["Push"], Status.SUCCESS)
    assert lanes["Verify and accumulate"].count(Status.SUCCESS) == 1
    assert [r.moved for r in read(explore.HISTORY)] == [True]
    session = root.session
    assert session.outline_centre is outline_centre
    if outline_centre:  # the box's points are (nearly) all region edge points
        assert session.outline_share > 0.9
    else:
        assert session.outline_share == 0.0
    started = push.started[0][1]
    # the query is the hypothesis' median shifted along the line of sight by the point features' share of 3 cm
    scene = perception.capture()
    median = np.median(scene.features.points_base, axis=0)[:2]
    sight = median - perception.camera_position[:2]
    along = float((started - median) @ sight / np.linalg.norm(sight))
    shift = PushParams().surface_to_centre_m * (1.0 - session.outline_share)
    assert along == pytest.approx(shift, abs=0.012)  # nudged towards the target point (sideways) and the box's first view

