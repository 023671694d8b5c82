"""Camera model, stereo matching, segmentation and gaze geometry on seeded synthetic data."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skills.transforms import check_points, check_transform, invert_transform, transform_from
from skills.vision.camera import PinholeIntrinsics, StereoCalibration
from skills.vision.segmentation import (
    SegmentationParams,
    TableRegion,
    angle_to_axis_deg,
    cluster_sightings,
    on_table,
    textured_blobs,
)
from skills.vision.stereo import StereoMatchParams, match_stereo

K640 = PinholeIntrinsics.from_vertical_fov(640, 480, 50.0)


def random_texture(rng: np.random.Generator, height: int, width: int, blobs: int = 300) -> np.ndarray:
    image = np.full((height, width, 3), 128, np.uint8)
    for _ in range(blobs):
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        cv2.circle(image, centre, int(rng.integers(3, 20)), colour, -1)
    return image


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), depth=st.floats(0.3, 3.0))
def test_triangulation_inverts_projection(seed, depth):
    rng = np.random.default_rng(seed)
    calibration = StereoCalibration(K640, 0.09, transform_from(np.eye(3), rng.normal(size=3)))
    points_cam = np.column_stack((rng.uniform(-0.3, 0.3, 20) * depth, rng.uniform(-0.2, 0.2, 20) * depth, np.full(20, depth)))
    uv_left = K640.project(points_cam)
    uv_right = K640.project(points_cam - [0.09, 0.0, 0.0])
    np.testing.assert_allclose(calibration.triangulate(uv_left, uv_right), points_cam, atol=1e-9)
    back = calibration.triangulate_base(uv_left, uv_right)
    np.testing.assert_allclose(back, points_cam + calibration.left2base[:3, 3], atol=1e-9)


def test_intrinsics_reject_impossible_values():
    with pytest.raises(ValueError, match="fovy_deg"):
        PinholeIntrinsics.from_vertical_fov(320, 240, 180.0)
    with pytest.raises(ValueError, match="image size"):
        PinholeIntrinsics.from_vertical_fov(0, 240, 50.0)
    with pytest.raises(ValueError, match="left2base: expected shape \\(4, 4\\)"):
        StereoCalibration(K640, 0.09, np.eye(3))
    with pytest.raises(ValueError, match="NaN"):
        check_points([[0.0, np.nan, 1.0]])
    with pytest.raises(ValueError, match="proper rotation"):
        check_transform(np.diag([1.0, 1.0, -1.0, 1.0]))


@pytest.mark.parametrize("disparity", [16.3, 23.37, 41.81])
def test_epipolar_matching_recovers_subpixel_disparity(disparity):
    rng = np.random.default_rng(3)
    left = random_texture(rng, 480, 640)
    right = cv2.warpAffine(left, np.float32([[1, 0, -disparity], [0, 1, 0]]), (640, 480), flags=cv2.INTER_LINEAR)
    calibration = StereoCalibration(K640, 0.09, np.eye(4))
    matches = match_stereo(left, right, calibration, StereoMatchParams())
    assert len(matches) > 100
    error = matches.uv_left[:, 0] - matches.uv_right[:, 0] - disparity
    assert np.median(np.abs(error)) < 0.1
    assert np.percentile(np.abs(error), 95) < 0.3
    np.testing.assert_allclose(matches.uv_left[:, 1], matches.uv_right[:, 1])
    assert np.median(matches.points_cam[:, 2]) == pytest.approx(K640.fx * 0.09 / disparity, rel=0.01)



def test_the_right_image_described_on_a_second_thread_gives_the_same_matches():
    rng = np.random.default_rng(8)
    left = random_texture(rng, 480, 640)
    right = cv2.warpAffine(left, np.float32([[1, 0, -21.4], [0, 1, 0]]), (640, 480), flags=cv2.INTER_LINEAR)
    calibration = StereoCalibration(K640, 0.09, np.eye(4))
    mask = np.zeros((480, 640), bool)
    mask[:, 100:] = True
    runs = [match_stereo(left, right, calibration, StereoMatchParams(parallel_cameras=p), mask) for p in (False, True, True)]
    assert len(runs[0]) > 100
    for other in runs[1:]:
        for name in ("uv_left", "uv_right", "descriptors", "points_base"):
            np.testing.assert_array_equal(getattr(other, name), getattr(runs[0], name))

def test_matching_rejects_points_with_no_counterpart_on_their_row():
    rng = np.random.default_rng(4)
    left = random_texture(rng, 240, 320, 120)
    right = np.roll(left, 9, axis=0)  # a vertical shift: nothing lies on its epipolar line any more
    matches = match_stereo(left, right, StereoCalibration(PinholeIntrinsics.from_vertical_fov(320, 240, 50), 0.09, np.eye(4)), StereoMatchParams())
    assert len(matches) < 5


def scene_with_two_patches(rng):
    image = np.clip(rng.normal(150, 2, (240, 320, 3)), 0, 255).astype(np.uint8)
    image[60:120, 40:100] = np.kron(rng.integers(0, 256, (10, 10, 3)), np.ones((6, 6, 1))).astype(np.uint8)
    image[140:220, 200:290] = np.kron(rng.integers(0, 256, (16, 18, 3)), np.ones((5, 5, 1))).astype(np.uint8)
    return image


def test_textured_blobs_find_each_patch_and_ignore_the_plain_background():
    rng = np.random.default_rng(5)
    blobs = textured_blobs(scene_with_two_patches(rng), SegmentationParams())
    assert len(blobs) == 2
    big, small = blobs
    assert big.area_px > small.area_px
    np.testing.assert_allclose(big.centroid_uv, [244.5, 179.5], atol=4)
    np.testing.assert_allclose(small.centroid_uv, [69.5, 89.5], atol=4)
    assert textured_blobs(np.full((240, 320, 3), 150, np.uint8), SegmentationParams()) == []


def two_patches_at_two_depths(rng, near_disparity=34.0, far_disparity=25.0):
    """A left/right pair with a near patch (0.68 m) overlapping a farther one (0.93 m) in the image."""
    left = np.clip(rng.normal(150, 2, (240, 320, 3)), 0, 255).astype(np.uint8)
    right = left.copy()
    far = np.kron(rng.integers(0, 256, (24, 24, 3)), np.ones((4, 4, 1))).astype(np.uint8)
    near = np.kron(rng.integers(0, 256, (18, 18, 3)), np.ones((4, 4, 1))).astype(np.uint8)
    for image, shift in ((left, 0.0), (right, 1.0)):
        for patch, (u0, v0), disparity in ((far, (140, 60), far_disparity), (near, (100, 100), near_disparity)):
            u = int(round(u0 - shift * disparity))
            image[v0 : v0 + patch.shape[0], u : u + patch.shape[1]] = patch
    return left, right


def test_cluster_sightings_separate_touching_patches_by_depth_and_locate_them():
    rng = np.random.default_rng(6)
    left, right = two_patches_at_two_depths(rng)
    k = PinholeIntrinsics.from_vertical_fov(320, 240, 50)
    calibration = StereoCalibration(k, 0.09, np.eye(4))
    matches = match_stereo(left, right, calibration, StereoMatchParams())
    sightings = cluster_sightings(matches, calibration, SegmentationParams())
    depths = sorted(float(np.median(s.points_base[:, 2])) for s in sightings if len(s) >= 10)
    assert depths == pytest.approx([k.fx * 0.09 / 34.0, k.fx * 0.09 / 25.0], rel=0.02)
    for sighting in sightings:
        spread = np.ptp(sighting.points_base[:, 2])
        assert spread < 0.05, "a sighting never spans both depths"
        expected = k.ray(sighting.centroid_uv)[0]
        np.testing.assert_allclose(sighting.centroid_base, expected * np.median(sighting.points_base[:, 2]) / expected[2], atol=1e-9)


def test_on_table_keeps_points_above_the_top_and_over_it():
    table = TableRegion((0.6, 0.0, 0.7), (0.4, 0.8))
    points = np.array([[0.6, 0.0, 0.75], [0.6, 0.0, 0.702], [0.9, 0.0, 0.75], [0.6, 0.3, 1.3], [0.45, -0.35, 0.8]])
    np.testing.assert_array_equal(on_table(points, table, SegmentationParams()), [True, False, False, False, True])


def test_angle_to_axis_signs_follow_the_image_axes():
    cam2base = np.eye(4)
    total, horizontal, vertical = angle_to_axis_deg(np.array([0.1, 0.0, 1.0]), cam2base)
    assert horizontal == pytest.approx(np.degrees(np.arctan(0.1))) and vertical == pytest.approx(0.0)
    assert total == pytest.approx(horizontal)
    _, _, vertical = angle_to_axis_deg(np.array([0.0, 0.2, 1.0]), cam2base)
    assert vertical > 0
    rotated = transform_from(cv2.Rodrigues(np.array([0.0, 0.3, 0.0]))[0], [0.5, 0.0, 0.0])
    point = rotated[:3, :3] @ [0.0, 0.0, 2.0] + rotated[:3, 3]
    assert angle_to_axis_deg(point, rotated)[0] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(invert_transform(rotated) @ rotated, np.eye(4), atol=1e-12)
