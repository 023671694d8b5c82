"""Cheaper captures with the same images: the render process kept for the next simulation (``render.worker_reuse``)
draws what a fresh one draws, for another world too; the float pixel noise drawn ahead on a thread
(``render.noise_prefetch``) gives every image the samples drawn at the call."""

from __future__ import annotations

import numpy as np
import pytest

from app.sim import build_simulation
from app.sim.render import egl_available
from app.sim.render_worker import _SPARE
from app.sim.robot import NoiseStream
from app.world import WORLDS_DIR, load_world, with_stereo

pytestmark = pytest.mark.sim

REACH = WORLDS_DIR / "reach_perturbed.toml"
SMALL = {"width_px": 96, "height_px": 72}
RENDERERS = ["tiny", pytest.param("egl", marks=pytest.mark.skipif(not egl_available(), reason="no EGL here"))]
#: Captures per simulation (the head turns between them: every frame differs).
CAPTURES = 3


def _world(renderer: str, reuse: bool = True, prefetch: bool = True, object_y: float | None = None):
    world = load_world(REACH)
    if object_y is not None:  # another scene: the box elsewhere
        box = world.objects[0].model_copy(update={"position": (world.objects[0].position[0], object_y)})
        world = world.model_copy(update={"objects": [box]})
    render = world.robot.stereo.render.model_copy(update={"renderer": renderer, "worker": True, "worker_reuse": reuse,
                                                          "noise_prefetch": prefetch})
    return with_stereo(world, latency_frames=0, render=render, **SMALL)


def _captures(world) -> tuple[list[tuple[np.ndarray, np.ndarray]], int, int]:
    """Each capture's noisy (left, right), the render process's id, and how many right images it drew."""
    with build_simulation(world, REACH) as sim:
        stereo = sim.robot.stereo
        stereo.worker.ready(wait=True)  # until it is up, both cameras are drawn here (the same images)
        pid = stereo.worker.pid
        sim.robot.head.set_target(0.1, 0.7)
        frames = []
        for _ in range(CAPTURES):
            sim.advance(1.0 / world.robot.stereo.camera_hz)
            frame = stereo.capture()
            frames.append((frame.left, frame.right))
        drawn = -stereo.worker._next_ticket - 1  # one-camera drawings are numbered -1, -2, ...
    return frames, pid, drawn


def _same(a: list[tuple[np.ndarray, np.ndarray]], b: list[tuple[np.ndarray, np.ndarray]]) -> bool:
    return all(np.array_equal(la, lb) and np.array_equal(ra, rb) for (la, ra), (lb, rb) in zip(a, b))


@pytest.mark.parametrize("renderer", RENDERERS)
def test_a_reused_render_process_draws_what_a_fresh_one_draws(renderer):
    fresh_a, pid_fresh, _ = _captures(_world(renderer, reuse=False))
    fresh_b, _, _ = _captures(_world(renderer, reuse=False, object_y=0.05))
    assert not _same(fresh_a, fresh_b)  # two scenes
    _SPARE.clear()  # whatever earlier tests left: this test's first reusing simulation starts its own process
    first, pid_first, drawn_first = _captures(_world(renderer))
    assert pid_first != pid_fresh and len(_SPARE) == 1  # left for the next simulation
    second, pid_second, drawn_second = _captures(_world(renderer, object_y=0.05))
    third, pid_third, _ = _captures(_world(renderer))
    assert pid_second == pid_first == pid_third  # one process, three scenes built in it
    assert drawn_first == drawn_second == CAPTURES  # every right image came from it
    assert _same(first, fresh_a) and _same(second, fresh_b) and _same(third, fresh_a)


def test_without_reuse_no_process_is_left():
    _SPARE.clear()
    _captures(_world("tiny", reuse=False))
    assert not _SPARE


def test_noise_drawn_ahead_is_the_noise_drawn_at_the_call():
    std = 2.0
    shapes = [(72, 96, 3), (72, 96, 3), (72, 96, 3), (72, 96, 3), (24, 32, 3), (144, 192, 3), (72, 96, 3)]
    reference = np.random.default_rng(11)
    ahead = NoiseStream(np.random.default_rng(11), std, prefetch=True)
    at_call = NoiseStream(np.random.default_rng(11), std, prefetch=False)
    drawn_ahead = 0
    for shape in shapes:
        expected = reference.standard_normal(shape, dtype=np.float32)
        expected *= np.float32(std)
        got, plain = ahead.take(shape), at_call.take(shape)
        drawn_ahead += ahead._ahead is not None
        assert at_call._ahead is None
        assert got.shape == shape and got.dtype == np.float32
        assert np.array_equal(got, expected) and np.array_equal(plain, expected)
    assert drawn_ahead >= len(shapes) // 2  # blocks were drawn ahead (one per stereo pair)


@pytest.mark.parametrize("ahead_images", [1, 4])
def test_noise_queued_per_image_is_the_noise_drawn_at_the_call(ahead_images):
    std = 2.0
    shapes = [(72, 96, 3), (72, 96, 3), (72, 96, 3), (24, 32, 3), (144, 192, 3), (72, 96, 3), (72, 96, 3)]
    reference = np.random.default_rng(11)
    queued = NoiseStream(np.random.default_rng(11), std, prefetch=True, ahead_images=ahead_images)
    for shape in shapes:
        expected = reference.standard_normal(shape, dtype=np.float32)
        expected *= np.float32(std)
        got = queued.take(shape)
        assert got.shape == shape and got.dtype == np.float32 and np.array_equal(got, expected)
        assert len(queued._queue) == ahead_images  # the stock refilled, one draw per image
        got += 100.0  # the caller writes its noise in place: no later take shares it


def test_captures_with_noise_drawn_ahead_are_the_same_pixels():
    ahead, _, _ = _captures(_world("tiny", prefetch=True))
    at_call, _, _ = _captures(_world("tiny", prefetch=False))
    assert _same(ahead, at_call)


def test_a_prestarted_interpreter_takes_the_scene_at_the_first_drawing():
    _SPARE.clear()
    world = _world("tiny")
    with build_simulation(world, REACH) as sim:
        stereo = sim.robot.stereo
        assert len(_SPARE) == 1 and stereo.worker.pid is None  # an interpreter waits; no scene, no worker yet
        waiting = _SPARE[0][0].pid
        sim.advance(1.0 / world.robot.stereo.camera_hz)
        stereo.capture()
        assert stereo.worker.pid == waiting and not _SPARE
        stereo.worker.ready(wait=True)  # one still building its scene at the end is killed, not kept
    assert len(_SPARE) == 1 and _SPARE[0][0].pid == waiting  # left for the next simulation
    without = _world("tiny").model_copy(deep=True)
    render = without.robot.stereo.render.model_copy(update={"worker_prestart": False})
    _SPARE.clear()
    with build_simulation(with_stereo(without, render=render), REACH):
        assert not _SPARE


@pytest.mark.parametrize("prebuild", [False, True])
def test_a_tree_run_has_the_render_process_build_its_scene_before_the_first_drawing(prebuild):
    world = _world("tiny")
    world = with_stereo(world, render=world.robot.stereo.render.model_copy(update={"worker_prebuild": prebuild}))
    with build_simulation(world, REACH) as sim:
        sim.prepare_rendering()
        worker = sim.robot.stereo.worker
        assert (worker.pid is not None) == prebuild  # without it nothing starts before a drawing (the old path)
        if prebuild:
            worker.ready(wait=True)  # the scene was built without any drawing asked
            assert sim.robot.stereo.capture().right.shape == (world.robot.stereo.height_px, world.robot.stereo.width_px, 3)
            assert -worker._next_ticket - 1 == 1  # the first capture's right image came from the render process
