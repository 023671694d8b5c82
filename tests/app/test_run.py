"""End to end: short runs of shipped worlds in PyBullet DIRECT, recordings read back and verified."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib

import pytest
import tomli_w

from app.cli import main
from app.run import run_world
from app.telemetry.readback import read_entity_paths, verify_recording
from app.telemetry.recorder import partial_path_for
from app.world import WORLDS_DIR

pytestmark = pytest.mark.sim
TABLETOP = WORLDS_DIR / "tabletop.toml"


@pytest.fixture(scope="module")
def tabletop_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "tabletop.rrd"
    return run_world(TABLETOP, out)


def test_tabletop_look_succeeds_and_fixates_the_object_nearest_the_table_centre(tabletop_run):
    summary = tabletop_run.summary
    assert summary["status"] == "SUCCESS"
    for key in ("status", "task", "world", "seed", "sim_s", "wall_s", "ticks"):
        assert key in summary
    assert summary["task"] == "look" and summary["seed"] == 7
    assert summary["fixated_nearest"] is True
    assert summary["gaze_error_deg"] <= 2.0
    assert summary["surface_error_mm"] < 15.0
    assert json.loads(tabletop_run.summary_path.read_text()) == summary


def test_look_recording_holds_what_the_readme_lists(tabletop_run):
    from tests.recording_checks import assert_task_recording

    assert_task_recording(tabletop_run.recording, "look")


def test_recording_holds_tree_robot_and_camera_and_verifies(tabletop_run):
    paths = read_entity_paths(tabletop_run.recording)
    assert any(p.startswith("/bt/status/") for p in paths)
    assert "/bt/graph" in paths
    assert any(p.startswith("/world/robot") for p in paths)
    assert "/world/camera/left/image" in paths and "/world/camera/right/image" in paths
    assert any(p.startswith("/world/objects/") for p in paths)
    ok, output = verify_recording(tabletop_run.recording)
    assert ok, output


def test_same_world_and_seed_give_the_same_summary_and_final_poses(tabletop_run, tmp_path):
    again = run_world(TABLETOP, tmp_path / "again.rrd").summary
    first = dict(tabletop_run.summary)
    for volatile in ("wall_s", "recording"):
        first.pop(volatile)
        again.pop(volatile)
    assert again == first


def test_cli_run_prints_the_outcome_and_the_recording_path(tmp_path, capsys):
    out = tmp_path / "short.rrd"
    code = main(["run", str(TABLETOP), "--out", str(out), "--max-sim-s", "0.2"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert code == 1  # 0.2 s is too short to finish: TIMEOUT, not SUCCESS
    assert last.startswith("TIMEOUT") and str(out) in last
    assert json.loads((tmp_path / "short.summary.json").read_text())["status"] == "TIMEOUT"
    assert verify_recording(out)[0]


def test_a_run_killed_with_sigterm_still_verifies(tmp_path):
    # An empty table and a detector that never gives up: the run lasts until the signal.
    world = tomllib.loads(TABLETOP.read_text())
    world["objects"] = []
    world["params"] = {"look": {"detect_attempts": 100000}}
    world["run"]["max_sim_s"] = 600.0
    path = tmp_path / "endless.toml"
    path.write_text(tomli_w.dumps(world))
    (tmp_path / "robots").symlink_to(WORLDS_DIR / "robots")
    out = tmp_path / "killed.rrd"
    child = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "run", str(path), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + 120
    partial = partial_path_for(out)  # where the recording is until it is closed
    while not partial.exists() or partial.stat().st_size < 200_000:  # the robot model is in
        assert child.poll() is None, child.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(2.0)  # and some ticks
    assert child.poll() is None
    child.send_signal(signal.SIGTERM)
    child.wait(timeout=60)
    assert child.returncode == 128 + signal.SIGTERM
    ok, output = verify_recording(out)
    assert ok, output
    summary = json.loads((tmp_path / "killed.summary.json").read_text())
    assert summary["status"] == "TERMINATED" and summary["ticks"] > 0


def test_bench_sim_measures_the_recording_against_its_budget():
    from app.bench.sim import RECORDING_BUDGET_KB_PER_SIM_S, recording_size

    figures = recording_size(TABLETOP, sim_s=1.0)
    assert 0 < figures["recording_kB_per_sim_s"] <= RECORDING_BUDGET_KB_PER_SIM_S
    assert figures["recording_within_budget"] == 1.0


def test_bench_sim_times_the_lean_step_beside_the_array_step_and_they_agree():
    from app.bench.sim import lean_step_comparison

    figures = lean_step_comparison(TABLETOP, steps=20, blocks=2)
    assert figures["identical"] == 1.0 and figures["step_us_lean"] > 0 and figures["step_us_array"] > 0
