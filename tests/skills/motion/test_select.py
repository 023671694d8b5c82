"""Query selection: ARD relevance + LOO confirmation on seeded synthetic data; LOO against brute-force refits; records."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import cho_factor, cho_solve

from skills.motion.generalize import GPParams, ard_kernel
from skills.motion.select import (
    CandidateSignals,
    QuerySelection,
    QuerySelectionParams,
    ard_relevance,
    loo_means,
    select_query,
    standardise,
)

FAST = GPParams(n_restarts=1)
NAMES = ("a", "noise", "b", "clock", "floor", "c")


def _problem(seed: int, m: int = 50) -> tuple[CandidateSignals, np.ndarray]:
    """Outputs depend on a, b (strongly) and c (weakly, but beyond noise); noise, clock and floor are irrelevant."""
    rng = np.random.default_rng(seed)
    a, b, c = rng.uniform(-1, 1, (3, m))
    values = np.column_stack([a, rng.uniform(0, 1, m), b, 10.0 * np.arange(m), np.full(m, 0.3), c])
    y = np.column_stack([np.sin(2 * a) + b**2 + 0.3 * c, a * b, np.cos(b) - 0.2 * c, a + 0.5 * b])
    y = y + 1e-3 * rng.standard_normal(y.shape)
    return CandidateSignals(NAMES, ("m", "1", "m", "s", "1", "m"), values, np.full(len(NAMES), 1e-3)), y


@pytest.mark.parametrize("seed", [0, 1])
def test_selection_keeps_the_relevant_signals_and_drops_the_irrelevant(seed):
    candidates, y = _problem(seed)
    selection = select_query(candidates, y, gp_params=FAST)
    assert set(selection.chosen) == {"a", "b", "c"}
    assert selection.constant == ("floor",)
    assert selection.relevance["floor"] == 0.0 and selection.length_scales["floor"] is None
    for irrelevant in ("noise", "clock"):
        assert selection.relevance[irrelevant] < 0.01 < min(selection.relevance[n] for n in ("a", "b"))
    assert selection.chosen == ("a", "b", "c")  # the candidates' order, not the ranking
    # every subset tried is recorded, and the chosen one's error is the best within the tolerance
    errors = {frozenset(t.names): t.loo_error for t in selection.trials}
    assert selection.loo_error == errors[frozenset(selection.chosen)]
    for name in selection.chosen:  # each kept signal was tried out, and the subset without it is worse
        assert errors[frozenset(selection.chosen) - {name}] > selection.loo_error
    assert errors[frozenset({"a", "b"})] > selection.loo_error  # c is weak but real: dropping it costs


def test_the_prefix_search_tries_only_the_relevance_ranking_and_finds_the_same_signals():
    candidates, y = _problem(0)
    selection = select_query(candidates, y, gp_params=FAST, params=QuerySelectionParams(search="prefix"))
    assert set(selection.chosen) == {"a", "b", "c"}
    ranking = sorted((n for n in NAMES if n != "floor"), key=lambda n: -selection.relevance[n])
    forward = [set(t.names) for t in selection.trials if t.stage == "forward"]
    assert forward == [set(ranking[: k + 1]) for k in range(len(ranking))]


def test_relevance_ranks_a_strong_signal_above_a_weak_one():
    candidates, y = _problem(3)
    relevance, scales = ard_relevance(candidates, y, FAST)
    assert sum(relevance.values()) == pytest.approx(1.0)
    assert relevance["a"] > relevance["c"] and relevance["b"] > relevance["c"]
    assert scales["noise"] > scales["a"]


def _brute_force_loo(q: np.ndarray, y: np.ndarray, gp) -> np.ndarray:
    """Each example predicted by a GP refitted on the others (same hyperparameters, same output standardisation)."""
    ys = (y - gp.y_mean) / gp.y_std
    out = np.empty_like(y)
    h = gp.hyper
    for i in range(len(q)):
        rest = np.arange(len(q)) != i
        k = ard_kernel(q[rest], q[rest], h) + (h.noise_variance + gp.params.jitter) * np.eye(rest.sum())
        k_star = ard_kernel(q[i : i + 1], q[rest], h)[0]
        out[i] = gp.y_mean + (k_star @ cho_solve(cho_factor(k, lower=True), ys[rest])) * gp.y_std
    return out


def test_closed_form_loo_matches_brute_force_refits():
    candidates, y = _problem(4, m=30)
    q = candidates.column(["a", "b", "noise"])
    closed, gp = loo_means(q, y, FAST)
    np.testing.assert_allclose(closed, _brute_force_loo(q, y, gp), rtol=1e-6, atol=1e-8)


def test_recorded_loo_errors_are_those_of_refits():
    candidates, y = _problem(5, m=30)
    selection = select_query(candidates, y, gp_params=FAST)
    std = y.std(axis=0)
    subset_params = FAST.model_copy(update={"n_restarts": QuerySelectionParams().subset_restarts})
    for trial in selection.trials[:3]:
        q = candidates.column(list(trial.names))
        _, gp = loo_means(q, y, subset_params)
        brute = _brute_force_loo(q, y, gp)
        per_example = np.sqrt(np.mean(((brute - y) / std) ** 2, axis=1))
        assert trial.loo_error == pytest.approx(float(per_example.mean()), rel=1e-6)


def test_the_selection_survives_its_dict_form():
    candidates, y = _problem(6, m=25)
    selection = select_query(candidates, y, gp_params=FAST, params=QuerySelectionParams(backward=False))
    again = QuerySelection.from_dict(selection.as_dict())
    assert again == selection
    assert all(t.stage == "forward" for t in selection.trials)
    assert "relevance" in selection.summary()


def test_standardise_floors_the_spread_at_the_resolution():
    values = np.array([[0.0, 1.0], [1e-9, 3.0], [2e-9, 5.0]])
    z = standardise(values, [1e-3, 1e-3])
    assert np.abs(z[:, 0]).max() < 1e-5  # rounding noise is not blown up to unit spread
    assert z[:, 1].std() == pytest.approx(1.0)


def test_bad_input_is_refused():
    candidates, y = _problem(7, m=10)
    with pytest.raises(ValueError, match="at least 3"):
        select_query(candidates.rows(np.arange(2)), y[:2])
    flat = CandidateSignals(("floor",), ("1",), np.full((10, 1), 0.3), np.array([1e-3]))
    with pytest.raises(ValueError, match="every signal is constant"):
        select_query(flat, y)
    with pytest.raises(ValueError, match="outputs"):
        select_query(candidates, y[:5])
    with pytest.raises(ValueError, match="distinct"):
        CandidateSignals(("a", "a"), ("m", "m"), np.zeros((3, 2)), np.ones(2))
    with pytest.raises(ValueError, match="unknown"):
        candidates.column(["nope"])
