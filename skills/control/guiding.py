"""Kinesthetic guiding, seed Eq. (2.1): ``tau_c = h + J^T f`` on a torque-controlled arm.

``h`` (n,) is the inverse dynamics at zero acceleration (Coriolis, centrifugal and gravity terms),
``J`` (6, n) the hand's geometric Jacobian in the base frame and ``f`` (6,) the wrench the coach
applies at the hand (force N, moment N m, base frame). A viscous term ``-D qd`` (``GuidingParams``)
stops the arm's null space from coasting once the coach lets go (FACTS: without damping it does).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.check import check_array
from skills.config import ParamGroup
from skills.control.dynamics import ArmDynamics, JointState
from skills.transforms import rotation_vector_from_matrix


class GuidingParams(ParamGroup):
    """Kinesthetic guiding, seed Eq. (2.1): ``tau = h + J^T f`` (plus viscous joint damping)."""

    joint_damping_nms: float = Field(
        1.5, ge=0, description="Viscous damping -D qd added to the law so the arm's null space does not coast, N m s/rad."
    )

#: ``kinematics(q) -> (hand2base (4, 4), jacobian (6, n))``.
HandKinematics = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]
#: ``wrench(t, state, hand2base, jacobian) -> f (6,)``: the coach's wrench at the hand, base frame.
WrenchSource = Callable[[float, JointState, NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


class GuidingController:
    """The guiding law as a steppable controller: ``step(state, dt) -> tau``.

    Parameters
    ----------
    dynamics : ArmDynamics
        ``inverse_dynamics(q, qd, 0)`` gives ``h``.
    kinematics : HandKinematics
        Hand pose and Jacobian (6, n) at ``q``.
    wrench : WrenchSource
        The external wrench ``f`` (6,) on the hand at time ``t`` (s since the controller started).
    params : GuidingParams
    torque_limit_nm : float
        Per-joint saturation, N m.
    """

    def __init__(self, dynamics: ArmDynamics, kinematics: HandKinematics, wrench: WrenchSource, params: GuidingParams,
                 torque_limit_nm: float = np.inf) -> None:
        self._dynamics = dynamics
        self._kinematics = kinematics
        self._wrench = wrench
        self._params = params
        self._limit = float(torque_limit_nm)
        self._zeros = np.zeros(dynamics.n_joints)
        self.elapsed_s = 0.0
        self.last_wrench = np.zeros(6)
        self.last_hand2base = np.eye(4)

    def step(self, state: JointState, dt: float) -> NDArray[np.float64]:
        h = self._dynamics.inverse_dynamics(state.position, state.velocity, self._zeros)
        hand2base, jacobian = self._kinematics(state.position)
        f = check_array(self._wrench(self.elapsed_s, state, hand2base, jacobian), (6,), "wrench")
        jacobian = check_array(jacobian, (6, len(state.position)), "jacobian")
        tau = h + jacobian.T @ f - self._params.joint_damping_nms * state.velocity
        self.elapsed_s += dt
        self.last_wrench = f
        self.last_hand2base = hand2base
        return np.clip(tau, -self._limit, self._limit)


def rotation_error(desired: NDArray[np.float64], actual: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector (3,) rad taking ``actual`` (3, 3) to ``desired`` (3, 3), base frame: log(R_d R_a^T)."""
    return rotation_vector_from_matrix(desired @ actual.T)
