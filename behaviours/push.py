"""The learned push skill of each arm (seed §2.3): its tunables, the port the exploration pushes through, the MPG skill.

:class:`PushSkill` is what the exploration tree needs of a push; :class:`LearnedPush` is the coached
one (``xperience coach push_left|push_right``, :mod:`app.coaching.push`), read from the experience store.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from behaviours.ports import ArmSide, Robot
from skills.config import ParamGroup
from skills.control.computed_torque import ComputedTorqueController, ControlParams
from skills.motion.generalize import MPG
from skills.motion.path import SampledPath


class PushParams(ParamGroup):
    """The learned push skill of each arm (seed §2.3): coached pre-push posture and push, generalised by MPG.

    Pushes go towards a central target point in front of the robot and are long enough that the
    object passes it, so that its position swings about the point rather than converging to it. A
    push aims at the point ``end_beyond_target_m`` past the target on the far side (the *aimed end*):
    its direction turns from sideways towards that point by at most ``max_turn_deg`` (so the palm,
    squared to the push, still meets the object nearly face on), and it ends where the object's
    centre is on the line nearest the aimed end. An object that drifted towards the torso or away
    from the robot is so brought back to the target's row at every push, and lies where the other
    arm can push it next. Positions are in the base frame; the coaching grid lies on the arm's own
    side of the target. Objects outside the push grid but on the table are *swept*: pushed straight
    towards the target point by the sweep skill of the arm on their side (``sweep_left``,
    ``sweep_right``), coached at ``sweep_positions_m`` outside the push grid.
    """

    target_point_m: tuple[float, float] = Field(
        (0.56, 0.0), description="Central target point (x, y) on the table the pushes aim at, m (directly in front of the robot)."
    )
    at_target_m: float = Field(
        0.02, ge=0, description="An object this close to the target point sideways is at it: the arm alternates, m."
    )
    grid_x_m: tuple[float, ...] = Field(
        (0.44, 0.51, 0.58, 0.65), min_length=1, description="Coached object positions along x, m (the palm, turned to the "
        "push, reaches pre-push points from about 0.30 to 0.72 m)."
    )
    grid_lateral_m: tuple[float, ...] = Field(
        (0.0, 0.08, 0.16, 0.24), min_length=1,
        description="Coached object distances sideways from the target, on the arm's side, m."
    )
    hand_height_m: float = Field(
        0.075, gt=0, description="Height of the palm's outer face above the table top while pushing, m (the fingers hang 6 cm "
        "below it: the lowest the hand goes without touching the table, so the pushing edge is as low as it can be)."
    )
    approach_m: float = Field(0.13, gt=0, description="The push starts this far behind the object's centre, m.")
    lift_m: float = Field(0.1, ge=0, description="The hand comes in this much higher than the push, then descends, m.")
    max_turn_deg: float = Field(
        25.0, ge=0, le=60, description="A push turns from sideways towards the aimed end by at most this much, deg (the palm "
        "is squared to the push; a box face on to the robot then meets it at most this obliquely and turns by about as much, "
        "within the accumulation's rotation search)."
    )
    end_beyond_target_m: float = Field(
        0.04, description="The aimed end of a push: this far past the target point sideways, on the side away from the arm, m."
    )
    object_ahead_m: float = Field(
        0.105, gt=0, description="At the end of a push the object's centre is this far ahead of the palm's centre along the "
        "push: the palm plate's half-width (4.5 cm) and a nominal half-depth of the object (6 cm); the hand stops this short "
        "of the aimed end, m."
    )
    finger_setback_m: float = Field(
        0.035, ge=0, description="An object lower than the palm's face passes under the plate and is pushed by the fingers, "
        "whose front lies this far behind the plate's edge: it ends this much shorter, m."
    )
    end_slip_m: float = Field(
        0.0, description="Measured mean slide of the object beyond the palm's end position along the push (positive: it "
        "coasts on), added to the predicted end, m."
    )
    approach_s: float = Field(1.5, gt=0, description="Time from the start posture to above the pre-push point, s.")
    descend_s: float = Field(0.8, gt=0, description="Time to descend to the pre-push posture, s.")
    push_s: float = Field(2.0, gt=0, description="Time of the push itself, s.")
    hold_s: float = Field(0.3, ge=0, description="The coach holds the hand at the end of the push, s.")
    return_s: float = Field(1.5, gt=0, description="Time the arm takes back to its start posture after a push, s.")
    reach_margin_m: float = Field(
        0.04, ge=0, description="Objects farther than this outside the coached grid are out of reach of the skill, m."
    )
    centre_tolerance_m: float = Field(
        0.05, ge=0, description="An object whose estimated centre lies this much nearer the target point is reached by a "
        "push skill when that point is (the centre is guessed from the features of its camera-facing surface, a few cm "
        "off); the skill's query is then held inside its coached range plus reach_margin_m, m (ours)."
    )
    surface_to_centre_m: float = Field(
        0.03, ge=0, description="The object's stereo features lie on its camera-facing surface: its centre, the skill's query, "
        "is taken this far behind them along the horizontal line of sight, m (ours)."
    )
    align_palm: bool = Field(
        True, description="During the approach the coach turns the palm about the vertical so that its pushing edge is square "
        "to the push (at home it is 26 degrees off, and an oblique edge shoves the object away from the robot at every push)."
    )
    rot_stiffness_nm_rad: float = Field(
        30.0, ge=0, description="Coach's torque per radian of palm orientation error during a push demonstration, N m/rad."
    )
    skill_store: str = Field(
        "recordings/experience", description="Experience store the coached push skills (push_left, push_right) are read from."
    )
    settle_s: float = Field(
        0.2, ge=0, description="A push counts as done this long after its reference (push and return) ends: the arm settles, s."
    )
    tall_from_m: float = Field(
        0.16, gt=0, description="An object whose top is higher than this above the table is pushed tall_time_scale times "
        "slower, m."
    )
    tall_time_scale: float = Field(
        1.0, ge=1, description="A push of a tall object (tall_from_m) is rolled out this many times slower (DMP time "
        "scaling: the same path at 1/scale the speed and 1/scale^2 the acceleration), dimensionless. 1 (off): measured, "
        "a 2x slower push tipped the same tall cylinders (r 3-3.5 cm, h 20-22 cm) as the coached speed, since they tip "
        "quasi-statically: above the palm plate (7.5-9.5 cm) the wrist (link 7, r 5.2 cm) and link 6 (up to 8.6 cm) "
        "lead the plate's edge (4.5 cm) and meet a tall object at 10-25 cm, where mu h > r."
    )
    sweep_positions_m: tuple[tuple[float, float], ...] = Field(
        ((0.36, 0.0), (0.36, 0.08), (0.44, 0.36), (0.52, 0.36), (0.6, 0.36), (0.68, 0.36), (0.72, 0.26)),
        description="Object positions (x, sideways distance from the target on the arm's side) the sweep skill of each arm "
        "is coached at, m: outside the push grid's reach (too close to the torso, too far sideways, far and sideways) but "
        "where the palm, turned to face the target point, still reaches (IK with the palm down); farther from the robot "
        "than about 0.72 m the palm cannot get behind an object. Empty: no sweep skills."
    )
    sweep_end_m: float = Field(
        0.0, description="A sweep aims the object's centre this far short of the target point along the sweep (0: at it), m."
    )
    sweep_tolerance_m: float = Field(
        0.03, gt=0, description="A sweep demonstration whose hand ends farther than this from where the coach asked (out of "
        "the arm's reach, or blocked by the table or the torso) is dropped from the sweep skill, m."
    )
    sweep_reach_m: float = Field(
        0.08, gt=0, description="An object this close to a coached sweep position can be swept by that arm, m (the "
        "positions lie up to 8 cm apart and up to 8 cm outside the push grid's reach)."
    )
    tall_push: bool = Field(
        True, description="Objects whose top is higher than tall_from_m are pushed by the low-contact skill of the arm "
        "(push_tall_left, push_tall_right: the palm pitched back, the fingers leading low, opened into a fork), when the "
        "store holds it; off (or not coached): the ordinary push skill, as before."
    )
    tall_pitch_deg: float = Field(
        45.0, ge=0, le=75, description="The low-contact push pitches the palm back by this much about the horizontal axis "
        "across the push: the finger tips swing ahead of the palm plate's edge and the wrist (link 7) and link 6 swing back, "
        "so a tall object is met only by the fingers, a few cm above the table, deg (ours)."
    )
    tall_clearance_m: float = Field(
        0.012, gt=0, description="Height above the table top of the lowest corner of the pitched fingers during the "
        "low-contact push, m (the palm's height follows from the pitch and the finger geometry)."
    )
    tall_opening_m: float = Field(
        0.04, ge=0, le=0.08, description="Gripper opening during the low-contact push, m: the two fingers fork a "
        "cylinder (the gap between them narrower than its diameter), which the fork keeps on the push line."
    )
    push_opening_m: float = Field(
        0.08, ge=0, le=0.08, description="Gripper opening of the ordinary pushes, m: the arms start fully open (8 cm) and "
        "a low-contact push opens them back to this when it is done."
    )
    finger_length_m: float = Field(
        0.06, gt=0, description="How far the fingers hang below the palm's outer face, m (the shipped hand: 6 cm)."
    )
    finger_half_depth_m: float = Field(
        0.01, ge=0, description="Half the fingers' depth along the push, m (the shipped hand: 2 cm deep fingers)."
    )
    pull_positions_m: tuple[tuple[float, float], ...] = Field(
        (),
        description="Object positions (x, sideways distance from the target on the arm's side) the pull skill of each arm "
        "(pull_left, pull_right) is coached at, m: beyond the sweeps, far from the robot (x 0.74-0.80 m) and far sideways "
        "(0.32-0.40 m); the hand comes in above the object, descends pull_approach_m beyond it and pulls it straight "
        "towards the target point. A pull the arm cannot complete (the pre-pull point or the end farther than "
        "sweep_tolerance_m from where the coach asked) is dropped: measured, the pitched palm gets to x 0.81 m in front of "
        "the robot and 0.84 m on the arm's own side. Empty (the default): no pull skills (the sweeps alone bring back). Opt in "
        "with e.g. [[0.74, 0.04], [0.78, 0.14], [0.8, 0.24], [0.76, 0.32], [0.5, 0.4], [0.62, 0.4]]: measured on bench explore "
        "(seed 1313000) those pulls moved none of 5 far objects into reach in 10 attempts, and by offering a bring-back "
        "they made far hypotheses eligible targets ahead of a reachable one (worlds 11, 13 failed; 11 passes without)."
    )
    pull_approach_m: float = Field(
        0.07, gt=0, description="A pull starts with the palm's centre this far beyond the object's centre on its far side, m "
        "(shorter than approach_m, so that the arm reaches behind a far object: pitched outwards by pull_pitch_deg, the "
        "plate's edge towards the robot comes down to about 3 cm above the table, 3.8 cm nearer than the palm's centre, "
        "and rakes the object from behind)."
    )
    pull_pitch_deg: float = Field(
        45.0, ge=0, le=75, description="A pull pitches the palm about the horizontal axis across the pull so that the "
        "fingers swing outwards, away from the robot (a rake), deg; the palm's height follows as in the low-contact push."
    )
    contact_offset_m: float = Field(
        0.06, ge=0, description="A push whose query the skill holds inside its coached range (an object beyond it, "
        "reached by its nudged centre) must still pass this close, across the push, to the object's estimated centre or to "
        "the median of its features (a point on its surface), else the push would go beside the object and the arm does "
        "not count as reaching it, m: the palm's half-width (4.5 cm) and half the radius of the slimmest objects (3 cm), "
        "under the palm (ours). Measured on the bench, 3 cm turned away far objects (a book, a bottle) that a held push "
        "still met."
    )

# ------------------------------------------------------------------------------------ geometry
# Shared by the coach (app.coaching.push), which demonstrates these pushes, and LearnedPush, which predicts their ends.

#: The x axis of the base frame: away from the robot (a push turned "towards +x" pushes away from the torso).
_AWAY = np.array([1.0, 0.0])


def sideways(side: ArmSide) -> NDArray[np.float64]:
    """Unit planar direction (2,) across the robot away from the pushing arm: +y for the right arm, -y for the left."""
    return np.array([0.0, 1.0 if side is ArmSide.RIGHT else -1.0])


def lateral_sign(side: ArmSide) -> float:
    """The sign of y on ``side``'s own side of the target point: -1 for the right arm, +1 for the left."""
    return -1.0 if side is ArmSide.RIGHT else 1.0


def aimed_end(side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Where (2,) a push by ``side`` aims the object's centre: ``end_beyond_target_m`` past the target point, away from the arm, m."""
    return np.asarray(params.target_point_m, dtype=float) + sideways(side) * params.end_beyond_target_m


def push_turn(object_xy: NDArray[np.float64], side: ArmSide, params: PushParams) -> float:
    """Angle (rad) the push of an object at ``object_xy`` (2,) turns from sideways towards +x (away from the robot).

    Towards the aimed end, bounded to +-``max_turn_deg``; an object already past the aimed end
    sideways gets the bound on the side of the aimed end's x.
    """
    to_aim = aimed_end(side, params) - np.asarray(object_xy, dtype=float)[:2]
    bound = np.radians(params.max_turn_deg)
    return float(np.clip(np.arctan2(to_aim[0], float(to_aim @ sideways(side))), -bound, bound))


def push_direction(object_xy: NDArray[np.float64], side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Unit planar direction (2,) of ``side``'s push of the object at ``object_xy`` (2,), m: sideways turned by :func:`push_turn`.

    Mostly sideways across the robot, away from the pushing arm: the palm, squared to the push,
    meets a box that faces the robot nearly face on (a turned object loses its SIFT matches); the
    turn towards the aimed end brings an object that drifted in x back to the target's row.
    """
    turn = push_turn(object_xy, side, params)
    return np.cos(turn) * sideways(side) + np.sin(turn) * _AWAY


def hand_travel(object_xy: NDArray[np.float64], direction: NDArray[np.float64], aim: NDArray[np.float64], params: PushParams) -> float:
    """How far (m) the palm's centre ends past the object's start along ``direction`` (2,) for the object to reach ``aim`` (2,).

    The object ends ``object_ahead_m`` ahead of the palm, on the push line nearest ``aim``; never
    less than 0 (the palm goes at least to where the object's centre was: an object past the aim is
    still pushed forward, never pulled back).
    """
    along = float((np.asarray(aim, dtype=float) - np.asarray(object_xy, dtype=float)[:2]) @ direction)
    return max(along - params.object_ahead_m, 0.0)


def object_end(object_xy: NDArray[np.float64], direction: NDArray[np.float64], travel_m: float, params: PushParams,
               height_m: float | None = None) -> NDArray[np.float64]:
    """Where (2,) the object's centre ends when the palm ends ``travel_m`` past its start along ``direction`` (2,), m.

    ``object_ahead_m`` ahead of the palm (less ``finger_setback_m`` for an object lower than the
    palm's face, which the fingers push), plus ``end_slip_m``; an object the palm never reaches stays.
    """
    ahead = params.object_ahead_m
    if height_m is not None and height_m < params.hand_height_m:
        ahead -= params.finger_setback_m
    return np.asarray(object_xy, dtype=float)[:2] + direction * max(travel_m + ahead + params.end_slip_m, 0.0)


def push_end(object_xy: NDArray[np.float64], side: ArmSide, params: PushParams, height_m: float | None = None) -> NDArray[np.float64]:
    """Where (2,) ``side``'s push leaves the object from ``object_xy`` (2,), m (:func:`push_direction`, :func:`hand_travel`)."""
    direction = push_direction(object_xy, side, params)
    return object_end(object_xy, direction, hand_travel(object_xy, direction, aimed_end(side, params), params), params, height_m)


def sweep_aim(object_xy: NDArray[np.float64], params: PushParams) -> NDArray[np.float64]:
    """Where (2,) a sweep of the object at ``object_xy`` (2,) aims it: ``sweep_end_m`` short of the target point on the way, m."""
    target = np.asarray(params.target_point_m, dtype=float)
    return target - sweep_direction(object_xy, params) * params.sweep_end_m


def sweep_direction(object_xy: NDArray[np.float64], params: PushParams) -> NDArray[np.float64]:
    """Unit planar direction (2,) of a sweep: straight from the object at ``object_xy`` (2,) towards the target point (+x at it)."""
    to_target = np.asarray(params.target_point_m, dtype=float) - np.asarray(object_xy, dtype=float)[:2]
    distance = float(np.linalg.norm(to_target))
    return to_target / distance if distance > 0 else _AWAY.copy()


def sweep_end(object_xy: NDArray[np.float64], params: PushParams, height_m: float | None = None) -> NDArray[np.float64]:
    """Where (2,) a sweep leaves the object from ``object_xy`` (2,), m."""
    direction = sweep_direction(object_xy, params)
    return object_end(object_xy, direction, hand_travel(object_xy, direction, sweep_aim(object_xy, params), params), params, height_m)


def push_grid(side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Object positions (n, 2) the push skill of ``side`` is coached at: ``grid_x_m`` x ``grid_lateral_m`` on its side, m."""
    cy, sign = params.target_point_m[1], lateral_sign(side)
    return np.array([[x, cy + sign * lateral] for x in params.grid_x_m for lateral in params.grid_lateral_m])


def sweep_grid(side: ArmSide, params: PushParams) -> NDArray[np.float64]:
    """Object positions (n, 2) the sweep skill of ``side`` is coached at (``sweep_positions_m`` on its side), m; (0, 2) if none."""
    cy, sign = params.target_point_m[1], lateral_sign(side)
    return np.array([[x, cy + sign * lateral] for x, lateral in params.sweep_positions_m], dtype=float).reshape(-1, 2)


def tall_time_scale(height_m: float | None, params: PushParams) -> float:
    """DMP time scale (>= 1) of a push of an object whose top is ``height_m`` above the table: slower for tall ones."""
    return params.tall_time_scale if height_m is not None and height_m > params.tall_from_m else 1.0


def sweep_skill_name(side: ArmSide) -> str:
    return f"sweep_{side.value}"


def push_skill_name(side: ArmSide) -> str:
    return f"push_{side.value}"


def tall_skill_name(side: ArmSide) -> str:
    return f"push_tall_{side.value}"


def pull_skill_name(side: ArmSide) -> str:
    return f"pull_{side.value}"


#: PushParams fields that only the run uses (not the coach): a change of one does not re-coach the skills.
RUN_TIME_FIELDS = frozenset({"at_target_m", "reach_margin_m", "centre_tolerance_m", "surface_to_centre_m", "skill_store", "settle_s",
                             "finger_setback_m", "end_slip_m", "tall_from_m", "tall_time_scale", "sweep_reach_m", "tall_push",
                             "tall_opening_m", "push_opening_m", "contact_offset_m"})
#: PushParams fields that shape only the low-contact push skills (push_tall_<side>).
TALL_FIELDS = frozenset({"tall_pitch_deg", "tall_clearance_m", "finger_length_m", "finger_half_depth_m"})
#: PushParams fields that shape only the pull skills (pull_<side>).
PULL_FIELDS = frozenset({"pull_positions_m", "pull_approach_m", "pull_pitch_deg"})
#: The skill families of :func:`coaching_config`: which of the family-own fields shape each.
FAMILY_FIELDS = {"push": frozenset(), "tall": TALL_FIELDS, "pull": PULL_FIELDS}


def coaching_config(params: PushParams, family: str = "push") -> dict[str, object]:
    """The fields of ``params`` that shape the coached demonstrations of a skill ``family`` (JSON-ready): a change re-coaches them.

    ``family`` is "push" (push and sweep skills), "tall" (the low-contact pushes) or "pull": the fields
    of the other families are left out, so that a new or changed field of one family never makes the
    skills of another stale.
    """
    others = (TALL_FIELDS | PULL_FIELDS) - FAMILY_FIELDS[family]
    return {k: v for k, v in params.model_dump(mode="json").items() if k not in RUN_TIME_FIELDS and k not in others}


def tall_palm_height(params: PushParams, pitch_deg: float | None = None) -> float:
    """Height (m) of the palm's outer face above the table in the low-contact push: the pitched fingers' lowest corner at ``tall_clearance_m``.

    The palm pitched back by ``tall_pitch_deg`` (theta) lowers a finger's rear bottom corner to
    ``finger_length_m cos(theta) + finger_half_depth_m sin(theta)`` below the palm's face.
    """
    theta = np.radians(params.tall_pitch_deg if pitch_deg is None else pitch_deg)
    return params.tall_clearance_m + params.finger_length_m * np.cos(theta) + params.finger_half_depth_m * np.sin(theta)


def uses_tall_push(height_m: float | None, params: PushParams) -> bool:
    """Whether an object whose top is ``height_m`` above the table gets the low-contact push (``tall_push`` and taller than ``tall_from_m``)."""
    return params.tall_push and height_m is not None and height_m > params.tall_from_m


def held_query(object_xy: NDArray[np.float64], queries: NDArray[np.float64], margin_m: float) -> NDArray[np.float64]:
    """The query (2,) a skill coached at ``queries`` (n, 2) is given for an object at ``object_xy``: clipped to their range plus ``margin_m``."""
    return np.clip(np.asarray(object_xy, dtype=float)[:2], queries.min(axis=0) - margin_m, queries.max(axis=0) + margin_m)


def contact_offset(object_xy: NDArray[np.float64], query_xy: NDArray[np.float64], direction: NDArray[np.float64]) -> float:
    """How far (m, >= 0) across ``direction`` (2,) the push line of the held query ``query_xy`` (2,) passes the object's centre ``object_xy`` (2,)."""
    d = np.asarray(direction, dtype=float)
    offset = np.asarray(object_xy, dtype=float)[:2] - np.asarray(query_xy, dtype=float)[:2]
    return float(abs(offset[0] * d[1] - offset[1] * d[0]))


class PushSkill(Protocol):
    """What the exploration needs to push.

    ``object_xy`` is the object's centre (x, y) in the base frame, m; ``height_m`` its top's height
    above the table, m (the tree measures it from the hypothesis' features; None when unknown).
    """

    def reachable(self, side: ArmSide, object_xy: NDArray[np.float64]) -> bool:
        """Whether ``side``'s push skill was coached for an object there."""
        ...

    def predicted_end(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> NDArray[np.float64]:
        """Where (x, y) the object's centre is expected after ``side`` pushes it from ``object_xy`` (2,), m."""
        ...

    def start(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> None:
        """Start pushing the object at ``object_xy`` with ``side``; the arm comes back to its posture after."""
        ...

    def bring_back_side(self, object_xy: NDArray[np.float64]) -> ArmSide | None:
        """The arm whose recovery skill brings an object at ``object_xy`` (out of the push skills' reach) back; None: none can."""
        ...

    def start_bring_back(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> None:
        """Start bringing the object at ``object_xy`` back into reach with ``side``; polled by :meth:`done` as a push."""
        ...

    def done(self) -> bool:
        """The push (or the bringing back) and the return are over."""
        ...


def push_meets(skill: PushSkill, side: ArmSide, object_xy: NDArray[np.float64], *surface: NDArray[np.float64]) -> bool:
    """Whether ``side``'s push of an object centred at ``object_xy`` (2,) (``surface``: points (2,) on it) still meets it
    (:meth:`LearnedPush.meets`). A skill without a ``meets`` method (a scripted stand-in) always meets it."""
    meets = getattr(skill, "meets", None)
    return True if meets is None else bool(meets(side, object_xy, *surface))


class LearnedPush:
    """:class:`PushSkill` from the coached MPG models (``push_left``, ``push_right``; ``sweep_left``, ``sweep_right``).

    A push queries the arm's model with the object's (x, y), rolls the generalised DMP out from the
    arm's current posture (slower for a tall object: :func:`tall_time_scale`) and tracks it with
    computed torque; then the arm returns to that posture. An object taller than ``tall_from_m`` is
    pushed by the arm's low-contact skill (``push_tall_<side>``: the palm pitched back, the fingers
    opened to ``tall_opening_m`` and leading a few cm above the table) when the store holds it. A
    bring-back does the same with the arm's sweep or pull model (``pull_<side>``, far from the
    robot or far sideways), whichever was coached nearest the object. The ends are predicted from
    the geometry the coach demonstrated (:func:`push_end`, :func:`sweep_end`). ``notes`` says which
    optional skills the store lacks (the run logs it: those objects get the old behaviour).
    """

    def __init__(self, robot: Robot, models: dict[ArmSide, MPG], push: PushParams, control: ControlParams,
                 sweeps: dict[ArmSide, MPG] | None = None, talls: dict[ArmSide, MPG] | None = None,
                 pulls: dict[ArmSide, MPG] | None = None, notes: list[str] | None = None) -> None:
        self.robot, self.models, self.push, self.control = robot, models, push, control
        self.sweeps, self.talls, self.pulls = dict(sweeps or {}), dict(talls or {}), dict(pulls or {})
        self.notes = list(notes or [])
        self.last_kind = ""
        self._controller: ComputedTorqueController | None = None
        self._path: SampledPath | None = None
        self._opened: ArmSide | None = None

    @classmethod
    def from_store(cls, robot: Robot, push: PushParams, control: ControlParams) -> LearnedPush:
        """Read ``<skill_store>/push_<side>/mpg.npz`` (FileNotFoundError naming the coach command otherwise) and the optional
        sweep, low-contact push and pull skills there are (each one missing is named in ``notes``)."""
        models, optional, notes = {}, {"sweep": {}, "tall": {}, "pull": {}}, []
        wanted = {"sweep": (sweep_skill_name, bool(push.sweep_positions_m), "that arm sweeps nothing back"),
                  "tall": (tall_skill_name, push.tall_push, "tall objects get its ordinary push"),
                  "pull": (pull_skill_name, bool(push.pull_positions_m), "that arm pulls nothing back from far")}
        for side in (ArmSide.LEFT, ArmSide.RIGHT):
            path = Path(push.skill_store) / push_skill_name(side) / "mpg.npz"
            if not path.exists():
                raise FileNotFoundError(f"push skill push_{side.value} not coached ({path}): run `xperience coach push_{side.value}` (`xperience run` on the world coaches both first)")
            models[side] = MPG.load(path)
            for family, (name, enabled, without) in wanted.items():
                folder = Path(push.skill_store) / name(side) / "mpg.npz"
                if enabled and folder.exists():
                    optional[family][side] = MPG.load(folder)
                elif enabled:  # an older store: the run goes on as before, saying so
                    notes.append(f"skill {name(side)} not coached ({folder}): {without}; `xperience coach {name(side)}` adds it")
        return cls(robot, models, push, control, optional["sweep"], optional["tall"], optional["pull"], notes)

    def reachable(self, side: ArmSide, object_xy: NDArray[np.float64]) -> bool:
        model = self.models[side]
        queries = model.database.queries
        margin = self.push.reach_margin_m
        xy = np.asarray(object_xy, dtype=float)[:2]
        return bool(np.all(xy >= queries.min(axis=0) - margin) and np.all(xy <= queries.max(axis=0) + margin))

    def meets(self, side: ArmSide, object_xy: NDArray[np.float64], *surface: NDArray[np.float64]) -> bool:
        """Whether ``side``'s push of the object centred at ``object_xy`` (2,) passes within ``contact_offset_m`` of it, or of
        one of the points ``surface`` (each (2,), on the object), across the push.

        The skill holds its query inside the coached range (:func:`held_query`): for an object beyond
        it the palm pushes along the held query's line, which may pass beside the object.
        """
        query = held_query(object_xy, self.models[side].database.queries, self.push.reach_margin_m)
        direction = push_direction(query, side, self.push)
        return min(contact_offset(p, query, direction) for p in (object_xy, *surface)) <= self.push.contact_offset_m

    def predicted_end(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> NDArray[np.float64]:
        return push_end(object_xy, side, self.push, height_m)

    def _bring_backs(self, side: ArmSide) -> list[tuple[str, MPG]]:
        """``side``'s bring-back models (kind, model): its sweep and its pull, those coached."""
        return [(kind, models[side]) for kind, models in (("sweep", self.sweeps), ("pull", self.pulls)) if side in models]

    def _nearest_bring_back(self, side: ArmSide, xy: NDArray[np.float64]) -> tuple[float, str, MPG | None]:
        """The distance (m) from ``xy`` (2,) to the nearest position a bring-back of ``side`` was coached at, its kind and model."""
        best: tuple[float, str, MPG | None] = (np.inf, "", None)
        for kind, model in self._bring_backs(side):
            nearest = float(np.min(np.linalg.norm(model.database.queries - xy, axis=1)))
            if nearest < best[0]:
                best = (nearest, kind, model)
        return best

    def bring_back_side(self, object_xy: NDArray[np.float64]) -> ArmSide | None:
        """The arm with a coached sweep or pull position nearest ``object_xy`` within ``sweep_reach_m`` (on a tie the arm on the
        object's side of the target point: its own bring-backs, not the other's extrapolated); None if none is."""
        xy = np.asarray(object_xy, dtype=float)[:2]
        own = ArmSide.LEFT if xy[1] > self.push.target_point_m[1] else ArmSide.RIGHT
        best, best_m = None, np.inf
        for side in (own, ArmSide.RIGHT if own is ArmSide.LEFT else ArmSide.LEFT):
            nearest = self._nearest_bring_back(side, xy)[0]
            if nearest <= self.push.sweep_reach_m and nearest < best_m:
                best, best_m = side, nearest
        return best

    def bring_back_end(self, object_xy: NDArray[np.float64], height_m: float | None = None) -> NDArray[np.float64]:
        """Where (2,) a bring-back leaves the object from ``object_xy``, m (:func:`sweep_end`: a pull aims as a sweep does)."""
        return sweep_end(object_xy, self.push, height_m)

    def start_bring_back(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> None:
        _, kind, model = self._nearest_bring_back(side, np.asarray(object_xy, dtype=float)[:2])
        if model is None:
            raise RuntimeError(f"no sweep or pull skill of the {side.value} arm is coached: bring_back_side() names the arm that has one")
        self.last_kind = kind
        self._track(side, model, object_xy, height_m)

    def start(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> None:
        tall = uses_tall_push(height_m, self.push) and side in self.talls
        self.last_kind = "low-contact push" if tall else "push"
        if tall:  # the fingers fork the object; closed again when the push is done
            self.robot.arms[side].set_gripper(self.push.tall_opening_m)
            self._opened = side
        self._track(side, self.talls[side] if tall else self.models[side], object_xy, height_m)

    def _track(self, side: ArmSide, model: MPG, object_xy: NDArray[np.float64], height_m: float | None) -> None:
        """Roll ``model``'s DMP for ``object_xy`` out from the arm's posture (time-scaled by the height) and track it, then return."""
        arm = self.robot.arms[side]
        q0 = arm.joint_state().position.copy()
        # an object just outside the coached range is pushed from its edge: no extrapolation
        query = held_query(object_xy, model.database.queries, self.push.reach_margin_m)
        generalized = model.query(query, y0=q0)
        dt = 1.0 / self.control.control_hz
        tau = generalized.dmp.tau * tall_time_scale(height_m, self.push)
        _, y, yd, ydd = generalized.dmp.rollout(dt, tau=tau)
        self._path = SampledPath(y, yd, ydd, dt, q0, self.push.return_s)
        self._controller = ComputedTorqueController(arm.dynamics, self._path, self.control)
        arm.set_controller(self._controller)

    def done(self) -> bool:
        finished = self._controller is None or self._controller.elapsed_s >= self._path.total_s + self.push.settle_s
        if finished and self._opened is not None:
            self.robot.arms[self._opened].set_gripper(self.push.push_opening_m)
            self._opened = None
        return finished
