"""Reach under perturbation: the run's figures and ``xperience bench reach`` (issue 5).

Figures (``reach_figures``, scored against ground truth after the run):

* ``grasped``: the object ends at least 2 cm above its resting height, within 8 cm of the palm
  (ground truth); ``hold_check`` is what the robot itself concluded (wrist load and hand height).
* ``side_initial``, ``side_final``, ``switches`` (primitive switches), ``stiffness_switches`` and ``stiffness_switch_times_s`` ([time s, "low"|"high"] pairs).
* ``side_expected``: the side the hand was truly on when the last push let go of it (the side it
  started on without a push); ``side_correct``: ``side_final == side_expected``.
* ``perturbation_onset_s``: first contact of the pushing body; ``detection_latency_ms``: from each
  push's first contact to the controller's switch to low stiffness (the largest over the pushes; 0
  for a push that finds the arm still compliant from an earlier one).
* ``regenerations``, ``regen_period_ms_median`` (between consecutive regenerations in one
  compliant spell), ``regen_us_median`` (one MPG query plus side choice) and
  ``regen_rate_max_hz`` (how fast it could go: 1 / that cost).
* ``max_external_torque_Nm`` (observer), ``max_contact_force_N`` (on the pushing body, from contact points).
* ``final_position_error_mm``: horizontal distance of the palm centre from the object's true
  vertical axis at the end of the reach (with the object held, measured at the end of the run in
  the hand frame, which the grasp preserves; otherwise from the palm position at the end of the
  reach to the object where it rests).
* ``control_step_us_median``: CPU time of one control step of the reaching arm (observer, stiffness
  switch, DMP step, computed torque; the thread's CPU clock, so other processes on the machine do not
  inflate it); ``control_step_wall_us_median`` the same in wall time.
* ``control_realtime_factor``: simulated time over the process's CPU time per physics step
  (both arms' controllers, scripted events, ``stepSimulation``; perception ticks excluded by the
  median); ``control_realtime_factor_wall`` the same over wall time.

The benchmark runs randomised episodes of ``worlds/reach_perturbed.toml`` (push onset, direction and
size, object position, every fourth with the object slid while the arm is on its way) without
recording, and reports success, side correctness, latencies, costs and the real-time factor.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import py_trees
from py_trees.common import Access

BLACKBOARD_RECORD = "/reach/record"


def _record():
    client = py_trees.blackboard.Client(name="reach figures")
    client.register_key(BLACKBOARD_RECORD, access=Access.READ)
    return client.get(BLACKBOARD_RECORD) if client.exists(BLACKBOARD_RECORD) else None


def reach_figures(world, truth) -> dict[str, Any]:
    from app.sim.perturbation import perturbation_figures
    from behaviours.ports import ArmSide

    events = list(getattr(truth, "events", []))
    pert = perturbation_figures(events)
    record = _record()
    figures: dict[str, Any] = {
        "grasped": False, "hold_check": False, "side_initial": None, "side_final": None, "side_expected": None, "side_correct": False,
        "switches": 0, "stiffness_switches": 0, "perturbation_onset_s": pert["push_onsets_s"][0] if pert["push_onsets_s"] else None,
        "detection_latency_ms": None, "detection_latencies_ms": [], "regenerations": 0, "regen_period_ms_median": None,
        "regen_us_median": None, "regen_rate_max_hz": None, "max_external_torque_Nm": 0.0,
        "max_contact_force_N": pert["max_contact_force_N"], "final_position_error_mm": None, "control_step_us_median": None,
        "attempts": 0, "requeries": 0, "pushes": pert["pushes"], "object_motions": pert["object_motions"],
        "physics_step_us_median": pert["physics_step_us_median"],
        "physics_step_wall_us_median": pert["physics_step_wall_us_median"],
        "control_realtime_factor": None if not pert["physics_step_us_median"] else
        round(1e6 / (pert["physics_step_us_median"] * world.params.control.control_hz), 3),
        "control_realtime_factor_wall": None if not pert["physics_step_wall_us_median"] else
        round(1e6 / (pert["physics_step_wall_us_median"] * world.params.control.control_hz), 3),
        "control_step_wall_us_median": None,
    }
    if record is None or not record.logs:
        return figures
    logs = record.logs
    sides = [s for log in logs for s in log.sides]
    switches = [s for log in logs for s in log.switch_times_s]
    regens = [t for log in logs for t in log.regen_times_s]
    steps = [u for log in logs for u in log.step_cpu_us]
    steps_wall = [u for log in logs for u in log.step_us]
    plans = [u for log in logs for u in log.plan_us]
    figures.update(
        hold_check=bool(record.grasped), attempts=record.attempts, reach_starts_s=[round(t, 3) for t in record.reach_starts_s], side_initial=sides[0][1], side_final=sides[-1][1],
        switches=int(sum(max(0, len(log.sides) - 1) for log in logs)), stiffness_switches=len(switches),
        stiffness_switch_times_s=[[round(t, 4), mode] for t, mode in switches],
        regenerations=len(regens), requeries=int(sum(log.requeries for log in logs)),
        max_external_torque_Nm=round(max(log.max_external_torque_nm for log in logs), 3),
    )
    period = world.params.reach.regen_period_s
    gaps = np.diff(regens) if len(regens) > 1 else np.array([])
    gaps = gaps[gaps < 1.5 * period]
    if len(gaps):
        figures["regen_period_ms_median"] = round(1e3 * float(np.median(gaps)), 3)
    if plans:
        figures["regen_us_median"] = round(float(np.median(plans)), 2)
        figures["regen_rate_max_hz"] = round(1e6 / float(np.median(plans)), 1)
    if steps:
        figures["control_step_us_median"] = round(float(np.median(steps)), 2)
        figures["control_step_wall_us_median"] = round(float(np.median(steps_wall)), 2)
    lows = [t for t, mode in switches if mode == "low"]
    latencies = []
    for onset in pert["push_onsets_s"]:
        before = [mode for t, mode in switches if t < onset - 1e-9]
        if before and before[-1] == "low":  # still compliant from an earlier push: nothing to detect
            latencies.append(0.0)
            continue
        after = [t for t in lows if t >= onset - 1e-9]
        latencies.append(round(1e3 * (after[0] - onset), 3) if after else None)
    figures["detection_latencies_ms"] = latencies
    if latencies:
        figures["detection_latency_ms"] = None if None in latencies else max(latencies)
    # Ground truth: the side the hand was on when the last push let go, the hold, the final error.
    objects = list(truth.object_poses().items()) if hasattr(truth, "object_poses") else []
    name, pose = objects[0] if objects else (None, None)
    pushes = [e for e in events if e.kind == "push" and e.log.link_at_last_contact is not None]
    arm_side = ArmSide(world.params.reach.arm)
    if pushes and name is not None:
        # Where the hand truly was (against the object) when the arm stiffened again after the last push:
        # the side the newest primitive had to be for (the arm coasts on after the person lets go).
        last = max(pushes, key=lambda e: e.log.last_contact_s)
        stiff = [t for t, mode in switches if mode == "high" and t >= last.log.last_contact_s]
        when = stiff[0] if stiff else last.log.last_contact_s
        sample = min(last.log.trace, key=lambda row: abs(row[0] - when)) if last.log.trace else None
        hand_y = float(sample[1][1] if sample else last.log.link_at_last_contact[1])
        object_y = float(sample[2][name][1] if sample else last.log.objects_at_last_contact[name][1])
        margin = world.params.reach.side_margin_m
        figures["side_expected"] = ("left" if hand_y > object_y else "right") if abs(hand_y - object_y) > margin else sides[-1][1]
        figures["side_expected_at_s"] = round(when, 3)
    elif name is not None:
        figures["side_expected"] = sides[0][1]
    figures["side_correct"] = figures["side_expected"] == figures["side_final"]
    if name is not None:
        obj = next(o for o in world.objects if o.name == name)
        rest_z = world.table.height + obj.height / 2.0
        arms = getattr(truth, "_arms", {})
        palm = arms[arm_side].hand2base() if arm_side in arms else None
        lifted = pose.position[2] > rest_z + 0.02
        near = palm is not None and np.linalg.norm(pose.position - palm[:3, 3]) < 0.08 + obj.height / 2
        figures["grasped"] = bool(lifted and near)
        if figures["grasped"] and palm is not None:
            local = palm[:3, :3].T @ (pose.position - palm[:3, 3])
            figures["final_position_error_mm"] = round(1e3 * float(np.hypot(local[0], local[1])), 2)
        elif record.grasp_hand_position is not None:
            figures["final_position_error_mm"] = round(1e3 * float(np.linalg.norm(record.grasp_hand_position[:2] - pose.position[:2])), 2)
    return figures


# ----------------------------------------------------------------------------- the benchmark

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
    import tomllib

    from app.coach_grasp import ensure_grasp_library
    from app.runner import run_world

    import os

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
    from app.storage import write_json_atomic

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
    """A small TOML writer for the episode worlds (tables, arrays of tables, scalars and arrays)."""
    lines: list[str] = []

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    def table(prefix: str, d: dict[str, Any]) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))}
        if prefix and scalars:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {value(v)}")
        for k, v in d.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                table(name, v)
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for item in v:
                    lines.append(f"[[{name}]]")
                    for kk, vv in item.items():
                        if isinstance(vv, dict):
                            continue
                        lines.append(f"{kk} = {value(vv)}")
                    for kk, vv in item.items():
                        if isinstance(vv, dict):
                            lines.append(f"[{name}.{kk}]")
                            for k3, v3 in vv.items():
                                lines.append(f"{k3} = {value(v3)}")
    table("", doc)
    return "\n".join(lines) + "\n"
