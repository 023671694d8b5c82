"""The cheap render path: same pixels for the floor and table, the same physics, a simplified robot drawn."""


import numpy as np
import pybullet as pb
import pytest
from sim_helpers import HOME_LEFT, HOME_RIGHT, TABLETOP, make_world

from app.sim import build_simulation
from app.sim.render import TINY_BOX_LAYOUT, cluster_mesh, read_obj, render_urdf, tiled_box_mesh, write_textured_box_obj
from app.sim.robot import noise_table, projection_matrix, sim_intrinsics
from app.sim.urdf_model import ROBOT_URDF
from app.world import StereoRig
from skills.control.computed_torque import ComputedTorqueController, HoldPosture

# TinyRenderer's draw-order and mesh choices (the EGL plugin rasterises with a depth test of its own).
OLD = {"renderer": "tiny", "planes_last": False, "plane_tile_m": 0.0, "robot_mesh_cell_m": 0.0, "noise": "float"}
OBJECTS = [{"name": "a", "shape": "box", "size": [0.07, 0.11, 0.16], "position": [0.58, -0.08], "yaw_deg": 15.0}]


@pytest.mark.parametrize("half,tile", [((0.3, 0.5, 0.01), 0.25), ((2.5, 2.5, 0.01), 0.4), ((0.02, 0.02, 0.3), 1.0)])
def test_tiled_box_covers_the_box_surface_with_outward_triangles(half, tile):
    vertices, indices, normals = tiled_box_mesh(np.array(half), tile)
    v, n = np.asarray(vertices), np.asarray(normals)
    tri = np.asarray(indices).reshape(-1, 3)
    cross = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    area = np.linalg.norm(cross, axis=1) / 2
    hx, hy, hz = half
    assert area.sum() == pytest.approx(8 * (hx * hy + hy * hz + hx * hz))
    # Counter-clockwise from outside: each triangle's winding normal is its vertices' outward normal.
    assert np.all(np.einsum("ij,ij->i", cross, n[tri[:, 0]]) > 0)
    assert np.all(np.abs(v) <= np.asarray(half) + 1e-12)
    extent = v[tri].max(axis=1) - v[tri].min(axis=1)  # each triangle's box: within one tile
    assert extent.max() <= tile + 1e-12


def test_textured_box_obj_has_tinyrenderers_layout_and_outward_faces(tmp_path):
    half = np.array([0.025, 0.04, 0.06])
    path = write_textured_box_obj(tmp_path / "box.obj", half)
    vertices, faces = read_obj(path)
    assert vertices.shape == (24, 3) and faces.shape == (12, 3)
    assert np.allclose(np.abs(vertices), half)  # every corner on the box's corners
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    centres = (a + b + c) / 3
    assert np.all(np.einsum("ij,ij->i", np.cross(b - a, c - a), centres) > 0)  # counter-clockwise from outside
    uvs = np.array([[float(x) for x in line.split()[1:]] for line in path.read_text().splitlines() if line.startswith("vt ")])
    assert np.allclose(uvs, TINY_BOX_LAYOUT[:, 3:])
    # Each face shows its own quarter x quarter of the image: the six squares do not overlap.
    squares = {tuple(np.round(uvs[k:k + 4].min(axis=0), 6)) for k in range(0, 24, 4)}
    assert len(squares) == 6 and np.allclose(np.ptp(uvs.reshape(6, 4, 2), axis=1), 0.25)


def test_clustering_keeps_the_link_shape_with_fewer_triangles():
    vertices, faces = read_obj(ROBOT_URDF.parent / "meshes" / "link_2.obj")
    cell = 0.02
    simple_v, simple_f = cluster_mesh(vertices, faces, cell)
    assert 0 < len(simple_f) < 0.6 * len(faces)
    assert simple_f.max() < len(simple_v)
    # Every kept vertex lies within one cell diagonal of the original vertices, every original near a kept one.
    gap = np.linalg.norm(simple_v[:, None] - vertices[None], axis=2)
    assert gap.min(axis=1).max() <= cell * np.sqrt(3)
    assert gap.min(axis=0).max() <= cell * np.sqrt(3)
    assert np.allclose(simple_v.min(axis=0), vertices.min(axis=0), atol=cell) and np.allclose(simple_v.max(axis=0), vertices.max(axis=0), atol=cell)


def test_render_urdf_swaps_only_the_visual_meshes(tmp_path):
    text = render_urdf(ROBOT_URDF, tmp_path, 0.01).read_text(encoding="utf-8")
    original = ROBOT_URDF.read_text(encoding="utf-8")
    assert text.count("_render.obj") == original.count(".obj\"")
    assert text.count(str(ROBOT_URDF.parent / "meshes")) == original.count(".stl\"")  # collision meshes: the originals
    assert len(list(tmp_path.glob("*_render.obj"))) == 8


def test_noise_table_draws_rounded_normal_noise():
    table = noise_table(2.0)
    assert table.dtype == np.int16 and np.all(np.diff(table) >= 0)
    samples = table[np.random.default_rng(0).integers(0, len(table), 200_000)]
    reference = np.rint(2.0 * np.random.default_rng(1).standard_normal(200_000))
    assert abs(samples.mean()) < 0.02 and samples.std() == pytest.approx(reference.std(), rel=0.02)
    for level in range(-4, 5):  # the probability of each grey-level step, as rint(2 N(0, 1)) has it
        assert np.mean(samples == level) == pytest.approx(np.mean(reference == level), abs=0.004)


def _run(render, steps=20):
    world = make_world(objects=OBJECTS, robot={"stereo": {"width_px": 320, "height_px": 240, "render": render}})
    with build_simulation(world, TABLETOP) as sim:
        sim.evaluation.record_captures()
        for side, arm in sim.robot.arms.items():
            home = HOME_LEFT if side.value == "left" else HOME_RIGHT
            arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(home), world.params.control))
        sim.robot.head.set_target(0.1, 0.7)
        for _ in range(steps):
            sim.advance(1 / 30)
        frame = sim.robot.stereo.capture()
        truth = sim.evaluation.last_capture()
        poses = {name: pose.matrix for name, pose in sim.evaluation.object_poses().items()}
        return frame, truth, poses, sim.joint_positions()


@pytest.mark.sim
def test_cheap_planes_draw_the_same_pixels_and_the_same_free_motion():
    old = _run(dict(OLD))
    new = _run(dict(OLD, planes_last=True, plane_tile_m=0.25))
    # Without contact bit-identical; under contact the extra bodies perturb Bullet at ~1e-16 (README, Rendering).
    assert old[3] == new[3] and all(np.array_equal(old[2][n], new[2][n]) for n in old[2])
    assert np.array_equal(old[0].left, new[0].left) and np.array_equal(old[0].right, new[0].right)
    for name in ("table", "floor", "a", "robot"):
        assert np.array_equal(old[1].mask(name), new[1].mask(name)), name
    assert np.allclose(old[1].depth_left, new[1].depth_left)


@pytest.mark.sim
def test_simplified_robot_changes_only_robot_pixels_and_not_the_physics():
    old = _run(dict(OLD), steps=10)
    new = _run(dict(OLD, robot_mesh_cell_m=0.008), steps=10)
    assert old[3] == new[3]
    robot_old, robot_new = old[1].mask("robot"), new[1].mask("robot")
    changed = np.any(old[0].left != new[0].left, axis=2)
    assert robot_old.sum() > 0
    assert not np.any(changed & ~(robot_old | robot_new) & ~_dilate(robot_old | robot_new))
    assert np.sum(robot_old ^ robot_new) <= 0.1 * robot_old.sum()


def _dilate(mask):
    grown = mask.copy()
    for axis in (0, 1):
        for shift in (-1, 1):
            grown |= np.roll(mask, shift, axis=axis)
    return grown


@pytest.mark.parametrize("size", [(320, 240), (640, 480), (160, 120)])
def test_egl_projection_on_tinyrenderers_grid_matches_the_intrinsics(size):
    """A point through the shifted OpenGL projection lands, in OpenGL's pixel convention (pixel k spans [k, k+1), its
    centre sampled), where the rig's EGL intrinsics put it: TinyRenderer's principal point, not the ideal one."""
    width, height = size
    for grid in (True, False):
        rig = StereoRig(width_px=width, height_px=height)
        rig = rig.model_copy(update={"render": rig.render.model_copy(update={"egl_tiny_pixel_grid": grid})})
        projection = np.array(projection_matrix(rig, "egl", width, height)).reshape(4, 4, order="F")
        intrinsics = sim_intrinsics(rig, "egl", size)
        for point_cv in ([0.1, -0.05, 0.7], [-0.2, 0.1, 1.3], [0.0, 0.0, 0.5]):
            eye = np.array([point_cv[0], -point_cv[1], -point_cv[2], 1.0])  # OpenGL's eye frame: y up, looking along -z
            clip = projection @ eye
            ndc = clip[:2] / clip[3]
            # Pixel centre k + 0.5 sits at ndc -1 + (k + 0.5) 2 / w: u = k at pixel centres; image rows run downwards.
            uv = np.array([(ndc[0] + 1) * width / 2 - 0.5, (1 - ndc[1]) * height / 2 - 0.5])
            assert np.allclose(uv, intrinsics.project(np.array([point_cv]))[0], atol=1e-6), (grid, size)
    assert sim_intrinsics(StereoRig(width_px=width, height_px=height), "egl", size) == sim_intrinsics(
        StereoRig(width_px=width, height_px=height), "tiny", size)
    rig = StereoRig(width_px=width, height_px=height)
    client = pb.connect(pb.DIRECT)
    try:
        pybullets = pb.computeProjectionMatrixFOV(rig.fovy_deg, width / height, rig.near, rig.far, physicsClientId=client)
    finally:
        pb.disconnect(client)
    assert np.allclose(projection_matrix(rig, "tiny", width, height), pybullets, rtol=1e-6)
