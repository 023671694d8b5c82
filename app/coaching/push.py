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

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.coaching.session import CoachingSession, coach_config, fit_mpg
from app.experience import Demonstrations, ExperienceStore
from app.params import CoachParams
from app.world import load_world
from behaviours.ports import ArmSide
from behaviours.push import PushParams
from skills.control.guiding import rotation_error
from skills.motion.generalize import MPG
from skills.motion.minimum_jerk import profile

PUSH_SKILLS: dict[str, ArmSide] = {"push_left": ArmSide.LEFT, "push_right": ArmSide.RIGHT}
#: The arm holds its home posture this long after each return, before the coach takes the hand, s.
HOME_SETTLE_S = 0.3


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
class PushDemonstrations:
    """The coached pushes: trajectories (n_i, 7) rad, queries (object x, y and the table height, m), asked and reached push ends (3,) m."""

    trajectories: list[NDArray[np.float64]] = field(default_factory=list)
    queries: list[list[float]] = field(default_factory=list)
    asked: list[NDArray[np.float64]] = field(default_factory=list)
    reached: list[NDArray[np.float64]] = field(default_factory=list)


@dataclass
class PushCoachResult:
    summary: dict[str, Any]
    files: dict[str, Path]


def _demonstrate_all(session: CoachingSession, objects: NDArray[np.float64], push: PushParams,
                     progress: Callable[[int, int], None] | None) -> PushDemonstrations:
    """Coach a push of an object at each of ``objects`` (n, 2), m, from the home posture (the table is empty)."""
    side, coach, table_z = session.side, session.params.coach, session.world.table.height
    durations = [push.approach_s, push.descend_s, push.push_s]
    demos = PushDemonstrations()
    for index, object_xy in enumerate(objects):
        session.go_home(push.return_s, HOME_SETTLE_S)
        start_pose = session.hand_pose()
        waypoints = push_waypoints(object_xy, side, table_z, push)
        yaw = palm_yaw(start_pose, side) if push.align_palm else 0.0
        pull = WaypointPull(start_pose, waypoints, durations, coach, yaw, push.rot_stiffness_nm_rad)
        trajectory = session.demonstrate(pull, sum(durations) + push.hold_s)
        demos.trajectories.append(trajectory)
        demos.queries.append([object_xy[0], object_xy[1], table_z])
        demos.asked.append(waypoints[-1])
        demos.reached.append(session.rig.chain.position(trajectory[-1]))
        if progress is not None:
            progress(index + 1, len(objects))
    return demos


def _summarise(skill: str, session: CoachingSession, demos: PushDemonstrations, model: MPG, started: float,
               files: dict[str, Path]) -> dict[str, Any]:
    """The coaching summary: how close each push ended to where it was asked to, the MPG's goal error, where it is stored."""
    chain = session.rig.chain
    reached = np.array(demos.reached)
    errors = np.linalg.norm(reached - np.array(demos.asked), axis=1)
    predicted = np.array([chain.position(model.goal(q[:2])) for q in demos.queries])
    return {
        "status": "SUCCESS",
        "skill": skill,
        "n_demonstrations": len(demos.trajectories),
        "push_end_error_mm_max": round(1e3 * float(errors.max()), 2),
        "mpg_goal_error_mm_mean": round(1e3 * float(np.linalg.norm(predicted - reached, axis=1).mean()), 3),
        "sim_s": round(session.sim.time_s, 3),
        "wall_s": round(time.perf_counter() - started, 2),
        "store": {k: str(v) for k, v in files.items()},
    }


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
    store = ExperienceStore(store_root if store_root is not None else params.push.skill_store)
    started = time.perf_counter()
    empty = world.model_copy(update={"objects": ()})  # the coach shows the movement on an empty table
    with CoachingSession(world, world_path, side, params.coach.record_hz, scene=empty) as session:
        demos = _demonstrate_all(session, grid_positions(side, params.push), params.push, progress)
        queries = np.array(demos.queries)
        model = fit_mpg(demos.trajectories, queries[:, :2], session.dt_record, params)
        demonstrations = Demonstrations(queries, np.array(demos.asked), np.array(demos.reached), demos.trajectories,
                                        session.dt_record, session.rig.names)
        config = coach_config(world, world_path, ("push", "coach", "guiding", "dmp", "gp", "control"), skill=skill, side=side.value,
                              query="object (x, y) on the table, base frame, m")
        files = store.save(skill, demonstrations, model, config)
        summary = _summarise(skill, session, demos, model, started, files)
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
