"""Each task's own figures for the run summary, scored against ground truth by the evaluation interface.

Only this module and the recorder see ground truth; nothing here feeds back into a decision.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import py_trees
from numpy.typing import NDArray
from py_trees.common import Access

from app.world import World
from behaviours import gaze
from app.explore_figures import explore_figures, recognize_figures  # noqa: E402 (also installs the exploration's telemetry calls)
from skills.transforms import invert_transform, transform_points


class ObjectPose(Protocol):
    matrix: NDArray[np.float64]  # obj2base, (4, 4)


class ObjectTruth(Protocol):
    def object_poses(self) -> dict[str, ObjectPose]:
        """True object poses by name."""
        ...


def _blackboard_value(key: str) -> Any:
    client = py_trees.blackboard.Client(name="figures")
    client.register_key(key, access=Access.READ)
    return client.get(key) if client.exists(key) else None


def distance_to_surface(point_base: NDArray[np.float64], obj2base: NDArray[np.float64], obj: Any) -> float:
    """Unsigned distance, m, from a point to a box's or an upright cylinder's surface."""
    p = transform_points(invert_transform(obj2base), point_base)[0]
    if obj.shape == "box":
        half = np.asarray(obj.size) / 2.0
        q = np.abs(p) - half
        outside = np.linalg.norm(np.maximum(q, 0.0))
        inside = min(float(np.max(q)), 0.0)
        return float(abs(outside + inside))
    radial = np.hypot(p[0], p[1]) - obj.radius
    axial = abs(p[2]) - obj.height / 2.0
    outside = np.hypot(max(radial, 0.0), max(axial, 0.0))
    return float(abs(outside + min(max(radial, axial), 0.0)))


def look_figures(world: World, truth: ObjectTruth) -> dict[str, Any]:
    """``look``: which object was fixated, whether it is the one nearest the table centre, how well it was located."""
    position = _blackboard_value(gaze.POSITION)
    error_deg = _blackboard_value(gaze.GAZE_ERROR)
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


def task_figures(world: World, truth: ObjectTruth) -> dict[str, Any]:
    """The figures of the world's task."""
    if world.task.name == "reach":
        from app.bench_reach import reach_figures

        return reach_figures(world, truth)
    from app.bench_carry import carry_figures, guide_figures

    figures = {"look": look_figures, "carry": carry_figures, "guide": guide_figures, "explore": explore_figures,
               "recognize": recognize_figures}
    return figures[world.task.name](world, truth)
