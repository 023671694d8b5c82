"""The momentum observer on the simulated iiwa: quiet without contact, J^T f under a force on the palm."""

import numpy as np
import pybullet as pb
import pytest
from sim_helpers import TABLETOP, make_world

from app.sim import build_simulation
from behaviours.ports import ArmSide
from skills.control.computed_torque import ComputedTorqueController, ControlParams, HoldPosture
from skills.control.observer import MomentumObserver, ObservedController, ObserverParams
from skills.motion.kinematics import SerialChain

pytestmark = pytest.mark.sim
FORCE_N = np.array([0.0, 15.0, -10.0])


def test_observer_reads_no_contact_as_quiet_and_a_palm_force_as_its_joint_torques():
    with build_simulation(make_world(), TABLETOP) as sim:
        arm = sim.robot.arms[ArmSide.RIGHT]
        controller = ObservedController(
            ComputedTorqueController(arm.dynamics, HoldPosture(arm.joint_state().position), ControlParams()),
            MomentumObserver(arm.dynamics, ObserverParams(gain_per_s=50.0)),
        )
        arm.set_controller(controller)
        quiet = []
        for _ in range(500):
            sim.step()
            quiet.append(np.abs(controller.external_torque).max())
        assert max(quiet[100:]) < 0.01
        model = sim.scene.robot
        palm = model.link_index["right_palm"]
        for _ in range(300):
            position = pb.getLinkState(model.body, palm, physicsClientId=sim.client)[0]
            pb.applyExternalForce(model.body, palm, FORCE_N.tolist(), position, pb.WORLD_FRAME, physicsClientId=sim.client)
            sim.step()
        chain = SerialChain(sim.kinematics, "right_palm")
        q = np.array([sim.joint_positions()[name] for name in chain.joint_names])
        _, jacobian = chain.jacobian(q)
        expected = jacobian[:3].T @ FORCE_N
        assert np.abs(controller.external_torque - expected).max() < 0.05  # measured ~1e-3 N m
        assert np.linalg.norm(expected) > 3.0
