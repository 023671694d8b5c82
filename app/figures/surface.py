"""Ground truth as the figures see it: object poses, and the distance of a point from an object's surface."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from skills.transforms import invert_transform, transform_points


class ObjectPose(Protocol):
    matrix: NDArray[np.float64]  # obj2base, (4, 4)


class ObjectTruth(Protocol):
    def object_poses(self) -> dict[str, ObjectPose]:
        """True object poses by name."""
        ...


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
