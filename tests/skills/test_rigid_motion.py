"""Horn's absolute orientation and RANSAC motion estimation on seeded synthetic feature sets."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from skills.vision.rigid_motion import RigidMotionParams, absolute_orientation, estimate_rigid_motion


def random_motion(rng, max_angle=0.8, max_shift=0.1):
    rotation = Rotation.from_rotvec(rng.normal(size=3) / np.sqrt(3) * rng.uniform(0, max_angle)).as_matrix()
    return rotation, rng.uniform(-max_shift, max_shift, 3)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_absolute_orientation_recovers_an_exact_motion(seed):
    rng = np.random.default_rng(seed)
    old = rng.uniform(-0.05, 0.05, (int(rng.integers(3, 40)), 3)) + [0.6, 0.0, 0.8]
    rotation, translation = random_motion(rng, max_angle=3.0)
    new = old @ rotation.T + translation
    r, t = absolute_orientation(old, new)
    np.testing.assert_allclose(r, rotation, atol=1e-8)
    np.testing.assert_allclose(t, translation, atol=1e-8)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_ransac_ignores_mismatches_and_names_the_inliers():
    rng = np.random.default_rng(1)
    old = rng.uniform(-0.05, 0.05, (60, 3)) + [0.6, 0.1, 0.8]
    rotation, translation = random_motion(rng, max_angle=0.5)
    new = old @ rotation.T + translation + rng.normal(0, 0.002, old.shape)
    outliers = rng.choice(60, 20, replace=False)
    new[outliers] = rng.uniform(-0.3, 0.3, (20, 3)) + [0.6, 0.0, 0.8]
    motion = estimate_rigid_motion(old, new, RigidMotionParams(), np.random.default_rng(0))
    assert motion is not None
    expected = np.ones(60, bool)
    expected[outliers] = False
    assert np.array_equal(motion.inliers, expected)
    # t is expressed about the base origin, a metre away: compare where the object's centre goes.
    centre = old.mean(axis=0)
    np.testing.assert_allclose(motion.apply(centre)[0], rotation @ centre + translation, atol=0.003)
    assert motion.angle_rad == pytest.approx(Rotation.from_matrix(rotation).magnitude(), abs=0.02)
    np.testing.assert_allclose(motion.apply(old[expected]), new[expected], atol=0.01)


def test_motion_measure_decides_whether_the_object_moved():
    params = RigidMotionParams(translation_weight=1.0, rotation_weight_m_per_rad=0.05, motion_threshold_m=0.012)
    rng = np.random.default_rng(2)
    old = rng.uniform(-0.05, 0.05, (30, 3))
    still = estimate_rigid_motion(old, old + rng.normal(0, 0.001, old.shape), params, np.random.default_rng(0))
    assert still is not None and not still.moved(params)
    pushed = estimate_rigid_motion(old, old + [0.03, 0.0, 0.0], params, np.random.default_rng(0))
    assert pushed.moved(params) and pushed.magnitude(params) == pytest.approx(0.03, abs=1e-6)
    turned = Rotation.from_rotvec([0.0, 0.0, 0.4]).as_matrix()
    spun = estimate_rigid_motion(old, old @ turned.T, params, np.random.default_rng(0))
    assert spun.moved(params) and spun.magnitude(params) == pytest.approx(0.05 * 0.4, abs=1e-6)


def test_too_few_pairs_and_bad_input():
    params = RigidMotionParams()
    rng = np.random.default_rng(0)
    assert estimate_rigid_motion(np.zeros((2, 3)), np.zeros((2, 3)), params, rng) is None
    with pytest.raises(ValueError, match=r"old and new: expected equal shapes"):
        estimate_rigid_motion(np.zeros((5, 3)), np.zeros((4, 3)), params, rng)
    with pytest.raises(ValueError, match="NaN"):
        estimate_rigid_motion(np.full((5, 3), np.nan), np.zeros((5, 3)), params, rng)
    with pytest.raises(ValueError, match=r"expected shape \(n, 3\)"):
        absolute_orientation(np.zeros((5, 2)), np.zeros((5, 2)))


def test_same_seed_same_answer():
    rng = np.random.default_rng(3)
    old = rng.uniform(-0.05, 0.05, (40, 3))
    new = old + [0.02, 0.01, 0.0] + rng.normal(0, 0.003, old.shape)
    a = estimate_rigid_motion(old, new, RigidMotionParams(), np.random.default_rng(7))
    b = estimate_rigid_motion(old, new, RigidMotionParams(), np.random.default_rng(7))
    assert np.array_equal(a.rotation, b.rotation) and np.array_equal(a.inliers, b.inliers)
