"""Two processes at once: on the same recording, and coaching the same missing skill."""

from __future__ import annotations

import json
import signal

import pytest

from app.experience import ExperienceStore
from app.telemetry import verify_recording
from app.telemetry.recorder import partial_path_for
from tests.app.faults.conftest import WORLDS, run_cli, start_cli, wait_for_size
from tests.app.faults.test_store_corruption import SMALL_PUSH

pytestmark = pytest.mark.sim


def test_a_second_run_on_the_same_out_is_refused_before_it_starts(tmp_path):
    out = tmp_path / "same.rrd"
    first = start_cli("run", str(WORLDS / "carry_bar.toml"), "--out", str(out), "--max-sim-s", "20", cwd=tmp_path)
    wait_for_size(partial_path_for(out), 1, first)
    second = run_cli("run", str(WORLDS / "carry_bar.toml"), "--out", str(out), cwd=tmp_path)
    assert second.returncode == 2 and second.stdout == ""
    assert second.stderr.count("\n") == 1 and "is being written by another run" in second.stderr, second.stderr
    first.send_signal(signal.SIGTERM)
    assert first.wait(timeout=120) == 128 + signal.SIGTERM
    ok, text = verify_recording(out)
    assert ok, "the first run's recording is whole: " + text


def test_two_runs_coach_a_missing_skill_once(tmp_path):
    store = tmp_path / "store"
    world = tmp_path / "explore.toml"
    world.write_text((WORLDS / "explore.toml").read_text() + SMALL_PUSH.format(store=store))
    runs = [start_cli("run", str(world), "--out", str(tmp_path / f"e{i}.rrd"), "--max-sim-s", "0.1", cwd=tmp_path) for i in (1, 2)]
    results = [(proc.wait(timeout=600), proc.stderr.read()) for proc in runs]
    for rc, err in results:
        assert rc in (0, 1) and "Traceback" not in err, err
    assert sum("waiting for it" in err for _, err in results) == 1, results
    for skill in ("push_left", "push_right"):
        assert ExperienceStore(store).problem(skill) is None
        assert json.loads((store / skill / "manifest.json").read_text())["revision"] == 1, "coached once"
