"""Generalisation error of MPG under different choices of its query: hand-chosen, automatically chosen, full candidate vector.

Shared by ``bench select`` (:mod:`app.bench.select`) and the query-selection rows of ``bench mpg``
(:mod:`app.bench.mpg`): given training demonstrations (their DMPs and candidate signals) and held-out
test demonstrations (their candidate signals, true task-space goals and ideal paths), fit one MPG
per query choice and measure, as ``bench mpg`` does, the goal error ``|| FK(g(q)) - target ||`` and
the Cartesian trajectory error of Eq. (17) against the ideal path, on the held-out queries only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from skills.motion.dmp import DMP
from skills.motion.generalize import MPG, GPParams, TrajectoryDatabase
from skills.motion.select import CandidateSignals, QuerySelection

#: Task-space positions (T, 3) of joint positions (T, dof).
ToTask = Callable[[NDArray[np.float64]], NDArray[np.float64]]
#: Labels of the three query choices, in table order.
CHOICES = ("hand", "auto", "full")
#: Auto's goal error may exceed the hand choice's by this fraction and still count as matching it.
MATCH_TOLERANCE = 0.05


@dataclass(frozen=True)
class HeldOut:
    """Held-out demonstrations: candidate signals (n rows), true goals (n, 3) m, ideal joint paths (T_i, dof), their starts (n, dof)."""

    candidates: CandidateSignals
    targets: NDArray[np.float64]
    paths: list[NDArray[np.float64]]
    ideal_xyz: list[NDArray[np.float64]]
    starts: NDArray[np.float64]


def query_choices(candidates: CandidateSignals, hand: Sequence[str], selection: QuerySelection) -> dict[str, tuple[str, ...]]:
    """The signal names of each choice: the hand's, the selection's, and every candidate that varies (a constant one indexes nothing)."""
    constant = set(candidates.constant())
    return {"hand": tuple(hand), "auto": selection.chosen, "full": tuple(n for n in candidates.names if n not in constant)}


def evaluate(names: Sequence[str], train: CandidateSignals, dmps: list[DMP], test: HeldOut, to_task: ToTask, dt: float,
             gp: GPParams, stride: int) -> dict[str, Any]:
    """MPG over ``names`` of ``train`` (one DMP each); its goal and trajectory errors on ``test``, mm."""
    model = MPG(TrajectoryDatabase.from_dmps(train.column(names), dmps), gp, query_names=tuple(names))
    queries = test.candidates.column(names)
    n, dof = model.database.dmp_params.n_kernels, model.database.dof
    outputs, _ = model.gp.predict(queries)
    goal_errors = np.linalg.norm(to_task(outputs[:, n * dof : n * dof + dof]) - test.targets, axis=1)
    cart = []
    for q, start, ideal, xyz in zip(queries, test.starts, test.paths, test.ideal_xyz):
        _, y, _, _ = model.query(q, start).dmp.rollout(dt, (len(ideal) - 1) * dt)
        y = y[: len(ideal)]
        cart.append(float(np.linalg.norm(to_task(y[::stride]) - xyz[::stride], axis=1).mean()))
    return {"names": list(names), "dim": len(names), "goal_error_mm_mean": 1e3 * float(goal_errors.mean()),
            "goal_error_mm_max": 1e3 * float(goal_errors.max()), "trajectory_cart_mm_mean": 1e3 * float(np.mean(cart)),
            "length_scales": [float(v) for v in model.gp.hyper.length_scales]}


def compare(train: CandidateSignals, dmps: list[DMP], test: HeldOut, hand: Sequence[str], selection: QuerySelection,
            irrelevant: Sequence[str], to_task: ToTask, dt: float, gp: GPParams, stride: int) -> dict[str, Any]:
    """Rows for the three choices and the checks: the irrelevant signals dropped, auto's goal error matching or beating the hand's."""
    rows = {label: evaluate(names, train, dmps, test, to_task, dt, gp, stride)
            for label, names in query_choices(train, hand, selection).items()}
    dropped = not set(irrelevant) & set(selection.chosen)
    hand_err, auto_err = rows["hand"]["goal_error_mm_mean"], rows["auto"]["goal_error_mm_mean"]
    return {
        "rows": rows,
        "selection": selection.as_dict(),
        "irrelevant": list(irrelevant),
        "irrelevant_dropped": dropped,
        "auto_vs_hand_goal_ratio": auto_err / hand_err if hand_err > 0 else float("nan"),
        "auto_matches_or_beats_hand": bool(auto_err <= hand_err * (1.0 + MATCH_TOLERANCE)),
    }


def format_rows(skill: str, result: dict[str, Any]) -> list[str]:
    """Plain-text lines of one skill's comparison (the table's rows)."""
    lines = []
    for label in CHOICES:
        r = result["rows"][label]
        lines.append(f"{skill:<8} {label:<5} {r['dim']:3d}  {r['goal_error_mm_mean']:9.3f}  {r['goal_error_mm_max']:9.3f}  "
                     f"{r['trajectory_cart_mm_mean']:9.3f}  {', '.join(r['names'])}")
    return lines


TABLE_HEADER = "skill    query  dim  goal_mm    goal_max   traj_mm    signals"
