"""Figure-ground segmentation without object models, and 3-D sightings of the segments.

Objects carry visual texture (the seed's first assumption: "the object has a (partly) smooth surface
that contains some distinctive visual features"); the table and the floor are plain. A pixel is
textured when the local standard deviation of the smoothed grey image exceeds a threshold; closed,
filled connected components of textured pixels are the candidate objects ("blobs"). Stereo matches
inside a blob locate it in 3-D.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from skills.params import SegmentationParams
from skills.vision.camera import StereoCalibration
from skills.vision.stereo import StereoMatches, to_gray

_MIN_POINTS_PER_SIGHTING = 3  # a median of fewer stereo points is one mismatch away from nonsense


@dataclass(frozen=True)
class Blob:
    """One connected textured region of an image.

    Attributes
    ----------
    mask : ndarray, shape (h, w), bool
    bbox : tuple of int
        ``(u_min, v_min, u_max, v_max)``, inclusive, px.
    area_px : int
    centroid_uv : ndarray, shape (2,)
    """

    mask: NDArray[np.bool_]
    bbox: tuple[int, int, int, int]
    area_px: int
    centroid_uv: NDArray[np.float64]


@dataclass(frozen=True)
class Sighting:
    """A blob of the left image located in 3-D by the stereo matches that fall inside it.

    Attributes
    ----------
    blob : Blob
    points_base : ndarray, shape (n, 3)
        Triangulated points of the blob in the base frame, m.
    position_base : ndarray, shape (3,)
        Component-wise median of ``points_base``: the visible surface's centre, m.
    centroid_base : ndarray, shape (3,)
        Where the viewing ray of the blob's image centroid meets the plane fitted to the blob's
        points (the centre of the visible surface), base frame, m.
    """

    blob: Blob
    points_base: NDArray[np.float64]
    position_base: NDArray[np.float64]
    centroid_base: NDArray[np.float64]


def texture_mask(rgb: NDArray[np.uint8], params: SegmentationParams) -> NDArray[np.bool_]:
    """Pixels (h, w) whose local grey-level standard deviation exceeds the threshold."""
    gray = to_gray(rgb).astype(np.float32)
    if params.blur_sigma_px > 0:
        gray = cv2.GaussianBlur(gray, (0, 0), params.blur_sigma_px)
    window = (params.window_px, params.window_px)
    mean = cv2.blur(gray, window)
    mean_sq = cv2.blur(gray * gray, window)
    std = np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))
    return std > params.texture_std_threshold


def textured_blobs(rgb: NDArray[np.uint8], params: SegmentationParams) -> list[Blob]:
    """Candidate objects of one image, largest first.

    Parameters
    ----------
    rgb : ndarray, shape (h, w, 3), uint8
    params : SegmentationParams

    Returns
    -------
    list of Blob
        Components whose area lies between ``min_area_frac`` and ``max_area_frac`` of the image and
        that fill at least ``min_fill`` of their bounding box, with interior holes filled.
    """
    mask = texture_mask(rgb, params).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.close_px, params.close_px))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    image_area = mask.shape[0] * mask.shape[1]
    blobs = []
    for contour in contours:
        filled = np.zeros_like(mask)
        cv2.drawContours(filled, [contour], -1, 1, thickness=cv2.FILLED)
        area = int(filled.sum())
        if not params.min_area_frac * image_area <= area <= params.max_area_frac * image_area:
            continue
        u0, v0, width, height = cv2.boundingRect(contour)
        if area < params.min_fill * width * height:
            continue
        vs, us = np.nonzero(filled)
        blobs.append(
            Blob(filled.astype(bool), (u0, v0, u0 + width - 1, v0 + height - 1), area, np.array([us.mean(), vs.mean()]))
        )
    blobs.sort(key=lambda blob: (-blob.area_px, blob.bbox))
    return blobs


def locate_blobs(blobs: list[Blob], matches: StereoMatches, calibration: StereoCalibration) -> list[Sighting]:
    """Give each blob the stereo matches inside it; blobs with too few matches are dropped.

    Parameters
    ----------
    blobs : list of Blob
        Blobs of the left image.
    matches : StereoMatches
        Matches of the same stereo frame.
    calibration : StereoCalibration
        Calibration of that frame.
    """
    if len(matches) == 0:
        return []
    height, width = blobs[0].mask.shape if blobs else (0, 0)
    pixel = np.clip(np.round(matches.uv_left).astype(int), 0, [width - 1, height - 1]) if blobs else None
    sightings = []
    for blob in blobs:
        inside = blob.mask[pixel[:, 1], pixel[:, 0]]
        if inside.sum() < _MIN_POINTS_PER_SIGHTING:
            continue
        points = matches.points_base[inside]
        centroid_cam = _centroid_on_surface(blob.centroid_uv, matches.points_cam[inside], calibration)
        centroid_base = calibration.left2base[:3, :3] @ centroid_cam + calibration.left2base[:3, 3]
        sightings.append(Sighting(blob, points, np.median(points, axis=0), centroid_base))
    return sightings


def _centroid_on_surface(
    centroid_uv: NDArray[np.float64], points_cam: NDArray[np.float64], calibration: StereoCalibration
) -> NDArray[np.float64]:
    """Where the centroid's viewing ray meets the plane fitted to the blob's points (left camera frame).

    A slanted surface has different depths across the blob, so the median depth would put the
    centroid off the surface; when the fit is ill-conditioned (a line of points, a plane seen
    edge-on) the median depth is used instead.
    """
    ray = calibration.intrinsics.ray(centroid_uv)[0]
    median_depth = float(np.median(points_cam[:, 2]))
    fallback = ray * median_depth / ray[2]
    centre = points_cam.mean(axis=0)
    _, singular, vt = np.linalg.svd(points_cam - centre, full_matrices=False)
    if len(points_cam) < 3 or singular[1] < 1e-3 * max(singular[0], 1e-12):
        return fallback
    normal = vt[2]
    facing = float(normal @ ray)
    if abs(facing) < 0.2:  # within about 12 degrees of edge-on
        return fallback
    hit = ray * float(normal @ centre) / facing
    spread = float(np.max(np.linalg.norm(points_cam - centre, axis=1)))
    return hit if np.linalg.norm(hit - centre) <= 2.0 * spread else fallback


def angle_to_axis_deg(point_base: NDArray[np.float64], cam2base: NDArray[np.float64]) -> tuple[float, float, float]:
    """Angles of a point seen from a camera: (total, horizontal, vertical), degrees.

    Horizontal is positive to the camera's right (+x), vertical positive downwards (+y), total is
    the angle between the viewing ray and the optical axis.
    """
    rotation, origin = cam2base[:3, :3], cam2base[:3, 3]
    p = rotation.T @ (np.asarray(point_base, dtype=float) - origin)
    total = np.degrees(np.arctan2(np.hypot(p[0], p[1]), p[2]))
    return float(total), float(np.degrees(np.arctan2(p[0], p[2]))), float(np.degrees(np.arctan2(p[1], p[2])))
