"""Run one world: build the simulator, the recorder and the task's tree; tick; summarise.

The tree is ticked at ``run.tick_hz`` of simulated time (the seed's 30 Hz camera rate); between
ticks the simulator steps physics at the control rate, running each arm's active controller. The
run stops when the root returns SUCCESS or FAILURE, or at the time limit, and writes
``<out>.summary.json`` (atomically) beside the ``.rrd`` recording.

Outputs (:func:`claim_outputs`). Before anything is written a run takes an exclusive lock on its
recording path (``<out>.lock``: a second run on the same path is refused at once), checks that the
folder is writable and removes the previous run's recording, partial recording and summary there,
so that whatever a killed run leaves cannot be mistaken for its result. The recording is written to
``<out>.part`` and renamed when closed; the summary follows it.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import cv2
import numpy as np
import py_trees
from py_trees.common import Status
from pydantic import ValidationError
from threadpoolctl import threadpool_limits

from app.figures import task_figures
from app.session import (
    hold_home_posture,
    object_shapes,
    partner_prior,
    recording_path,
    store_partner_experience,
    summary_path_for,
    task_context,
)
from app.sim import Simulation, build_simulation
from app.sim.mobile import MobileSimulation
from app.storage import (
    DISK_ERRNOS,
    InputError,
    LockHeld,
    PathLock,
    StorageError,
    check_writable_dir,
    describe_os_error,
    write_json_atomic,
)
from app.telemetry import BlueprintParams, LiveViewer, ObjectShape, RerunRecorder, git_revision, task_blueprint
from app.telemetry.null import NullRecorder
from app.telemetry.recorder import partial_path_for
from app.telemetry.signals import TerminationRequested, install_termination_handler, raise_if_requested, restore_handlers
from app.world import Run, World, load_world
from behaviours.trees import create_tree


#: Environment variables that bound a renderer's own threads (Mesa's llvmpipe, behind the EGL renderer plugin,
#: starts one per core when it creates a context).
RENDER_THREAD_VARIABLES = ("LP_NUM_THREADS",)


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """BLAS, OpenCV and a software GL renderer limited to one thread each while the block runs (OpenCV's matcher and
    llvmpipe would each take every core).

    Every run computes under it (:func:`run_unrecorded`, :func:`run_claimed`), a study's worker as much as ``xperience run``: the
    results of some BLAS calls depend on the thread count in their last bits, and a push's contact
    amplifies those bits (issue 13: world 20 of bench explore, run alone with two BLAS threads, verified
    its first push where its one-thread bench run did not, and the two runs ended differently).
    """
    opencv_threads = cv2.getNumThreads()
    saved = {name: os.environ.get(name) for name in RENDER_THREAD_VARIABLES}
    cv2.setNumThreads(1)
    os.environ.update({name: "1" for name in RENDER_THREAD_VARIABLES})
    try:
        with threadpool_limits(1):
            yield
    finally:
        cv2.setNumThreads(opencv_threads)
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@dataclass(frozen=True)
class RunResult:
    """What a run produced: the summary written next to the recording, and the paths."""

    summary: dict[str, Any]
    recording: Path | None  # None: run without a recording (``record=False``)
    summary_path: Path | None


@dataclass
class _Progress:
    """Where a run stands: what the summary reports however the run ends."""

    status: str = "ERROR"
    ticks: int = 0
    sim_s: float = 0.0
    figures: dict[str, Any] = field(default_factory=dict)
    error: str | None = None


def apply_overrides(world: World, seed: int | None, max_sim_s: float | None) -> World:
    """``world`` with the command line's seed and time limit, checked by the schema's own bounds.

    Raises
    ------
    InputError
        Naming the option when it is out of the schema's range.
    """
    updates: dict[str, Any] = {}
    if seed is not None:
        if not 0 <= seed < 2**32:
            raise InputError(f"--seed: expected an integer in [0, 2^32), got {seed}")
        updates["seed"] = seed
    if max_sim_s is not None:
        try:
            updates["run"] = Run.model_validate({**world.run.model_dump(), "max_sim_s": float(max_sim_s)})
        except ValidationError:
            most = next(m.le for m in Run.model_fields["max_sim_s"].metadata if getattr(m, "le", None) is not None)
            raise InputError(f"--max-sim-s: expected a positive number of seconds, at most {most:g}, got {max_sim_s}") from None
    return world.model_copy(update=updates)


@dataclass(frozen=True)
class ClaimedOutputs:
    """A run's output paths, held under its lock (see :func:`claim_outputs`)."""

    recording: Path
    summary_path: Path


@contextlib.contextmanager
def claim_outputs(recording: Path) -> Iterator[ClaimedOutputs]:
    """Lock ``recording`` for this process, check its folder is writable, clear what an earlier run left there.

    Raises
    ------
    InputError
        ``--out`` names a folder, its folder cannot be written, or another process writes the same
        recording; nothing is written then.
    """
    summary_path = summary_path_for(recording)
    for path in (recording, summary_path):
        if path.is_dir():
            raise InputError(f"--out: {path} is a folder; name a file (e.g. {path / 'run.rrd'})")
    try:
        check_writable_dir(recording.parent)
    except OSError as error:
        raise InputError(f"--out: cannot write into {recording.parent} ({describe_os_error(error)})") from None
    lock = PathLock(recording)
    try:
        lock.acquire()
    except LockHeld as held:
        raise InputError(f"--out: {recording} is being written by another run (process {held.holder or '?'}); "
                         f"wait for it or choose another --out") from None
    except OSError as error:
        raise InputError(f"--out: cannot lock {lock.lock_path} ({describe_os_error(error)})") from None
    try:
        for stale in (summary_path, recording, partial_path_for(recording)):
            stale.unlink(missing_ok=True)  # a run killed later must not leave the previous run's result beside its own
        yield ClaimedOutputs(recording, summary_path)
    finally:
        lock.release()


def log_tick(recorder: RerunRecorder, sim: Simulation, root: py_trees.behaviour.Behaviour, shapes: dict[str, ObjectShape],
             viewer_hz: float = 0.0) -> None:
    """One tick's telemetry: the tree, the blackboard's changes, the robot's joints and true wrist forces, the objects
    (their shapes once), the simulation's own extras, and the cameras' images when the tree took none for ``1/viewer_hz``
    s. Reads ground truth only: nothing here draws on the robot's noise."""
    recorder.log_tree(root)
    viewer_frame = getattr(getattr(sim.robot, "stereo", None), "viewer_frame", None)
    age = recorder.images_age_s()  # infinite until the tree's first picture: a task that never looks gets none
    if viewer_hz > 0 and viewer_frame is not None and math.isfinite(age) and age >= 1.0 / viewer_hz - 1e-9:
        recorder.log_stereo(viewer_frame())
    recorder.log_blackboard(py_trees.blackboard.Blackboard.storage)
    recorder.log_robot_state(sim.joint_positions())  # the joints' transforms place every link: no link poses computed
    for side in sim.robot.arms:  # the exact wrench (evaluation): the robot's own sensor would draw noise
        force = sim.evaluation.wrist_wrench(side)[:3]
        recorder.log_scalar(f"forces/wrist_{side.value}_N", float(np.linalg.norm(force)))
    recorder.log_objects({n: p.matrix for n, p in sim.evaluation.object_poses().items()}, shapes)
    log_telemetry = getattr(sim, "log_telemetry", None)  # a simulation's own extra telemetry
    if log_telemetry is not None:
        log_telemetry(recorder)


#: Where a mobile world's 3-D view looks (base frame at the start, m) and where its eye sits relative to that, m.
MOBILE_LOOK_TARGET_M = (1.0, 0.0, 0.6)
MOBILE_EYE_OFFSET_M = (-1.0, -3.5, 2.6)


def blueprint_params(world: World) -> BlueprintParams:
    """The 3-D view looks at the table-top centre; a mobile world's from farther back, above the
    robot's start, so the base stays in view as it drives (seen too close, the arms fill the view)."""
    if world.carry is not None or world.guide is not None:
        return BlueprintParams(look_target_m=MOBILE_LOOK_TARGET_M, eye_offset_m=MOBILE_EYE_OFFSET_M)
    t = world.table
    return BlueprintParams(look_target_m=(t.position[0], t.position[1], t.height))


def log_scene(recorder: RerunRecorder, world: World, sim: Simulation) -> None:
    """What stays put: the table (a mobile world has none)."""
    if not isinstance(sim, MobileSimulation):
        t = world.table
        recorder.log_table(t.position, t.size, t.height, t.thickness, t.color)


def tick_until_done(sim: Simulation, recorder: RerunRecorder | None, root: py_trees.behaviour.Behaviour, world: World,
                    state: _Progress, progress: Callable[[float, float], None] | None,
                    on_tick: Callable[[Simulation], None] | None = None) -> None:
    """Tick the tree at ``run.tick_hz`` until the root ends or the time limit; ``state`` follows along.

    ``recorder`` None: no per-tick telemetry (a study's unrecorded run). ``on_tick(sim)`` runs after
    every tick (a study's ground-truth probe: it reads the evaluation interface, never the tree's inputs).
    """
    shapes = object_shapes(world)
    tick_s = 1.0 / world.run.tick_hz
    while True:
        raise_if_requested()
        state.sim_s = sim.robot.clock.now_s()
        if recorder is not None:
            recorder.set_time(state.ticks, state.sim_s)
        tick_started = time.perf_counter()
        root.tick_once()
        if recorder is not None:
            recorder.log_tick_time(1e3 * (time.perf_counter() - tick_started))
            log_tick(recorder, sim, root, shapes, world.robot.stereo.viewer_hz)
        shapes = {}
        state.ticks += 1
        if on_tick is not None:
            on_tick(sim)
        if progress is not None:
            progress(state.sim_s, world.run.max_sim_s)
        if root.status in (Status.SUCCESS, Status.FAILURE):
            state.status = root.status.value
            tip = root.tip()
            if state.status == "FAILURE" and tip is not None:
                state.figures["failed_behaviour"] = tip.name
                state.figures["failure_reason"] = tip.feedback_message
            return
        if state.sim_s + tick_s > world.run.max_sim_s + 1e-9:
            state.status = "TIMEOUT"
            return
        sim.advance(tick_s)


def final_figures(world: World, sim: Simulation) -> dict[str, Any]:
    """The task's figures and every object's final pose (row-major 3 x 4 ``obj2base``)."""
    figures = task_figures(world, sim.evaluation)
    figures["renderer"] = sim.renderer  # what robot.stereo.render.renderer resolved to ('auto' probes the EGL plugin)
    figures["final_object_poses"] = {
        name: [float(v) for v in pose.matrix[:3, :].ravel()] for name, pose in sim.evaluation.object_poses().items()
    }
    return figures


def _partner_figures(world: World, world_path: Path, root: py_trees.behaviour.Behaviour, state: _Progress,
                     prior_info: dict[str, Any] | None) -> None:
    """A carry's summary says which partner model it started from and which it stored (then stores it)."""
    if world.task.name != "carry":
        return
    state.figures["partner_prior"] = prior_info
    state.figures["partner_model_stored"] = store_partner_experience(world, world_path, root, state.status, prior_info)


def run_summary(world: World, world_path: Path, recording: Path, state: _Progress, wall_s: float) -> dict[str, Any]:
    """The summary written beside the recording (README: "Every run also writes ...")."""
    summary = {
        "status": state.status,
        "task": world.task.name,
        "world": str(world_path),
        "seed": world.seed,
        "sim_s": round(state.sim_s, 6),
        "wall_s": round(wall_s, 3),
        "ticks": state.ticks,
        "recording": None if recording is None else str(recording),
        **state.figures,
    }
    if state.error is not None:
        summary["error"] = state.error
    return summary


def run_world(
    world_path: str | Path,
    out: str | Path | None = None,
    seed: int | None = None,
    max_sim_s: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    *,
    world: World | None = None,
    record: bool = True,
    live: LiveViewer | None = None,
    on_tick: Callable[[Simulation], None] | None = None,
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
    world : World, optional
        The world model already in memory (a study's episode); ``world_path`` then only resolves
        its robot model and names the run.
    record : bool
        False runs with no recording and no summary file (the summary is only returned).
    live : LiveViewer, optional
        Also stream the recording to a viewer (spawned, or at an address) while the file is written.
    on_tick : callable, optional
        ``on_tick(sim)`` after every tick (a study's ground-truth probe, see :func:`tick_until_done`).

    Raises
    ------
    app.storage.InputError
        For a bad world file, an override out of range or an output that cannot be claimed; nothing
        is written then.
    app.storage.StorageError
        If the disk fails mid-run (no space, file too large); the message names the file.
    """
    world_path = Path(world_path)
    world = apply_overrides(load_world(world_path) if world is None else world, seed, max_sim_s)
    if not record:
        return run_unrecorded(world, world_path, progress, on_tick)
    with claim_outputs(recording_path(world_path, out)) as claimed:
        return run_claimed(world, world_path, claimed, progress, live, on_tick)


@one_thread()  # the same numbers whatever the cores and whoever runs it (a study's worker, `xperience run`)
def run_unrecorded(world: World, world_path: Path, progress: Callable[[float, float], None] | None = None,
                   on_tick: Callable[[Simulation], None] | None = None) -> RunResult:
    """Run the validated ``world`` with no recording and no summary file (a study's worker); the summary is returned."""
    py_trees.blackboard.Blackboard.clear()  # no state leaks from an earlier run in this process
    prior, prior_info = partner_prior(world)
    root = create_tree(world.task.name, task_context(world, prior))
    started = time.perf_counter()
    state = _Progress()
    recorder = NullRecorder()
    with build_simulation(world, world_path) as sim:
        try:
            hold_home_posture(sim, world)
            sim.prepare_rendering()  # the render process builds its scene while the tree is set up
            py_trees.trees.setup(root, robot=sim.robot, recorder=recorder)
            tick_until_done(sim, None, root, world, state, progress, on_tick)
            state.figures.update(final_figures(world, sim))
            _partner_figures(world, world_path, root, state, prior_info)
        finally:
            root.shutdown()
    return RunResult(run_summary(world, world_path, None, state, time.perf_counter() - started), None, None)


@one_thread()  # as run_unrecorded
def run_claimed(world: World, world_path: Path, claimed: ClaimedOutputs,
                progress: Callable[[float, float], None] | None = None, live: LiveViewer | None = None,
                on_tick: Callable[[Simulation], None] | None = None) -> RunResult:
    """Run the validated ``world`` into the outputs ``claimed`` (:func:`claim_outputs`); see :func:`run_world`."""
    recording, summary_path = claimed.recording, claimed.summary_path
    py_trees.blackboard.Blackboard.clear()  # no state leaks from an earlier run in this process
    prior, prior_info = partner_prior(world)
    root = create_tree(world.task.name, task_context(world, prior))
    started = time.perf_counter()
    state = _Progress()
    summary: dict[str, Any] | None = None
    try:
        with build_simulation(world, world_path) as sim, RerunRecorder(
            recording, world_name=world_path.stem, seed=world.seed, jpeg_quality=world.robot.stereo.jpeg_quality,
            task=world.task.name, properties={"world": str(world_path), "git_revision": git_revision(Path(__file__).parent)},
            live=live, blueprint=task_blueprint(world.task.name, params=blueprint_params(world)),
        ) as recorder:
            previous_handlers = install_termination_handler()
            try:
                recorder.log_robot_model(sim.urdf_path)
                log_scene(recorder, world, sim)
                hold_home_posture(sim, world)
                sim.prepare_rendering()
                py_trees.trees.setup(root, robot=sim.robot, recorder=recorder)
                tick_until_done(sim, recorder, root, world, state, progress, on_tick)
                state.figures.update(final_figures(world, sim))
                _partner_figures(world, world_path, root, state, prior_info)
            except KeyboardInterrupt:
                state.status, state.error = "INTERRUPTED", "interrupted by the user (SIGINT)"
                raise
            except TerminationRequested:
                state.status, state.error = "TERMINATED", "terminated by a signal"
                raise
            except Exception as exc:
                state.status, state.error = "ERROR", f"{type(exc).__name__}: {exc}"
                raise
            finally:
                restore_handlers(previous_handlers)
                root.shutdown()
                summary = run_summary(world, world_path, recording, state, time.perf_counter() - started)
                level = {"SUCCESS": "INFO", "TIMEOUT": "WARN", "INTERRUPTED": "WARN", "TERMINATED": "WARN"}.get(state.status, "ERROR")
                recorder.log_text("run", f"{state.status} after {state.ticks} ticks, {state.sim_s:.2f} s simulated"
                                  + (f": {state.error}" if state.error else ""), level=level)
    except OSError as error:
        if error.errno not in DISK_ERRNOS:
            raise
        failure = f"cannot write the recording {describe_os_error(error)}"
        if summary is not None:  # the run's figures are kept; the summary says the recording is incomplete
            summary.update(recording=str(partial_path_for(recording)), recording_error=failure)
        raise StorageError(f"{failure}; what was written stays there, the summary {summary_path} says how far the run got") from None
    finally:
        if summary is not None:  # after the recording is closed and renamed: the summary never names a missing file
            try:
                write_json_atomic(summary_path, summary)
            except OSError as error:
                raise StorageError(f"cannot write the summary {summary_path} ({describe_os_error(error)})") from None
    return RunResult(summary, recording, summary_path)
