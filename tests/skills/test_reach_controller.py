"""The reach controller's side at the end of a push: the primitive for where the hand came to rest."""

from __future__ import annotations

import numpy as np

from skills.control.computed_torque import ControlParams
from skills.control.dynamics import JointState
from skills.control.observer import ObserverParams
from skills.control.reach_controller import ReachControlParams, ReachController, choose_side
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
