"""Joint-space computed-torque control, seed Eq. (2.2): ``tau = H (qdd_d + Kv e' + Kp e) + h``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.control.dynamics import ArmDynamics, JointState


class ControlParams(ParamGroup):
    """Joint-space computed-torque control (seed Eq. 2.2) of each arm.

    The gains give a critically damped error dynamics ``e'' + kv e' + kp e = 0`` per joint. The
    seed gives no numbers; ``kp = 400 s^-2`` (natural frequency 20 rad/s) tracks a reach within
    about 1e-3 rad at 1 kHz on the iiwa model and is stiff enough for reaching.
    """

    control_hz: float = Field(1000.0, gt=0, description="Control and physics rate in Hz.")
    kp: float = Field(400.0, gt=0, description="Stiffness gain in s^-2 (rad/s^2 per rad).")
    kv: float = Field(40.0, gt=0, description="Damping gain in s^-1 (rad/s^2 per rad/s).")
    torque_limit_nm: float = Field(
        300.0, gt=0, description="Per-joint torque saturation in N m (iiwa URDF effort limit)."
    )
    inertia_period_s: float = Field(
        0.005, gt=0, description="The reaching controller re-evaluates the joint-space inertia H(q) this often and holds it in "
        "between (h(q, qd) every step), s (ours: H changes by about 1 % in 5 ms of a fast reach)."
    )
    batched_adapter: bool = Field(
        True, description="The simulator's arms share one inverse-dynamics call per physics step (the arm that calls first also "
        "gets the others' h(q, qd), the same numbers as their own calls) and command their torques in one call; false: one call "
        "of each per arm, the old path (ours: `bench reach` times both in one run)."
    )
    lean_step: bool = Field(
        True, description="The 1 kHz step with fewer small-array operations: the computed-torque law on the joints' plain "
        "floats (the same IEEE operations in the same order as the arrays), the simulator's joint state read and handed to the "
        "controllers without copies: the same torques bit for bit (tests/skills/test_lean_step.py); false: the array path "
        "(the old path). Measured side by side in one run: README, issue 16's performance section."
    )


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
        self._lean = params.lean_step
        # A model that takes the acceleration as a plain list (the simulator's adapter) is handed the list itself.
        self._list_ok = bool(getattr(dynamics, "accepts_list_acceleration", False))
        self._kp, self._kv, self._limit = float(params.kp), float(params.kv), float(params.torque_limit_nm)
        self._last_error: NDArray[np.float64] | list[float] = np.zeros(dynamics.n_joints)

    @property
    def last_error(self) -> NDArray[np.float64]:
        """The last step's position error (n,) rad."""
        if isinstance(self._last_error, list):
            self._last_error = np.array(self._last_error)
        return self._last_error

    @property
    def elapsed_s(self) -> float:
        return self._elapsed_s

    def step(self, state: JointState, dt: float) -> NDArray[np.float64]:
        if self._lean:
            return self._lean_step(state, dt)
        setpoint = self._reference.sample(self._elapsed_s)
        error = setpoint.position - state.position
        error_rate = setpoint.velocity - state.velocity
        command = setpoint.acceleration + self._params.kv * error_rate + self._params.kp * error
        torque = self._dynamics.inverse_dynamics(state.position, state.velocity, command)
        self._elapsed_s += dt
        self._last_error = error
        limit = self._params.torque_limit_nm
        return np.minimum(np.maximum(torque, -limit), limit)

    def _lean_step(self, state: JointState, dt: float) -> NDArray[np.float64]:
        """:meth:`step` on plain floats: ``(qdd_d + kv (qd_d - qd)) + kp (q_d - q)`` per joint, the array path's operations
        in its order (IEEE doubles either way), so the same command and torques bit for bit."""
        setpoint = self._reference.sample(self._elapsed_s)
        kp, kv = self._kp, self._kv
        q, qd = state.position.tolist(), state.velocity.tolist()
        error = [r - x for r, x in zip(setpoint.position.tolist(), q)]
        command = [a + kv * (r - v) + kp * e
                   for a, r, v, e in zip(setpoint.acceleration.tolist(), setpoint.velocity.tolist(), qd, error)]
        torque = self._dynamics.inverse_dynamics(state.position, state.velocity, command if self._list_ok else np.array(command))
        self._elapsed_s += dt
        self._last_error = error
        limit = self._limit
        return np.minimum(np.maximum(torque, -limit), limit)
