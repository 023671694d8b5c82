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
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.motion.partner_model import STARTUP_BIN_S, STARTUP_BINS, PartnerModel, features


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
    model_in_steady_walk: bool = Field(
        False, description="Add the partner model's correction also while a reliable fit follows the walk outside a "
        "start-up; false: the model corrects only where the fit cannot know (no reliable fit yet, or a start-up), since "
        "in a steady walk its linear correction biases speeds outside its experience."
    )
    startup_profile: bool = Field(
        True, description="With experience, a start-up's prediction carries the partner's habitual acceleration from the "
        "model's start-up profile (fed forward by the leading controller); false: velocity only."
    )
    startup_speed_gain: bool = Field(
        True, description="With the start-up profile, a start-up's predicted velocity also gains the speed the partner "
        "habitually gains over the horizon (the fit predicts the present speed)."
    )
    startup_onset_force_n: float = Field(
        3.0, gt=0, description="A walk starts when the planar force reaches this after the partner stood, N."
    )
    startup_rest_s: float = Field(
        0.5, ge=0, description="The partner must have stood (force under the onset force, no fitted walk) this long before "
        "a rise of the force counts as a start-up, s."
    )
    startup_fit_half_s: float = Field(
        0.2, gt=0, description="Half-width of the centred quadratic fit that labels each bin of the start-up profile, s."
    )
    startup_min_count: float = Field(
        0.5, gt=0, description="Start-ups (faded: one start-up counts a little less than 1 as carrying goes on) a bin of "
        "the profile needs before its acceleration is fed forward."
    )
    startup_end_force_n: float = Field(
        3.0, ge=0, description="A start-up's feed-forward ends for good once the force opposes the direction the partner "
        "set off in by more than this: the partner stopped speeding up before the habit said, N."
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
    acceleration : (2,)
        The partner's habitual acceleration at ``now + horizon`` during a start-up, from the model's start-up
        profile, odometry frame, m/s^2 (zero outside a start-up or without experience).
    """

    velocity: NDArray[np.float64]
    yaw_rate: float
    residual_m: float
    samples: int
    trusted: bool
    source: str = "fit"
    experienced: bool = False
    acceleration: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))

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
        self._reliable = False
        self._yaw = 0.0
        self.predictions = 0  # predict() calls that returned a prediction, and those of them from the model
        self.model_predictions = 0
        self.startups = 0  # start-ups detected, and those that labelled the profile
        self.startups_learned = 0
        self._force_n = 0.0
        self._pull = np.zeros(2)  # the latest planar force, robot frame, N
        self._rest_since: float | None = -np.inf  # a carry starts with the partner standing
        self._onset: float | None = None  # the current start-up's onset, s
        self._onset_direction = np.zeros(2)  # the pull's direction at the onset, odometry frame
        self._startup_fed = False  # the current start-up's profile is still fed forward
        self._track: list[tuple[float, NDArray[np.float64]]] = []  # (time s, position (2,)) around the start-up
        self.reset_model()

    def reset(self) -> None:
        """Forget the window (the model's experience stays)."""
        self._t.clear()
        self._p.clear()
        self._pending.clear()
        self._features = None
        self._base = np.zeros(2)
        self._reliable = False
        self._rest_since = -np.inf
        self._onset = None
        self._startup_fed = False
        self._track = []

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
        self._pull = np.asarray(force_xy, float)[:2].copy()
        self._force_n = float(np.hypot(*self._pull))
        self._watch_startup(float(t_s), self._force_n, float(np.hypot(*fit[0])) if reliable else 0.0)
        to_robot = rotation(-self._yaw)
        self._features = features(grip_velocity_xy, force_xy, to_robot @ fit[0] if reliable else None,
                                  to_robot @ self._clipped(fit[1]) if reliable else None)
        self._base = to_robot @ self._predict_fit().velocity if reliable else np.zeros(2)
        self._reliable = reliable
        if previous is not None:
            self._pending.append((float(t_s), self._features.copy(), self._yaw, float(t_s) - previous, self._base.copy()))
        self._label(previous, fit if reliable else None)

    def _watch_startup(self, t_s: float, force_n: float, fitted_speed: float) -> None:
        """Detect a start-up from rest, keep its path and, once it is long enough, label the model's profile with it."""
        p = self.params
        if self._onset is None:
            standing = force_n < p.startup_onset_force_n and fitted_speed < p.min_speed_m_s
            if standing:
                if self._rest_since is None:
                    self._rest_since = t_s
                return
            if self._rest_since is not None and t_s - self._rest_since >= p.startup_rest_s - 1e-9 \
                    and force_n >= p.startup_onset_force_n:
                self._onset = t_s
                self._onset_direction = self._pull_odometry() / force_n
                self._startup_fed = True
                self.startups += 1
                # The window's samples before the onset let the first bins' fits be centred.
                self._track = [(t, q.copy()) for t, q in zip(self._t, self._p) if t >= t_s - p.startup_fit_half_s - 1e-9]
            self._rest_since = None
            return
        self._track.append((t_s, self._p[-1].copy()))
        if float(self._pull_odometry() @ self._onset_direction) < -p.startup_end_force_n:
            self._startup_fed = False
        if t_s - self._onset >= STARTUP_BINS * STARTUP_BIN_S + p.startup_fit_half_s - 1e-9:
            accelerations = startup_accelerations(np.array([t for t, _ in self._track]) - self._onset,
                                                  np.array([q for _, q in self._track]), p.startup_fit_half_s)
            if accelerations is not None:
                self.model.learn_startup(accelerations)
                self.startups_learned += 1
            self._onset = None
            self._track = []

    def _pull_odometry(self) -> NDArray[np.float64]:
        """The latest planar force (2,), odometry frame, N."""
        return rotation(self._yaw) @ self._pull

    def in_startup(self) -> float | None:
        """Seconds since the current start-up's onset; None outside a start-up."""
        return None if self._onset is None or not self._t else self._t[-1] - self._onset

    def _startup_terms(self, velocity: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(acceleration (2,) m/s^2, speed gain (2,) m/s), odometry frame, of the current start-up from the profile: the
        habitual acceleration a horizon ahead, and the speed the partner habitually gains over the horizon; along the
        predicted velocity (the pull's direction while that is tiny); zeros outside a start-up or an unbacked bin."""
        p = self.params
        tau = self.in_startup()
        zero = (np.zeros(2), np.zeros(2))
        if not p.startup_profile or tau is None or not self._startup_fed:
            return zero
        magnitude = self.model.startup_acceleration(tau + p.horizon_s, p.startup_min_count)
        if magnitude is None:
            return zero
        gain = self.model.startup_speed_gain(tau, tau + p.horizon_s, p.startup_min_count) if p.startup_speed_gain else 0.0
        speed = float(np.hypot(*velocity))
        direction = velocity / speed if speed > 1e-6 else self._onset_direction
        return magnitude * direction, (gain or 0.0) * direction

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
        corrects = p.model_in_steady_walk or not self._reliable or self.in_startup() is not None
        correction = self.model.predict(self._features, p.model_ridge) if corrects else np.zeros(2)
        velocity = rotation(self._yaw) @ (self._base + correction)
        acceleration, gain = self._startup_terms(velocity)
        velocity = velocity + gain
        speed = float(np.hypot(*velocity))
        self.predictions += 1
        self.model_predictions += 1
        return Prediction(velocity, 0.0 if fit is None else fit.yaw_rate, 0.0 if fit is None else fit.residual_m,
                          len(self._t), speed >= p.min_speed_m_s, "model", True, acceleration)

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


def startup_accelerations(tau_s: NDArray[np.float64], positions: NDArray[np.float64], half_s: float
                          ) -> NDArray[np.float64] | None:
    """The partner's acceleration along its walk in each start-up bin, labelled in hindsight.

    Parameters
    ----------
    tau_s : (n,)
        Sample times since the onset, s (ascending; some may precede the onset).
    positions : (n, 2)
        The partner's planar positions then, m.
    half_s : float
        Half-width of the quadratic fit centred on each bin, s.

    Returns
    -------
    (STARTUP_BINS,) m/s^2, NaN for a bin the samples do not surround; None when the partner did not walk.
    """
    tau_s = np.asarray(tau_s, float)
    positions = np.asarray(positions, float)
    if len(tau_s) < 3:
        return None
    walk = positions[-1] - positions[0]
    length = float(np.hypot(*walk))
    if length < 1e-3:
        return None
    along = (positions - positions[0]) @ (walk / length)
    result = np.full(STARTUP_BINS, np.nan)
    for index in range(STARTUP_BINS):
        centre = (index + 0.5) * STARTUP_BIN_S
        near = np.abs(tau_s - centre) <= half_s + 1e-9
        if near.sum() < 5 or tau_s[near].min() > centre - 0.5 * half_s or tau_s[near].max() < centre + 0.5 * half_s:
            continue
        t = tau_s[near] - centre
        coefficients = np.polyfit(t, along[near], 2)
        result[index] = 2.0 * coefficients[0]
    return result


def rotation(yaw: float) -> NDArray[np.float64]:
    """The 2-D rotation (2, 2) by ``yaw`` rad."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])
