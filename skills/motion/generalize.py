"""MPG: movement-primitive generalisation by Gaussian process regression (Forte et al. Sec. 2.2).

A :class:`TrajectoryDatabase` holds ``M`` examples ``(q_i; w_i, g_i, tau_i)`` (Eq. 10). A
:class:`GaussianProcess` with one ARD squared-exponential kernel shared by every output (the
matrix ``K(Q, Q) + sigma_n^2 I`` depends on the queries only, Sec. 2.2) maps a query to all DMP
parameters at once. Its hyperparameters maximise the log marginal likelihood summed over the
standardised outputs, with restarts; the Cholesky factor, ``Z = (K + sigma_n^2 I)^-1 Y`` (Eq. 15)
and ``(K + sigma_n^2 I)^-1`` are precomputed, so a query (Eq. 16) is one kernel vector times one
precomputed (M, P + M) matrix: the means of all P outputs and the predictive variance together.

:func:`l1ocv` is the leave-one-out cross-validation of Sec. 3.1 with closed-form GP leave-one-out
means (Rasmussen & Williams Eq. 5.12) at the full-data hyperparameters.

Files: :meth:`MPG.save` / :meth:`MPG.load` write one ``.npz`` atomically (temporary file and
rename) with ``format_version`` and the parameters that made it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from skills.check import check_array, check_finite, check_queries, check_vector
from skills.config import ParamGroup
from skills.motion.dmp import DMP, DMPParams


class GPParams(ParamGroup):
    """Gaussian process regression from task queries to DMP parameters (MPG, Eqs. 11-16).

    One ARD squared-exponential kernel shared by all outputs (every output standardised), its
    hyperparameters found by maximising the summed log marginal likelihood with restarts.
    """

    n_restarts: int = Field(4, ge=0, description="Random restarts of the hyperparameter search beyond the first.")
    seed: int = Field(0, ge=0, description="Seeds the restarts' starting points.")
    length_scale_bounds: tuple[float, float] = Field(
        (0.05, 50.0), description="Bounds on each length scale, as multiples of the queries' spread along it."
    )
    signal_variance_bounds: tuple[float, float] = Field(
        (1e-2, 1e3), description="Bounds on sigma_f^2 of the standardised outputs."
    )
    noise_variance_bounds: tuple[float, float] = Field(
        (1e-12, 1e-1), description="Bounds on sigma_n^2 of the standardised outputs."
    )
    jitter: float = Field(1e-12, ge=0, description="Added to the kernel diagonal for the Cholesky factor (standardised units).")
    far_std_ratio: float = Field(
        0.5, gt=0, le=1, description="A query whose predictive std exceeds this fraction of sigma_f is flagged as far from the data."
    )
    max_iterations: int = Field(200, ge=1, description="L-BFGS-B iterations per start.")
    min_output_std: float = Field(
        1e-9, ge=0, description="Floor on the spread an output is divided by when standardised (its units): a joint "
        "that does not move the hand (the iiwa's last, for a position query) is constant up to rounding, and scaling "
        "that rounding to unit variance would make the GP explain it as noise."
    )

FORMAT_VERSION = 1
_LOG_2PI = float(np.log(2 * np.pi))


# ----------------------------------------------------------------------------- the database


@dataclass(frozen=True)
class TrajectoryDatabase:
    """Examples ``(q_i; w_i, g_i, tau_i)`` of one skill, all DMPs with the same kernels.

    Attributes
    ----------
    queries : ndarray, shape (M, m)
    weights : ndarray, shape (M, N, dof)
    goals : ndarray, shape (M, dof)
    taus : ndarray, shape (M,)
    starts : ndarray, shape (M, dof)
        Start of each example (a generalised DMP starts where the robot is; their mean is the default).
    dmp_params : DMPParams
    """

    queries: NDArray[np.float64]
    weights: NDArray[np.float64]
    goals: NDArray[np.float64]
    taus: NDArray[np.float64]
    starts: NDArray[np.float64]
    dmp_params: DMPParams = field(default_factory=DMPParams)

    def __post_init__(self) -> None:
        q = check_queries(self.queries)
        w = np.asarray(self.weights, dtype=float)
        n = q.shape[0]
        if w.ndim != 3 or w.shape[0] != n:
            raise ValueError(f"weights: expected shape ({n}, N, dof), got {w.shape}")
        if w.shape[1] != self.dmp_params.n_kernels:
            raise ValueError(f"weights: mismatched kernel count: expected {self.dmp_params.n_kernels}, got {w.shape[1]}")
        dof = w.shape[2]
        arrays = {"weights": w, "goals": np.asarray(self.goals, dtype=float), "taus": np.asarray(self.taus, dtype=float),
                  "starts": np.asarray(self.starts, dtype=float)}
        shapes = {"weights": w.shape, "goals": (n, dof), "taus": (n,), "starts": (n, dof)}
        for name, array in arrays.items():
            check_array(array, shapes[name], name)
        if np.any(arrays["taus"] <= 0):
            raise ValueError("taus: durations must be positive")
        object.__setattr__(self, "queries", q)
        for name, array in arrays.items():
            object.__setattr__(self, name, array)

    @classmethod
    def from_dmps(cls, queries: ArrayLike, dmps: list[DMP]) -> "TrajectoryDatabase":
        """Build from fitted DMPs (same params, kernel count and dof) and their queries (M, m)."""
        if not dmps:
            raise ValueError("dmps: expected at least one DMP")
        first = dmps[0]
        for i, dmp in enumerate(dmps):
            if dmp.n_kernels != first.n_kernels:
                raise ValueError(f"dmps[{i}]: mismatched kernel count: {dmp.n_kernels} against {first.n_kernels}")
            if dmp.dof != first.dof:
                raise ValueError(f"dmps[{i}]: {dmp.dof} degrees of freedom against {first.dof}")
            if dmp.params != first.params:
                raise ValueError(f"dmps[{i}]: DMP params differ from dmps[0]'s")
        return cls(np.asarray(queries, dtype=float), np.stack([d.weights for d in dmps]), np.stack([d.goal for d in dmps]),
                   np.array([d.tau for d in dmps]), np.stack([d.y0 for d in dmps]), first.params)

    @property
    def size(self) -> int:
        return self.queries.shape[0]

    @property
    def dof(self) -> int:
        return self.weights.shape[2]

    def outputs(self) -> NDArray[np.float64]:
        """GP targets (M, P): the weights (row-major N x dof), then the goal (dof), then tau."""
        return np.hstack([self.weights.reshape(self.size, -1), self.goals, self.taus[:, None]])

    def dmp_from_outputs(self, outputs: NDArray[np.float64], y0: ArrayLike | None = None) -> DMP:
        n, dof = self.dmp_params.n_kernels, self.dof
        weights = outputs[: n * dof].reshape(n, dof)
        goal = outputs[n * dof : n * dof + dof]
        tau = max(float(outputs[-1]), 1e-6)
        start = self.starts.mean(axis=0) if y0 is None else y0
        return DMP.trusted(weights, goal, np.asarray(start, dtype=float), tau, self.dmp_params)

    def subset(self, keep: NDArray[np.intp] | NDArray[np.bool_]) -> "TrajectoryDatabase":
        return TrajectoryDatabase(self.queries[keep], self.weights[keep], self.goals[keep], self.taus[keep], self.starts[keep],
                                  self.dmp_params)


# ----------------------------------------------------------------------------- GP regression


@dataclass(frozen=True)
class GPHyperparameters:
    """ARD squared-exponential kernel: length scales (m,) in query units, sigma_f^2 and sigma_n^2 (standardised outputs)."""

    length_scales: NDArray[np.float64]
    signal_variance: float
    noise_variance: float

    def as_dict(self) -> dict[str, Any]:
        return {"length_scales": [float(v) for v in self.length_scales], "signal_variance": float(self.signal_variance),
                "noise_variance": float(self.noise_variance)}


def ard_kernel(a: NDArray[np.float64], b: NDArray[np.float64], hyper: GPHyperparameters) -> NDArray[np.float64]:
    """``sigma_f^2 exp(-1/2 sum_d (a_d - b_d)^2 / l_d^2)`` for rows of a (n, m) and b (k, m): (n, k)."""
    sa, sb = a / hyper.length_scales, b / hyper.length_scales
    sq = (sa**2).sum(1)[:, None] + (sb**2).sum(1)[None, :] - 2 * sa @ sb.T
    return hyper.signal_variance * np.exp(-0.5 * np.maximum(sq, 0.0))


def _negative_lml(theta: NDArray[np.float64], q: NDArray[np.float64], y: NDArray[np.float64],
                  sqdist: NDArray[np.float64], jitter: float) -> tuple[float, NDArray[np.float64]]:
    """Negative summed log marginal likelihood of standardised outputs y (M, P) and its gradient.

    ``theta = (log l_1..l_m, log sigma_f^2, log sigma_n^2)``; ``sqdist`` (m, M, M) the per-axis squared distances.
    """
    n, p = y.shape
    m = q.shape[1]
    ls2 = np.exp(2 * theta[:m])
    sf2, sn2 = np.exp(theta[m]), np.exp(theta[m + 1])
    kf = sf2 * np.exp(-0.5 * np.tensordot(1.0 / ls2, sqdist, axes=1))
    k = kf + (sn2 + jitter) * np.eye(n)
    try:
        factor = cho_factor(k, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return 1e25, np.zeros_like(theta)
    alpha = cho_solve(factor, y, check_finite=False)
    log_det = 2.0 * np.log(np.diag(factor[0])).sum()
    nlml = 0.5 * float(np.sum(y * alpha)) + 0.5 * p * log_det + 0.5 * n * p * _LOG_2PI
    k_inv = cho_solve(factor, np.eye(n), check_finite=False)
    inner = alpha @ alpha.T - p * k_inv  # dLML/dK = inner / 2
    grad = np.empty_like(theta)
    for d in range(m):
        grad[d] = -0.5 * np.sum(inner * kf * sqdist[d] / ls2[d])
    grad[m] = -0.5 * np.sum(inner * kf)
    grad[m + 1] = -0.5 * np.trace(inner) * sn2
    return nlml, grad


class GaussianProcess:
    """GP regression of P outputs on m-dimensional queries with one shared ARD kernel.

    Outputs are standardised (mean and population std per output, as scikit-learn's
    ``normalize_y=True``, with the std floored at ``params.min_output_std``); the predictive standard deviation returned is that of the latent
    function in output units.

    Parameters
    ----------
    queries : array_like, shape (M, m)
    outputs : array_like, shape (M, P)
    params : GPParams
    hyper : GPHyperparameters, optional
        Fixed hyperparameters; when omitted they maximise the log marginal likelihood.
    """

    def __init__(self, queries: ArrayLike, outputs: ArrayLike, params: GPParams | None = None,
                 hyper: GPHyperparameters | None = None) -> None:
        self.params = params if params is not None else GPParams()
        q = check_queries(queries)
        y = np.asarray(outputs, dtype=float)
        if y.ndim != 2 or y.shape[0] != q.shape[0]:
            raise ValueError(f"outputs: expected shape ({q.shape[0]}, P), got {y.shape}")
        check_finite(y, "outputs")
        if q.shape[0] < 2:
            raise ValueError(f"queries: expected at least 2 examples, got {q.shape[0]}")
        self.queries = q
        self.m = q.shape[1]
        self.y_mean = y.mean(axis=0)
        std = y.std(axis=0)
        floor = max(self.params.min_output_std, np.finfo(float).tiny)
        self.y_std = np.where(std > floor, std, floor)
        self._y = (y - self.y_mean) / self.y_std
        self.log_marginal_likelihood: float | None = None
        self.hyper = hyper if hyper is not None else self._optimise()
        self._precompute()

    # --- fitting -------------------------------------------------------------------------------
    def _optimise(self) -> GPHyperparameters:
        q, p = self.queries, self.params
        spread = np.ptp(q, axis=0)
        spread = np.where(spread > 0, spread, 1.0)
        sqdist = (q[None, :, :] - q[:, None, :]).transpose(2, 0, 1) ** 2  # (m, M, M)
        lo = np.concatenate([np.log(spread * p.length_scale_bounds[0]),
                             [np.log(p.signal_variance_bounds[0]), np.log(p.noise_variance_bounds[0])]])
        hi = np.concatenate([np.log(spread * p.length_scale_bounds[1]),
                             [np.log(p.signal_variance_bounds[1]), np.log(p.noise_variance_bounds[1])]])
        rng = np.random.default_rng(p.seed)
        starts = [np.concatenate([np.log(spread * 0.5), [0.0, np.log(max(p.noise_variance_bounds[0], 1e-6))]])]
        starts += [rng.uniform(lo, hi) for _ in range(p.n_restarts)]
        best: tuple[float, NDArray[np.float64]] | None = None
        # One BLAS thread: the matrices are small (M of tens to hundreds), and OpenBLAS's threads cost far more
        # than they save on a shared machine (27x the CPU time for M = 72 on a loaded 2-core machine).
        with threadpool_limits(limits=1, user_api="blas"):
            for start in starts:
                result = minimize(_negative_lml, np.clip(start, lo, hi), args=(q, self._y, sqdist, p.jitter), jac=True,
                                  method="L-BFGS-B", bounds=list(zip(lo, hi)), options={"maxiter": p.max_iterations})
                if np.isfinite(result.fun) and (best is None or result.fun < best[0]):
                    best = (float(result.fun), result.x)
        assert best is not None
        self.log_marginal_likelihood = -best[0]
        theta = best[1]
        return GPHyperparameters(np.exp(theta[: self.m]), float(np.exp(theta[self.m])), float(np.exp(theta[self.m + 1])))

    def _precompute(self) -> None:
        h = self.hyper
        if h.length_scales.shape != (self.m,):
            raise ValueError(f"hyper.length_scales: expected shape ({self.m},), got {h.length_scales.shape}")
        k = ard_kernel(self.queries, self.queries, h) + (h.noise_variance + self.params.jitter) * np.eye(len(self.queries))
        self._chol = np.linalg.cholesky(k)
        # L^-1 from the triangular solve of the batched predict: k*^T K^-1 k* = |L^-1 k*|^2, a sum of squares
        # that keeps the variance positive inside the data where an explicit K^-1 cancels to <= 0.
        chol_inv = solve_triangular(self._chol, np.eye(len(k)), lower=True)
        self.z = cho_solve((self._chol, True), self._y)  # Eq. (15), standardised (M, P)
        # One product gives everything: k* @ [Z * std | L^-T] -> means (P) and (L^-1 k*)^T (M).
        # Column-major, as before: each output is then one dot product of k* with a contiguous column,
        # so the means do not depend on what the other columns hold (bit-identical to the K^-1 layout).
        self._combined = np.asfortranarray(np.hstack([self.z * self.y_std, chol_inv.T]))
        self._p = self._y.shape[1]
        self._scaled_queries = self.queries / h.length_scales
        # log k(q*, q_i) = Qs_i . qs - (|Qs_i|^2 / 2 - log sigma_f^2) - |qs|^2 / 2, with Qs = Q / l, qs = q* / l.
        self._half_sq = 0.5 * (self._scaled_queries**2).sum(axis=1) - np.log(h.signal_variance)
        self._inv_ls = 1.0 / h.length_scales
        self._far_var = (self.params.far_std_ratio**2) * h.signal_variance

    # --- queries -------------------------------------------------------------------------------
    def kernel_vector(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``k(q*, q_i)`` (M,) for one query (m,)."""
        scaled = q * self._inv_ls
        return np.exp(self._scaled_queries @ scaled - self._half_sq - 0.5 * float(scaled @ scaled))

    def predict_one(self, q: ArrayLike) -> tuple[NDArray[np.float64], float, bool]:
        """Mean (P,), latent std in standardised units (the same factor for every output), far flag.

        Raises
        ------
        ValueError
            If ``q`` is not a finite vector of the queries' dimension m.
        """
        # checked inline rather than by skills.check: one query per control cycle, and the finiteness
        # test rides on the norm the kernel needs anyway (same messages as check_vector)
        q = np.asarray(q, dtype=float)
        if q.shape != (self.m,):
            raise ValueError(f"query: expected shape ({self.m},), got {q.shape}")
        scaled = q * self._inv_ls
        norm = float(scaled @ scaled)
        if not math.isfinite(norm):
            raise ValueError("query: contains NaN or infinity")
        k = np.exp(self._scaled_queries @ scaled - self._half_sq - 0.5 * norm)
        both = k @ self._combined
        mean = self.y_mean + both[: self._p]
        v = both[self._p :]
        var = self.hyper.signal_variance - float(v @ v)
        return mean, math.sqrt(var) if var > 0 else 0.0, var > self._far_var

    def predict(self, queries: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Means (n, P) and latent standard deviations (n, P) in output units for queries (n, m)."""
        q = check_queries(queries, self.m, "queries")
        k = ard_kernel(q, self.queries, self.hyper)
        mean = self.y_mean + (k @ self.z) * self.y_std
        v = solve_triangular(self._chol, k.T, lower=True)
        var = np.maximum(self.hyper.signal_variance - (v**2).sum(axis=0), 0.0)
        return mean, np.sqrt(var)[:, None] * self.y_std[None, :]

    def loo_means(self) -> NDArray[np.float64]:
        """Leave-one-out predictive means (M, P) at these hyperparameters (R&W Eq. 5.12)."""
        eye = np.eye(len(self.queries))
        k_inv = cho_solve((self._chol, True), eye)
        loo = self._y - self.z / np.diag(k_inv)[:, None]
        return self.y_mean + loo * self.y_std


# ----------------------------------------------------------------------------- MPG


@dataclass(frozen=True)
class Generalized:
    """Answer to one MPG query: the DMP, the predictive std (factor of each output's spread) and a far flag."""

    dmp: DMP
    std: float
    far: bool


class MPG:
    """Movement-primitive generalisation: ``q -> (w, g, tau)`` by GP regression over a database.

    Parameters
    ----------
    database : TrajectoryDatabase
    params : GPParams
    hyper : GPHyperparameters, optional
        Reuse these instead of maximising the marginal likelihood.
    query_names : sequence of str, optional
        The named signals the query is made of, in order (:mod:`skills.motion.select`); None for a
        model made before queries were named (its users know the hand-chosen layout).
    """

    def __init__(self, database: TrajectoryDatabase, params: GPParams | None = None,
                 hyper: GPHyperparameters | None = None, query_names: tuple[str, ...] | list[str] | None = None) -> None:
        if query_names is not None and len(query_names) != database.queries.shape[1]:
            raise ValueError(f"query_names: expected {database.queries.shape[1]} names (the query's dimension), got {len(query_names)}")
        self.query_names = None if query_names is None else tuple(query_names)
        self.database = database
        self.params = params if params is not None else GPParams()
        self.gp = GaussianProcess(database.queries, database.outputs(), self.params, hyper)
        self._default_start = database.starts.mean(axis=0)

    @property
    def query_dim(self) -> int:
        return self.database.queries.shape[1]

    def query_outputs(self, q: ArrayLike) -> tuple[NDArray[np.float64], float, bool]:
        """Raw outputs (P,) of Eq. (16) for a query (m,), the predictive std (standardised) and the far flag."""
        return self.gp.predict_one(q)

    def query(self, q: ArrayLike, y0: ArrayLike | None = None) -> Generalized:
        """The generalised DMP for query ``q`` (m,), starting at ``y0`` (dof,) (default: mean example start)."""
        outputs, std, far = self.gp.predict_one(q)
        start = self._default_start if y0 is None else check_vector(y0, self.database.dof, "y0")
        return Generalized(self.database.dmp_from_outputs(outputs, start), std, far)

    def goal(self, q: ArrayLike) -> NDArray[np.float64]:
        """Only the generalised goal g (dof,)."""
        n, dof = self.database.dmp_params.n_kernels, self.database.dof
        return self.gp.predict_one(q)[0][n * dof : n * dof + dof]

    # --- files ---------------------------------------------------------------------------------
    def save(self, path: str | Path, config: dict[str, Any] | None = None) -> Path:
        """Write database, hyperparameters and ``config`` (JSON-able) to ``path`` (.npz) atomically."""
        db = self.database
        meta = {
            "format_version": FORMAT_VERSION,
            "kind": "mpg",
            "dmp_params": db.dmp_params.model_dump(),
            "gp_params": self.params.model_dump(),
            "hyper": self.gp.hyper.as_dict(),
            "query_names": None if self.query_names is None else list(self.query_names),
            "config": config or {},
        }
        return save_npz_atomic(path, meta, queries=db.queries, weights=db.weights, goals=db.goals, taus=db.taus,
                               starts=db.starts)

    @classmethod
    def load(cls, path: str | Path) -> "MPG":
        """Read a file written by :meth:`save`; the factorisation is recomputed (bit-identical queries)."""
        meta, arrays = load_npz(path, "mpg")
        dmp_params = DMPParams(**meta["dmp_params"])
        database = TrajectoryDatabase(arrays["queries"], arrays["weights"], arrays["goals"], arrays["taus"], arrays["starts"],
                                      dmp_params)
        h = meta["hyper"]
        hyper = GPHyperparameters(np.asarray(h["length_scales"], dtype=float), h["signal_variance"], h["noise_variance"])
        model = cls(database, GPParams(**meta["gp_params"]), hyper, meta.get("query_names"))
        model.config = meta.get("config", {})
        return model


def save_npz_atomic(path: str | Path, meta: dict[str, Any], **arrays: NDArray[Any]) -> Path:
    """``np.savez`` of ``arrays`` plus ``meta`` (JSON, with its ``format_version``) through a temporary file and a rename."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would make a store that others cannot read
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
            handle.flush()
            os.fsync(handle.fileno())  # the rename must not publish a file whose data is still in flight
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_npz(path: str | Path, kind: str) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """Read a file of :func:`save_npz_atomic`; ValueError if it is of another kind or format version."""
    with np.load(Path(path), allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        arrays = {k: data[k] for k in data.files if k != "meta"}
    if meta.get("kind") != kind:
        raise ValueError(f"{path}: expected a {kind!r} file, got {meta.get('kind')!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {meta.get('format_version')} is not the supported {FORMAT_VERSION}")
    return meta, arrays


# ----------------------------------------------------------------------------- L1OCV


def l1ocv(
    model: MPG,
    demonstrations: list[NDArray[np.float64]],
    dt: float,
    to_task: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
    task_demonstrations: list[NDArray[np.float64]] | None = None,
    task_stride: int = 1,
) -> dict[str, float]:
    """Leave-one-out cross-validation score of MPG (Sec. 3.1): mean over examples of the Eq. (17) error.

    Each example is re-estimated from the others (closed-form GP leave-one-out means at the model's
    hyperparameters), rolled out from its own start at ``dt`` for the demonstration's length and
    compared with it sample by sample.

    Parameters
    ----------
    model : MPG
    demonstrations : list of ndarray, each (T_i, dof)
        The raw example trajectories, sampled at ``dt``, in the database's order.
    dt : float
        Sample period, s.
    to_task : callable, optional
        Maps (T, dof) joint positions to (T, 3) task positions (forward kinematics), for the
        Cartesian score.
    task_demonstrations : list of ndarray, each (T_i, 3), optional
        The demonstrations already in task space (default ``to_task`` of each).
    task_stride : int
        Evaluate the Cartesian error on every ``task_stride``-th sample only (forward kinematics is
        the expensive part; the error is smooth in time).

    Returns
    -------
    dict
        ``joint`` (mean error, the units of y) and, with ``to_task``, ``task`` (task-space units).
    """
    each = loo_trajectory_errors(model.database, model.gp.loo_means(), demonstrations, dt, to_task, task_demonstrations, task_stride)
    return {k: float(v.mean()) for k, v in each.items()}


def loo_trajectory_errors(
    db: TrajectoryDatabase,
    loo: NDArray[np.float64],
    demonstrations: list[NDArray[np.float64]],
    dt: float,
    to_task: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
    task_demonstrations: list[NDArray[np.float64]] | None = None,
    task_stride: int = 1,
) -> dict[str, NDArray[np.float64]]:
    """The Eq. (17) errors of :func:`l1ocv`, example by example, for leave-one-out outputs ``loo`` (M, P) of ``db``'s examples.

    Returns ``joint`` (M,) and, with ``to_task``, ``task`` (M,).
    """
    if len(demonstrations) != db.size:
        raise ValueError(f"demonstrations: expected {db.size} trajectories (one per example), got {len(demonstrations)}")
    joint, task = [], []
    for i, demo in enumerate(demonstrations):
        dmp = db.dmp_from_outputs(loo[i], db.starts[i])
        _, y, _, _ = dmp.rollout(dt, (len(demo) - 1) * dt)
        y = y[: len(demo)]
        joint.append(np.linalg.norm(y - demo, axis=1).mean())
        if to_task is not None:
            demo_task = to_task(demo) if task_demonstrations is None else task_demonstrations[i]
            task.append(np.linalg.norm(to_task(y[::task_stride]) - demo_task[::task_stride], axis=1).mean())
    errors = {"joint": np.array(joint)}
    if to_task is not None:
        errors["task"] = np.array(task)
    return errors


def choose_n_kernels(kernel_counts: list[int], scores: list[float], tolerance: float = 0.05) -> int:
    """The smallest kernel count whose L1OCV score is within ``tolerance`` (relative) of the best one.

    The paper's rule (Sec. 3.2, Fig. 8): take N where more kernels no longer change the score
    significantly.
    """
    if len(kernel_counts) != len(scores) or not scores:
        raise ValueError(f"kernel_counts and scores: expected equal non-zero lengths, got {len(kernel_counts)} and {len(scores)}")
    values = check_finite(np.asarray(scores, dtype=float), "scores")
    best = values.min()
    order = np.argsort(kernel_counts)
    for i in order:
        if values[i] <= best * (1.0 + tolerance):
            return int(kernel_counts[i])
    raise AssertionError("unreachable")
