"""Joint-space computed-torque control, seed Eq. (2.2): ``tau = H (qdd_d + Kv e' + Kp e) + h``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from skills.control.dynamics import ArmDynamics, JointState
from skills.params import ControlParams


@dataclass(frozen=True)
class JointSetpoint:
    """Desired joint positions (n,) rad, velocities (n,) rad/s and accelerations (n,) rad/s^2."""

    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    acceleration: NDArray[np.float64]


class JointReference(Protocol):
    """A desired joint motion, sampled by time since the controller started, s."""

    def sample(self, t: float) -> JointSetpoint: ...


class HoldPosture:
    """A constant reference: hold ``position`` (n,) rad with zero velocity and acceleration."""

    def __init__(self, position: NDArray[np.float64]) -> None:
        self._setpoint = JointSetpoint(
            np.asarray(position, dtype=float).copy(), np.zeros(len(position)), np.zeros(len(position))
        )

    def sample(self, t: float) -> JointSetpoint:
        return self._setpoint


class ComputedTorqueController:
    """Track a :class:`JointReference` with the inverse-dynamics law of seed Eq. (2.2).

    ``H (qdd_d + Kv e' + Kp e) + h`` is one inverse-dynamics evaluation at the commanded
    acceleration, so the mass matrix is never formed explicitly. Torques are clipped to
    ``params.torque_limit_nm``.

    Parameters
    ----------
    dynamics : ArmDynamics
        The arm's rigid-body model.
    reference : JointReference
        What to track; sampled at the controller's own elapsed time.
    params : ControlParams
        Gains ``kp`` (s^-2), ``kv`` (s^-1) and the torque limit.
    """

    def __init__(self, dynamics: ArmDynamics, reference: JointReference, params: ControlParams) -> None:
        self._dynamics = dynamics
        self._reference = reference
        self._params = params
        self._elapsed_s = 0.0
        self.last_error = np.zeros(dynamics.n_joints)

    @property
    def elapsed_s(self) -> float:
        return self._elapsed_s

    def step(self, state: JointState, dt: float) -> NDArray[np.float64]:
        setpoint = self._reference.sample(self._elapsed_s)
        error = setpoint.position - state.position
        error_rate = setpoint.velocity - state.velocity
        command = setpoint.acceleration + self._params.kv * error_rate + self._params.kp * error
        torque = self._dynamics.inverse_dynamics(state.position, state.velocity, command)
        self._elapsed_s += dt
        self.last_error = error
        limit = self._params.torque_limit_nm
        return np.minimum(np.maximum(torque, -limit), limit)
