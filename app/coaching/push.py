"""Coaching the push skill of each arm: ``xperience coach push_left|push_right [--world W]``.

Seed §2.3: the pushing movements of each arm are learned by kinesthetic guiding; pushes go towards
a central target point in front of the robot and are long enough that the object's position
oscillates around that point. For each object position of a grid (``PushParams.grid_x_m`` x
``grid_lateral_m``, on the arm's own side of the target point) the simulated coach takes the hand
under the guiding law (:class:`skills.control.guiding.GuidingController`, seed Eq. 2.1) through

1. the approach: from the start posture to above the pre-push point (``lift_m`` higher),
2. the pre-push posture: down to ``approach_m`` behind the object on the line through the target,
3. the push: along that line to ``beyond_target_m`` past the target point (the object, ahead of the
   palm, ends beyond it),

each segment a minimum-jerk Cartesian path tracked by the coach's PD pull (``CoachParams`` gains,
holding the start orientation: palm down). The joint trajectory is recorded at ``record_hz``,
encoded as one DMP per demonstration and generalised by MPG with the object's (x, y) on the table
as query; the store holds it as skill ``push_<side>`` (:class:`app.experience.ExperienceStore`).

The demonstrations are coached on an empty table (the world's objects removed): the coach shows the
movement, not its effect. The query is the object position the coach asked for; at run time the
exploration task queries the model with the object position it measures by stereo.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from app.coaching.reach import CoachingArm
from app.experience import Demonstrations, ExperienceStore, file_sha256
from app.params import CoachParams
from app.sim import build_simulation
from app.world import load_world
from behaviours.explore import PushParams
from behaviours.ports import ArmSide
from skills.control.computed_torque import ComputedTorqueController
from skills.control.guiding import GuidingController, rotation_error
from skills.control.reach_controller import MinimumJerkReference
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, TrajectoryDatabase
from skills.motion.minimum_jerk import profile

PUSH_SKILLS: dict[str, ArmSide] = {"push_left": ArmSide.LEFT, "push_right": ArmSide.RIGHT}


def skill_name(side: ArmSide) -> str:
    return f"push_{side.value}"


def push_direction(object_xy: NDArray[np.float64], side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Unit planar direction (2,) of a push of the object at ``object_xy`` by the arm on ``side``.

    Sideways across the robot towards the target point, away from the pushing arm (the right arm
    pushes to the left, +y): a push along the line through the object's centre that the palm meets
    squarely turns the object least, and turned objects lose their SIFT matches (beyond about 20
    degrees none are left on our textures).
    """
    return np.array([0.0, 1.0 if side is ArmSide.RIGHT else -1.0])


def push_waypoints(object_xy: NDArray[np.float64], side: ArmSide, table_z: float, params: PushParams) -> NDArray[np.float64]:
    """Hand positions (3, 3): above the pre-push point, the pre-push point, the end of the push."""
    o = np.asarray(object_xy, dtype=float)
    d = push_direction(o, side, params)
    target = np.asarray(params.target_point_m, dtype=float)
    z = table_z + params.hand_height_m
    start = o - d * params.approach_m
    along = float((target - o) @ d) + params.beyond_target_m  # from the object to past the target, along d
    end = o + d * max(along, 0.0)
    return np.array([[*start, z + params.lift_m], [*start, z], [*end, z]])


def grid_positions(side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Object positions (n, 2) coached for ``side``: the grid on the arm's side of the target point."""
    sign = -1.0 if side is ArmSide.RIGHT else 1.0
    cy = params.target_point_m[1]
    return np.array([[x, cy + sign * lateral] for x in params.grid_x_m for lateral in params.grid_lateral_m])


class WaypointPull:
    """The coach's wrench (6,): a PD pull along minimum-jerk segments through waypoints, holding the start orientation."""

    def __init__(self, start2base: NDArray[np.float64], waypoints: NDArray[np.float64], durations: list[float],
                 coach: CoachParams, yaw_rad: float = 0.0, rot_stiffness_nm_rad: float | None = None) -> None:
        self._points = np.vstack([start2base[:3, 3], waypoints])
        self._r0 = start2base[:3, :3].copy()
        self._yaw = float(yaw_rad)  # turned about the vertical over the first segment
        self._rot_k = coach.rot_stiffness_nm_rad if rot_stiffness_nm_rad is None else rot_stiffness_nm_rad
        self._ends = np.cumsum(durations)
        self._durations = list(durations)
        self._coach = coach

    def desired(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        k = int(np.searchsorted(self._ends, t, side="right"))
        if k >= len(self._durations):
            return self._points[-1].copy(), np.zeros(3)
        T = self._durations[k]
        s = (t - (self._ends[k] - T)) / T
        delta = self._points[k + 1] - self._points[k]
        shape, rate = profile(s)
        position = self._points[k] + delta * shape
        velocity = delta * rate / T
        return position, velocity

    def __call__(self, t: float, state: Any, hand2base: NDArray[np.float64], jacobian: NDArray[np.float64]) -> NDArray[np.float64]:
        p = self._coach
        xd, vd = self.desired(t)
        twist = jacobian @ state.velocity
        force = p.stiffness_n_m * (xd - hand2base[:3, 3]) + p.damping_ns_m * (vd - twist[:3])
        s = min(max(t / self._durations[0], 0.0), 1.0)
        turned = self._yaw * profile(s)[0]
        c, n = np.cos(turned), np.sin(turned)
        desired = np.array([[c, -n, 0.0], [n, c, 0.0], [0.0, 0.0, 1.0]]) @ self._r0
        moment = self._rot_k * rotation_error(desired, hand2base[:3, :3]) - p.rot_damping_nms_rad * twist[3:]
        return np.concatenate([force, moment])


def palm_yaw(start2base: NDArray[np.float64], side: ArmSide) -> float:
    """Turn (rad, about the vertical) that squares the palm's pushing edge to the push (hand x along -y right, +y left)."""
    x = start2base[:3, 0]
    current = np.arctan2(x[1], x[0])
    wanted = -np.pi / 2 if side is ArmSide.RIGHT else np.pi / 2
    return float((wanted - current + np.pi) % (2 * np.pi) - np.pi)


@dataclass
class PushCoachResult:
    summary: dict[str, Any]
    files: dict[str, Path]


def coach_push(
    skill: str,
    world_path: str | Path,
    store_root: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> PushCoachResult:
    """Coach ``push_left`` or ``push_right`` in the world of ``world_path``; store demonstrations and MPG."""
    if skill not in PUSH_SKILLS:
        raise ValueError(f"skill: unknown {skill!r}; expected one of {', '.join(sorted(PUSH_SKILLS))}")
    side = PUSH_SKILLS[skill]
    world_path = Path(world_path)
    world = load_world(world_path)
    params = world.params
    push, coach = params.push, params.coach
    store = ExperienceStore(store_root if store_root is not None else push.skill_store)
    started = time.perf_counter()
    empty = world.model_copy(update={"objects": ()})  # the coach shows the movement on an empty table
    with build_simulation(empty, world_path) as sim:
        rig = CoachingArm.of(sim, world, side)
        arm, chain, home = rig.arm, rig.chain, rig.home
        stride = max(1, int(round(sim.control_hz / coach.record_hz)))
        dt_record = stride / sim.control_hz
        objects = grid_positions(side, push)
        durations = [push.approach_s, push.descend_s, push.push_s]
        demos, queries, asked, reached = [], [], [], []
        for index, object_xy in enumerate(objects):
            q_now = arm.joint_state().position
            arm.set_controller(ComputedTorqueController(arm.dynamics, MinimumJerkReference(q_now, home, push.return_s), params.control))
            for _ in range(int(round((push.return_s + 0.3) * sim.control_hz))):
                sim.step()
            start_pose = chain.forward(arm.joint_state().position)
            waypoints = push_waypoints(object_xy, side, world.table.height, push)
            yaw = palm_yaw(start_pose, side) if push.align_palm else 0.0
            pull = WaypointPull(start_pose, waypoints, durations, coach, yaw, push.rot_stiffness_nm_rad)
            arm.set_controller(GuidingController(arm.dynamics, chain.jacobian, pull, params.guiding, params.control.torque_limit_nm))
            samples = [arm.joint_state().position.copy()]
            for k in range(int(round((sum(durations) + push.hold_s) * sim.control_hz))):
                sim.step()
                if (k + 1) % stride == 0:
                    samples.append(arm.joint_state().position.copy())
            trajectory = np.array(samples)
            demos.append(trajectory)
            queries.append([object_xy[0], object_xy[1], world.table.height])
            asked.append(waypoints[-1])
            reached.append(chain.position(trajectory[-1]))
            if progress is not None:
                progress(index + 1, len(objects))
        dmps = [fit_dmp(np.arange(len(d)) * dt_record, d, params=params.dmp) for d in demos]
        model = MPG(TrajectoryDatabase.from_dmps(np.array(queries)[:, :2], dmps), params.gp)
        names = rig.names
        demonstrations = Demonstrations(np.array(queries), np.array(asked), np.array(reached), demos, dt_record, names)
        config = {
            "skill": skill,
            "side": side.value,
            "query": "object (x, y) on the table, base frame, m",
            "world": str(world_path),
            "world_sha256": file_sha256(world_path),
            "seed": world.seed,
            "params": {group: getattr(params, group).model_dump() for group in ("push", "coach", "guiding", "dmp", "gp", "control")},
        }
        files = store.save(skill, demonstrations, model, config)
        errors = np.linalg.norm(np.array(reached) - np.array(asked), axis=1)
        predicted = np.array([chain.position(model.goal(q[:2])) for q in queries])
        summary = {
            "status": "SUCCESS",
            "skill": skill,
            "n_demonstrations": len(demos),
            "push_end_error_mm_max": round(1e3 * float(errors.max()), 2),
            "mpg_goal_error_mm_mean": round(1e3 * float(np.linalg.norm(predicted - np.array(reached), axis=1).mean()), 3),
            "sim_s": round(sim.time_s, 3),
            "wall_s": round(time.perf_counter() - started, 2),
            "store": {k: str(v) for k, v in files.items()},
        }
    return PushCoachResult(summary, files)


def ensure_push_skills(world_path: str | Path, store_root: str | Path | None = None,
                       progress: Callable[[str], None] | None = None) -> dict[str, Path]:
    """Coach whichever push skill the store lacks; return the model file of each."""
    world = load_world(world_path)
    store = ExperienceStore(store_root if store_root is not None else world.params.push.skill_store)
    models = {}
    for skill in PUSH_SKILLS:
        if not store.has(skill):
            if progress is not None:
                progress(f"the push skill {skill} is not coached yet: coaching it first (about a minute)")
            coach_push(skill, world_path, store.root,
                       None if progress is None else lambda done, total, skill=skill: progress(f"  {skill}: {done}/{total} demonstrations"))
        models[skill] = store.folder(skill) / "mpg.npz"
    return models


def main(argv: list[str] | None = None) -> int:
    """``python -m app.coaching.push [--world W] [--store DIR] [--skill push_left|push_right]``: coach the push skills."""
    parser = argparse.ArgumentParser(prog="python -m app.coaching.push", description=main.__doc__)
    parser.add_argument("--world", default="worlds/explore.toml", help="world file (default: worlds/explore.toml)")
    parser.add_argument("--store", help="experience store (default: the world's params.push.skill_store)")
    parser.add_argument("--skill", choices=sorted(PUSH_SKILLS), help="only this arm's skill (default: both)")
    parser.add_argument("--missing", action="store_true",
                        help="only what the store lacks, and only for a world whose task pushes (explore, recognize)")
    args = parser.parse_args(argv)
    skills = [args.skill] if args.skill else sorted(PUSH_SKILLS)
    if args.missing:
        world = load_world(args.world)
        if world.task.name not in ("explore", "recognize"):
            return 0
        store = ExperienceStore(args.store if args.store is not None else world.params.push.skill_store)
        skills = [skill for skill in skills if not store.has(skill)]
        if skills:
            print(f"the push skills {', '.join(skills)} are not coached yet: coaching them first (about a minute each)", flush=True)
    for skill in skills:
        summary = coach_push(skill, args.world, args.store, lambda done, total: print(f"  {skill}: {done}/{total}", flush=True)).summary
        print(f"{summary['status']}: {summary['n_demonstrations']} demonstrations of {skill} (push end within "
              f"{summary['push_end_error_mm_max']:.1f} mm, MPG goal error {summary['mpg_goal_error_mm_mean']:.2f} mm mean); "
              f"model {summary['store']['model']}; {summary['wall_s']:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
