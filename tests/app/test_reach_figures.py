"""The reach figures' side scoring on scripted stand-ins (no simulator): which attempt a push counts for."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import py_trees
from py_trees.common import Access

from app.figures.reach import reach_figures
from app.world import parse_world
from behaviours import reach
from skills.control.reach_controller import ReachLog

WORLD = parse_world({"description": "figures test", "task": {"name": "reach"},
                     "objects": [{"name": "box", "shape": "box", "size": [0.05, 0.05, 0.12], "position": [0.58, -0.02]}]}, "<test>")


def _push(last_contact_s: float, hand_y: float) -> SimpleNamespace:
    """A push that let go of the hand at ``last_contact_s`` with the hand at ``hand_y`` (the box at y = -0.02)."""
    trace = [(last_contact_s + dt, np.array([0.58, hand_y, 0.9]), {"box": np.array([0.58, -0.02, 0.78])}) for dt in (0.0, 0.2, 0.4)]
    log = SimpleNamespace(onset_s=last_contact_s - 0.8, last_contact_s=last_contact_s, max_force_n=40.0, trace=trace,
                          link_at_last_contact=trace[0][1], objects_at_last_contact=trace[0][2])
    return SimpleNamespace(kind="push", log=log)


def _figures(record: reach.ReachRecord, events: list) -> dict:
    client = py_trees.blackboard.Client(name="figures test")
    client.register_key(reach.RECORD, access=Access.WRITE)
    client.set(reach.RECORD, record)
    pose = SimpleNamespace(position=np.array([0.58, -0.02, 0.78]))
    truth = SimpleNamespace(events=events, object_poses=lambda: {"box": pose})
    try:
        return reach_figures(WORLD, truth)
    finally:
        client.unset(reach.RECORD)


def _log(sides: list[tuple[float, str]], switches: list[tuple[float, str]]) -> ReachLog:
    log = ReachLog()
    log.sides, log.switch_times_s = sides, switches
    return log


def test_a_push_of_a_failed_attempt_does_not_set_the_side_of_the_retry_from_home():
    # Attempt 1 (from 1.0 s): pushed past the box to its left (hand 10 cm left at the let-go), switched to the left primitive.
    first = _log([(1.0, "right"), (1.9, "left")], [(1.5, "low"), (2.5, "high")])
    # Attempt 2 (from 9.0 s), after going home: the hand starts right of the box and keeps the right primitive.
    second = _log([(9.0, "right")], [])
    record = reach.ReachRecord(logs=[first, second], attempts=2, reach_starts_s=[1.0, 9.0])
    figures = _figures(record, [_push(2.3, 0.08)])
    assert figures["side_final"] == "right" and figures["side_expected"] == "right" and figures["side_correct"]


def test_a_push_of_the_last_attempt_sets_its_expected_side():
    log = _log([(1.0, "right"), (1.9, "left")], [(1.5, "low"), (2.5, "high")])
    record = reach.ReachRecord(logs=[log], attempts=1, reach_starts_s=[1.0])
    assert _figures(record, [_push(2.3, 0.08)])["side_expected"] == "left"
    stayed = _log([(1.0, "right")], [(1.5, "low"), (2.5, "high")])  # pushed left but kept the right primitive: wrong
    figures = _figures(reach.ReachRecord(logs=[stayed], attempts=1, reach_starts_s=[1.0]), [_push(2.3, 0.08)])
    assert figures["side_expected"] == "left" and not figures["side_correct"]
