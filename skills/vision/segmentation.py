"""Figure-ground segmentation without object models: textured regions and 3-D clusters of stereo points.

Objects carry visual texture (the seed's first assumption: "the object has a (partly) smooth surface
that contains some distinctive visual features"); the table and the floor are plain. Two tools:

* :func:`textured_blobs`: closed, filled connected components of pixels whose local grey-level
  standard deviation is high (candidate objects in one image).
* :func:`cluster_sightings`: stereo points grouped into objects where they hang together in 3-D
  through their image neighbours (an object boundary is a jump in depth); each group is a
  :class:`Sighting` with its 3-D position and image centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from skills.config import ParamGroup
from skills.transforms import transform_points
from skills.vision.camera import StereoCalibration
from skills.vision.regions import (RegionParams, detect_regions, in_front_of_texture, match_regions, region_points, search_regions,
                                   untextured)
from skills.vision.stereo import StereoMatches, StereoMatchParams, to_gray


class SegmentationParams(ParamGroup):
    """Figure-ground segmentation of textured objects in one image (no prior object model).

    Objects in the seed carry visual features; the table and floor are plain. A pixel belongs to a
    candidate object when the local standard deviation of the smoothed grey image is high.
    """

    blur_sigma_px: float = Field(1.0, ge=0, description="Gaussian pre-blur against pixel noise, px.")
    window_px: int = Field(7, ge=3, description="Side of the local-variance window, px (odd).")
    texture_std_threshold: float = Field(
        14.0, gt=0, description="Local grey-level standard deviation above which a pixel is textured."
    )
    close_px: int = Field(
        11, ge=1, description="Side of the closing kernel that fills an object between its texture edges, px."
    )
    open_px: int = Field(9, ge=1, description="Side of the opening kernel that removes thin edges (table, arm), px.")
    min_area_frac: float = Field(
        0.0015, gt=0, lt=1, description="Smallest blob kept, as a fraction of the image area."
    )
    max_area_frac: float = Field(
        0.5, gt=0, le=1, description="Largest blob kept, as a fraction of the image area."
    )
    min_fill: float = Field(
        0.35, gt=0, le=1, description="Smallest ratio of blob area to its bounding-box area."
    )

    depth_gap_m: float = Field(
        0.01, gt=0, description="3-D gap between image neighbours that separates two objects in one blob, m."
    )
    slant: float = Field(
        2.0, ge=0, description="Allowance for slanted surfaces: multiples of the neighbours' pixel offset at their depth."
    )
    link_radius_px: float = Field(
        25.0, gt=0, description="Stereo points this close in the image may be linked into one object, px."
    )
    max_link_m: float = Field(
        0.035, gt=0, description="Image neighbours farther apart than this in 3-D are never linked, m."
    )
    min_points: int = Field(4, ge=1, description="Stereo points an object sighting needs.")
    table_margin_m: float = Field(
        0.008, ge=0, description="Points closer than this to the table top are the table, m."
    )
    max_object_height_m: float = Field(0.4, gt=0, description="Points higher above the table top are not objects, m.")
    hand_clearance_m: float = Field(
        0.12, ge=0, description="Points this close to one of the robot's own hands are the hand, m."
    )
    regions: RegionParams = Field(
        RegionParams(), description="Region features (MSER) of objects without texture: edge points where point features are few."
    )

    @model_validator(mode="after")
    def _odd_window(self) -> "SegmentationParams":
        if self.window_px % 2 == 0:
            raise ValueError("window_px must be odd")
        if self.min_area_frac >= self.max_area_frac:
            raise ValueError("min_area_frac must be below max_area_frac")
        return self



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
    """One object candidate: stereo points that hang together in 3-D.

    Attributes
    ----------
    uv : ndarray, shape (n, 2)
        The points in the left image, px.
    points_base : ndarray, shape (n, 3)
        The points in the base frame, m.
    position_base : ndarray, shape (3,)
        Component-wise median of ``points_base``: the centre of the visible textured surface, m.
    centroid_uv : ndarray, shape (2,)
        Mean of ``uv``, px.
    centroid_base : ndarray, shape (3,)
        ``centroid_uv`` on its viewing ray at the median depth of the points, base frame, m: what
        a gaze centres.
    """

    uv: NDArray[np.float64]
    points_base: NDArray[np.float64]
    position_base: NDArray[np.float64]
    centroid_uv: NDArray[np.float64]
    centroid_base: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.uv)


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
    close = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.close_px, params.close_px))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, close)
    opening = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.open_px, params.open_px))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, opening)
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


def _clusters(
    uv: NDArray[np.float64], points_cam: NDArray[np.float64], fx: float, params: SegmentationParams
) -> list[NDArray[np.intp]]:
    """Index sets of points connected through image neighbours without a jump in 3-D.

    Points within ``link_radius_px`` of each other in the image are linked when their 3-D distance
    is below ``depth_gap_m`` plus ``slant`` times the distance their pixel offset spans at their
    depth, and never above ``max_link_m``: on one surface, even a slanted one, neighbours in the
    image are neighbours in space; across an object boundary they are not.
    """
    n = len(uv)
    pairs = cKDTree(uv).query_pairs(params.link_radius_px, output_type="ndarray")
    rows, cols = pairs[:, 0], pairs[:, 1]
    pixel_gap = np.linalg.norm(uv[rows] - uv[cols], axis=1)
    spatial_gap = np.linalg.norm(points_cam[rows] - points_cam[cols], axis=1)
    span = pixel_gap * 0.5 * (points_cam[rows, 2] + points_cam[cols, 2]) / fx
    linked = spatial_gap < np.minimum(params.depth_gap_m + params.slant * span, params.max_link_m)
    graph = coo_matrix((np.ones(int(linked.sum())), (rows[linked], cols[linked])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return [np.flatnonzero(labels == label) for label in np.unique(labels)]


@dataclass(frozen=True)
class TableRegion:
    """The table top the robot is told about: centre (3,) in the base frame and extent (x, y), m."""

    centre_base: tuple[float, float, float]
    size_xy: tuple[float, float]


def on_table(points_base: NDArray[np.float64], table: TableRegion, params: SegmentationParams) -> NDArray[np.bool_]:
    """Points (n, 3) above the table top by ``table_margin_m`` to ``max_object_height_m`` and over its extent."""
    points = np.asarray(points_base, dtype=float).reshape(-1, 3)
    centre = np.asarray(table.centre_base, dtype=float)
    half = np.asarray(table.size_xy, dtype=float) / 2.0
    height = points[:, 2] - centre[2]
    over = np.all(np.abs(points[:, :2] - centre[:2]) <= half, axis=1)
    return over & (height >= params.table_margin_m) & (height <= params.max_object_height_m)


def cluster_sightings(
    matches: StereoMatches,
    calibration: StereoCalibration,
    params: SegmentationParams,
    keep: NDArray[np.bool_] | None = None,
) -> list[Sighting]:
    """Group stereo points into object sightings, largest first.

    Parameters
    ----------
    matches : StereoMatches
        Matches of one stereo frame.
    calibration : StereoCalibration
        Calibration of that frame.
    params : SegmentationParams
        ``link_radius_px``, ``depth_gap_m``, ``slant``, ``max_link_m`` for the grouping (see :func:`_clusters`)
        and ``min_points``, the smallest group kept.
    keep : ndarray, shape (n,), bool, optional
        Only these matches take part (e.g. those above the table top and away from the hands).
    """
    index = np.arange(len(matches)) if keep is None else np.flatnonzero(keep)
    if len(index) < params.min_points:
        return []
    sightings = []
    for cluster in _clusters(matches.uv_left[index], matches.points_cam[index], calibration.intrinsics.fx, params):
        if len(cluster) < params.min_points:
            continue
        members = index[cluster]
        uv = matches.uv_left[members]
        points = matches.points_base[members]
        centroid_uv = uv.mean(axis=0)
        centroid_cam = _centroid_at_depth(centroid_uv, matches.points_cam[members], calibration)
        centroid_base = calibration.left2base[:3, :3] @ centroid_cam + calibration.left2base[:3, 3]
        sightings.append(Sighting(uv, points, np.median(points, axis=0), centroid_uv, centroid_base))
    sightings.sort(key=lambda sighting: (-len(sighting), tuple(sighting.centroid_uv)))
    return sightings


def _centroid_at_depth(
    centroid_uv: NDArray[np.float64], points_cam: NDArray[np.float64], calibration: StereoCalibration
) -> NDArray[np.float64]:
    """The centroid's viewing ray at the median depth of the blob's points (left camera frame).

    A plane fit would follow slanted faces better but is thrown far off when a blob holds two
    faces of a box; the median depth is never far off.
    """
    ray = calibration.intrinsics.ray(centroid_uv)[0]
    return ray * float(np.median(points_cam[:, 2])) / ray[2]


def angle_to_axis_deg(point_base: NDArray[np.float64], cam2base: NDArray[np.float64]) -> tuple[float, float, float]:
    """Angles of a point seen from a camera: (total, horizontal, vertical), degrees.

    Horizontal is positive to the camera's right (+x), vertical positive downwards (+y), total is
    the angle between the viewing ray and the optical axis.
    """
    rotation, origin = cam2base[:3, :3], cam2base[:3, 3]
    p = rotation.T @ (np.asarray(point_base, dtype=float) - origin)
    total = np.degrees(np.arctan2(np.hypot(p[0], p[1]), p[2]))
    return float(total), float(np.degrees(np.arctan2(p[0], p[2]))), float(np.degrees(np.arctan2(p[1], p[2])))


def with_region_points(
    left_rgb: NDArray[np.uint8],
    right_rgb: NDArray[np.uint8],
    calibration: StereoCalibration,
    matches: StereoMatches,
    params: SegmentationParams,
    stereo: StereoMatchParams,
) -> tuple[StereoMatches, int]:
    """``matches`` followed by the edge points of uniform regions not surrounded by texture, and how many were added
    (:func:`with_region_labels`, without the labels)."""
    combined, labels = with_region_labels(left_rgb, right_rgb, calibration, matches, params, stereo)
    return combined, int(np.count_nonzero(labels >= 0))


def with_region_labels(
    left_rgb: NDArray[np.uint8],
    right_rgb: NDArray[np.uint8],
    calibration: StereoCalibration,
    matches: StereoMatches,
    params: SegmentationParams,
    stereo: StereoMatchParams,
) -> tuple[StereoMatches, NDArray[np.intp]]:
    """``matches`` followed by the edge points of uniform regions not surrounded by texture, and each point's region label.

    ``labels`` (n,): -1 for a point feature of ``matches``, else the index of the matched region pair (then of the regions found by the right-image search, ``right_search``)
    the edge point came from (the points of one label lie on the outline of one uniform face: the
    two silhouette edges of a uniform cylinder or face-on box share it).

    Objects without texture give the Harris detector almost nothing; their faces are uniform MSER
    regions (:mod:`skills.vision.regions`). Regions of the left image whose surroundings are
    textured (``params.regions.max_ring_texture``) or that hold point matches
    (``max_point_features``): patches of a textured object, whose point features suffice, are left out, so a scene of textured objects keeps its point features alone.
    The added points obey the stereo depth range; their descriptors are SIFT at the edge, turned
    towards the region's centroid.
    """
    regions = params.regions
    none = np.full(len(matches), -1, dtype=np.intp)
    if not regions.enabled:
        return matches, none
    detected = detect_regions(left_rgb, regions)
    clean = untextured(detected, texture_mask(left_rgb, params), regions, matches.uv_left)
    # with depth_check the regions left out beside texture are candidates too, kept below if that texture lies elsewhere in depth
    kept_ids = {id(r) for r in clean}
    left = clean + ([r for r in detected if id(r) not in kept_ids] if regions.depth_check and len(matches) else [])
    if not left:
        return matches, none
    right = detect_regions(right_rgb, regions)
    pairs = match_regions(left, right, regions, stereo.min_disparity_px, stereo.max_disparity_px)
    matched = {i for i, _ in pairs}
    covered = np.zeros(left_rgb.shape[:2], bool)
    for i in matched:
        covered |= left[i].mask
    # searched: the regions no pair matched that the matched ones do not already cover (an object left without points)
    unmatched = [i for i in range(len(left)) if i not in matched
                 and np.count_nonzero(left[i].mask & covered) < regions.search_max_covered * left[i].area_px]
    searched = search_regions(left_rgb, right_rgb, left, unmatched, regions, stereo.min_disparity_px,
                              stereo.max_disparity_px) if regions.right_search else {}
    if len(left) > len(clean):
        disparities = matches.uv_left[:, 0] - matches.uv_right[:, 0]
        region_disparity = {i: float(left[i].centroid_uv[0] - right[j].centroid_uv[0]) for i, j in pairs} | searched
        accepted = {i for i, d in region_disparity.items()
                    if i < len(clean) or in_front_of_texture(left[i], d, matches.uv_left, disparities, regions)}
        pairs = [(i, j) for i, j in pairs if i in accepted]
        searched = {i: d for i, d in searched.items() if i in accepted}
    found = region_points(left_rgb, right_rgb, left, right, pairs, calibration, regions, searched)
    depth = found.points_cam[:, 2]
    keep = np.isfinite(depth) & (depth >= stereo.min_depth_m) & (depth <= stereo.max_depth_m)
    if len(matches) and keep.any():  # a point feature already there describes the spot better
        near = cKDTree(matches.uv_left).query(found.uv_left)[0] < regions.duplicate_px
        keep &= ~near
    if not keep.any():
        return matches, none
    points_cam = found.points_cam[keep]
    added = StereoMatches(found.uv_left[keep], found.uv_right[keep], found.descriptors[keep], points_cam,
                          transform_points(calibration.left2base, points_cam))
    combined = StereoMatches(*(np.concatenate((getattr(matches, name), getattr(added, name)))
                               for name in ("uv_left", "uv_right", "descriptors", "points_cam", "points_base")))
    return combined, np.concatenate((none, np.asarray(found.region, dtype=np.intp)[keep]))
