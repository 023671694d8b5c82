"""External joint torques from proprioception: the generalised-momentum observer (De Luca et al. 2003).

With momentum ``p = H(q) qd`` the dynamics give ``p' = tau + tau_ext - h(q, qd) + H'(q) qd`` (``h``
the Coriolis, centrifugal and gravity torques), so the residual

    r = K_O ( p - p_0 - integral (tau - h + H' qd + r) dt )

follows ``r' = K_O (tau_ext - r)``: a first-order estimate of the external torque with bandwidth
``K_O``, needing no joint accelerations. ``H'`` is taken by finite differences of ``H`` between
control steps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.control.dynamics import ArmDynamics, Controller, JointState


class ObserverParams(ParamGroup):
    """Generalised-momentum observer of external joint torques."""

    gain_per_s: float = Field(
        50.0, gt=0, description="Observer gain K_O, the estimate's bandwidth, 1/s (FACTS: ~50 reads within 0.3 N m of J^T f)."
    )


class MomentumObserver:
    """Estimate ``tau_ext`` (n,) in N m each control step from the commanded torque and the joint state.

    Parameters
    ----------
    dynamics : ArmDynamics
        The arm's model (``mass_matrix`` and ``inverse_dynamics``).
    params : ObserverParams
        ``gain_per_s`` = K_O, the estimate's bandwidth in 1/s.
    """

    def __init__(self, dynamics: ArmDynamics, params: ObserverParams) -> None:
        self._dynamics = dynamics
        self._gain = params.gain_per_s
        self._offset: NDArray[np.float64] | None = None  # p_0 + integral (tau - h + H' qd + r) dt
        self._previous_mass: NDArray[np.float64] | None = None
        self.residual = np.zeros(dynamics.n_joints)

    def reset(self) -> None:
        self._offset = self._previous_mass = None
        self.residual = np.zeros(self._dynamics.n_joints)

    def update(self, state: JointState, torque: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        """Advance by ``dt`` s with the torque (n,) commanded over the last step; return the estimate (n,)."""
        q, qd = state.position, state.velocity
        bias = self._dynamics.inverse_dynamics(q, qd, np.zeros_like(q))  # h(q, qd)
        return self.update_model(self._dynamics.mass_matrix(q), bias, qd, np.asarray(torque, dtype=float), dt)

    def update_model(self, mass: NDArray[np.float64], bias: NDArray[np.float64], qd: NDArray[np.float64],
                     torque: NDArray[np.float64], dt: float, mass_changed: bool = True) -> NDArray[np.float64]:
        """:meth:`update` on this step's H (n, n) and h (n,), for a controller that evaluates them anyway.

        ``mass_changed=False`` says H is the one of the previous step (held between evaluations):
        ``H'`` is then zero, and at an evaluation ``(H_new - H_old) / dt`` integrates the jump exactly.
        """
        momentum = mass @ qd
        if self._offset is None:  # the offset starts at the first momentum
            self._offset, self._previous_mass = momentum, mass
            return self.residual
        drive = torque - bias + self.residual
        if mass_changed:
            drive += (mass - self._previous_mass) @ qd / dt
            self._previous_mass = mass
        drive *= dt
        self._offset += drive
        self.residual = self._gain * (momentum - self._offset)
        return self.residual


class ObservedController:
    """Runs a controller and keeps a :class:`MomentumObserver` up to date at the control rate.

    ``external_torque`` is the latest estimate (n,) N m; behaviours poll it between ticks.
    """

    def __init__(self, inner: Controller, observer: MomentumObserver) -> None:
        self.inner = inner
        self.observer = observer
        self._last_torque: NDArray[np.float64] | None = None

    @property
    def external_torque(self) -> NDArray[np.float64]:
        return self.observer.residual

    def step(self, state: JointState, dt: float) -> NDArray[np.float64]:
        self.observer.update(state, self._last_torque if self._last_torque is not None else np.zeros(len(state.position)), dt)
        torque = self.inner.step(state, dt)
        self._last_torque = torque
        return torque
