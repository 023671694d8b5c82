"""What a controller may ask of an arm's rigid-body model, and the joint state it acts on.

The simulator adapter implements :class:`ArmDynamics` from the robot model; tests implement it with
closed-form toy dynamics. Controllers are steppables: ``step(state, dt) -> torques``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class JointState:
    """Joint positions (n,) in rad, velocities (n,) in rad/s and last commanded efforts (n,) in N m."""

    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]


class ArmDynamics(Protocol):
    """Rigid-body dynamics ``tau = H(q) qdd + h(q, qd)`` of one arm, the rest of the robot at rest."""

    @property
    def n_joints(self) -> int: ...

    def inverse_dynamics(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], qdd: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Torques (n,) in N m that produce ``qdd`` at state ``(q, qd)``: ``H qdd + h``."""
        ...

    def mass_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Joint-space inertia matrix H (n, n) in kg m^2."""
        ...


class Controller(Protocol):
    """A joint-torque controller stepped at the control rate by the robot adapter."""

    def step(self, state: JointState, dt: float) -> NDArray[np.float64]:
        """Torques (n,) in N m for the next ``dt`` seconds."""
        ...
