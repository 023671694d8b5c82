"""The recognition study's protocol: object models after k pushes, and the Table II scoring (no simulation)."""

from __future__ import annotations

import numpy as np

from app.bench.recognition import database_after, score, views_after
from app.params import Params
from skills.learning.bag_of_features import View


def _view(label: str, word: int, source: str) -> View:
    bof = np.zeros(8)
    bof[word] = 1.0
    return View(label, bof, np.full(4, 0.25), source)


def _learned() -> dict[str, list[View]]:
    # "a" is first seen as word 0, after push 2 also as word 1; "b" always as word 2
    a = [_view("a", 0, "initial")] + [_view("a", 0 if k < 2 else 1, f"push{k + 1}") for k in range(3) for _ in range(2)]
    b = [_view("b", 2, "initial")] + [_view("b", 2, f"push{k + 1}") for k in range(3) for _ in range(2)]
    return {"a": a, "b": b}


def test_the_model_after_k_pushes_is_the_initial_view_then_the_snapshots_so_far():
    a = _learned()["a"]
    assert [v.source for v in views_after(a, 0)] == ["initial"]
    assert [v.source for v in views_after(a, 2)] == ["push1", "push1", "push2", "push2"]
    assert len(views_after(a, 5)) == 6  # all it has when the run verified fewer pushes
    full = database_after([_view("c", 3, "presegmented")], _learned(), None, Params())
    assert "initial" not in {v.source for v in full.views} and len(full.views) == 13


def test_stage_k_queries_are_scored_against_the_models_after_k_pushes():
    params = Params()
    learned = _learned()
    databases = {k: database_after([], learned, int(k), params) for k in ("0", "1", "2", "3", "5")}
    full = database_after([], learned, None, params)

    def query(pushes: int, word: int, truth: str) -> dict:
        v = _view(truth, word, "query")
        return {"pushes": pushes, "truth": truth, "bof": v.bof, "color": v.color}

    scenes = [
        # seen as word 1 from the start: only models that include push 3 know that view of "a"
        {"target": "a", "steps": [query(0, 1, "a"), query(1, 1, "a"), query(3, 1, "a")]},
        {"target": "b", "steps": [query(0, 2, "b"), query(0, 0, "a")]},  # a miss, then the next hypothesis: two stage-0 queries
        {"target": "a", "steps": [query(0, 0, "c")]},  # the segmentation landed on an object not learned by pushing
    ]
    s = score(scenes, databases, full, {"a", "b"})
    assert s["trials_by_pushes"] == {"0": 3, "1": 1, "2": 0, "3": 1, "5": 0}
    assert s["queries_on_other_objects"]["0"] == 1
    assert s["rate_by_pushes"]["3"] == 100.0 and s["rate_by_pushes"]["2"] is None
    assert s["rate_by_pushes"]["0"] == 100.0 and s["rate_by_pushes"]["1"] == 100.0  # the full model knows word 1 of "a"
    assert s["rate_by_pushes_unreached_as_failures"]["3"] == round(100 / 3, 1)  # two scenes never got there
    assert s["rate_matrix"]["1"]["3"] == 0.0  # the model after one push has no view of word 1
    # against the models after k pushes, "a" seen as word 1 is rejected at stage 0 (its one view is word 0)
    assert s["rate_by_pushes_model_after_k"]["0"] == round(200 / 3, 1)
    assert s["known_rejected_as_unknown_by_pushes"]["0"] == 0


def test_queries_on_unknown_objects_count_as_right_only_when_rejected():
    from app.bench.recognition import score_unknown

    params = Params()
    full = database_after([], _learned(), None, params)
    near_a, far = _view("x", 0, "query"), _view("x", 7, "query")  # word 0 is a's; no object has word 7
    scenes = [{"target": "x", "steps": [
        {"pushes": 0, "truth": "x", "bof": far.bof, "color": far.color},
        {"pushes": 1, "truth": "x", "bof": near_a.bof, "color": near_a.color},  # taken for "a": wrong
        {"pushes": 1, "truth": "a", "bof": near_a.bof, "color": near_a.color},  # a known neighbour: not counted
    ]}]
    s = score_unknown(scenes, full, {"x"})
    assert s["unknown_rejected_by_pushes"]["0"] == 100.0 and s["unknown_rejected_by_pushes"]["1"] == 0.0
    assert s["unknown_trials_by_pushes"] == {"0": 1, "1": 1, "2": 0, "3": 0, "5": 0}
