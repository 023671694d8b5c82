"""Region features for objects without texture: MSER regions, matched left/right, and the stereo points of their edges.

Schiebener et al. (Sec. VII) ask whether the approach "can be adapted to deal with more uniformly
colored objects, e.g. by using maximally stable extremal regions (MSER)". A uniformly coloured box
gives the Harris detector a handful of corners (its silhouette's), too few for a hypothesis; its
faces, however, are large regions of nearly constant grey level, which MSER finds in both images.

* :func:`detect_regions`: MSER regions of one image (grey level, and the chroma channels a* and b*
  so that a face whose grey level equals its background's, or a shaded curved surface, is still found), with their mask, contour, mean
  colour (Lab) and shape (log Hu moments); nested duplicates and textured areas dropped.
* :func:`match_regions`: left/right pairs in a rectified pair: rows overlap, positive disparity,
  similar area, colour and shape.
* :func:`region_points`: stereo points of a matched pair: on rows across the region, its left and
  right boundary in both images (sub-pixel, at the grey-level gradient peak): edges whose
  direction is not horizontal have one point per row in both images, so a row gives the match
  itself (where corners are few, the edges still give 3-D points). Between a row's two edge
  points the disparity is interpolated linearly in u (exact on a plane, the chord on a curved
  surface), which fills a face with points; a region that covers another one (the silhouette of
  several faces) is not filled. Each point gets a SIFT
  descriptor whose keypoint angle points from the region's centroid to the point, which turns with
  the object in the image (the descriptors are comparable across a push that turns it).
* :func:`region_histogram`: the recognition's region term (issue 18): the regions of an object's
  image region as a histogram of their hue and elongation, weighted by area, compared beside the
  words and the colour (:meth:`skills.learning.bag_of_features.ObjectDatabase.distances`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from skills.config import ParamGroup
from skills.vision.camera import StereoCalibration
from skills.vision.masks import convex_hull_mask
from skills.vision.reidentify import RegionReidentifyParams
from skills.vision.stereo import to_gray


class RegionParams(ParamGroup):
    """MSER region features where point features are few (ours; the seed names MSER but gives no numbers)."""

    enabled: bool = Field(
        False, description="Add region edge points to a frame's stereo points where point features are few (off by "
        "default for now: 0.1-0.4 s more per capture; the untextured study of bench explore, which turns them on, completes "
        "6 of 8 worlds with neighbours).")
    detect_scale: float = Field(
        0.5, gt=0, le=1, description="MSER runs on the image reduced by this factor (4x faster at 0.5); edges are refined at full size."
    )
    delta: int = Field(5, ge=1, description="MSER threshold step (OpenCV's default), grey levels.")
    min_area_frac: float = Field(
        0.0008, gt=0, lt=1, description="Smallest region kept, as a fraction of the image area (a 4 cm face at 1 m is ~0.002)."
    )
    max_area_frac: float = Field(0.1, gt=0, le=1, description="Largest region kept (the table top is larger), fraction of the image area.")
    max_variation: float = Field(0.25, gt=0, description="MSER's largest relative area change over delta (OpenCV's default).")
    uniform_std: float = Field(
        6.0, gt=0, description="A region is uniform when the standard deviation of its channel inside it (eroded) is below this, "
        "8-bit levels."
    )
    chroma_gain: float = Field(
        3.0, gt=0, description="Contrast gain on the Lab a* and b* channels before MSER: shading changes the grey level across a "
        "curved uniform surface (a cylinder), hardly its chroma, whose range in 8 bits is narrow."
    )
    erode_px: int = Field(2, ge=0, description="Erosion of a region before its inside is measured, px of the reduced image (its "
                          "boundary is blurred).")
    duplicate_iou: float = Field(
        0.8, gt=0, le=1, description="A region overlapping a kept one by this intersection over union is the same region."
    )
    ring_inner_px: int = Field(6, ge=0, description="Inner radius of the ring around a region whose texture is measured, px "
                               "(the region's own edge, textured in a local-variance sense, lies within it).")
    ring_outer_px: int = Field(14, ge=1, description="Outer radius of that ring, and of the neighbourhood whose point matches count, px.")
    max_point_features: int = Field(
        1, ge=0, description="A region with more point matches than this within ring_outer_px lies among texture corners: its "
        "point features suffice (a uniform box gives none, its silhouette's corners a few)."
    )
    max_points_per_edge_px: float = Field(
        0.015, ge=0, description="A large region may have more point matches near it than max_point_features: this many per "
        "px of its boundary (the corners where a uniform object's silhouette meets a gripper or a neighbour: 6 along a 17 cm "
        "box's 700 px; a uniform patch among texture corners has several per 100 px) (ours).")
    max_ring_texture: float = Field(
        0.25, ge=0, le=1, description="A region whose ring has more textured pixels than this fraction lies on a textured object: "
        "its point features suffice (ours)."
    )
    row_tolerance_px: float = Field(3.0, ge=0, description="Largest difference of a left and a right region's top or bottom row, px.")
    area_ratio: float = Field(0.7, gt=0, le=1, description="Smallest ratio of the smaller to the larger area of a matched pair.")
    color_distance: float = Field(12.0, gt=0, description="Largest Lab distance of the mean colours of a matched pair.")
    shape_moments: int = Field(
        2, ge=1, le=7, description="Log Hu moments compared (the first ones): the higher ones of a region seen from 9 cm further "
        "right already differ by more than one decade."
    )
    shape_distance: float = Field(0.5, gt=0, description="Largest L1 distance of the compared log Hu moments of a matched pair.")
    shape_max_log: float = Field(
        3.0, gt=0, description="Log Hu moments are compared clipped to +-this: a moment below 10^-this (the second moment of "
        "a nearly square face) is pixel noise, and its log differs by decades between the two views (a box's face-on front: "
        "5.1 left, 3.6 right) (ours).")
    border_px: int = Field(
        3, ge=0, description="A region this close to the image's border is cut by it: its area and shape are not compared, its "
        "boundary there is no edge, px."
    )
    row_step_px: int = Field(3, ge=1, description="Rows between two edge points of a region, px.")
    edge_margin_px: int = Field(2, ge=0, description="Rows this close to a region's top or bottom give no edge point (edges there are horizontal).")
    max_edge_slope: float = Field(
        2.0, gt=0, description="Edge points whose boundary moves more than this many columns per row are skipped (near-horizontal edges)."
    )
    gradient_half_window_px: int = Field(3, ge=1, description="Columns either side of a boundary pixel searched for the gradient peak, px.")
    min_gradient: float = Field(4.0, gt=0, description="Smallest gradient of an edge point, grey levels per px (with "
                                "edge_chroma: the norm over grey and the gained chroma channels).")
    edge_chroma: bool = Field(
        True, description="Edges are found on the grey level and the chroma channels a*, b* (times chroma_gain): a region "
        "found in chroma (a blue object on a brown table of the same grey level) has its edge there.")
    duplicate_px: float = Field(1.5, gt=0, description="Edge points closer than this in the left image to a kept one are dropped, px.")
    fill_step_px: int = Field(
        8, ge=1, description="Spacing of the points filled inside a region between its edges on a row, and of the rows filled, px."
    )
    fill_margin_px: float = Field(4.0, ge=0, description="Filled points stay this far inside the region's edges on their row, px.")
    fill_contain: float = Field(
        0.6, gt=0, le=1, description="A region covering this fraction of another matched region spans several faces: not filled."
    )
    sift_size_px: float = Field(16.0, gt=0, description="Support diameter of an edge point's SIFT descriptor, px.")
    histogram_hue_bins: int = Field(8, ge=1, description="Hue bins of the region histogram of a recognition view (ours).")
    histogram_shape_bins: int = Field(
        4, ge=1, description="Elongation bins (minor over major axis of a region, 0-1) of the region histogram of a "
        "recognition view: a box's faces and a cylinder's body and top differ in it (ours).")
    histogram_min_inside: float = Field(
        0.5, gt=0, le=1, description="A region belongs to a view when this fraction of its pixels lies in the convex hull of "
        "the view's features (the region the colour histogram is taken of).")
    right_search: bool = Field(
        True, description="A left region that no right MSER region matches is searched for in the right image: the "
        "disparity whose shifted region (with a search_margin_px rim) differs least in colour, then each edge row's own "
        "disparity near it by patch matching (a uniform box whose right-image region merges with a neighbour still gives "
        "points; measured on the uniform recognition scenes and the untextured explore study).")
    search_max_covered: float = Field(
        0.5, gt=0, le=1, description="A left region lying this much (share of its area) inside matched left regions is not "
        "searched for: their points already outline it (measured: searching such parts of a matched cylinder lost an "
        "untextured explore world).")
    search_margin_px: int = Field(
        6, ge=1, description="Rim around a left region included in its colour comparison with the right image, px (its "
        "edges, where a shifted region differs, lie in it).")
    search_max_cost: float = Field(
        12.0, gt=0, description="Largest mean difference (grey and gained chroma levels, per channel) of a searched region "
        "and its right-image match: above it the region is not in the right image (hidden, or cut by the border).")
    search_min_contrast: float = Field(
        1.5, gt=1, description="The cost at the best disparity times this must stay below every other local minimum of "
        "the cost farther than search_unique_px from it (another place of the region) and below the cost's maximum (a "
        "flat cost curve: a region on a background of its own colour) (ours).")
    search_unique_px: float = Field(4.0, gt=0, description="Disparities this close to the best one belong to its minimum, px.")
    edge_search_px: int = Field(
        10, ge=1, description="An edge row's disparity is searched within this of the region's disparity, px (a face turned "
        "away from the camera spans ~7 px of disparity at 0.8 m).")
    edge_patch_px: int = Field(
        4, ge=1, description="Half width and half height of the patch around a left edge point matched along its row, px.")

    depth_check: bool = Field(
        True, description="A region left out for the texture or the point matches around it is kept when those matches lie "
        "at another depth than the region (a uniform object in front of a textured neighbour; a uniform patch of a "
        "textured object has its corners at its own depth) (measured on the uniform recognition scenes and the "
        "untextured explore study).")
    min_behind_share: float = Field(
        0.75, gt=0, le=1, description="With depth_check, at least this share of the point matches around the region lie "
        "behind it (farther than same_surface_disparity_px): the occluded neighbour's texture (ours).")
    same_surface_disparity_px: float = Field(
        6.0, gt=0, description="A point match within this of a region's disparity lies on the region's surface, px (a box "
        "10 cm deep at 0.8 m spans ~7 px).")

    reseeded_query: bool = Field(
        True, description="With the region features on, a push whose verification re-seeded the model (too few confirmed "
        "features seen again, the object found by region) is described, in its snapshot and recognition query, by the "
        "re-seeded hypothesis' visible features, as an initial hypothesis is, rather than by none (21 of 53 uniform "
        "queries after a push had no feature, session 12). Session 12 measured it off (bench recognition --uniform-only, "
        "15 scenes: 9 queries after 5 pushes, 77.8 % right, against 6 and 83.3 %): the re-seeded queries hold a region "
        "histogram and were rejected as unknown (bag_of_features.region_absent_view_distance, session 13, fixed that). "
        "On, session 13 (with region_absent_view_distance 0 and explore.gaze_by_place on): 12 queries after 5 pushes, "
        "all right (100 %), unreached counted as failures 80.0 % against 46.7 % off (7 queries, all right); the textured "
        "queries hold no region histogram and the snapshot is read by recognition only (the explore tree's path is unchanged).")
    reidentify: RegionReidentifyParams = Field(
        RegionReidentifyParams(), description="With the region features on, a lost object whose descriptors "
        "match too few is re-identified by colour, place and size (skills.vision.reidentify).")

    @model_validator(mode="after")
    def _ordered(self) -> "RegionParams":
        if self.min_area_frac >= self.max_area_frac:
            raise ValueError("min_area_frac must be below max_area_frac")
        return self


@dataclass(frozen=True)
class Region:
    """One uniform region of an image.

    Attributes
    ----------
    mask : ndarray, shape (h, w), bool
    bbox : tuple of int
        ``(u_min, v_min, u_max, v_max)``, inclusive, px.
    area_px : int
    centroid_uv : ndarray, shape (2,)
        px.
    color_lab : ndarray, shape (3,)
        Mean colour, OpenCV 8-bit Lab.
    hu : ndarray, shape (7,)
        Signed log10 of the Hu moments of the mask.
    """

    mask: NDArray[np.bool_]
    bbox: tuple[int, int, int, int]
    area_px: int
    centroid_uv: NDArray[np.float64]
    color_lab: NDArray[np.float64]
    hu: NDArray[np.float64]


@dataclass(frozen=True)
class RegionPoints:
    """Stereo points on the edges of matched regions.

    Attributes
    ----------
    uv_left, uv_right : ndarray, shape (n, 2)
        Sub-pixel image positions, px.
    points_cam : ndarray, shape (n, 3)
        Triangulated points, left camera frame, m.
    descriptors : ndarray, shape (n, 128), float32
        SIFT descriptors in the left image, keypoint angle from the region's centroid to the point.
    region : ndarray, shape (n,), int
        Index of the matched pair each point came from.
    """

    uv_left: NDArray[np.float64]
    uv_right: NDArray[np.float64]
    points_cam: NDArray[np.float64]
    descriptors: NDArray[np.float32]
    region: NDArray[np.intp]

    def __len__(self) -> int:
        return len(self.uv_left)


def _log_hu(mask: NDArray[np.uint8]) -> NDArray[np.float64]:
    hu = cv2.HuMoments(cv2.moments(mask, binaryImage=True)).ravel()
    return -np.sign(hu) * np.log10(np.abs(hu) + 1e-30)


def _mser(channel: NDArray[np.uint8], params: RegionParams) -> list[NDArray[np.int32]]:
    """Pixel coordinates (m, 2) as (u, v) of each MSER region of one 8-bit channel."""
    area = channel.shape[0] * channel.shape[1]
    mser = cv2.MSER_create(params.delta, max(int(params.min_area_frac * area), 1), int(params.max_area_frac * area), params.max_variation)
    regions, _ = mser.detectRegions(channel)
    return list(regions)


@dataclass(frozen=True)
class _Candidate:
    """An MSER region of the reduced image: its bounding box (u0, v0, u1, v1), inclusive, and its mask within it."""

    bbox: tuple[int, int, int, int]
    crop: NDArray[np.bool_]

    @property
    def area(self) -> int:
        return int(self.crop.sum())


def _candidate(pixels: NDArray[np.int32]) -> _Candidate:
    u0, v0 = pixels.min(axis=0)
    u1, v1 = pixels.max(axis=0)
    crop = np.zeros((v1 - v0 + 1, u1 - u0 + 1), bool)
    crop[pixels[:, 1] - v0, pixels[:, 0] - u0] = True
    return _Candidate((int(u0), int(v0), int(u1), int(v1)), crop)


def _crop_iou(a: _Candidate, b: _Candidate) -> float:
    """Intersection over union of two candidates (0 when their boxes do not overlap)."""
    u0, v0 = max(a.bbox[0], b.bbox[0]), max(a.bbox[1], b.bbox[1])
    u1, v1 = min(a.bbox[2], b.bbox[2]), min(a.bbox[3], b.bbox[3])
    if u0 > u1 or v0 > v1:
        return 0.0
    ia = a.crop[v0 - a.bbox[1] : v1 - a.bbox[1] + 1, u0 - a.bbox[0] : u1 - a.bbox[0] + 1]
    ib = b.crop[v0 - b.bbox[1] : v1 - b.bbox[1] + 1, u0 - b.bbox[0] : u1 - b.bbox[0] + 1]
    inter = int(np.count_nonzero(ia & ib))
    return inter / (a.area + b.area - inter)


def detect_regions(rgb: NDArray[np.uint8], params: RegionParams) -> list[Region]:
    """Uniform MSER regions of one image, largest first.

    Parameters
    ----------
    rgb : ndarray, shape (h, w, 3), uint8
    params : RegionParams

    Returns
    -------
    list of Region
        Regions of the grey image and of the (contrast-stretched) chroma channels a* and b*, found
        on the image reduced by ``detect_scale``, whose inside (eroded by ``erode_px``) varies by
        less than ``uniform_std`` levels of its channel, without duplicates (``duplicate_iou``);
        masks, colours and shapes at full resolution.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: expected shape (h, w, 3), got {rgb.shape}")
    h, w = rgb.shape[:2]
    small = cv2.resize(rgb, (max(int(round(w * params.detect_scale)), 1), max(int(round(h * params.detect_scale)), 1)),
                       interpolation=cv2.INTER_AREA) if params.detect_scale != 1.0 else rgb
    lab_small = cv2.cvtColor(small, cv2.COLOR_RGB2LAB)
    chroma = [np.clip((lab_small[:, :, c].astype(float) - 128.0) * params.chroma_gain + 128.0, 0, 255).astype(np.uint8) for c in (1, 2)]
    channels = [to_gray(small)] + chroma
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * params.erode_px + 1,) * 2) if params.erode_px else None
    candidates = sorted(((_candidate(px), c) for c, channel in enumerate(channels) for px in _mser(channel, params)),
                        key=lambda item: (-item[0].area, item[1], item[0].bbox))
    kept: list[_Candidate] = []
    for candidate, c in candidates:
        if any(_crop_iou(candidate, other) >= params.duplicate_iou for other in kept):
            continue
        u0, v0, u1, v1 = candidate.bbox
        inside = cv2.erode(candidate.crop.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool) \
            if kernel is not None else candidate.crop
        values = channels[c][v0 : v1 + 1, u0 : u1 + 1][inside].astype(float)
        if len(values) < 3 or float(values.std()) >= params.uniform_std:
            continue
        kept.append(candidate)
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    regions = []
    for candidate in kept:
        u0, v0, u1, v1 = candidate.bbox
        mask = np.zeros((h, w), np.uint8)
        su, sv = w / small.shape[1], h / small.shape[0]
        U0, V0 = int(round(u0 * su)), int(round(v0 * sv))
        U1, V1 = min(int(round((u1 + 1) * su)), w), min(int(round((v1 + 1) * sv)), h)
        mask[V0:V1, U0:U1] = cv2.resize(candidate.crop.astype(np.uint8), (U1 - U0, V1 - V0), interpolation=cv2.INTER_NEAREST)
        full = mask.astype(bool)
        vs, us = np.nonzero(full)
        if len(us) == 0:
            continue
        regions.append(Region(full, (int(us.min()), int(vs.min()), int(us.max()), int(vs.max())), len(us),
                              np.array([us.mean(), vs.mean()]), lab[full].astype(float).mean(axis=0), _log_hu(mask)))
    return regions


def untextured(regions: list[Region], texture: NDArray[np.bool_], params: RegionParams,
               uv_points: NDArray[np.float64] | None = None) -> list[Region]:
    """The regions not surrounded by texture: a uniform patch of a textured object lies among textured pixels.

    Parameters
    ----------
    regions : list of Region
    texture : ndarray, shape (h, w), bool
        Textured pixels of the same image (:func:`skills.vision.segmentation.texture_mask`).
    params : RegionParams
        A region is kept when at most ``max_ring_texture`` of the ring from ``ring_inner_px`` to
        ``ring_outer_px`` around it (its own edge lies inside the inner radius) is textured, and at
        most ``max_point_features`` (or ``max_points_per_edge_px`` times its boundary's length, if more) of the
        point matches ``uv_points`` (n, 2), if given, lie within ``ring_outer_px`` of it (texture corners: the
        point features suffice there).
    """
    uv = np.zeros((0, 2), int) if uv_points is None else np.round(np.asarray(uv_points, dtype=float).reshape(-1, 2)).astype(int)
    inner = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * params.ring_inner_px + 1,) * 2)
    outer = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * params.ring_outer_px + 1,) * 2)
    kept = []
    h, w = texture.shape
    r = params.ring_outer_px
    for region in regions:
        u0, v0, u1, v1 = region.bbox
        window = (slice(max(v0 - r, 0), min(v1 + r + 1, h)), slice(max(u0 - r, 0), min(u1 + r + 1, w)))
        mask = region.mask[window].astype(np.uint8)
        ring = cv2.dilate(mask, outer).astype(bool) & ~cv2.dilate(mask, inner).astype(bool)
        total = np.count_nonzero(ring)
        grown = cv2.dilate(mask, outer).astype(bool)
        at = uv - np.array([window[1].start, window[0].start])
        inside = (at[:, 0] >= 0) & (at[:, 0] < grown.shape[1]) & (at[:, 1] >= 0) & (at[:, 1] < grown.shape[0])
        points = int(grown[at[inside, 1], at[inside, 0]].sum())
        edge = np.count_nonzero(mask.astype(bool) & ~cv2.erode(mask, np.ones((3, 3), np.uint8)).astype(bool))
        allowed = max(params.max_point_features, params.max_points_per_edge_px * edge)
        if total and np.count_nonzero(ring & texture[window]) <= params.max_ring_texture * total and points <= allowed:
            kept.append(region)
    return kept


def in_front_of_texture(region: Region, disparity_px: float, uv_points: NDArray[np.float64], disparities_px: NDArray[np.float64],
                        params: RegionParams) -> bool:
    """Whether the point matches around a region (left out by :func:`untextured`) lie on another surface than it.

    Parameters
    ----------
    region : Region
    disparity_px : float
        The region's disparity (its match or its right-image search), px.
    uv_points : ndarray, shape (n, 2)
        Point matches in the left image, px.
    disparities_px : ndarray, shape (n,)
        Their disparities, px.
    params : RegionParams

    Returns
    -------
    bool
        True when some point matches lie within ``ring_outer_px`` of the region, at most
        ``max_point_features`` (or ``max_points_per_edge_px`` times its boundary, if more) of them lie within
        ``same_surface_disparity_px`` of its disparity and ``min_behind_share`` of them behind it: the
        texture beside it is a neighbour's that it hides.
    """
    uv = np.round(np.asarray(uv_points, dtype=float).reshape(-1, 2)).astype(int)
    h, w = region.mask.shape
    r = params.ring_outer_px
    u0, v0, u1, v1 = region.bbox
    U0, V0 = max(u0 - r, 0), max(v0 - r, 0)
    mask = region.mask[V0:min(v1 + r + 1, h), U0:min(u1 + r + 1, w)].astype(np.uint8)
    grown = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2)).astype(bool)
    at = uv - np.array([U0, V0])
    inside = (at[:, 0] >= 0) & (at[:, 0] < grown.shape[1]) & (at[:, 1] >= 0) & (at[:, 1] < grown.shape[0])
    near = np.flatnonzero(inside)[grown[at[inside, 1], at[inside, 0]]]
    if len(near) == 0:
        return False  # texture without depth: nothing says whose it is
    offset = np.asarray(disparities_px, dtype=float)[near] - disparity_px
    same = int(np.count_nonzero(np.abs(offset) <= params.same_surface_disparity_px))
    behind = int(np.count_nonzero(offset < -params.same_surface_disparity_px))
    edge = np.count_nonzero(mask.astype(bool) & ~cv2.erode(mask, np.ones((3, 3), np.uint8)).astype(bool))
    return same <= max(params.max_point_features, params.max_points_per_edge_px * edge) and behind >= params.min_behind_share * len(near)


def match_regions(left: list[Region], right: list[Region], params: RegionParams, min_disparity_px: float,
                  max_disparity_px: float) -> list[tuple[int, int]]:
    """Mutual-best pairs (i, j) of left and right regions of a rectified pair.

    A pair's top and bottom rows differ by at most ``row_tolerance_px``, its centroid disparity lies
    within [``min_disparity_px``, ``max_disparity_px``], its areas, mean colours and shapes agree
    (``area_ratio``, ``color_distance``, ``shape_distance``); the cost is the sum of the row gaps,
    the colour and the shape distances, each over its tolerance.
    """
    if not left or not right:
        return []
    cost = np.full((len(left), len(right)), np.inf)
    for i, a in enumerate(left):
        for j, b in enumerate(right):
            # a region cut by the image's border shows different parts in the two images: its area and shape say nothing,
            # and only one of its top and bottom rows need be whole
            cut = _touches_border(a, params.border_px) or _touches_border(b, params.border_px)
            gaps = (abs(a.bbox[1] - b.bbox[1]), abs(a.bbox[3] - b.bbox[3]))
            rows = min(gaps) if cut else max(gaps)
            disparity = a.centroid_uv[0] - b.centroid_uv[0]
            ratio = 1.0 if cut else min(a.area_px, b.area_px) / max(a.area_px, b.area_px)
            color = float(np.linalg.norm(a.color_lab - b.color_lab))
            shape = 0.0 if cut else float(np.abs(_shape(a, params) - _shape(b, params)).sum())
            if (rows <= params.row_tolerance_px and min_disparity_px <= disparity <= max_disparity_px and ratio >= params.area_ratio
                    and color <= params.color_distance and shape <= params.shape_distance):
                cost[i, j] = rows / max(params.row_tolerance_px, 1.0) + color / params.color_distance + shape / params.shape_distance
    pairs = []
    for i in range(len(left)):
        j = int(np.argmin(cost[i]))
        if np.isfinite(cost[i, j]) and int(np.argmin(cost[:, j])) == i:
            pairs.append((i, j))
    return pairs


def _shape(region: Region, params: RegionParams) -> NDArray[np.float64]:
    """The compared log Hu moments of a region (``shape_moments``,), clipped to ``shape_max_log``."""
    return np.clip(region.hu[:params.shape_moments], -params.shape_max_log, params.shape_max_log)


def _touches_border(region: Region, border_px: int) -> bool:
    """Whether the region reaches within ``border_px`` of the image's border."""
    h, w = region.mask.shape
    u0, v0, u1, v1 = region.bbox
    return u0 <= border_px or v0 <= border_px or u1 >= w - 1 - border_px or v1 >= h - 1 - border_px


def _boundaries(mask: NDArray[np.bool_], rows: NDArray[np.intp]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Leftmost and rightmost column (len(rows),) of ``mask`` on each row (NaN on an empty row)."""
    sub = mask[rows]
    has = sub.any(axis=1)
    first = np.where(has, np.argmax(sub, axis=1), -1).astype(float)
    last = np.where(has, sub.shape[1] - 1 - np.argmax(sub[:, ::-1], axis=1), -1).astype(float)
    first[~has], last[~has] = np.nan, np.nan
    return first, last


def _gradient_peak(gray: NDArray[np.float32], rows: NDArray[np.intp], columns: NDArray[np.float64], outward: float,
                   params: RegionParams) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Sub-pixel column of the strongest horizontal gradient (grey, or over the edge image's channels) near each boundary pixel, and whether it is strong enough.

    ``outward`` is -1 for a left boundary (the edge lies between the pixel and the one left of it), +1 for a right one.
    """
    half = params.gradient_half_window_px
    w = gray.shape[1]
    offsets = np.arange(-half, half + 1)
    edge = columns + 0.5 * outward  # between the last pixel inside and the first outside
    at = np.clip(np.floor(edge)[:, None] + offsets[None, :], 1, w - 2).astype(np.intp)  # gradient between col k and k+1
    step = gray[rows[:, None], at + 1] - gray[rows[:, None], at]
    g = np.linalg.norm(step, axis=-1) if step.ndim == 3 else np.abs(step)  # an (h, w, c) edge image: over its channels
    k = np.argmax(g, axis=1)
    n = np.arange(len(rows))
    ki = np.clip(k, 1, len(offsets) - 2)
    g_minus, g_zero, g_plus = g[n, ki - 1], g[n, ki], g[n, ki + 1]
    denom = g_minus - 2 * g_zero + g_plus
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where((k == ki) & (denom < 0), 0.5 * (g_minus - g_plus) / denom, 0.0)
    u = at[n, k] + 0.5 + np.clip(shift, -0.5, 0.5)
    return u, g[n, k] >= params.min_gradient


def _edge_samples(region: Region, gray: NDArray[np.float32], params: RegionParams):
    """Rows (m,), sub-pixel left and right boundary columns (m,) each, and which of them are usable (m,) each."""
    v0, v1 = region.bbox[1] + params.edge_margin_px, region.bbox[3] - params.edge_margin_px
    v0 = -(-v0 // params.row_step_px) * params.row_step_px  # on the image's row grid: a left and a right region share rows
    rows = np.arange(v0, v1 + 1, params.row_step_px, dtype=np.intp)
    if len(rows) == 0:
        empty = np.zeros(0)
        return rows, empty, empty, empty.astype(bool), empty.astype(bool)
    first, last = _boundaries(region.mask, rows)
    usable_first = np.isfinite(first)
    usable_last = np.isfinite(last)
    # a boundary moving fast from row to row is a near-horizontal edge: a row crosses it nowhere in particular
    for values, usable in ((first, usable_first), (last, usable_last)):
        above, below = _boundaries(region.mask, np.clip(rows - 1, 0, gray.shape[0] - 1)), _boundaries(region.mask, np.clip(rows + 1, 0, gray.shape[0] - 1))
        side = 0 if values is first else 1
        slope = 0.5 * np.abs(below[side] - above[side])
        usable &= np.isfinite(slope) & (slope <= params.max_edge_slope)
    width = gray.shape[1]
    usable_first &= np.nan_to_num(first, nan=0.0) > params.border_px  # the image's border is no edge of the object
    usable_last &= np.nan_to_num(last, nan=width) < width - 1 - params.border_px
    first_u, strong_first = _gradient_peak(gray, rows, np.nan_to_num(first), -1.0, params)
    last_u, strong_last = _gradient_peak(gray, rows, np.nan_to_num(last), 1.0, params)
    return rows, first_u, last_u, usable_first & strong_first, usable_last & strong_last


_SIFT = None


def search_regions(left_rgb: NDArray[np.uint8], right_rgb: NDArray[np.uint8], left: list[Region], indices: list[int],
                   params: RegionParams, min_disparity_px: float, max_disparity_px: float) -> dict[int, float]:
    """Disparities of left regions found in the right image by colour, not by a right MSER region.

    Parameters
    ----------
    left_rgb, right_rgb : ndarray, shape (h, w, 3), uint8
        A rectified pair.
    left : list of Region
        The left image's regions.
    indices : list of int
        The regions to search (those :func:`match_regions` left unmatched).
    params : RegionParams
        ``search_margin_px``, ``search_max_cost``, ``search_min_contrast``, ``search_unique_px``.
    min_disparity_px, max_disparity_px : float
        The disparity range searched, px (the stereo matcher's).

    Returns
    -------
    dict
        Left index -> integer disparity, px, of the regions whose shifted mask (with its rim) differs
        least from the right image at one disparity clearly (a region whose right-image MSER region
        merged with a neighbour of a similar grey level is still found there).
    """
    fl, fr = (_edge_image(rgb, to_gray(rgb), params) for rgb in (left_rgb, right_rgb))
    if fl.ndim == 2:
        fl, fr = fl[:, :, None], fr[:, :, None]
    margin = params.search_margin_px
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1,) * 2)
    h, w = fl.shape[:2]
    out: dict[int, float] = {}
    for i in indices:
        region = left[i]
        u0, v0, u1, v1 = region.bbox
        U0, V0, U1, V1 = max(u0 - margin, 0), max(v0 - margin, 0), min(u1 + margin, w - 1), min(v1 + margin, h - 1)
        rim = cv2.dilate(region.mask[V0:V1 + 1, U0:U1 + 1].astype(np.uint8), kernel).astype(bool)
        vs, us = np.nonzero(rim)
        vs, us = vs + V0, us + U0
        patch = fl[vs, us]
        disparities = np.arange(max(int(np.ceil(min_disparity_px)), 0), min(int(np.floor(max_disparity_px)), U0) + 1)
        if len(disparities) == 0:
            continue
        costs = np.array([np.abs(fr[vs, us - d] - patch).mean() for d in disparities])
        best = int(np.argmin(costs))
        # another basin's minimum (a local one beyond search_unique_px) nearly as low: the region's place is ambiguous
        padded = np.concatenate(([np.inf], costs, [np.inf]))
        local = (costs <= padded[:-2]) & (costs <= padded[2:]) & (np.abs(disparities - disparities[best]) > params.search_unique_px)
        bound = params.search_min_contrast * costs[best]
        if costs[best] > params.search_max_cost or costs.max() < bound or (local & (costs <= bound)).any():
            continue
        out[i] = float(disparities[best])
    return out


def _edge_disparities(fl: NDArray[np.float32], fr: NDArray[np.float32], rows: NDArray[np.intp], columns: NDArray[np.float64],
                      disparity_px: float, params: RegionParams) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Disparity (m,) of left edge points on ``rows`` at ``columns`` (m,), by patch matching along the row near ``disparity_px``, and which are found.

    A point is found when its best patch lies inside the search range (not at its end) and differs by at most
    ``search_max_cost`` per pixel; the disparity is refined to sub-pixel by a parabola through the costs.
    """
    half, reach = params.edge_patch_px, params.edge_search_px
    h, w = fl.shape[:2]
    out = np.full(len(rows), np.nan)
    ok = np.zeros(len(rows), bool)
    for n, (v, u) in enumerate(zip(rows, columns)):
        c = int(round(u))
        if v - half < 0 or v + half >= h or c - half < 0 or c + half >= w:
            continue
        patch = fl[v - half:v + half + 1, c - half:c + half + 1]
        lo = max(int(round(disparity_px)) - reach, 1)
        hi = min(int(round(disparity_px)) + reach, c - half)
        if hi - lo < 2:
            continue
        candidates = np.arange(lo, hi + 1)
        costs = np.array([np.abs(fr[v - half:v + half + 1, c - d - half:c - d + half + 1] - patch).mean() for d in candidates])
        k = int(np.argmin(costs))
        if k == 0 or k == len(candidates) - 1 or costs[k] > params.search_max_cost:
            continue
        denom = costs[k - 1] - 2 * costs[k] + costs[k + 1]
        shift = 0.5 * (costs[k - 1] - costs[k + 1]) / denom if denom > 0 else 0.0
        out[n] = candidates[k] + float(np.clip(shift, -0.5, 0.5))  # the patch's shift is the edge's: u maps to u - out
        ok[n] = True
    return out, ok


def region_points(left_rgb: NDArray[np.uint8], right_rgb: NDArray[np.uint8], left: list[Region], right: list[Region],
                  pairs: list[tuple[int, int]], calibration: StereoCalibration, params: RegionParams,
                  searched: dict[int, float] | None = None) -> RegionPoints:
    """Stereo points on the non-horizontal edges of matched regions (see the module docstring).

    Parameters
    ----------
    left_rgb, right_rgb : ndarray, shape (h, w, 3), uint8
    left, right : list of Region
        The regions of each image.
    pairs : list of (int, int)
        Matched (left, right) indices (:func:`match_regions`).
    calibration : StereoCalibration
    params : RegionParams
    searched : dict, optional
        Left index -> disparity, px, of regions found in the right image by :func:`search_regions`:
        their edge points are matched along their rows near it (labels after the pairs', in the
        dict's order).

    Returns
    -------
    RegionPoints
        One point per usable boundary of a sampled row whose left and right boundaries are both
        usable; points closer than ``duplicate_px`` to an earlier one dropped.
    """
    global _SIFT
    if _SIFT is None:  # creating the extractor costs more than describing a few hundred points
        _SIFT = cv2.SIFT_create()
    searched = searched or {}
    gray_l, gray_r = to_gray(left_rgb), to_gray(right_rgb)
    fl, fr = (_edge_image(rgb, gray, params) for rgb, gray in ((left_rgb, gray_l), (right_rgb, gray_r)))
    uv_l, uv_r, owner, angles = [], [], [], []
    sources = [i for i, _ in pairs] + list(searched)
    fill = set(_fillable([left[i] for i in sources], params))
    for k, i in enumerate(sources):
        a = left[i]
        rows_a, first_a, last_a, ok_first_a, ok_last_a = _edge_samples(a, fl, params)
        if k < len(pairs):
            b = right[pairs[k][1]]
            rows_b, first_b, last_b, ok_first_b, ok_last_b = _edge_samples(b, fr, params)
            common, ia, ib = np.intersect1d(rows_a, rows_b, return_indices=True)
            sides = [(ua[ia], ua[ia] - ub[ib], oka[ia] & okb[ib])
                     for ua, ub, oka, okb in ((first_a, first_b, ok_first_a, ok_first_b), (last_a, last_b, ok_last_a, ok_last_b))]
        else:  # found by search: each edge row's own disparity, near the region's
            common = rows_a
            sides = []
            for ua, oka in ((first_a, ok_first_a), (last_a, ok_last_a)):
                disparity, found = _edge_disparities(fl, fr, rows_a, ua, searched[i], params)
                sides.append((ua, np.nan_to_num(disparity), oka & found))
        ends = []
        for ua, disparity, ok in sides:
            ok = ok & (disparity > 0)
            ends.append((ua, disparity, ok))
            for row, u_left, d in zip(common[ok], ua[ok], disparity[ok]):
                uv_l.append((u_left, float(row)))
                uv_r.append((u_left - d, float(row)))
                owner.append(k)
        if k in fill:  # inside a face: disparity is affine in u along a row of a plane, so interpolate it between the edges
            (u0, d0, ok0), (u1, d1, ok1) = ends
            for n in np.flatnonzero(ok0 & ok1 & (common % params.fill_step_px == 0)):
                inner = np.arange(u0[n] + params.fill_margin_px, u1[n] - params.fill_margin_px + 1e-9, params.fill_step_px)
                t = (inner - u0[n]) / max(u1[n] - u0[n], 1e-9)
                for u, d in zip(inner, d0[n] + t * (d1[n] - d0[n])):
                    uv_l.append((float(u), float(common[n])))
                    uv_r.append((float(u - d), float(common[n])))
                    owner.append(k)
    centroids = np.array([left[i].centroid_uv for i in sources]).reshape(-1, 2)
    for (u, v), k in zip(uv_l, owner):
        angles.append(float(np.degrees(np.arctan2(v - centroids[k, 1], u - centroids[k, 0]))) % 360.0)
    if not uv_l:
        return RegionPoints(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3)), np.zeros((0, 128), np.float32), np.zeros(0, np.intp))
    uv_left, uv_right, owner_a, angle_a = np.array(uv_l), np.array(uv_r), np.array(owner, np.intp), np.array(angles)
    keep = _spread(uv_left, params.duplicate_px)
    uv_left, uv_right, owner_a, angle_a = uv_left[keep], uv_right[keep], owner_a[keep], angle_a[keep]
    keypoints = [cv2.KeyPoint(float(u), float(v), params.sift_size_px, float(t), 0.0, 0, n)
                 for n, ((u, v), t) in enumerate(zip(uv_left, angle_a))]
    kept, descriptors = _SIFT.compute(gray_l, keypoints)
    index = np.array([kp.class_id for kp in kept], np.intp) if kept else np.zeros(0, np.intp)
    if descriptors is None or len(index) == 0:
        return RegionPoints(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3)), np.zeros((0, 128), np.float32), np.zeros(0, np.intp))
    uv_left, uv_right, owner_a = uv_left[index], uv_right[index], owner_a[index]
    return RegionPoints(uv_left, uv_right, calibration.triangulate(uv_left, uv_right), descriptors.astype(np.float32), owner_a)


def _edge_image(rgb: NDArray[np.uint8], gray: NDArray[np.uint8], params: RegionParams) -> NDArray[np.float32]:
    """What edges are found on: the grey image (h, w), or with ``edge_chroma`` grey and the gained a*, b* (h, w, 3)."""
    if not params.edge_chroma:
        return gray.astype(np.float32)
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float32)
    return np.dstack((gray.astype(np.float32), (lab[:, :, 1] - 128.0) * params.chroma_gain, (lab[:, :, 2] - 128.0) * params.chroma_gain))


def _fillable(regions: list[Region], params: RegionParams) -> list[int]:
    """Indices of the regions whose inside is filled: those not covering ``fill_contain`` of another (a silhouette of several faces is no plane)."""
    out = []
    for k, region in enumerate(regions):
        covers = any(n != k and other.area_px < region.area_px
                     and np.count_nonzero(region.mask & other.mask) >= params.fill_contain * other.area_px
                     for n, other in enumerate(regions))
        if not covers:
            out.append(k)
    return out


def _spread(uv: NDArray[np.float64], min_px: float) -> NDArray[np.intp]:
    """Indices of the points (n, 2) kept when each one closer than ``min_px`` to an earlier kept one is dropped."""
    kept: list[int] = []
    for n, p in enumerate(uv):
        if not kept or np.min(np.linalg.norm(uv[kept] - p, axis=1)) >= min_px:
            kept.append(n)
    return np.asarray(kept, np.intp)


def region_descriptor(rgb: NDArray[np.uint8], mask: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Colour and shape of an image region: mean Lab (3,) scaled to [0, 1] and the first two log Hu moments (2,): shape (5,)."""
    if not mask.any():
        return np.zeros(5)
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)[mask].astype(float).mean(axis=0) / 255.0
    return np.concatenate((lab, _log_hu(mask.astype(np.uint8))[:2]))


def _elongation(mask: NDArray[np.bool_]) -> float:
    """Minor over major axis (0-1) of a mask's second moments: 1 for a disc or a square, near 0 for a line."""
    vs, us = np.nonzero(mask)
    if len(us) < 3:
        return 1.0
    eigen = np.linalg.eigvalsh(np.cov(np.vstack([us, vs]).astype(float)))
    return float(np.sqrt(max(eigen[0], 0.0) / eigen[1])) if eigen[1] > 0 else 1.0


def region_histogram(rgb: NDArray[np.uint8], uv: NDArray[np.float64], params: RegionParams) -> NDArray[np.float64] | None:
    """The region term of a recognition view: the uniform regions of an object's image region by hue and elongation.

    Parameters
    ----------
    rgb : ndarray, shape (h, w, 3), uint8
    uv : ndarray, shape (n, 2)
        The view's features in ``rgb``, px; their convex hull is the object's image region.
    params : RegionParams

    Returns
    -------
    ndarray, shape (histogram_hue_bins * histogram_shape_bins,) or None
        L1-normalised, each region (:func:`detect_regions`, ``histogram_min_inside`` of it inside
        the hull) weighted by its area; None when no region lies there (a textured object: the
        recognition then leaves the term out).
    """
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    hull = convex_hull_mask(rgb.shape[:2], uv)
    if not hull.any():
        return None
    hue_bins, shape_bins = params.histogram_hue_bins, params.histogram_shape_bins
    histogram = np.zeros(hue_bins * shape_bins)
    for region in detect_regions(rgb, params):
        inside = int(np.count_nonzero(region.mask & hull))
        if inside < params.histogram_min_inside * region.area_px:
            continue
        lab = np.clip(np.round(region.color_lab), 0, 255).astype(np.uint8).reshape(1, 1, 3)
        hue = float(cv2.cvtColor(cv2.cvtColor(lab, cv2.COLOR_LAB2RGB), cv2.COLOR_RGB2HSV)[0, 0, 0])  # OpenCV hue, 0-180
        h = min(int(hue / 180.0 * hue_bins), hue_bins - 1)
        e = min(int(_elongation(region.mask) * shape_bins), shape_bins - 1)
        histogram[h * shape_bins + e] += inside
    total = histogram.sum()
    return histogram / total if total > 0 else None
