"""Coaching the grasp library: ``xperience coach grasp [--world W] [--store DIR]`` (Forte et al. §3.3, Fig. 14).

Over a grid of object positions on the table (``GraspCoachParams``: 9 x 8 = 72 by default) the
simulated coach guides the reaching arm twice to the grasp point above the object — once coming in
from the object's left side, once from its right — under the guiding law of seed Eq. (2.1)
(:class:`skills.control.guiding.GuidingController`, the coach's PD pull of :class:`app.coaching.session.CoachPull`
along a minimum-jerk line plus a side bulge). 144 demonstrations by default, 72 per side.

Each position's query is the object's position *as the stereo cameras measure it* (the
look pipeline's sighting nearest the object, arm at home), so the GP also learns vision's
systematic error, as in the paper; the object is then taken off the table while the coach guides
the arm (the coach knows where it was). Beside it every demonstration records a wide candidate
query of named signals (:mod:`behaviours.signals`: the object's position, yaw and size from its
sighting, the neighbours, the table height, the hand's start, a random draw and the session clock);
with ``[params.query_selection] enabled`` MPG is indexed by the signals
:func:`skills.motion.select.select_query` chooses among them (stored with the skill), else by the
seed's hand choice, the object's position.

Stored per side, in the experience store (:class:`app.experience.ExperienceStore`), as skills
``<skill>_left`` and ``<skill>_right``: the demonstrations and the joint-space MPG model; beside
them ``hand_mpg.npz``, an MPG of the *hand* paths (3-D DMPs, for drawing generalised trajectories
without kinematics) and ``hand_paths.npz`` (each demonstration's hand path at 50 Hz, for drawing
the nearby demonstrations).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
import rerun as rr
from numpy.typing import NDArray

from app.coaching.session import (
    CoachingSession,
    CoachPull,
    coach_config,
    coach_recording,
    fit_mpg,
    fit_selected_mpg,
    write_summary,
)
from app.experience import Demonstrations, ExperienceStore
from app.params import CoachParams
from app.session import task_context
from app.sim.render import egl_available
from app.world import Render, World, load_world
from behaviours.perception import Sighting, nearest_sighting, observe
from behaviours.ports import ArmSide
from behaviours.reach_params import GraspCoachParams
from behaviours.signals import OBJECT_POSITION_QUERY, SignalSources, candidate_signals
from skills.motion.generalize import save_npz_atomic
from skills.vision.segmentation import TableRegion

SIDES = ("left", "right")
HAND_MPG = "hand_mpg.npz"
HAND_PATHS = "hand_paths.npz"
#: Hand paths are kept at this rate for drawing, Hz.
PATH_HZ = 50.0
#: The arm holds its home posture this long after each return, before the coach takes the hand, s.
HOME_SETTLE_S = 0.2
#: The object settles this long on the table after it is placed at a grid position, before it is looked at, s.
PLACE_SETTLE_S = 0.1
#: A sighting counts as the coaching object within this planar distance of where the object was placed, m.
SIGHTING_RADIUS_M = 0.05
#: Where the object waits while the coach guides the arm (off the table, out of reach; one spot per position), m.
PARKING_XY_M = (5.0, 5.0)
#: Colours of the left and right demonstrations' hand paths in the recording (0xRRGGBBAA).
PALETTE = {"left": np.uint32(0x2CA02CFF), "right": np.uint32(0x1F77B4FF)}


class BulgedPull(CoachPull):
    """The coach's pull along a minimum-jerk line plus ``bulge * 64 s^3 (1 - s)^3`` (zero speed and acceleration at both ends)."""

    def __init__(self, start2base: NDArray[np.float64], target: NDArray[np.float64], params, bulge: NDArray[np.float64]) -> None:
        super().__init__(start2base, target, params)
        self._bulge = np.asarray(bulge, dtype=float)

    def desired(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        position, velocity = super().desired(t)
        T = self._params.reach_s
        s = min(max(t / T, 0.0), 1.0)
        b = 64.0 * s**3 * (1 - s) ** 3
        db = 64.0 * (3 * s**2 * (1 - s) ** 3 - 3 * s**3 * (1 - s) ** 2) / T
        return position + self._bulge * b, velocity + self._bulge * db


def object_grid(params: GraspCoachParams) -> NDArray[np.float64]:
    """Object positions (n, 2) on the table, m."""
    axes = [np.linspace(c - e / 2, c + e / 2, k) if k > 1 else np.array([c])
            for c, e, k in zip(params.centre_m, params.extent_m, (params.nx, params.ny))]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)


def side_bulge(side: str, params: GraspCoachParams) -> NDArray[np.float64]:
    lateral = params.left_lateral_m if side == "left" else -params.right_lateral_m
    return np.array([0.0, lateral, params.up_m])


def grasp_point(xy: NDArray[np.float64], table_z: float, height_m: float, params: GraspCoachParams) -> NDArray[np.float64]:
    """Where the palm's outer face goes to grasp an object of ``height_m`` standing at ``xy``, m."""
    return np.array([xy[0], xy[1], table_z + height_m + params.palm_above_top_m])


def skill_names(skill: str) -> dict[str, str]:
    return {side: f"{skill}_{side}" for side in SIDES}


#: The ``robot.stereo.render`` flags that change what EGL draws (so the stereo estimates the library's queries are);
#: the others change only speed, or apply to TinyRenderer only with the same pixels.
EGL_IMAGE_FLAGS = ("egl_box_layout", "egl_nearest_textures", "egl_tiny_pixel_grid", "egl_tiny_shading", "egl_tiny_background",
                   "egl_shadow_map")


def resolved_renderer(choice: str) -> str:
    """What ``robot.stereo.render.renderer`` = ``choice`` draws with in this process: 'egl' or 'tiny' (as the simulation resolves it)."""
    if choice == "tiny":
        return "tiny"
    return "egl" if choice == "egl" or egl_available() else "tiny"


def render_key(render: Render, renderer: str) -> dict[str, Any]:
    """The rendering a grasp library's queries were measured through: the resolved ``renderer`` and, under EGL, its image flags.

    Stereo's bias differs between rasterisers (and between EGL's image flags), and the library's
    queries are stereo estimates, so a library coached through another rendering is coached again.
    """
    key: dict[str, Any] = {"renderer": renderer}
    if renderer == "egl":
        key.update({flag: getattr(render, flag) for flag in EGL_IMAGE_FLAGS})
    return key


def grasp_stale_reason(store: ExperienceStore, skill: str, world: World) -> str | None:
    """Why the stored grasp library ``skill`` does not fit ``world``'s rendering (see :func:`render_key`), or None if it does."""
    render = world.robot.stereo.render
    now = render_key(render, resolved_renderer(render.renderer))
    for name in skill_names(skill).values():
        before = ((store.manifest(name) or {}).get("config") or {}).get("render")
        if not isinstance(before, dict):
            return f"{name} stored without the rendering it was coached through"
        changed = sorted(k for k in set(now) | set(before) if now.get(k) != before.get(k))
        if changed:
            return f"{name} coached through another rendering ({', '.join(f'{k} {before.get(k)} -> {now.get(k)}' for k in changed)})"
    return None


def has_grasp_library(store_root: str | Path, skill: str, world: World | None = None) -> bool:
    """Whether the store holds both sides of ``skill`` with their hand models (and, given ``world``, coached through its rendering)."""
    store = ExperienceStore(store_root)
    if not all(store.has(name) and (store.folder(name) / HAND_MPG).exists() for name in skill_names(skill).values()):
        return False
    return world is None or grasp_stale_reason(store, skill, world) is None


@dataclass
class SideDemonstrations:
    """One side's demonstrations: trajectories (n_i, 7) rad, queries, asked and reached points (3,) m, hand paths (m_i, 3) m."""

    trajectories: list[NDArray[np.float64]] = field(default_factory=list)
    queries: list[NDArray[np.float64]] = field(default_factory=list)
    asked: list[NDArray[np.float64]] = field(default_factory=list)
    reached: list[NDArray[np.float64]] = field(default_factory=list)
    paths: list[NDArray[np.float64]] = field(default_factory=list)
    sources: list[SignalSources] = field(default_factory=list)  # what was measured for each demonstration's candidate query


@dataclass
class GraspDemonstrations:
    """The whole grid's: per side, and the positions dropped (never sighted) or sighted only from a nudged view."""

    sides: dict[str, SideDemonstrations] = field(default_factory=lambda: {s: SideDemonstrations() for s in SIDES})
    dropped: list[int] = field(default_factory=list)
    nudged: list[int] = field(default_factory=list)


class CoachingObject:
    """The world's first object, moved over the grid by the coach (a box standing upright)."""

    def __init__(self, session: CoachingSession) -> None:
        self._session = session
        self.spec = session.world.objects[0]
        self.body = session.sim.scene.objects[self.spec.name]
        self.z_centre = session.world.table.height + self.spec.height / 2.0

    def place(self, xy: NDArray[np.float64] | tuple[float, float]) -> None:
        """Stand the object at ``xy`` (2,), m, at rest."""
        client = self._session.sim.client
        pb.resetBasePositionAndOrientation(self.body, [float(xy[0]), float(xy[1]), self.z_centre], [0, 0, 0, 1], physicsClientId=client)
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=client)


def view_nudges(gc: GraspCoachParams) -> list[tuple[float, float]]:
    """Head offsets (pan, tilt), rad, tried in turn after the coaching view: the coaching view itself first."""
    a = gc.retry_nudge_rad
    return [(0.0, 0.0), (a, 0.0), (0.0, a), (-a, 0.0), (0.0, -a)]


def _sight(session: CoachingSession, obj: CoachingObject, xy: NDArray[np.float64], table: TableRegion,
           gc: GraspCoachParams) -> tuple[Sighting | None, bool, list[Sighting]]:
    """The look pipeline's sighting of the object at ``xy`` with the arm at home, whether the view had to be nudged, and every sighting of that view.

    From the coaching view first; where the object's texture gives stereo too few points there,
    from views turned a little in pan or tilt (nearly the same stereo bias). The head is back at
    the coaching view afterwards.
    """
    params = session.params
    head = session.sim.robot.head
    sighting = None
    sightings: list[Sighting] = []
    view = head.target()
    for d_pan, d_tilt in view_nudges(gc):
        if d_pan or d_tilt:
            session.turn_head(view[0] + d_pan, view[1] + d_tilt)
        observation = observe(session.sim.robot, session.recorder, table, params.segmentation, params.stereo)
        sightings = list(observation.sightings)
        sighting = nearest_sighting(observation.sightings, np.array([xy[0], xy[1], obj.z_centre]), radius_m=SIGHTING_RADIUS_M,
                                    planar=True)
        if sighting is not None:
            break
    nudged = bool(np.any(head.target() != view))
    if nudged:
        session.turn_head(*view)
    return sighting, nudged, sightings


def _demonstrate_sides(session: CoachingSession, index: int, seen: SignalSources, target: NDArray[np.float64],
                       coach: CoachParams, gc: GraspCoachParams, demos: GraspDemonstrations, rng: np.random.Generator,
                       progress: Callable[[], None]) -> None:
    """Coach the reach to ``target`` from each side in turn (home between them); ``progress()`` after each.

    ``seen`` holds what vision measured of the object (its query is ``seen.object_position``); each
    demonstration adds the hand's start, the clock and a draw from ``rng`` to its candidate query.
    """
    chain = session.rig.chain
    path_stride = hand_path_stride(coach)
    query = seen.object_position
    for k, side in enumerate(SIDES):
        if k:
            session.go_home(gc.return_s, HOME_SETTLE_S)
        start = session.hand_pose()
        sources = SignalSources(seen.object_position, seen.object_points, seen.others, start[:3, 3].copy(), seen.table_height_m,
                                session.sim.time_s, float(rng.uniform()))
        pull = BulgedPull(start, target, coach, side_bulge(side, gc))
        trajectory = session.demonstrate(pull, gc.reach_s + gc.hold_s)
        path = chain.position(trajectory[::path_stride])
        record = demos.sides[side]
        record.trajectories.append(trajectory)
        record.queries.append(query)
        record.asked.append(target)
        record.reached.append(chain.position(trajectory[-1]))
        record.paths.append(path)
        record.sources.append(sources)
        session.recorder.stream.log(f"/world/trajectories/demos/{side}/demo_{index:03d}",
                                    rr.LineStrips3D([path], colors=[PALETTE[side]], radii=0.0015))
        progress()


def _demonstrate_all(session: CoachingSession, grid: NDArray[np.float64], coach: CoachParams, gc: GraspCoachParams,
                     progress: Callable[[int, int], None] | None) -> GraspDemonstrations:
    """For each object position (n, 2): the arm home, the object placed and sighted, taken away, the two reaches coached."""
    world = session.world
    table = world.table
    obj = CoachingObject(session)
    region = task_context(world).table
    session.aim_head(np.array([gc.centre_m[0], gc.centre_m[1], table.height + gc.view_height_m]))
    demos = GraspDemonstrations()
    rng = np.random.default_rng(world.seed)  # the candidate query's random draw: irrelevant by construction, reproducible
    total = 2 * len(grid)
    done = 0

    def one_done() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    order = rng.permutation(len(grid)) if coach.shuffle_order else np.arange(len(grid))
    for index in (int(i) for i in order):
        xy = grid[index]
        session.go_home(gc.return_s, HOME_SETTLE_S)  # the hand would hide the object (and its points count as the hand's)
        obj.place(xy)
        session.run(int(PLACE_SETTLE_S * session.sim.control_hz))
        sighting, nudged, sightings = _sight(session, obj, xy, region, gc)
        if nudged:
            demos.nudged.append(index)
        obj.place((PARKING_XY_M[0] + index, PARKING_XY_M[1]))  # out of the coach's way
        if sighting is None:
            demos.dropped.append(index)
            done += 1  # neither side is coached here: one progress report for both
            one_done()
            continue
        target = grasp_point(xy, table.height, obj.spec.height, gc)
        seen = SignalSources(np.asarray(sighting.position_base, dtype=float), np.asarray(sighting.points_base, dtype=float),
                             [np.asarray(s.position_base, dtype=float) for s in sightings], table_height_m=float(region.centre_base[2]))
        _demonstrate_sides(session, index, seen, target, coach, gc, demos, rng, one_done)
    return demos


def hand_path_stride(coach: CoachParams) -> int:
    """Recorded samples per kept hand-path sample (hand paths at ``PATH_HZ``)."""
    return max(1, int(round(coach.record_hz / PATH_HZ)))


def _store_side(session: CoachingSession, store: ExperienceStore, name: str, side: str, record: SideDemonstrations,
                coach: CoachParams) -> tuple[Path, dict[str, Any]]:
    """Learn one side's joint and hand MPGs, store them with the demonstrations and hand paths; the model file and the side's figures."""
    if len(record.trajectories) < 2:
        raise ValueError(f"coaching produced {len(record.trajectories)} usable {side} demonstrations")
    params, dt, path_stride = session.params, session.dt_record, hand_path_stride(coach)
    path_dt = dt * path_stride
    queries = np.array(record.queries)
    candidates = candidate_signals(record.sources, params.signals)
    chain = session.rig.chain
    model, selection = fit_selected_mpg(record.trajectories, candidates, OBJECT_POSITION_QUERY, dt, params, chain.position)
    chosen = candidates.column(model.query_names)
    hand_model = fit_mpg(record.paths, chosen, dt, params, path_stride, model.query_names)
    config = coach_config(session.world, session.world_path, ("grasp_coach", "coach", "guiding", "dmp", "gp", "control", "signals",
                                                                   "query_selection"),
                          skill=name, side=side, arm=session.side.value,
                          render=render_key(session.world.robot.stereo.render, session.sim.renderer))
    demonstrations = Demonstrations(queries, np.array(record.asked), np.array(record.reached), record.trajectories, dt,
                                    session.rig.names, candidates)
    saved = store.save(name, demonstrations, model, config, selection)
    if selection is not None:
        session.recorder.log_text("coach", f"{name}: {selection.summary()}")
    hand_model.save(store.folder(name) / HAND_MPG, {"skill": name, "kind": "hand paths", **config})
    lengths = np.array([len(p) for p in record.paths])
    save_npz_atomic(store.folder(name) / HAND_PATHS, {"format_version": 1, "kind": "hand_paths", "skill": name, "dt": path_dt},
                    queries=queries, lengths=lengths, points=np.concatenate(record.paths))
    store.seal(name, hand_model=store.folder(name) / HAND_MPG, hand_paths=store.folder(name) / HAND_PATHS)  # hashed like the rest
    predicted_err = [np.linalg.norm(chain.position(model.goal(q)) - r) for q, r in zip(chosen, record.reached)]
    reach_err = np.linalg.norm(np.array(record.reached) - np.array(record.asked), axis=1)
    figures = {
        "n_demonstrations": len(record.trajectories),
        "reach_error_mm_mean": round(1e3 * float(reach_err.mean()), 3),
        "reach_error_mm_max": round(1e3 * float(reach_err.max()), 3),
        "mpg_goal_error_mm_mean": round(1e3 * float(np.mean(predicted_err)), 3),
        "candidates": list(candidates.names),
        "query": list(model.query_names),
        "query_loo_error_mm": None if selection is None else round(1e3 * selection.loo_error, 3),
        "query_loo_score": None if selection is None else selection.score,
    }
    return saved["model"], figures


def coach_grasps(
    world_path: str | Path,
    store_root: str | Path | None = None,
    skill: str | None = None,
    out: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Coach the left and right grasp libraries in the world of ``world_path``; return a summary.

    The world needs one box object (the coaching object; moved over the grid). ``skill`` and
    ``store_root`` default to the world's ``[params.reach]`` ``skill`` and ``store_dir``.
    """
    world_path = Path(world_path)
    world = load_world(world_path)
    params = world.params
    gc = params.grasp_coach
    reach = params.reach
    skill = skill or reach.skill
    store = ExperienceStore(store_root if store_root is not None else reach.store_dir)
    if not world.objects:
        raise ValueError(f"{world_path}: coaching grasps needs an object on the table (it is moved over the grid)")
    coach = params.coach.model_copy(update={"reach_s": gc.reach_s, "hold_s": gc.hold_s})
    recording = coach_recording(skill, out)
    started = time.perf_counter()
    grid = object_grid(gc)
    with CoachingSession(world, world_path, ArmSide(reach.arm), coach.record_hz, recording,
                         f"coach_{skill}_{world_path.stem}") as session:
        demos = _demonstrate_all(session, grid, coach, gc, progress)
        files: dict[str, str] = {}
        figures: dict[str, Any] = {}
        for side, record in demos.sides.items():
            model_file, figures[side] = _store_side(session, store, skill_names(skill)[side], side, record, coach)
            files[side] = str(model_file)
        summary = {
            "status": "SUCCESS", "skill": skill, "world": str(world_path), "seed": world.seed,
            "object_positions": len(grid), "dropped_positions": demos.dropped, "nudged_positions": demos.nudged,
            "n_demonstrations": int(sum(f["n_demonstrations"] for f in figures.values())),
            "sides": figures, "sim_s": round(session.sim.time_s, 3), "wall_s": round(time.perf_counter() - started, 2),
            "recording": str(recording), "store": files,
        }
        session.recorder.log_text("coach", f"{summary['n_demonstrations']} grasp demonstrations; stored under {store.root}")
    write_summary(recording, summary)
    return summary


def ensure_grasp_library(world_path: str | Path, progress: Callable[[int, int], None] | None = None) -> dict[str, Any] | None:
    """Coach the world's grasp library if the experience store lacks it or holds one coached through another rendering
    (the run's pre-step); the summary, or None if cached."""
    world = load_world(world_path)
    reach = world.params.reach
    if has_grasp_library(reach.store_dir, reach.skill, world):
        return None
    return coach_grasps(world_path, reach.store_dir, reach.skill, progress=progress)
