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

from skills.control.dynamics import ArmDynamics, Controller, JointState
from skills.params import ObserverParams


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
        self._integral: NDArray[np.float64] | None = None
        self._p0: NDArray[np.float64] | None = None
        self._previous_mass: NDArray[np.float64] | None = None
        self.residual = np.zeros(dynamics.n_joints)

    def reset(self) -> None:
        self._integral = self._p0 = self._previous_mass = None
        self.residual = np.zeros(self._dynamics.n_joints)

    def update(self, state: JointState, torque: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        """Advance by ``dt`` s with the torque (n,) commanded over the last step; return the estimate (n,)."""
        q, qd = state.position, state.velocity
        mass = self._dynamics.mass_matrix(q)
        momentum = mass @ qd
        if self._p0 is None:
            self._p0 = momentum
            self._integral = np.zeros_like(momentum)
            self._previous_mass = mass
            return self.residual
        mass_rate = (mass - self._previous_mass) / dt
        bias = self._dynamics.inverse_dynamics(q, qd, np.zeros_like(q))  # h(q, qd)
        self._integral += (np.asarray(torque, dtype=float) - bias + mass_rate @ qd + self.residual) * dt
        self.residual = self._gain * (momentum - self._p0 - self._integral)
        self._previous_mass = mass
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
