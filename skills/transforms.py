"""Rigid transforms named by their frames (``cam2base``) and validators that name the expected shape."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def check_points(points: ArrayLike, name: str = "points") -> NDArray[np.float64]:
    """Return ``points`` as a finite float array of shape (n, 3).

    Raises
    ------
    ValueError
        If the shape is not (n, 3) or a value is not finite.
    """
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (n, 3), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: contains NaN or infinity")
    return array


def check_transform(a2b: ArrayLike, name: str = "transform", tolerance: float = 1e-6) -> NDArray[np.float64]:
    """Return ``a2b`` as a (4, 4) rigid transform after checking it is one.

    Raises
    ------
    ValueError
        If the shape is not (4, 4), the last row is not (0, 0, 0, 1), a value is not finite or the
        rotation block is not orthonormal with determinant +1.
    """
    array = np.asarray(a2b, dtype=float)
    if array.shape != (4, 4):
        raise ValueError(f"{name}: expected shape (4, 4), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: contains NaN or infinity")
    if not np.allclose(array[3], (0.0, 0.0, 0.0, 1.0), atol=tolerance):
        raise ValueError(f"{name}: last row must be (0, 0, 0, 1)")
    rotation = array[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=tolerance) or np.linalg.det(rotation) < 0:
        raise ValueError(f"{name}: rotation block is not a proper rotation")
    return array


def transform_from(rotation: ArrayLike, translation: ArrayLike) -> NDArray[np.float64]:
    """Build a (4, 4) transform from a (3, 3) rotation and a (3,) translation."""
    a2b = np.eye(4)
    a2b[:3, :3] = np.asarray(rotation, dtype=float)
    a2b[:3, 3] = np.asarray(translation, dtype=float)
    return a2b


def invert_transform(a2b: ArrayLike) -> NDArray[np.float64]:
    """Return ``b2a`` for a rigid ``a2b`` without a general matrix inverse."""
    a2b = np.asarray(a2b, dtype=float)
    b2a = np.eye(4)
    b2a[:3, :3] = a2b[:3, :3].T
    b2a[:3, 3] = -a2b[:3, :3].T @ a2b[:3, 3]
    return b2a


def transform_points(a2b: ArrayLike, points_a: ArrayLike) -> NDArray[np.float64]:
    """Map points (n, 3) given in frame a into frame b."""
    a2b = np.asarray(a2b, dtype=float)
    points_a = np.asarray(points_a, dtype=float).reshape(-1, 3)
    return points_a @ a2b[:3, :3].T + a2b[:3, 3]


def quaternion_xyzw_from_matrix(rotation: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (x, y, z, w) of a (3, 3) rotation matrix, with w >= 0."""
    r = np.asarray(rotation, dtype=float)
    trace = np.trace(r)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def matrix_from_quaternion_xyzw(quaternion: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) rotation matrix of a quaternion (x, y, z, w); the quaternion need not be unit."""
    x, y, z, w = np.asarray(quaternion, dtype=float) / np.linalg.norm(quaternion)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
