"""The partner model learned from experience, and how the predictor trains it and predicts from it (synthetic data)."""

from __future__ import annotations

import numpy as np
import pytest

from skills.motion.partner_model import N_FEATURES, STARTUP_BIN_S, STARTUP_BINS, PartnerModel, features
from skills.motion.prediction import PartnerPredictor, PredictionParams, rotation, startup_accelerations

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
    # The start-up profile travels with the statistics; a model stored before it existed loads with none.
    model.learn_startup(np.linspace(0.8, 0.0, STARTUP_BINS))
    back = PartnerModel.from_arrays(model.arrays())
    assert back.startup_sum == pytest.approx(model.startup_sum) and back.startup_count == pytest.approx(model.startup_count)
    old = {key: value for key, value in model.arrays().items() if key != "startup"}
    assert PartnerModel.from_arrays(old).startup_count.sum() == 0
    with pytest.raises(ValueError, match="start-up"):
        PartnerModel.from_arrays({**model.arrays(), "startup": np.zeros((2, STARTUP_BINS - 1))})
    with pytest.raises(ValueError, match="NaN"):
        PartnerModel.from_arrays({**model.arrays(), "startup": np.full((2, STARTUP_BINS), np.nan)})


RAMP_ACCEL = 0.8  # m/s^2
RAMP_CRUISE = 0.6  # m/s: reached after 0.75 s


def _ramp_speed(tau: float) -> float:
    """A partner setting off at ``tau`` = 0 from rest at RAMP_ACCEL up to RAMP_CRUISE."""
    return float(np.clip(RAMP_ACCEL * tau, 0.0, RAMP_CRUISE))


def test_a_startup_is_labelled_in_hindsight_with_its_acceleration_along_the_walk():
    dt, heading = 0.01, rotation(0.7) @ np.array([1.0, 0.0])
    tau = np.arange(-0.3, STARTUP_BINS * STARTUP_BIN_S + 0.3, dt)
    along = np.cumsum([_ramp_speed(t) * dt for t in tau])
    labels = startup_accelerations(tau, along[:, None] * heading, half_s=0.2)
    centres = (np.arange(STARTUP_BINS) + 0.5) * STARTUP_BIN_S
    ramp, cruise = (centres > 0.2) & (centres < 0.75 - 0.2), centres > 0.75 + 0.2
    assert labels[ramp] == pytest.approx(RAMP_ACCEL, abs=0.02)
    assert labels[cruise] == pytest.approx(0.0, abs=0.02)
    assert np.all(np.isfinite(labels))
    # A partner who stood throughout labels nothing.
    assert startup_accelerations(tau, np.zeros((len(tau), 2)), half_s=0.2) is None


def test_the_profile_integrates_to_the_speed_a_partner_habitually_gains():
    model = PartnerModel()
    profile = np.where((np.arange(STARTUP_BINS) + 0.5) * STARTUP_BIN_S < 0.75, RAMP_ACCEL, 0.0)
    model.learn_startup(profile)
    model.learn_startup(profile)
    assert model.startup_acceleration(0.3, min_count=2) == pytest.approx(RAMP_ACCEL)
    assert model.startup_acceleration(0.3, min_count=3) is None  # too few start-ups behind the bin
    assert model.startup_acceleration(STARTUP_BINS * STARTUP_BIN_S + 0.01, 1) is None  # beyond the profile
    assert model.startup_speed_gain(0.1, 0.35, 1) == pytest.approx(RAMP_ACCEL * 0.25)
    assert model.startup_speed_gain(0.0, 2.0, 1) == pytest.approx(RAMP_ACCEL * 0.7)  # the seven bins centred before 0.75 s
    assert model.startup_speed_gain(2.4, 2.7, 1) is None


def _set_off(predictor: PartnerPredictor, stand_s: float, walk_s: float, yaw: float = 0.0, dt: float = 0.02,
             pull_ns_m: float = 50.0):
    """The partner stands ``stand_s``, then sets off along ``yaw`` on the ramp; the pull grows with its speed (robot
    frame). Yields after each sample (time since setting off)."""
    heading = rotation(yaw) @ np.array([1.0, 0.0])
    x = 0.0
    for k in range(int(round((stand_s + walk_s) / dt))):
        tau = k * dt - stand_s
        speed = _ramp_speed(tau)
        x += speed * dt
        predictor.add(k * dt, x * heading, yaw, np.zeros(2), np.array([pull_ns_m * speed + (4.0 if tau >= 0 else 0.0), 0.0]))
        yield tau


def test_the_predictor_learns_a_startup_from_rest_and_with_experience_predicts_its_acceleration():
    p = PredictionParams()
    learner = PartnerPredictor(p)
    for _ in _set_off(learner, stand_s=1.0, walk_s=3.0):
        pass
    assert learner.startups == 1 and learner.startups_learned == 1
    assert learner.model.startup_acceleration(0.3, p.startup_min_count) == pytest.approx(RAMP_ACCEL, abs=0.05)
    assert learner.model.startup_acceleration(1.5, p.startup_min_count) == pytest.approx(0.0, abs=0.05)
    # Without a prior nothing of it is predicted: acceleration zero, the fit alone.
    assert np.all(learner.predict().acceleration == 0)
    # With experience (a linear map that vouches for itself and this start-up profile), a start-up's prediction
    # carries the habitual acceleration along the walk (a horizon ahead) and the speed it gains over the horizon.
    prior = _trained(600, seed=7)
    prior.startup_sum, prior.startup_count = learner.model.startup_sum.copy(), learner.model.startup_count.copy()
    yaw = np.pi / 2
    early = {}
    for use_profile in (True, False):
        predictor = PartnerPredictor(PredictionParams(startup_profile=use_profile), prior)
        seen = {}
        for tau in _set_off(predictor, stand_s=1.0, walk_s=3.0, yaw=yaw):
            seen[round(tau, 2)] = predictor.predict()
        early[use_profile] = seen[0.1]
        assert np.all(seen[-0.5].acceleration == 0)  # standing: no start-up yet
        assert np.all(seen[2.9].acceleration == 0)  # the profile's span is over
    assert early[True].acceleration == pytest.approx([0.0, RAMP_ACCEL], abs=0.06)  # along the 90 degree heading
    assert np.all(early[False].acceleration == 0)
    # The same start-up with the profile predicts the speed the partner gains over the horizon on top.
    assert early[True].velocity - early[False].velocity == pytest.approx([0.0, RAMP_ACCEL * p.horizon_s], abs=0.03)


def test_a_partner_who_stops_speeding_up_early_ends_the_startup_feed_forward():
    p = PredictionParams()
    prior = _trained(600, seed=7)
    prior.learn_startup(np.full(STARTUP_BINS, RAMP_ACCEL))  # a habit of speeding up for the whole profile
    predictor = PartnerPredictor(p, prior)
    accelerations = []
    x = 0.0
    for k in range(100):
        t = k * 0.02
        speed = _ramp_speed(t)
        x += speed * 0.02
        # The partner pulls while it speeds up; from 0.75 s it walks on and holds the over-leading robot back.
        pull = 50.0 * speed + 4.0 if t < 0.75 else -(p.startup_end_force_n + 2.0)
        predictor.add(t, np.array([x, 0.0]), 0.0, np.zeros(2), np.array([pull, 0.0]))
        accelerations.append(predictor.predict().acceleration[0])
    assert accelerations[10] == pytest.approx(RAMP_ACCEL)
    assert all(a == 0 for a in accelerations[40:])  # ended for good
    assert predictor.in_startup() is not None  # still labelling the profile


def test_in_a_steady_walk_the_fit_predicts_alone_unless_told_otherwise():
    prior = _trained(600, seed=7)
    for steady, expect_model_term in ((False, False), (True, True)):
        predictor = PartnerPredictor(PredictionParams(model_in_steady_walk=steady, max_residual_m=0.05), prior)
        # Three seconds into a steady walk: the start-up (from the carry's first pull) is over.
        _walk(predictor, lambda t: 0.6, lambda t: 5.0, 0.0, 0.0, 150)
        prediction = predictor.predict()
        assert prediction.source == "model" and predictor.in_startup() is None
        fit_only = predictor._predict_fit().velocity
        assert (not np.allclose(prediction.velocity, fit_only, atol=1e-6)) == expect_model_term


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
