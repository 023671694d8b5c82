
import numpy as np
import pytest
from sim_helpers import HOME_LEFT, HOME_RIGHT, TABLETOP, make_world

from app.sim import build_simulation
from behaviours.ports import ArmSide
from skills.control.computed_torque import ComputedTorqueController, HoldPosture, JointSetpoint

pytestmark = pytest.mark.sim


class Sinusoid:
    def __init__(self, centre, amplitude, period_s):
        self.centre, self.amplitude, self.w = np.asarray(centre), np.asarray(amplitude), 2 * np.pi / period_s

    def sample(self, t):
        s, c = np.sin(self.w * t), np.cos(self.w * t)
        # Starts at rest-velocity mismatch-free: position centre + A (1 - cos)
        return JointSetpoint(self.centre + self.amplitude * (1 - c), self.amplitude * self.w * s,
                             self.amplitude * self.w**2 * c)


def test_computed_torque_tracks_a_sinusoid_on_both_arms():
    world = make_world()
    with build_simulation(world, TABLETOP) as sim:
        refs = {}
        for side, home in ((ArmSide.LEFT, HOME_LEFT), (ArmSide.RIGHT, HOME_RIGHT)):
            arm = sim.robot.arms[side]
            refs[side] = Sinusoid(home, np.full(7, 0.15), 1.0)
            arm.set_controller(ComputedTorqueController(arm.dynamics, refs[side], world.params.control))
        errors = {side: [] for side in refs}
        for _ in range(1500):
            sim.step()
            for side, arm in sim.robot.arms.items():
                errors[side].append(refs[side].sample(sim.time_s).position - arm.joint_state().position)
        for side, e in errors.items():
            rms = float(np.sqrt(np.mean(np.square(e))))
            # Measured ~1e-4 rad (FACTS); the bound leaves a factor of ~10.
            assert rms < 2e-3, (side, rms)
        assert np.abs(sim.robot.arms[ArmSide.LEFT].joint_state().effort).max() > 0


def test_hold_posture_under_gravity_barely_drifts():
    world = make_world()
    with build_simulation(world, TABLETOP) as sim:
        for side, home in ((ArmSide.LEFT, HOME_LEFT), (ArmSide.RIGHT, HOME_RIGHT)):
            arm = sim.robot.arms[side]
            arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(home), world.params.control))
        hand0 = sim.robot.arms[ArmSide.LEFT].hand2base()
        sim.advance(2.0)
        assert sim.time_s == pytest.approx(2.0)
        for side, home in ((ArmSide.LEFT, HOME_LEFT), (ArmSide.RIGHT, HOME_RIGHT)):
            assert np.abs(sim.robot.arms[side].joint_state().position - home).max() < 1e-4
        assert np.linalg.norm(sim.robot.arms[ArmSide.LEFT].hand2base()[:3, 3] - hand0[:3, 3]) < 1e-4


def test_head_servo_reaches_and_clips_targets():
    with build_simulation(make_world(), TABLETOP) as sim:
        head = sim.robot.head
        (pan_lo, pan_hi), (tilt_lo, tilt_hi) = head.limits()
        head.set_target(0.3, 0.5)
        sim.advance(1.0)
        assert np.allclose(head.joint_state().position, [0.3, 0.5], atol=5e-3)
        head.set_target(10.0, -10.0)
        assert np.allclose(head.target(), [pan_hi, tilt_lo])


def test_advance_rounds_to_whole_steps():
    with build_simulation(make_world(), TABLETOP) as sim:
        for _ in range(30):
            sim.advance(1 / 30)
        assert sim.clock.steps == 1000


def _track_sinusoids(sim, world, steps: int) -> None:
    """Both arms of ``sim`` tracking sinusoids about their homes under computed torque for ``steps`` physics steps."""
    for side, home, amplitude in ((ArmSide.LEFT, HOME_LEFT, 0.15), (ArmSide.RIGHT, HOME_RIGHT, -0.1)):
        arm = sim.robot.arms[side]
        arm.set_controller(ComputedTorqueController(arm.dynamics, Sinusoid(home, np.full(7, amplitude), 0.7), world.params.control))
    for _ in range(steps):
        sim.step()


def _moving_arms(batched: bool, steps: int):
    """Both arms tracking sinusoids for ``steps`` physics steps on the old (per-arm) or the batched adapter path; the final states."""
    world = make_world(params={"control": {"batched_adapter": batched}})
    with build_simulation(world, TABLETOP) as sim:
        _track_sinusoids(sim, world, steps)
        right = sim.robot.arms[ArmSide.RIGHT]
        state = right.joint_state()
        # h(q, qd) of the moving right arm: once left by the left arm's shared call, once from its own call
        left = sim.robot.arms[ArmSide.LEFT].joint_state()
        sim.robot.arms[ArmSide.LEFT].dynamics.inverse_dynamics(left.position, left.velocity, np.ones(7))
        shared = right.dynamics.bias(state.position, state.velocity)
        own = right.dynamics._inverse_dynamics(state.position, state.velocity, [0.0] * len(sim.joint_positions()))
        return np.array(list(sim.joint_positions().values())), state.velocity, shared, own


def test_the_batched_adapter_gives_the_same_motion_as_one_call_per_arm():
    positions_old, velocities_old, _, _ = _moving_arms(False, 400)
    positions_new, velocities_new, shared, own = _moving_arms(True, 400)
    # Exact, not close: the shared call runs the same operations on each arm's chain.
    assert np.array_equal(positions_old, positions_new) and np.array_equal(velocities_old, velocities_new)
    assert np.any(np.abs(velocities_new) > 0.05), "the arms were moving"
    assert np.array_equal(shared, own)


def _lean_arms(lean: bool, steps: int):
    """Both arms tracking sinusoids with ``control.lean_step`` on or off; the final joint positions, velocities and torques."""
    world = make_world(params={"control": {"lean_step": lean}})
    with build_simulation(world, TABLETOP) as sim:
        _track_sinusoids(sim, world, steps)
        states = [arm.joint_state() for arm in sim.robot.arms.values()]
        return np.concatenate([list(sim.joint_positions().values())] + [np.concatenate([s.velocity, s.effort]) for s in states])


def test_the_lean_step_gives_the_same_motion_bit_for_bit():
    old, lean = _lean_arms(False, 300), _lean_arms(True, 300)
    assert np.array_equal(old, lean)
    assert np.any(np.abs(lean) > 0.05)
