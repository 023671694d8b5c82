"""Seeing once: capture the stereo pair, match points, segment textured blobs, locate them in 3-D."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from behaviours.ports import ImageFeatures, Recorder, Robot, StereoFrame
from skills.params import SegmentationParams, StereoMatchParams
from skills.vision.segmentation import Sighting, locate_blobs, textured_blobs
from skills.vision.stereo import StereoMatches, match_stereo


@dataclass(frozen=True)
class Observation:
    """One stereo frame and what was found in it."""

    frame: StereoFrame
    matches: StereoMatches
    sightings: list[Sighting]


def observe(
    robot: Robot, recorder: Recorder, segmentation: SegmentationParams, stereo: StereoMatchParams
) -> Observation:
    """Capture, match, segment and locate; stream the images, features and points to the recorder."""
    frame = robot.stereo.capture()
    matches = match_stereo(frame.left, frame.right, frame.calibration, stereo)
    sightings = locate_blobs(textured_blobs(frame.left, segmentation), matches, frame.calibration)
    recorder.log_stereo(frame)
    recorder.log_image_features("left", ImageFeatures(matches.uv_left, ("stereo",) * len(matches)))
    recorder.log_points("points", matches.points_base)
    return Observation(frame, matches, sightings)


def nearest_sighting(
    sightings: list[Sighting], reference_base: NDArray[np.float64], radius_m: float = np.inf, planar: bool = False
) -> Sighting | None:
    """The sighting whose position is nearest ``reference_base`` (3,), if within ``radius_m``.

    With ``planar`` the distance ignores height (the table centre is a point on the table top).
    """
    axes = slice(0, 2) if planar else slice(0, 3)
    best, best_distance = None, radius_m
    for sighting in sightings:
        distance = float(np.linalg.norm(sighting.position_base[axes] - np.asarray(reference_base)[axes]))
        if distance <= best_distance:
            best, best_distance = sighting, distance
    return best
