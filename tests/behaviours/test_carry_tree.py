"""The ``carry`` and ``guide`` trees, built by the real factories, ticked against fake ports tick by tick.

The fake mobile robot integrates the commanded base velocity, places its hands with the mobile
URDF's kinematics and reads back, in each wrist, the hand's weight plus whatever force the test
says the object exerts: no physics, so each threshold can be met exactly.
"""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from app.experience import ExperienceStore
from app.params import Params
from app.sim.urdf_model import MOBILE_URDF, RECOMMENDED_HOME_LEFT, RECOMMENDED_HOME_RIGHT, arm_joint_names
from behaviours import carry
from behaviours.carry import CarryParams
from behaviours.ports import ArmSide
from behaviours.trees import TaskContext, create_tree
from skills.control.dynamics import JointState
from skills.motion.kinematics import UrdfKinematics
from skills.motion.partner_model import STARTUP_BINS, PartnerModel, features
from skills.motion.prediction import PredictionParams
from tests.fakes import FakeCarryReports, FakeClock, FakeRecorder

S, F, R, I = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID
TICK_S = 0.02
HAND_WEIGHT_N = 5.0
KINEMATICS = UrdfKinematics(MOBILE_URDF)


class FakeDynamics:
    n_joints = 7

    def inverse_dynamics(self, q, qd, qdd):
        return np.zeros(7)


class FakeBase(FakeCarryReports):
    """Integrates the commanded velocity (base frame) into an odometry pose."""

    def __init__(self, robot: "FakeMobileRobot") -> None:
        super().__init__()
        self.robot = robot
        self.pose_ = np.zeros(3)
        self.command = np.zeros(3)
        self.waist_ = 0.0
        self.stops = 0

    def pose(self):
        return self.pose_.copy()

    def velocity(self):
        return self.command.copy()

    def set_velocity(self, vx, vy, wz):
        self.command = np.array([vx, vy, wz], dtype=float)

    def stop(self):
        self.command = np.zeros(3)
        self.stops += 1

    def waist(self):
        return self.waist_

    def set_waist(self, angle):
        self.waist_ = float(angle)

    def joint_positions(self):
        positions = {"base_x": self.pose_[0], "base_y": self.pose_[1], "base_yaw": self.pose_[2], "torso_yaw": self.waist_}
        for side, arm in self.robot.arms.items():
            positions.update(zip(arm.joint_names, arm.q))
        return positions

    @property
    def kinematics(self):
        return KINEMATICS

    def advance(self, dt):
        c, s = np.cos(self.pose_[2]), np.sin(self.pose_[2])
        vx, vy, wz = self.command
        self.pose_ += dt * np.array([c * vx - s * vy, s * vx + c * vy, wz])


class FakeArm:
    def __init__(self, side: ArmSide, robot: "FakeMobileRobot") -> None:
        self.side = side
        self.robot = robot
        self.joint_names = arm_joint_names(side.value)
        self.q = np.array(RECOMMENDED_HOME_LEFT if side is ArmSide.LEFT else RECOMMENDED_HOME_RIGHT)
        self.dynamics = FakeDynamics()
        self.controllers = []
        self.object_force = np.zeros(3)  # what the object exerts on this hand, odometry frame

    def joint_state(self):
        return JointState(self.q.copy(), np.zeros(7), np.zeros(7))

    def set_controller(self, controller):
        self.controllers.append(controller)

    def hand2base(self):
        return KINEMATICS.link_pose(f"{self.side.value}_palm", self.robot.base.joint_positions())

    def wrist_wrench(self):
        rotation = self.hand2base()[:3, :3]
        force = rotation.T @ (np.array([0.0, 0.0, HAND_WEIGHT_N]) - self.object_force)
        return np.concatenate([force, np.zeros(3)])


class FakeMobileRobot:
    def __init__(self) -> None:
        self.clock = FakeClock()
        self.arms = {side: FakeArm(side, self) for side in ArmSide}
        self.base = FakeBase(self)

    def pull(self, fx: float, fy: float = 0.0) -> None:
        """The object pulls the robot with (fx, fy) N in the base frame, shared by the hands."""
        c, s = np.cos(self.base.pose_[2]), np.sin(self.base.pose_[2])
        force = np.array([c * fx - s * fy, s * fx + c * fy, 0.0]) / 2
        for arm in self.arms.values():
            arm.object_force = force

    def advance(self, dt: float = TICK_S) -> None:
        self.base.advance(dt)
        self.clock.t += dt


def read(key: str):
    client = py_trees.blackboard.Client(name="test reader")
    client.register_key(key, access=Access.READ)
    return client.get(key) if client.exists(key) else None


def build(params: Params = Params(), predictive: bool = True, prior: PartnerModel | None = None):
    root = create_tree("carry", TaskContext(params=params, carry_predictive=predictive, partner_prior=prior))
    robot, recorder = FakeMobileRobot(), FakeRecorder()
    py_trees.trees.setup(root, robot=robot, recorder=recorder)
    return root, robot, recorder


def nodes(root):
    """Statuses: root, tare, together, interaction, force check, role, lead, prediction holds, move ahead, follow, at rest."""
    tare, together = root.children
    interaction, rest = together.children
    _, limit, role = interaction.children
    lead, follow = role.children
    holds, ahead = lead.children
    return [n.status for n in (root, tare, together, interaction, limit, role, lead, holds, ahead, follow, rest)]


def tick(root, robot):
    root.tick_once()
    robot.advance()
    return nodes(root)


def tare(root, robot):
    """Tick through the tare; returns the statuses of the tick that ended it."""
    status = tick(root, robot)
    while status[1] == R:
        status = tick(root, robot)
    return status


def test_carry_tree_builds_and_prints_without_ports():
    root = create_tree("carry", TaskContext())
    text = py_trees.display.unicode_tree(root)
    for name in ("Tare wrist sensors", "Sense interaction", "Force within limit?", "Prediction holds?", "Move ahead", "Follow",
                 "Partner at rest?"):
        assert name in text


def test_tare_stands_still_then_follows_with_no_prediction_yet():
    root, robot, recorder = build()
    assert tick(root, robot)[:3] == [R, R, I]
    assert robot.base.stops == 1 and read(carry.ROLE) == "idle"
    status = tare(root, robot)
    # The tick the tare ends, the carrying starts: no prediction is trusted, so the robot follows.
    assert status == [R, S, R, R, S, R, F, F, I, R, R]
    assert read(carry.ROLE) == "follower"
    tared = read(carry.TARE)
    assert np.allclose(tared["left"][:3], robot.arms[ArmSide.LEFT].wrist_wrench()[:3])
    # Tared: the hands' weight is no interaction.
    assert read(carry.FORCE) < 1e-9
    assert all(len(arm.controllers) == 1 for arm in robot.arms.values())  # the arms' compliant hold


def ramp(root, robot, start: float, end: float, ticks: int) -> list:
    """Change the pull linearly from ``start`` to ``end`` N over ``ticks`` ticks (a person's pull changes smoothly)."""
    return [(robot.pull(start + (end - start) * (k + 1) / ticks), tick(root, robot))[1] for k in range(ticks)]


def test_a_steady_pull_is_followed_then_led_and_an_opposing_force_returns_to_following():
    p = Params(prediction=PredictionParams(max_residual_m=0.05))
    root, robot, recorder = build(p)
    tare(root, robot)
    robot.pull(30.0)
    statuses = [tick(root, robot)]
    while statuses[-1][8] != R and len(statuses) < 200:
        statuses.append(tick(root, robot))
    # Following first, at the admittance's speed f / D; then the prediction (fitted to the partner's
    # intent) is trusted for confident_s and the robot leads.
    led_at = len(statuses) - 1
    assert all(s[9] == R for s in statuses[:led_at])
    assert statuses[led_at] == [R, S, R, R, S, R, R, S, R, I, R]
    assert read(carry.ROLE) == "leader"
    switches = read(carry.SWITCHES)
    assert [s[1:3] for s in switches] == [("idle", "follower"), ("follower", "leader")]
    follower_speed = 30.0 / p.admittance.damping_ns_m
    assert robot.base.command[0] > 0.9 * follower_speed
    # Leading, the robot moves ahead of the force: faster than the pull alone would move it ...
    for _ in range(20):
        assert tick(root, robot)[8] == R
    assert robot.base.command[0] > 1.5 * follower_speed
    # ... and keeps the predicted speed when the pull goes (a follower would stop within a second).
    statuses = ramp(root, robot, 30.0, 0.0, 25) + [tick(root, robot) for _ in range(25)]
    assert all(s[8] == R for s in statuses)
    assert robot.base.command[0] > 1.5 * follower_speed
    # A force opposing the prediction by less than the threshold is tolerated ...
    below = -(p.carry.oppose_force_n - 3.0)
    statuses = ramp(root, robot, 0.0, below, 10) + [tick(root, robot) for _ in range(20)]
    assert all(s[8] == R for s in statuses)
    # ... beyond it, for oppose_s, the robot falls back to following and stays a follower for follow_hold_s.
    statuses = ramp(root, robot, below, -(p.carry.oppose_force_n + 8.0), 3) + [tick(root, robot) for _ in range(6)]
    fell = next(i for i, s in enumerate(statuses) if s[9] == R)
    assert statuses[fell] == [R, S, R, R, S, R, F, F, I, R, R]
    assert read(carry.ROLE) == "follower"
    last = read(carry.SWITCHES)[-1]
    assert last[1:3] == ("leader", "follower") and "opposes" in last[3]
    robot.pull(0.0)
    held = 0
    while tick(root, robot)[9] == R and held < 500:
        held += 1
    assert held * TICK_S >= p.carry.follow_hold_s - 2 * TICK_S
    assert read(carry.LEAD_S) > 0
    assert any(call[0] == "log_text" and "-> leader" in call[1][1] for call in recorder.calls)


def test_follower_mode_never_leads():
    root, robot, _ = build(predictive=False)
    tare(root, robot)
    robot.pull(30.0)
    statuses = [tick(root, robot) for _ in range(150)]
    assert all(s[8] == I and s[9] == R and s[7] == F for s in statuses)
    assert root.children[1].children[0].children[2].children[0].children[0].feedback_message == "follower mode"
    assert read(carry.LEAD_S) == 0.0
    assert robot.base.command[0] == pytest.approx((30.0 - Params().admittance.deadband_n) / Params().admittance.damping_ns_m, rel=0.02)


def test_a_force_beyond_the_limit_stops_the_base_and_fails_the_task():
    p = Params(carry=CarryParams(safety_force_n=100.0))
    root, robot, recorder = build(p)
    tare(root, robot)
    robot.pull(40.0)
    for _ in range(20):
        assert tick(root, robot)[0] == R
    assert robot.base.command[0] > 0.3
    robot.pull(95.0)  # within the limit
    assert tick(root, robot)[0] == R
    robot.pull(130.0)
    statuses = [tick(root, robot)]
    while statuses[-1][0] == R and len(statuses) < 10:
        statuses.append(tick(root, robot))
    assert statuses[-1] == [F, S, F, F, F, I, I, I, I, I, I]
    assert np.all(robot.base.command == 0.0)
    assert read(carry.ROLE) == "stopped"
    limit = root.children[1].children[0].children[1]
    assert limit.feedback_message.startswith("safety stop") and "> 100 N" in limit.feedback_message
    assert ("log_text", ("carry/role", recorder.calls[-1][1][1], "WARN")) in recorder.calls


def test_carrying_ends_when_the_partner_stands_after_moving():
    p = Params()
    root, robot, _ = build(p, predictive=False)
    tare(root, robot)
    robot.pull(30.0)
    while robot.base.pose_[0] < p.carry.min_travel_m + 0.1:
        assert tick(root, robot)[0] == R
    robot.pull(0.0)
    ticks = 0
    while tick(root, robot)[0] == R:
        ticks += 1
        assert ticks < 400
    assert nodes(root)[0] == S and read(carry.ROLE) == "idle"
    assert ticks * TICK_S >= p.carry.rest_s
    assert read(carry.TRAVEL) > p.carry.min_travel_m


def test_guiding_moves_the_base_waist_and_arms_from_hand_forces():
    root = create_tree("guide", TaskContext())
    robot = FakeMobileRobot()
    py_trees.trees.setup(root, robot=robot, recorder=FakeRecorder())
    guiding = root.children[0]
    for _ in range(int(Params().carry.tare_s / TICK_S) + 3):
        root.tick_once()
        robot.advance()
    assert root.status == R and "taring" not in guiding.feedback_message
    assert read(carry.GUIDE_TARE) is not None
    # Pull both hands forward: the base drives forward, the arm references move.
    robot.pull(40.0)
    for _ in range(20):
        root.tick_once()
        robot.advance()
    assert root.status == R
    assert robot.base.command[0] > 0.05 and abs(robot.base.command[1]) < 0.02
    moved = [np.abs(arm.controllers[-1]._reference.position - arm.q).max() for arm in robot.arms.values()]
    assert min(moved) > 1e-3
    # Twist: left hand forward, right hand back -> the base yaws (and the waist turns the same way).
    robot.arms[ArmSide.LEFT].object_force = np.array([20.0, 0.0, 0.0])
    robot.arms[ArmSide.RIGHT].object_force = np.array([-20.0, 0.0, 0.0])
    for _ in range(10):
        root.tick_once()
        robot.advance()
    assert robot.base.command[2] < -0.02
    # Let go: after rest_s the task succeeds.
    robot.pull(0.0)
    ticks = 0
    while root.status == R and ticks < 500:
        root.tick_once()
        robot.advance()
        ticks += 1
    assert root.status == S and np.all(robot.base.command == 0.0)
    assert ticks * TICK_S >= Params().whole_body.rest_s
    assert read(carry.GUIDE_S) > 0.5


def test_the_base_port_hears_what_the_robot_believes_as_the_blackboard_holds_it():
    """The simulator draws the robot's belief from Base.report_carry, never from the blackboard: the two must agree."""
    root, robot, _ = build()
    tick(root, robot)
    assert robot.base.believed_role == "idle" and robot.base.believed_wrench is None
    tare(root, robot)
    robot.pull(30.0)
    for _ in range(10):
        tick(root, robot)
        assert robot.base.believed_role == read(carry.ROLE)
        assert np.array_equal(robot.base.believed_wrench, read(carry.WRENCH))
    roles = [role for _, role in robot.base.reports if role is not None]
    assert roles[:2] == ["idle", "follower"]


#: The partner of the stored experience walks at the grip's speed plus its pull over this, N s/m.
PRIOR_PULL_NS_M = 40.0
#: Ticks of the pull compared: fewer than the fit needs to be trusted (min_samples) and confident (confident_s).
LEAD_TICKS = 20


def _experienced_partner(seconds: float, seed: int = 0) -> PartnerModel:
    """A partner model that learned ``seconds`` of a partner walking at v_grip + f / PRIOR_PULL_NS_M (robot frame): the
    fit's error a horizon ahead."""
    rng = np.random.default_rng(seed)
    model = PartnerModel()
    p = PredictionParams()
    for _ in range(int(seconds / TICK_S)):
        phi = rng.normal(0, [0.5, 0.2, 20.0, 10.0, 0.5, 0.2, 0.5, 0.3])  # grip velocity, pull, the fit's velocity and acceleration
        # The fit's error: the grip's lead on the fit plus the pull's share (the whole walk where there is no fit).
        model.learn(phi, phi[:2] - phi[4:6] + phi[2:4] / PRIOR_PULL_NS_M, TICK_S, p.forget_s, p.model_ridge)
    model.runs = 4
    return model


def test_the_carry_tree_starts_from_a_stored_prior_leads_at_the_first_pull_and_keeps_adapting(tmp_path):
    p = Params(prediction=PredictionParams(max_residual_m=0.05))
    # Without a prior: the first tick of a pull has no trusted prediction; the robot follows.
    root, robot, _ = build(p)
    tare(root, robot)
    robot.pull(30.0)
    assert tick(root, robot) == [R, S, R, R, S, R, F, F, I, R, R]
    assert read(carry.PREDICTION) is None and read(carry.ROLE) == "follower"
    # ... and it follows on while the fit earns its trust (samples, then confident_s).
    assert all(tick(root, robot)[9] == R for _ in range(LEAD_TICKS - 1))
    follower_speed = robot.base.command[0]
    root.shutdown()
    py_trees.blackboard.Blackboard.clear()
    # With the prior stored by an earlier run and read back from the experience store.
    store = ExperienceStore(tmp_path)
    store.save_partner_model(_experienced_partner(40.0), {"world": "test"})
    prior, info = store.load_partner_model()
    assert info["revision"] == 1 and info["runs"] == 4
    root, robot, _ = build(p, prior=prior)
    tare(root, robot)
    robot.pull(30.0)
    # The first tick of the pull: the model turns the pull into the partner's walk, trusted at once (its
    # error was measured over the seconds it learned from): the robot leads.
    assert tick(root, robot) == [R, S, R, R, S, R, R, S, R, I, R]
    assert read(carry.ROLE) == "leader"
    prediction = read(carry.PREDICTION)
    wrench = read(carry.WRENCH)
    assert prediction.source == "model" and prediction.trusted
    expected = prior.predict(features(np.zeros(2), wrench[:2]), p.prediction.model_ridge)
    assert prediction.velocity == pytest.approx(expected, abs=1e-9)
    assert prediction.velocity[0] == pytest.approx(wrench[0] / PRIOR_PULL_NS_M, rel=0.02)
    # Leading, the robot speeds up past what the pull alone would move it at (the follower above).
    assert all(tick(root, robot)[8] == R for _ in range(LEAD_TICKS - 1))
    assert robot.base.command[0] > follower_speed + 0.2
    # It goes on leading on the model and learning from this partner (who pulls steadily however fast the robot
    # goes): the model's evidence grows past the prior's and its map moves away from the stored one.
    model = root.session.predictor
    statuses = [tick(root, robot) for _ in range(60)]
    assert all(s[8] == R for s in statuses) and read(carry.PREDICTION).source == "model"
    assert model.model.evidence_s > prior.evidence_s
    assert not np.allclose(model.model.weights(p.prediction.model_ridge), prior.weights(p.prediction.model_ridge), rtol=1e-3)
    assert model.experience().runs == prior.runs + 1
    # The stored prior itself is untouched (the run's model is a copy).
    assert np.array_equal(store.load_partner_model()[0].gram, prior.gram)


def test_a_prior_with_a_startup_habit_leads_the_first_pull_by_the_habitual_acceleration():
    """The stored experience also holds the partner's start-up profile: from the first pull the leader's feedforward
    carries the habitual acceleration (the admittance's M / D ahead) and the speed gained over the horizon, so the
    robot speeds up faster than with the same map and no habit; the tree's statuses are those of leading either way."""
    p = Params(prediction=PredictionParams(max_residual_m=0.05))
    speeds, accelerations = {}, {}
    for habit in (False, True):
        prior = _experienced_partner(40.0)
        if habit:
            prior.learn_startup(np.full(STARTUP_BINS, 0.8))
        root, robot, _ = build(p, prior=prior)
        tare(root, robot)
        robot.pull(10.0)
        statuses = [tick(root, robot) for _ in range(5)]
        assert all(s == [R, S, R, R, S, R, R, S, R, I, R] for s in statuses)  # leading from the first pull
        accelerations[habit] = read(carry.PREDICTION).acceleration
        speeds[habit] = robot.base.command[0]
        root.shutdown()
        py_trees.blackboard.Blackboard.clear()
    assert accelerations[True] == pytest.approx([0.8, 0.0], abs=1e-4)  # along the predicted walk: the pull
    assert np.all(accelerations[False] == 0)
    assert speeds[True] > speeds[False] + 0.05
