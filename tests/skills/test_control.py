"""Computed-torque control on closed-form dynamics, and the gaze step law."""

from __future__ import annotations

import numpy as np
import pytest

from skills.control.computed_torque import ComputedTorqueController, ControlParams, HoldPosture, JointSetpoint
from skills.control.dynamics import JointState
from skills.control.gaze import GazeParams, gaze_step


class PointMasses:
    """n decoupled joints with inertia ``m`` and gravity-like bias ``c * cos(q)``: H = m I, h = c cos q."""

    def __init__(self, n: int, m: float = 2.0, c: float = 5.0) -> None:
        self.n, self.m, self.c = n, m, c

    @property
    def n_joints(self) -> int:
        return self.n

    def inverse_dynamics(self, q, qd, qdd):
        return self.m * np.asarray(qdd) + self.c * np.cos(q)

    def mass_matrix(self, q):
        return self.m * np.eye(self.n)


class Sinusoid:
    def __init__(self, amplitude, omega):
        self.a, self.w = np.asarray(amplitude), omega

    def sample(self, t):
        return JointSetpoint(self.a * np.sin(self.w * t), self.a * self.w * np.cos(self.w * t), -self.a * self.w**2 * np.sin(self.w * t))


def simulate(controller, dynamics, q0, seconds, dt=1e-3, disturbance=0.0):
    q, qd = np.array(q0, float), np.zeros(len(q0))
    errors = []
    for _ in range(int(seconds / dt)):
        tau = controller.step(JointState(q, qd, np.zeros_like(q)), dt)
        qdd = (tau + disturbance - dynamics.c * np.cos(q)) / dynamics.m  # the true plant
        qd = qd + qdd * dt
        q = q + qd * dt
        errors.append(controller.last_error.copy())
    return q, np.array(errors)


def test_computed_torque_tracks_a_sinusoid_with_an_exact_model():
    dynamics = PointMasses(7)
    reference = Sinusoid(np.linspace(0.2, 0.8, 7), 2.0)
    _, errors = simulate(ComputedTorqueController(dynamics, reference, ControlParams()), dynamics, np.zeros(7), 3.0)
    assert np.sqrt(np.mean(errors[500:] ** 2)) < 2e-3


def test_hold_posture_converges_from_an_offset_and_the_gains_matter():
    dynamics = PointMasses(3)
    target = np.array([0.3, -0.5, 1.0])
    q, _ = simulate(ComputedTorqueController(dynamics, HoldPosture(target), ControlParams()), dynamics, np.zeros(3), 1.0)
    np.testing.assert_allclose(q, target, atol=1e-3)
    # A constant unmodelled torque leaves a steady-state error of d / (m kp): stiffer is closer.
    soft = ControlParams(kp=100.0, kv=20.0)
    q_soft, _ = simulate(ComputedTorqueController(dynamics, HoldPosture(target), soft), dynamics, target, 2.0, disturbance=4.0)
    q_stiff, _ = simulate(ComputedTorqueController(dynamics, HoldPosture(target), ControlParams()), dynamics, target, 2.0, disturbance=4.0)
    np.testing.assert_allclose(q_soft - target, 4.0 / (2.0 * 100.0), rtol=0.05)
    assert np.all(np.abs(q_stiff - target) < np.abs(q_soft - target))


def test_torques_are_clipped_to_the_limit():
    controller = ComputedTorqueController(PointMasses(2), HoldPosture(np.array([3.0, -3.0])), ControlParams(torque_limit_nm=10.0))
    tau = controller.step(JointState(np.zeros(2), np.zeros(2), np.zeros(2)), 1e-3)
    np.testing.assert_allclose(tau, [10.0, -10.0])


def test_gaze_step_turns_towards_the_target_and_respects_limits():
    params = GazeParams(gain=0.5, max_step_deg=5.0)
    limits = ((-1.0, 1.0), (-0.5, 1.2))
    pan, tilt = gaze_step(0.0, 0.5, horizontal_deg=4.0, vertical_deg=-2.0, params=params, limits=limits)
    assert pan == pytest.approx(-np.radians(2.0)) and tilt == pytest.approx(0.5 - np.radians(1.0))
    pan, _ = gaze_step(0.0, 0.5, horizontal_deg=-40.0, vertical_deg=0.0, params=params, limits=limits)
    assert pan == pytest.approx(np.radians(5.0))
    pan, tilt = gaze_step(0.99, 1.19, horizontal_deg=-40.0, vertical_deg=40.0, params=params, limits=limits)
    assert (pan, tilt) == (1.0, 1.2)


def test_minimum_jerk_reference_samples_the_batched_minimum_jerk_path_then_holds():
    from skills.control.reach_controller import MinimumJerkReference
    from skills.motion.minimum_jerk import minimum_jerk

    rng = np.random.default_rng(3)
    start, goal, duration = rng.normal(size=7), rng.normal(size=7), 1.7
    reference = MinimumJerkReference(start, goal, duration)
    times = np.array([-0.1, 0.0, 0.23, 0.85, 1.4, duration, 2.5])
    y, yd, ydd = minimum_jerk(start, goal, np.clip(times, 0.0, duration), duration)
    for k, t in enumerate(times):
        sample = reference.sample(float(t))
        held = t >= duration
        np.testing.assert_allclose(sample.position, goal if held else y[k], atol=1e-12)
        np.testing.assert_allclose(sample.velocity, 0.0 if held else yd[k], atol=1e-12)
        np.testing.assert_allclose(sample.acceleration, 0.0 if held else ydd[k], atol=1e-12)
    with pytest.raises(ValueError, match="duration"):
        MinimumJerkReference(start, goal, 0.0)
    with pytest.raises(ValueError, match="shapes"):
        MinimumJerkReference(start, goal[:3], duration)
