"""``xperience bench reach`` (issue 5): randomised reaches under perturbation.

The benchmark runs randomised episodes of ``worlds/reach_perturbed.toml`` (push onset, direction and
size, object position, every fourth with the object slid while the arm is on its way) without
recording (``record_dir`` records each episode), and reports success, side correctness, latencies,
costs and the real-time factor.

Steps: :func:`episode_tasks` draws every episode up front, each from its own generator seeded by
(``seed``, episode index) (:func:`episode_rng`), so that an episode does not depend on which ran
before it or where; :func:`run_episode` runs one (a campaign task: the world model in memory, no
file written unless recording); :func:`reach_figures` aggregates the rows. Timed figures are CPU
time per episode (``control_step_us_median``, ``regen_us_median``, ``realtime_factor``) or say
``wall`` in their name (those grow when episodes share the cores).
"""

from __future__ import annotations

import json
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from app.bench.campaign import SERIAL, Backend, CampaignResult, Outcome, Task, run_campaign
from app.coaching.grasp import ensure_grasp_library
from app.run import run_world
from app.sim.factory import build_simulation
from app.sim.simulation import Simulation
from app.world import World, load_world, parse_world
from behaviours.ports import ArmSide
from behaviours.reach import load_library
from behaviours.signals import SignalSources
from skills.control.reach_controller import ReachController

#: Issue 16's targets (success and side over >= 40 episodes; the 1 kHz loop and 30 Hz stereo against real time).
TARGETS = {"success_rate": 0.95, "side_correct_rate": 0.95, "detection_latency_ms_max": 10.0, "control_step_us_median": 80.0,
           "realtime_factor": 3.0, "realtime_factor_with_vision": 1.0, "max_contact_force_N": 140.0}
#: Episodes of the study (issue 16 asks for at least 40).
EPISODES = 40
#: The study's seed: episode k draws from the generator of (SEED, k).
SEED = 5
#: The control-step comparison: physics steps per timed block, blocks per adapter path (alternating old and new).
COMPARE_STEPS = 500
COMPARE_BLOCKS = 8
#: The per-episode summary keys a row keeps.
ROW_KEYS = ("status", "grasped", "hold_check", "side_initial", "side_final", "side_expected", "side_correct", "switches",
            "detection_latency_ms", "regenerations", "regen_period_ms_median", "regen_us_median",
            "max_external_torque_Nm", "max_contact_force_N", "final_position_error_mm",
            "control_step_us_median", "control_step_wall_us_median", "control_realtime_factor",
            "control_realtime_factor_wall", "attempts", "failure_reason", "failed_behaviour")


def episode_world(base: dict[str, Any], rng: np.random.Generator, index: int) -> dict[str, Any]:
    """One randomised episode's world document from the perturbed world's.

    Three in four episodes push (onset, duration and size drawn; every fourth of those pushes forward
    or further right instead of across to the left), one in four has no push; every fourth episode,
    and every fifth, slides the object while the arm is on its way.
    """
    doc = json.loads(json.dumps(base))
    doc["seed"] = int(1000 + index)
    obj = doc["objects"][0]
    moving = index % 4 == 3 or index % 5 == 0
    y_range = (-0.09, -0.03) if moving else (-0.08, 0.01)
    obj["position"] = [round(float(rng.uniform(0.54, 0.62)), 4), round(float(rng.uniform(*y_range)), 4)]
    events = []
    kind = index % 4
    if kind != 3:
        direction = str(rng.choice(["forward", "right"])) if kind == 2 else "left"
        size = float(rng.uniform(0.3, 0.42))
        vector = {"left": [0.0, size, 0.0], "forward": [size * 0.4, 0.0, 0.0], "right": [0.0, -size * 0.4, 0.0]}[direction]
        offset = {"left": [0.0, -0.1, 0.01], "forward": [-0.1, 0.0, 0.01], "right": [0.0, 0.1, 0.01]}[direction]
        events.append({"kind": "push", "start_s": round(float(rng.uniform(1.3, 1.7)), 3), "duration_s": round(float(rng.uniform(0.8, 1.1)), 3),
                       "link": "right_palm", "offset_m": offset, "displacement_m": [round(v, 4) for v in vector]})
    if moving:  # the object slides while the arm is on its way
        events.append({"kind": "move_object", "object": obj["name"], "start_s": round(float(rng.uniform(0.5, 1.0)), 3),
                       "duration_s": 1.2, "displacement_m": [round(float(rng.uniform(-0.02, 0.02)), 4), round(float(rng.uniform(0.02, 0.05)), 4)]})
    doc["events"] = events
    return doc


def episode_rng(seed: int, index: int) -> np.random.Generator:
    """Episode ``index``'s own generator: its draw depends on (``seed``, ``index``) only, not on the episodes before it."""
    return np.random.default_rng(np.random.SeedSequence([seed, index]))


@dataclass(frozen=True)
class Episode:
    """One episode's task spec: its index and its world (validated, in memory)."""

    index: int
    world: World


@dataclass(frozen=True)
class EpisodeInputs:
    """What every episode shares: the base world file (names the run, resolves the robot model) and where to record."""

    world_path: Path
    record_dir: Path | None = None


def episode_tasks(world_path: str | Path, episodes: int = EPISODES, seed: int = SEED,
                  only: Sequence[int] | None = None) -> list[Task]:
    """Every episode of the study, drawn up front (see :func:`episode_world` and :func:`episode_rng`).

    ``only``: just these episode indices (each drawn as in the whole study, so episode k is the same world either way).
    """
    world_path = Path(world_path)
    base = tomllib.loads(world_path.read_text(encoding="utf-8"))
    indices = range(episodes) if only is None else sorted(set(only))
    tasks = []
    for index in indices:
        doc = episode_world(base, episode_rng(seed, index), index)
        tasks.append(Task(f"episode-{index:02d}", Episode(index, parse_world(doc, f"{world_path} (episode {index})"))))
    return tasks


def run_episode(inputs: EpisodeInputs, episode: Episode) -> dict[str, Any]:
    """Run one episode (a campaign task); its row of figures."""
    world = episode.world
    out = inputs.record_dir / f"episode_{episode.index:02d}.rrd" if inputs.record_dir is not None else None
    main_thread = time.thread_time()
    s = run_world(inputs.world_path, out, world=world, record=out is not None).summary
    row = {k: s.get(k) for k in ROW_KEYS}
    row.update(episode=episode.index, sim_s=s.get("sim_s"), events=[e.kind for e in world.events],
               main_thread_cpu_s=round(time.thread_time() - main_thread, 3),
               object_position=[float(v) for v in world.objects[0].position])
    return row


def _episode_line(outcome: Outcome, done: int, total: int) -> str:
    if not outcome.ok():
        return f"{outcome.key} ({done}/{total}): ERROR {outcome.error.splitlines()[0] if outcome.error else ''}"
    row = outcome.value
    return (f"{outcome.key} ({done}/{total}): {row['status']} grasped={row['grasped']} side {row['side_initial']}->"
            f"{row['side_final']} (expected {row['side_expected']}) latency {row['detection_latency_ms']} ms "
            f"force {row['max_contact_force_N']} N, {outcome.wall_s:.1f} s wall, {outcome.cpu_s:.1f} s CPU")


def run_reach_benchmark(world_path: str | Path, episodes: int = EPISODES, seed: int = SEED, backend: Backend = SERIAL,
                        record_dir: Path | None = None, partial: Path | None = None, resume: bool = False,
                        progress: Callable[[str], None] | None = None, only: Sequence[int] | None = None) -> dict[str, Any]:
    """``episodes`` randomised runs of ``world_path`` (its events replaced) on ``backend``; the summary figures.

    ``only``: run just these episode indices (each the same world as in the whole study: a failing episode re-run alone).
    """
    world_path = Path(world_path)
    ensure_grasp_library(world_path)  # before the campaign: every worker reads the one library
    tasks = episode_tasks(world_path, episodes, seed, only)
    result = run_campaign("bench reach", tasks, run_episode, EpisodeInputs(world_path, record_dir), backend, partial, resume,
                          progress=None if progress is None else lambda o, d, t: progress(_episode_line(o, d, t)))
    figures = reach_figures(result)
    figures["control_step_comparison"] = compare_control_step(world_path)
    return figures


def _reaching_sim(world: World, world_path: Path, batched: bool) -> tuple[Simulation, ReachController]:
    """The world with ``control.batched_adapter = batched``, its reaching arm running the grasp library's reach (no tree, no vision)."""
    params = world.params
    control = params.control.model_copy(update={"batched_adapter": batched})
    world = world.model_copy(update={"params": params.model_copy(update={"control": control})})
    sim = build_simulation(world, world_path)
    p = world.params
    library = load_library(p.reach.store_dir, p.reach.skill, p.signals)
    arm = sim.robot.arms[ArmSide(p.reach.arm)]
    obj = world.objects[0]
    position = np.array([obj.position[0], obj.position[1], world.table.height + obj.height / 2.0])
    sources = SignalSources(object_position=position, object_points=None, others=[], hand_start=arm.hand2base()[:3, 3].copy(),
                            table_height_m=world.table.height, clock_s=0.0, draw=0.5)
    side = "right" if arm.hand2base()[1, 3] < position[1] else "left"

    def plan(q):
        return library[side].model.query(library[side].query(sources), y0=q).dmp, side

    controller = ReachController(arm.dynamics, plan(arm.joint_state().position)[0], side, plan, p.control, p.stiffness,
                                 p.observer, p.reach, time_s=sim.clock.now_s)
    arm.set_controller(controller)
    return sim, controller


def compare_control_step(world_path: str | Path, steps: int = COMPARE_STEPS, blocks: int = COMPARE_BLOCKS) -> dict[str, Any]:
    """The 1 kHz step on the old adapter path (one PyBullet call per arm) and the batched one, side by side in this process.

    Both simulations run the same reach (``world_path``'s object, its scripted events) from the same
    start; blocks of ``steps`` physics steps alternate between them so that the machine's load falls
    on both alike. Figures: each path's median CPU time of the reaching arm's control step and of a
    physics step (both arms' controllers, events, ``stepSimulation``), its real-time factor, and
    whether the two paths left the robot in bit-identical states.
    """
    world_path = Path(world_path)
    world = load_world(world_path)
    runs = {name: _reaching_sim(world, world_path, batched) for name, batched in (("old", False), ("new", True))}
    block_us: dict[str, list[float]] = {name: [] for name in runs}
    try:
        for _ in range(blocks):
            for name, (sim, _) in runs.items():
                started = time.process_time()
                for _ in range(steps):
                    sim.step()
                block_us[name].append(1e6 * (time.process_time() - started) / steps)
        figures: dict[str, Any] = {"steps": steps * blocks}
        for name, (sim, controller) in runs.items():
            physics = float(np.median(block_us[name]))
            figures[name] = {"control_step_us_median": round(float(np.median(controller.log.step_cpu_us)), 2),
                             "physics_step_us_median": round(physics, 2),
                             "physics_step_us_min": round(float(np.min(block_us[name])), 2),  # the block least disturbed by the machine's load
                             "realtime_factor": round(1e6 / (physics * world.params.control.control_hz), 3)}
        states = [np.concatenate([list(sim.joint_positions().values())] + [np.concatenate([a.joint_state().velocity, a.joint_state().effort])
                                                                          for a in sim.robot.arms.values()]) for sim, _ in runs.values()]
        figures["identical"] = bool(np.array_equal(states[0], states[1]))
    finally:
        for sim, _ in runs.values():
            sim.close()
    return figures


def reach_figures(result: CampaignResult) -> dict[str, Any]:
    """The study's figures from its campaign: the aggregate of the finished episodes plus the campaign's counts."""
    rows = []
    for outcome in result.outcomes:
        if outcome.ok():
            rows.append({**outcome.value, "wall_s": round(outcome.wall_s, 2), "cpu_s": round(outcome.cpu_s, 2)})
    figures = _aggregate(rows, result.wall_s)
    figures["failed_tasks"] = {o.key: o.error for o in result.errors()}
    figures["campaign"] = result.summary()
    return figures


def _aggregate(rows: list[dict[str, Any]], wall_s: float) -> dict[str, Any]:
    """The benchmark's figures over ``rows`` (one per finished episode); ``wall_s`` the campaign's wall time."""
    success = [bool(r["grasped"]) and r["status"] == "SUCCESS" for r in rows]
    latencies = [r["detection_latency_ms"] for r in rows if r["detection_latency_ms"] is not None]
    steps = [r["control_step_us_median"] for r in rows if r["control_step_us_median"] is not None]
    regens = [r["regen_us_median"] for r in rows if r["regen_us_median"] is not None]
    periods = [r["regen_period_ms_median"] for r in rows if r["regen_period_ms_median"] is not None]
    sim_total = sum(r["sim_s"] or 0.0 for r in rows)
    wall_total = sum(r["wall_s"] for r in rows)
    cpu_total = sum(r["cpu_s"] for r in rows)
    # the run's own thread (the second core takes the right image's features and the recording's JPEGs): what bounds
    # the wall time on an idle two-core machine, and a figure the machine's load leaves alone
    main_thread_total = sum(r.get("main_thread_cpu_s") or 0.0 for r in rows)
    control_rtf = [r["control_realtime_factor"] for r in rows if r["control_realtime_factor"]]
    control_rtf_wall = [r["control_realtime_factor_wall"] for r in rows if r.get("control_realtime_factor_wall")]
    steps_wall = [r["control_step_wall_us_median"] for r in rows if r.get("control_step_wall_us_median") is not None]
    pushed = [r for r in rows if "push" in r["events"]]
    figures = {
        "episodes": len(rows),
        "success_rate": round(float(np.mean(success)), 4) if rows else None,
        "side_correct_rate": round(float(np.mean([bool(r["side_correct"]) for r in rows])), 4) if rows else None,
        "side_switch_episodes": int(sum(1 for r in rows if r["switches"])),
        "pushed_episodes": len(pushed),
        "moving_object_episodes": int(sum(1 for r in rows if "move_object" in r["events"])),
        "detection_latency_ms_max": max(latencies) if latencies else None,
        "detection_latency_ms_median": float(np.median(latencies)) if latencies else None,
        "undetected_pushes": int(sum(1 for r in pushed if r["detection_latency_ms"] is None)),
        "control_step_us_median": round(float(np.median(steps)), 2) if steps else None,
        "control_step_wall_us_median": round(float(np.median(steps_wall)), 2) if steps_wall else None,
        "regen_period_ms_median": round(float(np.median(periods)), 3) if periods else None,
        "regen_us_median": round(float(np.median(regens)), 2) if regens else None,
        "regen_rate_max_hz": round(1e6 / float(np.median(regens)), 1) if regens else None,
        "realtime_factor": round(float(np.median(control_rtf)), 3) if control_rtf else None,
        "realtime_factor_wall": round(float(np.median(control_rtf_wall)), 3) if control_rtf_wall else None,
        "realtime_factor_with_vision": round(sim_total / wall_total, 3) if wall_total else None,
        "realtime_factor_with_vision_cpu": round(sim_total / cpu_total, 3) if cpu_total else None,
        "realtime_factor_with_vision_main_thread": round(sim_total / main_thread_total, 3) if main_thread_total else None,
        "max_contact_force_N": max(((r["max_contact_force_N"] or 0.0) for r in rows), default=None),
        "contact_force_below_140N_all": all((r["max_contact_force_N"] or 0.0) < 140.0 for r in rows),
        "final_position_error_mm_median": float(np.median([r["final_position_error_mm"] for r in rows if r["final_position_error_mm"] is not None] or [np.nan])),
        "wall_s": round(wall_s, 1),
        "targets": TARGETS,
        "per_episode": rows,
    }
    return figures
