"""Fake twins of the ports: a head-and-stereo robot that renders textured patches by ray casting.

Small enough to read, real enough that the perception skills work on its images: the patches are
planar, textured rectangles standing upright on a plain background; the head turns towards its
command at a finite rate per tick, as a position servo would.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from behaviours.ports import ArmSide, ImageFeatures, StereoFrame
from skills.control.dynamics import JointState
from skills.transforms import transform_from
from skills.vision.camera import PinholeIntrinsics, StereoCalibration

HEAD_ORIGIN_BASE = np.array([0.05, 0.0, 1.35])
CAMERA_FORWARD_M = 0.1
HEAD2CAM_ROTATION = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: cam axes in head frame


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass
class TexturedPatch:
    """An upright rectangle facing the robot (normal -x), centred at ``centre_base``."""

    centre_base: np.ndarray
    width_m: float = 0.1
    height_m: float = 0.12
    seed: int = 0
    texture: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.seed)
        blocks = rng.integers(0, 256, size=(12, 10, 3)).astype(np.uint8)
        self.texture = np.kron(blocks, np.ones((8, 8, 1), np.uint8))  # 96 x 80 texels


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now_s(self) -> float:
        return self.t


class FakeHead:
    """A pan/tilt servo reaching its command at ``rate_rad_per_tick``."""

    def __init__(self, pan: float = 0.0, tilt: float = 0.5, rate_rad_per_tick: float = 0.2) -> None:
        self.position = np.array([pan, tilt], dtype=float)
        self.target = self.position.copy()
        self.rate = rate_rad_per_tick
        self.commands: list[tuple[float, float]] = []

    def joint_state(self) -> JointState:
        return JointState(self.position.copy(), np.zeros(2), np.zeros(2))

    def limits(self):
        return ((-1.5, 1.5), (-0.5, 1.3))

    def set_target(self, pan_rad: float, tilt_rad: float) -> None:
        (p0, p1), (t0, t1) = self.limits()
        self.target = np.array([np.clip(pan_rad, p0, p1), np.clip(tilt_rad, t0, t1)])
        self.commands.append((pan_rad, tilt_rad))

    def advance(self) -> None:
        self.position += np.clip(self.target - self.position, -self.rate, self.rate)


class FakeStereo:
    """Ray-cast renderer of :class:`TexturedPatch` objects on a plain background."""

    def __init__(self, head: FakeHead, clock: FakeClock, patches: list[TexturedPatch], width: int = 320, height: int = 240, noise: float = 2.0, seed: int = 0):
        self.head, self.clock, self.patches = head, clock, patches
        self.intrinsics = PinholeIntrinsics.from_vertical_fov(width, height, 50.0)
        self.baseline = 0.09
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.captures = 0
        v, u = np.mgrid[0:height, 0:width]
        self._uv = np.column_stack((u.ravel(), v.ravel())).astype(float)

    def left2base(self) -> np.ndarray:
        pan, tilt = self.head.position
        head_rotation = _rotation_z(pan) @ _rotation_y(tilt)
        cyclops = HEAD_ORIGIN_BASE + head_rotation @ np.array([CAMERA_FORWARD_M, 0.0, 0.0])
        left = cyclops + head_rotation @ np.array([0.0, self.baseline / 2, 0.0])
        return transform_from(head_rotation @ HEAD2CAM_ROTATION, left)

    def _render(self, cam2base: np.ndarray) -> np.ndarray:
        k = self.intrinsics
        rays = self._uv.copy()
        directions = np.column_stack(((rays[:, 0] - k.cx) / k.fx, (rays[:, 1] - k.cy) / k.fy, np.ones(len(rays))))
        directions = directions @ cam2base[:3, :3].T
        origin = cam2base[:3, 3]
        image = np.full((len(rays), 3), 150.0)
        depth = np.full(len(rays), np.inf)
        for patch in self.patches:
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (patch.centre_base[0] - origin[0]) / directions[:, 0]
            hit = origin + directions * s[:, None]
            local_y = (hit[:, 1] - patch.centre_base[1]) / patch.width_m + 0.5  # 0..1 across, +y left
            local_z = 0.5 - (hit[:, 2] - patch.centre_base[2]) / patch.height_m  # 0..1 downwards
            inside = (s > 0) & (s < depth) & (local_y >= 0) & (local_y < 1) & (local_z >= 0) & (local_z < 1)
            th, tw, _ = patch.texture.shape
            rows = np.clip((local_z[inside] * th).astype(int), 0, th - 1)
            cols = np.clip(((1 - local_y[inside]) * tw).astype(int), 0, tw - 1)
            image[inside] = patch.texture[rows, cols]
            depth[inside] = s[inside]
        image += self.rng.normal(0.0, self.noise, image.shape)
        return np.clip(image, 0, 255).astype(np.uint8).reshape(k.height, k.width, 3)

    def calibration(self) -> StereoCalibration:
        return StereoCalibration(self.intrinsics, self.baseline, self.left2base())

    def capture(self) -> StereoFrame:
        self.captures += 1
        left2base = self.left2base()
        right2base = left2base.copy()
        right2base[:3, 3] += left2base[:3, 0] * self.baseline
        calibration = StereoCalibration(self.intrinsics, self.baseline, left2base)
        return StereoFrame(self.clock.now_s(), self._render(left2base), self._render(right2base), calibration)


class FakeRobot:
    """Head, stereo pair and clock; no arms (the look task does not move them)."""

    def __init__(self, patches: list[TexturedPatch], pan: float = 0.0, tilt: float = 0.5, **stereo_options) -> None:
        self.clock = FakeClock()
        self.head = FakeHead(pan, tilt)
        self.stereo = FakeStereo(self.head, self.clock, patches, **stereo_options)
        self.arms: dict[ArmSide, object] = {}

    def advance(self, dt: float = 1.0 / 30.0) -> None:
        self.head.advance()
        self.clock.t += dt


class FakeRecorder:
    """Keeps every call, so tests can assert what a behaviour streamed."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple]] = []

    def names(self) -> list[str]:
        return [name for name, _ in self.calls]

    def log_stereo(self, frame: StereoFrame) -> None:
        self.calls.append(("log_stereo", (frame.stamp_s,)))

    def log_image_features(self, camera: str, features: ImageFeatures) -> None:
        self.calls.append(("log_image_features", (camera, len(features.uv))))

    def log_points(self, path: str, points_base, labels=()) -> None:
        self.calls.append(("log_points", (path, len(points_base))))

    def log_scalar(self, name: str, value: float) -> None:
        self.calls.append(("log_scalar", (name, value)))

    def log_text(self, path: str, text: str, level: str = "INFO") -> None:
        self.calls.append(("log_text", (path, text, level)))

    def log_arrows(self, path: str, origins_base, vectors_base) -> None:
        self.calls.append(("log_arrows", (path, len(origins_base))))

    def log_histogram(self, name: str, values) -> None:
        self.calls.append(("log_histogram", (name, len(values))))


class FakeCarryReports:
    """The ``Base.report_carry`` port: keeps every report, and the latest wrench and role as the simulator would."""

    def __init__(self) -> None:
        self.reports: list[tuple[np.ndarray | None, str | None]] = []
        self.believed_wrench: np.ndarray | None = None
        self.believed_role: str | None = None

    def report_carry(self, wrench=None, role=None) -> None:
        self.reports.append((None if wrench is None else np.array(wrench, float), role))
        if wrench is not None:
            self.believed_wrench = np.array(wrench, float)
        if role is not None:
            self.believed_role = role
