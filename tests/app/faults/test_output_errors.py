"""Outputs that cannot be written: a read-only file system, --out naming a folder, a full disk."""

from __future__ import annotations

import json
import resource
import signal

import pytest

from app.cli import main
from tests.app.faults.conftest import WORLDS, listing, run_cli

WORLD = str(WORLDS / "tabletop.toml")


def test_out_naming_a_folder_is_refused_before_anything_is_written(tmp_path, capsys):
    (tmp_path / "out.rrd").mkdir()
    assert main(["run", WORLD, "--out", str(tmp_path / "out.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a folder" in err, err
    assert listing(tmp_path) == {}


def test_out_on_a_read_only_file_system_is_refused(tmp_path, capsys):
    """``/sys`` is read-only even for root (sysfs): the folder cannot be created there."""
    assert main(["run", WORLD, "--out", "/sys/xperience-test/run.rrd"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out: cannot write into /sys/xperience-test" in err, err


def test_out_whose_parent_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["run", WORLD, "--out", str(tmp_path / "file" / "run.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out: cannot write into" in err, err


def _limit_file_size(limit: int):
    def pre() -> None:  # a full disk for every file beyond ``limit`` bytes: EFBIG instead of ENOSPC
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return pre


@pytest.mark.sim
def test_a_full_disk_mid_run_is_one_line_with_its_own_status(tmp_path):
    out = tmp_path / "full.rrd"
    done = run_cli("run", str(WORLDS / "carry_bar.toml"), "--out", str(out), "--max-sim-s", "4", cwd=tmp_path,
                   preexec_fn=_limit_file_size(400_000))
    assert done.returncode == 3, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("error: cannot write the recording"), done.stderr
    assert not out.exists(), "no finished-looking recording"
    summary = json.loads((tmp_path / "full.summary.json").read_text())
    assert summary["recording"].endswith(".part") and "recording_error" in summary
