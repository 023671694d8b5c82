"""Choosing the sensing data MPG indexes by (D4.1.1 Ch. 1, future work).

The seed's coach names by hand which sensing data index the library ("the human coach manually
specifies which sensing data is relevant for the task"). Here coaching records a wide vector of
named candidate signals per demonstration (:class:`CandidateSignals`) and :func:`select_query`
chooses the subset MPG indexes by, in two steps:

1. **Relevance.** One GP with an ARD squared-exponential kernel (:class:`~skills.motion.generalize.GaussianProcess`,
   the kernel MPG uses) is fitted over *all* non-constant candidates, each standardised to zero
   mean and unit spread. Signal ``d``'s relevance is its inverse squared length scale ``1 / l_d^2``,
   normalised to sum 1: a signal the outputs do not vary with gets a length scale at its upper
   bound and a relevance near 0. A signal whose spread over the demonstrations is below its
   resolution is *constant*: it cannot index anything and gets relevance 0 without a fit.
2. **Confirmation by leave-one-out error.** Every subset tried gets a GP fitted on it
   (hyperparameters re-optimised on that subset) whose closed-form leave-one-out means (R&W
   Eq. 5.12, as :func:`~skills.motion.generalize.l1ocv` uses) give the subset's LOO error.
   One subset *beats* another when its mean error is lower by more than ``loo_tolerance``
   (relative) and by more than ``significance`` standard errors of the examples' paired
   differences: with a few dozen examples a useless signal lowers the mean LOO error by a few
   per cent by chance, and only the pairing tells such a gain from a real one.
   Greedy forward selection (``search = "greedy"``): starting from no signal, each step tries
   adding every remaining signal (in order of relevance) and keeps the addition with the lowest
   mean LOO error while that subset beats the current one. With ``search = "prefix"`` the forward
   pass only tries the prefixes of the relevance ranking (the most relevant signal, the two most
   relevant, ...) and keeps the last prefix that beats the kept one: d fits instead of up to
   d^2/2, but a weakly relevant signal ranked below the irrelevant ones is never reached alone.
   Then greedy backward elimination: a kept signal (least relevant first) is dropped when the
   subset with it does not beat the subset without it; repeated until no signal can go. Every
   subset tried is recorded with its mean LOO error.

The LOO error is by default the RMS over examples and outputs of the standardised LOO residuals;
a caller that knows what the outputs mean passes ``score`` (e.g. the task-space goal error).
Cost: one GP fit per subset tried: for d candidates of which k are kept, about k d fits (greedy) or
2 d (prefix).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from skills.check import check_array
from skills.config import ParamGroup
from skills.motion.generalize import GaussianProcess, GPParams, TrajectoryDatabase, loo_trajectory_errors

#: LOO score of a subset: leave-one-out means (M, P) in output units -> each example's error (M,) (lower is better).
Score = Callable[[NDArray[np.float64]], NDArray[np.float64]]


class QuerySelectionParams(ParamGroup):
    """Automatic choice of MPG's query among recorded candidate signals (ARD relevance + LOO confirmation)."""

    enabled: bool = Field(True, description="Choose the query automatically when a skill is coached (else the hand choice).")
    min_demonstrations: int = Field(
        10, ge=3, description="A skill coached with fewer demonstrations keeps the hand choice: too few leave-one-out errors to tell "
        "signals apart (ours).")
    loo_tolerance: float = Field(
        0.05, ge=0, description="A subset is as good as the best one when its LOO error is within this fraction above the best's "
        "(the same rule as the kernel count's, Sec. 3.2).")
    search: Literal["greedy", "prefix"] = Field(
        "greedy", description="Forward pass: greedy (each step tries every remaining signal) or prefix (only the prefixes of the "
        "relevance ranking).")
    backward: bool = Field(True, description="After the forward pass, drop kept signals one at a time while the LOO error stays within tolerance.")
    score: Literal["trajectory", "goal"] = Field(
        "trajectory", description="What a subset's LOO error measures: the Cartesian trajectory error of Eq. (17) (as l1ocv), or "
        "the task-space goal error alone.")
    task_stride: int = Field(10, ge=1, description="The trajectory score compares every this many samples in task space (FK is the "
                             "costly part; the error is smooth in time).")
    significance: float = Field(
        2.0, ge=0, description="A signal is added (or kept) only if the examples' LOO errors with it are lower than without it by at "
        "least this many standard errors of their paired differences (against chance gains of a few per cent with few examples).")
    subset_restarts: int = Field(
        1, ge=0, description="Random restarts of each subset's hyperparameter search beyond the first (the relevance fit uses the GP's own).")


@dataclass(frozen=True)
class CandidateSignals:
    """Named candidate query signals of M demonstrations.

    Attributes
    ----------
    names : tuple of str, length d
    units : tuple of str, length d
        Each signal's unit (``m``, ``rad``, ``s``, ``1``, ...).
    values : ndarray, shape (M, d)
    resolutions : ndarray, shape (d,)
        Each signal's resolution, its units: a signal spreading less than this over the
        demonstrations counts as constant.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    values: NDArray[np.float64]
    resolutions: NDArray[np.float64]

    def __post_init__(self) -> None:
        names, units = tuple(self.names), tuple(self.units)
        d = len(names)
        if len(set(names)) != d:
            raise ValueError(f"names: expected distinct signal names, got {list(names)}")
        if len(units) != d:
            raise ValueError(f"units: expected {d} units (one per name), got {len(units)}")
        values = check_array(self.values, ("M", d), "values")
        resolutions = check_array(self.resolutions, (d,), "resolutions")
        if np.any(resolutions <= 0):
            raise ValueError("resolutions: expected positive values")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "resolutions", resolutions)

    def __len__(self) -> int:
        return self.values.shape[0]

    def index(self, names: tuple[str, ...] | list[str]) -> list[int]:
        """Column indices of ``names``; ValueError naming an unknown one."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise ValueError(f"signals: unknown {missing}; recorded: {list(self.names)}")
        return [self.names.index(n) for n in names]

    def column(self, names: tuple[str, ...] | list[str]) -> NDArray[np.float64]:
        """The values (M, k) of ``names``, in that order."""
        return self.values[:, self.index(names)]

    def rows(self, keep: NDArray[np.intp] | NDArray[np.bool_]) -> "CandidateSignals":
        """The same signals for a subset of the demonstrations."""
        return CandidateSignals(self.names, self.units, self.values[keep], self.resolutions)

    def constant(self) -> tuple[str, ...]:
        """Names of the signals whose spread (max - min) is below their resolution."""
        spread = np.ptp(self.values, axis=0) if len(self) else np.zeros(len(self.names))
        return tuple(n for n, s, r in zip(self.names, spread, self.resolutions) if s < r)

    def describe(self) -> list[dict[str, Any]]:
        """One entry per signal: name, unit, resolution (JSON-able)."""
        return [{"name": n, "unit": u, "resolution": float(r)} for n, u, r in zip(self.names, self.units, self.resolutions)]


@dataclass(frozen=True)
class SubsetTrial:
    """One candidate subset and its leave-one-out error (``stage``: ``forward`` or ``backward``)."""

    names: tuple[str, ...]
    loo_error: float
    stage: str


@dataclass(frozen=True)
class QuerySelection:
    """The chosen query and why: relevance of every candidate, the subsets tried and their LOO errors."""

    chosen: tuple[str, ...]
    relevance: dict[str, float]
    length_scales: dict[str, float | None]  # in standardised units; None for a constant signal
    constant: tuple[str, ...]
    trials: list[SubsetTrial] = field(default_factory=list)
    loo_error: float = float("nan")
    score: str = "standardised_rms"

    def as_dict(self) -> dict[str, Any]:
        return {"chosen": list(self.chosen), "relevance": dict(self.relevance), "length_scales": dict(self.length_scales),
                "constant": list(self.constant), "loo_error": float(self.loo_error), "score": self.score,
                "trials": [{"names": list(t.names), "loo_error": float(t.loo_error), "stage": t.stage} for t in self.trials]}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "QuerySelection":
        return cls(tuple(data["chosen"]), {k: float(v) for k, v in data["relevance"].items()},
                   {k: (None if v is None else float(v)) for k, v in data["length_scales"].items()}, tuple(data["constant"]),
                   [SubsetTrial(tuple(t["names"]), float(t["loo_error"]), str(t["stage"])) for t in data["trials"]],
                   float(data["loo_error"]), str(data.get("score", "standardised_rms")))

    def summary(self) -> str:
        """One line for logs: the chosen signals, and the relevance of every candidate."""
        ranked = sorted(self.relevance.items(), key=lambda kv: -kv[1])
        return (f"query {list(self.chosen)} (LOO error {self.loo_error:.4g}, {len(self.trials)} subsets tried); relevance "
                + ", ".join(f"{n} {r:.3f}" for n, r in ranked))


def standardise(values: ArrayLike, resolutions: ArrayLike) -> NDArray[np.float64]:
    """Each column (M, d) to zero mean and unit std, the std floored at the column's resolution (d,)."""
    v = np.asarray(values, dtype=float)
    std = np.maximum(v.std(axis=0), np.asarray(resolutions, dtype=float))
    return (v - v.mean(axis=0)) / std


def loo_means(queries: ArrayLike, outputs: ArrayLike, params: GPParams) -> tuple[NDArray[np.float64], GaussianProcess]:
    """Closed-form leave-one-out means (M, P) of a GP fitted (hyperparameters by maximum likelihood) on queries (M, k)."""
    gp = GaussianProcess(queries, outputs, params)
    return gp.loo_means(), gp


def standardised_rms(outputs: NDArray[np.float64], params: GPParams) -> Score:
    """The default LOO score: per example, the RMS over outputs of (LOO mean - output) / output std (M, P) -> (M,)."""
    std = np.maximum(outputs.std(axis=0), max(params.min_output_std, np.finfo(float).tiny))

    def score(loo: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.sqrt(np.mean(((loo - outputs) / std) ** 2, axis=1))

    return score


def goal_score(database: TrajectoryDatabase, to_task: Callable[[NDArray[np.float64]], NDArray[np.float64]]) -> Score:
    """A LOO score for MPG: per example, the distance (task units) between the task-space goals of its LOO mean and its own.

    ``to_task`` maps goals (M, dof) to task positions (M, 3): forward kinematics for joint-space
    DMPs, the identity for hand paths.
    """
    n, dof = database.dmp_params.n_kernels, database.dof
    reference = to_task(database.goals)

    def score(loo: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.linalg.norm(to_task(loo[:, n * dof : n * dof + dof]) - reference, axis=1)

    return score


def trajectory_score(database: TrajectoryDatabase, demonstrations: list[NDArray[np.float64]], dt: float,
                     to_task: Callable[[NDArray[np.float64]], NDArray[np.float64]], stride: int = 1) -> Score:
    """A LOO score for MPG: the Cartesian error of Eq. (17) as :func:`~skills.motion.generalize.l1ocv` computes it (task units).

    Each example's LOO DMP is rolled out from its own start at ``dt`` and compared with its
    demonstration (T_i, dof) in task space on every ``stride``-th sample: the goal and the path's
    shape both count.
    """
    task = [to_task(d) for d in demonstrations]

    def score(loo: NDArray[np.float64]) -> NDArray[np.float64]:
        return loo_trajectory_errors(database, loo, demonstrations, dt, to_task, task, stride)["task"]

    return score


def mpg_score(params: QuerySelectionParams, database: TrajectoryDatabase, demonstrations: list[NDArray[np.float64]], dt: float,
              to_task: Callable[[NDArray[np.float64]], NDArray[np.float64]]) -> tuple[Score, str]:
    """The LOO score ``params.score`` names for an MPG over ``database`` (demonstrations (T_i, dof) at ``dt``), and its name."""
    if params.score == "goal":
        return goal_score(database, to_task), "goal_error"
    return trajectory_score(database, demonstrations, dt, to_task, params.task_stride), "trajectory_error"


def ard_relevance(candidates: CandidateSignals, outputs: ArrayLike, params: GPParams) -> tuple[dict[str, float], dict[str, float | None]]:
    """Normalised ARD relevance ``1/l_d^2`` of every candidate (constant ones 0) and the length scales (standardised units)."""
    constant = set(candidates.constant())
    varying = [n for n in candidates.names if n not in constant]
    relevance = {n: 0.0 for n in candidates.names}
    scales: dict[str, float | None] = {n: None for n in candidates.names}
    if not varying:
        return relevance, scales
    idx = candidates.index(varying)
    gp = GaussianProcess(standardise(candidates.values[:, idx], candidates.resolutions[idx]), outputs, params)
    inverse = 1.0 / gp.hyper.length_scales**2
    inverse = inverse / inverse.sum()
    for n, r, ls in zip(varying, inverse, gp.hyper.length_scales):
        relevance[n], scales[n] = float(r), float(ls)
    return relevance, scales


def select_query(
    candidates: CandidateSignals,
    outputs: ArrayLike,
    params: QuerySelectionParams | None = None,
    gp_params: GPParams | None = None,
    score: Score | None = None,
    score_name: str = "standardised_rms",
) -> QuerySelection:
    """Choose which candidate signals MPG indexes by (see the module docstring for the procedure).

    Parameters
    ----------
    candidates : CandidateSignals
        M demonstrations' d candidate signals.
    outputs : array_like, shape (M, P)
        What MPG regresses on the query: the DMP parameters of each demonstration.
    params : QuerySelectionParams
    gp_params : GPParams
        The GP's search settings (the relevance fit uses them as they are; each subset's fit uses
        ``params.subset_restarts`` restarts).
    score : callable, optional
        LOO means (M, P) -> error; default :func:`standardised_rms`.
    score_name : str
        What ``score`` measures, stored with the selection.

    Returns
    -------
    QuerySelection

    Raises
    ------
    ValueError
        If every candidate is constant or fewer than 3 demonstrations are given (no LOO error).
    """
    params = params if params is not None else QuerySelectionParams()
    gp_params = gp_params if gp_params is not None else GPParams()
    y = check_array(outputs, (len(candidates), "P"), "outputs")
    if len(candidates) < 3:
        raise ValueError(f"candidates: expected at least 3 demonstrations for a leave-one-out error, got {len(candidates)}")
    score = score if score is not None else standardised_rms(y, gp_params)
    relevance, scales = ard_relevance(candidates, y, gp_params)
    constant = candidates.constant()
    order = sorted((n for n in candidates.names if n not in constant), key=lambda n: -relevance[n])
    if not order:
        raise ValueError(f"candidates: every signal is constant over the demonstrations ({list(candidates.names)})")
    subset_gp = gp_params.model_copy(update={"n_restarts": params.subset_restarts})
    each: dict[frozenset[str], NDArray[np.float64]] = {}
    trials: list[SubsetTrial] = []

    def errors_of(names: tuple[str, ...], stage: str) -> NDArray[np.float64]:
        """The examples' LOO errors (M,) of a GP on ``names`` (fitted once per subset)."""
        key = frozenset(names)
        if key not in each:
            idx = candidates.index(list(names))
            # the MPG is fitted on raw signals; its length-scale bounds are relative to each signal's spread, so scaling is moot
            loo, _ = loo_means(candidates.values[:, idx], y, subset_gp)
            each[key] = np.asarray(score(loo), dtype=float).reshape(-1)
            trials.append(SubsetTrial(names, float(each[key].mean()), stage))
        return each[key]

    def better(with_: NDArray[np.float64], without: NDArray[np.float64]) -> bool:
        """Whether the errors ``with_`` beat ``without``: lower by more than the tolerance and than chance (paired differences)."""
        gain = without - with_
        standard_error = gain.std(ddof=1) / np.sqrt(len(gain))
        return bool(gain.mean() > params.loo_tolerance * without.mean() and gain.mean() > params.significance * standard_error)

    def in_candidate_order(names: list[str]) -> tuple[str, ...]:
        return tuple(n for n in candidates.names if n in names)

    if params.search == "prefix":
        prefixes = [errors_of(in_candidate_order(order[: k + 1]), "forward") for k in range(len(order))]
        k = 0
        for j in range(1, len(order)):
            if better(prefixes[j], prefixes[k]):
                k = j
        chosen = list(order[: k + 1])
    else:
        chosen, remaining = [], list(order)
        current: NDArray[np.float64] | None = None
        while remaining:
            tries = [(float(errors_of(in_candidate_order(chosen + [n]), "forward").mean()), i, n) for i, n in enumerate(remaining)]
            _, _, name = min(tries)  # ties go to the more relevant signal
            candidate = errors_of(in_candidate_order(chosen + [name]), "forward")
            if current is not None and not better(candidate, current):
                break  # no addition beats the current subset
            chosen.append(name)
            remaining.remove(name)
            current = candidate
    if params.backward:
        dropped = True
        while dropped and len(chosen) > 1:
            dropped = False
            for name in sorted(chosen, key=lambda n: relevance[n]):  # least relevant first
                rest = in_candidate_order([n for n in chosen if n != name])
                if not better(errors_of(in_candidate_order(chosen), "backward"), errors_of(rest, "backward")):
                    chosen = list(rest)  # the signal does not earn its place
                    dropped = True
                    break
    # keep the candidates' order (a stable query layout, whatever the relevance ranking)
    chosen_t = tuple(n for n in candidates.names if n in chosen)
    return QuerySelection(chosen_t, relevance, scales, constant, trials, float(each[frozenset(chosen_t)].mean()), score_name)
