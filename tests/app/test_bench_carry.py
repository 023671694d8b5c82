"""``bench carry``'s held-out priors and its issue-18 figures, on campaign results made up here (no physics)."""

from __future__ import annotations

import numpy as np
import pytest

from app.bench.campaign import CampaignResult, Outcome
from app.bench.carry import PATHS, PRIOR, carry_tasks, held_out_priors, prior_figures, prior_tasks
from app.world import WORLDS_DIR
from skills.motion.partner_model import PartnerModel

WORLD = WORLDS_DIR / "carry_bar.toml"
NAMES = ("straight_slow", "left_turn", "stop_go")


def _learned(seed: int) -> PartnerModel:
    rng = np.random.default_rng(seed)
    model = PartnerModel()
    for _ in range(50):
        phi = rng.normal(size=8)
        model.learn(phi, phi[:2], 0.02, 120.0, 1e-3)
    model.runs = 1
    return model


def _run(early: float, mean: float, model: PartnerModel | None = None) -> dict:
    run = {"mean_force_N": mean, "peak_force_N": 3 * mean, "early_mean_force_N": early, "early_peak_force_N": 2 * early,
           "tracking_error_m": 0.01, "lead_share": 0.5, "max_tilt_deg": 0.5, "dropped": False, "status": "SUCCESS", "sim_s": 20.0,
           "fallbacks": 0, "model_share": 0.0}
    if model is not None:
        run["partner_model"] = model.arrays()
    return run


def test_each_path_gets_the_prior_learned_on_the_others_and_the_figures_compare_its_first_seconds():
    paths = {name: PATHS[name] for name in NAMES}
    tasks = carry_tasks(WORLD, paths)
    models = {name: _learned(k) for k, name in enumerate(NAMES)}
    early_no_prior = {"straight_slow": 6.0, "left_turn": 8.0, "stop_go": 10.0}
    outcomes = []
    for task in tasks:
        name, mode = task.spec.path, task.spec.mode
        value = _run(30.0, 25.0, models[name]) if mode == "follower" else _run(early_no_prior[name], 6.0, models[name])
        outcomes.append(Outcome(task.key, "ok", value))
    first = CampaignResult("bench carry", outcomes, len(tasks), {}, 1.0)
    priors = held_out_priors(tasks, first)
    for name in NAMES:  # held out: the path's own run is not in its prior
        expected = PartnerModel.merged([models[other] for other in NAMES if other != name])
        assert np.array_equal(priors[name].gram, expected.gram) and priors[name].runs == 2
    second = prior_tasks(WORLD, paths, priors)
    assert [t.key for t in second] == [f"{name}-{PRIOR}" for name in NAMES]
    assert all(t.spec.world.carry.mode == "predictive" and not t.spec.world.params.prediction.prior
               and not t.spec.world.params.prediction.learn for t in second)  # no stored model read or written
    assert np.array_equal(second[1].spec.prior["gram"], priors["left_turn"].gram)
    prior_result = CampaignResult("prior", [Outcome(t.key, "ok", _run(0.5 * early_no_prior[t.spec.path], 5.0)) for t in second],
                                  len(second), {}, 1.0)
    figures = prior_figures(tasks + second, first, prior_result)
    block = figures["prior"]
    assert block["paths"] == 3
    assert block["no_prior"]["early_mean_force_N"] == pytest.approx(8.0)
    assert block["prior"]["early_mean_force_N"] == pytest.approx(4.0)
    assert block["follower"]["early_mean_force_N"] == pytest.approx(30.0)
    assert block["early_force_reduction"] == pytest.approx(0.5) and block["target_early_reduction_30_percent"]
    assert figures["prior_early_force_reduction"] == pytest.approx(0.5)
    assert block["whole_force_reduction"] == pytest.approx(1 - 5.0 / 6.0, abs=1e-4)
    assert set(figures["per_path_prior"]) == set(NAMES) and "partner_model" not in figures["per_path_prior"]["stop_go"]
    # A path whose prior run failed is left out of the comparison, not counted as zero.
    failed = CampaignResult("prior", [*prior_result.outcomes[:2], Outcome(second[2].key, "error", error="boom")], 3, {}, 1.0)
    assert prior_figures(tasks + second, first, failed)["prior"]["paths"] == 2
