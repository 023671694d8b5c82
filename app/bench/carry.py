"""``xperience bench carry``: cooperative carrying along many partner paths (figures: :mod:`app.figures.carry`).

The bench walks the partner along ``PATHS`` (at least ten), each once with a follower
robot and once with a predictive one, from ``worlds/carry_bar.toml`` with its path replaced; then
(issue 18, a partner model from experience) once more with a predictive robot whose partner model
starts from a prior learned on the *other* paths (held out): the statistics the predictive runs of
the other paths learned, added up (:meth:`skills.motion.partner_model.PartnerModel.merged`). The
predictive runs are the learning runs: a first campaign runs follower and predictive robots on
every path, a second the prior runs, whose task specs (each with its held-out prior) are drawn from
the first's results before it starts. Every bench world has ``[params.prediction]`` ``prior`` and
``learn`` off, so that no stored partner model leaks in and none is written.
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
from skills.motion.partner_model import PartnerModel

#: Targets of issue 7.
PEAK_FORCE_TARGET_N = 140.0
REDUCTION_TARGET = 0.30
#: Target of issue 18: the held-out prior cuts the first seconds' mean force by this share against no prior.
PRIOR_EARLY_REDUCTION_TARGET = 0.30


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
    """``base_path``'s world with the partner's path and the robot's mode replaced; no stored partner model read or written."""
    data = tomllib.loads(Path(base_path).read_text(encoding="utf-8"))
    data = copy.deepcopy(data)
    data.setdefault("partner", {})["path"] = path
    data.setdefault("carry", {})["mode"] = mode
    data.setdefault("params", {}).setdefault("prediction", {}).update(prior=False, learn=False)
    return parse_world(data, str(base_path))


def run_carry(world: World, world_path: Path, prior: PartnerModel | None = None) -> dict[str, Any]:
    """Run one carrying world without a recording, its partner model started from ``prior``; returns its figures and
    outcome, with ``partner_model`` (the statistics the run's model ends with, arrays) and ``model_share`` (the share
    of the carrying ticks whose prediction came from the partner model)."""
    py_trees.blackboard.Blackboard.clear()
    root = create_tree(world.task.name, task_context(world, prior))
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
        predictor = root.session.predictor
        figures["partner_model"] = predictor.experience().arrays()
        figures["model_share"] = round(predictor.model_predictions / max(predictor.predictions, 1), 4)
    root.shutdown()
    py_trees.blackboard.Blackboard.clear()
    return figures


#: The first campaign's modes (the predictive runs also learn the priors); the second campaign's mode.
MODES = ("follower", "predictive")
PRIOR = "prior"
ALL_MODES = (*MODES, PRIOR)


@dataclass(frozen=True)
class CarryRun:
    """One run's task spec: the path's name, the bench mode, the world (in memory) and, for ``prior`` runs, the
    held-out partner model's statistics (:meth:`PartnerModel.arrays`)."""

    path: str
    mode: str
    world: World
    prior: dict[str, np.ndarray] | None = None


def carry_tasks(world_path: Path, paths: dict[str, list[dict[str, Any]]]) -> list[Task]:
    """Every (path, mode) run of the first campaign, drawn up front."""
    return [Task(f"{name}-{mode}", CarryRun(name, mode, carry_world(world_path, path, mode))) for name, path in paths.items()
            for mode in MODES]


def held_out_priors(tasks: list[Task], result: CampaignResult) -> dict[str, PartnerModel]:
    """For each path, the partner model learned by the predictive runs of every *other* path (their statistics added).

    A path whose own predictive run failed still gets its prior; one with no other finished run gets none.
    """
    learned = {}
    done = result.by_key()
    for task in tasks:
        outcome = done.get(task.key)
        if task.spec.mode == "predictive" and outcome is not None and outcome.ok():
            learned[task.spec.path] = PartnerModel.from_arrays(outcome.value["partner_model"])
    priors = {}
    for task in tasks:
        others = [model for path, model in learned.items() if path != task.spec.path]
        if task.spec.mode == "predictive" and others:
            priors[task.spec.path] = PartnerModel.merged(others)
    return priors


def prior_tasks(world_path: Path, paths: dict[str, list[dict[str, Any]]], priors: dict[str, PartnerModel]) -> list[Task]:
    """The second campaign: each path once more, predictive, its partner model started from its held-out prior."""
    return [Task(f"{name}-{PRIOR}", CarryRun(name, PRIOR, carry_world(world_path, path, "predictive"), priors[name].arrays()))
            for name, path in paths.items() if name in priors]


def run_carry_task(world_path: Path, run: CarryRun) -> dict[str, Any]:
    """A campaign task: :func:`run_carry` of one run."""
    return run_carry(run.world, world_path, None if run.prior is None else PartnerModel.from_arrays(run.prior))


def _carry_line(outcome: Outcome, done: int, total: int) -> str:
    if not outcome.ok():
        return f"{outcome.key} ({done}/{total}): ERROR {outcome.error}"
    run = outcome.value
    return (f"{outcome.key:26s} mean {run['mean_force_N']:6.1f} N  peak {run['peak_force_N']:6.1f} N  "
            f"first 5 s {run['early_mean_force_N']:5.1f}/{run['early_peak_force_N']:5.1f} N  tracking {run['tracking_error_m']:.3f} m  lead {run['lead_share']:.2f}  tilt {run['max_tilt_deg']:.2f} deg  {run['status']}")


def run_carry_benchmark(
    world_path: Path, paths: dict[str, list[dict[str, Any]]] | None = None, backend: Backend = SERIAL, partial: Path | None = None,
    resume: bool = False, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Every path with a follower and a predictive robot, then with a held-out prior, on ``backend``; the issues' keys plus per-path rows.

    Returns
    -------
    dict
        ``paths`` (count), ``follower_mean_force_N`` and ``predictive_mean_force_N`` (means over the
        paths of each run's mean partner force), ``force_reduction`` (1 - predictive / follower),
        ``peak_force_N`` (largest over the follower and predictive runs), ``tracking_error_m`` (mean of the runs' mean
        tracking errors, both modes) with ``follower_tracking_error_m`` and ``predictive_tracking_error_m``,
        ``lead_share`` (predictive runs' mean), ``max_tilt_deg``, ``drops``, ``failures`` (runs not
        ending in SUCCESS), the targets met, and ``per_path``; issue 18's ``prior`` block (the first 5 s
        and the whole walk of the no-prior, held-out-prior and follower runs, and the cut of the first
        5 s' mean force by the prior) and each path's ``prior`` row; ``failed_tasks`` (runs that raised,
        with their errors: their path is left out of the figures) and ``campaign`` (of both campaigns).
    """
    world_path = Path(world_path)
    paths = PATHS if paths is None else paths
    line = None if progress is None else (lambda o, d, t: progress(_carry_line(o, d, t)))
    tasks = carry_tasks(world_path, paths)
    result = run_campaign("bench carry", tasks, run_carry_task, world_path, backend, partial, resume, line)
    second = prior_tasks(world_path, paths, held_out_priors(tasks, result))
    prior_partial = None if partial is None else partial.with_name(partial.stem + "-prior" + partial.suffix)
    prior_result = run_campaign("bench carry (held-out prior)", second, run_carry_task, world_path, backend, prior_partial, resume,
                                line)
    figures = carry_benchmark_figures(tasks, result)
    figures.update(prior_figures(tasks + second, result, prior_result))
    figures["failed_tasks"] = {o.key: o.error for o in result.errors() + prior_result.errors()}
    figures["campaign"] = result.summary()
    figures["prior_campaign"] = prior_result.summary()
    return figures


#: What the bench keeps of each run (the partner model's statistics are left out of the JSON).
RUN_KEYS = ("mean_force_N", "peak_force_N", "early_mean_force_N", "early_peak_force_N", "tracking_error_m", "lead_share",
            "max_tilt_deg", "dropped", "status", "sim_s", "fallbacks", "model_share")


def _rows(tasks: list[Task], results: list[CampaignResult], modes: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """``{path: {mode: run figures}}`` of the paths all of whose ``modes`` runs finished."""
    done = {k: o for result in results for k, o in result.by_key().items()}
    rows: dict[str, dict[str, Any]] = {}
    for task in tasks:
        outcome = done.get(task.key)
        if outcome is not None and outcome.ok() and task.spec.mode in modes:
            rows.setdefault(task.spec.path, {})[task.spec.mode] = outcome.value
    return {name: row for name, row in rows.items() if len(row) == len(modes)}


def carry_benchmark_figures(tasks: list[Task], result: CampaignResult) -> dict[str, Any]:
    """The bench's figures over the paths both of whose runs finished."""
    rows = _rows(tasks, [result], MODES)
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
        "per_path": {name: {mode: {k: run[k] for k in RUN_KEYS} for mode, run in row.items()} for name, row in rows.items()},
    }


def prior_figures(tasks: list[Task], result: CampaignResult, prior_result: CampaignResult) -> dict[str, Any]:
    """Issue 18's figures over the paths whose three runs (follower, no prior, held-out prior) finished.

    ``prior``: per mode the means over the paths of the first 5 s' and the whole walk's mean force and
    the largest peaks; ``early_force_reduction`` (1 - prior / no prior of the first 5 s' mean force,
    means over the paths) and its target; the per-path cut is in ``per_path_early_reduction``. At the
    top level: ``{no_prior,prior,follower}_early_mean_force_N``, ``prior_early_force_reduction`` and
    ``target_prior_early_reduction_30_percent``; ``per_path_prior`` (each path's prior run).
    """
    rows = _rows(tasks, [result, prior_result], ALL_MODES)
    if not rows:
        return {"prior": {"paths": 0}}
    block: dict[str, Any] = {"paths": len(rows)}
    names = {"follower": "follower", "predictive": "no_prior", PRIOR: "prior"}
    for mode, label in names.items():
        block[label] = {
            "early_mean_force_N": round(float(np.mean([r[mode]["early_mean_force_N"] for r in rows.values()])), 3),
            "early_peak_force_N": round(max(r[mode]["early_peak_force_N"] for r in rows.values()), 3),
            "mean_force_N": round(float(np.mean([r[mode]["mean_force_N"] for r in rows.values()])), 3),
            "peak_force_N": round(max(r[mode]["peak_force_N"] for r in rows.values()), 3),
            "failures": sum(1 for r in rows.values() if r[mode]["status"] != "SUCCESS"),
            "drops": sum(1 for r in rows.values() if r[mode]["dropped"]),
        }
    early_none, early_prior = block["no_prior"]["early_mean_force_N"], block["prior"]["early_mean_force_N"]
    cut = 1.0 - early_prior / early_none if early_none > 0 else 0.0
    block["early_force_reduction"] = round(cut, 4)
    block["whole_force_reduction"] = round(1.0 - block["prior"]["mean_force_N"] / block["no_prior"]["mean_force_N"], 4) \
        if block["no_prior"]["mean_force_N"] > 0 else 0.0
    block["target_early_reduction_30_percent"] = cut >= PRIOR_EARLY_REDUCTION_TARGET
    block["per_path_early_reduction"] = {
        name: round(1.0 - r[PRIOR]["early_mean_force_N"] / r["predictive"]["early_mean_force_N"], 4)
        if r["predictive"]["early_mean_force_N"] > 0 else 0.0 for name, r in rows.items()}
    return {"prior": block,
            "no_prior_early_mean_force_N": block["no_prior"]["early_mean_force_N"],
            "prior_early_mean_force_N": block["prior"]["early_mean_force_N"],
            "follower_early_mean_force_N": block["follower"]["early_mean_force_N"],
            "prior_early_force_reduction": block["early_force_reduction"],
            "target_prior_early_reduction_30_percent": block["target_early_reduction_30_percent"],
            "per_path_prior": {name: {k: r[PRIOR][k] for k in RUN_KEYS} for name, r in rows.items()}}


def per_path_table(figures: dict[str, Any]) -> Any:
    """A rich table of the bench's per-path rows: follower, predictive with no prior, predictive with the held-out prior."""
    table = Table("path", "mode", "5 s mean N", "5 s peak N", "mean N", "peak N", "tracking m", "lead", "model", "tilt deg", "drop",
                  "status", title="per path (5 s: the first 5 s of the walk; prior: learned on the other paths)")
    for name, row in figures.get("per_path", {}).items():
        runs = dict(row)
        if name in figures.get("per_path_prior", {}):
            runs[PRIOR] = figures["per_path_prior"][name]
        for mode, run in runs.items():
            table.add_row(name, "no prior" if mode == "predictive" else mode, f"{run['early_mean_force_N']:.1f}",
                          f"{run['early_peak_force_N']:.1f}", f"{run['mean_force_N']:.1f}", f"{run['peak_force_N']:.1f}",
                          f"{run['tracking_error_m']:.3f}", f"{run['lead_share']:.2f}", f"{run['model_share']:.2f}",
                          f"{run['max_tilt_deg']:.2f}", str(run["dropped"]), run["status"])
    block = figures.get("prior", {})
    if block.get("paths"):
        table.add_section()
        for label in ("follower", "no_prior", "prior"):
            b = block[label]
            table.add_row("all paths", label.replace("_", " "), f"{b['early_mean_force_N']:.1f}", f"{b['early_peak_force_N']:.1f}",
                          f"{b['mean_force_N']:.1f}", f"{b['peak_force_N']:.1f}", "", "", "", "", str(b["drops"]),
                          f"{b['failures']} failed")
        table.caption = (f"the prior cuts the first 5 s' mean force by {100 * block['early_force_reduction']:.1f} % against no "
                         f"prior (target >= {100 * PRIOR_EARLY_REDUCTION_TARGET:.0f} %), the whole walk's by "
                         f"{100 * block['whole_force_reduction']:.1f} %")
    return table
