"""The shared validators: each names the argument and the expected shape, and catches non-finite values."""

from __future__ import annotations

import numpy as np
import pytest

from skills.check import (
    check_array,
    check_descriptors,
    check_finite,
    check_points,
    check_quaternion,
    check_queries,
    check_rotation,
    check_samples,
    check_times,
    check_trajectory,
    check_transform,
    check_vector,
    format_shape,
)


def test_shapes_are_written_as_numpy_prints_them_with_letters_for_free_axes():
    assert format_shape((3,)) == "(3,)"
    assert format_shape(("n", 3)) == "(n, 3)"
    assert format_shape((4, 4)) == "(4, 4)"


def test_wrong_shapes_name_the_argument_the_expected_and_the_given_shape():
    with pytest.raises(ValueError, match=r"^obj2base: expected shape \(4, 4\), got \(3, 4\)$"):
        check_transform(np.eye(4)[:3], "obj2base")
    with pytest.raises(ValueError, match=r"^old: expected shape \(n, 3\), got \(4,\)$"):
        check_points(np.zeros(4), "old")
    with pytest.raises(ValueError, match=r"^goal: expected shape \(7,\), got \(6,\)$"):
        check_vector(np.zeros(6), 7, "goal")
    with pytest.raises(ValueError, match=r"^queries: expected shape \(n, 3\), got \(5, 2\)$"):
        check_queries(np.zeros((5, 2)), 3)
    with pytest.raises(ValueError, match=r"^queries: expected shape \(n, m\), got \(5,\)$"):
        check_queries(np.zeros(5))
    with pytest.raises(ValueError, match=r"^descriptors: expected shape \(n, 128\), got \(2, 64\)$"):
        check_descriptors(np.zeros((2, 64)))
    with pytest.raises(ValueError, match=r"^x: expected shape \(n, d\), got \(3, 0\)$"):
        check_samples(np.zeros((3, 0)), "x")
    with pytest.raises(ValueError, match=r"^paths: expected shape \(B, T, 3\), got \(2, 5, 2\)$"):
        check_array(np.zeros((2, 5, 2)), ("B", "T", 3), "paths")
    with pytest.raises(ValueError, match=r"^y: expected shape \(T, 2\), got \(4, 3\)$"):
        check_trajectory(np.zeros((4, 3)), "y", 2)
    with pytest.raises(ValueError, match=r"^t: expected shape \(4,\), got \(3,\)$"):
        check_times([0.0, 1.0, 2.0], 4)


def test_non_finite_values_are_caught_and_the_row_is_named():
    with pytest.raises(ValueError, match=r"^goal: contains NaN or infinity$"):
        check_vector([0.0, np.inf, 1.0], 3, "goal")
    with pytest.raises(ValueError, match=r"^points: row 2 contains NaN or infinity$"):
        check_points(np.vstack((np.zeros((2, 3)), [[0.0, np.nan, 0.0]])))
    with pytest.raises(ValueError, match=r"^y: sample 1 \(dof 0\) is nan"):
        check_trajectory([[0.0], [np.nan], [1.0]])
    with pytest.raises(ValueError, match=r"^a2b: row 0 contains NaN or infinity$"):
        check_transform(np.full((4, 4), np.nan), "a2b")
    with pytest.raises(ValueError, match=r"^t: contains NaN or infinity$"):
        check_times([0.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="scores: contains NaN"):
        check_finite(np.array([1.0, np.nan]), "scores")
    # finiteness can be waived where NaN means "missing" (triangulated points without a depth)
    assert np.isnan(check_array([[np.nan, 0.0, 0.0]], ("n", 3), "points", finite=False)).any()


def test_valid_input_is_returned_converted():
    points = check_points([[1, 2, 3]])
    assert points.dtype == np.float64 and points.shape == (1, 3)
    assert check_descriptors(np.zeros((2, 128), np.uint8)).dtype == np.float32
    assert check_vector(2.0, 1, "tau").shape == (1,)
    np.testing.assert_array_equal(check_times([1.0, 1.5, 3.0]), [0.0, 0.5, 2.0])
    assert check_trajectory([0.0, 1.0, 2.0]).shape == (3, 1)


def test_rotations_transforms_and_quaternions_must_be_what_they_claim():
    with pytest.raises(ValueError, match="rotation: not a proper rotation"):
        check_rotation(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="rotation: not a proper rotation"):
        check_rotation(2.0 * np.eye(3))
    with pytest.raises(ValueError, match="last row"):
        check_transform(np.vstack((np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0])))
    with pytest.raises(ValueError, match="rotation block is not a proper rotation"):
        check_transform(np.diag([1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"^quaternion: expected shape \(4,\), got \(3,\)$"):
        check_quaternion([0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="quaternion: expected a non-zero quaternion"):
        check_quaternion(np.zeros(4))
    np.testing.assert_array_equal(check_rotation(np.eye(3)), np.eye(3))
