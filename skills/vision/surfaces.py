"""Object hypotheses from stereo points: RANSAC planes (split by X-means) and Gaussian-image cylinders.

The second attached paper (Schiebener et al. 2011, §III) forms hypotheses about unknown objects from
3-D interest points alone: repeat — find the plane (RANSAC, ``N_p`` three-point samples, tolerance
``t_p``) and the cylinder (two-stage RANSAC through the Gaussian image) with the most inliers, keep
the better, remove its points — until no surface has ``min_points`` points. A plane's points are
split into objects by X-means and points far from their cluster centre are dropped.

Everything is scored in batches: one (points x hypotheses) distance matrix per RANSAC stage.

Cylinder search (Chaperon & Goulette 2001, as the paper)
    1. Each point's normal is the normal of the plane through it and its ``normal_neighbours``
       nearest neighbours (smallest principal axis). The normals form the Gaussian image.
    2. A cylinder's normals lie on a great circle whose plane normal is the axis: an axis candidate
       is the cross product of two sampled normals (a plane through the origin and two points of
       the sphere); its support is the number of normals within ``axis_tolerance_deg`` of that
       plane. ``axis_iterations`` candidates are scored at once and up to ``max_axes`` distinct ones
       (``axis_separation_deg`` apart), best first, go to stage 3.
    3. The axis' supporting points are projected onto the plane orthogonal to it; circles through
       three of them (the paper's formula, :func:`circle_through`) are scored by the points within
       ``tolerance_m`` of the circle that lie on the camera-facing half (:func:`facing_camera`);
       radii outside ``[min_radius_m, max_radius_m]`` are rejected. At most ``circle_iterations``
       circles, fewer when there are few candidates (``C(m, 3)``) or when the adaptive RANSAC bound
       at ``circle_confidence`` is reached.

Exact shortcuts (same result as scoring everything): an axis whose support cannot beat the best
cylinder so far, or the plane found in the same round, is not searched, because a circle's inliers
are a subset of its axis' support.

Plane samples across rounds (:class:`PlaneSearch`): a sample whose three points are all still in
the pool is kept with its inlier count brought up to date; only the others are drawn anew, so each
round still scores ``N_p`` planes on all remaining points.

Faces of one object (:func:`merge_faces`, ours): after the loop, hypotheses that are adjacent and
each behind the other's surface (a convex arrangement) are joined - a box's two or three visible
faces, a cylinder's mantle and top.

Colour (:func:`point_colours`, :func:`colour_split`, ours): given the image, each point's colour is the
hue histogram of its window. A plane's object piece whose points form two groups of clearly different
colour (flat objects side by side whose tops share one plane) is split in two, and faces of clearly
different colour are never joined.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from math import comb

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from skills.check import check_array, check_points, check_vector
from skills.config import ParamGroup
from skills.vision.xmeans import XMeansParams, xmeans


class PlaneRansacParams(ParamGroup):
    """RANSAC for planes among stereo points (second attached paper, §III-A and §VI)."""

    iterations: int = Field(1000, ge=1, description="Random three-point samples N_p scored per plane search.")
    tolerance_m: float = Field(0.002, gt=0, description="Largest point-to-plane distance t_p of an inlier, m.")
    preemptive_points: int = Field(
        0, ge=0,
        description="Score all samples on this many random points first, then only the best preemptive_keep on all "
        "points (preemptive RANSAC, for speed: 160 halves the work but loses some small planes; 0: every sample on every "
        "point, as the paper).",
    )
    preemptive_keep: int = Field(20, ge=1, description="Samples re-scored on all points after the preemptive round.")
    reuse_samples: bool = Field(
        True,
        description="In the hypothesis loop, keep a round's samples whose three points are all still in the pool (a "
        "uniform sample of the new pool, like a fresh one) and update their inlier counts by the removed points; draw "
        "only the others anew. Every round still scores iterations samples on all remaining points (ours, for speed; "
        "False: fresh samples every round, as the paper).",
    )
    refine: bool = Field(
        True,
        description="Refit the best plane to its inliers by least squares and take the inliers again (ours; the "
        "paper keeps the three-point plane, which noisy stereo points tilt).",
    )


class CylinderRansacParams(ParamGroup):
    """Two-stage RANSAC for cylinders through the Gaussian image (paper §III-B and §VI, after Chaperon & Goulette).

    Stage one finds axes as great circles of the points' surface normals; stage two finds, per axis, the
    circle through three projected points (the paper's formula) with the most points on it.
    """

    normal_neighbours: int = Field(
        4, ge=2, description="Nearest neighbours that, with the point itself, fit the plane giving its normal."
    )
    axis_iterations: int = Field(500, ge=1, description="Random normal pairs scored as great circles (axis candidates).")
    axis_tolerance_deg: float = Field(
        20.0, gt=0, lt=90,
        description="Largest angle between a normal and a great circle's plane for the normal to lie on it, degrees "
        "(the paper gives none; normals from 5 stereo points 1 cm apart with 1-2 mm noise scatter by 10-15 degrees).",
    )
    max_axes: int = Field(30, ge=1, description="Most distinct axes whose circles are searched.")
    axis_separation_deg: float = Field(
        5.0, ge=0, lt=90, description="Axes closer than this count as the same axis, degrees (ours)."
    )
    circle_iterations: int = Field(
        10000, ge=1, description="Most random three-point circles tried per axis (fewer with few candidate points)."
    )
    circle_confidence: float = Field(
        0.99, gt=0, le=1,
        description="Stop trying circles once a better one would have been drawn with this probability "
        "(the standard adaptive RANSAC bound; 1 always runs circle_iterations).",
    )
    circle_batch: int = Field(256, ge=1, description="Circles scored at once between two checks of the stopping bound.")
    circle_sample_points: int = Field(
        32, ge=0,
        description="Circles are drawn and scored on at most this many of an axis' candidate points, picked at random; "
        "the winner's inliers are then counted on all of them (ours, for speed: on the hypotheses bench 32 points "
        "give the same Table I figures as 64; 0: all, as the paper).",
    )
    tolerance_m: float = Field(0.004, gt=0, description="Largest point-to-cylinder distance of an inlier, m.")
    min_radius_m: float = Field(0.01, gt=0, description="Smallest radius accepted, m (ours: below it the circle fits noise).")
    max_radius_m: float = Field(
        0.06, gt=0, description="Largest radius accepted, m: only small cylinders (cups, cans, bottles), so that several objects do not fuse."
    )
    camera_facing: bool = Field(
        True, description="Count only points on the half of the cylinder that faces the camera."
    )
    reuse: bool = Field(
        True,
        description="In the hypothesis loop, take a cylinder found in an earlier round without a new search when, "
        "re-counted on the remaining points, it still has more inliers than the round's plane (ours: a cylinder "
        "search costs about ten plane searches).",
    )

    @model_validator(mode="after")
    def _radii(self) -> "CylinderRansacParams":
        if self.min_radius_m >= self.max_radius_m:
            raise ValueError("min_radius_m must be below max_radius_m")
        return self


class HypothesisParams(ParamGroup):
    """The hypothesis loop: find the largest plane or cylinder, remove its points, repeat (paper §III, §VI)."""

    min_points: int = Field(10, ge=3, description="Fewest points of a hypothesis; the loop ends when no surface has as many.")
    max_hypotheses: int = Field(0, ge=0, description="Most hypotheses per scene (0: unlimited, as the paper).")
    cylinders: bool = Field(True, description="Look for cylinders as well as planes.")
    split_planes: bool = Field(True, description="Split each plane's points into objects with X-means.")
    link_m: float = Field(
        0.03, ge=0,
        description="A hypothesis' points are split where no chain of points closer than this joins them, and pieces "
        "under min_points are dropped: the paper discards points that lie far from the others (ours: 0 disables).",
    )
    merge_faces: bool = Field(
        True,
        description="After the loop, join hypotheses that are faces of one convex object (a box's faces, a cylinder's "
        "mantle and top): adjacent, and neither in front of the other's surface (ours; the paper keeps every surface "
        "patch a hypothesis of its own).",
    )
    merge_gap_m: float = Field(
        0.02, gt=0,
        description="Two hypotheses are adjacent when a point of one lies within this of a point of the other, m "
        "(ours: Harris points on a textured face lie about 1 cm apart).",
    )
    merge_tolerance_m: float = Field(
        0.008, ge=0,
        description="A point is in front of a hypothesis' surface when it lies more than this outside it - on the "
        "camera's side of its plane, or beyond its cylinder's radius - m (ours: twice the cylinder tolerance, since "
        "planes and radii fitted to small noisy patches are off by a few mm).",
    )
    merge_outside_fraction: float = Field(
        0.1, ge=0, lt=1,
        description="Two hypotheses are faces of one convex object only if at most this fraction of either's points "
        "is in front of the other's surface (ours: stray stereo points).",
    )
    edge_chains: bool = Field(
        True,
        description="When the points include uniform regions' edge points (region features on, issue 18), a plane whose "
        "X-means clusters are all under min_points gives its inliers' linked chains (a uniform box's silhouette edges are "
        "lines X-means cuts short: without it a pushed uniform box gave no hypothesis). Off: the paper's loop (ours; the "
        "untextured bench explore world 7 of seed 1313000 is lost with it, completed without).",
    )
    colour_split: bool = Field(
        False,
        description="With the image (colours of the points), split a plane's object piece in two where its points form "
        "two groups of clearly different colour, and never join faces of clearly different colour (ours: flat objects side "
        "by side share one plane). Off: on the hypotheses bench two halves of one procedurally textured object differ in "
        "mean hue as much as two objects do (Hellinger 0.45-0.85 against 0.43-0.79), and at 0.5 the split took good from "
        "0.583 to 0.254.",
    )
    colour_window_px: int = Field(
        5, ge=1, description="Half side of the square image window whose pixels give a point's colour, px."
    )
    colour_bins: int = Field(12, ge=2, description="Hue bins of a point's colour histogram (weighted by saturation).")
    colour_min_saturation: float = Field(
        0.2, ge=0, lt=1, description="Pixels less saturated than this (grey, black, white) carry no hue, 0..1."
    )
    colour_min_value: float = Field(0.15, ge=0, lt=1, description="Pixels darker than this carry no hue, 0..1.")
    colour_min_coloured: float = Field(
        0.2, ge=0, le=1,
        description="A point's colour is known when at least this fraction of its window's pixels carry hue; the others "
        "follow their neighbours in a split.",
    )
    colour_split_distance: float = Field(
        0.5, gt=0, le=1,
        description="Two groups of points are of different colour when the Hellinger distance of their mean hue "
        "histograms is at least this (0..1; one point's histogram is noisy: within an object single points' distances "
        "reach 0.5-0.9, the groups' means lie far closer).",
    )
    colour_neighbours: int = Field(
        5, ge=1, description="Nearest points (3-D) whose majority a point's side of a colour split follows (smoothing single "
        "points' colour noise)."
    )
    colour_link_m: float = Field(
        0.08, ge=0,
        description="A piece of a colour split is split further only where no chain of points closer than this joins it, m "
        "(its colour already sets it apart from its neighbours: a weakly textured flat object's points lie up to 7 cm apart).",
    )
    region_join: bool = Field(
        False,
        description="With the uniform regions' edge points labelled by the region they outline (issue 18), hypotheses of one "
        "own region (the one most of a hypothesis' region points outline) are joined, and that region's points no hypothesis "
        "took join them: a uniform cylinder's or face-on box's two silhouette edges lie a diameter apart, beyond link_m and "
        "merge_gap_m, and were two hypotheses of one edge each, whose thin image hull gave a colour of the background (ours; "
        "no effect without region labels: textured scenes are unchanged). Off by default: on the untextured bench explore "
        "(auto, 8 worlds each of seeds 1313000 and 1318005) it completed 11 of 16 against 12 without it (6/8 and 5/8 "
        "against 7/8 and 5/8; the worlds lost differ: far objects pushed out of reach), the intended object learned in 9 "
        "of 16 against 6.",
    )
    region_join_min_points: int = Field(
        3, ge=1, description="Fewest points of its own region a hypothesis holds to be joined by it (a stray edge point or "
        "two of a region joins nothing).",
    )


def _count(mask: NDArray[np.bool_], axis: int) -> NDArray[np.int32]:
    """``np.count_nonzero(mask, axis=axis)`` of a bool array, summed as bytes (about twice as fast)."""
    return mask.view(np.uint8).sum(axis=axis, dtype=np.int32)


_NEXT = np.array([1, 2, 0])  # component permutations of the cross product
_PREV = np.array([2, 0, 1])


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cross products along the last axis of (..., 3) arrays (``np.cross`` without its per-call overhead)."""
    a = np.asarray(a)
    b = np.asarray(b)
    return a[..., _NEXT] * b[..., _PREV] - a[..., _PREV] * b[..., _NEXT]


# ----------------------------------------------------------------------------------------------- shapes


@dataclass(frozen=True)
class Plane:
    """The plane ``normal . x + offset = 0`` with a unit ``normal`` (3,)."""

    normal: NDArray[np.float64]
    offset: float

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """Unsigned distances (n,) of points (n, 3), m."""
        return np.abs(check_points(points) @ self.normal + self.offset)


@dataclass(frozen=True)
class Cylinder:
    """An infinite circular cylinder: unit ``axis`` (3,), a point ``centre`` (3,) on it, ``radius`` in m."""

    axis: NDArray[np.float64]
    centre: NDArray[np.float64]
    radius: float

    def radial(self, points: ArrayLike) -> NDArray[np.float64]:
        """Components (n, 3) of ``points - centre`` orthogonal to the axis."""
        r = check_points(points) - self.centre
        return r - np.outer(r @ self.axis, self.axis)

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """Unsigned distances (n,) of points (n, 3) to the cylinder's surface, m."""
        return np.abs(np.linalg.norm(self.radial(points), axis=1) - self.radius)


@dataclass(frozen=True)
class Hypothesis:
    """One object hypothesis: points of the input lying on one plane patch or one cylinder.

    Attributes
    ----------
    kind : str
        ``"plane"`` or ``"cylinder"``.
    surface : Plane or Cylinder
        The fitted surface.
    indices : ndarray, shape (n,), int
        Rows of the input points that make up the hypothesis.
    points : ndarray, shape (n, 3)
        Those points, m.
    """

    kind: str
    surface: Plane | Cylinder
    indices: NDArray[np.intp]
    points: NDArray[np.float64]
    parts: tuple["Hypothesis", ...] = ()

    def __len__(self) -> int:
        return len(self.indices)

    def faces(self) -> tuple["Hypothesis", ...]:
        """The surface patches of the hypothesis, largest first: its ``parts`` when it joins several faces
        (:func:`merge_faces`; ``kind`` and ``surface`` are then those of the largest), else itself."""
        return self.parts if self.parts else (self,)

    def patch(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The hypothesis' extent for drawing: ``(centre (3,), rotation (3, 3), half_sizes (3,))``.

        Plane: the points' bounding rectangle in the plane (principal axes), zero thickness along the
        normal (the rotation's third column). Cylinder: centred on the axis at the points' mid-height,
        the rotation's third column the axis, half sizes ``(radius, radius, half length)``. A hypothesis
        of several faces: the patch of its largest face.
        """
        if self.parts:
            return self.parts[0].patch()
        if isinstance(self.surface, Plane):
            n = self.surface.normal
            centre = self.points.mean(axis=0)
            flat = self.points - centre
            flat = flat - np.outer(flat @ n, n)
            _, _, vt = np.linalg.svd(flat, full_matrices=False)
            e1 = vt[0] - (vt[0] @ n) * n
            e1 /= np.linalg.norm(e1)
            e2 = _cross(n, e1)
            rotation = np.column_stack((e1, e2, n))
            local = flat @ rotation
            lo, hi = local.min(axis=0), local.max(axis=0)
            mid = 0.5 * (lo + hi)
            return centre + rotation @ mid, rotation, np.array([0.5 * (hi - lo)[0], 0.5 * (hi - lo)[1], 0.0])
        c = self.surface
        t = (self.points - c.centre) @ c.axis
        centre = c.centre + c.axis * 0.5 * (t.min() + t.max())
        helper = np.eye(3)[np.argmin(np.abs(c.axis))]
        e1 = _cross(c.axis, helper)
        e1 /= np.linalg.norm(e1)
        rotation = np.column_stack((e1, _cross(c.axis, e1), c.axis))
        return centre, rotation, np.array([c.radius, c.radius, 0.5 * (t.max() - t.min())])


# ------------------------------------------------------------------------------------------------ planes


def planes_through(triples: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Planes through point triples (m, 3, 3): unit normals (m, 3), offsets (m,), and validity (m,) (not collinear)."""
    a, b, c = triples[:, 0], triples[:, 1], triples[:, 2]
    normal = _cross(b - a, c - a)
    length = np.linalg.norm(normal, axis=1)
    valid = length > 1e-12
    normal = normal / np.where(valid, length, 1.0)[:, None]
    return normal, -(normal * a).sum(axis=1), valid


def _sample_triples(rng: np.random.Generator, n: int, count: int) -> NDArray[np.intp]:
    """``count`` triples (count, 3) of distinct indices below ``n`` (n >= 3), uniform over ordered triples."""
    u = (rng.random((3, count)) * np.array([[n], [n - 1], [n - 2]])).astype(np.intp)
    i, j, k = u[0], u[1], u[2]
    j += j >= i
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    k += k >= lo
    k += k >= hi
    return u.T


def fit_plane(
    points: ArrayLike, params: PlaneRansacParams, rng: np.random.Generator
) -> tuple[Plane | None, NDArray[np.bool_]]:
    """RANSAC plane: ``params.iterations`` random three-point planes scored at once (:class:`PlaneSearch`,
    or preemptively with ``params.preemptive_points``).

    Parameters
    ----------
    points : ndarray, shape (n, 3)
    params : PlaneRansacParams
        ``iterations`` (N_p) and ``tolerance_m`` (t_p).
    rng : numpy.random.Generator

    Returns
    -------
    plane : Plane or None
        The plane with most points within ``tolerance_m`` (None for fewer than 3 points).
    inliers : ndarray, shape (n,), bool
    """
    p = check_points(points)
    n = len(p)
    if n < 3:
        return None, np.zeros(n, bool)
    if not (0 < params.preemptive_points < n and params.preemptive_keep < params.iterations):
        return PlaneSearch(p, params, rng).fit(np.arange(n))  # every sample on every point
    idx = _sample_triples(rng, n, params.iterations)
    normal, offset, valid = planes_through(p[idx])
    tol = np.float32(params.tolerance_m)
    normal32 = np.ascontiguousarray(normal.T, dtype=np.float32)  # (3, iterations)
    offset32 = offset.astype(np.float32)
    # preemptive: all samples on a random subset, the best few on all points
    subset = p[rng.choice(n, params.preemptive_points, replace=False)].astype(np.float32)
    counts = np.count_nonzero(np.abs(subset @ normal32 + offset32) <= tol, axis=0)
    counts[~valid] = -1
    shortlist = np.argsort(-counts, kind="stable")[: params.preemptive_keep]
    distance = np.abs(p.astype(np.float32) @ normal32[:, shortlist] + offset32[shortlist])  # (n, shortlist)
    counts = np.count_nonzero(distance <= tol, axis=0)
    counts[~valid[shortlist]] = -1
    column = int(np.argmax(counts))
    best = int(shortlist[column])
    plane = Plane(normal[best], float(offset[best]))
    inliers = distance[:, column] <= tol
    if params.refine and inliers.sum() >= 3:
        refined = _least_squares_plane(p[inliers])
        refined_inliers = refined.distance(p) <= params.tolerance_m
        if refined_inliers.sum() >= inliers.sum():
            plane, inliers = refined, refined_inliers
    return plane, inliers


class PlaneSearch:
    """Plane RANSAC over a pool of points that shrinks from round to round (the hypothesis loop).

    Each :meth:`fit` scores ``params.iterations`` three-point planes, every one on all points of the
    current pool, like :func:`fit_plane`. A sample of the previous round whose three points are all
    still in the pool is kept - given that it survived, it is a uniform sample of the new pool's
    triples, like a fresh one - and its inlier count is brought up to date by subtracting the
    removed points among its inliers (exact: the same float32 distances). Only the other samples are
    drawn anew and scored on the whole pool. ``params.preemptive_points`` is not supported here.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        All points; pools are given as row indices into them.
    params : PlaneRansacParams
    rng : numpy.random.Generator
    """

    def __init__(self, points: ArrayLike, params: PlaneRansacParams, rng: np.random.Generator) -> None:
        self.points = check_points(points)
        # points as (x, y, z, 1) and planes as (normal, offset): a distance is one dot product
        self.lifted = np.hstack((self.points, np.ones((len(self.points), 1)))).astype(np.float32)
        self.params, self.rng = params, rng
        m = params.iterations
        self.triples = np.zeros((m, 3), np.intp)
        self.normals = np.zeros((m, 3))
        self.offsets = np.zeros(m)
        self.valid = np.zeros(m, bool)
        self.planes32 = np.zeros((m, 4), np.float32)
        self.counts = np.full(m, -1, np.int64)
        self.pool = np.zeros(len(self.points), bool)
        self.pool_size = 0
        self.fresh = np.ones(m, bool)  # samples to draw at the next fit

    def _inlier_counts(self, rows: NDArray[np.intp], samples: NDArray[np.intp]) -> NDArray[np.int64]:
        """Points among ``rows`` within tolerance of each plane of ``samples``, (len(samples),) (float32 distances)."""
        distance = self.planes32[samples] @ self.lifted[rows].T  # (samples, rows)
        np.abs(distance, out=distance)
        return _count(distance <= np.float32(self.params.tolerance_m), 1)

    def fit(self, pool: ArrayLike) -> tuple[Plane | None, NDArray[np.bool_]]:
        """The best plane among the pool's points (row indices (k,)); returns it and its inliers (k,) bool.

        Same result contract as :func:`fit_plane` on ``points[pool]``.
        """
        pool = np.asarray(pool, dtype=np.intp)
        if pool.ndim != 1 or (len(pool) and (pool.min() < 0 or pool.max() >= len(self.points))):
            raise ValueError(f"pool: expected row indices of shape (k,) below {len(self.points)}, got shape {pool.shape}")
        k = len(pool)
        if k < 3:
            self.pool[:] = False
            self.pool[pool] = True
            self.pool_size = k
            self.fresh[:] = True
            return None, np.zeros(k, bool)
        tol = np.float32(self.params.tolerance_m)
        in_pool = np.zeros(len(self.points), bool)
        in_pool[pool] = True
        removed = np.flatnonzero(self.pool & ~in_pool)
        if k + len(removed) != self.pool_size:  # the pool grew: no count can be updated
            self.fresh[:] = True
        elif len(removed):  # a sample dies when one of its points left the pool; one whose points are all in is kept
            self.fresh |= ~in_pool[self.triples].all(axis=1)
        keep = np.flatnonzero(~self.fresh)
        if len(keep) and len(removed):
            self.counts[keep] -= self._inlier_counts(removed, keep)
        draw = np.flatnonzero(self.fresh)
        if len(draw):
            triples = pool[_sample_triples(self.rng, k, len(draw))]
            normal, offset, valid = planes_through(self.points[triples])
            self.triples[draw], self.normals[draw], self.offsets[draw], self.valid[draw] = triples, normal, offset, valid
            self.planes32[draw, :3], self.planes32[draw, 3] = normal, offset
            self.counts[draw] = self._inlier_counts(pool, draw)
        self.fresh[:] = False
        self.pool, self.pool_size = in_pool, k
        best = int(np.argmax(np.where(self.valid, self.counts, -1)))
        inliers = np.abs(self.lifted[pool] @ self.planes32[best]) <= tol
        plane = Plane(self.normals[best].copy(), float(self.offsets[best]))
        count = int(np.count_nonzero(inliers))
        if self.params.refine and count >= 3:
            p = self.points[pool]
            refined = _least_squares_plane(p[inliers])
            refined_inliers = np.abs(p @ refined.normal + refined.offset) <= self.params.tolerance_m
            if np.count_nonzero(refined_inliers) >= count:
                plane, inliers = refined, refined_inliers
        return plane, inliers


def _least_squares_plane(points: NDArray[np.float64]) -> Plane:
    """The plane (total least squares) through points (n, 3), n >= 3: normal along the scatter matrix's
    eigenvector of least eigenvalue."""
    centre = points.mean(axis=0)
    r = points - centre
    _, vectors = np.linalg.eigh(r.T @ r)
    normal = vectors[:, 0]
    return Plane(normal, float(-normal @ centre))


# --------------------------------------------------------------------------------------------- cylinders


def surface_normals(points: ArrayLike, neighbours: int) -> NDArray[np.float64]:
    """Unit normals (n, 3): each point's plane through it and its ``neighbours`` nearest neighbours.

    The normal is the principal axis of least variance of the ``neighbours + 1`` points; its sign is
    arbitrary (the Gaussian image is symmetric for this use).
    """
    p = check_points(points)
    n = len(p)
    if n == 0:
        return np.zeros((0, 3))
    k = min(neighbours + 1, n)
    _, idx = cKDTree(p).query(p, k=k)
    idx = np.asarray(idx).reshape(n, k)
    near = p[idx]
    local = near - near.mean(axis=1, keepdims=True)  # (n, k, 3)
    return _least_eigenvectors(local.transpose(0, 2, 1) @ local)  # of the scatter matrices (n, 3, 3)


def _least_eigenvectors(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit eigenvectors (n, 3) of the least eigenvalue of symmetric matrices (n, 3, 3).

    In closed form: the eigenvalue by the trigonometric solution of the characteristic cubic, the
    eigenvector as the longest cross product of two rows of ``a - lambda I`` (which span the plane
    orthogonal to it). Matrices where that is ill-defined (a repeated least eigenvalue) go to
    ``numpy.linalg.eigh``.
    """
    a00, a11, a22 = a[:, 0, 0], a[:, 1, 1], a[:, 2, 2]
    a01, a02, a12 = a[:, 0, 1], a[:, 0, 2], a[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    off = a01**2 + a02**2 + a12**2
    p = np.sqrt(((a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * off) / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b00, b11, b22 = (a00 - q) / safe, (a11 - q) / safe, (a22 - q) / safe
    b01, b02, b12 = a01 / safe, a02 / safe, a12 / safe
    half_det = 0.5 * (b00 * (b11 * b22 - b12**2) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
    phi = np.arccos(np.clip(half_det, -1.0, 1.0)) / 3.0
    least = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    rows = a - least[:, None, None] * np.eye(3)  # (n, 3, 3), rank 2 for a simple least eigenvalue
    candidates = np.stack((_cross(rows[:, 0], rows[:, 1]), _cross(rows[:, 0], rows[:, 2]), _cross(rows[:, 1], rows[:, 2])), axis=1)
    lengths = np.linalg.norm(candidates, axis=2)  # (n, 3)
    pick = np.argmax(lengths, axis=1)
    n = len(a)
    vectors = candidates[np.arange(n), pick]
    longest = lengths[np.arange(n), pick]
    scale = np.maximum(np.abs(rows).max(axis=(1, 2)), 1e-300)
    good = longest > 1e-6 * scale**2
    vectors[good] /= longest[good, None]
    if not good.all():
        vectors[~good] = np.linalg.eigh(a[~good])[1][:, :, 0]
    return vectors


def circle_through(
    x1: ArrayLike, y1: ArrayLike, x2: ArrayLike, y2: ArrayLike, x3: ArrayLike, y3: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Circles through three 2-D points, elementwise over arrays, by the paper's formula.

    ``x_c = [(y3-y2)(x1²+y1²) + (y1-y3)(x2²+y2²) + (y2-y1)(x3²+y3²)] / 2δ``,
    ``y_c = [(x3-x2)(x1²+y1²) + (x1-x3)(x2²+y2²) + (x2-x1)(x3²+y3²)] / 2δ`` (up to the sign of δ, see
    below), ``δ = x1(y3-y2) + x2(y1-y3) + x3(y2-y1)``; the radius is the distance from the centre to
    the first point.

    The paper prints ``y_c`` with the sign that belongs to ``-δ``; the centre returned here is the
    one equidistant from the three points (its ``y_c`` numerator over ``-2δ``).

    Returns
    -------
    xc, yc, radius, delta : ndarray
        Centres, radii and δ; collinear triples (δ = 0) give infinite centres and radii.
    """
    x1, y1, x2, y2, x3, y3 = (np.asarray(v, dtype=float) for v in (x1, y1, x2, y2, x3, y3))
    s1, s2, s3 = x1**2 + y1**2, x2**2 + y2**2, x3**2 + y3**2
    delta = x1 * (y3 - y2) + x2 * (y1 - y3) + x3 * (y2 - y1)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = ((y3 - y2) * s1 + (y1 - y3) * s2 + (y2 - y1) * s3) / (2.0 * delta)
        yc = -((x3 - x2) * s1 + (x1 - x3) * s2 + (x2 - x1) * s3) / (2.0 * delta)
    xc = np.where(delta == 0, np.inf, xc)
    yc = np.where(delta == 0, np.inf, yc)
    radius = np.hypot(x1 - xc, y1 - yc)
    return xc, yc, radius, delta


def facing_camera(
    points: ArrayLike, axis: ArrayLike, centre: ArrayLike, camera_position: ArrayLike
) -> NDArray[np.bool_]:
    """True for points (n, 3) on the half of a cylinder that is turned towards the camera.

    The paper's test: the point must lie on the camera's side of the plane spanned by the axis and
    the vector orthogonal to both the axis and the viewing direction (from the camera to the axis
    point ``centre``). That plane's normal is the viewing direction's component orthogonal to the axis.
    """
    p = check_points(points)
    a = check_vector(axis, 3, "axis")
    a = a / np.linalg.norm(a)
    c = check_vector(centre, 3, "centre")
    to_camera = check_vector(camera_position, 3, "camera_position") - c
    side = _cross(a, to_camera)  # orthogonal to the axis and to the viewing direction
    normal = _cross(side, a)  # in the plane of axis and viewing direction, orthogonal to the axis, towards the camera
    return (p - c) @ normal > 0


def _axis_candidates(
    normals: NDArray[np.float64], params: CylinderRansacParams, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Distinct axes (a, 3), best supported first, and their Gaussian-image supports (a, n), bool."""
    n = len(normals)
    if n < 2:
        return np.zeros((0, 3)), np.zeros((0, n), bool)
    i = rng.integers(0, n, params.axis_iterations)
    j = rng.integers(0, n - 1, params.axis_iterations)
    j = j + (j >= i)
    axes = _cross(normals[i], normals[j])
    length = np.linalg.norm(axes, axis=1)
    sin_tol = np.sin(np.radians(params.axis_tolerance_deg))
    valid = length > sin_tol  # two nearly parallel normals (one plane) define no great circle
    axes = axes[valid] / length[valid, None]
    if len(axes) == 0:
        return np.zeros((0, 3)), np.zeros((0, n), bool)
    cosines = normals.astype(np.float32) @ axes.T.astype(np.float32)  # (n, a)
    support = np.abs(cosines, out=cosines) <= np.float32(sin_tol)
    counts = _count(support, 0)
    order = np.argsort(-counts, kind="stable")
    ranked = axes[order]
    cos_sep = np.cos(np.radians(params.axis_separation_deg))
    # greedy, best supported first: an axis is taken unless one taken before lies within the separation
    close = np.abs(ranked @ ranked.T) > cos_sep  # (v, v); the diagonal is True
    blocked = np.zeros(len(order), bool)
    chosen: list[int] = []
    while len(chosen) < params.max_axes:
        first = int(np.argmin(blocked))  # the best supported axis not yet blocked
        if blocked[first]:
            break
        chosen.append(first)
        blocked |= close[first]
        blocked[first] = True
    picked = order[chosen]
    return axes[picked], support[:, picked].T


@dataclass(frozen=True)
class AxisCandidate:
    """One axis of the Gaussian image with the best cylinder found around it (None if no circle fits)."""

    axis: NDArray[np.float64]
    cylinder: Cylinder | None
    count: int


def _circle_basis(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """Orthonormal bases (..., 3, 2) of the planes orthogonal to unit axes (..., 3)."""
    axis = np.asarray(axis, dtype=float)
    helper = np.eye(3)[np.argmin(np.abs(axis), axis=-1)]
    e1 = _cross(axis, helper)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    return np.stack((e1, _cross(axis, e1)), axis=-1)


_DENSE_LINKS = 256  # up to this many points, link components by label propagation (faster than a k-d tree)
_FAR = 1.0e3  # m: where padding points and circles are put so that they never meet


@dataclass(frozen=True)
class _CircleNeighbours:
    """Which projected points can share a circle of radius at most ``max_radius_m`` (within ``2 max_radius_m``).

    The neighbours of point i of axis a are ``neighbour_list[first[a, i] : first[a, i] + degree[a, i]]``;
    ``seed_list[a, :n_seeds[a]]`` are axis a's points with two neighbours or more (the seeds).
    """

    near: NDArray[np.bool_]  # (a, s, s)
    near32: NDArray[np.float32]  # the same as float32, for the bound's neighbour counts (one product per batch)
    degree: NDArray[np.int32]  # (a, s)
    seed_ok: NDArray[np.bool_]  # (a, s)
    n_seeds: NDArray[np.intp]  # (a,)
    seed_list: NDArray[np.intp]  # (a, s)
    neighbour_list: NDArray[np.intp]
    first: NDArray[np.intp]  # (a, s)


def _circle_neighbours(qx: NDArray[np.float32], qy: NDArray[np.float32], valid: NDArray[np.bool_], max_radius_m: float) -> _CircleNeighbours:
    """Neighbour lists of projected points (a, s) (``valid`` marks real ones; padding is far from all)."""
    n_axes, s = valid.shape
    dx = qx[:, :, None] - qx[:, None, :]
    dy = qy[:, :, None] - qy[:, None, :]
    near = dx * dx + dy * dy <= np.float32((2.0 * max_radius_m) ** 2)  # (a, s, s)
    near &= valid[:, :, None]
    near[:, np.arange(s), np.arange(s)] = False
    degree = _count(near, 2)
    seed_ok = degree >= 2
    return _CircleNeighbours(
        near=near,
        near32=near.astype(np.float32),
        degree=degree,
        seed_ok=seed_ok,
        n_seeds=seed_ok.sum(axis=1),
        seed_list=np.argsort(~seed_ok, axis=1, kind="stable"),  # row a: the seeds of axis a first
        neighbour_list=np.flatnonzero(near) % s,
        first=(np.cumsum(degree, axis=None) - degree.ravel()).reshape(n_axes, s),
    )


def _draw_triples(rng: np.random.Generator, nb: _CircleNeighbours, ax: NDArray[np.intp],
                  batch: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """``batch`` triples (i, j, k) (na, b) for each axis in ``ax``: a random seed i and two distinct of its neighbours."""
    r = (rng.random((len(ax), batch)) * nb.n_seeds[ax, None]).astype(np.int32)
    i = nb.seed_list[ax[:, None], r]  # (na, b)
    deg = nb.degree[ax[:, None], i]
    rj = (rng.random((len(ax), batch)) * deg).astype(np.int32)
    rk = (rng.random((len(ax), batch)) * (deg - 1)).astype(np.int32)
    rk = rk + (rk >= rj)
    start = nb.first[ax[:, None], i]
    return i, nb.neighbour_list[start + rj], nb.neighbour_list[start + rk]


def _circle_inliers(
    xc: NDArray[np.float64],
    yc: NDArray[np.float64],
    radius: NDArray[np.float64],
    lifted_t: NDArray[np.float32],
    camera_2d: NDArray[np.float32],
    params: CylinderRansacParams,
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Score circles (na, b) on the lifted points (na, 4, s): the circles in range first, and their inliers.

    Returns
    -------
    inliers : ndarray, shape (na, keep, s), bool
        Points within ``tolerance_m`` of each kept circle (and, with ``camera_facing``, on its camera side).
    centres : ndarray, shape (na, keep, 2)
    radii : ndarray, shape (na, keep)
        Zero for padding circles (an axis with fewer circles in range than the most of any axis).
    """
    tol = params.tolerance_m
    ok = np.isfinite(radius) & (radius >= params.min_radius_m) & (radius <= params.max_radius_m)  # (na, b)
    # keep only the circles in range, the same number for every axis (padding circles score nothing)
    keep = max(int(ok.sum(axis=1).max()), 1)
    order = np.argsort(~ok, axis=1, kind="stable")[:, :keep]
    ok = np.take_along_axis(ok, order, axis=1)
    xc, yc, radius = (np.where(ok, np.take_along_axis(v, order, axis=1), 0.0) for v in (xc, yc, radius))
    c = np.stack((xc, yc), axis=-1)  # (na, b, 2)
    # annulus: | |q - c|^2 - (r^2 + t^2) | <= 2 r t, scaled to |.| <= 1; padding circles: 2 (never)
    width = np.where(ok, 2.0 * radius * tol, 1.0)
    cc = (c**2).sum(-1) - radius**2 - tol**2
    ring = np.stack((-2.0 * xc, -2.0 * yc, np.ones_like(xc), np.where(ok, cc, 2.0)), axis=-1) / width[:, :, None]
    if params.camera_facing:
        # facing: (q - c) . (camera - c) > 0; padding circles: -1 (never)
        towards = camera_2d[:, None, :] - c  # (na, b, 2)
        face = np.concatenate((towards, np.zeros_like(xc)[:, :, None],
                               np.where(ok, -(c * towards).sum(-1), -1.0)[:, :, None]), axis=-1)
        both = np.matmul(np.concatenate((ring, face), axis=1).astype(np.float32), lifted_t)  # (na, 2b, s)
        annulus = both[:, :keep]
        np.abs(annulus, out=annulus)
        inliers = annulus <= 1.0
        inliers &= both[:, keep:] > 0.0
    else:
        inliers = np.abs(np.matmul(ring.astype(np.float32), lifted_t)) <= 1.0
    return inliers, c, radius


def _circles_needed(nb: _CircleNeighbours, ax: NDArray[np.intp], best_inliers: NDArray[np.bool_], log_fail: float) -> NDArray[np.float64]:
    """The adaptive RANSAC bound (na,): circles needed for each axis in ``ax`` given its best circle's inliers (na, s).

    P(three inliers) = mean over seeds of P(seed inlier) P(two of its neighbours inliers).
    """
    inner = np.matmul(nb.near32[ax], best_inliers[:, :, None].astype(np.float32))[:, :, 0].astype(float)  # (na, s)
    d = nb.degree[ax].astype(float)
    good = best_inliers & nb.seed_ok[ax]
    term = np.where(good, inner / np.maximum(d, 1) * np.maximum(inner - 1, 0) / np.maximum(d - 1, 1), 0.0)
    probability = term.sum(axis=1) / np.maximum(nb.n_seeds[ax], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(probability >= 1.0, 0.0, log_fail / np.log1p(-np.minimum(probability, 1 - 1e-12)))


def _best_circles(
    q: NDArray[np.float32],
    valid: NDArray[np.bool_],
    camera_2d: NDArray[np.float32],
    params: CylinderRansacParams,
    rng: np.random.Generator,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """Circle RANSAC for many axes at once on their projected points ``q`` (a, s, 2) (``valid`` (a, s) marks real points).

    Only triples that can lie on a circle of radius at most ``max_radius_m`` are drawn: the first
    point at random, the other two among the points within ``2 max_radius_m`` of it (any other
    triple has a larger circle and would be rejected). ``circle_batch`` circles per axis are scored
    at once; an axis stops when ``circle_iterations`` (at most ``C(m, 3)``) are spent or when the
    adaptive bound at ``circle_confidence`` is reached, using the probability of drawing three
    inliers under this scheme.

    Returns
    -------
    counts : ndarray, shape (a,)
        Inliers (among the axis' points) of each axis' best circle; 0 when none fits.
    centres : ndarray, shape (a, 2)
    radii : ndarray, shape (a,)
    """
    n_axes, s = valid.shape
    counts = np.zeros(n_axes, np.intp)
    centres = np.zeros((n_axes, 2))
    radii = np.zeros(n_axes)
    if n_axes == 0 or s < 3:
        return counts, centres, radii
    m = valid.sum(axis=1)
    # coordinates relative to each axis' mean point (float32 keeps its precision near the origin)
    origin = (np.where(valid[:, :, None], q, 0).sum(axis=1) / np.maximum(m, 1)[:, None]).astype(np.float32)  # (a, 2)
    q = np.where(valid[:, :, None], q - origin[:, None, :], np.float32(_FAR))  # padding far from every circle
    camera_2d = camera_2d - origin
    qx, qy = np.ascontiguousarray(q[:, :, 0]), np.ascontiguousarray(q[:, :, 1])
    nb = _circle_neighbours(qx, qy, valid, params.max_radius_m)
    qx64, qy64 = qx.astype(float), qy.astype(float)
    budget = np.array([min(params.circle_iterations, comb(int(k), 3)) for k in m])
    active = nb.n_seeds > 0
    tried = np.zeros(n_axes, np.int64)
    best_inliers = np.zeros((n_axes, s), bool)
    # each point as (x, y, x^2 + y^2, 1): a circle's annulus test and its camera-facing test are then
    # both linear in it, and all circles of a batch are scored by one matrix product
    lifted = np.concatenate((q, (q**2).sum(-1, keepdims=True), np.ones_like(q[:, :, :1])), axis=2)
    lifted_t = np.ascontiguousarray(lifted.transpose(0, 2, 1))  # (a, 4, s)
    log_fail = np.log(max(1.0 - params.circle_confidence, 1e-300))
    batch = params.circle_batch
    while np.any(active):
        ax = np.flatnonzero(active)
        i, j, k = _draw_triples(rng, nb, ax, batch)
        rows = ax[:, None]
        xc, yc, radius, _ = circle_through(qx64[rows, i], qy64[rows, i], qx64[rows, j], qy64[rows, j], qx64[rows, k], qy64[rows, k])
        inliers, c, rad = _circle_inliers(xc, yc, radius, lifted_t[ax], camera_2d[ax], params)
        batch_counts = _count(inliers, 2)  # (na, b)
        best = np.argmax(batch_counts, axis=1)
        top = batch_counts[np.arange(len(ax)), best]
        for row in np.flatnonzero(top > counts[ax]):
            axis_index = ax[row]
            counts[axis_index] = top[row]
            centres[axis_index] = c[row, best[row]] + origin[axis_index]
            radii[axis_index] = rad[row, best[row]]
            best_inliers[axis_index] = inliers[row, best[row], :]
        tried[ax] += batch
        done = tried[ax] >= budget[ax]
        if params.circle_confidence < 1.0:
            done |= (counts[ax] >= 3) & (tried[ax] >= _circles_needed(nb, ax, best_inliers[ax], log_fail))
        active[ax[done]] = False
    return counts, centres, radii


def _search_axes(
    axes: NDArray[np.float64],
    points: NDArray[np.float64],
    camera: NDArray[np.float64],
    params: CylinderRansacParams,
    rng: np.random.Generator,
    supports: NDArray[np.bool_],
    count: bool = True,
) -> list[AxisCandidate]:
    """The best circle around each of ``axes`` (a, 3) among the points (n, 3) its normals support (``supports`` (n, a)).

    Each candidate's ``count`` is its cylinder's inliers among ``points`` (within tolerance, facing
    the camera, normal on the axis' great circle); with ``count=False`` it is left 0 (the caller
    counts them itself).
    """
    n_axes = len(axes)
    if n_axes == 0:
        return []
    cap = params.circle_sample_points if params.circle_sample_points > 0 else len(points)
    # each axis' candidates: all its supporting points, or ``cap`` of them drawn at random (the
    # supporting points with the smallest random keys), in the order of the points
    sizes = supports.sum(axis=0)
    width = int(max(3, min(cap, sizes.max())))
    keys = np.where(supports.T, rng.random((n_axes, len(points))), 2.0)  # (a, n); 2: not a candidate
    if width < len(points):
        chosen = np.argpartition(keys, width - 1, axis=1)[:, :width]
    else:
        chosen = np.broadcast_to(np.arange(len(points)), (n_axes, len(points)))
    valid = np.take_along_axis(keys, chosen, axis=1) < 2.0
    index = np.sort(np.where(valid, chosen, len(points)), axis=1)  # candidates first, in point order
    valid = index < len(points)
    index = np.where(valid, index, 0)
    bases = _circle_basis(axes)  # (a, 3, 2)
    q = np.einsum("asi,aid->asd", points[index], bases).astype(np.float32)
    camera_2d = np.einsum("i,aid->ad", camera, bases).astype(np.float32)
    counts, centres_2d, radii = _best_circles(q, valid, camera_2d, params, rng)
    found = []
    centres = np.einsum("aid,ad->ai", bases, centres_2d)
    cylinders = [Cylinder(axes[a].copy(), centres[a], float(radii[a])) for a in range(n_axes)]
    totals = (_many_cylinder_inliers(cylinders, points, camera, params) & supports).sum(axis=0) if count else np.zeros(n_axes, int)
    for a in range(n_axes):
        if counts[a] == 0:
            found.append(AxisCandidate(axes[a], None, 0))
        else:
            found.append(AxisCandidate(axes[a], cylinders[a], int(totals[a])))
    return found


def cylinder_candidates(
    points: ArrayLike,
    camera_position: ArrayLike,
    params: CylinderRansacParams,
    rng: np.random.Generator,
    normals: ArrayLike | None = None,
    must_beat: int = 0,
) -> list[AxisCandidate]:
    """Stage 1 and 2 of the cylinder search: the best cylinder around each of up to ``max_axes`` axes.

    Axes whose Gaussian-image support is not above ``must_beat`` are skipped (their cylinders
    cannot have more inliers). See :func:`fit_cylinder` for the parameters.
    """
    p = check_points(points)
    camera = check_vector(camera_position, 3, "camera_position")
    if len(p) < 3:
        return []
    normals = surface_normals(p, params.normal_neighbours) if normals is None else check_array(normals, p.shape, "normals")
    axes, supports = _axis_candidates(normals, params, rng)
    keep = supports.sum(axis=1) > must_beat  # an axis' support bounds its cylinders' inliers
    return _search_axes(axes[keep], p, camera, params, rng, supports[keep].T)


def fit_cylinder(
    points: ArrayLike,
    camera_position: ArrayLike,
    params: CylinderRansacParams,
    rng: np.random.Generator,
    normals: ArrayLike | None = None,
    must_beat: int = 0,
) -> tuple[Cylinder | None, NDArray[np.bool_]]:
    """Two-stage RANSAC cylinder through the Gaussian image (see the module docstring).

    Parameters
    ----------
    points : ndarray, shape (n, 3)
    camera_position : ndarray, shape (3,)
        The viewpoint in the points' frame, for the camera-facing test.
    params : CylinderRansacParams
    rng : numpy.random.Generator
    normals : ndarray, shape (n, 3), optional
        Surface normals of ``points``; computed by :func:`surface_normals` when omitted.
    must_beat : int
        Only a cylinder with more inliers than this is of interest: axes with no more support are
        skipped (exact, since a circle's inliers are among its axis' support).

    Returns
    -------
    cylinder : Cylinder or None
        The cylinder with most inliers (None if none beats ``must_beat`` or has a radius in range).
    inliers : ndarray, shape (n,), bool
        Points within ``tolerance_m`` of it, on its camera-facing half, whose normals support its axis.
    """
    p = check_points(points)
    camera = check_vector(camera_position, 3, "camera_position")
    normals = surface_normals(p, params.normal_neighbours) if normals is None and len(p) >= 3 else normals
    candidates = cylinder_candidates(p, camera, params, rng, normals, must_beat)
    best = max(candidates, key=lambda c: c.count, default=None)
    if best is None or best.cylinder is None or best.count <= must_beat:
        return None, np.zeros(len(p), bool)
    return best.cylinder, _cylinder_inliers(best.cylinder, p, np.asarray(normals, dtype=float), camera, params)


@dataclass
class HypothesisTimings:
    """Wall time spent, s: in plane RANSAC (with X-means), in cylinder RANSAC (with normals), in joining
    faces (:func:`merge_faces`), in total; the total in CPU time of the process; the number of rounds of
    the loop."""

    planes_s: float = 0.0
    cylinders_s: float = 0.0
    merge_s: float = 0.0
    total_s: float = 0.0
    cpu_s: float = 0.0
    rounds: int = 0

    @contextmanager
    def timed(self, name: str, cpu: str | None = None) -> Iterator[None]:
        """Add the block's wall time, s, to the field ``name`` (and its process CPU time to the field ``cpu``)."""
        wall, process = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            setattr(self, name, getattr(self, name) + time.perf_counter() - wall)
            if cpu is not None:
                setattr(self, cpu, getattr(self, cpu) + time.process_time() - process)


@dataclass(frozen=True)
class HypothesisSet:
    """Hypotheses ordered by decreasing size, and the time their search took."""

    hypotheses: tuple[Hypothesis, ...]
    timings: HypothesisTimings = field(default_factory=HypothesisTimings)

    def __len__(self) -> int:
        return len(self.hypotheses)

    def __iter__(self):
        return iter(self.hypotheses)

    def __getitem__(self, k: int) -> Hypothesis:
        return self.hypotheses[k]

    def labels(self, n: int) -> NDArray[np.intp]:
        """Hypothesis index (n,) of each of the ``n`` input points, -1 for points in none."""
        out = np.full(n, -1, np.intp)
        for k, h in enumerate(self.hypotheses):
            out[h.indices] = k
        return out


def _plane_coordinates(points: NDArray[np.float64], normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """In-plane coordinates (n, 2) of points on a plane with unit ``normal`` (the basis of :func:`_circle_basis`)."""
    nx, ny, nz = (float(v) for v in normal)
    k = min(range(3), key=lambda i: abs((nx, ny, nz)[i]))  # the helper axis least aligned with the normal
    hx, hy, hz = (1.0 if i == k else 0.0 for i in range(3))
    ax, ay, az = ny * hz - nz * hy, nz * hx - nx * hz, nx * hy - ny * hx
    length = (ax * ax + ay * ay + az * az) ** 0.5
    ax, ay, az = ax / length, ay / length, az / length
    bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
    return points @ np.array([[ax, bx], [ay, by], [az, bz]])


class AxisSearch:
    """The cylinder half of each round of :func:`find_hypotheses`: branch and bound over the Gaussian image's axes.

    The axes are drawn once (or every round without ``params.reuse``) from the normals of the points
    still in the pool. An axis' support among the pool bounds the inliers of any cylinder around it,
    and a cylinder found earlier only loses inliers as points are removed (its inliers in the pool are
    its inliers among all points, restricted to the pool), so each round searches only the axes whose
    bound beats the best known count, all at once.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        All input points, m.
    normals : ndarray, shape (N, 3)
        Their unit surface normals.
    camera : ndarray, shape (3,)
        The viewpoint, in the points' frame.
    params : CylinderRansacParams
    rng : numpy.random.Generator
        Shared with the rest of the loop (the draws happen in the same order as the loop's).
    """

    def __init__(self, points: NDArray[np.float64], normals: NDArray[np.float64], camera: NDArray[np.float64],
                 params: CylinderRansacParams, rng: np.random.Generator) -> None:
        self.points, self.normals, self.camera, self.params, self.rng = points, normals, camera, params, rng
        self._sin_tol = np.sin(np.radians(params.axis_tolerance_deg))
        self.axes: NDArray[np.float64] | None = None  # the Gaussian image's distinct axes (a, 3)

    def _draw_axes(self, remaining: NDArray[np.intp]) -> None:
        self.axes, _ = _axis_candidates(self.normals[remaining], self.params, self.rng)
        self._support_all = np.abs(self.normals @ self.axes.T) <= self._sin_tol  # (N, a)
        self._searched = np.zeros(len(self.axes), bool)  # axes whose best cylinder is known
        self._cylinders: list[Cylinder | None] = [None] * len(self.axes)
        self._masks = np.zeros((len(self.points), len(self.axes)), bool)  # a searched axis' cylinder's inliers among all points

    def _search(self, todo: NDArray[np.intp], pool: NDArray[np.float64], support: NDArray[np.bool_]) -> None:
        """Find the best cylinder around each axis in ``todo`` and its inliers among all points."""
        candidates = _search_axes(self.axes[todo], pool, self.camera, self.params, self.rng, support[:, todo], count=False)
        self._searched[todo] = True
        self._masks[:, todo] = False
        hits = [i for i, c in enumerate(candidates) if c.cylinder is not None]
        for i, c in enumerate(candidates):
            self._cylinders[todo[i]] = c.cylinder
        if hits:
            columns = todo[hits]
            self._masks[:, columns] = _many_cylinder_inliers([candidates[i].cylinder for i in hits], self.points, self.camera,
                                                             self.params) & self._support_all[:, columns]

    def best(self, remaining: NDArray[np.intp], must_beat: int) -> tuple[Cylinder | None, NDArray[np.bool_], int]:
        """The cylinder with most inliers among the pool ``remaining`` (n,) if it has more than ``must_beat``.

        Returns
        -------
        cylinder : Cylinder or None
        inliers : ndarray, shape (n,), bool
            Its inliers among the pool (all False without a cylinder).
        axis : int
            Its axis' index (for :meth:`forget`), -1 without axes.
        """
        if self.axes is None or not self.params.reuse:
            self._draw_axes(remaining)
        support = self._support_all[remaining]
        bound = np.where(self._searched, _count(self._masks[remaining], 0), _count(support, 0))
        best_count = max(must_beat, int(bound[self._searched].max(initial=0)))
        # every axis not yet searched whose support could beat the best, searched at once
        todo = np.flatnonzero(~self._searched & (bound > best_count))
        if len(todo):
            self._search(todo, self.points[remaining], support)
        pool_masks = self._masks[remaining]
        counts = _count(pool_masks, 0)
        best_k = int(np.argmax(counts)) if len(counts) else -1
        if best_k >= 0 and counts[best_k] > must_beat:
            return self._cylinders[best_k], pool_masks[:, best_k], best_k
        return None, np.zeros(len(remaining), bool), best_k

    def forget(self, axis: int) -> None:
        """The cylinder of ``axis`` was taken: the same axis may hold another, search it again when it can win."""
        self._searched[axis] = False
        self._masks[:, axis] = False


# ------------------------------------------------------------------------------------------ point colours


@dataclass(frozen=True)
class PointColours:
    """The colour of each point: the hue histogram of its image window.

    Attributes
    ----------
    histograms : ndarray, shape (n, bins)
        Hue histograms weighted by saturation, each summing to 1 (zeros where unknown).
    known : ndarray, shape (n,), bool
        Whether enough of the window's pixels carry hue (``colour_min_coloured``).
    """

    histograms: NDArray[np.float64]
    known: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.known)

    def mean(self, indices: NDArray[np.intp]) -> NDArray[np.float64] | None:
        """The mean histogram (bins,) of the known points among ``indices``, None when none is known."""
        known = indices[self.known[indices]]
        return self.histograms[known].mean(axis=0) if len(known) else None


def point_colours(image_rgb: ArrayLike, uv: ArrayLike, params: HypothesisParams = HypothesisParams()) -> PointColours:
    """The colours of points seen at ``uv`` (n, 2) px in ``image_rgb`` (h, w, 3) uint8 (see :class:`PointColours`).

    Each pixel of a point's ``(2 colour_window_px + 1)``-square window that is saturated and bright enough
    adds its saturation to its hue's bin (box sums over per-bin integral images: one pass per image).
    """
    image = np.asarray(image_rgb)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image_rgb: expected shape (h, w, 3), got {image.shape}")
    uv = check_array(uv, ("n", 2), "uv")
    hsv = cv2.cvtColor(image.astype(np.uint8), cv2.COLOR_RGB2HSV)
    hue = hsv[..., 0].astype(np.float64) / 180.0  # OpenCV's 8-bit hue runs 0..179
    saturation = hsv[..., 1].astype(np.float64) / 255.0
    coloured = (saturation >= params.colour_min_saturation) & (hsv[..., 2] >= params.colour_min_value * 255.0)
    bins = params.colour_bins
    hue_bin = np.minimum((hue * bins).astype(np.intp), bins - 1)
    h, w = hue.shape
    r = params.colour_window_px
    u = np.clip(np.rint(uv[:, 0]).astype(np.intp), 0, w - 1)
    v = np.clip(np.rint(uv[:, 1]).astype(np.intp), 0, h - 1)
    u0, u1 = np.maximum(u - r, 0), np.minimum(u + r + 1, w)
    v0, v1 = np.maximum(v - r, 0), np.minimum(v + r + 1, h)

    def box(values: NDArray[np.float64]) -> NDArray[np.float64]:
        total = cv2.integral(values.astype(np.float64))  # (h + 1, w + 1)
        return np.maximum(total[v1, u1] - total[v0, u1] - total[v1, u0] + total[v0, u0], 0.0)  # no rounding below 0

    histograms = np.stack([box(np.where(coloured & (hue_bin == b), saturation, 0.0)) for b in range(bins)], axis=1)
    area = (u1 - u0) * (v1 - v0)
    known = box(coloured.astype(np.float64)) >= params.colour_min_coloured * area
    sums = histograms.sum(axis=1)
    known &= sums > 0
    histograms = np.where(known[:, None], histograms / np.where(sums > 0, sums, 1.0)[:, None], 0.0)
    return PointColours(histograms, known)


def hellinger(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64] | float:
    """Hellinger distance (0..1) of normalised histograms along the last axis (broadcasting)."""
    overlap = np.sum(np.sqrt(np.asarray(a, dtype=float) * np.asarray(b, dtype=float)), axis=-1)
    return np.sqrt(np.maximum(1.0 - overlap, 0.0))


def _colour_halves(group: NDArray[np.intp], points: NDArray[np.float64], colours: PointColours, params: HypothesisParams,
                   iterations: int) -> tuple[NDArray[np.intp], NDArray[np.intp]] | None:
    """``group`` in two of clearly different colour, or None.

    2-means of the known points' square-root histograms (Euclidean there is Hellinger), seeded
    deterministically by the point farthest from the mean and the one farthest from that; then every
    point takes the side most of its ``colour_neighbours`` nearest known points (3-D) hold. Accepted when
    both sides have ``min_points`` and their mean histograms lie ``colour_split_distance`` apart.
    """
    known = group[colours.known[group]]
    if len(known) < 2 * params.min_points:
        return None
    x = np.sqrt(colours.histograms[known])
    first = x[np.argmax(((x - x.mean(axis=0)) ** 2).sum(axis=1))]
    centres = np.stack((first, x[np.argmax(((x - first) ** 2).sum(axis=1))]))
    side = np.zeros(len(x), np.intp)
    for _ in range(iterations):
        side = np.argmin(((x[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2), axis=1)
        if side.min() == side.max():
            return None
        moved = np.stack((x[side == 0].mean(axis=0), x[side == 1].mean(axis=0)))
        if np.allclose(moved, centres):
            break
        centres = moved
    k = min(params.colour_neighbours, len(known))
    _, nearest = cKDTree(points[known]).query(points[group], k)
    nearest = np.asarray(nearest).reshape(len(group), k)
    label = side[nearest].mean(axis=1) > 0.5
    a, b = group[~label], group[label]
    if min(len(a), len(b)) < params.min_points:
        return None
    mean_a, mean_b = colours.mean(a), colours.mean(b)
    if mean_a is None or mean_b is None or hellinger(mean_a, mean_b) < params.colour_split_distance:
        return None
    return a, b


def colour_split(group: NDArray[np.intp], points: NDArray[np.float64], colours: PointColours,
                 params: HypothesisParams = HypothesisParams(), iterations: int = 20) -> list[NDArray[np.intp]]:
    """``group`` (indices into ``points`` (N, 3) and ``colours``) split in halves of clearly different colour
    (:func:`_colour_halves`) until no half splits again; ``[group]`` when it is of one colour."""
    stack, out = [np.asarray(group, dtype=np.intp)], []
    while stack:
        g = stack.pop()
        halves = _colour_halves(g, points, colours, params, iterations)
        if halves is None:
            out.append(g)
        else:
            stack.extend(halves[::-1])
    return out


def _plane_pieces(members: NDArray[np.intp], plane: Plane, points: NDArray[np.float64], params: HypothesisParams,
                  xmeans_params: XMeansParams, colours: PointColours | None = None, edge_chains: bool = False
                  ) -> list[NDArray[np.intp]]:
    """A plane's inliers ``members`` (rows of ``points`` (N, 3)) as object pieces: X-means clusters (or the inliers
    without far points), each split into linked chains of at least ``min_points``.

    With ``colours`` (and ``colour_split``), each cluster is first split where its points' colours part
    (:func:`colour_split`); the parts of a split cluster are then chained with ``colour_link_m``.
    With ``edge_chains``, when no cluster gives a piece, the inliers without far points give their linked chains.
    """
    if params.split_planes:
        clusters = xmeans(_plane_coordinates(points[members], plane.normal), xmeans_params, xmeans_params.min_cluster_points)
        groups = [members[clusters.labels == k] for k in range(len(clusters))]
    else:
        groups = [members[_drop_far(points[members], xmeans_params)]]
    if colours is None or not params.colour_split:
        pieces = [piece for group in groups for piece in _pieces(group, points, params)]
        if not pieces and edge_chains and params.split_planes:
            # a uniform object's points lie on its edges: lines that X-means cuts into pieces each under min_points
            pieces = _pieces(members[_drop_far(points[members], xmeans_params)], points, params)
        return pieces
    pieces = []
    for group in groups:
        parts = colour_split(group, points, colours, params, xmeans_params.kmeans_iterations)
        link_m = params.link_m if len(parts) == 1 else params.colour_link_m
        pieces.extend(piece for part in parts for piece in _pieces(part, points, params, link_m))
    return pieces


def _cylinder_pieces(members: NDArray[np.intp], points: NDArray[np.float64], params: HypothesisParams,
                     xmeans_params: XMeansParams) -> list[NDArray[np.intp]]:
    """A cylinder's inliers ``members`` without far points, split into linked chains of at least ``min_points``."""
    return _pieces(members[_drop_far(points[members], xmeans_params)], points, params)


def find_hypotheses(
    points: ArrayLike,
    camera_position: ArrayLike,
    rng: np.random.Generator,
    plane: PlaneRansacParams = PlaneRansacParams(),
    cylinder: CylinderRansacParams = CylinderRansacParams(),
    xmeans_params: XMeansParams = XMeansParams(),
    params: HypothesisParams = HypothesisParams(),
    colours: PointColours | None = None,
    edge_chains: bool = False,
) -> HypothesisSet:
    """Object hypotheses among 3-D points: the paper's loop of plane and cylinder RANSAC.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        Stereo points, m (any frame; the camera-facing test needs ``camera_position`` in the same).
    camera_position : ndarray, shape (3,)
        Where the camera is, in the frame of ``points``.
    rng : numpy.random.Generator
        The only source of randomness: same seed, same hypotheses.
    plane, cylinder, xmeans_params, params
        The tunables (paper values by default).
    colours : PointColours, optional
        The points' colours (:func:`point_colours`, one per point): with ``params.colour_split`` a plane's
        object pieces are split where colours part, and faces of clearly different colour are not joined.
    edge_chains : bool
        The points include the edge points of uniform regions (issue 18, :mod:`skills.vision.regions`): a plane
        whose X-means clusters are all under ``min_points`` gives the linked chains of its inliers instead
        (a uniform box's silhouette edges are lines X-means cuts short), if ``params.edge_chains``. Off, the paper's
        loop is unchanged.

    Returns
    -------
    HypothesisSet
        Hypotheses ordered by decreasing number of points, each with at least ``params.min_points``
        points; no point belongs to two. Each round keeps the surface (plane or cylinder) with most
        inliers and removes all of them from the pool; a plane's inliers become one hypothesis per
        X-means cluster with at least ``min_points`` points (outliers and small clusters are dropped).
        Normals are computed once, on all points. With ``params.merge_faces``, hypotheses that are
        faces of one convex object are then joined (:func:`merge_faces`).
    """
    p = check_points(points)
    camera = check_vector(camera_position, 3, "camera_position")
    edge_chains = edge_chains and params.edge_chains
    if colours is not None and len(colours) != len(p):
        raise ValueError(f"colours: expected one per point ({len(p)}), got {len(colours)}")
    timings = HypothesisTimings()
    found: list[Hypothesis] = []
    rounds: list[int] = []  # the round each hypothesis came from
    with timings.timed("total_s", cpu="cpu_s"):
        axis_search = None
        if params.cylinders and len(p) >= 3:
            with timings.timed("cylinders_s"):
                axis_search = AxisSearch(p, surface_normals(p, cylinder.normal_neighbours), camera, cylinder, rng)
        remaining = np.arange(len(p))
        planes = PlaneSearch(p, plane, rng) if plane.reuse_samples and plane.preemptive_points == 0 else None
        while len(remaining) >= params.min_points:
            if params.max_hypotheses and len(found) >= params.max_hypotheses:
                break
            timings.rounds += 1
            with timings.timed("planes_s"):
                best_plane, plane_inliers = planes.fit(remaining) if planes is not None else fit_plane(p[remaining], plane, rng)
            plane_count = int(plane_inliers.sum())
            cyl, cyl_inliers = None, np.zeros(len(remaining), bool)
            if axis_search is not None:
                with timings.timed("cylinders_s"):
                    cyl, cyl_inliers, axis = axis_search.best(remaining, max(plane_count, params.min_points - 1))
            if cyl is not None and cyl_inliers.sum() > plane_count and cyl_inliers.sum() >= params.min_points:
                for piece in _cylinder_pieces(remaining[cyl_inliers], p, params, xmeans_params):
                    found.append(Hypothesis("cylinder", cyl, piece, p[piece]))
                    rounds.append(timings.rounds)
                remaining = remaining[~cyl_inliers]
                axis_search.forget(axis)
                continue
            if best_plane is None or plane_count < params.min_points:
                break
            with timings.timed("planes_s"):
                for piece in _plane_pieces(remaining[plane_inliers], best_plane, p, params, xmeans_params, colours, edge_chains):
                    found.append(Hypothesis("plane", best_plane, piece, p[piece]))
                    rounds.append(timings.rounds)
            remaining = remaining[~plane_inliers]
        if params.merge_faces:
            with timings.timed("merge_s"):
                found = merge_faces(found, camera, params, np.array(rounds, dtype=np.intp), colours)
        found.sort(key=len, reverse=True)
    return HypothesisSet(tuple(found), timings)


def _cylinder_inliers(
    cyl: Cylinder,
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    camera: NDArray[np.float64],
    params: CylinderRansacParams,
) -> NDArray[np.bool_]:
    """Points (n,) within tolerance of ``cyl``, on its camera-facing half, whose normals lie on its axis' great circle."""
    inliers = cyl.distance(points) <= params.tolerance_m
    inliers &= np.abs(normals @ cyl.axis) <= np.sin(np.radians(params.axis_tolerance_deg))
    if params.camera_facing:
        inliers &= facing_camera(points, cyl.axis, cyl.centre, camera)
    return inliers


def _many_cylinder_inliers(
    cylinders: list[Cylinder], points: NDArray[np.float64], camera: NDArray[np.float64], params: CylinderRansacParams
) -> NDArray[np.bool_]:
    """(n, c) distance and camera-facing tests of points (n, 3) against c cylinders at once (no normal test)."""
    axes = np.array([c.axis for c in cylinders])  # (c, 3)
    centres = np.array([c.centre for c in cylinders])
    radii = np.array([c.radius for c in cylinders])
    # |x - c|^2 - ((x - c) . a)^2 from products of the points with the centres and axes (n, c)
    along = points @ axes.T - (centres * axes).sum(axis=1)
    radial2 = (points**2).sum(axis=1)[:, None] - 2.0 * (points @ centres.T) + (centres**2).sum(axis=1) - along**2
    lo = np.maximum(radii - params.tolerance_m, 0.0) ** 2
    hi = (radii + params.tolerance_m) ** 2
    inliers = (radial2 >= lo) & (radial2 <= hi)
    if params.camera_facing:
        to_camera = camera[None, :] - centres
        towards = _cross(_cross(axes, to_camera), axes)  # (c, 3)
        inliers &= points @ towards.T > (centres * towards).sum(axis=1)
    return inliers


def _pieces(indices: NDArray[np.intp], points: NDArray[np.float64], params: HypothesisParams,
            link_m: float | None = None) -> list[NDArray[np.intp]]:
    """``indices`` split into chains of points closer than ``link_m`` (default ``params.link_m``); pieces with at
    least ``min_points``."""
    link_m = params.link_m if link_m is None else link_m
    if len(indices) < params.min_points:
        return []
    if link_m <= 0:
        return [indices]
    x = points[indices]
    n = len(indices)
    if n <= _DENSE_LINKS:  # small: label propagation on the dense neighbour matrix beats building a tree
        squares = (x**2).sum(axis=1)
        near = squares[:, None] + squares[None, :] - 2.0 * (x @ x.T) <= link_m**2
        component = np.arange(n)
        while True:
            lowest = np.where(near, component[None, :], n).min(axis=1)
            lowest = lowest[lowest]  # pointer jumping
            if np.array_equal(lowest, component):
                break
            component = lowest
        # each component is labelled by its lowest member: number them in that order
        component = (np.cumsum(component == np.arange(n)) - 1)[component]
    else:
        pairs = cKDTree(x).query_pairs(link_m, output_type="ndarray")
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, component = connected_components(graph, directed=False)
    sizes = np.bincount(component)
    return [indices[component == c] for c in np.argsort(-sizes, kind="stable") if sizes[c] >= params.min_points]


def loose_chains(points: ArrayLike, hypotheses: list[NDArray[np.intp]],
                 params: HypothesisParams = HypothesisParams()) -> list[NDArray[np.intp]]:
    """The points (n, 3) that none of ``hypotheses`` (index arrays) holds, split into chains of steps below ``link_m``;
    those of at least ``min_points``, largest first (indices into ``points``).

    An object whose faces each hold too few points for a surface still hangs together in space.
    """
    p = check_points(points)
    taken = np.zeros(len(p), bool)
    for h in hypotheses:
        taken[np.asarray(h, dtype=np.intp)] = True
    return _pieces(np.flatnonzero(~taken).astype(np.intp), p, params)


def _drop_far(points: NDArray[np.float64], params: XMeansParams) -> NDArray[np.bool_]:
    """True for points within ``outlier_factor`` RMS radii of their centroid (the paper drops far points)."""
    if len(points) == 0:
        return np.zeros(0, bool)
    distance = np.linalg.norm(points - points.mean(axis=0), axis=1)
    rms = np.sqrt(np.mean(distance**2))
    return distance <= params.outlier_factor * rms + 1e-12


# ------------------------------------------------------------------------------------------ face merging


def outside_distance(hypothesis: Hypothesis, points: ArrayLike, camera_position: ArrayLike) -> NDArray[np.float64]:
    """How far points (n, 3) lie outside a hypothesis' surface, m (n,); negative inside.

    Plane: the signed distance, positive on the camera's side (a visible face's outside). Cylinder:
    the distance from the axis minus the radius. For a convex object, every point of it lies inside
    each of its faces' surfaces (up to noise).
    """
    p = check_points(points)
    camera = check_vector(camera_position, 3, "camera_position")
    s = hypothesis.surface
    if isinstance(s, Plane):
        sign = 1.0 if camera @ s.normal + s.offset >= 0 else -1.0
        return sign * (p @ s.normal + s.offset)
    return np.linalg.norm(s.radial(p), axis=1) - s.radius


def _outside_fractions(hs: list[Hypothesis], x: NDArray[np.float64], owner: NDArray[np.intp], camera: NDArray[np.float64],
                       tolerance_m: float) -> NDArray[np.float64]:
    """``out[a, b]`` (h, h): the fraction of b's points more than ``tolerance_m`` outside a's surface.

    ``x`` (m, 3) are all hypotheses' points stacked, ``owner`` (m,) the hypothesis of each.
    """
    h = len(hs)
    sizes = np.bincount(owner, minlength=h)
    front = np.empty((h, len(x)), bool)
    flat = [k for k, a in enumerate(hs) if isinstance(a.surface, Plane)]
    if flat:  # all planes at once: the signed distance, positive on the camera's side
        normals = np.array([hs[k].surface.normal for k in flat])  # (f, 3)
        offsets = np.array([hs[k].surface.offset for k in flat])
        signs = np.where(normals @ camera + offsets >= 0, 1.0, -1.0)
        front[flat] = (signs[:, None] * (normals @ x.T + offsets[:, None])) > tolerance_m
    for k, a in enumerate(hs):
        if not isinstance(a.surface, Plane):
            front[k] = outside_distance(a, x, camera) > tolerance_m
    return np.stack([np.bincount(owner, weights=row, minlength=h) for row in front]) / sizes[None, :]


def _gaps(x: NDArray[np.float64], owner: NDArray[np.intp], h: int, gap_m: float) -> NDArray[np.float64]:
    """``gap[a, b]`` (h, h): the closest distance between a point of a and one of b, m, if below ``gap_m``, else inf."""
    pairs = cKDTree(x).query_pairs(gap_m, output_type="ndarray")
    gap = np.full((h, h), np.inf)
    if len(pairs):
        a, b = owner[pairs[:, 0]], owner[pairs[:, 1]]
        apart = a != b
        d = np.linalg.norm(x[pairs[apart, 0]] - x[pairs[apart, 1]], axis=1)
        np.minimum.at(gap, (a[apart], b[apart]), d)
        np.minimum.at(gap, (b[apart], a[apart]), d)
    return gap


def _join_groups(candidates: list[tuple[int, int]], consistent: NDArray[np.bool_], rounds: NDArray[np.intp]) -> list[list[int]]:
    """Greedy grouping of h hypotheses through adjacent ``candidates`` pairs, closest first (see :func:`merge_faces`).

    Two groups join only when every member of one is ``consistent`` (h, h) with every member of the
    other: first through pairs of different surfaces (``rounds`` (h,) differ), then also through pieces
    of one surface, but only into a group that already spans two surfaces. Returns the groups' members.
    """
    h = len(rounds)
    same = rounds[:, None] == rounds[None, :]
    group = np.arange(h)
    members: dict[int, list[int]] = {k: [k] for k in range(h)}

    def join(a: int, b: int) -> bool:
        ga, gb = int(group[a]), int(group[b])
        if ga == gb or not consistent[np.ix_(members[ga], members[gb])].all():
            return False
        members[ga].extend(members.pop(gb))
        group[members[ga]] = ga
        return True

    for a, b in candidates:  # 1: edges between different surfaces
        if not same[a, b]:
            join(a, b)
    changed = True
    while changed:  # 2: pieces of one surface, into objects of two surfaces or more
        changed = False
        for a, b in candidates:
            if same[a, b]:
                spans = [len(set(rounds[members[int(group[k])]].tolist())) > 1 for k in (a, b)]
                if not any(spans):
                    continue
            changed |= join(a, b)
    return list(members.values())


def _joined(hs: list[Hypothesis], members: list[int]) -> Hypothesis:
    """One hypothesis of the parts ``hs[members]``: their points by sorted index, kind and surface of the largest."""
    if len(members) == 1:
        return hs[members[0]]
    parts = tuple(sorted((hs[k] for k in members), key=len, reverse=True))
    indices = np.sort(np.concatenate([p.indices for p in parts]))
    points = np.vstack([p.points for p in parts])[np.argsort(np.concatenate([p.indices for p in parts]), kind="stable")]
    return Hypothesis(parts[0].kind, parts[0].surface, indices, points, parts)


def join_by_region(hypotheses: list[NDArray[np.intp]], labels: ArrayLike, min_points: int) -> list[NDArray[np.intp]]:
    """Hypotheses (index arrays into the points) joined where they outline one uniform region, largest first.

    Parameters
    ----------
    hypotheses : list of ndarray of int
        Disjoint rows of the points, each one hypothesis.
    labels : ndarray, shape (n,), int
        Per point, the uniform region whose outline it lies on (-1: a point feature, no region).
    min_points : int
        A hypothesis' own region is the one most of its region points outline, if it holds at least this many of them;
        hypotheses of one own region are joined (transitively), and the region's points no hypothesis holds are added.

    Returns
    -------
    list of ndarray of int
        The joined hypotheses (sorted rows), by decreasing size; hypotheses without such a region unchanged.
    """
    labels = np.asarray(labels, dtype=np.intp).reshape(-1)
    if not hypotheses or not np.any(labels >= 0):
        return list(hypotheses)
    parent = list(range(len(hypotheses)))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    holders: dict[int, list[int]] = {}  # region -> the hypotheses whose region it is
    for k, h in enumerate(hypotheses):
        own = labels[np.asarray(h, dtype=np.intp)]
        regions, counts = np.unique(own[own >= 0], return_counts=True)
        if len(counts) and counts.max() >= min_points:  # its own region: the one most of its points outline (an
            # occluded region's outline runs along its occluder's silhouette: a minority of the occluder's points)
            holders.setdefault(int(regions[np.argmax(counts)]), []).append(k)
    for ks in holders.values():
        for k in ks[1:]:
            parent[root(k)] = root(ks[0])
    taken = np.zeros(len(labels), bool)
    for h in hypotheses:
        taken[np.asarray(h, dtype=np.intp)] = True
    groups: dict[int, list[NDArray[np.intp]]] = {}
    for k, h in enumerate(hypotheses):
        groups.setdefault(root(k), []).append(np.asarray(h, dtype=np.intp))
    for region, ks in holders.items():  # the region's points no surface took (an edge piece under min_points)
        loose = np.flatnonzero((labels == region) & ~taken)
        if len(loose):
            groups[root(ks[0])].append(loose)
            taken[loose] = True
    joined = [np.sort(np.concatenate(parts)) for parts in groups.values()]
    joined.sort(key=len, reverse=True)
    return joined


def merge_faces(
    hypotheses: list[Hypothesis] | tuple[Hypothesis, ...],
    camera_position: ArrayLike,
    params: HypothesisParams = HypothesisParams(),
    rounds: ArrayLike | None = None,
    colours: PointColours | None = None,
) -> list[Hypothesis]:
    """Join hypotheses that are faces of one convex object (ours, beyond the paper).

    A box seen from above shows two or three textured faces and a cylinder its mantle and top; the
    loop makes each a hypothesis of its own. Two hypotheses A and B are *consistent* when at most
    ``merge_outside_fraction`` of B's points lie more than ``merge_tolerance_m`` outside A's surface
    (:func:`outside_distance`: in front of A's plane as seen from the camera, or beyond A's radius)
    and vice versa - the faces of a convex body each have the whole body behind them, while a face
    of another object standing behind or beside it pokes out in front (a concave arrangement). They
    are *adjacent* when a point of one lies within ``merge_gap_m`` of a point of the other.

    Groups grow greedily, closest adjacent pair first; two groups join only when every member of
    one is consistent with every member of the other:

    1. through adjacent pairs of different surfaces (the faces meet at an edge);
    2. then also through adjacent pieces of one surface (X-means split one plane), but only into a
       group that already spans two surfaces: a lone plane keeps X-means' split (two objects side by
       side with coplanar tops), a piece of a face of a known object joins that object.

    Parameters
    ----------
    hypotheses : sequence of Hypothesis
        From the hypothesis loop (of one point set).
    camera_position : ndarray, shape (3,)
        The viewpoint, in the points' frame.
    params : HypothesisParams
        ``merge_gap_m``, ``merge_tolerance_m``, ``merge_outside_fraction``.
    rounds : ndarray, shape (h,), int, optional
        The loop round of each hypothesis: hypotheses of one round are pieces of one surface. Omitted:
        each hypothesis its own surface.
    colours : PointColours, optional
        Colours of the points the hypotheses' indices refer to: with ``params.colour_split``, two
        hypotheses whose mean colours lie ``colour_split_distance`` apart or more are not consistent.

    Returns
    -------
    list of Hypothesis
        Ordered by decreasing size. A joined hypothesis holds the union of its parts' points (indices
        sorted), the ``kind`` and ``surface`` of its largest part, and its parts in ``parts``
        (largest first); a hypothesis that joined nothing is returned unchanged.
    """
    camera = check_vector(camera_position, 3, "camera_position")
    hs = list(hypotheses)
    h = len(hs)
    rounds = np.arange(h) if rounds is None else np.asarray(rounds, dtype=np.intp)
    if rounds.shape != (h,):
        raise ValueError(f"rounds: expected shape ({h},), got {rounds.shape}")
    if h < 2:
        return sorted(hs, key=len, reverse=True)
    owner = np.concatenate([np.full(len(x), k) for k, x in enumerate(hs)])
    x = np.vstack([x.points for x in hs])  # (m, 3)
    out = _outside_fractions(hs, x, owner, camera, params.merge_tolerance_m)
    consistent = (out <= params.merge_outside_fraction) & (out.T <= params.merge_outside_fraction)
    if colours is not None and params.colour_split:
        means = [colours.mean(np.asarray(x.indices, dtype=np.intp)) for x in hs]
        for a in range(h):
            for b in range(a + 1, h):
                if means[a] is not None and means[b] is not None and hellinger(means[a], means[b]) >= params.colour_split_distance:
                    consistent[a, b] = consistent[b, a] = False
    gap = _gaps(x, owner, h, params.merge_gap_m)
    a_idx, b_idx = np.nonzero(np.triu(np.isfinite(gap) & consistent, 1))
    order = np.lexsort((b_idx, a_idx, gap[a_idx, b_idx]))
    candidates = [(int(a_idx[i]), int(b_idx[i])) for i in order]
    result = [_joined(hs, members) for members in _join_groups(candidates, consistent, rounds)]
    result.sort(key=len, reverse=True)
    return result
