"""The reach's via point after a push (``reach.via_after_push``), ticked tick by tick on the fake arm of test_reach_tree.

A push carries the hand past the object (along x, behind it); when the person lets go, the arm
first goes to the posture where the coached approach is ``via_clearance_m`` above its grasp
point and only then comes down with the rest of the coached path. Without the flag the
interrupted primitive's spent phase runs a straight line to the goal from where the push left
the hand, coming down beside the object (on the real robot: a finger on the box's top).
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from behaviours import reach as reach_module
from skills.control.reach_controller import ReachControlParams
from skills.control.stiffness import StiffnessMode
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, GPParams, TrajectoryDatabase
from skills.motion.minimum_jerk import minimum_jerk
from tests.behaviours.test_reach_tree import (OBJECT, ReachRobot, build, hand_of, joints_for, read, start_reaching,
                                             synthetic_library, tick, tick_until)
from tests.fakes import TexturedPatch

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """test_reach_tree's synthetic library plus each side's hand-path model, fitted to the same paths (the fake arm's hand is
    linear in its joints)."""
    folder = tmp_path_factory.mktemp("via_store")
    synthetic_library(folder, "fake")
    t = np.linspace(0.0, 1.0, 101)
    for side, bulge in (("left", 0.12), ("right", -0.04)):  # as synthetic_library draws them
        queries = MPG.load(folder / f"fake_{side}" / "mpg.npz").database.queries
        dmps = []
        for query in queries:
            goal = joints_for(np.asarray(query) + np.array([0.0, 0.0, 0.05]))
            path, _, _ = minimum_jerk(np.zeros(7), goal, t, 1.0)
            path[:, 0] += bulge * 64 * t**3 * (1 - t) ** 3
            dmps.append(fit_dmp(t, np.array([hand_of(q) for q in path])))
        MPG(TrajectoryDatabase.from_dmps(np.asarray(queries), dmps), GPParams(n_restarts=0)).save(
            folder / f"fake_{side}" / "hand_mpg.npz")
    return folder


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
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, params = build(robot, store)
    clearance = params.reach.via_clearance_m
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    for _ in range(3):
        assert tick(root, robot) == R
    assert controller.via is None, "no via point without a push"
    push_behind(root, robot, controller)
    via = controller.via
    assert via is not None, "the push left the hand off the approach: a via point"
    assert controller.runner is None
    via_hand, goal_hand = hand_of(via.position), hand_of(controller.dmp.goal)
    assert clearance - 0.01 < via_hand[2] - goal_hand[2] < clearance + 0.01, "the coached path's point clearance above the goal"
    assert 0.0 < via.time_s < controller.dmp.tau and via.duration_s >= params.reach.via_min_s
    rows = descent(root, robot, controller, reach, clearance)
    assert reach.status == S, reach.feedback_message
    moving = [r for r in rows if r[2]]
    assert moving and not rows[-1][2], "the via point first, then the primitive's rest"
    assert len(moving) >= round(via.duration_s * 30) - 1
    # first at the via point, then down: below the via's height only once over the goal (within the via's own offset)
    offset = float(np.linalg.norm(via_hand[:2] - goal_hand[:2]))
    low = [r for r in rows if r[0] < clearance - 0.01]
    assert low and max(r[1] for r in low) <= offset + 0.01
    assert controller.runner is not None and controller.runner.t > via.time_s


def test_without_the_flag_the_pushed_hand_comes_down_beside_the_object(store):
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, params = build(robot, store, via_after_push=False)
    clearance = ReachControlParams().via_clearance_m
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    push_behind(root, robot, controller)
    assert controller.via is None and controller.runner is not None, "the old path: the spent primitive from where the hand is"
    rows = descent(root, robot, controller, reach, clearance)
    assert reach.status == S
    assert not any(r[2] for r in rows)
    low = [r for r in rows if r[0] < clearance - 0.01]
    assert max(r[1] for r in low) > 0.03, "it came down while still behind the object"


def test_a_push_along_the_approach_needs_no_via_point(store):
    """A hand left on the coached path (within via_path_tolerance_m before the via point) resumes as before."""
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, params = build(robot, store)
    reach = start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    for _ in range(3):
        tick(root, robot)
    q = robot.arm.q.copy()
    assert reach.approach(q, controller.dmp, controller.side, controller._start_position) is None
    robot.arm.q = q + np.array([0.0, 0.1, 0, 0, 0, 0, 0])  # 10 cm along x off the path
    assert reach.approach(robot.arm.q, controller.dmp, controller.side, controller._start_position) is not None
