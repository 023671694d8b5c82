"""Figures of a ``look`` run: which object was fixated and how well stereo located it."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.figures.blackboard import read_blackboard
from app.figures.surface import ObjectTruth, distance_to_surface
from app.world import World
from behaviours import gaze


def look_figures(world: World, truth: ObjectTruth) -> dict[str, Any]:
    """``look``: which object was fixated, whether it is the one nearest the table centre, how well it was located."""
    position = read_blackboard(gaze.POSITION)
    error_deg = read_blackboard(gaze.GAZE_ERROR)
    poses = {name: pose.matrix for name, pose in truth.object_poses().items()}
    objects = {obj.name: obj for obj in world.objects}
    centre = np.array(world.table.position)
    nearest_to_centre = min(poses, key=lambda n: np.linalg.norm(poses[n][:2, 3] - centre)) if poses else None
    figures: dict[str, Any] = {
        "gaze_error_deg": None if error_deg is None else round(float(error_deg), 3),
        "estimated_position_m": None if position is None else [round(float(v), 4) for v in position],
        "nearest_object": nearest_to_centre,
        "fixated_object": None,
        "fixated_nearest": False,
        "surface_error_mm": None,
        "centre_offset_mm": None,
    }
    if position is None or not poses:
        return figures
    fixated = min(poses, key=lambda n: distance_to_surface(position[None], poses[n], objects[n]))
    figures.update(
        fixated_object=fixated,
        fixated_nearest=fixated == nearest_to_centre,
        surface_error_mm=round(1e3 * distance_to_surface(position[None], poses[fixated], objects[fixated]), 2),
        centre_offset_mm=round(1e3 * float(np.linalg.norm(position - poses[fixated][:3, 3])), 2),
    )
    return figures
