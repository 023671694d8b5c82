"""A partner model learned from experience: the partner's velocity a horizon ahead from what the robot feels now (pure numpy).

Seed §2.2: prediction models "acquired from ... sensorimotor experience ... during cooperative task
execution". The quadratic fit of :class:`skills.motion.prediction.PartnerPredictor` needs a window
of the partner's path before it predicts; what it cannot know at the start of a walk is how *this
kind of pull* turns into walking. :class:`PartnerModel` learns that: a linear map, in the robot's
frame, from the features

    ``phi = (v_grip, f, v_fit, a_fit)`` (8,): the partner's grip velocity as the robot moves it (m/s),
    the planar interaction force (N) and the window fit's velocity (m/s) and acceleration (m/s^2) of
    the partner's intended position (zero while the fit is not reliable), all in the robot frame,

to the error, ``horizon_s`` later, of the window fit's prediction of the partner's intended
velocity (all of that velocity where there is no reliable fit), in the same frame: the label comes
from the fit once the path is known, so the robot labels its own experience. What the fit alone
cannot know is what experience gives: how a pull turns into walking before the fit has a window,
and how far a fit lags a speed-up or a slow-down. It is a weighted
least squares kept as sufficient statistics: ``A = sum w phi phi^T`` (8, 8), ``B = sum w phi y^T`` (8, 2), with each
sample weighted by its duration ``w`` (s) and all statistics fading with ``exp(-dt / forget_s)``, so
the evidence is counted in seconds of carrying and the model follows the current partner.
Statistics of several runs add up (:meth:`PartnerModel.merged`): that is how a prior is learned
from other runs and how each run adds to what the store holds. The model has no constant term: no
force and no motion predict a standing partner.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np
from numpy.typing import NDArray

#: What each feature is (the store writes it beside the statistics, so a model of other features is refused).
FEATURES = ("grip_vx_m_s", "grip_vy_m_s", "force_x_n", "force_y_n", "fit_vx_m_s", "fit_vy_m_s", "fit_ax_m_s2", "fit_ay_m_s2")
N_FEATURES = len(FEATURES)
#: Bin width (s) and bin count of the start-up profile: part of the stored format, like FEATURES.
STARTUP_BIN_S = 0.1
STARTUP_BINS = 25


def features(grip_velocity_xy: NDArray[np.float64], force_xy: NDArray[np.float64],
             fit_velocity_xy: NDArray[np.float64] | None = None, fit_acceleration_xy: NDArray[np.float64] | None = None
             ) -> NDArray[np.float64]:
    """The model's feature vector (8,): grip velocity (m/s), interaction force (N), the fit's velocity (m/s) and
    acceleration (m/s^2; both zero when None: no reliable fit), all (2,) in the robot frame."""
    fit_v = np.zeros(2) if fit_velocity_xy is None else np.asarray(fit_velocity_xy, float)[:2]
    fit_a = np.zeros(2) if fit_acceleration_xy is None else np.asarray(fit_acceleration_xy, float)[:2]
    return np.concatenate([np.asarray(grip_velocity_xy, float)[:2], np.asarray(force_xy, float)[:2], fit_v, fit_a])


@dataclass
class PartnerModel:
    """Sufficient statistics of the weighted least squares ``y = W^T phi`` (see the module docstring).

    Attributes
    ----------
    gram : ndarray, shape (8, 8)
        ``sum w phi phi^T``, units of feature^2 s.
    cross : ndarray, shape (8, 2)
        ``sum w phi y^T``.
    sq_error : float
        ``sum w |y - W^T phi|^2`` of each sample's error *before* it was learned (an honest,
        a-priori error), (m/s)^2 s.
    evidence_s : float
        ``sum w``: seconds of labelled carrying the statistics hold (faded).
    runs : int
        Runs whose experience the statistics hold.
    startup_sum : ndarray, shape (STARTUP_BINS,)
        Sum over start-ups of the partner's acceleration along its walk in each bin after it set off, m/s^2.
    startup_count : ndarray, shape (STARTUP_BINS,)
        Start-ups behind each bin of ``startup_sum`` (faded like the evidence).
    """

    gram: NDArray[np.float64] = field(default_factory=lambda: np.zeros((N_FEATURES, N_FEATURES)))
    cross: NDArray[np.float64] = field(default_factory=lambda: np.zeros((N_FEATURES, 2)))
    sq_error: float = 0.0
    evidence_s: float = 0.0
    runs: int = 0
    startup_sum: NDArray[np.float64] = field(default_factory=lambda: np.zeros(STARTUP_BINS))
    startup_count: NDArray[np.float64] = field(default_factory=lambda: np.zeros(STARTUP_BINS))

    def __post_init__(self) -> None:
        self.gram = np.array(self.gram, dtype=float)
        self.cross = np.array(self.cross, dtype=float)
        self.startup_sum = np.array(self.startup_sum, dtype=float)
        self.startup_count = np.array(self.startup_count, dtype=float)
        if self.gram.shape != (N_FEATURES, N_FEATURES) or self.cross.shape != (N_FEATURES, 2):
            raise ValueError(f"partner model: expected gram ({N_FEATURES}, {N_FEATURES}) and cross ({N_FEATURES}, 2), "
                             f"got {self.gram.shape} and {self.cross.shape}")
        if self.startup_sum.shape != (STARTUP_BINS,) or self.startup_count.shape != (STARTUP_BINS,):
            raise ValueError(f"partner model: expected start-up statistics ({STARTUP_BINS},), "
                             f"got {self.startup_sum.shape} and {self.startup_count.shape}")
        if not (np.all(np.isfinite(self.gram)) and np.all(np.isfinite(self.cross)) and np.isfinite(self.sq_error)
                and np.isfinite(self.evidence_s) and np.all(np.isfinite(self.startup_sum))
                and np.all(np.isfinite(self.startup_count))):
            raise ValueError("partner model: statistics contain NaN or infinity")
        if self.evidence_s < 0 or self.sq_error < 0 or np.any(self.startup_count < 0):
            raise ValueError("partner model: negative evidence or error")

    def copy(self) -> PartnerModel:
        return PartnerModel(self.gram.copy(), self.cross.copy(), self.sq_error, self.evidence_s, self.runs,
                            self.startup_sum.copy(), self.startup_count.copy())

    def scaled(self, weight: float) -> PartnerModel:
        """The same model with its evidence counted ``weight`` times (0..1 down-weights old experience)."""
        return PartnerModel(self.gram * weight, self.cross * weight, self.sq_error * weight, self.evidence_s * weight, self.runs,
                            self.startup_sum * weight, self.startup_count * weight)

    @staticmethod
    def merged(models: Iterable[PartnerModel]) -> PartnerModel:
        """The model of all ``models``' experience together (their statistics added)."""
        total = PartnerModel()
        for model in models:
            total.gram += model.gram
            total.cross += model.cross
            total.sq_error += model.sq_error
            total.evidence_s += model.evidence_s
            total.runs += model.runs
            total.startup_sum += model.startup_sum
            total.startup_count += model.startup_count
        return total

    def weights(self, ridge: float) -> NDArray[np.float64]:
        """``W`` (8, 2) of the ridge-regularised least squares (``ridge`` in feature^2 s)."""
        return np.linalg.solve(self.gram + ridge * np.eye(N_FEATURES), self.cross)

    def rms_error_m_s(self) -> float:
        """RMS a-priori prediction error, m/s (infinite without evidence)."""
        return float(np.sqrt(self.sq_error / self.evidence_s)) if self.evidence_s > 0 else float("inf")

    def predict(self, phi: NDArray[np.float64], ridge: float) -> NDArray[np.float64]:
        """The partner's velocity (2,) a horizon ahead, robot frame, m/s, for features ``phi`` (8,)."""
        return self.weights(ridge).T @ np.asarray(phi, float)

    def learn(self, phi: NDArray[np.float64], label: NDArray[np.float64], weight_s: float, forget_s: float, ridge: float) -> None:
        """Fade the statistics by ``exp(-weight_s / forget_s)``, then add one sample of duration ``weight_s`` (s).

        ``label`` (2,) is the partner's velocity a horizon after ``phi`` was felt, robot frame of
        that moment, m/s. The sample's error is scored before it is learned.
        """
        phi = np.asarray(phi, float)
        label = np.asarray(label, float)[:2]
        if weight_s <= 0:
            return
        error = label - self.predict(phi, ridge) if self.evidence_s > 0 else label
        fade = float(np.exp(-weight_s / forget_s))
        self.gram = fade * self.gram + weight_s * np.outer(phi, phi)
        self.cross = fade * self.cross + weight_s * np.outer(phi, label)
        self.sq_error = fade * self.sq_error + weight_s * float(error @ error)
        self.evidence_s = fade * self.evidence_s + weight_s
        self.startup_sum *= fade
        self.startup_count *= fade

    def learn_startup(self, accelerations: NDArray[np.float64]) -> None:
        """Add one start-up: the partner's acceleration along its walk (``STARTUP_BINS``,) m/s^2 per bin after it set
        off, NaN where a bin could not be labelled."""
        accelerations = np.asarray(accelerations, float)
        if accelerations.shape != (STARTUP_BINS,):
            raise ValueError(f"partner model: expected start-up accelerations ({STARTUP_BINS},), got {accelerations.shape}")
        known = np.isfinite(accelerations)
        self.startup_sum[known] += accelerations[known]
        self.startup_count[known] += 1.0

    def startup_acceleration(self, tau_s: float, min_count: float) -> float | None:
        """The partner's habitual acceleration along its walk ``tau_s`` after setting off, m/s^2; None outside the
        profile or where fewer than ``min_count`` start-ups back the bin."""
        if tau_s < 0:
            return None
        index = int(tau_s / STARTUP_BIN_S)
        if index >= STARTUP_BINS or self.startup_count[index] < min_count:
            return None
        return float(self.startup_sum[index] / self.startup_count[index])

    def startup_speed_gain(self, from_s: float, to_s: float, min_count: float) -> float | None:
        """Speed (m/s) the partner habitually gains along its walk between ``from_s`` and ``to_s`` after setting off: the
        profile's acceleration integrated; None where a bin on the way is outside the profile or backed by fewer than
        ``min_count`` start-ups."""
        if to_s <= from_s:
            return 0.0
        if from_s < 0 or to_s > STARTUP_BINS * STARTUP_BIN_S:
            return None
        gain = 0.0
        edge = from_s
        while edge < to_s - 1e-12:
            index = min(int(edge / STARTUP_BIN_S + 1e-9), STARTUP_BINS - 1)
            if self.startup_count[index] < min_count:
                return None
            upper = min((index + 1) * STARTUP_BIN_S, to_s)
            gain += (upper - edge) * self.startup_sum[index] / self.startup_count[index]
            edge = upper
        return float(gain)

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """The statistics as arrays (for the experience store)."""
        return {"gram": self.gram.copy(), "cross": self.cross.copy(),
                "scalars": np.array([self.sq_error, self.evidence_s, float(self.runs)]),
                "startup": np.stack([self.startup_sum, self.startup_count])}

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArray[np.float64]]) -> PartnerModel:
        """Inverse of :meth:`arrays`; ValueError (naming what is wrong) for arrays of another shape.

        Statistics stored before the start-up profile existed (no ``startup`` array) load with an empty profile."""
        try:
            scalars = np.asarray(arrays["scalars"], float)
            if scalars.shape != (3,):
                raise ValueError(f"partner model: expected 3 scalars, got shape {scalars.shape}")
            startup = np.asarray(arrays["startup"], float) if "startup" in arrays else np.zeros((2, STARTUP_BINS))
            if startup.shape != (2, STARTUP_BINS):
                raise ValueError(f"partner model: expected start-up statistics (2, {STARTUP_BINS}), got {startup.shape}")
            return cls(arrays["gram"], arrays["cross"], float(scalars[0]), float(scalars[1]), int(round(scalars[2])),
                       startup[0], startup[1])
        except KeyError as missing:
            raise ValueError(f"partner model: no {missing.args[0]!r} array") from None
