"""Double-precision forward kinematics read from a URDF (no pybullet).

PyBullet's ``getLinkState`` is float32-precise (FACTS); this model agrees with it to ~1e-7 m and
is what the adapter uses for ``hand2base``, the camera poses and ``link_poses``.

:class:`SerialChain` is one root-to-tip chain of it (an arm) evaluated for a batch of joint vectors
at once: tool-point positions ``(B, 3)``, orientations ``(B, 3, 3)`` and Jacobians ``(B, 6, n)`` —
what the inverse kinematics of :mod:`skills.motion.ik` and the benchmarks need.
"""


from __future__ import annotations

import math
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


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class SerialChain:
    """The chain of a URDF from its root link to ``tip``, vectorised over batches of joint vectors.

    Parameters
    ----------
    kinematics : UrdfKinematics
        The whole robot.
    tip : str
        Last link of the chain (e.g. ``right_palm``).
    tip_offset : array_like, shape (3,), optional
        The tool point in the tip link's frame, m (default its origin).

    Attributes
    ----------
    joint_names : tuple of str
        The chain's revolute joints, root first; ``q`` vectors follow this order (n,).
    """

    def __init__(self, kinematics: UrdfKinematics, tip: str, tip_offset: NDArray[np.float64] | None = None) -> None:
        by_child = {j.child: j for j in kinematics.joints}
        if tip not in kinematics.links:
            raise ValueError(f"tip: unknown link {tip!r}")
        chain = []
        name = tip
        while name != kinematics.root:
            joint = by_child[name]
            chain.append(joint)
            name = joint.parent
        chain.reverse()
        # Fold fixed joints into the origin of the next revolute joint: pre[k] then rotate about axis[k].
        pre, axes, names = [], [], []
        pending = np.eye(4)
        for joint in chain:
            pending = pending @ joint.origin
            if joint.kind in ("revolute", "continuous"):
                pre.append(pending)
                axes.append(joint.axis)
                names.append(joint.name)
                pending = np.eye(4)
            elif joint.kind != "fixed":
                raise ValueError(f"{joint.name}: SerialChain supports revolute and fixed joints, got {joint.kind}")
        offset = np.eye(4)
        if tip_offset is not None:
            offset[:3, 3] = np.asarray(tip_offset, dtype=float).reshape(3)
        self.tip = tip
        self.joint_names: tuple[str, ...] = tuple(names)
        self._pre = np.array(pre)  # (n, 4, 4)
        self._axes = np.array(axes)  # (n, 3)
        self._k = np.array([_skew(a) for a in axes])  # (n, 3, 3)
        self._k2 = np.einsum("nij,njk->nik", self._k, self._k)
        self._post = pending @ offset  # (4, 4) last revolute frame -> tool point
        self._eye3 = np.eye(3)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def _check(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        array = np.asarray(q, dtype=float)
        single = array.ndim == 1
        array = np.atleast_2d(array)
        if array.ndim != 2 or array.shape[1] != self.n_joints:
            raise ValueError(f"q: expected shape ({self.n_joints},) or (B, {self.n_joints}), got {np.shape(q)}")
        return array, single

    def _frames(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Joint positions (B, n, 3), joint axes in base (B, n, 3), tool poses (B, 4, 4)."""
        batch = q.shape[0]
        pose = np.broadcast_to(np.eye(4), (batch, 4, 4)).copy()
        origins = np.empty((batch, self.n_joints, 3))
        axes = np.empty((batch, self.n_joints, 3))
        s, c = np.sin(q), 1.0 - np.cos(q)
        eye = np.eye(3)
        for k in range(self.n_joints):
            pose = pose @ self._pre[k]
            origins[:, k] = pose[:, :3, 3]
            axes[:, k] = pose[:, :3, :3] @ self._axes[k]
            rotation = eye + s[:, k, None, None] * self._k[k] + c[:, k, None, None] * self._k2[k]
            pose[:, :3, :3] = pose[:, :3, :3] @ rotation
        return origins, axes, pose @ self._post

    def _single(self, q: NDArray[np.float64]) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], NDArray[np.float64]]:
        """:meth:`_frames` for one joint vector with 3x3 algebra (the control loop's path: ~4x fewer numpy calls)."""
        rotation = np.eye(3)
        position = np.zeros(3)
        origins, axes = [], []
        for k, angle in enumerate(q):
            pre = self._pre[k]
            position = position + rotation @ pre[:3, 3]
            rotation = rotation @ pre[:3, :3]
            origins.append(position)
            axes.append(rotation @ self._axes[k])
            rotation = rotation @ (self._eye3 + math.sin(angle) * self._k[k] + (1.0 - math.cos(angle)) * self._k2[k])
        pose = np.eye(4)
        pose[:3, :3] = rotation @ self._post[:3, :3]
        pose[:3, 3] = position + rotation @ self._post[:3, 3]
        return origins, axes, pose

    def forward(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tool-point pose(s): (4, 4) for q of shape (n,), (B, 4, 4) for (B, n)."""
        array, single = self._check(q)
        if single:
            return self._single(array[0])[2]
        return self._frames(array)[2]

    def position(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tool-point position(s) in the base frame: (3,) or (B, 3), m."""
        array, single = self._check(q)
        p = self._frames(array)[2][:, :3, 3]
        return p[0] if single else p

    def jacobian(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tool-point pose(s) and geometric Jacobian(s) in the base frame.

        Returns
        -------
        pose : ndarray, shape (4, 4) or (B, 4, 4)
        jacobian : ndarray, shape (6, n) or (B, 6, n)
            Rows 0-2 linear velocity (m/s per rad/s), rows 3-5 angular velocity.
        """
        array, single = self._check(q)
        if single:
            origins1, axes1, pose1 = self._single(array[0])
            z = np.array(axes1)
            lever1 = pose1[:3, 3] - np.array(origins1)
            return pose1, np.vstack([np.cross(z, lever1).T, z.T])
        origins, axes, pose = self._frames(array)
        lever = pose[:, None, :3, 3] - origins  # (B, n, 3)
        jac = np.concatenate([np.cross(axes, lever), axes], axis=2).transpose(0, 2, 1)
        return (pose[0], jac[0]) if single else (pose, jac)
