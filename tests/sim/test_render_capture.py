"""Capture scheduling and the rasteriser choice: frames one camera period old, control at 1 kHz through captures,
truth only on request, EGL optional with a clean fall-back to TinyRenderer."""

import numpy as np
import pybullet as pb
import pytest
from sim_helpers import HOME_LEFT, HOME_RIGHT, TABLETOP, make_world

from app.sim import build_simulation, render
from app.sim.render import egl_available, load_renderer
from skills.control.computed_torque import ComputedTorqueController, HoldPosture

pytestmark = pytest.mark.sim

OBJECTS = [{"name": "a", "shape": "box", "size": [0.07, 0.11, 0.16], "position": [0.58, -0.08], "yaw_deg": 15.0}]
TICK_HZ = 30.0


def _world(latency: int, renderer: str = "auto"):
    return make_world(objects=OBJECTS, robot={"stereo": {"width_px": 160, "height_px": 120, "pixel_noise_std": 0.0,
                                                         "latency_frames": latency, "render": {"renderer": renderer}}})


class CountingController:
    """Holds a posture and counts its control steps (the time it was called at, s)."""

    def __init__(self, inner: ComputedTorqueController, clock) -> None:
        self.inner, self.clock, self.calls = inner, clock, []

    def step(self, state, dt):
        self.calls.append(self.clock.now_s())
        return self.inner.step(state, dt)


def _hold(sim, world):
    for side, arm in sim.robot.arms.items():
        home = HOME_LEFT if side.value == "left" else HOME_RIGHT
        arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(home), world.params.control))


def _frames_while_the_head_turns(latency: int, ticks: int = 6):
    """Capture once per 30 Hz tick while the head pans (the view changes every tick, no contact changes)."""
    world = _world(latency)
    out = []
    with build_simulation(world, TABLETOP) as sim:
        _hold(sim, world)
        sim.robot.head.set_target(0.4, 0.7)
        for _ in range(ticks):
            out.append((sim.time_s, sim.robot.stereo.capture()))
            sim.advance(1.0 / TICK_HZ)
    return out


def test_a_capture_hands_over_the_frame_exposed_one_camera_period_ago():
    now = _frames_while_the_head_turns(0)
    late = _frames_while_the_head_turns(1)
    assert not np.array_equal(now[2][1].left, now[3][1].left)  # the head turns: every tick's view differs
    for k in range(1, len(late)):
        t, frame = late[k]
        # The image, its stamp and its calibration are those of the capture one tick (= one camera period) earlier.
        assert frame.stamp_s == pytest.approx(now[k - 1][0]) and frame.stamp_s < t
        assert np.array_equal(frame.left, now[k - 1][1].left) and np.array_equal(frame.right, now[k - 1][1].right)
        assert np.allclose(frame.calibration.left2base, now[k - 1][1].calibration.left2base)
    # Before one period has passed, the first exposure (the world as it stood at the start).
    assert late[0][1].stamp_s == 0.0 and np.array_equal(late[0][1].left, now[0][1].left)


def test_the_controller_runs_every_control_step_through_captures():
    world = _world(1)
    with build_simulation(world, TABLETOP) as sim:
        _hold(sim, world)
        arm = next(iter(sim.robot.arms.values()))
        counter = CountingController(arm.controller, sim.clock)
        arm.set_controller(counter)
        stamps = []
        for _ in range(10):
            before = sim.clock.steps
            frame = sim.robot.stereo.capture()
            assert sim.clock.steps == before and not counter.calls[before:]  # a capture takes no simulated time
            stamps.append((sim.time_s, frame.stamp_s))
            sim.advance(1.0 / TICK_HZ)
        # One control step per physics step, at 1 kHz, with no gap where a capture was taken.
        assert len(counter.calls) == sim.clock.steps
        assert np.allclose(np.diff(counter.calls), sim.dt)
    period = 1.0 / world.robot.stereo.camera_hz
    for now, stamp in stamps[1:]:
        assert now - stamp == pytest.approx(period, abs=sim.dt)  # observations carry their exposure time


def test_moving_bodies_back_for_a_past_exposure_leaves_the_physics_as_it_was():
    def run(latency):
        world = _world(latency)
        with build_simulation(world, TABLETOP) as sim:
            _hold(sim, world)
            sim.robot.head.set_target(0.3, 0.6)
            for k in range(8):
                if k % 2:
                    sim.robot.stereo.capture()
                sim.advance(1.0 / TICK_HZ)
            return sim.joint_positions(), {n: p.matrix for n, p in sim.evaluation.object_poses().items()}
    joints_now, objects_now = run(0)
    joints_late, objects_late = run(1)
    assert joints_now == joints_late  # the joints are set back and forward bit for bit
    for name in objects_now:
        assert np.allclose(objects_now[name], objects_late[name], atol=1e-9)


def test_segmentation_only_on_request():
    world = _world(1)
    with build_simulation(world, TABLETOP) as sim:
        sim.robot.stereo.capture()
        with pytest.raises(RuntimeError, match="record_captures"):
            sim.evaluation.last_capture()
        sim.evaluation.record_captures()
        sim.advance(0.1)
        frame = sim.robot.stereo.capture()
        truth = sim.evaluation.last_capture()
        assert truth.stamp_s == frame.stamp_s and truth.mask("a").sum() > 50
        assert np.allclose(truth.left2base, frame.calibration.left2base)


def test_auto_falls_back_to_tinyrenderer_without_egl(monkeypatch):
    monkeypatch.setattr(render, "egl_available", lambda: False)
    client = pb.connect(pb.DIRECT)
    try:
        assert load_renderer(client, "auto") == "tiny"
        with pytest.raises(RuntimeError, match="eglRenderer"):
            load_renderer(client, "egl")
        assert load_renderer(client, "tiny") == "tiny"
    finally:
        pb.disconnect(physicsClientId=client)
    with build_simulation(_world(1, "auto"), TABLETOP) as sim:
        assert sim.renderer == "tiny"
        assert sim.robot.stereo.capture().left.shape == (120, 160, 3)


def test_egl_draws_the_textured_scene_tinyrenderer_draws():
    if not egl_available():
        pytest.skip("pybullet's EGL plugin does not work on this machine (TinyRenderer is used)")
    shots = {}
    for name in ("tiny", "egl"):
        with build_simulation(_world(0, name), TABLETOP) as sim:
            assert sim.renderer == name
            sim.evaluation.record_captures()
            frame = sim.robot.stereo.capture()
            shots[name] = (frame.left, sim.evaluation.last_capture().mask("a"))
    (_, tiny_mask), (egl, egl_mask) = shots["tiny"], shots["egl"]
    assert np.mean(tiny_mask == egl_mask) > 0.99  # same geometry and segmentation
    both = tiny_mask & egl_mask
    assert egl[both].std() > 20  # the object's texture is drawn (untextured it would be one shaded white)


@pytest.mark.parametrize("renderer", ["tiny", "egl"])
def test_viewer_images_are_drawn_smaller_with_the_same_view(renderer):
    if renderer == "egl" and not egl_available():
        pytest.skip("pybullet's EGL plugin does not work on this machine (TinyRenderer is used)")
    frames = {}
    for scale in (1.0, 0.5):
        world = make_world(objects=OBJECTS, robot={"stereo": {"width_px": 160, "height_px": 120, "viewer_scale": scale,
                                                              "render": {"renderer": renderer}}})
        with build_simulation(world, TABLETOP) as sim:
            frames[scale] = sim.robot.stereo.viewer_frame()
    full, half = frames[1.0], frames[0.5]
    assert full.left.shape == (120, 160, 3) and half.left.shape == half.right.shape == (60, 80, 3)
    k_full, k_half = full.calibration.intrinsics, half.calibration.intrinsics
    assert (k_half.width, k_half.height) == (80, 60)
    assert k_half.fx == pytest.approx(k_full.fx / 2) and k_half.fy == pytest.approx(k_full.fy / 2)
    # the same view: the full image averaged over 2x2 blocks is the small image, up to edges and shading
    pooled = full.left.astype(float).reshape(60, 2, 80, 2, 3).mean(axis=(1, 3))
    assert np.median(np.abs(pooled - half.left)) < 8
