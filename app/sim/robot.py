"""The robot adapter: :mod:`behaviours.ports` ``Robot``, ``Arm``, ``Head``, ``StereoCamera``, ``Clock`` on PyBullet.

Ground truth (segmentation, depth, true poses) is kept out of these classes' public API; the
stereo camera hands its extra render outputs to :class:`app.sim.evaluation.GroundTruth` through a
private record.
"""

from __future__ import annotations

import contextlib
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Iterator, Mapping

import cv2
import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from scipy.special import ndtri

from app.params import HeadParams
from app.sim.kinematics import UrdfKinematics
from app.sim.render import RENDERERS, TINY_BACKGROUND_RGB, prepare_egl_draw, quiet_stdout
from app.sim.scene import RobotModel
from app.sim.urdf_model import FINGER_TRAVEL, arm_joint_names, finger_joint_names
from app.world import StereoRig, WristSensor
from behaviours.ports import ArmSide, JointState, StereoFrame
from skills.control.dynamics import Controller
from skills.vision.camera import PinholeIntrinsics, StereoCalibration

GRIPPER_FORCE_N = 20.0
#: Camera axes (x right, y down, z forward) in the camera-mount frame (x forward, y left, z up).
CV_IN_MOUNT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
#: Pixel offset of TinyRenderer relative to the ideal pinhole with the principal point at the
#: image centre ((w-1)/2, (h-1)/2), measured from the centroids of rendered spheres at 320x240 and
#: 640x480 (tests/sim/test_stereo.py re-measures it): TinyRenderer samples pixels at their corners.
RENDER_OFFSET_U_PX = 0.5
RENDER_OFFSET_V_PX = -0.5
#: (u, v) offset of each rasteriser's pixels from the ideal pinhole, px: OpenGL (EGL) samples pixel centres, measured as
#: TinyRenderer's (tests/sim/test_stereo.py).
RENDER_OFFSET_PX = {"tiny": (RENDER_OFFSET_U_PX, RENDER_OFFSET_V_PX), "egl": (0.0, 0.0)}
#: Light direction of the EGL renderer (world frame, z up): TinyRenderer's own default for a z-up world.
_TINY_LIGHT_Z_UP = np.array([-50.0, 30.0, 100.0])
EGL_LIGHT_DIRECTION = tuple((_TINY_LIGHT_Z_UP / np.linalg.norm(_TINY_LIGHT_Z_UP)).tolist())  # unit length: the plugin
# draws consistently only with a unit vector (a longer one lets the previous view's lighting through)
#: The EGL plugin's segmentation value where no body was drawn (24 bits of ones).
SEGMENTATION_EMPTY_EGL = (1 << 24) - 1
#: The thread drawing the cameras' next float pixel noise while the simulation goes on (``render.noise_prefetch``):
#: numpy fills the samples without the interpreter lock, so they are drawn on the other core.
_NOISE_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="camera-noise")


class NoiseStream:
    """The camera's float32 standard normal samples scaled by ``std``, in the order its generator draws them, drawn a
    stereo pair ahead on a background thread.

    A generator's float32 normals drawn as one block of n + m are the same numbers as a draw of n followed by one of
    m (numpy fills them one after the other), so taking them from blocks drawn ahead gives every image the noise
    it would get drawn at the call: the same pixels, drawn while the main thread steps physics and control.

    Parameters
    ----------
    rng : numpy.random.Generator
        The camera's own stream (nothing else draws from it).
    std : float
        The noise's standard deviation, grey levels.
    prefetch : bool
        Draw the next block ahead after each take; False draws at the call (the old path).
    """

    def __init__(self, rng: np.random.Generator, std: float, prefetch: bool, ahead_images: int = 0) -> None:
        self._rng = rng
        self._std = np.float32(std)
        self._prefetch = prefetch
        self._buffer = np.zeros(0, np.float32)  # samples drawn and not yet taken, already scaled
        self._ahead: Future | None = None
        self._block = 0  # samples per block drawn ahead: the last stereo pair's
        #: ``render.noise_ahead_images``: this many images' samples queued ahead, one draw per image (0: the pair block).
        self._ahead_images = ahead_images if prefetch else 0
        self._queue: deque[Future] = deque()  # the queued draws, oldest first (one thread runs them in order)

    def _draw(self, n: int) -> NDArray[np.float32]:
        noise = self._rng.standard_normal(n, dtype=np.float32)
        noise *= self._std
        return noise

    def take(self, shape: tuple[int, ...]) -> NDArray[np.float32]:
        """The next ``prod(shape)`` samples, scaled, as a float32 array of ``shape`` (e.g. (h, w, 3)) the caller may
        write (no later take shares its memory)."""
        n = int(np.prod(shape))
        if self._ahead_images:
            return self._take_queued(n, shape)
        if len(self._buffer) < n and self._ahead is not None:
            self._buffer = np.concatenate((self._buffer, self._ahead.result()))  # the block drawn ahead comes first
            self._ahead = None
        if len(self._buffer) < n:
            self._buffer = np.concatenate((self._buffer, self._draw(n - len(self._buffer))))
        noise, self._buffer = self._buffer[:n].reshape(shape), self._buffer[n:]
        self._block = max(self._block, 2 * n)  # a stereo pair of images this size
        if self._prefetch and self._ahead is None and len(self._buffer) < n:
            self._ahead = _NOISE_POOL.submit(self._draw, self._block)
        return noise

    def _take_queued(self, n: int, shape: tuple[int, ...]) -> NDArray[np.float32]:
        """:meth:`take` from per-image draws queued ahead: every draw runs on the one background thread in the order it
        was queued, so the samples come in the generator's order (the same numbers as one block or a draw at the call);
        a capture waits only for its own image's draw, and a burst of captures takes from the stock."""
        parts = [self._buffer] if len(self._buffer) else []
        have = len(self._buffer)
        while have < n:
            if not self._queue:
                self._queue.append(_NOISE_POOL.submit(self._draw, n - have))
            part = self._queue.popleft().result()
            parts.append(part)
            have += len(part)
        block = parts[0] if len(parts) == 1 else np.concatenate(parts)
        noise, self._buffer = block[:n].reshape(shape), block[n:]
        while len(self._queue) < self._ahead_images:
            self._queue.append(_NOISE_POOL.submit(self._draw, n))
        return noise


class BodyState:
    """Joint positions and velocities of every movable joint, read once per physics step."""

    def __init__(self, client: int, model: RobotModel, lean: bool = False) -> None:
        self.client = client
        self.model = model
        #: ``control.lean_step``: the joint states split by comprehension (the same floats, fewer temporaries).
        self.lean = lean
        self._indices = model.movable_indices
        self._position: NDArray[np.float64] | None = None
        self._velocity: NDArray[np.float64] | None = None
        self._position_list: list[float] = []
        self._velocity_list: list[float] = []
        self.dof = {name: k for k, name in enumerate(model.movable)}
        #: Counts invalidations: a value computed from the state is current while the generation it was computed at is.
        self.generation = 0

    def invalidate(self) -> None:
        self._position = None
        self.generation += 1

    def _read(self) -> None:
        # One batched call per physics step; zip(*) splits the per-joint tuples without a Python loop per field.
        states = pb.getJointStates(self.model.body, self._indices, physicsClientId=self.client)
        if self.lean:  # two comprehensions: no transposed tuple of the reaction wrenches (the same floats)
            positions, velocities = [s[0] for s in states], [s[1] for s in states]
        else:
            positions, velocities = tuple(zip(*states))[:2]
        self._position_list, self._velocity_list = list(positions), list(velocities)
        self._position = np.array(positions)
        self._velocity = np.array(velocities)

    @property
    def position(self) -> NDArray[np.float64]:
        if self._position is None:
            self._read()
        return self._position  # type: ignore[return-value]

    @property
    def position_list(self) -> list[float]:
        """The positions as a plain list (for PyBullet's dynamics calls); do not modify."""
        if self._position is None:
            self._read()
        return self._position_list

    @property
    def velocity_list(self) -> list[float]:
        """The velocities as a plain list; do not modify."""
        if self._position is None:
            self._read()
        return self._velocity_list

    @property
    def velocity(self) -> NDArray[np.float64]:
        if self._position is None:
            self._read()
        return self._velocity  # type: ignore[return-value]

    def positions_by_name(self) -> dict[str, float]:
        return dict(zip(self.model.movable, self.position.tolist()))


class SimArmDynamics:
    """``ArmDynamics`` of one arm from PyBullet's inverse dynamics of the whole body.

    The other joints stay at their current positions with zero velocity and acceleration.
    Plain lists only (FACTS: numpy arrays segfault these calls), built and read element-wise: at
    ~20 movable joints that is cheaper than numpy's fancy indexing and conversions.

    With :meth:`share_with` the arms of one body share their inverse-dynamics calls: an
    ``inverse_dynamics`` call also gives every peer arm moving at its measured velocity with zero
    acceleration, which is that peer's ``bias`` for this physics step. The arms are disjoint chains
    hanging off joints held at rest (zero velocity and acceleration in every call), so one arm's
    torques do not depend on another's motion and the shared call returns what separate calls
    would: the same recursive Newton-Euler operations on each chain.
    """

    #: :class:`skills.control.computed_torque.ComputedTorqueController` may hand the acceleration as a plain list.
    accepts_list_acceleration = True

    def __init__(self, state: BodyState, dofs: list[int],
                 joint_limits: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None) -> None:
        self._state = state
        #: The arm's joints' (lower, upper) limits (n,) rad, from the URDF (the reach controller's soft limits while compliant).
        self.joint_limits = joint_limits
        self._dofs = np.asarray(dofs)
        self._dof_list = [int(k) for k in dofs]
        first = self._dof_list[0]
        if self._dof_list != list(range(first, first + len(self._dof_list))):
            raise ValueError(f"an arm's joints must be consecutive movable joints, got dofs {self._dof_list}")
        self._first, self._end = first, first + len(self._dof_list)
        self._zero_list = [0.0] * len(state.model.movable)
        self._peers: list[SimArmDynamics] = []
        self._shared_bias: tuple[int, NDArray[np.float64]] | None = None  # (state generation, h) left by a peer's call

    def share_with(self, peers: list["SimArmDynamics"]) -> None:
        """Share inverse-dynamics calls with the other arms ``peers`` of the same body (see the class docstring)."""
        if any(p._state is not self._state or (p._first < self._end and self._first < p._end) for p in peers if p is not self):
            raise ValueError("peers must be other arms (disjoint joints) of the same body state")
        self._peers = [p for p in peers if p is not self]

    def _is_state(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> bool:
        """Whether (q, qd) (n,) are this arm's measured state of the current physics step."""
        # Plain-list comparison: exact, and ~8x cheaper than np.array_equal on 7 entries (this runs every control step).
        first, end, state = self._first, self._end, self._state
        return q.tolist() == state.position_list[first:end] and qd.tolist() == state.velocity_list[first:end]

    @property
    def n_joints(self) -> int:
        return len(self._dofs)

    def _full(self, base: list[float], arm: NDArray[np.float64]) -> list[float]:
        """``base`` (every movable joint) with this arm's entries replaced by ``arm`` (n,): an array, or a list of floats."""
        middle = arm if type(arm) is list else np.asarray(arm, dtype=float).tolist()
        return base[:self._first] + middle + base[self._end:]

    def inverse_dynamics(self, q: NDArray[np.float64], qd: NDArray[np.float64], qdd: NDArray[np.float64]) -> NDArray[np.float64]:
        if not self._peers or not self._is_state(q, qd):
            return self._inverse_dynamics(q, qd, self._full(self._zero_list, qdd))
        state = self._state
        velocity = list(self._zero_list)
        measured = state.velocity_list
        for arm in (self, *self._peers):
            velocity[arm._first:arm._end] = measured[arm._first:arm._end]
        torque = pb.calculateInverseDynamics(state.model.body, state.position_list, velocity, self._full(self._zero_list, qdd),
                                             physicsClientId=state.client)
        for peer in self._peers:
            peer._shared_bias = (state.generation, np.array(torque[peer._first:peer._end]))
        return np.array(torque[self._first:self._end])

    def bias(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """``h(q, qd)`` (n,) N m: Coriolis, centrifugal and gravity torques (inverse dynamics at zero acceleration)."""
        shared = self._shared_bias
        if shared is not None and shared[0] == self._state.generation and self._is_state(q, qd):
            return shared[1].copy()
        return self._inverse_dynamics(q, qd, self._zero_list)

    def _inverse_dynamics(self, q: NDArray[np.float64], qd: NDArray[np.float64], acceleration: list[float]) -> NDArray[np.float64]:
        torque = pb.calculateInverseDynamics(self._state.model.body, self._full(self._state.position_list, q),
                                             self._full(self._zero_list, qd), acceleration, physicsClientId=self._state.client)
        return np.array(torque[self._first:self._end])

    def mass_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        full = pb.calculateMassMatrix(self._state.model.body, self._full(self._state.position_list, q),
                                      physicsClientId=self._state.client)
        first, end = self._first, self._end
        return np.array([row[first:end] for row in full[first:end]])


class SimArm:
    """One torque-controlled iiwa arm with its wrist F/T sensor and two-finger gripper."""

    def __init__(self, side: ArmSide, state: BodyState, kinematics: UrdfKinematics, wrist: WristSensor,
                 rng: np.random.Generator) -> None:
        self._side = side
        self._state = state
        self._kinematics = kinematics
        self._client = state.client
        self._body = state.model.body
        self._names = arm_joint_names(side.value)
        self._dofs = [state.dof[name] for name in self._names]
        self._joint_indices = [state.model.joint_index[name] for name in self._names]
        self._fingers = [state.model.joint_index[name] for name in finger_joint_names(side.value)]
        self._wrist_joint = state.model.joint_index[f"{side.value}_wrist_ft"]
        infos = [pb.getJointInfo(self._body, j, physicsClientId=self._client) for j in self._joint_indices]
        limits = (np.array([info[8] for info in infos], dtype=float), np.array([info[9] for info in infos], dtype=float))
        self._dynamics = SimArmDynamics(state, self._dofs, limits)
        # The arm's movable joints are consecutive (SimArmDynamics checks it): a slice reads them without fancy indexing.
        self._span = slice(self._dofs[0], self._dofs[0] + len(self._dofs))
        self._controller: Controller | None = None
        self._torque = np.zeros(len(self._names))
        self._wrist = wrist
        self._force_bias = np.asarray(wrist.force_bias, dtype=float)
        self._torque_bias = np.asarray(wrist.torque_bias, dtype=float)
        self._rng = rng
        # Switch the default velocity motors off, or torque control does nothing (FACTS).
        pb.setJointMotorControlArray(self._body, self._joint_indices, pb.VELOCITY_CONTROL,
                                     forces=[0.0] * len(self._names), physicsClientId=self._client)
        pb.enableJointForceTorqueSensor(self._body, self._wrist_joint, True, physicsClientId=self._client)
        self.set_gripper(2 * FINGER_TRAVEL)

    # --- ports.Arm ---------------------------------------------------------------------------
    @property
    def side(self) -> ArmSide:
        return self._side

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def dynamics(self) -> SimArmDynamics:
        return self._dynamics

    @property
    def controller(self) -> Controller | None:
        return self._controller

    def joint_state(self) -> JointState:
        span = self._span
        return JointState(self._state.position[span].copy(), self._state.velocity[span].copy(), self._torque.copy())

    def set_controller(self, controller: Controller) -> None:
        self._controller = controller

    def hand2base(self) -> NDArray[np.float64]:
        """Pose of the palm's outer face (link ``<side>_palm``, z along the approach direction)."""
        return self._kinematics.link_pose(f"{self._side.value}_palm", self._state.positions_by_name())

    def hand_pose_at(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pose (4, 4) of the palm's outer face with this arm's joints at ``q`` (n,) rad, the rest of the robot as it is."""
        positions = self._state.positions_by_name()
        positions.update(zip(self._names, np.asarray(q, dtype=float).tolist()))
        return self._kinematics.link_pose(f"{self._side.value}_palm", positions)

    def wrist2base(self) -> NDArray[np.float64]:
        """Pose of the F/T sensor frame (link ``<side>_hand`` at the flange)."""
        return self._kinematics.link_pose(f"{self._side.value}_hand", self._state.positions_by_name())

    def _exact_wrist_wrench(self) -> NDArray[np.float64]:
        """The exact wrench the arm exerts on the hand in the wrist frame (force N, moment N m about the flange).

        Ground truth: read by :meth:`app.sim.evaluation.GroundTruth.wrist_wrench`, never by the robot's ports.
        """
        reaction = pb.getJointState(self._body, self._wrist_joint, physicsClientId=self._client)[2]
        # With JOINT_FEEDBACK_IN_JOINT_FRAME PyBullet reports the wrench the parent (link 7) applies to
        # the child (the hand) in the joint (= hand) frame, moments about the joint (checked against
        # the hand's weight at several wrist orientations in tests/sim/test_wrist.py).
        return np.asarray(reaction, dtype=float)

    def wrist_wrench(self) -> NDArray[np.float64]:
        wrench = self._exact_wrist_wrench()
        wrench[:3] += self._force_bias + self._rng.normal(0.0, 1.0, 3) * self._wrist.force_noise_std
        wrench[3:] += self._torque_bias + self._rng.normal(0.0, 1.0, 3) * self._wrist.torque_noise_std
        return wrench

    def set_gripper(self, opening_m: float) -> None:
        half = float(np.clip(opening_m, 0.0, 2 * FINGER_TRAVEL)) / 2.0
        pb.setJointMotorControlArray(self._body, self._fingers, pb.POSITION_CONTROL, targetPositions=[half, half],
                                     forces=[GRIPPER_FORCE_N] * 2, physicsClientId=self._client)

    # --- stepping -------------------------------------------------------------------------------
    @property
    def joint_indices(self) -> list[int]:
        """PyBullet joint indices of the arm's joints, in order (for a caller that commands several arms in one call)."""
        return self._joint_indices

    def compute_torque(self, dt: float) -> list[float] | None:
        """Run the active controller on the current state for one step; its torques (n,) N m as a plain list, None without one.

        The caller commands them (:meth:`apply_controller`, or one batched call for every arm).
        """
        if self._controller is None:
            return None
        if self._state.lean:
            # The controller's own view of this step's state (read-only slices of arrays replaced, never written, at the
            # next read; the last torque is replaced each step too): no copies.
            span = self._span
            state = JointState(self._state.position[span], self._state.velocity[span], self._torque)
        else:
            state = self.joint_state()
        torque = np.asarray(self._controller.step(state, dt), dtype=float)
        self._torque = torque
        return torque.tolist()

    def apply_controller(self, dt: float) -> None:
        """Run the active controller on the current state and command its torques for one step."""
        torque = self.compute_torque(dt)
        if torque is not None:
            pb.setJointMotorControlArray(self._body, self._joint_indices, pb.TORQUE_CONTROL, forces=torque,
                                         physicsClientId=self._client)


class SimHead:
    """The position-servoed pan/tilt head."""

    def __init__(self, state: BodyState, params: HeadParams) -> None:
        self._state = state
        self._params = params
        model = state.model
        self._joints = [model.joint_index["head_pan"], model.joint_index["head_tilt"]]
        self._dofs = [state.dof["head_pan"], state.dof["head_tilt"]]
        limits = []
        for j in self._joints:
            info = pb.getJointInfo(model.body, j, physicsClientId=state.client)
            limits.append((float(info[8]), float(info[9])))
        self._limits = (limits[0], limits[1])
        self._command = np.zeros(2)

    def joint_state(self) -> JointState:
        return JointState(self._state.position[self._dofs].copy(), self._state.velocity[self._dofs].copy(), np.zeros(2))

    def limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self._limits

    def target(self) -> NDArray[np.float64]:
        return self._command.copy()

    def set_target(self, pan_rad: float, tilt_rad: float) -> None:
        pan = float(np.clip(pan_rad, *self._limits[0]))
        tilt = float(np.clip(tilt_rad, *self._limits[1]))
        self._command = np.array([pan, tilt])
        for joint, value in zip(self._joints, (pan, tilt)):
            pb.setJointMotorControl2(self._state.model.body, joint, pb.POSITION_CONTROL, targetPosition=value,
                                     force=self._params.max_force_nm, maxVelocity=self._params.max_velocity_rad_s,
                                     physicsClientId=self._state.client)


class SimClock:
    def __init__(self, control_hz: float) -> None:
        self.dt = 1.0 / control_hz
        self.steps = 0

    def now_s(self) -> float:
        return self.steps * self.dt


@dataclass(frozen=True)
class CaptureTruth:
    """What the renderer knows about one stereo capture (for :class:`GroundTruth`, never for behaviours).

    ``segmentation_*`` and ``depth_*`` are None unless the capture kept its truth (:attr:`SimStereo.keep_truth`).
    """

    stamp_s: float
    left2base: NDArray[np.float64]
    right2base: NDArray[np.float64]
    segmentation_left: NDArray[np.int32] | None  # body id per pixel, -1 where nothing was drawn
    segmentation_right: NDArray[np.int32] | None
    depth_left: NDArray[np.float64] | None  # metres along the optical axis
    depth_right: NDArray[np.float64] | None


#: Entries of the pixel-noise quantile table: one per value of 16 random bits.
NOISE_TABLE_SIZE = 1 << 16


def noise_table(std: float) -> NDArray[np.int16]:
    """Rounded normal quantiles (``NOISE_TABLE_SIZE``,) of standard deviation ``std``, grey levels.

    Indexed by uniform 16-bit integers they draw rounded normal noise: the distribution of
    ``rint(std * N(0, 1))`` to within 2^-16 in probability, without a float sample per pixel.
    """
    quantiles = (np.arange(NOISE_TABLE_SIZE) + 0.5) / NOISE_TABLE_SIZE
    return np.rint(std * ndtri(quantiles)).astype(np.int16)


def render_offset_px(rig: StereoRig, renderer: str) -> tuple[float, float]:
    """(u, v) offset of the renderer's pixels from the ideal pinhole, px: under EGL with ``render.egl_tiny_pixel_grid``
    the projection is shifted onto TinyRenderer's grid (:func:`projection_matrix`), so both have TinyRenderer's."""
    if renderer == "egl" and rig.render.egl_tiny_pixel_grid:
        return RENDER_OFFSET_PX["tiny"]
    return RENDER_OFFSET_PX[renderer]


def projection_matrix(rig: StereoRig, renderer: str, width_px: int, height_px: int) -> list[float]:
    """The OpenGL projection (16 floats, column-major) of a ``width_px`` x ``height_px`` image with the rig's field of
    view; under EGL with ``render.egl_tiny_pixel_grid`` shifted by TinyRenderer's offset less OpenGL's, so OpenGL's
    pixel centres fall where TinyRenderer samples (its pixel corners) and both draw the same pixel grid."""
    # pybullet's computeProjectionMatrixFOV (the OpenGL perspective), computed here: it needs no physics client.
    f = 1.0 / np.tan(np.radians(rig.fovy_deg) / 2.0)
    near, far = rig.near, rig.far
    projection = [f * height_px / width_px, 0.0, 0.0, 0.0, 0.0, f, 0.0, 0.0, 0.0, 0.0, (far + near) / (near - far), -1.0,
                  0.0, 0.0, 2.0 * far * near / (near - far), 0.0]
    if renderer == "egl" and rig.render.egl_tiny_pixel_grid:
        (tu, tv), (eu, ev) = RENDER_OFFSET_PX["tiny"], RENDER_OFFSET_PX["egl"]
        # x_ndc += 2 du / w and y_ndc -= 2 dv / h (image v grows downwards): entries (0, 2) and (1, 2), times w_clip = -z.
        projection[8] -= 2.0 * (tu - eu) / width_px
        projection[9] += 2.0 * (tv - ev) / height_px
    return projection


def sim_intrinsics(rig: StereoRig, renderer: str = "tiny", size_px: tuple[int, int] | None = None) -> PinholeIntrinsics:
    """Intrinsics matching the renderer's output for the rig (principal point corrected by its render offset);
    ``size_px`` (width, height): of an image of that size with the rig's field of view (default the rig's size)."""
    width, height = size_px if size_px is not None else (rig.width_px, rig.height_px)
    ideal = PinholeIntrinsics.from_vertical_fov(width, height, rig.fovy_deg)
    du, dv = render_offset_px(rig, renderer)
    return PinholeIntrinsics(ideal.width, ideal.height, ideal.fx, ideal.fy, ideal.cx + du, ideal.cy + dv)


@dataclass(frozen=True)
class BodyPose:
    """One body's base pose and velocity and its movable joints' positions and velocities at one instant."""

    body: int
    position: tuple[float, ...]  # (3,) m
    orientation: tuple[float, ...]  # (4,) quaternion x, y, z, w
    velocity: tuple[tuple[float, ...], tuple[float, ...]]  # linear m/s, angular rad/s
    joints: tuple[tuple[float, float], ...]  # (position, velocity) per entry of the body's movable joints


class SceneSnapshots:
    """Poses of every body of a client at chosen instants, and rendering the scene as it was at one of them.

    A past scene is drawn in the physics client itself: the bodies that moved since are set back,
    drawn, and set forward to the exact state they had (positions and velocities, bit for bit);
    a body that did not move is not touched, so a still scene renders with no reset at all.
    """

    def __init__(self, client: int) -> None:
        self._client = client
        self._movable: dict[int, list[int]] = {}

    def _joints_of(self, body: int) -> list[int]:
        if body not in self._movable:
            n = pb.getNumJoints(body, physicsClientId=self._client)
            self._movable[body] = [j for j in range(n)
                                   if pb.getJointInfo(body, j, physicsClientId=self._client)[2] != pb.JOINT_FIXED]
        return self._movable[body]

    def take(self) -> tuple[BodyPose, ...]:
        """Every body's :class:`BodyPose` now."""
        c = self._client
        poses = []
        for index in range(pb.getNumBodies(physicsClientId=c)):
            body = pb.getBodyUniqueId(index, physicsClientId=c)
            position, orientation = pb.getBasePositionAndOrientation(body, physicsClientId=c)
            joints = self._joints_of(body)
            states = pb.getJointStates(body, joints, physicsClientId=c) if joints else []
            poses.append(BodyPose(body, tuple(position), tuple(orientation), pb.getBaseVelocity(body, physicsClientId=c),
                                  tuple((s[0], s[1]) for s in states)))
        return tuple(poses)

    def _apply(self, poses: list[BodyPose], reference: dict[int, BodyPose]) -> None:
        c = self._client
        for pose in poses:
            other = reference[pose.body]
            if (pose.position, pose.orientation) != (other.position, other.orientation) or pose.velocity != other.velocity:
                pb.resetBasePositionAndOrientation(pose.body, pose.position, pose.orientation, physicsClientId=c)
                pb.resetBaseVelocity(pose.body, *pose.velocity, physicsClientId=c)
            for joint, state, was in zip(self._joints_of(pose.body), pose.joints, other.joints):
                if state != was:
                    pb.resetJointState(pose.body, joint, state[0], state[1], physicsClientId=c)

    @contextlib.contextmanager
    def restored(self, past: tuple[BodyPose, ...]) -> Iterator[None]:
        """Within the block the bodies stand as in ``past`` (bodies created since stay where they are)."""
        now = {pose.body: pose for pose in self.take()}
        back = [pose for pose in past if pose.body in now]
        was = {pose.body: pose for pose in back}
        self._apply(back, now)
        try:
            yield
        finally:
            self._apply([now[body] for body in was], was)


class SimStereo:
    """The head's rectified stereo pair, rendered by the client's rasteriser, with the rig's frame rate and latency.

    The cameras expose at multiples of ``1 / rig.camera_hz`` of simulated time; :meth:`on_step`
    (called by the simulation after every physics step) keeps the scene's poses at each exposure.
    :meth:`capture` hands over the newest frame exposed at least ``rig.latency_frames`` periods
    ago, rendered then from those poses: the controller runs on at the control rate, and what the
    tree sees is one camera period old, as on the robot. Only captured frames are rendered.
    """

    def __init__(self, state: BodyState, kinematics: UrdfKinematics, rig: StereoRig, clock: SimClock,
                 rng: np.random.Generator, renderer: str = "tiny") -> None:
        self._state = state
        self._kinematics = kinematics
        self._rig = rig
        self._clock = clock
        self._rng = rng
        self.renderer = renderer
        self._renderer_id = RENDERERS[renderer]
        self.intrinsics = sim_intrinsics(rig, renderer)
        self._projections: dict[tuple[int, int], list[float]] = {}  # by image size (width, height)
        self.last_truth: CaptureTruth | None = None
        #: Render segmentation and depth with every capture for :class:`GroundTruth` (benches, tests); off, a capture
        #: skips the segmentation pass. Set through ``GroundTruth.record_captures``.
        self.keep_truth = False
        self._noise_table = noise_table(rig.pixel_noise_std)
        self._noise = NoiseStream(rng, rig.pixel_noise_std, rig.render.noise_prefetch, rig.render.noise_ahead_images)
        self._snapshots = SceneSnapshots(state.client)
        self._exposures: dict[int, tuple[BodyPose, ...]] = {}  # exposure index -> poses; the last latency + 1 kept
        self._next_exposure_step = 0
        self._drawn = False
        #: The render process drawing exposures beside control (:class:`app.sim.render_worker.RenderWorker`), or None.
        self.worker = None
        self._last_delivered: int | None = None  # the exposure the latest capture handed over
        # The plugin lights a view from the previous view's camera unless told where the light is: fixed, as TinyRenderer's.
        self._light = {"lightDirection": list(EGL_LIGHT_DIRECTION)} if renderer == "egl" else {}

    # --- frame timing ------------------------------------------------------------------------
    def exposure_step(self, index: int) -> int:
        """Control step at which exposure ``index`` (0, 1, ...) is taken."""
        return int(round(index * self._clock_hz / self._rig.camera_hz))

    @property
    def _clock_hz(self) -> float:
        return 1.0 / self._clock.dt

    def _exposure_at(self, step: int) -> int:
        """Index of the newest exposure at or before ``step``."""
        index = int(np.floor(step * self._rig.camera_hz / self._clock_hz + 1e-9))
        while self.exposure_step(index) > step:
            index -= 1
        while self.exposure_step(index + 1) <= step:
            index += 1
        return index

    def on_step(self) -> None:
        """Keep the scene's poses when the clock stands at an exposure; called before every physics step (and by
        :meth:`capture`), so exposure 0 is the world as it stood before the first step."""
        step = self._clock.steps
        if self._rig.latency_frames == 0 or step < self._next_exposure_step:
            return
        index = self._exposure_at(step)
        if self.exposure_step(index) == step and index not in self._exposures:
            self._exposures[index] = self._snapshots.take()
            for old in [k for k in self._exposures if k < index - self._rig.latency_frames]:
                del self._exposures[old]
            if self._streaming(index) and self.worker.can_draw(self._state.client, self._exposures[index]):
                self.worker.request(index, self._exposures[index])  # drawn on the other core while control goes on
        self._next_exposure_step = self.exposure_step(index + 1)

    def _streaming(self, index: int) -> bool:
        """Whether exposure ``index`` is drawn ahead by the worker: the tree captured within the last
        ``render.worker_prefetch_frames`` camera periods (simulated time: a capture every period consumes
        exposure ``index`` one period from now), so its frame will likely be asked for."""
        if self.worker is None or self._last_delivered is None or self.keep_truth:
            return False
        return index - self._last_delivered <= self._rig.latency_frames + self._rig.render.worker_prefetch_frames

    def delivered_exposure(self) -> int:
        """Index of the frame a capture now hands over: exposed ``latency_frames`` periods before the newest
        exposure; the first exposure (step 0, the world at rest before the run) until then."""
        return max(0, self._exposure_at(self._clock.steps) - self._rig.latency_frames)

    # --- rendering -----------------------------------------------------------------------------
    def camera_poses(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(left2base, right2base) in the OpenCV camera convention, from the head's joint state."""
        positions = self._state.positions_by_name()
        mount = self._kinematics.link_pose("head_camera_mount", {k: positions[k] for k in ("head_pan", "head_tilt")})
        offset = np.eye(4)
        offset[:3, :3] = CV_IN_MOUNT
        offset[1, 3] = self._rig.baseline / 2.0
        left = mount @ offset
        right = left.copy()
        right[:3, 3] += left[:3, 0] * self._rig.baseline
        return left, right

    def calibration(self) -> StereoCalibration:
        return StereoCalibration(self.intrinsics, self._rig.baseline, self.camera_poses()[0])

    def render_buffers(self, cam2base: NDArray[np.float64], segmentation: bool = True,
                       size_px: tuple[int, int] | None = None) -> tuple[object, object, object]:
        """The rasteriser's raw (rgba, zbuffer, segmentation) buffers for a camera at ``cam2base`` (4, 4).

        ``segmentation`` False skips the segmentation pass (its buffer is then meaningless). ``size_px`` (width,
        height): another image size with the same field of view (default the rig's).
        """
        view = np.linalg.inv(cam2base @ np.diag([1.0, -1.0, -1.0, 1.0]))
        rig = self._rig
        width, height = size_px if size_px is not None else (rig.width_px, rig.height_px)
        if (width, height) not in self._projections:
            self._projections[(width, height)] = projection_matrix(rig, self.renderer, width, height)
        projection = self._projections[(width, height)]

        def draw() -> tuple[object, object, object]:
            if self.renderer == "egl":
                prepare_egl_draw(self._state.client, width, height, rig.render.egl_scissor, rig.render.egl_shadow_map,
                                 TINY_BACKGROUND_RGB if rig.render.egl_tiny_background else None, rig.render.egl_nearest_textures,
                                 rig.render.egl_tiny_shading)
            return pb.getCameraImage(
                width, height, view.flatten(order="F").tolist(), projection, renderer=self._renderer_id,
                flags=0 if segmentation else pb.ER_NO_SEGMENTATION_MASK, shadow=0, physicsClientId=self._state.client,
                **self._light,
            )[2:]

        # The plugin prints its vendor on some drawings (from C): silenced (a few microseconds a drawing).
        with quiet_stdout() if self.renderer == "egl" else contextlib.nullcontext():
            if not self._drawn:
                # The plugin's first image of a client is drawn before its textures and lights are set up: discarded.
                draw()
                self._drawn = True
            return draw()

    def convert_buffers(self, rgba: object, zbuffer: object, segmentation: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image (h, w, 3) uint8, depth (h, w) m along the optical axis and body ids (h, w) from the raw buffers."""
        rig = self._rig
        shape = (rig.height_px, rig.width_px)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(shape + (4,))[:, :, :3]
        z = np.asarray(zbuffer, dtype=np.float64).reshape(shape)
        depth = rig.far * rig.near / (rig.far - (rig.far - rig.near) * z)
        labels = np.asarray(segmentation, dtype=np.int32).reshape(shape)
        if self.renderer == "egl":
            # The plugin writes the body id in the low 24 bits, all ones where nothing was drawn.
            labels = np.where(labels == SEGMENTATION_EMPTY_EGL, -1, labels)
        return rgb, depth, labels

    def _render(self, cam2base: NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.convert_buffers(*self.render_buffers(cam2base))

    def image(self, cam2base: NDArray[np.float64], size_px: tuple[int, int] | None = None) -> np.ndarray:
        """The camera's RGB image (h, w, 3) uint8 alone (no segmentation pass, no depth conversion); ``size_px``
        (width, height) as in :meth:`render_buffers`."""
        width, height = size_px if size_px is not None else (self._rig.width_px, self._rig.height_px)
        rgba = self.render_buffers(cam2base, segmentation=False, size_px=(width, height))[0]
        return np.asarray(rgba, dtype=np.uint8).reshape((height, width, 4))[:, :, :3]

    def noisy(self, rgb: np.ndarray) -> NDArray[np.uint8]:
        """``rgb`` (h, w, 3) uint8 with the rig's pixel noise (``render.noise`` chooses how it is drawn)."""
        std = self._rig.pixel_noise_std
        if std <= 0:
            return np.ascontiguousarray(rgb)
        if self._rig.render.noise == "table":
            index = np.frombuffer(self._rng.bytes(rgb.size * 2), dtype="<u2").reshape(rgb.shape)
            # rgb is integer, so rint(rgb + noise) = rgb + rint(noise); cv2.add saturates to 0..255.
            return cv2.add(np.ascontiguousarray(rgb), np.take(self._noise_table, index), dtype=cv2.CV_8U)
        # In place: the same float32 operations as rint(rgb + std * N), so the same pixels, with fewer temporaries.
        noise = self._noise.take(rgb.shape)
        noise += rgb
        np.rint(noise, out=noise)
        np.clip(noise, 0, 255, out=noise)
        return noise.astype(np.uint8)

    def viewer_frame(self) -> StereoFrame:
        """Both cameras' images now, noise-free, for the recording only, at ``viewer_scale`` of the cameras' size (its
        calibration's intrinsics scaled alike): the robot's noise stream and :attr:`last_truth` (the evaluation's
        capture) are left untouched, so a run's outcome is the same with or without it."""
        left2base, right2base = self.camera_poses()
        rig = self._rig
        size = (max(1, round(rig.width_px * rig.viewer_scale)), max(1, round(rig.height_px * rig.viewer_scale)))
        calibration = StereoCalibration(sim_intrinsics(rig, self.renderer, size), rig.baseline, left2base)
        left, right = self._pair(left2base, right2base, size)
        return StereoFrame(self._clock.now_s(), left, right, calibration)

    def _pair(self, left2base: NDArray[np.float64], right2base: NDArray[np.float64],
              size_px: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Both cameras' RGB images (h, w, 3) uint8 of the scene as it stands; with an idle render worker the right one
        is drawn there while this process draws the left (the same images, in one camera's wall time)."""
        ticket = None
        if self.worker is not None and self.worker.idle:
            poses = self._snapshots.take()
            if self.worker.can_draw(self._state.client, poses):
                ticket = self.worker.start_camera(poses, "right", size_px)
        left = self.image(left2base, size_px)
        right = self.image(right2base, size_px) if ticket is None else self.worker.finish_camera(ticket)[0]
        return left, right

    def _expose(self, stamp_s: float) -> tuple[np.ndarray, np.ndarray, NDArray[np.float64]]:
        """Render both cameras from the bodies' current poses; (left rgb, right rgb, left2base); sets :attr:`last_truth`."""
        left2base, right2base = self.camera_poses()
        if self.keep_truth:
            rgb_l, depth_l, seg_l = self._render(left2base)
            rgb_r, depth_r, seg_r = self._render(right2base)
            self.last_truth = CaptureTruth(stamp_s, left2base, right2base, seg_l, seg_r, depth_l, depth_r)
        else:
            rgb_l, rgb_r = self._pair(left2base, right2base)
            self.last_truth = CaptureTruth(stamp_s, left2base, right2base, None, None, None, None)
        return rgb_l, rgb_r, left2base

    def capture(self) -> StereoFrame:
        """The newest delivered frame (see the class docstring), stamped with its exposure time and the calibration then."""
        if self._rig.latency_frames == 0:
            rgb_l, rgb_r, left2base = self._expose(self._clock.now_s())
        else:
            self.on_step()  # an exposure due now (the next step would have kept it)
            index = max(k for k in self._exposures if k <= self.delivered_exposure())
            stamp = self.exposure_step(index) * self._clock.dt
            poses = self._exposures[index]
            self._last_delivered = index
            if self.worker is not None and not self.keep_truth and self.worker.can_draw(self._state.client, poses):
                drawn = self.worker.drawn(index, poses)  # drawn ahead, or drawn now while this process waits
                rgb_l, rgb_r, left2base = drawn.left, drawn.right, drawn.left2base
                self.last_truth = CaptureTruth(stamp, drawn.left2base, drawn.right2base, None, None, None, None)
            else:
                with self._snapshots.restored(poses):
                    self._state.invalidate()  # the head's encoders as they read at the exposure
                    try:
                        rgb_l, rgb_r, left2base = self._expose(stamp)
                    finally:
                        self._state.invalidate()
        calibration = StereoCalibration(self.intrinsics, self._rig.baseline, left2base)
        return StereoFrame(self.last_truth.stamp_s, self.noisy(rgb_l), self.noisy(rgb_r), calibration)


class SimRobot:
    """``behaviours.ports.Robot`` on PyBullet."""

    def __init__(self, arms: Mapping[ArmSide, SimArm], head: SimHead, stereo: SimStereo, clock: SimClock) -> None:
        self._arms = dict(arms)
        self._head = head
        self._stereo = stereo
        self._clock = clock

    @property
    def arms(self) -> Mapping[ArmSide, SimArm]:
        return self._arms

    @property
    def head(self) -> SimHead:
        return self._head

    @property
    def stereo(self) -> SimStereo:
        return self._stereo

    @property
    def clock(self) -> SimClock:
        return self._clock

