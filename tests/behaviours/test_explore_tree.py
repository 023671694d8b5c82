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


class ScriptedPerception:
    """Scenes of the scripted objects; hypotheses in a scripted order (indices of each object's features)."""

    def __init__(self, objects: list[ScriptedObject], order: list[int] | None = None, image: bool = False) -> None:
        self.objects = objects
        self.order = order if order is not None else list(range(len(objects)))
        self.image = image
        self.captures = 0
        self.visible = [True] * len(objects)

    def capture(self) -> explore.Scene:
        self.captures += 1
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
    """Moves one object sideways towards and past the target point; done after ``ticks`` polls."""

    def __init__(self, pushed: ScriptedObject | None, ticks: int = 1, throw_m: float = 0.16) -> None:
        self.pushed, self.ticks, self.throw_m = pushed, ticks, throw_m
        self.started: list[tuple[ArmSide, np.ndarray]] = []
        self.reach = True
        self.on_push = None  # optional hook(k) run as each push starts
        self._polls = 0

    def reachable(self, side, object_xy) -> bool:
        return self.reach

    def start(self, side, object_xy) -> None:
        self.started.append((side, np.array(object_xy)))
        if self.on_push is not None:
            self.on_push(len(self.started))
        if self.pushed is not None:
            self.pushed.move(self.throw_m if side is ArmSide.RIGHT else -self.throw_m)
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


def test_tree_builds_and_prints_without_ports():
    root = create_tree("explore", TaskContext())
    assert [c.name for c in root.children] == ["Look at table centre", "Find hypotheses", "Push until learned"]
    text = py_trees.display.unicode_tree(root)
    for name in ("Gaze at object", "Re-gaze", "Choose arm", "Push", "Capture", "Verify and accumulate", "Snapshot histograms"):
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
    assert "within 0.08 m of the focus point (0.6, 0.2)" in root.tip().feedback_message
    assert push.started == [] and perception.captures == params.look.detect_attempts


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


def test_a_lost_object_is_looked_for_again_then_the_task_fails_with_a_reason():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)

    def take_away(k: int) -> None:
        if k == 2:  # someone takes the object away during the second push
            robot.stereo.patches.clear()
            perception.visible[0] = False

    push.on_push = take_away
    root, robot, _ = build([obj], perception, push, Params(explore=ExploreParams(pushes=5), gaze=QUICK_GAZE.model_copy(update={'lost_ticks': 2})))
    run(root, robot)
    assert root.status == Status.FAILURE
    assert root.tip().name == "Relocate object"
    assert "object lost" in root.tip().feedback_message
    assert any(r.startswith("re-gaze") for r in read(explore.RECOVERIES))
    history = read(explore.HISTORY)
    assert history[0].moved and not history[1].moved


def test_out_of_reach_fails_with_a_reason():
    obj = an_object(-0.08)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj)
    push.reach = False
    root, robot, _ = build([obj], perception, push)
    run(root, robot)
    assert root.status == Status.FAILURE
    assert root.tip().name == "Choose arm" and "out of reach" in root.tip().feedback_message
    assert push.started == []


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
        assert len(exploring) == 7 and all(n.session is session for n in exploring)
        assert session.robot is robot and isinstance(session.perception, explore.StereoExplorePerception)
        assert session.push_skill is None and "xperience coach push_left" in session.push_skill_error
        assert session.vocabulary is None
    assert sessions[0].perception is not sessions[1].perception
