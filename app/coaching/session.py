"""What every coach shares: the arm it guides, the PD pull of the hand, and recorded stepping.

The coach's pull is a wrench on the hand (a PD law along a minimum-jerk path, holding the start
orientation) that enters the guiding law ``tau = h + J^T f`` of seed Eq. (2.1) as the measured hand
wrench ``f``; :class:`RecordedStepper` advances a coaching simulation and logs the robot at the
recording's tick rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from app.params import CoachParams
from app.sim.urdf_model import arm_joint_names
from behaviours.ports import ArmSide
from skills.control.guiding import rotation_error
from skills.motion.kinematics import SerialChain
from skills.motion.minimum_jerk import profile


class CoachPull:
    """The coach's wrench (6,) on the hand: PD along a minimum-jerk path to ``target``, holding the start orientation."""

    def __init__(self, start2base: NDArray[np.float64], target: NDArray[np.float64], params: CoachParams) -> None:
        self._p0 = start2base[:3, 3].copy()
        self._r0 = start2base[:3, :3].copy()
        self._delta = np.asarray(target, dtype=float) - self._p0
        self._params = params

    def desired(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        T = self._params.reach_s
        s = min(max(t / T, 0.0), 1.0)
        shape, rate = profile(s)
        position = self._p0 + self._delta * shape
        velocity = self._delta * rate / T
        return position, velocity

    def __call__(self, t: float, state: Any, hand2base: NDArray[np.float64], jacobian: NDArray[np.float64]) -> NDArray[np.float64]:
        p = self._params
        xd, vd = self.desired(t)
        twist = jacobian @ state.velocity
        force = p.stiffness_n_m * (xd - hand2base[:3, 3]) + p.damping_ns_m * (vd - twist[:3])
        moment = p.rot_stiffness_nm_rad * rotation_error(self._r0, hand2base[:3, :3]) - p.rot_damping_nms_rad * twist[3:]
        return np.concatenate([force, moment])


@dataclass(frozen=True)
class CoachingArm:
    """The arm a coach guides: its port, palm chain, joint names and home posture (7,) rad."""

    arm: Any
    chain: SerialChain
    names: list[str]
    home: NDArray[np.float64]

    @classmethod
    def of(cls, sim: Any, world: Any, side: ArmSide) -> "CoachingArm":
        """The ``side`` arm of simulation ``sim`` built from ``world`` (its home posture from ``world.robot``)."""
        home = world.robot.home_left if side is ArmSide.LEFT else world.robot.home_right
        return cls(sim.robot.arms[side], SerialChain(sim.kinematics, f"{side.value}_palm"),
                   arm_joint_names(side.value), np.array(home, dtype=float))


class RecordedStepper:
    """Steps a coaching simulation, logging the robot's state (and the objects, given their shapes) at ``tick_hz``."""

    def __init__(self, sim: Any, recorder: Any, tick_hz: float, shapes: dict[str, Any] | None = None) -> None:
        self._sim, self._recorder = sim, recorder
        self._shapes = dict(shapes) if shapes else None
        self.log_every = max(1, int(round(sim.control_hz / tick_hz)))  # control steps per logged tick
        self._tick = 0

    def run(self, n: int, each: Callable[[int], None] | None = None) -> None:
        """``n`` control steps; ``each(k)`` after step k."""
        sim = self._sim
        for k in range(n):
            sim.step()
            if each is not None:
                each(k)
            if sim.robot.clock.steps % self.log_every == 0:
                self._recorder.set_time(self._tick, sim.time_s)
                self._recorder.log_robot_state(sim.joint_positions(), sim.link_poses())
                if self._shapes is not None:
                    self._recorder.log_objects({n: p.matrix for n, p in sim.evaluation.object_poses().items()}, self._shapes)
                    self._shapes = {}  # the shapes once; then poses that changed
                self._tick += 1
