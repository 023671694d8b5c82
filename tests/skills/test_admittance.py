"""Carrying and guiding skills on synthetic data: admittance, interaction wrench, partner prediction, whole-body steps."""

from __future__ import annotations

import numpy as np
import pytest

from app.sim.urdf_model import MOBILE_URDF, RECOMMENDED_HOME_LEFT, arm_joint_names
from skills.control.admittance import AdmittanceParams, LowPass, PlanarAdmittance, arm_offset, interaction_wrench, planar_deadband
from skills.control.whole_body import MovingSetpoint, point_jacobian, redundancy_step, weighted_pseudo_inverse
from skills.motion.kinematics import UrdfKinematics
from skills.motion.prediction import PartnerPredictor, PredictionParams


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    pose[:3, 3] = (x, y, z)
    return pose


def test_follower_settles_at_force_over_damping_and_leader_at_its_feedforward():
    p = AdmittanceParams(deadband_n=0.0, deadband_nm=0.0)
    follower = PlanarAdmittance(p)
    for _ in range(500):
        v = follower.step(np.array([20.0, -5.0, 2.0]), 0.02)
    assert v == pytest.approx([20.0 / p.damping_ns_m, -5.0 / p.damping_ns_m, 2.0 / p.yaw_damping_nms], abs=1e-6)
    leader = PlanarAdmittance(p)
    for _ in range(500):
        v = leader.step(np.zeros(3), 0.02, feedforward=np.array([0.7, 0.1, 0.2]))
    assert v == pytest.approx([0.7, 0.1, 0.2], abs=1e-6)


def test_admittance_is_stable_for_any_step_and_respects_its_limits():
    p = AdmittanceParams(deadband_n=0.0)
    admittance = PlanarAdmittance(p)
    v = admittance.step(np.array([1e4, 0.0, 1e4]), 10.0)  # one huge step: no overshoot, clipped
    assert np.hypot(v[0], v[1]) <= p.max_speed_m_s + 1e-12 and abs(v[2]) <= p.max_yaw_rate_rad_s + 1e-12
    admittance.reset()
    v = admittance.step(np.array([1e4, 1e4, 0.0]), 0.01)
    assert np.hypot(v[0], v[1]) == pytest.approx(p.max_accel_m_s2 * 0.01)


def test_deadband_shrinks_forces_and_moments_towards_zero():
    out = planar_deadband(np.array([3.0, 4.0, -0.5]), 2.0, 1.0)
    assert out == pytest.approx([1.8, 2.4, 0.0])
    assert planar_deadband(np.array([1.0, 1.0, 2.0]), 2.0, 1.0) == pytest.approx([0.0, 0.0, 1.0])


def test_low_pass_passes_the_first_sample_and_converges():
    f = LowPass(10.0)
    assert f(np.array([1.0]), 0.02) == pytest.approx([1.0])
    for _ in range(50):
        out = f(np.array([3.0]), 0.02)
    assert out == pytest.approx([3.0], abs=1e-6)


def test_interaction_wrench_is_what_the_object_exerts_beyond_the_tare_in_the_robot_frame():
    yaw = 0.5
    hands = [_pose(0.4, 0.3, 1.0, yaw + 0.3), _pose(0.4, -0.3, 1.0, yaw - 0.2)]
    base = np.array([1.0, 2.0, yaw])
    # Place the hands in the odometry frame relative to the yawed base.
    c, s = np.cos(yaw), np.sin(yaw)
    for pose, local in zip(hands, ((0.4, 0.3), (0.4, -0.3))):
        pose[:2, 3] = base[:2] + np.array([[c, -s], [s, c]]) @ local
    tares = [np.array([0.1, 0.2, 9.0, 0.0, 0.0, 0.0]), np.array([-0.1, 0.0, 9.5, 0.01, 0.0, 0.0])]
    # The object pulls each hand by 10 N along the robot's x and 4 N along its y: the arm resists.
    pull_robot = np.array([10.0, 4.0, 0.0])
    pull_odom = np.array([c * pull_robot[0] - s * pull_robot[1], s * pull_robot[0] + c * pull_robot[1], 0.0])
    readings = []
    for pose, tare in zip(hands, tares):
        w = tare.copy()
        w[:3] += pose[:3, :3].T @ (-pull_odom)
        readings.append(w)
    wrench = interaction_wrench(readings, tares, hands, base)
    assert wrench[:2] == pytest.approx([20.0, 8.0])
    # Moments about the base axis: r x f summed over both hands, r in the robot frame.
    expected = sum(r[0] * pull_robot[1] - r[1] * pull_robot[0] for r in ((0.4, 0.3), (0.4, -0.3)))
    assert wrench[2] == pytest.approx(expected)


def test_arm_offset_is_a_clipped_spring():
    p = AdmittanceParams(arm_stiffness_n_m=1000.0, max_arm_offset_m=0.03)
    assert arm_offset(np.array([20.0, 0.0]), p) == pytest.approx([0.02, 0.0])
    assert np.hypot(*arm_offset(np.array([300.0, 400.0]), p)) == pytest.approx(0.03)


def _walk(predictor: PartnerPredictor, path, t0: float = 0.0, dt: float = 0.02, n: int = 50) -> None:
    for k in range(n):
        t = t0 + k * dt
        predictor.add(t, path(t))


def test_predictor_recovers_a_constant_velocity_and_trusts_it():
    predictor = PartnerPredictor(PredictionParams())
    assert predictor.predict() is None
    _walk(predictor, lambda t: np.array([0.8 * t, 0.1 * t]))
    prediction = predictor.predict()
    assert prediction.velocity == pytest.approx([0.8, 0.1], abs=1e-9)
    assert prediction.yaw_rate == pytest.approx(0.0, abs=1e-9) and prediction.trusted
    assert len(predictor) <= int(PredictionParams().window_s / 0.02) + 1


def test_predictor_follows_a_turn_ahead_by_its_horizon():
    p = PredictionParams(horizon_s=0.5)
    predictor = PartnerPredictor(p)
    radius, speed = 1.5, 0.6
    omega = speed / radius
    _walk(predictor, lambda t: radius * np.array([np.sin(omega * t), 1.0 - np.cos(omega * t)]), n=100)
    prediction = predictor.predict()
    t_last = 99 * 0.02
    assert prediction.yaw_rate == pytest.approx(omega, rel=0.05)  # a quadratic fit of an arc
    heading = omega * (t_last + p.horizon_s)
    assert prediction.velocity == pytest.approx(speed * np.array([np.cos(heading), np.sin(heading)]), abs=0.02)


def test_predictor_does_not_trust_a_standing_partner_few_samples_or_a_jerky_path():
    p = PredictionParams()
    standing = PartnerPredictor(p)
    _walk(standing, lambda t: np.array([1.0, 2.0]))
    assert not standing.predict().trusted
    few = PartnerPredictor(p)
    _walk(few, lambda t: np.array([t, 0.0]), n=p.min_samples - 1)
    assert not few.predict().trusted
    jerky = PartnerPredictor(p)
    rng = np.random.default_rng(0)
    _walk(jerky, lambda t: np.array([t, 0.0]) + rng.normal(0, 0.05, 2))
    assert not jerky.predict().trusted


KIN = UrdfKinematics(MOBILE_URDF)
WHOLE = ["base_x", "base_y", "base_yaw", "torso_yaw", *arm_joint_names("left")]


def _positions(q: np.ndarray) -> dict[str, float]:
    return dict(zip(WHOLE, q))


def test_whole_body_jacobian_matches_finite_differences():
    q = np.concatenate([[0.3, -0.2, 0.4, 0.2], RECOMMENDED_HOME_LEFT])
    tip, jacobian = point_jacobian(KIN, _positions(q), "left_palm", WHOLE)
    assert jacobian.shape == (3, 11)
    eps = 1e-6
    for k in range(len(q)):
        dq = np.zeros_like(q)
        dq[k] = eps
        plus = KIN.link_pose("left_palm", _positions(q + dq))[:3, 3]
        assert jacobian[:, k] == pytest.approx((plus - tip) / eps, abs=1e-5)
    # Joints off the chain have zero columns.
    _, other = point_jacobian(KIN, _positions(q), "left_palm", ["right_iiwa_joint_1", "base_x"])
    assert np.all(other[:, 0] == 0) and other[:, 1] == pytest.approx([1, 0, 0])


def test_redundancy_step_realises_the_task_and_weights_choose_which_joints_move():
    q = np.concatenate([[0.0, 0.0, 0.0, 0.0], RECOMMENDED_HOME_LEFT])
    _, jacobian = point_jacobian(KIN, _positions(q), "left_palm", WHOLE)
    task = np.array([0.1, 0.0, 0.0])
    heavy_base = np.concatenate([[1e4, 1e4, 1e4, 1e4], np.ones(7)])
    light_base = np.concatenate([[0.01, 0.01, 0.01, 0.01], np.ones(7)])
    a = redundancy_step(jacobian, task, heavy_base, 1e-4)
    b = redundancy_step(jacobian, task, light_base, 1e-4)
    assert jacobian @ a == pytest.approx(task, abs=1e-5) and jacobian @ b == pytest.approx(task, abs=1e-5)
    # Heavy base and waist: the arm does it; light ones: base and waist do it.
    assert np.linalg.norm(jacobian[:, 4:] @ a[4:] - task) < 0.005
    assert np.linalg.norm(jacobian[:, :4] @ b[:4] - task) < 0.005
    # A null-space velocity never disturbs the task.
    null = np.random.default_rng(1).normal(size=11)
    c = redundancy_step(jacobian, np.zeros(3), np.ones(11), 1e-6, null)
    assert jacobian @ c == pytest.approx(np.zeros(3), abs=1e-5)
    assert weighted_pseudo_inverse(jacobian, np.ones(11), 0.0).shape == (11, 3)


def test_moving_setpoint_extrapolates_briefly_then_holds():
    ref = MovingSetpoint(np.zeros(2), hold_s=0.1)
    ref.move(np.array([1.0, 0.0]), np.array([1.0, -1.0]))
    assert ref.sample(5.0).position == pytest.approx([1.0, 0.0])
    assert ref.sample(5.05).position == pytest.approx([1.05, -0.05])
    held = ref.sample(6.0)
    assert held.position == pytest.approx([1.1, -0.1]) and np.all(held.velocity == 0)


def test_trailer_feedforward_moves_the_grip_at_the_partner_velocity_without_side_stepping():
    from skills.control.admittance import trailer_feedforward

    grip = np.array([1.5, 0.1])
    partner = np.array([0.6, 0.3])
    vx, vy, w = trailer_feedforward(partner, grip)
    assert vy == 0.0
    # The grip's velocity on the rigid body: v + w x r.
    assert np.array([vx - w * grip[1], vy + w * grip[0]]) == pytest.approx(partner)
