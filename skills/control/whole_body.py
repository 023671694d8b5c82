"""Whole-body differential kinematics for kinesthetic guiding (seed §2.2, Fig. 2.2), pure numpy.

The robot's redundancy (base x, y, yaw, the waist and two 7-DOF arms) is resolved with a weighted,
damped pseudo-inverse: ``qd = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 v + (I - J^+ J) qd_0``, where
``v`` stacks the hands' desired velocities and ``qd_0`` pulls chosen joints back to a rest posture
inside the null space — small motions are taken by the light arms, large ones end up in the base.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from skills.control.computed_torque import JointSetpoint
from skills.motion.kinematics import UrdfKinematics


def point_jacobian(
    kinematics: UrdfKinematics, positions: Mapping[str, float], tip_link: str, joint_names: Sequence[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position of ``tip_link``'s origin (3,) and its linear-velocity Jacobian (3, n) over ``joint_names``.

    Columns of joints that are not on the chain from the root to ``tip_link`` are zero. Revolute
    columns are ``a x (p - o)``, prismatic ones ``a`` (axis ``a`` and origin ``o`` in the root frame).
    """
    poses = kinematics.link_poses(positions)
    tip = poses[tip_link][:3, 3]
    by_child = {j.child: j for j in kinematics.joints}
    chain: dict[str, object] = {}
    link = tip_link
    while link != kinematics.root:
        joint = by_child[link]
        chain[joint.name] = joint
        link = joint.parent
    jacobian = np.zeros((3, len(joint_names)))
    for column, name in enumerate(joint_names):
        joint = chain.get(name)
        if joint is None:
            continue
        frame = poses[joint.parent] @ joint.origin
        axis = frame[:3, :3] @ joint.axis
        if joint.kind == "prismatic":
            jacobian[:, column] = axis
        elif joint.kind in ("revolute", "continuous"):
            jacobian[:, column] = np.cross(axis, tip - frame[:3, 3])
    return tip, jacobian


def weighted_pseudo_inverse(jacobian: NDArray[np.float64], weights: NDArray[np.float64], damping: float) -> NDArray[np.float64]:
    """``W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1`` with ``W = diag(weights)`` (n, m)."""
    inverse_weights = 1.0 / np.asarray(weights, dtype=float)
    jw = jacobian * inverse_weights  # J W^-1
    gram = jw @ jacobian.T + (damping**2) * np.eye(jacobian.shape[0])
    return jw.T @ np.linalg.inv(gram)


def redundancy_step(
    jacobian: NDArray[np.float64],
    task_velocity: NDArray[np.float64],
    weights: NDArray[np.float64],
    damping: float,
    null_velocity: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Joint velocities (n,) realising ``task_velocity`` (m,), with ``null_velocity`` (n,) projected into the null space."""
    pinv = weighted_pseudo_inverse(jacobian, weights, damping)
    qd = pinv @ np.asarray(task_velocity, dtype=float)
    if null_velocity is not None:
        qd += (np.eye(jacobian.shape[1]) - pinv @ jacobian) @ np.asarray(null_velocity, dtype=float)
    return qd


class MovingSetpoint:
    """A joint reference for :class:`~skills.control.computed_torque.ComputedTorqueController` moved by a behaviour.

    ``move(position, velocity)`` sets where the joints should be now and how fast they move on; the
    reference extrapolates with that velocity for at most ``hold_s`` (then holds), so a late tick
    never runs the arm away.
    """

    def __init__(self, position: NDArray[np.float64], hold_s: float = 0.1) -> None:
        self.position = np.asarray(position, dtype=float).copy()
        self.velocity = np.zeros_like(self.position)
        self.hold_s = float(hold_s)
        self._since: float | None = None
        self._last_t = 0.0

    def move(self, position: NDArray[np.float64], velocity: NDArray[np.float64] | None = None) -> None:
        self.position = np.asarray(position, dtype=float).copy()
        self.velocity = np.zeros_like(self.position) if velocity is None else np.asarray(velocity, dtype=float).copy()
        self._since = None

    def sample(self, t: float) -> JointSetpoint:
        if self._since is None:
            self._since = t
        elapsed = min(max(t - self._since, 0.0), self.hold_s)
        moving = elapsed < self.hold_s
        velocity = self.velocity if moving else np.zeros_like(self.velocity)
        return JointSetpoint(self.position + self.velocity * elapsed, velocity, np.zeros_like(self.position))


class WithFeedforward:
    """A controller plus a constant joint torque (n,) N m: e.g. the load a grasp adds, which the arm's model lacks."""

    def __init__(self, controller, torque: NDArray[np.float64]) -> None:
        self.controller = controller
        self.torque = np.asarray(torque, dtype=float).copy()

    @property
    def _reference(self):
        return self.controller._reference

    def step(self, state, dt: float) -> NDArray[np.float64]:
        return self.controller.step(state, dt) + self.torque
