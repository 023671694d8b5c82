"""Online prediction of the carrying partner's motion from the interaction history (pure numpy).

The partner's hand is where the object's far end is; the robot knows that point from its own
encoders and the rigid grasp. :class:`PartnerPredictor` keeps the last ``window_s`` of those
positions, fits ``p(t) = a + b t + c t^2`` by least squares (time relative to the latest sample)
and predicts the velocity at ``now + horizon_s`` — constant speed along the fitted curvature,
tangential acceleration extrapolated with ``tangential_gain`` (the robot's own motion feeds the
history through the rigid object, so a full extrapolation of speed-ups runs away) — and the
heading rate of the path. The prediction
is *trusted* when there are enough samples, the fit's RMS residual is small and the partner walks.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup


class PredictionParams(ParamGroup):
    """Online model of the partner's motion: a quadratic least-squares fit of its recent path, extrapolated."""

    window_s: float = Field(0.8, gt=0, description="History the fit uses, s.")
    horizon_s: float = Field(0.25, ge=0, description="How far ahead the robot moves: the predicted velocity is taken at now + horizon, s.")
    min_samples: int = Field(10, ge=3, description="Samples the fit needs before it predicts.")
    min_speed_m_s: float = Field(0.15, ge=0, description="Below this predicted speed the partner is taken to stand: no lead, m/s.")
    max_residual_m: float = Field(0.01, gt=0, description="RMS fit residual above which the prediction is not trusted, m.")
    max_accel_m_s2: float = Field(1.5, gt=0, description="Fitted accelerations are clipped to this, m/s^2.")
    tangential_gain: float = Field(
        0.0, ge=0, le=1, description="Share of the fitted speed change extrapolated over the horizon (0: constant speed)."
    )



@dataclass(frozen=True)
class Prediction:
    """What the model expects the partner to do next.

    Attributes
    ----------
    velocity : (2,)
        Planar velocity at ``now + horizon``, odometry frame, m/s.
    yaw_rate : float
        Rate of change of the partner's heading, rad/s (positive: turning left).
    residual_m : float
        RMS residual of the fit, m.
    samples : int
        Samples in the window.
    trusted : bool
        Enough samples, small residual and a walking partner.
    """

    velocity: NDArray[np.float64]
    yaw_rate: float
    residual_m: float
    samples: int
    trusted: bool

    @property
    def speed(self) -> float:
        return float(np.hypot(*self.velocity))


class PartnerPredictor:
    """A sliding-window quadratic fit of the partner's planar path."""

    def __init__(self, params: PredictionParams) -> None:
        self.params = params
        self._t: deque[float] = deque()
        self._p: deque[NDArray[np.float64]] = deque()

    def reset(self) -> None:
        self._t.clear()
        self._p.clear()

    def __len__(self) -> int:
        return len(self._t)

    def add(self, t_s: float, position_xy: NDArray[np.float64]) -> None:
        """Append one sample (time s, planar position m); drops samples older than the window."""
        if self._t and t_s <= self._t[-1]:
            return
        self._t.append(float(t_s))
        self._p.append(np.asarray(position_xy, dtype=float)[:2].copy())
        while self._t and self._t[-1] - self._t[0] > self.params.window_s + 1e-9:
            self._t.popleft()
            self._p.popleft()

    def predict(self) -> Prediction | None:
        """The prediction from the current window; None with fewer than three samples."""
        n = len(self._t)
        if n < 3:
            return None
        p = self.params
        t = np.array(self._t) - self._t[-1]
        positions = np.array(self._p)
        design = np.column_stack((np.ones(n), t, t * t))
        coefficients, *_ = np.linalg.lstsq(design, positions, rcond=None)
        residual = float(np.sqrt(np.mean(np.sum((design @ coefficients - positions) ** 2, axis=1))))
        velocity_now = coefficients[1]
        acceleration = 2.0 * coefficients[2]
        norm = float(np.hypot(*acceleration))
        if norm > p.max_accel_m_s2:
            acceleration = acceleration * (p.max_accel_m_s2 / norm)
        speed_sq = float(velocity_now @ velocity_now)
        yaw_rate = float((velocity_now[0] * acceleration[1] - velocity_now[1] * acceleration[0]) / speed_sq) if speed_sq > 1e-4 else 0.0
        if float(np.hypot(*velocity_now)) < p.min_speed_m_s:
            yaw_rate = 0.0
        # Constant speed along a constant curvature: the heading turns by yaw_rate * horizon; the
        # tangential acceleration enters with tangential_gain (1 extrapolates it fully).
        angle = yaw_rate * p.horizon_s
        c, s = np.cos(angle), np.sin(angle)
        velocity = np.array([c * velocity_now[0] - s * velocity_now[1], s * velocity_now[0] + c * velocity_now[1]])
        if speed_sq > 1e-8:
            tangential = float(acceleration @ velocity_now) / np.sqrt(speed_sq)
            velocity = velocity + p.tangential_gain * tangential * p.horizon_s * velocity / max(np.hypot(*velocity), 1e-9)
        trusted = n >= p.min_samples and residual <= p.max_residual_m and float(np.hypot(*velocity)) >= p.min_speed_m_s
        return Prediction(velocity, yaw_rate, residual, n, trusted)
