"""control.lean_step: the computed-torque law on plain floats gives the array path's torques bit for bit."""

from __future__ import annotations

import numpy as np

from skills.control.computed_torque import ComputedTorqueController, ControlParams, JointSetpoint
from skills.control.dynamics import JointState


class Coupled:
    """A 7-joint model with a full inertia matrix and a state-dependent bias (exercises every element of the law)."""

    n_joints = 7

    def __init__(self, accepts_lists: bool) -> None:
        rng = np.random.default_rng(3)
        a = rng.normal(size=(7, 7))
        self.mass = a @ a.T + 7 * np.eye(7)
        self.accepts_list_acceleration = accepts_lists

    def inverse_dynamics(self, q, qd, qdd):
        return self.mass @ np.asarray(qdd, dtype=float) + 3.0 * np.sin(q) + 0.1 * qd


class Wave:
    def sample(self, t):
        k = np.arange(1, 8)
        return JointSetpoint(0.3 * np.sin(k * t), 0.3 * k * np.cos(k * t), -0.3 * k * k * np.sin(k * t))


def test_lean_law_equals_the_array_law_to_the_bit():
    rng = np.random.default_rng(0)
    for accepts_lists in (False, True):
        old = ComputedTorqueController(Coupled(accepts_lists), Wave(), ControlParams(lean_step=False, torque_limit_nm=40.0))
        lean = ComputedTorqueController(Coupled(accepts_lists), Wave(), ControlParams(lean_step=True, torque_limit_nm=40.0))
        for _ in range(300):
            state = JointState(rng.normal(size=7), 3 * rng.normal(size=7), np.zeros(7))
            a, b = old.step(state, 1e-3), lean.step(state, 1e-3)
            assert np.array_equal(a, b)
            assert np.array_equal(old.last_error, lean.last_error)
        assert old.elapsed_s == lean.elapsed_s
        assert np.any(np.abs(a) >= 40.0)  # the clip was exercised
