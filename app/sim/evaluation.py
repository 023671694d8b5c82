"""Ground truth of a simulation, for the runner's summary, the recorder and tests only.

Deliberately separate from the robot ports: nothing here may reach a behaviour's decision.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from app.sim.robot import CaptureTruth, SimArm, SimStereo
from app.sim.scene import Scene
from app.world import BoxObject, World
from behaviours.ports import ArmSide
from skills.transforms import matrix_from_quaternion_xyzw


@dataclass(frozen=True)
class ObjectPose:
    """True pose of an object in the base (= world) frame."""

    position: NDArray[np.float64]  # (3,) m
    quaternion_xyzw: NDArray[np.float64]  # (4,)
    matrix: NDArray[np.float64]  # (4, 4) object2base


@dataclass(frozen=True)
class ObjectShape:
    """Shape of an object: ``kind`` 'box' or 'cylinder'; ``size`` the full extents (x, y, z) in its own frame, m."""

    kind: str
    size: NDArray[np.float64]
    radius: float | None = None
    height: float = 0.0


@dataclass(frozen=True)
class CaptureGroundTruth:
    """Segmentation and depth of the last stereo capture, with the true camera poses."""

    stamp_s: float
    left2base: NDArray[np.float64]
    right2base: NDArray[np.float64]
    segmentation_left: NDArray[np.int32]  # body id per pixel (-1: background); see ``names``
    segmentation_right: NDArray[np.int32]
    depth_left: NDArray[np.float64]  # metres along each camera's optical axis (z of the camera frame)
    depth_right: NDArray[np.float64]
    names: dict[int, str]  # body id -> 'floor' | 'table' | 'robot' | object name

    def mask(self, name: str, camera: str = "left") -> NDArray[np.bool_]:
        """Boolean (h, w) mask of the pixels showing ``name`` in ``camera`` ('left' or 'right')."""
        ids = [body for body, label in self.names.items() if label == name]
        if not ids:
            raise KeyError(f"unknown body name {name!r}")
        segmentation = self.segmentation_left if camera == "left" else self.segmentation_right
        return np.isin(segmentation, ids)

    def masks(self, camera: str = "left") -> dict[str, NDArray[np.bool_]]:
        """Masks of every named body (objects, 'table', 'floor', 'robot')."""
        return {name: self.mask(name, camera) for name in self.names.values()}


class GroundTruth:
    """True object poses and shapes, the last capture's segmentation/depth and true camera poses."""

    def __init__(self, world: World, scene: Scene, stereo: SimStereo, arms: Mapping[ArmSide, SimArm]) -> None:
        self._scene = scene
        self._stereo = stereo
        self._arms = arms
        self._shapes: dict[str, ObjectShape] = {}
        # name -> (repr of (position, quaternion) as pybullet returned them, the matrix): a resting object's pose is not recomputed
        self._pose_cache: dict[str, tuple[str, NDArray[np.float64]]] = {}
        for obj in world.objects:
            if isinstance(obj, BoxObject):
                self._shapes[obj.name] = ObjectShape("box", np.array(obj.size, dtype=float), None, obj.size[2])
            else:
                diameter = 2 * obj.radius
                self._shapes[obj.name] = ObjectShape("cylinder", np.array([diameter, diameter, obj.height]), obj.radius, obj.height)

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(self._scene.objects)

    def object_pose(self, name: str) -> ObjectPose:
        body = self._scene.objects[name]
        position, quaternion = pb.getBasePositionAndOrientation(body, physicsClientId=self._scene.client)
        key = repr((position, quaternion))  # exact, signed zeros included
        cached = self._pose_cache.get(name)
        if cached is not None and cached[0] == key:
            matrix = cached[1].copy()  # the object has not moved (the same floats): the same matrix, without scipy's call
        else:
            matrix = np.eye(4)
            matrix[:3, :3] = matrix_from_quaternion_xyzw(quaternion)
            matrix[:3, 3] = position
            self._pose_cache[name] = (key, matrix.copy())
        return ObjectPose(np.array(position, dtype=float), np.array(quaternion, dtype=float), matrix)

    def object_poses(self) -> dict[str, ObjectPose]:
        return {name: self.object_pose(name) for name in self._scene.objects}

    def object_shape(self, name: str) -> ObjectShape:
        return self._shapes[name]

    def object_shapes(self) -> dict[str, ObjectShape]:
        return dict(self._shapes)

    def object_texture(self, name: str) -> NDArray[np.uint8]:
        """The RGB texture image applied to the object."""
        return self._scene.textures[name]

    def wrist_wrench(self, side: ArmSide) -> NDArray[np.float64]:
        """The noise- and bias-free wrench (6,) the arm exerts on its hand, wrist frame, N and N m."""
        return self._arms[side]._exact_wrist_wrench()

    def camera_poses(self) -> dict[str, NDArray[np.float64]]:
        """True poses (OpenCV convention) of 'left' and 'right' cameras now."""
        left, right = self._stereo.camera_poses()
        return {"left": left, "right": right}

    def record_captures(self, on: bool = True) -> None:
        """Keep every later capture's segmentation and depth for :meth:`last_capture` (a study's or a test's
        probe). Off by default: a capture then skips the segmentation pass, which only the probes read."""
        self._stereo.keep_truth = bool(on)

    def last_capture(self) -> CaptureGroundTruth | None:
        """Segmentation and depth of the last ``robot.stereo.capture()``; None before the first.

        Raises
        ------
        RuntimeError
            When that capture kept no truth (call :meth:`record_captures` before capturing).
        """
        truth: CaptureTruth | None = self._stereo.last_truth
        if truth is None:
            return None
        if truth.segmentation_left is None:
            raise RuntimeError("the last capture kept no segmentation: call sim.evaluation.record_captures() before capturing")
        return CaptureGroundTruth(
            truth.stamp_s, truth.left2base, truth.right2base, truth.segmentation_left, truth.segmentation_right,
            truth.depth_left, truth.depth_right, self._scene.body_names(),
        )
