"""The ``explore`` tree, built by the real factory, ticked tick by tick against fakes.

The head, the stereo pair and the gaze run for real on the fake robot's ray-cast patches; the
exploration's feature perception and the push are scripted stand-ins (the point is the tree's
logic): the object is a set of 3-D features with fixed random descriptors lying on a patch, and a
scripted push moves the features and the patch together by a rigid motion.
"""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from behaviours.ports import ArmSide
from behaviours.push import PushParams
from behaviours.trees import TaskContext, create_tree
from skills.control.gaze import GazeParams
from skills.learning.accumulation import FeatureSet, FeatureState
from skills.learning.bag_of_features import Vocabulary
from skills.vision.segmentation import TableRegion
from tests.fakes import FakeRecorder, FakeRobot, TexturedPatch

TABLE = TableRegion((0.62, 0.0, 0.72), (0.6, 1.0))
TARGET = PushParams().target_point_m


class ScriptedObject:
    """Features on a rendered patch; ``move`` shifts both."""

    def __init__(self, patch: TexturedPatch, n: int, rng: np.random.Generator) -> None:
        self.patch = patch
        y = rng.uniform(-0.45, 0.45, n) * patch.width_m
        z = rng.uniform(-0.45, 0.45, n) * patch.height_m
        self.local = np.column_stack((np.zeros(n), y, z))
        self.descriptors = rng.uniform(0, 60, (n, 128)).astype(np.float32)
        self.corrupt: set[int] = set()  # features seen somewhere the object's motion does not explain

    def points(self) -> np.ndarray:
        return self.patch.centre_base + self.local

    def move(self, dy: float) -> None:
        self.patch.centre_base = self.patch.centre_base + np.array([0.0, dy, 0.0])

    def place(self, y: float) -> None:
        self.patch.centre_base = np.array([self.patch.centre_base[0], y, self.patch.centre_base[2]])

    def turn_over(self) -> None:
        """Tip over away from the robot: a rigid 90 degree turn about the y axis through the features' bottom edge."""
        pivot = np.array([0.0, 0.0, self.local[:, 2].min()])
        turn = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # x <- z, z <- -x
        self.local = (self.local - pivot) @ turn.T + pivot

    def fall(self, rng: np.random.Generator, height_m: float = 0.05) -> None:
        """Fall flat where it stood, so that no feature is seen as before: a low wide patch, new features and descriptors."""
        n = len(self.local)
        bottom = self.patch.centre_base[2] - self.patch.height_m / 2
        self.patch.centre_base = np.array([self.patch.centre_base[0], self.patch.centre_base[1], bottom + height_m / 2])
        self.patch.height_m, self.patch.width_m = height_m, 0.2
        self.local = np.column_stack((np.zeros(n), rng.uniform(-0.45, 0.45, n) * 0.2, rng.uniform(-0.45, 0.45, n) * height_m))
        self.descriptors = rng.uniform(0, 60, (n, 128)).astype(np.float32)


class ScriptedPerception:
    """Scenes of the scripted objects; hypotheses in a scripted order (indices of each object's features)."""

    def __init__(self, objects: list[ScriptedObject], order: list[int] | None = None, image: bool = False) -> None:
        self.objects = objects
        self.order = order if order is not None else list(range(len(objects)))
        self.image = image
        self.captures = 0
        self.visible = [True] * len(objects)
        self.on_capture = None  # optional hook run before each capture

    def capture(self) -> explore.Scene:
        self.captures += 1
        if self.on_capture is not None:
            self.on_capture()
        points, descriptors, uv = [], [], []
        for k, obj in enumerate(self.objects):
            if not self.visible[k]:
                continue
            p = obj.points().copy()
            for i in obj.corrupt:
                p[i] += np.array([0.0, 0.0, 0.05])
            points.append(p)
            descriptors.append(obj.descriptors)
            uv.append(np.column_stack((160 - 400 * p[:, 1], 120 - 400 * (p[:, 2] - 0.8))))
        if not points:
            features = FeatureSet(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 128), np.float32))
        else:
            features = FeatureSet(np.vstack(points), np.clip(np.vstack(uv), 0, 319), np.vstack(descriptors))
        image = np.full((240, 320, 3), 120, np.uint8) if self.image else None
        if image is not None:
            image[:, :, 0] = 200
        return explore.Scene(features, image, np.array([0.15, 0.0, 1.35]))

    def hypotheses(self, scene: explore.Scene) -> list[np.ndarray]:
        sizes = [len(o.local) for k, o in enumerate(self.objects) if self.visible[k]]
        starts = np.concatenate([[0], np.cumsum(sizes)])
        visible = [k for k in range(len(self.objects)) if self.visible[k]]
        ranges = {k: np.arange(starts[i], starts[i + 1]) for i, k in enumerate(visible)}
        return [ranges[k] for k in self.order if k in ranges]


class ScriptedPush:
    """Moves one object sideways towards and past the target point; done after ``ticks`` polls.

    ``reach``: True, False or a function (side, xy) -> bool; ``throws``: the sideways throw of each
    arm's push (the right arm pushes towards +y), which ``predicted_end`` predicts; ``bring_back``:
    None (no recovery skill) or the (side, y) a bring-back uses and leaves the object at.
    """

    def __init__(self, pushed: ScriptedObject | None, ticks: int = 1, throw_m: float = 0.16) -> None:
        self.pushed, self.ticks = pushed, ticks
        self.throws = {ArmSide.RIGHT: throw_m, ArmSide.LEFT: throw_m}
        self.started: list[tuple[ArmSide, np.ndarray]] = []
        self.heights: list[float | None] = []
        self.brought: list[tuple[ArmSide, np.ndarray]] = []
        self.reach = True
        self.bring_back: tuple[ArmSide, float] | None = None
        self.on_push = None  # optional hook(k) run as each push starts
        self._polls = 0

    def reachable(self, side, object_xy) -> bool:
        return self.reach(side, np.asarray(object_xy)) if callable(self.reach) else self.reach

    def predicted_end(self, side, object_xy) -> np.ndarray:
        throw = self.throws[side] if side is ArmSide.RIGHT else -self.throws[side]
        return np.array([object_xy[0], object_xy[1] + throw])

    def start(self, side, object_xy, height_m=None) -> None:
        self.started.append((side, np.array(object_xy)))
        self.heights.append(height_m)
        if self.on_push is not None:
            self.on_push(len(self.started))
        if self.pushed is not None:
            self.pushed.move(self.throws[side] if side is ArmSide.RIGHT else -self.throws[side])
        self._polls = 0

    def bring_back_side(self, object_xy):
        return None if self.bring_back is None or self.reachable(self.bring_back[0], object_xy) else self.bring_back[0]

    def start_bring_back(self, side, object_xy, height_m=None) -> None:
        self.brought.append((side, np.array(object_xy)))
        self.pushed.place(self.bring_back[1])
        self._polls = 0

    def done(self) -> bool:
        self._polls += 1
        return self._polls >= self.ticks


def read(key: str):
    client = py_trees.blackboard.Client(name="test reader")
    client.register_key(key, access=Access.READ)
    return client.get(key) if client.exists(key) else None


#: A looser gaze than the task's (5 deg, one settled tick) keeps these tests quick; the gaze has its own tests.
QUICK_GAZE = GazeParams(tolerance_deg=5.0, settle_ticks=1)


def build(objects, perception, push, params=None, vocabulary=None, pan=0.0, tilt=0.5):
    robot = FakeRobot([o.patch for o in objects], pan=pan, tilt=tilt)
    params = params or Params(explore=ExploreParams(pushes=3))
    if params.gaze == GazeParams():
        params = params.model_copy(update={"gaze": QUICK_GAZE})
    root = create_tree("explore", TaskContext(params=params, table=TABLE))
    recorder = FakeRecorder()
    py_trees.trees.setup(root, robot=robot, recorder=recorder, explore_perception=perception, push_skill=push,
                         vocabulary=vocabulary)
    return root, robot, recorder


def run(root, robot, limit: int = 400) -> int:
    for ticks in range(1, limit + 1):
        root.tick_once()
        robot.advance()
        if root.status != Status.RUNNING:
            return ticks
    raise AssertionError(f"still running after {limit} ticks: {root.tip().name}: {root.tip().feedback_message}")


def an_object(y: float, n: int = 30, seed: int = 1) -> ScriptedObject:
    return ScriptedObject(TexturedPatch(np.array([0.6, y, 0.8]), seed=seed), n, np.random.default_rng(seed))


def node(root, name: str):
    return next(n for n in root.iterate() if n.name == name)


def trace(root, robot, names: list[str], limit: int = 600) -> dict[str, list[Status]]:
    """Tick until the root ends; each named node's status after every tick (the lane of each node, tick by tick)."""
    nodes = {name: node(root, name) for name in names + [root.name]}
    lanes: dict[str, list[Status]] = {name: [] for name in nodes}
    for _ in range(limit):
        root.tick_once()
        robot.advance()
        for name, n in nodes.items():
            lanes[name].append(n.status)
        if root.status != Status.RUNNING:
            return lanes
    raise AssertionError(f"still running after {limit} ticks: {root.tip().name}: {root.tip().feedback_message}")


def changes(lane: list[Status]) -> list[Status]:
    """A lane with repeats dropped: the statuses a node went through."""
    return [s for i, s in enumerate(lane) if i == 0 or s != lane[i - 1]]


def first(lane: list[Status], status: Status) -> int:
    """The first tick at which a lane shows ``status``."""
    return lane.index(status)


def within(half_width_m: float):
    """A reach: an arm reaches objects at most this far sideways of the target point."""
    return lambda side, xy: abs(float(xy[1]) - TARGET[1]) <= half_width_m


def test_tree_builds_and_prints_without_ports():
    root = create_tree("explore", TaskContext())
    assert [c.name for c in root.children] == ["Look at table centre", "Find hypotheses", "Push until learned"]
    text = py_trees.display.unicode_tree(root)
    for name in ("Gaze at object", "Re-gaze", "Search the table", "Object gone", "Choose target", "Skip out-of-reach hypotheses",
                 "Keep object in reach", "Bring back", "Out of reach", "Choose arm", "Other arm keeps it in reach", "Push", "Capture",
                 "Verify and accumulate", "Stay upright", "Learn it as it lies", "Tipped over", "Snapshot histograms"):
        assert name in text


@pytest.mark.parametrize(
    "y, last, side",
    [(-0.1, None, ArmSide.RIGHT), (0.1, None, ArmSide.LEFT), (0.0, None, ArmSide.RIGHT),
     (0.01, ArmSide.RIGHT, ArmSide.LEFT), (-0.01, ArmSide.LEFT, ArmSide.RIGHT), (0.05, ArmSide.LEFT, ArmSide.LEFT)],
)
def test_arm_by_side_of_the_target_point(y, last, side):
    chosen, reason = explore.choose_arm(np.array([0.6, TARGET[1] + y]), PushParams(), last)
    assert chosen is side
    assert side.value in reason


def test_pushes_alternate_arms_as_the_object_oscillates_around_the_target_and_the_loop_stops_after_n():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    root, robot, recorder = build([obj], perception, push)
    run(root, robot)
    assert root.status == Status.SUCCESS
    history = read(explore.HISTORY)
    # right of the target: right arm pushes it past the target to the left; then the left arm back, ...
    assert [r.arm for r in history] == ["right", "left", "right"]
    assert [s for s, _ in push.started] == [ArmSide.RIGHT, ArmSide.LEFT, ArmSide.RIGHT]
    assert all(r.moved for r in history) and read(explore.MODEL).pushes == 3
    ys = [xy[1] for _, xy in push.started]
    assert ys[0] < TARGET[1] < ys[1] and ys[2] < TARGET[1]
    assert "right of the target point" in history[0].reason
    assert ("log_text", ("explore/arm", history[0].reason, "INFO")) in recorder.calls
    # the loop is over: ticking on does not push again
    root.tick_once()
    assert len(push.started) == 3


def test_a_hypothesis_that_does_not_move_is_dropped_for_another():
    obj, poster = an_object(-0.08, seed=1), an_object(0.16, n=40, seed=2)
    perception = ScriptedPerception([obj, poster], order=[1, 0])  # the poster is the largest hypothesis
    push = ScriptedPush(obj)
    root, robot, _ = build([obj, poster], perception, push, Params(explore=ExploreParams(pushes=2)))
    run(root, robot)
    assert root.status == Status.SUCCESS
    history = read(explore.HISTORY)
    assert history[0].moved is False and history[0].arm == "left"  # the poster is left of the target
    assert history[1].moved and history[2].moved
    model = read(explore.MODEL)
    assert model.pushes == 2
    recoveries = read(explore.RECOVERIES)
    assert any("next hypothesis" in r for r in recoveries)
    # the learned object is the one that moved: its features lie on the object's patch
    assert abs(explore.object_position(model)[1] - obj.patch.centre_base[1]) < 0.02


@pytest.mark.parametrize("focus, pushed", [(None, "poster"), ((0.6, -0.08), "object")])
def test_the_focus_point_names_the_hypothesis_pushed_first(focus, pushed):
    obj, poster = an_object(-0.08, seed=1), an_object(0.16, n=40, seed=2)
    perception = ScriptedPerception([obj, poster], order=[1, 0])  # the poster is the largest hypothesis
    push = ScriptedPush(obj)
    root, robot, _ = build([obj, poster], perception, push, Params(explore=ExploreParams(pushes=1, focus_xy_m=focus)))
    root.tick_once()
    while read(explore.MODEL) is None:
        robot.advance()
        root.tick_once()
    first = explore.object_position(read(explore.MODEL))
    expected = (obj if pushed == "object" else poster).patch.centre_base
    assert abs(first[1] - expected[1]) < 0.02
    run(root, robot)
    assert root.status == Status.SUCCESS
    assert read(explore.HISTORY)[0].moved is (pushed == "object")  # only the object moves when pushed


def test_no_hypothesis_at_the_focus_point_fails_with_a_reason_and_pushes_nothing():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    params = Params(explore=ExploreParams(pushes=1, focus_xy_m=(0.6, 0.2)))
    root, robot, _ = build([obj], perception, push, params)
    run(root, robot)
    assert root.status == Status.FAILURE
    assert "within 0.08 m of the focus point (0.6, 0.2)" in node(root, "Detect hypotheses").feedback_message
    # the recovery looked at the points near the focus once more: none there either, nor anything in front to push aside
    assert node(root, "Hypotheses at the focus").status == Status.FAILURE
    assert root.tip().name == "Push aside what hides the focus"
    assert "no hypothesis at the focus point (0.6, 0.2), even among the points near it alone: 0 points linked there, fewer than 10" \
        in root.tip().feedback_message
    assert "0 points within 0.08 m of it and none in front of it: too few features there" in root.tip().feedback_message
    assert root.tip().feedback_message.endswith("nothing in front of the focus point (0.6, 0.2) to push aside")
    assert push.started == [] and perception.captures == params.look.detect_attempts + 2


def test_a_focus_point_hidden_behind_another_object_fails_saying_so():
    camera = np.array([0.15, 0.0, 1.35])  # ScriptedPerception's viewpoint
    focus = np.array([0.62, 0.2, TABLE.centre_base[2]])
    front = an_object(0.0)
    front.patch.centre_base = camera + 0.7 * (focus - camera)  # on the line of sight, 30 % short of the focus
    perception, push = ScriptedPerception([front], order=[]), ScriptedPush(None)
    params = Params(explore=ExploreParams(pushes=1, focus_xy_m=(0.62, 0.2)))
    root, robot, _ = build([front], perception, push, params)
    run(root, robot)
    assert root.status == Status.FAILURE and root.tip().name == "Push aside what hides the focus"
    assert "in front of it" in root.tip().feedback_message and "hidden from this view" in root.tip().feedback_message
    assert "nothing in front of the focus point (0.62, 0.2) to push aside" in root.tip().feedback_message  # it is no hypothesis
    assert push.started == []


class CrowdedPerception(ScriptedPerception):
    """The whole scene's surfaces miss the object named by the focus (only the poster is a hypothesis);
    the points near the focus alone give ``pool_hypotheses`` (indices into the subset scene)."""

    def __init__(self, objects, pool_hypotheses) -> None:
        super().__init__(objects, order=[1])
        self.total = sum(len(o.local) for o in objects)
        self.pool_hypotheses = pool_hypotheses
        self.asked: list[int] = []

    def hypotheses(self, scene):
        self.asked.append(len(scene.features))
        if len(scene.features) == self.total:
            return super().hypotheses(scene)
        return self.pool_hypotheses(len(scene.features))


@pytest.mark.parametrize("pool, how", [(lambda n: [np.arange(n)], "1 hypotheses among the 30 points within 0.15 m"),
                                       (lambda n: [], "the 30 points linked at it taken as the object")])
def test_an_object_the_scene_s_surfaces_missed_is_found_among_the_points_at_the_focus(pool, how):
    obj, poster = an_object(-0.08, seed=1), an_object(0.16, n=40, seed=2)
    perception = CrowdedPerception([obj, poster], pool)
    push = ScriptedPush(obj)
    params = Params(explore=ExploreParams(pushes=1, focus_xy_m=(0.6, -0.08), focus_link_m=0.05))
    root, robot, _ = build([obj, poster], perception, push, params)
    lanes = trace(root, robot, ["Detect hypotheses", "Hypotheses at the focus", "Push"])
    detect, at_focus = lanes["Detect hypotheses"], lanes["Hypotheses at the focus"]
    # the scene is searched detect_attempts times, then the recovery runs once, on the tick after the last detection
    assert changes(detect) == [Status.INVALID, Status.RUNNING, Status.FAILURE]
    assert first(at_focus, Status.SUCCESS) == first(detect, Status.FAILURE)
    assert Status.FAILURE not in at_focus
    assert first(lanes["Push"], Status.SUCCESS) > first(at_focus, Status.SUCCESS)
    assert root.status == Status.SUCCESS
    assert perception.captures >= params.look.detect_attempts + 1
    assert perception.asked[-1] <= 30 and perception.asked.count(70) >= params.look.detect_attempts  # the pool: the object only
    recoveries = read(explore.RECOVERIES)
    assert any("no hypothesis of the scene at the focus point (0.6, -0.08)" in r and how in r for r in recoveries)
    model = read(explore.MODEL)
    assert model.pushes == 1 and read(explore.HISTORY)[0].moved
    assert abs(explore.object_position(model)[1] - obj.patch.centre_base[1]) < 0.02  # the object, not the poster


def test_linked_points_stop_at_a_gap_wider_than_the_link():
    points = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.04, 0.0, 0.0], [0.1, 0.0, 0.0], [0.12, 0.0, 0.0]])
    assert list(explore.linked_from(points, 1, 0.03)) == [0, 1, 2]
    assert list(explore.linked_from(points, 4, 0.03)) == [3, 4]
    assert list(explore.linked_from(points, 0, 0.07)) == [0, 1, 2, 3, 4]


def test_the_chain_at_the_focus_grows_its_step_just_enough_to_chain_min_features_and_no_further():
    from behaviours.perception import grown_from

    sparse = np.column_stack((np.arange(6) * 0.045, np.zeros(6), np.zeros(6)))  # a weakly textured object: 4.5 cm apart
    neighbour = sparse[-1] + np.array([[0.07, 0.0, 0.0], [0.08, 0.0, 0.0], [0.09, 0.0, 0.0]])  # 7 cm beyond its last point
    points = np.vstack((sparse, neighbour))
    assert list(grown_from(points, 0, 0.03, 0.06, 6)) == [0, 1, 2, 3, 4, 5]  # whole, without the neighbour
    assert list(grown_from(points, 0, 0.03, 0.06, 8)) == [0]  # 8 would need a 7 cm step: the chain at 3 cm
    assert list(grown_from(points, 0, 0.05, 0.06, 2)) == [0, 1, 2, 3, 4, 5]  # never below the base step
    assert list(grown_from(points, 6, 0.03, 0.06, 3)) == [6, 7, 8]


def test_points_in_front_of_a_place_are_those_in_the_cone_it_subtends_nearer_the_camera():
    from behaviours.perception import in_front_of

    camera, target = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    points = np.array([[0.5, 0.0, 0.5],    # on the line of sight, half way: blocks
                       [0.5, 0.03, 0.5],   # 3 cm beside it, inside the cone (0.04 m at that depth): blocks
                       [0.5, 0.06, 0.5],   # outside the cone
                       [1.0, 0.0, 0.0],    # the place itself
                       [1.2, 0.0, -0.2]])  # behind it
    assert list(in_front_of(points, camera, target, 0.08)) == [0, 1]
    assert list(in_front_of(points, camera, camera + [0.01, 0.0, 0.0], 0.08)) == []  # the camera inside the ball


def test_the_nudged_centre_moves_towards_the_target_point_and_never_past_it():
    push = PushParams(centre_tolerance_m=0.05)
    target = np.asarray(TARGET)
    far = target + np.array([-0.3, 0.4])
    nudged = explore.nudged_centre(far, push)
    assert np.linalg.norm(nudged - far) == pytest.approx(0.05)
    assert np.linalg.norm(nudged - target) == pytest.approx(0.5 - 0.05)
    near = target + np.array([0.0, 0.02])
    assert np.allclose(explore.nudged_centre(near, push), target)  # 2 cm away: at the target, not past it
    assert np.allclose(explore.nudged_centre(far, PushParams(centre_tolerance_m=0.0)), far)


@pytest.mark.parametrize("tolerance_m, pushed", [(0.05, True), (0.0, False)])
def test_an_object_whose_estimated_centre_lies_just_outside_the_reach_is_pushed_from_there(tolerance_m, pushed):
    obj = an_object(-0.29)  # its centre is estimated ~31 cm right of the target; the skills reach 27 cm sideways
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj, throw_m=0.3)
    push.reach = within(0.27)
    params = Params(explore=ExploreParams(pushes=1), push=PushParams(centre_tolerance_m=tolerance_m))
    root, robot, _ = build([obj], perception, push, params)
    lanes = trace(root, robot, ["Largest hypothesis in reach", "No hypothesis in reach", "Push"])
    if pushed:
        assert changes(lanes["Largest hypothesis in reach"])[-1] == Status.SUCCESS
        assert Status.SUCCESS in lanes["Push"]
        assert root.status == Status.SUCCESS
        side, xy = push.started[0]
        assert side is ArmSide.RIGHT and xy[1] < -0.27  # queried with the estimate; the skill holds it in its range
    else:
        assert changes(lanes["No hypothesis in reach"]) == [Status.INVALID, Status.FAILURE]
        assert root.status == Status.FAILURE and push.started == []
        assert "out of reach of both arms" in root.tip().feedback_message


def test_nothing_moves_fails_after_max_misses_with_a_reason():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(None)
    root, robot, _ = build([obj], perception, push, Params(explore=ExploreParams(pushes=2, max_misses=2)))
    run(root, robot)
    assert root.status == Status.FAILURE
    assert "no hypothesis moved in 2 pushes" in root.tip().feedback_message
    assert len(push.started) == 2


def test_strike_rules_two_fails_stop_estimating_four_in_a_row_discard():
    obj = an_object(-0.08, n=30)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    corrupt = {0, 1, 2}
    push.on_push = lambda k: obj.corrupt.update(corrupt) if k == 2 else None  # from the second push on
    root, robot, _ = build([obj], perception, push, Params(explore=ExploreParams(pushes=5)))
    run(root, robot, limit=600)
    assert root.status == Status.SUCCESS
    history = read(explore.HISTORY)
    assert [r.excluded for r in history] == [0, 0, 3, 3, 0]  # excluded after 2 fails, discarded after 4 in a row
    assert [r.confirmed for r in history] == [30, 30, 30, 30, 27]
    model = read(explore.MODEL)
    assert len(model.of_state(FeatureState.CONFIRMED)) == 27


def test_histograms_are_snapshotted_at_each_push():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj], image=True), ScriptedPush(obj)
    vocabulary = Vocabulary(np.random.default_rng(3).uniform(0, 60, (20, 128)).astype(np.float32))
    root, robot, _ = build([obj], perception, push, vocabulary=vocabulary)
    run(root, robot)
    history = read(explore.HISTORY)
    assert len(history) == 3
    for record in history:
        s = record.snapshot
        assert s is not None
        assert s.accumulated.shape == (20,) and s.visible.shape == (20,)
        assert np.isclose(s.accumulated.sum(), 1.0) and np.isclose(s.visible.sum(), 1.0)
        assert s.color is not None and np.isclose(s.color.sum(), 1.0)
        assert len(s.visible_descriptors) == 30


def test_a_lost_object_is_looked_for_again_searched_for_over_the_table_then_the_task_fails_saying_so():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)

    def take_away(k: int) -> None:
        if k == 2:  # someone takes the object away during the second push
            robot.stereo.patches.clear()
            perception.visible[0] = False

    push.on_push = take_away
    root, robot, recorder = build([obj], perception, push, Params(explore=ExploreParams(pushes=5), gaze=QUICK_GAZE.model_copy(update={'lost_ticks': 2})))
    searches = [f"Re-identify object from {where}" for where, _ in explore.search_points(TABLE, ExploreParams())]
    lanes = trace(root, robot, ["Relocate object", *searches, "Object gone"])
    assert root.status == Status.FAILURE
    assert root.tip().name == "Object gone"
    assert "not seen in any of 4 views of the table" in root.tip().feedback_message
    # the re-gaze failed, then each search point in turn, then the search gave up: all in one lost spell
    order = [first(lanes["Relocate object"], Status.FAILURE)] + [first(lanes[s], Status.FAILURE) for s in searches]
    assert order == sorted(order) and len(set(order[1:])) == len(searches)  # one search point after the other
    assert first(lanes["Object gone"], Status.FAILURE) == len(lanes["Object gone"]) - 1
    assert any(r.startswith("re-gaze") for r in read(explore.RECOVERIES))
    assert ("log_text", ("explore/search", root.tip().feedback_message, "ERROR")) in recorder.calls
    history = read(explore.HISTORY)
    assert history[0].moved and not history[1].moved


def test_a_lost_object_is_found_elsewhere_by_its_descriptors_not_by_where_it_was():
    obj = an_object(-0.08, seed=1)
    decoy = an_object(-0.08, n=40, seed=7)  # larger, and it comes to stand where the object was
    perception = ScriptedPerception([obj, decoy])
    perception.visible[1] = False
    push = ScriptedPush(obj)

    def take_away(k: int) -> None:
        if k == 2:  # the object is taken away during the second push ...
            robot.stereo.patches.remove(obj.patch)
            perception.visible[0] = False

    def bring_elsewhere() -> None:  # ... and comes back elsewhere, with the decoy at its old place, once the head looks left
        if not perception.visible[0] and len(push.started) == 2 and robot.head.position[0] > 0.2:
            obj.place(0.15)
            robot.stereo.patches.extend([obj.patch, decoy.patch])
            perception.visible = [True, True]

    push.on_push, perception.on_capture = take_away, bring_elsewhere
    root, robot, recorder = build([obj], perception, push, Params(explore=ExploreParams(pushes=3), gaze=QUICK_GAZE.model_copy(update={'lost_ticks': 2})))
    centre = "Re-identify object from table centre"
    left = "Re-identify object from the table's left part"
    lanes = trace(root, robot, ["Relocate object", centre, left, "Object gone", "Gaze at object found", "Push"])
    assert root.status == Status.SUCCESS
    assert read(explore.MODEL).pushes == 3 and len(push.started) == 4  # the second push moved nothing
    found = first(lanes[left], Status.SUCCESS)
    assert first(lanes["Relocate object"], Status.FAILURE) <= first(lanes[centre], Status.FAILURE) < found
    assert first(lanes["Gaze at object found"], Status.SUCCESS) > found
    assert Status.FAILURE not in lanes["Object gone"] and Status.SUCCESS not in lanes["Object gone"]
    # the third push went to the object where it came back, not to the decoy standing where it had been
    assert abs(push.started[2][1][1] - 0.15) < 0.03
    assert any(r.startswith("search: object re-identified") for r in read(explore.RECOVERIES))
    assert any(c[0] == "log_text" and c[1][0] == "explore/search" and c[1][2] == "WARN" for c in recorder.calls)
    model = read(explore.MODEL)
    assert np.median([f.position[1] for f in model.confirmed]) - obj.patch.centre_base[1] == pytest.approx(0.0, abs=0.02)


def test_no_hypothesis_in_reach_fails_saying_so_and_pushes_nothing():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    push.reach = False
    root, robot, recorder = build([obj], perception, push)
    lanes = trace(root, robot, ["Largest hypothesis in reach", "Skip out-of-reach hypotheses", "No hypothesis in reach"])
    assert root.status == Status.FAILURE
    assert root.tip().name == "No hypothesis in reach"
    assert "no hypothesis within reach of an arm" in root.tip().feedback_message
    # one tick: the largest is out of reach, no other is in reach, the choice fails
    assert [lanes[n][-1] for n in lanes if n != root.name] == [Status.FAILURE] * 3
    assert ("log_text", ("explore/target", root.tip().feedback_message, "ERROR")) in recorder.calls
    assert push.started == []


def test_an_out_of_reach_largest_hypothesis_is_skipped_for_the_largest_in_reach():
    obj, can = an_object(-0.08, seed=1), an_object(0.22, n=40, seed=2)
    perception = ScriptedPerception([obj, can], order=[1, 0])  # the can, out of reach, is the largest hypothesis
    push = ScriptedPush(obj, ticks=3)
    push.reach = within(0.15)
    root, robot, recorder = build([obj, can], perception, push)
    y0 = obj.patch.centre_base[1]
    lanes = trace(root, robot, ["Largest hypothesis in reach", "Skip out-of-reach hypotheses", "No hypothesis in reach", "Push"])
    assert root.status == Status.SUCCESS
    chosen = first(lanes["Skip out-of-reach hypotheses"], Status.SUCCESS)
    assert lanes["Largest hypothesis in reach"][chosen] == Status.FAILURE
    assert lanes["No hypothesis in reach"][chosen] == Status.INVALID and Status.FAILURE not in lanes["No hypothesis in reach"]
    assert first(lanes["Push"], Status.RUNNING) > chosen
    assert abs(push.started[0][1][1] - y0) < 0.03  # the object, not the can, is pushed first
    assert all(r.moved for r in read(explore.HISTORY)) and read(explore.MODEL).pushes == 3
    skipped = [r for r in read(explore.RECOVERIES) if "skipped" in r]
    assert len(skipped) == 1 and "out of reach of both arms" in skipped[0]
    assert ("log_text", ("explore/target", skipped[0], "WARN")) in recorder.calls


def test_the_other_arm_pushes_when_the_seed_arms_push_would_leave_the_object_out_of_reach():
    obj = an_object(-0.06)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj, ticks=3)
    push.throws = {ArmSide.RIGHT: 0.30, ArmSide.LEFT: 0.10}  # the right arm throws the object far past the target
    push.reach = lambda side, xy: -0.2 <= xy[1] <= 0.05 if side is ArmSide.RIGHT else -0.1 <= xy[1] <= 0.2
    root, robot, recorder = build([obj], perception, push)
    lanes = trace(root, robot, ["Arm on the object's side", "Other arm keeps it in reach", "Arm in reach", "Push"])
    assert root.status == Status.SUCCESS
    first_push = first(lanes["Push"], Status.RUNNING)
    assert lanes["Arm on the object's side"][first_push] == Status.FAILURE
    assert lanes["Other arm keeps it in reach"][first_push] == Status.SUCCESS
    assert Status.SUCCESS not in lanes["Arm in reach"]
    # right of the target the seed says right arm, whose push would leave it out of reach: the left arm pushes
    assert [s for s, _ in push.started] == [ArmSide.LEFT, ArmSide.RIGHT, ArmSide.LEFT]
    assert "left arm instead" in read(explore.HISTORY)[0].reason
    assert any("left arm instead" in r for r in read(explore.RECOVERIES))


@pytest.mark.parametrize("bring_back", [True, False])
def test_an_object_pushed_out_of_reach_is_brought_back_or_the_task_fails_saying_where(bring_back):
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj, ticks=3)
    push.reach = within(0.15)
    push.on_push = lambda k: obj.move(0.14) if k == 1 else None  # the first push overshoots, out of reach
    push.bring_back = (ArmSide.LEFT, 0.08) if bring_back else None
    root, robot, recorder = build([obj], perception, push)
    lanes = trace(root, robot, ["Object in reach", "Recovery skill for it", "Bring object back", "Back in reach", "Out of reach", "Push"])
    out = first(lanes["Object in reach"], Status.FAILURE)
    assert out > first(lanes["Push"], Status.SUCCESS)  # after the first push
    if not bring_back:
        assert root.status == Status.FAILURE and root.tip().name == "Out of reach"
        message = root.tip().feedback_message
        assert message.startswith("object out of reach of both arms at (") and "no recovery skill" in message
        x, y = (float(v) for v in message.split("at (")[1].split(")")[0].split(","))
        assert abs(y - obj.patch.centre_base[1]) < 0.03
        assert lanes["Recovery skill for it"][out] == Status.FAILURE and lanes["Out of reach"][out] == Status.FAILURE
        assert len(push.started) == 1 and push.brought == []
        assert ("log_text", ("explore/reach", message, "ERROR")) in recorder.calls
        return
    assert root.status == Status.SUCCESS
    assert lanes["Recovery skill for it"][out] == Status.SUCCESS and lanes["Bring object back"][out] == Status.RUNNING
    back = first(lanes["Back in reach"], Status.SUCCESS)
    assert back > out
    assert Status.FAILURE not in lanes["Out of reach"] and Status.FAILURE not in lanes["Back in reach"]
    assert lanes["Bring object back"][back] == Status.SUCCESS and lanes["Push"][back] == Status.RUNNING  # then it is pushed
    assert [s for s, _ in push.brought] == [ArmSide.LEFT]
    history = read(explore.HISTORY)
    assert [r.kind for r in history] == ["push", "bring back", "push", "push"]
    assert all(r.moved for r in history) and read(explore.MODEL).pushes == 3  # the bring-back is no learning push
    assert any("brings it back" in r for r in read(explore.RECOVERIES))


@pytest.mark.parametrize("action", ["learn_as_it_lies", "fail"])
def test_a_push_that_turns_the_object_over_is_a_tip_over(action):
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    push.on_push = lambda k: obj.turn_over() if k == 2 else None
    root, robot, recorder = build([obj], perception, push, Params(explore=ExploreParams(pushes=3, tip_over_action=action)))
    lanes = trace(root, robot, ["Verify and accumulate", "Object upright", "Learn it as it lies", "Tipped over"])
    history = read(explore.HISTORY)
    assert history[1].moved and history[1].tilt_deg == pytest.approx(90.0, abs=2.0) and "horizontal axis" in history[1].tipped
    assert not history[0].tipped
    tipped = first(lanes["Object upright"], Status.FAILURE)
    assert first(lanes["Object upright"], Status.SUCCESS) < tipped  # push 1 left it upright, push 2 did not
    if action == "fail":
        assert root.status == Status.FAILURE and root.tip().name == "Tipped over"
        assert root.tip().feedback_message.startswith("tipped over: push 2 turned the object 90 deg")
        assert lanes["Learn it as it lies"][tipped] == Status.FAILURE and lanes["Tipped over"][tipped] == Status.FAILURE
        assert len(push.started) == 2
        assert ("log_text", ("explore/tip", root.tip().feedback_message, "ERROR")) in recorder.calls
        return
    assert root.status == Status.SUCCESS and read(explore.MODEL).pushes == 3
    assert history[2].height_m < 0.5 * history[1].height_m  # pushed on as it lies, and told so
    assert lanes["Learn it as it lies"][tipped] == Status.SUCCESS and Status.FAILURE not in lanes["Tipped over"]
    assert any(r.startswith("tipped over") and "learning goes on as it lies" in r for r in read(explore.RECOVERIES))


def test_a_verified_push_whose_features_came_down_tipped_the_object_over_even_if_the_turn_seems_small():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    push.on_push = lambda k: obj.turn_over() if k == 2 else None
    # the turn criterion out of play (a motion from a few features can understate the turn): the height speaks
    root, robot, _ = build([obj], perception, push, Params(explore=ExploreParams(pushes=3, tip_over_tilt_deg=180.0)))
    lanes = trace(root, robot, ["Object upright", "Learn it as it lies"])
    assert root.status == Status.SUCCESS
    history = read(explore.HISTORY)
    assert "the top of its verified features came down from" in history[1].tipped and not history[0].tipped
    tipped = first(lanes["Object upright"], Status.FAILURE)
    assert lanes["Learn it as it lies"][tipped] == Status.SUCCESS


def test_an_object_that_fell_where_no_motion_verifies_is_reseeded_where_it_lies_its_descriptors_kept():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj], image=True), ScriptedPush(obj)  # one colour: the fallen object looks alike
    push.on_push = lambda k: obj.fall(np.random.default_rng(9)) if k == 2 else None
    root, robot, recorder = build([obj], perception, push)
    old_descriptors = obj.descriptors.copy()
    lanes = trace(root, robot, ["Verify and accumulate", "Object upright", "Learn it as it lies", "Tipped over"])
    assert root.status == Status.SUCCESS
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [True, False, True, True]
    assert "fell" in history[1].tipped and "came down from" in history[1].tipped
    tipped = first(lanes["Object upright"], Status.FAILURE)
    assert lanes["Learn it as it lies"][tipped] == Status.SUCCESS and Status.FAILURE not in lanes["Tipped over"]
    retained = read(explore.RETAINED)
    assert len(retained) == 30 and any(np.array_equal(stack[0], old_descriptors[0]) for stack in retained)
    model = read(explore.MODEL)
    assert model.pushes == 3 and len(model.confirmed) == 30  # the object as it lies, learned in two more pushes
    assert len(history[-1].snapshot.accumulated_descriptors) >= 60  # the old model's descriptors count as accumulated
    assert any("re-seeded where it lies" in r for r in read(explore.RECOVERIES))


def test_a_low_neighbour_of_the_object_s_colour_that_stood_beside_its_path_is_no_fallen_object():
    obj = an_object(-0.08)
    low = ScriptedObject(TexturedPatch(np.array([0.6, -0.2, 0.745]), width_m=0.2, height_m=0.05, seed=5), 20,
                         np.random.default_rng(5))  # flat and wide, 12 cm beside the object: as it would lie had it fallen
    perception, push = ScriptedPerception([obj, low], image=True), ScriptedPush(obj)  # one colour: colour tells nothing

    def take_away(k: int) -> None:
        if k == 2:  # the object is taken away during its second push: nothing fell
            robot.stereo.patches.remove(obj.patch)
            perception.visible[0] = False

    push.on_push = take_away
    root, robot, recorder = build([obj, low], perception, push,
                                  Params(explore=ExploreParams(pushes=3), gaze=QUICK_GAZE.model_copy(update={"lost_ticks": 2})))
    lanes = trace(root, robot, ["Verify and accumulate", "Object upright", "Learn it as it lies", "Object gone"])
    assert root.status == Status.FAILURE and root.tip().name == "Object gone"
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [True, False] and history[1].tipped == ""
    assert Status.FAILURE not in lanes["Object upright"] and set(lanes["Learn it as it lies"]) == {Status.INVALID}
    assert not any(r.startswith("tipped over") for r in read(explore.RECOVERIES))
    assert np.median([f.position[1] for f in read(explore.MODEL).features]) == pytest.approx(-0.08 + (
        0.16 if push.started[0][0] is ArmSide.RIGHT else -0.16), abs=0.02)  # never re-seeded on the neighbour


def test_the_push_is_told_the_objects_height_from_its_features():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    root, robot, _ = build([obj], perception, push)
    run(root, robot)
    top = obj.points()[:, 2].max() - TABLE.centre_base[2]  # the highest feature (the height is a high percentile of them)
    assert len(push.heights) == 3 and all(0 < top - h < 0.01 for h in push.heights)
    assert [r.height_m for r in read(explore.HISTORY)] == push.heights


def test_recognize_classifies_the_initial_hypothesis_and_after_every_push():
    from behaviours.recognize import RESULTS
    from skills.learning.bag_of_features import BagOfFeaturesParams, ObjectDatabase, View

    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj], image=True), ScriptedPush(obj)
    rng = np.random.default_rng(5)
    vocabulary = Vocabulary(rng.uniform(0, 60, (20, 128)).astype(np.float32))
    bof = BagOfFeaturesParams(color_weight=0.0)
    database = ObjectDatabase(bof)
    database.add(View("the_object", vocabulary.histogram(obj.descriptors), np.ones(64) / 64))
    other = rng.uniform(0, 60, (30, 128)).astype(np.float32) * np.linspace(0.2, 1.8, 128)[None]
    database.add(View("another", vocabulary.histogram(other), np.ones(64) / 64))
    params = Params(explore=ExploreParams(pushes=2), bag_of_features=bof, gaze=QUICK_GAZE)
    robot = FakeRobot([obj.patch])
    root = create_tree("recognize", TaskContext(params=params, table=TABLE))
    py_trees.trees.setup(root, robot=robot, recorder=FakeRecorder(), explore_perception=perception, push_skill=push,
                         vocabulary=vocabulary, object_database=database)
    run(root, robot)
    assert root.status == Status.SUCCESS
    results = read(RESULTS)
    assert [r.pushes for r in results] == [0, 1, 2]
    assert all(r.recognition.label == "the_object" for r in results)


def test_the_nodes_of_a_tree_share_one_session_and_a_second_tree_its_own(tmp_path):
    """One perception (one RANSAC stream) and one push skill per tree, with no state kept between trees."""
    params = Params(explore=ExploreParams(pushes=1), push=PushParams(skill_store=str(tmp_path)))  # nothing coached there
    trees = []
    for _ in range(2):
        root = create_tree("explore", TaskContext(params=params, table=TABLE))
        robot = FakeRobot([an_object(0.0).patch])
        py_trees.trees.setup(root, robot=robot, recorder=FakeRecorder())
        trees.append((root, robot))
    sessions = [root.session for root, _ in trees]
    assert sessions[0] is not sessions[1]
    for (root, robot), session in zip(trees, sessions):
        exploring = [n for n in root.iterate() if isinstance(n, explore._Exploring)]
        assert len(exploring) >= 7 and all(n.session is session for n in exploring)
        assert session.robot is robot and isinstance(session.perception, explore.StereoExplorePerception)
        assert session.push_skill is None and "xperience coach push_left" in session.push_skill_error
        assert session.vocabulary is None
    assert sessions[0].perception is not sessions[1].perception


def test_the_focus_names_the_object_it_lies_on_even_when_its_features_lie_on_its_far_faces():
    """A 20 cm box seen from the robot: its features lie on its front face and top, their median 9 cm from its centre."""
    big = np.column_stack([np.linspace(0.50, 0.52, 12), np.linspace(-0.10, 0.10, 12), np.full(12, 0.8)])  # front face, x 0.50
    neighbour = np.column_stack([np.full(12, 0.72), np.linspace(0.05, 0.09, 12), np.full(12, 0.8)])  # 13 cm behind the focus
    points = np.vstack([big, neighbour])
    hypotheses = [np.arange(12, 24), np.arange(12)]  # the neighbour listed first (say, the larger)
    params = ExploreParams(focus_xy_m=(0.59, 0.0), focus_radius_m=0.08)
    chosen = explore.hypotheses_to_push(points, hypotheses, params)
    assert len(chosen) == 1 and set(chosen[0]) == set(range(12))  # only the box has a point within 8 cm
    # with both near, the one whose median lies nearest the focus comes first, whatever their sizes
    params = params.model_copy(update={"focus_radius_m": 0.15})
    chosen = explore.hypotheses_to_push(points, hypotheses, params)
    assert [set(h) for h in chosen] == [set(range(12)), set(range(12, 24))]
    assert explore.hypotheses_to_push(points, hypotheses, ExploreParams()) == hypotheses  # no focus: the order stays


class ColouredPerception(ScriptedPerception):
    """Scenes whose image shows each visible object as a block of its own colour where its features project."""

    def __init__(self, objects, colours) -> None:
        super().__init__(objects, image=True)
        self.colours = colours

    def capture(self) -> explore.Scene:
        scene = super().capture()
        image = np.full((240, 320, 3), 128, np.uint8)  # grey: no hue of its own
        start = 0
        for k, obj in enumerate(self.objects):
            if not self.visible[k]:
                continue
            uv = scene.features.uv[start:start + len(obj.local)]
            start += len(obj.local)
            (u0, v0), (u1, v1) = np.floor(uv.min(axis=0)).astype(int), np.ceil(uv.max(axis=0)).astype(int)
            image[max(v0, 0):v1 + 1, max(u0, 0):u1 + 1] = self.colours[k]
        return explore.Scene(scene.features, image, scene.camera_position)


def lost_behind_a_new_face(neighbour_colour, out_of_view: bool):
    """An object thrown by its second push so far that it shows a face never seen (new descriptors), beside a still neighbour.

    ``out_of_view``: the capture after the push does not show it (it is seen again from the capture
    after). Returns the object, the neighbour, the perception, the push, the tree and its ports.
    """
    obj = an_object(-0.08, seed=1)
    neighbour = an_object(0.3, n=20, seed=7)  # smaller: the object is pushed first; it never moves
    perception = ColouredPerception([obj, neighbour], [(200, 30, 30), neighbour_colour])
    push = ScriptedPush(obj)
    hidden_until = []

    def new_face(k: int) -> None:
        if k == 2:  # the second push throws it farther, turned: none of its descriptors is seen again
            obj.move(0.1 if push.started[-1][0] is ArmSide.RIGHT else -0.1)
            obj.descriptors = np.random.default_rng(11).uniform(0, 60, obj.descriptors.shape).astype(np.float32)
            if out_of_view:
                robot.stereo.patches.remove(obj.patch)
                perception.visible[0] = False
                hidden_until.append(perception.captures + 2)

    def seen_again() -> None:
        if hidden_until and perception.captures >= hidden_until[0] and not perception.visible[0]:
            robot.stereo.patches.append(obj.patch)
            perception.visible[0] = True

    push.on_push, perception.on_capture = new_face, seen_again
    params = Params(explore=ExploreParams(pushes=3), gaze=QUICK_GAZE.model_copy(update={"lost_ticks": 2}))
    root, robot, recorder = build([obj, neighbour], perception, push, params)
    return obj, neighbour, perception, push, root, robot, recorder


def thrown_y(push: ScriptedPush) -> float:
    """Where the scripted pushes left the object before the third push: two throws, and the second's extra 10 cm."""
    return -0.08 + sum((0.16 if s is ArmSide.RIGHT else -0.16) for s, _ in push.started[:2]) + (
        0.1 if push.started[1][0] is ArmSide.RIGHT else -0.1)


def test_a_lost_object_showing_a_face_never_seen_is_found_by_colour_where_something_moved_not_in_a_still_neighbour():
    # the neighbour has the object's colour too: only where things moved tells them apart
    obj, neighbour, perception, push, root, robot, recorder = lost_behind_a_new_face((200, 30, 30), out_of_view=True)
    searches = [f"Re-identify object from {where}" for where, _ in explore.search_points(TABLE, ExploreParams())]
    by_colour = "Find it by colour where something moved"
    lanes = trace(root, robot, ["Relocate object", *searches, by_colour, "Object gone", "Gaze at object found", "Push"])
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    assert read(explore.MODEL).pushes == 3 and len(push.started) == 4  # the second push verified nothing: it was lost
    # every view's search by descriptors failed, in turn, before the search by colour found it; nothing said it gone
    order = [first(lanes[s], Status.FAILURE) for s in searches]
    found = first(lanes[by_colour], Status.SUCCESS)
    assert first(lanes["Relocate object"], Status.FAILURE) <= order[0] and order == sorted(order) and order[-1] == found
    assert len(set(order)) == len(searches)  # one view after the other, and the colour search in the tick of the last
    assert changes(lanes[by_colour])[:2] == [Status.INVALID, Status.SUCCESS] and Status.FAILURE not in lanes[by_colour]
    assert Status.FAILURE not in lanes["Object gone"] and Status.SUCCESS not in lanes["Object gone"]
    assert first(lanes["Gaze at object found"], Status.SUCCESS) > found
    # the third push went to the object where it was thrown, not to the still neighbour of its colour
    assert abs(push.started[2][1][1] - thrown_y(push)) < 0.03
    assert abs(push.started[2][1][1] - neighbour.patch.centre_base[1]) > 0.1
    line = next(r for r in read(explore.RECOVERIES) if r.startswith("search: object re-identified by colour"))
    assert f"{len(searches)} hypotheses stood still" in line  # the neighbour, in every view
    assert ("log_text", ("explore/search", line, "WARN")) in recorder.calls
    model = read(explore.MODEL)
    assert np.median([f.position[1] for f in model.confirmed]) == pytest.approx(obj.patch.centre_base[1], abs=0.02)


def test_a_lost_object_of_no_moved_hypothesis_s_colour_is_gone_saying_so():
    obj, neighbour, perception, push, root, robot, recorder = lost_behind_a_new_face((30, 30, 200), out_of_view=True)
    by_colour = "Find it by colour where something moved"
    new_face = push.on_push

    def new_face_and_colour(k: int) -> None:
        new_face(k)
        if k == 2:  # it also shows another colour now: nothing of the object's colour moved
            perception.colours = [(30, 200, 30), (30, 30, 200)]

    push.on_push = new_face_and_colour
    lanes = trace(root, robot, [by_colour, "Object gone"])
    assert root.status == Status.FAILURE and root.tip().name == "Object gone"
    assert changes(lanes[by_colour])[:2] == [Status.INVALID, Status.FAILURE]
    assert first(lanes[by_colour], Status.FAILURE) == first(lanes["Object gone"], Status.FAILURE)
    assert any(c[0] == "log_text" and c[1][0] == "explore/search" and "moved hypotheses has the object's colour" in c[1][1]
               for c in recorder.calls)


def test_a_push_that_takes_the_object_out_of_its_features_sight_is_followed_by_colour_where_it_went():
    obj, neighbour, perception, push, root, robot, recorder = lost_behind_a_new_face((200, 30, 30), out_of_view=False)
    follow = "Found where the push took it"
    searches = [f"Re-identify object from {where}" for where, _ in explore.search_points(TABLE, ExploreParams())]
    lanes = trace(root, robot, ["Verify and accumulate", follow, "Relocate object", *searches, "Push"])
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    assert read(explore.MODEL).pushes == 3 and len(push.started) == 4
    # the second push's verification failed (its old place empty), and in that very tick the model followed it
    verify = lanes["Verify and accumulate"]
    failed = first(verify, Status.FAILURE)
    assert lanes[follow][failed] == Status.SUCCESS and changes(lanes[follow])[:2] == [Status.INVALID, Status.SUCCESS]
    assert verify.count(Status.FAILURE) == 1 and Status.FAILURE not in lanes[follow]
    # no gaze was lost, nothing was searched for: the next push went where it was thrown, not to the still neighbour
    for name in ["Relocate object", *searches]:
        assert set(lanes[name]) == {Status.INVALID}
    assert abs(push.started[2][1][1] - thrown_y(push)) < 0.03
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [True, False, True, True]
    line = next(r for r in read(explore.RECOVERIES) if r.startswith("push 2 took the object out of its features' sight"))
    assert "1 hypotheses stood still" in line and ("log_text", ("explore/verify", line, "WARN")) in recorder.calls


def test_a_push_that_missed_the_object_is_no_large_push_and_is_not_followed():
    obj, neighbour, perception, push, root, robot, recorder = lost_behind_a_new_face((200, 30, 30), out_of_view=False)
    def miss(k: int) -> None:
        if k == 2:  # the first push moved it (it is learned); this and every later one miss: its old place stays full
            push.pushed = None

    push.on_push = miss
    lanes = trace(root, robot, ["Verify and accumulate", "Found where the push took it"])
    assert [r.moved for r in read(explore.HISTORY)] == [True, False, False, False]
    assert root.status == Status.FAILURE and "no hypothesis moved in 3 pushes in a row" in root.tip().feedback_message
    follow = lanes["Found where the push took it"]
    assert changes(follow) == [Status.INVALID, Status.FAILURE] and follow.index(Status.FAILURE) == len(follow) - 1
    assert not any("out of its features' sight" in r for r in read(explore.RECOVERIES) or [])
    # the log says why no motion was taken: the object still stands where it stood
    assert any(r.startswith("push 2 moved nothing: pushing again;") and "% of its old place still occupied" in r
               for r in read(explore.RECOVERIES))


def _blob_scene(blobs):
    """A scene of point blobs, each (centre (3,), n, colour): its hypotheses are the blobs; the image paints each in its colour."""
    rng = np.random.default_rng(3)
    points, uv, hypotheses = [], [], []
    image = np.full((240, 320, 3), 128, np.uint8)
    for k, (centre, n, colour) in enumerate(blobs):
        p = np.asarray(centre) + rng.uniform(-0.03, 0.03, (n, 3))
        u0 = 20 + 70 * k
        q = np.column_stack((rng.uniform(u0, u0 + 40, n), rng.uniform(80, 160, n)))
        image[80:161, u0:u0 + 41] = colour
        hypotheses.append(np.arange(sum(len(x) for x in points), sum(len(x) for x in points) + n))
        points.append(p)
        uv.append(q)
    features = FeatureSet(np.vstack(points), np.vstack(uv), np.zeros((len(np.vstack(points)), 128), np.float32))
    return explore.Scene(features, image, np.array([0.15, 0.0, 1.35])), hypotheses


RED, BLUE, REDDISH = (200, 30, 30), (30, 30, 200), (200, 60, 40)


def _red_histogram():
    scene, hypotheses = _blob_scene([((0.6, 0.0, 0.8), 20, RED)])
    return explore.region_color(scene.image, scene.features.uv[hypotheses[0]], Params().bag_of_features)


@pytest.mark.parametrize("blobs, found_at", [
    # a still red neighbour where it stood, the object moved (red) elsewhere: the moved one
    ([((0.5, 0.3, 0.8), 20, RED), ((0.6, -0.2, 0.8), 20, RED)], (0.6, -0.2)),
    # two moved hypotheses of about the object's colour, far apart: no answer
    ([((0.5, 0.1, 0.8), 20, RED), ((0.6, -0.2, 0.8), 20, REDDISH)], None),
    # only a blue hypothesis moved: not the object
    ([((0.5, 0.3, 0.8), 20, RED), ((0.6, -0.2, 0.8), 20, BLUE)], None),
])
def test_find_moved_takes_the_hypothesis_of_the_object_s_colour_where_nothing_stood_and_only_a_clear_one(blobs, found_at):
    before, _ = _blob_scene([((0.5, 0.3, 0.8), 20, RED), ((0.6, 0.1, 0.8), 20, RED)])  # a neighbour, and the object (its own place)
    own = before.features.points_base[20:]
    scene, hypotheses = _blob_scene(blobs)
    found = explore.find_moved(_red_histogram(), [(scene, hypotheses)], before.features.points_base, own, ExploreParams(),
                               Params().bag_of_features)
    if found_at is None:
        assert isinstance(found, str) and "moved hypotheses has the object's colour" in found
    else:
        assert isinstance(found, explore.MovedFind), found
        assert found.where[:2] == pytest.approx(found_at, abs=0.02) and found.still == 1


def test_find_moved_without_the_object_s_colour_or_with_every_hypothesis_still_says_why():
    before, _ = _blob_scene([((0.5, 0.3, 0.8), 20, RED)])
    scene, hypotheses = _blob_scene([((0.5, 0.3, 0.8), 20, RED)])
    args = ([(scene, hypotheses)], before.features.points_base, np.zeros((0, 3)), ExploreParams(), Params().bag_of_features)
    assert explore.find_moved(None, *args) == "no colour of the object known"
    assert explore.find_moved(_red_histogram(), *args) == "every one of the 1 hypotheses seen stood where it stood before the push"


@pytest.mark.parametrize("blobs, on_path, found_at", [
    # the only hypothesis that moved, on the push's path, shows another colour (a face never seen): the object
    ([((0.5, 0.3, 0.8), 20, RED), ((0.6, -0.2, 0.8), 20, BLUE)], lambda xy: True, (0.6, -0.2)),
    # two moved, one of them off the path: nothing tells the object by colour, no answer
    ([((0.5, 0.3, 0.8), 20, RED), ((0.6, -0.2, 0.8), 20, BLUE), ((0.7, 0.1, 0.8), 20, BLUE)],
     lambda xy: float(np.median(xy[:, 1])) < 0.0, None),
    # the only one that moved lies off the path: not the object
    ([((0.5, 0.3, 0.8), 20, RED), ((0.6, -0.2, 0.8), 20, BLUE)], lambda xy: False, None),
])
def test_find_moved_for_the_push_s_verification_takes_the_only_hypothesis_that_moved_on_its_path_whatever_its_colour(
        blobs, on_path, found_at):
    before, _ = _blob_scene([((0.5, 0.3, 0.8), 20, RED), ((0.6, 0.1, 0.8), 20, RED)])
    own = before.features.points_base[20:]
    scene, hypotheses = _blob_scene(blobs)
    args = ([(scene, hypotheses)], before.features.points_base, own, ExploreParams(), Params().bag_of_features, on_path)
    found = explore.find_moved(_red_histogram(), *args, sole=True)
    if found_at is None:
        assert isinstance(found, str)
    else:
        assert isinstance(found, explore.MovedFind) and found.sole, found
        assert found.where[:2] == pytest.approx(found_at, abs=0.02) and "the only hypothesis that moved" in found.describe()
        assert isinstance(explore.find_moved(_red_histogram(), *args), str)  # the search's rule: its colour is not the object's


def test_a_push_that_takes_the_object_out_of_sight_showing_another_colour_is_followed_when_nothing_else_moved():
    obj, neighbour, perception, push, root, robot, recorder = lost_behind_a_new_face((30, 30, 200), out_of_view=False)
    new_face = push.on_push

    def new_face_and_colour(k: int) -> None:
        new_face(k)
        if k == 2:  # the face it shows now is green: its colour no longer tells it, only that nothing else moved
            perception.colours = [(30, 200, 30), (30, 30, 200)]

    push.on_push = new_face_and_colour
    follow = "Found where the push took it"
    lanes = trace(root, robot, ["Verify and accumulate", follow, "Relocate object", "Push"])
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    assert [r.moved for r in read(explore.HISTORY)] == [True, False, True, True]
    verify = lanes["Verify and accumulate"]
    failed = first(verify, Status.FAILURE)
    assert lanes[follow][failed] == Status.SUCCESS and verify.count(Status.FAILURE) == 1
    assert set(lanes["Relocate object"]) == {Status.INVALID}
    assert abs(push.started[2][1][1] - thrown_y(push)) < 0.03
    line = next(r for r in read(explore.RECOVERIES) if r.startswith("push 2 took the object out of its features' sight"))
    assert "the only hypothesis that moved" in line


@pytest.mark.parametrize("moved, kept", [(False, 1), (True, 4)])
def test_a_model_reseeded_where_the_push_took_it_keeps_every_feature_s_descriptors_else_only_the_confirmed(moved, kept):
    py_trees.blackboard.Blackboard.clear()
    client = py_trees.blackboard.Client(name="test writer")
    for key in (explore.MODEL, explore.RETAINED, explore.BEFORE, explore.TARGET, explore.POSITION):
        client.register_key(key, access=Access.WRITE)
    rng = np.random.default_rng(5)
    old = FeatureSet(rng.uniform(0.5, 0.6, (4, 3)), rng.uniform(0, 100, (4, 2)), rng.uniform(0, 60, (4, 128)).astype(np.float32))
    params = Params()
    model = explore.ObjectModel.from_hypothesis(old, params.accumulation, params.rigid_motion)
    model.features[0].state = FeatureState.CONFIRMED  # one verified, three candidates never verified
    client.set(explore.MODEL, model)
    scene = explore.Scene(FeatureSet(old.points_base + 0.1, old.uv, old.descriptors), None, np.array([0.15, 0.0, 1.35]))
    new, count = explore.reseed_model(client, scene, np.arange(3), params.accumulation, params.rigid_motion, moved=moved)
    assert count == kept and len(client.get(explore.RETAINED)) == kept
    assert len(new.features) == 3 and not new.confirmed


class FarBringBack(ScriptedPush):
    """A bring-back that carries the object far and turns it: no feature is seen as before (new descriptors), and the skill
    predicts where it leaves it (``bring_back_end``)."""

    def start_bring_back(self, side, object_xy, height_m=None) -> None:
        super().start_bring_back(side, object_xy, height_m)
        self.pushed.descriptors = np.random.default_rng(7).uniform(0, 60, self.pushed.descriptors.shape).astype(np.float32)

    def bring_back_end(self, object_xy, height_m=None) -> np.ndarray:
        return np.array([object_xy[0], self.bring_back[1]])


@pytest.mark.parametrize("follow", [True, False])
def test_a_bring_back_no_feature_verifies_is_followed_to_where_it_left_the_object(follow):
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj], image=True), FarBringBack(obj, ticks=3)
    push.reach = within(0.15)
    push.on_push = lambda k: obj.move(0.14) if k == 1 else None  # the first push overshoots, out of reach
    push.bring_back = (ArmSide.LEFT, 0.08)
    params = Params(explore=ExploreParams(pushes=3, follow_bring_back=follow))
    root, robot, recorder = build([obj], perception, push, params)
    lanes = trace(root, robot, ["Verify bring-back motion", "Found where the bring-back took it", "Back in reach", "Out of reach"])
    missed = first(lanes["Verify bring-back motion"], Status.FAILURE)  # the bring-back's motion is never verified
    history = read(explore.HISTORY)
    if not follow:  # the bring-back is tried again where the object no longer stands, then the task fails
        assert root.status == Status.FAILURE and root.tip().name == "Out of reach"
        assert lanes["Found where the bring-back took it"][missed] == Status.FAILURE
        assert "2 bring-backs did not bring it back" in root.tip().feedback_message
        assert len(push.brought) == 2 and [r.kind for r in history] == ["push", "bring back", "bring back"]
        return
    assert root.status == Status.SUCCESS and len(push.brought) == 1
    assert lanes["Found where the bring-back took it"][missed] == Status.SUCCESS
    back = first(lanes["Back in reach"], Status.SUCCESS)
    assert back == missed and Status.FAILURE not in lanes["Out of reach"]
    assert [r.kind for r in history] == ["push", "bring back", "push", "push"]
    assert [r.moved for r in history] == [True, False, True, True] and read(explore.MODEL).pushes == 3
    assert abs(history[2].object_xy[1] - 0.08) < 0.03  # pushed from where the bring-back left it
    assert any(r.startswith("bring back 2 took the object out of its features' sight") for r in read(explore.RECOVERIES))
