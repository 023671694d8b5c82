"""Figures of a ``reach`` run: reach under perturbation, scored against ground truth after the run.

Figures (``reach_figures``, scored against ground truth after the run):

* ``grasped``: the object ends at least 2 cm above its resting height, within 8 cm of the palm
  (ground truth); ``hold_check`` is what the robot itself concluded (wrist load and hand height).
* ``side_initial``, ``side_final``, ``switches`` (primitive switches), ``stiffness_switches`` and ``stiffness_switch_times_s`` ([time s, "low"|"high"] pairs).
* ``side_expected``: the side the hand was truly on when the last push of the last attempt let go of
  it (the side that attempt started on without a push: a retry starts again from home);
  ``side_correct``: ``side_final == side_expected``.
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
* ``control_realtime_factor``: simulated time over the stepping thread's CPU time per physics step
  (both arms' controllers, scripted events, ``stepSimulation``; perception ticks excluded by the
  median); ``control_realtime_factor_wall`` the same over wall time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.figures.blackboard import read_blackboard
from app.sim.perturbation import perturbation_figures
from app.world import World
from behaviours import reach
from behaviours.ports import ArmSide


def reach_figures(world: World, truth: Any) -> dict[str, Any]:
    """Figures of a ``reach`` run (see the module docstring)."""
    events = list(getattr(truth, "events", []))
    pert = perturbation_figures(events)
    record = read_blackboard(reach.RECORD)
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
    # The side is scored for the last attempt, the one side_final comes from: a retry starts again from home, so a push
    # of an earlier attempt says nothing about the side its reach must take (it starts on the side the hand is on).
    attempt_start = record.reach_starts_s[-1] if record.reach_starts_s else -np.inf
    pushes = [e for e in events if e.kind == "push" and e.log.link_at_last_contact is not None
              and e.log.last_contact_s >= attempt_start - 1e-9]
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
        figures["side_expected"] = logs[-1].sides[0][1]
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
