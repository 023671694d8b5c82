"""Coaching the push, sweep, low-contact push and pull skills: stale skills are coached again, sweeps the arm cannot complete are
dropped, a store without the newer skills runs as before."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np
import pytest

from app.coaching import ensure_task_skills, task_skills
from app.coaching.push import CONFIG_GROUPS, coach_push, pitch_about, pushing_skills, stale_reason
from app.coaching.recognition_db import FirstNeedVocabulary, ensure_vocabulary
from app.coaching.session import coach_config
from app.experience import Demonstrations, ExperienceStore
from app.world import load_world
from behaviours.push import LearnedPush, tall_palm_height
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, GPParams, TrajectoryDatabase
from tests.app.conftest import copy_push_skills, small_explore_world_text

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _world(folder: Path, store: Path, extra: str = "") -> Path:
    """The small explore world (2 x 2 push grid, no sweeps) with ``extra`` lines appended to its [params.push]."""
    path = folder / f"explore_{zlib.crc32(extra.encode())}.toml"
    text = small_explore_world_text(store)
    for line in ("sweep_positions_m = []\n", "pull_positions_m = []\n", "tall_push = false\n"):
        if line.split(" = ")[0] in extra:  # in place of the small world's (none, off)
            text = text.replace(line, "")
    path.write_text(text + extra, encoding="utf-8")
    return path


def _synthetic(store: ExperienceStore, skill: str, world: Path) -> None:
    """A synthetic skill stored with ``world``'s params, as the coach stores them."""
    t = np.linspace(0.0, 1.0, 51)
    rng = np.random.default_rng(0)
    trajectories = [np.outer(t, rng.normal(size=7)) for _ in range(3)]
    queries = rng.normal(size=(3, 3))
    model = MPG(TrajectoryDatabase.from_dmps(queries[:, :2], [fit_dmp(t, y) for y in trajectories]), GPParams(n_restarts=0))
    demos = Demonstrations(queries, queries, queries, trajectories, 0.02, tuple(f"j{i}" for i in range(7)))
    store.save(skill, demos, model, coach_config(load_world(world), world, CONFIG_GROUPS, skill=skill))


def test_a_skill_coached_with_other_push_params_is_stale_and_a_run_time_change_is_not(tmp_path):
    store = ExperienceStore(tmp_path / "store")
    coached = _world(tmp_path, store.root)
    _synthetic(store, "push_right", coached)
    assert stale_reason(store, "push_right", load_world(coached)) is None
    turned = load_world(_world(tmp_path, store.root, "max_turn_deg = 10.0\n"))
    assert "push params (max_turn_deg)" in stale_reason(store, "push_right", turned)
    run_time = load_world(_world(tmp_path, store.root, "reach_margin_m = 0.02\ntall_time_scale = 3.0\n"))
    assert stale_reason(store, "push_right", run_time) is None
    # a skill of an older version of the params (a field that is gone) is stale too
    manifest_path = store.folder("push_right") / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["config"]["params"]["push"]["beyond_target_m"] = -0.075
    manifest_path.write_text(json.dumps(manifest))
    assert "beyond_target_m" in stale_reason(store, "push_right", load_world(coached))
    manifest["config"] = {"world": "synthetic"}
    manifest_path.write_text(json.dumps(manifest))
    assert "stored without its push params" in stale_reason(store, "push_right", load_world(coached))


def test_the_sweep_skills_belong_to_a_pushing_task_unless_it_has_no_sweep_positions(tmp_path):
    world = load_world(_world(tmp_path, tmp_path / "store"))
    assert pushing_skills(world.params.push) == ["push_left", "push_right"]
    assert task_skills(world)[1] == ["push_left", "push_right"]
    default = load_world(Path(__file__).parents[2] / "worlds" / "explore.toml")
    assert task_skills(default)[1] == ["push_left", "push_right", "push_tall_left", "push_tall_right", "sweep_left", "sweep_right"]
    pulling = default.params.push.model_copy(update={"pull_positions_m": ((0.78, 0.14), (0.5, 0.4))})
    assert pushing_skills(pulling) == ["pull_left", "pull_right", "push_left", "push_right", "push_tall_left", "push_tall_right",
                                       "sweep_left", "sweep_right"]


def test_a_store_coached_before_the_low_contact_and_pull_skills_is_not_stale_and_their_own_fields_make_only_them_stale(tmp_path):
    store = ExperienceStore(tmp_path / "store")
    coached = _world(tmp_path, store.root)
    _synthetic(store, "push_right", coached)
    _synthetic(store, "push_tall_right", coached)
    _synthetic(store, "pull_right", coached)
    # main's store: its push skill's manifest predates the new families' fields
    manifest_path = store.folder("push_right") / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    push = manifest["config"]["params"]["push"]
    for name in ("tall_pitch_deg", "tall_clearance_m", "finger_length_m", "finger_half_depth_m", "pull_positions_m",
                 "pull_approach_m", "pull_pitch_deg", "tall_push", "tall_opening_m", "push_opening_m", "contact_offset_m"):
        del push[name]
    manifest_path.write_text(json.dumps(manifest))
    assert stale_reason(store, "push_right", load_world(coached)) is None
    pitched = load_world(_world(tmp_path, store.root, "tall_pitch_deg = 30.0\n"))
    assert stale_reason(store, "push_right", pitched) is None and stale_reason(store, "pull_right", pitched) is None
    assert "tall_pitch_deg" in stale_reason(store, "push_tall_right", pitched)
    raked = load_world(_world(tmp_path, store.root, "pull_approach_m = 0.06\n"))
    assert stale_reason(store, "push_tall_right", raked) is None and "pull_approach_m" in stale_reason(store, "pull_right", raked)


def test_a_store_without_the_low_contact_and_pull_skills_runs_the_old_pushes_and_says_so(tmp_path, small_push_skills):
    source, _ = small_push_skills
    store = tmp_path / "store"
    copy_push_skills(source, store)
    world = load_world(_world(tmp_path, store, "tall_push = true\npull_positions_m = [[0.78, 0.1], [0.5, 0.4]]\n"))
    skill = LearnedPush.from_store(None, world.params.push, world.params.control)
    assert skill.talls == {} and skill.pulls == {}
    assert sorted(note.split()[1] for note in skill.notes) == ["pull_left", "pull_right", "push_tall_left", "push_tall_right"]
    assert all("not coached" in note and "xperience coach" in note for note in skill.notes)
    off = load_world(_world(tmp_path, store))  # the small world: neither family asked for
    assert LearnedPush.from_store(None, off.params.push, off.params.control).notes == []


@pytest.mark.sim
def test_the_low_contact_push_is_coached_pitched_back_with_the_palm_low(tmp_path):
    store = tmp_path / "store"
    world_path = _world(tmp_path, store, "tall_push = true\n")
    world = load_world(world_path)
    summary = coach_push("push_tall_right", world_path, store).summary
    assert summary["n_demonstrations"] == 4 and summary["push_end_error_mm_max"] < 15.0, summary
    demos = np.load(store / "push_tall_right" / "demonstrations.npz")
    table = world.table.height
    # the palm ends as low as the pitched fingers let it, below the ordinary push's palm
    heights = demos["final_positions"][:, 2] - table
    assert np.allclose(heights, tall_palm_height(world.params.push), atol=0.01), heights
    assert np.all(heights < world.params.push.hand_height_m - 0.01)
    level = np.diag([1.0, -1.0, -1.0])  # hand x along +x (a push towards -x), z down
    pitched = pitch_about(level, np.radians(world.params.push.tall_pitch_deg)) @ level
    assert pitched[:, 2] @ np.array([-1.0, 0.0, 0.0]) == pytest.approx(np.sin(np.radians(world.params.push.tall_pitch_deg)))


@pytest.mark.sim
def test_a_run_coaches_the_push_skills_again_when_their_params_changed(tmp_path):
    store = ExperienceStore(tmp_path / "store")
    before = _world(tmp_path, store.root)
    for skill in ("push_left", "push_right"):
        _synthetic(store, skill, before)
    # a tiny vocabulary (seconds), so that the exploration's first-need vocabulary is not learned here
    ensure_vocabulary(store.root, load_world(before).params, FirstNeedVocabulary(words=40, images=1, features=1500, kmeans_iterations=3))
    lines: list[str] = []
    ensure_task_skills(load_world(before), before, lines.append)
    assert all(store.manifest(s)["revision"] == 1 for s in ("push_left", "push_right")), "same params: nothing coached"
    after = _world(tmp_path, store.root, "max_turn_deg = 15.0\n")
    ensure_task_skills(load_world(after), after, lines.append)
    for skill in ("push_left", "push_right"):
        assert store.manifest(skill)["revision"] == 2 and store.manifest(skill)["n_demonstrations"] == 4
        assert store.manifest(skill)["config"]["params"]["push"]["max_turn_deg"] == 15.0
        assert stale_reason(store, skill, load_world(after)) is None
    assert any("coached with other push params (max_turn_deg)" in line for line in lines), lines


@pytest.mark.sim
def test_a_sweep_the_arm_cannot_complete_is_dropped(tmp_path):
    store = tmp_path / "store"
    # too close to the torso, far sideways (both reachable), and far beyond the table's far edge (not reachable)
    world = _world(tmp_path, store, "sweep_positions_m = [[0.36, 0.0], [0.52, 0.36], [1.1, 0.3]]\n")
    summary = coach_push("sweep_right", world, store).summary
    assert summary["n_demonstrations"] == 2 and summary["dropped_positions"] == [[1.1, -0.3]], summary
    assert summary["push_end_error_mm_max"] <= load_world(world).params.push.sweep_tolerance_m * 1e3
    model = MPG.load(store / "sweep_right" / "mpg.npz")
    assert np.allclose(model.database.queries, [[0.36, 0.0], [0.52, -0.36]])
