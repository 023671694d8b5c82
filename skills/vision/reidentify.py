"""Re-identification of an object without texture across views and pushes: by colour, place and size, not by descriptors.

A uniformly coloured object's stereo points come from its region features
(:mod:`skills.vision.regions`): edge and face points whose SIFT descriptors describe a patch of
uniform colour and an edge, which another view (the head turned, the object pushed) describes
differently, so descriptor matching finds too few of them again. What stays is the object's
colour (the hue-saturation histogram of its image region), its size on the table (the horizontal
spread of its points) and its place: without a push in between it stands where it stood, within
the error of a view's stereo; after a push it stands within the push's reach of its old place.

* :func:`reidentify_by_region`: of a scene's hypotheses, the one that is the object by these three,
  or why none is.
* :func:`centroid_motion`: the rigid motion (a translation and a turn about the vertical) that takes
  the object's old points to a re-identified hypothesis': the centroids give the translation, the
  principal horizontal axes the turn (none for a round footprint), which moves a model there where
  no descriptor correspondences exist; :func:`refine_motion` aligns the points from there (ICP: nearest
  neighbours, absolute orientation), so that the old points land on the new ones within the stereo error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from scipy.spatial import cKDTree

from skills.config import ParamGroup
from skills.vision.rigid_motion import RigidMotion, absolute_orientation


class RegionReidentifyParams(ParamGroup):
    """Re-identifying an object by colour, place and size where descriptors do not survive a change of view (ours)."""

    max_color_distance: float = Field(
        0.5, gt=0, description="Largest chi-squared distance between the object's colour histogram and a hypothesis' "
        "(0 equal, 1 disjoint; dimensionless).")
    still_radius_m: float = Field(
        0.08, gt=0, description="Without a push since it was last seen, the object's centre lies within this of where it was: "
        "another view's stereo and segmentation move a hypothesis' centre by a few cm, m.")
    pushed_radius_m: float = Field(
        0.35, gt=0, description="After a push, the object's centre lies within this of where it was last seen (a push moves "
        "an object 3-30 cm), m.")
    min_size_ratio: float = Field(
        0.35, gt=0, le=1, description="Smallest ratio of the smaller to the larger horizontal spread (the 90th percentile "
        "distance of the points from their median) of the object and a hypothesis (a view shows part of an object).")
    spread_percentile: float = Field(90.0, gt=0, le=100, description="Percentile of the points' distances from their median "
                                     "that measures a horizontal spread, % (robust to the odd stray point).")
    place_weight: float = Field(
        1.0, ge=0, description="Weight of the distance (over the radius) against the colour distance (over its bound) in the "
        "choice among admissible hypotheses (dimensionless).")
    min_points: int = Field(3, ge=2, description="Fewest points of the object or a hypothesis to compare (a spread, a centroid).")
    icp_iterations: int = Field(8, ge=0, description="Nearest-neighbour alignment steps refining a motion from the centroids.")
    icp_radius_m: float = Field(
        0.025, gt=0, description="Largest distance of a moved old point from its nearest new point for the pair to count in "
        "an alignment step, m (the centroids of two partial views differ by a couple of cm).")
    min_axis_ratio: float = Field(
        1.3, ge=1, description="A footprint whose principal horizontal spreads differ by less than this factor is round: its "
        "turn is not measured (dimensionless).")


@dataclass(frozen=True)
class RegionMatch:
    """The hypothesis that is the object.

    Attributes
    ----------
    index : int
        Index into the hypotheses given.
    color_distance : float
        Chi-squared distance of its colour histogram to the object's.
    distance_m : float
        Horizontal distance of its centroid from the object's, m.
    size_ratio : float
        Smaller over larger horizontal spread.
    candidates : int
        Hypotheses admissible by colour, place and size.
    """

    index: int
    color_distance: float
    distance_m: float
    size_ratio: float
    candidates: int

    def describe(self) -> str:
        return (f"colour distance {self.color_distance:.2f}, {100 * self.distance_m:.1f} cm from where it was, size ratio "
                f"{self.size_ratio:.2f} ({self.candidates} alike)")


def spread(points: NDArray[np.float64], percentile: float) -> float:
    """Horizontal spread of points (n, 3): the ``percentile`` of their xy distances from their median, m."""
    xy = np.asarray(points, dtype=float).reshape(-1, 3)[:, :2]
    if not len(xy):
        return 0.0
    return float(np.percentile(np.linalg.norm(xy - np.median(xy, axis=0), axis=1), percentile))


def reidentify_by_region(object_points: NDArray[np.float64], color_distances: list[float | None],
                         hypotheses_points: list[NDArray[np.float64]], pushed: bool,
                         params: RegionReidentifyParams) -> RegionMatch | str:
    """The hypothesis that is the object by colour, place and size, or why none is.

    Parameters
    ----------
    object_points : ndarray, shape (n, 3)
        The object's points where it was last seen, base frame, m.
    color_distances : list of float or None
        Per hypothesis, the chi-squared distance of its colour histogram to the object's (None: unknown,
        the hypothesis is not admissible: place and size alone do not tell objects apart).
    hypotheses_points : list of ndarray, shape (m_k, 3)
        Each hypothesis' points, base frame, m.
    pushed : bool
        Whether a push came since the object was last seen (``pushed_radius_m``, else ``still_radius_m``).
    params : RegionReidentifyParams

    Returns
    -------
    RegionMatch or str
        Of the hypotheses within the colour bound, the radius and the size ratio, the one of least
        ``color / max_color_distance + place_weight * distance / radius``; else a one-line reason.
    """
    if len(color_distances) != len(hypotheses_points):
        raise ValueError(f"{len(color_distances)} colour distances for {len(hypotheses_points)} hypotheses")
    own = np.asarray(object_points, dtype=float).reshape(-1, 3)
    if len(own) < params.min_points:
        return f"the object has {len(own)} points, fewer than {params.min_points}"
    radius = params.pushed_radius_m if pushed else params.still_radius_m
    centre = np.median(own[:, :2], axis=0)
    size = spread(own, params.spread_percentile)
    admissible = []  # (cost, index, colour, distance, ratio)
    nearest = None  # (distance, colour) of the nearest hypothesis, for the reason
    for k, (color, points) in enumerate(zip(color_distances, hypotheses_points)):
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(points) < params.min_points:
            continue
        distance = float(np.linalg.norm(np.median(points[:, :2], axis=0) - centre))
        if nearest is None or distance < nearest[0]:
            nearest = (distance, color)
        other = spread(points, params.spread_percentile)
        ratio = min(size, other) / max(size, other) if max(size, other) > 0 else 1.0
        if color is None or color > params.max_color_distance or distance > radius or ratio < params.min_size_ratio:
            continue
        cost = color / params.max_color_distance + params.place_weight * distance / radius
        admissible.append((cost, k, color, distance, ratio))
    if not admissible:
        if nearest is None:
            return "no hypothesis to compare"
        colour = "unknown" if nearest[1] is None else f"{nearest[1]:.2f}"
        return (f"none of the {len(hypotheses_points)} hypotheses has the object's colour, place and size (the nearest "
                f"{100 * nearest[0]:.1f} cm away, colour distance {colour})")
    _, k, color, distance, ratio = min(admissible)
    return RegionMatch(k, float(color), distance, float(ratio), len(admissible))


def _principal_angle(xy: NDArray[np.float64], min_axis_ratio: float) -> float | None:
    """Direction (rad, modulo pi) of the larger principal axis of points (n, 2); None when the footprint is round."""
    centred = xy - xy.mean(axis=0)
    values, vectors = np.linalg.eigh(centred.T @ centred / max(len(xy), 1))
    if values[1] <= 0 or (values[0] > 0 and np.sqrt(values[1] / values[0]) < min_axis_ratio):
        return None
    return float(np.arctan2(vectors[1, 1], vectors[0, 1]))


def centroid_motion(before: NDArray[np.float64], after: NDArray[np.float64], params: RegionReidentifyParams) -> RigidMotion:
    """The motion taking the object's points ``before`` (n, 3) to ``after`` (m, 3), both base frame, without correspondences.

    A turn about the vertical through the centroid by the change of the footprint's principal axis
    (the smaller of the two turns modulo 180 degrees; none for a round footprint), then the
    translation of the horizontal centroid; heights stay (a push slides an object on the table).
    Every point of ``after`` counts as an inlier.
    """
    a = np.asarray(before, dtype=float).reshape(-1, 3)
    b = np.asarray(after, dtype=float).reshape(-1, 3)
    if len(a) < params.min_points or len(b) < params.min_points:
        raise ValueError(f"centroid_motion needs {params.min_points} points on each side, got {len(a)} and {len(b)}")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    angle = 0.0
    ta, tb = _principal_angle(a[:, :2], params.min_axis_ratio), _principal_angle(b[:, :2], params.min_axis_ratio)
    if ta is not None and tb is not None:
        angle = (tb - ta + np.pi / 2) % np.pi - np.pi / 2
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    translation = np.array([cb[0], cb[1], ca[2]]) - rotation @ ca
    return RigidMotion(rotation, translation, np.ones(len(b), bool))


def refine_motion(before: NDArray[np.float64], after: NDArray[np.float64], motion: RigidMotion,
                  params: RegionReidentifyParams) -> RigidMotion:
    """``motion`` refined by aligning the moved points ``before`` (n, 3) with their nearest points of ``after`` (m, 3).

    ``icp_iterations`` steps: pairs within ``icp_radius_m`` after the current motion, then the absolute
    orientation of those pairs; stops when fewer than ``min_points`` pairs remain. ``inliers`` (n,):
    the points of ``before`` paired at the last step.
    """
    a = np.asarray(before, dtype=float).reshape(-1, 3)
    b = np.asarray(after, dtype=float).reshape(-1, 3)
    tree = cKDTree(b)
    current = motion
    for _ in range(params.icp_iterations):
        distance, nearest = tree.query(current.apply(a))
        paired = distance < params.icp_radius_m
        if int(paired.sum()) < params.min_points:
            break
        rotation, translation = absolute_orientation(a[paired], b[nearest[paired]])
        current = RigidMotion(rotation, translation, paired)
    return current


def centroid_slide(points: NDArray[np.float64], motion: RigidMotion) -> RigidMotion:
    """The horizontal translation ``motion`` gives the centroid of ``points`` (n, 3), as a motion without a turn.

    The turn of two partial views' alignment is unreliable (another face seen, a principal axis
    swapped: tens of degrees of spurious turn, which would count as motion); the slide of the
    centroid is what a push of an untextured object is verified by.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    centre = p.mean(axis=0)
    shift = motion.apply(centre[None])[0] - centre
    return RigidMotion(np.eye(3), np.array([shift[0], shift[1], 0.0]), np.ones(len(p), bool))
