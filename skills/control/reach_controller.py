"""Reaching under perturbation as one controller of the control loop (Forte et al. §3.3).

Each control step (1 kHz) :class:`ReachController`

1. updates the momentum observer with the torque it commanded last step (the external joint torque
   estimate ``tau_ext``);
2. feeds ``tau_ext`` to the :class:`~skills.control.stiffness.StiffnessSwitch` (high stiffness for
   reaching, low when pushed, back to high when the push has ended); a torque beyond
   ``hard_torque_limit_nm`` latches a safety stop: compliant, holding where it is, for good;
3. in high stiffness steps the :class:`~skills.motion.dmp.DMPRunner` of the current primitive and
   tracks it with computed torque (seed Eq. 2.2); in low stiffness it tracks the arm's own position
   (zero error, the low damping gain only), so the person moves the arm freely while gravity is
   compensated, and every ``regen_period_s`` calls the planner for a new DMP from the current state;
4. when the push ends, the newest DMP starts from the current position and velocity (a new runner
   whose phase and time continue the old one's): no jump in position or velocity.

The planner is a callable ``plan(q) -> (DMP, side)`` supplied by the behaviour (an MPG query for
the object's latest position with the primitive of the side the hand is on). Other references
(lift, return home) can replace the DMP at any time; the observer keeps running through all of
them. Everything here is plain numpy; the timings it keeps are wall-clock for the benchmark.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.check import check_finite
from skills.config import ParamGroup
from skills.control.computed_torque import ControlParams, JointReference, JointSetpoint
from skills.control.dynamics import ArmDynamics, JointState
from skills.control.observer import MomentumObserver, ObserverParams
from skills.control.stiffness import StiffnessMode, StiffnessParams, StiffnessSwitch
from skills.motion.dmp import DMP, DMPRunner
from skills.motion.minimum_jerk import profile, profile_acceleration


class ReachControlParams(ParamGroup):
    """What the reach controller itself uses of ``[params.reach]``: regeneration, limits, arrival, release.

    The reach task's group (:class:`behaviours.reach.ReachParams`) extends it with the task's own fields.
    """

    regen_period_s: float = Field(0.03, gt=0, description="Period of MPG regeneration while perturbed, s (the paper's 0.03 s).")
    hard_torque_limit_nm: float = Field(
        30.0, gt=0, description="External torque on any joint beyond which the arm stops, compliant, and the task fails, N m (ours)."
    )
    release_speed_rad_s: float = Field(
        0.1, ge=0, description="While compliant, a joint moving faster than this means the person still moves the arm: the push has not "
        "ended, however small its torque (ours: a compliant arm needs little force to be moved), rad/s."
    )
    reached_joint_rad: float = Field(0.01, gt=0, description="Largest joint error from the generalised goal that counts as reached, rad.")
    reached_speed_rad_s: float = Field(0.03, gt=0, description="Largest joint speed that counts as reached, rad/s.")
    restart_phase_after_push: bool = Field(
        False, description="When a push ends, the newest primitive starts its phase afresh (the whole coached approach shape, "
        "from above, from where the push left the arm) instead of continuing the interrupted reach's phase (the forcing term "
        "nearly spent: a straight joint-space line to the goal, which after a push past the object sweeps the fingers through "
        "it); false: continue the phase, the old path (ours).")
    nearest_phase_after_push: bool = Field(
        False, description="When a push ends, the newest primitive resumes at the phase where its path from the reach's start "
        "(rolled out every regen_period_s) passes nearest the arm's joint positions, so a hand pushed back or past the object "
        "replays the rest of the coached approach (from above) from there; overrides restart_phase_after_push; false: as "
        "restart_phase_after_push says (ours: bench reach episode 6, pushed past the box near the end of the reach, resumes late "
        "either way and still topples it; off until it is shown to help).")
    via_after_push: bool = Field(
        True, description="When a push ends with the hand not over the grasp point (farther than via_skip_radius_m from it "
        "on the table plane), the arm first goes (minimum-jerk in joint space) to the posture with the hand via_clearance_m "
        "straight above the grasp point, then comes down on the primitive's spring alone (its phase spent): the fingers come "
        "down around the object instead of on the straight joint-space line from where the push left them, which sweeps them "
        "through it; needs the arm's hand_pose_at (forward kinematics at any joints); false: as restart_phase_after_push and "
        "nearest_phase_after_push say, the old path (ours: bench reach episodes 6 and 26 of seed 5, a forward push leaves the "
        "hand 4-6 cm behind the box and the straight return lands a finger on its top and topples it; episode 0 the same from "
        "in front).")
    via_clearance_m: float = Field(
        0.11, gt=0, description="Height of the via point above the grasp point, m (ours: the palm's grasp height is "
        "palm_above_top_m, 1.2 cm, over the object's top; stereo takes points within segmentation.hand_clearance_m, 12 cm, of "
        "a hand for the hand, so a via point 8 cm up hid the box's top while the arm came to it, and the tracked estimate sank "
        "6 cm: 'fell over', bench reach ep 1 of seed 5; 11 cm keeps the top in view, and the fingertips, about 6 cm below "
        "the palm, clear of it).")
    via_skip_radius_m: float = Field(
        0.03, gt=0, description="A hand this close to the grasp point on the table plane is already over the object: no via, m "
        "(ours: the fingers clear the 5 cm box by about 1.5 cm a side).")
    via_speed_m_s: float = Field(0.4, gt=0, description="Mean hand speed of the move to the via point, m/s (ours: about the coached reach's).")
    via_min_s: float = Field(0.3, gt=0, description="Shortest move to the via point, s (ours).")
    via_joint_speed_rad_s: float = Field(
        0.5, gt=0, description="Mean speed of the farthest-moving joint on the move to the via point, rad/s (ours: the via "
        "posture may lie far from the pushed one in joint space; at the hand speed alone bench reach ep 12 of seed 5 moved so "
        "fast that the observer's torque estimate passed the hard limit).")
    via_resume_taus: float = Field(
        2.0, gt=0, description="From the via point the primitive resumes at this many times its tau, where its forcing term is "
        "spent (phase exp(-2 alpha_x) = 0.02): the spring alone takes the hand straight down (ours).")

#: ``plan(q) -> (dmp, side)``: a fresh primitive for the arm at joint positions q (n,).
Planner = Callable[[NDArray[np.float64]], tuple[DMP, str]]


@dataclass(frozen=True)
class Via:
    """Where a reach resumes after a push: the posture ``position`` (n,) rad its primitive's coached path passes at time
    ``time_s`` (s from the reach's start), reached in ``duration_s`` s."""

    position: NDArray[np.float64]
    time_s: float
    duration_s: float


#: ``approach(q, dmp, side, start) -> Via | None``: for the arm at q (n,) after a push, with the newest primitive and the
#: reach's start posture (n,), the via point of the coached approach, or None when the hand is still on the approach.
Approach = Callable[[NDArray[np.float64], DMP, str, NDArray[np.float64]], "Via | None"]


@dataclass
class ReachLog:
    """What happened in the control loop, for the tree's figures and the benchmark."""

    switch_times_s: list[tuple[float, str]] = field(default_factory=list)
    regen_times_s: list[float] = field(default_factory=list)
    sides: list[tuple[float, str]] = field(default_factory=list)
    requeries: int = 0
    max_external_torque_nm: float = 0.0
    step_us: list[float] = field(default_factory=list)  # wall time of each control step
    step_cpu_us: list[float] = field(default_factory=list)  # CPU time (this thread) of each control step
    plan_us: list[float] = field(default_factory=list)
    safety_stop_s: float | None = None
    safety_torque_nm: float = 0.0


class ReachController:
    """The reaching arm's controller: DMP + computed torque + observer + stiffness switch + regeneration.

    Parameters
    ----------
    dynamics : ArmDynamics
    dmp : DMP
        The first primitive (its start is replaced by the current state at the first step).
    side : str
        Its side, ``"left"`` or ``"right"``.
    planner : Planner
        Called every ``reach.regen_period_s`` while compliant, and once when the push ends.
    control, stiffness, observer, reach : the parameter groups.
    time_s : callable, optional
        The simulated clock (for the log); default the controller's own elapsed time.
    keep_timings : bool
        Keep the wall time of every step (``log.step_us``) for the benchmark.
    approach : Approach, optional
        With ``reach.via_after_push``: called when a push ends; its :class:`Via` (if any) is reached first.
    """

    def __init__(self, dynamics: ArmDynamics, dmp: DMP, side: str, planner: Planner, control: ControlParams,
                 stiffness: StiffnessParams, observer: ObserverParams, reach: ReachControlParams,
                 time_s: Callable[[], float] | None = None, keep_timings: bool = True,
                 approach: Approach | None = None) -> None:
        self._dynamics = dynamics
        self._planner = planner
        self._approach = approach if reach.via_after_push else None
        # (reference to the via point, its start time on the controller's clock, the via) while moving there
        self._via: tuple[MinimumJerkReference, float, Via] | None = None
        self._via_resume_s: float | None = None  # the phase time of a via point a push interrupted
        # a via point was taken in this reach: the side it came down on stands while the hand stays over the grasp point
        self.via_taken = False
        self._control = control
        self._stiffness_params = stiffness
        self._reach = reach
        self._observer = MomentumObserver(dynamics, observer)
        self._zeros = np.zeros(dynamics.n_joints)
        # h(q, qd): the model's own bias term where it has one (one call, no zero acceleration to build).
        bias = getattr(dynamics, "bias", None)
        self._bias = bias if callable(bias) else (lambda q, qd: dynamics.inverse_dynamics(q, qd, self._zeros))
        # The joints' (lower, upper) limits (n,) rad where the model knows them: the soft limits while compliant.
        limits = getattr(dynamics, "joint_limits", None)
        margin = stiffness.limit_margin_rad
        self._soft_limits = None if limits is None or margin <= 0 else (np.asarray(limits[0], float) + margin,
                                                                         np.asarray(limits[1], float) - margin)
        self._mass: NDArray[np.float64] | None = None
        self._mass_every = max(1, int(round(control.inertia_period_s * control.control_hz)))
        self._steps_since_mass = 0
        self.switch = StiffnessSwitch(stiffness)
        self._pending: tuple[DMP, str] | None = (dmp, side)
        self.dmp = dmp
        self.side = side
        self.runner: DMPRunner | None = None
        self._reference: JointReference | None = None
        self._reference_t0 = 0.0
        self._start_position: NDArray[np.float64] | None = None  # (n,) where the reach began: the primitives' paths start there
        self._elapsed = 0.0
        self._time = time_s if time_s is not None else (lambda: self._elapsed)
        self._last_torque = np.zeros(dynamics.n_joints)
        self._last_regen_s = -np.inf
        self.switching_enabled = True
        # True while the planner runs for the regeneration as the arm stiffens (the side it commits to until the next push)
        self.committing = False
        self.stopped = False
        self.keep_timings = keep_timings
        self.log = ReachLog()
        self.log.sides.append((self._time(), side))
        self.external_torque = np.zeros(dynamics.n_joints)
        self.position = np.zeros(dynamics.n_joints)
        self.velocity = np.zeros(dynamics.n_joints)
        self.setpoint = np.zeros(dynamics.n_joints)

    # --- commands from behaviours (between ticks) ------------------------------------------------
    @property
    def mode(self) -> StiffnessMode:
        return self.switch.mode

    def set_primitive(self, dmp: DMP, side: str) -> None:
        """Re-query (e.g. the object moved): weights, goal and tau move to ``dmp``'s through the runner's filter."""
        self.log.requeries += 1
        if side != self.side or self._via is not None:
            self._pending = (dmp, side)  # another primitive, or on the way to a via point: the runner starts afresh
            return
        self.dmp = dmp
        if self.runner is not None:
            self.runner.set_parameters(dmp)

    def follow(self, reference: JointReference) -> None:
        """Track another reference (lift, return home) from the next step on; the DMP stops."""
        self._reference = reference
        self._reference_t0 = self._elapsed
        self.runner = None
        self._pending = None
        self._via = self._via_resume_s = None

    @property
    def goal(self) -> NDArray[np.float64]:
        return self.runner.goal if self.runner is not None else self.dmp.goal

    def reached(self) -> bool:
        """At the current primitive's goal (joint error and speed within ``ReachControlParams``), stiff and unperturbed."""
        if self.runner is None or self.mode is not StiffnessMode.HIGH or self.stopped:
            return False
        error = np.max(np.abs(self.dmp.goal - self.position))
        settled = np.max(np.abs(self.runner.goal - self.dmp.goal))
        return bool(error < self._reach.reached_joint_rad and settled < self._reach.reached_joint_rad
                    and np.max(np.abs(self.velocity)) < self._reach.reached_speed_rad_s)

    # --- the control loop ----------------------------------------------------------------------
    def nearest_phase(self, dmp: DMP, q: NDArray[np.float64]) -> tuple[float, float]:
        """(phase x, time t) where ``dmp``'s path from the reach's start passes nearest the joint positions ``q`` (n,)."""
        start = self._start_position if self._start_position is not None else dmp.y0
        t, path, _, _ = dmp.rollout(self._reach.regen_period_s, y0=start)
        i = int(np.argmin(np.linalg.norm(path - q, axis=1)))
        return float(np.exp(-dmp.params.alpha_x * t[i] / dmp.tau)), float(t[i])

    @property
    def via(self) -> Via | None:
        """The via point the arm is moving to after a push, if any."""
        return None if self._via is None else self._via[2]

    def _start_via(self, state: JointState) -> bool:
        """After a push: ask for the coached approach's via point and move there first; whether there is one."""
        if self._approach is None or self._pending is None or self._start_position is None:
            return False
        dmp, side = self._pending
        via = self._approach(state.position, dmp, side, self._start_position)
        if via is None:
            self._via = None
            return False
        self._via = (MinimumJerkReference(state.position, via.position, via.duration_s), self._elapsed, via)
        self._via_resume_s = via.time_s  # a push on the way there resumes the primitive at the via's phase too
        self.via_taken = True
        self.runner, self.dmp = None, dmp
        if side != self.side:
            self.log.sides.append((self._time(), side))
        self.side = side
        return True

    def _start_runner(self, state: JointState, fresh_phase: bool = False, after_push: bool = False) -> None:
        dmp, side = self._pending  # type: ignore[misc]
        previous = self.runner
        runner = DMPRunner(dmp, y0=state.position, yd0=state.velocity)
        if previous is None and self._start_position is None:
            self._start_position = state.position.copy()
        resume = self._via[2].time_s if self._via is not None else self._via_resume_s
        if resume is not None:  # at the via point (or pushed on the way there): the primitive from the via's phase
            runner.t, runner.x = resume, float(np.exp(-dmp.params.alpha_x * resume / dmp.tau))
            self._via, self._via_resume_s = None, None
        elif after_push and self._reach.nearest_phase_after_push:
            runner.x, runner.t = self.nearest_phase(dmp, state.position)
        elif previous is not None and not fresh_phase:  # phase and time go on: the newest primitive continues the reach
            runner.x, runner.t = previous.x, previous.t
        self.runner, self.dmp, self._pending = runner, dmp, None
        if side != self.side:
            self.log.sides.append((self._time(), side))
        self.side = side

    def _regenerate(self, q: NDArray[np.float64], committing: bool = False) -> None:
        started = time.perf_counter()
        self.committing = committing
        try:
            dmp, side = self._planner(q)
        finally:
            self.committing = False
        if self.keep_timings:
            self.log.plan_us.append(1e6 * (time.perf_counter() - started))
        self._pending = (dmp, side)
        self.log.regen_times_s.append(self._time())
        if side != self.side:  # primitive switch: the hand crossed to the object's other side
            self.log.sides.append((self._time(), side))
            self.side = side

    def _inertia(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """H(q) (n, n), re-evaluated every ``control.inertia_period_s`` (held in between); and whether it is new."""
        if self._mass is None or self._steps_since_mass + 1 >= self._mass_every:
            self._mass, self._steps_since_mass = self._dynamics.mass_matrix(q), 0
            return self._mass, True
        self._steps_since_mass += 1
        return self._mass, False

    def _limit_acceleration(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Soft joint limits (n,) rad/s^2: inside ``limit_margin_rad`` of a limit a spring on the depth and a damper on the
        motion towards the limit; zero elsewhere (the compliant arm stays free)."""
        low, high = self._soft_limits  # type: ignore[misc]
        p = self._stiffness_params
        below, above = np.maximum(low - q, 0.0), np.maximum(q - high, 0.0)
        if not (below.any() or above.any()):
            return self._zeros
        towards = np.where(below > 0, np.minimum(qd, 0.0), 0.0) + np.where(above > 0, np.maximum(qd, 0.0), 0.0)
        return p.limit_kp * (below - above) - p.limit_kv * towards

    def step(self, state: JointState, dt: float) -> NDArray[np.float64]:
        started, started_cpu = time.perf_counter(), time.thread_time()
        q, qd = state.position, state.velocity
        # One mass matrix and one inverse dynamics serve both the observer and the control law.
        mass, fresh = self._inertia(q)
        bias = self._bias(q, qd)  # h(q, qd)
        tau_ext = self._observer.update_model(mass, bias, qd, self._last_torque, dt, mass_changed=fresh)
        self.external_torque = tau_ext
        self.position, self.velocity = q, qd
        now = self._time()
        peak = float(np.abs(tau_ext).max())
        if peak > self.log.max_external_torque_nm:
            self.log.max_external_torque_nm = peak
        if not self.stopped and peak > self._reach.hard_torque_limit_nm:
            self.stopped = True
            self.log.safety_stop_s, self.log.safety_torque_nm = now, peak
        before = self.switch.mode
        signal = peak
        if before is StiffnessMode.LOW and float(np.abs(qd).max()) > self._reach.release_speed_rad_s:
            # Still being moved: not quiet, however small the torque a compliant arm needs.
            signal = max(peak, self._stiffness_params.release_nm)
        mode = self.switch.update_peak(signal, now) if (self.switching_enabled or before is StiffnessMode.LOW) else before
        if mode is not before:
            self.log.switch_times_s.append((now, mode.value))
        low = self.stopped or mode is StiffnessMode.LOW
        if low:
            # Compliant: the reference is the arm's own state (no spring pulls the person's hand back),
            # so the law is the low damping gain alone.
            self.setpoint = q
            command = -self._stiffness_params.low_kv * qd
            if self._soft_limits is not None:
                command += self._limit_acceleration(q, qd)
            reaching = self.runner is not None or self._via is not None
            if not self.stopped and reaching and now - self._last_regen_s >= self._reach.regen_period_s - 1e-9:
                self._last_regen_s = now
                self._regenerate(q)
            if self.runner is not None:
                # Keep the runner's time and phase moving while compliant, its state on the arm's.
                runner = self.runner
                runner.t += dt
                runner.x = float(runner.x * np.exp(-self.dmp.params.alpha_x * dt / runner.tau))
        else:
            kp, kv = self._control.kp, self._control.kv
            fresh_phase = after_push = False
            if before is StiffnessMode.LOW and (self.runner is not None or self._via is not None):
                fresh_phase, after_push = self._reach.restart_phase_after_push, True
                # The newest primitive, from where the push left the arm, for the side the hand is on now:
                # the last regeneration while compliant (up to regen_period_s ago) saw the hand before it
                # came to rest, possibly still on the object's other side.
                self._regenerate(q, committing=True)
                self._via = None
                after_push = not self._start_via(state)  # off the approach: to the via point first
                fresh_phase = fresh_phase and after_push
            if self._via is not None:
                reference, t0, via = self._via
                if self._elapsed - t0 >= via.duration_s:
                    self._start_runner(state)  # arrived: the primitive's rest from the via's phase
                else:
                    sp = reference.sample(self._elapsed - t0)
            if self._via is None and self._pending is not None:
                self._start_runner(state, fresh_phase, after_push)
            if self._via is not None:
                q_ref, qd_ref, qdd_ref = sp.position, sp.velocity, sp.acceleration
            elif self.runner is not None:
                q_ref, qd_ref, qdd_ref = self.runner.step(dt)
            elif self._reference is not None:
                sp = self._reference.sample(self._elapsed - self._reference_t0)
                q_ref, qd_ref, qdd_ref = sp.position, sp.velocity, sp.acceleration
            else:
                q_ref, qd_ref, qdd_ref = q, self._zeros, self._zeros
            self.setpoint = q_ref
            command = qdd_ref + kv * (qd_ref - qd) + kp * (q_ref - q)
        torque = mass @ command + bias  # seed Eq. (2.2): H (qdd_d + Kv e' + Kp e) + h
        limit = self._control.torque_limit_nm
        np.minimum(np.maximum(torque, -limit, out=torque), limit, out=torque)
        self._last_torque = torque
        self._elapsed += dt
        if self.keep_timings:
            self.log.step_cpu_us.append(1e6 * (time.thread_time() - started_cpu))
            self.log.step_us.append(1e6 * (time.perf_counter() - started))
        return torque


class MinimumJerkReference:
    """A joint reference: minimum-jerk from ``start`` (n,) to ``goal`` (n,) rad in ``duration`` s, then hold.

    Sampled at the control rate, so each sample is the scalar profile and three vector products
    (the batched :func:`skills.motion.minimum_jerk.minimum_jerk` gives the same path).
    """

    def __init__(self, start: NDArray[np.float64], goal: NDArray[np.float64], duration: float) -> None:
        self.start, self.goal, self.duration = np.asarray(start, float), np.asarray(goal, float), float(duration)
        if self.start.ndim != 1 or self.start.shape != self.goal.shape:
            raise ValueError(f"start and goal: expected equal shapes (n,), got {self.start.shape} and {self.goal.shape}")
        check_finite(self.start, "start")
        check_finite(self.goal, "goal")
        if not self.duration > 0:
            raise ValueError(f"duration: expected > 0 s, got {self.duration}")
        self._delta = self.goal - self.start
        self._rest = np.zeros_like(self.goal)

    def sample(self, t: float) -> JointSetpoint:
        if t >= self.duration:
            return JointSetpoint(self.goal.copy(), self._rest.copy(), self._rest.copy())
        s = max(t, 0.0) / self.duration
        shape, rate = profile(s)
        delta = self._delta
        return JointSetpoint(self.start + delta * shape, delta * (rate / self.duration),
                             delta * (float(profile_acceleration(s)) / self.duration**2))


def choose_side(hand_y: float, object_y: float, current: str, margin_m: float) -> str:
    """The primitive for a hand at ``hand_y`` next to an object at ``object_y`` (base frame, +y the robot's left).

    The other side's primitive is chosen only once the hand is ``margin_m`` past the object's centre.
    """
    offset = hand_y - object_y
    if offset > margin_m:
        return "left"
    if offset < -margin_m:
        return "right"
    return current
