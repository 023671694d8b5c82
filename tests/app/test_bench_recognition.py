"""The recognition study's protocol: object models after k pushes, and the Table II scoring (no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from app.bench.campaign import Backend
from app.bench.recognition import (
    N_OBJECTS,
    N_UNKNOWN,
    TRUTH_EDGE_RADIUS_PX,
    VALIDATION_QUERIES_FILE,
    RecognitionStudy,
    _save_queries,
    classify_scene,
    database_after,
    feature_owners,
    majority_owner,
    is_uniform,
    learning_tasks,
    scene_tasks,
    uniform_catalogue,
    with_regions,
    parse_compare,
    parse_only,
    rescore_study,
    run_only_scenes,
    run_recognition_benchmark,
    score,
    score_unknown,
    truth_changes,
    validation_scene_tasks,
    views_after,
    with_truth,
)
from app.storage import InputError
from app.params import Params
from app.coaching.recognition_db import catalogue, save_database
from skills.learning.bag_of_features import View
from tests.app.conftest import copy_push_skills, small_explore_world_text, without_timings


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


@pytest.fixture(scope="module")
def small_study(tmp_path_factory, small_push_skills):
    """The study at its smallest: a 2 x 2 push skill, a 20-word vocabulary, one object learned with one push, two test scenes of it."""
    folder = tmp_path_factory.mktemp("recognition")
    store = folder / "store"
    text = small_explore_world_text(store)
    text += """
[params.bag_of_features]
n_words = 20
vocabulary_features = 400
vocabulary_images = 2
kmeans_iterations = 10
"""
    world = folder / "recognition_small.toml"
    world.write_text(text, encoding="utf-8")
    copy_push_skills(small_push_skills[0], store)
    return RecognitionStudy(n_pushed=1, n_presegmented=1, views=2, learn_pushes=1, scenes=2, pushes=1, unknown_scenes=0,
                            n_uniform=0, world=world, store_root=store)


@pytest.mark.sim
def test_the_test_scenes_give_the_same_queries_on_one_process_two_workers_and_ray(small_study, local_ray, tmp_path):
    figures = run_recognition_benchmark(small_study, Backend(workers=1), compare=[Backend(workers=2), Backend("ray", workers=2)],
                                        partial_dir=tmp_path)
    assert figures["compared_backends_identical"] is True
    runs = figures["recognition_wall_s_by_backend"]
    assert [(r["backend"], r["workers"]) for r in runs] == [("local", 1), ("local", 2), ("ray", 2)]
    assert runs[0]["cluster_start_s"] == runs[1]["cluster_start_s"] == 0.0, "a local pool starts no cluster"
    assert all(abs(r["run_wall_s"] + r["cluster_start_s"] - r["wall_s"]) <= 0.11 for r in runs)
    assert figures["objects_in_db"] == 2 and figures["test_scenes"] == 2 and figures["unknown_test_scenes"] == 0
    assert figures["failed_tasks"] == {} and figures["campaign"]["test_scenes"]["errors"] == 0
    assert len(figures["test_scene_queries"]) == 2 and all(s["queries"] for s in figures["test_scene_queries"])
    assert (tmp_path / "learn.jsonl").exists() and (tmp_path / "scenes.jsonl").exists()
    # the figures come from the scenes' queries alone: resumed from the partial files, the same figures
    again = run_recognition_benchmark(small_study, Backend(workers=2), partial_dir=tmp_path, resume=True)
    assert again["campaign"]["test_scenes"]["resumed"] == 2 and again["campaign"]["learning"]["resumed"] == 1
    assert again["workers"] == 2
    compared = ("compared", "recognition_", "workers")
    assert without_timings(again) == without_timings({k: v for k, v in figures.items() if not k.startswith(compared)} | {"workers": 2})


def test_compare_lists_backends_and_names_the_option_when_wrong():
    assert parse_compare("1,2,ray:2") == [Backend(workers=1), Backend(workers=2), Backend("ray", 2)]
    assert parse_compare(None) == []
    with pytest.raises(ValueError, match="--compare-workers"):
        parse_compare("1,two")


def test_only_names_test_scenes_by_index_and_range_and_the_option_when_wrong():
    assert parse_only("4,19,42-44", 55) == [4, 19, 42, 43, 44]
    assert parse_only("3,3,2-3", 5) == [3, 2]
    for bad in ("55", "x", "4-2", "-1"):
        with pytest.raises(InputError, match="--only"):
            parse_only(bad, 55)


@pytest.mark.sim
def test_one_test_scene_alone_gives_the_queries_it_gave_in_the_full_study(small_study):
    figures = run_recognition_benchmark(small_study, Backend(workers=1))
    alone = run_only_scenes(small_study, "1")
    assert alone["only"] == [1] and alone["scenes"][0]["error"] is None and alone["scenes"][0]["tree_labels_agree"]
    assert [tuple(q) for q in alone["scenes"][0]["queries"]] == [tuple(q) for q in figures["test_scene_queries"][1]["queries"]]
    assert alone["scenes"][0]["status"] in ("SUCCESS", "FAILURE", "TIMEOUT")  # why a scene has no later query
    # the truth is read on exactly the features of the tree's queries
    assert alone["truth_changes"]["feature_mismatches"] == 0 and figures["truth_changes"]["feature_mismatches"] == 0


def test_the_uniform_objects_have_no_texture_and_come_after_every_other_scene_and_learning_run():
    """Issue 18: adding the uniform objects leaves every other test scene and learning run as it was, index by index."""
    uniform = uniform_catalogue()
    assert [o.name for o in uniform] == [f"uni{k:02d}" for k in range(5)] and all(is_uniform(o.name) for o in uniform)
    assert all(o.spec["texture"]["shapes"] == 0 and o.spec["texture"]["text_lines"] == 0 for o in uniform)
    assert len({tuple(o.spec["color"]) for o in uniform}) == 5 and not any(is_uniform(o.name) for o in catalogue())
    objects = catalogue()
    without, known = scene_tasks(RecognitionStudy(n_uniform=0), objects, objects[:15])
    with_them, known_too = scene_tasks(RecognitionStudy(), objects, objects[:15])
    assert known == known_too == 45 and len(with_them) == len(without) + 15
    assert [(t.key, t.spec) for t in with_them[:len(without)]] == [(t.key, t.spec) for t in without]
    added = with_them[len(without):]
    assert [t.spec.target for t in added] == [o.name for o in uniform for _ in range(3)]
    seeds = [t.spec.seed for t in with_them]
    assert len(set(seeds)) == len(seeds)  # no scene shares a world seed
    runs = learning_tasks(RecognitionStudy(), objects[:15], uniform)
    assert [t.key for t in runs[:15]] == [t.key for t in learning_tasks(RecognitionStudy(), objects[:15])]
    assert len({t.spec.seed for t in runs}) == 20
    params = Params()
    assert with_regions(params, False) is params and not params.segmentation.regions.enabled
    assert with_regions(params, True).segmentation.regions.enabled


def _rescore_store(tmp_path, reject_distance: float | None) -> tuple[RecognitionStudy, list[dict]]:
    """A store as a full study leaves it (database and saved queries, no simulation) and a world with the given rejection."""
    store = tmp_path / "store"
    learned, preseg = _learned(), [_view("c", 3, "presegmented")]
    save_database(database_after(preseg, learned, None, Params()), store, {})
    mixed = _view("a", 0, "query")
    mixed = View("a", 0.75 * mixed.bof + 0.25 * np.eye(8)[5], mixed.color, "query")  # 0.14 from a's views, 1.0 from the others'

    def step(pushes: int, view: View, truth: str) -> dict:
        return {"pushes": pushes, "truth": truth, "bof": view.bof, "color": view.color}

    scenes = [
        {"target": "a", "steps": [step(0, _view("a", 0, "query"), "a"), step(1, mixed, "a")]},
        {"target": "b", "steps": [{"pushes": 0, "truth": "b", "bof": None, "color": None}]},  # no histogram: never saved
        {"target": "x", "steps": [step(0, _view("x", 7, "query"), "x")]},  # an object the database lacks
    ]
    _save_queries(store, learned, scenes)
    text = small_explore_world_text(store)
    if reject_distance is not None:
        # a query decided alone (these are) is rejected past reject_distance_alone
        text += f"\n[params.bag_of_features]\nreject_distance = {reject_distance}\nreject_distance_alone = {reject_distance}\n"
    world = tmp_path / "world.toml"
    world.write_text(text, encoding="utf-8")
    return RecognitionStudy(world=world, store_root=store), scenes


def test_rescoring_the_saved_queries_gives_the_studys_figures_and_follows_the_worlds_rejection(tmp_path):
    study, scenes = _rescore_store(tmp_path, None)
    figures = rescore_study(study)
    learned = _learned()
    full = database_after([_view("c", 3, "presegmented")], learned, None, Params())
    databases = {k: database_after([_view("c", 3, "presegmented")], learned, int(k), Params()) for k in ("0", "1", "2", "3", "5")}
    saved = [{**s, "steps": [q for q in s["steps"] if q["bof"] is not None]} for s in scenes]
    expected = score(saved[:2], databases, full, {"a", "b"})
    for key in ("rate_by_pushes", "rate_by_pushes_unreached_as_failures", "trials_by_pushes", "rate_matrix", "test_scenes"):
        assert figures[key] == expected[key], key
    assert figures["test_scenes"] == 2 and figures["rate_by_pushes_unreached_as_failures"]["0"] == 50.0  # b's scene counts
    assert figures["unknown_rejected_by_pushes"] == score_unknown(saved[2:], full, {"x"})["unknown_rejected_by_pushes"]
    assert figures["unknown_rejected_by_pushes"]["0"] == 100.0
    assert figures["test_scene_queries"][0]["queries"] == [(0, "a", "a"), (1, "a", "a")]

    strict, _ = _rescore_store(tmp_path / "strict", 0.1)
    figures = rescore_study(strict)
    assert figures["test_scene_queries"][0]["queries"] == [(0, "a", "a"), (1, "a", "unknown")]  # 0.14 is past 0.1
    assert figures["rate_by_pushes"]["1"] == 0.0 and figures["known_rejected_as_unknown_by_pushes"]["1"] == 1


def test_rescoring_without_a_saved_study_names_the_option(tmp_path):
    world = tmp_path / "world.toml"
    world.write_text(small_explore_world_text(tmp_path / "empty"), encoding="utf-8")
    with pytest.raises(InputError, match="--rescore"):
        rescore_study(RecognitionStudy(world=world, store_root=tmp_path / "empty"))


def test_validation_scenes_are_drawn_like_the_test_scenes_from_their_own_seeds_and_unknown_objects():
    study, objects = RecognitionStudy(), catalogue()
    tests, known = scene_tasks(study, objects, objects[:15])
    valid = validation_scene_tasks(study, objects, objects[:15])
    assert [t.spec.target for t in valid[:45]] == [t.spec.target for t in tests[:known]]  # the same objects, 3 scenes each
    unknown = [t.spec.target for t in valid[45:]]
    assert unknown == [f"obj{k}" for k in range(N_OBJECTS + N_UNKNOWN, N_OBJECTS + 2 * N_UNKNOWN) for _ in range(2)]
    assert not set(unknown) & {t.spec.target for t in tests[known:]}  # never the test scenes' unknown objects
    seeds = [t.spec.seed for t in valid]
    assert len(set(seeds)) == len(seeds)
    assert not set(seeds) & ({t.spec.seed for t in tests} | {t.spec.seed for t in learning_tasks(study, objects[:15], uniform_catalogue())})
    assert all(s in range(1500, 2041) or s in range(3500, 3942) for s in seeds)  # the README's validation seeds
    assert all(v.spec.placed != t.spec.placed for v, t in zip(valid, tests))  # other poses and clutter


def _evidence_params(evidence_pushes: int, evidence: str = "histogram") -> Params:
    params = Params()
    # raw word shares: with idf the torn query below is no longer as far from a's views as from b's
    update = {"evidence_pushes": evidence_pushes, "evidence": evidence, "idf_weighting": False}
    return params.model_copy(update={"bag_of_features": params.bag_of_features.model_copy(update=update)})


def test_a_scenes_queries_after_pushes_are_decided_with_the_previous_pushes_of_the_same_hypothesis():
    a, b = _view("a", 0, "query"), _view("b", 2, "query")
    torn = View("a", 0.5 * (a.bof + b.bof), a.color, "query")  # as far from a's word-0 views as from b's: unknown alone

    def step(pushes: int, view: View) -> dict:
        return {"pushes": pushes, "truth": "a", "bof": view.bof, "color": view.color}

    steps = [step(0, torn), step(1, a), step(2, torn), step(0, torn), step(1, torn)]
    alone = database_after([], _learned(), None, _evidence_params(1))
    together = database_after([], _learned(), None, _evidence_params(2))
    assert classify_scene(alone, steps) == ["a" if k == 1 else "unknown" for k in range(5)]
    # push 2 with push 1's clear query: a; the initial queries and the next hypothesis' first push stay alone
    assert classify_scene(together, steps) == ["unknown", "a", "a", "unknown", "unknown"]
    for evidence in ("histogram", "distance"):  # every push of the hypothesis, accumulated or by mean distance: the same windows
        assert classify_scene(database_after([], _learned(), None, _evidence_params(0, evidence)), steps) == classify_scene(together, steps)
    scenes = [{"target": "a", "steps": steps}]
    assert score(scenes, {k: alone for k in ("0", "1", "2", "3", "5")}, alone, {"a"})["rate_by_pushes"]["2"] == 0.0
    assert score(scenes, {k: together for k in ("0", "1", "2", "3", "5")}, together, {"a"})["rate_by_pushes"]["2"] == 100.0


def test_rescoring_the_validation_queries_scores_them_against_the_studys_database(tmp_path):
    study, scenes = _rescore_store(tmp_path, None)
    with pytest.raises(InputError, match="--validation"):
        rescore_study(study, validation=True)
    valid = [scenes[0], scenes[2], {"target": "x", "steps": [{**scenes[0]["steps"][0], "truth": "x"}]}]  # x taken for a
    _save_queries(study.store_root, {}, valid, VALIDATION_QUERIES_FILE)
    figures = rescore_study(study, validation=True)
    assert figures["test_scenes"] == 1 and figures["unknown_test_scenes"] == 2
    assert figures["unknown_rejected_by_pushes"]["0"] == 50.0
    assert figures["test_scene_queries"][0]["queries"] == [(0, "a", "a"), (1, "a", "a")]
    assert rescore_study(study)["unknown_rejected_by_pushes"]["0"] == 100.0  # the test queries untouched


def test_rescoring_refuses_queries_saved_by_another_study_than_the_saved_databases(tmp_path):
    study, scenes = _rescore_store(tmp_path, None)
    other = {name: [View(v.label, v.bof[::-1].copy(), v.color, v.source) for v in views] for name, views in _learned().items()}
    _save_queries(study.store_root, other, scenes)
    with pytest.raises(InputError, match="not from the same full study"):
        rescore_study(study)


def test_the_store_option_is_the_store_the_runs_read_their_push_skills_from(tmp_path):
    # session 11: `--store` gave the vocabulary and database a new home while every learning run still read the
    # world's push skills, and failed at once where that store had none
    assert RecognitionStudy().params().push.skill_store == Params().push.skill_store
    study = RecognitionStudy(store_root=tmp_path / "mine")
    assert study.params().push.skill_store == str(tmp_path / "mine")
    assert study.store(study.params()) == tmp_path / "mine"


def _segmentation() -> tuple[np.ndarray, dict[int, str]]:
    """A 20 x 30 left image: the table (id 0) everywhere, object 'box' (id 5) in rows 5-9, columns 10-14, 'robot' (id 7) at column 29."""
    seg = np.zeros((20, 30), np.int32)
    seg[5:10, 10:15] = 5
    seg[:, 29] = 7
    return seg, {0: "table", 5: "box", 7: "robot"}


def _at(col: float, row: int) -> list[float]:
    return [col, row + 1]  # TinyRenderer's row i sits at v = i + 1 (FACTS)


def test_an_edge_point_one_pixel_off_the_object_is_the_objects():
    seg, names = _segmentation()
    left_edge, below = _at(9, 7), _at(12, 10)  # on the table pixel beside the box's left column, under its last row
    assert feature_owners(seg, names, np.array([left_edge, below])) == ["box", "box"]
    assert feature_owners(seg, names, np.array([left_edge, below]), edge_radius_px=0.0) == ["table", "table"]  # the old truth
    assert majority_owner(feature_owners(seg, names, np.array([left_edge, below, _at(12, 7)]))) == "box"
    # two pixels off along a diagonal (2.8 px) is beyond the radius: the table's
    assert feature_owners(seg, names, np.array([_at(8, 3)])) == ["table"]


def test_a_point_in_the_tables_middle_is_the_tables_and_no_feature_is_none():
    seg, names = _segmentation()
    assert TRUTH_EDGE_RADIUS_PX < 5  # the table's middle below lies farther than that from every object
    assert feature_owners(seg, names, np.array([_at(22, 15)])) == ["table"]
    assert majority_owner(feature_owners(seg, names, np.array([_at(22, 15), _at(24, 16), _at(12, 7)]))) == "table"
    assert majority_owner(feature_owners(seg, names, np.zeros((0, 2)))) == "none"
    assert majority_owner([]) == "none"


def test_a_feature_on_an_object_or_the_robot_keeps_its_pixels_label_and_the_robot_takes_no_edge_point():
    seg, names = _segmentation()
    assert feature_owners(seg, names, np.array([_at(12, 7), _at(29, 3)])) == ["box", "robot"]
    assert feature_owners(seg, names, np.array([_at(28, 3)])) == ["table"]  # beside the gripper: not an object's edge
    assert feature_owners(seg, {5: "box"}, np.array([_at(0, 0)])) == ["background"]  # an id without a name


def test_truth_changes_lists_the_queries_the_edge_radius_relabels_and_checks_the_feature_count():
    database = database_after([], _learned(), None, Params())
    a = _learned()["a"][1]
    steps = [{"pushes": 0, "truth": "a", "truth_pixel": "table", "bof": a.bof, "color": a.color, "features": 4, "truth_features": 4},
             {"pushes": 1, "truth": "a", "truth_pixel": "a", "bof": a.bof, "color": a.color, "features": 3, "truth_features": 2}]
    changes = truth_changes([{"target": "a", "steps": steps}], database)
    assert changes["changed_count"] == 1 and changes["changed"] == [["a", 0, "table", "a", "a"]]
    assert changes["feature_mismatches"] == 1 and changes["queries"] == 2
    assert [s["truth"] for s in with_truth([{"target": "a", "steps": steps}], "truth_pixel")[0]["steps"]] == ["table", "a"]
