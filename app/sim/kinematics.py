"""Double-precision forward kinematics read from a URDF (no pybullet).

PyBullet's ``getLinkState`` is float32-precise (FACTS); this model agrees with it to ~1e-7 m and
is what the adapter uses for ``hand2base``, the camera poses and ``link_poses``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
from numpy.typing import NDArray


def _rpy_matrix(rpy: tuple[float, float, float]) -> NDArray[np.float64]:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _axis_angle(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    return np.array(
        [
            [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
        ]
    )


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    origin: NDArray[np.float64]  # (4, 4) child-at-zero in parent
    axis: NDArray[np.float64]  # (3,) unit, in the joint frame


class UrdfKinematics:
    """Forward kinematics of every link of a URDF tree, in the root link's frame."""

    def __init__(self, urdf_path: str | Path) -> None:
        root = ET.parse(str(urdf_path)).getroot()
        links = [link.get("name") for link in root.findall("link")]
        joints = []
        for element in root.findall("joint"):
            origin = element.find("origin")
            xyz = tuple(float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split())
            rpy = tuple(float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split())
            axis_el = element.find("axis")
            axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
            transform = np.eye(4)
            transform[:3, :3] = _rpy_matrix(rpy)  # type: ignore[arg-type]
            transform[:3, 3] = xyz
            joints.append(
                UrdfJoint(
                    element.get("name"), element.get("type"), element.find("parent").get("link"),
                    element.find("child").get("link"), transform, axis / np.linalg.norm(axis),
                )
            )
        children = {j.child for j in joints}
        roots = [name for name in links if name not in children]
        if len(roots) != 1:
            raise ValueError(f"{urdf_path}: expected one root link, got {roots}")
        self.root = roots[0]
        # Topological order (parents first).
        order, frontier = [], [self.root]
        by_parent: dict[str, list[UrdfJoint]] = {}
        for joint in joints:
            by_parent.setdefault(joint.parent, []).append(joint)
        while frontier:
            link = frontier.pop(0)
            for joint in by_parent.get(link, []):
                order.append(joint)
                frontier.append(joint.child)
        self.joints: tuple[UrdfJoint, ...] = tuple(order)
        self.links: tuple[str, ...] = (self.root,) + tuple(j.child for j in order)
        self.movable: tuple[str, ...] = tuple(j.name for j in order if j.kind in ("revolute", "continuous", "prismatic"))

    def link_poses(self, positions: Mapping[str, float]) -> dict[str, NDArray[np.float64]]:
        """Pose (4, 4) of every link in the root frame; joints missing from ``positions`` sit at 0."""
        poses = {self.root: np.eye(4)}
        for joint in self.joints:
            local = joint.origin
            q = float(positions.get(joint.name, 0.0))
            if joint.kind in ("revolute", "continuous") and q != 0.0:
                motion = np.eye(4)
                motion[:3, :3] = _axis_angle(joint.axis, q)
                local = local @ motion
            elif joint.kind == "prismatic" and q != 0.0:
                motion = np.eye(4)
                motion[:3, 3] = joint.axis * q
                local = local @ motion
            poses[joint.child] = poses[joint.parent] @ local
        return poses

    def link_pose(self, link: str, positions: Mapping[str, float]) -> NDArray[np.float64]:
        """Pose (4, 4) of one link (computes only its chain)."""
        chain = []
        by_child = {j.child: j for j in self.joints}
        name = link
        while name != self.root:
            joint = by_child[name]
            chain.append(joint)
            name = joint.parent
        pose = np.eye(4)
        for joint in reversed(chain):
            local = joint.origin
            q = float(positions.get(joint.name, 0.0))
            if joint.kind in ("revolute", "continuous"):
                motion = np.eye(4)
                motion[:3, :3] = _axis_angle(joint.axis, q)
                local = local @ motion
            elif joint.kind == "prismatic":
                motion = np.eye(4)
                motion[:3, 3] = joint.axis * q
                local = local @ motion
            pose = pose @ local
        return pose
