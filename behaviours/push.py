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
    object passes it, so that its position oscillates around the point rather than converging to it.
    Positions are in the base frame; the coaching grid lies on the arm's own side of the target.
    """

    target_point_m: tuple[float, float] = Field(
        (0.56, 0.0), description="Central target point (x, y) on the table the pushes aim at, m (directly in front of the robot)."
    )
    at_target_m: float = Field(
        0.02, ge=0, description="An object this close to the target point sideways is at it: the arm alternates, m."
    )
    grid_x_m: tuple[float, ...] = Field((0.5, 0.58, 0.66), min_length=1, description="Coached object positions along x, m.")
    grid_lateral_m: tuple[float, ...] = Field(
        (0.0, 0.08, 0.16), min_length=1, description="Coached object distances sideways from the target, on the arm's side, m."
    )
    hand_height_m: float = Field(0.075, gt=0, description="Height of the palm's outer face above the table top while pushing, m.")
    approach_m: float = Field(0.13, gt=0, description="The push starts this far behind the object's centre, m.")
    lift_m: float = Field(0.1, ge=0, description="The hand comes in this much higher than the push, then descends, m.")
    beyond_target_m: float = Field(
        -0.075, description="The hand stops this far past the target point along the push (but not short of the object's "
        "centre); the object, about 11 cm ahead of the palm's centre at the end, ends some 4 cm beyond the target point, m."
    )
    approach_s: float = Field(1.5, gt=0, description="Time from the start posture to above the pre-push point, s.")
    descend_s: float = Field(0.8, gt=0, description="Time to descend to the pre-push posture, s.")
    push_s: float = Field(2.0, gt=0, description="Time of the push itself, s.")
    hold_s: float = Field(0.3, ge=0, description="The coach holds the hand at the end of the push, s.")
    return_s: float = Field(1.5, gt=0, description="Time the arm takes back to its start posture after a push, s.")
    reach_margin_m: float = Field(
        0.04, ge=0, description="Objects farther than this outside the coached grid are out of reach of the skill, m."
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
    end_beyond_target_m: float = Field(
        0.04, description="Where a push leaves the object: this far past the target point along the push (see beyond_target_m), m."
    )


class PushSkill(Protocol):
    """What the exploration needs to push.

    ``object_xy`` is the object's centre (x, y) in the base frame, m; ``height_m`` its top's height
    above the table, m (the tree measures it from the hypothesis' features; None when unknown).
    """

    def reachable(self, side: ArmSide, object_xy: NDArray[np.float64]) -> bool:
        """Whether ``side``'s push skill was coached for an object there."""
        ...

    def predicted_end(self, side: ArmSide, object_xy: NDArray[np.float64]) -> NDArray[np.float64]:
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


class LearnedPush:
    """:class:`PushSkill` from the coached MPG models (``push_left``, ``push_right``), one per arm.

    A push queries the arm's model with the object's (x, y), rolls the generalised DMP out from the
    arm's current posture and tracks it with computed torque; then the arm returns to that posture.
    """

    def __init__(self, robot: Robot, models: dict[ArmSide, MPG], push: PushParams, control: ControlParams) -> None:
        self.robot, self.models, self.push, self.control = robot, models, push, control
        self._controller: ComputedTorqueController | None = None
        self._path: SampledPath | None = None

    @classmethod
    def from_store(cls, robot: Robot, push: PushParams, control: ControlParams) -> LearnedPush:
        """Read ``<skill_store>/push_<side>/mpg.npz``; FileNotFoundError naming the coach command otherwise."""
        models = {}
        for side in (ArmSide.LEFT, ArmSide.RIGHT):
            path = Path(push.skill_store) / f"push_{side.value}" / "mpg.npz"
            if not path.exists():
                raise FileNotFoundError(f"push skill push_{side.value} not coached ({path}): run `xperience coach push_{side.value}` (`xperience run` on the world coaches both first)")
            models[side] = MPG.load(path)
        return cls(robot, models, push, control)

    def reachable(self, side: ArmSide, object_xy: NDArray[np.float64]) -> bool:
        model = self.models[side]
        queries = model.database.queries
        margin = self.push.reach_margin_m
        xy = np.asarray(object_xy, dtype=float)[:2]
        return bool(np.all(xy >= queries.min(axis=0) - margin) and np.all(xy <= queries.max(axis=0) + margin))

    def predicted_end(self, side: ArmSide, object_xy: NDArray[np.float64]) -> NDArray[np.float64]:
        xy = np.asarray(object_xy, dtype=float)[:2]
        sideways = 1.0 if side is ArmSide.RIGHT else -1.0  # the right arm pushes towards +y (app.coaching.push.push_direction)
        return np.array([xy[0], self.push.target_point_m[1] + sideways * self.push.end_beyond_target_m])

    def bring_back_side(self, object_xy: NDArray[np.float64]) -> ArmSide | None:
        return None  # no recovery skill is coached yet

    def start_bring_back(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> None:
        raise RuntimeError("no recovery skill is coached: bring_back_side() is None for every position")

    def start(self, side: ArmSide, object_xy: NDArray[np.float64], height_m: float | None = None) -> None:
        arm = self.robot.arms[side]
        q0 = arm.joint_state().position.copy()
        generalized = self.models[side].query(np.asarray(object_xy, dtype=float)[:2], y0=q0)
        dt = 1.0 / self.control.control_hz
        _, y, yd, ydd = generalized.dmp.rollout(dt)
        self._path = SampledPath(y, yd, ydd, dt, q0, self.push.return_s)
        self._controller = ComputedTorqueController(arm.dynamics, self._path, self.control)
        arm.set_controller(self._controller)

    def done(self) -> bool:
        return self._controller is None or self._controller.elapsed_s >= self._path.total_s + self.push.settle_s
