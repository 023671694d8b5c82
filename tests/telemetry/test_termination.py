"""A recording survives SIGTERM (turned into an orderly shutdown) and SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.telemetry import read_entity_paths, verify_recording
from app.telemetry.recorder import partial_path_for
from tests.sigint import default_sigint

ROOT = Path(__file__).resolve().parents[2]


def _run_child(out: Path, mode: str, sig: int) -> int:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.telemetry._child", str(out), mode],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == "ready", (line, proc.stderr.read() if proc.stderr else "")
        time.sleep(0.3)
        proc.send_signal(sig)
        return proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize(
    "mode, sig, expected_rc",
    # Python re-raises an unhandled KeyboardInterrupt as SIGINT at exit, hence -SIGINT.
    [("sigterm", signal.SIGTERM, 128 + signal.SIGTERM), ("sigint", signal.SIGINT, -signal.SIGINT)],
)
def test_signal_leaves_valid_recording(tmp_path: Path, mode: str, sig: int, expected_rc: int) -> None:
    out = tmp_path / f"{mode}.rrd"
    rc = _run_child(out, mode, sig)
    assert rc == expected_rc
    ok, output = verify_recording(out)
    assert ok, output
    assert {"/metrics/loop/value", "/world/points", "/log/child"} <= read_entity_paths(out)


def test_sigterm_without_handler_loses_the_footer(tmp_path: Path) -> None:
    """Why the handler exists: the default SIGTERM action leaves a file without footer, whose
    content the periodic flush still saved."""
    out = tmp_path / "cut.rrd"
    rc = _run_child(out, "nohandler", signal.SIGTERM)
    assert rc == -signal.SIGTERM
    assert not out.exists(), "an unfinished recording keeps its temporary name"
    partial = partial_path_for(out)
    ok, _ = verify_recording(partial)
    assert not ok
    ok, output = verify_recording(partial, check_footers=False)
    assert ok, output
