"""A Rerun recording of one scene's object hypotheses (issue 4, point 5).

Entity paths (DESIGN.md's telemetry table):

- ``/camera/{left,right}/image``: the stereo images; ``/camera/{left,right}/features`` all Harris
  points of each image (grey); ``/camera/left/matches`` the matched points coloured by hypothesis and
  ``/camera/right/matches`` their partners; ``/camera/left/disparity`` line strips from each left
  point to its right partner's position (the match);
- ``/world/points``: all triangulated points (grey); ``/world/hypotheses/<k>``: the points of
  hypothesis k (k = 0 is the largest) in its colour, with the fitted surface at
  ``/world/hypotheses/<k>/surface`` (further faces of a hypothesis that joins several at
  ``/world/hypotheses/<k>/face_<j>``) — a thin ``Boxes3D`` patch for a plane, a ``Cylinders3D`` for a
  cylinder — and its label (kind, size, and the ground-truth verdict when given).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import rerun as rr

from app.telemetry.recorder import RerunRecorder
from skills.transforms import quaternion_xyzw_from_matrix
from skills.vision.stereo import StereoMatches, StereoMatchParams, harris_points, to_gray
from skills.vision.surfaces import HypothesisSet

_PALETTE = np.array(
    [0xE6194BFF, 0x3CB44BFF, 0x4363D8FF, 0xF58231FF, 0x911EB4FF, 0x46F0F0FF, 0xF032E6FF, 0xBCF60CFF,
     0xFABEBEFF, 0x008080FF, 0xE6BEFFFF, 0x9A6324FF, 0xFFE119FF, 0x800000FF, 0xAAFFC3FF, 0x808000FF],
    dtype=np.uint32,
)
_GREY = np.uint32(0x9CA3AFFF)
PATCH_THICKNESS_M = 0.001  # drawn thickness of a plane patch


def hypothesis_color(k: int) -> np.uint32:
    """The colour (0xRRGGBBAA) of hypothesis ``k``."""
    return _PALETTE[k % len(_PALETTE)]


def log_hypotheses(
    recorder: RerunRecorder,
    frame: Any,
    matches: StereoMatches,
    hypotheses: HypothesisSet,
    stereo: StereoMatchParams,
    labels: Sequence[str] | None = None,
) -> None:
    """Log images, interest points, matches, 3-D points by hypothesis and fitted surfaces at the current time."""
    rec = recorder.stream
    recorder.log_stereo(frame)
    for side, image in (("left", frame.left), ("right", frame.right)):
        corners = harris_points(to_gray(image), stereo)
        rec.log(f"/camera/{side}/features", rr.Points2D(corners, colors=np.full(len(corners), _GREY), radii=1.5))
    owner = hypotheses.labels(len(matches))
    colors = np.where(owner >= 0, _PALETTE[np.maximum(owner, 0) % len(_PALETTE)], _GREY).astype(np.uint32)
    rec.log("/camera/left/matches", rr.Points2D(matches.uv_left, colors=colors, radii=3.0))
    rec.log("/camera/right/matches", rr.Points2D(matches.uv_right, colors=colors, radii=3.0))
    rec.log(
        "/camera/left/disparity",
        rr.LineStrips2D(np.stack((matches.uv_left, matches.uv_right), axis=1), colors=colors, radii=0.5),
    )
    rec.log("/world/points", rr.Points3D(matches.points_base, colors=np.full(len(matches), _GREY), radii=0.002))
    for k, hypothesis in enumerate(hypotheses):
        color = np.array([hypothesis_color(k)], dtype=np.uint32)
        verdict = f", {labels[k]}" if labels is not None else ""
        faces = hypothesis.faces()
        kinds = " + ".join(face.kind for face in faces)
        text = f"{k}: {kinds}, {len(hypothesis)} points{verdict}"
        rec.log(f"/world/hypotheses/{k}", rr.Points3D(hypothesis.points, colors=np.repeat(color, len(hypothesis)), radii=0.004))
        for j, face in enumerate(faces):  # the largest at .../surface, further faces of a joined object at .../face_<j>
            centre, rotation, half = face.patch()
            pose = rr.Transform3D(translation=centre, quaternion=rr.Quaternion(xyzw=quaternion_xyzw_from_matrix(rotation)))
            label = [text] if j == 0 else None
            if face.kind == "plane":
                shape = rr.Boxes3D(half_sizes=[[half[0], half[1], PATCH_THICKNESS_M / 2]], colors=color, labels=label, fill_mode="solid")
            else:
                shape = rr.Cylinders3D(lengths=[2 * half[2]], radii=[half[0]], colors=color, labels=label)
            rec.log(f"/world/hypotheses/{k}/surface" if j == 0 else f"/world/hypotheses/{k}/face_{j}", pose, shape)
    recorder.log_text("hypotheses", f"{len(hypotheses)} hypotheses from {len(matches)} stereo points")


def record_hypotheses(
    path: str | Path,
    frame: Any,
    matches: StereoMatches,
    hypotheses: HypothesisSet,
    stereo: StereoMatchParams,
    labels: Sequence[str] | None = None,
) -> Path:
    """Write a one-frame recording of a scene's hypotheses to ``path`` (.rrd); returns the path."""
    path = Path(path)
    with RerunRecorder(path, world_name="hypotheses") as recorder:
        recorder.set_time(0, 0.0)
        log_hypotheses(recorder, frame, matches, hypotheses, stereo, labels)
    return path
