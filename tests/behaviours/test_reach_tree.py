"""The ``reach`` tree, built by the real factory, ticked against fake ports tick by tick.

The fake arm is a unit point-mass per joint (no gravity) whose first three joints move the hand
along y, x and z: the controller, observer, stiffness switch and regeneration run for real at
1 kHz between ticks. A synthetic grasp library (left and right primitives, min-jerk paths with a
side bulge in the y joint) stands in for the coached one. Perception is real, on the fake
stereo pair's textured patch.
"""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from app.params import Params
from behaviours import reach as reach_module
from behaviours.ports import ArmSide
from behaviours.reach_params import GraspCoachParams, ReachParams
from behaviours.trees import TaskContext, create_tree
from skills.control.dynamics import JointState
from skills.control.gaze import GazeParams
from skills.control.stiffness import StiffnessMode, StiffnessParams
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, GPParams, TrajectoryDatabase
from skills.motion.minimum_jerk import minimum_jerk
from skills.vision.segmentation import TableRegion
from tests.fakes import FakeRecorder, FakeRobot, TexturedPatch

S, F, R, I = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID
TABLE = TableRegion((0.62, 0.0, 0.72), (0.6, 1.0))
OBJECT = np.array([0.62, 0.0, 0.80])
HAND_HOME = np.array([0.42, -0.30, 0.98])
CONTROL_HZ = 1000.0


def hand_of(q: np.ndarray) -> np.ndarray:
    return HAND_HOME + np.array([q[1], q[0], q[2]])


def joints_for(hand: np.ndarray) -> np.ndarray:
    d = hand - HAND_HOME
    return np.array([d[1], d[0], d[2], 0.0, 0.0, 0.0, 0.0])


class PointMassDynamics:
    n_joints = 7

    def inverse_dynamics(self, q, qd, qdd):
        return 0.5 * np.asarray(qdd, dtype=float)

    def mass_matrix(self, q):
        return 0.5 * np.eye(7)


class FakeArm:
    side = ArmSide.RIGHT
    joint_names = tuple(f"j{i}" for i in range(7))

    def __init__(self) -> None:
        self.dynamics = PointMassDynamics()
        self.q = np.zeros(7)
        self.qd = np.zeros(7)
        self.controller = None
        self.push = np.zeros(7)  # the perturbation: external joint torque, N m
        self.load_n = 0.0  # extra weight on the wrist when an object is held
        self.gripper: list[float] = []

    def joint_state(self) -> JointState:
        return JointState(self.q.copy(), self.qd.copy(), np.zeros(7))

    def set_controller(self, controller) -> None:
        self.controller = controller

    def hand2base(self) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, 3] = hand_of(self.q)
        return pose

    def wrist_wrench(self) -> np.ndarray:
        return np.array([0.0, 0.0, 5.0 + self.load_n, 0.0, 0.0, 0.0])

    def set_gripper(self, opening_m: float) -> None:
        self.gripper.append(opening_m)

    def step(self, dt: float) -> None:
        if self.controller is None:
            return
        tau = self.controller.step(self.joint_state(), dt)
        self.qd = self.qd + (tau + self.push) / 0.5 * dt
        self.q = self.q + self.qd * dt


class ReachRobot(FakeRobot):
    def __init__(self, patches) -> None:
        super().__init__(patches, pan=0.0, tilt=0.55)
        self.arm = FakeArm()
        self.arms = {ArmSide.RIGHT: self.arm}

    def advance(self, dt: float = 1.0 / 30.0) -> None:
        steps = int(round(dt * CONTROL_HZ))
        for _ in range(steps):
            self.arm.step(1.0 / CONTROL_HZ)
            self.clock.t += 1.0 / CONTROL_HZ
        self.head.advance()


def synthetic_library(folder, skill: str) -> None:
    """Left and right primitives over a 3 x 3 grid of object positions; the goal puts the hand 5 cm above the query."""
    t = np.linspace(0.0, 1.0, 101)
    for side, bulge in (("left", 0.12), ("right", -0.04)):
        queries, dmps = [], []
        for x in (0.56, 0.62, 0.68):
            for y in (-0.06, 0.0, 0.06):
                query = np.array([x, y, OBJECT[2]])
                goal = joints_for(query + np.array([0.0, 0.0, 0.05]))
                y_path, _, _ = minimum_jerk(np.zeros(7), goal, t, 1.0)
                s = t / t[-1]
                y_path[:, 0] += bulge * 64 * s**3 * (1 - s) ** 3
                dmps.append(fit_dmp(t, y_path))
                queries.append(query)
        model = MPG(TrajectoryDatabase.from_dmps(np.array(queries), dmps), GPParams(n_restarts=0))
        model.save(folder / f"{skill}_{side}" / "mpg.npz")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    folder = tmp_path_factory.mktemp("store")
    synthetic_library(folder, "fake")
    return folder


def build(robot, store, **reach):
    # The synthetic library was not coached from any view: the coaching view need only be as centred as any gaze.
    params = Params(reach=ReachParams(skill="fake", store_dir=str(store), **reach),
                    stiffness=StiffnessParams(threshold_nm=0.8, release_nm=0.4, quiet_s=0.1, min_low_s=0.2),
                    grasp_coach=GraspCoachParams(view_tolerance_deg=GazeParams().tolerance_deg))
    root = create_tree("reach", TaskContext(params=params, table=TABLE))
    recorder = FakeRecorder()
    py_trees.trees.setup(root, robot=robot, recorder=recorder)
    return root, recorder, params


def read(key: str):
    client = py_trees.blackboard.Client(name="test reader")
    client.register_key(key, access=Access.READ)
    return client.get(key) if client.exists(key) else None


def node(root, name):
    return next(n for n in root.iterate() if n.name == name)


def tick(root, robot):
    root.tick_once()
    robot.advance()
    return root.status


def tick_until(root, robot, predicate, limit=400):
    for _ in range(limit):
        tick(root, robot)
        if predicate():
            return
    raise AssertionError("condition not reached")


def start_reaching(root, robot):
    reach = node(root, "Reach")
    tick_until(root, robot, lambda: reach.status == R, limit=120)
    return reach


def test_tree_builds_and_prints_without_ports():
    root = create_tree("reach", TaskContext())
    assert [c.name for c in root.children] == ["Find object", "Look from the coaching view", "Load grasp library", "Grasp (retry once)", "Return home",
                                                "Check hold at home"]
    text = py_trees.display.unicode_tree(root)
    for name in ("Torque monitor", "Track object", "Reach", "Close gripper", "Lift", "Check hold"):
        assert name in text


def test_missing_library_fails_with_the_command_that_makes_it(tmp_path):
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, _ = build(robot, tmp_path)
    tick_until(root, robot, lambda: root.status == F, limit=150)
    loader = node(root, "Load grasp library")
    assert loader.status == F and "xperience coach grasp" in loader.feedback_message


def test_push_turns_stiffness_low_regenerates_at_the_period_switches_side_and_recovers(store):
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, recorder, params = build(robot, store)
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    assert controller.side == "right" and controller.mode is StiffnessMode.HIGH
    for _ in range(6):
        assert tick(root, robot) == R
    assert not controller.log.regen_times_s, "no regeneration without a perturbation"

    # A person pushes the hand towards +y (the y joint) across the object.
    robot.arm.push = np.array([3.0, 0, 0, 0, 0, 0, 0])
    tick(root, robot)
    assert controller.mode is StiffnessMode.LOW
    onset = controller.log.switch_times_s[0][0]
    assert controller.log.switch_times_s[0][1] == "low"
    for _ in range(8):
        tick(root, robot)
        assert controller.mode is StiffnessMode.LOW
    regens = np.array(controller.log.regen_times_s)
    assert regens[0] - onset < 1e-9, "the first regeneration comes with the switch"
    assert np.allclose(np.diff(regens), params.reach.regen_period_s, atol=1.5e-3)
    assert node(root, "Torque monitor").status == R
    # The push carried the hand past the object's centre: the left primitive took over.
    tick_until(root, robot, lambda: hand_of(robot.arm.q)[1] > OBJECT[1] + 0.03, limit=60)
    tick(root, robot)
    assert controller.side == "left"
    assert [side for _, side in controller.log.sides] == ["right", "left"]

    # The person lets go: quiet for quiet_s, then high stiffness again, regenerations stop.
    robot.arm.push = np.zeros(7)
    robot.arm.qd[:] = 0.0
    tick_until(root, robot, lambda: controller.mode is StiffnessMode.HIGH, limit=30)
    assert controller.log.switch_times_s[-1][1] == "high"
    count = len(controller.log.regen_times_s)
    for _ in range(5):
        tick(root, robot)
    assert len(controller.log.regen_times_s) == count
    assert reach.status in (R, S)
    assert ("log_scalar", ("reach/stiffness_low", 1.0)) in recorder.calls


def test_a_moved_object_requeries_the_goal(store):
    patch = TexturedPatch(OBJECT.copy(), seed=1)
    robot = ReachRobot([patch])
    root, _, _ = build(robot, store)
    start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    goal_before = controller.dmp.goal.copy()
    requeries = controller.log.requeries
    patch.centre_base = OBJECT + np.array([0.0, 0.04, 0.0])  # someone slides it 4 cm to the left
    for _ in range(8):
        tick(root, robot)
    assert controller.log.requeries > requeries
    assert read(reach_module.OBJECT)[1] > OBJECT[1] + 0.025
    assert controller.dmp.goal[0] - goal_before[0] > 0.015, "the y joint's goal followed the object"


def test_a_failed_grasp_is_retried_once_then_fails_with_the_reason(store):
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, _ = build(robot, store, reach_timeout_s=6.0, lift_s=0.3, settle_s=0.1, close_s=0.2, return_s=0.5)
    retry = node(root, "Grasp (retry once)")
    check = node(root, "Check hold")
    tick_until(root, robot, lambda: "retrying" in retry.feedback_message, limit=400)  # nothing to hold: no load on the wrist
    assert root.status == R and retry.status == R and "not held" in retry.feedback_message
    assert check.status == I, "the attempt was reset for the retry"
    assert robot.arm.gripper[-1] == 0.0
    tick_until(root, robot, lambda: root.status != R, limit=400)
    assert root.status == F and retry.status == F
    assert "grasp failed 2 times" in retry.feedback_message and "not held" in retry.feedback_message
    assert read(reach_module.RECORD).attempts == 2


def test_a_reach_that_stops_short_backs_off_along_its_own_path_before_the_retry(store):
    """The hand jams against the object short of its goal: the retry's back-off retraces the reach to the posture it passed
    ``retreat_m`` before (free space), not the lift's joint-space sweep towards home (which dragged the object over)."""
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, params = build(robot, store, reach_timeout_s=1.5)
    reach, prepare = start_reaching(root, robot), node(root, "Prepare")
    tick_until(root, robot, lambda: np.linalg.norm(hand_of(robot.arm.q) - hand_of(np.zeros(7))) > 0.15, limit=60)
    robot.arm.qd = np.zeros(7)
    stepper = robot.arm.step
    robot.arm.step = lambda dt: None  # jammed: the hand moves no further
    stuck = robot.arm.q.copy()
    tick_until(root, robot, lambda: reach.status == F or prepare.status == R, limit=80)
    record = read(reach_module.RECORD)
    assert record.attempts == 2 and record.reach_path, "the reach stopped short: its path is kept for the back-off"
    goal = read(reach_module.CONTROLLER)._reference.goal
    backed = np.linalg.norm(hand_of(goal) - hand_of(stuck))
    assert params.reach.retreat_m <= backed < params.reach.retreat_m + 0.03, f"backed off {1e3 * backed:.0f} mm"
    assert any(np.allclose(goal, q) for _, q in record.reach_path), "a posture the reach passed"
    lift_way = stuck + params.reach.lift_fraction * (read(reach_module.HOME) - stuck)
    assert not np.allclose(goal, lift_way)
    robot.arm.step = stepper
    tick_until(root, robot, lambda: reach.status == R, limit=200)
    assert not record.reach_path or np.linalg.norm(record.reach_path[0][0] - hand_of(np.zeros(7))) < 0.01, "the retry's own path"


def test_a_grasp_that_holds_lifts_and_returns_home(store):
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, _ = build(robot, store, lift_s=0.3, settle_s=0.1, close_s=0.2, return_s=0.5)
    close = node(root, "Close gripper")
    tick_until(root, robot, lambda: close.status == R, limit=400)
    robot.arm.load_n = 3.0  # the fingers closed on the object: its weight is on the wrist
    tick_until(root, robot, lambda: root.status != R, limit=200)
    assert root.status == S and node(root, "Check hold at home").status == S
    assert read(reach_module.RECORD).grasped
    assert np.allclose(robot.arm.q, 0.0, atol=0.01)


def test_an_object_dropped_on_the_way_home_fails_the_task_not_succeeds(store):
    """The hold check passes after the lift, then the object slips out while the arm carries it home: FAILURE, never SUCCESS."""
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, _ = build(robot, store, lift_s=0.3, settle_s=0.1, close_s=0.2, return_s=0.5)
    close, home, final = node(root, "Close gripper"), node(root, "Return home"), node(root, "Check hold at home")
    tick_until(root, robot, lambda: close.status == R, limit=400)
    robot.arm.load_n = 3.0
    tick_until(root, robot, lambda: home.status == R, limit=200)
    assert node(root, "Check hold").status == S and read(reach_module.RECORD).grasped
    robot.arm.load_n = 0.0  # it slipped out of the fingers on the way
    statuses = []
    while root.status == R and len(statuses) < 100:
        statuses.append(tick(root, robot))
        assert final.status in (I, F) or statuses[-1] == R
    assert statuses[-1] == F and final.status == F and home.status == S
    assert statuses[:-1] == [R] * (len(statuses) - 1), "running until home, then the drop is noticed in one tick"
    assert "dropped on the way home" in final.feedback_message
    record = read(reach_module.RECORD)
    assert not record.grasped and "dropped" in record.failure
    assert read(reach_module.RECORD).attempts == 1, "the task fails: no retry outside the grasp"


def test_an_object_that_falls_over_while_reaching_fails_the_task_without_a_retry(store):
    """The object's estimate sinks (it fell on its side): the attempt fails in that tick, with that reason, and is not retried."""
    patch = TexturedPatch(OBJECT.copy(), seed=1)
    robot = ReachRobot([patch])
    # the fake patch's lower part sinks below the table's plane and is cut off: its estimate sinks ~2 of the 5 cm
    root, _, params = build(robot, store, fall_drop_m=0.012)
    start_reaching(root, robot)
    track, retry = node(root, "Track object"), node(root, "Grasp (retry once)")
    # the tracker's reference and a full window of estimates at the standing height
    tick_until(root, robot, lambda: track.first_height_m is not None, limit=20)
    assert track.status == R
    record = read(reach_module.RECORD)
    assert not record.fell and record.max_drop_m < params.reach.fall_drop_m
    robot.arm.qd = np.zeros(7)
    robot.arm.step = lambda dt: None  # the hand stays on its way (the fake reach would be over before the fall is seen)
    statuses = []
    while root.status == R and len(statuses) < 30:
        # it tips over onto its side: 1 cm lower each frame, down to 5 cm
        patch.centre_base = OBJECT + np.array([0.0, 0.0, -0.01 * min(len(statuses) + 1, 5)])
        statuses.append(tick(root, robot))
        if statuses[-1] == R:
            assert track.status == R and not record.fell
    assert statuses[-1] == F and track.status in (F, I) and retry.status == F
    assert record.fell and "fell over" in record.failure and "fell over" in retry.feedback_message
    assert record.attempts == 1, "a fallen object is not retried"
    assert record.max_drop_m > params.reach.fall_drop_m


def test_the_hard_torque_limit_stops_the_arm_compliant_and_fails_with_that_reason(store):
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, params = build(robot, store)
    start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    robot.arm.push = np.array([0, 0, 60.0, 0, 0, 0, 0])
    tick_until(root, robot, lambda: root.status != R, limit=10)
    assert root.status == F
    assert controller.stopped and controller.mode is StiffnessMode.LOW
    monitor = node(root, "Torque monitor")
    assert monitor.status == F and "hard torque limit" in monitor.feedback_message
    assert "hard torque limit" in node(root, "Grasp (retry once)").feedback_message
    assert read(reach_module.RECORD).attempts == 1, "a safety stop is never retried"


@pytest.mark.parametrize("clearance_m", [None, 0.04])
def test_an_object_sliding_beside_the_hand_is_tracked_with_the_reach_own_hand_filter(store, clearance_m):
    """The cause of a stale goal in ``bench reach`` (episode 5): with the hand 5 cm in front of the object every stereo point
    of it lies within the segmentation's 12 cm hand clearance, so the tracker sees nothing and a slide goes unnoticed;
    ``track_hand_clearance_m`` (4 cm here) keeps the object's points and the estimate follows."""
    patch = TexturedPatch(OBJECT.copy(), seed=1)
    robot = ReachRobot([patch])
    root, _, _ = build(robot, store, track_hand_clearance_m=clearance_m)
    start_reaching(root, robot)
    for _ in range(6):
        tick(root, robot)
    robot.arm.q = joints_for(OBJECT + np.array([-0.05, 0.0, 0.0]))  # a person holds the hand still in front of the object
    robot.arm.qd = np.zeros(7)
    robot.arm.step = lambda dt: None
    before = read(reach_module.OBJECT).copy()
    patch.centre_base = OBJECT + np.array([0.0, 0.04, 0.0])  # someone slides it 4 cm to the left
    for _ in range(10):
        assert tick(root, robot) == R
    moved = read(reach_module.OBJECT)[1] - before[1]
    if clearance_m is None:
        assert abs(moved) < 0.005, "the old filter: the object behind the hand's 12 cm sphere is not seen"
        assert node(root, "Track object").feedback_message.startswith("object not seen")
    else:
        assert moved > 0.025, f"the estimate followed the slide by {1e3 * moved:.0f} mm only"


def _to_the_retry(root, robot):
    """Tick until the first attempt failed its hold (nothing on the wrist) and the retry's relocation began."""
    relocate = node(root, "Relocate on a retry")
    tick_until(root, robot, lambda: read(reach_module.RECORD) is not None and read(reach_module.RECORD).attempts == 2
               and relocate.status == R, limit=600)
    return relocate


def test_a_retry_relocates_an_object_carried_off_and_reaches_for_where_it_lies(store):
    """The object was carried 3 cm while the first attempt reached: the retry finds it again, frame by frame, before reaching."""
    patch = TexturedPatch(OBJECT.copy(), seed=1)
    robot = ReachRobot([patch])
    root, _, params = build(robot, store, relocate_on_retry=True, reach_timeout_s=6.0, lift_s=0.3, settle_s=0.1, close_s=0.2, return_s=0.5)
    relocate = node(root, "Relocate on a retry")
    reach = start_reaching(root, robot)
    assert relocate.status == S and "first attempt" in relocate.feedback_message  # a first attempt has the look's estimate
    carried = OBJECT + np.array([0.0, 0.03, 0.0])
    looked = np.array(read(reach_module.POSITION), dtype=float)  # the look's estimate: the same kind (a sighting's median)
    tick_until(root, robot, lambda: node(root, "Lift").status == R, limit=400)
    patch.centre_base = carried  # moved while out of the tracker's sight (the hand over it)
    _to_the_retry(root, robot)
    frames = params.look.estimate_frames
    statuses = [relocate.status]
    while relocate.status == R:
        tick(root, robot)
        statuses.append(relocate.status)
        assert reach.status in (I, R)
        if relocate.status == R:
            assert reach.status == I, "no reach before the object was found again"
    assert statuses == [R] * (frames - 1) + [S], statuses  # one frame per tick, the first in the tick that began it
    estimate = read(reach_module.POSITION)  # the relocated estimate (the tracker, begun in the same tick, refines /reach/object_position)
    # the fake stereo's sighting medians scatter by a few mm
    moved = estimate[:2] - looked[:2]
    assert np.allclose(moved, (carried - OBJECT)[:2], atol=0.008), moved
    assert "found again" in relocate.feedback_message
    assert reach.status == R, "the new reach began in the tick the object was found"
    tick(root, robot)
    assert reach.status == R and not read(reach_module.RECORD).fell


def test_a_retry_that_finds_the_object_fallen_fails_as_fell_over_without_reaching(store):
    patch = TexturedPatch(OBJECT.copy(), seed=1)
    robot = ReachRobot([patch])
    root, _, params = build(robot, store, relocate_on_retry=True, fall_drop_m=0.012, reach_timeout_s=6.0, lift_s=0.3, settle_s=0.1, close_s=0.2,
                            return_s=0.5)
    tick_until(root, robot, lambda: node(root, "Lift").status == R, limit=400)
    record = read(reach_module.RECORD)
    assert record.first_height_m is not None and not record.fell
    patch.centre_base = OBJECT + np.array([0.0, 0.04, -0.05])  # knocked over: its visible part sinks below the table's plane
    relocate = _to_the_retry(root, robot)
    reach = node(root, "Reach")
    statuses = []
    while root.status == R and len(statuses) < 20:
        statuses.append(tick(root, robot))
        assert reach.status == I
    assert statuses[-1] == F and relocate.status in (F, I)
    assert record.fell and "fell over: found again" in record.failure and record.attempts == 2
    assert "fell over" in node(root, "Grasp (retry once)").feedback_message


def test_a_retry_that_cannot_find_the_object_fails_instead_of_closing_on_its_old_place(store):
    patch = TexturedPatch(OBJECT.copy(), seed=1)
    robot = ReachRobot([patch])
    root, _, params = build(robot, store, relocate_on_retry=True, reach_timeout_s=6.0, lift_s=0.3, settle_s=0.1, close_s=0.2, return_s=0.5)
    tick_until(root, robot, lambda: node(root, "Lift").status == R, limit=400)
    patch.centre_base = OBJECT + np.array([0.0, 2.0 * params.reach.relocate_radius_m, 0.0])  # gone beyond the radius
    relocate = _to_the_retry(root, robot)
    statuses = []
    while root.status == R and len(statuses) < 3 * params.gaze.lost_ticks:
        statuses.append(tick(root, robot))
    assert statuses == [R] * (params.gaze.lost_ticks - 2) + [F], statuses  # the first miss in the tick that began it
    record = read(reach_module.RECORD)
    assert "not found again" in record.failure and not record.fell and node(root, "Reach").status == I


def test_without_relocation_a_retry_reaches_for_the_last_estimate(store):
    patch = TexturedPatch(OBJECT.copy(), seed=1)
    robot = ReachRobot([patch])
    root, _, _ = build(robot, store, relocate_on_retry=False, reach_timeout_s=6.0, lift_s=0.3, settle_s=0.1, close_s=0.2,
                       return_s=0.5)
    start_reaching(root, robot)
    looked = np.array(read(reach_module.POSITION), dtype=float)
    tick_until(root, robot, lambda: node(root, "Lift").status == R, limit=400)
    patch.centre_base = OBJECT + np.array([0.0, 0.03, 0.0])
    relocate = node(root, "Relocate on a retry")
    tick_until(root, robot, lambda: read(reach_module.RECORD).attempts == 2 and relocate.status == S, limit=600)
    assert "first attempt" in relocate.feedback_message and node(root, "Reach").status == R, "succeeded at once: the reach began"
    assert np.allclose(read(reach_module.POSITION), looked), "nothing relocated the object"


@pytest.mark.parametrize("centre, expected", [("both", "left"), ("current", "right")])
def test_the_side_choice_measures_the_hand_against_both_primitives_grasp_points(store, centre, expected, monkeypatch):
    """The running (right) primitive's grasp point lies 8 mm left of the other's (bench reach ep 33 of seed 5: 9 mm). A hand
    margin + 2 mm past their mean switches with 'both'; against the running primitive's point alone it is 2 mm short of the
    margin and stays right."""
    bias_m = 0.008
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, params = build(robot, store, side_centre=centre)
    reach = start_reaching(root, robot)
    library = read(reach_module.LIBRARY)
    left_y = float(read(reach_module.OBJECT)[1])
    points = {"left": left_y, "right": left_y + bias_m}
    for side, primitive in library.items():
        monkeypatch.setattr(primitive, "grasp_point", lambda sources, y=points[side]: np.array([OBJECT[0], y, OBJECT[2]]))
    reach._object_y_cache = None
    line = float(np.mean(list(points.values()))) if centre == "both" else points["right"]
    assert reach._object_y(library, reach.sources(), "right") == pytest.approx(line)
    margin = params.reach.side_margin_m
    hand = np.array([OBJECT[0], left_y + bias_m / 2 + margin + 0.002, hand_of(robot.arm.q)[2]])
    robot.arm.q = joints_for(hand)
    assert reach.controller.side == "right"
    _, side = reach.plan(robot.arm.q)
    assert side == expected


@pytest.mark.parametrize("hysteresis, expected", [(False, "left"), (True, "right")])
def test_the_side_committed_as_the_arm_stiffens_takes_no_hysteresis(store, hysteresis, expected):
    """A hand 4 mm past the centre line (inside side_margin_m): the compliant spell's regenerations keep the running side; the
    regeneration as the arm stiffens (the controller's ``committing``) takes the side the hand is on, unless the flag says not."""
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, params = build(robot, store, side_commit_hysteresis=hysteresis)
    reach = start_reaching(root, robot)
    line = reach._object_y(read(reach_module.LIBRARY), reach.sources(), "right")
    assert 0.004 < params.reach.side_margin_m
    robot.arm.q = joints_for(np.array([OBJECT[0], line + 0.004, hand_of(robot.arm.q)[2]]))
    assert reach.controller.side == "right"
    assert reach.plan(robot.arm.q)[1] == "right", "a compliant regeneration inside the margin keeps its side"
    reach.controller.committing = True
    try:
        assert reach.plan(robot.arm.q)[1] == expected
    finally:
        reach.controller.committing = False
