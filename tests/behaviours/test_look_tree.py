"""The ``look`` tree, built by the real factory, ticked against the fake robot tick by tick."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from behaviours import gaze
from behaviours.trees import TaskContext, create_tree
from skills.params import GazeParams, LookParams, Params
from skills.vision.segmentation import angle_to_axis_deg
from tests.fakes import FakeRecorder, FakeRobot, TexturedPatch

S, F, R, I = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID
NEAR_CENTRE = np.array([0.62, 0.03, 0.80])
OFF_CENTRE = np.array([0.60, -0.28, 0.80])


def build(robot: FakeRobot, params: Params = Params()):
    root = create_tree("look", TaskContext(params=params, table_centre_base=(0.62, 0.0, 0.72)))
    recorder = FakeRecorder()
    py_trees.trees.setup(root, robot=robot, recorder=recorder)
    return root, recorder


def tick(root, robot) -> list[Status]:
    root.tick_once()
    robot.advance()
    return [root.status] + [child.status for child in root.children]


def read(key: str):
    client = py_trees.blackboard.Client(name="test reader")
    client.register_key(key, access=Access.READ)
    return client.get(key)


def test_tree_builds_and_prints_without_ports():
    root = create_tree("look", TaskContext())
    text = py_trees.display.unicode_tree(root)
    assert [child.name for child in root.children] == [
        "Detect objects",
        "Choose nearest to table centre",
        "Gaze at target",
        "Estimate position",
    ]
    assert "Gaze at target" in text


def test_unknown_task_names_the_known_ones():
    with pytest.raises(ValueError, match="look"):
        create_tree("dance", TaskContext())


def test_look_detects_fixates_and_locates_the_object_nearest_the_table_centre():
    robot = FakeRobot([TexturedPatch(NEAR_CENTRE, seed=1), TexturedPatch(OFF_CENTRE, seed=2)], pan=0.3, tilt=0.55)
    root, recorder = build(robot)

    # Tick 1: objects seen at once, the nearest chosen, the gaze starts and the head is commanded.
    assert tick(root, robot) == [R, S, S, R, I]
    assert robot.head.commands, "the gaze must command the head on its first tick"
    target = read(gaze.TARGET)
    assert np.linalg.norm(target.position_base[:2] - NEAR_CENTRE[:2]) < 0.03

    # The gaze runs until centred for settle_ticks, then the estimate runs for estimate_frames ticks.
    statuses = [tick(root, robot) for _ in range(40)]
    gaze_done = next(i for i, s in enumerate(statuses) if s[3] == S)
    assert all(s[3] == R for s in statuses[:gaze_done])
    assert gaze_done >= GazeParams().settle_ticks - 1
    finished = next(i for i, s in enumerate(statuses) if s[0] != R)
    assert statuses[finished] == [S, S, S, S, S]
    # A Sequence moves on within the tick: the estimate takes its first frame when the gaze succeeds.
    assert statuses[gaze_done][4] == R
    assert finished - gaze_done == LookParams().estimate_frames - 1
    assert read(gaze.GAZE_ERROR) <= GazeParams().tolerance_deg

    # Centred in truth, not just by the tree's own measure, and located within 1.5 cm: the segmented
    # region's centroid is good to about 2 px at 320x240, about 6 mm at this range, plus the texture.
    cyclops = robot.stereo.capture().calibration.cyclops2base
    assert angle_to_axis_deg(NEAR_CENTRE, cyclops)[0] < GazeParams().tolerance_deg + 0.5
    assert np.linalg.norm(read(gaze.POSITION) - NEAR_CENTRE) < 0.015
    assert "log_stereo" in recorder.names() and "log_points" in recorder.names()


def test_look_fails_after_the_configured_attempts_when_nothing_is_visible():
    robot = FakeRobot([], pan=0.0, tilt=0.5)
    params = Params(look=LookParams(detect_attempts=3))
    root, _ = build(robot, params)
    assert tick(root, robot) == [R, R, I, I, I]
    assert tick(root, robot) == [R, R, I, I, I]
    assert tick(root, robot) == [F, F, I, I, I]
    assert robot.head.commands == []


def test_gaze_fails_when_the_target_disappears_for_lost_ticks():
    patch = TexturedPatch(NEAR_CENTRE, seed=1)
    robot = FakeRobot([patch], pan=0.3, tilt=0.55)
    params = Params(gaze=GazeParams(lost_ticks=2))
    root, _ = build(robot, params)
    assert tick(root, robot) == [R, S, S, R, I]
    robot.stereo.patches.clear()  # someone takes the object away
    assert tick(root, robot) == [R, S, S, R, I]
    assert tick(root, robot) == [F, S, S, F, I]
    assert "lost" in root.children[2].feedback_message


def test_gaze_fails_on_timeout_when_the_head_cannot_move():
    robot = FakeRobot([TexturedPatch(NEAR_CENTRE, seed=1)], pan=0.3, tilt=0.55)
    robot.head.rate = 0.0  # a jammed servo
    params = Params(gaze=GazeParams(timeout_s=0.2))
    root, _ = build(robot, params)
    statuses = [tick(root, robot)]
    while statuses[-1][0] == R and len(statuses) < 20:
        statuses.append(tick(root, robot))
    assert statuses[0] == [R, S, S, R, I]
    # 0.2 s at 30 Hz: the tick after the seventh finds the timeout passed.
    assert len(statuses) == 8
    assert statuses[-1] == [F, S, S, F, I]
    assert "not centred" in root.children[2].feedback_message
