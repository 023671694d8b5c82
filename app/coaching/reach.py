"""Coaching in simulation: ``xperience coach SKILL [--world W] [--out PATH] [--store DIR]``.

A simulated coach takes the robot's hand to each target of a grid (``CoachParams``) by a PD pull of
the hand along a minimum-jerk Cartesian path (and a PD torque holding the hand's start
orientation), while the arm runs the guiding law ``tau = h + J^T f`` of seed Eq. (2.1)
(:class:`skills.control.guiding.GuidingController`): the coach's wrench enters the law as the
measured hand wrench ``f``, an ideal force sensor. The joint trajectory is recorded at 500 Hz.

Each demonstration's query is its final hand position as the stereo cameras measure it, as in the
paper (so the GP also learns vision's systematic error): a small magenta marker sphere rides on
the side of the palm plate; it is found by colour in both images near where the arm's kinematics
expects it, its centroids are triangulated, and the marker's known offset in the hand is removed
with the hand orientation from the joint angles. Each demonstration also records a wide candidate
query of named signals (:mod:`behaviours.signals`): the measured end (as ``object_x/y/z``: the
reach's object is the point the coach showed), the hand's start, the table height, a random draw
and the session clock; MPG is indexed by the ones :func:`skills.motion.select.select_query`
chooses (``[params.query_selection]``), stored with the skill.

Between demonstrations a computed-torque controller takes the arm back to its start posture along
a joint-space minimum-jerk path. The demonstrations are encoded as DMPs, generalised by MPG and
stored in the experience store (:mod:`app.experience`); the Rerun recording shows the robot
throughout, each demonstration's hand path under ``/world/trajectories/demos`` and the last stereo
pair of each demonstration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pybullet as pb
import rerun as rr
from numpy.typing import NDArray

from app.coaching.session import CoachingSession, CoachPull, coach_config, coach_recording, fit_selected_mpg, write_summary
from app.experience import DEFAULT_ROOT, Demonstrations, ExperienceStore
from app.params import CoachParams
from app.world import load_world
from behaviours.ports import ArmSide
from behaviours.signals import OBJECT_POSITION_QUERY, SignalSources, candidate_signals
from skills.motion.generalize import MPG, l1ocv
from skills.motion.select import QuerySelection


@dataclass(frozen=True)
class CoachSkill:
    """A skill the coach can teach: which arm reaches, and a mirror of the target layout for the left arm."""

    side: ArmSide
    description: str


SKILLS: dict[str, CoachSkill] = {
    "reach": CoachSkill(ArmSide.RIGHT, "right-hand reaches to a grid of targets in front of and below the home hand"),
    "reach_left": CoachSkill(ArmSide.LEFT, "left-hand reaches (the right-hand layout mirrored)"),
}

#: Colour of the hand marker (RGBA): magenta, a colour no object, table or robot link of the worlds has.
MARKER_RGBA = (1.0, 0.0, 1.0, 1.0)
#: A marker pixel has red and blue above this (0-255): the lit and shaded sides of the sphere both pass.
_MARKER_MIN_RB = 90
#: ... green below this fraction of the smaller of red and blue, and red and blue within this fraction of the larger of
#: them: the marker's pixels measure <= 0.03 and <= 0.04 under both renderers (lit, shaded and highlighted sides), the
#: table's and skin's greys fail the first, and a red or pink object texture fails both (>= 0.2 and >= 0.16 where EGL
#: lights it brightly; the old green-only test at 0.45 let ~300 such pixels through at 320x240).
_MARKER_MAX_G_FRACTION = 0.12
_MARKER_MAX_RB_IMBALANCE = 0.12
#: Half-size of the image window around the marker's expected projection that is searched, px.
_MARKER_WINDOW_PX = 40
#: Palm plate geometry (app.sim.urdf_model.PALM_SIZE = 9 x 9 x 2 cm), for placing the marker on its side.
PALM_HALF_WIDTH_M = 0.045
PALM_HALF_THICKNESS_M = 0.01
#: The arm holds its home posture this long after each return, before the coach takes the hand, s.
HOME_SETTLE_S = 0.3
#: Colours of the demonstrations' hand paths in the recording (0xRRGGBBAA, cycled).
DEMO_PALETTE = np.array([0x1F77B4FF, 0xFF7F0EFF, 0x2CA02CFF, 0xD62728FF, 0x9467BDFF, 0x8C564BFF], dtype=np.uint32)


def target_grid(start: NDArray[np.float64], params: CoachParams, side: ArmSide) -> NDArray[np.float64]:
    """Targets (n, 3): a grid with ``target_spacing_m`` filling the cuboid of ``params`` around ``start + offset``.

    The left arm's offset is the right arm's mirrored in y.
    """
    offset = np.array(params.target_offset_m)
    if side is ArmSide.LEFT:
        offset[1] = -offset[1]
    centre = start + offset
    axes = [np.linspace(-e / 2, e / 2, int(round(e / params.target_spacing_m)) + 1) if e > 0 else np.zeros(1)
            for e in params.target_extent_m]
    return centre + np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def marker_mask(image: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Which pixels of ``image`` (h, w, 3) RGB have the marker's colour: (h, w) bool."""
    pixels = image.astype(np.int32)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    return ((r > _MARKER_MIN_RB) & (b > _MARKER_MIN_RB) & (g < _MARKER_MAX_G_FRACTION * np.minimum(r, b))
            & (np.abs(r - b) < _MARKER_MAX_RB_IMBALANCE * np.maximum(r, b)))


def find_marker(image: NDArray[np.uint8], centre_uv: NDArray[np.float64], min_pixels: int) -> NDArray[np.float64] | None:
    """Centroid (u, v), px, of the marker-coloured pixels within a window around ``centre_uv``; None if too few."""
    h, w = image.shape[:2]
    u0, v0 = int(round(centre_uv[0])), int(round(centre_uv[1]))
    lo_u, hi_u = max(0, u0 - _MARKER_WINDOW_PX), min(w, u0 + _MARKER_WINDOW_PX + 1)
    lo_v, hi_v = max(0, v0 - _MARKER_WINDOW_PX), min(h, v0 + _MARKER_WINDOW_PX + 1)
    if lo_u >= hi_u or lo_v >= hi_v:
        return None
    mask = marker_mask(image[lo_v:hi_v, lo_u:hi_u])
    if mask.sum() < min_pixels:
        return None
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean() + lo_u, rows.mean() + lo_v])




def marker_offset(hand2base: NDArray[np.float64], camera_position: NDArray[np.float64], marker_radius_m: float) -> NDArray[np.float64]:
    """Where the marker sits in the palm frame (3,), m: mid-plate, on the plate's side that faces the cameras at ``hand2base``."""
    towards = hand2base[:3, :3].T @ (camera_position - hand2base[:3, 3])
    axis = int(np.argmax(np.abs(towards[:2])))
    offset = np.zeros(3)
    offset[axis] = np.sign(towards[axis]) * (PALM_HALF_WIDTH_M + marker_radius_m * 0.5)
    offset[2] = -PALM_HALF_THICKNESS_M  # mid-plate (the palm frame sits on its outer face)
    return offset


class HandMarker:
    """The magenta sphere riding on the palm plate, and the stereo measurement of the palm position from it.

    The sphere is a visual-only body of ``session``'s simulation, moved with the hand before each capture.
    """

    def __init__(self, session: CoachingSession, offset: NDArray[np.float64], coach: CoachParams) -> None:
        self._session, self._offset, self._coach = session, offset, coach
        sim = session.sim
        visual = pb.createVisualShape(pb.GEOM_SPHERE, radius=coach.marker_radius_m, rgbaColor=list(MARKER_RGBA),
                                      physicsClientId=sim.client)
        start = session.rig.chain.forward(session.rig.home)
        self.body = pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=visual, baseCollisionShapeIndex=-1,
                                       basePosition=start[:3, 3].tolist(), physicsClientId=sim.client)

    def place(self) -> NDArray[np.float64]:
        """Move the marker to the hand; the hand pose (4, 4) it was placed on."""
        pose = self._session.hand_pose()
        position = pose[:3, :3] @ self._offset + pose[:3, 3]
        pb.resetBasePositionAndOrientation(self.body, position.tolist(), [0, 0, 0, 1], physicsClientId=self._session.sim.client)
        return pose

    def sight(self, frame: Any, pose: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Palm position (3,), base frame, m, from the marker triangulated in ``frame``; None if either image lacks it."""
        calibration = frame.calibration
        expected = pose[:3, :3] @ self._offset + pose[:3, 3]
        left2base = calibration.left2base
        in_left = left2base[:3, :3].T @ (expected - left2base[:3, 3])
        k = calibration.intrinsics
        uv_left = k.project(in_left[None])[0]
        uv_right = k.project((in_left - np.array([calibration.baseline_m, 0.0, 0.0]))[None])[0]
        found_left = find_marker(frame.left, uv_left, self._coach.marker_min_pixels)
        found_right = find_marker(frame.right, uv_right, self._coach.marker_min_pixels)
        if found_left is None or found_right is None:
            return None
        point = calibration.triangulate_base(found_left[None], found_right[None])[0]
        if not np.all(np.isfinite(point)):
            return None
        return point - pose[:3, :3] @ self._offset

    def measure(self) -> NDArray[np.float64] | None:
        """Palm position (3,), base frame, m, averaged over ``measure_frames`` captures; None if no capture saw the marker."""
        session = self._session
        points = []
        frame = None
        for _ in range(self._coach.measure_frames):
            pose = self.place()
            frame = session.sim.robot.stereo.capture()
            point = self.sight(frame, pose)
            if point is not None:
                points.append(point)
            session.run(session.log_every)
        if frame is not None:
            session.recorder.log_stereo(frame)
        return np.mean(points, axis=0) if points else None


@dataclass
class ReachDemonstrations:
    """What the coach's demonstrations gave: the usable ones (trajectories (n, 7) rad, queries, reached and asked points (3,), m)."""

    trajectories: list[NDArray[np.float64]] = field(default_factory=list)
    queries: list[NDArray[np.float64]] = field(default_factory=list)
    reached: list[NDArray[np.float64]] = field(default_factory=list)
    asked: list[NDArray[np.float64]] = field(default_factory=list)
    dropped: list[int] = field(default_factory=list)  # indices of the targets whose marker was not seen
    sources: list[SignalSources] = field(default_factory=list)  # what was measured for each usable one's candidate query


@dataclass
class CoachResult:
    summary: dict[str, Any]
    recording: Path
    summary_path: Path
    files: dict[str, Path]


def _demonstrate(session: CoachingSession, index: int, target: NDArray[np.float64], coach: CoachParams, marker: HandMarker,
                 demos: ReachDemonstrations, rng: np.random.Generator) -> NDArray[np.float64]:
    """Coach one reach from home to ``target``, measure where it ended, draw it; the hand's final position (3,), m."""
    session.go_home(coach.return_s, HOME_SETTLE_S)
    start = session.hand_pose()
    start_s, draw = session.sim.time_s, float(rng.uniform())
    pull = CoachPull(start, target, coach)
    trajectory = session.demonstrate(pull, coach.reach_s + coach.hold_s)
    chain = session.rig.chain
    final = chain.position(trajectory[-1])
    measured = marker.measure()
    session.recorder.stream.log(f"/world/trajectories/demos/demo_{index:03d}",
                                rr.LineStrips3D([chain.position(trajectory)], colors=[DEMO_PALETTE[index % len(DEMO_PALETTE)]],
                                                radii=0.0015))
    if measured is None:
        demos.dropped.append(index)
    else:
        demos.trajectories.append(trajectory)
        demos.queries.append(measured)
        demos.reached.append(final)
        demos.asked.append(target)
        demos.sources.append(SignalSources(measured, hand_start=start[:3, 3].copy(), table_height_m=session.world.table.height,
                                           clock_s=start_s, draw=draw))
        session.recorder.log_points("trajectories/demos/queries", np.array(demos.queries), ["candidate"] * len(demos.queries))
    return final


def _demonstrate_all(session: CoachingSession, targets: NDArray[np.float64], coach: CoachParams,
                     progress: Callable[[int, int], None] | None) -> ReachDemonstrations:
    """Aim the cameras at the target cuboid, put the marker on the hand and coach a reach to each target (n, 3)."""
    session.aim_head(targets.mean(axis=0))
    start2base = session.rig.chain.forward(session.rig.home)
    camera = session.sim.robot.stereo.calibration().cyclops2base[:3, 3]
    marker = HandMarker(session, marker_offset(start2base, camera, coach.marker_radius_m), coach)
    demos = ReachDemonstrations()
    recorder = session.recorder
    rng = np.random.default_rng(session.world.seed)  # the candidate query's random draw: irrelevant by construction, reproducible
    order = rng.permutation(len(targets)) if coach.shuffle_order else np.arange(len(targets))
    for done, index in enumerate(order):
        target = targets[index]
        final = _demonstrate(session, int(index), target, coach, marker, demos, rng)
        recorder.log_points("trajectories/demos/targets", targets[order[: done + 1]], ["object"] * (done + 1))
        recorder.log_scalar("coach/reach_error_mm", 1e3 * float(np.linalg.norm(final - target)))
        if progress is not None:
            progress(done + 1, len(targets))
    if len(demos.trajectories) < 2:
        raise ValueError(f"coaching produced {len(demos.trajectories)} usable demonstrations "
                         f"(the marker was not seen in {len(demos.dropped)})")
    return demos


def _summarise(skill: str, session: CoachingSession, n_targets: int, demos: ReachDemonstrations, model: MPG,
               cv: dict[str, Any] | None, started: float, recording: Path, files: dict[str, Path], chosen: NDArray[np.float64],
               selection: QuerySelection | None) -> dict[str, Any]:
    """The coaching summary: the reach, vision and MPG errors, the cross-validation, the query chosen, where it is stored."""
    chain = session.rig.chain
    reached, asked, queries = np.array(demos.reached), np.array(demos.asked), np.array(demos.queries)
    predicted = np.array([chain.position(model.goal(q)) for q in chosen])
    reach_errors = np.linalg.norm(reached - asked, axis=1)
    vision_errors = np.linalg.norm(queries - reached, axis=1)
    return {
        "status": "SUCCESS",
        "skill": skill,
        "world": str(session.world_path),
        "seed": session.world.seed,
        "n_targets": int(n_targets),
        "n_demonstrations": len(demos.trajectories),
        "dropped_demonstrations": demos.dropped,
        "samples_per_demonstration": int(len(demos.trajectories[0])),
        "record_hz": 1.0 / session.dt_record,
        "reach_error_mm_mean": 1e3 * float(reach_errors.mean()),
        "reach_error_mm_max": 1e3 * float(reach_errors.max()),
        "vision_error_mm_mean": 1e3 * float(vision_errors.mean()),
        "vision_error_mm_max": 1e3 * float(vision_errors.max()),
        "mpg_goal_error_mm_mean": 1e3 * float(np.linalg.norm(predicted - reached, axis=1).mean()),
        "gp_length_scales_m": [float(v) for v in model.gp.hyper.length_scales],
        "l1ocv_cart_mm": None if cv is None else 1e3 * cv["task"],
        "l1ocv_joint_rad": None if cv is None else cv["joint"],
        "query": list(model.query_names),
        "query_selection": None if selection is None else selection.as_dict(),
        "sim_s": round(session.sim.time_s, 3),
        "wall_s": round(time.perf_counter() - started, 2),
        "recording": str(recording),
        "store": {k: str(v) for k, v in files.items()},
    }


def coach_skill(
    skill: str,
    world_path: str | Path,
    out: str | Path | None = None,
    store_root: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> CoachResult:
    """Coach ``skill`` in the world of ``world_path``; store the trajectory database; return the summary.

    Raises
    ------
    ValueError
        An unknown skill, a bad world file (:class:`app.world.WorldFileError`), or a world whose
        target grid is empty.
    """
    if skill not in SKILLS:
        raise ValueError(f"skill: unknown {skill!r}; expected one of {', '.join(sorted(SKILLS))}")
    side = SKILLS[skill].side
    world_path = Path(world_path)
    world = load_world(world_path)
    params = world.params
    coach = params.coach
    recording = coach_recording(skill, out)
    store = ExperienceStore(store_root if store_root is not None else DEFAULT_ROOT)
    started = time.perf_counter()
    with CoachingSession(world, world_path, side, coach.record_hz, recording, f"coach_{skill}_{world_path.stem}") as session:
        targets = target_grid(session.rig.chain.forward(session.rig.home)[:3, 3], coach, side)
        if len(targets) == 0:
            raise ValueError("params.coach: the target grid is empty")
        demos = _demonstrate_all(session, targets, coach, progress)
        dt = session.dt_record
        candidates = candidate_signals(demos.sources, params.signals)
        model, selection = fit_selected_mpg(demos.trajectories, candidates, OBJECT_POSITION_QUERY, dt, params, session.rig.chain.position)
        if selection is not None:
            session.recorder.log_text("coach", f"{skill}: {selection.summary()}")
        cv = l1ocv(model, demos.trajectories, dt, session.rig.chain.position) if len(demos.trajectories) > 2 else None
        demonstrations = Demonstrations(np.array(demos.queries), np.array(demos.asked), np.array(demos.reached), demos.trajectories,
                                        dt, session.rig.names, candidates)
        config = coach_config(world, world_path, ("coach", "guiding", "dmp", "gp", "control", "signals", "query_selection"),
                              skill=skill, side=side.value)
        files = store.save(skill, demonstrations, model, config, selection)
        summary = _summarise(skill, session, len(targets), demos, model, cv, started, recording, files,
                             candidates.column(model.query_names), selection)
        session.recorder.log_text("coach", f"{len(demos.trajectories)} demonstrations of {skill}; stored in {files['model']}")
    return CoachResult(summary, recording, write_summary(recording, summary), files)
