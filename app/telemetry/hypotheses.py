"""A Rerun recording of one scene's object hypotheses (issue 4, point 5).

Entity paths (DESIGN.md's telemetry table):

- ``/world/camera/{left,right}/image``: the stereo images under their pinholes;
  ``/world/camera/{left,right}/features`` all Harris points of each image (class ``background``);
  ``/world/camera/left/matches`` the matched points by hypothesis (class ``hypothesis <k>``, named
  on hover by the annotation context) and ``/world/camera/right/matches`` their partners;
  ``/world/camera/left/disparity`` line strips from each left point to its right partner's position;
- ``/world/points``: all triangulated points (background); ``/world/hypotheses/<k>``: the points of
  hypothesis k (k = 0 is the largest) in its class, with the fitted surface at
  ``/world/hypotheses/<k>/surface`` (further faces of a hypothesis that joins several at
  ``/world/hypotheses/<k>/face_<j>``) — a thin ``Boxes3D`` patch for a plane, a ``Cylinders3D`` for a
  cylinder — and its label (kind, size, and the ground-truth verdict when given).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import rerun as rr

from app.telemetry.recorder import HYPOTHESIS_COLORS, RerunRecorder
from behaviours.ports import ImageFeatures
from skills.transforms import quaternion_xyzw_from_matrix
from skills.vision.stereo import StereoMatches, StereoMatchParams, harris_points, to_gray
from skills.vision.surfaces import HypothesisSet

_PALETTE = HYPOTHESIS_COLORS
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
        recorder.log_image_features(side, ImageFeatures(corners, ("background",) * len(corners)))
    owner = hypotheses.labels(len(matches))
    classes = tuple(f"hypothesis {k}" if k >= 0 else "background" for k in owner)
    colors = np.where(owner >= 0, _PALETTE[np.maximum(owner, 0) % len(_PALETTE)], _GREY).astype(np.uint32)
    for side, uv in (("left", matches.uv_left), ("right", matches.uv_right)):
        ids = recorder.class_ids(classes)
        rec.log(f"/world/camera/{side}/matches", rr.Points2D(uv, class_ids=ids, radii=rr.Radius.ui_points(4.0), show_labels=False))
    rec.log(
        "/world/camera/left/disparity",
        rr.LineStrips2D(np.stack((matches.uv_left, matches.uv_right), axis=1), colors=colors, radii=rr.Radius.ui_points(1.0)),
    )
    recorder.log_points("points", matches.points_base, ("background",) * len(matches))
    for k, hypothesis in enumerate(hypotheses):
        color = np.array([hypothesis_color(k)], dtype=np.uint32)
        verdict = f", {labels[k]}" if labels is not None else ""
        faces = hypothesis.faces()
        kinds = " + ".join(face.kind for face in faces)
        text = f"{k}: {kinds}, {len(hypothesis)} points{verdict}"
        recorder.log_points(f"hypotheses/{k}", hypothesis.points, (f"hypothesis {k}",) * len(hypothesis))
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
