"""Issue 18: an object without texture, from its hypothesis to its verified pushes, through the real ``explore`` tree.

The stand-in perception renders a uniformly coloured box (tests/skills/test_regions.py's renderer)
with a fixed stereo pair looking at the table, and gives the tree the frame's features as the
robot's perception would: the Harris matches (almost none on a uniform box) followed by the MSER
region edge points (:func:`skills.vision.segmentation.with_region_points`); its hypothesis is the
features on the table. The scripted push moves the box sideways and turns it; the tree's own
verification (:meth:`ObjectModel.update` on the region points' descriptors) must see each motion.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from skills.learning.accumulation import FeatureSet
from skills.transforms import transform_from, transform_points
from skills.vision.camera import StereoCalibration
from skills.vision.regions import RegionParams
from skills.vision.segmentation import SegmentationParams, on_table, with_region_points
from skills.vision.stereo import StereoMatchParams, match_stereo
from tests.behaviours.test_explore_tree import TABLE, ScriptedPush, build, first, read, trace
from tests.fakes import TexturedPatch
from tests.skills.test_regions import BASELINE_M, COLOUR, SIZE, K, box_corners, render


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Pose (4, 4) of a camera at ``eye`` looking at ``target`` (base frame), its x axis horizontal, y pointing down."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return transform_from(np.column_stack((x, np.cross(z, x), z)), eye)


#: The left camera in the base frame: above and behind the table's front edge, looking down at the box's start.
CAMERA_POSITION = np.array([0.1, -0.02, 1.25])
CAM2BASE = look_at(CAMERA_POSITION, np.array([0.6, -0.02, 0.78]))
#: Each push turns the box about its vertical axis by this much, deg.
TURN_DEG = 8.0


class UniformBox:
    """A box of one colour standing on the table at ``centre_base``, yawed by ``yaw_deg``; ``move`` pushes it sideways and turns it."""

    def __init__(self, y: float) -> None:
        self.centre_base = np.array([0.6, y, TABLE.centre_base[2] + SIZE[2] / 2])
        self.yaw_deg = 25.0
        self.patch = TexturedPatch(self.centre_base.copy(), width_m=SIZE[0], height_m=SIZE[2])  # what the fake head looks at

    def pose_base(self) -> np.ndarray:
        yaw = np.radians(self.yaw_deg)
        rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        return transform_from(rotation, self.centre_base)

    def move(self, dy: float) -> None:
        self.centre_base = self.centre_base + np.array([0.0, dy, 0.0])
        self.yaw_deg += TURN_DEG
        self.patch.centre_base = self.centre_base.copy()

    def place(self, y: float) -> None:
        self.move(y - self.centre_base[1])


class RenderedPerception:
    """Scenes of the rendered box seen by the robot's perception steps; one hypothesis: the on-table features."""

    def __init__(self, box: UniformBox) -> None:
        self.box, self.captures = box, 0
        self.calibration = StereoCalibration(K, BASELINE_M, CAM2BASE)
        self.segmentation, self.stereo = SegmentationParams(regions=RegionParams(enabled=True)), StereoMatchParams()

    def capture(self) -> explore.Scene:
        self.captures += 1
        rng = np.random.default_rng(self.captures)
        corners = transform_points(np.linalg.inv(CAM2BASE), box_corners(SIZE, self.box.pose_base()))
        left, right = render(corners, COLOUR, 0.0, rng), render(corners, COLOUR, BASELINE_M, rng)
        points = match_stereo(left, right, self.calibration, self.stereo)
        matches, _ = with_region_points(left, right, self.calibration, points, self.segmentation, self.stereo)
        m = matches.subset(on_table(matches.points_base, TABLE, self.segmentation))
        return explore.Scene(FeatureSet(m.points_base, m.uv_left, m.descriptors), left, CAMERA_POSITION.copy())

    def hypotheses(self, scene: explore.Scene) -> list[np.ndarray]:
        return [np.arange(len(scene.features))] if len(scene.features) else []


def test_an_untextured_box_is_found_pushed_and_verified_from_its_region_features():
    box = UniformBox(-0.06)
    perception = RenderedPerception(box)
    push = ScriptedPush(box, throw_m=0.08)
    root, robot, _ = build([box], perception, push, params=Params(explore=ExploreParams(pushes=2)))
    scene0 = perception.capture()
    # the premise: without the region points a uniform box has too few features for a hypothesis
    bare = match_stereo(scene0.image, render(transform_points(np.linalg.inv(CAM2BASE), box_corners(SIZE, box.pose_base())),
                                            COLOUR, BASELINE_M, np.random.default_rng(1)), perception.calibration, perception.stereo)
    assert len(bare) < ExploreParams().min_features <= len(scene0.features)
    lanes = trace(root, robot, ["Find hypotheses", "Push", "Verify and accumulate"])
    assert root.status == Status.SUCCESS
    assert Status.FAILURE not in lanes["Find hypotheses"]  # a hypothesis from the region points at once
    assert first(lanes["Find hypotheses"], Status.SUCCESS) < first(lanes["Push"], Status.SUCCESS)
    verify = lanes["Verify and accumulate"]
    assert verify.count(Status.SUCCESS) == 2 and Status.FAILURE not in verify  # both pushes verified at the first try
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [True, True]
    assert len(push.started) == 2
    for record in history:  # the motion the tree estimated is the scripted one: 8 cm sideways, 8 degrees
        assert abs(record.rotation_deg - TURN_DEG) < 3.0
        assert 0.05 < record.motion_m < 0.11
    model = read(explore.MODEL)
    assert model.pushes == 2 and len(model.confirmed) >= ExploreParams().min_features
    # the first push started at the box: the hypothesis' centre lies within a few cm of the box's true centre
    assert abs(push.started[0][1][1] - (-0.06)) < 0.04
