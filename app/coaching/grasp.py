"""Coaching the grasp library: ``xperience coach grasp [--world W] [--store DIR]`` (Forte et al. §3.3, Fig. 14).

Over a grid of object positions on the table (``GraspCoachParams``: 9 x 8 = 72 by default) the
simulated coach guides the reaching arm twice to the grasp point above the object — once coming in
from the object's left side, once from its right — under the guiding law of seed Eq. (2.1)
(:class:`skills.control.guiding.GuidingController`, the coach's PD pull of :class:`app.coaching.reach.CoachPull`
along a minimum-jerk line plus a side bulge). 144 demonstrations by default, 72 per side.

Each position's query is the object's position *as the stereo cameras measure it* (the
look pipeline's sighting nearest the object, arm at home), so the GP also learns vision's
systematic error, as in the paper; the object is then taken off the table while the coach guides
the arm (the coach knows where it was).

Stored per side, in the experience store (:class:`app.experience.ExperienceStore`), as skills
``<skill>_left`` and ``<skill>_right``: the demonstrations and the joint-space MPG model; beside
them ``hand_mpg.npz``, an MPG of the *hand* paths (3-D DMPs, for drawing generalised trajectories
without kinematics) and ``hand_paths.npz`` (each demonstration's hand path at 50 Hz, for drawing
the nearby demonstrations).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pybullet as pb
import rerun as rr
from numpy.typing import NDArray

from app.coaching.reach import CoachingArm, CoachPull, RecordedStepper
from app.experience import Demonstrations, ExperienceStore, file_sha256
from app.run import log_scene
from app.session import object_shapes, summary_path_for
from app.sim import build_simulation
from app.storage import write_json_atomic
from app.telemetry import RerunRecorder, git_revision
from app.world import load_world
from behaviours.perception import nearest_sighting, observe
from behaviours.ports import ArmSide
from behaviours.reach import GraspCoachParams
from skills.control.computed_torque import ComputedTorqueController
from skills.control.guiding import GuidingController
from skills.control.reach_controller import MinimumJerkReference
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, TrajectoryDatabase, save_npz_atomic
from skills.vision.segmentation import TableRegion

SIDES = ("left", "right")
HAND_MPG = "hand_mpg.npz"
HAND_PATHS = "hand_paths.npz"
#: Hand paths are kept at this rate for drawing, Hz.
PATH_HZ = 50.0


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


def has_grasp_library(store_root: str | Path, skill: str) -> bool:
    store = ExperienceStore(store_root)
    return all(store.has(name) and (store.folder(name) / HAND_MPG).exists() for name in skill_names(skill).values())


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
    side_arm = ArmSide(reach.arm)
    coach = params.coach.model_copy(update={"reach_s": gc.reach_s, "hold_s": gc.hold_s})
    recording = Path(out) if out is not None else Path("recordings") / f"coach_{skill}.rrd"
    started = time.perf_counter()
    grid = object_grid(gc)
    total = 2 * len(grid)
    table = world.table
    table_region = TableRegion((table.position[0], table.position[1], table.height), table.size)
    with build_simulation(world, world_path) as sim, RerunRecorder(
        recording, world_name=f"coach_{skill}_{world_path.stem}", seed=world.seed, jpeg_quality=world.robot.stereo.jpeg_quality,
        task="coaching", properties={"world": str(world_path), "skill": skill, "git_revision": git_revision(Path(__file__).parent)},
    ) as recorder:
        rig = CoachingArm.of(sim, world, side_arm)
        arm, chain, names, home = rig.arm, rig.chain, rig.names, rig.home
        obj = world.objects[0]
        body = sim.scene.objects[obj.name]
        z_centre = table.height + obj.height / 2.0
        recorder.log_robot_model(sim.urdf_path)
        log_scene(recorder, world, sim)
        stride = max(1, int(round(sim.control_hz / coach.record_hz)))
        dt_record = stride / sim.control_hz
        path_stride = max(1, int(round(coach.record_hz / PATH_HZ)))
        run_steps = RecordedStepper(sim, recorder, world.run.tick_hz, object_shapes(world)).run

        def place(xy) -> None:
            pb.resetBasePositionAndOrientation(body, [float(xy[0]), float(xy[1]), z_centre], [0, 0, 0, 1], physicsClientId=sim.client)
            pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=sim.client)

        # Head: the grid centre on the optical axis.
        head = sim.robot.head
        centre = np.array([gc.centre_m[0], gc.centre_m[1], table.height + gc.view_height_m])
        for _ in range(4):
            cam = sim.robot.stereo.calibration().cyclops2base
            d = cam[:3, :3].T @ (centre - cam[:3, 3])
            pan, tilt = head.target()
            head.set_target(pan - math.atan2(d[0], d[2]), tilt + math.atan2(d[1], d[2]))
            run_steps(int(0.4 * sim.control_hz))

        a = gc.retry_nudge_rad
        nudges = [(a, 0.0), (0.0, a), (-a, 0.0), (0.0, -a)]
        per_side: dict[str, dict[str, list]] = {s: {"demos": [], "queries": [], "asked": [], "reached": [], "paths": []} for s in SIDES}
        dropped: list[int] = []
        nudged: list[int] = []  # positions measured from a nudged view
        done = 0
        palette = {"left": np.uint32(0x2CA02CFF), "right": np.uint32(0x1F77B4FF)}

        def go_home() -> None:
            q_now = arm.joint_state().position
            arm.set_controller(ComputedTorqueController(arm.dynamics, MinimumJerkReference(q_now, home, gc.return_s), params.control))
            run_steps(int(round((gc.return_s + 0.2) * sim.control_hz)))

        for index, xy in enumerate(grid):
            go_home()  # the hand would hide the object (and its points count as the hand's)
            place(xy)
            run_steps(int(0.1 * sim.control_hz))
            sighting = None
            view = head.target()
            # From the coaching view first; where the object's texture gives stereo too few points
            # there, from views turned a little in pan or tilt (nearly the same stereo bias).
            for d_pan, d_tilt in [(0.0, 0.0)] + nudges:
                if d_pan or d_tilt:
                    head.set_target(view[0] + d_pan, view[1] + d_tilt)
                    run_steps(int(0.4 * sim.control_hz))
                observation = observe(sim.robot, recorder, table_region, params.segmentation, params.stereo)
                sighting = nearest_sighting(observation.sightings, np.array([xy[0], xy[1], z_centre]), radius_m=0.05, planar=True)
                if sighting is not None:
                    break
            if np.any(head.target() != view):
                nudged.append(index)
                head.set_target(*view)
                run_steps(int(0.4 * sim.control_hz))
            place((5.0 + index, 5.0))  # out of the coach's way
            if sighting is None:
                dropped.append(index)
                done += 2
                if progress is not None:
                    progress(done, total)
                continue
            query = sighting.position_base
            target = grasp_point(xy, table.height, obj.height, gc)
            for k, side in enumerate(SIDES):
                if k:
                    go_home()
                start_pose = chain.forward(arm.joint_state().position)
                pull = BulgedPull(start_pose, target, coach, side_bulge(side, gc))
                arm.set_controller(GuidingController(arm.dynamics, chain.jacobian, pull, params.guiding, params.control.torque_limit_nm))
                samples = [arm.joint_state().position.copy()]
                n_steps = int(round((gc.reach_s + gc.hold_s) * sim.control_hz))
                run_steps(n_steps, lambda k: samples.append(arm.joint_state().position.copy()) if (k + 1) % stride == 0 else None)
                trajectory = np.array(samples)
                path = chain.position(trajectory[::path_stride])
                record = per_side[side]
                record["demos"].append(trajectory)
                record["queries"].append(query)
                record["asked"].append(target)
                record["reached"].append(chain.position(trajectory[-1]))
                record["paths"].append(path)
                recorder.stream.log(f"/world/trajectories/demos/{side}/demo_{index:03d}",
                                    rr.LineStrips3D([path], colors=[palette[side]], radii=0.0015))
                done += 1
                if progress is not None:
                    progress(done, total)
        arm.set_controller(ComputedTorqueController(arm.dynamics, MinimumJerkReference(arm.joint_state().position, home, gc.return_s),
                                                    params.control))
        files: dict[str, str] = {}
        figures: dict[str, Any] = {}
        for side, record in per_side.items():
            if len(record["demos"]) < 2:
                raise ValueError(f"coaching produced {len(record['demos'])} usable {side} demonstrations")
            dmps = [fit_dmp(np.arange(len(d)) * dt_record, d, params=params.dmp) for d in record["demos"]]
            queries = np.array(record["queries"])
            model = MPG(TrajectoryDatabase.from_dmps(queries, dmps), params.gp)
            hand_dmps = [fit_dmp(np.arange(len(p)) * dt_record * path_stride, p, params=params.dmp) for p in record["paths"]]
            hand_model = MPG(TrajectoryDatabase.from_dmps(queries, hand_dmps), params.gp)
            name = skill_names(skill)[side]
            config = {
                "skill": name, "side": side, "arm": side_arm.value, "world": str(world_path), "world_sha256": file_sha256(world_path),
                "seed": world.seed,
                "params": {g: getattr(params, g).model_dump() for g in ("grasp_coach", "coach", "guiding", "dmp", "gp", "control")},
            }
            demonstrations = Demonstrations(queries, np.array(record["asked"]), np.array(record["reached"]), record["demos"],
                                            dt_record, names)
            saved = store.save(name, demonstrations, model, config)
            hand_model.save(store.folder(name) / HAND_MPG, {"skill": name, "kind": "hand paths", **config})
            lengths = np.array([len(p) for p in record["paths"]])
            save_npz_atomic(store.folder(name) / HAND_PATHS, {"format_version": 1, "kind": "hand_paths", "skill": name,
                                                              "dt": dt_record * path_stride},
                            queries=queries, lengths=lengths, points=np.concatenate(record["paths"]))
            files[side] = str(saved["model"])
            predicted_err = [np.linalg.norm(chain.position(model.goal(q)) - r) for q, r in zip(queries, record["reached"])]
            reach_err = np.linalg.norm(np.array(record["reached"]) - np.array(record["asked"]), axis=1)
            figures[side] = {
                "n_demonstrations": len(dmps),
                "reach_error_mm_mean": round(1e3 * float(reach_err.mean()), 3),
                "reach_error_mm_max": round(1e3 * float(reach_err.max()), 3),
                "mpg_goal_error_mm_mean": round(1e3 * float(np.mean(predicted_err)), 3),
            }
        summary = {
            "status": "SUCCESS", "skill": skill, "world": str(world_path), "seed": world.seed,
            "object_positions": int(len(grid)), "dropped_positions": dropped, "nudged_positions": nudged,
            "n_demonstrations": int(sum(f["n_demonstrations"] for f in figures.values())),
            "sides": figures, "sim_s": round(sim.time_s, 3), "wall_s": round(time.perf_counter() - started, 2),
            "recording": str(recording), "store": files,
        }
        recorder.log_text("coach", f"{summary['n_demonstrations']} grasp demonstrations; stored under {store.root}")
    write_json_atomic(summary_path_for(recording), summary)
    return summary


def ensure_grasp_library(world_path: str | Path, progress: Callable[[int, int], None] | None = None) -> dict[str, Any] | None:
    """Coach the world's grasp library if the experience store lacks it (the run's pre-step); the summary, or None if cached."""
    world = load_world(world_path)
    reach = world.params.reach
    if has_grasp_library(reach.store_dir, reach.skill):
        return None
    return coach_grasps(world_path, reach.store_dir, reach.skill, progress=progress)
