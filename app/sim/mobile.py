"""The robot on its holonomic base, the carried object and the simulated partner (PyBullet).

- :class:`SimBase` implements :class:`behaviours.ports.Base`: velocity servos on the ``base_x``,
  ``base_y`` (odometry frame) and ``base_yaw`` joints of ``robots/xperience_mobile.urdf``, a
  position servo on the waist (``torso_yaw``).
- :class:`PartnerPath` samples the partner's intended walk (straight, turn, stop segments with
  accelerations between speeds) from the world file.
- :class:`MobileSimulation` extends :class:`app.sim.simulation.Simulation`: no table; for the
  ``carry`` task a T-shaped object held by both hands (fixed constraints between the hands and the
  object; the grasp slips — the object drops — beyond ``carry.grip_limit_n``) and the partner, a
  compliant body whose hand pulls the object's far end towards its intended path with a
  spring-damper; for ``guide`` the coach's scripted pushes on the palms.
- :class:`CarryTruth` adds the carrying figures (scored on ground truth: the partner's force, its
  path-tracking error, the object's tilt, drops) to :class:`~app.sim.evaluation.GroundTruth`.
- ``MobileSimulation.log_telemetry(recorder)`` is the runner's per-tick hook: wrench arrows at the
  wrists, the partner's force, the partner's intended and actual paths, the robot's path, the
  robot's role as a state lane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import pybullet as pb
import rerun as rr
from numpy.typing import NDArray

from app.sim.evaluation import GroundTruth, ObjectPose
from app.sim.robot import BodyState, SimRobot
from app.sim.simulation import Simulation
from app.sim.urdf_model import BASE_JOINTS, WAIST_JOINT, arm_joint_names
from app.world import GuidePush, Partner, World
from behaviours.ports import ArmSide

GRAVITY = 9.81
PATH_DT_S = 0.01
#: The palms grip the object's handle this far from its near end, m.
HANDLE_DEPTH_M = 0.06
BEAM_WIDTH_M = 0.06
#: Samples of the metrics kept for figures and telemetry, every this many physics steps.
HISTORY_EVERY_STEPS = 20
#: The mean force and tracking error cover the partner's walk and this long after it stops, s.
WALK_MARGIN_S = 1.0
#: The start-up figures (issue 18: what a partner model from experience changes) cover the first this long of the walk, s.
EARLY_WALK_S = 5.0
ROLE_COLORS = {"follower": 0x3B82F6FF, "leader": 0x22C55EFF, "stopped": 0xD8343BFF, "idle": 0x9CA3AFFF}


class SimBase:
    """``behaviours.ports.Base`` on the mobile URDF: velocity-servoed x, y, yaw; position-servoed waist."""

    def __init__(self, state: BodyState, kinematics: Any, world: World) -> None:
        self._state = state
        self._kinematics = kinematics
        self._limits = world.base
        model = state.model
        self._joints = [model.joint_index[name] for name in BASE_JOINTS]
        self._dofs = [state.dof[name] for name in BASE_JOINTS]
        self._waist_joint = model.joint_index[WAIST_JOINT]
        self._waist_dof = state.dof[WAIST_JOINT]
        info = pb.getJointInfo(model.body, self._waist_joint, physicsClientId=state.client)
        self._waist_limits = (float(info[8]), float(info[9]))
        self._command = np.zeros(3)
        self.set_waist(0.0)
        # What the carrying behaviours last reported believing (report_carry): drawn beside the ground truth.
        self.believed_wrench: NDArray[np.float64] | None = None
        self.believed_role: str | None = None

    # --- ports.Base ----------------------------------------------------------------------------
    def pose(self) -> NDArray[np.float64]:
        return self._state.position[self._dofs].copy()

    def velocity(self) -> NDArray[np.float64]:
        vx, vy, wz = self._state.velocity[self._dofs]
        yaw = self._state.position[self._dofs[2]]
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * vx + s * vy, -s * vx + c * vy, wz])

    def set_velocity(self, vx_m_s: float, vy_m_s: float, yaw_rate_rad_s: float) -> None:
        command = np.array([vx_m_s, vy_m_s, yaw_rate_rad_s], dtype=float)
        if not np.all(np.isfinite(command)):
            command = np.zeros(3)
        speed = float(np.hypot(command[0], command[1]))
        if speed > self._limits.max_speed_m_s:
            command[:2] *= self._limits.max_speed_m_s / speed
        command[2] = float(np.clip(command[2], -self._limits.max_yaw_rate_rad_s, self._limits.max_yaw_rate_rad_s))
        self._command = command

    def stop(self) -> None:
        self._command = np.zeros(3)

    def waist(self) -> float:
        return float(self._state.position[self._waist_dof])

    def set_waist(self, angle_rad: float) -> None:
        angle = float(np.clip(angle_rad, *self._waist_limits))
        pb.setJointMotorControl2(self._state.model.body, self._waist_joint, pb.POSITION_CONTROL, targetPosition=angle,
                                 force=self._limits.waist_max_torque_nm, maxVelocity=self._limits.waist_max_velocity_rad_s,
                                 physicsClientId=self._state.client)

    def joint_positions(self) -> Mapping[str, float]:
        return self._state.positions_by_name()

    @property
    def kinematics(self) -> Any:
        return self._kinematics

    def report_carry(self, wrench: NDArray[np.float64] | None = None, role: str | None = None) -> None:
        if wrench is not None:
            self.believed_wrench = np.asarray(wrench, dtype=float).copy()
        if role is not None:
            self.believed_role = str(role)

    # --- stepping -------------------------------------------------------------------------------
    @property
    def command(self) -> NDArray[np.float64]:
        """The commanded (vx, vy, yaw rate), base frame."""
        return self._command.copy()

    def apply(self) -> None:
        """Turn the base-frame command into joint velocity targets at the current yaw (every physics step)."""
        yaw = float(self._state.position[self._dofs[2]])
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy, wz = self._command
        targets = [c * vx - s * vy, s * vx + c * vy, wz]
        forces = [self._limits.motor_force_n, self._limits.motor_force_n, self._limits.motor_torque_nm]
        pb.setJointMotorControlArray(self._state.model.body, self._joints, pb.VELOCITY_CONTROL, targetVelocities=targets,
                                     forces=forces, physicsClientId=self._state.client)


class MobileRobot(SimRobot):
    """``behaviours.ports.Robot`` with a ``base``."""

    def __init__(self, robot: SimRobot, base: SimBase) -> None:
        super().__init__(robot.arms, robot.head, robot.stereo, robot.clock)
        self._base = base

    @property
    def base(self) -> SimBase:
        return self._base


class PartnerPath:
    """The partner's intended walk, sampled every ``PATH_DT_S`` from its segments.

    The partner stands at ``start_xy`` facing ``heading`` until ``partner.start_s``, then walks the
    segments in order, changing speed at ``partner.accel_m_s2`` (slowing down in time for a stop
    or a slower segment), and stands at the end.
    """

    def __init__(self, partner: Partner, start_xy: NDArray[np.float64], heading: float) -> None:
        self.partner = partner
        accel = partner.accel_m_s2
        segments = [(s.kind, s.distance_m if s.kind == "straight" else abs(math.radians(s.angle_deg)) * s.radius_m,
                     0.0 if s.kind != "turn" else math.copysign(1.0 / s.radius_m, s.angle_deg),
                     s.speed_m_s, s.duration_s) for s in partner.path]
        times, points, velocities = [0.0], [np.array(start_xy, float)], [np.zeros(2)]
        position, yaw, speed, t = np.array(start_xy, float), float(heading), 0.0, 0.0
        dt = PATH_DT_S
        # Stand until start_s.
        while t + dt <= partner.start_s + 1e-12:
            t += dt
            times.append(t), points.append(position.copy()), velocities.append(np.zeros(2))
        for index, (kind, length, curvature, seg_speed, duration) in enumerate(segments):
            if kind == "stop":
                while speed > 0:  # (already slowed down by the look-ahead; finish the last bit)
                    speed = max(speed - accel * dt, 0.0)
                    position = position + speed * dt * np.array([math.cos(yaw), math.sin(yaw)])
                    t += dt
                    times.append(t), points.append(position.copy()), velocities.append(speed * np.array([math.cos(yaw), math.sin(yaw)]))
                for _ in range(int(round(duration / dt))):
                    t += dt
                    times.append(t), points.append(position.copy()), velocities.append(np.zeros(2))
                continue
            following = segments[index + 1] if index + 1 < len(segments) else ("stop", 0.0, 0.0, 0.0, 0.0)
            next_speed = 0.0 if following[0] == "stop" else following[3]
            travelled = 0.0
            while travelled < length - 1e-9:
                remaining = length - travelled
                allowed = math.sqrt(next_speed**2 + 2.0 * accel * remaining)
                target = min(seg_speed, allowed)
                if speed < target:
                    speed = min(speed + accel * dt, target)
                else:
                    speed = max(speed - accel * dt, target)
                speed = max(speed, accel * dt)  # never stall inside a walking segment (a crawl of one step's change)
                step = min(speed * dt, remaining)
                yaw_mid = yaw + 0.5 * curvature * step
                position = position + step * np.array([math.cos(yaw_mid), math.sin(yaw_mid)])
                yaw += curvature * step
                travelled += step
                t += dt
                times.append(t), points.append(position.copy())
                velocities.append(speed * np.array([math.cos(yaw), math.sin(yaw)]))
        # Come to a stop at the end.
        while speed > 0:
            speed = max(speed - accel * dt, 0.0)
            position = position + speed * dt * np.array([math.cos(yaw), math.sin(yaw)])
            t += dt
            times.append(t), points.append(position.copy()), velocities.append(speed * np.array([math.cos(yaw), math.sin(yaw)]))
        velocities[-1] = np.zeros(2)
        self.times = np.array(times)
        self.points = np.array(points)
        self.velocities = np.array(velocities)

    @property
    def duration_s(self) -> float:
        """When the partner has finished walking, s."""
        return float(self.times[-1])

    def sample(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Intended planar position (2,) m and velocity (2,) m/s at time ``t``."""
        if t >= self.times[-1]:
            return self.points[-1].copy(), np.zeros(2)
        k = int(t / PATH_DT_S)
        k = min(max(k, 0), len(self.times) - 2)
        a = (t - self.times[k]) / PATH_DT_S
        return self.points[k] + a * (self.points[k + 1] - self.points[k]), self.velocities[k].copy()


@dataclass
class CarryRecord:
    """Ground-truth history of a carrying run (every ``HISTORY_EVERY_STEPS`` physics steps) and running sums."""

    t: list[float] = field(default_factory=list)
    force_n: list[float] = field(default_factory=list)  # partner's planar force on the object
    tracking_m: list[float] = field(default_factory=list)  # partner's hand from its intended path (planar)
    tilt_deg: list[float] = field(default_factory=list)
    partner_xy: list[NDArray[np.float64]] = field(default_factory=list)
    intended_xy: list[NDArray[np.float64]] = field(default_factory=list)
    base_pose: list[NDArray[np.float64]] = field(default_factory=list)
    walk_steps: int = 0
    force_sum: float = 0.0
    tracking_sum: float = 0.0
    steps: int = 0
    peak_force_n: float = 0.0
    early_steps: int = 0  # the first EARLY_WALK_S of the walk
    early_force_sum: float = 0.0
    early_peak_force_n: float = 0.0
    max_tilt_deg: float = 0.0
    max_tracking_m: float = 0.0
    dropped: bool = False
    dropped_at_s: float | None = None


class CarriedBody:
    """The T-shaped object (a beam along the robot's x with a handle across its near end) and its grasp."""

    def __init__(self, sim: "MobileSimulation") -> None:
        world, client = sim.world, sim.client
        spec = world.carry
        assert spec is not None
        model = sim.scene.robot
        palms = {side: sim.kinematics.link_pose(f"{side.value}_palm", sim._state.positions_by_name()) for side in ArmSide}
        left, right = palms[ArmSide.LEFT][:3, 3], palms[ArmSide.RIGHT][:3, 3]
        top_z = 0.5 * (left[2] + right[2])
        near_x = 0.5 * (left[0] + right[0]) - HANDLE_DEPTH_M / 2
        centre = np.array([near_x + spec.length_m / 2, 0.5 * (left[1] + right[1]), top_z - spec.thickness_m / 2])
        half_beam = [spec.length_m / 2, BEAM_WIDTH_M / 2, spec.thickness_m / 2]
        half_handle = [HANDLE_DEPTH_M / 2, spec.width_m / 2, spec.thickness_m / 2]
        handle_at = [-spec.length_m / 2 + HANDLE_DEPTH_M / 2, 0.0, 0.0]
        collision = pb.createCollisionShapeArray([pb.GEOM_BOX] * 2, halfExtents=[half_beam, half_handle],
                                                 collisionFramePositions=[[0, 0, 0], handle_at], physicsClientId=client)
        colour = [*spec.color, 1.0]
        visual = pb.createVisualShapeArray([pb.GEOM_BOX] * 2, halfExtents=[half_beam, half_handle],
                                           visualFramePositions=[[0, 0, 0], handle_at], rgbaColors=[colour, colour],
                                           physicsClientId=client)
        self.body = pb.createMultiBody(spec.mass, collision, visual, centre.tolist(), [0, 0, 0, 1], physicsClientId=client)
        pb.changeDynamics(self.body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
        for link in list(model.link_index.values()):
            pb.setCollisionFilterPair(model.body, self.body, link, -1, 0, physicsClientId=client)
        self.client = client
        self.length_m = spec.length_m
        self.half_beam = half_beam
        self.half_handle = half_handle
        self.handle_at = handle_at
        self.start_centre = centre
        #: The partner's grip in the object frame.
        self.grip_local = np.array([spec.length_m / 2 - world.partner.grip_from_end_m, 0.0, 0.0]) if world.partner else np.zeros(3)
        self.constraints: list[int] = []
        bar2world = np.eye(4)
        bar2world[:3, 3] = centre
        for side in ArmSide:
            link = model.link_index[f"{side.value}_hand"]
            state = pb.getLinkState(model.body, link, computeForwardKinematics=1, physicsClientId=client)
            com2world = np.eye(4)
            com2world[:3, :3] = np.reshape(pb.getMatrixFromQuaternion(state[0 + 1]), (3, 3))
            com2world[:3, 3] = state[0]
            palm_in_com = np.linalg.inv(com2world) @ palms[side]
            palm_in_bar = np.linalg.inv(bar2world) @ palms[side]
            cid = pb.createConstraint(
                model.body, link, self.body, -1, pb.JOINT_FIXED, [0, 0, 0],
                parentFramePosition=palm_in_com[:3, 3].tolist(), childFramePosition=palm_in_bar[:3, 3].tolist(),
                parentFrameOrientation=_quaternion(palm_in_com[:3, :3]), childFrameOrientation=_quaternion(palm_in_bar[:3, :3]),
                physicsClientId=client,
            )
            pb.changeConstraint(cid, maxForce=10.0 * spec.grip_limit_n, physicsClientId=client)
            self.constraints.append(cid)
        self.grip_limit_n = spec.grip_limit_n

    def pose(self) -> NDArray[np.float64]:
        position, quaternion = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        matrix = np.eye(4)
        matrix[:3, :3] = np.reshape(pb.getMatrixFromQuaternion(quaternion, physicsClientId=self.client), (3, 3))
        matrix[:3, 3] = position
        return matrix

    def point_state(self, local: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """World position and velocity of a point given in the object frame, and the object pose."""
        pose = self.pose()
        linear, (wx, wy, wz) = pb.getBaseVelocity(self.body, physicsClientId=self.client)
        lx, ly, lz = pose[:3, :3] @ local
        velocity = np.array([linear[0] + wy * lz - wz * ly, linear[1] + wz * lx - wx * lz, linear[2] + wx * ly - wy * lx])
        return pose[:3, 3] + (lx, ly, lz), velocity, pose

    def grip_forces(self) -> list[float]:
        return [float(np.linalg.norm(pb.getConstraintState(c, physicsClientId=self.client)[:3])) for c in self.constraints]

    def release(self) -> None:
        for cid in self.constraints:
            pb.removeConstraint(cid, physicsClientId=self.client)
        self.constraints = []


def _quaternion(rotation: NDArray[np.float64]) -> list[float]:
    """xyzw quaternion of a rotation matrix."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 0.5 / math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) * s, (m[0, 2] - m[2, 0]) * s, (m[1, 0] - m[0, 1]) * s, 0.25 / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    norm = math.sqrt(sum(v * v for v in q))
    return [v / norm for v in q]


class CarryTruth(GroundTruth):
    """Ground truth of a mobile run: the object's pose, the partner's force and path, the carrying figures."""

    def __init__(self, base: GroundTruth, sim: "MobileSimulation") -> None:
        self.__dict__.update(base.__dict__)
        self._sim = sim

    @property
    def record(self) -> CarryRecord:
        return self._sim.record

    def object_poses(self) -> dict:
        poses = super().object_poses()
        if self._sim.carried is not None:
            matrix = self._sim.carried.pose()
            poses["carried"] = ObjectPose(matrix[:3, 3].copy(), np.array(_quaternion(matrix[:3, :3])), matrix)
        return poses

    def partner_duration_s(self) -> float | None:
        return None if self._sim.partner_path is None else self._sim.partner_path.duration_s

    def base_pose(self) -> NDArray[np.float64]:
        return self._sim.robot.base.pose()

    def start_palms(self) -> dict[str, NDArray[np.float64]]:
        """Palm positions (3,) by side at the start, odometry frame."""
        return {side.value: p.copy() for side, p in self._sim.start_palms.items()}

    def palms(self) -> dict[str, NDArray[np.float64]]:
        """Palm positions (3,) by side now, odometry frame."""
        return {side.value: arm.hand2base()[:3, 3] for side, arm in self._sim.robot.arms.items()}

    def hands_from_start_in_base_m(self) -> float:
        """Mean distance of the palms from their start positions in the base's own frame, m."""
        x, y, yaw = self._sim.robot.base.pose()
        c, s = math.cos(yaw), math.sin(yaw)
        to_base = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        now = self.palms()
        return float(np.mean([np.linalg.norm(to_base @ (now[side] - np.array([x, y, 0.0])) - start)
                              for side, start in self.start_palms().items()]))

    def arm_joint_change_rad(self) -> float:
        """Largest change of an arm joint from its start (home) posture, rad."""
        home = {**dict(zip(arm_joint_names("left"), self._sim.world.robot.home_left)),
                **dict(zip(arm_joint_names("right"), self._sim.world.robot.home_right))}
        positions = self._sim.joint_positions()
        return float(max(abs(positions[name] - value) for name, value in home.items()))

    def guide_pushes(self) -> tuple[GuidePush, ...]:
        return () if self._sim.world.guide is None else self._sim.world.guide.pushes


class MobileSimulation(Simulation):
    """A :class:`Simulation` of the mobile robot: base, waist, and for ``carry`` the object and the partner."""

    def _setup(self) -> None:
        super()._setup()
        client = self.client
        for body in self.scene.bodies_of("table"):  # carrying and guiding need the floor clear (its visual-only bodies too)
            pb.removeBody(body, physicsClientId=client)
        robot = self.scene.robot
        for link in [-1, *robot.link_index.values()]:  # the base glides on its joints: no floor contact
            pb.setCollisionFilterPair(robot.body, self.scene.floor, link, -1, 0, physicsClientId=client)
        self.base = SimBase(self._state, self.kinematics, self.world)
        self.robot = MobileRobot(self.robot, self.base)
        self.record = CarryRecord()
        self.carried: CarriedBody | None = None
        self.partner_path: PartnerPath | None = None
        self.partner_force = np.zeros(3)
        self.partner_point = np.zeros(3)
        self._partner_height = 0.0
        if self.world.task.name == "carry":
            self.carried = CarriedBody(self)
            grip, _, pose = self.carried.point_state(self.carried.grip_local)
            self._partner_height = float(grip[2])
            self.partner_path = PartnerPath(self.world.partner, grip[:2], 0.0)
            self.partner_point = grip
        self._pushes = () if self.world.guide is None else self.world.guide.pushes
        self._palm_links = {side: self.scene.robot.link_index[f"{side.value}_palm"] for side in ArmSide}
        self.start_palms = {side: arm.hand2base()[:3, 3].copy() for side, arm in self.robot.arms.items()}
        self.evaluation = CarryTruth(self.evaluation, self)
        self._telemetry_started = False

    # --- physics ------------------------------------------------------------------------------
    def prepare_rendering(self) -> None:
        """Nothing: a mobile run's scene (its table removed, the base moving) is left to the first drawing (the old path)."""

    def _apply_partner(self, t: float) -> None:
        carried, partner = self.carried, self.world.partner
        if carried is None or partner is None or self.record.dropped:
            self.partner_force = np.zeros(3)
            return
        intended, intended_velocity = self.partner_path.sample(t)
        point, velocity, pose = carried.point_state(carried.grip_local)
        planar = partner.stiffness_n_m * (intended - point[:2]) + partner.damping_ns_m * (intended_velocity - velocity[:2])
        norm = float(np.hypot(*planar))
        if norm > partner.max_force_n:
            planar *= partner.max_force_n / norm
        share = 0.5 * self.world.carry.mass * GRAVITY
        vertical = share + partner.vertical_stiffness_n_m * (self._partner_height - point[2]) - partner.vertical_damping_ns_m * velocity[2]
        vertical = float(np.clip(vertical, -partner.max_force_n, partner.max_force_n))
        force = np.array([planar[0], planar[1], vertical])
        pb.applyExternalForce(carried.body, -1, force.tolist(), point.tolist(), pb.WORLD_FRAME, physicsClientId=self.client)
        self.partner_force, self.partner_point = force, point
        record = self.record
        planar_norm = float(np.hypot(*planar))
        tracking = float(np.hypot(*(intended - point[:2])))
        tilt = math.degrees(math.acos(float(np.clip(pose[2, 2], -1.0, 1.0))))
        record.steps += 1
        if partner.start_s <= t <= self.partner_path.duration_s + WALK_MARGIN_S:  # the means cover the walk
            record.walk_steps += 1
            record.force_sum += planar_norm
            record.tracking_sum += tracking
            if t <= partner.start_s + EARLY_WALK_S:
                record.early_steps += 1
                record.early_force_sum += planar_norm
                record.early_peak_force_n = max(record.early_peak_force_n, planar_norm)
        record.peak_force_n = max(record.peak_force_n, planar_norm)
        record.max_tracking_m = max(record.max_tracking_m, tracking)
        record.max_tilt_deg = max(record.max_tilt_deg, tilt)
        if record.steps % HISTORY_EVERY_STEPS == 1:
            record.t.append(t)
            record.force_n.append(planar_norm)
            record.tracking_m.append(tracking)
            record.tilt_deg.append(tilt)
            record.partner_xy.append(point[:2].copy())
            record.intended_xy.append(intended.copy())
            record.base_pose.append(self.base.pose())

    def _check_grasp(self, t: float) -> None:
        carried = self.carried
        if carried is None or self.record.dropped:
            return
        below = carried.pose()[2, 3] < carried.start_centre[2] - 0.3
        if self.clock.steps % 5 and not below:
            return  # the grip force is checked every fifth step
        if below or max(carried.grip_forces()) > carried.grip_limit_n:
            carried.release()
            self.record.dropped, self.record.dropped_at_s = True, t

    def _apply_pushes(self, t: float) -> None:
        for push in self._pushes:
            if push.start_s <= t < push.start_s + push.duration_s:
                sides = list(ArmSide) if push.hand == "both" else [ArmSide(push.hand)]
                for side in sides:
                    link = self._palm_links[side]
                    position = pb.getLinkState(self.scene.robot.body, link, physicsClientId=self.client)[4]
                    pb.applyExternalForce(self.scene.robot.body, link, list(push.force_n), list(position), pb.WORLD_FRAME,
                                          physicsClientId=self.client)

    def step(self) -> None:
        t = self.clock.now_s()
        self._state.invalidate()
        for event in getattr(self, "events", ()):  # scripted events of the base simulation, if it has any
            event(t)
        self.base.apply()
        self._apply_partner(t)
        self._apply_pushes(t)
        for arm in self.robot.arms.values():
            arm.apply_controller(self.dt)
        pb.stepSimulation(physicsClientId=self.client)
        self.clock.steps += 1
        self._state.invalidate()
        self._check_grasp(t)

    # --- the runner's per-tick telemetry hook ---------------------------------------------------
    def log_telemetry(self, recorder: Any) -> None:
        """Wrench arrows at the wrists and the partner's hand, paths, the object and the role lane."""
        if getattr(recorder, "closed", False):
            return
        base_telemetry = getattr(super(), "log_telemetry", None)
        if base_telemetry is not None:
            base_telemetry(recorder)
        stream = recorder.stream
        if not self._telemetry_started:
            self._telemetry_started = True
            if self.carried is not None:
                c = self.carried
                colour = np.array([_u32(self.world.carry.color)], dtype=np.uint32)
                stream.log("/world/objects/carried/shape", rr.Boxes3D(half_sizes=[c.half_beam, c.half_handle],
                                                                     centers=[[0, 0, 0], c.handle_at], colors=np.repeat(colour, 2),
                                                                     fill_mode="solid"), static=True)
                path = self.partner_path.points
                heights = np.full((len(path), 1), 0.01)
                stream.log("/world/paths/partner_intended", rr.LineStrips3D([np.hstack((path, heights))],
                                                                            colors=np.array([0xF59E0BFF], dtype=np.uint32),
                                                                            radii=0.01), static=True)
            stream.log("/bt/status/carry_role", rr.StateConfiguration(values=list(ROLE_COLORS), labels=list(ROLE_COLORS),
                                                               colors=np.array(list(ROLE_COLORS.values()), dtype=np.uint32)),
                       static=True)
            self._last_role = None
            self._base_path: list[NDArray[np.float64]] = []
            self._partner_trace: list[NDArray[np.float64]] = []
        origins, vectors = [], []
        for side, arm in self.robot.arms.items():
            pose = arm.hand2base()
            origins.append(pose[:3, 3])
            exact = arm._exact_wrist_wrench()
            vectors.append(-(pose[:3, :3] @ exact[:3]) * 0.005)  # what the object exerts on the hand, 5 mm per N
        stream.log("/world/carry/wrist_wrench", rr.Arrows3D(origins=origins, vectors=vectors,
                                                            colors=np.array([0xEF4444FF, 0x3B82F6FF], dtype=np.uint32),
                                                            labels=["left", "right"]))
        for side, arm in self.robot.arms.items():
            w = arm._exact_wrist_wrench()
            recorder.log_scalar(f"carry/wrist_force_n/{side.value}", float(np.linalg.norm(w[:3])))
        pose = self.base.pose()
        self._base_path.append(np.array([pose[0], pose[1], 0.005]))
        if self.carried is not None:
            stream.log("/world/carry/partner_force", rr.Arrows3D(origins=[self.partner_point], vectors=[self.partner_force * 0.005],
                                                                 colors=np.array([0xF59E0BFF], dtype=np.uint32),
                                                                 labels=["partner"]))
            recorder.log_scalar("carry/partner_force_n", float(np.hypot(*self.partner_force[:2])))
            self._partner_trace.append(np.array([self.partner_point[0], self.partner_point[1], 0.005]))
            if self.record.tilt_deg:
                recorder.log_scalar("carry/tilt_deg", self.record.tilt_deg[-1])
                recorder.log_scalar("carry/tracking_error_m", self.record.tracking_m[-1])
        if len(self._base_path) % 5 == 1:
            stream.log("/world/paths/robot", rr.LineStrips3D([np.array(self._base_path[::2] + [self._base_path[-1]])],
                                                             colors=np.array([0x3B82F6FF], dtype=np.uint32), radii=0.008))
            if self._partner_trace:
                stream.log("/world/paths/partner_actual", rr.LineStrips3D([np.array(self._partner_trace[::2] + [self._partner_trace[-1]])],
                                                                          colors=np.array([0x22C55EFF], dtype=np.uint32), radii=0.008))
        estimate = self.base.believed_wrench
        if estimate is not None:  # what the robot believes the object pulls it with (tared, filtered), 5 mm per N
            c, s = math.cos(pose[2]), math.sin(pose[2])
            planar = np.array([c * estimate[0] - s * estimate[1], s * estimate[0] + c * estimate[1], 0.0])
            stream.log("/world/carry/interaction_estimate", rr.Arrows3D(origins=[np.mean(origins, axis=0)], vectors=[planar * 0.005],
                                                                        colors=np.array([0xA855F7FF], dtype=np.uint32),
                                                                        labels=["estimate"]))
        role = self.base.believed_role
        if role is not None and role != self._last_role:
            stream.log("/bt/status/carry_role", rr.StateChange(state=role))
            self._last_role = role


def _u32(colour: tuple[float, ...]) -> int:
    r, g, b = (int(round(255 * c)) for c in colour[:3])
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


def object_reach_m(world: World) -> float:
    """How far ahead of the palms' midpoint the partner holds the carried object, m (what the robot is told)."""
    return world.carry.length_m - HANDLE_DEPTH_M / 2 - (world.partner.grip_from_end_m if world.partner else 0.0)
