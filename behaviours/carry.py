"""Cooperative carrying (seed §2.2, Fig. 2.3) and whole-body kinesthetic guiding (Fig. 2.2).

Carrying: the robot holds one end of a long object with both hands; the partner holds the other.
The interaction wrench in both wrists gives the partner's intended direction; a planar admittance
maps it to base motion (and, through a series compliance, to the arms). With a model of the
partner's motion (:class:`skills.motion.prediction.PartnerPredictor`, fitted online to the path of
the object's far end, and a partner model learned from experience, started from the prior of
earlier runs when there is one: :mod:`skills.motion.partner_model`) the robot *leads*: it moves at the predicted velocity and the admittance only
corrects; when the force opposes the prediction beyond a threshold it falls back to *following*.

Tree (``create_carry_tree``)::

    Carry                           Sequence (memory)
    ├── Tare wrist sensors          stand still, average both wrists -> /carry/tare
    └── Carry with partner          Parallel (success on one)
        ├── Interaction             Sequence (no memory), every tick
        │   ├── Sense interaction   wrench -> /carry/wrench, partner estimate, prediction
        │   ├── Force within limit? FAILURE = safety stop (base halted)
        │   └── Role                Selector (no memory): leader first
        │       ├── Lead            Sequence: Prediction holds? -> Move ahead
        │       └── Follow
        └── Partner at rest?        SUCCESS once carried and standing for rest_s

Blackboard keys (absolute): ``/carry/tare``, ``/carry/wrench`` ((fx, fy, mz), robot frame),
``/carry/force_n`` (planar magnitude), ``/carry/partner_xy`` (the partner's estimated intended position, odometry frame),
``/carry/prediction``, ``/carry/role`` (``idle``, ``follower``, ``leader``, ``stopped``),
``/carry/role_reason`` (why the role condition answered as it did), ``/carry/switches`` (list of (t, from, to, reason)), ``/carry/lead_s``, ``/carry/carry_s``,
``/carry/travel_m``. Guiding: ``/guide/tare``, ``/guide/hand_force_n``, ``/guide/guided_s``
(all defined in :mod:`behaviours.keys`).

The behaviours schedule and poll; the work is in skills: the admittance and the low-pass
(:mod:`skills.control.admittance`), the grip geometry and the arms' offset map
(:mod:`skills.control.grip`), the partner model (:mod:`skills.motion.prediction`) and the
whole-body guiding controller (:class:`skills.control.whole_body.WholeBodyGuide`). What the robot
believes (wrench, role) is told to the base port (``Base.report_carry``), so the simulator can
draw it beside its ground truth without reading the blackboard.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import py_trees
from py_trees.common import Access, ParallelPolicy, Status
from pydantic import Field

from behaviours.keys import CARRY_CARRY_S as CARRY_S
from behaviours.keys import CARRY_FORCE as FORCE
from behaviours.keys import CARRY_LEAD_S as LEAD_S
from behaviours.keys import CARRY_PARTNER as PARTNER
from behaviours.keys import CARRY_PREDICTION as PREDICTION
from behaviours.keys import CARRY_ROLE as ROLE
from behaviours.keys import CARRY_ROLE_REASON as ROLE_REASON
from behaviours.keys import CARRY_SWITCHES as SWITCHES
from behaviours.keys import CARRY_TARE as TARE
from behaviours.keys import CARRY_TRAVEL as TRAVEL
from behaviours.keys import CARRY_WRENCH as WRENCH
from behaviours.keys import GUIDE_FORCE, GUIDE_S, GUIDE_TARE
from behaviours.ports import ArmSide, Recorder, Robot, require_ports
from skills.config import ParamGroup
from skills.control.admittance import (
    AdmittanceParams,
    LowPass,
    PlanarAdmittance,
    arm_offset,
    interaction_wrench,
    rotation_z,
    trailer_feedforward,
)
from skills.control.computed_torque import ComputedTorqueController, ControlParams
from skills.control.grip import holding_torque, partner_grip_in_hand, partner_grip_xy, partner_intent, planar_hand_pinv
from skills.control.whole_body import MovingSetpoint, WholeBodyGuide, WholeBodyParams, WithFeedforward, point_jacobian
from skills.motion.partner_model import PartnerModel
from skills.motion.prediction import PartnerPredictor, Prediction, PredictionParams


class CarryParams(ParamGroup):
    """Cooperative carrying: taring, leader/follower switching, safety and the end of the task."""

    tare_s: float = Field(1.0, gt=0, description="Standing time at the start over which the wrist sensors are tared, s.")
    oppose_force_n: float = Field(
        12.0, gt=0, description="A planar force against the predicted direction beyond this means the prediction failed, N."
    )
    oppose_s: float = Field(0.06, ge=0, description="How long the force must oppose before the robot falls back to following, s.")
    follow_hold_s: float = Field(1.0, ge=0, description="After a fallback the robot follows at least this long, s.")
    confident_s: float = Field(0.4, ge=0, description="The prediction must be trusted this long before the robot leads, s.")
    safety_force_n: float = Field(
        180.0, gt=0, description="Planar interaction force beyond which the robot stops its base and the task fails, N."
    )
    partner_stiffness_n_m: float = Field(
        350.0, gt=0,
        description="The robot's model of the partner's arm: its hand lags its intent by force / stiffness, so the "
        "intended position is the object's far end plus the pull over this, N/m (ours; the simulated partner's is 400).",
    )
    lead_by_turning: bool = Field(
        True, description="Leading, take the partner's sideways motion by turning (as a trailer), not by side-stepping."
    )
    rest_s: float = Field(3.0, gt=0, description="Standing still this long after carrying ends the task, s.")
    rest_speed_m_s: float = Field(0.03, gt=0, description="Below this base speed the robot stands, m/s.")
    rest_force_n: float = Field(6.0, gt=0, description="Below this planar force the partner pulls no more, N.")
    min_travel_m: float = Field(0.5, ge=0, description="Distance the base must have moved before standing can end the task, m.")

SIDES = (ArmSide.LEFT, ArmSide.RIGHT)
BASE_JOINT_NAMES = ("base_x", "base_y", "base_yaw")
WAIST_JOINT_NAME = "torso_yaw"


def _ports(behaviour: py_trees.behaviour.Behaviour, kwargs: dict[str, Any]) -> tuple[Robot, Recorder]:
    return require_ports(behaviour.name, kwargs, "robot", "recorder")


def _report(robot: Robot | None, **belief: Any) -> None:
    """Tell a mobile robot's base what the carrying behaviours believe (``Base.report_carry``); fixed robots have no base."""
    base = getattr(robot, "base", None)
    if base is not None:
        base.report_carry(**belief)


class CarrySession:
    """What the carrying behaviours share within one run: the filters, the admittance, the predictor.

    Created by the tree factory (no ports); the behaviours fill it in as they run. Everything a
    test or the summary needs to see is also published on the blackboard.
    """

    def __init__(self, admittance: AdmittanceParams, prediction: PredictionParams, control: ControlParams,
                 object_reach_m: float, prior: PartnerModel | None = None) -> None:
        self.admittance_params = admittance
        self.control = control
        self.admittance = PlanarAdmittance(admittance)
        self.predictor = PartnerPredictor(prediction, prior)
        self.filter = LowPass(admittance.filter_hz)
        self.object_reach_m = float(object_reach_m)
        self.robot: Robot | None = None
        self.recorder: Recorder | None = None
        self.tares: dict[ArmSide, np.ndarray] = {}
        self.grip_in_hand: np.ndarray | None = None  # partner's grip in the left hand frame (4,)
        self.grip_xy = np.zeros(2)  # partner's grip now, odometry frame
        self.home: dict[ArmSide, np.ndarray] = {}
        self.setpoints: dict[ArmSide, MovingSetpoint] = {}
        self.arm_pinv: dict[ArmSide, np.ndarray] = {}
        self.wrench = np.zeros(3)
        self.prediction: Prediction | None = None
        self.last_t: float | None = None
        self.last_drive_t: float | None = None
        self.last_pose: np.ndarray | None = None
        self.role = "idle"
        self.blackboard = py_trees.blackboard.Client(name="carry session")
        for key in (ROLE, SWITCHES, LEAD_S, CARRY_S, TRAVEL):
            self.blackboard.register_key(key, access=Access.WRITE)

    def now(self) -> float:
        return self.robot.clock.now_s()

    def set_role(self, role: str, reason: str) -> None:
        """Change the role, logging the switch (text and blackboard)."""
        if role == self.role:
            return
        t = self.now()
        switches = list(self.blackboard.get(SWITCHES)) if self.blackboard.exists(SWITCHES) else []
        switches.append((round(t, 3), self.role, role, reason))
        self.blackboard.set(SWITCHES, switches)
        self.blackboard.set(ROLE, role)
        _report(self.robot, role=role)
        if self.recorder is not None:
            self.recorder.log_text("carry/role", f"{self.role} -> {role} ({reason})",
                                   "WARN" if role == "stopped" else "INFO")
        self.role = role

    def _add(self, key: str, value: float) -> None:
        self.blackboard.set(key, (self.blackboard.get(key) if self.blackboard.exists(key) else 0.0) + value)

    def drive(self, feedforward: np.ndarray, leading: bool) -> np.ndarray:
        """One admittance step with ``feedforward`` (robot frame) -> base velocity and arm offset."""
        t = self.now()
        dt = 0.0 if self.last_drive_t is None else t - self.last_drive_t
        self.last_drive_t = t
        velocity = self.admittance.step(self.wrench, dt, feedforward)
        base = self.robot.base
        base.set_velocity(*velocity)
        self._add(CARRY_S, dt)
        if leading:
            self._add(LEAD_S, dt)
        offset = arm_offset(self.wrench[:2], self.admittance_params)
        for side, setpoint in self.setpoints.items():
            setpoint.move(self.home[side] + self.arm_pinv[side] @ np.array([offset[0], offset[1], 0.0]))
        if self.recorder is not None:
            self.recorder.log_scalar("carry/leading", 1.0 if leading else 0.0)
            self.recorder.log_scalar("carry/command/vx_m_s", float(velocity[0]))
            self.recorder.log_scalar("carry/command/vy_m_s", float(velocity[1]))
            self.recorder.log_scalar("carry/command/yaw_rate_rad_s", float(velocity[2]))
        return velocity


class TareWrists(py_trees.behaviour.Behaviour):
    """Stand still for ``tare_s`` and average both wrist readings: the hand and object weight and the sensor bias.

    Then locate the partner's grip in the left hand's frame (the grasp is rigid: the object points
    along the robot's x, ``object_reach_m`` ahead of the hands), and give each arm a computed-torque
    controller on a reference the admittance may move.
    """

    def __init__(self, name: str, session: CarrySession, carry: CarryParams) -> None:
        super().__init__(name)
        self.session = session
        self.carry = carry
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(TARE, access=Access.WRITE)
        self.blackboard.register_key(ROLE, access=Access.WRITE)
        self._sums: dict[ArmSide, np.ndarray] = {}
        self._count = 0
        self._start = 0.0

    def setup(self, **kwargs: Any) -> None:
        self.session.robot, self.session.recorder = _ports(self, kwargs)

    def initialise(self) -> None:
        self._sums = {side: np.zeros(6) for side in SIDES}
        self._count = 0
        self._start = self.session.now()
        self.blackboard.set(ROLE, "idle")
        _report(self.session.robot, role="idle")

    def update(self) -> Status:
        robot = self.session.robot
        base = getattr(robot, "base", None)
        if base is None or any(side not in robot.arms for side in SIDES):
            self.feedback_message = "carrying needs a mobile base and both arms"
            return Status.FAILURE
        base.stop()
        for side in SIDES:
            self._sums[side] += robot.arms[side].wrist_wrench()
        self._count += 1
        elapsed = self.session.now() - self._start
        if elapsed < self.carry.tare_s:
            self.feedback_message = f"taring {elapsed:.2f}/{self.carry.tare_s} s"
            return Status.RUNNING
        s = self.session
        s.tares = {side: self._sums[side] / self._count for side in SIDES}
        self.blackboard.set(TARE, {side.value: s.tares[side].copy() for side in SIDES})
        hands = {side: robot.arms[side].hand2base() for side in SIDES}
        pose = base.pose()
        s.grip_in_hand = partner_grip_in_hand(hands[ArmSide.LEFT], hands[ArmSide.RIGHT], pose[2], s.object_reach_m)
        positions = dict(base.joint_positions())
        for side in SIDES:
            arm = robot.arms[side]
            q = np.asarray(arm.joint_state().position, dtype=float)
            s.home[side] = q
            _, jacobian = point_jacobian(base.kinematics, positions, f"{side.value}_palm", arm.joint_names)
            s.arm_pinv[side] = planar_hand_pinv(jacobian, pose[2], s.admittance_params.arm_offset_damping_m2)
            s.setpoints[side] = MovingSetpoint(q)
            load = holding_torque(arm.joint_state().effort, arm.dynamics.inverse_dynamics(q, np.zeros_like(q), np.zeros_like(q)))
            arm.set_controller(WithFeedforward(ComputedTorqueController(arm.dynamics, s.setpoints[side], s.control), load))
        s.admittance.reset()
        s.filter.reset()
        s.predictor.reset()
        s.last_pose = pose.copy()
        for key in (LEAD_S, CARRY_S, TRAVEL):
            s.blackboard.set(key, 0.0)
        self.feedback_message = f"tared over {self._count} readings"
        return Status.SUCCESS


class SenseInteraction(py_trees.behaviour.Behaviour):
    """The interaction wrench (robot frame, filtered), the partner's grip position and the prediction."""

    def __init__(self, name: str, session: CarrySession, carry: CarryParams) -> None:
        super().__init__(name)
        self.session = session
        self.carry = carry
        self.blackboard = self.attach_blackboard_client(name)
        for key in (WRENCH, FORCE, PARTNER, PREDICTION, TRAVEL):
            self.blackboard.register_key(key, access=Access.WRITE)
        self.blackboard.register_key(TARE, access=Access.READ)

    def update(self) -> Status:
        s = self.session
        robot = s.robot
        if not s.tares:
            self.feedback_message = "wrist sensors not tared"
            return Status.FAILURE
        base = robot.base
        pose = base.pose()
        hands = [robot.arms[side].hand2base() for side in SIDES]
        raw = interaction_wrench([robot.arms[side].wrist_wrench() for side in SIDES], [s.tares[side] for side in SIDES],
                                 hands, pose)
        t = s.now()
        dt = 0.0 if s.last_t is None else t - s.last_t
        s.last_t = t
        s.wrench = s.filter(raw, dt)
        force = float(np.hypot(s.wrench[0], s.wrench[1]))
        s.grip_xy = partner_grip_xy(hands[0], s.grip_in_hand)
        intent = partner_intent(s.grip_xy, pose[2], s.wrench, self.carry.partner_stiffness_n_m)
        # The grip's velocity as the base moves it (robot frame): the partner model's feature beside the force.
        grip = rotation_z(-pose[2]) @ (s.grip_xy - pose[:2])
        vx, vy, wz = base.velocity()
        s.predictor.add(t, intent, pose[2], np.array([vx - wz * grip[1], vy + wz * grip[0]]), s.wrench[:2])
        s.prediction = s.predictor.predict()
        if s.last_pose is not None:
            travelled = float(np.hypot(*(pose[:2] - s.last_pose[:2])))
            self.blackboard.set(TRAVEL, (self.blackboard.get(TRAVEL) if self.blackboard.exists(TRAVEL) else 0.0) + travelled)
        s.last_pose = pose.copy()
        self.blackboard.set(WRENCH, s.wrench.copy())
        _report(robot, wrench=s.wrench.copy())
        self.blackboard.set(FORCE, force)
        self.blackboard.set(PARTNER, intent.copy())
        self.blackboard.set(PREDICTION, s.prediction)
        if s.recorder is not None:
            s.recorder.log_scalar("carry/wrench/fx_n", float(s.wrench[0]))
            s.recorder.log_scalar("carry/wrench/fy_n", float(s.wrench[1]))
            s.recorder.log_scalar("carry/wrench/mz_nm", float(s.wrench[2]))
            s.recorder.log_scalar("carry/measured_force_n", force)
            if s.prediction is not None:
                s.recorder.log_scalar("carry/predicted_speed_m_s", s.prediction.speed)
                s.recorder.log_scalar("carry/startup_accel_m_s2", float(np.hypot(*s.prediction.acceleration)))
        self.feedback_message = f"{force:.1f} N"
        return Status.SUCCESS


class ForceWithinLimit(py_trees.behaviour.Behaviour):
    """SUCCESS while the planar interaction force is within ``safety_force_n``; else stop the base: FAILURE."""

    def __init__(self, name: str, session: CarrySession, carry: CarryParams) -> None:
        super().__init__(name)
        self.session = session
        self.carry = carry
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(FORCE, access=Access.READ)

    def update(self) -> Status:
        force = self.blackboard.get(FORCE) if self.blackboard.exists(FORCE) else 0.0
        if force > self.carry.safety_force_n:
            self.session.robot.base.stop()
            self.session.admittance.reset()
            self.session.set_role("stopped", f"safety stop: {force:.0f} N > {self.carry.safety_force_n:.0f} N")
            self.feedback_message = f"safety stop: {force:.0f} N > {self.carry.safety_force_n:.0f} N"
            return Status.FAILURE
        self.feedback_message = f"{force:.1f} N"
        return Status.SUCCESS


class PredictionHolds(py_trees.behaviour.Behaviour):
    """May the robot lead? SUCCESS while the prediction is trusted and the force does not oppose it.

    - ``follower`` mode: always FAILURE.
    - The prediction must have been trusted for ``confident_s`` — unless experience vouches for it
      (``Prediction.experienced``: the partner model started from a prior of earlier runs predicts
      this partner within its error bound), which needs no probation.
    - A planar force against the predicted direction beyond ``oppose_force_n`` for ``oppose_s``
      means the prediction failed: FAILURE, and the robot follows for at least ``follow_hold_s``.
    """

    def __init__(self, name: str, session: CarrySession, carry: CarryParams, predictive: bool) -> None:
        super().__init__(name)
        self.session = session
        self.carry = carry
        self.predictive = predictive
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(PREDICTION, access=Access.READ)
        self.blackboard.register_key(ROLE_REASON, access=Access.WRITE)
        self._trusted_since: float | None = None
        self._opposed_since: float | None = None
        self._hold_until = -np.inf
        self.last_reason = ""

    def update(self) -> Status:
        status = self._judge()
        self.blackboard.set(ROLE_REASON, self.feedback_message)  # the role behaviours name it when they take over
        return status

    def _judge(self) -> Status:
        if not self.predictive:
            self.feedback_message = "follower mode"
            return Status.FAILURE
        s = self.session
        t = s.now()
        prediction = self.blackboard.get(PREDICTION) if self.blackboard.exists(PREDICTION) else None
        if prediction is None or not prediction.trusted:
            self._trusted_since = None
            self._opposed_since = None
            self.feedback_message = "no trusted prediction"
            return Status.FAILURE
        # The force along the predicted direction (both in the odometry frame).
        yaw = s.robot.base.pose()[2]
        force = rotation_z(yaw) @ s.wrench[:2]
        along = float(force @ prediction.velocity) / max(prediction.speed, 1e-9)
        if along < -self.carry.oppose_force_n:
            self._opposed_since = t if self._opposed_since is None else self._opposed_since
            if t - self._opposed_since >= self.carry.oppose_s - 1e-9:
                self._hold_until = t + self.carry.follow_hold_s
                self._trusted_since = None
                self.last_reason = f"force opposes the prediction: {along:.0f} N"
        else:
            self._opposed_since = None
        if t < self._hold_until - 1e-9:
            self.feedback_message = f"{self.last_reason}; following for {self._hold_until - t:.2f} s"
            return Status.FAILURE
        self._trusted_since = t if self._trusted_since is None else self._trusted_since
        if not prediction.experienced and t - self._trusted_since < self.carry.confident_s - 1e-9:
            self.feedback_message = f"prediction trusted for {t - self._trusted_since:.2f}/{self.carry.confident_s} s"
            return Status.FAILURE
        self.feedback_message = f"predicted {prediction.speed:.2f} m/s, force along it {along:+.0f} N"
        return Status.SUCCESS


class MoveAhead(py_trees.behaviour.Behaviour):
    """Lead: move so that the partner's grip moves at its predicted velocity (feedforward); the admittance corrects.

    With ``by_turning`` (``carry.lead_by_turning``) the lateral part of the partner's motion is taken by
    turning the base, as a trailer follows (:func:`~skills.control.admittance.trailer_feedforward`), so
    the object stays in line with the walk; otherwise the base side-steps at the predicted velocity and
    turns at the path's heading rate. Always RUNNING.
    """

    def __init__(self, name: str, session: CarrySession, by_turning: bool = True) -> None:
        super().__init__(name)
        self.session = session
        self.by_turning = by_turning
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(ROLE_REASON, access=Access.READ)

    def initialise(self) -> None:
        self.session.set_role("leader", self.blackboard.get(ROLE_REASON) if self.blackboard.exists(ROLE_REASON) else "")

    def update(self) -> Status:
        s = self.session
        prediction = s.prediction
        pose = s.robot.base.pose()
        # A partner who speeds up must still push the admittance's virtual mass (M a) unless the feedforward leads
        # it by the admittance's time constant M / D: experience (the start-up profile) supplies that a.
        lead_s = s.admittance_params.mass_kg / s.admittance_params.damping_ns_m
        velocity = rotation_z(-pose[2]) @ (prediction.velocity + lead_s * prediction.acceleration)
        if self.by_turning:
            grip = rotation_z(-pose[2]) @ (s.grip_xy - pose[:2])
            feedforward = trailer_feedforward(velocity, grip)
        else:
            feedforward = np.array([velocity[0], velocity[1], prediction.yaw_rate])
        command = s.drive(feedforward, leading=True)
        self.feedback_message = f"leading at {np.hypot(command[0], command[1]):.2f} m/s"
        return Status.RUNNING


class Follow(py_trees.behaviour.Behaviour):
    """Follow: the admittance alone moves the robot (the partner leads). Always RUNNING."""

    def __init__(self, name: str, session: CarrySession) -> None:
        super().__init__(name)
        self.session = session
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(ROLE_REASON, access=Access.READ)

    def initialise(self) -> None:
        reason = self.blackboard.get(ROLE_REASON) if self.blackboard.exists(ROLE_REASON) else ""
        self.session.set_role("follower", reason or "start")

    def update(self) -> Status:
        command = self.session.drive(np.zeros(3), leading=False)
        self.feedback_message = f"following at {np.hypot(command[0], command[1]):.2f} m/s"
        return Status.RUNNING


class PartnerAtRest(py_trees.behaviour.Behaviour):
    """SUCCESS once the base has travelled ``min_travel_m`` and then stood, with no pull, for ``rest_s``."""

    def __init__(self, name: str, session: CarrySession, carry: CarryParams) -> None:
        super().__init__(name)
        self.session = session
        self.carry = carry
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(TRAVEL, access=Access.READ)
        self.blackboard.register_key(FORCE, access=Access.READ)
        self._since: float | None = None

    def initialise(self) -> None:
        self._since = None

    def update(self) -> Status:
        s = self.session
        travel = self.blackboard.get(TRAVEL) if self.blackboard.exists(TRAVEL) else 0.0
        force = self.blackboard.get(FORCE) if self.blackboard.exists(FORCE) else 0.0
        speed = float(np.hypot(*s.robot.base.velocity()[:2]))
        t = s.now()
        if travel < self.carry.min_travel_m or speed > self.carry.rest_speed_m_s or force > self.carry.rest_force_n:
            self._since = None
            self.feedback_message = f"carried {travel:.2f} m"
            return Status.RUNNING
        self._since = t if self._since is None else self._since
        if t - self._since < self.carry.rest_s - 1e-9:
            self.feedback_message = f"standing {t - self._since:.1f}/{self.carry.rest_s} s"
            return Status.RUNNING
        s.robot.base.stop()
        s.set_role("idle", "partner at rest")
        self.feedback_message = f"carried {travel:.2f} m; at rest"
        return Status.SUCCESS


def create_carry_tree(
    admittance: AdmittanceParams,
    prediction: PredictionParams,
    carry: CarryParams,
    control: ControlParams,
    object_reach_m: float,
    predictive: bool = True,
    prior: PartnerModel | None = None,
) -> py_trees.behaviour.Behaviour:
    """The carrying tree; ``predictive=False`` never leads (pure following); ``prior``: the partner model to start from.

    The tree's session (``root.session``) holds the predictor, whose ``model`` is what the run learned.
    """
    session = CarrySession(admittance, prediction, control, object_reach_m, prior)
    holds = PredictionHolds("Prediction holds?", session, carry, predictive)
    role = py_trees.composites.Selector("Role", memory=False, children=[
        py_trees.composites.Sequence("Lead", memory=False, children=[holds, MoveAhead("Move ahead", session, carry.lead_by_turning)]),
        Follow("Follow", session),
    ])
    interaction = py_trees.composites.Sequence("Interaction", memory=False, children=[
        SenseInteraction("Sense interaction", session, carry),
        ForceWithinLimit("Force within limit?", session, carry),
        role,
    ])
    together = py_trees.composites.Parallel("Carry with partner", policy=ParallelPolicy.SuccessOnOne(), children=[
        interaction, PartnerAtRest("Partner at rest?", session, carry),
    ])
    root = py_trees.composites.Sequence("Carry", memory=True, children=[
        TareWrists("Tare wrist sensors", session, carry), together,
    ])
    root.session = session  # for tests and figures
    return root


# --- whole-body kinesthetic guiding --------------------------------------------------------------


class WholeBodyGuiding(py_trees.behaviour.Behaviour):
    """Forces on the hands move arms, waist and base together (:class:`~skills.control.whole_body.WholeBodyGuide`).

    Tares in its first ``tare_s`` (standing still); then installs the guide and a computed-torque
    controller per arm on references the guide moves, and each tick hands the guide the wrists'
    readings and passes its command on to the base, the waist and the arms. SUCCESS once it was
    guided and no force acted for ``rest_s``.
    """

    def __init__(self, name: str, params: WholeBodyParams, carry: CarryParams, control: ControlParams) -> None:
        super().__init__(name)
        self.params = params
        self.carry = carry
        self.control = control
        self.blackboard = self.attach_blackboard_client(name)
        for key in (GUIDE_TARE, GUIDE_FORCE, GUIDE_S):
            self.blackboard.register_key(key, access=Access.WRITE)
        self.robot: Robot | None = None
        self.recorder: Recorder | None = None

    def setup(self, **kwargs: Any) -> None:
        self.robot, self.recorder = _ports(self, kwargs)

    def initialise(self) -> None:
        self._start = self.robot.clock.now_s()
        self._sums = {side: np.zeros(6) for side in SIDES}
        self._count = 0
        self._guide: WholeBodyGuide | None = None
        self._setpoints: dict[ArmSide, MovingSetpoint] = {}
        self._last_t: float | None = None
        self._quiet_since: float | None = None
        self._guided_s = 0.0

    def _install(self, base, t: float) -> None:
        """The tare is done: the guide from the rest posture, and the arms' controllers on its references."""
        robot = self.robot
        # Tared in the odometry frame: the hand's weight stays vertical however the hand turns.
        tares = {side: robot.arms[side].hand2base()[:3, :3] @ (self._sums[side][:3] / self._count) for side in SIDES}
        self.blackboard.set(GUIDE_TARE, {side.value: w.copy() for side, w in tares.items()})
        rest = {side: np.asarray(robot.arms[side].joint_state().position, float) for side in SIDES}
        self._setpoints = {side: MovingSetpoint(rest[side]) for side in SIDES}
        for side in SIDES:
            arm = robot.arms[side]
            arm.set_controller(ComputedTorqueController(arm.dynamics, self._setpoints[side], self.control))
        arms = [(f"{side.value}_palm", robot.arms[side].joint_names) for side in SIDES]
        self._guide = WholeBodyGuide(self.params, base.kinematics, BASE_JOINT_NAMES + (WAIST_JOINT_NAME,), arms,
                                     [rest[side] for side in SIDES], base.waist(), [tares[side] for side in SIDES])
        self._last_t = t

    def update(self) -> Status:
        robot, p = self.robot, self.params
        base = getattr(robot, "base", None)
        if base is None:
            self.feedback_message = "guiding needs a mobile base"
            return Status.FAILURE
        t = robot.clock.now_s()
        if self._guide is None:
            base.stop()
            for side in SIDES:
                self._sums[side] += robot.arms[side].wrist_wrench()
            self._count += 1
            if t - self._start < self.carry.tare_s:
                self.feedback_message = "taring"
                return Status.RUNNING
            self._install(base, t)
            return Status.RUNNING
        dt = t - self._last_t
        self._last_t = t
        arms = [robot.arms[side] for side in SIDES]
        command = self._guide.step([arm.hand2base()[:3, :3] for arm in arms], [arm.wrist_wrench()[:3] for arm in arms],
                                   dict(base.joint_positions()), base.pose()[2], dt)
        strongest = command.strongest_n
        self.blackboard.set(GUIDE_FORCE, strongest)
        base.set_velocity(*command.base_velocity)
        base.set_waist(command.waist_rad)
        for k, side in enumerate(SIDES):
            self._setpoints[side].move(command.arm_positions[k], command.arm_rates[k])
        guided = strongest > p.release_force_n
        if guided:
            self._guided_s += dt
            self._quiet_since = None
        else:
            self._quiet_since = t if self._quiet_since is None else self._quiet_since
        self.blackboard.set(GUIDE_S, self._guided_s)
        if self.recorder is not None:
            self.recorder.log_scalar("guide/hand_force_n", strongest)
            self.recorder.log_scalar("guide/base_speed_m_s", command.base_speed_m_s)
            self.recorder.log_scalar("guide/waist_rad", command.waist_rad)
        if self._guided_s > 0 and self._quiet_since is not None and t - self._quiet_since >= p.rest_s:
            base.stop()
            self.feedback_message = f"guided for {self._guided_s:.1f} s; released"
            return Status.SUCCESS
        self.feedback_message = f"{strongest:.1f} N on the hands"
        return Status.RUNNING


def create_guide_tree(params: WholeBodyParams, carry: CarryParams, control: ControlParams) -> py_trees.behaviour.Behaviour:
    """Task ``guide``: whole-body kinesthetic guiding until the coach lets go."""
    return py_trees.composites.Sequence("Guide", memory=True, children=[
        WholeBodyGuiding("Whole-body guiding", params, carry, control),
    ])
