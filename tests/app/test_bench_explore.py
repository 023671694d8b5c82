"""``xperience bench explore``: the generated worlds (no simulation) and one small study end to end."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.bench import hypotheses, reach, recognition
from app.bench.campaign import SERIAL, CampaignResult, Outcome, Task, run_campaign
from app.bench.explore import (
    DEFAULT_KINDS,
    ERROR,
    KINDS,
    OTHER,
    SEED,
    SEED_RANGE,
    TARGET,
    TIMEOUT,
    ExploreDistribution,
    ExploreInputs,
    SegmentationProbe,
    check_seeds,
    explore_run,
    explore_figures,
    failure_class,
    footprint_gap_m,
    footprint_of,
    generate_worlds,
    segmentation_label,
    half_extent,
    store_reach,
    tilt_deg,
    world_row,
    write_worlds,
)
from app.cli import main
from app.coaching.push import grid_positions
from app.coaching.recognition_db import N_PUSHED, FirstNeedVocabulary, catalogue, ensure_vocabulary
from app.storage import InputError
from app.session import summary_path_for
from app.sim.evaluation import CaptureGroundTruth
from app.world import WORLDS_DIR, _footprints_overlap, load_world, parse_world
from behaviours.ports import ArmSide
from behaviours.push import PushParams
from tests.app.conftest import copy_push_skills, small_explore_world_text

TEMPLATE = WORLDS_DIR / "explore.toml"


def grid_reach(push: PushParams):
    """A stand-in for the coached skills' reach: each arm's coaching grid widened by the reach margin (what
    ``LearnedPush.reachable`` answers for models coached on that grid), with no experience store."""
    boxes = {side: (grid_positions(side, push).min(axis=0) - push.reach_margin_m, grid_positions(side, push).max(axis=0) + push.reach_margin_m)
             for side in (ArmSide.LEFT, ArmSide.RIGHT)}

    def reachable(side: ArmSide, xy) -> bool:
        low, high = boxes[side]
        return bool(np.all(np.asarray(xy)[:2] >= low) and np.all(np.asarray(xy)[:2] <= high))

    return reachable


REACH = grid_reach(PushParams())


def test_the_generator_gives_the_same_worlds_for_a_seed_and_others_for_another():
    first = generate_worlds(TEMPLATE, 6, SEED, REACH)
    again = generate_worlds(TEMPLATE, 6, SEED, REACH)
    assert [g.document for g in first] == [g.document for g in again]
    assert [g.spec.world for g in first] == [g.spec.world for g in again]
    other = generate_worlds(TEMPLATE, 6, SEED + 100, REACH)
    assert all(a.document["objects"] != b.document["objects"] for a, b in zip(first, other))
    # world k depends on its own seed only: a longer study starts with the same worlds
    assert [g.document for g in generate_worlds(TEMPLATE, 3, SEED, REACH)] == [g.document for g in first[:3]]


def test_every_generated_world_is_valid_and_runs_from_its_written_file(tmp_path: Path):
    generated = generate_worlds(TEMPLATE, 40, SEED, REACH)
    paths = write_worlds(generated, tmp_path)
    assert len(paths) == 40
    for g, path in zip(generated, paths):
        world = load_world(path)  # the schema and the robot model, as `xperience run` reads it
        assert world == g.spec.world
        assert world.task.name == "explore" and world.seed == g.spec.seed
        assert parse_world(tomllib.loads(path.read_text(encoding="utf-8")), str(path)) == world


def _seeds_in(value: Any) -> list[int]:
    """Every integer under a ``seed`` key anywhere in a parsed TOML document."""
    if isinstance(value, dict):
        found = [int(v) for k, v in value.items() if k == "seed" and isinstance(v, int)]
        return found + [s for v in value.values() for s in _seeds_in(v)]
    if isinstance(value, list):
        return [s for v in value for s in _seeds_in(v)]
    return []


def test_the_study_seeds_are_disjoint_from_every_shipped_world_and_every_tuned_study():
    start, stop = SEED_RANGE
    shipped = [s for path in sorted(WORLDS_DIR.glob("*.toml")) for s in _seeds_in(tomllib.loads(path.read_text(encoding="utf-8")))]
    assert len(shipped) >= 12  # world seeds and texture seeds
    study = recognition.RecognitionStudy()
    objects = catalogue()
    tuned = (shipped + list(range(hypotheses.SCENES)) + [1000 + k for k in range(reach.EPISODES)]
             + recognition.learning_seeds(study, objects[:N_PUSHED], recognition.uniform_catalogue())
             + [t.spec.seed for t in recognition.scene_tasks(study, objects, objects[:N_PUSHED])[0]]
             + list(range(1500, 2041)) + list(range(3500, 3942)))  # the recognition's validation scenes (README)
    assert not [s for s in tuned if start <= s < stop]
    generated = generate_worlds(TEMPLATE, 40, SEED, REACH)
    assert all(start <= g.spec.seed < stop for g in generated)
    check_seeds(stop - 40, 40)
    for seed, worlds in ((start - 1, 40), (stop - 39, 40), (0, 1)):
        with pytest.raises(InputError, match="--seed"):
            check_seeds(seed, worlds)


def test_footprint_gaps_agree_with_the_schemas_overlap_test():
    box = ("box", (0.0, 0.0), (0.05, 0.03), 0.0)
    assert math.isclose(footprint_gap_m(box, ("box", (0.13, 0.0), (0.05, 0.03), 0.0)), 0.03)
    assert math.isclose(footprint_gap_m(box, ("circle", (0.0, 0.08), (0.04,), 0.0)), 0.01)
    assert math.isclose(footprint_gap_m(("circle", (0.0, 0.0), (0.02,), 0.0), ("circle", (0.1, 0.0), (0.03,), 0.0)), 0.05)
    cross = ("box", (0.0, 0.0), (0.01, 0.2), 0.0)
    assert footprint_gap_m(("box", (0.0, 0.0), (0.2, 0.01), 0.0), cross) <= 0  # no corner inside the other
    rng = np.random.default_rng(3)
    for _ in range(2000):
        a, b = ({"shape": "cylinder", "radius": rng.uniform(0.02, 0.06)} if rng.uniform() < 0.3 else
                {"shape": "box", "size": [rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.2), 0.1]} for _ in range(2))
        for o in (a, b):
            o.update(position=list(rng.uniform(-0.15, 0.15, 2)), yaw_deg=rng.uniform(-180, 180))
        fa, fb = footprint_of(a), footprint_of(b)
        assert (footprint_gap_m(fa, fb) > 1e-6) == (not _footprints_overlap(fa, fb))


def test_the_distribution_bounds_hold_over_many_draws():
    d = ExploreDistribution()
    generated = generate_worlds(TEMPLATE, 200, SEED, REACH, d)
    table = load_world(TEMPLATE).table
    kinds, plain_shapes, neighbours = [], set(), []
    for g in generated:
        s = g.spec
        objects = {o["name"]: o for o in g.document["objects"]}
        target = objects[TARGET]
        assert s.kind == DEFAULT_KINDS[s.index % len(DEFAULT_KINDS)]
        kinds.append(s.kind)
        assert s.focus == (s.index % 2 == 0)
        focus = g.document["params"]["explore"].get("focus_xy_m")
        assert focus == (target["position"] if s.focus else None)
        assert s.world.params.explore.focus_xy_m == (tuple(target["position"]) if s.focus else None)
        # the target: centre in the reach band of at least one arm, any yaw
        xy = np.array(target["position"])
        assert REACH(ArmSide.LEFT, xy) or REACH(ArmSide.RIGHT, xy)
        assert set(s.reaching_arms) == {side.value for side in ArmSide if REACH(side, xy)}
        assert d.neighbours[0] <= s.neighbours <= d.neighbours[1] and len(objects) == s.neighbours + 1
        neighbours.append(s.neighbours)
        for o in objects.values():
            assert -180 <= o["yaw_deg"] < 180
            assert d.mass_kg[0] <= o["mass"] <= d.mass_kg[1] and d.friction[0] <= o["friction"] <= d.friction[1]
            # whole on the table, margin kept
            ex, ey = half_extent(footprint_of(o))
            assert abs(o["position"][0] - table.position[0]) + ex <= table.size[0] / 2 - d.table_margin_m + 1e-4
            assert abs(o["position"][1] - table.position[1]) + ey <= table.size[1] / 2 - d.table_margin_m + 1e-4
        _check_kind(s.kind, target, d)
        if s.kind == "plain":
            plain_shapes.add(target["shape"])
        names = list(objects)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                assert footprint_gap_m(footprint_of(objects[a]), footprint_of(objects[b])) >= d.gap_m - 1e-4, (s.index, a, b)
    assert {k: kinds.count(k) for k in DEFAULT_KINDS} == {k: 40 for k in DEFAULT_KINDS}
    assert plain_shapes == {"box", "cylinder"}
    assert set(neighbours) == set(range(d.neighbours[0], d.neighbours[1] + 1))  # every count drawn, none refused for room
    angles = [t["yaw_deg"] for g in generated for t in g.document["objects"] if t["name"] == TARGET]
    assert min(angles) < -150 and max(angles) > 150


def _check_kind(kind: str, o: dict[str, Any], d: ExploreDistribution) -> None:
    def within(value: float, bounds: tuple[float, float]) -> bool:
        return bounds[0] - 1e-4 <= value <= bounds[1] + 1e-4

    texture = o["texture"]
    if kind == "untextured":
        assert texture["shapes"] == 0 and texture["text_lines"] == 0
    elif kind == "plain":
        assert d.plain_shapes[0] <= texture["shapes"] <= d.plain_shapes[1] and texture["text_lines"] == 0
    else:
        assert d.textured_shapes[0] <= texture["shapes"] <= d.textured_shapes[1]
        lines = d.book_text_lines if kind == "book" else d.textured_text_lines
        assert lines[0] <= texture["text_lines"] <= lines[1]
    if kind == "box" or (kind in ("plain", "untextured") and o["shape"] == "box"):
        assert all(within(v, d.box_side_m) for v in o["size"])
    elif kind == "book":
        w, length, h = o["size"]
        assert within(w, d.book_width_m) and within(length, d.book_length_m) and within(h, d.book_height_m)
    elif kind == "bottle":
        assert within(o["radius"], d.bottle_radius_m) and within(o["height"], d.bottle_height_m)
    else:  # a can, or a plain cylinder (the heights of cans and bottles)
        assert within(o["radius"], d.can_radius_m)
        assert within(o["height"], d.can_height_m if kind == "can" else (d.can_height_m[0], d.bottle_height_m[1]))


def test_the_untextured_kind_is_a_study_of_its_own_and_leaves_the_default_worlds_alone():
    """Issue 18: ``--kinds untextured`` draws uniformly coloured boxes and cylinders; the default study has none and is unchanged."""
    assert "untextured" in KINDS and "untextured" not in ExploreDistribution().kinds
    d = ExploreDistribution(kinds=("untextured",))
    generated = generate_worlds(TEMPLATE, 12, SEED, REACH, d)
    shapes = set()
    for g in generated:
        for o in g.document["objects"]:  # the neighbours are drawn from the same kinds
            _check_kind("untextured", o, d)
        shapes.add({o["name"]: o for o in g.document["objects"]}[TARGET]["shape"])
    assert shapes == {"box", "cylinder"}
    mixed = generate_worlds(TEMPLATE, 12, SEED, REACH, ExploreDistribution(kinds=KINDS))
    assert [g.spec.kind for g in mixed] == [KINDS[k % len(KINDS)] for k in range(12)]
    default = generate_worlds(TEMPLATE, 5, SEED, REACH)
    assert [g.spec.kind for g in default] == list(DEFAULT_KINDS)


def test_an_empty_reach_band_is_refused_with_a_message():
    with pytest.raises(ValueError, match="within reach of either arm"):
        generate_worlds(TEMPLATE, 1, SEED, lambda side, xy: False)


def test_failures_are_classified_by_the_failing_nodes_message():
    assert failure_class("SUCCESS", None, True) is None
    assert failure_class("FAILURE", "object lost: 0 of its features seen after the re-gaze", False) == "lost"
    assert failure_class("FAILURE", "object out of reach of both arms at (0.430, 0.120) m", False) == "out_of_reach"
    assert failure_class("FAILURE", "no reachable hypothesis among 3", False) == "out_of_reach"
    assert failure_class("FAILURE", "no hypothesis moved in 3 pushes in a row", False) == "no_motion"
    assert failure_class("FAILURE", "no hypothesis of 10+ features near (0.5, 0.1) among 4", False) == "no_hypothesis"
    assert failure_class("FAILURE", "object off the table (at [0.9 0.4 0.7])", False) == "off_table"
    assert failure_class("FAILURE", "tipped over", False) == "tipped_over"
    assert failure_class("FAILURE", "something new", False) == OTHER
    assert failure_class("TIMEOUT", None, False) == TIMEOUT and failure_class("ERROR", "RuntimeError: x", False) == ERROR
    # a run that succeeded with fewer pushes than asked (not possible today) is no completion
    assert failure_class("SUCCESS", None, False) == OTHER


def test_tilt_is_the_up_axis_against_the_vertical():
    upright = np.eye(4)[:3].ravel()
    assert tilt_deg(upright) == 0.0
    lying = np.array([[1, 0, 0, 0.5], [0, 0, -1, 0.0], [0, 1, 0, 0.75]], dtype=float).ravel()  # 90 degrees about x
    assert math.isclose(tilt_deg(lying), 90.0)


def _summary(status: str, pushes: int, reason: str | None = None, tilt_about_x_deg: float = 0.0) -> dict[str, Any]:
    c, s = math.cos(math.radians(tilt_about_x_deg)), math.sin(math.radians(tilt_about_x_deg))
    pose = [1.0, 0.0, 0.0, 0.5, 0.0, c, -s, 0.0, 0.0, s, c, 0.75]
    return {"status": status, "pushes": pushes, "push_attempts": pushes + 1, "arms": ["right"] * pushes, "object": TARGET,
            "confirmed_on_object_frac": 0.9 + 0.01 * pushes, "final_object_poses": {TARGET: pose}, "failure_reason": reason,
            "failed_behaviour": None if reason is None else "Choose arm", "sim_s": 10.0 * pushes}


def test_the_figures_count_completions_failure_classes_and_rates_per_kind():
    generated = generate_worlds(TEMPLATE, 4, SEED, REACH, ExploreDistribution(kinds=("box", "bottle")))
    specs = [g.spec for g in generated]  # kinds box, bottle, box, bottle; focus on worlds 0 and 2
    probe = SegmentationProbe(labels=[TARGET, "neighbour_1"], shares=[1.0, 0.8], verified=2)
    rows = [world_row(specs[0], _summary("SUCCESS", 5), probe),
            world_row(specs[1], _summary("FAILURE", 1, "object lost: 0 of its features seen after the re-gaze", 90.0), SegmentationProbe()),
            world_row(specs[2], _summary("FAILURE", 2, "object out of reach of both arms at (0.430, 0.120) m"), SegmentationProbe())]
    outcomes = [Outcome(f"world-{k:02d}", "ok", row, wall_s=20.0 + k, cpu_s=10.0) for k, row in enumerate(rows)]
    outcomes.append(Outcome("world-03", "error", error="RuntimeError: boom\ntraceback"))
    result = CampaignResult("bench explore", outcomes, 4, {"backend": "local", "workers": 1, "address": None}, 100.0)
    f = explore_figures(result, specs)
    assert f["worlds"] == 4 and f["completed"] == 1 and f["completion_rate"] == 0.25
    assert f["failure_reasons"] == {"lost": 1, "out_of_reach": 1, ERROR: 1}
    assert f["completion_rate_by_kind"] == {"box": 0.5, "bottle": 0.0} and f["worlds_by_kind"] == {"box": 2, "bottle": 2}
    assert f["completion_rate_with_focus"] == 0.5 and f["completion_rate_without_focus"] == 0.0
    assert f["pushes_median"] == 1.5 and f["tipped_over"] == 1
    first = f["per_world"][0]
    assert first["completed"] and first["learned_object"] == "neighbour_1" and first["learned_target"] is False  # the last push's
    assert f["learned_other_object"] == 1 and f["learned_target_rate_completed"] == 0.0
    assert f["per_world"][1]["tipped"] and f["per_world"][1]["target_tilt_deg"] == 90.0
    assert f["per_world"][3]["failure_reason"] == "RuntimeError: boom" and f["per_world"][3]["status"] == "ERROR"
    assert f["failed_tasks"] == {"world-03": "RuntimeError: boom\ntraceback"}
    # a run that stopped short of the requested pushes is no completion, whatever its status says
    assert not world_row(specs[0], _summary("SUCCESS", specs[0].pushes - 1), SegmentationProbe())["completed"]


@pytest.fixture(scope="module")
def small_template(tmp_path_factory, small_push_skills) -> Path:
    """The explore world with the small worlds' 2 x 2 push skills, one push, a tiny vocabulary."""
    folder = tmp_path_factory.mktemp("bench_explore")
    store = folder / "store"
    path = folder / "explore_small.toml"
    path.write_text(small_explore_world_text(store).replace("max_sim_s = 90.0", "max_sim_s = 30.0"), encoding="utf-8")
    copy_push_skills(small_push_skills[0], store)
    ensure_vocabulary(store, load_world(path).params, FirstNeedVocabulary(words=40, images=1, features=1500, kmeans_iterations=3))
    return path


@pytest.mark.sim
def test_a_small_study_end_to_end_writes_its_figures_json_worlds_and_plot(small_template: Path, tmp_path: Path):
    out = tmp_path / "explore.json"
    code = main(["bench", "explore", "--world", str(small_template), "--worlds", "1", "--workers", "1", "--kinds", "can",
                 "--neighbours", "0:0", "--json", str(out), "--write-worlds", str(tmp_path / "worlds")])
    assert code == 0
    document = json.loads(out.read_text())
    assert document["study"] == "explore" and document["campaign"]["workers"] == 1 and "numpy" in document["versions"]
    f = document["figures"]
    for key in ("completion_rate", "failure_reasons", "completion_rate_by_kind", "pushes_median", "attempts_median",
                "confirmed_on_object_frac_median", "sim_s_median", "wall_s_per_world_median", "band", "distribution", "per_world"):
        assert key in f, key
    assert f["worlds"] == 1 and f["campaign"]["errors"] == 0
    row = f["per_world"][0]
    assert row["kind"] == "can" and row["focus"] is True and row["neighbours"] == 0 and row["requested_pushes"] == 1
    assert row["completed"] is True, (row["failure_class"], row["failure_reason"])
    assert row["pushes"] == 1 and row["attempts"] >= 1 and row["status"] == "SUCCESS" and row["failure_class"] is None
    assert row["learned_object"] == TARGET and row["learned_by_push"] == [TARGET] and row["tipped"] is False
    assert f["completion_rate"] == 1.0 and f["completion_rate_by_kind"] == {"can": 1.0} and f["failure_reasons"] == {}
    assert Path(f["plot"]["files"][0]).stat().st_size > 0
    assert load_world(tmp_path / "worlds" / "explore_00.toml").seed == row["seed"]


#: Summary keys that name the run's files or time its wall clock: the only ones a study's run and ``xperience run`` may differ in.
RUN_ONLY_KEYS = ("world", "recording", "wall_s")


@pytest.mark.sim
def test_a_study_world_and_xperience_run_of_its_written_file_give_the_same_summary(small_template: Path, tmp_path: Path):
    # issue 13: world 20 ended no_motion alone and out_of_reach in the study (two BLAS threads against one):
    # run_world now computes with one thread whatever the caller, so the two runs agree to the last bit
    template = load_world(small_template)
    generated = generate_worlds(small_template, 1, SEED, store_reach(template), ExploreDistribution(kinds=("box",), neighbours=(1, 1)), 1)
    path = write_worlds(generated, tmp_path / "worlds")[0]
    spec = generated[0].spec
    result = run_campaign("bench explore", [Task("world-00", spec)], lambda inputs, s: explore_run(inputs, s)[0],
                          ExploreInputs(small_template), SERIAL)
    study = result.outcomes[0].value
    out = tmp_path / "alone.rrd"
    assert main(["run", str(path), "--out", str(out)]) == 0
    alone = json.loads(summary_path_for(out).read_text())
    assert alone["world"] == str(path) and study["recording"] is None
    assert alone["push_attempts"] >= 1 and alone["final_object_poses"]  # a push ran: its contact would amplify any difference
    assert {k: v for k, v in study.items() if k not in RUN_ONLY_KEYS} == {k: v for k, v in alone.items() if k not in RUN_ONLY_KEYS}


def _capture(seg: np.ndarray) -> CaptureGroundTruth:
    eye, depth = np.eye(4), np.ones(seg.shape)
    return CaptureGroundTruth(0.0, eye, eye, seg, seg, depth, depth, {0: "table", 1: TARGET, 2: "neighbour_1", 3: "robot"})


def test_segmentation_label_counts_silhouette_edge_points_for_the_object_beside_them():
    # rows 0-9 table, the target fills columns 10-19 of rows 0-9 (TinyRenderer: row i at v = i + 1)
    seg = np.zeros((10, 30), np.int32)
    seg[:, 10:20] = 1
    seg[:, 25:] = 2
    on_target = np.array([[12.0, 5.0], [15.0, 6.0]])
    edge = np.array([[9.4, 3.0], [9.2, 4.0], [20.4, 5.0], [20.3, 7.0]])  # rounded onto the table, 1 px off the target
    label, share = segmentation_label(_capture(seg), np.vstack((on_target, edge)))
    assert (label, share) == (TARGET, 1.0)
    far = np.array([[5.0, 3.0], [6.0, 4.0], [4.0, 5.0], [3.0, 6.0], [2.0, 7.0]])  # table points 3+ px from any object
    assert segmentation_label(_capture(seg), np.vstack((on_target, far))) == ("table", round(5 / 7, 3))
    between = np.array([[24.0, 5.0]] * 3)  # 1 px from the neighbour only
    assert segmentation_label(_capture(seg), np.vstack((on_target, between))) == ("neighbour_1", 0.6)
