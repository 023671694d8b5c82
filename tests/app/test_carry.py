"""Cooperative carrying and whole-body guiding end to end: short runs in PyBullet DIRECT, recordings read back."""

from __future__ import annotations

import copy
import tomllib

import pytest
import tomli_w

from app.cli import main
from app.run import run_world
from app.sim.urdf_model import MOBILE_URDF, mobile_robot_urdf_text
from app.telemetry.readback import read_entity_paths, verify_recording
from app.world import WORLDS_DIR
from skills.motion.kinematics import UrdfKinematics

CARRY = tomllib.loads((WORLDS_DIR / "carry_bar.toml").read_text())
GUIDE = tomllib.loads((WORLDS_DIR / "guide_whole_body.toml").read_text())


def _write(tmp_path, name: str, document: dict) -> str:
    """The world file ``name`` in ``tmp_path``, its partner model kept in ``tmp_path/experience`` (never the repository's)."""
    doc = copy.deepcopy(document)
    doc.setdefault("robot", {})["urdf"] = str(MOBILE_URDF)
    doc.setdefault("params", {}).setdefault("prediction", {}).setdefault("store_dir", str(tmp_path / "experience"))
    path = tmp_path / f"{name}.toml"
    path.write_text(tomli_w.dumps(doc))
    return path


def test_shipped_mobile_urdf_matches_its_generator_and_has_a_holonomic_base():
    assert MOBILE_URDF.read_text(encoding="utf-8") == mobile_robot_urdf_text()
    kinematics = UrdfKinematics(MOBILE_URDF)
    assert kinematics.root == "odom"
    assert kinematics.movable[:4] == ("base_x", "base_y", "base_yaw", "torso_yaw")
    assert {j.name: j.kind for j in kinematics.joints}["base_x"] == "prismatic"


def _short_carry_doc() -> dict:
    doc = copy.deepcopy(CARRY)
    doc["partner"]["start_s"] = 1.2
    doc["partner"]["path"] = [{"kind": "straight", "distance_m": 1.0, "speed_m_s": 0.6}]
    doc.setdefault("params", {})["carry"] = {"rest_s": 0.8}
    doc["run"]["max_sim_s"] = 12.0
    return doc


@pytest.fixture(scope="module")
def short_carry(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("carry")
    return run_world(_write(tmp, "short_carry", _short_carry_doc()), tmp / "short_carry.rrd")


@pytest.mark.sim
def test_a_carry_stores_its_partner_model_and_the_next_run_starts_from_it(short_carry):
    summary = short_carry.summary
    assert summary["partner_prior"] is None  # the store held none: the run only gathered experience
    stored = summary["partner_model_stored"]
    assert stored["revision"] == 1 and stored["runs"] == 1 and stored["evidence_s"] > 1.0
    world = short_carry.summary["world"]
    second = run_world(world, world.replace(".toml", "_again.rrd")).summary
    assert second["status"] == "SUCCESS"
    assert second["partner_prior"]["revision"] == 1 and second["partner_prior"]["sha256"] == stored["sha256"]
    assert second["partner_model_stored"]["revision"] == 2 and second["partner_model_stored"]["runs"] == 2
    assert second["partner_model_stored"]["evidence_s"] > stored["evidence_s"]


@pytest.mark.sim
def test_a_short_carry_succeeds_without_drop_and_reports_the_figures(short_carry):
    summary = short_carry.summary
    assert summary["status"] == "SUCCESS", summary
    for key in ("mean_force_N", "peak_force_N", "tracking_error_m", "lead_share", "max_tilt_deg", "dropped", "roles"):
        assert key in summary
    assert summary["dropped"] is False and summary["peak_force_N"] < 140.0
    assert summary["max_tilt_deg"] < 5.0
    assert summary["travel_m"] > 0.5 and summary["final_base_pose"][0] > 0.5
    assert summary["roles"][0][1:3] == ["idle", "follower"]
    assert "carried" in summary["final_object_poses"]


@pytest.mark.sim
def test_the_carry_recording_holds_wrenches_paths_roles_and_the_tree(short_carry):
    paths = read_entity_paths(short_carry.recording)
    for path in ("/world/carry/wrist_wrench", "/world/carry/partner_force", "/world/paths/robot",
                 "/world/paths/partner_intended", "/world/paths/partner_actual", "/bt/status/carry_role", "/bt/graph",
                 "/world/objects/carried", "/log/carry/role"):
        assert path in paths, path
    assert any(p.startswith("/metrics/carry/") for p in paths)
    ok, output = verify_recording(short_carry.recording)
    assert ok, output
    from tests.recording_checks import assert_task_recording

    assert_task_recording(short_carry.recording, "carry")


@pytest.mark.sim
def test_guiding_pushes_move_the_base_and_the_task_ends_when_released(tmp_path):
    doc = copy.deepcopy(GUIDE)
    doc["guide"]["pushes"] = [{"hand": "both", "start_s": 1.2, "duration_s": 1.0, "force_n": [30.0, 0.0, 0.0]}]
    doc.setdefault("params", {})["whole_body"] = {"rest_s": 0.5}
    doc["run"]["max_sim_s"] = 8.0
    result = run_world(_write(tmp_path, "guide", doc), tmp_path / "guide.rrd")
    summary = result.summary
    assert summary["status"] == "SUCCESS", summary
    assert summary["base_travel_m"] > 0.1 and summary["guided_s"] > 0.5
    from tests.recording_checks import assert_task_recording

    assert_task_recording(result.recording, "guide")


@pytest.mark.parametrize("edit,message", [
    (lambda d: d.pop("partner"), "partner: task carry needs a [partner] section"),
    (lambda d: d["robot"].update(urdf="robots/xperience_upper_body.urdf"), "robot.urdf: task carry needs the robot on its mobile base"),
    (lambda d: d["partner"]["path"][0].update(kind="hop"), "partner.path[0].kind"),
    (lambda d: d["carry"].update(mass=-4.0), "carry.mass"),
    (lambda d: d["carry"].update(handle=1), "carry.handle: unknown key"),
])
def test_bad_carry_worlds_exit_2_with_one_line(tmp_path, capsys, edit, message):
    doc = copy.deepcopy(CARRY)
    edit(doc)
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(doc))
    (tmp_path / "robots").symlink_to(WORLDS_DIR / "robots")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_partner_path_walks_its_segments_with_bounded_acceleration():
    import numpy as np

    from app.sim.mobile import PATH_DT_S, PartnerPath
    from app.world import Partner, PathSegment

    partner = Partner(start_s=1.0, accel_m_s2=0.8, path=(
        PathSegment(kind="straight", distance_m=2.0, speed_m_s=0.8),
        PathSegment(kind="stop", duration_s=1.0),
        PathSegment(kind="turn", angle_deg=90.0, radius_m=1.0, speed_m_s=0.5),
    ))
    path = PartnerPath(partner, np.array([1.5, 0.0]), 0.0)
    speeds = np.hypot(*path.velocities.T)
    assert np.all(speeds[path.times < 1.0] == 0)  # stands until start_s
    assert speeds.max() == pytest.approx(0.8, abs=1e-6)
    assert np.all(np.abs(np.diff(speeds)) <= 0.8 * PATH_DT_S + 1e-9)
    # The stop: standing still for its duration, 2 m ahead of the start.
    standing = (speeds == 0) & (path.times > 1.05) & (path.times < path.duration_s - 0.1)
    assert standing.sum() * PATH_DT_S == pytest.approx(1.0, abs=0.05)
    assert path.points[standing][0] == pytest.approx([3.5, 0.0], abs=0.01)
    # The turn: a quarter circle to the left of radius 1 m.
    assert path.points[-1] == pytest.approx([4.5, 1.0], abs=0.02)
    position, velocity = path.sample(path.duration_s + 5.0)
    assert position == pytest.approx(path.points[-1]) and np.all(velocity == 0)


@pytest.mark.sim
def test_a_yanking_partner_trips_the_safety_stop(tmp_path):
    doc = tomllib.loads((WORLDS_DIR / "carry_bar_yank.toml").read_text())
    doc["run"]["max_sim_s"] = 6.0
    summary = run_world(_write(tmp_path, "yank", doc), tmp_path / "yank.rrd").summary
    assert summary["status"] == "FAILURE"
    assert summary["failed_behaviour"] == "Force within limit?" and summary["failure_reason"].startswith("safety stop")
    assert summary["roles"][-1][2] == "stopped" and summary["dropped"] is False
