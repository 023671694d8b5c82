"""Stepping: compose the scene, the robot adapter and the evaluation interface, and advance physics.

Usage (the runner)::

    sim = build_simulation(world, world_path, seed)
    for side, arm in sim.robot.arms.items():
        arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(home[side]), params.control))
    while ...:
        tree.tick(); sim.advance(1 / world.run.tick_hz)
    sim.close()          # or: with build_simulation(...) as sim: ...
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from app.sim.evaluation import GroundTruth
from app.sim.kinematics import UrdfKinematics
from app.sim.perturbation import build_events
from app.sim.render import forget_renderer, load_renderer, quiet_stdout
from app.sim.render_worker import RenderWorker
from app.sim.robot import BodyState, SimArm, SimClock, SimHead, SimRobot, SimStereo
from app.sim.scene import Scene, build_scene
from app.sim.urdf_model import FINGER_TRAVEL, arm_joint_names, finger_joint_names
from app.world import World
from behaviours.ports import ArmSide
from skills.control.computed_torque import ComputedTorqueController, HoldPosture

#: Random streams drawn from the run's seed (one per consumer, so adding one does not shift another).
STREAM_WRIST = {ArmSide.LEFT: 1, ArmSide.RIGHT: 2}
STREAM_CAMERA = 3


def home_posture(world: World, side: ArmSide) -> NDArray[np.float64]:
    return np.array(world.robot.home_left if side is ArmSide.LEFT else world.robot.home_right, dtype=float)


class Simulation:
    """One PyBullet DIRECT client running a world: ``robot`` (the ports), ``evaluation`` (ground truth).

    Parameters
    ----------
    world : World
        The validated world file.
    urdf_path : Path
        The robot model (``app.world.robot_urdf_path(world, world_path)``).
    seed : int, optional
        Seeds textures (where the world leaves them open), sensor noise and pixel noise; defaults
        to ``world.seed``. Same world and seed give bit-identical runs.
    """

    def __init__(self, world: World, urdf_path: str | Path, seed: int | None = None) -> None:
        self.world = world
        self.seed = world.seed if seed is None else int(seed)
        self.urdf_path = Path(urdf_path).resolve()
        self.control_hz = world.params.control.control_hz
        self.dt = 1.0 / self.control_hz
        self.client = pb.connect(pb.DIRECT)
        try:
            self._setup()
        except BaseException:
            self.close()
            raise

    def _setup(self) -> None:
        client, world = self.client, self.world
        pb.setTimeStep(self.dt, physicsClientId=client)
        pb.setPhysicsEngineParameter(jointFeedbackMode=pb.JOINT_FEEDBACK_IN_JOINT_FRAME, physicsClientId=client)
        # The rasteriser first: the EGL plugin draws only what is created after it.
        self.renderer = load_renderer(client, world.robot.stereo.render.renderer)
        self.scene: Scene = build_scene(world, self.urdf_path, client, self.seed, self.renderer)
        model = self.scene.robot
        self.kinematics = UrdfKinematics(self.urdf_path)
        self._state = BodyState(client, model, world.params.control.lean_step)
        self._reset_posture()
        self.clock = SimClock(self.control_hz)
        arms = {
            side: SimArm(side, self._state, self.kinematics, world.robot.wrist, self._rng(STREAM_WRIST[side]))
            for side in (ArmSide.LEFT, ArmSide.RIGHT)
        }
        self._batched = world.params.control.batched_adapter
        if self._batched:
            dynamics = [arm.dynamics for arm in arms.values()]
            for each in dynamics:
                each.share_with(dynamics)
        head = SimHead(self._state, world.params.head)
        head.set_target(math.radians(world.robot.head.pan_deg), math.radians(world.robot.head.tilt_deg))
        stereo = SimStereo(self._state, self.kinematics, world.robot.stereo, self.clock, self._rng(STREAM_CAMERA), self.renderer)
        rig = world.robot.stereo
        if rig.render.worker:
            stereo.worker = RenderWorker(world, self.urdf_path, self.seed, self.renderer, set(self.scene.body_names()),
                                         rig.render.worker_reuse, rig.render.worker_prestart)
        self.robot = SimRobot(arms, head, stereo, self.clock)
        self.evaluation = GroundTruth(world, self.scene, stereo, self.robot.arms)
        # Hold the home posture until someone installs another controller.
        for side, arm in arms.items():
            arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(home_posture(world, side)), world.params.control))
        self._target_s = 0.0

        self.events = build_events(self, world.events)
        self.evaluation.events = self.events

    def _rng(self, stream: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([self.seed, stream]))

    def _reset_posture(self) -> None:
        model, client, world = self.scene.robot, self.client, self.world
        values: dict[str, float] = {}
        for side in (ArmSide.LEFT, ArmSide.RIGHT):
            values.update(zip(arm_joint_names(side.value), home_posture(world, side).tolist()))
            values.update({name: FINGER_TRAVEL for name in finger_joint_names(side.value)})
        values["head_pan"] = math.radians(world.robot.head.pan_deg)
        values["head_tilt"] = math.radians(world.robot.head.tilt_deg)
        for name, value in values.items():
            pb.resetJointState(model.body, model.joint_index[name], value, 0.0, physicsClientId=client)
        self._state.invalidate()

    # --- stepping ------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.clock.now_s()

    def step(self) -> None:
        """One physics step of ``1/control_hz`` s, each arm's controller run before it."""
        self._state.invalidate()
        self.robot.stereo.on_step()  # the cameras keep the scene's poses at each exposure
        for event in self.events:
            event(self.time_s)
        self._command_arms()
        pb.stepSimulation(physicsClientId=self.client)
        self.clock.steps += 1
        self._state.invalidate()

    def _command_arms(self) -> None:
        """Run each arm's controller and command its torques: in one PyBullet call for all arms (``batched_adapter``), else one per arm."""
        if not self._batched:
            for arm in self.robot.arms.values():
                arm.apply_controller(self.dt)
            return
        joints: list[int] = []
        forces: list[float] = []
        for arm in self.robot.arms.values():
            torque = arm.compute_torque(self.dt)
            if torque is not None:
                joints += arm.joint_indices
                forces += torque
        if joints:
            pb.setJointMotorControlArray(self.scene.robot.body, joints, pb.TORQUE_CONTROL, forces=forces, physicsClientId=self.client)

    def prepare_rendering(self) -> None:
        """A tree run is about to start: with ``render.worker_prebuild`` the render process starts building this scene
        now (on the other core, while the tree is set up) rather than at the first drawing; the same images either way."""
        render = self.world.robot.stereo.render
        worker = self.robot.stereo.worker
        if worker is not None and render.worker_prebuild and render.worker_reuse and render.worker_prestart:
            worker.ready()  # starts the build and returns at once

    def advance(self, duration_s: float) -> int:
        """Step physics until ``duration_s`` more seconds have passed (rounded to whole steps); returns the step count."""
        self._target_s += float(duration_s)
        target_steps = int(round(self._target_s * self.control_hz))
        steps = 0
        while self.clock.steps < target_steps:
            self.step()
            steps += 1
        return steps

    # --- for the recorder -----------------------------------------------------------------------
    def log_telemetry(self, recorder) -> None:
        """The scripted events' own telemetry (the pushing hand, its contact force), once per tick."""
        for event in self.events:
            event.log_telemetry(recorder)

    def joint_positions(self) -> dict[str, float]:
        """Position of every movable joint by URDF joint name (rad or m)."""
        return self._state.positions_by_name()

    def link_poses(self) -> dict[str, NDArray[np.float64]]:
        """Pose (4, 4) of every URDF link (base link ``torso`` included) in the world (= base) frame."""
        return self.kinematics.link_poses(self._state.positions_by_name())

    # --- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        worker = getattr(getattr(getattr(self, "robot", None), "stereo", None), "worker", None)
        if worker is not None:
            worker.close()
            self.robot.stereo.worker = None
        if getattr(self, "client", None) is not None and self.client >= 0:
            try:
                with quiet_stdout():  # the EGL plugin says goodbye on stdout
                    pb.disconnect(physicsClientId=self.client)
            except pb.error:
                pass
            forget_renderer(self.client)
            self.client = -1

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten close() must not leak a physics server
        try:
            self.close()
        except Exception:
            pass
