"""The render worker (perception beside control): the same frames as the in-process path, the same run twice, a late
body it cannot mirror drawn in-process, a dead worker reported on one line without a hang; at latency 0 and for the
viewer's images the worker draws the right camera beside the left, the same images, and none is started before a drawing."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from app.run import run_world
from app.sim import build_simulation
from app.sim.render import egl_available
from app.sim.render_worker import RenderWorkerError
from app.world import WORLDS_DIR, load_world, with_stereo

pytestmark = pytest.mark.sim

REACH = WORLDS_DIR / "reach_perturbed.toml"
#: A small image keeps TinyRenderer cheap (the worker's frames are compared pixel for pixel, whatever the size).
SMALL = {"width_px": 96, "height_px": 72}
#: Camera periods stepped between captures in the frame comparison (one: the tree's 30 Hz loop; two: a skipped frame).
STRIDES = (1, 1, 2, 1, 3, 1)
RENDERERS = ["tiny", pytest.param("egl", marks=pytest.mark.skipif(not egl_available(), reason="no EGL here"))]
#: Parts of the summary keys that measure the machine, not the run (wall and CPU times, real-time factors).
TIMED = ("wall", "_us", "realtime", "cpu")


def _world(renderer: str, worker: bool, latency_frames: int = 1, **rig):
    world = load_world(REACH)
    render = world.robot.stereo.render.model_copy(update={"renderer": renderer, "worker": worker})
    return with_stereo(world, latency_frames=latency_frames, render=render, **{**SMALL, **rig})


def _frames(renderer: str, worker: bool, late_body: bool = False) -> tuple[list[tuple[float, np.ndarray, np.ndarray, np.ndarray]], list[int]]:
    """Each capture's (stamp, left, right, left2base), and how many captures the worker had handed over after each."""
    world = _world(renderer, worker)
    with build_simulation(world, REACH) as sim:
        assert (sim.robot.stereo.worker is not None) == worker
        if worker:
            sim.robot.stereo.worker.ready(wait=True)  # until it is up, frames are drawn here (the same images)
        period = 1.0 / world.robot.stereo.camera_hz
        sim.robot.head.set_target(0.1, 0.7)  # the head turns: every exposure differs
        frames, used = [], []
        for k, stride in enumerate(STRIDES):
            if late_body and k == 2:  # a mesh body created mid-run: the worker cannot mirror it
                mesh = pb.createVisualShape(pb.GEOM_MESH, vertices=[[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], indices=[0, 1, 2],
                                            physicsClientId=sim.client)
                pb.createMultiBody(0.0, -1, mesh, [0.5, 0.0, 0.9], physicsClientId=sim.client)
            sim.advance(stride * period)
            frame = sim.robot.stereo.capture()
            frames.append((frame.stamp_s, frame.left, frame.right, frame.calibration.left2base))
            used.append(sim.robot.stereo.worker.used_count if worker else 0)
    return frames, used


@pytest.mark.parametrize("renderer", RENDERERS)
def test_worker_frames_are_the_in_process_frames(renderer):
    (drawn_here, _), (drawn_there, used) = _frames(renderer, False), _frames(renderer, True)
    assert used[-1] == len(STRIDES)  # every capture's frame came from the worker
    for (stamp_a, left_a, right_a, pose_a), (stamp_b, left_b, right_b, pose_b) in zip(drawn_here, drawn_there):
        assert stamp_a == stamp_b
        assert np.array_equal(left_a, left_b) and np.array_equal(right_a, right_b)
        assert np.array_equal(pose_a, pose_b)
    assert not np.array_equal(drawn_there[0][1], drawn_there[-1][1])  # the head turned: the frames are not one image


def test_a_late_body_the_worker_cannot_mirror_is_drawn_in_process():
    (here, _), (there, used) = _frames("tiny", False, late_body=True), _frames("tiny", True, late_body=True)
    assert used[1] == 2 and used[-1] == 2  # the worker's until the mesh body came, in-process since
    assert all(np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2]) for a, b in zip(here, there))


def _still_frames(worker: bool, viewer: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each capture's (or viewer frame's) (left, right) at latency 0 while the head turns."""
    world = _world("tiny", worker, latency_frames=0)
    with build_simulation(world, REACH) as sim:
        stereo = sim.robot.stereo
        if worker:
            assert stereo.worker.pid is None  # nothing drawn yet: no process
            stereo.worker.ready(wait=True)
        sim.robot.head.set_target(0.1, 0.7)
        frames = []
        for _ in range(3):
            sim.advance(1.0 / world.robot.stereo.camera_hz)
            frame = stereo.viewer_frame() if viewer else stereo.capture()
            frames.append((frame.left, frame.right))
        if worker:
            assert stereo.worker.drawn_count == 0 and not stereo.worker._done  # one-camera drawings, all collected
    return frames


@pytest.mark.parametrize("viewer", [False, True], ids=["capture", "viewer"])
def test_at_latency_zero_the_worker_draws_the_right_camera_the_same_images(viewer):
    here, there = _still_frames(False, viewer), _still_frames(True, viewer)
    for (left_a, right_a), (left_b, right_b) in zip(here, there):
        assert np.array_equal(left_a, left_b) and np.array_equal(right_a, right_b)
        assert not np.array_equal(left_b, right_b)  # two cameras, not one image twice
    assert not np.array_equal(there[0][1], there[-1][1])  # the head turned


def test_a_simulation_that_never_draws_starts_no_worker():
    with build_simulation(_world("tiny", True, latency_frames=0), REACH) as sim:
        sim.advance(0.1)
        worker = sim.robot.stereo.worker
        assert worker is not None and worker.pid is None


def test_a_dead_worker_is_a_one_line_error_not_a_hang():
    with build_simulation(_world("tiny", True), REACH) as sim:
        stereo = sim.robot.stereo
        stereo.worker.ready(wait=True)
        sim.advance(1.0 / 30.0)
        stereo.capture()  # the worker is up and answering
        os.kill(stereo.worker.pid, signal.SIGKILL)
        sim.advance(2.0 / 30.0)
        with pytest.raises(RenderWorkerError, match="render worker died") as error:
            stereo.capture()
        assert "\n" not in str(error.value)


def test_the_same_world_twice_gives_identical_summaries_with_the_worker(tmp_path: Path):
    world = _world("tiny", True).model_copy(update={"run": load_world(REACH).run.model_copy(update={"max_sim_s": 1.5})})
    summaries = [run_world(REACH, tmp_path / f"run_{k}.rrd", world=world, record=False).summary for k in range(2)]
    for summary in summaries:
        for key in [k for k in summary if any(part in k for part in TIMED)]:
            del summary[key]
    assert summaries[0]["status"] != "ERROR"
    assert summaries[0] == summaries[1]
