"""A push's predicted end corrected by the ends measured earlier in the same run (issue 13: keep the object in reach).

The push skill predicts where a push leaves the object from the geometry the coach demonstrated
(:func:`behaviours.push.push_end`). The object at hand slides, rolls or drifts off that line in its own
way (a light can coasts on, a book drags, an oblique face drifts away from the robot at every push),
and the run sees it: each verified push gives where it was predicted to end and where the object was
measured after it. The residual is kept in the push's own frame -- *along* the push and *across* it,
across taken towards +x (away from the robot) -- so that it carries over between the two arms, which
push in mirrored directions. The next push's predicted end is moved by the mean residual, shrunk
towards no correction while few pushes were measured, and bounded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def push_frame(start_xy: NDArray[np.float64], end_xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """The unit directions (2,), (2,) along a push from ``start_xy`` (2,) to ``end_xy`` (2,) and across it (towards +x, away
    from the robot; for a push straight along x, towards +y); None for a push of no length."""
    d = np.asarray(end_xy, dtype=float)[:2] - np.asarray(start_xy, dtype=float)[:2]
    length = float(np.linalg.norm(d))
    if length == 0.0:
        return None
    along = d / length
    across = np.array([-along[1], along[0]])
    if across[0] < 0 or (across[0] == 0 and across[1] < 0):
        across = -across
    return along, across


@dataclass(frozen=True)
class MeasuredPush:
    """One verified push: where the object's centre was before it, where the skill predicted it would end, where it was
    measured after it ((2,) each, base frame, m)."""

    start_xy: tuple[float, float]
    predicted_xy: tuple[float, float]
    measured_xy: tuple[float, float]

    def residual(self) -> NDArray[np.float64] | None:
        """The measured end minus the predicted one, (along, across) the push (2,), m; None for a push of no length."""
        frame = push_frame(np.array(self.start_xy), np.array(self.predicted_xy))
        if frame is None:
            return None
        r = np.asarray(self.measured_xy, dtype=float) - np.asarray(self.predicted_xy, dtype=float)
        return np.array([float(r @ frame[0]), float(r @ frame[1])])


def end_offset(measured: list[MeasuredPush], prior_pushes: float, max_m: float) -> NDArray[np.float64]:
    """The (along, across) offset (2,), m, to add to the next push's predicted end.

    The mean residual of ``measured`` (oldest first) times ``n / (n + prior_pushes)`` (few pushes:
    little trust; ``prior_pushes`` 0 trusts one push fully), its length bounded by ``max_m``. Zeros
    without a measured push.
    """
    residuals = [r for r in (m.residual() for m in measured) if r is not None]
    if not residuals:
        return np.zeros(2)
    n = len(residuals)
    offset = np.mean(residuals, axis=0) * (n / (n + prior_pushes))
    length = float(np.linalg.norm(offset))
    return offset * (max_m / length) if length > max_m else offset


def corrected_end(start_xy: NDArray[np.float64], predicted_xy: NDArray[np.float64], offset: NDArray[np.float64]) -> NDArray[np.float64]:
    """``predicted_xy`` (2,) of a push from ``start_xy`` (2,) moved by ``offset`` (along, across) (2,) in that push's frame, m."""
    frame = push_frame(start_xy, predicted_xy)
    p = np.asarray(predicted_xy, dtype=float)[:2]
    if frame is None:
        return p.copy()
    return p + offset[0] * frame[0] + offset[1] * frame[1]
