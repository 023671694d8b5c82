"""Run one world: build the simulator, the recorder and the task's tree; tick; summarise.

The tree is ticked at ``run.tick_hz`` of simulated time (the seed's 30 Hz camera rate); between
ticks the simulator steps physics at the control rate, running each arm's active controller. The
run stops when the root returns SUCCESS or FAILURE, or at the time limit, and writes
``<out>.summary.json`` (atomically) beside the ``.rrd`` recording.
"""

from __future__ import annotations

import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import py_trees
from py_trees.common import Status

from app.figures import task_figures
from app.storage import write_json_atomic
from app.sim import Simulation, build_simulation
from app.telemetry import ObjectShape, RerunRecorder
from app.telemetry.signals import TerminationRequested, install_termination_handler, restore_handlers
from app.world import World, load_world
from behaviours.ports import ArmSide
from behaviours.trees import TaskContext, create_tree
from skills.control.computed_torque import ComputedTorqueController, HoldPosture
from skills.vision.segmentation import TableRegion

SUMMARY_SUFFIX = ".summary.json"


@dataclass(frozen=True)
class RunResult:
    """What a run produced: the summary written next to the recording, and the paths."""

    summary: dict[str, Any]
    recording: Path
    summary_path: Path


def summary_path_for(recording: Path) -> Path:
    """``recordings/x.rrd`` → ``recordings/x.summary.json``."""
    return recording.with_suffix("").with_name(recording.with_suffix("").name + SUMMARY_SUFFIX)


def object_shapes(world: World) -> dict[str, ObjectShape]:
    """How the recorder draws each object of the world file."""
    shapes = {}
    for obj in world.objects:
        if obj.shape == "box":
            shapes[obj.name] = ObjectShape.box(obj.size, obj.color)
        else:
            shapes[obj.name] = ObjectShape.cylinder(obj.radius, obj.height, obj.color)
    return shapes


def hold_home_posture(sim: Simulation, world: World) -> None:
    """Give each arm a computed-torque controller holding its home posture (the idle behaviour)."""
    homes = {ArmSide.LEFT: world.robot.home_left, ArmSide.RIGHT: world.robot.home_right}
    for side, arm in sim.robot.arms.items():
        arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(np.array(homes[side])), world.params.control))


def task_context(world: World) -> TaskContext:
    """The scene layout the robot is told about: the tunables and where the table top is."""
    table = world.table
    extra = {}
    if world.carry is not None:
        from app.sim.mobile import object_reach_m

        extra = {"object_reach_m": object_reach_m(world), "carry_predictive": world.carry.mode == "predictive"}
    return TaskContext(
        params=world.params, table=TableRegion((table.position[0], table.position[1], table.height), table.size), **extra
    )


def run_world(
    world_path: str | Path,
    out: str | Path | None = None,
    seed: int | None = None,
    max_sim_s: float | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> RunResult:
    """Run a world file to the end and return its summary.

    Parameters
    ----------
    world_path : path
        The world file; validated before anything is written.
    out : path, optional
        Recording path (``.rrd`` is appended if missing). Default ``recordings/<world>.rrd``.
    seed : int, optional
        Overrides the world's seed.
    max_sim_s : float, optional
        Overrides ``run.max_sim_s``.
    progress : callable, optional
        Called after each tick with (simulated seconds, limit in seconds).

    Raises
    ------
    app.world.WorldFileError
        For a bad world file or an override out of range; nothing is written then.
    """
    world_path = Path(world_path)
    world = load_world(world_path)
    updates: dict[str, Any] = {}
    if seed is not None:
        if not 0 <= seed < 2**32:
            raise ValueError(f"--seed: expected an integer in [0, 2^32), got {seed}")
        updates["seed"] = seed
    if max_sim_s is not None:
        if not (np.isfinite(max_sim_s) and max_sim_s > 0):
            raise ValueError(f"--max-sim-s: expected a positive number of seconds, got {max_sim_s}")
        updates["run"] = world.run.model_copy(update={"max_sim_s": float(max_sim_s)})
    world = world.model_copy(update=updates)
    if world.task.name == "reach":  # a run that lacks its grasp library coaches it first (then cached)
        from app.coach_grasp import ensure_grasp_library

        ensure_grasp_library(world_path)
    recording = Path(out) if out is not None else Path("recordings") / f"{world_path.stem}.rrd"
    if recording.suffix != ".rrd":
        recording = recording.with_name(recording.name + ".rrd")
    summary_path = summary_path_for(recording)

    py_trees.blackboard.Blackboard.clear()  # no state leaks from an earlier run in this process
    root = create_tree(world.task.name, task_context(world))
    started = time.perf_counter()
    status, ticks = "ERROR", 0
    sim_s = 0.0
    figures: dict[str, Any] = {}
    error: str | None = None
    with build_simulation(world, world_path) as sim, RerunRecorder(
        recording, world_name=world_path.stem, seed=world.seed, jpeg_quality=world.robot.stereo.jpeg_quality
    ) as recorder:
        previous_handlers = install_termination_handler()
        try:
            recorder.log_robot_model(sim.urdf_path)
            shapes = object_shapes(world)
            hold_home_posture(sim, world)
            py_trees.trees.setup(root, robot=sim.robot, recorder=recorder)
            tick_s = 1.0 / world.run.tick_hz
            while True:
                sim_s = sim.robot.clock.now_s()
                recorder.set_time(ticks, sim_s)
                tick_started = time.perf_counter()
                root.tick_once()
                recorder.log_scalar("tick_ms", 1e3 * (time.perf_counter() - tick_started))
                recorder.log_tree(root)
                recorder.log_robot_state(sim.joint_positions(), sim.link_poses())
                recorder.log_objects({n: p.matrix for n, p in sim.evaluation.object_poses().items()}, shapes)
                log_telemetry = getattr(sim, "log_telemetry", None)  # a simulation's own extra telemetry
                if log_telemetry is not None:
                    log_telemetry(recorder)
                shapes = {}
                ticks += 1
                if progress is not None:
                    progress(sim_s, world.run.max_sim_s)
                if root.status in (Status.SUCCESS, Status.FAILURE):
                    status = root.status.value
                    tip = root.tip()
                    if status == "FAILURE" and tip is not None:
                        figures["failed_behaviour"] = tip.name
                        figures["failure_reason"] = tip.feedback_message
                    break
                if sim_s + tick_s > world.run.max_sim_s + 1e-9:
                    status = "TIMEOUT"
                    break
                sim.advance(tick_s)
            figures.update(task_figures(world, sim.evaluation))
            figures["final_object_poses"] = {
                name: [float(v) for v in pose.matrix[:3, :].ravel()] for name, pose in sim.evaluation.object_poses().items()
            }
        except KeyboardInterrupt:
            status, error = "INTERRUPTED", "interrupted by the user (SIGINT)"
            raise
        except TerminationRequested:
            status, error = "TERMINATED", "terminated by a signal"
            raise
        except Exception as exc:
            status, error = "ERROR", f"{type(exc).__name__}: {exc}"
            raise
        finally:
            restore_handlers(previous_handlers)
            root.shutdown()
            summary = {
                "status": status,
                "task": world.task.name,
                "world": str(world_path),
                "seed": world.seed,
                "sim_s": round(sim_s, 6),
                "wall_s": round(time.perf_counter() - started, 3),
                "ticks": ticks,
                "recording": str(recording),
                **figures,
            }
            if error is not None:
                summary["error"] = error
            recorder.log_text("run", f"{status} after {ticks} ticks, {sim_s:.2f} s simulated")
            write_json_atomic(summary_path, summary)
    return RunResult(summary, recording, summary_path)
