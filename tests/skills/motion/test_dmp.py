"""DMP: reproduction, convergence, on-line changes without jumps, temporal scaling, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from skills.motion.dmp import DMP, DMPParams, DMPRunner, fit_dmp, kernel_centres
from skills.motion.minimum_jerk import minimum_jerk, sample_times

RATE_HZ = 500.0


@pytest.fixture(scope="module")
def demonstration():
    """A 7-DOF minimum-jerk reach of 2000 samples (the paper's 4 s at 500 Hz)."""
    rng = np.random.default_rng(3)
    t = np.arange(2000) / RATE_HZ
    y, yd, ydd = minimum_jerk(rng.uniform(-1.5, 1.5, 7), rng.uniform(-1.5, 1.5, 7), t)
    return t, y, yd, ydd


def test_kernel_centres_follow_the_phase():
    centres, widths = kernel_centres(27, 2.0)
    assert centres[0] == pytest.approx(1.0) and centres[-1] == pytest.approx(np.exp(-2.0))
    assert np.all(np.diff(centres) < 0) and np.all(widths > 0) and widths[-1] == widths[-2]


def test_reproduces_a_2000_sample_7dof_minimum_jerk_demonstration(demonstration):
    t, y, _, _ = demonstration
    dmp = fit_dmp(t, y, params=DMPParams(n_kernels=27))
    assert dmp.weights.shape == (27, 7) and dmp.tau == pytest.approx(t[-1])
    _, y_rollout, _, _ = dmp.rollout(1.0 / RATE_HZ, t[-1])
    assert y_rollout.shape == y.shape
    assert np.sqrt(np.mean((y_rollout - y) ** 2)) <= 1e-4


def test_converges_to_its_goal_and_to_a_new_one(demonstration):
    t, y, _, _ = demonstration
    dmp = fit_dmp(t, y)
    _, y_long, yd_long, _ = dmp.rollout(1.0 / RATE_HZ, 6 * dmp.tau)  # f decays with the phase: exp(-12) left
    assert np.abs(y_long[-1] - dmp.goal).max() < 1e-5 and np.abs(yd_long[-1]).max() < 1e-5
    other = dmp.goal + 0.3
    _, y_other, _, _ = dmp.rollout(1.0 / RATE_HZ, 6 * dmp.tau, goal=other)
    assert np.abs(y_other[-1] - other).max() < 1e-5


def test_temporal_scaling_replays_the_same_path_slower(demonstration):
    t, y, _, _ = demonstration
    dmp = fit_dmp(t, y)
    _, fast, _, _ = dmp.rollout(1.0 / RATE_HZ, dmp.tau)
    _, slow, _, _ = dmp.rollout(1.0 / RATE_HZ, 2 * dmp.tau, tau=2 * dmp.tau)
    assert np.abs(slow[::2] - fast).max() < 1e-3


def test_runner_matches_the_rollout(demonstration):
    t, y, _, _ = demonstration
    dmp = fit_dmp(t[:500], y[:500])
    runner = DMPRunner(dmp)
    stepped = np.array([runner.y] + [runner.step(1.0 / RATE_HZ)[0] for _ in range(499)])
    _, rolled, _, _ = dmp.rollout(1.0 / RATE_HZ, t[499])
    assert np.abs(stepped - rolled).max() < 1e-10


def test_goal_and_parameter_changes_mid_motion_leave_position_and_velocity_continuous(demonstration):
    t, y, _, _ = demonstration
    dmp = fit_dmp(t, y)
    runner = DMPRunner(dmp)
    dt = 1.0 / RATE_HZ
    positions, velocities, accelerations = [runner.y.copy()], [runner.yd.copy()], [runner.ydd.copy()]
    new = DMP(dmp.weights * 1.5, dmp.goal + 0.5, dmp.y0, dmp.tau * 0.7, dmp.params)
    for k in range(1500):
        if k == 400:
            runner.set_goal(dmp.goal - 0.4)
        if k == 800:
            runner.set_parameters(new)
        y_k, yd_k, ydd_k = runner.step(dt)
        positions.append(y_k)
        velocities.append(yd_k)
        accelerations.append(ydd_k)
    positions, velocities = np.array(positions), np.array(velocities)
    # Continuous position and velocity: across a change each moves by no more than a step of
    # bounded velocity (acceleration) allows; a jump would be orders larger. The goal change is
    # filtered, so there even the acceleration is continuous.
    dy, dv = np.diff(positions, axis=0), np.diff(velocities, axis=0)
    v_max, a_max = np.abs(velocities).max(), np.abs(np.array(accelerations)).max()
    for k in (400, 800):
        assert np.abs(dy[k]).max() <= 1.01 * v_max * dt
        assert np.abs(dv[k]).max() <= 1.01 * a_max * dt
    assert np.abs(dv[400] - dv[399]).max() <= 0.25 * np.abs(dv[399]).max()  # unfiltered: ~40x
    # and it still ends at the last goal
    for _ in range(8000):
        runner.step(dt)
    assert np.abs(runner.y - new.goal).max() < 1e-4


def test_sample_times_include_both_ends():
    t = sample_times(4.0, RATE_HZ)
    assert len(t) == 2001 and t[-1] == pytest.approx(4.0)


def test_bad_input_raises_value_error_naming_it(demonstration):
    t, y, _, _ = demonstration
    broken = y.copy()
    broken[17, 3] = np.nan
    with pytest.raises(ValueError, match=r"y: sample 17 \(dof 3\)"):
        fit_dmp(t, broken)
    dmp = fit_dmp(t, y)
    with pytest.raises(ValueError, match="mismatched kernel count"):
        DMP(dmp.weights[:20], dmp.goal, dmp.y0, dmp.tau, dmp.params)
    with pytest.raises(ValueError, match=r"goal: expected shape \(7,\)"):
        dmp.rollout(0.002, goal=np.zeros(6))
    with pytest.raises(ValueError, match="t: expected shape"):
        fit_dmp(t[:-1], y)
    with pytest.raises(ValueError, match="mismatched kernel count"):
        DMPRunner(dmp).set_parameters(fit_dmp(t, y, params=DMPParams(n_kernels=10)))
