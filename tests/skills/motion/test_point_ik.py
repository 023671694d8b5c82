"""Position IK through a forward-kinematics callable (skills.motion.point_ik) on a planar three-link arm."""

from __future__ import annotations

import numpy as np

from skills.motion.point_ik import PointIKParams, solve_point

LINKS = np.array([0.4, 0.3, 0.2])


def fk(q: np.ndarray) -> np.ndarray:
    """A planar arm in the x-z plane (joints about y): the tool pose (4, 4)."""
    angles = np.cumsum(q)
    pose = np.eye(4)
    pose[0, 3] = float(np.sum(LINKS * np.cos(angles)))
    pose[2, 3] = float(np.sum(LINKS * np.sin(angles)))
    return pose


def test_reaches_a_target_a_few_centimetres_away():
    q0 = np.array([0.3, -0.6, 0.4])
    target = fk(q0)[:3, 3] + np.array([0.0, 0.0, 0.11])
    q, error = solve_point(fk, target, q0)
    assert error < PointIKParams().tolerance_m
    assert np.allclose(fk(q)[:3, 3], target, atol=PointIKParams().tolerance_m)
    assert np.max(np.abs(q - q0)) < 0.5, "a nearby solution from the start posture"


def test_limits_hold_and_leave_the_error_when_the_target_needs_more():
    q0 = np.array([0.3, -0.6, 0.4])
    target = fk(q0)[:3, 3] + np.array([0.0, 0.0, 0.11])
    free, _ = solve_point(fk, target, q0)
    moved = int(np.argmax(np.abs(free - q0)))
    low, high = np.full(3, -np.pi), np.full(3, np.pi)
    low[moved], high[moved] = sorted((q0[moved], q0[moved] + 0.1 * (free[moved] - q0[moved])))
    q, error = solve_point(fk, target, q0, limits=(low, high))
    assert np.all(q >= low - 1e-12) and np.all(q <= high + 1e-12)
    # the other joints make up for the clipped one where they can; the answer says how far it stays off
    assert np.isclose(error, np.linalg.norm(fk(q)[:3, 3] - target))
