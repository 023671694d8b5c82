"""Rigid transforms and rotation conversions: validated inputs and exact round trips, also near pi."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills.control.guiding import rotation_error
from skills.transforms import (
    invert_transform,
    matrix_from_quaternion_xyzw,
    matrix_from_rotation_vector,
    quaternion_xyzw_from_matrix,
    rotation_angle,
    rotation_vector_from_matrix,
    transform_from,
    transform_points,
)
from skills.vision.rigid_motion import RigidMotion

NEAR_PI = np.pi - 1e-7


def random_rotation_vectors(rng, n):
    """Rotation vectors (n, 3) with uniform axes and angles in [0, pi), and a few at the ends of the range."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate((rng.uniform(0.0, np.pi, n - 3), [0.0, 1e-9, NEAR_PI]))
    return axes * angles[:, None]


def test_seeded_round_trips_matrix_quaternion_rotation_vector():
    rng = np.random.default_rng(40)
    for rotvec in random_rotation_vectors(rng, 200):
        matrix = matrix_from_rotation_vector(rotvec)
        np.testing.assert_allclose(rotation_vector_from_matrix(matrix), rotvec, atol=1e-9)
        quaternion = quaternion_xyzw_from_matrix(matrix)
        assert quaternion[3] >= 0 and np.linalg.norm(quaternion) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(matrix_from_quaternion_xyzw(quaternion), matrix, atol=1e-12)
        # a quaternion need not be unit, and q and -q are one rotation
        np.testing.assert_allclose(matrix_from_quaternion_xyzw(-3.0 * quaternion), matrix, atol=1e-12)
        assert rotation_angle(matrix) == pytest.approx(np.linalg.norm(rotvec), abs=1e-9)


def test_quaternion_matches_scipy_convention_scalar_last():
    rotation = Rotation.from_rotvec([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(quaternion_xyzw_from_matrix(rotation.as_matrix()), [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)],
                               atol=1e-15)


@pytest.mark.parametrize("axis", [[0.0, 0.0, 1.0], [1.0, -2.0, 0.5]])
def test_rotation_log_is_exact_just_below_pi(axis):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    matrix = Rotation.from_rotvec(NEAR_PI * axis).as_matrix()
    # arccos((trace - 1) / 2) / (2 sin) gave 3.108 rad here
    assert np.linalg.norm(rotation_vector_from_matrix(matrix)) == pytest.approx(NEAR_PI, abs=1e-9)
    assert np.linalg.norm(rotation_error(matrix, np.eye(3))) == pytest.approx(NEAR_PI, abs=1e-9)
    assert RigidMotion(matrix, np.zeros(3), np.ones(3, bool)).angle_rad == pytest.approx(NEAR_PI, abs=1e-12)
    np.testing.assert_allclose(rotation_vector_from_matrix(matrix) @ axis, NEAR_PI, atol=1e-9)


def test_rotation_error_takes_actual_to_desired():
    rng = np.random.default_rng(41)
    for _ in range(20):
        desired, actual = Rotation.random(2, random_state=rng).as_matrix()
        error = rotation_error(desired, actual)
        np.testing.assert_allclose(matrix_from_rotation_vector(error) @ actual, desired, atol=1e-12)
    np.testing.assert_array_equal(rotation_error(np.eye(3), np.eye(3)), np.zeros(3))


def test_transforms_invert_and_map_points():
    rng = np.random.default_rng(42)
    a2b = transform_from(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
    points = rng.normal(size=(10, 3))
    in_b = transform_points(a2b, points)
    np.testing.assert_allclose(transform_points(invert_transform(a2b), in_b), points, atol=1e-12)
    np.testing.assert_allclose(transform_points(a2b, points[0]), in_b[:1], atol=0)
    # NaN rows (points without a depth) pass through as NaN
    assert np.isnan(transform_points(a2b, [[np.nan, 0.0, 1.0]])).all()


def test_transforms_validate_their_inputs_and_name_the_shape():
    with pytest.raises(ValueError, match=r"a2b: expected shape \(4, 4\), got \(3, 4\)"):
        transform_points(np.eye(4)[:3], np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"points_a: expected shape \(n, 3\), got \(2, 2\)"):
        transform_points(np.eye(4), np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"points_a: expected shape \(3,\), got \(6,\)"):
        transform_points(np.eye(4), np.zeros(6))
    with pytest.raises(ValueError, match="a2b: rotation block is not a proper rotation"):
        invert_transform(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match=r"translation: expected shape \(3,\), got \(2,\)"):
        transform_from(np.eye(3), [0.0, 1.0])
    with pytest.raises(ValueError, match="rotation: not a proper rotation"):
        transform_from(np.diag([1.0, 2.0, 1.0]), np.zeros(3))
    with pytest.raises(ValueError, match=r"rotation: expected shape \(3, 3\), got \(4, 4\)"):
        quaternion_xyzw_from_matrix(np.eye(4))
    with pytest.raises(ValueError, match="quaternion: contains NaN"):
        matrix_from_quaternion_xyzw([0.0, np.nan, 0.0, 1.0])
    with pytest.raises(ValueError, match="rotation_vector: expected shape"):
        matrix_from_rotation_vector([0.0, 1.0])
