"""The EGL probe: started ahead by the console entry, collected once, never trusted across a fork."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from app import egl_probe, launch


@pytest.fixture(autouse=True)
def fresh_probe(monkeypatch):
    monkeypatch.setattr(egl_probe, "_started", None)
    egl_probe.egl_available.cache_clear()
    yield
    egl_probe.egl_available.cache_clear()


class CountingPopen:
    """Stands in for subprocess.Popen: counts the children started, each exiting with ``code``."""

    started: list[list[str]] = []

    def __init__(self, args, **kwargs):
        CountingPopen.started.append(args)
        self.code = 0

    def wait(self, timeout=None):
        return self.code


def test_a_started_probe_is_collected_not_repeated(monkeypatch):
    CountingPopen.started = []
    monkeypatch.setattr(egl_probe, "egl_plugin_path", lambda: "/plugin.so")
    monkeypatch.setattr(subprocess, "Popen", CountingPopen)
    egl_probe.start_probe()
    egl_probe.start_probe()
    assert len(CountingPopen.started) == 1
    assert egl_probe.egl_available() is True
    assert egl_probe.egl_available() is True
    assert len(CountingPopen.started) == 1
    assert CountingPopen.started[0][-1] == "/plugin.so"


def test_a_probe_inherited_from_another_process_is_not_trusted(monkeypatch):
    CountingPopen.started = []
    monkeypatch.setattr(egl_probe, "egl_plugin_path", lambda: "/plugin.so")
    monkeypatch.setattr(subprocess, "Popen", CountingPopen)
    monkeypatch.setattr(egl_probe, "_started", (CountingPopen(["parent"]), os.getpid() + 1))
    assert egl_probe.egl_available() is True
    assert [args[-1] for args in CountingPopen.started] == ["parent", "/plugin.so"]


def test_no_plugin_means_no_egl_and_no_child(monkeypatch):
    CountingPopen.started = []
    monkeypatch.setattr(egl_probe, "egl_plugin_path", lambda: None)
    monkeypatch.setattr(subprocess, "Popen", CountingPopen)
    egl_probe.start_probe()
    assert egl_probe.egl_available() is False
    assert CountingPopen.started == []


def test_a_file_that_is_no_plugin_fails_the_real_probe(monkeypatch, tmp_path):
    fake = tmp_path / "not_a_plugin.so"
    fake.write_bytes(b"\0")
    monkeypatch.setattr(egl_probe, "egl_plugin_path", lambda: str(fake))
    egl_probe.start_probe()
    assert egl_probe.egl_available() is False


@pytest.mark.parametrize("command, probes", [("run", True), ("bench", True), ("validate", False), ("tree", False)])
def test_the_console_entry_starts_the_probe_for_simulating_commands(monkeypatch, command, probes):
    calls = []
    monkeypatch.setattr(launch, "start_probe", lambda: calls.append("probe"))
    monkeypatch.setattr(sys, "argv", ["xperience", command, "--help"])
    import app.cli

    monkeypatch.setattr(app.cli, "main", lambda: calls.append("cli") or 0)
    assert launch.main() == 0
    assert calls == (["probe", "cli"] if probes else ["cli"])


def test_ctrl_c_during_the_imports_is_one_line_and_status_130(monkeypatch, capsys):
    class Interrupting:
        def __getattr__(self, name):
            raise KeyboardInterrupt

    monkeypatch.setattr(launch, "start_probe", lambda: None)
    monkeypatch.setitem(sys.modules, "app.cli", Interrupting())
    monkeypatch.setattr(sys, "argv", ["xperience", "run", "worlds/explore.toml"])
    assert launch.main() == launch.EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err == "interrupted before the command started\n"
