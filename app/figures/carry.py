"""Figures of ``carry`` and ``guide`` runs.

The figures are scored on ground truth (:class:`app.sim.mobile.CarryTruth`): the partner's planar
force on the object (the interaction force a person would feel), how far the partner's hand is
pulled off its intended path, the object's tilt, drops (the mean and peak force also over the first
``EARLY_WALK_S`` of the walk, ``early_*``: the start-up, where experience of the partner helps most); the robot's roles come from the tree's
blackboard.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.figures.blackboard import read_blackboard
from app.world import World
from behaviours import carry


def carry_figures(world: World, truth: Any) -> dict[str, Any]:
    """Figures of a ``carry`` run (see the module docstring)."""
    record = truth.record
    lead_s = read_blackboard(carry.LEAD_S) or 0.0
    carry_s = read_blackboard(carry.CARRY_S) or 0.0
    switches = read_blackboard(carry.SWITCHES) or []
    role_switches = sum(1 for _, a, b, _ in switches if {a, b} == {"leader", "follower"})
    fallbacks = sum(1 for _, a, b, _ in switches if a == "leader" and b == "follower")
    walk = max(record.walk_steps, 1)
    duration = truth.partner_duration_s()
    return {
        "mode": world.carry.mode,
        "mean_force_N": round(record.force_sum / walk, 3),
        "peak_force_N": round(record.peak_force_n, 3),
        "early_mean_force_N": round(record.early_force_sum / max(record.early_steps, 1), 3),
        "early_peak_force_N": round(record.early_peak_force_n, 3),
        "tracking_error_m": round(record.tracking_sum / walk, 4),
        "max_tracking_error_m": round(record.max_tracking_m, 4),
        "max_tilt_deg": round(record.max_tilt_deg, 3),
        "dropped": record.dropped,
        "dropped_at_s": record.dropped_at_s,
        "lead_share": round(lead_s / carry_s, 4) if carry_s > 0 else 0.0,
        "role_switches": role_switches,
        "fallbacks": fallbacks,
        "roles": [list(s) for s in switches[:40]],
        "travel_m": round(float(read_blackboard(carry.TRAVEL) or 0.0), 3),
        "partner_walk_s": None if duration is None else round(duration, 3),
        "final_base_pose": [round(float(v), 4) for v in truth.base_pose()],
    }


def guide_figures(world: World, truth: Any) -> dict[str, Any]:
    """Figures of a ``guide`` run: how far the hands, the base, the waist and the arms moved under the coach's pushes.

    ``hands_from_start_in_base_m`` is how far the hands ended from their start *relative to the base*
    (what the arms and waist still hold); small against ``hand_travel_m`` when the base took the
    motion over, as the null-space pull back to the start posture intends.
    """
    pose = truth.base_pose()
    start, now = truth.start_palms(), truth.palms()
    hand_travel = float(np.mean([np.linalg.norm(now[side][:2] - start[side][:2]) for side in start]))
    base_travel = float(np.hypot(pose[0], pose[1]))
    return {
        "hand_travel_m": round(hand_travel, 4),
        "hand_lift_m": round(float(np.mean([now[side][2] - start[side][2] for side in start])), 4),
        "hands_from_start_in_base_m": round(truth.hands_from_start_in_base_m(), 4),
        "arm_joint_change_rad": round(truth.arm_joint_change_rad(), 4),
        "base_travel_m": round(base_travel, 4),
        "base_yaw_deg": round(float(np.degrees(pose[2])), 3),
        "waist_deg": round(float(np.degrees(truth._sim.robot.base.waist())), 3),
        "guided_s": round(float(read_blackboard(carry.GUIDE_S) or 0.0), 3),
        "pushes": len(truth.guide_pushes()),
    }
