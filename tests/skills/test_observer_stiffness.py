"""The momentum observer on closed-form two-link dynamics, and the stiffness switch's hysteresis."""

from __future__ import annotations

import numpy as np
import pytest

from skills.control.computed_torque import ComputedTorqueController, ControlParams, HoldPosture, JointSetpoint
from skills.control.dynamics import JointState
from skills.control.observer import MomentumObserver, ObserverParams
from skills.control.stiffness import StiffnessMode, StiffnessParams, StiffnessSwitch, gains_for

GRAVITY = 9.81


class TwoLink:
    """A planar two-link arm in a vertical plane (Spong's textbook model): H(q) depends on q2."""

    m1, m2, l1, lc1, lc2, i1, i2 = 2.0, 1.5, 0.4, 0.2, 0.18, 0.03, 0.02

    @property
    def n_joints(self) -> int:
        return 2

    def mass_matrix(self, q):
        a = self.m1 * self.lc1**2 + self.m2 * (self.l1**2 + self.lc2**2) + self.i1 + self.i2
        b = self.m2 * self.l1 * self.lc2
        c = self.m2 * self.lc2**2 + self.i2
        c2 = np.cos(q[1])
        return np.array([[a + 2 * b * c2, c + b * c2], [c + b * c2, c]])

    def bias(self, q, qd):
        b = self.m2 * self.l1 * self.lc2
        s2 = np.sin(q[1])
        coriolis = np.array([-b * s2 * (2 * qd[0] * qd[1] + qd[1] ** 2), b * s2 * qd[0] ** 2])
        g1 = (self.m1 * self.lc1 + self.m2 * self.l1) * GRAVITY * np.cos(q[0]) + self.m2 * self.lc2 * GRAVITY * np.cos(q[0] + q[1])
        g2 = self.m2 * self.lc2 * GRAVITY * np.cos(q[0] + q[1])
        return coriolis + np.array([g1, g2])

    def inverse_dynamics(self, q, qd, qdd):
        return self.mass_matrix(q) @ qdd + self.bias(q, qd)


class Wave:
    def sample(self, t):
        a, w = np.array([0.4, -0.3]), 3.0
        return JointSetpoint(a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t))


def simulate(external, seconds=1.0, dt=1e-3, reference=None):
    arm = TwoLink()
    controller = ComputedTorqueController(arm, reference or HoldPosture(np.zeros(2)), ControlParams())
    observer = MomentumObserver(arm, ObserverParams(gain_per_s=50.0))
    q, qd = np.zeros(2), np.zeros(2)
    estimates = []
    for k in range(int(seconds / dt)):
        state = JointState(q, qd, np.zeros(2))
        tau = controller.step(state, dt)
        tau_ext = external(k * dt)
        estimates.append(observer.update(state, tau_prev if k else tau, dt).copy())
        qdd = np.linalg.solve(arm.mass_matrix(q), tau + tau_ext - arm.bias(q, qd))
        qd = qd + qdd * dt
        q = q + qd * dt
        tau_prev = tau  # the observer is told the torque that acted over the step it looks back on
    return np.array(estimates)


def test_observer_reads_zero_without_contact_even_while_moving_fast():
    estimates = simulate(lambda t: np.zeros(2), reference=Wave())
    assert np.abs(estimates[50:]).max() < 0.05


def test_observer_converges_to_a_step_of_external_torque_at_its_bandwidth():
    push = np.array([1.5, -0.7])
    estimates = simulate(lambda t: push if t >= 0.5 else np.zeros(2), reference=Wave())
    before, after = estimates[100:500], estimates[500 + 100 :]
    assert np.abs(before).max() < 0.05
    np.testing.assert_allclose(after, np.broadcast_to(push, after.shape), atol=0.05)
    # First order with K_O = 50 1/s: 1 - exp(-1) of the step after 20 ms.
    assert estimates[520] / push == pytest.approx(1 - np.exp(-1.0), abs=0.05)


def test_stiffness_switch_goes_low_on_a_push_and_back_high_after_a_quiet_spell():
    params = StiffnessParams(threshold_nm=0.8, release_nm=0.4, quiet_s=0.2, min_low_s=0.3)
    switch = StiffnessSwitch(params)
    modes = {}
    for k in range(200):
        t = k * 0.01
        torque = np.array([0.0, 1.2 if 0.5 <= t < 0.8 else (0.6 if 0.8 <= t < 0.9 else 0.05), 0.0])
        modes[round(t, 2)] = switch.update(torque, t)
    assert modes[0.49] is StiffnessMode.HIGH and modes[0.5] is StiffnessMode.LOW
    # 0.6 N m is between release and threshold: still perturbed; quiet from 0.9 s, high 0.2 s later.
    assert modes[0.85] is StiffnessMode.LOW and modes[1.09] is StiffnessMode.LOW and modes[1.1] is StiffnessMode.HIGH
    assert switch.switches == 2


def test_a_short_tap_still_keeps_the_arm_compliant_for_the_minimum_spell():
    switch = StiffnessSwitch(StiffnessParams(quiet_s=0.0, min_low_s=0.3))
    assert switch.update(np.array([2.0]), 0.0) is StiffnessMode.LOW
    assert switch.update(np.array([0.0]), 0.1) is StiffnessMode.LOW
    assert switch.update(np.array([0.0]), 0.31) is StiffnessMode.HIGH


def test_gains_per_mode_and_bad_hysteresis():
    control, stiffness = ControlParams(), StiffnessParams(low_kp=2.0, low_kv=6.0)
    assert gains_for(StiffnessMode.HIGH, control, stiffness) == control
    low = gains_for(StiffnessMode.LOW, control, stiffness)
    assert (low.kp, low.kv, low.torque_limit_nm) == (2.0, 6.0, control.torque_limit_nm)
    with pytest.raises(ValueError, match="release_nm"):
        StiffnessSwitch(StiffnessParams(threshold_nm=0.5, release_nm=0.6))
