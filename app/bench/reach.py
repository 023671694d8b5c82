"""``xperience bench reach`` (issue 5): randomised reaches under perturbation.

The benchmark runs randomised episodes of ``worlds/reach_perturbed.toml`` (push onset, direction and
size, object position, every fourth with the object slid while the arm is on its way) without
recording, and reports success, side correctness, latencies, costs and the real-time factor.
"""

from __future__ import annotations

import json
import math
import os
import time
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from app.coaching.grasp import ensure_grasp_library
from app.run import run_world
from app.storage import write_json_atomic

TARGETS = {"success_rate": 0.95, "detection_latency_ms_max": 10.0, "control_step_us_median": 100.0, "realtime_factor": 2.0,
           "max_contact_force_N": 140.0}


def episode_world(base: dict[str, Any], rng: np.random.Generator, index: int) -> dict[str, Any]:
    """One randomised episode's world document from the perturbed world's.

    Three in four episodes push (onset, duration and size drawn; every fourth of those pushes forward
    or further right instead of across to the left), one in four has no push; every fourth episode,
    and every fifth, slides the object while the arm is on its way.
    """
    doc = json.loads(json.dumps(base))
    doc["seed"] = int(1000 + index)
    obj = doc["objects"][0]
    moving = index % 4 == 3 or index % 5 == 0
    y_range = (-0.09, -0.03) if moving else (-0.08, 0.01)
    obj["position"] = [round(float(rng.uniform(0.54, 0.62)), 4), round(float(rng.uniform(*y_range)), 4)]
    events = []
    kind = index % 4
    if kind != 3:
        direction = str(rng.choice(["forward", "right"])) if kind == 2 else "left"
        size = float(rng.uniform(0.3, 0.42))
        vector = {"left": [0.0, size, 0.0], "forward": [size * 0.4, 0.0, 0.0], "right": [0.0, -size * 0.4, 0.0]}[direction]
        offset = {"left": [0.0, -0.1, 0.01], "forward": [-0.1, 0.0, 0.01], "right": [0.0, 0.1, 0.01]}[direction]
        events.append({"kind": "push", "start_s": round(float(rng.uniform(1.3, 1.7)), 3), "duration_s": round(float(rng.uniform(0.8, 1.1)), 3),
                       "link": "right_palm", "offset_m": offset, "displacement_m": [round(v, 4) for v in vector]})
    if moving:  # the object slides while the arm is on its way
        events.append({"kind": "move_object", "object": obj["name"], "start_s": round(float(rng.uniform(0.5, 1.0)), 3),
                       "duration_s": 1.2, "displacement_m": [round(float(rng.uniform(-0.02, 0.02)), 4), round(float(rng.uniform(0.02, 0.05)), 4)]})
    doc["events"] = events
    return doc


def run_reach_benchmark(world_path: str | Path, episodes: int | None = None, seed: int = 5,
                        progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """``episodes`` randomised runs of ``world_path`` (its events replaced); the summary figures."""
    episodes = int(os.environ.get("XPERIENCE_REACH_EPISODES", "20")) if episodes is None else episodes
    world_path = Path(world_path)
    ensure_grasp_library(world_path)
    base = tomllib.loads(world_path.read_text(encoding="utf-8"))
    base.setdefault("robot", {})["urdf"] = str((world_path.parent / base.get("robot", {}).get("urdf", "robots/xperience_upper_body.urdf")).resolve())
    rng = np.random.default_rng(seed)
    rows = []
    out_dir = Path("recordings") / "bench_reach"
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    for index in range(episodes):
        doc = episode_world(base, rng, index)
        path = out_dir / f"episode_{index:02d}.toml"
        path.write_text(_to_toml(doc), encoding="utf-8")
        t0 = time.perf_counter()
        result = run_world(path, out=out_dir / f"episode_{index:02d}.rrd")
        wall = time.perf_counter() - t0
        s = result.summary
        row = {k: s.get(k) for k in ("status", "grasped", "side_initial", "side_final", "side_expected", "side_correct", "switches",
                                      "detection_latency_ms", "regenerations", "regen_period_ms_median", "regen_us_median",
                                      "max_external_torque_Nm", "max_contact_force_N", "final_position_error_mm",
                                      "control_step_us_median", "control_step_wall_us_median", "control_realtime_factor",
                                      "control_realtime_factor_wall", "attempts", "failure_reason", "failed_behaviour")}
        row.update(episode=index, sim_s=s.get("sim_s"), wall_s=round(wall, 2), events=[e["kind"] for e in doc["events"]],
                   object_position=doc["objects"][0]["position"])
        rows.append(row)
        _write_partial(out_dir.with_suffix(".partial.json"), _aggregate(rows, started))
        if progress is not None:
            progress(f"episode {index + 1}/{episodes}: {row['status']} grasped={row['grasped']} side {row['side_initial']}->"
                     f"{row['side_final']} (expected {row['side_expected']}) latency {row['detection_latency_ms']} ms "
                     f"force {row['max_contact_force_N']} N, {wall:.1f} s wall")
    return _aggregate(rows, started)


def _write_partial(path: Path, figures: dict[str, Any]) -> None:
    write_json_atomic(path, figures)


def _aggregate(rows: list[dict[str, Any]], started: float) -> dict[str, Any]:
    """The benchmark's figures over the episodes run so far."""
    success = [bool(r["grasped"]) and r["status"] == "SUCCESS" for r in rows]
    latencies = [r["detection_latency_ms"] for r in rows if r["detection_latency_ms"] is not None]
    steps = [r["control_step_us_median"] for r in rows if r["control_step_us_median"] is not None]
    regens = [r["regen_us_median"] for r in rows if r["regen_us_median"] is not None]
    periods = [r["regen_period_ms_median"] for r in rows if r["regen_period_ms_median"] is not None]
    sim_total = sum(r["sim_s"] or 0.0 for r in rows)
    wall_total = sum(r["wall_s"] for r in rows)
    control_rtf = [r["control_realtime_factor"] for r in rows if r["control_realtime_factor"]]
    control_rtf_wall = [r["control_realtime_factor_wall"] for r in rows if r.get("control_realtime_factor_wall")]
    steps_wall = [r["control_step_wall_us_median"] for r in rows if r.get("control_step_wall_us_median") is not None]
    pushed = [r for r in rows if "push" in r["events"]]
    figures = {
        "episodes": len(rows),
        "success_rate": round(float(np.mean(success)), 4),
        "side_correct_rate": round(float(np.mean([bool(r["side_correct"]) for r in rows])), 4),
        "side_switch_episodes": int(sum(1 for r in rows if r["switches"])),
        "pushed_episodes": len(pushed),
        "moving_object_episodes": int(sum(1 for r in rows if "move_object" in r["events"])),
        "detection_latency_ms_max": max(latencies) if latencies else None,
        "detection_latency_ms_median": float(np.median(latencies)) if latencies else None,
        "undetected_pushes": int(sum(1 for r in pushed if r["detection_latency_ms"] is None)),
        "control_step_us_median": round(float(np.median(steps)), 2) if steps else None,
        "control_step_wall_us_median": round(float(np.median(steps_wall)), 2) if steps_wall else None,
        "regen_period_ms_median": round(float(np.median(periods)), 3) if periods else None,
        "regen_us_median": round(float(np.median(regens)), 2) if regens else None,
        "regen_rate_max_hz": round(1e6 / float(np.median(regens)), 1) if regens else None,
        "realtime_factor": round(float(np.median(control_rtf)), 3) if control_rtf else None,
        "realtime_factor_wall": round(float(np.median(control_rtf_wall)), 3) if control_rtf_wall else None,
        "realtime_factor_with_vision": round(sim_total / wall_total, 3) if wall_total else None,
        "max_contact_force_N": max((r["max_contact_force_N"] or 0.0) for r in rows),
        "contact_force_below_140N_all": all((r["max_contact_force_N"] or 0.0) < 140.0 for r in rows),
        "final_position_error_mm_median": float(np.median([r["final_position_error_mm"] for r in rows if r["final_position_error_mm"] is not None] or [np.nan])),
        "wall_s": round(time.perf_counter() - started, 1),
        "targets": TARGETS,
        "per_episode": rows,
    }
    return figures


def _to_toml(doc: dict[str, Any]) -> str:
    """A TOML writer for the episode worlds: tables and arrays of tables nested to any depth, scalars and arrays.

    A table inside an element of an array of tables is written under the element's full dotted
    name (``[objects.texture]`` after ``[[objects]]``), which TOML reads as a table of that last
    element; deeper levels recurse the same way (the former writer dropped them or wrote Python
    reprs). Floats are written as ``repr`` gives them (round-trip exact), strings JSON-quoted.
    """
    lines: list[str] = []

    def key(k: str) -> str:
        return k if k and all(c.isalnum() or c in "_-" for c in k) else json.dumps(k)

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + "}"
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        if isinstance(v, (int, float)):
            return repr(v)
        raise TypeError(f"cannot write {type(v).__name__} as TOML")

    def is_tables(v: Any) -> bool:
        return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)

    def body(name: str, d: dict[str, Any]) -> None:
        for k, v in d.items():
            if not isinstance(v, dict) and not is_tables(v):
                lines.append(f"{key(k)} = {value(v)}")
        for k, v in d.items():
            child = f"{name}.{key(k)}" if name else key(k)
            if isinstance(v, dict):
                lines.append(f"[{child}]")
                body(child, v)
            elif is_tables(v):
                for item in v:
                    lines.append(f"[[{child}]]")
                    body(child, item)

    body("", doc)
    return "\n".join(lines) + "\n"
