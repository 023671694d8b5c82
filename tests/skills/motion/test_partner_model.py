"""The partner model learned from experience, and how the predictor trains it and predicts from it (synthetic data)."""

from __future__ import annotations

import numpy as np
import pytest

from skills.motion.partner_model import N_FEATURES, PartnerModel, features
from skills.motion.prediction import PartnerPredictor, PredictionParams, rotation

RIDGE = PredictionParams().model_ridge
FORGET = 1e9  # no fading
#: (8, 2): the fit's error a horizon ahead for a partner walking at the grip's velocity plus a fiftieth of the pull
#: (less sideways) and a quarter second of the fitted acceleration: the whole walk where there is no fit (its
#: features zero), the grip's lead on the fit (v_grip - v_fit) plus pull and acceleration where there is one.
TRUE_W = np.array([[1.0, 0.0], [0.0, 1.0], [0.02, 0.0], [0.0, 0.01], [-1.0, 0.0], [0.0, -1.0], [0.25, 0.0], [0.0, 0.25]])
#: Spread of each feature in the synthetic samples (m/s, N, m/s, m/s^2).
SCALES = [0.5, 0.2, 20.0, 10.0, 0.5, 0.2, 0.5, 0.3]


def _trained(n: int, seed: int, weight_s: float = 0.02, w: np.ndarray = TRUE_W) -> PartnerModel:
    rng = np.random.default_rng(seed)
    model = PartnerModel()
    for _ in range(n):
        phi = rng.normal(0, SCALES)
        model.learn(phi, w.T @ phi, weight_s, FORGET, RIDGE)
    return model


def test_the_model_recovers_a_linear_partner_and_counts_its_evidence_in_seconds():
    model = _trained(400, seed=1)
    assert model.weights(RIDGE) == pytest.approx(TRUE_W, abs=0.01)  # the ridge shrinks a little
    assert model.evidence_s == pytest.approx(400 * 0.02)
    phi = features(np.array([0.3, 0.0]), np.array([15.0, 0.0]))
    assert model.predict(phi, RIDGE) == pytest.approx([0.3 + 15.0 / 50, 0.0], abs=1e-3)
    # The a-priori error: large for the first samples, then none; its RMS is finite and far below a sample's size.
    assert 0 < model.rms_error_m_s() < 0.2


def test_an_empty_model_predicts_nothing_and_has_no_error_estimate():
    model = PartnerModel()
    assert model.predict(np.ones(N_FEATURES), RIDGE) == pytest.approx([0.0, 0.0])
    assert model.rms_error_m_s() == float("inf")


def test_merged_statistics_are_those_of_all_the_samples_and_scaling_weighs_evidence():
    a, b = _trained(50, seed=2), _trained(70, seed=3)
    rng_a, rng_b = np.random.default_rng(2), np.random.default_rng(3)
    both = PartnerModel()
    for rng, n in ((rng_a, 50), (rng_b, 70)):
        for _ in range(n):
            phi = rng.normal(0, SCALES)
            both.learn(phi, TRUE_W.T @ phi, 0.02, FORGET, RIDGE)
    merged = PartnerModel.merged([a, b])
    assert merged.gram == pytest.approx(both.gram) and merged.cross == pytest.approx(both.cross)
    assert merged.evidence_s == pytest.approx(a.evidence_s + b.evidence_s)
    half = merged.scaled(0.5)
    assert half.evidence_s == pytest.approx(0.5 * merged.evidence_s)
    assert half.weights(1e-12) == pytest.approx(merged.weights(1e-12), abs=1e-6)  # the same map, half the weight


def test_fading_lets_a_new_partner_take_over():
    old = _trained(300, seed=4)
    other = TRUE_W.copy()
    other[2:4] *= 2.0  # a partner who pulls half as hard for the same walk
    rng = np.random.default_rng(5)
    faded, kept = old.copy(), old.copy()
    for _ in range(300):
        phi = rng.normal(0, SCALES)
        faded.learn(phi, other.T @ phi, 0.02, 1.0, RIDGE)
        kept.learn(phi, other.T @ phi, 0.02, FORGET, RIDGE)
    assert faded.weights(RIDGE)[2, 0] == pytest.approx(other[2, 0], rel=0.02)
    assert abs(kept.weights(RIDGE)[2, 0] - other[2, 0]) > 5 * abs(faded.weights(RIDGE)[2, 0] - other[2, 0])


def test_arrays_round_trip_and_bad_arrays_are_refused():
    model = _trained(20, seed=6)
    model.runs = 3
    back = PartnerModel.from_arrays(model.arrays())
    assert back.gram == pytest.approx(model.gram) and back.cross == pytest.approx(model.cross) and back.runs == 3
    with pytest.raises(ValueError, match="gram"):
        PartnerModel.from_arrays({**model.arrays(), "gram": np.zeros((4, 4))})
    with pytest.raises(ValueError, match="NaN"):
        PartnerModel.from_arrays({**model.arrays(), "cross": np.full((N_FEATURES, 2), np.nan)})
    with pytest.raises(ValueError, match="scalars"):
        PartnerModel.from_arrays({"gram": model.gram, "cross": model.cross})


def _walk(predictor: PartnerPredictor, speed, force, yaw: float, t0: float, n: int, dt: float = 0.02) -> None:
    """The partner walks along the heading ``yaw`` at ``speed(t)`` while the robot feels ``force(t)`` (robot frame)."""
    heading = rotation(yaw) @ np.array([1.0, 0.0])
    x = 0.0
    for k in range(n):
        t = t0 + k * dt
        x += speed(t) * dt
        predictor.add(t, x * heading, yaw, np.array([speed(t), 0.0]), np.array([force(t), 0.0]))


def test_the_predictor_labels_each_sample_with_the_fits_error_a_horizon_later_in_its_robot_frame():
    p = PredictionParams()
    predictor = PartnerPredictor(p)
    yaw = 0.7  # labels are rotated into the robot frame: the model learns the same map on any heading
    _walk(predictor, lambda t: 0.3 + 0.2 * t, lambda t: 10.0 + 5.0 * t, yaw, 0.0, 150)
    model = predictor.model
    assert model.evidence_s > 0 and predictor.prior is None
    # The speed a horizon later is 0.3 + 0.2 (t + h), the fit (at constant speed) predicted 0.3 + 0.2 t: on the
    # data's own features (grip and fit at speed v, the fit's acceleration 0.2, the pull 2.5 + 25 v) the model
    # learned the fit's error, 0.2 h.
    v = 0.5
    phi = features(np.array([v, 0.0]), np.array([2.5 + 25 * v, 0.0]), np.array([v, 0.0]), np.array([0.2, 0.0]))
    assert model.predict(phi, p.model_ridge)[0] == pytest.approx(0.2 * p.horizon_s, abs=0.01)
    assert abs(model.predict(phi, p.model_ridge)[1]) < 0.01


def test_without_a_prior_the_predictor_never_predicts_from_the_model():
    p = PredictionParams(model_min_evidence_s=0.0)
    predictor = PartnerPredictor(p)
    _walk(predictor, lambda t: 0.6, lambda t: 5.0, 0.0, 0.0, 200)
    assert predictor.model.evidence_s > 2.0 and predictor.predict().source == "fit"
    predictor.reset()  # a stop: the window is empty, the model learned plenty
    _walk(predictor, lambda t: 0.6, lambda t: 30.0, 0.0, 10.0, 2)
    assert predictor.predict() is None and predictor.model_predictions == 0


def test_with_a_prior_the_model_predicts_from_the_first_pull_and_goes_on_learning():
    p = PredictionParams()
    prior = _trained(600, seed=7)  # 12 s of experience of a partner who walks at v + f / 50 (+ a quarter second of a)
    predictor = PartnerPredictor(p, prior)
    assert predictor.model_usable()
    # The first sample of a walk: no fit yet, the model turns the pull into the partner's speed.
    predictor.add(0.0, np.zeros(2), 0.0, np.zeros(2), np.array([20.0, 0.0]))
    prediction = predictor.predict()
    assert prediction.source == "model" and prediction.trusted and prediction.experienced
    assert prediction.velocity == pytest.approx([20.0 / 50, 0.0], abs=0.01)
    # On a heading of 90 degrees the same pull (robot frame) predicts the walk along that heading.
    turned = PartnerPredictor(p, prior)
    turned.add(0.0, np.zeros(2), np.pi / 2, np.zeros(2), np.array([20.0, 0.0]))
    assert turned.predict().velocity == pytest.approx([0.0, 20.0 / 50], abs=0.01)
    # Walking on, the model keeps predicting (now with the fit among its features) and learns from this walk.
    _walk(predictor, lambda t: 0.6, lambda t: 2.0, 0.0, 0.02, 60)
    assert predictor.predict().source == "model" and predictor.model_predictions == 2
    assert predictor.model.evidence_s > prior.evidence_s
    assert not np.allclose(predictor.model.weights(p.model_ridge), prior.weights(p.model_ridge))
    assert predictor.experience().runs == prior.runs + 1


def test_a_prior_with_little_evidence_or_a_large_error_is_not_used():
    p = PredictionParams()
    thin = PartnerPredictor(p, _trained(10, seed=8))  # 0.2 s of experience
    assert not thin.model_usable()
    rng = np.random.default_rng(9)
    noisy = PartnerModel()
    for _ in range(600):
        phi = rng.normal(0, SCALES)
        noisy.learn(phi, TRUE_W.T @ phi + rng.normal(0, 0.5, 2), 0.02, FORGET, RIDGE)
    assert not PartnerPredictor(p, noisy).model_usable()
    weighted = PartnerPredictor(PredictionParams(prior_weight=0.25), _trained(600, seed=7))
    assert weighted.model.evidence_s == pytest.approx(0.25 * 600 * 0.02)
