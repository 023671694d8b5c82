"""Kinesthetic coaching in simulation, and the learned data a task needs before it can run.

One module per skill family — :mod:`~app.coaching.reach` (reaches), :mod:`~app.coaching.grasp` (the
144-grasp library), :mod:`~app.coaching.push` (the two push skills), :mod:`~app.coaching.recognition_db`
(vocabulary and object database) — over the shared pieces of :mod:`~app.coaching.session`.
:func:`ensure_task_skills` coaches whatever a world's task lacks before it runs (then it is cached);
:func:`run_coached` does that and runs the world, as ``xperience run`` does.

Push and sweep skills coached with other values of the params that shape them (the push params'
coaching fields, the coach, guiding, DMP and GP groups: :func:`~app.coaching.push.stale_reason`) are
coached again before the run, so a changed ``[params.push]`` never runs on old demonstrations.

Faults. Before a task uses a skill of the experience store, each of its files is checked (SHA-256
of the manifest, every array read whole): a damaged or missing skill is moved aside and coached
again, under a lock per skill so that two processes never coach the same one (the second waits and
then finds it coached). The store is checked writable before minutes of coaching; coaching reports
a line at least every ``PROGRESS_INTERVAL_S`` (a terminal or not), and SIGTERM stops it in order:
its recording is closed (and verifies) and nothing is half-stored.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

from app.coaching.grasp import ensure_grasp_library, grasp_stale_reason, skill_names
from app.coaching.push import ensure_push_skills, pushing_skills, stale_reason
from app.coaching.recognition_db import ensure_vocabulary
from app.experience import ExperienceStore
from app.run import RunResult, apply_overrides, claim_outputs, run_claimed
from app.session import recording_path
from app.storage import LockHeld, PathLock, StorageError, describe_os_error
from app.telemetry import LiveViewer
from app.telemetry.signals import install_termination_handler, restore_handlers
from app.world import World, load_world

#: The tasks that push an object with the coached push skills.
PUSHING_TASKS = frozenset({"explore", "recognize"})
#: Coaching prints a line at least this often, s (the issue asks for one every 10 s at least).
PROGRESS_INTERVAL_S = 5.0


class Heartbeat:
    """Passes progress lines on and repeats the last one (with the time since) when none came for ``interval_s``.

    A coaching step (a demonstration) may take longer than the interval on a loaded machine; the
    repeat, from a daemon thread, tells a log without a terminal that the work goes on.
    """

    def __init__(self, emit: Callable[[str], None], interval_s: float = PROGRESS_INTERVAL_S) -> None:
        self._emit, self._interval_s = emit, interval_s
        self._last_line, self._last_s, self._started_s = "coaching", time.monotonic(), time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._repeat, name="coaching-heartbeat", daemon=True)

    def __call__(self, line: str) -> None:
        with self._lock:
            self._last_line, self._last_s = line, time.monotonic()
        self._emit(line)

    def _repeat(self) -> None:
        while not self._stop.wait(self._interval_s / 5):
            with self._lock:
                now = time.monotonic()
                if now - self._last_s < self._interval_s:
                    continue
                self._last_s = now
                line = f"{self._last_line.strip()} (still coaching, {now - self._started_s:.0f} s so far)"
            self._emit(line)

    def __enter__(self) -> "Heartbeat":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def task_skills(world: World) -> tuple[ExperienceStore, list[str]] | None:
    """The experience store and the skills of it the world's task uses; None for a task that uses none."""
    if world.task.name in PUSHING_TASKS:
        return ExperienceStore(world.params.push.skill_store), pushing_skills(world.params.push)
    if world.task.name == "reach":
        reach = world.params.reach
        return ExperienceStore(reach.store_dir), sorted(skill_names(reach.skill).values())
    return None


def _take_locks(store: ExperienceStore, skills: list[str], say: Callable[[str], None]) -> list[PathLock]:
    """The coaching lock of every skill (sorted, so two processes cannot deadlock), waiting for another holder."""
    locks = []
    try:
        for skill in skills:
            lock = store.lock(skill)
            try:
                lock.acquire()
            except LockHeld as held:
                say(f"another process ({held.holder or '?'}) is coaching {skill}: waiting for it")
                lock.acquire(wait=True)
            locks.append(lock)
    except BaseException:
        for lock in locks:
            lock.release()
        raise
    return locks


def _ensure_coached_skills(world: World, world_path: str | Path, progress: Callable[[str], None] | None = None) -> None:
    """Coach what the world's task needs and the experience store lacks or holds damaged (push skills, grasp library).

    Raises
    ------
    StorageError
        If the store cannot be written (checked before coaching starts) or a lock cannot be taken.
    """
    needed = task_skills(world)
    if needed is None:
        return
    store, skills = needed
    say = progress if progress is not None else (lambda line: None)

    pushing = world.task.name in PUSHING_TASKS

    def whole() -> bool:  # and, for the push and sweep skills, coached with the world's params; the grasp library through its rendering
        if not pushing and grasp_stale_reason(store, world.params.reach.skill, world):
            return False
        return all(store.problem(skill) is None and not (pushing and stale_reason(store, skill, world)) for skill in skills)

    if whole():
        return
    store.check_writable()
    try:
        locks = _take_locks(store, skills, say)
    except OSError as error:
        raise StorageError(f"experience store: cannot lock {store.root} ({describe_os_error(error)})") from None
    try:
        for skill in skills:  # again under the locks: another process may have coached them meanwhile
            found = store.problem(skill)
            if found is not None and store.folder(skill).exists():
                file, reason = found
                aside = store.discard(skill)
                say(f"experience store: {file}: {reason}; moved {store.folder(skill)} aside to {aside} and coaching it again")
        if whole():
            return
        with Heartbeat(say) as beat:
            if pushing:
                ensure_push_skills(world_path, store.root, progress=beat)
            else:
                ensure_grasp_library(world_path, lambda done, total: beat(f"grasp library {done}/{total} demonstrations"))
        for skill in skills:
            store.verify(skill, f"coaching {skill} did not store it whole: run again")
    finally:
        for lock in locks:
            lock.release()


#: The tasks that snapshot bag-of-features histograms after each push and learn a vocabulary if the store has none
#: (``recognize`` needs the full vocabulary and the object database of ``xperience bench recognition``).
SNAPSHOT_TASKS = frozenset({"explore"})


def ensure_task_skills(world: World, world_path: str | Path, progress: Callable[[str], None] | None = None) -> None:
    """Coach what the world's task needs (push skills, grasp library: re-coached when damaged) and learn a
    vocabulary for the histograms of an exploration when the store has none."""
    _ensure_coached_skills(world, world_path, progress)
    if world.task.name in SNAPSHOT_TASKS:  # the histograms after each push need words
        ensure_vocabulary(world.params.push.skill_store, world.params, progress=progress)


def run_coached(
    world_path: str | Path,
    out: str | Path | None = None,
    seed: int | None = None,
    max_sim_s: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    coach_progress: Callable[[str], None] | None = None,
    live: LiveViewer | None = None,
) -> RunResult:
    """:func:`app.run.run_world` after coaching what the task lacks.

    A bad world file, option or output fails before any coaching; the recording path is locked from
    before coaching starts (a second run on it is refused at once), and SIGTERM during coaching
    stops it in order (``TerminationRequested``).
    """
    world_path = Path(world_path)
    world = apply_overrides(load_world(world_path), seed, max_sim_s)
    with claim_outputs(recording_path(world_path, out)) as claimed:
        previous = install_termination_handler()
        try:
            ensure_task_skills(world, world_path, coach_progress)
        finally:
            restore_handlers(previous)
        return run_claimed(world, world_path, claimed, progress, live)
