"""Kinesthetic coaching in simulation, and the learned data a task needs before it can run.

One module per skill family — :mod:`~app.coaching.reach` (reaches), :mod:`~app.coaching.grasp` (the
144-grasp library), :mod:`~app.coaching.push` (the two push skills), :mod:`~app.coaching.recognition_db`
(vocabulary and object database) — over the shared pieces of :mod:`~app.coaching.session`.
:func:`ensure_task_skills` coaches whatever a world's task lacks before it runs (then it is cached);
:func:`run_coached` does that and runs the world, as ``xperience run`` does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from app.coaching.grasp import ensure_grasp_library
from app.coaching.push import ensure_push_skills
from app.coaching.recognition_db import ensure_vocabulary
from app.run import RunResult, run_world
from app.telemetry import LiveViewer
from app.world import World, load_world

#: The tasks that push an object with the coached push skills.
PUSHING_TASKS = frozenset({"explore", "recognize"})
#: The tasks that snapshot bag-of-features histograms after each push and learn a vocabulary if the store has none
#: (``recognize`` needs the full vocabulary and the object database of ``xperience bench recognition``).
SNAPSHOT_TASKS = frozenset({"explore"})


def ensure_task_skills(world: World, world_path: str | Path, progress: Callable[[str], None] | None = None) -> None:
    """Coach what the world's task needs and the experience store lacks (push skills, grasp library, a vocabulary)."""
    if world.task.name in PUSHING_TASKS:
        ensure_push_skills(world_path, progress=progress)
    if world.task.name in SNAPSHOT_TASKS:  # the histograms after each push need words
        ensure_vocabulary(world.params.push.skill_store, world.params, progress=progress)
    elif world.task.name == "reach":
        ensure_grasp_library(world_path, None if progress is None else lambda done, total: progress(f"grasp library {done}/{total}"))


def run_coached(
    world_path: str | Path,
    out: str | Path | None = None,
    seed: int | None = None,
    max_sim_s: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    coach_progress: Callable[[str], None] | None = None,
    live: LiveViewer | None = None,
) -> RunResult:
    """:func:`app.run.run_world` after coaching what the task lacks; a bad world file fails before any coaching."""
    ensure_task_skills(load_world(world_path), world_path, coach_progress)
    return run_world(world_path, out, seed, max_sim_s, progress, live=live)
