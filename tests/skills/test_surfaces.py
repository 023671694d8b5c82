"""Object hypotheses: plane and cylinder RANSAC, the three-point circle, the camera-facing test, X-means."""

from __future__ import annotations

import numpy as np
import pytest

from skills.vision.surfaces import (
    Cylinder,
    CylinderRansacParams,
    Hypothesis,
    HypothesisParams,
    Plane,
    PlaneRansacParams,
    PlaneSearch,
    check_points,
    circle_through,
    facing_camera,
    find_hypotheses,
    fit_cylinder,
    fit_plane,
    join_by_region,
    merge_faces,
    surface_normals,
)
from skills.vision.xmeans import XMeansParams, _split_test, bic, kmeans, xmeans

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
    quick, quick_inliers = fit_plane(points, PlaneRansacParams(preemptive_points=160), np.random.default_rng(2))
    assert np.degrees(np.arccos(min(1.0, abs(quick.normal @ normal)))) < 1.0 and quick_inliers[:150].mean() > 0.9


def test_plane_rejects_points_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"expected shape \(n, 3\)"):
        fit_plane(np.zeros((5, 2)), PlaneRansacParams(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="NaN"):
        check_points([[0.0, np.nan, 1.0]])
    plane, inliers = fit_plane(np.zeros((2, 3)), PlaneRansacParams(), np.random.default_rng(0))
    assert plane is None and not inliers.any()


# ---------------------------------------------------------------------------------------- cylinders


def test_plane_search_over_a_shrinking_pool_counts_exactly_and_keeps_surviving_samples():
    rng = np.random.default_rng(40)
    points = np.vstack((plane_points(rng, 120, [0, 0, 1], [0, 0, 0.7]), plane_points(rng, 80, [1, 0, 0.2], [0.2, 0, 0.7]),
                        outliers(rng, 40)))
    params = PlaneRansacParams(refine=False)
    search = PlaneSearch(points, params, np.random.default_rng(41))
    pool = np.arange(len(points))
    plane, inliers = search.fit(pool)
    assert inliers.sum() >= 110 and abs(abs(plane.normal[2]) - 1) < 0.05
    first_triples = search.triples.copy()
    pool = pool[~inliers]
    plane, inliers = search.fit(pool)
    assert inliers.sum() >= 70 and abs(plane.normal[0]) > 0.9
    survived = np.all(np.isin(first_triples, pool), axis=1)
    assert survived.any()
    np.testing.assert_array_equal(search.triples[survived], first_triples[survived])  # kept, not redrawn
    assert np.all(np.isin(search.triples, pool))  # every sample lies in the current pool
    # the updated counts are the counts on the pool
    distance = search.planes32 @ np.hstack((points[pool], np.ones((len(pool), 1)))).astype(np.float32).T
    np.testing.assert_array_equal(search.counts[search.valid], (np.abs(distance) <= np.float32(params.tolerance_m)).sum(axis=1)[search.valid])
    assert search.fit(pool[:2])[0] is None
    with pytest.raises(ValueError, match="shape"):
        search.fit(np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="below"):
        search.fit(np.array([0, 1, len(points)]))


def test_closed_form_least_eigenvectors_match_eigh_and_fall_back_on_repeated_eigenvalues():
    from skills.vision.surfaces import _least_eigenvectors

    rng = np.random.default_rng(22)
    x = rng.normal(size=(300, 5, 3)) * np.array([0.01, 0.008, 0.001])
    x -= x.mean(axis=1, keepdims=True)
    scatter = x.transpose(0, 2, 1) @ x
    ours, reference = _least_eigenvectors(scatter), np.linalg.eigh(scatter)[1][:, :, 0]
    np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-12)
    assert np.all(np.abs((ours * reference).sum(axis=1)) > 1 - 1e-9)
    repeated = np.array([np.eye(3), np.diag([1.0, 1.0, 2.0]), np.zeros((3, 3))])
    vectors = _least_eigenvectors(repeated)
    for matrix, vector in zip(repeated, vectors):
        least = np.linalg.eigvalsh(matrix)[0]
        np.testing.assert_allclose(matrix @ vector, least * vector, atol=1e-12)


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
    # the circle with most points within tolerance_m: on the visible half-arc a circle a few mm larger
    # and shifted back by as much holds as many, so radius and axis are determined to about the tolerance
    tolerance = CylinderRansacParams().tolerance_m
    assert cyl.radius == pytest.approx(radius, abs=tolerance)
    gap = centre - cyl.centre  # the true axis point, seen from the fitted axis
    assert np.linalg.norm(gap - (gap @ cyl.axis) * cyl.axis) < 1.5 * tolerance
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


def test_split_test_is_a_local_two_means_and_the_bic_comparison():
    rng = np.random.default_rng(21)
    params = XMeansParams()
    for gap in (0.0, 0.01, 0.04):  # one blob, touching blobs, two separate blobs
        x = np.vstack((rng.normal(0, 0.01, (30, 2)), rng.normal(gap, 0.01, (20, 2))))
        accept, children = _split_test(x, params, 3, x.mean(axis=0))
        # the same as k-means from the children and the BIC of the two against the one
        centres, labels = kmeans(x, children, params.kmeans_iterations)
        np.testing.assert_allclose(centres, children, atol=1e-12)
        one = bic(x, x.mean(axis=0, keepdims=True), np.zeros(len(x), np.intp), "spherical", params.min_std_m)
        assert accept == (bic(x, centres, labels, "spherical", params.min_std_m) > one)
        if gap == 0.04:
            assert accept
        if gap == 0.0:
            assert not accept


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


# ------------------------------------------------------------------------------------------ face merging

BOX_CAMERA = np.array([-0.6, 0.0, 0.7])  # above and in front (-x) of the boxes, like the robot's head


def face_hypothesis(rng, offset, corner, u, v, normal, spacing=0.01, noise=0.0005):
    """A plane hypothesis: grid points ``spacing`` apart on the rectangle corner + [0, 1] u + [0, 1] v."""
    nu, nv = int(np.linalg.norm(u) / spacing), int(np.linalg.norm(v) / spacing)
    a, b = np.meshgrid((np.arange(nu) + 0.5) / nu, (np.arange(nv) + 0.5) / nv)
    normal = unit(normal)
    points = np.asarray(corner) + np.outer(a.ravel(), u) + np.outer(b.ravel(), v)
    points += np.outer(rng.normal(0, noise, len(points)), normal)
    plane = Plane(normal, float(-normal @ np.asarray(corner)))
    return Hypothesis("plane", plane, offset + np.arange(len(points)), points)


def box_faces(rng, offset, x0, y0, size=(0.06, 0.08, 0.1)):
    """The top and front (-x) faces of an axis-aligned box with its front-left-bottom corner at (x0, y0, 0)."""
    dx, dy, dz = size
    top = face_hypothesis(rng, offset, [x0, y0, dz], [dx, 0, 0], [0, dy, 0], [0, 0, 1])
    front = face_hypothesis(rng, offset + len(top), [x0, y0, 0], [0, dy, 0], [0, 0, dz], [-1, 0, 0])
    return [top, front]


def test_faces_of_one_box_are_merged_and_two_boxes_side_by_side_are_not():
    rng = np.random.default_rng(30)
    first = box_faces(rng, 0, 0.0, 0.0)
    second = box_faces(rng, sum(len(h) for h in first), 0.0, 0.11)  # 3 cm beside the first
    merged = merge_faces(first + second, BOX_CAMERA, HypothesisParams())
    assert len(merged) == 2
    for h, faces in zip(sorted(merged, key=lambda h: h.indices[0]), (first, second)):
        assert len(h.parts) == 2 and h.faces() == h.parts
        np.testing.assert_array_equal(h.indices, np.sort(np.concatenate([f.indices for f in faces])))
        assert len(h) == sum(len(f) for f in faces) and h.kind == "plane"
    # each merged hypothesis keeps its parts' points at its indices
    for h in merged:
        lookup = {int(i): p for part in h.parts for i, p in zip(part.indices, part.points)}
        np.testing.assert_array_equal(h.points, np.array([lookup[int(i)] for i in h.indices]))


def test_a_concave_arrangement_is_not_merged():
    # the top of a low box, and the front face of a taller box standing right behind it: the front face
    # rises above the top's plane (in front of it, seen from the camera) - two objects, not one
    rng = np.random.default_rng(31)
    low_top = face_hypothesis(rng, 0, [0.0, 0.0, 0.06], [0.06, 0, 0], [0, 0.08, 0], [0, 0, 1])
    tall_front = face_hypothesis(rng, len(low_top), [0.07, 0.0, 0.0], [0, 0.08, 0], [0, 0, 0.15], [-1, 0, 0])
    merged = merge_faces([low_top, tall_front], BOX_CAMERA, HypothesisParams())
    assert len(merged) == 2 and all(not h.parts for h in merged)


def test_a_cylinders_top_joins_its_mantle_and_pieces_of_one_plane_join_only_a_known_object():
    rng = np.random.default_rng(32)
    camera = np.array([0.0, -0.6, 0.5])
    mantle_points = cylinder_points(rng, 80, [0, 0, 1], [0, 0, 0.06], 0.035, camera=camera, length=0.12)
    mantle = Hypothesis("cylinder", Cylinder(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.06]), 0.035),
                        np.arange(80), mantle_points)
    phi, r = rng.uniform(0, 2 * np.pi, 40), 0.033 * np.sqrt(rng.uniform(0, 1, 40))
    disc = np.column_stack((r * np.cos(phi), r * np.sin(phi), np.full(40, 0.12)))
    top = Hypothesis("plane", Plane(np.array([0.0, 0.0, 1.0]), -0.12), 80 + np.arange(40), disc)
    merged = merge_faces([mantle, top], camera, HypothesisParams())
    assert len(merged) == 1 and merged[0].kind == "cylinder" and len(merged[0]) == 120
    # two coplanar pieces of one plane (X-means split them): kept apart on their own ...
    left = face_hypothesis(rng, 0, [0.0, 0.0, 0.1], [0.06, 0, 0], [0, 0.04, 0], [0, 0, 1])
    right = face_hypothesis(rng, len(left), [0.0, 0.045, 0.1], [0.06, 0, 0], [0, 0.04, 0], [0, 0, 1])
    assert len(merge_faces([left, right], BOX_CAMERA, HypothesisParams(), rounds=[0, 0])) == 2
    # ... but joined when both are the top of one box whose front face was found too
    front = face_hypothesis(rng, len(left) + len(right), [0.0, 0.0, 0.0], [0, 0.085, 0], [0, 0, 0.1], [-1, 0, 0])
    merged = merge_faces([left, right, front], BOX_CAMERA, HypothesisParams(), rounds=[0, 0, 1])
    assert len(merged) == 1 and len(merged[0].parts) == 3


def test_merge_faces_checks_its_input_and_can_be_switched_off():
    rng = np.random.default_rng(33)
    faces = box_faces(rng, 0, 0.0, 0.0)
    with pytest.raises(ValueError, match="shape"):
        merge_faces(faces, BOX_CAMERA, HypothesisParams(), rounds=[0])
    with pytest.raises(ValueError, match="shape"):
        merge_faces(faces, np.zeros(2), HypothesisParams())
    points = np.vstack([f.points for f in faces])
    kept = find_hypotheses(points, BOX_CAMERA, np.random.default_rng(0), params=HypothesisParams(merge_faces=False, cylinders=False))
    joined = find_hypotheses(points, BOX_CAMERA, np.random.default_rng(0), params=HypothesisParams(cylinders=False))
    assert len(kept) == 2 and len(joined) == 1 and len(joined[0]) == len(points)


# ------------------------------------------------------------------------------------------ pinned outputs


def _signature(hypotheses):
    """Per hypothesis: kind, size, sum and sum of squares of its indices, number of parts, surface checksum."""
    out = []
    for h in hypotheses:
        s = h.surface
        values = np.concatenate((s.normal, [s.offset])) if isinstance(s, Plane) else np.concatenate((s.axis, s.centre, [s.radius]))
        idx = h.indices.astype(np.int64)
        out.append((h.kind[0], len(h), int(idx.sum()), int((idx**2).sum()), len(h.parts),
                    float(values @ np.arange(1, len(values) + 1))))
    return out


# Computed on the code before find_hypotheses, _best_circles and merge_faces were split into steps:
# (rounds, [(kind, size, sum of indices, sum of squared indices, parts, surface checksum), ...]).
PINNED = {
    "default21": (5, [("c", 118, 23558, 4846816, 2, 6.406856958), ("p", 80, 3160, 167480, 0, -0.004550911),
                      ("p", 60, 6570, 737410, 0, 0.33956401)]),
    "default22": (5, [("c", 107, 21319, 4382001, 0, 2.202961564), ("p", 80, 3160, 167480, 0, -0.027093717),
                      ("p", 60, 6570, 737410, 0, 0.327629322)]),
    "default23": (4, [("c", 117, 23360, 4802146, 0, 6.459758413), ("p", 80, 3160, 167480, 0, -0.011401334),
                      ("p", 60, 6570, 737410, 0, 0.309990515)]),
    "paper": (5, [("c", 110, 22001, 4532671, 0, 2.75343587), ("p", 80, 3160, 167480, 0, -0.0006275),
                  ("p", 60, 6570, 737410, 0, -0.312577877), ("p", 12, 2785, 675641, 0, -1.572666039)]),
    "noface": (5, [("c", 113, 22406, 4579320, 2, 6.450369077), ("p", 80, 3160, 167480, 0, 0.005012122),
                   ("p", 60, 6570, 737410, 0, 0.312474301)]),
    "merge": (None, [("p", 128, 8128, 690880, 2, -1.0), ("p", 128, 24512, 4868800, 2, -1.0),
                     ("p", 128, 40896, 13241024, 2, -0.2)]),
}


def _pinned_runs():
    out = {}
    for seed in (21, 22, 23):
        points, _ = synthetic_scene(np.random.default_rng(seed))
        out[f"default{seed}"] = find_hypotheses(points, CAMERA, np.random.default_rng(seed + 100))
    points, _ = synthetic_scene(np.random.default_rng(24))
    out["paper"] = find_hypotheses(
        points, CAMERA, np.random.default_rng(124), PlaneRansacParams(refine=False),
        CylinderRansacParams(reuse=False, circle_sample_points=0), XMeansParams(covariance="spherical", min_cluster_points=10),
        HypothesisParams(link_m=0.0))
    out["noface"] = find_hypotheses(points, CAMERA, np.random.default_rng(125),
                                    cylinder=CylinderRansacParams(camera_facing=False, circle_confidence=1.0))
    rng = np.random.default_rng(26)
    faces = box_faces(rng, 0, 0.0, 0.0)
    faces = faces + box_faces(rng, sum(len(h) for h in faces), 0.0, 0.11)
    faces = faces + box_faces(rng, sum(len(h) for h in faces), 0.2, 0.0)
    out["merge"] = merge_faces(faces, BOX_CAMERA, HypothesisParams(), rounds=[0, 1, 2, 3, 3, 4])
    return out


def test_hypotheses_for_seeded_scenes_are_pinned():
    for name, found in _pinned_runs().items():
        rounds, expected = PINNED[name]
        assert getattr(getattr(found, "timings", None), "rounds", None) == rounds, name
        got = _signature(found)
        assert [g[:5] for g in got] == [e[:5] for e in expected], name
        np.testing.assert_allclose([g[5] for g in got], [e[5] for e in expected], atol=1e-8, err_msg=name)


# ------------------------------------------------------------------------------------------ the named steps


def test_timed_adds_wall_and_cpu_time_to_the_named_fields():
    from skills.vision.surfaces import HypothesisTimings

    timings = HypothesisTimings()
    for _ in range(2):
        with timings.timed("planes_s", cpu="cpu_s"):
            sum(i * i for i in range(20000))
    assert timings.planes_s > 0 and timings.cpu_s > 0 and timings.cylinders_s == 0
    with pytest.raises(RuntimeError), timings.timed("merge_s"):
        raise RuntimeError("the time of a failed block still counts")
    assert timings.merge_s > 0


def test_circle_neighbours_and_triples_stay_within_twice_the_largest_radius():
    from skills.vision.surfaces import _circle_neighbours, _draw_triples

    rng = np.random.default_rng(50)
    q = rng.uniform(-0.1, 0.1, (2, 30, 2)).astype(np.float32)
    valid = np.ones((2, 30), bool)
    valid[1, 20:] = False
    q[1, 20:] = 1.0e3  # padding, placed far from every point as _best_circles does
    nb = _circle_neighbours(np.ascontiguousarray(q[:, :, 0]), np.ascontiguousarray(q[:, :, 1]), valid, 0.03)
    distance = np.linalg.norm(q[:, :, None] - q[:, None, :], axis=-1)
    expected = (distance <= 0.06) & valid[:, :, None] & valid[:, None, :] & ~np.eye(30, dtype=bool)
    np.testing.assert_array_equal(nb.near, expected)
    np.testing.assert_array_equal(nb.degree, expected.sum(axis=2))
    i, j, k = _draw_triples(rng, nb, np.arange(2), 64)
    rows = np.arange(2)[:, None]
    assert np.all(nb.seed_ok[rows, i]) and np.all(j != k)
    assert np.all(nb.near[rows, i, j]) and np.all(nb.near[rows, i, k])


def test_circles_needed_falls_as_the_inlier_share_grows():
    from skills.vision.surfaces import _circle_neighbours, _circles_needed

    q = np.random.default_rng(51).uniform(-0.02, 0.02, (1, 40, 2)).astype(np.float32)
    nb = _circle_neighbours(np.ascontiguousarray(q[:, :, 0]), np.ascontiguousarray(q[:, :, 1]), np.ones((1, 40), bool), 0.05)
    log_fail = np.log(1.0 - 0.99)
    shares = [np.arange(40)[None] < n for n in (10, 20, 40)]
    needed = [float(_circles_needed(nb, np.arange(1), inliers, log_fail)[0]) for inliers in shares]
    assert needed[0] > needed[1] > needed[2] == 0.0  # all points inliers: one triple surely suffices


def test_axis_search_finds_the_cylinder_and_searches_a_taken_axis_again():
    from skills.vision.surfaces import AxisSearch

    rng = np.random.default_rng(52)
    points = np.vstack((cylinder_points(rng, 150, [0.0, 1.0, 0.0], [0.0, 0.0, 0.7], 0.04), outliers(rng, 30)))
    search = AxisSearch(points, surface_normals(points, CylinderRansacParams().normal_neighbours), CAMERA,
                        CylinderRansacParams(), np.random.default_rng(53))
    remaining = np.arange(len(points))
    cyl, inliers, axis = search.best(remaining, must_beat=9)
    assert cyl is not None and abs(cyl.radius - 0.04) < 0.005 and abs(abs(cyl.axis[1]) - 1.0) < 0.01
    assert inliers.shape == (180,) and inliers[:150].mean() > 0.8 and inliers[150:].mean() < 0.1
    again = search.best(remaining, must_beat=9)  # nothing changed: the known cylinder, no new search
    assert again[0] is cyl and again[2] == axis
    assert search.best(remaining, must_beat=int(inliers.sum()))[0] is None  # nothing beats its own count
    search.forget(axis)
    left = remaining[~inliers]
    cyl2, inliers2, _ = search.best(left, must_beat=9)
    assert inliers2.shape == left.shape and (cyl2 is None or inliers2.sum() < inliers.sum())


def test_plane_pieces_split_two_patches_of_one_plane_and_drop_far_points():
    from skills.vision.surfaces import _plane_pieces

    rng = np.random.default_rng(54)
    left = plane_points(rng, 60, [0.0, 0.0, 1.0], [-0.1, 0.0, 0.7], extent=0.02)
    right = plane_points(rng, 60, [0.0, 0.0, 1.0], [0.1, 0.0, 0.7], extent=0.02)
    points = np.vstack((left, right))
    plane = Plane(np.array([0.0, 0.0, 1.0]), -0.7)
    pieces = _plane_pieces(np.arange(120), plane, points, HypothesisParams(), XMeansParams())
    assert sorted(len(p) for p in pieces) == [60, 60]
    assert {tuple(sorted(set(p // 60))) for p in pieces} == {(0,), (1,)}
    whole = _plane_pieces(np.arange(120), plane, points, HypothesisParams(split_planes=False, link_m=0.0), XMeansParams())
    assert len(whole) == 1 and len(whole[0]) == 120


def test_merge_steps_outside_fractions_gaps_and_groups():
    from skills.vision.surfaces import _gaps, _join_groups, _outside_fractions

    rng = np.random.default_rng(55)
    faces = box_faces(rng, 0, 0.0, 0.0)
    low_top = face_hypothesis(rng, 200, [0.2, 0.0, 0.06], [0.06, 0, 0], [0, 0.08, 0], [0, 0, 1])
    tall_front = face_hypothesis(rng, 300, [0.27, 0.0, 0.0], [0, 0.08, 0], [0, 0, 0.15], [-1, 0, 0])
    hs = faces + [low_top, tall_front]
    owner = np.concatenate([np.full(len(h), k) for k, h in enumerate(hs)])
    x = np.vstack([h.points for h in hs])
    out = _outside_fractions(hs, x, owner, BOX_CAMERA, HypothesisParams().merge_tolerance_m)
    assert out.shape == (4, 4) and np.all(np.diag(out) == 0)
    assert out[0, 1] == 0 and out[1, 0] == 0  # one box's faces: each behind the other
    assert out[2, 3] > 0.5  # the tall front rises above the low top's plane
    gap = _gaps(x, owner, 4, HypothesisParams().merge_gap_m)
    assert np.isfinite(gap[0, 1]) and gap[0, 1] == gap[1, 0] and np.isinf(gap[0, 2]) and np.isinf(np.diag(gap)).all()
    consistent = (out <= 0.1) & (out.T <= 0.1)
    assert sorted(map(sorted, _join_groups([(0, 1), (2, 3)], consistent, np.arange(4)))) == [[0, 1], [2], [3]]
    # pieces of one surface (same round) stay apart unless their group spans two surfaces
    everything = np.ones((3, 3), bool)
    assert len(_join_groups([(0, 1)], everything, np.array([0, 0, 1]))) == 3
    assert sorted(map(sorted, _join_groups([(0, 2), (0, 1)], everything, np.array([0, 0, 1])))) == [[0, 1, 2]]


# ------------------------------------------------------------------------------------------ colours

def _two_colour_image():
    """(120, 200, 3): red on the left (u < 100), blue on the right, a grey square at u, v 80-99, 0-19."""
    image = np.zeros((120, 200, 3), np.uint8)
    image[:, :100] = (200, 30, 30)
    image[:, 100:] = (30, 30, 200)
    image[:20, 80:100] = (128, 128, 128)
    return image


def test_point_colours_read_the_hue_of_each_point_s_window_and_know_none_on_grey():
    from skills.vision.surfaces import point_colours

    params = HypothesisParams(colour_window_px=3)
    colours = point_colours(_two_colour_image(), np.array([[30.0, 60.0], [170.0, 60.0], [90.0, 10.0]]), params)
    assert colours.known.tolist() == [True, True, False]
    assert int(np.argmax(colours.histograms[0])) == 0  # red: hue 0
    assert int(np.argmax(colours.histograms[1])) == 8  # blue: hue 240 deg, bin 8 of 12
    assert np.allclose(colours.histograms[:2].sum(axis=1), 1.0) and not colours.histograms[2].any()
    with pytest.raises(ValueError, match="uv"):
        point_colours(_two_colour_image(), np.zeros((3, 3)), params)


def _flat_pair(rng, gap_m=0.01):
    """Two 4 x 4 cm flat patches side by side on one plane ``gap_m`` apart (60 points each), and their image positions:
    the first on the red half, the second on the blue half of :func:`_two_colour_image`."""
    left = plane_points(rng, 60, [0.0, 0.0, 1.0], [-0.02 - gap_m / 2, 0.0, 0.7], extent=0.02)
    right = plane_points(rng, 60, [0.0, 0.0, 1.0], [0.02 + gap_m / 2, 0.0, 0.7], extent=0.02)
    uv = np.vstack((np.column_stack((rng.uniform(20, 80, 60), rng.uniform(30, 110, 60))),
                    np.column_stack((rng.uniform(120, 180, 60), rng.uniform(30, 110, 60)))))
    return np.vstack((left, right)), uv


def test_a_group_of_two_colours_splits_in_two_and_a_group_of_one_does_not():
    from skills.vision.surfaces import colour_split, point_colours

    points, uv = _flat_pair(np.random.default_rng(61))
    params = HypothesisParams(colour_split=True)
    colours = point_colours(_two_colour_image(), uv, params)
    parts = colour_split(np.arange(120), points, colours, params)
    assert sorted(tuple(sorted(set(p // 60))) for p in parts) == [(0,), (1,)]
    assert len(colour_split(np.arange(60), points, colours, params)) == 1  # one object's points alone
    one = point_colours(np.full((120, 200, 3), (200, 30, 30), np.uint8), uv, params)
    assert len(colour_split(np.arange(120), points, one, params)) == 1  # one colour: no split


def test_flat_neighbours_of_different_colour_on_one_plane_become_two_hypotheses_only_with_colours():
    from skills.vision.surfaces import point_colours

    points, uv = _flat_pair(np.random.default_rng(62), gap_m=0.0)
    camera = np.array([0.0, -0.3, 1.2])
    params = HypothesisParams(colour_split=True, link_m=0.03, split_planes=False)
    colours = point_colours(_two_colour_image(), uv, params)
    plain = find_hypotheses(points, camera, np.random.default_rng(0), params=params)
    assert len(plain) == 1 and len(plain[0]) == 120  # one plane, touching: the link keeps them together
    split = find_hypotheses(points, camera, np.random.default_rng(0), params=params, colours=colours)
    assert len(split) == 2  # each of one patch, but for a point on the seam that follows its 3-D neighbours
    assert sorted(int(np.argmax(np.bincount(h.indices // 60, minlength=2))) for h in split) == [0, 1]
    assert all(np.bincount(h.indices // 60, minlength=2).max() >= 0.95 * len(h) for h in split)
    off = find_hypotheses(points, camera, np.random.default_rng(0), params=params.model_copy(update={"colour_split": False}),
                          colours=colours)
    assert len(off) == 1
    with pytest.raises(ValueError, match="colours"):
        find_hypotheses(points[:100], camera, np.random.default_rng(0), params=params, colours=colours)


def test_faces_of_clearly_different_colour_are_not_merged():
    from skills.vision.surfaces import PointColours

    rng = np.random.default_rng(63)
    top = plane_points(rng, 40, [0.0, 0.0, 1.0], [0.0, 0.0, 0.75], extent=0.03)
    top = top[top[:, 0] < 0.029]
    front = plane_points(rng, 40, [1.0, 0.0, 0.0], [0.03, 0.0, 0.72], extent=0.03)
    front = front[front[:, 2] < 0.749]
    camera = np.array([0.5, 0.0, 1.2])
    hs = [Hypothesis("plane", Plane(np.array([0.0, 0.0, 1.0]), -0.75), np.arange(len(top)), top),
          Hypothesis("plane", Plane(np.array([1.0, 0.0, 0.0]), -0.03), len(top) + np.arange(len(front)), front)]
    params = HypothesisParams(colour_split=True)
    assert len(merge_faces(hs, camera, params)) == 1  # a box's two faces
    n = len(top) + len(front)
    same = PointColours(np.tile(np.eye(12)[0], (n, 1)), np.ones(n, bool))
    assert len(merge_faces(hs, camera, params, colours=same)) == 1
    two = PointColours(np.vstack((np.tile(np.eye(12)[0], (len(top), 1)), np.tile(np.eye(12)[8], (len(front), 1)))), np.ones(n, bool))
    assert len(merge_faces(hs, camera, params, colours=two)) == 2
    assert len(merge_faces(hs, camera, params.model_copy(update={"colour_split": False}), colours=two)) == 1


def test_edge_chains_keep_a_uniform_box_s_silhouette_edges_that_xmeans_cuts_short():
    # issue 18: a uniform box gives stereo points on its two vertical silhouette edges only (one plane through both);
    # X-means cuts each 14 cm line into clusters under min_points, so the paper's loop finds nothing
    rng = np.random.default_rng(18)
    z = np.arange(0.73, 0.87, 0.007)
    lines = [np.column_stack((np.full_like(z, x), np.full_like(z, y), z)) for x, y in ((0.52, -0.03), (0.555, 0.113))]
    points = np.vstack(lines) + rng.normal(0, 0.0007, (2 * len(z), 3))
    camera = np.array([0.085, 0.0, 1.243])
    assert find_hypotheses(points, camera, np.random.default_rng(0)).hypotheses == ()
    found = find_hypotheses(points, camera, np.random.default_rng(0), edge_chains=True).hypotheses
    assert sorted(sorted(set(np.asarray(h.indices) // len(z))) for h in found) == [[0], [1]]
    assert sum(len(h) for h in found) == len(points)
    off = HypothesisParams(edge_chains=False)
    assert find_hypotheses(points, camera, np.random.default_rng(0), params=off, edge_chains=True).hypotheses == ()


def test_region_labels_join_a_uniform_face_s_two_silhouette_edges_into_one_hypothesis():
    # issue 18: the two edges above lie a box's width apart (beyond link_m and merge_gap_m): two hypotheses; their points
    # outline one uniform region (one label), so they are one object; a piece of that outline under min_points joins too
    rng = np.random.default_rng(18)
    z = np.arange(0.73, 0.87, 0.007)
    lines = [np.column_stack((np.full_like(z, x), np.full_like(z, y), z)) for x, y in ((0.52, -0.03), (0.555, 0.113))]
    stub = np.column_stack((np.full(4, 0.54), np.full(4, 0.04), np.linspace(0.86, 0.87, 4)))  # a bit of its top edge
    points = np.vstack(lines + [stub]) + rng.normal(0, 0.0007, (2 * len(z) + 4, 3))
    camera = np.array([0.085, 0.0, 1.243])
    found = [np.asarray(h.indices) for h in find_hypotheses(points, camera, np.random.default_rng(0), edge_chains=True).hypotheses]
    assert len(found) == 2 and sum(len(h) for h in found) == 2 * len(z)  # the stub is under min_points
    one = np.zeros(len(points), np.intp)
    joined = join_by_region(found, one, 3)
    assert len(joined) == 1 and np.array_equal(joined[0], np.arange(len(points)))
    # each edge a region of its own, or no labels (point features): unchanged
    apart = np.repeat([0, 1, 2], [len(z), len(z), 4])
    assert sorted(map(len, join_by_region(found, apart, 3))) == sorted(map(len, found))
    assert [list(h) for h in join_by_region(found, np.full(len(points), -1), 3)] == [list(h) for h in found]


def test_an_occluded_region_s_outline_along_its_occluder_joins_nothing():
    # the occluder's hypothesis holds a few points of the occluded region's outline (its own silhouette): its own region
    # is the one most of its points outline, so it stays apart; fewer than min_points of a region join nothing either
    occluder, occluded, small = np.arange(0, 14), np.arange(14, 26), np.arange(26, 28)
    labels = np.concatenate((np.full(10, 1), np.full(4, 0), np.full(12, 0), np.full(2, 0)))
    joined = join_by_region([occluder, occluded, small], labels, 3)
    assert sorted(map(len, joined)) == [2, 12, 14]
