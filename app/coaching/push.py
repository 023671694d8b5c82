"""Coaching the push and sweep skills of each arm: ``xperience coach push_left|push_right|sweep_left|sweep_right [--world W]``.

Seed §2.3: the pushing movements of each arm are learned by kinesthetic guiding; pushes go towards
a central target point in front of the robot and are long enough that the object's position
swings about that point. For each object position of a grid (:func:`behaviours.push.push_grid`:
``PushParams.grid_x_m`` x ``grid_lateral_m``, on the arm's own side of the target point) the
simulated coach takes the hand under the guiding law (:class:`skills.control.guiding.GuidingController`,
seed Eq. 2.1) through

1. the approach: from the start posture to above the pre-push point (``lift_m`` higher), turning
   the palm so that its pushing edge is square to the push (``align_palm``),
2. the pre-push posture: down to ``approach_m`` behind the object on the push line,
3. the push: along that line until the object, ``object_ahead_m`` ahead of the palm, would be at
   the line's point nearest the aimed end (:mod:`behaviours.push`: sideways, turned towards
   ``end_beyond_target_m`` past the target by at most ``max_turn_deg``),

each segment a minimum-jerk Cartesian path tracked by the coach's PD pull (``CoachParams`` gains).
The sweep skills (``sweep_<side>``, the bring-back of an object outside the push grid) are coached
the same way at ``sweep_positions_m``, each push straight towards the target point; a sweep the
arm cannot complete (its hand ends more than ``sweep_tolerance_m`` from where it was asked) is
dropped. The joint trajectory is recorded at ``record_hz``, encoded as one DMP per demonstration
and generalised by MPG with the object's (x, y) on the table as query; the store holds it as skill
``push_<side>`` or ``sweep_<side>`` (:class:`app.experience.ExperienceStore`), with the coaching
fields of the push params (:func:`behaviours.push.coaching_config`): a store coached with other
values is coached again before a run (:func:`stale_reason`).

The demonstrations are coached on an empty table (the world's objects removed): the coach shows the
movement, not its effect. The query is the object position the coach asked for; at run time the
exploration task queries the model with the object position it measures by stereo.
"""

from __future__ import annotations

import json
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
from app.world import World, load_world
from behaviours.ports import ArmSide
from behaviours.push import (
    PushParams,
    aimed_end,
    coaching_config,
    hand_travel,
    pull_skill_name,
    push_direction,
    push_grid,
    sweep_aim,
    sweep_direction,
    sweep_grid,
    tall_palm_height,
    tall_skill_name,
)
from skills.control.guiding import rotation_error
from skills.motion.generalize import MPG
from skills.motion.minimum_jerk import profile

PUSH_SKILLS: dict[str, ArmSide] = {"push_left": ArmSide.LEFT, "push_right": ArmSide.RIGHT}
#: The bring-back skills: an object outside the push grid pushed straight towards the target point.
SWEEP_SKILLS: dict[str, ArmSide] = {"sweep_left": ArmSide.LEFT, "sweep_right": ArmSide.RIGHT}
#: The low-contact pushes of tall objects: the push grid, the palm pitched back and low (``PushParams.tall_*``).
TALL_SKILLS: dict[str, ArmSide] = {tall_skill_name(side): side for side in ArmSide}
#: The far bring-backs: an object far from the robot or far sideways pulled straight towards the target point.
PULL_SKILLS: dict[str, ArmSide] = {pull_skill_name(side): side for side in ArmSide}
#: Every skill this module coaches, and its arm.
COACHED_SKILLS: dict[str, ArmSide] = {**PUSH_SKILLS, **SWEEP_SKILLS, **TALL_SKILLS, **PULL_SKILLS}
#: The arm holds its home posture this long after each return, before the coach takes the hand, s.
HOME_SETTLE_S = 0.3
#: The param groups a push or sweep skill is stored with; those of them that shape it are compared before a run.
CONFIG_GROUPS = ("push", "coach", "guiding", "dmp", "gp", "control")
#: The groups whose change makes a stored skill stale (push: its coaching fields only; control only tracks it).
SHAPING_GROUPS = ("push", "coach", "guiding", "dmp", "gp")


def pushing_skills(params: PushParams) -> list[str]:
    """The skills a pushing task uses, sorted: both push skills; both sweep skills unless ``sweep_positions_m`` is empty, both
    low-contact pushes when ``tall_push``, both pull skills unless ``pull_positions_m`` is empty."""
    return sorted([*PUSH_SKILLS, *(SWEEP_SKILLS if params.sweep_positions_m else ()), *(TALL_SKILLS if params.tall_push else ()),
                   *(PULL_SKILLS if params.pull_positions_m else ())])


def skill_family(skill: str) -> str:
    """The family of a coached skill, as :func:`behaviours.push.coaching_config` names it: "push" (pushes, sweeps), "tall" or "pull"."""
    return "tall" if skill in TALL_SKILLS else "pull" if skill in PULL_SKILLS else "push"


def _line_waypoints(object_xy: NDArray[np.float64], direction: NDArray[np.float64], travel_m: float, table_z: float,
                    params: PushParams, palm_height_m: float | None = None, approach_m: float | None = None) -> NDArray[np.float64]:
    o = np.asarray(object_xy, dtype=float)[:2]
    z = table_z + (params.hand_height_m if palm_height_m is None else palm_height_m)
    start = o - direction * (params.approach_m if approach_m is None else approach_m)
    end = o + direction * travel_m
    return np.array([[*start, z + params.lift_m], [*start, z], [*end, z]])


def push_waypoints(object_xy: NDArray[np.float64], side: ArmSide, table_z: float, params: PushParams,
                   tall: bool = False) -> NDArray[np.float64]:
    """Hand positions (3, 3), m: above the pre-push point, the pre-push point, the end of ``side``'s push of the object at ``object_xy``.

    ``tall``: the low-contact push, the palm at :func:`behaviours.push.tall_palm_height` (pitched back, the fingers low).
    """
    d = push_direction(object_xy, side, params)
    return _line_waypoints(object_xy, d, hand_travel(object_xy, d, aimed_end(side, params), params), table_z, params,
                           tall_palm_height(params) if tall else None)


def sweep_waypoints(object_xy: NDArray[np.float64], table_z: float, params: PushParams, pull: bool = False) -> NDArray[np.float64]:
    """Hand positions (3, 3), m, of a sweep of the object at ``object_xy``: as :func:`push_waypoints`, straight towards the target.

    ``pull``: the pull, which starts only ``pull_approach_m`` beyond the object (a far object's far side), the palm pitched
    outwards by ``pull_pitch_deg`` and as low as the fingers let it (a rake).
    """
    d = sweep_direction(object_xy, params)
    return _line_waypoints(object_xy, d, hand_travel(object_xy, d, sweep_aim(object_xy, params), params), table_z, params,
                           tall_palm_height(params, params.pull_pitch_deg) if pull else None,
                           params.pull_approach_m if pull else None)


def pull_grid(side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Object positions (n, 2) the pull skill of ``side`` is coached at (``pull_positions_m`` on its side), m; (0, 2) if none."""
    cy, sign = params.target_point_m[1], -1.0 if side is ArmSide.RIGHT else 1.0
    return np.array([[x, cy + sign * lateral] for x, lateral in params.pull_positions_m], dtype=float).reshape(-1, 2)


def grid_positions(side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Object positions (n, 2) coached for ``side``'s push skill: the grid on the arm's side of the target point."""
    return push_grid(side, params)


def stale_reason(store: ExperienceStore, skill: str, world: World) -> str | None:
    """Why the stored ``skill`` was coached with other values than ``world``'s (a group, fields), or None if it was not.

    Compared: the coaching fields of the push params that shape the skill's family
    (:func:`behaviours.push.coaching_config`, :func:`skill_family`) and the coach, guiding, DMP and
    GP groups, as stored in the skill's manifest.
    """
    manifest = store.manifest(skill) or {}
    stored = (manifest.get("config") or {}).get("params") or {}
    for group in SHAPING_GROUPS:
        current = getattr(world.params, group)
        now = coaching_config(current, skill_family(skill)) if group == "push" else current.model_dump(mode="json")
        before = stored.get(group)
        if not isinstance(before, dict):
            return f"stored without its {group} params"
        before = json.loads(json.dumps(before))
        if group == "push":
            before = {k: v for k, v in before.items() if k in now or k not in type(current).model_fields}
        changed = sorted(k for k in set(now) | set(before) if now.get(k) != before.get(k))
        if changed:
            return f"coached with other {group} params ({', '.join(changed[:4])}{', ...' if len(changed) > 4 else ''})"
    return None


class WaypointPull:
    """The coach's wrench (6,): a PD pull along minimum-jerk segments through waypoints, holding the start orientation."""

    def __init__(self, start2base: NDArray[np.float64], waypoints: NDArray[np.float64], durations: list[float],
                 coach: CoachParams, yaw_rad: float = 0.0, rot_stiffness_nm_rad: float | None = None,
                 pitch_rad: float = 0.0) -> None:
        self._points = np.vstack([start2base[:3, 3], waypoints])
        self._r0 = start2base[:3, :3].copy()
        self._yaw = float(yaw_rad)  # turned about the vertical over the first segment
        self._pitch = float(pitch_rad)  # and pitched back about the yawed hand's y axis (across the push)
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
        if self._pitch:
            desired = pitch_about(desired, self._pitch * profile(s)[0]) @ desired
        moment = self._rot_k * rotation_error(desired, hand2base[:3, :3]) - p.rot_damping_nms_rad * twist[3:]
        return np.concatenate([force, moment])


def pitch_about(hand2base_rotation: NDArray[np.float64], angle_rad: float) -> NDArray[np.float64]:
    """Rotation (3, 3) about the hand's y axis (``hand2base_rotation`` (3, 3)'s column 1) by ``angle_rad``, signed so that the
    hand's z axis (down, along the fingers) swings towards the push (the hand's -x): the palm pitched back, the fingers ahead."""
    axis = hand2base_rotation[:, 1] / np.linalg.norm(hand2base_rotation[:, 1])
    z, push = hand2base_rotation[:, 2], -hand2base_rotation[:, 0]
    sign = 1.0 if float(np.cross(axis, z) @ push) >= 0 else -1.0
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    a = sign * angle_rad
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def palm_yaw(start2base: NDArray[np.float64], direction: NDArray[np.float64]) -> float:
    """Turn (rad, about the vertical) that squares the palm's pushing edge to a push along ``direction`` (2,): hand x along -direction."""
    x = start2base[:3, 0]
    current = np.arctan2(x[1], x[0])
    wanted = np.arctan2(-direction[1], -direction[0])
    return float((wanted - current + np.pi) % (2 * np.pi) - np.pi)


@dataclass
class PushDemonstrations:
    """The coached pushes: trajectories (n_i, 7) rad, queries (object x, y and the table height, m), asked and reached push ends (3,) m."""

    trajectories: list[NDArray[np.float64]] = field(default_factory=list)
    queries: list[list[float]] = field(default_factory=list)
    asked: list[NDArray[np.float64]] = field(default_factory=list)
    reached: list[NDArray[np.float64]] = field(default_factory=list)
    #: Asked and reached pre-push points (3,) m (where the hand has come down behind the object).
    asked_start: list[NDArray[np.float64]] = field(default_factory=list)
    reached_start: list[NDArray[np.float64]] = field(default_factory=list)


@dataclass
class PushCoachResult:
    summary: dict[str, Any]
    files: dict[str, Path]


#: How each kind of skill is demonstrated: (a sweep-like line straight towards the target point, the palm pitched back and low).
KINDS = {"push": (False, False), "sweep": (True, False), "tall": (False, True), "pull": (True, False)}


def skill_kind(skill: str) -> str:
    """"push", "sweep", "tall" or "pull": how :func:`coach_push` demonstrates ``skill``."""
    return "sweep" if skill in SWEEP_SKILLS else "tall" if skill in TALL_SKILLS else "pull" if skill in PULL_SKILLS else "push"


def skill_positions(skill: str, params: PushParams) -> NDArray[np.float64]:
    """The object positions (n, 2) ``skill`` is coached at, m."""
    side, kind = COACHED_SKILLS[skill], skill_kind(skill)
    return {"sweep": sweep_grid, "pull": pull_grid}.get(kind, push_grid)(side, params)


def _demonstrate_all(session: CoachingSession, objects: NDArray[np.float64], push: PushParams, kind: str,
                     progress: Callable[[int, int], None] | None) -> PushDemonstrations:
    """Coach a ``kind`` (:data:`KINDS`) of an object at each of ``objects`` (n, 2), m, from the home posture (the table is empty)."""
    side, coach, table_z = session.side, session.params.coach, session.world.table.height
    durations = [push.approach_s, push.descend_s, push.push_s]
    towards_target, tall = KINDS[kind]
    demos = PushDemonstrations()
    for index, object_xy in enumerate(objects):
        session.go_home(push.return_s, HOME_SETTLE_S)
        start_pose = session.hand_pose()
        if towards_target:
            waypoints, direction = sweep_waypoints(object_xy, table_z, push, kind == "pull"), sweep_direction(object_xy, push)
        else:
            waypoints, direction = push_waypoints(object_xy, side, table_z, push, tall), push_direction(object_xy, side, push)
        yaw = palm_yaw(start_pose, direction) if push.align_palm else 0.0
        # the low-contact push pitches the fingers ahead (towards the push); a pull pitches them outwards (behind the object)
        pitch = np.radians(push.tall_pitch_deg) if tall else -np.radians(push.pull_pitch_deg) if kind == "pull" else 0.0
        pull = WaypointPull(start_pose, waypoints, durations, coach, yaw, push.rot_stiffness_nm_rad, pitch)
        trajectory = session.demonstrate(pull, sum(durations) + push.hold_s)
        demos.trajectories.append(trajectory)
        demos.queries.append([object_xy[0], object_xy[1], table_z])
        demos.asked.append(waypoints[-1])
        demos.reached.append(session.rig.chain.position(trajectory[-1]))
        down = min(int(round((push.approach_s + push.descend_s) / session.dt_record)), len(trajectory) - 1)
        demos.asked_start.append(waypoints[1])
        demos.reached_start.append(session.rig.chain.position(trajectory[down]))
        if progress is not None:
            progress(index + 1, len(objects))
    return demos


def _feasible(demos: PushDemonstrations, tolerance_m: float, check_start: bool = False) -> tuple[PushDemonstrations, list[list[float]]]:
    """The demonstrations whose hand ended (``check_start``: and came down behind the object) within ``tolerance_m`` of where it
    was asked, and the object positions of the others."""
    kept, dropped = PushDemonstrations(), []
    for k, (trajectory, query, asked, reached) in enumerate(zip(demos.trajectories, demos.queries, demos.asked, demos.reached)):
        start_ok = not check_start or float(np.linalg.norm(demos.reached_start[k] - demos.asked_start[k])) <= tolerance_m
        if float(np.linalg.norm(reached - asked)) <= tolerance_m and start_ok:
            kept.trajectories.append(trajectory)
            kept.queries.append(query)
            kept.asked.append(asked)
            kept.reached.append(reached)
            kept.asked_start.append(demos.asked_start[k])
            kept.reached_start.append(demos.reached_start[k])
        else:
            dropped.append([round(float(query[0]), 3), round(float(query[1]), 3)])
    return kept, dropped


def _summarise(skill: str, session: CoachingSession, demos: PushDemonstrations, model: MPG, started: float,
               files: dict[str, Path], dropped: list[list[float]]) -> dict[str, Any]:
    """The coaching summary: how close each push ended to where it was asked to, the MPG's goal error, where it is stored."""
    chain = session.rig.chain
    reached = np.array(demos.reached)
    errors = np.linalg.norm(reached - np.array(demos.asked), axis=1)
    predicted = np.array([chain.position(model.goal(q[:2])) for q in demos.queries])
    return {
        "status": "SUCCESS",
        "skill": skill,
        "n_demonstrations": len(demos.trajectories),
        "dropped_positions": dropped,
        "push_end_error_mm_max": round(1e3 * float(errors.max()), 2),
        "mpg_goal_error_mm_mean": round(1e3 * float(np.linalg.norm(predicted - reached, axis=1).mean()), 3),
        "sim_s": round(session.sim.time_s, 3),
        "wall_s": round(time.perf_counter() - started, 2),
        "store": {k: str(v) for k, v in files.items()},
    }


#: Fewest demonstrations a sweep skill is stored with (a GP over fewer generalises nothing).
MIN_SWEEP_DEMONSTRATIONS = 2


def coach_push(
    skill: str,
    world_path: str | Path,
    store_root: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> PushCoachResult:
    """Coach a skill of :data:`COACHED_SKILLS` (``push_<side>``, ``sweep_<side>``, ``push_tall_<side>``, ``pull_<side>``) in the
    world of ``world_path``; store demonstrations and MPG.

    Raises
    ------
    ValueError
        For an unknown skill, a sweep or pull skill of a world with no positions for it, or one the
        arm could complete fewer than ``MIN_SWEEP_DEMONSTRATIONS`` sweeps (pulls) of.
    """
    if skill not in COACHED_SKILLS:
        raise ValueError(f"skill: unknown {skill!r}; expected one of {', '.join(sorted(COACHED_SKILLS))}")
    side, kind = COACHED_SKILLS[skill], skill_kind(skill)
    sweep = kind in ("sweep", "pull")
    world_path = Path(world_path)
    world = load_world(world_path)
    params = world.params
    positions = skill_positions(skill, params.push)
    if not len(positions):
        field_name = "pull_positions_m" if kind == "pull" else "sweep_positions_m"
        raise ValueError(f"{world_path}: params.push.{field_name} is empty: no {skill} to coach")
    store = ExperienceStore(store_root if store_root is not None else params.push.skill_store)
    started = time.perf_counter()
    empty = world.model_copy(update={"objects": ()})  # the coach shows the movement on an empty table
    with CoachingSession(world, world_path, side, params.coach.record_hz, scene=empty) as session:
        demos = _demonstrate_all(session, positions, params.push, kind, progress)
        dropped: list[list[float]] = []
        if sweep:  # a sweep (pull) the arm cannot complete is no skill of it; a pull must also get behind the object
            demos, dropped = _feasible(demos, params.push.sweep_tolerance_m, check_start=kind == "pull")
            if len(demos.trajectories) < MIN_SWEEP_DEMONSTRATIONS:
                raise ValueError(f"{skill}: the arm completed {len(demos.trajectories)} of {len(positions)} sweeps "
                                 f"(within sweep_tolerance_m); check params.push.sweep_positions_m")
        queries = np.array(demos.queries)
        model = fit_mpg(demos.trajectories, queries[:, :2], session.dt_record, params)
        demonstrations = Demonstrations(queries, np.array(demos.asked), np.array(demos.reached), demos.trajectories,
                                        session.dt_record, session.rig.names)
        config = coach_config(world, world_path, CONFIG_GROUPS, skill=skill, side=side.value,
                              query="object (x, y) on the table, base frame, m")
        files = store.save(skill, demonstrations, model, config)
        summary = _summarise(skill, session, demos, model, started, files, dropped)
    return PushCoachResult(summary, files)


def ensure_push_skills(world_path: str | Path, store_root: str | Path | None = None,
                       progress: Callable[[str], None] | None = None) -> dict[str, Path]:
    """Coach whichever push or sweep skill the store lacks or holds coached with other params (:func:`stale_reason`); the model file of each."""
    world = load_world(world_path)
    store = ExperienceStore(store_root if store_root is not None else world.params.push.skill_store)
    models = {}
    for skill in pushing_skills(world.params.push):
        reason = "is not coached yet" if not store.has(skill) else stale_reason(store, skill, world)
        if reason is not None:
            if progress is not None:
                progress(f"the skill {skill} {reason}: coaching it first (a minute or two)")
            coach_push(skill, world_path, store.root,
                       None if progress is None else lambda done, total, skill=skill: progress(f"  {skill}: {done}/{total} demonstrations"))
        models[skill] = store.folder(skill) / "mpg.npz"
    return models
