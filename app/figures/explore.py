"""Figures of an ``explore`` run for its summary: the pushes (and bring-backs), the arms, the features, the histograms,
the tip-overs, the recoveries.

``object`` names the true object nearest the learned object's final position (ground truth enters
only here, never a decision).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.figures.blackboard import read_blackboard
from app.figures.surface import distance_to_surface
from behaviours import explore
from behaviours.recognize import RESULTS


def _rounded(values: Any) -> list[float] | None:
    return None if values is None else [round(float(v), 5) for v in np.asarray(values).ravel()]


def explore_figures(world: Any, truth: Any) -> dict[str, Any]:
    model = read_blackboard(explore.MODEL)
    history = read_blackboard(explore.HISTORY) or []
    recoveries = read_blackboard(explore.RECOVERIES) or []
    figures: dict[str, Any] = {
        "object": None,
        "object_position_m": None,
        "pushes": int(model.pushes) if model is not None else 0,
        "push_attempts": len(history),
        "arms": [r.arm for r in history],
        "kinds": [r.kind for r in history],  # "push" or "bring back"
        "arm_reasons": [r.reason for r in history],
        "moved": [bool(r.moved) for r in history],
        "object_xy_before_push_m": [[round(v, 4) for v in r.object_xy] for r in history],
        "motion_cm": [round(100 * r.motion_m, 2) for r in history],
        # where the arm choice expected each push to leave the centre, and where it was measured (verified pushes)
        "predicted_end_m": [None if r.predicted_end is None else [round(v, 4) for v in r.predicted_end] for r in history],
        "measured_end_m": [None if r.measured_end is None else [round(v, 4) for v in r.measured_end] for r in history],
        "rotation_deg": [round(r.rotation_deg, 2) for r in history],
        "match_angle_deg": [round(r.match_angle_deg, 1) for r in history],  # the keypoint angle that verified the push
        "guided_matches": [int(r.guided) for r in history],
        "confirmed_features": [int(r.confirmed) for r in history],
        "candidates": [int(r.candidates) for r in history],
        "excluded": [int(r.excluded) for r in history],
        "object_height_m": [None if r.height_m is None else round(float(r.height_m), 4) for r in history],
        "tilt_deg": [round(r.tilt_deg, 2) for r in history],  # the motion's turn about a horizontal axis
        "tipped_over": any(bool(r.tipped) for r in history),
        "tip_overs": [r.tipped for r in history if r.tipped],
        "histograms": [
            None if r.snapshot is None else {
                "accumulated_descriptors": int(len(r.snapshot.accumulated_descriptors)),
                "visible_descriptors": int(len(r.snapshot.visible_descriptors)),
                "accumulated_words": None if r.snapshot.accumulated is None else int(np.count_nonzero(r.snapshot.accumulated)),
                "visible_words": None if r.snapshot.visible is None else int(np.count_nonzero(r.snapshot.visible)),
                "color_bins": None if r.snapshot.color is None else int(np.count_nonzero(r.snapshot.color)),
            }
            for r in history
        ],
        "recoveries": list(recoveries),
    }
    if model is not None and model.features:
        position = explore.object_position(model)
        figures["object_position_m"] = _rounded(position)
        poses = {name: pose.matrix for name, pose in truth.object_poses().items()}
        if poses:
            nearest = min(poses, key=lambda n: float(np.linalg.norm(poses[n][:2, 3] - position[:2])))
            figures["object"] = nearest
            figures["object_error_mm"] = round(1e3 * float(np.linalg.norm(poses[nearest][:2, 3] - position[:2])), 1)
            # share of the confirmed features that lie on that object (within 1.5 cm of its box/cylinder)
            objects = {o.name: o for o in world.objects}
            confirmed = np.array([f.position for f in model.confirmed]).reshape(-1, 3)
            if len(confirmed):
                on = [distance_to_surface(p[None], poses[nearest], objects[nearest]) < 0.015 for p in confirmed]
                figures["confirmed_on_object_frac"] = round(float(np.mean(on)), 3)
    return figures



def recognize_figures(world: Any, truth: Any) -> dict[str, Any]:
    """``recognize``: the exploration's figures plus the identity and confidence after each stage."""
    figures = explore_figures(world, truth)
    steps = read_blackboard(RESULTS) or []
    figures["recognitions"] = [
        {"pushes": s.pushes, "label": s.recognition.label, "confidence": round(float(s.recognition.confidence), 3),
         "distance": round(float(s.recognition.distance), 4), "neighbours": list(s.recognition.neighbours), "features": s.features}
        for s in steps
    ]
    figures["identity"] = steps[-1].recognition.label if steps else None
    figures["confidence"] = round(float(steps[-1].recognition.confidence), 3) if steps else None
    return figures
