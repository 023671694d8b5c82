"""The kinesthetic guiding law tau = h + J^T f - D qd, on a toy arm."""

from __future__ import annotations

import numpy as np
import pytest

from skills.control.dynamics import JointState
from skills.control.guiding import GuidingController, GuidingParams, rotation_error
from skills.motion.generalize import choose_n_kernels


class ToyDynamics:
    n_joints = 3

    def inverse_dynamics(self, q, qd, qdd):
        return np.array([1.0, 2.0, 3.0]) + 0.1 * qd + qdd

    def mass_matrix(self, q):
        return np.eye(3)


def test_law_adds_gravity_jacobian_transpose_force_and_damping():
    jac = np.arange(18, dtype=float).reshape(6, 3) / 10
    wrench = np.array([1.0, -2.0, 0.5, 0.1, 0.0, -0.3])
    controller = GuidingController(ToyDynamics(), lambda q: (np.eye(4), jac), lambda t, s, pose, j: wrench,
                                   GuidingParams(joint_damping_nms=2.0))
    qd = np.array([0.1, -0.2, 0.3])
    tau = controller.step(JointState(np.zeros(3), qd, np.zeros(3)), 0.001)
    expected = np.array([1.0, 2.0, 3.0]) + 0.1 * qd + jac.T @ wrench - 2.0 * qd
    assert np.allclose(tau, expected)
    assert controller.elapsed_s == pytest.approx(0.001)


def test_rotation_error_is_the_rotation_vector():
    from scipy.spatial.transform import Rotation

    actual = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
    assert np.allclose(rotation_error(np.eye(3), actual), [-0.2, 0.1, -0.3])


def test_kernel_count_by_leave_one_out_is_where_the_score_flattens():
    assert choose_n_kernels([3, 9, 18, 27, 40], [5.0, 1.0, 0.52, 0.5, 0.5]) == 18
    with pytest.raises(ValueError, match="equal non-zero lengths"):
        choose_n_kernels([3, 4], [1.0])
