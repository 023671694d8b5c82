"""Helpers of the fault tests: the real command line in a child process, and what a folder holds."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.sigint import default_sigint

ROOT = Path(__file__).resolve().parents[3]
WORLDS = ROOT / "worlds"


def cli_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "app.cli", *args]


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def run_cli(*args: str, cwd: Path, timeout: float = 300, preexec_fn=None) -> subprocess.CompletedProcess:
    """``xperience ARGS`` in ``cwd``; stdout and stderr as text."""
    return subprocess.run(cli_command(*args), cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout,
                          preexec_fn=preexec_fn)


def start_cli(*args: str, cwd: Path, preexec_fn=None) -> subprocess.Popen:
    return subprocess.Popen(cli_command(*args), cwd=cwd, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=preexec_fn if preexec_fn is not None else default_sigint)


def wait_for_size(path: Path, min_bytes: int, proc: subprocess.Popen, timeout: float = 240) -> None:
    """Until ``path`` holds ``min_bytes`` (the run is under way); fails if the process ends first."""
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.stat().st_size >= min_bytes):
        if proc.poll() is not None:
            pytest.fail(f"the run ended early (status {proc.returncode}): {proc.stderr.read()}")
        if time.monotonic() > deadline:
            proc.send_signal(signal.SIGKILL)
            pytest.fail(f"{path} never reached {min_bytes} bytes")
        time.sleep(0.05)


def listing(folder: Path) -> dict[str, int]:
    """Every file under ``folder`` (relative path -> size)."""
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*")) if p.is_file()}


def error_lines(stderr: str) -> list[str]:
    return stderr.splitlines()
