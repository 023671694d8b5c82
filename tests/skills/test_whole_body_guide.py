"""WholeBodyGuide: hand forces move the arms for small pushes and the base for sustained ones."""

from __future__ import annotations

import numpy as np
import pytest

from app.sim.urdf_model import MOBILE_URDF, RECOMMENDED_HOME_LEFT, RECOMMENDED_HOME_RIGHT, arm_joint_names
from skills.control.whole_body import WholeBodyGuide, WholeBodyParams, point_jacobian
from skills.motion.kinematics import UrdfKinematics

KIN = UrdfKinematics(MOBILE_URDF)
BASE = ("base_x", "base_y", "base_yaw", "torso_yaw")
ARMS = [("left_palm", arm_joint_names("left")), ("right_palm", arm_joint_names("right"))]
REST = [np.array(RECOMMENDED_HOME_LEFT, float), np.array(RECOMMENDED_HOME_RIGHT, float)]
WEIGHT = np.array([0.0, 0.0, 5.0])  # what a wrist reads at rest (its tare): hand weight and bias, N (hand frame = odometry here)


def _guide(**params) -> WholeBodyGuide:
    return WholeBodyGuide(WholeBodyParams(**params), KIN, BASE, ARMS, REST, 0.0, [WEIGHT, WEIGHT])


def _positions(guide: WholeBodyGuide, base: np.ndarray) -> dict[str, float]:
    values = dict(zip(BASE, [*base, guide.waist]))
    for (_, names), q in zip(ARMS, guide.q):
        values.update(zip(names, q))
    return values


def test_no_force_commands_nothing():
    guide = _guide()
    command = guide.step([np.eye(3)] * 2, [WEIGHT, WEIGHT], _positions(guide, np.zeros(3)), 0.0, 0.033)
    assert command.strongest_n == pytest.approx(0.0, abs=1e-12)
    assert command.base_velocity == pytest.approx(np.zeros(3), abs=1e-12)
    assert all(np.allclose(q, r) for q, r in zip(command.arm_positions, REST))


def test_a_pull_on_both_hands_moves_the_hands_along_it_and_the_limits_hold():
    guide = _guide(force_filter_hz=1e6)  # no filter lag: the test reads one step
    pull = np.array([30.0, 0.0, 0.0])  # forwards on both hands, N: the wrist reads its tare less the pull
    positions = _positions(guide, np.zeros(3))
    command = guide.step([np.eye(3)] * 2, [WEIGHT - pull, WEIGHT - pull], positions, 0.0, 0.033)
    assert command.hand_forces == pytest.approx(np.concatenate([pull, pull]))
    assert command.strongest_n == pytest.approx(30.0)
    p = WholeBodyParams()
    desired = pull * (30.0 - p.deadband_n) / 30.0 / p.hand_damping_ns_m
    # The hands move along the pull, each at about the admittance's velocity (damped pseudo-inverse: a little less).
    names = list(BASE) + [n for _, joints in ARMS for n in joints]
    qd = np.concatenate([command.base_velocity[:2], [command.base_velocity[2], (command.waist_rad - 0.0) / 0.033],
                         *[rate for rate in command.arm_rates]])
    for tip in ("left_palm", "right_palm"):
        _, jacobian = point_jacobian(KIN, positions, tip, names)
        hand = jacobian @ qd
        assert hand[0] == pytest.approx(desired[0], rel=0.1) and abs(hand[1]) < 0.1 * desired[0]
    assert np.hypot(*command.base_velocity[:2]) <= p.max_speed_m_s + 1e-12
    assert all(np.all(np.abs(rate) <= p.max_joint_speed_rad_s + 1e-12) for rate in command.arm_rates)


def test_heavy_base_weights_leave_a_push_to_the_arms_and_light_ones_to_the_base():
    pull = np.array([0.0, 20.0, 0.0])
    readings = [WEIGHT - pull, WEIGHT - pull]
    heavy, light = _guide(base_weight=1e4, yaw_weight=1e4, force_filter_hz=1e6), _guide(base_weight=1e-2, yaw_weight=1e-2, force_filter_hz=1e6)
    a = heavy.step([np.eye(3)] * 2, readings, _positions(heavy, np.zeros(3)), 0.0, 0.033)
    b = light.step([np.eye(3)] * 2, readings, _positions(light, np.zeros(3)), 0.0, 0.033)
    assert np.hypot(*a.base_velocity[:2]) < 0.1 * np.hypot(*b.base_velocity[:2])
    assert sum(np.linalg.norm(r) for r in a.arm_rates) > sum(np.linalg.norm(r) for r in b.arm_rates)


def test_the_filter_smooths_a_step_of_force():
    guide = _guide(force_filter_hz=2.0)
    pull = np.array([10.0, 0.0, 0.0])
    readings = [WEIGHT - pull, WEIGHT - pull]
    guide.hand_forces([np.eye(3)] * 2, [WEIGHT, WEIGHT], 0.0)  # the first sample passes through: none
    first = guide.hand_forces([np.eye(3)] * 2, readings, 0.033)
    assert 0.0 < first[0] < 10.0
    alpha = 1.0 - np.exp(-2.0 * np.pi * 2.0 * 0.033)
    assert first[0] == pytest.approx(10.0 * alpha)
