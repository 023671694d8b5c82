"""The partner model in the experience store: versioned, hashed, written atomically, refused whole when damaged."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.experience import MANIFEST, PARTNER_MODEL, PARTNER_MODEL_FILE, ExperienceStore, file_sha256
from app.session import partner_prior, store_partner_experience
from app.storage import StorageError
from app.world import WORLDS_DIR, load_world
from skills.motion.partner_model import PartnerModel


def _model(seed: int = 0) -> PartnerModel:
    rng = np.random.default_rng(seed)
    model = PartnerModel()
    for _ in range(100):
        phi = rng.normal(0, [0.5, 0.2, 20.0, 10.0, 0.5, 0.2, 0.5, 0.3])
        model.learn(phi, np.array([phi[0] + phi[2] / 50, phi[1]]), 0.02, 60.0, 1e-3)
    model.runs = 1
    return model


def test_a_stored_partner_model_reads_back_exactly_and_each_save_is_a_new_revision(tmp_path):
    store = ExperienceStore(tmp_path)
    assert store.load_partner_model() is None  # nothing stored: no prior, no error
    model = _model()
    saved = store.save_partner_model(model, {"world": "w.toml"})
    assert saved["revision"] == 1 and saved["path"].endswith(f"{PARTNER_MODEL}/{PARTNER_MODEL_FILE}")
    back, info = store.load_partner_model()
    assert np.array_equal(back.gram, model.gram) and np.array_equal(back.cross, model.cross)
    assert back.evidence_s == model.evidence_s and back.runs == 1
    assert info["sha256"] == saved["sha256"] and info["revision"] == 1
    manifest = json.loads((tmp_path / PARTNER_MODEL / MANIFEST).read_text())
    assert manifest["config"] == {"world": "w.toml"} and manifest["files"]["model"]["path"] == PARTNER_MODEL_FILE
    again = store.save_partner_model(_model(1), {})
    assert again["revision"] == 2 and again["sha256"] != saved["sha256"]
    # Atomic writes leave no temporary files behind.
    assert sorted(p.name for p in (tmp_path / PARTNER_MODEL).iterdir()) == [MANIFEST, PARTNER_MODEL_FILE]


@pytest.mark.parametrize("damage", ["flip a byte", "truncate", "drop the file", "foreign manifest"])
def test_a_damaged_partner_model_is_refused_with_one_line_naming_the_file(tmp_path, damage):
    store = ExperienceStore(tmp_path)
    store.save_partner_model(_model(), {})
    file = tmp_path / PARTNER_MODEL / PARTNER_MODEL_FILE
    data = file.read_bytes()
    if damage == "flip a byte":
        file.write_bytes(data[:200] + bytes([data[200] ^ 0xFF]) + data[201:])
    elif damage == "truncate":
        file.write_bytes(data[: len(data) // 2])
    elif damage == "drop the file":
        file.unlink()
    else:
        (tmp_path / PARTNER_MODEL / MANIFEST).write_text('{"format_version": 1, "files": {}}')
    with pytest.raises(StorageError) as error:
        store.load_partner_model()
    message = str(error.value)
    assert "\n" not in message and str(tmp_path / PARTNER_MODEL) in message and "prior = false" in message
    named = MANIFEST if damage == "foreign manifest" else PARTNER_MODEL_FILE
    assert named in message


def test_a_file_of_another_kind_is_refused_even_with_a_matching_hash(tmp_path):
    store = ExperienceStore(tmp_path)
    store.save_partner_model(_model(), {})
    file = tmp_path / PARTNER_MODEL / PARTNER_MODEL_FILE
    np.savez(file, meta=np.array(json.dumps({"kind": "mpg", "format_version": 1})), gram=np.zeros((8, 8)))
    manifest_path = tmp_path / PARTNER_MODEL / MANIFEST
    manifest = json.loads(manifest_path.read_text())
    manifest["files"]["model"]["sha256"] = file_sha256(file)  # re-sealed: only its kind is wrong
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(StorageError, match="'mpg' file where a 'partner_model' file belongs"):
        store.load_partner_model()


class _Session:
    def __init__(self, model: PartnerModel) -> None:
        self.predictor = type("P", (), {"experience": lambda self: model})()


class _Root:
    def __init__(self, model: PartnerModel) -> None:
        self.session = _Session(model)


def _carry_world(tmp_path, **prediction):
    world = load_world(WORLDS_DIR / "carry_bar.toml")
    group = world.params.prediction.model_copy(update={"store_dir": str(tmp_path), **prediction})
    return world.model_copy(update={"params": world.params.model_copy(update={"prediction": group})})


def test_a_successful_carry_stores_its_model_and_the_next_run_reads_it_as_its_prior(tmp_path):
    world = _carry_world(tmp_path)
    assert partner_prior(world) == (None, None)
    model = _model()
    assert store_partner_experience(world, WORLDS_DIR / "carry_bar.toml", _Root(model), "TIMEOUT", None) is None
    stored = store_partner_experience(world, WORLDS_DIR / "carry_bar.toml", _Root(model), "SUCCESS", None)
    assert stored["revision"] == 1
    prior, info = partner_prior(world)
    assert np.array_equal(prior.gram, model.gram) and info["sha256"] == stored["sha256"]
    manifest = json.loads((tmp_path / PARTNER_MODEL / MANIFEST).read_text())
    assert manifest["config"]["world"].endswith("carry_bar.toml") and manifest["config"]["prior"] is None
    # Off switches: no prior read, nothing stored.
    assert partner_prior(_carry_world(tmp_path, prior=False)) == (None, None)
    assert store_partner_experience(_carry_world(tmp_path, learn=False), WORLDS_DIR / "carry_bar.toml", _Root(model), "SUCCESS",
                                    info) is None
