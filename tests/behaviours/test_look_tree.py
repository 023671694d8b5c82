"""The ``look`` tree, built by the real factory, ticked against the fake robot tick by tick."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from app.params import Params
from behaviours import gaze
from behaviours.gaze import LookParams
from behaviours.trees import TREE_FACTORIES, TaskContext, create_tree
from skills.control.gaze import GazeParams
from skills.vision.segmentation import TableRegion, angle_to_axis_deg
from tests.fakes import FakeRecorder, FakeRobot, TexturedPatch

S, F, R, I = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID
NEAR_CENTRE = np.array([0.62, 0.03, 0.80])
OFF_CENTRE = np.array([0.60, -0.28, 0.80])


TABLE = TableRegion((0.62, 0.0, 0.72), (0.6, 1.0))


def build(robot: FakeRobot, params: Params = Params()):
    root = create_tree("look", TaskContext(params=params, table=TABLE))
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
        "Look at table centre",
        "Detect objects",
        "Choose nearest to table centre",
        "Gaze at target",
        "Estimate position",
    ]
    assert "Gaze at target" in text


@pytest.mark.parametrize("task", sorted(TREE_FACTORIES))
def test_setup_without_the_recorder_names_the_missing_port(task):
    root = create_tree(task, TaskContext(params=Params(), table=TABLE))
    with pytest.raises(KeyError, match="setup\\(\\) needs the 'recorder' port"):
        py_trees.trees.setup(root, robot=FakeRobot([]))


def test_unknown_task_names_the_known_ones():
    with pytest.raises(ValueError, match="look"):
        create_tree("dance", TaskContext())


def test_look_centres_the_table_then_fixates_and_locates_the_object_nearest_its_centre():
    robot = FakeRobot([TexturedPatch(NEAR_CENTRE, seed=1), TexturedPatch(OFF_CENTRE, seed=2)], pan=0.3, tilt=0.55)
    root, recorder = build(robot)

    # First the head turns to the table centre from its encoders alone: no image is rendered.
    statuses = [tick(root, robot)]
    assert statuses[0] == [R, R, I, I, I, I]
    while statuses[-1][1] == R:
        statuses.append(tick(root, robot))
    assert robot.stereo.captures == 2  # detection's and gaze's first captures, in the tick the table got centred
    centred = statuses[-1]
    error_deg = float(root.children[0].feedback_message.split()[1])
    assert error_deg <= GazeParams().tolerance_deg

    # In that tick the objects were seen, the one nearest the centre chosen and the gaze begun.
    assert centred == [R, S, S, S, R, I]
    target = read(gaze.TARGET)
    assert np.linalg.norm(target.position_base[:2] - NEAR_CENTRE[:2]) < 0.03

    # The gaze runs until centred for settle_ticks, then the estimate runs for estimate_frames ticks.
    statuses = [tick(root, robot) for _ in range(40)]
    gaze_done = next(i for i, s in enumerate(statuses) if s[4] == S)
    assert all(s[4] == R for s in statuses[:gaze_done])
    assert gaze_done >= GazeParams().settle_ticks - 1
    finished = next(i for i, s in enumerate(statuses) if s[0] != R)
    assert statuses[finished] == [S, S, S, S, S, S]
    # A Sequence moves on within the tick: the estimate takes its first frame when the gaze succeeds.
    assert statuses[gaze_done][5] == R
    assert finished - gaze_done == LookParams().estimate_frames - 1
    assert read(gaze.GAZE_ERROR) <= GazeParams().tolerance_deg

    # Centred in truth, not just by the tree's own measure, and located within 1.5 cm: the median
    # of the texture points sits where the texture is busiest, not at the geometric centre.
    cyclops = robot.stereo.calibration().cyclops2base
    assert angle_to_axis_deg(NEAR_CENTRE, cyclops)[0] < GazeParams().tolerance_deg + 0.5
    assert np.linalg.norm(read(gaze.POSITION) - NEAR_CENTRE) < 0.015
    assert "log_stereo" in recorder.names() and "log_points" in recorder.names()


def run_until_detecting(root, robot) -> list[Status]:
    """Tick through the table-centre gaze; return the statuses of the tick that left it."""
    status = tick(root, robot)
    while status[1] == R:
        status = tick(root, robot)
    return status


def test_look_fails_after_the_configured_attempts_when_nothing_is_visible():
    robot = FakeRobot([], pan=0.0, tilt=0.5)
    params = Params(look=LookParams(detect_attempts=3))
    root, _ = build(robot, params)
    assert run_until_detecting(root, robot) == [R, S, R, I, I, I]
    commands = len(robot.head.commands)
    assert tick(root, robot) == [R, S, R, I, I, I]
    assert tick(root, robot) == [F, S, F, I, I, I]
    assert len(robot.head.commands) == commands, "nothing seen, nothing to look at"
    assert robot.stereo.captures == 3


def test_gaze_fails_when_the_target_disappears_for_lost_ticks():
    patch = TexturedPatch(NEAR_CENTRE, seed=1)
    robot = FakeRobot([patch], pan=0.3, tilt=0.55)
    params = Params(gaze=GazeParams(lost_ticks=2))
    root, _ = build(robot, params)
    assert run_until_detecting(root, robot) == [R, S, S, S, R, I]
    robot.stereo.patches.clear()  # someone takes the object away
    assert tick(root, robot) == [R, S, S, S, R, I]
    assert tick(root, robot) == [F, S, S, S, F, I]
    assert "lost" in root.children[3].feedback_message


def test_gaze_fails_on_timeout_when_the_head_cannot_move():
    robot = FakeRobot([TexturedPatch(NEAR_CENTRE, seed=1)], pan=0.3, tilt=0.55)
    params = Params(gaze=GazeParams(timeout_s=0.2))
    root, _ = build(robot, params)
    statuses = [run_until_detecting(root, robot)]
    assert statuses[0] == [R, S, S, S, R, I]
    robot.head.rate = 0.0  # the servo jams
    while statuses[-1][0] == R and len(statuses) < 20:
        statuses.append(tick(root, robot))
    # 0.2 s at 30 Hz: the tick after the seventh finds the timeout passed.
    assert len(statuses) == 8
    assert statuses[-1] == [F, S, S, S, F, I]
    assert "not centred" in root.children[3].feedback_message


def test_table_centre_gaze_fails_on_timeout_when_the_head_cannot_move():
    robot = FakeRobot([TexturedPatch(NEAR_CENTRE, seed=1)], pan=0.6, tilt=0.2)
    robot.head.rate = 0.0
    root, _ = build(robot, Params(gaze=GazeParams(timeout_s=0.1)))
    statuses = [tick(root, robot) for _ in range(5)]
    # Ticks at 0, 1/30, ... s: the first one more than 0.1 s after the start fails.
    assert statuses == [[R, R, I, I, I, I]] * 4 + [[F, F, I, I, I, I]]
    assert robot.stereo.captures == 0
