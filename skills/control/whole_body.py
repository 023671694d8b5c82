"""Whole-body differential kinematics for kinesthetic guiding (seed §2.2, Fig. 2.2), pure numpy.

The robot's redundancy (base x, y, yaw, the waist and two 7-DOF arms) is resolved with a weighted,
damped pseudo-inverse: ``qd = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 v + (I - J^+ J) qd_0``, where
``v`` stacks the hands' desired velocities and ``qd_0`` pulls chosen joints back to a rest posture
inside the null space — small motions are taken by the light arms, large ones end up in the base.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.control.admittance import LowPass, rotation_z
from skills.control.computed_torque import JointSetpoint
from skills.motion.kinematics import UrdfKinematics


class WholeBodyParams(ParamGroup):
    """Whole-body kinesthetic guiding: hand forces -> hand velocities -> weighted pseudo-inverse over base, waist and arms."""

    hand_damping_ns_m: float = Field(60.0, gt=0, description="Hand admittance: velocity = force / damping, N s/m.")
    deadband_n: float = Field(3.0, ge=0, description="Hand forces below this are ignored, N.")
    base_weight: float = Field(4.0, gt=0, description="Cost weight of the base's x and y velocities (higher: moves less).")
    yaw_weight: float = Field(4.0, gt=0, description="Cost weight of the base's yaw rate.")
    waist_weight: float = Field(2.0, gt=0, description="Cost weight of the waist (torso_yaw) velocity.")
    arm_weight: float = Field(1.0, gt=0, description="Cost weight of each arm joint velocity.")
    damping: float = Field(0.02, ge=0, description="Damping lambda of the pseudo-inverse (J W^-1 J^T + lambda^2 I), m/s.")
    posture_gain_s: float = Field(
        1.5, ge=0, description="Null-space pull of arms and waist back to the start posture, 1/s: the base takes over large motions."
    )
    max_joint_speed_rad_s: float = Field(1.0, gt=0, description="Largest arm or waist joint speed commanded, rad/s.")
    max_speed_m_s: float = Field(0.8, gt=0, description="Largest base speed commanded, m/s.")
    max_yaw_rate_rad_s: float = Field(0.8, gt=0, description="Largest base yaw rate commanded, rad/s.")
    release_force_n: float = Field(
        5.0, gt=0, description="Below this on both hands the coach has let go (above the deadband: a turned sensor's bias remains), N."
    )
    rest_s: float = Field(2.0, gt=0, description="Without guiding forces this long after being guided, the task ends, s.")
    force_filter_hz: float = Field(10.0, gt=0, description="Cut-off of the first-order low-pass on the hands' tared forces, Hz.")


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


@dataclass(frozen=True)
class GuideCommand:
    """One step of :class:`WholeBodyGuide`: what the base, the waist and each arm are told.

    Attributes
    ----------
    base_velocity : ndarray, shape (3,)
        (vx m/s, vy m/s, yaw rate rad/s) in the base's own frame, within the speed limits.
    base_speed_m_s : float
        The planar speed the redundancy resolution asked of the base, before the limit, m/s.
    waist_rad : float
        The waist's new target, rad.
    arm_positions, arm_rates : tuple of ndarray, shape (n_arm,)
        Each arm's new joint reference (rad) and its rate (rad/s), in the order the arms were given.
    hand_forces : ndarray, shape (3 * n_arms,)
        The tared, filtered forces on the hands, odometry frame, N.
    strongest_n : float
        The larger of the hands' force magnitudes, N.
    """

    base_velocity: NDArray[np.float64]
    base_speed_m_s: float
    waist_rad: float
    arm_positions: tuple[NDArray[np.float64], ...]
    arm_rates: tuple[NDArray[np.float64], ...]
    hand_forces: NDArray[np.float64]
    strongest_n: float


class WholeBodyGuide:
    """Whole-body kinesthetic guiding (seed Fig. 2.2): forces on the hands move the arms, the waist and the base.

    Each :meth:`step`: the hands' tared wrist forces (odometry frame, low-passed) -> desired hand
    velocities ``f / hand_damping`` past a deadband -> joint velocities over (base x, y, yaw,
    waist, each arm) by :func:`redundancy_step`, with a null-space pull of waist and arms back to
    their rest posture -> a base velocity in the base frame, a waist target and arm references
    integrated from the rates.

    Parameters
    ----------
    params : WholeBodyParams
        Gains, weights and limits.
    kinematics : UrdfKinematics
        The whole robot's model.
    base_joints : sequence of str, length 4
        URDF names of base x, base y, base yaw and the waist, in that order.
    arms : sequence of (str, sequence of str)
        Per arm: its hand link and its joint names.
    rest : sequence of ndarray, shape (n_arm,)
        Each arm's rest (start) posture, rad.
    rest_waist : float
        The waist's rest angle, rad.
    tares : sequence of ndarray, shape (3,)
        Each hand's weight and sensor bias as the wrist reads it at rest, odometry frame, N.
    """

    def __init__(self, params: WholeBodyParams, kinematics: UrdfKinematics, base_joints: Sequence[str],
                 arms: Sequence[tuple[str, Sequence[str]]], rest: Sequence[NDArray[np.float64]], rest_waist: float,
                 tares: Sequence[NDArray[np.float64]]) -> None:
        self.params = params
        self.kinematics = kinematics
        self.tips = [tip for tip, _ in arms]
        self.names = list(base_joints) + [name for _, joints in arms for name in joints]
        self.sizes = [len(joints) for _, joints in arms]
        self.rest = [np.asarray(q, float) for q in rest]
        self.rest_waist = rest_waist
        self.tares = [np.asarray(t, float) for t in tares]
        self.q = [q.copy() for q in self.rest]
        self.waist = rest_waist
        self.filter = LowPass(params.force_filter_hz)

    def hand_forces(self, hand_rotations: Sequence[NDArray[np.float64]], wrist_forces: Sequence[NDArray[np.float64]],
                    dt: float) -> NDArray[np.float64]:
        """The forces on the hands (3 * n_arms,), odometry frame, tared and low-passed, N.

        ``hand_rotations`` (3, 3) are the hands' orientations in the odometry frame; ``wrist_forces``
        (3,) what each wrist reads (the force the arm exerts on the hand, hand frame): the force on
        the hand is its opposite.
        """
        forces = [-(rotation @ force - tare) for rotation, force, tare in zip(hand_rotations, wrist_forces, self.tares)]
        return self.filter(np.concatenate(forces), dt)

    def step(self, hand_rotations: Sequence[NDArray[np.float64]], wrist_forces: Sequence[NDArray[np.float64]],
             positions: Mapping[str, float], yaw: float, dt: float) -> GuideCommand:
        """One guiding step over ``dt`` s, from the wrists' readings and the robot's joint positions now.

        Parameters
        ----------
        hand_rotations : sequence of ndarray, shape (3, 3)
            Each hand's orientation, odometry frame.
        wrist_forces : sequence of ndarray, shape (3,)
            Each wrist's force reading, hand frame, N.
        positions : mapping of str to float
            Every joint of the robot by URDF name, for the Jacobian.
        yaw : float
            The base's heading, rad.
        dt : float
            Time since the last step, s.
        """
        p = self.params
        forces = self.hand_forces(hand_rotations, wrist_forces, dt)
        velocities = []
        for k in range(len(self.tips)):
            f = forces[3 * k:3 * k + 3]
            norm = float(np.linalg.norm(f))
            shrink = max(norm - p.deadband_n, 0.0) / norm if norm > 0 else 0.0
            velocities.append(f * shrink / p.hand_damping_ns_m)
        task = np.concatenate(velocities)
        strongest = float(max(np.linalg.norm(forces[3 * k:3 * k + 3]) for k in range(len(self.tips))))
        jacobian = np.vstack([point_jacobian(self.kinematics, positions, tip, self.names)[1] for tip in self.tips])
        weights = np.concatenate([[p.base_weight, p.base_weight, p.yaw_weight, p.waist_weight], np.full(sum(self.sizes), p.arm_weight)])
        current = np.concatenate([[self.waist], *self.q])
        rest = np.concatenate([[self.rest_waist], *self.rest])
        null = np.concatenate([np.zeros(3), p.posture_gain_s * (rest - current)])
        qd = redundancy_step(jacobian, task, weights, p.damping, null)
        qd[3:] = np.clip(qd[3:], -p.max_joint_speed_rad_s, p.max_joint_speed_rad_s)
        planar = rotation_z(-yaw) @ qd[:2]
        speed = float(np.hypot(*planar))
        if speed > p.max_speed_m_s:
            planar *= p.max_speed_m_s / speed
        base_velocity = np.array([planar[0], planar[1], float(np.clip(qd[2], -p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s))])
        self.waist += qd[3] * dt
        rates = []
        start = 4
        for k, size in enumerate(self.sizes):
            rate = qd[start:start + size]
            start += size
            self.q[k] = self.q[k] + rate * dt
            rates.append(rate)
        return GuideCommand(base_velocity, speed, self.waist, tuple(self.q), tuple(rates), forces, strongest)
