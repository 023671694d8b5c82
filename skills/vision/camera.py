"""Pinhole camera and rectified stereo-pair models.

Image coordinates follow the package notation: ``(u, v)`` in pixels, the centre of the top-left
pixel at (0, 0); camera frame x right, y down, z forward (OpenCV).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skills.check import check_transform
from skills.transforms import transform_points


@dataclass(frozen=True)
class PinholeIntrinsics:
    """Intrinsics of an undistorted pinhole camera.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_vertical_fov(cls, width: int, height: int, fovy_deg: float) -> "PinholeIntrinsics":
        """Square pixels, principal point at the image centre, vertical field of view ``fovy_deg``."""
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        if not 0.0 < fovy_deg < 180.0:
            raise ValueError(f"fovy_deg must lie in (0, 180), got {fovy_deg}")
        f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The (3, 3) camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points_cam: ArrayLike) -> NDArray[np.float64]:
        """Project points (n, 3) in the camera frame to pixels (n, 2)."""
        p = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        return np.column_stack((self.fx * p[:, 0] / p[:, 2] + self.cx, self.fy * p[:, 1] / p[:, 2] + self.cy))

    def ray(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Unit viewing directions (n, 3) in the camera frame of pixels (n, 2)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        d = np.column_stack(((uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy, np.ones(len(uv))))
        return d / np.linalg.norm(d, axis=1, keepdims=True)


@dataclass(frozen=True)
class StereoCalibration:
    """A rectified stereo pair: equal intrinsics, parallel optical axes, baseline along +x of the left camera.

    Attributes
    ----------
    intrinsics : PinholeIntrinsics
        Shared by both cameras.
    baseline_m : float
        Distance between the optical centres, m; the right camera sits at ``+baseline_m`` on the
        left camera's x axis.
    left2base : ndarray, shape (4, 4)
        Pose of the left camera in the robot base frame, from the robot's kinematics.
    """

    intrinsics: PinholeIntrinsics
    baseline_m: float
    left2base: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not self.baseline_m > 0:
            raise ValueError(f"baseline_m must be positive, got {self.baseline_m}")
        object.__setattr__(self, "left2base", check_transform(self.left2base, "left2base"))

    @property
    def cyclops2base(self) -> NDArray[np.float64]:
        """Pose of the virtual camera midway between the two, whose z axis is the head's optical axis."""
        mid = self.left2base.copy()
        mid[:3, 3] += mid[:3, 0] * self.baseline_m / 2.0
        return mid

    def triangulate(self, uv_left: ArrayLike, uv_right: ArrayLike) -> NDArray[np.float64]:
        """Points (n, 3) in the left camera frame from matched pixels (n, 2) of the rectified pair.

        The depth is ``z = fx * baseline / d`` with disparity ``d = u_left - u_right``; the row is
        the mean of both rows. Non-positive disparities give NaN rows.
        """
        left = np.asarray(uv_left, dtype=float).reshape(-1, 2)
        right = np.asarray(uv_right, dtype=float).reshape(-1, 2)
        if left.shape != right.shape:
            raise ValueError(f"uv_left and uv_right: expected equal shapes (n, 2), got {left.shape} and {right.shape}")
        k = self.intrinsics
        disparity = left[:, 0] - right[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(disparity > 0, k.fx * self.baseline_m / disparity, np.nan)
        v = 0.5 * (left[:, 1] + right[:, 1])
        return np.column_stack(((left[:, 0] - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z))

    def triangulate_base(self, uv_left: ArrayLike, uv_right: ArrayLike) -> NDArray[np.float64]:
        """As :meth:`triangulate`, in the robot base frame."""
        return transform_points(self.left2base, self.triangulate(uv_left, uv_right))
