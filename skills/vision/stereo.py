"""Stereo points: Harris interest points, SIFT descriptors, matching along rectified epipolar lines.

In a rectified pair a point seen at row ``v`` in the left image lies on the same row of the right
image, ``d = u_left - u_right > 0`` pixels to the left. Matching therefore compares a left point
only with right points within ``row_tolerance_px`` of its row and within the disparity range, keeps
the best if it passes Lowe's ratio test and is the mutual best, then refines the disparity to a
fraction of a pixel by a 1-D normalised cross-correlation along the row.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field
from scipy.spatial import cKDTree

from skills.config import ParamGroup
from skills.transforms import transform_points
from skills.vision.camera import StereoCalibration


class StereoMatchParams(ParamGroup):
    """Harris interest points with SIFT descriptors, matched along rectified epipolar lines."""

    max_corners: int = Field(600, ge=1, description="Harris points kept per image.")
    quality_level: float = Field(
        0.005, gt=0, lt=1, description="Harris response kept, relative to the strongest."
    )
    min_distance_px: float = Field(4.0, ge=0, description="Minimum spacing of Harris points, px.")
    block_size_px: int = Field(5, ge=3, description="Harris neighbourhood, px.")
    harris_k: float = Field(0.04, gt=0, lt=0.25, description="Harris detector free parameter k.")
    sift_size_px: float = Field(12.0, gt=0, description="Support diameter of the SIFT descriptor, px.")
    row_tolerance_px: float = Field(
        1.0, ge=0, description="Largest row difference of a match in a rectified pair, px."
    )
    ratio: float = Field(0.8, gt=0, le=1, description="Lowe's ratio test on descriptor distances.")
    min_disparity_px: float = Field(1.0, ge=0, description="Smallest disparity accepted, px.")
    max_disparity_px: float = Field(200.0, gt=0, description="Largest disparity accepted, px.")
    min_depth_m: float = Field(0.2, gt=0, description="Nearest triangulated point kept, m.")
    max_depth_m: float = Field(3.0, gt=0, description="Farthest triangulated point kept, m.")
    support_radius_px: float = Field(
        30.0, gt=0, description="Image radius within which a match looks for supporting neighbours, px."
    )
    support_disparity_px: float = Field(
        2.0, gt=0, description="Largest disparity difference of a supporting neighbour, px."
    )
    support_neighbours: int = Field(
        1, ge=0, description="Supporting neighbours a match needs to be kept (0 keeps all)."
    )
    refine_half_window_px: int = Field(
        4, ge=1, description="Half side of the square patch that refines a disparity by correlation, px (4: 9x9)."
    )
    refine_search_px: int = Field(
        2, ge=1, description="Whole-pixel shifts either side of the descriptor match searched by correlation, px."
    )
    refine_iterations: int = Field(
        0, ge=0,
        description="Gauss-Newton (1-D Lucas-Kanade) steps after the correlation peak fit (0: peak fit only); on "
        "rendered 640x480 scenes 3 steps cut the 90th-percentile depth error at 0.6 m from about 7.7 to 4.2 mm.",
    )
    min_ncc: float = Field(
        -1.0, ge=-1, le=1,
        description="Smallest normalised cross-correlation of a refined match; windows across an occluding edge "
        "correlate poorly (-1 keeps all).",
    )
    parallel_cameras: bool = Field(
        True,
        description="Detect and describe the right image's points on a second thread while the left's are computed "
        "(OpenCV releases the interpreter lock, so the two run on two cores); the same points either way.",
    )



@dataclass(frozen=True)
class StereoMatches:
    """Matched interest points of a rectified pair and their 3-D positions.

    Attributes
    ----------
    uv_left, uv_right : ndarray, shape (n, 2)
        Sub-pixel image positions in the left and right images.
    descriptors : ndarray, shape (n, 128), float32
        SIFT descriptors computed in the left image.
    points_cam : ndarray, shape (n, 3)
        Triangulated points in the left camera frame, m.
    points_base : ndarray, shape (n, 3)
        The same points in the robot base frame, m.
    """

    uv_left: NDArray[np.float64]
    uv_right: NDArray[np.float64]
    descriptors: NDArray[np.float32]
    points_cam: NDArray[np.float64]
    points_base: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.uv_left)

    def subset(self, keep: NDArray[np.bool_] | NDArray[np.intp]) -> "StereoMatches":
        return StereoMatches(
            self.uv_left[keep], self.uv_right[keep], self.descriptors[keep], self.points_cam[keep], self.points_base[keep]
        )


def to_gray(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Grey image (h, w) of an RGB (h, w, 3) or grey (h, w) uint8 image."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise ValueError(f"image: expected shape (h, w) or (h, w, 3), got {image.shape}")


def harris_points(
    gray: NDArray[np.uint8], params: StereoMatchParams, mask: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Harris interest points (n, 2) refined to sub-pixel accuracy, strongest first."""
    corners = cv2.goodFeaturesToTrack(
        gray,
        maxCorners=params.max_corners,
        qualityLevel=params.quality_level,
        minDistance=params.min_distance_px,
        mask=None if mask is None else mask.astype(np.uint8),
        blockSize=params.block_size_px,
        useHarrisDetector=True,
        k=params.harris_k,
    )
    if corners is None:
        return np.zeros((0, 2))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 20, 0.01)
    refined = cv2.cornerSubPix(gray, corners.astype(np.float32), (3, 3), (-1, -1), criteria)
    return refined.reshape(-1, 2).astype(float)


#: One SIFT extractor per thread (creating one costs more than describing a few hundred points; a thread never
#: shares its extractor, so the two cameras' threads of :func:`match_stereo` cannot disturb each other).
_SIFT = threading.local()
#: The thread describing the right image while the caller describes the left (``parallel_cameras``).
_CAMERA_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="stereo-right")


def sift_descriptors(
    gray: NDArray[np.uint8], uv: NDArray[np.float64], size_px: float
) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
    """SIFT descriptors (m, 128) at the points ``uv`` (n, 2); returns the m <= n points OpenCV kept."""
    sift = getattr(_SIFT, "extractor", None)
    if sift is None:
        sift = _SIFT.extractor = cv2.SIFT_create()
    if len(uv) == 0:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    keypoints = [cv2.KeyPoint(float(u), float(v), size_px) for u, v in uv]
    keypoints, descriptors = sift.compute(gray, keypoints)
    if descriptors is None or not keypoints:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    kept = np.array([kp.pt for kp in keypoints], dtype=float)
    return kept, descriptors.astype(np.float32)


def describe_points(
    gray: NDArray[np.uint8], params: StereoMatchParams, mask: NDArray[np.bool_] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
    """Harris points of ``gray`` (h, w) where ``mask`` (h, w) allows, with their SIFT descriptors: (m, 2), (m, 128)."""
    return sift_descriptors(gray, harris_points(gray, params, mask), params.sift_size_px)


def _epipolar_matches(
    uv_left: NDArray[np.float64],
    desc_left: NDArray[np.float32],
    uv_right: NDArray[np.float64],
    desc_right: NDArray[np.float32],
    params: StereoMatchParams,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Index pairs (left, right) of mutual-best, ratio-tested matches on the same rows."""
    if len(uv_left) == 0 or len(uv_right) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    row_gap = np.abs(uv_left[:, None, 1] - uv_right[None, :, 1])
    disparity = uv_left[:, None, 0] - uv_right[None, :, 0]
    allowed = (
        (row_gap <= params.row_tolerance_px + 0.5)  # +0.5: corners are localised to about half a pixel
        & (disparity >= params.min_disparity_px)
        & (disparity <= params.max_disparity_px)
    )
    distance = np.sqrt(
        np.maximum(
            (desc_left**2).sum(1)[:, None] + (desc_right**2).sum(1)[None, :] - 2.0 * desc_left @ desc_right.T, 0.0
        )
    )
    distance = np.where(allowed, distance, np.inf)
    order = np.argsort(distance, axis=1)
    best = order[:, 0]
    rows = np.arange(len(uv_left))
    best_distance = distance[rows, best]
    second_distance = distance[rows, order[:, 1]] if distance.shape[1] > 1 else np.full(len(rows), np.inf)
    passes_ratio = np.isfinite(best_distance) & (best_distance < params.ratio * second_distance)
    mutual = np.argmin(distance, axis=0)[best] == rows
    keep = passes_ratio & mutual
    return rows[keep], best[keep]


def _sample(image: NDArray[np.float32], u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float32]:
    """Bilinear samples of ``image`` at arrays of coordinates of equal shape (rows, cols)."""
    return cv2.remap(image, u.astype(np.float32), v.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _refine_disparity(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    uv_left: NDArray[np.float64],
    u_right: NDArray[np.float64],
    params: StereoMatchParams,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Right-image columns (n,) refined along the left point's row, and the final NCC score (n,).

    First a normalised cross-correlation over integer shifts within ``refine_search_px`` with a
    parabolic peak fit, then ``refine_iterations`` Gauss-Newton (1-D Lucas-Kanade) steps on the
    zero-mean patches, which removes the parabola's pull towards whole pixels.
    """
    n = len(uv_left)
    if n == 0:
        return u_right.astype(float), np.zeros(0)
    half = params.refine_half_window_px
    search = params.refine_search_px
    dv, du = np.mgrid[-half : half + 1, -half : half + 1]
    du, dv = du.ravel().astype(float), dv.ravel().astype(float)
    offsets = np.arange(-search, search + 1, dtype=float)
    template = _sample(left, uv_left[:, :1] + du, uv_left[:, 1:] + dv)  # (n, window)
    shifted_u = (u_right[:, None, None] + offsets[None, :, None] + du[None, None, :]).reshape(n * len(offsets), -1)
    shifted_v = np.repeat(uv_left[:, 1:] + dv, len(offsets), axis=0)
    patches = _sample(right, shifted_u, shifted_v).reshape(n, len(offsets), -1)
    template = template - template.mean(axis=1, keepdims=True)
    patches = patches - patches.mean(axis=2, keepdims=True)
    scores = np.einsum("nw,now->no", template, patches) / (
        np.linalg.norm(template, axis=1)[:, None] * np.linalg.norm(patches, axis=2) + 1e-9
    )
    k = np.argmax(scores, axis=1)
    rows = np.arange(n)
    interior = (k > 0) & (k < len(offsets) - 1)
    ki = np.clip(k, 1, len(offsets) - 2)
    s_minus, s_zero, s_plus = scores[rows, ki - 1], scores[rows, ki], scores[rows, ki + 1]
    denom = s_minus - 2 * s_zero + s_plus
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(interior & (denom < 0), 0.5 * (s_minus - s_plus) / denom, 0.0)
    u = u_right + offsets[k] + np.clip(shift, -0.5, 0.5)
    v_rows = uv_left[:, 1:] + dv
    score = scores[rows, k]
    for _ in range(params.refine_iterations):
        at = u[:, None] + du
        patch = _sample(right, at, v_rows)
        gradient = 0.5 * (_sample(right, at + 1.0, v_rows) - _sample(right, at - 1.0, v_rows))
        patch = patch - patch.mean(axis=1, keepdims=True)
        gradient = gradient - gradient.mean(axis=1, keepdims=True)
        step = ((template - patch) * gradient).sum(1) / ((gradient**2).sum(1) + 1e-9)
        u = u + np.clip(step, -0.5, 0.5)
    if params.refine_iterations:
        patch = _sample(right, u[:, None] + du, v_rows)
        patch = patch - patch.mean(axis=1, keepdims=True)
        score = (template * patch).sum(1) / (np.linalg.norm(template, axis=1) * np.linalg.norm(patch, axis=1) + 1e-9)
    return u, score


def _supported(
    uv_left: NDArray[np.float64], disparity: NDArray[np.float64], params: StereoMatchParams
) -> NDArray[np.bool_]:
    """True for matches with enough image neighbours of similar disparity (a mismatch stands alone)."""
    if params.support_neighbours == 0 or len(uv_left) == 0:
        return np.ones(len(uv_left), bool)
    tree = cKDTree(uv_left)
    neighbours = tree.query_ball_point(uv_left, params.support_radius_px)
    support = np.array(
        [np.count_nonzero(np.abs(disparity[idx] - disparity[i]) <= params.support_disparity_px) - 1 for i, idx in enumerate(neighbours)]
    )
    return support >= params.support_neighbours


def match_stereo(
    left_rgb: NDArray[np.uint8],
    right_rgb: NDArray[np.uint8],
    calibration: StereoCalibration,
    params: StereoMatchParams,
    mask_left: NDArray[np.bool_] | None = None,
) -> StereoMatches:
    """Detect, describe, match and triangulate interest points of a rectified stereo pair.

    Parameters
    ----------
    left_rgb, right_rgb : ndarray, shape (h, w, 3), uint8
        The two images.
    calibration : StereoCalibration
        The pair's calibration; the 3-D points are given in its left camera and base frames.
    params : StereoMatchParams
        Detector, matcher and outlier-rejection settings.
    mask_left : ndarray, shape (h, w), bool, optional
        Only detect left points where the mask is true.

    Returns
    -------
    StereoMatches
        Matches whose depth lies within the configured range and that have at least
        ``support_neighbours`` image neighbours within ``support_radius_px`` whose disparity differs by
        at most ``support_disparity_px`` (a mismatch stands alone).
    """
    gray_left, gray_right = to_gray(left_rgb), to_gray(right_rgb)
    if gray_left.shape != gray_right.shape:
        raise ValueError(f"left and right images differ in size: {gray_left.shape} and {gray_right.shape}")
    # Each camera's points are a function of its own image alone, so computing the right's on the pool's thread
    # gives the same arrays in the same order whatever the scheduling (and OpenCV runs one thread per call).
    right = _CAMERA_POOL.submit(describe_points, gray_right, params) if params.parallel_cameras else None
    uv_l, desc_l = describe_points(gray_left, params, mask_left)
    uv_r, desc_r = right.result() if right is not None else describe_points(gray_right, params)
    il, ir = _epipolar_matches(uv_l, desc_l, uv_r, desc_r, params)
    uv_left = uv_l[il]
    u_right, score = _refine_disparity(
        gray_left.astype(np.float32), gray_right.astype(np.float32), uv_left, uv_r[ir, 0], params
    )
    uv_right = np.column_stack((u_right, uv_left[:, 1]))
    points_cam = calibration.triangulate(uv_left, uv_right)
    depth = points_cam[:, 2]
    keep = np.isfinite(depth) & (depth >= params.min_depth_m) & (depth <= params.max_depth_m)
    keep &= score >= params.min_ncc
    keep &= _supported(uv_left, uv_left[:, 0] - uv_right[:, 0], params)
    points_cam = points_cam[keep]
    return StereoMatches(
        uv_left[keep],
        uv_right[keep],
        desc_l[il][keep],
        points_cam,
        transform_points(calibration.left2base, points_cam),
    )
