"""RTG: raw-trajectory generalisation by locally weighted regression (Ude et al. 2010, as Forte et al. describe it).

The example trajectories are kept in memory, time-normalised to ``n_phase_samples`` samples over
``s = t / tau`` in [0, 1], with their durations. A query ``q`` (m,) weights the examples by a tricube
kernel of ``||q - q_i|| / radius`` (the influence radius) and fits, for every sample and degree of
freedom and for the duration, a locally linear model ``y(q_i) ~ b0 + b^T (q_i - q)`` by weighted
least squares; ``b0`` is the synthesised trajectory. A DMP is then fitted to it (Eqs. 7-9). All of
this happens at query time, which is what makes RTG slow compared to MPG.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from skills.check import check_queries, check_trajectory, check_vector
from skills.config import ParamGroup
from skills.motion.dmp import DMP, DMPParams, fit_dmp


class LWRParams(ParamGroup):
    """RTG, the baseline of Ude et al. (2010): locally weighted regression over raw trajectories."""

    radius: float = Field(
        0.06, gt=0, description="Influence radius of the tricube weights, in query units (m for reach targets)."
    )
    n_phase_samples: int = Field(
        2000, ge=10, description="Samples of each time-normalised trajectory kept in memory (the paper's 4 s at 500 Hz)."
    )


class RTG:
    """Locally weighted regression over raw time-normalised trajectories, then a DMP fit.

    Parameters
    ----------
    queries : array_like, shape (M, m)
    trajectories : list of array_like, each (T_i, dof)
        Positions sampled at ``dt``.
    dt : float
        Sample period of the trajectories, s.
    params : LWRParams
        ``radius`` (influence radius, query units) and ``n_phase_samples``.
    dmp_params : DMPParams
        The DMP fitted to the synthesised trajectory.
    """

    def __init__(self, queries: ArrayLike, trajectories: list[ArrayLike], dt: float, params: LWRParams | None = None,
                 dmp_params: DMPParams | None = None) -> None:
        self.params = params if params is not None else LWRParams()
        self.dmp_params = dmp_params if dmp_params is not None else DMPParams()
        self.queries = check_queries(queries)
        if len(trajectories) != len(self.queries):
            raise ValueError(f"trajectories: expected {len(self.queries)} (one per query), got {len(trajectories)}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: expected a positive period in s, got {dt}")
        s = np.linspace(0.0, 1.0, self.params.n_phase_samples)
        data, taus, dof = [], [], None
        for i, trajectory in enumerate(trajectories):
            y = check_trajectory(trajectory, f"trajectories[{i}]", dof)
            dof = y.shape[1]
            own = np.linspace(0.0, 1.0, len(y))
            data.append(np.column_stack([np.interp(s, own, y[:, d]) for d in range(dof)]))
            taus.append((len(y) - 1) * dt)
        self.dof = int(dof)
        self.dt = float(dt)
        self._s = s
        self._data = np.stack(data).reshape(len(data), -1)  # (M, S * dof)
        self._taus = np.array(taus)

    def synthesise(self, q: ArrayLike, exclude: int | None = None) -> tuple[NDArray[np.float64], float]:
        """The locally weighted trajectory (S, dof) over normalised time and its duration, s.

        ``exclude`` leaves one example out (leave-one-out cross-validation).
        """
        m = self.queries.shape[1]
        q = check_vector(q, m, "query")
        offsets = self.queries - q
        distance = np.linalg.norm(offsets, axis=1) / self.params.radius
        if exclude is not None:
            distance[exclude] = np.inf
        near = np.flatnonzero(distance < 1.0)
        if len(near) < m + 1:
            raise ValueError(
                f"query {q.tolist()}: only {len(near)} examples within the influence radius {self.params.radius} "
                f"(a local linear model needs {m + 1})"
            )
        weight = (1.0 - distance[near] ** 3) ** 3
        design = np.column_stack([np.ones(len(near)), offsets[near]])
        weighted = design * weight[:, None]
        gram = weighted.T @ design
        rhs = weighted.T @ np.column_stack([self._data[near], self._taus[near]])
        beta0 = np.linalg.solve(gram, rhs)[0]
        return beta0[:-1].reshape(len(self._s), self.dof), float(beta0[-1])

    def query(self, q: ArrayLike, y0: ArrayLike | None = None, exclude: int | None = None) -> DMP:
        """The generalised DMP for query ``q`` (m,): synthesise the trajectory, then fit Eqs. (7)-(9)."""
        y, tau = self.synthesise(q, exclude)
        dmp = fit_dmp(self._s * tau, y, params=self.dmp_params)
        if y0 is not None:
            dmp = DMP(dmp.weights, dmp.goal, y0, dmp.tau, dmp.params)
        return dmp
