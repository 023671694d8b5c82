"""Scripted events: a pushing sphere that moves the compliant arm through contact, a slid object, the schema."""

import numpy as np
import pytest
from sim_helpers import TABLETOP, make_world

from app.sim import build_simulation
from app.sim.perturbation import PARK_POSITION, ObjectMover, Pusher, perturbation_figures
from app.world import WorldFileError
from behaviours.ports import ArmSide
from behaviours.reach_params import ReachParams
from skills.control.computed_torque import ControlParams
from skills.control.observer import ObserverParams
from skills.control.reach_controller import ReachController
from skills.control.stiffness import StiffnessParams
from skills.motion.dmp import DMP, DMPParams

pytestmark = pytest.mark.sim
BOX = {"name": "box", "shape": "box", "size": [0.05, 0.05, 0.12], "position": [0.58, -0.02]}
PUSH = {"kind": "push", "start_s": 0.2, "duration_s": 0.6, "link": "right_palm", "offset_m": [0.0, -0.12, 0.0],
        "displacement_m": [0.0, 0.25, 0.0], "retreat_s": 0.2}


def hold_dmp(q):
    """A DMP that holds ``q``: zero weights, the goal where the arm is."""
    params = DMPParams()
    return DMP(np.zeros((params.n_kernels, len(q))), q, q, 1.0, params)


def test_a_push_moves_the_compliant_arm_through_contact_and_its_force_is_measured():
    world = make_world([BOX], events=[PUSH])
    with build_simulation(world, TABLETOP) as sim:
        pusher = next(e for e in sim.events if isinstance(e, Pusher))
        arm = sim.robot.arms[ArmSide.RIGHT]
        q0 = arm.joint_state().position
        controller = ReachController(arm.dynamics, hold_dmp(q0), "right", lambda q: (hold_dmp(q), "right"), ControlParams(),
                                     StiffnessParams(), ObserverParams(), ReachParams(), time_s=sim.robot.clock.now_s)
        arm.set_controller(controller)
        y0 = arm.hand2base()[1, 3]
        sim.advance(0.19)
        assert np.allclose(pusher.position, PARK_POSITION) and pusher.log.onset_s is None
        sim.advance(0.7)
        assert pusher.log.onset_s is not None and 0.2 <= pusher.log.onset_s < 0.5
        moved = arm.hand2base()[1, 3] - y0
        assert moved > 0.08, "the compliant arm went with the push"
        assert 0.0 < pusher.log.max_force_n < 140.0
        assert controller.log.switch_times_s[0][1] == "low"
        latency = controller.log.switch_times_s[0][0] - pusher.log.onset_s
        assert 0.0 <= latency <= 0.01
        assert controller.log.regen_times_s, "regenerated while pushed"
        sim.advance(0.5)
        assert np.allclose(pusher.position, PARK_POSITION), "the hand withdrew and left"
        figures = perturbation_figures(sim.events)
        assert figures["pushes"] == 1 and figures["max_contact_force_N"] == pytest.approx(pusher.log.max_force_n, abs=1e-3)
        assert figures["physics_step_us_median"] > 0


def test_a_scripted_object_motion_slides_the_object_by_its_displacement():
    world = make_world([BOX], events=[{"kind": "move_object", "object": "box", "start_s": 0.1, "duration_s": 0.4,
                                       "displacement_m": [0.02, 0.05]}])
    with build_simulation(world, TABLETOP) as sim:
        assert any(isinstance(e, ObjectMover) for e in sim.events)
        start = sim.evaluation.object_pose("box").position
        sim.advance(0.3)
        middle = sim.evaluation.object_pose("box").position
        sim.advance(0.5)
        end = sim.evaluation.object_pose("box").position
    assert 0.0 < middle[1] - start[1] < 0.05
    assert np.allclose(end[:2] - start[:2], [0.02, 0.05], atol=2e-3)


@pytest.mark.parametrize("event, message", [
    ({**PUSH, "force": 3}, "events[0].force: unknown key"),
    ({**PUSH, "kind": "shove"}, "events[0].kind: expected 'push' or 'move_object'"),
    ({"kind": "move_object", "object": "ghost", "start_s": 0, "duration_s": 1, "displacement_m": [0, 0.1]},
     "events[0].object: no object named 'ghost'"),
    ({**PUSH, "duration_s": -1}, "events[0].duration_s"),
])
def test_bad_events_get_one_line_errors(event, message):
    with pytest.raises(WorldFileError) as error:
        from app.world import parse_world

        parse_world({"description": "x", "objects": [BOX], "events": [event]}, "w.toml")
    assert message in str(error.value) and "\n" not in str(error.value)
