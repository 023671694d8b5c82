"""Grip geometry of carrying: the partner's grip in the hand, its intent, the arms' offset map, the held load."""

from __future__ import annotations

import numpy as np
import pytest

from app.sim.urdf_model import MOBILE_URDF, RECOMMENDED_HOME_LEFT, arm_joint_names
from skills.control.grip import holding_torque, partner_grip_in_hand, partner_grip_xy, partner_intent, planar_hand_pinv
from skills.control.whole_body import point_jacobian
from skills.motion.kinematics import UrdfKinematics


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    pose[:3, 3] = (x, y, z)
    return pose


def test_the_grip_lies_reach_ahead_of_the_hands_and_moves_with_them_rigidly():
    yaw = 0.4
    left, right = _pose(1.0, 2.2, 0.9, yaw + 0.3), _pose(1.1, 1.9, 0.9, yaw - 0.2)
    grip = partner_grip_in_hand(left, right, yaw, 1.2)
    assert grip[3] == pytest.approx(1.0)
    middle = 0.5 * (left[:3, 3] + right[:3, 3])
    assert partner_grip_xy(left, grip) == pytest.approx(middle[:2] + 1.2 * np.array([np.cos(yaw), np.sin(yaw)]))
    # The robot turns and walks with the object in its hands: the grip turns and walks with the hand.
    motion = _pose(0.5, -0.3, 0.0, 0.7)
    moved = motion @ left @ grip
    assert partner_grip_xy(motion @ left, grip) == pytest.approx(moved[:2])


def test_the_partner_intent_leads_its_hand_by_the_pull_over_its_stiffness():
    grip = np.array([2.0, 1.0])
    assert partner_intent(grip, 0.3, np.zeros(3), 400.0) == pytest.approx(grip)
    # The object pulls the robot forwards (its own x) with 40 N: the partner wants to be 0.1 m further, along the heading.
    yaw = np.pi / 2
    assert partner_intent(grip, yaw, np.array([40.0, 0.0, 5.0]), 400.0) == pytest.approx(grip + [0.0, 0.1])


def test_the_offset_map_realises_a_planar_hand_offset_in_the_robot_frame():
    kinematics = UrdfKinematics(MOBILE_URDF)
    names = arm_joint_names("left")
    yaw = 0.6
    positions = {"base_x": 0.2, "base_y": -0.1, "base_yaw": yaw, "torso_yaw": 0.0, **dict(zip(names, RECOMMENDED_HOME_LEFT))}
    _, jacobian = point_jacobian(kinematics, positions, "left_palm", names)
    pinv = planar_hand_pinv(jacobian, yaw, 1e-8)
    assert pinv.shape == (7, 3)
    offset = np.array([0.01, -0.02, 0.0])  # robot frame
    c, s = np.cos(yaw), np.sin(yaw)
    in_odometry = np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1], 0.0])
    assert jacobian @ pinv @ offset == pytest.approx(in_odometry, abs=1e-7)
    # More damping: a shorter, never longer, joint step.
    damped = planar_hand_pinv(jacobian, yaw, 1e-2)
    assert np.linalg.norm(damped @ offset) < np.linalg.norm(pinv @ offset)


def test_the_holding_torque_is_the_command_beyond_the_model_gravity():
    effort = np.array([1.0, -2.0, 3.5])
    gravity = np.array([0.5, -2.5, 3.0])
    assert holding_torque(effort, gravity) == pytest.approx([0.5, 0.5, 0.5])
