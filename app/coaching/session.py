"""What every coach shares: one coaching session, the arm it guides, the PD pull of the hand, the stored result.

A :class:`CoachingSession` owns the coaching simulation, its recording (optional: the push coach
records none), the guided arm (:class:`CoachingArm`) and the recorded stepping
(:class:`RecordedStepper`); it points the cameras (:meth:`~CoachingSession.aim_head`), takes the
arm home between demonstrations (:meth:`~CoachingSession.go_home`) and records one guided
demonstration (:meth:`~CoachingSession.demonstrate`).

The coach's pull is a wrench on the hand (a PD law along a minimum-jerk path, holding the start
orientation) that enters the guiding law ``tau = h + J^T f`` of seed Eq. (2.1) as the measured hand
wrench ``f``. The demonstrations become DMPs generalised by MPG (:func:`fit_mpg`) and are stored with
the config that made them (:func:`coach_config`). Where a coach records a wide candidate query per
demonstration, :func:`fit_selected_mpg` chooses the signals MPG indexes by
(:func:`skills.motion.select.select_query`, scored by the leave-one-out goal error in task space).
"""

from __future__ import annotations

import math
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from app.experience import file_sha256
from app.params import CoachParams, Params
from app.run import log_scene
from app.session import RECORDING_SUFFIX, RECORDINGS_DIR, object_shapes, summary_path_for
from app.sim import build_simulation
from app.sim.urdf_model import arm_joint_names
from app.storage import write_json_atomic
from app.telemetry import RerunRecorder, git_revision
from app.world import World, with_stereo
from behaviours.ports import ArmSide
from skills.control.computed_torque import ComputedTorqueController
from skills.control.guiding import GuidingController, rotation_error
from skills.control.reach_controller import MinimumJerkReference
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, TrajectoryDatabase
from skills.motion.kinematics import SerialChain
from skills.motion.minimum_jerk import profile
from skills.motion.select import CandidateSignals, QuerySelection, mpg_score, select_query

#: Turns of the head that put a point on the optical axis: each turn corrects the pan/tilt error seen from
#: where the cameras are, which moves with the head, so a few rounds converge (to about 0.002 deg).
AIM_ROUNDS = 4
#: Time the head is given to settle after each turn while coaching, s.
AIM_SETTLE_S = 0.4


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
    """Steps a coaching simulation, logging the robot's state (and the objects, given their shapes) to the recording (if any) at ``tick_hz``."""

    def __init__(self, sim: Any, recorder: Any | None, tick_hz: float, shapes: dict[str, Any] | None = None) -> None:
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
            if self._recorder is not None and sim.robot.clock.steps % self.log_every == 0:
                self._recorder.set_time(self._tick, sim.time_s)
                self._recorder.log_robot_state(sim.joint_positions(), sim.link_poses())
                if self._shapes is not None:
                    self._recorder.log_objects({n: p.matrix for n, p in sim.evaluation.object_poses().items()}, self._shapes)
                    self._shapes = {}  # the shapes once; then poses that changed
                self._tick += 1


def turn_towards(cyclops2base: NDArray[np.float64], point: NDArray[np.float64], pan: float, tilt: float) -> tuple[float, float]:
    """Head target (pan, tilt), rad, that turns the optical axis of ``cyclops2base`` (4, 4) by the angles at which it sees ``point`` (3,).

    The camera looks along +z with x right and y down: a point to the right (x > 0) needs less pan,
    a point below (y > 0) more tilt.
    """
    d = cyclops2base[:3, :3].T @ (point - cyclops2base[:3, 3])
    return pan - math.atan2(d[0], d[2]), tilt + math.atan2(d[1], d[2])


def aim_head(sim: Any, point: NDArray[np.float64], settle: Callable[[], Any], rounds: int = AIM_ROUNDS) -> None:
    """Turn ``sim``'s head until ``point`` (3,), base frame, m, is on the optical axis; ``settle()`` after each turn."""
    head = sim.robot.head
    for _ in range(rounds):
        head.set_target(*turn_towards(sim.robot.stereo.calibration().cyclops2base, point, *head.target()))
        settle()


def record_stride(control_hz: float, record_hz: float) -> tuple[int, float]:
    """Control steps per recorded sample and the recorded sample period, s: a whole number of steps near ``record_hz``."""
    stride = max(1, int(round(control_hz / record_hz)))
    return stride, stride / control_hz


def coach_recording(skill: str, out: str | Path | None = None) -> Path:
    """``out`` with ``.rrd`` appended when missing; by default ``recordings/coach_<skill>.rrd``."""
    recording = Path(out) if out is not None else RECORDINGS_DIR / f"coach_{skill}{RECORDING_SUFFIX}"
    if recording.suffix != RECORDING_SUFFIX:
        recording = recording.with_name(recording.name + RECORDING_SUFFIX)
    return recording


class CoachingSession:
    """One coaching session of the ``side`` arm in ``world``: the simulation, the recording, the stepping, the moves.

    Use as a context manager; it builds the simulation (of ``scene``, default ``world``: the push
    coach shows its movements on an empty table), opens the recording if ``recording`` is given
    (with the robot model logged) and closes both on exit.

    Parameters
    ----------
    world, world_path
        The world (its params, robot and run rate) and its file (the robot model is resolved against it).
    side
        The guided arm.
    record_hz
        Rate of the recorded joint trajectories, Hz (rounded to whole control steps: :attr:`stride`).
    recording, name
        The ``.rrd`` path and the recording's world name; no recording when ``recording`` is None.
    scene
        The world the simulation is built from, if not ``world``.
    """

    def __init__(self, world: World, world_path: str | Path, side: ArmSide, record_hz: float,
                 recording: Path | None = None, name: str | None = None, scene: World | None = None) -> None:
        self.world, self.world_path, self.side = world, Path(world_path), side
        self.params: Params = world.params
        self._record_hz = record_hz
        self._recording, self._name = recording, name
        self._scene = scene if scene is not None else world
        self._stack = ExitStack()

    def __enter__(self) -> "CoachingSession":
        with ExitStack() as stack:
            # A coach moves markers and objects by hand and looks at once: its captures show the scene as it is now,
            # drawn by the world's rasteriser, the one its runs see (the grasp library learns that renderer's stereo bias).
            self.sim = stack.enter_context(build_simulation(with_stereo(self._scene, latency_frames=0), self.world_path))
            self.recorder: RerunRecorder | None = None
            if self._recording is not None:
                self.recorder = stack.enter_context(RerunRecorder(
                    self._recording, world_name=self._name, seed=self.world.seed, jpeg_quality=self.world.robot.stereo.jpeg_quality,
                    task="coaching", properties={"world": str(self.world_path), "session": self._name or "",
                                                 "git_revision": git_revision(Path(__file__).parent)}))
            self.rig = CoachingArm.of(self.sim, self.world, self.side)
            if self.recorder is not None:
                self.recorder.log_robot_model(self.sim.urdf_path)
                log_scene(self.recorder, self.world, self.sim)  # the table and objects, as a run's recording shows them
            self.stride, self.dt_record = record_stride(self.sim.control_hz, self._record_hz)
            self._stepper = RecordedStepper(self.sim, self.recorder, self.world.run.tick_hz,
                                            object_shapes(self.world) if self.recorder is not None else None)
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()

    @property
    def log_every(self) -> int:
        """Control steps per logged tick."""
        return self._stepper.log_every

    def run(self, n: int, each: Callable[[int], None] | None = None) -> None:
        """``n`` control steps (logged to the recording); ``each(k)`` after step k."""
        self._stepper.run(n, each)

    def hand_pose(self) -> NDArray[np.float64]:
        """The guided arm's palm pose (4, 4) in the base frame, from its joint angles."""
        return self.rig.chain.forward(self.rig.arm.joint_state().position)

    def turn_head(self, pan: float, tilt: float) -> None:
        """Set the head target (rad) and let it settle ``AIM_SETTLE_S``."""
        self.sim.robot.head.set_target(pan, tilt)
        self.run(int(AIM_SETTLE_S * self.sim.control_hz))

    def aim_head(self, point: NDArray[np.float64]) -> None:
        """Point the cameras at ``point`` (3,), base frame, m (:func:`aim_head`, settling ``AIM_SETTLE_S`` per turn)."""
        aim_head(self.sim, point, lambda: self.run(int(AIM_SETTLE_S * self.sim.control_hz)))

    def go_home(self, return_s: float, settle_s: float) -> None:
        """Take the arm home along a joint-space minimum-jerk path of ``return_s`` under computed torque, then hold ``settle_s``."""
        arm, sim = self.rig.arm, self.sim
        reference = MinimumJerkReference(arm.joint_state().position, self.rig.home, return_s)
        arm.set_controller(ComputedTorqueController(arm.dynamics, reference, self.params.control))
        self.run(int(round((return_s + settle_s) * sim.control_hz)))

    def demonstrate(self, pull: Callable[..., NDArray[np.float64]], duration_s: float) -> NDArray[np.float64]:
        """Guide the arm by ``pull`` for ``duration_s`` (guiding law, seed Eq. 2.1); the joint path (n, 7) rad, every :attr:`stride` steps."""
        arm, params = self.rig.arm, self.params
        arm.set_controller(GuidingController(arm.dynamics, self.rig.chain.jacobian, pull, params.guiding, params.control.torque_limit_nm))
        samples = [arm.joint_state().position.copy()]
        stride = self.stride

        def sample(k: int) -> None:
            if (k + 1) % stride == 0:
                samples.append(arm.joint_state().position.copy())

        self.run(int(round(duration_s * self.sim.control_hz)), sample)
        return np.array(samples)


def fit_mpg(trajectories: Sequence[NDArray[np.float64]], queries: NDArray[np.float64], dt: float, params: Params,
            stride: int = 1, query_names: Sequence[str] | None = None) -> MPG:
    """One DMP per trajectory (each (n_i, d), every ``stride``-th sample of a recording at ``dt`` s), generalised by MPG over ``queries`` (n, q)."""
    dmps = [fit_dmp(np.arange(len(d)) * dt * stride, d, params=params.dmp) for d in trajectories]
    return MPG(TrajectoryDatabase.from_dmps(queries, dmps), params.gp, query_names=None if query_names is None else tuple(query_names))


def fit_selected_mpg(trajectories: Sequence[NDArray[np.float64]], candidates: CandidateSignals, hand_choice: Sequence[str], dt: float,
                     params: Params, to_task: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                     stride: int = 1) -> tuple[MPG, QuerySelection | None]:
    """MPG over the query chosen among ``candidates`` (M rows), or over ``hand_choice`` when selection is off or M is below its minimum; and the selection.

    The DMPs are fitted once; the selection scores each subset by its LOO error in task space
    (``params.query_selection.score``: the trajectory error of Eq. 17 or the goal error) through
    ``to_task`` (joint positions -> task positions, or the identity for task-space paths).
    """
    dmps = [fit_dmp(np.arange(len(d)) * dt * stride, d, params=params.dmp) for d in trajectories]
    if not params.query_selection.enabled or len(candidates) < params.query_selection.min_demonstrations:
        names = tuple(hand_choice)
        return MPG(TrajectoryDatabase.from_dmps(candidates.column(names), dmps), params.gp, query_names=names), None
    full = TrajectoryDatabase.from_dmps(candidates.values, dmps)
    score, name = mpg_score(params.query_selection, full, list(trajectories), dt * stride, to_task)
    selection = select_query(candidates, full.outputs(), params.query_selection, params.gp, score, name)
    database = TrajectoryDatabase.from_dmps(candidates.column(selection.chosen), dmps)
    return MPG(database, params.gp, query_names=selection.chosen), selection


def coach_config(world: World, world_path: Path, groups: Sequence[str], **identity: Any) -> dict[str, Any]:
    """What a coached skill is stored with: ``identity`` (skill, side, ...), the world file and its digest, the seed, the ``groups`` of params."""
    return {**identity, "world": str(world_path), "world_sha256": file_sha256(world_path), "seed": world.seed,
            "params": {group: getattr(world.params, group).model_dump() for group in groups}}


def write_summary(recording: Path, summary: dict[str, Any]) -> Path:
    """Write ``summary`` beside the recording (``<recording stem>.summary.json``, atomically); its path."""
    path = summary_path_for(recording)
    write_json_atomic(path, summary)
    return path
