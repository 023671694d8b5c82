"""Coaching in simulation, end to end through the CLI: demonstrations, store, recording."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from app.cli import main
from app.experience import ExperienceStore
from app.world import WORLDS_DIR

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def coached(tmp_path_factory):
    """Two short demonstrations of ``reach`` in the default world (targets 5 cm apart)."""
    folder = tmp_path_factory.mktemp("coach")
    data = tomllib.loads((WORLDS_DIR / "tabletop.toml").read_text(encoding="utf-8"))
    data["robot"]["urdf"] = str((WORLDS_DIR / "robots" / "xperience_upper_body.urdf").resolve())
    data.setdefault("params", {})["coach"] = {
        "target_extent_m": [0.05, 0.0, 0.0], "target_spacing_m": 0.05, "reach_s": 1.5, "hold_s": 0.3, "return_s": 0.8,
        "measure_frames": 1,
    }
    world = folder / "coach.toml"
    world.write_bytes(tomli_w.dumps(data).encode())
    out = folder / "coach.rrd"
    store = folder / "experience"
    status = main(["coach", "reach", "--world", str(world), "--out", str(out), "--store", str(store)])
    summary = json.loads((folder / "coach.summary.json").read_text(encoding="utf-8"))
    return status, summary, out, store


def test_demonstrations_end_within_1_cm_of_their_targets(coached):
    status, summary, _, _ = coached
    assert status == 0 and summary["status"] == "SUCCESS"
    assert summary["n_demonstrations"] == 2 and summary["dropped_demonstrations"] == []
    assert summary["reach_error_mm_max"] < 10.0
    assert summary["record_hz"] == pytest.approx(500.0)
    assert summary["samples_per_demonstration"] == int(1.8 * 500) + 1
    assert summary["vision_error_mm_max"] < 20.0  # the query is the stereo measurement, with its own error


def test_store_holds_the_demonstrations_and_the_model(coached):
    _, summary, _, store_root = coached
    store = ExperienceStore(store_root)
    assert store.has("reach")
    demos = store.load_demonstrations("reach")
    assert len(demos) == 2 and demos.dt == pytest.approx(0.002)
    assert np.linalg.norm(demos.final_positions - demos.targets, axis=1).max() < 0.01
    model = store.load_model("reach")
    assert model.database.size == 2 and model.database.dof == 7
    assert model.config["world_sha256"] and model.config["params"]["dmp"]["n_kernels"] == 27
    manifest = store.manifest("reach")
    assert manifest["format_version"] == 1 and manifest["revision"] == 1
    assert not list(Path(store_root).rglob("*.tmp"))


def test_recording_shows_the_demonstrations_and_verifies(coached):
    from app.telemetry.readback import read_entity_paths, verify_recording

    _, _, recording, _ = coached
    paths = read_entity_paths(recording)
    assert {"/world/trajectories/demos/demo_000", "/world/trajectories/demos/demo_001"} <= paths
    assert any(p.startswith("/world/robot") for p in paths) and "/world/camera/left/image" in paths
    ok, output = verify_recording(recording)
    assert ok, output
    from tests.recording_checks import assert_task_recording

    assert_task_recording(recording, "coaching")


def test_bad_input_exits_2_with_one_line(capsys):
    assert main(["coach", "reach", "--world", "no/such/world.toml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error:") and "no such world file" in err[-1]
    with pytest.raises(SystemExit) as exit_info:
        main(["coach", "juggle"])
    assert exit_info.value.code == 2
