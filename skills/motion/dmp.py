"""Discrete dynamic movement primitives: Forte et al. Eqs. (1)-(4), fitted by Eqs. (7)-(9).

Notation in :mod:`skills.motion`. Every degree of freedom has its own transformation system
(1)-(2); all share the phase (3).

Integration. Between two samples the forcing term ``f`` is taken as linear in time (first-order
hold) and the linear transformation system is integrated exactly (matrix exponential of its
augmented 4x4 system, cached per ``dt / tau``). The phase is integrated exactly. A rollout is
therefore a linear recursion ``s_{j+1} = Phi s_j + G0 f_j + G1 f_{j+1}`` per degree of freedom
(run as an IIR filter), with no step-size error beyond the hold; a 2000-sample minimum-jerk demonstration is reproduced to
about 1e-6 of its amplitude (tests).

On-line use. :class:`DMPRunner` holds the state ``(y, z, x)`` and advances it by ``step(dt)``. Its
goal and weights can be replaced at any time: they move to the new values through the first-order
filter ``tau p' = alpha_g (p_new - p)`` so acceleration stays continuous; position and velocity are
states and never jump. A new ``tau`` rescales ``z`` so that ``y' = z / tau`` is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field
from scipy.linalg import expm
from scipy.signal import lfilter

from skills.check import check_finite, check_times, check_trajectory, check_vector
from skills.config import ParamGroup


class DMPParams(ParamGroup):
    """Discrete dynamic movement primitives (Forte et al. Eqs. 1-4, notation in :mod:`skills.motion`).

    ``alpha_z = 48``, ``beta_z = alpha_z / 4 = 12`` make the transformation system critically damped;
    ``alpha_x = 2`` leaves the phase at ``exp(-2) = 0.14`` at ``t = tau``, so the kernel centres
    ``c_k = exp(-alpha_x (k-1)/(N-1))`` span the demonstration; 27 kernels are the paper's choice
    for the robot reaches (its Fig. 8).
    """

    alpha_z: float = Field(48.0, gt=0, description="Spring-damper gain alpha_z of Eq. (1), dimensionless.")
    beta_z: float = Field(12.0, gt=0, description="Spring gain beta_z of Eq. (1), dimensionless (alpha_z/4: critical damping).")
    alpha_x: float = Field(2.0, gt=0, description="Phase decay alpha_x of Eq. (3), dimensionless.")
    n_kernels: int = Field(27, ge=2, description="Radial basis functions N per degree of freedom.")
    width_scale: float = Field(
        0.3, gt=0, description="Kernel widths h_k = width_scale / (c_{k+1} - c_k)^2; 0.3 (wider than 1, where neighbours "
        "cross at exp(-1/4)) halves to quarters the fit error of a 27-kernel minimum-jerk reach (bench mpg)."
    )
    alpha_g: float = Field(
        24.0, gt=0, description="Goal and weight filter of the on-line runner, tau g' = alpha_g (g_new - g), dimensionless."
    )




# ----------------------------------------------------------------------------- kernels


def kernel_centres(n_kernels: int, alpha_x: float, width_scale: float = 1.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centres ``c`` (N,) = ``exp(-alpha_x (k-1)/(N-1))`` and widths ``h`` (N,) from their spacing.

    ``h_k = width_scale / (c_{k+1} - c_k)^2`` for ``k < N`` and ``h_N = h_{N-1}``.
    """
    if n_kernels < 2:
        raise ValueError(f"n_kernels: expected >= 2, got {n_kernels}")
    centres = np.exp(-alpha_x * np.arange(n_kernels) / (n_kernels - 1))
    spacing = np.diff(centres)
    widths = np.empty(n_kernels)
    widths[:-1] = width_scale / spacing**2
    widths[-1] = widths[-2]
    return centres, widths


def basis(x: ArrayLike, centres: NDArray[np.float64], widths: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows of the regression matrix of Eq. (9): ``psi_k(x) / sum_k psi_k(x) * x``, shape (T, N)."""
    x = np.asarray(x, dtype=float).reshape(-1, 1)
    # Subtract each row's largest exponent: identical ratios, no underflow far from every centre.
    exponent = -widths * (x - centres) ** 2
    exponent -= exponent.max(axis=1, keepdims=True)
    psi = np.exp(exponent)
    return psi / psi.sum(axis=1, keepdims=True) * x


def phase(t: ArrayLike, tau: float, alpha_x: float) -> NDArray[np.float64]:
    """Phase ``x(t) = exp(-alpha_x t / tau)`` of Eq. (3) with ``x(0) = 1``."""
    return np.exp(-alpha_x * np.asarray(t, dtype=float) / tau)


@lru_cache(maxsize=256)
def _transition(dt_over_tau: float, alpha_z: float, beta_z: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact one-step matrices ``(Phi, G0, G1)`` in units where tau = 1: state (y - g, z), input f.

    With ``s = (y - g, z)``: ``s' = A s + b f`` (per unit of t / tau), ``A = [[0, 1], [-az bz, -az]]``,
    ``b = (0, 1)``; with f linear over the step, ``s1 = Phi s0 + G0 f0 + G1 f1``. The matrices for
    a general tau are the same with ``dt / tau`` and ``f`` unchanged, because (1)-(2) only depend on
    ``t / tau``.
    """
    h = dt_over_tau
    augmented = np.zeros((4, 4))
    augmented[0, 1] = 1.0
    augmented[1, 0] = -alpha_z * beta_z
    augmented[1, 1] = -alpha_z
    augmented[1, 2] = 1.0
    augmented[2, 3] = 1.0
    e = expm(augmented * h)
    phi = e[:2, :2].copy()
    g_hold = e[:2, 2].copy()  # response to a constant f over the step
    g_ramp = e[:2, 3].copy() / h  # response to df/d(t/tau) = (f1 - f0) / h
    return phi, g_hold - g_ramp, g_ramp


# ----------------------------------------------------------------------------- the primitive


@dataclass(frozen=True)
class DMP:
    """One discrete DMP for ``dof`` degrees of freedom sharing a phase.

    Attributes
    ----------
    weights : ndarray, shape (N, dof)
        Kernel weights ``w`` of Eq. (4); N must equal ``params.n_kernels``.
    goal : ndarray, shape (dof,)
        Attractor ``g``.
    y0 : ndarray, shape (dof,)
        Start position of the demonstration (the default start of a rollout).
    tau : float
        Duration, s.
    params : DMPParams
        ``alpha_z``, ``beta_z``, ``alpha_x``, ``n_kernels``, ``width_scale``, ``alpha_g``.
    """

    weights: NDArray[np.float64]
    goal: NDArray[np.float64]
    y0: NDArray[np.float64]
    tau: float
    params: DMPParams = field(default_factory=DMPParams)

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, dtype=float)
        if w.ndim != 2:
            raise ValueError(f"weights: expected shape (N, dof), got {w.shape}")
        if w.shape[0] != self.params.n_kernels:
            raise ValueError(
                f"weights: mismatched kernel count: expected {self.params.n_kernels} rows (params.n_kernels), got {w.shape[0]}"
            )
        check_finite(w, "weights")
        dof = w.shape[1]
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "goal", check_vector(self.goal, dof, "goal"))
        object.__setattr__(self, "y0", check_vector(self.y0, dof, "y0"))
        if not (np.isfinite(self.tau) and self.tau > 0):
            raise ValueError(f"tau: expected a positive duration in s, got {self.tau}")
        object.__setattr__(self, "tau", float(self.tau))

    @classmethod
    def trusted(cls, weights: NDArray[np.float64], goal: NDArray[np.float64], y0: NDArray[np.float64], tau: float,
                params: DMPParams) -> "DMP":
        """Build without validation, for arrays a model just computed (the real-time query path)."""
        dmp = object.__new__(cls)
        for name, value in (("weights", weights), ("goal", goal), ("y0", y0), ("tau", float(tau)), ("params", params)):
            object.__setattr__(dmp, name, value)
        return dmp

    @property
    def dof(self) -> int:
        return self.weights.shape[1]

    @property
    def n_kernels(self) -> int:
        return self.weights.shape[0]

    def kernels(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Centres (N,) and widths (N,)."""
        p = self.params
        return kernel_centres(p.n_kernels, p.alpha_x, p.width_scale)

    def forcing(self, x: ArrayLike) -> NDArray[np.float64]:
        """``f(x)`` of Eq. (4) for phases (T,): shape (T, dof)."""
        return basis(x, *self.kernels()) @ self.weights

    def rollout(
        self,
        dt: float,
        duration: float | None = None,
        *,
        tau: float | None = None,
        y0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        yd0: ArrayLike | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Integrate the DMP from rest (or ``yd0``) over ``duration`` (default its ``tau``).

        Parameters
        ----------
        dt : float
            Sample period, s.
        duration : float, optional
            Length of the rollout, s (``round(duration / dt) + 1`` samples).
        tau : float, optional
            Temporal scaling: run with this duration instead of the DMP's (same path, other speed).
        y0, goal : array_like, shape (dof,), optional
            Start and attractor (defaults: the DMP's).
        yd0 : array_like, shape (dof,), optional
            Start velocity (default 0).

        Returns
        -------
        t : ndarray, shape (T,)
        y, yd, ydd : ndarray, shape (T, dof)
        """
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: expected a positive period in s, got {dt}")
        tau_run = self.tau if tau is None else float(tau)
        if not (np.isfinite(tau_run) and tau_run > 0):
            raise ValueError(f"tau: expected a positive duration in s, got {tau}")
        length = tau_run if duration is None else float(duration)
        if not (np.isfinite(length) and length >= 0):
            raise ValueError(f"duration: expected >= 0 s, got {duration}")
        start = self.y0 if y0 is None else check_vector(y0, self.dof, "y0")
        g = self.goal if goal is None else check_vector(goal, self.dof, "goal")
        v0 = np.zeros(self.dof) if yd0 is None else check_vector(yd0, self.dof, "yd0")
        n = int(round(length / dt)) + 1
        t = np.arange(n) * dt
        p = self.params
        f = self.forcing(phase(t, tau_run, p.alpha_x))  # (T, dof)
        phi, g0, g1 = _transition(dt / tau_run, p.alpha_z, p.beta_z)
        # s_j = Phi s_{j-1} + v_j from a zero state, v_0 = s_0 and v_j = G0 f_{j-1} + G1 f_j: a
        # second-order IIR filter per state component (lfilter runs it in C).
        v = np.empty((2, n, self.dof))
        v[:, 0] = np.stack([start - g, tau_run * v0])
        v[:, 1:] = g0[:, None, None] * f[None, :-1] + g1[:, None, None] * f[None, 1:]
        a = np.array([1.0, -np.trace(phi), np.linalg.det(phi)])
        e = lfilter([1.0, -phi[1, 1]], a, v[0], axis=0) + lfilter([0.0, phi[0, 1]], a, v[1], axis=0)
        z = lfilter([0.0, phi[1, 0]], a, v[0], axis=0) + lfilter([1.0, -phi[0, 0]], a, v[1], axis=0)
        y = e + g
        yd = z / tau_run
        ydd = (p.alpha_z * (p.beta_z * (g - y) - z) + f) / tau_run**2
        return t, y, yd, ydd


def fit_dmp(
    t: ArrayLike,
    y: ArrayLike,
    yd: ArrayLike | None = None,
    ydd: ArrayLike | None = None,
    params: DMPParams | None = None,
) -> DMP:
    """Fit a DMP to one demonstration by the linear regressions of Eqs. (7)-(9).

    ``tau`` is the demonstration's duration ``t[-1] - t[0]``, ``g`` its last sample, ``y0`` its first.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times, s, strictly increasing.
    y : array_like, shape (T, dof)
        Positions.
    yd, ydd : array_like, shape (T, dof), optional
        Velocities and accelerations; by second-order finite differences of ``y`` when omitted.
    params : DMPParams, optional

    Raises
    ------
    ValueError
        A NaN sample, mismatched shapes, too few samples for the kernels, non-increasing times.
    """
    params = params if params is not None else DMPParams()
    y = check_trajectory(y, "y")
    t = check_times(t, y.shape[0])
    if y.shape[0] < params.n_kernels:
        raise ValueError(f"y: {y.shape[0]} samples cannot determine {params.n_kernels} kernels")
    dof = y.shape[1]
    yd = np.gradient(y, t, axis=0, edge_order=2) if yd is None else check_trajectory(yd, "yd", dof)
    ydd = np.gradient(yd, t, axis=0, edge_order=2) if ydd is None else check_trajectory(ydd, "ydd", dof)
    if yd.shape[0] != y.shape[0] or ydd.shape[0] != y.shape[0]:
        raise ValueError(f"yd, ydd: expected shape {y.shape}, got {yd.shape} and {ydd.shape}")
    tau = float(t[-1])
    g = y[-1]
    target = tau**2 * ydd - params.alpha_z * (params.beta_z * (g - y) - tau * yd)  # Eq. (7), (T, dof)
    design = basis(phase(t, tau, params.alpha_x), *kernel_centres(params.n_kernels, params.alpha_x, params.width_scale))
    weights, *_ = np.linalg.lstsq(design, target, rcond=None)  # Eq. (8) for every dof at once
    return DMP(weights, g.copy(), y[0].copy(), tau, params)


# ----------------------------------------------------------------------------- on-line runner


#: Below this kernel sum the runner re-normalises by the largest exponent (as :func:`basis` always does).
_TINY = 1e-200


class DMPRunner:
    """The DMP as a stateful system for the control loop: ``step(dt)`` advances it by ``dt`` seconds.

    Parameters
    ----------
    dmp : DMP
        Initial parameters.
    y0, yd0 : array_like, shape (dof,), optional
        Start state (default the DMP's ``y0`` at rest).

    Notes
    -----
    :meth:`set_goal` and :meth:`set_parameters` may be called between any two steps; the goal and
    weights then follow the filter ``tau p' = alpha_g (p_new - p)`` (exact per step), so the
    acceleration stays continuous; position and velocity are continuous by construction.

    ``step`` is the control loop's hot path (one call per control step). Everything in it is linear
    in the stacked rows ``(y, z, g, g_target, f0, f1)`` (dof,) each — the exact transition of
    :func:`_transition` with the goal at its filtered mid-step value, the goal filter, and the new
    velocity and acceleration — so one cached (5, 6) matrix (per ``dt`` and ``tau``) maps them to
    ``(y, z, g, yd, ydd)``. The weights in use are ``target + s * offset`` with the scalar
    ``s = exp(-alpha_g t / tau)`` since the last change, so one product of the kernel row with
    ``[target | offset | 1]`` gives the forcing term; the step's starting forcing term is the previous
    step's final one unless ``x`` or the weights were changed from outside. Same arithmetic as
    :meth:`DMP.rollout` up to rounding (tests: within 1e-10).
    """

    def __init__(self, dmp: DMP, y0: ArrayLike | None = None, yd0: ArrayLike | None = None) -> None:
        self._params = dmp.params
        self._centres, self._widths = dmp.kernels()
        c, h = self._centres, self._widths
        self._exponent_poly = np.stack([-h, 2.0 * h * c, -h * c * c], axis=1)  # -h (x - c)^2 = (x^2, x, 1) . row
        self.dof = dmp.dof
        self.tau = dmp.tau
        n = self.dof
        self._state = np.zeros((6, n))  # rows y, z, g (filtered goal), g_target, f0, f1
        self._state[0] = dmp.y0 if y0 is None else check_vector(y0, n, "y0")
        if yd0 is not None:
            self._state[1] = self.tau * check_vector(yd0, n, "yd0")
        self._state[2] = self._state[3] = dmp.goal
        self._weight_pair = self._pair(dmp.weights, np.zeros_like(dmp.weights))
        self._weight_scale = 0.0  # s: weights in use = target + s * offset
        self.x = 1.0
        self.t = 0.0
        self._key: tuple[float, float] | None = None  # (dt, tau) of _matrix
        self._matrix = np.zeros((5, 6))
        self._decay = self._keep = 0.0
        self._forcing_at: float | None = None  # the phase at which row f1 holds f for the current weights

    # --- state ---------------------------------------------------------------------------------
    @property
    def y(self) -> NDArray[np.float64]:
        return self._state[0].copy()

    @y.setter
    def y(self, value: ArrayLike) -> None:
        self._state[0] = check_vector(value, self.dof, "y")

    @property
    def z(self) -> NDArray[np.float64]:
        return self._state[1].copy()

    @z.setter
    def z(self, value: ArrayLike) -> None:
        self._state[1] = check_vector(value, self.dof, "z")

    @property
    def goal(self) -> NDArray[np.float64]:
        """The filtered attractor (dof,) in use now."""
        return self._state[2].copy()

    @property
    def weights(self) -> NDArray[np.float64]:
        """The filtered weights (N, dof) in use now."""
        n = self.dof
        return self._weight_pair[:, :n] + self._weight_scale * self._weight_pair[:, n:2 * n]

    @property
    def yd(self) -> NDArray[np.float64]:
        return self._state[1] / self.tau

    @property
    def ydd(self) -> NDArray[np.float64]:
        p, s = self._params, self._state
        return (p.alpha_z * (p.beta_z * (s[2] - s[0]) - s[1]) + self._forcing(self.x, self._weight_scale)) / self.tau**2

    def _forcing(self, x: float, scale: float) -> NDArray[np.float64]:
        """``f(x)`` (dof,) of Eq. (4) with the weights ``target + scale * offset``.

        The kernels' exponents ``-h_k (x - c_k)^2`` are one (N, 3) product with ``(x^2, x, 1)``;
        one product of the kernel row with ``[target | offset | 1]`` gives both weighted sums and
        the normaliser.
        """
        exponent = self._exponent_poly @ np.array([x * x, x, 1.0])
        psi = np.exp(exponent)
        sums = psi @ self._weight_pair
        total = float(sums[-1])
        if total < _TINY:  # far from every centre: as basis(), the ratios without underflow
            psi = np.exp(exponent - exponent.max())
            sums = psi @ self._weight_pair
            total = float(sums[-1])
        return np.array([x / total, scale * x / total]) @ sums[:-1].reshape(2, self.dof)

    # --- parameters ----------------------------------------------------------------------------
    @staticmethod
    def _pair(target: NDArray[np.float64], offset: NDArray[np.float64]) -> NDArray[np.float64]:
        """``[target | offset | 1]`` (N, 2 dof + 1): the weights in use are ``target + s * offset``."""
        return np.hstack([target, offset, np.ones((target.shape[0], 1))])

    def set_goal(self, goal: ArrayLike) -> None:
        """New attractor (dof,); the one in use moves to it through the goal filter."""
        self._state[3] = check_vector(goal, self.dof, "goal")

    def set_parameters(self, dmp: DMP) -> None:
        """New weights, goal and tau (e.g. a fresh MPG query); same kernel count and dof required."""
        if dmp.dof != self.dof:
            raise ValueError(f"dmp: expected {self.dof} degrees of freedom, got {dmp.dof}")
        if dmp.n_kernels != self._weight_pair.shape[0]:
            raise ValueError(f"dmp: mismatched kernel count: expected {self._weight_pair.shape[0]}, got {dmp.n_kernels}")
        if dmp.params != self._params:
            raise ValueError("dmp: alpha_z, beta_z, alpha_x and widths must match the running DMP's params")
        self.set_goal(dmp.goal)
        current = self.weights
        self._weight_pair = self._pair(dmp.weights, current - dmp.weights)
        self._weight_scale = 1.0
        self._forcing_at = None
        self.set_tau(dmp.tau)

    def set_tau(self, tau: float) -> None:
        """New duration, s; ``z`` is rescaled so the velocity ``z / tau`` does not jump."""
        if not (np.isfinite(tau) and tau > 0):
            raise ValueError(f"tau: expected a positive duration in s, got {tau}")
        self._state[1] *= float(tau) / self.tau
        self.tau = float(tau)

    # --- stepping ------------------------------------------------------------------------------
    def _constants(self, dt: float, tau: float) -> None:
        """The (5, 6) map from (y, z, g, g_target, f0, f1) to the new (y, z, g, yd, ydd) for ``dt`` and ``tau``."""
        p = self._params
        h = dt / tau
        phi, g0, g1 = _transition(h, p.alpha_z, p.beta_z)
        keep = float(np.exp(-p.alpha_g * h))
        goal_new = np.array([0.0, 0.0, keep, 1.0 - keep, 0.0, 0.0])
        goal_mid = np.array([0.0, 0.0, 0.5 * (1.0 + keep), 0.5 * (1.0 - keep), 0.0, 0.0])
        y_new = np.array([phi[0, 0], phi[0, 1], 0.0, 0.0, g0[0], g1[0]]) + (1.0 - phi[0, 0]) * goal_mid
        z_new = np.array([phi[1, 0], phi[1, 1], 0.0, 0.0, g0[1], g1[1]]) - phi[1, 0] * goal_mid
        f1 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        ydd = (p.alpha_z * (p.beta_z * (goal_new - y_new) - z_new) + f1) / tau**2
        self._matrix = np.stack([y_new, z_new, goal_new, z_new / tau, ydd])
        self._keep = keep
        self._decay = float(np.exp(-p.alpha_x * h))
        self._key = (dt, tau)

    def step(self, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Advance by ``dt`` s; returns the new ``(y, yd, ydd)``, each (dof,)."""
        if not (dt > 0 and dt < np.inf):
            raise ValueError(f"dt: expected a positive period in s, got {dt}")
        if self._key != (dt, self.tau):
            self._constants(dt, self.tau)
        state = self._state
        x = self.x
        if self._forcing_at == x:
            state[4] = state[5]
        else:
            state[4] = self._forcing(x, self._weight_scale)
        x_new = x * self._decay
        scale = self._weight_scale * self._keep
        state[5] = self._forcing(x_new, scale)
        out = self._matrix @ state
        state[:3] = out[:3]
        self.x, self._weight_scale, self._forcing_at = x_new, scale, x_new
        self.t += dt
        return out[0], out[3], out[4]
