"""Planar admittance for cooperative carrying: the interaction wrench in both wrists moves the base.

Pure numpy. Frames: the *odometry* frame (floor frame the robot started in) and the *robot* frame
(the base's own: x forward, y left, z up, origin on the floor at the base's vertical axis).

- :func:`interaction_wrench` turns the two wrist readings (the wrench each arm exerts on its hand,
  wrist frame) into the planar wrench ``(fx, fy, mz)`` the carried object exerts on the robot, in
  the robot frame, moments about the base's vertical axis.
- :class:`PlanarAdmittance` is the virtual mass-damper ``M v' + D (v - v_ff) = w`` per axis; with
  ``v_ff = 0`` the robot follows the force, with ``v_ff`` the predicted partner motion it leads.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup


class AdmittanceParams(ParamGroup):
    """Planar admittance of the carrying robot: ``M v' + D (v - v_ff) = w`` per axis (x, y, yaw), robot frame.

    ``w`` is the interaction wrench from both wrists; ``v_ff`` the predicted partner motion when the robot
    leads (0 when it follows). The seed gives no numbers; ours make a follower need about 40 N to walk
    at 0.8 m/s, a common feel for admittance-controlled carrying.
    """

    mass_kg: float = Field(15.0, gt=0, description="Virtual mass of the planar translation, kg.")
    damping_ns_m: float = Field(50.0, gt=0, description="Virtual damping of the planar translation, N s/m.")
    inertia_kgm2: float = Field(6.0, gt=0, description="Virtual inertia about the vertical axis, kg m^2.")
    yaw_damping_nms: float = Field(25.0, gt=0, description="Virtual damping about the vertical axis, N m s/rad.")
    max_speed_m_s: float = Field(1.2, gt=0, description="Largest commanded planar speed, m/s.")
    max_accel_m_s2: float = Field(2.0, gt=0, description="Largest commanded planar acceleration, m/s^2.")
    max_yaw_rate_rad_s: float = Field(1.0, gt=0, description="Largest commanded yaw rate, rad/s.")
    deadband_n: float = Field(2.0, ge=0, description="Planar forces below this are ignored (sensor noise and bias), N.")
    deadband_nm: float = Field(1.0, ge=0, description="Yaw moments below this are ignored, N m.")
    filter_hz: float = Field(10.0, gt=0, description="Cut-off of the first-order low-pass on the measured wrench, Hz.")
    arm_stiffness_n_m: float = Field(
        3000.0, gt=0, description="The arms yield to the planar interaction force with this stiffness (series compliance), N/m."
    )
    max_arm_offset_m: float = Field(0.04, ge=0, description="Largest planar hand offset from the carrying posture, m.")
    arm_offset_damping_m2: float = Field(
        1e-4, gt=0, description="Damping lambda^2 of the pseudo-inverse J^T (J J^T + lambda^2 I)^-1 that maps a planar hand offset "
        "to arm joint offsets, m^2 (a 1 cm lambda: bounded near singular postures)."
    )



def rotation_z(yaw: float) -> NDArray[np.float64]:
    """The 2-D rotation by ``yaw`` rad."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def interaction_wrench(
    wrist_wrenches: Sequence[NDArray[np.float64]],
    tares: Sequence[NDArray[np.float64]],
    hand_poses: Sequence[NDArray[np.float64]],
    base_pose: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The planar wrench (fx N, fy N, mz N m) the held object exerts on the robot, robot frame.

    Parameters
    ----------
    wrist_wrenches : sequence of (6,)
        Each wrist's reading: force and moment the arm exerts on the hand, wrist frame.
    tares : sequence of (6,)
        Each wrist's reading while standing still before the partner pulled (hand and object weight, bias).
    hand_poses : sequence of (4, 4)
        Each hand in the odometry frame (its rotation is the wrist frame's).
    base_pose : (3,)
        (x, y, yaw) of the base in the odometry frame.

    The object pulls each hand with the opposite of what the arm exerts beyond the tare; the moment
    is taken about the base's vertical axis (the hands' own moments included).
    """
    force = np.zeros(3)
    moment_z = 0.0
    origin = np.array([base_pose[0], base_pose[1], 0.0])
    for wrench, tare, pose in zip(wrist_wrenches, tares, hand_poses):
        delta = np.asarray(wrench, float) - np.asarray(tare, float)
        rotation = np.asarray(pose, float)[:3, :3]
        f = -rotation @ delta[:3]
        m = -rotation @ delta[3:]
        lever = np.asarray(pose, float)[:3, 3] - origin
        force += f
        moment_z += lever[0] * f[1] - lever[1] * f[0] + m[2]
    planar = rotation_z(-float(base_pose[2])) @ force[:2]
    return np.array([planar[0], planar[1], moment_z])


def planar_deadband(wrench: NDArray[np.float64], force_n: float, moment_nm: float) -> NDArray[np.float64]:
    """Shrink the planar force's magnitude by ``force_n`` and the moment by ``moment_nm`` (never past zero)."""
    out = np.array(wrench, dtype=float)
    norm = float(np.hypot(out[0], out[1]))
    out[:2] *= max(norm - force_n, 0.0) / norm if norm > 0 else 0.0
    out[2] = np.sign(out[2]) * max(abs(out[2]) - moment_nm, 0.0)
    return out


class LowPass:
    """First-order low-pass filter of a vector, cut-off ``cutoff_hz``; the first sample passes through."""

    def __init__(self, cutoff_hz: float) -> None:
        self.cutoff_hz = float(cutoff_hz)
        self.value: NDArray[np.float64] | None = None

    def reset(self) -> None:
        self.value = None

    def __call__(self, sample: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        sample = np.asarray(sample, dtype=float)
        if self.value is None or dt <= 0:
            self.value = sample.copy() if self.value is None else self.value
            return self.value.copy()
        alpha = 1.0 - np.exp(-2.0 * np.pi * self.cutoff_hz * dt)
        self.value = self.value + alpha * (sample - self.value)
        return self.value.copy()


class PlanarAdmittance:
    """Virtual mass-damper per planar axis: ``M v' + D (v - v_ff) = w`` (robot frame).

    Integrated exactly over each step (stable for any ``dt``); the result is clipped to the
    acceleration, speed and yaw-rate limits of ``params``. In steady state the robot moves at
    ``v_ff + w / D``: a follower (``v_ff = 0``) needs a force ``D v`` to be moved at ``v``; a leader
    whose ``v_ff`` matches the partner needs none.
    """

    def __init__(self, params: AdmittanceParams) -> None:
        self.params = params
        self.velocity = np.zeros(3)
        self._mass = np.array([params.mass_kg, params.mass_kg, params.inertia_kgm2])
        self._damping = np.array([params.damping_ns_m, params.damping_ns_m, params.yaw_damping_nms])

    def reset(self, velocity: NDArray[np.float64] | None = None) -> None:
        self.velocity = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=float).copy()

    def step(self, wrench: NDArray[np.float64], dt: float, feedforward: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Advance by ``dt`` s under ``wrench`` (fx N, fy N, mz N m); returns the new (vx, vy, yaw rate)."""
        p = self.params
        w = planar_deadband(np.asarray(wrench, float), p.deadband_n, p.deadband_nm)
        v_ff = np.zeros(3) if feedforward is None else np.asarray(feedforward, dtype=float)
        target = v_ff + w / self._damping
        decay = np.exp(-self._damping / self._mass * max(dt, 0.0))
        new = target + (self.velocity - target) * decay
        if dt > 0:
            change = new[:2] - self.velocity[:2]
            limit = p.max_accel_m_s2 * dt
            norm = float(np.hypot(*change))
            if norm > limit:
                new[:2] = self.velocity[:2] + change * (limit / norm)
        speed = float(np.hypot(new[0], new[1]))
        if speed > p.max_speed_m_s:
            new[:2] *= p.max_speed_m_s / speed
        new[2] = float(np.clip(new[2], -p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s))
        self.velocity = new
        return new.copy()


def arm_offset(force_xy: NDArray[np.float64], params: AdmittanceParams) -> NDArray[np.float64]:
    """Planar hand offset (m) with which the arms yield to the planar force (N): ``f / K``, at most ``max_arm_offset_m``."""
    offset = np.asarray(force_xy, dtype=float) / params.arm_stiffness_n_m
    norm = float(np.hypot(*offset))
    if norm > params.max_arm_offset_m > 0:
        offset *= params.max_arm_offset_m / norm
    elif params.max_arm_offset_m == 0:
        offset[:] = 0.0
    return offset


def trailer_feedforward(partner_velocity: NDArray[np.float64], grip: NDArray[np.float64]) -> NDArray[np.float64]:
    """The base velocity (vx, 0, yaw rate) that moves the partner's grip at ``partner_velocity`` without side-stepping.

    Both in the robot frame; ``grip`` is the partner's grip point relative to the base axis, m. The grip
    moves at ``(vx - w gy, vy + w gx)``: with ``vy = 0`` the lateral part is taken by turning, as a
    trailer follows its tractor, so the object stays in line with the partner's walk.
    """
    gx, gy = float(grip[0]), float(grip[1])
    if gx <= 1e-3:
        return np.array([float(partner_velocity[0]), float(partner_velocity[1]), 0.0])
    yaw_rate = float(partner_velocity[1]) / gx
    return np.array([float(partner_velocity[0]) + yaw_rate * gy, 0.0, yaw_rate])
