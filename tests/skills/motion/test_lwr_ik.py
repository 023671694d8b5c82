"""RTG (LWR over raw trajectories) and the damped-least-squares IK on the URDF kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from app.sim.urdf_model import RECOMMENDED_HOME_RIGHT, ROBOT_URDF
from skills.motion.dmp import DMPParams
from skills.motion.ik import IKParams, solve_paths
from skills.motion.kinematics import SerialChain, UrdfKinematics
from skills.motion.lwr import RTG, LWRParams
from skills.motion.minimum_jerk import minimum_jerk

DT = 0.01


def test_rtg_interpolates_a_linear_family_exactly():
    axis = np.arange(3) * 0.05
    targets = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    t = np.arange(151) * DT
    matrix = np.array([[1.0, 0.5, -0.2], [0.3, -1.0, 0.4]])
    trajectories = [minimum_jerk(np.zeros(2), matrix @ q, t)[0] for q in targets]
    rtg = RTG(targets, trajectories, DT, LWRParams(radius=0.12, n_phase_samples=151), DMPParams(n_kernels=15))
    q = np.array([0.03, 0.07, 0.02])
    y, tau = rtg.synthesise(q)
    assert tau == pytest.approx(1.5)
    assert np.abs(y - minimum_jerk(np.zeros(2), matrix @ q, t)[0]).max() < 1e-12  # linear in q: LWR is exact
    dmp = rtg.query(q)
    assert np.abs(dmp.goal - matrix @ q).max() < 1e-12
    with pytest.raises(ValueError, match="influence radius"):
        RTG(targets, trajectories, DT, LWRParams(radius=0.01, n_phase_samples=151)).query(q + 0.02)
    with pytest.raises(ValueError, match=r"query: expected shape \(3,\)"):
        rtg.query([0.1, 0.1])


def test_chain_jacobian_matches_finite_differences():
    chain = SerialChain(UrdfKinematics(ROBOT_URDF), "right_palm")
    q = np.array(RECOMMENDED_HOME_RIGHT)
    _, jac = chain.jacobian(q)
    eps = 1e-6
    numeric = np.column_stack([(chain.position(q + eps * e) - chain.position(q - eps * e)) / (2 * eps) for e in np.eye(7)])
    assert np.abs(numeric - jac[:3]).max() < 1e-8
    batch = np.random.default_rng(0).uniform(-2, 2, (4, 7))
    poses, jacobians = chain.jacobian(batch)
    for k in range(4):  # the single-vector path equals the batched one
        pose, jacobian = chain.jacobian(batch[k])
        assert np.abs(pose - poses[k]).max() < 1e-14 and np.abs(jacobian - jacobians[k]).max() < 1e-14
    with pytest.raises(ValueError, match=r"q: expected shape \(7,\)"):
        chain.position(np.zeros(6))


def test_ik_follows_paths_to_1e_10_m_and_is_smooth():
    chain = SerialChain(UrdfKinematics(ROBOT_URDF), "right_palm")
    q0 = np.array(RECOMMENDED_HOME_RIGHT)
    p0 = chain.position(q0)
    t = np.arange(101) * DT
    ends = p0 + np.array([[0.08, 0.05, -0.1], [0.09, 0.05, -0.1]])
    paths = np.stack([minimum_jerk(p0, end, t)[0] for end in ends])
    joints, worst = solve_paths(chain, paths, q0, IKParams())
    assert worst < 1e-10
    assert np.abs(chain.position(joints[1]) - paths[1]).max() < 1e-10
    # nearby targets give nearby joint solutions (a consistent IK)
    assert np.abs(joints[1, -1] - joints[0, -1]).max() < 0.1
