"""Benchmark of the PyBullet adapter: control-loop rate, stereo capture time, and the recording's size per simulated second."""

from __future__ import annotations

import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb

from app.run import run_world
from app.sim import build_simulation
from app.sim.render import egl_available
from app.sim.urdf_model import RECOMMENDED_HOME_LEFT, RECOMMENDED_HOME_RIGHT
from app.telemetry import RerunRecorder
from app.world import Render, load_world, parse_world, robot_urdf_path, with_stereo
from behaviours.ports import ArmSide
from skills.control.computed_torque import ComputedTorqueController, HoldPosture
from skills.vision.stereo import match_stereo

#: TinyRenderer with the segmentation pass in every capture (main before the EGL renderer), float pixel noise, the
#: scene as it is at the call (no camera latency).
OLD_RENDER = Render(renderer="tiny", noise="float", worker=False)
#: The EGL path (opt-in: the default stays TinyRenderer): scissored clear, no shadow pass, table noise. These paths draw
#: in the simulation's process (``worker = False``): :data:`WORKER_RENDER` is the one with the render worker.
EGL_RENDER = Render(renderer="auto", noise="table", worker=False)
#: Main's opt-in EGL path at 290323b: the plugin's whole-buffer clear and shadow-map pass in every drawing, float noise.
MAIN_EGL_RENDER = Render(renderer="auto", egl_scissor=False, egl_shadow_map=True, noise="float", worker=False)
#: The render path before issue 16 (robot.stereo.render): boxes drawn first, full robot meshes, float noise.
PRE16_RENDER = Render(renderer="tiny", planes_last=False, plane_tile_m=0.0, robot_mesh_cell_m=0.0, noise="float", worker=False)

#: Two objects added to the default world's three, so five rest on the table.
_EXTRA_OBJECTS = (
    {"name": "bench_box", "shape": "box", "size": [0.06, 0.06, 0.1], "position": [0.8, 0.1], "mass": 0.2},
    {"name": "bench_can", "shape": "cylinder", "radius": 0.03, "height": 0.12, "position": [0.8, -0.15], "mass": 0.3},
)


def _world_with_five_objects(world_path: Path, width: int, height: int) -> Any:
    data = tomllib.loads(Path(world_path).read_text(encoding="utf-8"))
    objects = list(data.get("objects", []))
    for extra in _EXTRA_OBJECTS:
        if len(objects) >= 5:
            break
        objects.append(dict(extra))
    data["objects"] = objects[:5]
    stereo = dict(data.setdefault("robot", {}).get("stereo", {}))
    stereo.update(width_px=width, height_px=height)
    data["robot"]["stereo"] = stereo
    # The mounts' home postures (hands above the table): arms resting in the table cost ~1 ms per step.
    data["robot"].setdefault("home_left", list(RECOMMENDED_HOME_LEFT))
    data["robot"].setdefault("home_right", list(RECOMMENDED_HOME_RIGHT))
    return parse_world(data, str(world_path))


def _with_render(world: Any, render: Render | None) -> Any:
    """``world`` drawn with ``render``; a TinyRenderer path (the old ones) also without camera latency, as before."""
    if render is None:
        return world
    return with_stereo(world, render=render, **({"latency_frames": 0} if render.renderer == "tiny" else {}))


def _old_path(render: Render | None) -> bool:
    """Whether ``render`` names a path whose captures rendered the segmentation every time (:data:`OLD_RENDER`,
    :data:`PRE16_RENDER`)."""
    return render is OLD_RENDER or render is PRE16_RENDER


def _stereo_ms(world_path: Path, width: int, height: int, captures: int, render: Render | None = None) -> float:
    world = _with_render(_world_with_five_objects(world_path, width, height), render)
    with build_simulation(world, world_path) as sim:
        sim.evaluation.record_captures(_old_path(render))
        sim.robot.stereo.capture()  # warm-up (texture upload)
        if sim.robot.stereo.worker is not None:
            sim.robot.stereo.worker.ready(wait=True)  # the render worker's drawings timed, not its start-up
        times = []
        for _ in range(captures):
            start = time.perf_counter()
            sim.robot.stereo.capture()
            times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def _median_ms(call: Any, repeats: int, clock: Any = time.perf_counter) -> float:
    call()  # warm-up
    times = []
    for _ in range(repeats):
        start = clock()
        call()
        times.append(clock() - start)
    return float(np.median(times) * 1e3)


def stereo_profile(world_path: Path, width: int, height: int, captures: int, render: Render | None = None) -> dict[str, float]:
    """Where one stereo capture's time goes (median ms): per stage, wall clock and CPU time of this process.

    Stages: ``render`` (one camera's ``getCameraImage`` as a capture calls it: with the segmentation
    pass on an old path, without it on the new), ``render_segmentation`` (the same with the
    segmentation pass, what a ground-truth probe pays), ``convert`` (its buffers to image, depth and
    segmentation arrays), ``noise`` (one image's pixel noise), ``capture`` (both cameras, everything:
    on the new path also setting the moved bodies back to the exposure and forward again), ``match``
    (Harris + SIFT + stereo matching of the pair with the world's params). CPU time counts every
    thread of this process (Mesa's llvmpipe rasterises on several).
    """
    world = _with_render(_world_with_five_objects(world_path, width, height), render)
    figures: dict[str, float] = {}
    with build_simulation(world, world_path) as sim:
        stereo = sim.robot.stereo
        old = _old_path(render)
        sim.evaluation.record_captures(old)
        left, _ = stereo.camera_poses()
        buffers = stereo.render_buffers(left)
        rgb = stereo.convert_buffers(*buffers)[0]
        frame = stereo.capture()
        sim.advance(1.0 / world.robot.stereo.camera_hz)  # the next capture hands over the exposure of one period ago
        stages = {"render": lambda: stereo.render_buffers(left, segmentation=old),
                  "render_segmentation": lambda: stereo.render_buffers(left, segmentation=True),
                  "convert": lambda: stereo.convert_buffers(*buffers),
                  "noise": lambda: stereo.noisy(rgb), "capture": stereo.capture,
                  "match": lambda: match_stereo(frame.left, frame.right, frame.calibration, world.params.stereo)}
        for name, call in stages.items():
            figures[f"{name}_ms"] = _median_ms(call, captures)
            figures[f"{name}_cpu_ms"] = _median_ms(call, captures, time.process_time)
    return figures


#: :data:`EGL_RENDER` with the render worker (perception beside control: ``latency_frames = 1``).
WORKER_RENDER = EGL_RENDER.model_copy(update={"worker": True})


def camera_period_ms(world_path: Path, width: int, height: int, periods: int, render: Render,
                     latency_frames: int = 1) -> dict[str, float]:
    """The tree's 30 Hz loop on ``render`` with ``latency_frames`` camera periods of latency: median wall ms of one
    camera period (physics and both arms' control through it, then one capture) and of the capture alone (with the
    worker at latency 1: the wait for a frame drawn during the period; at 0 both cameras drawn at the call, the right
    one by the worker, and the pixel noise); keys ``period_ms`` and ``capture_ms``."""
    world = with_stereo(_world_with_five_objects(world_path, width, height), render=render, latency_frames=latency_frames)
    with build_simulation(world, world_path) as sim:
        period = 1.0 / world.robot.stereo.camera_hz
        sim.advance(period)
        sim.robot.stereo.capture()  # warm-up: the worker starts and the captures stream
        if sim.robot.stereo.worker is not None:
            sim.robot.stereo.worker.ready(wait=True)  # until it is up, frames are drawn in this process
        totals, waits = [], []
        for _ in range(periods):
            start = time.perf_counter()
            sim.advance(period)
            middle = time.perf_counter()
            sim.robot.stereo.capture()
            end = time.perf_counter()
            totals.append(end - start)
            waits.append(end - middle)
    return {"period_ms": float(np.median(totals) * 1e3), "capture_ms": float(np.median(waits) * 1e3)}


#: The default path (auto, the worker, float noise drawn ahead) with the noise drawn at each capture: the old path of
#: ``render.noise_prefetch``.
NO_PREFETCH_RENDER = Render(noise_prefetch=False)
#: The default path with the noise drawn a whole pair at a time after the pair was taken: the old path of
#: ``render.noise_ahead_images``.
PAIR_NOISE_RENDER = Render(noise_ahead_images=0)


def lean_step_comparison(world_path: Path, steps: int = 250, blocks: int = 12) -> dict[str, float]:
    """``control.lean_step`` off and on side by side: two simulations of the five-object world holding both arms, blocks of
    ``steps`` physics steps alternated between them; each one's median thread CPU per step, us, and whether they stayed
    bit-identical."""
    base = _world_with_five_objects(world_path, 320, 240)
    sims = {}
    for name, lean in (("array", False), ("lean", True)):
        control = base.params.control.model_copy(update={"lean_step": lean})
        world = base.model_copy(update={"params": base.params.model_copy(update={"control": control})})
        sims[name] = build_simulation(world, world_path)
    try:
        for sim in sims.values():
            for side, arm in sim.robot.arms.items():
                home = base.robot.home_left if side is ArmSide.LEFT else base.robot.home_right
                arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(np.array(home)), sim.world.params.control))
            sim.advance(0.1)
        block_us: dict[str, list[float]] = {name: [] for name in sims}
        for _ in range(blocks):
            for name, sim in sims.items():
                started = time.thread_time()
                for _ in range(steps):
                    sim.step()
                block_us[name].append(1e6 * (time.thread_time() - started) / steps)
        states = [np.array(list(sim.joint_positions().values())) for sim in sims.values()]
        figures = {f"step_us_{name}": float(np.median(us)) for name, us in block_us.items()}
        figures["identical"] = float(np.array_equal(states[0], states[1]))
    finally:
        for sim in sims.values():
            sim.close()
    return figures


def worker_ready_s(world_path: Path, reuse: bool) -> float:
    """Wall s from a simulation's first drawing until its render process draws (its scene built), with a fresh
    process per simulation or the one an earlier simulation left (``render.worker_reuse``); a simulation is run
    first either way, so a reused process is there."""
    world = with_stereo(_world_with_five_objects(world_path, 320, 240),
                        render=Render(worker_reuse=reuse), latency_frames=0)
    for _ in range(2):
        with build_simulation(world, world_path) as sim:
            start = time.perf_counter()
            sim.robot.stereo.capture()  # the first drawing starts (or takes) the render process
            sim.robot.stereo.worker.ready(wait=True)
            ready = time.perf_counter() - start
    return ready


#: The recording's size budget beyond the robot model, kB per simulated second, on the bench world
#: (tabletop: the look task captures every tick, two 640x480 JPEGs of ~19 kB at 30 Hz: ~1150 kB/s
#: measured). A task that captures less writes far less: explore averages 120 kB/s (235 kB/s
#: before issue 17, uncompacted, collision meshes included).
RECORDING_BUDGET_KB_PER_SIM_S = 1500.0
#: Camera periods timed by :func:`camera_period_ms`.
PERIODS = 30
#: Simulated seconds of the world run whose recording is measured.
RECORDING_SIM_S = 3.0


def recording_size(world_path: Path, sim_s: float = RECORDING_SIM_S) -> dict[str, float]:
    """Run ``world_path`` for ``sim_s`` simulated seconds into a temporary recording (compacted on
    close, as every run) and measure it: ``recording_static_kB`` (the robot model, written once),
    ``recording_kB_per_sim_s`` (the rest per simulated second), its budget and whether it holds."""
    with tempfile.TemporaryDirectory(prefix="xperience-bench-") as folder:
        result = run_world(world_path, Path(folder) / "bench.rrd", max_sim_s=sim_s)
        size = result.recording.stat().st_size
        simulated = max(float(result.summary["sim_s"]), 1e-9)
        model = Path(folder) / "model.rrd"
        with RerunRecorder(model, task=load_world(world_path).task.name) as recorder:
            recorder.log_robot_model(robot_urdf_path(load_world(world_path), world_path))
        static = model.stat().st_size
    per_s = max(size - static, 0) / 1e3 / simulated
    return {"recording_static_kB": static / 1e3, "recording_kB_per_sim_s": per_s,
            "recording_budget_kB_per_sim_s": RECORDING_BUDGET_KB_PER_SIM_S,
            "recording_within_budget": float(per_s <= RECORDING_BUDGET_KB_PER_SIM_S)}


def run_sim_benchmark(world_path: Path, seconds: float = 2.0, captures: int = 5) -> dict[str, Any]:
    """Measure the adapter on ``world_path`` made up to five objects.

    Returns
    -------
    dict
        ``steps_per_s`` (physics + both arms' computed-torque control, wall clock),
        ``realtime_factor`` (simulated s per wall s at the world's control rate, 1 kHz by default),
        ``control_hz``, ``step_us`` (mean wall time per control step), ``physics_only_steps_per_s``,
        ``renderer`` ('egl' or 'tiny': what the world's ``render.renderer`` resolved to here),
        ``egl_available``, ``stereo_ms_320`` and ``stereo_ms_640`` (median wall time of one stereo
        capture, both cameras, at 320x240 and 640x480, on the world's default path, TinyRenderer),
        ``stereo_ms_*_egl`` (:data:`EGL_RENDER`, this branch's opt-in EGL path, or its fall-back)
        and ``stereo_ms_*_main_egl`` (:data:`MAIN_EGL_RENDER`, main's opt-in EGL path),
        ``stereo_ms_*_old`` (:data:`OLD_RENDER`, the segmentation pass in every capture),
        ``stereo_ms_640_pre16`` (with :data:`PRE16_RENDER`, the path before issue 16) and ``stereo_ms_640_pair_noise``
        (:data:`PAIR_NOISE_RENDER`), all in the same run; ``lean_step_*`` (:func:`lean_step_comparison`); ``profile_640_*`` and ``profile_640_egl_*`` (:func:`stereo_profile` of the default and the
        EGL paths), ``loop_640_egl_*`` and ``loop_640_worker_*`` (:func:`camera_period_ms` on :data:`EGL_RENDER`
        and :data:`WORKER_RENDER`), ``loop_320_latency0_*`` and ``loop_320_latency0_noprefetch_*`` (the default path at
        latency 0, and with :data:`NO_PREFETCH_RENDER`), ``worker_ready_s_fresh`` and ``worker_ready_s_reused``
        (:func:`worker_ready_s`), ``objects``,
        and :func:`recording_size`'s keys.
    """
    world_path = Path(world_path)
    world = _world_with_five_objects(world_path, 320, 240)
    with build_simulation(world, world_path) as sim:
        for side, arm in sim.robot.arms.items():
            home = world.robot.home_left if side is ArmSide.LEFT else world.robot.home_right
            arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(np.array(home)), world.params.control))
        sim.advance(0.1)  # settle the objects
        steps = max(1, int(round(seconds * sim.control_hz)))
        start = time.perf_counter()
        for _ in range(steps):
            sim.step()
        wall = time.perf_counter() - start

        start = time.perf_counter()
        for _ in range(steps):
            pb.stepSimulation(physicsClientId=sim.client)
        physics_wall = time.perf_counter() - start
        control_hz = sim.control_hz
        n_objects = len(world.objects)
        renderer = sim.renderer
    steps_per_s = steps / wall
    return {
        "steps_per_s": steps_per_s,
        "realtime_factor": steps_per_s / control_hz,
        "control_hz": control_hz,
        "step_us": wall / steps * 1e6,
        "physics_only_steps_per_s": steps / physics_wall,
        "renderer": renderer,
        "stereo_ms_320": _stereo_ms(world_path, 320, 240, captures),
        "stereo_ms_640": _stereo_ms(world_path, 640, 480, captures),
        # This branch's EGL path and main's opt-in EGL path, in the same run.
        "stereo_ms_320_egl": _stereo_ms(world_path, 320, 240, captures, EGL_RENDER),
        "stereo_ms_640_egl": _stereo_ms(world_path, 640, 480, captures, EGL_RENDER),
        "stereo_ms_320_main_egl": _stereo_ms(world_path, 320, 240, captures, MAIN_EGL_RENDER),
        "stereo_ms_640_main_egl": _stereo_ms(world_path, 640, 480, captures, MAIN_EGL_RENDER),
        # The segmentation-every-capture TinyRenderer path and the path before issue 16.
        "stereo_ms_320_old": _stereo_ms(world_path, 320, 240, captures, OLD_RENDER),
        "stereo_ms_640_old": _stereo_ms(world_path, 640, 480, captures, OLD_RENDER),
        "stereo_ms_640_pre16": _stereo_ms(world_path, 640, 480, captures, PRE16_RENDER),
        # The default path with the pixel noise drawn a pair at a time after each pair (before noise_ahead_images).
        "stereo_ms_640_pair_noise": _stereo_ms(world_path, 640, 480, captures, PAIR_NOISE_RENDER),
        # The 1 kHz step with control.lean_step off (the array path) and on, blocks alternated in one run.
        **{f"lean_step_{k}": v for k, v in lean_step_comparison(world_path).items()},
        "egl_available": egl_available(),
        **{f"profile_640_{k}": v for k, v in stereo_profile(world_path, 640, 480, captures).items()},
        **{f"profile_640_egl_{k}": v for k, v in stereo_profile(world_path, 640, 480, captures, EGL_RENDER).items()},
        # The 30 Hz loop on the EGL path, the frame drawn in this process or by the render worker, in the same run.
        **{f"loop_640_egl_{k}": v for k, v in camera_period_ms(world_path, 640, 480, PERIODS, EGL_RENDER).items()},
        **{f"loop_640_worker_{k}": v for k, v in camera_period_ms(world_path, 640, 480, PERIODS, WORKER_RENDER).items()},
        # The default 30 Hz loop at latency 0 (reach, explore) at the reach's 320x240, the noise drawn ahead or at the
        # call; the render process's start, fresh or left by the previous simulation: in the same run.
        **{f"loop_320_latency0_{k}": v for k, v in camera_period_ms(world_path, 320, 240, PERIODS, Render(), 0).items()},
        **{f"loop_320_latency0_noprefetch_{k}": v
           for k, v in camera_period_ms(world_path, 320, 240, PERIODS, NO_PREFETCH_RENDER, 0).items()},
        "worker_ready_s_fresh": worker_ready_s(world_path, reuse=False),
        "worker_ready_s_reused": worker_ready_s(world_path, reuse=True),
        "objects": float(n_objects),
        **recording_size(world_path),
    }
