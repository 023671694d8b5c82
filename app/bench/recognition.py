"""``xperience bench recognition``: the second paper's Table II in simulation.

Protocol
--------
1. **Vocabulary**: 1000 words, k-means of exactly 50000 SIFT descriptors drawn from 25 rendered scene
   stereo pairs of 6-9 catalogue objects (:func:`app.coaching.recognition_db.learn_vocabulary`), cached.
2. **Presegmented objects**: the 25 catalogue objects ``obj15``-``obj39``, each alone on the table at
   ``views`` (18) yaw angles, segmented by the simulator's ground-truth mask; cached (they depend on
   nothing this study measures).
3. **Learning by pushing** (the measured part, never cached): each of the 15 objects ``obj00``-``obj14``
   alone on the table in its *learning scenes* (at (0.58, -0.10) m, world seed ``seed + k``), explored by
   the explore tree with ``learn_pushes`` (8) pushes in all. ``learn_yaws_deg``: the object is put down at
   each of these yaws in turn, one learning scene per yaw (the j-th with world seed ``seed + k + 100 j``),
   the pushes shared out over them (:func:`learn_at_yaws`; (0,): one scene at yaw 0, sessions 1-12), as the
   seed's robot acquires "object views from different viewing directions": the pushes alone turn an object
   by only some tens of degrees (obj05 -22..+18, obj14 -12..+6), while the test scenes show it at up to
   45 degrees and their pushes turn it further. The initial hypothesis (of the first scene) gives one
   view; every verified push gives two (the accumulated and the visible confirmed features, with the
   colour histogram of their region), so the full model has 16 views (the paper's 15-20). The object's
   true yaw at each scene's start and after each verified push is a figure (``learn_yaw_cover_deg``).
   ``learn_wall_s`` is the wall time from building the learning simulation to the snapshot of the
   5th verified push — learning one object with 5 pushes — measured on the run itself.
4. **The object database**: the 25 presegmented objects and the 16 views of each pushed object
   (``<store>/objects/database.npz``): 40 objects with 15-20 histograms each, as in the paper.
   ``database(k)``, for a second reading, holds instead of the pushed objects' full models only the
   views their learning runs had after k verified pushes (the initial-hypothesis view for k = 0, the
   2k snapshot views for k >= 1).
5. **Recognition in clutter**: each pushed object in ``scenes`` (3) *test scenes* it was not learned
   in: 4-7 other catalogue objects (behind the push corridor or beside it on the left, none
   overlapping), the object itself at a random pose near the learning position (x, y within
   +-3 cm, yaw within +-45 degrees), world seeds disjoint from the learning ones and from the
   validation scenes the recognition's weights were chosen on. The recognize tree is given the
   learning position as its focus point (``ExploreParams.focus_xy_m``: "what is the object here?",
   the nominal position, not the drawn one) and segments the largest hypothesis near it by pushing
   (up to ``pushes`` (5) pushes); its query after j pushes is the initial hypothesis (j = 0) or the
   visible confirmed features after the j-th verified push, with the colour of their region (word
   and colour histograms). After a missed push the tree takes the next hypothesis, whose initial
   hypothesis is another stage-0 query.
6. **Unknown objects**: ``unknown_scenes`` (2) test scenes for each of 5 catalogue objects the
   database never learned (``obj40``-``obj44``), built the same way from their own seeds.
7. **Scoring**: the truth of a query is the object owning most of its features (exactly those the tree's
   query was made of; none: "none") in the simulator's segmentation of that capture, a feature on a table
   or background pixel within ``TRUTH_EDGE_RADIUS_PX`` of an object's pixels counting for that object (a
   uniform object's edge points lie on its silhouette; :func:`feature_owners`); ground truth enters only
   the scoring. Each query also keeps the pixel-only truth (``truth_pixel``) and ``truth_changes`` lists
   the queries whose truth differs. A query is correct when
   the 3-NN label equals the truth (a rejection as unknown is wrong). Table II rates count the
   queries whose truth is one of the 15 pushed objects; a query on an unknown object is right
   when it is rejected.

Validation scenes (``--validation``, :func:`validation_scene_tasks`): drawn like the test scenes (5-6) from
their own generators and world seeds, with 5 other unknown objects (``obj45``-``obj49``), run against
the database the last full study saved; a rejection rule or weight is chosen on them, the test scenes
only report it.

8. **Uniformly coloured objects** (issue 18): ``uniform`` (5) objects ``uni00``-``uni04``, drawn like
   the catalogue's (:func:`uniform_catalogue`: a box or a cylinder of the same sizes, a random
   colour) but with no texture at all, learned by pushing like the 15 (world seeds ``seed + 50 +
   k``) and tested in ``scenes`` clutter scenes each (after the unknown objects' scenes, so the
   others keep their indices; clutter from the textured catalogue and the other uniform objects).
   Their runs, learning and test, turn the region features on (``[params.segmentation.regions]
   enabled``: hypotheses, verification and the region term of the descriptor); every other run
   keeps them off, so its queries hold no region histogram and compare with the textured views
   exactly as before (:class:`~skills.learning.bag_of_features.ObjectDatabase`). Their rates
   are reported separately (``uniform``: the same figures as Table II's over their scenes).
   ``--uniform-only`` learns and tests only them, against the store's saved database with their
   views added, and scores the saved textured queries (``recognition_queries.npz``) against both
   databases (``textured_rescored``: the textured rates with and without the uniform views).

Figures
-------
``rate_by_pushes`` (keys "0", "1", "2", "3", "5"): the headline, the query after k pushes against
the database, Table II's reading (the paper's database holds the learned objects; what the pushes
in the recognition scene change is the query: "after the first push ... only the confirmed points
are used for recognition"). ``trials_by_pushes``: its query counts (a scene whose pushing stops
early has no query at later stages); ``rate_by_pushes_unreached_as_failures``: the same with every
test scene that did not reach stage k (with no query on a pushed object at that stage) counted as
a failure; ``known_rejected_as_unknown_by_pushes``: how many of the misses were rejections.
``unknown_rejected_by_pushes`` and ``unknown_trials_by_pushes``: the rejection of unknown objects.
``rate_by_pushes_model_after_k``: queries after k pushes against ``database(k)`` (the model after
k pushes both in learning and in recognition); ``rate_matrix`` [db pushes][query pushes]: all
combinations. ``per_object``, ``learn_wall_s_median``, ``learn_cpu_s_median``, ``verification``:
push attempts and verified pushes of the learning runs, by attempt index. ``objects_in_db``,
``views_in_db``, ``views_per_object``. The learned views and the queries' histograms are also
written to ``<store>/objects/recognition_queries.npz``.

``--relearn`` (:func:`run_relearn`): the learning runs again, the test scenes not: a recognize tree's pushes
never depend on the database, so the saved queries scored against the new learned views are the study's Table II.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import py_trees
from py_trees.common import Access, Status

from app.bench.campaign import SERIAL, Backend, CampaignResult, Outcome, Task, encode, run_campaign
from app.coaching.recognition_db import (
    N_OBJECTS,
    N_PUSHED,
    N_UNKNOWN,
    CatalogueObject,
    _urdf,
    cached_presegmented_views,
    catalogue,
    learn_vocabulary,
    load_database,
    random_scene,
    save_database,
    scene_world,
)
from app.params import Params
from app.session import hold_home_posture, task_context
from app.sim import build_simulation
from app.storage import InputError
from app.telemetry.null import NullRecorder
from app.world import WORLDS_DIR, load_world
from behaviours import explore
from behaviours.recognize import RESULTS, create_recognize_subtree, initial_histograms, initial_regions
from behaviours.trees import create_explore_tree
from skills.learning.bag_of_features import UNKNOWN, ObjectDatabase, View, evidence_window
from skills.motion.generalize import load_npz, save_npz_atomic

STAGES = ("0", "1", "2", "3", "5")
#: Uniformly coloured objects of the database (issue 18), their catalogue's seed and their learning scenes' world-seed offset.
N_UNIFORM, UNIFORM_SEED, UNIFORM_LEARN_SEED = 5, 2027, 50
#: Issue 18's target for them: the rate after 5 pushes, %.
UNIFORM_TARGET_RATE = 85
#: World-seed offset of the uniform objects' test scenes (10 per object), after the unknown objects' (3000).
UNIFORM_SCENE_SEED = 5000
#: Validation scenes (the scenes the recognition's tunables are chosen on, never the test scenes): their generators'
#: seed offsets (known, unknown objects) and world-seed offsets, inside the README's validation seed ranges
#: (1500-2040, 3500-3941), disjoint from the test scenes' (1000-1149, 3000-3049) and the uniform objects' (5000-).
VALIDATION_RNG, VALIDATION_UNKNOWN_RNG, VALIDATION_SCENE_SEED, VALIDATION_UNKNOWN_SEED = 400, 500, 1500, 3500
#: The validation scenes' unknown objects: drawn after the test scenes' (``obj45``...), so neither set sees the other's.
VALIDATION_UNKNOWN_FIRST = N_OBJECTS + N_UNKNOWN
#: Where the test scenes' and the validation scenes' queries are saved, in ``<store>/objects``.
QUERIES_FILE, VALIDATION_QUERIES_FILE = "recognition_queries.npz", "validation_queries.npz"
#: Where the pushed object stands when learned (right of the target point, where the pushes start), m.
LEARN_XY = (0.58, -0.1)
#: A test scene moves the object within this much of the learning position (m) and turns it within this (deg).
TEST_SHIFT_M, TEST_YAW_DEG = 0.03, 45.0
#: Sim-time budget of an explore or recognize run: the first gaze and hypotheses, then per push, s.
RUN_BASE_S, RUN_PER_PUSH_S = 12.0, 9.0


def _explore_params(path: Path | None = None) -> Params:
    return load_world(path or WORLDS_DIR / "explore.toml").params


def uniform_catalogue(count: int = N_UNIFORM, seed: int = UNIFORM_SEED) -> list[CatalogueObject]:
    """Issue 18: ``count`` uniformly coloured objects ``uni00``...: drawn as :func:`catalogue` draws (its own seed), no texture."""
    drawn = catalogue(seed=seed, count=count)
    return [CatalogueObject(f"uni{k:02d}", {**o.spec, "texture": {"seed": o.spec["texture"]["seed"], "shapes": 0, "text_lines": 0}})
            for k, o in enumerate(drawn)]


def with_regions(params: Params, on: bool) -> Params:
    """``params`` with the region features on (a uniform object's run), or unchanged."""
    if not on:
        return params
    regions = params.segmentation.regions.model_copy(update={"enabled": True})
    return params.model_copy(update={"segmentation": params.segmentation.model_copy(update={"regions": regions})})


def run_tree(world, factory: Callable, setup: dict[str, Any], max_sim_s: float,
             on_tick: Callable[[Any], bool | None] | None = None) -> tuple[str, Any]:
    """Tick a task tree on a simulation of ``world`` (no recording); returns (status, root).

    ``on_tick(sim)`` runs after every tick; returning True stops the run (status "STOPPED").
    """
    py_trees.blackboard.Blackboard.clear()
    context = task_context(world)
    root = factory(context)
    with build_simulation(world, _urdf()) as sim:
        sim.evaluation.record_captures()  # the probe labels queries from the capture's segmentation
        hold_home_posture(sim, world)
        py_trees.trees.setup(root, robot=sim.robot, recorder=NullRecorder(), **setup)
        tick_s = 1.0 / world.run.tick_hz
        status = "TIMEOUT"
        while sim.robot.clock.now_s() < max_sim_s:
            root.tick_once()
            if on_tick is not None and on_tick(sim):
                status = "STOPPED"
                break
            if root.status in (Status.SUCCESS, Status.FAILURE):
                status = root.status.value
                break
            sim.advance(tick_s)
        root.shutdown()
    return status, root


def _read(key: str):
    client = py_trees.blackboard.Client(name="bench recognition")
    client.register_key(key, access=Access.READ)
    return client.get(key) if client.exists(key) else None


def true_yaw_deg(sim, name: str) -> float:
    """The object's true yaw about the vertical (deg, -180..180; a figure only, never seen by the tree)."""
    m = sim.evaluation.object_pose(name).matrix
    return float(np.degrees(np.arctan2(m[1, 0], m[0, 0])))


def learn_by_pushing(obj, vocabulary, params: Params, pushes: int, seed: int, timed_pushes: int = 5, yaw_deg: float = 0.0,
                     first_push: int = 1) -> tuple[list[View], dict[str, Any]]:
    """Explore ``obj`` alone in its learning scene (standing at ``yaw_deg``) with ``pushes`` pushes.

    Returns its views in order — the initial hypothesis' (source "initial"), then two per verified
    push (source "push<k>", k from ``first_push``) — and the run's figures: status, verified pushes, verification flag of
    every push attempt, wall and CPU time of the run and ``wall_s_to_<timed_pushes>`` (to the
    snapshot of that verified push; None if the run verified fewer), and the object's true yaw at the start and after
    every verified push (``yaws_deg``: which sides the views show; ground truth, a figure only).
    """
    p = params.model_copy(update={"explore": params.explore.model_copy(update={"pushes": pushes})})
    p = with_regions(p, is_uniform(obj.name))
    world = scene_world([obj.placed(*LEARN_XY, yaw_deg)], seed=seed, params=p, task="explore")
    started, cpu = time.perf_counter(), time.process_time()
    timed: dict[str, float] = {}
    initial: list[View] = []
    seen: list[tuple[int, int]] = []
    yaws: list[float] = []
    records = [0]

    def on_tick(sim) -> None:
        if not yaws:
            yaws.append(true_yaw_deg(sim, obj.name))
        model, before = _read(explore.MODEL), _read(explore.BEFORE)
        if model is not None and model.pushes == 0 and (id(model), id(before)) not in seen:
            seen.append((id(model), id(before)))  # the current initial hypothesis (replaced after a miss)
            bof, color = initial_histograms(model, before, vocabulary, p)
            if color is not None:
                initial[:] = [View(obj.name, bof, color, "initial", initial_regions(model, before, p.segmentation.regions))]
        history = _read(explore.HISTORY) or []
        while records[0] < len(history):  # a push attempt ended: where its snapshot saw the object
            if history[records[0]].snapshot is not None and history[records[0]].snapshot.color is not None:
                yaws.append(true_yaw_deg(sim, obj.name))
            records[0] += 1
        if "wall" not in timed and sum(r.snapshot is not None for r in history) >= timed_pushes:
            timed["wall"], timed["cpu"] = time.perf_counter() - started, time.process_time() - cpu

    status, _ = run_tree(world, create_explore_tree, {"vocabulary": vocabulary}, RUN_BASE_S + RUN_PER_PUSH_S * pushes, on_tick)
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu
    history = _read(explore.HISTORY) or []
    views = list(initial)
    for record in history:
        s = record.snapshot
        if s is None or s.color is None:
            continue
        k = sum(v.source.startswith("push") for v in views) // 2 + first_push
        views.append(View(obj.name, s.accumulated, s.color, f"push{k}", s.regions))
        views.append(View(obj.name, s.visible, s.color, f"push{k}", s.regions))
    return views, {
        "status": status, "moved": sum(r.moved for r in history), "attempts": len(history),
        "verified_by_attempt": [bool(r.moved) for r in history],
        "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
        f"wall_s_to_{timed_pushes}": round(timed["wall"], 1) if "wall" in timed else None,
        f"cpu_s_to_{timed_pushes}": round(timed["cpu"], 1) if "cpu" in timed else None,
        "yaws_deg": [round(y, 1) for y in yaws],
    }


#: World-seed offset of an object's learning scene at its j-th learning yaw (j >= 1: ``seed + k + j * this``), clear of
#: the uniform objects' learning scenes (``seed + 50 + k``) and of every test and validation scene (1000-).
LEARN_YAW_SEED = 100


def split_pushes(pushes: int, scenes: int) -> list[int]:
    """``pushes`` learning pushes shared out over ``scenes`` learning scenes, the first ones taking the remainder (8, 3: 3, 3, 2)."""
    return [pushes // scenes + (j < pushes % scenes) for j in range(scenes)]


def yaw_spread_deg(yaws: list[float]) -> float:
    """How far around (deg, 0-360) the yaws ``yaws`` reach: 360 less the widest gap between neighbours on the circle."""
    if len(yaws) < 2:
        return 0.0
    angles = np.sort(np.mod(np.asarray(yaws, float), 360.0))
    gaps = np.diff(np.concatenate([angles, angles[:1] + 360.0]))
    return round(float(360.0 - gaps.max()), 1)


#: A learned view is counted as showing the object's sides within this much of the yaw it saw the object at, deg.
YAW_COVER_HALF_DEG = 20.0


def yaw_cover_deg(yaws: list[float], half_deg: float = YAW_COVER_HALF_DEG) -> float:
    """How much of the circle (deg, 0-360) lies within ``half_deg`` of one of the yaws ``yaws`` (1-degree bins)."""
    if not yaws:
        return 0.0
    bins = np.arange(360.0) + 0.5
    gap = np.abs((bins[:, None] - np.asarray(yaws, float)[None, :] + 180.0) % 360.0 - 180.0)
    return float(np.count_nonzero(gap.min(axis=1) <= half_deg))


def learn_at_yaws(obj, vocabulary, params: Params, pushes: int, seed: int, yaws_deg: tuple[float, ...] = (0.0,),
                  timed_pushes: int = 5) -> tuple[list[View], dict[str, Any]]:
    """:func:`learn_by_pushing` in one learning scene per yaw of ``yaws_deg`` (the object stood there at that yaw, as one
    puts it down for the robot again), the ``pushes`` shared out by :func:`split_pushes`; world seed ``seed`` for the
    first, ``seed + j * LEARN_YAW_SEED`` for the j-th.

    The views are the first scene's initial view and every scene's push views, numbered on across the scenes (the
    model after k pushes holds the first k verified pushes); the figures add up (``wall_s_to_<timed_pushes>`` from the
    first scene's start to that verified push, counting the scenes before it whole). One yaw: exactly
    :func:`learn_by_pushing`.
    """
    if len(yaws_deg) == 1:
        return learn_by_pushing(obj, vocabulary, params, pushes, seed, timed_pushes, yaws_deg[0])
    views: list[View] = []
    info: dict[str, Any] = {}
    done, wall, cpu, to_timed = 0, 0.0, 0.0, {}
    for j, (yaw, n) in enumerate(zip(yaws_deg, split_pushes(pushes, len(yaws_deg)))):
        if n == 0:
            continue
        got, run = learn_by_pushing(obj, vocabulary, params, n, seed + j * LEARN_YAW_SEED, max(timed_pushes - done, 1), yaw, done + 1)
        views += [v for v in got if v.source != "initial" or not views]
        if not to_timed and done + run["moved"] >= timed_pushes:
            key = f"_s_to_{max(timed_pushes - done, 1)}"
            to_timed = {"wall": wall + run["wall" + key], "cpu": cpu + run["cpu" + key]}
        done += run["moved"]
        wall, cpu = wall + run["wall_s"], cpu + run["cpu_s"]
        if not info:
            info = {k: v for k, v in run.items() if not k.startswith(("wall_s_to_", "cpu_s_to_"))}
        else:
            info["status"] = run["status"] if info["status"] == "SUCCESS" else info["status"]  # the first that did not succeed
            for key in ("moved", "attempts", "verified_by_attempt", "yaws_deg"):
                info[key] = info[key] + run[key]
    info.update({"wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "learn_yaws_deg": list(yaws_deg),
                 f"wall_s_to_{timed_pushes}": round(to_timed["wall"], 1) if to_timed else None,
                 f"cpu_s_to_{timed_pushes}": round(to_timed["cpu"], 1) if to_timed else None})
    return views, info


def views_after(views: list[View], pushes: int) -> list[View]:
    """The object model after ``pushes`` verified pushes: the initial view for 0, the snapshot views of pushes 1..k else."""
    if pushes == 0:
        return [v for v in views if v.source == "initial"]
    return [v for v in views if v.source.startswith("push") and int(v.source[4:]) <= pushes]


def database_after(presegmented: list[View], learned: dict[str, list[View]], pushes: int | None, params: Params) -> ObjectDatabase:
    """``database(k)``: the presegmented views and every pushed object's model after ``pushes`` pushes (None: all views)."""
    database = ObjectDatabase(params.bag_of_features)
    for view in presegmented:
        database.add(view)
    for views in learned.values():
        for view in ([v for v in views if v.source != "initial"] if pushes is None else views_after(views, pushes)):
            database.add(view)
    return database


#: Names of the segmentation that are no object: a feature on one of them is attributed to the nearest object pixel
#: within :data:`TRUTH_EDGE_RADIUS_PX` (an edge point), else keeps it.
NOT_OBJECTS = ("table", "floor", "background")
#: How far (px, the left image) a feature on the table or background may lie from an object's pixels and still be that
#: object's: a uniform object's features are region EDGE points on its silhouette boundary (issue 18), placed at the
#: grey-level gradient peak between the object's pixel and the table's (half a pixel either side), TinyRenderer's row
#: convention (row i at v = i + 1, FACTS) leaves another pixel of doubt along the rows, and the boundary's sub-pixel
#: refinement searches ``regions.gradient_half_window_px`` columns: rounding put about half of a silhouette's points on
#: the table pixel beside it. 2 px holds the first two; the textured test scenes' labels it changes are in the README.
TRUTH_EDGE_RADIUS_PX = 2.0


def feature_owners(segmentation: np.ndarray, names: dict[int, str], uv: np.ndarray,
                   edge_radius_px: float = TRUTH_EDGE_RADIUS_PX) -> list[str]:
    """The object each feature at ``uv`` (n, 2: column, row in the left image) shows, by the simulator's segmentation.

    ``segmentation`` (h, w) holds a body id per pixel (-1: background), ``names`` body id -> name. A feature
    on an object's (or the robot's) pixel is that body's; one on a :data:`NOT_OBJECTS` pixel is the nearest
    object's pixel within ``edge_radius_px`` (an edge point of an object's silhouette), else 'table', 'floor'
    or 'background' as it lies; 0 keeps the pixel's label (the old truth).
    """
    h, w = segmentation.shape
    uv = np.asarray(uv, float).reshape(-1, 2)
    cols = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.round(uv[:, 1]).astype(int) - 1, 0, h - 1)  # TinyRenderer's row i sits at v = i + 1 (FACTS)

    def name(body: int) -> str:
        return names.get(int(body), "background")

    reach = int(np.floor(edge_radius_px))
    dv, du = np.mgrid[-reach:reach + 1, -reach:reach + 1]
    inside = dv ** 2 + du ** 2 <= edge_radius_px ** 2
    dv, du, d2 = dv[inside], du[inside], (dv ** 2 + du ** 2)[inside]
    order = np.argsort(d2, kind="stable")  # nearest first (ties: row-major, deterministic)
    dv, du = dv[order], du[order]
    owners = []
    for r, c in zip(rows, cols):
        label = name(segmentation[r, c])
        if label in NOT_OBJECTS and reach > 0:
            rr, cc = r + dv, c + du
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            for body in segmentation[rr[ok], cc[ok]]:
                if name(body) not in NOT_OBJECTS and name(body) != "robot":
                    label = name(body)
                    break
        owners.append(label)
    return owners


def majority_owner(owners: list[str]) -> str:
    """The name most features belong to (ties: the first in name order); 'none' for a query on no feature."""
    if not owners:
        return "none"
    values, counts = np.unique(owners, return_counts=True)
    return str(values[np.argmax(counts)])


def _truth(sim, uv: np.ndarray, edge_radius_px: float = TRUTH_EDGE_RADIUS_PX) -> str:
    """The truth of a query whose features lie at ``uv`` in the last capture: the object owning most of them."""
    truth = sim.evaluation.last_capture()
    if truth is None or len(uv) == 0:
        return "none"
    return majority_owner(feature_owners(truth.segmentation_left, truth.names, uv, edge_radius_px))


#: Least distance between the centres of two objects of a clutter scene, m.
CLUTTER_MIN_CENTRES_M = 0.09


def _bounding_radius_m(obj: dict[str, Any]) -> float:
    """Radius of the circle that holds an [[objects]] table's footprint at any yaw, m."""
    if obj["shape"] == "cylinder":
        return float(obj["radius"])
    return 0.5 * float(np.hypot(obj["size"][0], obj["size"][1]))


def clutter_scene(target, others, rng: np.random.Generator) -> list[dict[str, Any]]:
    """A cluttered test scene: ``target`` near its learning pose and 4-7 of ``others`` behind or beside the push corridor."""
    shift = rng.uniform(-TEST_SHIFT_M, TEST_SHIFT_M, 2)
    placed = [target.placed(LEARN_XY[0] + shift[0], LEARN_XY[1] + shift[1], float(rng.uniform(-TEST_YAW_DEG, TEST_YAW_DEG)))]
    count = int(rng.integers(4, 8))
    # the others behind the push corridor (x > 0.72) or beside it on the left (y > 0.16), not overlapping
    for table in random_scene(rng, others, 3 * count, table_xy=(0.7, 0.05)):
        x, y = table["position"]
        # 9 cm from every placed object's centre, and never overlapping it: bounding circles of any yaw
        if (x > 0.72 or y > 0.16) and all(
            np.hypot(x - q["position"][0], y - q["position"][1]) > max(CLUTTER_MIN_CENTRES_M, _bounding_radius_m(table) + _bounding_radius_m(q))
            for q in placed
        ):
            placed.append(table)
        if len(placed) == count + 1:
            break
    return placed


def recognise_in_clutter(placed: list[dict[str, Any]], database: ObjectDatabase, vocabulary, params: Params, pushes: int,
                         seed: int, regions: bool = False, run: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every query of the recognize tree in one cluttered scene: stage (pushes), truth, histograms, the tree's own decision.

    ``regions``: the region features on (a uniform object's scene). ``run``, if given, receives the run's ``status``
    (SUCCESS, FAILURE or TIMEOUT: the sim-time budget) and the failing node's ``message``, why a scene has no later query.
    """
    p = params.model_copy(update={"explore": params.explore.model_copy(update={"pushes": pushes, "focus_xy_m": LEARN_XY})})
    p = with_regions(p, regions)
    world = scene_world(placed, seed=seed, params=p, task="recognize")
    steps: list[dict[str, Any]] = []

    def on_tick(sim) -> None:
        results = _read(RESULTS) or []
        while len(steps) < len(results):
            step = results[len(steps)]
            model = _read(explore.MODEL)
            # the features the tree's query was made of (behaviours.recognize: the initial hypothesis' features, or the
            # snapshot's, explore.snapshot_features: the visible confirmed ones, a model re-seeded by region its visible ones)
            members = list(model.features) if step.pushes == 0 else explore.snapshot_features(model, p.segmentation.regions)
            uv = np.array([f.uv for f in members]).reshape(-1, 2)
            steps.append({"pushes": step.pushes, "truth": _truth(sim, uv), "truth_pixel": _truth(sim, uv, 0.0),
                          "bof": step.bof, "color": step.color, "regions": step.regions,
                          "features": step.features, "truth_features": len(members), "tree_label": step.recognition.label})

    def factory(context):
        return create_recognize_subtree("Recognize", context.params, context.table)

    status, root = run_tree(world, factory, {"vocabulary": vocabulary, "object_database": database}, RUN_BASE_S + RUN_PER_PUSH_S * pushes, on_tick)
    if run is not None:
        failed = root.tip() if status == Status.FAILURE.value else None
        run.update({"status": status, "message": None if failed is None else f"{failed.name}: {failed.feedback_message}"})
    return steps


def classify(database: ObjectDatabase, step: dict[str, Any]) -> str:
    """The label of one query alone (the rule with ``evidence_pushes`` = 1)."""
    if step["bof"] is None:
        return UNKNOWN
    color = step["color"] if step["color"] is not None else np.zeros_like(database.views[0].color)
    return database.recognise(step["bof"], color, step.get("regions")).label


def classify_scene(database: ObjectDatabase, steps: list[dict[str, Any]]) -> list[str]:
    """The label of every query of one scene, in order, as the recognize tree decides them: each query after a push
    with those after the previous pushes of its hypothesis (``bag_of_features.evidence_pushes``, :func:`evidence_window`)."""
    pushes = [int(step["pushes"]) for step in steps]
    labels = []
    for i, step in enumerate(steps):
        window = [steps[j] for j in evidence_window(pushes, i, database.params.evidence_pushes) if steps[j]["bof"] is not None]
        if step["bof"] is None or not window:
            labels.append(UNKNOWN)
            continue
        empty = np.zeros_like(database.views[0].color)
        labels.append(database.recognise_all([(w["bof"], w["color"] if w["color"] is not None else empty, w.get("regions"))
                                              for w in window]).label)
    return labels


def _scene_labels(database: ObjectDatabase, steps: list[dict[str, Any]]) -> str:
    """The log's line of a scene's queries: stage, truth (and the pixel-only truth where it differs) and label of each."""
    def truth(s: dict[str, Any]) -> str:
        return s["truth"] if s.get("truth_pixel", s["truth"]) == s["truth"] else f"{s['truth']}(pixel {s['truth_pixel']})"
    return ", ".join(f"{s['pushes']}:{truth(s)}->{label}" for s, label in zip(steps, classify_scene(database, steps)))


def with_truth(scenes: list[dict[str, Any]], key: str) -> list[dict[str, Any]]:
    """``scenes`` with every query's truth read from ``key`` (e.g. ``truth_pixel``, the old pixel-only truth), where it has one."""
    return [{**scene, "steps": [{**step, "truth": step.get(key, step["truth"])} for step in scene["steps"]]} for scene in scenes]


def truth_changes(scenes: list[dict[str, Any]], database: ObjectDatabase) -> dict[str, Any]:
    """How the truth (:func:`feature_owners` with :data:`TRUTH_EDGE_RADIUS_PX`) differs from the pixel-only one, query by query.

    ``changed``: [scene target, stage, pixel truth, truth, label] of every query whose truth changed; ``feature_mismatches``:
    queries whose truth was read on another number of features than the tree's query held (should be 0).
    """
    changed, mismatches, queries = [], 0, 0
    for scene in scenes:
        labels = classify_scene(database, scene["steps"])
        for step, label in zip(scene["steps"], labels):
            queries += 1
            if "truth_pixel" in step and step["truth_pixel"] != step["truth"]:
                changed.append([scene["target"], step["pushes"], step["truth_pixel"], step["truth"], label])
            mismatches += "truth_features" in step and step["truth_features"] != step["features"]
    return {"queries": queries, "changed_count": len(changed), "changed": changed, "feature_mismatches": mismatches,
            "edge_radius_px": TRUTH_EDGE_RADIUS_PX}


def _rate(values: list[bool]) -> float | None:
    return round(100.0 * float(np.mean(values)), 1) if values else None


def score(scenes: list[dict[str, Any]], databases: dict[str, ObjectDatabase], full: ObjectDatabase, pushed: set[str],
          stages: tuple[str, ...] = STAGES) -> dict[str, Any]:
    """Table II figures from the test scenes' queries (see the module docstring).

    ``scenes``: one dict per test scene, ``target`` and ``steps`` (from :func:`recognise_in_clutter`).
    Every query whose truth is a pushed object counts at its stage: after a missed push the tree
    starts over on the next hypothesis, whose initial hypothesis is another stage-0 query.
    """
    matrix: dict[str, dict[str, list[bool]]] = {d: {q: [] for q in stages} for d in stages}
    full_db: dict[str, list[bool]] = {q: [] for q in stages}
    per_object: dict[str, dict[str, list[bool]]] = {}
    other = {q: 0 for q in stages}
    unreached = {q: 0 for q in stages}
    rejected_known = {q: 0 for q in stages}
    for scene in scenes:
        labels = {d: classify_scene(databases[d], scene["steps"]) for d in stages}
        full_labels = classify_scene(full, scene["steps"])
        for q in stages:
            indices = [i for i, step in enumerate(scene["steps"]) if str(step["pushes"]) == q]
            unreached[q] += not any(scene["steps"][i]["truth"] in pushed for i in indices)
            for i in indices:
                step = scene["steps"][i]
                if step["truth"] not in pushed:
                    other[q] += 1
                    continue
                for d in stages:
                    matrix[d][q].append(labels[d][i] == step["truth"])
                label = full_labels[i]
                full_db[q].append(label == step["truth"])
                rejected_known[q] += label == UNKNOWN
                per_object.setdefault(step["truth"], {}).setdefault(q, []).append(full_db[q][-1])
    n_scenes = len(scenes)
    return {
        "rate_by_pushes": {q: _rate(full_db[q]) for q in stages},
        "trials_by_pushes": {q: len(full_db[q]) for q in stages},
        "rate_by_pushes_unreached_as_failures": {q: _rate(full_db[q] + [False] * unreached[q]) for q in stages},
        "scenes_without_query_by_pushes": unreached,
        "known_rejected_as_unknown_by_pushes": rejected_known,
        "rate_by_pushes_model_after_k": {q: _rate(matrix[q][q]) for q in stages},
        "rate_matrix": {d: {q: _rate(matrix[d][q]) for q in stages} for d in stages},
        "queries_on_other_objects": other,
        "per_object": {name: {q: _rate(v) for q, v in sorted(st.items())} for name, st in sorted(per_object.items())},
        "test_scenes": n_scenes,
    }


def score_unknown(scenes: list[dict[str, Any]], full: ObjectDatabase, unknown: set[str],
                  stages: tuple[str, ...] = STAGES) -> dict[str, Any]:
    """Rejection of objects the (full) database does not hold: the share of queries on them (by truth) labelled unknown."""
    rejected: dict[str, list[bool]] = {q: [] for q in stages}
    for scene in scenes:
        for step, label in zip(scene["steps"], classify_scene(full, scene["steps"])):
            q = str(step["pushes"])
            if q in rejected and step["truth"] in unknown:
                rejected[q].append(label == UNKNOWN)
    return {"unknown_rejected_by_pushes": {q: _rate(v) for q, v in rejected.items()},
            "unknown_trials_by_pushes": {q: len(v) for q, v in rejected.items()}}


@dataclass(frozen=True)
class RecognitionStudy:
    """The study's sizes (the paper's by default) and where it reads its tunables and keeps its store.

    ``world`` gives the tunables (its ``[params]``: explore, push, bag_of_features ...); ``store_root``
    the experience store (default: the world's ``params.push.skill_store``), for the push skills the runs read too.
    """

    n_pushed: int = N_PUSHED
    n_presegmented: int = 25
    views: int = 18
    learn_pushes: int = 8
    #: The yaws (deg) an object stands at in its learning scenes, one scene per yaw, the ``learn_pushes`` shared out over
    #: them (:func:`learn_at_yaws`). (0,): one learning scene at yaw 0, the protocol of sessions 1-12. (0, 120, 240):
    #: chosen on the validation scenes (session 13, ``--relearn --validation``, 15 + 10 scenes; after 5 pushes right /
    #: unknown rejected): (0,) 92.3 / 100 %, (0, 90) 92.3 / 100, (0, 180) 84.6 / 100, (0, 120, 240) 100 / 100,
    #: (0, 90, 180, 270) 84.6 / 100 (2 pushes a scene; unknown rejected after 0 pushes 76.9 %).
    learn_yaws_deg: tuple[float, ...] = (0.0, 120.0, 240.0)
    scenes: int = 3
    pushes: int = 5
    unknown_scenes: int = 2
    n_uniform: int = N_UNIFORM
    seed: int = 0
    world: Path = WORLDS_DIR / "explore.toml"
    store_root: Path | None = None

    def params(self) -> Params:
        params = _explore_params(self.world)
        if self.store_root is None:
            return params
        # One store for everything: `--store` alone used to leave the runs reading the world's push skills.
        return params.model_copy(update={"push": params.push.model_copy(update={"skill_store": str(self.store_root)})})

    def store(self, params: Params) -> Path:
        return Path(self.store_root or params.push.skill_store)


@dataclass(frozen=True)
class LearnInputs:
    """What every learning run shares."""

    vocabulary: Any
    params: Params
    pushes: int
    yaws_deg: tuple[float, ...] = (0.0,)


@dataclass(frozen=True)
class LearnSpec:
    """One learning run: the object, alone in its learning scene with world seed ``seed``."""

    obj: Any  # CatalogueObject
    seed: int


def is_uniform(name: str) -> bool:
    """Whether a catalogue name is one of the uniformly coloured objects' (:func:`uniform_catalogue`)."""
    return name.startswith("uni")


@dataclass(frozen=True)
class SceneInputs:
    """What every test scene shares (sent once to each worker): the full database, the vocabulary, the tunables."""

    database: ObjectDatabase
    vocabulary: Any
    params: Params
    pushes: int


@dataclass(frozen=True)
class SceneSpec:
    """One test scene: the object to recognise (``target``), every object placed, the world seed."""

    target: str
    placed: list[dict[str, Any]]
    seed: int


def _view_row(view: View) -> dict[str, Any]:
    return {"label": view.label, "bof": view.bof, "color": view.color, "source": view.source, "regions": view.regions}


def learn_object(inputs: LearnInputs, spec: LearnSpec) -> dict[str, Any]:
    """A campaign task: :func:`learn_at_yaws` of one object; its views (as rows) and its run's figures."""
    views, info = learn_at_yaws(spec.obj, inputs.vocabulary, inputs.params, inputs.pushes, spec.seed, inputs.yaws_deg)
    return {"views": [_view_row(v) for v in views], "info": {**info, "views": len([v for v in views if v.source != "initial"])}}


def recognise_scene(inputs: SceneInputs, spec: SceneSpec) -> dict[str, Any]:
    """A campaign task: every query of the recognize tree in one test scene (:func:`recognise_in_clutter`)."""
    run: dict[str, Any] = {}
    steps = recognise_in_clutter(spec.placed, inputs.database, inputs.vocabulary, inputs.params, inputs.pushes, spec.seed,
                                 is_uniform(spec.target), run)
    return {"target": spec.target, "steps": steps, **run}


def learning_tasks(study: RecognitionStudy, pushed: list, uniform: list | None = None) -> list[Task]:
    """One learning run per pushed object, world seed ``seed + k``; then per uniform object, ``seed + 50 + k``."""
    return ([Task(f"learn-{obj.name}", LearnSpec(obj, study.seed + k)) for k, obj in enumerate(pushed)]
            + [Task(f"learn-{obj.name}", LearnSpec(obj, study.seed + UNIFORM_LEARN_SEED + k)) for k, obj in enumerate(uniform or [])])


def learning_seeds(study: RecognitionStudy, pushed: list, uniform: list | None = None) -> list[int]:
    """Every world seed the learning runs use: each task's first scene and its scenes at the other yaws (:func:`learn_at_yaws`)."""
    return [t.spec.seed + j * LEARN_YAW_SEED for t in learning_tasks(study, pushed, uniform) for j in range(len(study.learn_yaws_deg))]


def scene_tasks(study: RecognitionStudy, objects: list, pushed: list) -> tuple[list[Task], int]:
    """Every test scene, drawn up front: ``scenes`` per pushed object, then ``unknown_scenes`` per unknown object.

    Returns the tasks and how many of them (the first) show a pushed object. The two draws have their
    own generators, so that the known scenes do not depend on ``unknown_scenes``.
    """
    rng = np.random.default_rng(study.seed + 100)
    tasks = []
    for k, obj in enumerate(pushed):
        others = [o for o in objects if o.name != obj.name]
        for scene in range(study.scenes):
            tasks.append(Task(f"scene-{obj.name}-{scene}", SceneSpec(obj.name, clutter_scene(obj, others, rng),
                                                                       study.seed + 1000 + 10 * k + scene)))
    known = len(tasks)
    rng_unknown = np.random.default_rng(study.seed + 200)
    for k, obj in enumerate(catalogue(count=N_OBJECTS + N_UNKNOWN)[N_OBJECTS:]):
        for scene in range(study.unknown_scenes):
            tasks.append(Task(f"unknown-{obj.name}-{scene}", SceneSpec(obj.name, clutter_scene(obj, objects, rng_unknown),
                                                                         study.seed + 3000 + 10 * k + scene)))
    return tasks + uniform_scene_tasks(study, objects, uniform_catalogue(study.n_uniform)), known


def uniform_scene_tasks(study: RecognitionStudy, objects: list, uniform: list) -> list[Task]:
    """Issue 18: ``scenes`` test scenes per uniform object (their own generator and world seeds), clutter from the
    textured catalogue and the other uniform objects."""
    rng = np.random.default_rng(study.seed + 300)
    tasks = []
    for k, obj in enumerate(uniform):
        others = [o for o in objects + uniform if o.name != obj.name]
        for scene in range(study.scenes):
            tasks.append(Task(f"scene-{obj.name}-{scene}", SceneSpec(obj.name, clutter_scene(obj, others, rng),
                                                                       study.seed + UNIFORM_SCENE_SEED + 10 * k + scene)))
    return tasks


def validation_scene_tasks(study: RecognitionStudy, objects: list, pushed: list) -> list[Task]:
    """The validation scenes: drawn as :func:`scene_tasks` draws the test scenes, from their own generators and world seeds.

    ``scenes`` per pushed object (``valid-obj..``), then ``unknown_scenes`` for each of 5 objects the database
    never learned and the test scenes never show (``obj45``-``obj49``; ``unknown-valid-obj..``). A rejection
    rule or weight is chosen on these; the test scenes only report it.
    """
    rng = np.random.default_rng(study.seed + VALIDATION_RNG)
    tasks = []
    for k, obj in enumerate(pushed):
        others = [o for o in objects if o.name != obj.name]
        for scene in range(study.scenes):
            tasks.append(Task(f"valid-{obj.name}-{scene}", SceneSpec(obj.name, clutter_scene(obj, others, rng),
                                                                     study.seed + VALIDATION_SCENE_SEED + 10 * k + scene)))
    rng_unknown = np.random.default_rng(study.seed + VALIDATION_UNKNOWN_RNG)
    unknown = catalogue(count=VALIDATION_UNKNOWN_FIRST + N_UNKNOWN)[VALIDATION_UNKNOWN_FIRST:]
    for k, obj in enumerate(unknown):
        for scene in range(study.unknown_scenes):
            tasks.append(Task(f"unknown-valid-{obj.name}-{scene}", SceneSpec(obj.name, clutter_scene(obj, objects, rng_unknown),
                                                                             study.seed + VALIDATION_UNKNOWN_SEED + 10 * k + scene)))
    return tasks


def _saved_study(study: RecognitionStudy, option: str) -> tuple[Params, Path, ObjectDatabase]:
    """The study's tunables, its store and the database the last full study saved there (InputError naming ``option``
    when the store holds no database and saved queries)."""
    params = study.params()
    store = study.store(params)
    database = load_database(store, params.bag_of_features)
    if database is None or not (Path(store) / "objects" / QUERIES_FILE).exists():
        raise InputError(f"{option}: no saved database and queries in {store}/objects: run the full `xperience bench recognition` once")
    return params, store, database


def run_validation(study: RecognitionStudy, backend: Backend = SERIAL, progress: Callable[[str], None] | None = None
                   ) -> dict[str, Any]:
    """The validation scenes (:func:`validation_scene_tasks`) against the database the last full study saved; Table II on them.

    Their queries go to ``<store>/objects/validation_queries.npz`` (``--validation --rescore`` scores them
    again with other tunables); the figures are :func:`rescore_study`'s on that file.
    """
    log = progress or (lambda message: None)
    params, store, database = _saved_study(study, "--validation")
    vocabulary = learn_vocabulary(store, params, study.seed, progress=log)
    objects = catalogue()
    tasks = validation_scene_tasks(study, objects, objects[:study.n_pushed])
    run = run_campaign("bench recognition: validation scenes", tasks, recognise_scene, SceneInputs(database, vocabulary, params, study.pushes),
                       backend, progress=lambda o, d, t: log(f"{o.key} ({d}/{t}): " + (_scene_labels(database, o.value["steps"]) if o.ok() else f"ERROR {o.error}")))
    _save_queries(store, {}, [o.value for o in run.outcomes if o.ok()], VALIDATION_QUERIES_FILE)
    figures = rescore_study(study, validation=True)
    figures.update({"failed_tasks": {o.key: o.error for o in run.errors()}, "validation_wall_s": round(run.wall_s, 1),
                    "campaign": run.summary()})
    return figures


def learn_yaw_figures(learning: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Which sides the learned views show: per object the spread of its true yaws over the learning scenes' starts and
    verified pushes (:func:`yaw_spread_deg`) and the part of the circle they cover (:func:`yaw_cover_deg`), and their
    medians (ground truth, figures only)."""
    spread = {name: yaw_spread_deg(info["yaws_deg"]) for name, info in learning.items() if info.get("yaws_deg")}
    cover = {name: yaw_cover_deg(info["yaws_deg"]) for name, info in learning.items() if info.get("yaws_deg")}
    return {"learn_yaw_spread_deg": spread,
            "learn_yaw_spread_deg_median": round(float(np.median(list(spread.values()))), 1) if spread else None,
            # the circle within YAW_COVER_HALF_DEG of a learned yaw: two clusters 180 apart spread 190 but cover 80
            "learn_yaw_cover_deg": cover, "learn_yaw_cover_half_deg": YAW_COVER_HALF_DEG,
            "learn_yaw_cover_deg_median": round(float(np.median(list(cover.values()))), 1) if cover else None}


def _saved_learned(store: Path) -> tuple[dict[str, np.ndarray], dict[str, list[View]]]:
    """The saved test queries' file (its arrays) and the learned views it holds, per object, in order."""
    _, q = load_npz(Path(store) / "objects" / QUERIES_FILE, "recognition_queries")
    learned: dict[str, list[View]] = {}
    regions = q.get("view_regions")
    for k, (label, source) in enumerate(zip(q["view_labels"], q["view_sources"])):
        region = None if regions is None or np.isnan(regions[k]).any() else regions[k]
        learned.setdefault(str(label), []).append(View(str(label), q["view_bof"][k], q["view_color"][k], str(source), region))
    return q, learned


def _headline(figures: dict[str, Any]) -> dict[str, Any]:
    """Table II's reading after 5 pushes (and by stage) and the scenes wrong after 5 pushes, from :func:`rescore_study`'s figures."""
    pushed = set(figures["pushed_objects"])
    wrong, accepted = [], []
    for k, scene in enumerate(figures["test_scene_queries"]):
        fives = [(truth, label) for stage, truth, label in scene["queries"] if stage == 5]
        if any(truth in pushed and label != truth for truth, label in fives):  # a query on a pushed object mislabelled
            wrong.append(k)
        if scene["target"] not in pushed and not is_uniform(scene["target"]) and any(
                truth == scene["target"] and label != UNKNOWN for truth, label in fives):  # an unknown object taken for one
            accepted.append(k)
    keys = ("rate_by_pushes", "rate_by_pushes_unreached_as_failures", "trials_by_pushes", "unknown_rejected_by_pushes")
    return {**{key: figures[key] for key in keys}, "wrong_after_5": wrong, "unknown_accepted_after_5": accepted,
            **({"uniform_rate_by_pushes": figures["uniform"]["rate_by_pushes"]} if "uniform" in figures else {})}


def run_relearn(study: RecognitionStudy, backend: Backend = SERIAL, progress: Callable[[str], None] | None = None,
                validation_only: bool = False) -> dict[str, Any]:
    """Learn the pushed objects again into the store and score the saved test (and validation) queries against them.

    No test scene runs: a recognize tree's pushes never depend on the database (its Recognize nodes always succeed and
    only write the results), so the queries the last full study saved (``recognition_queries.npz``,
    ``validation_queries.npz``) are what the same scenes would give again, and Table II against the new learned views
    is the study's own figures, in the learning runs' time. The first ``n_pushed`` catalogue objects and the first
    ``n_uniform`` uniform ones are learned as the full study learns them (:func:`learn_at_yaws`, ``learn_pushes``,
    ``learn_yaws_deg``); every other object keeps its saved views, the presegmented ones too. The new database and the
    queries file with the new learned views (the same queries) are written, each atomically. Figures: ``before`` and
    ``test`` (and ``validation``, when the store has saved validation queries): :func:`rescore_study`'s headline on the
    saved and on the new views; the learning runs' figures and their yaws (:func:`learn_yaw_figures`).
    ``validation_only`` (``--relearn --validation``, to choose a protocol on): only the validation figures; the test
    queries are scored once, later, by ``--rescore`` on the store written.
    """
    log = progress or (lambda message: None)
    params, store, saved = _saved_study(study, "--relearn")
    has_validation = (Path(store) / "objects" / VALIDATION_QUERIES_FILE).exists()
    if validation_only and not has_validation:
        raise InputError(f"--relearn --validation: no saved validation queries in {store}/objects: run `xperience bench recognition --validation` once")

    def headlines() -> dict[str, Any]:
        out = {} if validation_only else {"test": _headline(rescore_study(study))}
        if has_validation:
            out["validation"] = _headline(rescore_study(study, validation=True))
        return out

    before = headlines()
    log(f"before: {json.dumps(before)}")
    vocabulary = learn_vocabulary(store, params, study.seed, progress=log)
    objects = catalogue()
    learning_run = run_campaign(
        "bench recognition: learning again", learning_tasks(study, objects[:study.n_pushed], uniform_catalogue(study.n_uniform)),
        learn_object, LearnInputs(vocabulary, params, study.learn_pushes, study.learn_yaws_deg), backend, None, False,
        lambda o, d, t: log(f"learned {o.key} ({d}/{t}): {o.value['info'] if o.ok() else o.error}"))
    relearned, learning = learned_views(learning_run)
    failed = {name: info.get("error") for name, info in learning.items() if info.get("status") == "ERROR"}
    if failed:
        raise InputError(f"--relearn: learning failed for {sorted(failed)} ({failed}); the store is left as it was")
    q, learned = _saved_learned(store)
    learned.update(relearned)
    presegmented = [v for v in saved.views if v.source == "presegmented"]
    full = database_after(presegmented, learned, None, params)
    views = [v for vs in learned.values() for v in vs]
    arrays = {k: v for k, v in q.items() if not k.startswith("view_")}
    arrays.update(view_labels=np.array([v.label for v in views]), view_sources=np.array([v.source for v in views]),
                  view_bof=np.stack([v.bof for v in views]), view_color=np.stack([v.color for v in views]),
                  **_region_rows("view_regions", [v.regions for v in views]))
    # the queries file first: a database that is not the queries file's is caught by rescore_study's check
    save_npz_atomic(Path(store) / "objects" / QUERIES_FILE, {"format_version": 1, "kind": "recognition_queries"}, **arrays)
    save_database(full, store, {"relearned": sorted(relearned), "learn_pushes": study.learn_pushes,
                                "learn_yaws_deg": list(study.learn_yaws_deg), "seed": study.seed})
    after = headlines()
    walls = [v["wall_s_to_5"] for v in learning.values() if v.get("wall_s_to_5") is not None]
    return {"relearned": sorted(relearned), "learn_yaws_deg": list(study.learn_yaws_deg), "before": before, **after,
            "views_per_object": {n: len([v for v in vs if v.source != "initial"]) for n, vs in relearned.items()},
            **learn_yaw_figures(learning), "learning": learning,
            "learn_wall_s_median": round(float(np.median(walls)), 1) if walls else None,
            "learning_wall_s": round(learning_run.wall_s, 1), "database": str(Path(store) / "objects" / "database.npz")}


def learned_views(result: CampaignResult) -> tuple[dict[str, list[View]], dict[str, dict[str, Any]]]:
    """The learning campaign's views and figures per object name (a failed run learned nothing)."""
    learned: dict[str, list[View]] = {}
    learning: dict[str, dict[str, Any]] = {}
    for outcome in result.outcomes:
        name = outcome.key.removeprefix("learn-")
        if outcome.ok():
            learned[name] = [View(r["label"], r["bof"], r["color"], r["source"],
                                  None if r.get("regions") is None else np.asarray(r["regions"], float)) for r in outcome.value["views"]]
            learning[name] = outcome.value["info"]
        else:
            learned[name], learning[name] = [], {"status": "ERROR", "error": outcome.error, "verified_by_attempt": []}
    return learned, learning


def _save_queries(store: Path, learned: dict[str, list[View]], test_scenes: list[dict[str, Any]], name: str = QUERIES_FILE) -> Path:
    """The learned views (with their stages) and every test query's histograms, for scoring again without simulating.

    ``<store>/objects/<name>`` (the test scenes': ``recognition_queries.npz``; the validation scenes' hold no views,
    :data:`VALIDATION_QUERIES_FILE`); the figures never read it back.
    """
    views = [v for vs in learned.values() for v in vs]
    queries = [(k, q) for k, scene in enumerate(test_scenes) for q in scene["steps"] if q["bof"] is not None and q["color"] is not None]
    return save_npz_atomic(
        store / "objects" / name, {"format_version": 1, "kind": "recognition_queries"},
        view_labels=np.array([v.label for v in views]), view_sources=np.array([v.source for v in views]),
        view_bof=np.stack([v.bof for v in views]) if views else np.zeros((0, 0)),
        view_color=np.stack([v.color for v in views]) if views else np.zeros((0, 0)),
        query_scene=np.array([k for k, _ in queries], dtype=int), query_pushes=np.array([q["pushes"] for _, q in queries], dtype=int),
        query_target=np.array([test_scenes[k]["target"] for k, _ in queries]), query_truth=np.array([q["truth"] for _, q in queries]),
        query_bof=np.stack([q["bof"] for _, q in queries]) if queries else np.zeros((0, 0)),
        query_color=np.stack([q["color"] for _, q in queries]) if queries else np.zeros((0, 0)),
        scene_targets=np.array([scene["target"] for scene in test_scenes]),  # also the scenes without a query
        **_region_rows("view_regions", [v.regions for v in views]), **_region_rows("query_regions", [q.get("regions") for _, q in queries]),
    )


def _region_rows(name: str, rows: list[np.ndarray | None]) -> dict[str, np.ndarray]:
    """Region histograms as one array (a row of NaN for none), under ``name``; nothing when no row has one."""
    sizes = [len(r) for r in rows if r is not None]
    if not sizes:
        return {}
    return {name: np.stack([np.asarray(r, float) if r is not None else np.full(sizes[0], np.nan) for r in rows])}


def parse_compare(text: str | None) -> list[Backend]:
    """``--compare-workers 1,2,ray:2``: the backends to run the test scenes on, one after another, in one run."""
    if not text:
        return []
    backends = []
    for item in text.split(","):
        kind, _, count = item.strip().rpartition(":")
        try:
            backends.append(Backend(kind or "local", int(count)))
        except ValueError as error:
            raise ValueError(f"--compare-workers: expected N or ray:N items, got {item!r} ({error})") from None
    return backends


def _scenes_identical(a: CampaignResult, b: CampaignResult) -> bool:
    """Whether two runs of the test scenes gave the same queries (histograms bit for bit)."""
    def flat(result: CampaignResult) -> str:
        return json.dumps(encode([o.value for o in result.outcomes]), sort_keys=True)
    return flat(a) == flat(b)


def run_recognition_benchmark(study: RecognitionStudy = RecognitionStudy(), backend: Backend = SERIAL,
                              compare: list[Backend] | None = None, partial_dir: Path | None = None, resume: bool = False,
                              progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The study of the module docstring, its test scenes on ``backend``.

    The learning runs, which are timed, run one after another in this process; the test scenes are
    drawn first, so their figures do not depend on the backend. ``compare`` runs the test scenes
    again on each of those backends, one after another, and reports each run's wall time
    (``recognition_wall_s_by_backend``) and whether they all gave the same queries.
    """
    log = progress or (lambda message: None)
    params = study.params()
    store = study.store(params)
    started = time.perf_counter()
    vocabulary = learn_vocabulary(store, params, study.seed, progress=log)
    log(f"vocabulary: {vocabulary.n_words} words ({time.perf_counter() - started:.0f} s)")
    objects = catalogue()
    pushed, presegmented = objects[:study.n_pushed], objects[N_PUSHED:N_PUSHED + study.n_presegmented]
    uniform = uniform_catalogue(study.n_uniform)
    preseg_views = cached_presegmented_views(presegmented, vocabulary, params, study.views, study.seed, store, progress=log)

    def partial(name: str) -> Path | None:
        return partial_dir / f"{name}.jsonl" if partial_dir is not None else None

    learning_run = run_campaign(
        "bench recognition: learning", learning_tasks(study, pushed, uniform), learn_object, LearnInputs(vocabulary, params, study.learn_pushes, study.learn_yaws_deg),
        SERIAL, partial("learn"), resume, lambda o, d, t: log(f"learned {o.key} ({d}/{t}): {o.value['info'] if o.ok() else o.error}"))
    learned, learning = learned_views(learning_run)
    full = database_after(preseg_views, learned, None, params)
    save_database(full, store, {"pushed": [o.name for o in pushed], "presegmented": [o.name for o in presegmented],
                                "uniform": [o.name for o in uniform], "views": study.views, "learn_pushes": study.learn_pushes,
                                "learn_yaws_deg": list(study.learn_yaws_deg), "seed": study.seed})
    databases = {q: database_after(preseg_views, learned, int(q), params) for q in STAGES}
    tasks, known = scene_tasks(study, objects, pushed)
    inputs = SceneInputs(full, vocabulary, params, study.pushes)

    def report(outcome: Outcome, done: int, total: int) -> None:
        if not outcome.ok():
            log(f"{outcome.key} ({done}/{total}): ERROR {outcome.error}")
            return
        log(f"{outcome.key} ({done}/{total}): " + _scene_labels(full, outcome.value["steps"]))

    scenes_run = run_campaign("bench recognition: test scenes", tasks, recognise_scene, inputs, backend, partial("scenes"), resume,
                              report)
    compared = {json.dumps(scenes_run.backend, sort_keys=True): scenes_run}
    for other in compare or []:
        log(f"test scenes again on {other.describe()}")
        compared[json.dumps(other.describe(), sort_keys=True)] = run_campaign(
            "bench recognition: test scenes (compared)", tasks, recognise_scene, inputs, other, progress=report)
    figures = recognition_figures(study, scenes_run, known, learned, learning, databases, full, store)
    figures["campaign"] = {"learning": learning_run.summary(), "test_scenes": scenes_run.summary()}
    if compare:
        figures["recognition_wall_s_by_backend"] = [
            {**r.backend, "wall_s": round(r.wall_s, 1), "cluster_start_s": round(r.cluster_start_s, 1),
             "run_wall_s": round(r.run_wall_s, 1), "cpu_s": r.summary()["cpu_s"]} for r in compared.values()]
        walls = [r.run_wall_s for r in compared.values()]
        with_start = [r.wall_s for r in compared.values()]
        # The speed-up of the parallel phase: a cluster is started once (`ray start`), not per study.
        figures["recognition_speedup_vs_first"] = [round(walls[0] / w, 2) for w in walls]
        figures["recognition_speedup_vs_first_with_cluster_start"] = [round(with_start[0] / w, 2) for w in with_start]
        figures["compared_backends_identical"] = all(_scenes_identical(scenes_run, r) for r in compared.values())
    figures["wall_s"] = round(time.perf_counter() - started, 1)
    return figures


def parse_only(text: str, count: int) -> list[int]:
    """``--only 4,19,42-44``: test-scene indices (the order of :func:`scene_tasks` and of ``figures.test_scene_queries``)."""
    indices: list[int] = []
    for item in text.split(","):
        first, sep, last = item.strip().partition("-")
        try:
            lo, hi = int(first), int(last) if sep else int(first)
        except ValueError:
            raise InputError(f"--only: expected indices or ranges such as 4,19,42-44, got {item!r}") from None
        if not 0 <= lo <= hi < count:
            raise InputError(f"--only: test scenes are numbered 0..{count - 1}, got {item!r}")
        indices.extend(k for k in range(lo, hi + 1) if k not in indices)
    return indices


def run_only_scenes(study: RecognitionStudy, only: str, backend: Backend = SERIAL,
                    progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Only the test scenes ``only`` names (:func:`parse_only`), against the database and vocabulary the store holds.

    No learning run: the database is the one the last full study saved (``<store>/objects/database.npz``).
    Each scene is drawn exactly as in the full study (same generator, same world seed), so its queries
    are the study's for the same code. Figures: every scene's index, target, seed, status and queries
    (stage, truth, the full database's label), and whether the tree's own labels are those; no Table II rates.
    """
    log = progress or (lambda message: None)
    params = study.params()
    store = study.store(params)
    database = load_database(store, params.bag_of_features)
    if database is None:
        raise InputError(f"--only: no object database in {store}/objects: run the full `xperience bench recognition` once")
    vocabulary = learn_vocabulary(store, params, study.seed, progress=log)
    objects = catalogue()
    tasks, known = scene_tasks(study, objects, objects[:study.n_pushed])
    chosen = parse_only(only, len(tasks))
    run = run_campaign("bench recognition: chosen test scenes", [tasks[k] for k in chosen], recognise_scene,
                       SceneInputs(database, vocabulary, params, study.pushes), backend,
                       progress=lambda o, d, t: log(f"{o.key} ({d}/{t}): " + (_scene_labels(database, o.value["steps"]) if o.ok() else f"ERROR {o.error}")))
    by_key = run.by_key()
    scenes = []
    for k in chosen:
        outcome = by_key[tasks[k].key]
        steps = outcome.value["steps"] if outcome.ok() else []
        labels = classify_scene(database, steps)
        scenes.append({"index": k, "key": tasks[k].key, "target": tasks[k].spec.target, "seed": tasks[k].spec.seed,
                       "known": k < known, "error": outcome.error,
                       "status": outcome.value.get("status") if outcome.ok() else None,
                       "message": outcome.value.get("message") if outcome.ok() else None,
                       "queries": [(s["pushes"], s["truth"], label) for s, label in zip(steps, labels)],
                       "queries_pixel_truth": [(s["pushes"], s.get("truth_pixel"), label) for s, label in zip(steps, labels)],
                       # the tree's Recognize node decided each query as the bench does (the same rule, the same windows)
                       "tree_labels_agree": [s["tree_label"] for s in steps] == labels,
                       "reached_pushes": max((s["pushes"] for s in steps if s["truth"] == tasks[k].spec.target), default=None)})
    done = [{"target": tasks[k].spec.target, "steps": by_key[tasks[k].key].value["steps"]} for k in chosen if by_key[tasks[k].key].ok()]
    return {"only": chosen, "database": str(Path(store) / "objects" / "database.npz"), "scenes": scenes,
            "truth_changes": truth_changes(done, database),
            "recognition_wall_s": round(run.wall_s, 1)}


def recognition_figures(study: RecognitionStudy, scenes_run: CampaignResult, known: int, learned: dict[str, list[View]],
                        learning: dict[str, dict[str, Any]], databases: dict[str, ObjectDatabase], full: ObjectDatabase,
                        store: Path) -> dict[str, Any]:
    """Table II and the learning figures from the two campaigns (see the module docstring)."""
    by_key = scenes_run.by_key()
    keys = [o.key for o in scenes_run.outcomes]
    test_scenes = [by_key[k].value for k in keys if by_key[k].ok()]
    known_scenes = [by_key[k].value for k in keys[:known] if k in by_key and by_key[k].ok()]
    unknown_scenes = [by_key[k].value for k in keys if k.startswith("unknown-") and by_key[k].ok()]
    uniform_scenes = [by_key[k].value for k in keys[known:] if k.startswith("scene-") and by_key[k].ok()]
    _save_queries(store, learned, test_scenes)
    scores = score(known_scenes, databases, full, {n for n in learned if not is_uniform(n)})
    uniform = {n for n in learned if is_uniform(n)}
    if uniform:  # issue 18: the uniformly coloured objects' Table II, apart
        scores["uniform"] = {**score(uniform_scenes, databases, full, uniform), "objects": sorted(uniform),
                             "target_rate_5_pushes_min": UNIFORM_TARGET_RATE}
    scores.update(score_unknown(unknown_scenes, full, {s["target"] for s in unknown_scenes}))
    scores["unknown_test_scenes"] = len(unknown_scenes)
    walls = [v["wall_s_to_5"] for v in learning.values() if v.get("wall_s_to_5") is not None]
    cpus = [v["cpu_s_to_5"] for v in learning.values() if v.get("cpu_s_to_5") is not None]
    attempts = [v["verified_by_attempt"] for v in learning.values()]
    longest = max((len(a) for a in attempts), default=0)
    counts: dict[str, int] = {}
    for v in full.views:
        counts[v.label] = counts.get(v.label, 0) + 1
    return {
        "objects_in_db": len(full.labels),
        "views_in_db": len(full.views),
        "views_per_object": {"min": min(counts.values()), "max": max(counts.values())} if counts else None,
        **scores,
        "learn_wall_s_median": round(float(np.median(walls)), 1) if walls else None,
        "learn_cpu_s_median": round(float(np.median(cpus)), 1) if cpus else None,
        "objects_learned_with_5_pushes": len(walls),
        **learn_yaw_figures(learning),
        "verification": {
            "attempts": sum(len(a) for a in attempts),
            "verified": sum(sum(a) for a in attempts),
            "rate_by_attempt": [_rate([a[i] for a in attempts if len(a) > i]) for i in range(longest)],
        },
        "learning": learning,
        "test_scene_queries": [{"target": s["target"], "queries": [(q["pushes"], q["truth"], q["tree_label"]) for q in s["steps"]]}
                               for s in test_scenes],
        "truth_changes": truth_changes(test_scenes, full),
        "failed_tasks": {o.key: o.error for o in scenes_run.errors()},
        "unknown_label": UNKNOWN,
        "paper_rate_by_pushes": {"0": 68, "1": 65, "2": 79, "3": 86, "5": 92},
        "targets": {"rate_5_pushes_min": 92, "learn_wall_s_max": 60},
        "recognition_wall_s": round(scenes_run.wall_s, 1),
        "workers": scenes_run.backend["workers"],
    }


def rescore_saved_queries(store: Path, databases: dict[str, ObjectDatabase], stages: tuple[str, ...] = STAGES) -> dict[str, Any]:
    """The saved test queries of the last full study (``recognition_queries.npz``) scored against each named database.

    Only queries whose truth is a pushed (not uniform) object count, as in Table II; per database: the
    rate by stage, and ``changed``: how many labels differ from the first database's.
    """
    path = Path(store) / "objects" / QUERIES_FILE
    if not path.exists():
        return {"error": f"no saved queries in {path}"}
    _, q = load_npz(path, "recognition_queries")
    pushed = {str(label) for label, source in zip(q["view_labels"], q["view_sources"]) if not is_uniform(str(label))}
    regions = q.get("query_regions")
    rows = [k for k, truth in enumerate(q["query_truth"]) if str(truth) in pushed]
    out: dict[str, Any] = {"queries": len(rows)}
    first: list[str] | None = None
    for name, database in databases.items():
        labels = []
        for k in rows:
            r = None if regions is None or np.isnan(regions[k]).any() else regions[k]
            labels.append(database.recognise(q["query_bof"][k], q["query_color"][k], r).label)
        correct = [label == str(q["query_truth"][k]) for label, k in zip(labels, rows)]
        out[name] = {"rate_by_pushes": {s: _rate([c for c, k in zip(correct, rows) if str(q["query_pushes"][k]) == s]) for s in stages},
                     "changed": None if first is None else sum(a != b for a, b in zip(labels, first))}
        first = labels if first is None else first
    return out


def rescore_study(study: RecognitionStudy, validation: bool = False) -> dict[str, Any]:
    """Table II again from the last full study's saved views and queries, with the world's current recognition tunables.

    No simulation: the presegmented views come from the store's database (``objects/database.npz``), the
    learned views (with their stages) and every test query's histograms from ``objects/recognition_queries.npz``,
    and the figures are those of the full study (:func:`score`, :func:`score_unknown`), so a change of
    ``[params.bag_of_features]`` (weights, rejection) is measured on all the test scenes in seconds. Equal to
    the study's figures when the tunables are the ones it ran with. Nothing is written to the store.
    ``validation``: the validation scenes' queries (``objects/validation_queries.npz``, :func:`run_validation`)
    instead of the test scenes', against the same database and learned views.
    """
    params, store, saved = _saved_study(study, "--rescore")
    path = Path(store) / "objects" / QUERIES_FILE
    q, learned = _saved_learned(store)
    if validation:
        path = Path(store) / "objects" / VALIDATION_QUERIES_FILE
        if not path.exists():
            raise InputError(f"--rescore --validation: no saved validation queries in {store}/objects: run `xperience bench recognition --validation` once")
        _, q = load_npz(path, "recognition_queries")
    presegmented = [v for v in saved.views if v.source == "presegmented"]
    full = database_after(presegmented, learned, None, params)
    pushed_views = [v for v in saved.views if v.source != "presegmented"]
    if len(pushed_views) != len(full.views) - len(presegmented) or not all(
            np.array_equal(a.bof, b.bof) for a, b in zip(pushed_views, full.views[len(presegmented):])):
        raise InputError(f"--rescore: {QUERIES_FILE} and database.npz in {store}/objects are not from the same full study: "
                         "run the full `xperience bench recognition` again")
    databases = {s: database_after(presegmented, learned, int(s), params) for s in STAGES}
    if "scene_targets" in q:
        index = {k: k for k in range(len(q["scene_targets"]))}
        targets = [str(t) for t in q["scene_targets"]]
    else:  # older files: only the scenes with a query
        index = {k: i for i, k in enumerate(sorted(set(q["query_scene"].tolist())))}
        targets = [""] * len(index)
        for k, scene in enumerate(q["query_scene"]):
            targets[index[int(scene)]] = str(q["query_target"][k])
    scenes: list[dict[str, Any]] = [{"target": t, "steps": []} for t in targets]
    query_regions = q.get("query_regions")
    for k, scene in enumerate(q["query_scene"]):
        region = None if query_regions is None or np.isnan(query_regions[k]).any() else query_regions[k]
        scenes[index[int(scene)]]["steps"].append({"pushes": int(q["query_pushes"][k]), "truth": str(q["query_truth"][k]),
                                                   "bof": q["query_bof"][k], "color": q["query_color"][k], "regions": region})
    pushed = {n for n in learned if not is_uniform(n)}
    uniform = {n for n in learned if is_uniform(n)}
    known = [s for s in scenes if s["target"] in pushed]
    unknown = [s for s in scenes if s["target"] not in learned]
    figures = {"rescored": str(path), "objects_in_db": len(full.labels), "views_in_db": len(full.views), "pushed_objects": sorted(pushed),
               **score(known, databases, full, pushed), **score_unknown(unknown, full, {s["target"] for s in unknown}),
               "unknown_test_scenes": len(unknown)}
    if uniform:
        figures["uniform"] = score([s for s in scenes if s["target"] in uniform], databases, full, uniform)
    figures["test_scene_queries"] = [{"target": s["target"], "queries": [(st["pushes"], st["truth"], label) for st, label in
                                                                         zip(s["steps"], classify_scene(full, s["steps"]))]} for s in scenes]
    return figures


def run_uniform_only(study: RecognitionStudy, backend: Backend = SERIAL, progress: Callable[[str], None] | None = None
                     ) -> dict[str, Any]:
    """Issue 18 without the whole study: learn the uniform objects, test them, and check the textured queries stay as they were.

    The database is the store's saved one (its uniform views, if any, replaced by this run's); the
    per-stage databases hold its textured views whole (the saved file keeps no stages) and the
    uniform objects' views after k pushes. ``textured_rescored``: the saved textured queries
    against the saved database and against it with the uniform views (:func:`rescore_saved_queries`).
    Nothing is written to the store.
    """
    log = progress or (lambda message: None)
    params = study.params()
    store = study.store(params)
    saved = load_database(store, params.bag_of_features)
    if saved is None:
        raise InputError(f"--uniform-only: no object database in {store}/objects: run the full `xperience bench recognition` once")
    textured = [v for v in saved.views if not is_uniform(v.label)]
    vocabulary = learn_vocabulary(store, params, study.seed, progress=log)
    uniform = uniform_catalogue(study.n_uniform)
    learning_run = run_campaign(
        "bench recognition: learning the uniform objects", learning_tasks(study, [], uniform), learn_object,
        LearnInputs(vocabulary, params, study.learn_pushes, study.learn_yaws_deg), SERIAL, None, False,
        lambda o, d, t: log(f"learned {o.key} ({d}/{t}): {o.value['info'] if o.ok() else o.error}"))
    learned, learning = learned_views(learning_run)
    full = database_after(textured, learned, None, params)
    databases = {q: database_after(textured, learned, int(q), params) for q in STAGES}
    tasks = uniform_scene_tasks(study, catalogue(), uniform)
    run = run_campaign("bench recognition: uniform objects' test scenes", tasks, recognise_scene,
                       SceneInputs(full, vocabulary, params, study.pushes), backend,
                       progress=lambda o, d, t: log(f"{o.key} ({d}/{t}): " + (_scene_labels(full, o.value["steps"]) if o.ok() else f"ERROR {o.error}")))
    scenes = [o.value for o in run.outcomes if o.ok()]
    textured_only = ObjectDatabase(params.bag_of_features, list(textured))
    return {
        "uniform": {**score(scenes, databases, full, set(learned)), "objects": sorted(learned),
                    "target_rate_5_pushes_min": UNIFORM_TARGET_RATE},
        # the same queries scored with session 11's truth (the label of the pixel under each feature, no edge radius)
        "uniform_pixel_truth": score(with_truth(scenes, "truth_pixel"), databases, full, set(learned)),
        "truth_changes": truth_changes(scenes, full),
        "learning": learning,
        "test_scene_queries": [{"target": s["target"], "status": s.get("status"), "message": s.get("message"),
                                "queries": [(q["pushes"], q["truth"], label) for q, label in
                                            zip(s["steps"], classify_scene(full, s["steps"]))]} for s in scenes],
        "failed_tasks": {o.key: o.error for o in run.errors()},
        "textured_rescored": rescore_saved_queries(store, {"saved_database": textured_only, "with_uniform_views": full}),
        "objects_in_db": len(full.labels), "views_in_db": len(full.views),
        "recognition_wall_s": round(run.wall_s, 1), "learning_wall_s": round(learning_run.wall_s, 1),
    }
