"""``xperience bench recognition``: the second paper's Table II in simulation.

1. The vocabulary (1000 words from 50000 SIFT features of 25 scene stereo pairs), cached.
2. The object database of 40 catalogue objects: 25 from presegmented images (ground-truth masks,
   ``views`` yaw angles each) and 15 learned by pushing — each alone on the table, explored with
   ``learn_pushes`` pushes; every push gives two views (the accumulated and the visible confirmed
   features, with the colour histogram). The wall time of each learning run is measured.
3. Recognition: each of the 15 pushed objects in ``scenes`` cluttered scenes of 5-8 catalogue
   objects (it stands where the pushes start, right of the target point); the recognize tree segments
   the largest hypothesis by pushing and classifies it after the initial hypothesis and after every
   push. The truth of a classification is the object owning most of the classified features in the
   simulator's segmentation of that capture (ground truth enters only the scoring).

Figures: ``objects_in_db``, ``views_in_db``, ``rate_by_pushes`` (keys "0", "1", "2", "3", "5"),
``per_object`` (object -> rate by pushes), ``learn_wall_s_median``, ``vocabulary`` details.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from app.recognition_db import (
    N_PUSHED,
    catalogue,
    learn_vocabulary,
    load_database,
    presegmented_views,
    random_scene,
    save_database,
    scene_world,
)
from skills.learning.bag_of_features import UNKNOWN, ObjectDatabase, View
from skills.params import Params

STAGES = ("0", "1", "2", "3", "5")


class _NullRecorder:
    def log_stereo(self, frame) -> None: ...
    def log_image_features(self, camera, features) -> None: ...
    def log_points(self, path, points_base, labels=()) -> None: ...
    def log_scalar(self, name, value) -> None: ...
    def log_text(self, path, text, level="INFO") -> None: ...


def _explore_params(path: Path | None = None) -> Params:
    from app.world import WORLDS_DIR, load_world

    return load_world(path or WORLDS_DIR / "explore.toml").params


def run_tree(world, factory: Callable, setup: dict[str, Any], max_sim_s: float,
             on_tick: Callable[[Any], None] | None = None) -> tuple[str, Any]:
    """Tick a task tree on a simulation of ``world`` (no recording); returns (status, simulation's last evaluation)."""
    import py_trees
    from py_trees.common import Status

    from app.runner import hold_home_posture, task_context
    from app.sim import build_simulation
    from app.recognition_db import _urdf

    py_trees.blackboard.Blackboard.clear()
    context = task_context(world)
    root = factory(context)
    with build_simulation(world, _urdf()) as sim:
        hold_home_posture(sim, world)
        py_trees.trees.setup(root, robot=sim.robot, recorder=_NullRecorder(), **setup)
        tick_s = 1.0 / world.run.tick_hz
        status = "TIMEOUT"
        while sim.robot.clock.now_s() < max_sim_s:
            root.tick_once()
            if on_tick is not None:
                on_tick(sim)
            if root.status in (Status.SUCCESS, Status.FAILURE):
                status = root.status.value
                break
            sim.advance(tick_s)
        root.shutdown()
    return status, root


def _read(key: str):
    import py_trees
    from py_trees.common import Access

    client = py_trees.blackboard.Client(name="bench recognition")
    client.register_key(key, access=Access.READ)
    return client.get(key) if client.exists(key) else None


def learn_by_pushing(obj, vocabulary, params: Params, pushes: int, seed: int) -> tuple[list[View], float, dict[str, Any]]:
    """Explore ``obj`` alone on the table with ``pushes`` pushes; its views and the wall time of the run."""
    from behaviours import explore
    from behaviours.trees import create_explore_tree

    p = params.model_copy(update={"explore": params.explore.model_copy(update={"pushes": pushes})})
    world = scene_world([obj.placed(0.58, -0.1, 0.0)], seed=seed, params=p, task="explore")
    started, cpu = time.perf_counter(), time.process_time()
    status, _ = run_tree(world, create_explore_tree, {"vocabulary": vocabulary}, max_sim_s=12.0 + 9.0 * pushes)
    wall = time.perf_counter() - started
    cpu = time.process_time() - cpu
    history = _read(explore.HISTORY) or []
    views = []
    for record in history:
        s = record.snapshot
        if s is None or s.color is None:
            continue
        views.append(View(obj.name, s.accumulated, s.color, "pushing"))
        views.append(View(obj.name, s.visible, s.color, "pushing"))
    return views, wall, {"status": status, "moved": sum(r.moved for r in history), "attempts": len(history), "cpu_s": round(cpu, 1)}


def _truth(sim, uv: np.ndarray) -> str:
    truth = sim.evaluation.last_capture()
    if truth is None or len(uv) == 0:
        return "none"
    seg = truth.segmentation_left
    h, w = seg.shape
    cols = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.round(uv[:, 1]).astype(int) - 1, 0, h - 1)
    labels = [truth.names.get(int(b), "background") for b in seg[rows, cols]]
    values, counts = np.unique(labels, return_counts=True)
    return str(values[np.argmax(counts)])


def recognise_in_clutter(target, others, database: ObjectDatabase, vocabulary, params: Params, pushes: int,
                         rng: np.random.Generator, seed: int) -> list[tuple[int, str, str, float]]:
    """(pushes, truth, label, confidence) of each recognition of the recognize tree in one cluttered scene."""
    from behaviours import explore
    from behaviours.recognize import RESULTS, create_recognize_subtree

    p = params.model_copy(update={"explore": params.explore.model_copy(update={"pushes": pushes})})
    placed = [target.placed(0.58, -0.1, float(rng.uniform(-20, 20)))]
    count = int(rng.integers(4, 8))
    # the others behind the push corridor (x > 0.72) or beside it on the left (y > 0.16), not overlapping
    for table in random_scene(rng, others, 3 * count, table_xy=(0.7, 0.05)):
        x, y = table["position"]
        r = 0.09
        if (x > 0.72 or y > 0.16) and all(np.hypot(x - q["position"][0], y - q["position"][1]) > r for q in placed):
            placed.append(table)
        if len(placed) == count + 1:
            break
    world = scene_world(placed, seed=seed, params=p, task="recognize")
    steps: list[tuple[int, str, str, float]] = []

    def on_tick(sim) -> None:
        results = _read(RESULTS) or []
        while len(steps) < len(results):
            step = results[len(steps)]
            model = _read(explore.MODEL)
            members = [f for f in model.features] if step.pushes == 0 else [f for f in model.confirmed if f.visible]
            truth = _truth(sim, np.array([f.uv for f in members]).reshape(-1, 2))
            steps.append((step.pushes, truth, step.recognition.label, step.recognition.confidence))

    def factory(context):
        return create_recognize_subtree("Recognize", context.params, context.table)

    run_tree(world, factory, {"vocabulary": vocabulary, "object_database": database}, 12.0 + 9.0 * pushes, on_tick)
    return steps


def run_recognition_benchmark(store_root: str | Path | None = None, n_pushed: int = N_PUSHED, n_presegmented: int = 25,
                              views: int = 18, learn_pushes: int = 8, scenes: int = 1, pushes: int = 5, seed: int = 0,
                              progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    log = progress or (lambda message: None)
    params = _explore_params()
    store = Path(store_root or params.push.skill_store)
    started = time.perf_counter()
    vocabulary = learn_vocabulary(store, params, seed, progress=log)
    log(f"vocabulary: {vocabulary.n_words} words ({time.perf_counter() - started:.0f} s)")
    objects = catalogue()
    pushed, presegmented = objects[:n_pushed], objects[N_PUSHED:N_PUSHED + n_presegmented]
    database = ObjectDatabase(params.bag_of_features)
    for k, obj in enumerate(presegmented):
        for view in presegmented_views(obj, vocabulary, params, views, seed):
            database.add(view)
        log(f"presegmented {k + 1}/{len(presegmented)}: {obj.name}")
    learn_walls, learn_cpu, learning = [], [], {}
    for k, obj in enumerate(pushed):
        obj_views, wall, info = learn_by_pushing(obj, vocabulary, params, learn_pushes, seed + k)
        for view in obj_views:
            database.add(view)
        learn_walls.append(wall * 5.0 / learn_pushes)  # the wall time of 5 of its pushes
        learn_cpu.append(info["cpu_s"] * 5.0 / learn_pushes)
        learning[obj.name] = {**info, "views": len(obj_views), "wall_s": round(wall, 1)}
        log(f"learned {obj.name} by pushing: {info}, {len(obj_views)} views, {wall:.0f} s")
    save_database(database, store, {"pushed": [o.name for o in pushed], "presegmented": [o.name for o in presegmented],
                                    "views": views, "learn_pushes": learn_pushes, "seed": seed})
    rng = np.random.default_rng(seed + 100)
    correct: dict[str, dict[str, list[bool]]] = {}
    for k, obj in enumerate(pushed):
        others = [o for o in objects if o.name != obj.name]
        for scene in range(scenes):
            for stage, truth, label, _ in recognise_in_clutter(obj, others, database, vocabulary, params, pushes, rng,
                                                               seed + 1000 + 10 * k + scene):
                if str(stage) in STAGES and truth in {o.name for o in objects}:
                    correct.setdefault(truth, {}).setdefault(str(stage), []).append(label == truth)
        log(f"recognition scenes of {obj.name}: {correct.get(obj.name)}")
    per_object = {name: {stage: round(100.0 * float(np.mean(v)), 1) for stage, v in stages.items()}
                  for name, stages in sorted(correct.items())}
    rate = {}
    for stage in STAGES:
        values = [v for stages in correct.values() for v in stages.get(stage, [])]
        rate[stage] = round(100.0 * float(np.mean(values)), 1) if values else None
    return {
        "objects_in_db": len(database.labels),
        "views_in_db": len(database.views),
        "rate_by_pushes": rate,
        "trials_by_pushes": {s: sum(len(st.get(s, [])) for st in correct.values()) for s in STAGES},
        "per_object": per_object,
        "learn_wall_s_median": round(float(np.median(learn_walls)), 1) if learn_walls else None,
        "learn_cpu_s_median": round(float(np.median(learn_cpu)), 1) if learn_cpu else None,
        "learning": learning,
        "unknown_label": UNKNOWN,
        "paper_rate_by_pushes": {"0": 68, "1": 65, "2": 79, "3": 86, "5": 92},
        "targets": {"rate_5_pushes_min": 92, "learn_wall_s_max": 60},
        "wall_s": round(time.perf_counter() - started, 1),
    }
