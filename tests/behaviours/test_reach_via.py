"""The reach's via point after a push (``reach.via_after_push``), ticked tick by tick on the fake arm of test_reach_tree.

A push carries the hand past the object (along x, behind it); when the person lets go, the arm
first goes to the posture with the hand ``via_clearance_m`` straight above the grasp point and
only then comes down, on the primitive's spring. Without the flag the interrupted primitive's
spent phase runs a straight line to the goal from where the push left the hand, coming down
beside the object (on the real robot: a finger on the box's top).
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from behaviours import reach as reach_module
from behaviours.ports import ArmSide
from skills.control.stiffness import StiffnessMode
from tests.behaviours.test_reach_tree import (OBJECT, FakeArm, ReachRobot, build, hand_of, node, read, start_reaching,
                                             synthetic_library, tick, tick_until)
from tests.fakes import TexturedPatch

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    folder = tmp_path_factory.mktemp("via_store")
    synthetic_library(folder, "fake")
    return folder


class ViaArm(FakeArm):
    """The fake arm with forward kinematics at any joints (the port's optional ``hand_pose_at``)."""

    def hand_pose_at(self, q: np.ndarray) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, 3] = hand_of(np.asarray(q, dtype=float))
        return pose


def via_robot() -> ReachRobot:
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    robot.arm = ViaArm()
    robot.arms = {ArmSide.RIGHT: robot.arm}
    return robot


def push_behind(root, robot, controller):
    """Push the hand along +x (behind the object) while it is still high, then let go; returns at the stiffening tick."""
    robot.arm.push = np.array([0.0, 2.0, 0, 0, 0, 0, 0])
    tick_until(root, robot, lambda: controller.mode is StiffnessMode.LOW, limit=10)
    tick_until(root, robot, lambda: hand_of(robot.arm.q)[0] > OBJECT[0] + 0.06, limit=60)
    robot.arm.push = np.zeros(7)
    robot.arm.qd[:] = 0.0
    tick_until(root, robot, lambda: controller.mode is StiffnessMode.HIGH, limit=40)


def descent(root, robot, controller, reach, clearance, limit=400):
    """Tick to the end of the reach; per tick the hand's height above the goal hand and its horizontal distance from it."""
    rows = []
    for _ in range(limit):
        status = tick(root, robot)
        hand, goal = hand_of(robot.arm.q), hand_of(controller.dmp.goal)
        rows.append((hand[2] - goal[2], float(np.linalg.norm(hand[:2] - goal[:2])), controller.via is not None))
        if reach.status != R or status != R:
            break
    return rows


def test_a_hand_pushed_behind_the_object_goes_to_the_via_point_then_comes_down_over_it(store):
    robot = via_robot()
    root, _, params = build(robot, store)
    clearance = params.reach.via_clearance_m
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    for _ in range(3):
        assert tick(root, robot) == R
    assert controller.via is None, "no via point without a push"
    push_behind(root, robot, controller)
    via = controller.via
    assert via is not None, "the push left the hand behind the object: a via point"
    assert controller.runner is None
    via_hand, goal_hand = hand_of(via.position), hand_of(controller.dmp.goal)
    assert np.allclose(via_hand, goal_hand + np.array([0.0, 0.0, clearance]), atol=1e-3), "straight above the grasp point"
    assert via.time_s == pytest.approx(params.reach.via_resume_taus * controller.dmp.tau)
    assert via.duration_s >= params.reach.via_min_s
    rows = descent(root, robot, controller, reach, clearance)
    assert reach.status == S, reach.feedback_message
    moving = [r for r in rows if r[2]]
    assert moving and not rows[-1][2], "the via point first, then the primitive's rest"
    assert len(moving) >= round(via.duration_s * 30) - 1
    low = [r for r in rows if r[0] < clearance - 0.01]
    assert low and max(r[1] for r in low) < 0.01, "below the via's height only straight over the grasp point"
    assert controller.runner is not None and controller.runner.t > via.time_s


def test_without_the_flag_the_pushed_hand_comes_down_beside_the_object(store):
    robot = via_robot()
    root, _, params = build(robot, store, via_after_push=False)
    clearance = params.reach.via_clearance_m
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    push_behind(root, robot, controller)
    assert controller.via is None and controller.runner is not None, "the old path: the spent primitive from where the hand is"
    rows = descent(root, robot, controller, reach, clearance)
    assert reach.status == S
    assert not any(r[2] for r in rows)
    low = [r for r in rows if r[0] < clearance - 0.01]
    assert max(r[1] for r in low) > 0.03, "it came down while still behind the object"


def test_no_via_point_over_the_grasp_point_or_without_forward_kinematics(store):
    robot = via_robot()
    root, _, params = build(robot, store)
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    goal = controller.dmp.goal
    over = goal + np.array([0.0, 0.0, 0.2, 0, 0, 0, 0])  # 20 cm straight above the grasp point
    robot.arm.q = over
    assert reach.approach(over, controller.dmp, controller.side, controller._start_position) is None
    robot.arm.q = over + np.array([0.0, 0.1, 0, 0, 0, 0, 0])  # and 10 cm behind it
    assert reach.approach(robot.arm.q, controller.dmp, controller.side, controller._start_position) is not None
    plain = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, _ = build(plain, store)
    reach = start_reaching(root, plain)
    plain.arm.q = over + np.array([0.0, 0.1, 0, 0, 0, 0, 0])
    assert reach.approach(plain.arm.q, controller.dmp, controller.side, controller._start_position) is None


def test_a_touch_on_the_way_down_from_the_via_point_keeps_the_side(store):
    """Over the grasp point after a via point, the compliant spell of a touch (the fingers on the object) switches no side,
    even with the hand just past the centre line; without a via the same hand switches (a push past the line)."""
    robot = via_robot()
    root, _, params = build(robot, store)
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    library = read(reach_module.LIBRARY)
    line = reach._object_y(library, reach.sources(), "right")
    grasp = library["right"].grasp_point(reach.sources())
    past = np.array([grasp[0], line + params.reach.side_margin_m + 0.004, grasp[2] + 0.05])
    assert abs(past[1] - grasp[1]) < params.reach.via_skip_radius_m, "over the grasp point, past the line"
    robot.arm.q = np.array([past[1] - hand_of(np.zeros(7))[1], past[0] - hand_of(np.zeros(7))[0],
                            past[2] - hand_of(np.zeros(7))[2], 0, 0, 0, 0])
    assert controller.side == "right" and not controller.via_taken
    assert reach.plan(robot.arm.q)[1] == "left", "no via taken: a hand past the line switches"
    controller.via_taken = True
    assert reach.plan(robot.arm.q)[1] == "right", "after a via: the side stands"
    robot.arm.q = robot.arm.q + np.array([0.1, 0, 0, 0, 0, 0, 0])  # pushed 10 cm to the left, off the grasp point
    assert reach.plan(robot.arm.q)[1] == "left", "pushed off the grasp point: the side choice again"


@pytest.mark.parametrize("fails", [True, False])
def test_a_touch_coming_down_from_the_via_point_fails_the_attempt(store, fails):
    """After the via point, the arm turned compliant over the grasp point (the fingers on the object's top): the attempt
    fails at that tick and the retry backs off (flag on); with the flag off the reach goes on."""
    robot = via_robot()
    root, _, params = build(robot, store, via_touch_fails=fails)
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    push_behind(root, robot, controller)
    assert controller.via is not None
    tick_until(root, robot, lambda: controller.via is None, limit=200)
    assert reach.status == R and controller.mode is StiffnessMode.HIGH
    robot.arm.push = np.array([0.0, 0.0, 2.0, 0, 0, 0, 0])  # the fingers meet the top: pushed up
    tick_until(root, robot, lambda: controller.mode is StiffnessMode.LOW, limit=10)
    robot.arm.push = np.zeros(7)
    assert reach.status == R, "the tick the arm turned compliant in has not been seen yet"
    tick(root, robot)
    prepare = node(root, "Prepare")
    if fails:
        assert "way down from the via point" in reach.feedback_message and reach.status != R, "failed at that tick"
        tick_until(root, robot, lambda: prepare.status == R, limit=3)
        assert read(reach_module.RECORD).attempts == 2, "the retry began"
    else:
        assert reach.status == R and read(reach_module.RECORD).attempts == 1
        tick(root, robot)
        assert reach.status == R
