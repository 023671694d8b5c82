"""Geometry of a rigid two-handed grip on a long object (seed §2.2, Fig. 2.3: carrying with a partner).

The robot holds one end of the object with both hands; the partner holds the other end,
``reach_m`` ahead of the hands' midpoint along the robot's heading. Because the grasp is rigid,
the partner's grip is a fixed point in the hand's frame, and the hands' planar offsets that the
series compliance commands map to arm joints through a damped pseudo-inverse of the hand
Jacobian. Pure numpy; frames are the odometry frame (floor, z up) unless named otherwise.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from skills.control.admittance import rotation_z


def partner_grip_in_hand(left_hand: NDArray[np.float64], right_hand: NDArray[np.float64], yaw: float,
                         reach_m: float) -> NDArray[np.float64]:
    """The partner's grip as a homogeneous point (4,) in the left hand's frame.

    Parameters
    ----------
    left_hand, right_hand : ndarray, shape (4, 4)
        The hands' poses in the odometry frame.
    yaw : float
        The base's heading, rad: the object points along it.
    reach_m : float
        How far ahead of the hands' midpoint the partner holds the object, m.
    """
    middle = 0.5 * (left_hand[:3, 3] + right_hand[:3, 3])
    forward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    grip = np.append(middle + reach_m * forward, 1.0)
    return np.linalg.inv(left_hand) @ grip


def partner_grip_xy(left_hand: NDArray[np.float64], grip_in_hand: NDArray[np.float64]) -> NDArray[np.float64]:
    """Where the partner's grip is now (2,), odometry frame, m, from the left hand's pose (4, 4)."""
    return (left_hand @ grip_in_hand)[:2]


def partner_intent(grip_xy: NDArray[np.float64], yaw: float, wrench: NDArray[np.float64],
                   partner_stiffness_n_m: float) -> NDArray[np.float64]:
    """Where the partner's hand would be without the pull (2,), odometry frame, m.

    The partner's arm is modelled as a spring of ``partner_stiffness_n_m`` (N/m): its hand lags its
    intent by the planar interaction force ``wrench[:2]`` (robot frame, N) over that stiffness.
    """
    return grip_xy + rotation_z(yaw) @ wrench[:2] / partner_stiffness_n_m


def planar_hand_pinv(jacobian: NDArray[np.float64], yaw: float, damping_m2: float) -> NDArray[np.float64]:
    """Damped pseudo-inverse (n, 3) mapping a hand offset in the robot frame to joint offsets.

    Parameters
    ----------
    jacobian : ndarray, shape (3, n)
        The hand's linear-velocity Jacobian in the odometry frame, m/rad.
    yaw : float
        The base's heading, rad: planar offsets are given in the robot's own frame.
    damping_m2 : float
        ``lambda^2`` of ``J^T (J J^T + lambda^2 I)^-1``, m^2: keeps the map bounded near singular postures.
    """
    rotation = np.eye(3)
    rotation[:2, :2] = rotation_z(-yaw)
    jr = rotation @ jacobian
    return jr.T @ np.linalg.inv(jr @ jr.T + damping_m2 * np.eye(3))


def holding_torque(effort: NDArray[np.float64], gravity: NDArray[np.float64]) -> NDArray[np.float64]:
    """The joint torque (n,) N m a grasped load adds: the last command minus the model's gravity torque.

    The object's weight is not in the arm's model; kept as a feedforward it stops the arm sagging
    further under the load.
    """
    return np.asarray(effort, float) - np.asarray(gravity)
