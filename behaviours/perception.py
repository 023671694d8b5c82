"""Seeing once: capture the stereo pair, match points, keep those on the table, group them into objects."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from behaviours.ports import ImageFeatures, Recorder, Robot, StereoFrame
from skills.vision.segmentation import SegmentationParams, Sighting, TableRegion, cluster_sightings, on_table, with_region_points
from skills.vision.stereo import StereoMatches, StereoMatchParams, match_stereo


@dataclass(frozen=True)
class Observation:
    """One stereo frame and what was found in it; the last ``region_points`` matches are region edge points."""

    frame: StereoFrame
    matches: StereoMatches
    candidates: NDArray[np.bool_]
    sightings: list[Sighting]
    region_points: int = 0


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
    matches, region_count = with_region_points(frame.left, frame.right, frame.calibration, matches, segmentation, stereo)
    candidates = on_table(matches.points_base, table, segmentation) & away_from_hands(
        robot, matches.points_base, segmentation.hand_clearance_m
    )
    sightings = cluster_sightings(matches, frame.calibration, segmentation, candidates)
    recorder.log_stereo(frame)
    labels = np.where(candidates, "candidate", "background")
    recorder.log_image_features("left", ImageFeatures(matches.uv_left, tuple(labels)))
    recorder.log_points("points", matches.points_base, tuple(labels))
    return Observation(frame, matches, candidates, sightings, region_count)


def reacquire(sightings: list[Sighting], previous: Sighting, radius_m: float) -> Sighting | None:
    """The sighting with a point nearest any point of the previous target, if within ``radius_m``.

    Sightings of one object split and merge from frame to frame as texture points come and go;
    whichever piece holds points next to the old ones belongs to the same object.
    """
    if not sightings:
        return None
    tree = cKDTree(previous.points_base)
    best, best_distance = None, radius_m
    for sighting in sightings:
        distance = float(np.min(tree.query(sighting.points_base)[0]))
        if distance <= best_distance:
            best, best_distance = sighting, distance
    return best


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
