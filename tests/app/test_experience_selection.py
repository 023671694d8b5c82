"""The experience store keeps a skill's candidate query and its query selection, versioned and hashed like the rest."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.coaching.session import fit_selected_mpg
from app.experience import SELECTION, Demonstrations, ExperienceStore
from app.params import Params
from behaviours.signals import OBJECT_POSITION_QUERY, SignalSources, candidate_signals
from skills.motion.generalize import GPParams
from skills.motion.minimum_jerk import minimum_jerk
from skills.motion.select import QuerySelectionParams

DT = 0.02


def _demonstrations(m: int = 12) -> tuple[list[np.ndarray], list[SignalSources], np.ndarray]:
    """Straight 3-D 'joint' reaches to the object's position; the hand start, clock and draw vary without moving the goal."""
    rng = np.random.default_rng(0)
    t = np.arange(51) * DT
    objects = np.column_stack([rng.uniform(0.5, 0.7, m), rng.uniform(-0.1, 0.1, m), np.full(m, 0.8)])
    trajectories, sources = [], []
    for i, obj in enumerate(objects):
        trajectories.append(minimum_jerk(np.zeros(3), obj, t)[0])
        sources.append(SignalSources(obj, hand_start=np.array([0.4, -0.3, 1.0]) + rng.uniform(-0.01, 0.01, 3), table_height_m=0.72,
                                     clock_s=4.0 * i, draw=float(rng.uniform())))
    return trajectories, sources, objects


@pytest.fixture(scope="module")
def coached():
    trajectories, sources, objects = _demonstrations()
    params = Params(gp=GPParams(n_restarts=0), query_selection=QuerySelectionParams(subset_restarts=0))
    candidates = candidate_signals(sources, params.signals)
    model, selection = fit_selected_mpg(trajectories, candidates, OBJECT_POSITION_QUERY, DT, params, lambda goals: goals)
    demos = Demonstrations(objects, objects, objects, trajectories, DT, ("a", "b", "c"), candidates)
    return demos, model, selection


def test_the_candidates_and_the_selection_survive_the_store(tmp_path, coached):
    demos, model, selection = coached
    assert selection is not None and "object_x" in selection.chosen and "object_y" in selection.chosen
    assert not {"random_draw", "session_clock"} & set(selection.chosen)
    assert "object_z" in selection.constant and "table_height" in selection.constant
    store = ExperienceStore(tmp_path)
    files = store.save("reach", demos, model, {"world": "synthetic"}, selection)
    assert files["selection"].name == SELECTION
    back = store.load_demonstrations("reach")
    assert back.candidates.names == demos.candidates.names and back.candidates.units == demos.candidates.units
    np.testing.assert_array_equal(back.candidates.values, demos.candidates.values)
    np.testing.assert_array_equal(back.candidates.resolutions, demos.candidates.resolutions)
    assert store.load_selection("reach") == selection
    assert store.load_model("reach").query_names == selection.chosen
    manifest = store.manifest("reach")
    assert manifest["query"] == list(selection.chosen) and "selection" in manifest["files"] and manifest["revision"] == 1
    assert store.problem("reach") is None


def test_a_changed_selection_file_is_found_and_a_hand_chosen_revision_drops_it(tmp_path, coached):
    demos, model, selection = coached
    store = ExperienceStore(tmp_path)
    store.save("reach", demos, model, {"world": "synthetic"}, selection)
    path = tmp_path / "reach" / SELECTION
    data = json.loads(path.read_text())
    data["chosen"] = ["random_draw"]
    path.write_text(json.dumps(data))
    found = store.problem("reach")
    assert found is not None and found[0] == path and "SHA-256" in found[1]
    trajectories, sources, _ = _demonstrations()
    params = Params(gp=GPParams(n_restarts=0), query_selection=QuerySelectionParams(enabled=False))
    hand, none = fit_selected_mpg(trajectories, candidate_signals(sources, params.signals), OBJECT_POSITION_QUERY, DT, params,
                                  lambda goals: goals)
    assert none is None and hand.query_names == OBJECT_POSITION_QUERY
    store.save("reach", demos, hand, {"world": "synthetic"})
    assert store.load_selection("reach") is None and not path.exists()
    assert store.manifest("reach")["revision"] == 2 and store.problem("reach") is None


def test_demonstrations_without_candidates_still_load(tmp_path, coached):
    demos, model, _ = coached
    plain = Demonstrations(demos.queries, demos.targets, demos.final_positions, demos.trajectories, DT, demos.joint_names)
    store = ExperienceStore(tmp_path)
    store.save("old", plain, model, {})
    assert store.load_demonstrations("old").candidates is None and store.load_selection("old") is None
    with pytest.raises(ValueError, match="candidates: expected 12 rows"):
        Demonstrations(demos.queries, demos.targets, demos.final_positions, demos.trajectories, DT, demos.joint_names,
                       demos.candidates.rows(np.arange(5)))


def test_too_few_demonstrations_keep_the_hand_choice():
    trajectories, sources, _ = _demonstrations(m=5)
    params = Params(gp=GPParams(n_restarts=0))
    assert len(trajectories) < params.query_selection.min_demonstrations
    model, selection = fit_selected_mpg(trajectories, candidate_signals(sources, params.signals), OBJECT_POSITION_QUERY, DT, params,
                                        lambda goals: goals)
    assert selection is None and model.query_names == OBJECT_POSITION_QUERY and model.query_dim == 3
