"""The Protocols behaviours need from the world: a robot, a recorder and a clock.

``app/sim`` implements them on PyBullet and ``app/telemetry`` on Rerun; tests implement fakes.
Behaviours receive them in ``setup(robot=..., recorder=...)`` (the py_trees way), never in
``__init__``, so a tree can be built and printed with no simulator.

Ground truth (true poses, segmentation masks) is deliberately absent: it lives behind the
simulator's evaluation interface and never reaches a decision.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from skills.control.dynamics import ArmDynamics, Controller, JointState
from skills.vision.camera import StereoCalibration

__all__ = [
    "ArmSide",
    "JointState",
    "StereoFrame",
    "Clock",
    "Arm",
    "Head",
    "StereoCamera",
    "Base",
    "Robot",
    "Recorder",
    "ImageFeatures",
    "require_ports",
]


def require_ports(owner: str, kwargs: Mapping[str, Any], *names: str) -> tuple[Any, ...]:
    """The ports ``names`` from a behaviour's ``setup(**kwargs)``, in that order.

    Raises ``KeyError`` naming the behaviour ``owner`` and the first missing port, so a tree set up
    without its middleware fails at ``setup()`` rather than at its first tick.
    """
    missing = [name for name in names if name not in kwargs]
    if missing:
        raise KeyError(f"{owner}: setup() needs the {missing[0]!r} port")
    return tuple(kwargs[name] for name in names)


class ArmSide(str, Enum):
    """Which arm: the robot's own left or right."""

    LEFT = "left"
    RIGHT = "right"


@dataclass(frozen=True)
class StereoFrame:
    """One synchronous capture of the rectified stereo pair.

    Attributes
    ----------
    stamp_s : float
        Simulated time of the capture, s.
    left, right : ndarray, shape (height, width, 3), uint8
        RGB images, with the rig's pixel noise.
    calibration : StereoCalibration
        Intrinsics, baseline and the left camera's pose in the base frame at capture time (from
        the head's joint encoders).
    """

    stamp_s: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    calibration: StereoCalibration


@dataclass(frozen=True)
class ImageFeatures:
    """2-D features to draw over one camera image, coloured by a state label."""

    uv: NDArray[np.float64]
    labels: Sequence[str] = field(default_factory=tuple)


class Clock(Protocol):
    def now_s(self) -> float:
        """Simulated time since the start of the run, s."""
        ...


class Arm(Protocol):
    """One 7-DOF torque-controlled arm with a wrist force/torque sensor and a hand."""

    @property
    def side(self) -> ArmSide: ...

    @property
    def joint_names(self) -> tuple[str, ...]: ...

    @property
    def dynamics(self) -> ArmDynamics:
        """The arm's rigid-body model, for controllers."""
        ...

    def joint_state(self) -> JointState: ...

    def set_controller(self, controller: Controller) -> None:
        """Run ``controller`` at the control rate from the next physics step on."""
        ...

    def hand2base(self) -> NDArray[np.float64]:
        """Pose (4, 4) of the hand in the base frame, from joint encoders and the kinematic model."""
        ...

    def wrist_wrench(self) -> NDArray[np.float64]:
        """Force (N) and moment (N m) the arm exerts on the hand, (6,), in the wrist frame, with noise."""
        ...

    def set_gripper(self, opening_m: float) -> None:
        """Command the two-finger gripper to an opening between the fingers, m."""
        ...


class Head(Protocol):
    """The position-controlled pan/tilt head that carries the stereo pair."""

    def joint_state(self) -> JointState:
        """Pan and tilt, in that order."""
        ...

    def limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((pan_min, pan_max), (tilt_min, tilt_max)) in rad."""
        ...

    def set_target(self, pan_rad: float, tilt_rad: float) -> None:
        """Servo to this pan and tilt; clipped to the limits."""
        ...


class StereoCamera(Protocol):
    def capture(self) -> StereoFrame:
        """Render both cameras now. Costly (milliseconds): capture once per tick at most."""
        ...

    def calibration(self) -> StereoCalibration:
        """The pair's calibration at the head's current pose, from its encoders; renders nothing."""
        ...


class Base(Protocol):
    """A planar holonomic base (x, y, yaw) with a waist joint, on robots that have one (``Robot.base``).

    Poses are in the odometry frame: the floor frame the robot started in (x forward, y left, z up).
    On a mobile robot ``Arm.hand2base`` answers in this frame too.
    """

    def pose(self) -> NDArray[np.float64]:
        """(x m, y m, yaw rad) of the base in the odometry frame, from the base's joint encoders."""
        ...

    def velocity(self) -> NDArray[np.float64]:
        """(vx m/s, vy m/s, yaw rate rad/s) in the base's own frame, from the encoders."""
        ...

    def set_velocity(self, vx_m_s: float, vy_m_s: float, yaw_rate_rad_s: float) -> None:
        """Servo to this velocity, given in the base's own frame; clipped to the hardware limits."""
        ...

    def stop(self) -> None:
        """Servo to zero velocity."""
        ...

    def waist(self) -> float:
        """The waist (``torso_yaw``) angle, rad."""
        ...

    def set_waist(self, angle_rad: float) -> None:
        """Servo the waist to this angle; clipped to its limits."""
        ...

    def joint_positions(self) -> Mapping[str, float]:
        """Every movable joint of the robot by URDF name (rad or m), for the kinematic model."""
        ...

    @property
    def kinematics(self):
        """The robot's kinematic model (:class:`skills.motion.kinematics.UrdfKinematics`, pure numpy)."""
        ...

    def report_carry(self, wrench: NDArray[np.float64] | None = None, role: str | None = None) -> None:
        """What the carrying behaviours believe now, for the adapter's own telemetry beside its ground truth.

        ``wrench``: the interaction wrench (fx N, fy N, mz N m) in the base's own frame, tared and
        filtered, (3,); ``role``: ``idle``, ``follower``, ``leader`` or ``stopped``. Either may be
        None: unchanged. The simulator learns the robot's beliefs only this way, never from the
        blackboard.
        """
        ...


class Robot(Protocol):
    """Everything a behaviour may sense or command.

    A robot on a mobile base also has ``base`` (a :class:`Base`); behaviours that need one read it
    with ``getattr(robot, "base", None)`` so fixed robots and their fakes need not declare it.
    """

    @property
    def arms(self) -> Mapping[ArmSide, Arm]: ...

    @property
    def head(self) -> Head: ...

    @property
    def stereo(self) -> StereoCamera: ...

    @property
    def clock(self) -> Clock: ...


class Recorder(Protocol):
    """Typed telemetry calls behaviours may make. Paths follow DESIGN.md's table."""

    def log_stereo(self, frame: StereoFrame) -> None:
        """Both images of a capture, under the pinholes, at ``/world/camera/{left,right}/image``."""
        ...

    def log_image_features(self, camera: str, features: ImageFeatures) -> None:
        """2-D features over ``/world/camera/<camera>/image``."""
        ...

    def log_points(self, path: str, points_base: NDArray[np.float64], labels: Sequence[str] = ()) -> None:
        """3-D points (n, 3) in the base frame under ``/world/<path>``."""
        ...

    def log_scalar(self, name: str, value: float) -> None:
        """One sample of ``/metrics/<name>``."""
        ...

    def log_text(self, path: str, text: str, level: str = "INFO") -> None:
        """A line in the text log ``/log/<path>``."""
        ...

    def log_arrows(self, path: str, origins_base: NDArray[np.float64], vectors_base: NDArray[np.float64]) -> None:
        """Arrows (n, 3) in the base frame under ``/world/<path>`` (e.g. an estimated motion)."""
        ...

    def log_histogram(self, name: str, values: NDArray[np.float64]) -> None:
        """A bar chart at ``/histograms/<name>``."""
        ...
