"""Online prediction of the carrying partner's motion from the interaction history (pure numpy).

The partner's hand is where the object's far end is; the robot knows that point from its own
encoders and the rigid grasp. :class:`PartnerPredictor` keeps the last ``window_s`` of those
positions, fits ``p(t) = a + b t + c t^2`` by least squares (time relative to the latest sample)
and predicts the velocity at ``now + horizon_s`` — constant speed along the fitted curvature,
tangential acceleration extrapolated with ``tangential_gain`` (the robot's own motion feeds the
history through the rigid object, so a full extrapolation of speed-ups runs away) — and the
heading rate of the path. The prediction
is *trusted* when there are enough samples, the fit's RMS residual is small and the partner walks.

Experience (seed §2.2: prediction models "acquired from ... sensorimotor experience"). Given the
grip's velocity and the interaction force with each sample, the predictor also trains a
:class:`~skills.motion.partner_model.PartnerModel` online: it learns the fit's error a horizon
ahead — each sample's features are labelled ``horizon_s`` later with the fitted velocity then less
what the fit predicted for then (zero without a reliable fit, so that the model then learns the
whole walk). Started from a *prior* (a model learned in earlier runs, ``prior`` of the
constructor) whose honest error is small, the prediction is the fit's plus the model's correction
— also before the window holds a fit (the start of a walk, a start after a stop) — and experience
vouches for it (``Prediction.source`` ``"model"``, ``experienced``): the tree leads without the
probation a fresh fit needs. Started without a prior the model only learns (for the next run): the
robot predicts by the fit alone, as before.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.motion.partner_model import PartnerModel, features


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
    prior: bool = Field(
        True, description="Start the partner model from the one stored in the experience store (skill partner_model of "
        "store_dir) when there is one; without one the run only gathers experience."
    )
    learn: bool = Field(
        True, description="At the end of a successful carry store what the partner model learned (with the prior it started "
        "from) in the experience store, a new revision of partner_model, for the next run."
    )
    store_dir: str = Field("recordings/experience", description="Experience store the partner model is read from and stored to.")
    prior_weight: float = Field(
        1.0, gt=0, le=1, description="Share of the stored evidence the run starts with (1: all; less lets this partner's own "
        "samples outweigh the prior sooner)."
    )
    forget_s: float = Field(
        120.0, gt=0, description="Time constant of the partner model's fading: evidence this many seconds of carrying old "
        "weighs 1/e, s."
    )
    model_min_evidence_s: float = Field(
        5.0, ge=0, description="Labelled carrying the partner model must hold before it predicts, s."
    )
    model_max_error_m_s: float = Field(
        0.15, gt=0, description="The partner model predicts only while its RMS a-priori error is below this, m/s."
    )
    model_ridge: float = Field(
        1e-3, gt=0, description="Ridge regulariser of the partner model's least squares, feature^2 s (features: m/s and N)."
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
        Enough samples, small residual and a walking partner (``fit``); a model from experience
        with a small error and a walking partner (``model``).
    source : str
        ``"fit"`` (the window's quadratic fit) or ``"model"`` (the partner model from experience).
    experienced : bool
        The partner model from experience vouches for the predictions (:meth:`PartnerPredictor.model_usable`):
        started from a prior, it predicted this partner's walk a horizon ahead within its error bound
        over seconds of carrying, so a trusted prediction needs no probation.
    """

    velocity: NDArray[np.float64]
    yaw_rate: float
    residual_m: float
    samples: int
    trusted: bool
    source: str = "fit"
    experienced: bool = False

    @property
    def speed(self) -> float:
        return float(np.hypot(*self.velocity))


class PartnerPredictor:
    """A sliding-window quadratic fit of the partner's planar path, and the partner model it trains.

    Parameters
    ----------
    params : PredictionParams
    prior : PartnerModel, optional
        Experience of earlier runs; the run's model starts from it (its evidence times
        ``prior_weight``) and, once it vouches for itself, corrects the fit's prediction (and
        predicts before there is a fit). None: the model only learns.
    """

    def __init__(self, params: PredictionParams, prior: PartnerModel | None = None) -> None:
        self.params = params
        self.prior = prior
        self._t: deque[float] = deque()
        self._p: deque[NDArray[np.float64]] = deque()
        self.model = PartnerModel()
        # Features waiting for their label: (time s, features (8,), yaw rad, duration s, the fit's prediction then (2,),
        # robot frame, m/s).
        self._pending: deque[tuple[float, NDArray[np.float64], float, float, NDArray[np.float64]]] = deque()
        self._features: NDArray[np.float64] | None = None
        self._base = np.zeros(2)  # the reliable fit's prediction now (robot frame; zero without one), m/s
        self._yaw = 0.0
        self.predictions = 0  # predict() calls that returned a prediction, and those of them from the model
        self.model_predictions = 0
        self.reset_model()

    def reset(self) -> None:
        """Forget the window (the model's experience stays)."""
        self._t.clear()
        self._p.clear()
        self._pending.clear()
        self._features = None
        self._base = np.zeros(2)

    def reset_model(self) -> None:
        """Start the model again from the prior (or empty)."""
        self.model = PartnerModel() if self.prior is None else self.prior.scaled(self.params.prior_weight)

    def __len__(self) -> int:
        return len(self._t)

    def experience(self) -> PartnerModel:
        """What the model holds now with this run counted: the item a run stores for the next."""
        model = self.model.copy()
        model.runs += 1
        return model

    def add(self, t_s: float, position_xy: NDArray[np.float64], yaw: float = 0.0,
            grip_velocity_xy: NDArray[np.float64] | None = None, force_xy: NDArray[np.float64] | None = None) -> None:
        """Append one sample (time s, the partner's planar position m, odometry frame); drops samples older than the window.

        With ``grip_velocity_xy`` (m/s) and ``force_xy`` (N), both in the robot frame of heading ``yaw``
        (rad), the sample also trains the partner model: its features get their label ``horizon_s``
        later, from the fit.
        """
        if self._t and t_s <= self._t[-1]:
            return
        previous = self._t[-1] if self._t else None
        self._t.append(float(t_s))
        self._p.append(np.asarray(position_xy, dtype=float)[:2].copy())
        while self._t and self._t[-1] - self._t[0] > self.params.window_s + 1e-9:
            self._t.popleft()
            self._p.popleft()
        self._yaw = float(yaw)
        if grip_velocity_xy is None or force_xy is None:
            self._features = None
            return
        fit = self._fit()
        reliable = fit is not None and len(self._t) >= self.params.min_samples and fit[2] <= self.params.max_residual_m
        to_robot = rotation(-self._yaw)
        self._features = features(grip_velocity_xy, force_xy, to_robot @ fit[0] if reliable else None,
                                  to_robot @ self._clipped(fit[1]) if reliable else None)
        self._base = to_robot @ self._predict_fit().velocity if reliable else np.zeros(2)
        if previous is not None:
            self._pending.append((float(t_s), self._features.copy(), self._yaw, float(t_s) - previous, self._base.copy()))
        self._label(previous, fit if reliable else None)

    def _clipped(self, acceleration: NDArray[np.float64]) -> NDArray[np.float64]:
        """A fitted acceleration clipped to ``max_accel_m_s2``."""
        norm = float(np.hypot(*acceleration))
        limit = self.params.max_accel_m_s2
        return acceleration * (limit / norm) if norm > limit else acceleration

    def _label(self, previous: float | None, fit: tuple[NDArray[np.float64], NDArray[np.float64], float] | None) -> None:
        """Label the pending features that came due since the previous sample: the (reliable) fit's velocity now less
        what the fit predicted for now back then (robot frame of then): the model learns the fit's error."""
        p = self.params
        now = self._t[-1]
        reliable = fit is not None
        while self._pending and self._pending[0][0] + p.horizon_s <= now + 1e-9:
            t_i, phi, yaw_i, duration, base = self._pending.popleft()
            due_since_previous = previous is None or t_i + p.horizon_s > previous + 1e-9
            if reliable and due_since_previous:
                label = rotation(-yaw_i) @ fit[0] - base
                self.model.learn(phi, label, duration, p.forget_s, p.model_ridge)

    def _fit(self) -> tuple[NDArray[np.float64], NDArray[np.float64], float] | None:
        """(velocity now (2,), acceleration (2,), RMS residual m) of the window's quadratic fit; None below three samples."""
        n = len(self._t)
        if n < 3:
            return None
        t = np.array(self._t) - self._t[-1]
        positions = np.array(self._p)
        design = np.column_stack((np.ones(n), t, t * t))
        coefficients, *_ = np.linalg.lstsq(design, positions, rcond=None)
        residual = float(np.sqrt(np.mean(np.sum((design @ coefficients - positions) ** 2, axis=1))))
        return coefficients[1], 2.0 * coefficients[2], residual

    def model_usable(self) -> bool:
        """Whether the model may predict: it started from a prior, holds enough evidence and its error is small."""
        p = self.params
        return (self.prior is not None and self.model.evidence_s >= p.model_min_evidence_s
                and self.model.rms_error_m_s() <= p.model_max_error_m_s)

    def predict(self) -> Prediction | None:
        """The prediction: from the window's fit, or — once the partner model from experience vouches for itself
        (:meth:`model_usable`) — from the model, which also predicts before the window holds a fit; None if neither can."""
        fit = self._predict_fit()
        experienced = self.model_usable()
        if not experienced or self._features is None:
            self.predictions += fit is not None
            return fit
        p = self.params
        velocity = rotation(self._yaw) @ (self._base + self.model.predict(self._features, p.model_ridge))
        speed = float(np.hypot(*velocity))
        self.predictions += 1
        self.model_predictions += 1
        return Prediction(velocity, 0.0 if fit is None else fit.yaw_rate, 0.0 if fit is None else fit.residual_m,
                          len(self._t), speed >= p.min_speed_m_s, "model", True)

    def _predict_fit(self) -> Prediction | None:
        """The prediction from the window's quadratic fit; None with fewer than three samples."""
        fitted = self._fit()
        if fitted is None:
            return None
        n = len(self._t)
        p = self.params
        velocity_now, acceleration, residual = fitted
        acceleration = self._clipped(acceleration)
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


def rotation(yaw: float) -> NDArray[np.float64]:
    """The 2-D rotation (2, 2) by ``yaw`` rad."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])
