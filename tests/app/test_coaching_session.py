"""The shared coaching session and the named steps of the coaches: head aim, home move, guided demonstration, marker."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from app.coaching.grasp import hand_path_stride, view_nudges
from app.coaching.reach import find_marker, marker_offset
from app.coaching.session import CoachingSession, CoachPull, coach_config, coach_recording, fit_mpg, record_stride, turn_towards
from app.world import WORLDS_DIR, load_world
from behaviours.ports import ArmSide

WORLD = WORLDS_DIR / "tabletop.toml"


def test_record_stride_is_a_whole_number_of_control_steps():
    assert record_stride(1000.0, 500.0) == (2, 0.002)
    assert record_stride(1000.0, 300.0) == (3, 0.003)
    assert record_stride(1000.0, 5000.0) == (1, 0.001)  # never faster than the control loop


def test_turn_towards_zeroes_the_angles_the_camera_sees_the_point_at():
    camera = np.eye(4)  # looks along +z, x right, y down
    assert turn_towards(camera, np.array([0.0, 0.0, 2.0]), 0.1, 0.2) == (0.1, 0.2)
    pan, tilt = turn_towards(camera, np.array([1.0, 0.0, 1.0]), 0.0, 0.0)
    assert pan == pytest.approx(-math.pi / 4) and tilt == 0.0
    pan, tilt = turn_towards(camera, np.array([0.0, 1.0, 1.0]), 0.0, 0.0)
    assert pan == 0.0 and tilt == pytest.approx(math.pi / 4)
    moved = np.eye(4)
    moved[:3, 3] = [0.0, 0.0, -1.0]  # the same point seen from 1 m further back: half the angle
    assert turn_towards(moved, np.array([1.0, 0.0, 0.0]), 0.0, 0.0)[0] == pytest.approx(-math.atan(1.0))


def test_coach_recording_defaults_and_appends_the_suffix():
    assert coach_recording("reach") == Path("recordings") / "coach_reach.rrd"
    assert coach_recording("reach", "out/x") == Path("out/x.rrd")
    assert coach_recording("reach", "out/x.rrd") == Path("out/x.rrd")


def test_coach_config_keeps_identity_first_then_world_seed_and_params():
    world = load_world(WORLD)
    config = coach_config(world, WORLD, ("coach", "dmp"), skill="s", side="right")
    assert list(config) == ["skill", "side", "world", "world_sha256", "seed", "params"]
    assert config["world"] == str(WORLD) and len(config["world_sha256"]) == 64 and config["seed"] == world.seed
    assert config["params"] == {"coach": world.params.coach.model_dump(), "dmp": world.params.dmp.model_dump()}


def test_find_marker_returns_the_centroid_of_the_magenta_blob_near_the_expected_point():
    image = np.full((120, 160, 3), 128, dtype=np.uint8)
    image[50:54, 70:76] = (220, 10, 200)  # the marker: 24 pixels, centroid (72.5, 51.5)
    image[10:14, 10:16] = (220, 10, 200)  # another magenta blob, outside the window
    found = find_marker(image, np.array([75.0, 55.0]), min_pixels=6)
    assert found == pytest.approx([72.5, 51.5])
    assert find_marker(image, np.array([75.0, 55.0]), min_pixels=25) is None  # too few pixels
    assert find_marker(image, np.array([140.0, 100.0]), min_pixels=6) is None  # nothing in the window
    grey = image.copy()
    grey[50:54, 70:76] = (200, 150, 200)  # pinkish grey: too much green
    assert find_marker(grey, np.array([75.0, 55.0]), min_pixels=6) is None


def test_marker_offset_is_mid_plate_on_the_side_facing_the_camera():
    hand = np.eye(4)
    offset = marker_offset(hand, np.array([0.2, 2.0, 1.0]), 0.012)
    assert offset == pytest.approx([0.0, 0.045 + 0.006, -0.01])
    offset = marker_offset(hand, np.array([-3.0, 1.0, 1.0]), 0.012)
    assert offset == pytest.approx([-0.051, 0.0, -0.01])


def test_grasp_view_nudges_start_at_the_coaching_view_and_hand_paths_keep_50_hz():
    world = load_world(WORLDS_DIR / "reach_static.toml")
    gc = world.params.grasp_coach
    nudges = view_nudges(gc)
    assert nudges[0] == (0.0, 0.0) and len(nudges) == 5
    assert all(math.hypot(*n) == pytest.approx(gc.retry_nudge_rad) for n in nudges[1:])
    assert len(set(nudges)) == 5
    assert hand_path_stride(world.params.coach) == round(world.params.coach.record_hz / 50.0)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    world = load_world(WORLD)
    recording = tmp_path_factory.mktemp("session") / "s.rrd"
    with CoachingSession(world, WORLD, ArmSide.RIGHT, world.params.coach.record_hz, recording, "session_test") as s:
        yield s
    assert recording.exists()


@pytest.mark.sim
def test_aim_head_puts_the_point_on_the_optical_axis(session):
    def off_axis_deg(point):
        cam = session.sim.robot.stereo.calibration().cyclops2base
        d = cam[:3, :3].T @ (point - cam[:3, 3])
        assert d[2] > 0
        return math.degrees(math.hypot(math.atan2(d[0], d[2]), math.atan2(d[1], d[2])))

    point = session.rig.chain.forward(session.rig.home)[:3, 3] + np.array([0.1, 0.05, -0.1])
    before = off_axis_deg(point)
    session.aim_head(point)
    after = off_axis_deg(point)
    assert before > 5.0 and after < 0.05 and after < before / 500


@pytest.mark.sim
def test_demonstrate_records_the_guided_path_and_go_home_returns_to_the_home_posture(session):
    coach = session.params.coach.model_copy(update={"reach_s": 1.0, "hold_s": 0.3})
    home = session.rig.home
    start = session.hand_pose()
    target = start[:3, 3] + np.array([0.04, 0.0, -0.03])
    duration = coach.reach_s + coach.hold_s
    trajectory = session.demonstrate(CoachPull(start, target, coach), duration)
    hz = session.sim.control_hz
    assert trajectory.shape == (int(round(duration * hz)) // session.stride + 1, 7)
    assert np.linalg.norm(session.rig.chain.position(trajectory[-1]) - target) < 0.01
    assert np.linalg.norm(session.rig.arm.joint_state().position - home) > 0.02  # it did move away
    before = session.sim.time_s
    session.go_home(0.8, 0.3)
    assert session.sim.time_s - before == pytest.approx(1.1, abs=1.5 / hz)
    q = session.rig.arm.joint_state().position
    assert np.abs(q - home).max() < 2e-3
    assert np.linalg.norm(session.hand_pose()[:3, 3] - start[:3, 3]) < 2e-3


@pytest.mark.sim
def test_fit_mpg_generalises_two_recorded_paths(session):
    dt = session.dt_record
    t = np.arange(200)[:, None] * dt
    paths = [np.hstack([np.sin(t * (1 + k)), t, t**2]) for k in range(2)]
    model = fit_mpg(paths, np.array([[0.0], [1.0]]), dt, session.params)
    assert model.database.size == 2 and model.database.dof == 3
    for query, path in zip((0.0, 1.0), paths):  # each query's goal is its own path's end, not the other's (0.33 apart)
        assert model.goal(np.array([query])) == pytest.approx(path[-1], abs=1e-2)


def test_a_session_without_recording_steps_unrecorded():
    world = load_world(WORLD)
    empty = world.model_copy(update={"objects": ()})
    with CoachingSession(world, WORLD, ArmSide.LEFT, world.params.coach.record_hz, scene=empty) as s:
        assert s.recorder is None and not s.sim.scene.objects
        s.run(10)
        assert s.sim.robot.clock.steps == 10
        assert s.rig.home == pytest.approx(world.robot.home_left)
