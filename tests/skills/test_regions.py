"""Region features of a uniformly coloured object (issue 18): MSER regions found, matched, triangulated, motion recovered.

The images are rendered here: a box of one colour (its faces shaded by a fixed light) on a plain
background, seen by a rectified stereo pair, drawn at 4x and reduced (anti-aliased edges), with
seeded pixel noise.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from skills.learning.accumulation import AccumulationParams, FeatureSet, ObjectModel
from skills.transforms import transform_from, transform_points
from skills.vision.camera import PinholeIntrinsics, StereoCalibration
from skills.vision.reidentify import centroid_motion, refine_motion
from skills.vision.regions import (Region, RegionParams, detect_regions, in_front_of_texture, match_regions, region_descriptor, region_points,
                                   search_regions, untextured)
from skills.vision.rigid_motion import RigidMotionParams
from skills.vision.segmentation import SegmentationParams, texture_mask, with_region_labels, with_region_points
from skills.vision.stereo import StereoMatches, StereoMatchParams, match_stereo

K = PinholeIntrinsics.from_vertical_fov(640, 480, 50.0)
BASELINE_M = 0.09
SUPERSAMPLE = 4
BACKGROUND = (140, 105, 75)
LIGHT = np.array([0.3, -0.8, -0.5]) / np.linalg.norm([0.3, -0.8, -0.5])
# the six faces of a unit box: outward normal and corner indices (counter-clockwise seen from outside)
_FACES = ((0, (0, 3, 2, 1)), (1, (4, 5, 6, 7)), (2, (0, 1, 5, 4)), (3, (2, 3, 7, 6)), (4, (1, 2, 6, 5)), (5, (0, 4, 7, 3)))


def box_pose(yaw_deg: float, shift=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A box 0.8 m in front of the left camera, tilted towards it so that three faces show, turned by ``yaw_deg`` about its own axis."""
    tilt = np.radians(-35.0)
    rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    yaw = np.radians(yaw_deg)
    ry = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    return transform_from(rx @ ry, np.array([0.03, 0.02, 0.8]) + np.asarray(shift))


def box_corners(size: tuple[float, float, float], pose: np.ndarray) -> np.ndarray:
    half = np.asarray(size) / 2
    signs = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]])
    return transform_points(pose, signs * half)


def render(corners: np.ndarray, colour: tuple[int, int, int], camera_x_m: float, rng: np.random.Generator) -> np.ndarray:
    """The box seen by a camera at ``camera_x_m`` on the left camera's x axis: RGB (480, 640, 3) uint8."""
    big = np.empty((K.height * SUPERSAMPLE, K.width * SUPERSAMPLE, 3), np.uint8)
    big[:] = BACKGROUND
    centre = corners.mean(axis=0)
    eye = np.array([camera_x_m, 0.0, 0.0])
    faces = []
    for _, index in _FACES:
        quad = corners[list(index)]
        normal = np.cross(quad[1] - quad[0], quad[2] - quad[0])
        normal /= np.linalg.norm(normal)
        if np.dot(quad.mean(axis=0) - centre, normal) < 0:
            normal = -normal
        if np.dot(normal, eye - quad.mean(axis=0)) <= 0:
            continue  # faces away from this camera
        faces.append((float(np.linalg.norm(quad.mean(axis=0) - eye)), quad, normal))
    for _, quad, normal in sorted(faces, key=lambda f: -f[0]):
        shade = 0.45 + 0.55 * max(float(-np.dot(normal, LIGHT)), 0.0)
        p = quad - eye
        uv = np.column_stack((K.fx * p[:, 0] / p[:, 2] + K.cx, K.fy * p[:, 1] / p[:, 2] + K.cy))
        pts = np.round((uv + 0.5) * SUPERSAMPLE - 0.5).astype(np.int32)
        cv2.fillConvexPoly(big, pts, tuple(int(c * shade) for c in colour), lineType=cv2.LINE_8)
    image = cv2.resize(big, (K.width, K.height), interpolation=cv2.INTER_AREA).astype(float)
    return np.clip(image + rng.normal(0, 1.5, image.shape), 0, 255).astype(np.uint8)


def distance_to_box(points: np.ndarray, size: tuple[float, float, float], pose: np.ndarray) -> np.ndarray:
    """Distance (n,) of points (n, 3) to the surface of the box, m."""
    local = transform_points(np.linalg.inv(pose), points)
    half = np.asarray(size) / 2
    outside = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=1)
    inside = np.min(half - np.abs(local), axis=1)
    return np.where(outside > 0, outside, np.maximum(inside, 0.0))


SIZE = (0.09, 0.07, 0.12)
COLOUR = (40, 110, 200)
CALIBRATION = StereoCalibration(K, BASELINE_M, np.eye(4))


def stereo_pair(pose: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    corners = box_corners(SIZE, pose)
    return render(corners, COLOUR, 0.0, rng), render(corners, COLOUR, BASELINE_M, rng)


def test_a_uniform_box_gives_no_point_features_but_its_regions_are_found_matched_and_triangulated():
    params = RegionParams()
    left, right = stereo_pair(box_pose(20.0), seed=3)
    assert len(match_stereo(left, right, CALIBRATION, StereoMatchParams())) < 10  # too few for a hypothesis (min_points 10)
    regions_l, regions_r = detect_regions(left, params), detect_regions(right, params)
    assert len(regions_l) >= 3 and len(regions_r) >= 3  # three faces (and their union)
    pairs = match_regions(regions_l, regions_r, params, 1.0, 200.0)
    assert len(pairs) >= 3
    for i, j in pairs:  # matched regions: same rows, same colour, positive disparity
        assert abs(regions_l[i].bbox[1] - regions_r[j].bbox[1]) <= params.row_tolerance_px
        assert regions_l[i].centroid_uv[0] > regions_r[j].centroid_uv[0]
    found = region_points(left, right, regions_l, regions_r, pairs, CALIBRATION, params)
    assert len(found) >= 60
    error = distance_to_box(found.points_cam, SIZE, box_pose(20.0))
    # measured: median 1.1 mm, 90th percentile 6.2 mm (filled points of the silhouettes of two faces lie on chords)
    assert np.median(error) < 0.003 and np.percentile(error, 90) < 0.008, (np.median(error), np.percentile(error, 90))
    assert found.descriptors.shape == (len(found), 128) and np.all(np.isfinite(found.descriptors))


def test_the_rigid_motion_of_a_uniform_box_is_recovered_from_its_region_points():
    params = SegmentationParams(regions=RegionParams(enabled=True))
    stereo = StereoMatchParams()
    before_pose, after_pose = box_pose(20.0), box_pose(35.0, shift=(0.04, 0.0, 0.01))

    def features(pose: np.ndarray, seed: int) -> FeatureSet:
        left, right = stereo_pair(pose, seed)
        matches, added = with_region_points(left, right, CALIBRATION, match_stereo(left, right, CALIBRATION, stereo), params, stereo)
        assert added >= 60
        return FeatureSet(matches.points_base, matches.uv_left, matches.descriptors)

    before, after = features(before_pose, 5), features(after_pose, 6)
    model = ObjectModel.from_hypothesis(before, AccumulationParams(), RigidMotionParams())
    # the region points' descriptors all look alike along a uniform edge: the motion of their points checks theirs
    prior = refine_motion(before.points_base, after.points_base, centroid_motion(before.points_base, after.points_base,
                                                                                 params.regions.reidentify), params.regions.reidentify)
    outcome = model.update(before, after, np.random.default_rng(0), prior=prior)
    assert outcome.moved
    truth = after_pose @ np.linalg.inv(before_pose)
    centre = box_corners(SIZE, before_pose).mean(axis=0)
    moved_centre = outcome.motion.apply(centre[None])[0]
    assert np.linalg.norm(moved_centre - transform_points(truth, centre[None])[0]) < 0.008
    assert abs(np.degrees(outcome.motion.angle_rad) - 15.0) < 3.0
    assert outcome.confirmed >= 20


def test_regions_surrounded_by_texture_are_left_to_the_point_features():
    """A uniform patch of a textured object lies among textured pixels: no region points there."""
    rng = np.random.default_rng(7)
    image = np.full((480, 640, 3), BACKGROUND, np.uint8)
    for _ in range(3000):  # a densely textured panel (as the simulator's textures) with one uniform square inside it
        centre = (int(rng.integers(150, 490)), int(rng.integers(100, 380)))
        cv2.circle(image, centre, int(rng.integers(3, 12)), tuple(int(c) for c in rng.integers(0, 256, 3)), -1)
    cv2.rectangle(image, (300, 200), (340, 240), (200, 60, 60), -1)
    cv2.rectangle(image, (520, 60), (600, 120), (60, 200, 60), -1)  # a uniform object alone on the background
    params = SegmentationParams(regions=RegionParams(enabled=True))
    regions = detect_regions(image, params.regions)
    kept = untextured(regions, texture_mask(image, params), params.regions)
    assert any(r.bbox[0] >= 515 and r.bbox[2] <= 605 for r in kept)  # the lone square
    assert not any(295 <= r.centroid_uv[0] <= 345 and 195 <= r.centroid_uv[1] <= 245 for r in kept)
    assert any(295 <= r.centroid_uv[0] <= 345 and 195 <= r.centroid_uv[1] <= 245 for r in regions)  # found, then left out


def test_region_points_are_off_when_disabled_and_deterministic_otherwise():
    left, right = stereo_pair(box_pose(10.0), seed=11)
    stereo = StereoMatchParams()
    base = match_stereo(left, right, CALIBRATION, stereo)
    off = SegmentationParams(regions=RegionParams(enabled=False))
    assert with_region_points(left, right, CALIBRATION, base, off, stereo) == (base, 0)
    a, n = with_region_points(left, right, CALIBRATION, base, SegmentationParams(regions=RegionParams(enabled=True)), stereo)
    b, m = with_region_points(left, right, CALIBRATION, base, SegmentationParams(regions=RegionParams(enabled=True)), stereo)
    assert n == m > 0 and np.array_equal(a.points_base, b.points_base) and np.array_equal(a.descriptors, b.descriptors)
    assert isinstance(a, StereoMatches) and len(a) == len(base) + n


def test_region_descriptor_tells_colours_and_shapes_apart():
    image = np.full((120, 160, 3), 30, np.uint8)
    cv2.rectangle(image, (10, 10), (70, 40), (200, 50, 50), -1)
    cv2.circle(image, (120, 80), 25, (50, 50, 200), -1)
    rect = np.all(image == (200, 50, 50), axis=2)
    disc = np.all(image == (50, 50, 200), axis=2)
    a, b = region_descriptor(image, rect), region_descriptor(image, disc)
    assert a.shape == b.shape == (5,)
    assert np.linalg.norm(a[:3] - b[:3]) > 0.2 and abs(a[3] - b[3]) > 0.05
    assert np.array_equal(region_descriptor(image, np.zeros_like(rect)), np.zeros(5))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="expected shape"):
        detect_regions(np.zeros((10, 10), np.uint8), RegionParams())
    with pytest.raises(ValueError, match="min_area_frac"):
        RegionParams(min_area_frac=0.2, max_area_frac=0.1)


def _region(u0: int, hu: tuple[float, float]) -> Region:
    mask = np.zeros((480, 640), bool)
    mask[160:281, u0:u0 + 90] = True
    return Region(mask, (u0, 160, u0 + 89, 280), int(mask.sum()), np.array([u0 + 44.5, 220.0]), np.array([90.0, 150.0, 140.0]),
                  np.array([hu[0], hu[1], 7.0, 8.0, 15.0, 11.0, 15.0]))


def test_a_noise_level_second_moment_does_not_keep_a_face_on_box_front_unmatched():
    # measured on uni00's learning scene: its front's log Hu moments 0.75, 5.08 (left) and 0.76, 3.55 (right): both
    # second moments lie below 1e-3, pixel noise; a real difference of shape above that still parts a pair
    params = RegionParams()
    left, right = [_region(398, (0.75, 5.08))], [_region(330, (0.76, 3.55))]
    assert match_regions(left, right, params, 1.0, 200.0) == [(0, 0)]
    assert match_regions(left, right, params.model_copy(update={"shape_max_log": 30.0}), 1.0, 200.0) == []
    assert match_regions([_region(398, (0.75, 1.9))], [_region(330, (0.76, 2.6))], params, 1.0, 200.0) == []


def test_region_labels_name_the_region_each_added_edge_point_outlines():
    left, right = stereo_pair(box_pose(10.0), seed=11)
    stereo = StereoMatchParams()
    base = match_stereo(left, right, CALIBRATION, stereo)
    on = SegmentationParams(regions=RegionParams(enabled=True))
    combined, labels = with_region_labels(left, right, CALIBRATION, base, on, stereo)
    _, count = with_region_points(left, right, CALIBRATION, base, on, stereo)
    assert labels.shape == (len(combined),) and np.all(labels[:len(base)] == -1)
    assert np.count_nonzero(labels >= 0) == count > 0 and np.all(labels[len(base):] >= 0)
    off, none = with_region_labels(left, right, CALIBRATION, base, SegmentationParams(regions=RegionParams(enabled=False)), stereo)
    assert off is base and np.all(none == -1) and len(none) == len(base)


def _true_disparity(region: Region, pose: np.ndarray) -> float:
    """The disparity (px) of the box's centre, the region's expected one to within its depth extent."""
    return K.fx * BASELINE_M / float(pose[2, 3])


def test_a_left_region_without_a_right_region_is_found_by_searching_the_right_image():
    pose = box_pose(10.0)
    left, right = stereo_pair(pose, seed=5)
    params = RegionParams(enabled=True)
    regions = detect_regions(left, params)
    found = search_regions(left, right, regions, list(range(len(regions))), params, 1.0, 200.0)
    assert found  # the faces (and their union) are found without any right-image region
    expected = _true_disparity(regions[0], pose)
    assert all(abs(d - expected) < 8.0 for d in found.values())  # within the box's depth extent of ~5 px
    points = region_points(left, right, regions, [], [], CALIBRATION, params, found)
    assert len(points) >= 30 and set(np.unique(points.region)) <= set(range(len(found)))
    assert np.median(distance_to_box(points.points_cam, SIZE, pose)) < 0.004
    matched = region_points(left, right, regions, detect_regions(right, params), match_regions(regions, detect_regions(right, params), params, 1.0, 200.0),
                            CALIBRATION, params)
    assert np.median(distance_to_box(points.points_cam, SIZE, pose)) < 2 * max(np.median(distance_to_box(matched.points_cam, SIZE, pose)), 0.001)


def test_the_right_image_search_gives_nothing_where_the_region_is_absent_or_ambiguous():
    pose = box_pose(10.0)
    left, right = stereo_pair(pose, seed=5)
    params = RegionParams(enabled=True)
    regions = detect_regions(left, params)
    everything = list(range(len(regions)))
    empty = np.clip(np.random.default_rng(2).normal(0, 1.5, right.shape) + np.array(BACKGROUND), 0, 255).astype(np.uint8)
    assert search_regions(left, empty, regions, everything, params, 1.0, 200.0) == {}  # hidden in the right image: flat cost
    u0, v0, u1, v1 = regions[0].bbox
    expected = int(round(_true_disparity(regions[0], pose)))
    twice = right.copy()  # a twin of the box 120 px further left in the right image (disparity 120 px larger, still in range)
    crop = right[v0 - 8:v1 + 8, u0 - expected - 8:u1 - expected + 8]
    twice[v0 - 8:v1 + 8, u0 - expected - 128:u1 - expected - 112] = crop
    assert 0 not in search_regions(left, twice, regions, everything, params, 1.0, 200.0)
    assert 0 in search_regions(left, twice, regions, everything, params, 1.0, expected + 60.0)  # the range excludes the twin


def test_with_region_labels_adds_the_searched_regions_points_only_with_right_search_on():
    left, right = stereo_pair(box_pose(10.0), seed=11)
    stereo = StereoMatchParams()
    base = match_stereo(left, right, CALIBRATION, stereo)
    # colour_distance so small that no right region matches: as when the right region merges with a neighbour
    unmatched = RegionParams(enabled=True, color_distance=1e-3)
    _, on = with_region_labels(left, right, CALIBRATION, base, SegmentationParams(regions=unmatched), stereo)
    _, off = with_region_labels(left, right, CALIBRATION, base, SegmentationParams(regions=unmatched.model_copy(
        update={"right_search": False})), stereo)
    assert np.count_nonzero(on >= 0) >= 30 and np.count_nonzero(off >= 0) == 0
    # matched as usual, the search adds nothing: a region the matched ones cover is not searched (it would add its points twice)
    usual = RegionParams(enabled=True)
    with_search, labels = with_region_labels(left, right, CALIBRATION, base, SegmentationParams(regions=usual), stereo)
    without, labels_off = with_region_labels(left, right, CALIBRATION, base, SegmentationParams(regions=usual.model_copy(
        update={"right_search": False})), stereo)
    assert np.array_equal(labels, labels_off) and np.array_equal(with_search.points_base, without.points_base)
    assert np.count_nonzero(labels >= 0) > 0


def test_a_region_beside_texture_is_kept_only_when_that_texture_lies_behind_it():
    params = RegionParams()
    region = _region(300, (0.7, 2.0))  # columns 300-389, rows 160-280, disparity 60 px
    rng = np.random.default_rng(3)
    above = np.column_stack((rng.uniform(300, 390, 20), rng.uniform(148, 158, 20)))  # corners along its top edge
    far_away = np.array([[100.0, 100.0], [600.0, 400.0]])
    uv = np.vstack((above, far_away))
    behind = np.concatenate((np.full(20, 40.0), [60.0, 60.0]))  # a neighbour 20 px of disparity behind (the far ones do not count)
    assert in_front_of_texture(region, 60.0, uv, behind, params)
    same = np.concatenate((rng.uniform(57.0, 63.0, 20), [40.0, 40.0]))  # the region's own corners: a patch of a textured object
    assert not in_front_of_texture(region, 60.0, uv, same, params)
    in_front = np.concatenate((np.full(20, 80.0), [40.0, 40.0]))  # texture in front of it hides part of it: not a neighbour behind
    assert not in_front_of_texture(region, 60.0, uv, in_front, params)
    assert not in_front_of_texture(region, 60.0, far_away, np.array([40.0, 40.0]), params)  # no point near it: no depth evidence
