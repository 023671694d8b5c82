"""The reach controller's side at the end of a push: the primitive for where the hand came to rest."""

from __future__ import annotations

import numpy as np

from skills.control.computed_torque import ControlParams
from skills.control.dynamics import JointState
from skills.control.observer import ObserverParams
from skills.control.reach_controller import ReachController, ReachControlParams, choose_side
from skills.control.stiffness import StiffnessMode, StiffnessParams
from skills.motion.dmp import DMP, DMPParams

N = 7
#: The side choice's hysteresis (the reach task's ``side_margin_m``), m.
SIDE_MARGIN_M = 0.01


class UnitDynamics:
    """H = I, h = 0: the observer and the law need a model, the side logic does not care which."""

    n_joints = N

    def mass_matrix(self, q):
        return np.eye(N)

    def bias(self, q, qd):
        return np.zeros(N)

    def inverse_dynamics(self, q, qd, qdd):
        return np.asarray(qdd, dtype=float).copy()


class ScriptedSwitch:
    """Stands in for the stiffness switch: LOW from ``low_from`` up to ``high_from`` (steps), HIGH otherwise."""

    def __init__(self, low_from: int, high_from: int) -> None:
        self.mode, self.steps, self.low_from, self.high_from = StiffnessMode.HIGH, 0, low_from, high_from

    def update_peak(self, peak: float, now_s: float) -> StiffnessMode:
        self.mode = StiffnessMode.LOW if self.low_from <= self.steps < self.high_from else StiffnessMode.HIGH
        self.steps += 1
        return self.mode


def hold_dmp(q):
    params = DMPParams()
    return DMP(np.zeros((params.n_kernels, len(q))), q, q, 1.0, params)


def test_the_primitive_after_a_push_is_for_the_side_the_hand_came_to_rest_on():
    """The hand (joint 0 standing in for its y) crosses the object's centre line between the last
    regeneration while compliant and the end of the push: the arm stiffens on the new side's primitive."""
    reach = ReachControlParams(hard_torque_limit_nm=1e9)  # the scripted joint states are no dynamics: no safety stop
    object_y = 0.5

    def plan(q):
        return hold_dmp(q), choose_side(float(q[0]), object_y, controller.side, SIDE_MARGIN_M)

    dt = 1e-3
    controller = ReachController(UnitDynamics(), hold_dmp(np.full(N, 0.4)), "right", plan, ControlParams(), StiffnessParams(),
                                 ObserverParams(), reach)
    period = int(round(reach.regen_period_s / dt))
    low_from, high_from = 5, 5 + 2 * period + period // 2  # the push ends half a period after the last regeneration
    controller.switch = ScriptedSwitch(low_from, high_from)
    for step in range(high_from + 3):
        # Right of the object (0.4) until just after the last regeneration, then left of it (0.6).
        y = 0.4 if step < low_from + 2 * period + 2 else 0.6
        controller.step(JointState(np.full(N, y), np.zeros(N), np.zeros(N)), dt)
    assert controller.mode is StiffnessMode.HIGH
    assert controller.side == "left" and controller.log.sides[-1][1] == "left"
    assert np.allclose(controller.dmp.goal, 0.6), "the running primitive was planned where the push left the hand"
    # The last regeneration happened at the switch, after the compliant ones.
    assert controller.log.regen_times_s[-1] > controller.log.regen_times_s[-2] + reach.regen_period_s / 2


def test_a_hand_that_stays_on_its_side_keeps_its_primitive():
    reach = ReachControlParams(hard_torque_limit_nm=1e9)  # the scripted joint states are no dynamics: no safety stop

    def plan(q):
        return hold_dmp(q), choose_side(float(q[0]), 0.5, controller.side, SIDE_MARGIN_M)

    controller = ReachController(UnitDynamics(), hold_dmp(np.full(N, 0.4)), "right", plan, ControlParams(), StiffnessParams(),
                                 ObserverParams(), reach)
    controller.switch = ScriptedSwitch(5, 80)
    for _ in range(90):
        controller.step(JointState(np.full(N, 0.495), np.zeros(N), np.zeros(N)), 1e-3)  # within the margin: no switch
    assert controller.side == "right" and [side for _, side in controller.log.sides] == ["right"]


class LimitedUnitDynamics(UnitDynamics):
    """H = I, h = 0, with the joints' limits (lower, upper) the controller's soft limits read."""

    def __init__(self, lower: float, upper: float) -> None:
        self.joint_limits = (np.full(N, lower), np.full(N, upper))


def coast_towards_the_limit(stiffness: StiffnessParams, upper: float = 2.0, start: float = 1.85, speed: float = 1.5, steps: int = 600):
    """A compliant arm (H = I) let go at ``start`` with ``speed`` rad/s towards the upper limit: the joint path (steps,) and the controller.

    Undamped but for ``low_kv`` it would coast ``speed / low_kv`` (0.25 rad) on: through a limit 0.15 rad away.
    """
    dt = 1e-3
    reach = ReachControlParams(hard_torque_limit_nm=1e9)
    controller = ReachController(LimitedUnitDynamics(-upper, upper), hold_dmp(np.zeros(N)), "right", lambda q: (hold_dmp(q), "right"),
                                 ControlParams(), stiffness, ObserverParams(), reach)
    controller.switch = ScriptedSwitch(0, steps + 1)  # compliant throughout
    q, qd, path = np.full(N, start), np.full(N, speed), []
    for _ in range(steps):
        torque = controller.step(JointState(q.copy(), qd.copy(), np.zeros(N)), dt)
        qd = qd + torque * dt  # H = I, h = 0, nobody touching the arm
        q = q + qd * dt
        path.append(q[0])
    return np.array(path), controller


def test_a_compliant_arm_coasting_towards_a_joint_limit_stops_short_of_it():
    """The cause of a safety stop in ``bench reach``: a pushed compliant arm coasted into joint 2's hard stop, whose reaction
    the observer read as 65 N m of external torque. The soft limits brake it inside the margin, short of the limit."""
    upper = 2.0
    path, controller = coast_towards_the_limit(StiffnessParams(), upper)
    margin = StiffnessParams().limit_margin_rad
    assert path.max() < upper, f"reached {path.max():.3f} rad, limit {upper}"
    assert path.max() > upper - margin, "the brake acts inside the margin only"
    assert np.abs(controller.external_torque).max() < 1e-6, "the brake is commanded torque, not a person's"
    # Without soft limits the same coast runs through the limit (what the hard stop then catches).
    free, _ = coast_towards_the_limit(StiffnessParams(limit_margin_rad=0.0), upper)
    assert free.max() > upper


def test_a_compliant_arm_away_from_its_limits_is_left_free():
    path, _ = coast_towards_the_limit(StiffnessParams(), upper=2.0, start=0.0)
    free, _ = coast_towards_the_limit(StiffnessParams(limit_margin_rad=0.0), upper=2.0, start=0.0)
    assert np.array_equal(path, free)


def test_restart_phase_after_push_starts_the_newest_primitive_from_the_beginning_of_its_phase():
    """Off (the old path), the primitive after a push continues the interrupted reach's phase (its forcing term nearly spent);
    on, it starts its phase afresh: the whole coached approach shape from where the push left the arm."""
    phases = {}
    for restart in (False, True):
        reach = ReachControlParams(hard_torque_limit_nm=1e9, restart_phase_after_push=restart, nearest_phase_after_push=False)
        controller = ReachController(UnitDynamics(), hold_dmp(np.zeros(N)), "right", lambda q: (hold_dmp(q), "right"), ControlParams(),
                                     StiffnessParams(), ObserverParams(), reach)
        controller.switch = ScriptedSwitch(400, 500)  # a push from 0.4 s to 0.5 s
        for _ in range(501):
            controller.step(JointState(np.zeros(N), np.zeros(N), np.zeros(N)), 1e-3)
        phases[restart] = (controller.runner.x, controller.runner.t)
    assert phases[False][0] < 0.5 and phases[False][1] > 0.49
    assert phases[True][0] > 0.99 and phases[True][1] < 0.01


def line_dmp(start, goal, tau=1.0):
    """No forcing term: the path from ``start`` runs straight to ``goal``."""
    params = DMPParams()
    return DMP(np.zeros((params.n_kernels, len(start))), goal, start, tau, params)


def test_after_a_push_the_newest_primitive_resumes_where_its_path_passes_nearest_the_arm():
    """The cause of the toppled box (bench reach episode 6): a push carried the hand past the object late in the reach, and the
    primitive continuing the interrupted phase (forcing spent) ran straight through it. With ``nearest_phase_after_push`` the
    newest primitive resumes at the phase where its path from the reach's start passes nearest the arm: a hand pushed back
    towards the start replays the approach from early on; one pushed near the goal goes on late."""
    start, goal = np.zeros(N), np.ones(N)
    reach = ReachControlParams(hard_torque_limit_nm=1e9, nearest_phase_after_push=True)
    times = {}
    for rest in (0.1, 0.95):  # where the push leaves the arm, as a fraction of the way to the goal
        controller = ReachController(UnitDynamics(), line_dmp(start, goal), "right", lambda q: (line_dmp(start, goal), "right"),
                                     ControlParams(), StiffnessParams(), ObserverParams(), reach)
        controller.switch = ScriptedSwitch(400, 500)
        for k in range(501):
            q = start if k < 450 else start + rest * (goal - start)
            controller.step(JointState(q, np.zeros(N), np.zeros(N)), 1e-3)
        times[rest] = controller.runner.t
        _, path, _, _ = line_dmp(start, goal).rollout(reach.regen_period_s)
        expected = reach.regen_period_s * int(np.argmin(np.linalg.norm(path - q, axis=1)))
        assert abs(controller.runner.t - expected) < 2e-3, (rest, controller.runner.t, expected)
    assert times[0.1] < times[0.95] < 0.45, "the continued phase would be at 0.5 s either way"


def test_the_planner_is_told_which_regeneration_commits_the_side_as_the_arm_stiffens():
    reach = ReachControlParams(hard_torque_limit_nm=1e9)  # the scripted joint states are no dynamics: no safety stop
    calls: list[tuple[float, bool, str]] = []

    def plan(q):
        calls.append((controller.log.regen_times_s[-1] if controller.log.regen_times_s else -1.0, controller.committing,
                      controller.mode.value))
        return hold_dmp(q), "right"

    dt = 1e-3
    controller = ReachController(UnitDynamics(), hold_dmp(np.full(N, 0.4)), "right", plan, ControlParams(), StiffnessParams(),
                                 ObserverParams(), reach)
    period = int(round(reach.regen_period_s / dt))
    controller.switch = ScriptedSwitch(5, 5 + 2 * period + period // 2)
    for _ in range(5 + 3 * period):
        controller.step(JointState(np.full(N, 0.4), np.zeros(N), np.zeros(N)), dt)
    assert [c for _, c, _ in calls] == [False] * (len(calls) - 1) + [True], calls  # only the last, at the stiffening step
    assert calls[-1][2] == "high" and all(mode == "low" for _, _, mode in calls[:-1])
    assert not controller.committing
