"""``xperience bench carry``: cooperative carrying along many partner paths (figures: :mod:`app.figures.carry`).

The bench walks the partner along ``PATHS`` (at least ten), each once with a follower
robot and once with a predictive one, from ``worlds/carry_bar.toml`` with its path replaced.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import py_trees
from py_trees.common import Status
from rich.table import Table

from app.bench.campaign import SERIAL, Backend, CampaignResult, Outcome, Task, run_campaign
from app.figures.carry import carry_figures
from app.session import hold_home_posture, task_context
from app.sim import build_simulation
from app.telemetry.null import NullRecorder
from app.world import World, parse_world
from behaviours.trees import create_tree

#: Targets of issue 7.
PEAK_FORCE_TARGET_N = 140.0
REDUCTION_TARGET = 0.30


def _s(distance: float, speed: float) -> dict[str, Any]:
    return {"kind": "straight", "distance_m": distance, "speed_m_s": speed}


def _t(angle: float, radius: float, speed: float) -> dict[str, Any]:
    return {"kind": "turn", "angle_deg": angle, "radius_m": radius, "speed_m_s": speed}


def _stop(duration: float) -> dict[str, Any]:
    return {"kind": "stop", "duration_s": duration}


#: The partner's paths of the bench: straight, turns, stops and speed changes.
PATHS: dict[str, list[dict[str, Any]]] = {
    "straight_slow": [_s(3.0, 0.4)],
    "straight_fast": [_s(5.0, 1.0)],
    "speed_up": [_s(1.5, 0.4), _s(3.0, 0.9)],
    "slow_down": [_s(3.0, 0.9), _s(1.5, 0.4)],
    "left_turn": [_s(1.5, 0.6), _t(90.0, 1.5, 0.6), _s(1.5, 0.6)],
    "right_turn": [_s(1.5, 0.6), _t(-90.0, 1.5, 0.6), _s(1.5, 0.6)],
    "s_curve": [_s(1.0, 0.6), _t(60.0, 2.0, 0.7), _t(-60.0, 2.0, 0.7), _s(1.0, 0.7)],
    "stop_go": [_s(2.0, 0.7), _stop(1.5), _s(2.0, 0.7)],
    "stop_turn_go": [_s(2.0, 0.6), _stop(1.0), _t(90.0, 1.2, 0.5), _s(1.0, 0.6)],
    "u_turn": [_s(1.0, 0.5), _t(180.0, 1.5, 0.5), _s(1.0, 0.5)],
    "mixed": [_s(2.0, 0.6), _t(90.0, 1.5, 0.6), _s(1.5, 0.9), _stop(1.5), _s(1.5, 0.5), _t(-60.0, 2.0, 0.7)],
}


def carry_world(base_path: Path, path: list[dict[str, Any]], mode: str) -> World:
    """``base_path``'s world with the partner's path and the robot's mode replaced."""
    data = tomllib.loads(Path(base_path).read_text(encoding="utf-8"))
    data = copy.deepcopy(data)
    data.setdefault("partner", {})["path"] = path
    data.setdefault("carry", {})["mode"] = mode
    return parse_world(data, str(base_path))


def run_carry(world: World, world_path: Path) -> dict[str, Any]:
    """Run one carrying world without a recording; returns its figures and outcome."""
    py_trees.blackboard.Blackboard.clear()
    root = create_tree(world.task.name, task_context(world))
    with build_simulation(world, world_path) as sim:
        hold_home_posture(sim, world)
        py_trees.trees.setup(root, robot=sim.robot, recorder=NullRecorder())
        tick_s = 1.0 / world.run.tick_hz
        status = "TIMEOUT"
        while True:
            root.tick_once()
            if root.status in (Status.SUCCESS, Status.FAILURE):
                status = root.status.value
                break
            if sim.robot.clock.now_s() + tick_s > world.run.max_sim_s + 1e-9:
                break
            sim.advance(tick_s)
        figures = carry_figures(world, sim.evaluation)
        figures["status"] = status
        figures["sim_s"] = round(sim.robot.clock.now_s(), 3)
    root.shutdown()
    py_trees.blackboard.Blackboard.clear()
    return figures


MODES = ("follower", "predictive")


@dataclass(frozen=True)
class CarryRun:
    """One run's task spec: the path's name, the robot's mode and the world (in memory)."""

    path: str
    mode: str
    world: World


def carry_tasks(world_path: Path, paths: dict[str, list[dict[str, Any]]]) -> list[Task]:
    """Every (path, mode) run of the bench, drawn up front."""
    return [Task(f"{name}-{mode}", CarryRun(name, mode, carry_world(world_path, path, mode))) for name, path in paths.items()
            for mode in MODES]


def run_carry_task(world_path: Path, run: CarryRun) -> dict[str, Any]:
    """A campaign task: :func:`run_carry` of one run."""
    return run_carry(run.world, world_path)


def _carry_line(outcome: Outcome, done: int, total: int) -> str:
    if not outcome.ok():
        return f"{outcome.key} ({done}/{total}): ERROR {outcome.error}"
    run = outcome.value
    return (f"{outcome.key:26s} mean {run['mean_force_N']:6.1f} N  peak {run['peak_force_N']:6.1f} N  "
            f"tracking {run['tracking_error_m']:.3f} m  lead {run['lead_share']:.2f}  tilt {run['max_tilt_deg']:.2f} deg  {run['status']}")


def run_carry_benchmark(
    world_path: Path, paths: dict[str, list[dict[str, Any]]] | None = None, backend: Backend = SERIAL, partial: Path | None = None,
    resume: bool = False, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Every path with a follower and a predictive robot, on ``backend``; the issue's keys plus per-path rows.

    Returns
    -------
    dict
        ``paths`` (count), ``follower_mean_force_N`` and ``predictive_mean_force_N`` (means over the
        paths of each run's mean partner force), ``force_reduction`` (1 - predictive / follower),
        ``peak_force_N`` (largest over all runs), ``tracking_error_m`` (mean of the runs' mean
        tracking errors, both modes) with ``follower_tracking_error_m`` and ``predictive_tracking_error_m``,
        ``lead_share`` (predictive runs' mean), ``max_tilt_deg``, ``drops``, ``failures`` (runs not
        ending in SUCCESS), the targets met, and ``per_path``; ``failed_tasks`` (runs that raised,
        with their errors: their path is left out of the figures) and ``campaign``.
    """
    world_path = Path(world_path)
    tasks = carry_tasks(world_path, PATHS if paths is None else paths)
    result = run_campaign("bench carry", tasks, run_carry_task, world_path, backend, partial, resume,
                          None if progress is None else lambda o, d, t: progress(_carry_line(o, d, t)))
    figures = carry_benchmark_figures(tasks, result)
    figures["failed_tasks"] = {o.key: o.error for o in result.errors()}
    figures["campaign"] = result.summary()
    return figures


def carry_benchmark_figures(tasks: list[Task], result: CampaignResult) -> dict[str, Any]:
    """The bench's figures over the paths both of whose runs finished."""
    done = result.by_key()
    rows: dict[str, dict[str, Any]] = {}
    for task in tasks:
        outcome = done.get(task.key)
        if outcome is not None and outcome.ok():
            rows.setdefault(task.spec.path, {})[task.spec.mode] = outcome.value
    rows = {name: row for name, row in rows.items() if len(row) == len(MODES)}
    if not rows:
        return {"paths": 0}
    runs = [run for row in rows.values() for run in row.values()]
    follower = float(np.mean([row["follower"]["mean_force_N"] for row in rows.values()]))
    predictive = float(np.mean([row["predictive"]["mean_force_N"] for row in rows.values()]))
    peak = max(run["peak_force_N"] for run in runs)
    drops = sum(1 for run in runs if run["dropped"])
    reduction = 1.0 - predictive / follower if follower > 0 else 0.0
    return {
        "paths": len(rows),
        "follower_mean_force_N": round(follower, 3),
        "predictive_mean_force_N": round(predictive, 3),
        "force_reduction": round(reduction, 4),
        "peak_force_N": round(peak, 3),
        "follower_peak_force_N": round(max(r["follower"]["peak_force_N"] for r in rows.values()), 3),
        "predictive_peak_force_N": round(max(r["predictive"]["peak_force_N"] for r in rows.values()), 3),
        "tracking_error_m": round(float(np.mean([run["tracking_error_m"] for run in runs])), 4),
        "follower_tracking_error_m": round(float(np.mean([r["follower"]["tracking_error_m"] for r in rows.values()])), 4),
        "predictive_tracking_error_m": round(float(np.mean([r["predictive"]["tracking_error_m"] for r in rows.values()])), 4),
        "lead_share": round(float(np.mean([r["predictive"]["lead_share"] for r in rows.values()])), 4),
        "max_tilt_deg": round(max(run["max_tilt_deg"] for run in runs), 3),
        "drops": drops,
        "failures": sum(1 for run in runs if run["status"] != "SUCCESS"),
        "fallbacks": sum(r["predictive"]["fallbacks"] for r in rows.values()),
        "target_no_drop": drops == 0,
        "target_peak_below_140_N": peak < PEAK_FORCE_TARGET_N,
        "target_reduction_30_percent": reduction >= REDUCTION_TARGET,
        "per_path": {
            name: {mode: {k: run[k] for k in ("mean_force_N", "peak_force_N", "tracking_error_m", "lead_share",
                                              "max_tilt_deg", "dropped", "status", "sim_s", "fallbacks")}
                   for mode, run in row.items()}
            for name, row in rows.items()
        },
    }


def per_path_table(figures: dict[str, Any]) -> Any:
    """A rich table of the bench's per-path rows (both modes side by side)."""
    table = Table("path", "mode", "mean N", "peak N", "tracking m", "lead", "tilt deg", "drop", "status", title="per path")
    for name, row in figures.get("per_path", {}).items():
        for mode, run in row.items():
            table.add_row(name, mode, f"{run['mean_force_N']:.1f}", f"{run['peak_force_N']:.1f}", f"{run['tracking_error_m']:.3f}",
                          f"{run['lead_share']:.2f}", f"{run['max_tilt_deg']:.2f}", str(run["dropped"]), run["status"])
    return table
