"""A damaged or foreign experience store: found on load, named in one line with the way out, re-coached by a run that can."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from app.coaching import ensure_task_skills
from app.coaching.push import CONFIG_GROUPS
from app.coaching.session import coach_config
from app.experience import Demonstrations, ExperienceStore
from app.storage import StorageError
from app.world import load_world
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, GPParams, TrajectoryDatabase, save_npz_atomic
from tests.app.faults.conftest import WORLDS, run_cli


def _skill(store: ExperienceStore, name: str = "push_left", world: Path | None = None) -> None:
    """A synthetic skill in ``store``; stored with ``world``'s params (as the coach stores them) if given, so a run does not find it stale."""
    t = np.linspace(0.0, 1.0, 51)
    rng = np.random.default_rng(0)
    trajectories = [np.outer(t, rng.normal(size=7)) for _ in range(3)]
    queries = rng.normal(size=(3, 3))
    model = MPG(TrajectoryDatabase.from_dmps(queries[:, :2], [fit_dmp(t, y) for y in trajectories]), GPParams(n_restarts=0))
    demos = Demonstrations(queries, queries, queries, trajectories, 0.02, tuple(f"j{i}" for i in range(7)))
    config = coach_config(load_world(world), world, CONFIG_GROUPS) if world is not None else {"world": "synthetic"}
    store.save(name, demos, model, config)


def _flip(path, offset=-100):
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


DAMAGES = {
    "flipped byte in the model": (lambda f: _flip(f / "mpg.npz"), "mpg.npz", "SHA-256 differs"),
    "truncated model": (lambda f: (f / "mpg.npz").write_bytes((f / "mpg.npz").read_bytes()[:300]), "mpg.npz", "SHA-256"),
    "empty model": (lambda f: (f / "mpg.npz").write_bytes(b""), "mpg.npz", "SHA-256"),
    "random bytes": (lambda f: (f / "demonstrations.npz").write_bytes(os.urandom(2000)), "demonstrations.npz", "SHA-256"),
    "deleted manifest": (lambda f: (f / "manifest.json").unlink(), "manifest.json", "missing"),
    "garbage manifest": (lambda f: (f / "manifest.json").write_text("{not json"), "manifest.json", "unreadable"),
    "foreign manifest": (lambda f: (f / "manifest.json").write_text(json.dumps({"hello": 1})), "manifest.json", "format_version"),
    "deleted model": (lambda f: (f / "mpg.npz").unlink(), "mpg.npz", "missing"),
    "foreign kind": (lambda f: save_npz_atomic(f / "extra.npz", {"kind": "vocabulary", "format_version": 1}, x=np.zeros(3)), None, None),
    "unlisted broken npz": (lambda f: (f / "hand_mpg.npz").write_bytes(b"PK\x03\x04broken"), "hand_mpg.npz", "unreadable"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGES))
def test_every_damage_is_named_with_its_file(tmp_path, damage):
    store = ExperienceStore(tmp_path)
    _skill(store)
    assert store.problem("push_left") is None
    apply, name, reason = DAMAGES[damage]
    apply(tmp_path / "push_left")
    found = store.problem("push_left")
    if name is None:  # a well-formed file of another kind beside the skill's own is no damage
        assert found is None
        return
    assert found is not None and found[0].name == name and reason in found[1], found
    with pytest.raises(StorageError) as error:
        store.verify("push_left", "run `xperience coach push_left` again")
    assert "\n" not in str(error.value) and name in str(error.value) and "xperience coach push_left" in str(error.value)


def test_store_files_are_0644_and_the_save_leaves_no_temporary(tmp_path):
    old = os.umask(0o022)
    try:
        store = ExperienceStore(tmp_path)
        _skill(store)
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (tmp_path / "push_left").iterdir()}
    assert modes == {"demonstrations.npz": 0o644, "mpg.npz": 0o644, "manifest.json": 0o644}


def test_a_read_only_store_fails_before_coaching_in_one_line(tmp_path, monkeypatch):
    """Coaching would take minutes: the store is checked writable first (``/sys`` is read-only even for root)."""
    world_path = tmp_path / "explore.toml"
    world_path.write_text((WORLDS / "explore.toml").read_text() + '\n[params.push]\nskill_store = "/sys/xperience-store"\n')
    with pytest.raises(StorageError) as error:
        ensure_task_skills(load_world(world_path), world_path)
    assert "cannot write /sys/xperience-store" in str(error.value) and "\n" not in str(error.value)


SMALL_PUSH = '\n[params.push]\nskill_store = "{store}"\ngrid_x_m = [0.54, 0.62]\ngrid_lateral_m = [0.08]\nsweep_positions_m = []\npull_positions_m = []\ntall_push = false\n'


@pytest.mark.sim
def test_a_run_re_coaches_a_damaged_skill_by_itself(tmp_path):
    store = tmp_path / "store"
    world = tmp_path / "explore.toml"
    world.write_text((WORLDS / "explore.toml").read_text() + SMALL_PUSH.format(store=store))
    _skill(ExperienceStore(store), "push_left", world)
    _skill(ExperienceStore(store), "push_right", world)
    _flip(store / "push_left" / "mpg.npz")
    done = run_cli("run", str(world), "--out", str(tmp_path / "e.rrd"), "--max-sim-s", "0.1", cwd=tmp_path)
    assert done.returncode in (0, 1), done.stderr  # the 0.1 s run times out: status 1
    assert "Traceback" not in done.stderr
    assert "push_left/mpg.npz: its SHA-256 differs" in done.stderr and "coaching it again" in done.stderr, done.stderr
    assert ExperienceStore(store).problem("push_left") is None, "re-coached whole"
    assert (store / "push_left.damaged" / "mpg.npz").exists(), "the damaged files are kept aside, not deleted"
    assert json.loads((store / "push_right" / "manifest.json").read_text())["revision"] == 1, "the whole skill was not re-coached"
