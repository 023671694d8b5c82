"""The campaign executor: the same values on every backend, errors recorded, a killed worker's task retried, resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.bench.campaign import Backend, CampaignInterrupted, Task, decode, encode, fingerprint, run_campaign
from tests.app.campaign_tasks import always_die, die_once, square, thread_counts
from tests.sigint import default_sigint

ROOT = Path(__file__).resolve().parents[2]


def tasks(n: int = 6) -> list[Task]:
    return [Task(f"t{x}", {"x": x}) for x in range(n)] + [Task("negative", {"x": -1})]


def test_values_travel_as_json_exactly():
    value = {"a": np.arange(4, dtype=np.float32) / 3, "b": [np.float64(0.1), (1, "x")], "c": np.eye(2, dtype=int), 3: None}
    back = decode(json.loads(json.dumps(encode(value))))
    assert back["a"].dtype == np.float32 and np.array_equal(back["a"], value["a"])
    assert back["c"].shape == (2, 2) and back["c"].dtype == value["c"].dtype
    assert back["b"] == [0.1, [1, "x"]] and back["3"] is None
    assert fingerprint({"x": 1}) == fingerprint({"x": 1}) != fingerprint({"x": 2})


def test_a_task_that_raises_is_recorded_with_its_error_and_counted():
    result = run_campaign("errors", tasks(2), square, {"offset": 0})
    assert [o.key for o in result.outcomes] == ["t0", "t1", "negative"]
    bad = result.by_key()["negative"]
    assert bad.status == "error" and "ValueError: negative x -1" in bad.error
    assert result.summary()["errors"] == 1 and result.summary()["finished"] == 3
    assert result.values() == [o.value for o in result.outcomes[:2]]


@pytest.mark.parametrize("backend", ["2 workers", "ray"])
def test_every_backend_gives_the_values_of_one_process(backend, request):
    serial = run_campaign("same", tasks(), square, {"offset": 1}, Backend(workers=1))
    if backend == "ray":
        request.getfixturevalue("local_ray")
        other = run_campaign("same", tasks(), square, {"offset": 1}, Backend("ray", workers=2))
        assert other.backend == {"backend": "ray", "workers": 2, "address": None}
    else:
        other = run_campaign("same", tasks(), square, {"offset": 1}, Backend(workers=2))
    pids = {o.value["pid"] for o in other.outcomes if o.ok()}
    assert len(pids) == 2 and os.getpid() not in pids, "two worker processes shared the tasks"
    for a, b in zip(serial.outcomes, other.outcomes, strict=True):
        assert (a.key, a.status) == (b.key, b.status)
        if a.ok():
            assert a.value["y"] == b.value["y"] and np.array_equal(a.value["draw"], b.value["draw"])
            assert b.value["f32"].dtype == np.float32 and np.array_equal(a.value["f32"], b.value["f32"])
        else:
            assert a.error.splitlines()[0] == b.error.splitlines()[0]


@pytest.mark.parametrize("backend", ["in-process", "2 workers", "ray"])
def test_every_backend_runs_its_tasks_on_one_opencv_and_one_blas_thread(backend, request):
    """Else ``workers=1`` takes every core through OpenCV's matcher, and N workers oversubscribe them."""
    if backend == "ray":
        request.getfixturevalue("local_ray")
    chosen = {"in-process": Backend(workers=1), "2 workers": Backend(workers=2), "ray": Backend("ray", workers=2)}[backend]
    before = cv2.getNumThreads(), os.environ.get("LP_NUM_THREADS")
    result = run_campaign("threads", [Task(f"t{k}", {"k": k}) for k in range(3)], thread_counts, None, chosen)
    assert [o.value for o in result.outcomes] == [{"opencv": 1, "blas": [1], "llvmpipe": "1"}] * 3
    assert (cv2.getNumThreads(), os.environ.get("LP_NUM_THREADS")) == before, "the driver's own threads were not given back"


def test_a_worker_killed_mid_campaign_has_its_task_retried_on_another_and_the_result_is_complete(tmp_path):
    marker = tmp_path / "killed"
    shared = {"offset": 0, "kill": 3, "marker": str(marker), "sleep_s": 0.2}
    result = run_campaign("kill", tasks(), die_once, shared, Backend(workers=2), partial=tmp_path / "partial.jsonl")
    killed = int(marker.read_text())
    done = result.by_key()
    assert len(result.outcomes) == 7 and result.summary()["errors"] == 1  # only the negative task's own error
    assert done["t3"].ok() and done["t3"].value["y"] == 9 and done["t3"].attempts == 2
    assert done["t3"].value["pid"] != killed, "retried on another worker"
    assert all(done[f"t{x}"].value["y"] == x * x for x in range(6))
    assert result.summary()["retried_after_worker_death"] == 1


def test_a_task_whose_worker_dies_twice_is_recorded_as_an_error_and_the_rest_finish():
    result = run_campaign("always", tasks(4), always_die, {"offset": 0, "kill": 2}, Backend(workers=2))
    done = result.by_key()
    assert done["t2"].status == "error" and done["t2"].error.startswith("WorkerDied") and done["t2"].attempts == 2
    assert [done[f"t{x}"].value["y"] for x in (0, 1, 3)] == [0, 1, 9]


SCRIPT = """
import sys
from pathlib import Path
from app.bench.campaign import Backend, CampaignInterrupted, Task, run_campaign
from tests.app.campaign_tasks import slow_after

if __name__ == "__main__":
    tasks = [Task(f"t{x}", {"x": x}) for x in range(12)]
    shared = {"offset": 0, "sleep_s": 1.0, "slow_from": int(sys.argv[2]), "slow_s": 60.0}
    try:
        run_campaign("resume", tasks, slow_after, shared, Backend(workers=2), partial=Path(sys.argv[1]))
    except CampaignInterrupted as error:
        print(f"interrupted: {error}", flush=True)
        sys.exit(128 + error.signum)
    sys.exit(0)
"""


def start_campaign(tmp_path: Path, slow_from: int = 12) -> tuple[subprocess.Popen, Path]:
    """The SCRIPT's 12-task campaign on 2 workers in a child process, once 3 of its tasks have finished.

    Tasks from ``slow_from`` on take a minute each (12: none does).
    """
    partial = tmp_path / "partial.jsonl"
    script = tmp_path / "campaign.py"
    script.write_text(SCRIPT, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen([sys.executable, str(script), str(partial), str(slow_from)], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True,
                               preexec_fn=default_sigint)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and (not partial.exists() or len(partial.read_text().splitlines()) < 4):
        time.sleep(0.2)
    return process, partial


def workers_of(pid: int) -> set[int]:
    """The campaign's worker processes: children of ``pid`` started by multiprocessing's spawn (Linux /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            command = (stat.parent / "cmdline").read_text(errors="replace")
        except OSError:
            continue
        if parent == pid and "spawn_main" in command and "resource_tracker" not in command:
            found.add(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def gone_within(pids: set[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    return not any(alive(p) for p in pids)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_sigterm_stops_the_campaign_like_ctrl_c_with_the_finished_tasks_saved(tmp_path):
    process, partial = start_campaign(tmp_path)
    workers = workers_of(process.pid)
    assert len(workers) == 2, "expected the campaign's two worker processes"
    process.send_signal(signal.SIGTERM)  # a scheduler's or kill's stop
    out, _ = process.communicate(timeout=60)
    assert process.returncode == 143, out
    finished = len(partial.read_text().splitlines()) - 1
    assert 3 <= finished < 12 and f"{finished} of 12 tasks finished" in out
    assert gone_within(workers, 10.0), "the driver left workers running"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_workers_of_a_driver_killed_by_sigkill_exit_instead_of_computing_on(tmp_path):
    process, partial = start_campaign(tmp_path, slow_from=3)  # both workers are a minute into a task when the driver dies
    workers = workers_of(process.pid)
    assert len(workers) == 2, "expected the campaign's two worker processes"
    process.kill()
    process.wait(timeout=30)
    assert gone_within(workers, 10.0), "orphaned workers went on computing after their driver was killed"
    finished = len(partial.read_text().splitlines()) - 1
    assert finished >= 3, "the tasks saved before the kill are still in the partial file"


def test_ctrl_c_saves_the_finished_tasks_and_resume_runs_only_the_rest(tmp_path):
    process, partial = start_campaign(tmp_path)
    process.send_signal(signal.SIGINT)  # Ctrl-C, to the driver: it stops its workers
    out, _ = process.communicate(timeout=60)
    assert process.returncode == 130, out
    finished = len(partial.read_text().splitlines()) - 1
    assert 3 <= finished < 12 and f"{finished} of 12 tasks finished" in out
    every = [Task(f"t{x}", {"x": x}) for x in range(12)]
    seen: list[str] = []
    resumed = run_campaign("resume", every, square, {"offset": 0}, partial=partial, resume=True,
                           progress=lambda outcome, done, total: seen.append(outcome.key))
    assert resumed.summary()["resumed"] == finished and len(seen) == 12 - finished
    assert [o.value["y"] for o in resumed.outcomes] == [x * x for x in range(12)]
    assert len(partial.read_text().splitlines()) == 13  # complete again: a second resume runs nothing
    again = run_campaign("resume", every, square, {"offset": 0}, partial=partial, resume=True)
    assert again.summary()["resumed"] == 12


def test_resume_reruns_a_task_whose_spec_changed(tmp_path):
    partial = tmp_path / "partial.jsonl"
    run_campaign("spec", [Task("a", {"x": 2}), Task("b", {"x": 3})], square, {"offset": 0}, partial=partial)
    result = run_campaign("spec", [Task("a", {"x": 2}), Task("b", {"x": 4})], square, {"offset": 0}, partial=partial, resume=True)
    assert [o.resumed for o in result.outcomes] == [True, False] and result.outcomes[1].value["y"] == 16


def test_ctrl_c_in_process_raises_with_the_finished_tasks(tmp_path):
    def stop(outcome, done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(CampaignInterrupted) as caught:
        run_campaign("serial", tasks(), square, {"offset": 0}, partial=tmp_path / "p.jsonl", progress=stop)
    assert len(caught.value.result.outcomes) == 2 and caught.value.result.interrupted


def test_bad_backends_are_refused_with_the_option_named():
    with pytest.raises(ValueError, match="--workers"):
        Backend(workers=0)
    with pytest.raises(ValueError, match="--backend"):
        Backend("slurm")
    with pytest.raises(ValueError, match="--address"):
        Backend("local", address="10.0.0.1:6379")


def test_the_default_worker_count_gives_each_run_the_cores_it_keeps_busy(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert Backend().local_workers() == 8
    assert Backend(processes_per_run=2).local_workers() == 4
    assert Backend(processes_per_run=3).local_workers() == 2
    assert Backend(workers=3, processes_per_run=2).local_workers() == 3, "an explicit --workers is kept"
    monkeypatch.setattr(os, "cpu_count", lambda: 1)
    assert Backend(processes_per_run=2).local_workers() == 1
    with pytest.raises(ValueError, match="processes_per_run"):
        Backend(processes_per_run=0)


def test_bench_reach_runs_one_episode_per_two_cores_by_default_and_explore_one_per_core(monkeypatch):
    from app.bench.studies import REACH_PROCESSES_PER_EPISODE, backend_of
    from app.cli import build_parser

    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    parser = build_parser()
    assert REACH_PROCESSES_PER_EPISODE == 2
    assert backend_of(parser.parse_args(["bench", "reach"])).local_workers() == 2
    assert backend_of(parser.parse_args(["bench", "reach", "--workers", "3"])).local_workers() == 3
    assert backend_of(parser.parse_args(["bench", "explore"])).local_workers() == 4


@pytest.mark.parametrize("argv, named", [
    (["bench", "reach", "--episodes", "0"], "--episodes"),
    (["bench", "carry", "--paths", "99"], "--paths"),
    (["bench", "recognition", "--workers", "0"], "--workers"),
    (["bench", "explore", "--backend", "local", "--address", "10.0.0.1:6379"], "--address"),
])
def test_a_bench_option_out_of_range_is_one_line_and_exit_2(argv, named, capsys, tmp_path):
    from app.cli import main

    assert main(argv + ["--json", str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err and "Traceback" not in err, err
    assert not (tmp_path / "b.json").exists()
