"""End to end: the shipped reach worlds on a small coached grasp library (2 x 2 object positions near the object).

The shipped worlds use the full 144-demonstration library; here ``[params.grasp_coach]`` shrinks the
grid so coaching takes seconds, and the object is re-estimated every second frame.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import tomli_w

from app.bench.campaign import Backend
from app.bench.reach import episode_tasks, run_reach_benchmark
from app.coaching import run_coached  # coaches the missing library first, as `xperience run` does
from app.coaching.grasp import has_grasp_library
from app.world import WORLDS_DIR
from tests.app.conftest import without_timings

pytestmark = pytest.mark.sim


def small(world: str, tmp: Path, store: Path, latency_frames: int | None = None) -> Path:
    """``world`` on the small library in ``store``; ``latency_frames`` overrides the cameras' (frames one camera period old)."""
    doc = tomllib.loads((WORLDS_DIR / world).read_text(encoding="utf-8"))
    doc.setdefault("robot", {})["urdf"] = str((WORLDS_DIR / "robots" / "xperience_upper_body.urdf").resolve())
    if latency_frames is not None:
        doc["robot"].setdefault("stereo", {})["latency_frames"] = latency_frames
    obj = doc["objects"][0]
    params = doc.setdefault("params", {})
    params["reach"] = {**params.get("reach", {}), "skill": "grasp_test", "store_dir": str(store), "track_every_ticks": 3}
    params["grasp_coach"] = {"nx": 2, "ny": 2, "centre_m": obj["position"], "extent_m": [0.04, 0.04]}
    path = tmp / world
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return tmp_path_factory.mktemp("experience")


@pytest.fixture(autouse=True)
def _outputs_in_tmp(tmp_path, monkeypatch):
    """Coaching writes its recording under ``recordings/`` of the working directory: keep it out of the tree."""
    monkeypatch.chdir(tmp_path)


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


@pytest.mark.parametrize("latency_frames", [0, 1])
def test_reach_perturbed_turns_compliant_regenerates_switches_side_and_still_grasps(tmp_path, store, latency_frames):
    world = small("reach_perturbed.toml", tmp_path, store, latency_frames)
    s = run_coached(world, out=tmp_path / "perturbed.rrd").summary
    assert s["status"] == "SUCCESS", s.get("failure_reason")
    assert s["grasped"]
    assert s["perturbation_onset_s"] is not None and s["detection_latency_ms"] <= 10
    assert s["regenerations"] > 5 and abs(s["regen_period_ms_median"] - 30) < 2
    assert s["side_initial"] == "right" and s["side_expected"] in ("left", "right")
    if latency_frames == 0:
        # The push carries the hand across the object: the left primitive takes over at least once (the small
        # library's primitives may switch again on the way in; side_correct is the benchmark's figure).
        assert s["switches"] >= 1
    else:
        # With frames one period old the look subtree takes two more ticks, so the reach starts 67 ms later and the
        # scripted push (placed beside the palm at 1.5 s) leaves the hand 3 mm past the object's centre line, inside
        # the 10 mm side margin (measured): no switch is due, and the primitive must be the one for where the hand is.
        assert s["side_correct"], (s["side_final"], s["side_expected"])
    assert 0 < s["max_contact_force_N"] < 140
    assert s["max_external_torque_Nm"] > 0.8


#: Simulated seconds of each episode of the backend comparison (the push starts at 1.3-1.7 s, the slide at 0.5-1.0 s).
EPISODE_SIM_S = 6.0


def test_the_reach_bench_gives_the_same_figures_on_one_process_two_workers_and_ray(tmp_path, store, local_ray):
    """Two episodes (one pushed, one with the object sliding) drawn from (seed, index): identical but for timings."""
    world = small("reach_perturbed.toml", tmp_path, store)
    doc = tomllib.loads(world.read_text(encoding="utf-8"))
    doc["run"]["max_sim_s"] = EPISODE_SIM_S  # through the push and the slide; the grasp is the tests above
    world.write_text(tomli_w.dumps(doc), encoding="utf-8")
    runs = {name: run_reach_benchmark(world, episodes=2, backend=backend, partial=tmp_path / f"{name}.jsonl")
            for name, backend in (("one", Backend(workers=1)), ("two", Backend(workers=2)), ("ray", Backend("ray", workers=2)))}
    one = runs["one"]
    assert one["episodes"] == 2 and one["failed_tasks"] == {}
    assert [r["events"] for r in one["per_episode"]] == [["push", "move_object"], ["push"]]
    assert runs["two"]["campaign"]["workers"] == 2 and runs["ray"]["campaign"]["backend"] == "ray"
    for name in ("two", "ray"):
        assert without_timings(runs[name]) == without_timings(one), name
    # the draw depends on (seed, index) only: episode 1 alone is episode 1 of the pair
    alone = episode_tasks(world, 2)[1].spec.world
    assert alone.objects[0].position == tuple(one["per_episode"][1]["object_position"])


def test_an_episode_is_drawn_from_the_seed_and_its_index_alone():
    few, many = episode_tasks(WORLDS_DIR / "reach_perturbed.toml", 3), episode_tasks(WORLDS_DIR / "reach_perturbed.toml", 6)
    assert [t.spec.world for t in few] == [t.spec.world for t in many[:3]]
    assert [t.key for t in many] == [f"episode-{k:02d}" for k in range(6)]
    other = episode_tasks(WORLDS_DIR / "reach_perturbed.toml", 3, seed=6)
    assert few[1].spec.world.objects[0].position != other[1].spec.world.objects[0].position
    assert [e.kind for e in many[3].spec.world.events] == ["move_object"]  # every fourth: no push, the object slides
