"""End to end: the shipped reach worlds on a small coached grasp library (2 x 2 object positions near the object).

The shipped worlds use the full 144-demonstration library; here ``[params.grasp_coach]`` shrinks the
grid so coaching takes seconds, and the object is re-estimated every second frame.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from app.bench.reach import _to_toml
from app.coaching import run_coached  # coaches the missing library first, as `xperience run` does
from app.coaching.grasp import has_grasp_library
from app.world import WORLDS_DIR

pytestmark = pytest.mark.sim


def small(world: str, tmp: Path, store: Path) -> Path:
    doc = tomllib.loads((WORLDS_DIR / world).read_text(encoding="utf-8"))
    doc.setdefault("robot", {})["urdf"] = str((WORLDS_DIR / "robots" / "xperience_upper_body.urdf").resolve())
    obj = doc["objects"][0]
    params = doc.setdefault("params", {})
    params["reach"] = {**params.get("reach", {}), "skill": "grasp_test", "store_dir": str(store), "track_every_ticks": 3}
    params["grasp_coach"] = {"nx": 2, "ny": 2, "centre_m": obj["position"], "extent_m": [0.04, 0.04]}
    path = tmp / world
    path.write_text(_to_toml(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return tmp_path_factory.mktemp("experience")


def test_reach_static_coaches_its_library_then_grasps_lifts_and_returns(tmp_path, store):
    world = small("reach_static.toml", tmp_path, store)
    result = run_coached(world, out=tmp_path / "static.rrd")
    s = result.summary
    assert has_grasp_library(store, "grasp_test"), "the run coached the missing library first"
    assert s["status"] == "SUCCESS", s.get("failure_reason")
    assert s["grasped"] and s["hold_check"]
    assert s["side_initial"] == s["side_final"] == "right" and s["switches"] == 0 and s["side_correct"]
    assert s["regenerations"] == 0 and s["perturbation_onset_s"] is None
    assert s["final_position_error_mm"] < 25
    assert s["max_contact_force_N"] == 0.0
    assert result.recording.exists() and result.summary_path.exists()
    from tests.recording_checks import assert_task_recording

    assert_task_recording(result.recording, "reach")


def test_reach_perturbed_turns_compliant_regenerates_switches_side_and_still_grasps(tmp_path, store):
    world = small("reach_perturbed.toml", tmp_path, store)
    s = run_coached(world, out=tmp_path / "perturbed.rrd").summary
    assert s["status"] == "SUCCESS", s.get("failure_reason")
    assert s["grasped"]
    assert s["perturbation_onset_s"] is not None and s["detection_latency_ms"] <= 10
    assert s["regenerations"] > 5 and abs(s["regen_period_ms_median"] - 30) < 2
    # The push carries the hand across the object: the left primitive takes over at least once (the small
    # library's primitives may switch again on the way in; side_correct is the benchmark's figure).
    assert s["side_initial"] == "right" and s["switches"] >= 1 and s["side_expected"] in ("left", "right")
    assert 0 < s["max_contact_force_N"] < 140
    assert s["max_external_torque_Nm"] > 0.8
