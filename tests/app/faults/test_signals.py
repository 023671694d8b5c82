"""SIGINT, SIGTERM and SIGKILL in the middle of a run of the real command line."""

from __future__ import annotations

import json
import signal

import pytest

from app.telemetry import verify_recording
from app.telemetry.recorder import partial_path_for
from tests.app.faults.conftest import WORLDS, start_cli, wait_for_size

pytestmark = pytest.mark.sim

WORLD = str(WORLDS / "carry_bar.toml")  # about 20 s of wall time: long enough to be cut


def test_signals_mid_run(tmp_path):
    """All three at once (the CLI's start-up paid in parallel): each leaves a readable recording and an honest summary."""
    runs = {}
    for name in ("sigint", "sigterm", "sigkill"):
        out = tmp_path / f"{name}.rrd"
        # a previous run's results at the same path: a SUCCESS summary and a recording
        out.with_name(f"{name}.summary.json").write_text(json.dumps({"status": "SUCCESS", "task": "look"}))
        out.write_bytes(b"old recording")
        runs[name] = (out, start_cli("run", WORLD, "--out", str(out), "--max-sim-s", "20", cwd=tmp_path))
    for name, (out, proc) in runs.items():
        wait_for_size(partial_path_for(out), 300_000, proc)  # a second or more of data flushed
    for name, sig in (("sigint", signal.SIGINT), ("sigterm", signal.SIGTERM), ("sigkill", signal.SIGKILL)):
        runs[name][1].send_signal(sig)
    results = {name: (out, proc.wait(timeout=120), proc.stderr.read()) for name, (out, proc) in runs.items()}

    out, rc, err = results["sigint"]
    assert rc == 130 and "Traceback" not in err, err
    ok, text = verify_recording(out)
    assert ok, text
    assert json.loads(out.with_name("sigint.summary.json").read_text())["status"] == "INTERRUPTED"

    out, rc, err = results["sigterm"]
    assert rc == 128 + signal.SIGTERM and "Traceback" not in err, err
    ok, text = verify_recording(out)
    assert ok, text
    assert json.loads(out.with_name("sigterm.summary.json").read_text())["status"] == "TERMINATED"

    out, rc, _ = results["sigkill"]
    assert rc == -signal.SIGKILL
    assert not out.exists(), "the previous run's recording was removed before the run started"
    assert not out.with_name("sigkill.summary.json").exists(), "no stale summary claims SUCCESS beside the partial recording"
    ok, text = verify_recording(partial_path_for(out), check_footers=False)
    assert ok, text
    assert partial_path_for(out).stat().st_size >= 300_000


def test_sigterm_while_coaching_stops_in_order_and_stores_nothing_half(tmp_path):
    """SIGTERM during the push coaching a run starts: exit 143, one 'terminated' line, no skill half-stored."""
    store = tmp_path / "store"
    world = (WORLDS / "explore.toml").read_text(encoding="utf-8")
    (tmp_path / "explore.toml").write_text(world + f'\n[params.push]\nskill_store = "{store}"\n', encoding="utf-8")
    proc = start_cli("run", str(tmp_path / "explore.toml"), "--out", str(tmp_path / "e.rrd"), cwd=tmp_path)
    line = proc.stderr.readline()
    assert "not coached yet: coaching it first" in line, line
    wait_for_size(store / "push_left.lock", 1, proc)
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=120)
    rest = proc.stderr.read()
    assert rc == 128 + signal.SIGTERM and "Traceback" not in rest, rest
    assert rest.strip().splitlines()[-1].startswith("terminated:"), rest
    assert not (store / "push_left" / "manifest.json").exists(), "no skill stored from a cut coaching"
    assert not list(store.glob("*.lock")), "the coaching locks are released"
