"""One executor for every study and sweep: a list of task specs, run on a backend.

A study first draws its whole list of tasks (each task's world model, seed and parameters), so that
what a task computes never depends on the order the tasks run in; :func:`run_campaign` then runs
them on a :class:`Backend`:

- ``Backend(workers=1)``: one after another in this process;
- ``Backend(workers=N)``: in N spawned processes on this machine (the default N is the number of cores);
- ``Backend("ray", address=...)``: one Ray actor per worker on a Ray cluster (``ray.init(address=...)``;
  without an address ``RAY_ADDRESS``, or else a local Ray with N CPUs). Ray is the optional
  ``cluster`` extra, imported only here and only when asked for.

Every task calls the campaign's one ``function(shared, spec) -> dict``. The shared inputs (the
recognition database and vocabulary, say) reach each worker once: a pool process receives them when
it starts, a Ray actor through ``ray.put``. Workers run with one BLAS thread and one OpenCV thread
(:func:`app.run.one_thread`: so that N of them do not fight over the cores, so that ``workers=1`` is one core
and not OpenCV's pool of all of them, and so that results do not depend on the thread count), and return
summaries; a summary travels as JSON (arrays tagged with their dtype and shape, so they come back
bit for bit) whatever the backend, so that every backend hands the study identical values.

The driver appends each finished task to a partial file (JSON lines, one per task, flushed as it
lands): an interrupted campaign resumes where it stopped (``resume=True`` skips the tasks whose key
and spec match a finished one). A task that raises is recorded with its error and counted, never
dropped; a worker that dies (SIGKILL, a segfault) has its task retried once on another worker;
Ctrl-C stops the workers and raises :class:`CampaignInterrupted` with the finished tasks saved.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections import Counter, deque
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, is_dataclass
from importlib import metadata
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np
from pydantic import BaseModel

from app.run import one_thread

BACKENDS = ("local", "ray")
#: A task whose worker dies is run again this many times, each time on a fresh worker.
RETRIES_AFTER_WORKER_DEATH = 1
#: How often a local worker checks that its driver still lives, s.
WORKER_PARENT_POLL_S = 0.5
#: Signals that stop a campaign with its finished tasks saved (Ctrl-C, and SIGTERM as a scheduler or ``kill`` sends it).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: How the partial file's first line names its format.
PARTIAL_FORMAT = 1
#: The distributions whose versions every bench JSON records.
VERSIONED_PACKAGES = ("xperience-sim", "numpy", "scipy", "scikit-learn", "pybullet", "opencv-python-headless", "py_trees",
                      "pydantic", "rerun-sdk", "threadpoolctl", "ray")

TaskFunction = Callable[[Any, Any], dict[str, Any]]


@dataclass(frozen=True)
class Task:
    """One unit of a campaign: a stable ``key`` (e.g. ``"episode-03"``) and the ``spec`` its function is given."""

    key: str
    spec: Any


@dataclass(frozen=True)
class Backend:
    """Where a campaign runs: ``kind`` "local" (``workers`` processes; 1 runs in this process) or "ray".

    ``workers`` None means the number of cores here divided by ``processes_per_run`` (local) or the
    cluster's CPUs (Ray). ``processes_per_run`` is how many busy processes one run keeps (a run with
    stereo vision: its simulation and its render process), so that the default never puts two runs'
    processes on one core and a run's timings mean what they say. ``address`` is the Ray cluster's
    (``ray.init(address=...)``); None honours ``RAY_ADDRESS``, else starts a local Ray.
    """

    kind: str = "local"
    workers: int | None = None
    address: str | None = None
    processes_per_run: int = 1

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise ValueError(f"--backend: expected one of {', '.join(BACKENDS)}, got {self.kind!r}")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"--workers: expected a positive number of workers, got {self.workers}")
        if self.address is not None and self.kind != "ray":
            raise ValueError("--address: only with --backend ray")
        if self.processes_per_run < 1:
            raise ValueError(f"processes_per_run: expected a positive count, got {self.processes_per_run}")

    def local_workers(self) -> int:
        """The process count of a local backend (and a local Ray's CPU count)."""
        if self.workers is not None:
            return self.workers
        return max(1, (os.cpu_count() or 1) // self.processes_per_run)

    def describe(self) -> dict[str, Any]:
        return {"backend": self.kind, "workers": self.workers if self.kind == "ray" else self.local_workers(),
                "address": self.address if self.kind == "ray" else None}


#: One task after another in this process: for timed phases, whose figures parallel load would change.
SERIAL = Backend("local", 1)


@dataclass
class Outcome:
    """What became of one task: ``status`` "ok" (``value`` is its summary) or "error" (``error`` says why)."""

    key: str
    status: str
    value: Any = None
    error: str | None = None
    attempts: int = 1  # runs started (a worker's death starts another)
    cpu_s: float = 0.0  # CPU time of the finished attempt, in its worker process
    wall_s: float = 0.0
    resumed: bool = False  # taken from the partial file of an earlier run

    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class CampaignResult:
    """The outcomes in task order (an interrupted campaign lacks the unfinished ones)."""

    name: str
    outcomes: list[Outcome]
    total: int
    backend: dict[str, Any]
    wall_s: float
    interrupted: bool = False
    partial: Path | None = None
    cluster_start_s: float = 0.0  # of wall_s: starting (or connecting to) the Ray cluster, before any worker

    @property
    def run_wall_s(self) -> float:
        """Wall time from a running cluster to the last result: what a cluster started beforehand (``ray start``) costs."""
        return self.wall_s - self.cluster_start_s

    def values(self) -> list[Any]:
        """The summaries of the tasks that finished well, in task order."""
        return [o.value for o in self.outcomes if o.ok()]

    def by_key(self) -> dict[str, Outcome]:
        return {o.key: o for o in self.outcomes}

    def errors(self) -> list[Outcome]:
        return [o for o in self.outcomes if not o.ok()]

    def summary(self) -> dict[str, Any]:
        """Counts for the bench JSON: tasks, finished, errors (with their messages), retried, resumed."""
        return {
            "tasks": self.total, "finished": len(self.outcomes), "errors": len(self.errors()),
            "error_messages": {o.key: o.error for o in self.errors()},
            "retried_after_worker_death": sum(o.attempts > 1 for o in self.outcomes),
            "resumed": sum(o.resumed for o in self.outcomes), "interrupted": self.interrupted,
            "wall_s": round(self.wall_s, 2), "cluster_start_s": round(self.cluster_start_s, 2),
            "cpu_s": round(sum(o.cpu_s for o in self.outcomes), 2), **self.backend,
        }


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM (``signum``) stopped a campaign; the finished tasks are in ``result`` and saved in its partial file."""

    def __init__(self, result: CampaignResult, signum: int = signal.SIGINT) -> None:
        saved = f"; saved in {result.partial} (run again with --resume)" if result.partial is not None else ""
        super().__init__(f"{result.name}: {len(result.outcomes)} of {result.total} tasks finished{saved}")
        self.result = result
        self.signum = int(signum)


def package_versions() -> dict[str, str | None]:
    """Installed version of each of ``VERSIONED_PACKAGES`` (None when not installed)."""
    versions: dict[str, str | None] = {}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


# -- values as JSON, exactly -------------------------------------------------------------------------

def encode(value: Any) -> Any:
    """``value`` as plain JSON types; arrays as ``{"__ndarray__": list, "dtype", "shape"}`` so that they come back exactly."""
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.ravel().tolist(), "dtype": value.dtype.str, "shape": list(value.shape)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [encode(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"a task's summary holds plain values and arrays, not {type(value).__name__}")


def decode(value: Any) -> Any:
    """The inverse of :func:`encode` (tuples come back as lists)."""
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return np.array(value["__ndarray__"], dtype=np.dtype(value["dtype"])).reshape(value["shape"])
        return {k: decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode(v) for v in value]
    return value


def _canonical(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if is_dataclass(value) and not isinstance(value, type):
        return {k: _canonical(v) for k, v in asdict(value).items()}
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, (np.ndarray, np.generic, Path)):
        return encode(value)
    return value


def fingerprint(spec: Any) -> str:
    """A digest of a task's spec: a resumed campaign reuses a finished task only when its spec is unchanged."""
    text = json.dumps(_canonical(spec), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# -- one attempt, wherever it runs ----------------------------------------------------------------------

def _attempt(function: TaskFunction, shared: Any, key: str, spec: Any) -> dict[str, Any]:
    """Run one task; its summary (JSON types) or its error, and the CPU and wall time it took in this process."""
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        value, status, error = encode(function(shared, spec)), "ok", None
    except Exception as exc:  # recorded with the task, never dropped
        value, status = None, "error"
        error = f"{type(exc).__name__}: {exc}\n" + "".join(traceback.format_exception(exc)[-3:])
    return {"key": key, "status": status, "value": value, "error": error, "pid": os.getpid(),
            "cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - wall}


def _exit_with_parent(poll_s: float = WORKER_PARENT_POLL_S) -> None:
    """Exit this process once its parent is gone: a driver killed by SIGKILL must not leave its workers computing."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)  # orphaned: nobody reads the result

    threading.Thread(target=watch, name="parent watchdog", daemon=True).start()


def _pool_worker(conn: Connection, function: TaskFunction) -> None:
    """A local worker process: the shared inputs once, then tasks until told to stop (None)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the driver stops us
    _exit_with_parent()
    with one_thread():
        shared = conn.recv()
        while True:
            message = conn.recv()
            if message is None:
                return
            conn.send(_attempt(function, shared, *message))


class _RayWorker:
    """A Ray actor: the shared inputs once (``ray.put`` by the driver), then tasks."""

    def __init__(self, function: TaskFunction, shared: Any) -> None:
        self.function, self.shared = function, shared

    def run(self, key: str, spec: Any) -> dict[str, Any]:
        with one_thread():  # per call: Ray may run the actor's calls on a thread of its own
            return _attempt(self.function, self.shared, key, spec)


@dataclass
class _Slot:
    process: Any
    conn: Connection
    task: Task | None = None


@dataclass
class _Driver:
    """The bookkeeping every backend shares: the queue, the deaths per task, recording an outcome."""

    name: str
    tasks: list[Task]
    record: Callable[[Task, dict[str, Any], int], None]
    queue: deque[Task] = field(default_factory=deque)
    deaths: Counter = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self.queue.extend(self.tasks)

    def worker_died(self, task: Task, how: str) -> None:
        """Retry ``task`` (first in line, on another worker) unless its worker already died on it as often as allowed."""
        self.deaths[task.key] += 1
        if self.deaths[task.key] <= RETRIES_AFTER_WORKER_DEATH:
            self.queue.appendleft(task)
        else:
            self.record(task, {"status": "error", "value": None, "cpu_s": 0.0, "wall_s": 0.0,
                               "error": f"WorkerDied: {how} on each of {self.deaths[task.key]} attempts"}, self.deaths[task.key])


def _run_serial(driver: _Driver, function: TaskFunction, shared: Any) -> None:
    with one_thread():  # as in a worker: one core, and results that do not depend on the backend
        while driver.queue:
            task = driver.queue.popleft()
            driver.record(task, _attempt(function, shared, task.key, task.spec), 1)


def _run_pool(driver: _Driver, function: TaskFunction, shared: Any, workers: int) -> None:
    context = multiprocessing.get_context("spawn")  # never fork a process that holds a PyBullet client
    slots: list[_Slot] = []

    def start() -> _Slot:
        parent, child = context.Pipe()
        process = context.Process(target=_pool_worker, args=(child, function), daemon=True, name=f"{driver.name} worker")
        process.start()
        child.close()
        slot = _Slot(process, parent)
        slots.append(slot)
        try:
            parent.send(shared)
        except OSError:  # died at start-up: seen as a death below once it holds a task
            pass
        return slot

    def assign(slot: _Slot) -> None:
        slot.task = driver.queue.popleft() if driver.queue else None
        if slot.task is not None:
            try:
                slot.conn.send((slot.task.key, slot.task.spec))
            except OSError:  # the worker is gone: its sentinel tells below
                pass

    try:
        for _ in range(min(workers, len(driver.queue))):
            assign(start())
        while any(slot.task is not None for slot in slots):
            busy = [slot for slot in slots if slot.task is not None]
            ready = set(wait([s.conn for s in busy] + [s.process.sentinel for s in busy]))
            for slot in busy:
                if slot.conn not in ready and slot.process.sentinel not in ready:
                    continue
                message = None
                try:
                    if slot.conn.poll():
                        message = slot.conn.recv()
                except (EOFError, OSError):
                    message = None
                task = slot.task
                assert task is not None
                if message is not None:
                    driver.record(task, message, driver.deaths[task.key] + 1)
                    assign(slot)
                    continue
                if slot.process.is_alive() and slot.process.sentinel not in ready:
                    continue
                slot.process.join()
                slots.remove(slot)
                slot.conn.close()
                driver.worker_died(task, f"the worker process died (exit code {slot.process.exitcode})")
                if driver.queue:
                    assign(start())
    finally:
        for slot in slots:
            try:
                slot.conn.send(None)
            except OSError:
                pass
        for slot in slots:
            if slot.task is not None:  # interrupted mid-task: no need to wait for it
                slot.process.terminate()
            slot.process.join(timeout=10.0)
            if slot.process.is_alive():
                slot.process.kill()
                slot.process.join()
            slot.conn.close()


def _run_ray(driver: _Driver, function: TaskFunction, shared: Any, backend: Backend) -> tuple[int, float]:
    """Run on Ray; returns the number of actors used and the seconds it took to start (or join) the cluster."""
    import ray  # optional peer: the `cluster` extra

    address = backend.address or os.environ.get("RAY_ADDRESS")
    started_here = not ray.is_initialized()
    joining = time.perf_counter()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            cpus = backend.workers * backend.processes_per_run if backend.workers is not None else (os.cpu_count() or 1)
            ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    cluster_start_s = time.perf_counter() - joining
    actors: list[Any] = []
    try:
        # An actor asks for the CPUs its run keeps busy, so Ray places it where they are free.
        workers = backend.workers or max(1, int(ray.cluster_resources().get("CPU", 1)) // backend.processes_per_run)
        actor_class = ray.remote(num_cpus=backend.processes_per_run, max_restarts=0, max_task_retries=0)(_RayWorker)
        shared_ref = ray.put(shared)
        running: dict[Any, tuple[Any, Task]] = {}

        def start() -> Any:
            actor = actor_class.remote(function, shared_ref)
            actors.append(actor)
            return actor

        def assign(actor: Any) -> None:
            if driver.queue:
                task = driver.queue.popleft()
                running[actor.run.remote(task.key, task.spec)] = (actor, task)

        for _ in range(min(workers, len(driver.queue))):
            assign(start())
        while running:
            done, _ = ray.wait(list(running), num_returns=1)
            actor, task = running.pop(done[0])
            try:
                message = ray.get(done[0])
            except ray.exceptions.RayActorError as error:
                actors.remove(actor)
                driver.worker_died(task, f"the Ray actor died ({type(error).__name__})")
                if driver.queue:
                    assign(start())
                continue
            driver.record(task, message, driver.deaths[task.key] + 1)
            assign(actor)
        return workers, cluster_start_s
    finally:
        for actor in actors:
            ray.kill(actor)
        if started_here:
            ray.shutdown()


# -- the executor ---------------------------------------------------------------------------------------

class _DeferredInterrupt:
    """A handler of :data:`STOP_SIGNALS` that holds them while the driver saves a finished task, then raises
    KeyboardInterrupt; ``signum`` remembers which signal stopped the campaign."""

    def __init__(self) -> None:
        self.holding = False
        self.pending = False
        self.signum = int(signal.SIGINT)
        self.previous: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread only
            self.previous = {int(s): signal.signal(s, self._handle) for s in STOP_SIGNALS}

    def restore(self) -> None:
        for signum, handler in self.previous.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
        self.previous = {}

    def _handle(self, signum: int, frame: Any) -> None:
        self.signum = int(signum)
        if self.holding:
            self.pending = True
            return
        raise KeyboardInterrupt

    @contextmanager
    def held(self) -> Iterator[None]:
        self.holding = True
        try:
            yield
        finally:
            self.holding = False
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt


def _read_partial(path: Path, name: str) -> dict[str, dict[str, Any]]:
    """Finished records of an earlier run of campaign ``name`` by key (a torn last line is skipped)."""
    records: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return records
    lines = path.read_text(encoding="utf-8").splitlines()
    try:
        header = json.loads(lines[0]) if lines else {}
    except json.JSONDecodeError:
        return records
    if header.get("campaign") != name or header.get("format") != PARTIAL_FORMAT:
        return records
    for line in lines[1:]:
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        records[record["key"]] = record
    return records


def run_campaign(name: str, tasks: Iterable[Task], function: TaskFunction, shared: Any = None, backend: Backend = SERIAL,
                 partial: Path | None = None, resume: bool = False,
                 progress: Callable[[Outcome, int, int], None] | None = None) -> CampaignResult:
    """Run ``function(shared, task.spec)`` for every task on ``backend``; the outcomes in task order.

    Parameters
    ----------
    name : str
        The campaign's name (its partial file's header; progress lines).
    tasks : iterable of Task
        Keys must be unique.
    function : callable
        ``function(shared, spec) -> dict`` of plain values and arrays; a module-level function (workers import it).
    shared : object, optional
        Inputs every task reads (pickled once per worker).
    backend : Backend
        Where to run (default: in this process).
    partial : path, optional
        JSON-lines file of finished tasks, appended as they finish; read back with ``resume``.
    resume : bool
        Skip the tasks whose key and spec fingerprint match a finished ("ok") record of ``partial``.
    progress : callable, optional
        ``progress(outcome, finished, total)`` after each task.

    Raises
    ------
    CampaignInterrupted
        On Ctrl-C, after stopping the workers; the finished tasks are in its ``result`` and in ``partial``.
    """
    tasks = list(tasks)
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{name}: task keys are not unique")
    prints = {t.key: fingerprint(t.spec) for t in tasks}
    outcomes: dict[str, Outcome] = {}
    earlier = _read_partial(partial, name) if (resume and partial is not None) else {}
    for task in tasks:
        record = earlier.get(task.key)
        if record is not None and record.get("fingerprint") == prints[task.key] and record["status"] == "ok":
            outcomes[task.key] = Outcome(task.key, "ok", decode(record["value"]), None, record.get("attempts", 1),
                                         record.get("cpu_s", 0.0), record.get("wall_s", 0.0), resumed=True)
    handle = None
    if partial is not None:
        partial.parent.mkdir(parents=True, exist_ok=True)
        handle = partial.open("w", encoding="utf-8")
        handle.write(json.dumps({"campaign": name, "format": PARTIAL_FORMAT}) + "\n")
        for key, outcome in outcomes.items():  # the resumed records, so that the file stays complete
            handle.write(json.dumps({**earlier[key]}) + "\n")
        handle.flush()

    stop = _DeferredInterrupt()

    def record(task: Task, message: dict[str, Any], attempts: int) -> None:
        with stop.held():  # Ctrl-C waits until the task is both saved and counted
            _record(task, message, attempts)

    def _record(task: Task, message: dict[str, Any], attempts: int) -> None:
        line = {"key": task.key, "fingerprint": prints[task.key], "status": message["status"], "value": message["value"],
                "error": message.get("error"), "attempts": attempts, "cpu_s": round(message["cpu_s"], 4),
                "wall_s": round(message["wall_s"], 4)}
        text = json.dumps(line)  # every backend's value takes this one road: identical values whatever ran them
        if handle is not None:
            handle.write(text + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        back = json.loads(text)
        outcome = Outcome(task.key, back["status"], decode(back["value"]), back["error"], attempts, back["cpu_s"], back["wall_s"])
        outcomes[task.key] = outcome
        if progress is not None:
            progress(outcome, len(outcomes), len(tasks))

    driver = _Driver(name, [t for t in tasks if t.key not in outcomes], record)
    described = backend.describe()
    started = time.perf_counter()
    interrupted = False
    cluster_start_s = 0.0
    try:
        stop.install()
        if not driver.queue:
            pass
        elif backend.kind == "ray":
            described["workers"], cluster_start_s = _run_ray(driver, function, shared, backend)
        elif backend.local_workers() == 1:
            _run_serial(driver, function, shared)
        else:
            _run_pool(driver, function, shared, backend.local_workers())
    except KeyboardInterrupt:
        interrupted = True
    finally:
        stop.restore()
        if handle is not None:
            handle.close()
    result = CampaignResult(name, [outcomes[k] for k in keys if k in outcomes], len(tasks), described,
                            time.perf_counter() - started, interrupted, partial, cluster_start_s)
    if interrupted:
        raise CampaignInterrupted(result, stop.signum)
    return result
