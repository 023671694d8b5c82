"""A push's predicted end corrected by the run's measured ends (:mod:`skills.motion.push_planning`): the rule, and the
``explore`` tree's arm choice ticked on it with the scripted stand-ins of ``test_explore_tree``."""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from behaviours.explore_target import jammed_arm
from behaviours.ports import ArmSide
from skills.motion.push_planning import MeasuredPush, corrected_end, end_offset, push_frame
from tests.behaviours.test_explore_tree import ScriptedPerception, ScriptedPush, an_object, build, first, read, trace, within


def test_the_push_frame_is_along_the_push_and_across_it_away_from_the_robot_for_both_arms():
    along, across = push_frame(np.array([0.6, -0.1]), np.array([0.6, 0.1]))  # the right arm pushes towards +y
    assert along == pytest.approx([0.0, 1.0]) and across == pytest.approx([1.0, 0.0])
    along, across = push_frame(np.array([0.6, 0.1]), np.array([0.6, -0.1]))  # the left arm's mirrored push
    assert along == pytest.approx([0.0, -1.0]) and across == pytest.approx([1.0, 0.0])
    assert push_frame(np.array([0.6, 0.0]), np.array([0.6, 0.0])) is None


def test_a_residual_measured_on_one_arm_moves_the_other_arms_predicted_end_in_its_own_frame():
    # the right arm's push went 6 cm farther and drifted 2 cm away from the robot
    right = MeasuredPush((0.6, -0.1), (0.6, 0.1), (0.62, 0.16))
    assert right.residual() == pytest.approx([0.06, 0.02])
    offset = end_offset([right], prior_pushes=0.0, max_m=1.0)
    left_end = corrected_end(np.array([0.6, 0.1]), np.array([0.6, -0.1]), offset)  # the left arm pushes towards -y
    assert left_end == pytest.approx([0.62, -0.16])


def test_the_offset_is_shrunk_while_few_pushes_were_measured_and_bounded():
    push = MeasuredPush((0.6, -0.1), (0.6, 0.1), (0.6, 0.2))  # 10 cm too far
    assert end_offset([], 2.0, 0.08) == pytest.approx([0.0, 0.0])
    assert end_offset([push], 1.0, 1.0) == pytest.approx([0.05, 0.0])  # one push, a prior of one: half
    assert end_offset([push, push, push], 1.0, 1.0) == pytest.approx([0.075, 0.0])  # three: three quarters
    assert end_offset([push], 0.0, 0.08) == pytest.approx([0.08, 0.0])  # bounded
    assert end_offset([push], 0.0, 0.0) == pytest.approx([0.0, 0.0])  # 0: off
    still = MeasuredPush((0.6, 0.0), (0.6, 0.0), (0.6, 0.05))  # a push of no length has no frame: not counted
    assert end_offset([still], 0.0, 1.0) == pytest.approx([0.0, 0.0])


def overshooting_first_push():
    """The right arm's first push overshoots by 6 cm; the left arm's push is long: only the corrected end shows it leaves the
    object out of reach (both arms reach 15 cm either side of the target point)."""
    obj = an_object(-0.06)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj, ticks=3)
    push.throws = {ArmSide.RIGHT: 0.04, ArmSide.LEFT: 0.18}
    push.reach = within(0.15)
    push.on_push = lambda k: obj.move(0.06) if k == 1 else None
    return obj, perception, push


@pytest.mark.parametrize("correct", [True, False])
def test_a_push_whose_corrected_end_leaves_the_object_out_of_reach_goes_to_the_other_arm(correct):
    obj, perception, push = overshooting_first_push()
    params = Params(explore=ExploreParams(pushes=3, end_correction_prior_pushes=0.0, end_correction_max_m=0.08 if correct else 0.0))
    root, robot, recorder = build([obj], perception, push, params)
    lanes = trace(root, robot, ["Arm on the object's side", "Other arm keeps it in reach", "Arm in reach", "Push"])
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    history = read(explore.HISTORY)
    assert all(r.moved for r in history) and len(history) == 3
    first_push = history[0]
    # measured 6 cm beyond the predicted end, along the right arm's push (+y)
    assert np.subtract(first_push.measured_end, first_push.predicted_end) == pytest.approx([0.0, 0.06], abs=0.01)
    second = [k for k, s in enumerate(lanes["Push"]) if s == Status.RUNNING and lanes["Push"][k - 1] != Status.RUNNING][1]
    if not correct:  # the left arm's push is predicted to end at -0.14 m sideways: in reach, so the seed's arm pushes
        assert [s for s, _ in push.started][:2] == [ArmSide.RIGHT, ArmSide.LEFT]
        assert lanes["Arm on the object's side"][second] == Status.SUCCESS
        assert history[1].predicted_end[1] == pytest.approx(history[1].object_xy[1] - 0.18, abs=1e-6)
        return
    # corrected by the 6 cm it overshot, the left arm's push would end at -0.20 m: the right arm pushes instead
    assert lanes["Arm on the object's side"][second] == Status.FAILURE
    assert lanes["Other arm keeps it in reach"][second] == Status.SUCCESS and Status.SUCCESS not in lanes["Arm in reach"]
    assert [s for s, _ in push.started][:2] == [ArmSide.RIGHT, ArmSide.RIGHT]
    overshoot = history[0].measured_end[1] - history[0].predicted_end[1]  # the push's frame is +y: all of it along
    assert history[1].predicted_end[1] == pytest.approx(history[1].object_xy[1] + 0.04 + overshoot, abs=1e-6)
    assert "right arm instead" in history[1].reason and any("right arm instead" in r for r in read(explore.RECOVERIES))
    assert first(lanes["Push"], Status.RUNNING) < second


@pytest.mark.parametrize("recovery_side", ["left end", "nowhere"])
def test_when_no_push_keeps_the_object_in_reach_the_arm_whose_push_leaves_it_recoverable_pushes(recovery_side):
    obj = an_object(-0.06)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj, ticks=3)
    push.throws = {ArmSide.RIGHT: 0.30, ArmSide.LEFT: 0.20}  # right: to y 0.24 m, left: to -0.26 m; both arms reach 0.15 m
    push.reach = within(0.15)
    push.bring_back = (ArmSide.RIGHT, -0.08)
    # a recovery skill brings objects back only from beyond -0.15 m (or from nowhere)
    push.bring_back_side = lambda xy: ArmSide.RIGHT if recovery_side == "left end" and xy[1] < -0.15 else None
    root, robot, recorder = build([obj], perception, push, Params(explore=ExploreParams(pushes=2)))
    lanes = trace(root, robot, ["Arm on the object's side", "Other arm keeps it in reach", "Arm in reach", "Bring object back",
                                "Out of reach"])
    start = first(lanes["Arm in reach"], Status.SUCCESS)
    assert lanes["Arm on the object's side"][start] == Status.FAILURE and lanes["Other arm keeps it in reach"][start] == Status.FAILURE
    history = read(explore.HISTORY)
    if recovery_side == "nowhere":  # the seed's arm, as before; the object then lies where nothing brings it back
        assert push.started[0][0] is ArmSide.RIGHT and "recovery skill brings it back from there" not in history[0].reason
        assert root.status == Status.FAILURE and root.tip().name == "Out of reach" and push.brought == []
        return
    # the left arm's push leaves it where the recovery brings it back: the left arm, then the bring-back, then the next push
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    assert push.started[0][0] is ArmSide.LEFT and "a recovery skill brings it back from there" in history[0].reason
    assert [r.kind for r in history][:2] == ["push", "bring back"] and push.brought[0][0] is ArmSide.RIGHT
    assert first(lanes["Bring object back"], Status.RUNNING) > start and Status.FAILURE not in lanes["Out of reach"]


def test_the_jammed_arm_is_the_last_push_that_moved_nothing_of_the_object_pushed_again():
    assert jammed_arm([], [], [], []) is None
    assert jammed_arm(["push", "push"], [True, False], [False, False], ["left", "right"]) == "right"
    assert jammed_arm(["push"], [True], [False], ["right"]) is None  # it moved
    assert jammed_arm(["push"], [False], [True], ["right"]) is None  # another hypothesis was taken: no jam of this one
    assert jammed_arm(["push", "bring back"], [False, False], [False, False], ["right", "left"]) is None


def jammed_object():
    """An object right of the target point whose first push (right arm) moves it 3 cm towards +y, where it jams: the right
    arm's later pushes cannot move it; the left arm's push moves it 4 cm towards -y."""
    obj = an_object(-0.10)
    perception, push = ScriptedPerception([obj]), ScriptedPush(obj, ticks=3)
    push.throws = {ArmSide.RIGHT: 0.03, ArmSide.LEFT: 0.04}
    push.on_push = lambda k: push.throws.update({ArmSide.RIGHT: 0.0}) if k == 2 else None
    return obj, perception, push


@pytest.mark.parametrize("free", [True, False])
def test_a_push_that_moved_nothing_is_followed_by_the_other_arms_push_the_other_way(free):
    obj, perception, push = jammed_object()
    root, robot, recorder = build([obj], perception, push, Params(explore=ExploreParams(pushes=2, jam_other_arm=free)))
    lanes = trace(root, robot, ["Other arm frees a jam", "Arm on the object's side", "Push"])
    history = read(explore.HISTORY)
    if not free:  # the seed's arm pushes into the jam three times
        assert [s for s, _ in push.started] == [ArmSide.RIGHT] * 4 and [r.moved for r in history] == [True] + [False] * 3
        assert root.status == Status.FAILURE and "3 pushes in a row" in root.tip().feedback_message
        assert Status.SUCCESS not in lanes["Other arm frees a jam"]
        return
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    # right (moved it), right (jammed), left (moved it the other way)
    assert [s for s, _ in push.started] == [ArmSide.RIGHT, ArmSide.RIGHT, ArmSide.LEFT]
    assert [r.moved for r in history] == [True, False, True]
    assert "push 2 by the right arm moved nothing: the left arm pushes it the other way" in history[2].reason
    assert any("pushes it the other way" in r for r in read(explore.RECOVERIES))
    starts = [k for k, s in enumerate(lanes["Push"]) if s == Status.RUNNING and lanes["Push"][k - 1] != Status.RUNNING]
    for k in starts[:2]:  # no jam yet: the seed's arm
        assert lanes["Other arm frees a jam"][k] == Status.FAILURE and lanes["Arm on the object's side"][k] == Status.SUCCESS
    assert lanes["Other arm frees a jam"][starts[2]] == Status.SUCCESS  # the selector stops there: the seed's arm is not asked
    assert lanes["Arm on the object's side"][starts[2]] == Status.INVALID


def test_a_miss_of_a_hypothesis_never_moved_is_no_jam():
    obj, perception, push = jammed_object()
    push.throws[ArmSide.RIGHT] = 0.0  # the first push already moves nothing: perhaps no object, perhaps missed
    root, robot, recorder = build([obj], perception, push, Params(explore=ExploreParams(pushes=2)))
    lanes = trace(root, robot, ["Other arm frees a jam", "Push"])
    assert root.status == Status.FAILURE and "3 pushes in a row" in root.tip().feedback_message
    assert [s for s, _ in push.started] == [ArmSide.RIGHT] * 3 and Status.SUCCESS not in lanes["Other arm frees a jam"]


def test_a_jam_the_other_arm_cannot_reach_is_pushed_by_the_seeds_arm_as_before():
    obj, perception, push = jammed_object()
    push.reach = lambda side, xy: side is ArmSide.RIGHT
    root, robot, recorder = build([obj], perception, push, Params(explore=ExploreParams(pushes=2)))
    lanes = trace(root, robot, ["Other arm frees a jam", "Push"])
    assert root.status == Status.FAILURE and "3 pushes in a row" in root.tip().feedback_message
    assert [s for s, _ in push.started] == [ArmSide.RIGHT] * 4
    assert Status.SUCCESS not in lanes["Other arm frees a jam"] and Status.FAILURE in lanes["Other arm frees a jam"]
