"""Issue 18: an object without texture, from its hypothesis to its verified pushes, through the real ``explore`` tree.

The stand-in perception renders a uniformly coloured box (tests/skills/test_regions.py's renderer)
with a fixed stereo pair looking at the table, and gives the tree the frame's features as the
robot's perception would: the Harris matches (almost none on a uniform box) followed by the MSER
region edge points (:func:`skills.vision.segmentation.with_region_points`); its hypothesis is the
features on the table. The scripted push moves the box sideways and turns it; the tree's own
verification (:meth:`ObjectModel.update` on the region points' descriptors) must see each motion.

Losing it: the gaze's patch is hidden for a while (the box occluded) and the stereo pair looks
from elsewhere when it comes back (the head turned), where the region points' descriptors match
too few: the re-gaze (or the search) finds it again by colour, place and size
(:func:`skills.vision.reidentify.reidentify_by_region`) and the pushes go on from there.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from skills.learning.accumulation import AccumulationParams, FeatureSet, match_features
from skills.transforms import transform_from, transform_points
from skills.vision.camera import StereoCalibration
from skills.vision.regions import RegionParams
from skills.vision.segmentation import SegmentationParams, on_table, with_region_points
from skills.vision.stereo import StereoMatchParams, match_stereo
from tests.behaviours.test_explore_tree import QUICK_GAZE, TABLE, ScriptedPush, build, first, read, trace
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
        self.cam2base, self.camera_position = CAM2BASE, CAMERA_POSITION.copy()
        self.on_capture = None  # optional hook run before each capture
        self.hidden = False  # the box out of sight: a scene without features
        self.calibration = StereoCalibration(K, BASELINE_M, CAM2BASE)
        self.segmentation, self.stereo = SegmentationParams(regions=RegionParams(enabled=True)), StereoMatchParams()

    def capture(self) -> explore.Scene:
        self.captures += 1
        if self.on_capture is not None:
            self.on_capture()
        rng = np.random.default_rng(self.captures)
        if self.hidden:
            return explore.Scene(FeatureSet(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 128), np.float32)),
                                 np.zeros((480, 640, 3), np.uint8), self.camera_position.copy())
        corners = transform_points(np.linalg.inv(self.cam2base), box_corners(SIZE, self.box.pose_base()))
        left, right = render(corners, COLOUR, 0.0, rng), render(corners, COLOUR, BASELINE_M, rng)
        points = match_stereo(left, right, self.calibration, self.stereo)
        matches, _ = with_region_points(left, right, self.calibration, points, self.segmentation, self.stereo)
        m = matches.subset(on_table(matches.points_base, TABLE, self.segmentation))
        return explore.Scene(FeatureSet(m.points_base, m.uv_left, m.descriptors), left, self.camera_position.copy())

    def look_from(self, position: np.ndarray) -> None:
        """The stereo pair moves to ``position``, still looking at the box's start (the head turned)."""
        self.camera_position = np.asarray(position, dtype=float)
        self.cam2base = look_at(self.camera_position, np.array([0.6, -0.02, 0.78]))
        self.calibration = StereoCalibration(K, BASELINE_M, self.cam2base)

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


#: Where the stereo pair looks from once the box is found again: 25 cm to the left and lower, a view the first one is not.
OTHER_VIEW = np.array([0.18, 0.23, 1.15])
#: Region features on in the tree (the untextured study's setting) and a gaze that gives up after two ticks without its target.
REGION_PARAMS = Params(explore=ExploreParams(pushes=2), segmentation=SegmentationParams(regions=RegionParams(enabled=True)),
                       gaze=QUICK_GAZE.model_copy(update={"lost_ticks": 2}))


def lose_during_the_first_push(box: UniformBox, perception: RenderedPerception, push: ScriptedPush, robot_of, until,
                               hide_from_perception: bool = False):
    """During the first push the box is occluded from the gaze; it comes back seen from OTHER_VIEW

    at the capture for which ``until(robot, n)`` holds, n counting the captures since the push
    (1: the capture after the push, 2: the re-gaze's, 3 on: the search's); with ``hide_from_perception`` the
    exploration's captures after the one that verifies the push do not see it either until then.
    """
    pushed_at = {}

    def occlude(k: int) -> None:
        if k == 1:
            robot_of().stereo.patches.clear()
            pushed_at["captures"] = perception.captures

    def reappear() -> None:
        robot = robot_of()
        if "captures" not in pushed_at:
            return
        n = perception.captures - pushed_at["captures"]
        perception.hidden = hide_from_perception and n >= 2 and not robot.stereo.patches and not until(robot, n)
        if not robot.stereo.patches and until(robot, n):
            robot.stereo.patches.append(box.patch)
            perception.hidden = False
            perception.look_from(OTHER_VIEW)

    push.on_push, perception.on_capture = occlude, reappear


def test_an_untextured_box_lost_from_view_is_found_again_by_region_at_the_re_gaze_and_pushed_on():
    box = UniformBox(-0.06)
    perception = RenderedPerception(box)
    push = ScriptedPush(box, throw_m=0.08)
    holder = {}
    lose_during_the_first_push(box, perception, push, lambda: holder["robot"], until=lambda robot, n: n >= 2)
    root, robot, _ = build([box], perception, push, params=REGION_PARAMS)
    holder["robot"] = robot
    lanes = trace(root, robot, ["Gaze at object", "Relocate object", "Verify and accumulate", "Object gone"])
    assert root.status == Status.SUCCESS
    # the gaze lost the box after the first push, the re-gaze found it by region, the second push was verified from there
    lost = first(lanes["Gaze at object"], Status.FAILURE)
    assert first(lanes["Verify and accumulate"], Status.SUCCESS) < lost <= first(lanes["Relocate object"], Status.SUCCESS)
    assert lanes["Verify and accumulate"][lost:].count(Status.SUCCESS) == 1  # the second push, verified after the re-gaze
    assert Status.FAILURE not in lanes["Relocate object"] and Status.FAILURE not in lanes["Object gone"]
    recoveries = read(explore.RECOVERIES)
    assert any(r.startswith("re-gaze: object re-identified by region") for r in recoveries), recoveries
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [True, True] and len(push.started) == 2
    assert 0.05 < history[1].motion_m < 0.11  # the second push, seen from the other view, verified at its true size


def test_an_untextured_box_out_of_sight_at_the_re_gaze_is_found_by_region_in_the_search():
    box = UniformBox(-0.06)
    perception = RenderedPerception(box)
    push = ScriptedPush(box, throw_m=0.08)
    holder = {}
    # out of sight until the search's first view (the table centre), which sees it from elsewhere
    lose_during_the_first_push(box, perception, push, lambda: holder["robot"], until=lambda robot, n: n >= 3,
                               hide_from_perception=True)
    root, robot, _ = build([box], perception, push, params=REGION_PARAMS)
    holder["robot"] = robot
    centre = "Re-identify object from table centre"
    lanes = trace(root, robot, ["Relocate object", centre, "Find it by colour where something moved", "Object gone",
                                "Verify and accumulate"])
    assert root.status == Status.SUCCESS
    assert first(lanes["Relocate object"], Status.FAILURE) <= first(lanes[centre], Status.SUCCESS)  # lost, then found
    assert Status.FAILURE not in lanes[centre]
    for name in ("Find it by colour where something moved", "Object gone"):  # the first search view found it
        assert set(lanes[name]) == {Status.INVALID}
    recoveries = read(explore.RECOVERIES)
    assert any(r.startswith("search: object re-identified by region from table centre") for r in recoveries), recoveries
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [True, True] and len(push.started) == 2
    assert 0.05 < history[1].motion_m < 0.11


class UnmatchablePerception(RenderedPerception):
    """The rendered box whose points' descriptors are drawn anew at every capture: no descriptor matches across a push, as
    for uniform edges seen from another side, so every push can be verified by the object's regions only."""

    def capture(self) -> explore.Scene:
        scene = super().capture()
        rng = np.random.default_rng(1000 + self.captures)
        f = scene.features
        noise = (rng.uniform(0, 1, f.descriptors.shape) ** 4 * 255).astype(np.float32)
        return explore.Scene(FeatureSet(f.points_base, f.uv, noise), scene.image, scene.camera_position)


def test_pushes_verified_by_region_keep_the_model_s_confirmed_features_and_add_the_object_s_new_points():
    """Issue 18: each region-verified push confirms the model's own features where its points are seen again and adds the
    object's other points as candidates; the model is never seeded anew, so what it confirmed stays confirmed."""
    box = UniformBox(-0.06)
    perception = UnmatchablePerception(box)
    push = ScriptedPush(box, throw_m=0.06)
    confirmed_at_push: list[set[int]] = []
    models: list[int] = []

    def at_push(k: int) -> None:  # as push k starts: the model's confirmed features so far
        model = read(explore.MODEL)
        models.append(id(model))
        confirmed_at_push.append({f.id for f in model.confirmed})

    push.on_push = at_push
    params = REGION_PARAMS.model_copy(update={"explore": ExploreParams(pushes=3)})
    root, robot, recorder = build([box], perception, push, params=params)
    lanes = trace(root, robot, ["Verify and accumulate"])
    assert root.status == Status.SUCCESS
    verify = lanes["Verify and accumulate"]
    assert verify.count(Status.SUCCESS) == 3 and Status.FAILURE not in verify  # every push verified at the first try
    by_region = [c[1][1] for c in recorder.calls if c[0] == "log_text" and c[1][0] == "explore/verify"]
    assert len(by_region) == 3 and all(t.startswith("push verified by region") for t in by_region), by_region
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [True, True, True]
    for record in history:
        assert 0.03 < record.motion_m < 0.09
    model = read(explore.MODEL)
    assert len(set(models + [id(model)])) == 1  # one model from the first hypothesis to the end: never seeded anew
    assert confirmed_at_push[0] == set()  # before the first push nothing is confirmed
    final = {f.id for f in model.confirmed}
    assert len(confirmed_at_push[1]) >= ExploreParams().min_features  # the first push confirmed the hypothesis' features
    assert confirmed_at_push[1] <= confirmed_at_push[2] <= final  # confirmed features stay confirmed
    assert len(final) > len(confirmed_at_push[1])  # and the new points the later pushes saw joined them
    assert model.pushes == 3
