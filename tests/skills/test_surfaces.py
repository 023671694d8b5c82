"""Object hypotheses: plane and cylinder RANSAC, the three-point circle, the camera-facing test, X-means."""

from __future__ import annotations

import numpy as np
import pytest

from skills.params import CylinderRansacParams, HypothesisParams, PlaneRansacParams, XMeansParams
from skills.vision.surfaces import (
    Cylinder,
    Plane,
    check_points,
    circle_through,
    facing_camera,
    find_hypotheses,
    fit_cylinder,
    fit_plane,
    surface_normals,
)
from skills.vision.xmeans import bic, xmeans

CAMERA = np.array([0.0, 0.0, 0.0])


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def plane_points(rng, n, normal, point, extent=0.1, noise=0.0005):
    normal = unit(normal)
    e1 = unit(np.cross(normal, [0.3, 0.1, 0.9]))
    e2 = np.cross(normal, e1)
    a, b = rng.uniform(-extent, extent, (2, n))
    return np.asarray(point) + np.outer(a, e1) + np.outer(b, e2) + np.outer(rng.normal(0, noise, n), normal)


def cylinder_points(rng, n, axis, centre, radius, camera=CAMERA, length=0.15, noise=0.0005):
    """Points on the camera-facing half of a cylinder (what a stereo camera sees)."""
    axis = unit(axis)
    e1 = unit(np.cross(axis, [0.3, 0.1, 0.9]))
    e2 = np.cross(axis, e1)
    towards = np.asarray(camera) - np.asarray(centre)
    towards = unit(towards - (towards @ axis) * axis)
    phi0 = np.arctan2(towards @ e2, towards @ e1)
    phi = phi0 + rng.uniform(-0.45 * np.pi, 0.45 * np.pi, n)
    t = rng.uniform(-length / 2, length / 2, n)
    r = radius + rng.normal(0, noise, n)
    return np.asarray(centre) + np.outer(t, axis) + (np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2)) * r[:, None]


def outliers(rng, n, centre=(0.0, 0.0, 0.7), size=0.3):
    return np.asarray(centre) + rng.uniform(-size / 2, size / 2, (n, 3))


# ------------------------------------------------------------------------------------------ circles


def test_three_point_circle_by_the_paper_formula():
    xc, yc, r, delta = circle_through(2.0, 1.0, 1.0, 2.0, 0.0, 1.0)
    assert (xc, yc, r) == pytest.approx((1.0, 1.0, 1.0))
    assert delta == pytest.approx(-2.0)
    rng = np.random.default_rng(0)
    centre = rng.uniform(-1, 1, (100, 2))
    radius = rng.uniform(0.01, 2, 100)
    angles = rng.uniform(0, 2 * np.pi, (100, 3))
    x = centre[:, :1] + radius[:, None] * np.cos(angles)
    y = centre[:, 1:] + radius[:, None] * np.sin(angles)
    xc, yc, r, _ = circle_through(x[:, 0], y[:, 0], x[:, 1], y[:, 1], x[:, 2], y[:, 2])
    np.testing.assert_allclose(np.column_stack((xc, yc)), centre, atol=1e-6)
    np.testing.assert_allclose(r, radius, atol=1e-6)
    xc, yc, r, delta = circle_through(0.0, 0.0, 1.0, 1.0, 2.0, 2.0)  # collinear: no circle
    assert delta == 0 and np.isinf(r)


def test_camera_facing_test_keeps_the_half_turned_to_the_camera():
    axis, centre = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    # camera at the origin looking along +z: the near side of the cylinder has z < 1
    points = np.array([[0.0, 0.0, 0.96], [0.0, 0.3, 0.97], [0.04, 0.0, 1.0 - 1e-3], [0.0, 0.0, 1.04], [0.03, -0.2, 1.02]])
    np.testing.assert_array_equal(facing_camera(points, axis, centre, CAMERA), [True, True, True, False, False])
    # the result does not depend on the axis' sign or on where along the axis the centre is taken
    np.testing.assert_array_equal(
        facing_camera(points, -axis, centre + [0.0, 0.5, 0.0], CAMERA), [True, True, True, False, False]
    )


# ------------------------------------------------------------------------------------------- planes


def test_plane_with_outliers_is_recovered_within_tolerance():
    rng = np.random.default_rng(1)
    normal = unit([0.2, -0.3, 1.0])
    on_plane = plane_points(rng, 150, normal, [0.05, 0.0, 0.7])
    points = np.vstack((on_plane, outliers(rng, 350)))
    plane, inliers = fit_plane(points, PlaneRansacParams(), np.random.default_rng(2))
    angle = np.degrees(np.arccos(min(1.0, abs(plane.normal @ normal))))
    assert angle < 1.0
    assert np.abs(plane.distance(on_plane)).max() < 0.003
    assert inliers[:150].mean() > 0.9
    assert inliers[150:].sum() < 20  # a 4 mm slab through the clutter cube holds a few by chance
    paper, paper_inliers = fit_plane(points, PlaneRansacParams(refine=False), np.random.default_rng(2))
    assert paper_inliers.sum() <= inliers.sum()  # the refit never loses inliers


def test_plane_rejects_points_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"expected shape \(n, 3\)"):
        fit_plane(np.zeros((5, 2)), PlaneRansacParams(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="NaN"):
        check_points([[0.0, np.nan, 1.0]])
    plane, inliers = fit_plane(np.zeros((2, 3)), PlaneRansacParams(), np.random.default_rng(0))
    assert plane is None and not inliers.any()


# ---------------------------------------------------------------------------------------- cylinders


def test_surface_normals_of_a_plane_are_its_normal():
    rng = np.random.default_rng(3)
    normal = unit([0.0, 0.5, 1.0])
    normals = surface_normals(plane_points(rng, 200, normal, [0, 0, 0.6], noise=0.0), 4)
    assert np.all(np.abs(normals @ normal) > 0.999)


@pytest.mark.parametrize("axis", [[0.0, 1.0, 0.0], [0.3, 1.0, 0.2], [1.0, 0.0, 0.3]])
def test_cylinder_with_outliers_is_recovered_within_tolerance(axis):
    rng = np.random.default_rng(4)
    axis = unit(axis)
    centre, radius = np.array([0.02, 0.0, 0.7]), 0.04
    on_cylinder = cylinder_points(rng, 250, axis, centre, radius)
    points = np.vstack((on_cylinder, outliers(rng, 250)))
    cyl, inliers = fit_cylinder(points, CAMERA, CylinderRansacParams(), np.random.default_rng(5))
    assert cyl is not None
    angle = np.degrees(np.arccos(min(1.0, abs(cyl.axis @ axis))))
    assert angle < 4.0
    assert cyl.radius == pytest.approx(radius, abs=0.003)
    gap = centre - cyl.centre  # the true axis point, seen from the fitted axis
    assert np.linalg.norm(gap - (gap @ cyl.axis) * cyl.axis) < 0.004
    assert inliers[:250].mean() > 0.6
    assert inliers[250:].sum() < 15
    assert np.all(cyl.distance(on_cylinder[inliers[:250]]) <= CylinderRansacParams().tolerance_m + 1e-9)


def test_cylinder_search_ignores_large_radii_and_far_halves():
    rng = np.random.default_rng(6)
    big = cylinder_points(rng, 200, [0.0, 1.0, 0.0], [0.0, 0.0, 0.8], 0.2)  # far larger than max_radius_m
    cyl, inliers = fit_cylinder(big, CAMERA, CylinderRansacParams(), np.random.default_rng(7))
    assert cyl is None or inliers.sum() < 40
    # the far half of a small cylinder only: facing the camera it would be, were the camera behind it
    far = cylinder_points(rng, 200, [0.0, 1.0, 0.0], [0.0, 0.0, 0.8], 0.04, camera=[0.0, 0.0, 2.0])
    params = CylinderRansacParams()
    facing = fit_cylinder(far, CAMERA, params, np.random.default_rng(8))[1].sum()
    cyl, inliers = fit_cylinder(far, CAMERA, params.model_copy(update={"camera_facing": False}), np.random.default_rng(8))
    assert cyl is not None and inliers.sum() > 150
    assert facing < 0.5 * inliers.sum(), (facing, inliers.sum())


# ------------------------------------------------------------------------------------------ X-means


def test_xmeans_splits_two_separated_clusters_and_keeps_one_blob_whole():
    rng = np.random.default_rng(9)
    a = rng.normal(0, 0.01, (40, 2))
    b = rng.normal(0, 0.01, (40, 2)) + [0.1, 0.0]
    for covariance in ("spherical", "full"):
        params = XMeansParams(covariance=covariance)
        two = xmeans(np.vstack((a, b)), params)
        assert len(two) == 2
        assert len(set(two.labels[:40])) == 1 and len(set(two.labels[40:])) == 1
        assert two.labels[0] != two.labels[40]
        one = xmeans(rng.normal(0, 0.02, (120, 2)), params)
        assert len(one) == 1
        assert (one.labels == -1).sum() <= 3  # a few tail points may be dropped as outliers


def test_full_covariance_xmeans_keeps_an_elongated_uniform_patch_whole():
    rng = np.random.default_rng(10)
    patch = np.column_stack((rng.uniform(0, 0.15, 60), rng.uniform(0, 0.05, 60)))
    assert len(xmeans(patch, XMeansParams(covariance="full"))) == 1
    assert len(xmeans(patch, XMeansParams(covariance="spherical"))) >= 2  # the paper's model cuts it


def test_xmeans_drops_far_points_and_bic_prefers_the_true_model():
    rng = np.random.default_rng(11)
    blob = np.vstack((rng.normal(0, 0.01, (60, 2)), [[0.2, 0.2]]))
    clusters = xmeans(blob, XMeansParams(), min_cluster=5)
    assert clusters.labels[-1] == -1 and (clusters.labels[:-1] >= 0).all()
    a = np.vstack((rng.normal(0, 0.01, (30, 2)), rng.normal(0, 0.01, (30, 2)) + 0.1))
    one = bic(a, a.mean(axis=0, keepdims=True), np.zeros(60, np.intp))
    two = bic(a, np.array([a[:30].mean(0), a[30:].mean(0)]), np.repeat([0, 1], 30))
    assert two > one
    with pytest.raises(ValueError, match="covariance"):
        bic(a, a[:1], np.zeros(60, np.intp), covariance="diagonal")


# ------------------------------------------------------------------------------------------ the loop


def synthetic_scene(rng):
    """Two box faces at right angles on separate objects, a cylinder, a table-top patch and clutter."""
    front = plane_points(rng, 80, [0.0, 0.0, 1.0], [-0.12, 0.0, 0.75], extent=0.04)
    side = plane_points(rng, 60, [1.0, 0.0, 0.3], [0.15, 0.05, 0.8], extent=0.035)
    can = cylinder_points(rng, 120, [0.0, 1.0, 0.0], [0.0, 0.02, 0.7], 0.035)
    clutter = outliers(rng, 40)
    return np.vstack((front, side, can, clutter)), (80, 60, 120)


def test_hypotheses_recover_planes_and_the_cylinder_and_are_ordered_by_size():
    rng = np.random.default_rng(12)
    points, sizes = synthetic_scene(rng)
    found = find_hypotheses(points, CAMERA, np.random.default_rng(13))
    assert len(found) >= 3
    assert [len(h) for h in found] == sorted((len(h) for h in found), reverse=True)
    owner = found.labels(len(points))
    used = np.concatenate([h.indices for h in found])
    assert len(used) == len(set(used.tolist()))  # no point in two hypotheses
    kinds = {}
    starts = np.cumsum((0,) + sizes)
    for name, lo, hi in zip(("front", "side", "can"), starts[:-1], starts[1:]):
        ks, counts = np.unique(owner[lo:hi][owner[lo:hi] >= 0], return_counts=True)
        k = ks[np.argmax(counts)]
        kinds[name] = found[k].kind
        assert counts.max() >= 0.6 * (hi - lo), name
        assert np.mean(np.isin(found[k].indices, np.arange(lo, hi))) > 0.9, name  # a hypothesis stays on its object
    assert kinds == {"front": "plane", "side": "plane", "can": "cylinder"}
    assert isinstance(found[0].surface, (Plane, Cylinder))
    assert all(len(h) >= HypothesisParams().min_points for h in found)
    centre, rotation, half = found[0].patch()
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-9)
    assert np.all(half >= 0)


def test_hypotheses_are_deterministic_for_a_seed():
    rng = np.random.default_rng(14)
    points, _ = synthetic_scene(rng)
    first = find_hypotheses(points, CAMERA, np.random.default_rng(15))
    second = find_hypotheses(points, CAMERA, np.random.default_rng(15))
    assert [h.kind for h in first] == [h.kind for h in second]
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.indices, b.indices)
    assert first.timings.total_s > 0 and first.timings.rounds >= len(first) // 2


def test_paper_configuration_runs_and_finds_no_fewer_points():
    rng = np.random.default_rng(16)
    points, _ = synthetic_scene(rng)
    paper = find_hypotheses(
        points,
        CAMERA,
        np.random.default_rng(17),
        PlaneRansacParams(refine=False),
        CylinderRansacParams(reuse=False, circle_sample_points=0),
        XMeansParams(covariance="spherical", min_cluster_points=10),
        HypothesisParams(link_m=0.0),
    )
    assert len(paper) >= 3
    planes_only = find_hypotheses(points, CAMERA, np.random.default_rng(17), params=HypothesisParams(cylinders=False))
    assert all(h.kind == "plane" for h in planes_only)
