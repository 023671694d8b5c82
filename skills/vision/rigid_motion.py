"""Rigid motion of a pushed object from matched 3-D features: Horn's absolute orientation inside RANSAC.

A point at ``x_o`` before the push is at ``x_n = R x_o + t`` after it (second attached paper, §IV).
Three pairs determine (R, t) in closed form [Horn 1987, unit quaternions]; RANSAC keeps the motion
most pairs agree with, and the motion counts as real when ``w_t ||t|| + w_r phi`` exceeds a
threshold, ``phi`` being the rotation angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from skills.check import check_points
from skills.config import ParamGroup
from skills.transforms import rotation_angle


class RigidMotionParams(ParamGroup):
    """Verifying a push: RANSAC over Horn's absolute orientation from three feature pairs (second paper, §IV).

    The paper gives no numbers; the tolerance is a few times the stereo error at arm's length and
    the threshold a motion no stereo noise produces.
    """

    iterations: int = Field(300, ge=1, description="RANSAC samples of three pairs.")
    inlier_tolerance_m: float = Field(0.01, gt=0, description="Largest distance of a moved feature from its prediction, m.")
    min_inliers: int = Field(4, ge=3, description="Pairs that must agree on a motion.")
    translation_weight: float = Field(1.0, ge=0, description="Weight of |t| in the motion measure (dimensionless).")
    rotation_weight_m_per_rad: float = Field(
        0.05, ge=0, description="Weight of the rotation angle in the motion measure, m per rad."
    )
    motion_threshold_m: float = Field(
        0.012, gt=0, description="The hypothesis moved when w_t |t| + w_r phi exceeds this, m."
    )


_REFITS = 5  # least-squares refits on the growing inlier set; two or three suffice in practice


@dataclass(frozen=True)
class RigidMotion:
    """A rigid motion ``x_n = rotation @ x_o + translation`` and the pairs that agree with it.

    Attributes
    ----------
    rotation : ndarray, shape (3, 3)
    translation : ndarray, shape (3,)
        m.
    inliers : ndarray, shape (n,), bool
        Pairs within the inlier tolerance of the motion.
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    inliers: NDArray[np.bool_]

    @property
    def angle_rad(self) -> float:
        """Rotation angle phi, rad, in [0, pi] (scipy's rotation log: exact also near pi)."""
        return rotation_angle(self.rotation)

    def magnitude(self, params: RigidMotionParams) -> float:
        """``w_t ||t|| + w_r phi`` in metres-equivalent."""
        return params.translation_weight * float(np.linalg.norm(self.translation)) + params.rotation_weight_m_per_rad * self.angle_rad

    def moved(self, params: RigidMotionParams) -> bool:
        """Whether the motion is large enough to count as the object having moved."""
        return self.magnitude(params) > params.motion_threshold_m

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Move points (n, 3)."""
        return np.asarray(points, dtype=float).reshape(-1, 3) @ self.rotation.T + self.translation


def _horn_batch(old: NDArray[np.float64], new: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Closed-form absolute orientation for a batch of point sets.

    Parameters
    ----------
    old, new : ndarray, shape (b, m, 3)
        Corresponding points of b problems.

    Returns
    -------
    rotations : ndarray, shape (b, 3, 3)
    translations : ndarray, shape (b, 3)
    """
    c_old = old.mean(axis=1, keepdims=True)
    c_new = new.mean(axis=1, keepdims=True)
    s = np.einsum("bmi,bmj->bij", old - c_old, new - c_new)  # S_ij = sum x_o,i x_n,j
    sxx, sxy, sxz = s[:, 0, 0], s[:, 0, 1], s[:, 0, 2]
    syx, syy, syz = s[:, 1, 0], s[:, 1, 1], s[:, 1, 2]
    szx, szy, szz = s[:, 2, 0], s[:, 2, 1], s[:, 2, 2]
    n = np.empty((len(s), 4, 4))
    n[:, 0] = np.stack([sxx + syy + szz, syz - szy, szx - sxz, sxy - syx], axis=1)
    n[:, 1] = np.stack([syz - szy, sxx - syy - szz, sxy + syx, szx + sxz], axis=1)
    n[:, 2] = np.stack([szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy], axis=1)
    n[:, 3] = np.stack([sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz], axis=1)
    _, vectors = np.linalg.eigh(n)
    w, x, y, z = np.moveaxis(vectors[:, :, -1], 1, 0)  # eigenvector of the largest eigenvalue
    rotations = np.empty((len(s), 3, 3))
    rotations[:, 0] = np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1)
    rotations[:, 1] = np.stack([2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)], axis=1)
    rotations[:, 2] = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], axis=1)
    translations = c_new[:, 0] - np.einsum("bij,bj->bi", rotations, c_old[:, 0])
    return rotations, translations


def absolute_orientation(old: ArrayLike, new: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least-squares (R, t) with ``new ≈ R old + t`` for point sets (n, 3), n >= 3 [Horn 1987]."""
    old = check_points(old, "old")
    new = check_points(new, "new")
    if old.shape != new.shape or len(old) < 3:
        raise ValueError(f"old and new: expected equal shapes (n, 3) with n >= 3, got {old.shape} and {new.shape}")
    rotations, translations = _horn_batch(old[None], new[None])
    return rotations[0], translations[0]


def estimate_rigid_motion(
    old: ArrayLike, new: ArrayLike, params: RigidMotionParams, rng: np.random.Generator
) -> RigidMotion | None:
    """RANSAC over minimal three-pair samples, then least-squares refits on the inliers until they settle.

    Parameters
    ----------
    old, new : array_like, shape (n, 3)
        Matched 3-D feature positions before and after the push, base frame, m.
    params : RigidMotionParams
        ``iterations``, ``inlier_tolerance_m``, ``min_inliers``.
    rng : numpy.random.Generator
        Source of the samples (seeded by the caller, for determinism).

    Returns
    -------
    RigidMotion or None
        None when fewer than ``min_inliers`` pairs agree on any motion.
    """
    old = check_points(old, "old")
    new = check_points(new, "new")
    if old.shape != new.shape:
        raise ValueError(f"old and new: expected equal shapes (n, 3), got {old.shape} and {new.shape}")
    n = len(old)
    if n < max(3, params.min_inliers):
        return None
    samples = np.array([rng.choice(n, 3, replace=False) for _ in range(params.iterations)])
    rotations, translations = _horn_batch(old[samples], new[samples])
    predicted = np.einsum("bij,nj->bni", rotations, old) + translations[:, None, :]
    residual = np.linalg.norm(predicted - new[None], axis=2)
    counts = (residual < params.inlier_tolerance_m).sum(axis=1)
    best = int(np.argmax(counts))
    inliers = residual[best] < params.inlier_tolerance_m
    if inliers.sum() < params.min_inliers:
        return None
    # A minimal sample's inliers are a subset; refit on them and re-collect until they settle.
    for _ in range(_REFITS):
        rotation, translation = _horn_batch(old[inliers][None], new[inliers][None])
        rotation, translation = rotation[0], translation[0]
        refreshed = np.linalg.norm(old @ rotation.T + translation - new, axis=1) < params.inlier_tolerance_m
        if np.array_equal(refreshed, inliers) or refreshed.sum() < params.min_inliers:
            break
        inliers = refreshed
    return RigidMotion(rotation, translation, inliers)
