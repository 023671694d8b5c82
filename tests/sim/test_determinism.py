import numpy as np
import pytest
from sim_helpers import HOME_LEFT, HOME_RIGHT, TABLETOP, make_world

from app.sim import build_simulation
from app.sim.textures import make_texture, texture_seed
from app.world import Texture
from skills.control.computed_torque import ComputedTorqueController, HoldPosture

OBJECTS = [
    {"name": "a", "shape": "box", "size": [0.07, 0.11, 0.16], "position": [0.58, -0.08], "yaw_deg": 15.0},
    {"name": "b", "shape": "cylinder", "radius": 0.035, "height": 0.2, "position": [0.66, 0.22]},
]


def _run(seed):
    world = make_world(objects=OBJECTS, seed=seed)
    with build_simulation(world, TABLETOP) as sim:
        for side, arm in sim.robot.arms.items():
            home = HOME_LEFT if side.value == "left" else HOME_RIGHT
            arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(home), world.params.control))
        sim.robot.head.set_target(0.2, 0.6)
        for _ in range(15):
            sim.advance(1 / 30)
        frame = sim.robot.stereo.capture()
        poses = {name: pose.matrix for name, pose in sim.evaluation.object_poses().items()}
        wrench = sim.robot.arms[next(iter(sim.robot.arms))].wrist_wrench()
        return frame, poses, sim.joint_positions(), wrench


@pytest.mark.sim
def test_same_seed_gives_bit_identical_runs():
    (f1, p1, q1, w1), (f2, p2, q2, w2) = _run(5), _run(5)
    assert np.array_equal(f1.left, f2.left) and np.array_equal(f1.right, f2.right)
    assert all(np.array_equal(p1[n], p2[n]) for n in p1)
    assert q1 == q2 and np.array_equal(w1, w2)
    f3, _, _, _ = _run(6)
    assert not np.array_equal(f1.left, f3.left)


def test_textures_are_deterministic_per_seed_and_differ_across_seeds():
    texture = Texture()
    colour = (0.8, 0.6, 0.3)
    a = make_texture(texture, colour, texture_seed(7, 0, texture))
    assert np.array_equal(a, make_texture(texture, colour, texture_seed(7, 0, texture)))
    assert not np.array_equal(a, make_texture(texture, colour, texture_seed(8, 0, texture)))
    assert not np.array_equal(a, make_texture(texture, colour, texture_seed(7, 1, texture)))
    assert texture_seed(1, 2, Texture(seed=42)) == 42
    assert a.std() > 20  # richly textured, not flat


@pytest.mark.sim
def test_ground_truth_reports_objects_resting_on_the_table():
    world = make_world(objects=OBJECTS)
    with build_simulation(world, TABLETOP) as sim:
        sim.evaluation.record_captures()
        sim.advance(0.3)
        pose = sim.evaluation.object_pose("a")
        assert pose.position[2] == pytest.approx(world.table.height + 0.08, abs=2e-3)
        assert np.allclose(pose.matrix[:3, 3], pose.position)
        assert sim.evaluation.object_shape("b").kind == "cylinder"
        assert np.allclose(sim.evaluation.object_shape("a").size, [0.07, 0.11, 0.16])
        assert sim.evaluation.last_capture() is None
        sim.robot.stereo.capture()
        capture = sim.evaluation.last_capture()
        assert capture.mask("a").sum() > 100 and capture.mask("table").sum() > 1000
        assert set(capture.names.values()) == {"floor", "table", "robot", "a", "b"}


@pytest.mark.sim
def test_a_resting_objects_cached_pose_is_the_computed_one_and_a_moved_one_is_recomputed():
    import pybullet as pb

    from skills.transforms import matrix_from_quaternion_xyzw

    world = make_world(objects=OBJECTS)
    with build_simulation(world, TABLETOP) as sim:
        sim.advance(0.2)
        first = sim.evaluation.object_pose("a")
        first.matrix[0, 0] = 99.0  # a caller's copy: the cache keeps its own
        again = sim.evaluation.object_pose("a")
        body = sim.scene.objects["a"]
        position, quaternion = pb.getBasePositionAndOrientation(body, physicsClientId=sim.client)
        assert np.array_equal(again.matrix[:3, :3], matrix_from_quaternion_xyzw(quaternion))
        pb.resetBasePositionAndOrientation(body, [0.6, 0.0, 0.9], [0.0, 0.0, 0.38268343, 0.92387953], physicsClientId=sim.client)
        moved = sim.evaluation.object_pose("a")
        position, quaternion = pb.getBasePositionAndOrientation(body, physicsClientId=sim.client)
        assert np.array_equal(moved.matrix[:3, :3], matrix_from_quaternion_xyzw(quaternion))
        assert np.array_equal(moved.matrix[:3, 3], position) and not np.array_equal(moved.matrix, again.matrix)
