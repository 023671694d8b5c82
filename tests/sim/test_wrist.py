import numpy as np
import pybullet as pb
import pytest
from sim_helpers import HOME_RIGHT, TABLETOP, make_world

from app.sim import build_simulation
from behaviours.ports import ArmSide

pytestmark = pytest.mark.sim


def _hand_mass(sim, side):
    model = sim.scene.robot
    links = [f"{side}_hand", f"{side}_palm", f"{side}_finger_1_link", f"{side}_finger_2_link"]
    return sum(pb.getDynamicsInfo(model.body, model.link_index[l], physicsClientId=sim.client)[0] for l in links)


@pytest.mark.parametrize("wrist", [(1.68, 0.0), (0.9, 0.5)])
def test_wrist_sensor_reads_the_hand_weight(wrist):
    home_left = [-0.94, 1.56, 0.76, -1.77, 0.92, *wrist]
    noiseless = {"force_noise_std": 0.0, "torque_noise_std": 0.0}
    world = make_world(robot={"home_left": home_left, "home_right": HOME_RIGHT, "wrist": noiseless})
    with build_simulation(world, TABLETOP) as sim:
        sim.advance(0.5)
        arm = sim.robot.arms[ArmSide.LEFT]
        wrench = arm.wrist_wrench()
        weight = _hand_mass(sim, "left") * 9.81
        assert np.linalg.norm(wrench[:3]) == pytest.approx(weight, rel=0.01)
        # The arm holds the hand up: the force is +z of the world seen in the wrist frame.
        expected = arm.wrist2base()[:3, :3].T @ np.array([0.0, 0.0, weight])
        assert np.allclose(wrench[:3], expected, atol=0.02 * weight)


def test_wrist_noise_and_bias_follow_the_world_file():
    wrist = {"force_noise_std": 0.5, "torque_noise_std": 0.0, "force_bias": [1.0, 0.0, 0.0]}
    with build_simulation(make_world(robot={"wrist": wrist}), TABLETOP) as sim:
        sim.advance(0.2)
        arm = sim.robot.arms[ArmSide.LEFT]
        samples = np.array([arm.wrist_wrench() - sim.evaluation.wrist_wrench(ArmSide.LEFT) for _ in range(400)])
        assert samples[:, 0].mean() == pytest.approx(1.0, abs=0.1)
        assert samples[:, 1].std() == pytest.approx(0.5, rel=0.15)
        assert np.all(samples[:, 3:] == 0.0)
