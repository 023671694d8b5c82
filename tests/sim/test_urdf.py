import numpy as np
import pybullet as pb
import pytest
from sim_helpers import TABLETOP, make_world

from app.sim import build_simulation
from app.sim.kinematics import UrdfKinematics
from app.sim.urdf_model import ROBOT_URDF, robot_urdf_text


def test_shipped_urdf_matches_generator():
    assert ROBOT_URDF.read_text(encoding="utf-8") == robot_urdf_text()
    for i in range(8):
        for ext in ("obj", "mtl", "stl"):
            assert (ROBOT_URDF.parent / "meshes" / f"link_{i}.{ext}").is_file()


@pytest.mark.sim
def test_double_precision_fk_matches_pybullet_and_recorder_views():
    with build_simulation(make_world(), TABLETOP) as sim:
        rng = np.random.default_rng(3)
        model = sim.scene.robot
        for name in model.movable:
            value = rng.uniform(0.0, 0.04) if "finger" in name else rng.uniform(-1.0, 1.0)
            pb.resetJointState(model.body, model.joint_index[name], value, physicsClientId=sim.client)
        sim._state.invalidate()
        poses = sim.link_poses()
        assert set(poses) == set(model.link_index)
        assert set(sim.joint_positions()) == set(model.movable) and len(model.movable) == 20
        for link, index in model.link_index.items():
            if index < 0:
                assert np.allclose(poses[link], np.eye(4))
                continue
            state = pb.getLinkState(model.body, index, computeForwardKinematics=1, physicsClientId=sim.client)
            assert np.allclose(poses[link][:3, 3], state[4], atol=1e-6)
            assert np.allclose(poses[link][:3, :3], np.reshape(pb.getMatrixFromQuaternion(state[5]), (3, 3)), atol=1e-6)


def test_kinematics_names():
    kinematics = UrdfKinematics(ROBOT_URDF)
    for side in ("left", "right"):
        for i in range(1, 8):
            assert f"{side}_iiwa_joint_{i}" in kinematics.movable
        assert f"{side}_finger_1" in kinematics.movable and f"{side}_finger_2" in kinematics.movable
        assert f"{side}_hand" in kinematics.links and f"{side}_palm" in kinematics.links
    assert {"head_pan", "head_tilt"} <= set(kinematics.movable)
    assert "head_camera_mount" in kinematics.links and kinematics.root == "torso"
