"""Fixtures of the app tests: one local Ray for every test that runs a campaign on the Ray backend; the small worlds' push skills."""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import pytest

from app.coaching.push import coach_push
from app.world import WORLDS_DIR

#: CPUs of the tests' local Ray: the CI machine's two cores.
RAY_CPUS = 2
#: Figure keys that measure time (wall or CPU): the only ones allowed to differ between backends.
TIMING_MARKERS = ("wall", "cpu", "_us", "_hz", "realtime_factor", "campaign", "_ms_median_timing")


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray with two CPUs, started once (``run_campaign`` uses it and leaves it running)."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=RAY_CPUS, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def without_timings(value: Any) -> Any:
    """``value`` (nested figures) without the keys that measure time; NaN as "nan" (so that equal figures compare equal)."""
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if not any(m in k for m in TIMING_MARKERS)}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return value


#: The push skill of the small worlds: a 2 x 2 grid of object positions, short phases, no sweep, pull or low-contact skills
#: (coached in seconds).
SMALL_PUSH_SKILL = """
[params.explore]
pushes = 1
max_misses = 1

[params.push]
grid_x_m = [0.54, 0.62]
grid_lateral_m = [0.06, 0.14]
sweep_positions_m = []
pull_positions_m = []
tall_push = false
approach_s = 1.0
descend_s = 0.5
push_s = 1.6
hold_s = 0.1
return_s = 1.0
"""


def small_explore_world_text(store: Path) -> str:
    """``worlds/explore.toml`` with one push, a 2 x 2 push skill read from ``store``, and the shipped robot by absolute path."""
    text = (WORLDS_DIR / "explore.toml").read_text(encoding="utf-8").replace("[params.explore]\npushes = 5\n", "")
    urdf = (WORLDS_DIR / "robots" / "xperience_upper_body.urdf").as_posix()
    text = text.replace("[robot.head]", f'[robot]\nurdf = "{urdf}"\n\n[robot.head]')
    return text + SMALL_PUSH_SKILL + f'skill_store = "{store.as_posix()}"\n'


#: The push skills of the small worlds, one per arm.
SMALL_PUSH_SKILLS = ("push_right", "push_left")


@pytest.fixture(scope="session")
def small_push_skills(tmp_path_factory) -> tuple[Path, dict[str, dict[str, Any]]]:
    """Both arms' push skills of the small worlds, coached once per session: (a store to copy from, each skill's coaching summary).

    Each arm needs its own: the tree picks the arm by where its push leaves the object (``predicted_end``),
    so a left arm standing in with the right arm's model would be a different robot.
    """
    folder = tmp_path_factory.mktemp("small_push_skills")
    store = folder / "store"
    world = folder / "small.toml"
    world.write_text(small_explore_world_text(store), encoding="utf-8")
    return store, {skill: coach_push(skill, world, store).summary for skill in SMALL_PUSH_SKILLS}


def copy_push_skills(source: Path, store: Path) -> None:
    """Copy the small worlds' push skills (:func:`small_push_skills`) into the experience store ``store``."""
    for skill in SMALL_PUSH_SKILLS:
        shutil.copytree(source / skill, store / skill, dirs_exist_ok=True)
