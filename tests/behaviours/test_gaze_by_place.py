"""explore.gaze_by_place (issue 18): a gaze at an object just re-identified holds its last place on frames without it."""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import Access, Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from behaviours.gaze import GazeAt
from behaviours.keys import OBJECT_TARGET as TARGET
from skills.control.gaze import GazeParams
from skills.vision.regions import RegionParams
from skills.vision.segmentation import SegmentationParams, TableRegion, angle_to_axis_deg
from skills.vision.stereo import StereoMatchParams
from tests.fakes import FakeRecorder, FakeRobot

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING
TABLE = TableRegion((0.62, 0.0, 0.72), (0.6, 1.0))
PLACE = np.array([0.55, -0.12, 0.80])
GAZE = GazeParams(lost_ticks=10, settle_ticks=3)


def gaze_at_a_place_nothing_is_seen_at(by_place: bool) -> tuple[list[Status], FakeRobot, GazeAt]:
    """The target (just re-identified) at PLACE, then an empty view: a uniform object's region points not found again."""
    py_trees.blackboard.Blackboard.clear()
    robot = FakeRobot([], pan=0.3, tilt=0.55)
    node = GazeAt("Gaze at object found", GAZE, TABLE, SegmentationParams(), StereoMatchParams(), by_place=by_place)
    node.setup(robot=robot, recorder=FakeRecorder())
    writer = py_trees.blackboard.Client(name="test writer")
    writer.register_key(TARGET, access=Access.WRITE)
    points = PLACE + np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.01], [0.0, 0.02, 0.02], [0.02, 0.02, 0.0]])
    writer.set(TARGET, explore.sighting_of(points, np.full((4, 2), 320.0)))
    statuses = []
    while not statuses or (statuses[-1] == R and len(statuses) < 40):
        node.tick_once()
        robot.advance()
        statuses.append(node.status)
    return statuses, robot, node


def test_off_a_gaze_without_its_target_fails_after_lost_ticks():
    statuses, _, node = gaze_at_a_place_nothing_is_seen_at(by_place=False)
    assert statuses == [R] * 9 + [F]
    assert node.feedback_message == "target lost (10/10)"


def test_on_it_turns_the_head_to_the_target_s_last_place_and_succeeds_once_that_place_is_centred():
    statuses, robot, node = gaze_at_a_place_nothing_is_seen_at(by_place=True)
    assert statuses[-1] == S and len(statuses) < 10  # centred on the place before lost_ticks frames
    assert robot.head.commands, "the head was steered"
    total, _, _ = angle_to_axis_deg(PLACE + np.array([0.01, 0.01, 0.0075]), robot.stereo.capture().calibration.cyclops2base)
    assert total <= GAZE.tolerance_deg + 0.5
    assert "by its last place" in node.feedback_message


def test_the_flag_reaches_only_the_gazes_after_a_re_identification_and_only_with_the_region_features_on():
    regions = SegmentationParams(regions=RegionParams(enabled=True))
    for params, expected in [(Params(segmentation=regions), True), (Params(), False),
                             (Params(segmentation=regions, explore=ExploreParams(gaze_by_place=False)), False)]:
        root = explore.create_explore_subtree("Explore", params, TABLE)
        gazes = {n.name: n.by_place for n in root.iterate() if isinstance(n, GazeAt)}
        assert gazes == {"Gaze at object": False, "Gaze at object again": expected, "Gaze at object found": expected}
