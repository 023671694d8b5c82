"""Seeing once: capture the stereo pair, match points, keep those on the table, group them into objects."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from behaviours.ports import ImageFeatures, Recorder, Robot, StereoFrame
from skills.vision.segmentation import SegmentationParams, Sighting, TableRegion, cluster_sightings, on_table, with_region_labels
from skills.vision.stereo import StereoMatches, StereoMatchParams, match_stereo


@dataclass(frozen=True)
class Observation:
    """One stereo frame and what was found in it; the last ``region_points`` matches are region edge points.

    ``region_labels`` (n,): per match, -1 for a point feature, else the uniform region its edge point outlines (None: not kept).
    """

    frame: StereoFrame
    matches: StereoMatches
    candidates: NDArray[np.bool_]
    sightings: list[Sighting]
    region_points: int = 0
    region_labels: NDArray[np.intp] | None = None


def away_from_hands(robot: Robot, points_base: NDArray[np.float64], clearance_m: float) -> NDArray[np.bool_]:
    """Points farther than ``clearance_m`` from both of the robot's own hands (from proprioception)."""
    keep = np.ones(len(points_base), bool)
    for arm in robot.arms.values():
        hand = arm.hand2base()[:3, 3]
        keep &= np.linalg.norm(points_base - hand, axis=1) > clearance_m
    return keep


def observe(
    robot: Robot,
    recorder: Recorder,
    table: TableRegion,
    segmentation: SegmentationParams,
    stereo: StereoMatchParams,
) -> Observation:
    """Capture, match (points, and edge points of untextured regions), keep those on the table and off the hands, group them; stream it all."""
    frame = robot.stereo.capture()
    matches = match_stereo(frame.left, frame.right, frame.calibration, stereo)
    matches, region_labels = with_region_labels(frame.left, frame.right, frame.calibration, matches, segmentation, stereo)
    candidates = on_table(matches.points_base, table, segmentation) & away_from_hands(
        robot, matches.points_base, segmentation.hand_clearance_m
    )
    sightings = cluster_sightings(matches, frame.calibration, segmentation, candidates)
    recorder.log_stereo(frame)
    labels = np.where(candidates, "candidate", "background")
    recorder.log_image_features("left", ImageFeatures(matches.uv_left, tuple(labels)))
    recorder.log_points("points", matches.points_base, tuple(labels))
    return Observation(frame, matches, candidates, sightings, int(np.count_nonzero(region_labels >= 0)), region_labels)


def reacquire(sightings: list[Sighting], previous: Sighting, radius_m: float, anchor: Sighting | None = None) -> Sighting | None:
    """The sighting with a point nearest any point of the previous target, if within ``radius_m``.

    Sightings of one object split and merge from frame to frame as texture points come and go;
    whichever piece holds points next to the old ones belongs to the same object.

    With ``anchor`` (the target as a gaze began: the object stands still while the head turns) the
    choice is :func:`reacquire_anchored`'s instead, and ``previous`` is not used.
    """
    if anchor is not None:
        return reacquire_anchored(sightings, anchor, radius_m)
    if not sightings:
        return None
    tree = cKDTree(previous.points_base)
    best, best_distance = None, radius_m
    for sighting in sightings:
        distance = float(np.min(tree.query(sighting.points_base)[0]))
        if distance <= best_distance:
            best, best_distance = sighting, distance
    return best


def reacquire_anchored(sightings: list[Sighting], anchor: Sighting, radius_m: float) -> Sighting | None:
    """The sighting with the most points within ``radius_m`` of the ``anchor``'s points, cut down to those points; None if none has one.

    Tracked from frame to frame (:func:`reacquire` from the last frame's target), the target drifts:
    a small piece of the object nearest the old points may be gone the next frame (the target is
    lost though the object is in view), and a chain that joined a neighbour 2-3 cm away moves the
    target onto it. Compared with the target as the gaze began, and kept to the points that lie
    where that target's did, it stays on the object. On a tie the sighting whose nearest point lies
    nearest wins; the result keeps the chosen points' image and base coordinates (its centroid in
    the base frame is their mean, as :func:`behaviours.explore.sighting_of` makes a target).
    """
    if not sightings or not len(anchor.points_base):
        return None
    tree = cKDTree(anchor.points_base)
    best, best_key, best_near = None, (0, -np.inf), None
    for sighting in sightings:
        distance = tree.query(sighting.points_base)[0]
        near = distance <= radius_m
        key = (int(near.sum()), -float(distance.min()))
        if near.any() and key > best_key:
            best, best_key, best_near = sighting, key, near
    if best is None:
        return None
    points, uv = best.points_base[best_near], best.uv[best_near]
    return Sighting(uv, points, np.median(points, axis=0), uv.mean(axis=0), points.mean(axis=0))


def nearest_sighting(
    sightings: list[Sighting],
    reference_base: NDArray[np.float64],
    radius_m: float = np.inf,
    planar: bool = False,
    min_points: int = 1,
) -> Sighting | None:
    """The sighting whose position is nearest ``reference_base`` (3,), if within ``radius_m``.

    With ``planar`` the distance ignores height (the table centre is a point on the table top).
    Sightings with fewer than ``min_points`` points are considered only when no other qualifies.
    """
    axes = slice(0, 2) if planar else slice(0, 3)
    substantial = [s for s in sightings if len(s) >= min_points]
    best, best_distance = None, radius_m
    for sighting in substantial or sightings:
        distance = float(np.linalg.norm(sighting.position_base[axes] - np.asarray(reference_base)[axes]))
        if distance <= best_distance:
            best, best_distance = sighting, distance
    return best


def in_front_of(points_base: NDArray[np.float64], camera_base: NDArray[np.float64], target_base: NDArray[np.float64],
                radius_m: float) -> NDArray[np.intp]:
    """Indices of the points (n, 3) that stand between the camera (3,) and a ball of ``radius_m`` about ``target_base`` (3,).

    A point blocks the view when it lies nearer the camera than the ball's front and inside the cone
    from the camera that the ball subtends (its distance from the viewing ray below ``radius_m``
    scaled by its depth along the ray): what hides an object there from this viewpoint.
    """
    p = np.asarray(points_base, dtype=float).reshape(-1, 3)
    camera = np.asarray(camera_base, dtype=float)
    ray = np.asarray(target_base, dtype=float) - camera
    distance = float(np.linalg.norm(ray))
    if distance <= radius_m:
        return np.zeros(0, np.intp)
    ray /= distance
    along = (p - camera) @ ray
    across = np.linalg.norm((p - camera) - np.outer(along, ray), axis=1)
    blocking = (along > 0) & (along < distance - radius_m) & (across <= radius_m * along / distance)
    return np.flatnonzero(blocking).astype(np.intp)


def grown_from(points: NDArray[np.float64], start: int, link_m: float, max_link_m: float, count: int) -> NDArray[np.intp]:
    """The points (n, 3) chained to ``start`` by steps of at most ``L``, for the least ``L`` in ``[link_m, max_link_m]``
    that chains ``count`` of them; indices (k,), sorted, or the chain at ``link_m`` if even ``max_link_m`` chains fewer.

    Single linkage grown from ``start`` (Prim's order): the chain at step ``L`` is every point added
    before the first step longer than ``L``. A sparse object (weak texture, points 4-6 cm apart) is
    chained whole without a step long enough to join it to a neighbour when its own points suffice.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(p)
    order, steps = [start], []
    reached = np.zeros(n, bool)
    reached[start] = True
    gap = np.linalg.norm(p - p[start], axis=1)
    gap[start] = np.inf
    for _ in range(n - 1):
        k = int(np.argmin(gap))
        steps.append(float(gap[k]))
        order.append(k)
        reached[k] = True
        gap = np.minimum(gap, np.linalg.norm(p - p[k], axis=1))
        gap[reached] = np.inf
    steps_arr = np.asarray(steps)
    link = link_m
    if len(order) >= count:
        needed = float(steps_arr[:count - 1].max()) if count > 1 else 0.0
        if needed <= max_link_m:
            link = max(link_m, needed)
    longer = np.flatnonzero(steps_arr > link)
    size = (int(longer[0]) if len(longer) else len(steps_arr)) + 1
    return np.sort(np.asarray(order[:size], dtype=np.intp))
