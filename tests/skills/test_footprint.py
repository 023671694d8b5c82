"""Issue 18: the footprint centre of an object from the points of its outline (skills.vision.footprint).

Round trips on seeded synthetic outlines as one viewpoint sees them (the camera above and in front of the
object, as the robot's head): a cylinder's top rim, its two silhouette lines at the tangent points and the
near half of its bottom rim; a box's top rectangle, its vertical edges facing the camera and its near bottom
edges; 2 mm noise and a few stray points. The footprint's centre must be within a few mm of the true one, where
the points' median is centimetres off.
"""

from __future__ import annotations

import numpy as np
import pytest

from skills.vision.footprint import (FootprintParams, arc_coverage_deg, convex_hull, fit_circle, min_area_rectangle,
                                     outline_footprint, rectangle_distance)

CAMERA = np.array([0.1, 0.0, 1.25])
TABLE_Z = 0.72
NOISE_M = 0.002


def cylinder_outline(centre_xy, radius, height, rng, camera=CAMERA, n=60, strays=3, top_arc_deg=360.0):
    """Outline points (n', 3) of a cylinder standing at ``centre_xy`` as seen from ``camera``."""
    c = np.asarray(centre_xy, dtype=float)
    sight = c - camera[:2]
    facing = np.arctan2(-sight[1], -sight[0])  # the bearing of the side facing the camera
    half = np.radians(top_arc_deg) / 2
    t = rng.uniform(facing - half, facing + half, n)  # top rim (all of it when the camera looks down on it)
    top = np.column_stack((c + radius * np.column_stack((np.cos(t), np.sin(t))), np.full(n, TABLE_Z + height)))
    d = float(np.linalg.norm(sight))
    tangent = np.arccos(radius / d)  # the silhouette lines' bearings either side of the camera's
    z = rng.uniform(TABLE_Z, TABLE_Z + height, (2, n // 3))
    sides = [np.column_stack((np.tile(c + radius * np.array([np.cos(b), np.sin(b)]), (n // 3, 1)), zz))
             for b, zz in zip((facing - tangent, facing + tangent), z)]
    tb = rng.uniform(facing - tangent, facing + tangent, n // 2)  # the near half of the bottom rim
    bottom = np.column_stack((c + radius * np.column_stack((np.cos(tb), np.sin(tb))), np.full(n // 2, TABLE_Z)))
    points = np.vstack([top, *sides, bottom])
    points = points + rng.normal(0, NOISE_M, points.shape)
    stray = np.column_stack((c + rng.uniform(-0.03, 0.03, (strays, 2)), rng.uniform(TABLE_Z, TABLE_Z + height, strays)))
    return np.vstack((points, stray))


def box_outline(centre_xy, size, yaw_deg, rng, camera=CAMERA, n=20, strays=3):
    """Outline points (n', 3) of a box (size (3,): x, y, z) at ``centre_xy`` yawed by ``yaw_deg`` as seen from ``camera``."""
    c = np.asarray(centre_xy, dtype=float)
    yaw = np.radians(yaw_deg)
    r = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    hx, hy, h = size[0] / 2, size[1] / 2, size[2]
    corners = c + np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]) @ r.T
    out = []
    for i in range(4):  # the top face's four edges
        a, b = corners[i], corners[(i + 1) % 4]
        s = rng.uniform(0, 1, n)[:, None]
        out.append(np.column_stack((a + s * (b - a), np.full(n, TABLE_Z + h))))
    near = np.argsort(np.linalg.norm(corners - camera[:2], axis=1))
    for i in near[:3]:  # the vertical edges the camera sees (the far one hidden)
        out.append(np.column_stack((np.tile(corners[i], (n // 2, 1)), rng.uniform(TABLE_Z, TABLE_Z + h, n // 2))))
    for i, j in ((near[0], near[1]), (near[0], near[2])):  # the near bottom edges
        s = rng.uniform(0, 1, n)[:, None]
        out.append(np.column_stack((corners[i] + s * (corners[j] - corners[i]), np.full(n, TABLE_Z))))
    points = np.vstack(out)
    points = points + rng.normal(0, NOISE_M, points.shape)
    stray = np.column_stack((c + rng.uniform(-0.02, 0.02, (strays, 2)), rng.uniform(TABLE_Z, TABLE_Z + h, strays)))
    return np.vstack((points, stray))


def test_fit_circle_recovers_an_exact_circle():
    t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    centre, radius = fit_circle(np.column_stack((0.6 + 0.04 * np.cos(t), -0.2 + 0.04 * np.sin(t))))
    assert np.allclose(centre, [0.6, -0.2], atol=1e-9) and radius == pytest.approx(0.04, abs=1e-9)
    u = t + 0.1  # off the bins' bounds
    assert arc_coverage_deg(np.column_stack((np.cos(u), np.sin(u))), [0, 0], 30.0) == pytest.approx(360.0)
    assert arc_coverage_deg(np.column_stack((np.cos(u[:3]), np.sin(u[:3]))), [0, 0], 30.0) == pytest.approx(90.0)


def test_min_area_rectangle_of_a_yawed_rectangle():
    rng = np.random.default_rng(0)
    yaw = np.radians(30.0)
    r = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    local = rng.uniform([-0.06, -0.04], [0.06, 0.04], (200, 2))
    local[:4] = [[0.06, 0.04], [-0.06, 0.04], [-0.06, -0.04], [0.06, -0.04]]
    centre, size, angle = min_area_rectangle(local @ r.T + [0.5, 0.1])
    assert np.allclose(centre, [0.5, 0.1], atol=1e-9)
    assert sorted(size) == pytest.approx([0.08, 0.12], abs=1e-9)
    assert len(convex_hull(local)) == 4
    d = rectangle_distance(np.array([[0.5, 0.1], [0.5 + 0.07 * np.cos(yaw), 0.1 + 0.07 * np.sin(yaw)]]), centre, size, angle)
    assert np.allclose(sorted(d), [0.01, 0.04], atol=1e-9)  # the centre 4 cm inside the long sides; 1 cm past a short one


@pytest.mark.parametrize("seed", range(6))
def test_a_cylinders_outline_gives_its_centre_where_the_median_does_not(seed):
    rng = np.random.default_rng(seed)
    centre = np.array([0.55 + rng.uniform(-0.05, 0.05), rng.uniform(-0.3, 0.3)])
    radius, height = rng.uniform(0.025, 0.05), rng.uniform(0.1, 0.22)
    points = cylinder_outline(centre, radius, height, rng)
    found = outline_footprint(points)
    assert found is not None and found.kind == "circle"
    assert np.linalg.norm(found.centre - centre) < 0.004
    assert found.size[0] / 2 == pytest.approx(radius, abs=0.004)
    median_error = float(np.linalg.norm(np.median(points[:, :2], axis=0) - centre))
    assert median_error > 2 * float(np.linalg.norm(found.centre - centre))  # the near side's points pull the median


@pytest.mark.parametrize("seed", range(4))
def test_a_cylinder_seen_from_below_its_top_gives_its_centre_from_the_near_arc(seed):
    rng = np.random.default_rng(100 + seed)
    centre = np.array([0.6, rng.uniform(-0.2, 0.2)])
    points = cylinder_outline(centre, 0.04, 0.2, rng, top_arc_deg=200.0)  # the far part of the rim hidden
    found = outline_footprint(points)
    assert found is not None and np.linalg.norm(found.centre - centre) < 0.006


@pytest.mark.parametrize("seed", range(6))
def test_a_boxs_outline_gives_its_centre(seed):
    rng = np.random.default_rng(200 + seed)
    centre = np.array([0.55 + rng.uniform(-0.05, 0.05), rng.uniform(-0.3, 0.3)])
    size = (rng.uniform(0.05, 0.14), rng.uniform(0.05, 0.14), rng.uniform(0.05, 0.2))
    found = outline_footprint(box_outline(centre, size, rng.uniform(0, 90), rng))
    assert found is not None
    assert np.linalg.norm(found.centre - centre) < 0.006
    if abs(size[0] - size[1]) > 0.03:  # a clearly oblong top is no circle
        assert found.kind == "rectangle"


def test_too_few_points_or_no_circle_without_rectangles_give_none():
    rng = np.random.default_rng(7)
    assert outline_footprint(cylinder_outline([0.6, 0.0], 0.04, 0.15, rng)[:5]) is None
    box = box_outline([0.6, 0.0], (0.14, 0.06, 0.1), 10.0, rng)
    assert outline_footprint(box, FootprintParams(rectangles=False, min_arc_deg=360.0)) is None
    with pytest.raises(ValueError):
        outline_footprint(np.zeros(5))


def test_the_points_of_one_edge_are_no_footprint():
    rng = np.random.default_rng(9)
    edge = np.column_stack((np.full((30, 2), [0.6, 0.02]), rng.uniform(TABLE_Z, TABLE_Z + 0.1, 30)))
    assert outline_footprint(edge + rng.normal(0, 0.001, edge.shape)) is None  # one silhouette edge: the caller's shift


@pytest.mark.parametrize("seed", range(4))
def test_a_cylinders_two_silhouette_edges_give_its_axis_as_a_chord(seed):
    """The rim and the bottom line give no stereo points (they run along the epipolar lines): two vertical edges."""
    rng = np.random.default_rng(300 + seed)
    centre = np.array([0.55, rng.uniform(-0.3, 0.3)])
    radius = rng.uniform(0.03, 0.05)
    points = cylinder_outline(centre, radius, 0.18, rng, strays=0)
    n = len(points) - 60 - 30  # the top rim (60) and bottom (30) left out: the two edges (20 each)
    edges = points[60:60 + 2 * 20]
    assert n >= 0 and len(edges) == 40
    found = outline_footprint(np.vstack((edges[:12], edges[20:])), camera_xy=CAMERA[:2])  # the edges' points unequal: 12, 20
    assert found is not None and found.kind == "chord"
    assert np.linalg.norm(found.centre - centre) < 0.003
    middle = outline_footprint(edges).centre  # without the camera: the chord's middle, r^2/d (a few mm) in front
    assert 0.001 < np.linalg.norm(middle - centre) < 0.008
    assert outline_footprint(edges, FootprintParams(chords=False)) is None
