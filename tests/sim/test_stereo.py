import numpy as np
import pybullet as pb
import pytest
from sim_helpers import TABLETOP, make_world

from app.sim import build_simulation
from app.sim.robot import sim_intrinsics
from skills.transforms import invert_transform, quaternion_xyzw_from_matrix, transform_points

pytestmark = pytest.mark.sim


def _spheres(sim, points_left_cam, radius=0.008):
    left2base = sim.robot.stereo.calibration().left2base
    bodies = []
    for point in transform_points(left2base, points_left_cam):
        visual = pb.createVisualShape(pb.GEOM_SPHERE, radius=radius, rgbaColor=[1, 0, 0, 1], physicsClientId=sim.client)
        bodies.append(pb.createMultiBody(0, -1, visual, point.tolist(), physicsClientId=sim.client))
    return bodies


@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_intrinsics_match_the_renderer_and_the_pair_is_rectified(size):
    world = make_world(robot={"stereo": {"width_px": size[0], "height_px": size[1], "pixel_noise_std": 0.0}})
    with build_simulation(world, TABLETOP) as sim:
        sim.evaluation.record_captures()
        points = np.array([(x, y, 0.6) for x in (-0.15, 0.0, 0.15) for y in (-0.1, 0.0, 0.1)])
        bodies = _spheres(sim, points)
        frame = sim.robot.stereo.capture()
        truth = sim.evaluation.last_capture()
        cal = frame.calibration
        assert cal.intrinsics == sim_intrinsics(world.robot.stereo, sim.renderer)
        assert np.allclose(cal.left2base, truth.left2base)
        # Rectified: same orientation, right camera at +baseline along the left camera's x axis.
        assert np.allclose(truth.right2base[:3, :3], truth.left2base[:3, :3])
        assert np.allclose(truth.right2base[:3, 3] - truth.left2base[:3, 3], truth.left2base[:3, 0] * world.robot.stereo.baseline)
        rows = []
        for camera, segmentation, cam2base in (("left", truth.segmentation_left, truth.left2base),
                                               ("right", truth.segmentation_right, truth.right2base)):
            in_cam = transform_points(invert_transform(cam2base), transform_points(cal.left2base, points))
            projected = cal.intrinsics.project(in_cam)
            centroids = []
            for body in bodies:
                v, u = np.nonzero(segmentation == body)
                centroids.append((u.mean(), v.mean()))
            residual = np.array(centroids) - projected
            assert np.abs(residual).max() < 0.3, (camera, residual)  # projection matches rendering
            assert np.abs(residual.mean(axis=0)).max() < 0.08, (camera, residual.mean(axis=0))
            rows.append(np.array(centroids)[:, 1])
        assert np.abs(rows[0] - rows[1]).max() < 0.3  # true matches share their row


def test_triangulation_at_0_8_m_matches_ground_truth_depth():
    from skills.vision.stereo import match_stereo

    box = {"name": "target", "shape": "box", "size": [0.05, 0.25, 0.2], "position": [0.6, 0.0], "color": [0.8, 0.6, 0.3]}
    world = make_world(objects=[box], robot={"stereo": {"width_px": 640, "height_px": 480}})
    with build_simulation(world, TABLETOP) as sim:
        sim.evaluation.record_captures()
        left2base = sim.robot.stereo.calibration().left2base
        # Put the box's -x face (box x along the optical axis) square to the left camera, 0.8 m away.
        pose = left2base.copy()
        pose[:3, :3] = left2base[:3, :3] @ np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
        pose[:3, 3] = transform_points(left2base, [[0.045, 0.0, 0.8 + 0.025]])[0]
        pb.resetBasePositionAndOrientation(sim.scene.objects["target"], pose[:3, 3].tolist(),
                                           quaternion_xyzw_from_matrix(pose[:3, :3]).tolist(), physicsClientId=sim.client)
        frame = sim.robot.stereo.capture()
        truth = sim.evaluation.last_capture()
        mask = truth.mask("target")
        matches = match_stereo(frame.left, frame.right, frame.calibration, world.params.stereo)
        u = np.rint(matches.uv_left[:, 0]).astype(int).clip(0, 639)
        v = np.rint(matches.uv_left[:, 1]).astype(int).clip(0, 479)
        on_box = mask[v, u]
        assert on_box.sum() >= 20
        depth = truth.depth_left[v[on_box], u[on_box]]
        assert np.allclose(depth, 0.8, atol=0.01)  # the face is square to the camera
        k = frame.calibration.intrinsics
        uv = matches.uv_left[on_box]
        expected = np.column_stack(((uv[:, 0] - k.cx) / k.fx * depth, (uv[:, 1] - k.cy) / k.fy * depth, depth))
        error = np.linalg.norm(matches.points_cam[on_box] - expected, axis=1)
        assert np.median(error) < 0.005, np.median(error)
        assert np.median(np.abs(matches.uv_left[on_box, 1] - matches.uv_right[on_box, 1])) < 0.5
