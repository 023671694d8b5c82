"""The push-side decisions of the ``explore`` tree (push13), ticked tick by tick against the scripted stand-ins of
:mod:`tests.behaviours.test_explore_tree`: a push whose held query would pass beside the object is no push that reaches it."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from behaviours.ports import ArmSide
from behaviours.push import PushParams
from tests.behaviours.test_explore_tree import (
    ScriptedPerception,
    ScriptedPush,
    an_object,
    build,
    changes,
    first,
    read,
    trace,
    within,
)


class MissingPush(ScriptedPush):
    """A scripted push whose held query meets an object only this far (m) sideways of the target point (``meets``)."""

    def __init__(self, *args, meets_within_m: float, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.meets_within_m = meets_within_m
        self.asked: list[tuple[ArmSide, np.ndarray]] = []

    def meets(self, side, object_xy, *surface) -> bool:
        self.asked.append((side, np.asarray(object_xy, dtype=float)))
        return any(abs(float(p[1])) <= self.meets_within_m for p in (object_xy, *surface))


def _nudged_world(bring_back: bool):
    obj = an_object(-0.29)  # its centre is estimated ~31 cm right of the target; the skills reach 27 cm sideways
    perception = ScriptedPerception([obj])
    push = MissingPush(obj, ticks=2, throw_m=0.3, meets_within_m=0.28)  # the held query (27 cm) passes beside it
    push.reach = within(0.27)
    push.bring_back = (ArmSide.RIGHT, -0.1) if bring_back else None
    params = Params(explore=ExploreParams(pushes=1), push=PushParams(centre_tolerance_m=0.05))
    return obj, perception, push, params


def test_a_held_push_that_would_pass_beside_the_object_does_not_count_as_reaching_it():
    obj, perception, push, params = _nudged_world(bring_back=False)
    root, robot, recorder = build([obj], perception, push, params)
    lanes = trace(root, robot, ["Largest hypothesis in reach", "Skip out-of-reach hypotheses", "No hypothesis in reach", "Push"])
    # the nudged centre alone would be reached (the nudge test of test_explore_tree pushes it); the contact check says no
    assert changes(lanes["Largest hypothesis in reach"]) == [Status.INVALID, Status.FAILURE]
    assert changes(lanes["No hypothesis in reach"]) == [Status.INVALID, Status.FAILURE]
    assert first(lanes["No hypothesis in reach"], Status.FAILURE) == first(lanes["Largest hypothesis in reach"], Status.FAILURE)
    assert root.status == Status.FAILURE and push.started == [] and Status.RUNNING not in lanes["Push"]
    assert "out of reach" in root.tip().feedback_message
    assert push.asked and all(abs(xy[1]) > 0.28 for _, xy in push.asked)  # asked with the centre, not the nudged point


def test_an_object_a_held_push_would_miss_is_brought_back_then_pushed():
    obj, perception, push, params = _nudged_world(bring_back=True)
    root, robot, recorder = build([obj], perception, push, params)
    lanes = trace(root, robot, ["Largest hypothesis in reach", "Object in reach", "Recovery skill for it", "Bring object back",
                                "Back in reach", "Push"])
    # taken as the target because a recovery brings it back; not pushed from where the push would miss it
    assert changes(lanes["Largest hypothesis in reach"])[-1] == Status.SUCCESS
    out = first(lanes["Object in reach"], Status.FAILURE)
    assert lanes["Recovery skill for it"][out] == Status.SUCCESS and lanes["Bring object back"][out] == Status.RUNNING
    assert Status.RUNNING not in lanes["Push"][:out + 1]
    back = first(lanes["Back in reach"], Status.SUCCESS)
    assert back > out and lanes["Bring object back"][back] == Status.SUCCESS
    assert first(lanes["Push"], Status.RUNNING) >= back
    assert root.status == Status.SUCCESS
    assert [s for s, _ in push.brought] == [ArmSide.RIGHT] and len(push.started) == 1
    assert abs(push.started[0][1][1] + 0.1) < 0.05  # pushed from where the bring-back left it
    assert [r.kind for r in read(explore.HISTORY)] == ["bring back", "push"]
