"""Rigid transforms named by their frames (``cam2base``); rotations through ``scipy.spatial.transform.Rotation``.

Every function validates its inputs with :mod:`skills.check` (shape, finiteness, rigidity), so a
wrong argument fails where it enters, naming itself and the expected shape. Quaternions are
(x, y, z, w), scalar last, as PyBullet and Rerun take them. The rotation log (rotation vector, angle)
is scipy's, which stays exact near pi where ``arccos((trace - 1) / 2)`` loses half the digits.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from skills.check import check_array, check_points, check_quaternion, check_rotation, check_transform, check_vector

__all__ = [
    "check_points",
    "check_transform",
    "invert_transform",
    "matrix_from_quaternion_xyzw",
    "matrix_from_rotation_vector",
    "quaternion_xyzw_from_matrix",
    "rotation_angle",
    "rotation_vector_from_matrix",
    "transform_from",
    "transform_points",
]


def transform_from(rotation: ArrayLike, translation: ArrayLike) -> NDArray[np.float64]:
    """Build a (4, 4) transform from a (3, 3) proper rotation and a (3,) translation."""
    a2b = np.eye(4)
    a2b[:3, :3] = check_rotation(rotation, "rotation")
    a2b[:3, 3] = check_vector(translation, 3, "translation")
    return a2b


def invert_transform(a2b: ArrayLike) -> NDArray[np.float64]:
    """Return ``b2a`` (4, 4) for a rigid ``a2b`` (4, 4) without a general matrix inverse."""
    a2b = check_transform(a2b, "a2b")
    b2a = np.eye(4)
    b2a[:3, :3] = a2b[:3, :3].T
    b2a[:3, 3] = -a2b[:3, :3].T @ a2b[:3, 3]
    return b2a


def transform_points(a2b: ArrayLike, points_a: ArrayLike) -> NDArray[np.float64]:
    """Map points (n, 3), or one point (3,), given in frame a into frame b: (n, 3).

    NaN rows are allowed and stay NaN: triangulation marks points without a depth that way.
    """
    a2b = check_transform(a2b, "a2b")
    points = np.asarray(points_a, dtype=float)
    points = check_array(points, (3,) if points.ndim == 1 else ("n", 3), "points_a", finite=False).reshape(-1, 3)
    return points @ a2b[:3, :3].T + a2b[:3, 3]


def quaternion_xyzw_from_matrix(rotation: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (4,) (x, y, z, w) of a (3, 3) rotation matrix, with w >= 0."""
    return Rotation.from_matrix(check_rotation(rotation, "rotation")).as_quat(canonical=True)


def matrix_from_quaternion_xyzw(quaternion: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) rotation matrix of a quaternion (4,) (x, y, z, w); the quaternion need not be unit."""
    return Rotation.from_quat(check_quaternion(quaternion, "quaternion")).as_matrix()


def rotation_vector_from_matrix(rotation: ArrayLike) -> NDArray[np.float64]:
    """The rotation's log (3,): axis times angle in [0, pi], rad."""
    return Rotation.from_matrix(check_rotation(rotation, "rotation")).as_rotvec()


def matrix_from_rotation_vector(rotation_vector: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) rotation matrix of a rotation vector (3,) (axis times angle, rad)."""
    return Rotation.from_rotvec(check_vector(rotation_vector, 3, "rotation_vector")).as_matrix()


def rotation_angle(rotation: ArrayLike) -> float:
    """Angle of a (3, 3) rotation, rad, in [0, pi]."""
    return float(Rotation.from_matrix(check_rotation(rotation, "rotation")).magnitude())
