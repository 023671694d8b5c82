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
with the hand orientation from the joint angles.

Between demonstrations a computed-torque controller takes the arm back to its start posture along
a joint-space minimum-jerk path. The demonstrations are encoded as DMPs, generalised by MPG and
stored in the experience store (:mod:`app.experience`); the Rerun recording shows the robot
throughout, each demonstration's hand path under ``/world/trajectories/demos`` and the last stereo
pair of each demonstration.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pybullet as pb
import rerun as rr
from numpy.typing import NDArray

from app.coaching.session import CoachingArm, CoachPull, RecordedStepper
from app.experience import DEFAULT_ROOT, Demonstrations, ExperienceStore, file_sha256
from app.params import CoachParams
from app.run import log_scene
from app.session import object_shapes, summary_path_for
from app.sim import build_simulation
from app.storage import write_json_atomic
from app.telemetry import RerunRecorder, git_revision
from app.world import load_world
from behaviours.ports import ArmSide
from skills.control.computed_torque import ComputedTorqueController
from skills.control.guiding import GuidingController
from skills.control.reach_controller import MinimumJerkReference
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, TrajectoryDatabase, l1ocv


@dataclass(frozen=True)
class CoachSkill:
    """A skill the coach can teach: which arm reaches, and a mirror of the target layout for the left arm."""

    side: ArmSide
    description: str


SKILLS: dict[str, CoachSkill] = {
    "reach": CoachSkill(ArmSide.RIGHT, "right-hand reaches to a grid of targets in front of and below the home hand"),
    "reach_left": CoachSkill(ArmSide.LEFT, "left-hand reaches (the right-hand layout mirrored)"),
}

#: Colour of the hand marker (RGBA) and the thresholds that find it: red and blue high, green low.
MARKER_RGBA = (1.0, 0.0, 1.0, 1.0)
_MARKER_MIN_RB = 90
_MARKER_MAX_G_FRACTION = 0.45
#: Half-size of the image window around the marker's expected projection that is searched, px.
_MARKER_WINDOW_PX = 40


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


def find_marker(image: NDArray[np.uint8], centre_uv: NDArray[np.float64], min_pixels: int) -> NDArray[np.float64] | None:
    """Centroid (u, v), px, of the marker-coloured pixels within a window around ``centre_uv``; None if too few."""
    h, w = image.shape[:2]
    u0, v0 = int(round(centre_uv[0])), int(round(centre_uv[1]))
    lo_u, hi_u = max(0, u0 - _MARKER_WINDOW_PX), min(w, u0 + _MARKER_WINDOW_PX + 1)
    lo_v, hi_v = max(0, v0 - _MARKER_WINDOW_PX), min(h, v0 + _MARKER_WINDOW_PX + 1)
    if lo_u >= hi_u or lo_v >= hi_v:
        return None
    patch = image[lo_v:hi_v, lo_u:hi_u].astype(np.int32)
    r, g, b = patch[..., 0], patch[..., 1], patch[..., 2]
    mask = (r > _MARKER_MIN_RB) & (b > _MARKER_MIN_RB) & (g < _MARKER_MAX_G_FRACTION * np.minimum(r, b))
    if mask.sum() < min_pixels:
        return None
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean() + lo_u, rows.mean() + lo_v])


@dataclass
class CoachResult:
    summary: dict[str, Any]
    recording: Path
    summary_path: Path
    files: dict[str, Path]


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
    spec = SKILLS[skill]
    world_path = Path(world_path)
    world = load_world(world_path)
    params = world.params
    coach = params.coach
    recording = Path(out) if out is not None else Path("recordings") / f"coach_{skill}.rrd"
    if recording.suffix != ".rrd":
        recording = recording.with_name(recording.name + ".rrd")
    store = ExperienceStore(store_root if store_root is not None else DEFAULT_ROOT)
    side = spec.side
    started = time.perf_counter()

    with build_simulation(world, world_path) as sim, RerunRecorder(
        recording, world_name=f"coach_{skill}_{world_path.stem}", seed=world.seed, jpeg_quality=world.robot.stereo.jpeg_quality,
        task="coaching", properties={"world": str(world_path), "skill": skill, "git_revision": git_revision(Path(__file__).parent)},
    ) as recorder:
        rig = CoachingArm.of(sim, world, side)
        arm, chain, names, home = rig.arm, rig.chain, rig.names, rig.home
        start2base = chain.forward(home)
        targets = target_grid(start2base[:3, 3], coach, side)
        if len(targets) == 0:
            raise ValueError("params.coach: the target grid is empty")
        recorder.log_robot_model(sim.urdf_path)
        log_scene(recorder, world, sim)
        stride = max(1, int(round(sim.control_hz / coach.record_hz)))
        dt_record = stride / sim.control_hz
        stepper = RecordedStepper(sim, recorder, world.run.tick_hz, object_shapes(world))
        run_steps, log_every = stepper.run, stepper.log_every

        # Marker on the side of the palm plate that faces the cameras at the start posture.
        head = sim.robot.head
        centre = targets.mean(axis=0)
        for _ in range(4):  # turn the head until the target cuboid is on the optical axis
            cam = sim.robot.stereo.calibration().cyclops2base
            d = cam[:3, :3].T @ (centre - cam[:3, 3])
            pan, tilt = head.target()
            head.set_target(pan - math.atan2(d[0], d[2]), tilt + math.atan2(d[1], d[2]))
            run_steps(int(0.4 * sim.control_hz))
        cam_position = sim.robot.stereo.calibration().cyclops2base[:3, 3]
        towards = start2base[:3, :3].T @ (cam_position - start2base[:3, 3])
        axis = int(np.argmax(np.abs(towards[:2])))
        marker_offset = np.zeros(3)
        marker_offset[axis] = np.sign(towards[axis]) * (PALM_HALF_WIDTH_M + coach.marker_radius_m * 0.5)
        marker_offset[2] = -PALM_HALF_THICKNESS_M  # mid-plate (the palm frame sits on its outer face)
        visual = pb.createVisualShape(pb.GEOM_SPHERE, radius=coach.marker_radius_m, rgbaColor=list(MARKER_RGBA),
                                      physicsClientId=sim.client)
        marker = pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=visual, baseCollisionShapeIndex=-1,
                                    basePosition=start2base[:3, 3].tolist(), physicsClientId=sim.client)

        def place_marker() -> NDArray[np.float64]:
            pose = chain.forward(arm.joint_state().position)
            position = pose[:3, :3] @ marker_offset + pose[:3, 3]
            pb.resetBasePositionAndOrientation(marker, position.tolist(), [0, 0, 0, 1], physicsClientId=sim.client)
            return pose

        def measure() -> NDArray[np.float64] | None:
            """Palm position from the triangulated marker, averaged over ``measure_frames`` captures."""
            points = []
            frame = None
            for _ in range(coach.measure_frames):
                pose = place_marker()
                frame = sim.robot.stereo.capture()
                calibration = frame.calibration
                expected = pose[:3, :3] @ marker_offset + pose[:3, 3]
                left2base = calibration.left2base
                in_left = left2base[:3, :3].T @ (expected - left2base[:3, 3])
                k = calibration.intrinsics
                uv_left = k.project(in_left[None])[0]
                uv_right = k.project((in_left - np.array([calibration.baseline_m, 0.0, 0.0]))[None])[0]
                found_left = find_marker(frame.left, uv_left, coach.marker_min_pixels)
                found_right = find_marker(frame.right, uv_right, coach.marker_min_pixels)
                if found_left is not None and found_right is not None:
                    point = calibration.triangulate_base(found_left[None], found_right[None])[0]
                    if np.all(np.isfinite(point)):
                        points.append(point - pose[:3, :3] @ marker_offset)
                run_steps(log_every)
            if frame is not None:
                recorder.log_stereo(frame)
            return np.mean(points, axis=0) if points else None

        demos: list[NDArray[np.float64]] = []
        queries, reached, asked, dropped = [], [], [], []
        palette = np.array([0x1F77B4FF, 0xFF7F0EFF, 0x2CA02CFF, 0xD62728FF, 0x9467BDFF, 0x8C564BFF], dtype=np.uint32)
        for index, target in enumerate(targets):
            q_now = arm.joint_state().position
            arm.set_controller(ComputedTorqueController(arm.dynamics, MinimumJerkReference(q_now, home, coach.return_s), params.control))
            run_steps(int(round((coach.return_s + 0.3) * sim.control_hz)))
            start_pose = chain.forward(arm.joint_state().position)
            pull = CoachPull(start_pose, target, coach)
            controller = GuidingController(arm.dynamics, chain.jacobian, pull, params.guiding, params.control.torque_limit_nm)
            arm.set_controller(controller)
            samples = [arm.joint_state().position.copy()]
            n_steps = int(round((coach.reach_s + coach.hold_s) * sim.control_hz))
            run_steps(n_steps, lambda k: samples.append(arm.joint_state().position.copy()) if (k + 1) % stride == 0 else None)
            trajectory = np.array(samples)
            final = chain.position(trajectory[-1])
            measured = measure()
            path = chain.position(trajectory)
            rr_colour = palette[index % len(palette)]
            recorder.stream.log(f"/world/trajectories/demos/demo_{index:03d}",
                                rr.LineStrips3D([path], colors=[rr_colour], radii=0.0015))
            if measured is None:
                dropped.append(index)
            else:
                demos.append(trajectory)
                queries.append(measured)
                reached.append(final)
                asked.append(target)
                recorder.log_points("trajectories/demos/queries", np.array(queries), ["candidate"] * len(queries))
            recorder.log_points("trajectories/demos/targets", targets[: index + 1], ["object"] * (index + 1))
            recorder.log_scalar("coach/reach_error_mm", 1e3 * float(np.linalg.norm(final - target)))
            if progress is not None:
                progress(index + 1, len(targets))
        if len(demos) < 2:
            raise ValueError(f"coaching produced {len(demos)} usable demonstrations (the marker was not seen in {len(dropped)})")
        dmps = [fit_dmp(np.arange(len(d)) * dt_record, d, params=params.dmp) for d in demos]
        database = TrajectoryDatabase.from_dmps(np.array(queries), dmps)
        model = MPG(database, params.gp)
        predicted = np.array([chain.position(model.goal(q)) for q in queries])
        cv = l1ocv(model, demos, dt_record, chain.position) if len(demos) > 2 else None
        demonstrations = Demonstrations(np.array(queries), np.array(asked), np.array(reached), demos, dt_record, names)
        config = {
            "skill": skill,
            "side": side.value,
            "world": str(world_path),
            "world_sha256": file_sha256(world_path),
            "seed": world.seed,
            "params": {group: getattr(params, group).model_dump() for group in ("coach", "guiding", "dmp", "gp", "control")},
        }
        files = store.save(skill, demonstrations, model, config)
        reach_errors = np.linalg.norm(np.array(reached) - np.array(asked), axis=1)
        vision_errors = np.linalg.norm(np.array(queries) - np.array(reached), axis=1)
        summary = {
            "status": "SUCCESS",
            "skill": skill,
            "world": str(world_path),
            "seed": world.seed,
            "n_targets": int(len(targets)),
            "n_demonstrations": len(demos),
            "dropped_demonstrations": dropped,
            "samples_per_demonstration": int(len(demos[0])),
            "record_hz": 1.0 / dt_record,
            "reach_error_mm_mean": 1e3 * float(reach_errors.mean()),
            "reach_error_mm_max": 1e3 * float(reach_errors.max()),
            "vision_error_mm_mean": 1e3 * float(vision_errors.mean()),
            "vision_error_mm_max": 1e3 * float(vision_errors.max()),
            "mpg_goal_error_mm_mean": 1e3 * float(np.linalg.norm(predicted - np.array(reached), axis=1).mean()),
            "gp_length_scales_m": [float(v) for v in model.gp.hyper.length_scales],
            "l1ocv_cart_mm": None if cv is None else 1e3 * cv["task"],
            "l1ocv_joint_rad": None if cv is None else cv["joint"],
            "sim_s": round(sim.time_s, 3),
            "wall_s": round(time.perf_counter() - started, 2),
            "recording": str(recording),
            "store": {k: str(v) for k, v in files.items()},
        }
        recorder.log_text("coach", f"{len(demos)} demonstrations of {skill}; stored in {files['model']}")
    summary_path = summary_path_for(recording)
    write_json_atomic(summary_path, summary)
    return CoachResult(summary, recording, summary_path, files)


#: Palm plate geometry (app.sim.urdf_model.PALM_SIZE = 9 x 9 x 2 cm), for placing the marker on its side.
PALM_HALF_WIDTH_M = 0.045
PALM_HALF_THICKNESS_M = 0.01
