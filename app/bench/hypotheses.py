"""The ``hypotheses`` study: object hypotheses in generated cluttered scenes (second attached paper, Table I).

Scenes
    ``SCENES`` scenes, seeds ``0 .. SCENES-1``: 5-8 textured boxes and upright cylinders packed close
    together around ``CLUSTER_CENTRE`` on the table (footprints at least ``GAP_M`` apart, each new
    object placed as near the cluster as it fits), so that they partly occlude one another as in the
    paper's "complex scenes". Built with :func:`app.world.parse_world` and
    :func:`app.sim.build_simulation`; one stereo capture each, head tilted ``TILT_DEG`` down so that
    the cluster fills the view.

Resolution
    960x720 (fovy 50 degrees). The paper's scenes had about 500 stereo points; with our textures
    320x240 gives under 100, 640x480 about 250, 800x600 about 400 and 960x720 about 550 (median
    over scenes in ``points_median``). The finer pixels also make the points more precise
    (depth error ~ z^2 / (f b) per pixel of disparity), which the paper's 2 mm plane tolerance needs.

Points
    :func:`skills.vision.stereo.match_stereo` with ``STEREO`` (the defaults, with more and denser
    Harris points, a ratio test at 0.9, three Gauss-Newton refinement steps and matches whose
    refined correlation is below 0.8 dropped: windows across occluding edges), in the base frame;
    the camera-facing test uses the left camera's position.

Labels (ground truth: the simulator's segmentation and depth of the left image)
    Each stereo point takes the body seen at the pixel of the 3x3 neighbourhood of its rounded
    image position whose true depth is closest to the point's depth (so a corner on an occluding
    edge goes to the surface it was triangulated on). Bodies other than the scene's objects
    (table, floor, robot) count as "no object". For a hypothesis H, let o be the object most of its
    points carry, ``purity = |H on o| / |H|`` and ``coverage = |H on o| / |all stereo points on o|``.

    * **wrong**: ``purity < 0.8`` - more than a fifth of its points lie on other objects or on no
      object (it spans two or more objects, or is mostly not an object at all);
    * **good**: not wrong and ``coverage >= 0.5`` - it holds at least half of all the stereo points
      of one object, i.e. it approximately coincides with that object's visible featured surface;
    * **part**: not wrong and ``coverage < 0.5`` - it is (mostly) a part of one object.

    ``surface_*`` figures use the same purity test but measure coverage against one visible surface
    of the object instead (a box face, a cylinder's side or top; each point's surface from its
    position in the object's true pose): good when the hypothesis holds at least half of the stereo
    points of the surface most of its points lie on. A box seen from above shows two or three
    textured faces, each a separate plane: the loop's own hypotheses are single faces, and only
    joining the faces of one object (``params.hypotheses.merge_faces``, see
    :func:`skills.vision.surfaces.merge_faces`: a geometric rule, adjacency and mutual convexity,
    with no use of the ground truth) makes the object-level "good" reachable; the surface-level
    figure asks whether each surface was found whole.

    The labels are computed the same way for every configuration; they see only the hypotheses'
    point indices.

Configurations (same points, same seeds)
    the default parameter groups (:class:`app.params.Params`), and ``paper_*``: :func:`paper_params`, every addition
    beyond the paper switched off.

Timings (wall clock, one BLAS thread, medians over scenes; the paper: ~15 ms for a plane,
150-200 ms for a cylinder, ~350 ms for all, 500 points, 2.67 GHz i7)
    ``plane_ms_median``: one plane RANSAC (1000 samples, 2 mm) on all the scene's points;
    ``peer_plane_ms_median``: pyransac3d's ``Plane.fit`` on the same points with the same iteration
    count and tolerance (None when pyransac3d is not installed: ``pip install -e '.[bench]'``);
    ``planes_ms_median``: all plane searches (with X-means) of a scene's hypothesis loop;
    ``cylinders_ms_median``: all cylinder searches of a scene's loop (normals included);
    ``merge_ms_median``: joining the faces of one object after the loop;
    ``cylinder_ms_median``: one cylinder search (normals included) on all the scene's points;
    ``all_ms_median``: the whole hypothesis loop of a scene;
    ``all_cpu_ms_median``: the same in CPU time of the process (what the loop costs when other
    processes share the cores; wall time then runs longer).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from app.bench.campaign import SERIAL, Task, run_campaign
from app.params import Params
from app.sim import build_simulation
from app.sim.urdf_model import RECOMMENDED_HOME_LEFT, RECOMMENDED_HOME_RIGHT
from app.telemetry.hypotheses import record_hypotheses
from app.world import WORLDS_DIR, World, parse_world
from skills.vision.stereo import StereoMatches, StereoMatchParams, match_stereo
from skills.vision.surfaces import HypothesisSet, find_hypotheses, fit_cylinder, fit_plane, point_colours

SCENES = 20
WIDTH_PX, HEIGHT_PX = 960, 720
TILT_DEG = 55.0
CLUSTER_CENTRE = (0.52, 0.02)  # m, where the head at TILT_DEG looks
CLUSTER_RADIUS_M = 0.2  # candidate positions are drawn within this distance of the centre
GAP_M = 0.008  # smallest gap between two footprints' bounding circles
OBJECTS = (5, 8)  # fewest and most objects per scene
BOX_SIDE_M = (0.05, 0.12)
BOX_HEIGHT_M = (0.06, 0.2)
CYLINDER_RADIUS_M = (0.025, 0.05)
CYLINDER_HEIGHT_M = (0.08, 0.2)
TEXTURE = {"shapes": 300, "text_lines": 30}
STEREO = StereoMatchParams(
    max_corners=2000, quality_level=0.001, min_distance_px=3.0, ratio=0.9, refine_iterations=3, min_ncc=0.8
)
WRONG_PURITY = 0.8
GOOD_COVERAGE = 0.5
_PLACEMENT_TRIES = 400


def scene_world(seed: int) -> World:
    """The world of scene ``seed``: 5-8 objects packed around ``CLUSTER_CENTRE``, deterministic per seed."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x4859]))
    count = int(rng.integers(OBJECTS[0], OBJECTS[1] + 1))
    placed: list[tuple[float, float, float]] = []  # x, y, bounding radius
    objects: list[dict[str, Any]] = []
    centre = np.array(CLUSTER_CENTRE)
    for index in range(count):
        colour = [float(c) for c in rng.uniform(0.25, 0.95, 3)]
        if rng.random() < 0.5:
            size = [float(rng.uniform(*BOX_SIDE_M)), float(rng.uniform(*BOX_SIDE_M)), float(rng.uniform(*BOX_HEIGHT_M))]
            spec: dict[str, Any] = {"shape": "box", "size": size, "yaw_deg": float(rng.uniform(-90, 90))}
            bound = 0.5 * float(np.hypot(size[0], size[1]))
        else:
            radius = float(rng.uniform(*CYLINDER_RADIUS_M))
            spec = {"shape": "cylinder", "radius": radius, "height": float(rng.uniform(*CYLINDER_HEIGHT_M))}
            bound = radius
        angle = rng.uniform(0, 2 * np.pi, _PLACEMENT_TRIES)
        distance = CLUSTER_RADIUS_M * np.sqrt(rng.uniform(0, 1, _PLACEMENT_TRIES))
        candidates = centre + np.column_stack((np.cos(angle), np.sin(angle))) * distance[:, None]
        if placed:
            others = np.array(placed)
            gaps = np.linalg.norm(candidates[:, None, :] - others[None, :, :2], axis=2) - others[None, :, 2] - bound
            fits = gaps.min(axis=1) >= GAP_M
            if not fits.any():
                continue
            mean = others[:, :2].mean(axis=0)
            score = np.where(fits, np.linalg.norm(candidates - mean, axis=1), np.inf)
            xy = candidates[int(np.argmin(score))]
        else:
            xy = centre
        placed.append((float(xy[0]), float(xy[1]), bound))
        spec.update(name=f"obj{index}", position=[float(xy[0]), float(xy[1])], color=colour, texture=dict(TEXTURE), mass=0.3)
        objects.append(spec)
    data = {
        "description": f"hypotheses bench scene {seed}",
        "seed": int(seed),
        "robot": {
            "home_left": list(RECOMMENDED_HOME_LEFT),
            "home_right": list(RECOMMENDED_HOME_RIGHT),
            "head": {"pan_deg": 0.0, "tilt_deg": TILT_DEG},
            "stereo": {"width_px": WIDTH_PX, "height_px": HEIGHT_PX},
        },
        "objects": objects,
        "params": {"stereo": STEREO.model_dump()},
    }
    return parse_world(data, f"<hypotheses scene {seed}>")


def point_labels(matches: StereoMatches, truth: Any, objects: tuple[str, ...]) -> NDArray[np.object_]:
    """Object name (or ``""`` for no object) of each stereo point, from the capture's ground truth (see module docstring)."""
    h, w = truth.depth_left.shape
    u = np.rint(matches.uv_left[:, 0]).astype(int)
    v = np.rint(matches.uv_left[:, 1]).astype(int)
    du, dv = np.meshgrid([-1, 0, 1], [-1, 0, 1])
    uu = np.clip(u[:, None] + du.ravel(), 0, w - 1)
    vv = np.clip(v[:, None] + dv.ravel(), 0, h - 1)
    gap = np.abs(truth.depth_left[vv, uu] - matches.points_cam[:, 2:3])
    pick = np.argmin(gap, axis=1)
    rows = np.arange(len(u))
    body = truth.segmentation_left[vv[rows, pick], uu[rows, pick]]
    names = {b: (n if n in objects else "") for b, n in truth.names.items()}
    return np.array([names.get(int(b), "") for b in body], dtype=object)


def point_surfaces(points_base: NDArray[np.float64], labels: NDArray[np.object_], truth: Any) -> NDArray[np.object_]:
    """``"<object>/<surface>"`` of each point (``""`` for no object): box faces ``+x .. -z``, cylinder ``side``/``top``/``bottom``.

    The surface is the one the point is nearest to relative to the object's size, in its true pose.
    """
    out = np.full(len(labels), "", dtype=object)
    poses, shapes = truth.object_poses(), truth.object_shapes()
    for name in set(labels.tolist()) - {""}:
        rows = np.flatnonzero(labels == name)
        pose = poses[name].matrix
        local = (points_base[rows] - pose[:3, 3]) @ pose[:3, :3]
        shape = shapes[name]
        if shape.kind == "box":
            scaled = local / (shape.size / 2.0)
            axis = np.argmax(np.abs(scaled), axis=1)
            sign = np.where(scaled[np.arange(len(rows)), axis] >= 0, "+", "-")
            faces = [f"{sg}{'xyz'[a]}" for sg, a in zip(sign, axis)]
        else:
            radial = np.hypot(local[:, 0], local[:, 1]) / shape.radius
            axial = local[:, 2] / (shape.height / 2.0)
            faces = np.where(np.abs(axial) > radial, np.where(axial > 0, "top", "bottom"), "side").tolist()
        out[rows] = [f"{name}/{face}" for face in faces]
    return out


def label_hypotheses(
    hypotheses: HypothesisSet, labels: NDArray[np.object_], surfaces: NDArray[np.object_] | None = None
) -> list[str]:
    """'good', 'part' or 'wrong' for each hypothesis (definitions in the module docstring).

    With ``surfaces`` (from :func:`point_surfaces`), coverage is measured against the one visible
    surface of the object that most of the hypothesis' points lie on, instead of the whole object.
    """
    reference = labels if surfaces is None else surfaces
    totals = {name: int(np.count_nonzero(reference == name)) for name in set(reference.tolist()) if name}
    verdicts = []
    for hypothesis in hypotheses:
        own = labels[hypothesis.indices]
        names, counts = np.unique([o for o in own if o], return_counts=True)
        if len(names) == 0 or counts.max() / len(own) < WRONG_PURITY:
            verdicts.append("wrong")
            continue
        mine = reference[hypothesis.indices]
        names, counts = np.unique([o for o in mine if o], return_counts=True)
        top = int(np.argmax(counts))
        coverage = counts[top] / totals[str(names[top])]
        verdicts.append("good" if coverage >= GOOD_COVERAGE else "part")
    return verdicts


@dataclass(frozen=True)
class Scene:
    """One captured scene: its world, the stereo frame, the matches and each match's ground-truth labels."""

    seed: int
    world: World
    frame: Any
    matches: StereoMatches
    labels: NDArray[np.object_]  # object name per match, "" for none
    surfaces: NDArray[np.object_]  # "<object>/<surface>" per match, "" for none


def capture_scene(seed: int) -> Scene:
    """Build scene ``seed``, capture once, match, and label every match from ground truth."""
    world = scene_world(seed)
    with build_simulation(world, WORLDS_DIR / "tabletop.toml") as sim:
        sim.evaluation.record_captures()
        frame = sim.robot.stereo.capture()
        truth = sim.evaluation.last_capture()
        matches = match_stereo(frame.left, frame.right, frame.calibration, world.params.stereo)
        labels = point_labels(matches, truth, tuple(obj.name for obj in world.objects))
        surfaces = point_surfaces(matches.points_base, labels, sim.evaluation)
    return Scene(seed, world, frame, matches, labels, surfaces)


def hypotheses_of(matches: StereoMatches, frame: Any, params: Params, seed: int) -> HypothesisSet:
    """The hypothesis loop on a capture's points (base frame, left camera as the viewpoint), with their colours in the left image."""
    return find_hypotheses(
        matches.points_base,
        frame.calibration.left2base[:3, 3],
        np.random.default_rng(seed),
        params.plane_ransac,
        params.cylinder_ransac,
        params.xmeans,
        params.hypotheses,
        colours=point_colours(frame.left, matches.uv_left, params.hypotheses),
    )


def _peer_plane():
    try:
        import pyransac3d  # optional peer (the bench extra)
    except ImportError:
        return None
    return pyransac3d.Plane


def paper_params(params: Params) -> Params:
    """``params`` with every addition beyond the paper switched off: spherical X-means with halves of at
    least ``min_points``, no plane refit, fresh plane samples and a fresh cylinder search every round
    on all candidate points, no link split, no joining of faces, no split by colour. (Circles are still drawn only among
    points that can share a small circle, and scored in batches with the adaptive stop: the same
    search, fewer wasted samples.)"""
    return params.model_copy(
        update={
            "plane_ransac": params.plane_ransac.model_copy(update={"refine": False, "reuse_samples": False}),
            "cylinder_ransac": params.cylinder_ransac.model_copy(update={"reuse": False, "circle_sample_points": 0}),
            "xmeans": params.xmeans.model_copy(
                update={"covariance": "spherical", "min_cluster_points": params.hypotheses.min_points}
            ),
            "hypotheses": params.hypotheses.model_copy(update={"link_m": 0.0, "merge_faces": False, "colour_split": False}),
        }
    )


@dataclass(frozen=True)
class HypothesesInputs:
    """What every scene of the study shares: the configurations, the pyransac3d peer (or None), where scene 0 records."""

    variants: dict[str, Params]
    peer: Any
    record: Path | None = None


def measure_scene(inputs: HypothesesInputs, seed: int) -> dict[str, Any]:
    """A campaign task: capture scene ``seed``, label every configuration's hypotheses, time the single fits.

    Returns per-scene values: ``points``, ``verdicts`` (prefix -> labels), ``timing`` (key -> value),
    ``plane_inliers`` and ``peer_inliers`` (None without the peer).
    """
    params = inputs.variants[""]
    scene = capture_scene(seed)
    matches, frame = scene.matches, scene.frame
    pts = matches.points_base
    verdicts: dict[str, list[str]] = {}
    timing: dict[str, float] = {}
    for prefix, variant in inputs.variants.items():
        found = hypotheses_of(matches, frame, variant, seed)
        objects = label_hypotheses(found, scene.labels)
        verdicts[prefix] = objects
        verdicts[prefix + "surface_"] = label_hypotheses(found, scene.labels, scene.surfaces)
        timing.update({prefix + "all_ms": found.timings.total_s * 1e3, prefix + "all_cpu_ms": found.timings.cpu_s * 1e3,
                       prefix + "planes_ms": found.timings.planes_s * 1e3, prefix + "cylinders_ms": found.timings.cylinders_s * 1e3,
                       prefix + "merge_ms": found.timings.merge_s * 1e3, prefix + "hypotheses_per_scene": len(found)})
        if inputs.record is not None and seed == 0 and prefix == "":
            record_hypotheses(inputs.record, frame, matches, found, scene.world.params.stereo, labels=objects)
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    _, inliers = fit_plane(pts, params.plane_ransac, rng)
    timing["plane_ms"] = (time.perf_counter() - start) * 1e3
    start = time.perf_counter()
    fit_cylinder(pts, frame.calibration.left2base[:3, 3], params.cylinder_ransac, rng)
    timing["cylinder_ms"] = (time.perf_counter() - start) * 1e3
    peer_inliers = None
    if inputs.peer is not None:
        np.random.seed(seed)  # pyransac3d draws from numpy's global generator
        start = time.perf_counter()
        _, peer_in = inputs.peer().fit(pts, thresh=params.plane_ransac.tolerance_m, maxIteration=params.plane_ransac.iterations)
        timing["peer_plane_ms"] = (time.perf_counter() - start) * 1e3
        peer_inliers = len(peer_in)
    return {"points": len(pts), "verdicts": verdicts, "timing": timing, "plane_inliers": int(inliers.sum()), "peer_inliers": peer_inliers}


def _warm_up(params: Params) -> None:
    """First calls pay for imports and set-up: make them before anything is timed."""
    warm = np.random.default_rng(0).normal(size=(200, 3))
    fit_plane(warm, params.plane_ransac, np.random.default_rng(0))
    fit_cylinder(warm, np.zeros(3) + 5.0, params.cylinder_ransac, np.random.default_rng(0))


def run_hypotheses_benchmark(scenes: int = SCENES, record: Path | None = None) -> dict[str, Any]:
    """Run the study (see the module docstring); optionally record scene 0 to ``record`` (.rrd).

    Two configurations run on the same points: the default parameter groups (:class:`app.params.Params`) and
    :func:`paper_params` (keys prefixed ``paper_``). The scenes run one after another in this
    process (a campaign on the serial backend: the study is timed), with one BLAS thread.

    Returns
    -------
    dict
        ``scenes``, ``hypotheses``, ``good_frac``, ``part_frac``, ``wrong_frac``, ``points_median``,
        ``planes_ms_median``, ``cylinder_ms_median``, ``all_ms_median``, ``plane_ms_median``,
        ``peer_plane_ms_median``, ``plane_inliers_median`` / ``peer_plane_inliers_median`` (inliers
        found on the same points), ``hypotheses_per_scene``; ``surface_*_frac`` (coverage against one
        visible surface instead of the whole object); the same with the ``paper_`` prefix; the
        paper's figures as ``*_paper``; ``failed_tasks`` (scenes that raised, with their errors).
    """
    params = Params()
    inputs = HypothesesInputs({"": params, "paper_": paper_params(params)}, _peer_plane(), record)
    with threadpool_limits(1):
        _warm_up(params)
    result = run_campaign("bench hypotheses", [Task(f"scene-{seed:02d}", seed) for seed in range(scenes)], measure_scene, inputs, SERIAL)
    figures = hypotheses_figures(result.values(), inputs.peer is not None)
    figures["scenes"] = scenes
    figures["failed_tasks"] = {o.key: o.error for o in result.errors()}
    return figures


def hypotheses_figures(per_scene: list[dict[str, Any]], peer: bool) -> dict[str, Any]:
    """The study's figures from :func:`measure_scene`'s values, one per scene."""
    verdicts: dict[str, list[str]] = {}
    timing: dict[str, list[float]] = {}
    for one in per_scene:
        for prefix, labels in one["verdicts"].items():
            verdicts.setdefault(prefix, []).extend(labels)
        for key, value in one["timing"].items():
            timing.setdefault(key, []).append(value)
    points = [one["points"] for one in per_scene]
    plane_inliers = [one["plane_inliers"] for one in per_scene]
    peer_inliers = [one["peer_inliers"] for one in per_scene if one["peer_inliers"] is not None]

    def fractions(prefix: str) -> dict[str, Any]:
        v = verdicts.get(prefix, [])
        n = max(len(v), 1)
        return {
            f"{prefix}good_frac": round(v.count("good") / n, 3),
            f"{prefix}part_frac": round(v.count("part") / n, 3),
            f"{prefix}wrong_frac": round(v.count("wrong") / n, 3),
        }

    def median(values: list[float] | None) -> float | None:
        return round(float(np.median(values)), 2) if values else None

    figures: dict[str, Any] = {"scenes": len(per_scene), "hypotheses": len(verdicts.get("", [])), **fractions(""), **fractions("surface_")}
    figures.update(
        points_median=median(points),
        hypotheses_per_scene=median(timing.get("hypotheses_per_scene")),
        planes_ms_median=median(timing.get("planes_ms")),
        cylinders_ms_median=median(timing.get("cylinders_ms")),
        merge_ms_median=median(timing.get("merge_ms")),
        all_ms_median=median(timing.get("all_ms")),
        all_cpu_ms_median=median(timing.get("all_cpu_ms")),
        cylinder_ms_median=median(timing.get("cylinder_ms")),
        plane_ms_median=median(timing.get("plane_ms")),
        peer_plane_ms_median=median(timing.get("peer_plane_ms")),
        plane_inliers_median=median(plane_inliers),
        peer_plane_inliers_median=median(peer_inliers),
        peer="pyransac3d.Plane" if peer else None,
        paper_hypotheses=len(verdicts.get("paper_", [])),
        **fractions("paper_"),
        **fractions("paper_surface_"),
        paper_hypotheses_per_scene=median(timing.get("paper_hypotheses_per_scene")),
        paper_planes_ms_median=median(timing.get("paper_planes_ms")),
        paper_cylinders_ms_median=median(timing.get("paper_cylinders_ms")),
        paper_all_ms_median=median(timing.get("paper_all_ms")),
        paper_all_cpu_ms_median=median(timing.get("paper_all_cpu_ms")),
        good_paper=0.5, part_paper=0.39, wrong_paper=0.11,
        plane_ms_paper=15.0, cylinder_ms_paper=175.0, all_ms_paper=350.0,
    )
    return figures


def record_scene(seed: int, out: Path | None = None) -> str:
    """Record one generated scene of the study with its hypotheses; returns a one-line report."""
    scene = capture_scene(seed)
    found = hypotheses_of(scene.matches, scene.frame, Params(), seed)
    verdicts = label_hypotheses(found, scene.labels)
    out = out or Path("recordings") / f"hypotheses_{seed}.rrd"
    record_hypotheses(out, scene.frame, scene.matches, found, scene.world.params.stereo, labels=verdicts)
    return (
        f"scene {seed}: {len(scene.matches)} stereo points, {len(found)} hypotheses "
        f"({verdicts.count('good')} good, {verdicts.count('part')} part, {verdicts.count('wrong')} wrong) "
        f"in {found.timings.total_s * 1e3:.0f} ms; recording {out} (open it with: .venv/bin/rerun {out})"
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m app.bench.hypotheses [--seed N] [--out PATH]``: record one generated scene of the study."""
    parser = argparse.ArgumentParser(prog="python -m app.bench.hypotheses", description=main.__doc__)
    parser.add_argument("--seed", type=int, default=0, help="scene seed of the hypotheses study (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="recording (default recordings/hypotheses_<seed>.rrd)")
    args = parser.parse_args(argv)
    print(record_scene(args.seed, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
