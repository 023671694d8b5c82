"""Target choice and the push's path (:mod:`behaviours.explore_target`): the rules, and the ``explore`` tree ticked on them.

The tree runs against the scripted stand-ins of ``test_explore_tree`` (features on ray-cast patches, a
scripted push that moves them); statuses are asserted tick by tick, per node lane.
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from behaviours.explore_target import along_path, choose_target, direct_first, distance_to_path, motion_on_path, on_push_path
from behaviours.ports import ArmSide
from tests.behaviours.test_explore_tree import (
    QUICK_GAZE,
    ColouredPerception,
    ScriptedPerception,
    ScriptedPush,
    an_object,
    build,
    changes,
    first,
    lost_behind_a_new_face,
    read,
    trace,
    within,
)

CHOICE = ["Largest hypothesis in reach", "Skip out-of-reach hypotheses", "No hypothesis in reach", "Push"]


@pytest.mark.parametrize("direct, recoverable, keep_order, chosen", [
    ([True, True], [True, True], False, 0),      # the largest, pushed directly
    ([False, True], [True, True], False, 1),     # the largest needs a bring-back: the next, pushed directly
    ([False, False], [False, True], False, 1),   # nothing is pushed directly: the largest a bring-back reaches
    ([False, True], [True, True], True, 0),      # a focus names the first: brought back rather than replaced
    ([False, True], [False, True], True, 1),     # ... unless nothing brings it back
    ([False, False], [False, False], False, None),
])
def test_choose_target_prefers_a_directly_pushable_hypothesis_but_keeps_the_focus_order(direct, recoverable, keep_order, chosen):
    assert choose_target(direct, recoverable, keep_order) == chosen


def test_the_next_hypothesis_after_a_miss_is_one_pushed_directly_unless_a_focus_keeps_the_order():
    assert direct_first(["far", "near", "side"], [False, True, True], keep_order=False) == ["near", "side", "far"]
    assert direct_first(["far", "near", "side"], [False, True, True], keep_order=True) == ["far", "near", "side"]


def test_the_push_path_runs_from_where_the_object_stood_to_the_predicted_end():
    start, end = np.array([0.55, -0.02]), np.array([0.57, 0.09])
    assert distance_to_path(np.array([0.56, 0.03]), start, end) < 0.01  # on the way
    assert distance_to_path(np.array([0.57, 0.19]), start, end) == pytest.approx(0.10)  # 10 cm past the end
    assert distance_to_path(np.array([0.55, -0.12]), start, end) == pytest.approx(0.10)  # 10 cm behind the start
    near = np.array([[0.76, 0.31], [0.62, 0.12]])  # its nearest point decides: 5.4 cm from the end
    assert on_push_path(near, start, end, 0.15) and not on_push_path(near[:1], start, end, 0.15)
    assert on_push_path(near[:1], start, None, 0.15)  # no prediction: anywhere
    assert not on_push_path(np.zeros((0, 2)), start, end, 0.15)


def test_a_push_moves_the_object_forward_a_hypothesis_or_motion_behind_its_start_is_not_the_push_s():
    start, end = np.array([0.565, -0.105]), np.array([0.559, 0.036])  # test scene 43's third push: towards +y
    assert along_path(np.array([0.563, -0.002]), start, end) == pytest.approx(0.103, abs=0.002)  # where the box went
    beside = np.array([[0.71, -0.13], [0.71, -0.146], [0.72, -0.16]])  # a still cylinder 15 cm from the start, behind it
    assert along_path(np.median(beside, axis=0), start, end) == pytest.approx(-0.046, abs=0.003)
    assert on_push_path(beside, start, end, 0.15)  # near the path (its start) ...
    assert not on_push_path(beside, start, end, 0.15, back_m=0.03)  # ... but behind where the object stood
    assert on_push_path(np.array([[0.58, -0.01], [0.56, 0.0]]), start, end, 0.15, back_m=0.03)
    assert on_push_path(beside, start, None, 0.15, back_m=0.03)  # no prediction: anywhere
    assert along_path(np.array([0.7, 0.1]), start, start) == 0.0  # no direction
    # test scene 25's first push, from (0.583, -0.130) towards (0.56, 0.04): a motion to a neighbour 23 cm behind and beside
    start, end = np.array([0.583, -0.130]), np.array([0.56, 0.04])
    assert not motion_on_path(start, np.array([0.796, -0.225]), end, 0.15, 0.03)
    assert motion_on_path(start, np.array([0.602, 0.031]), end, 0.15, 0.03)  # where the can went
    assert motion_on_path(start, start + [0.0, -0.02], end, 0.15, 0.03)  # a jammed push: about where it stood
    assert not motion_on_path(start, start + [0.0, -0.05], end, 0.15, 0.03)  # 5 cm against the push
    assert not motion_on_path(start, np.array([0.78, -0.04]), end, 0.15, 0.03)  # ahead, but 20 cm off the path
    assert motion_on_path(start, np.array([0.9, -0.3]), None, 0.15, 0.03)


def test_a_largest_hypothesis_only_a_bring_back_reaches_is_skipped_for_one_pushed_directly():
    obj, can = an_object(-0.08, seed=1), an_object(0.22, n=40, seed=2)
    perception = ScriptedPerception([obj, can], order=[1, 0])  # the can, beyond the push skills, is the largest hypothesis
    push = ScriptedPush(obj, ticks=3)
    push.reach = within(0.15)
    push.bring_back = (ArmSide.LEFT, 0.08)  # a sweep might bring the can back: a guess, the object is in reach as it is
    root, robot, recorder = build([obj, can], perception, push)
    y0 = obj.patch.centre_base[1]
    lanes = trace(root, robot, CHOICE)
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    chosen = first(lanes["Skip out-of-reach hypotheses"], Status.SUCCESS)
    assert lanes["Largest hypothesis in reach"][chosen] == Status.FAILURE  # in the same tick
    assert "in reach only by a bring-back" in explore_node(root, "Largest hypothesis in reach").feedback_message
    assert Status.FAILURE not in lanes["No hypothesis in reach"] and first(lanes["Push"], Status.RUNNING) > chosen
    assert abs(push.started[0][1][1] - y0) < 0.03 and push.brought == []  # the object is pushed, the can never swept
    skipped = [r for r in read(explore.RECOVERIES) if "skipped" in r]
    assert len(skipped) == 1 and "only a bring-back would bring it into reach" in skipped[0]
    assert ("log_text", ("explore/target", skipped[0], "WARN")) in recorder.calls


def test_with_a_focus_point_the_hypothesis_there_is_brought_back_rather_than_replaced_by_one_in_reach():
    obj, can = an_object(-0.08, seed=1), an_object(0.22, n=40, seed=2)
    perception = ScriptedPerception([obj, can])
    push = ScriptedPush(can, ticks=3)
    push.reach = within(0.15)
    push.bring_back = (ArmSide.LEFT, 0.08)
    focus = tuple(float(v) for v in np.median(can.points(), axis=0)[:2])
    params = Params(explore=ExploreParams(pushes=2, focus_xy_m=focus), gaze=QUICK_GAZE)
    root, robot, recorder = build([obj, can], perception, push, params)
    lanes = trace(root, robot, [*CHOICE, "Bring object back"])
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    assert changes_of(lanes["Largest hypothesis in reach"])[:2] == [Status.INVALID, Status.SUCCESS]
    assert set(lanes["Skip out-of-reach hypotheses"]) == {Status.INVALID}
    assert first(lanes["Bring object back"], Status.RUNNING) < first(lanes["Push"], Status.RUNNING)  # brought back, then pushed
    assert [s for s, _ in push.brought] == [ArmSide.LEFT] and not any("skipped" in r for r in read(explore.RECOVERIES))


def test_a_push_that_took_the_object_off_its_predicted_path_is_not_followed_by_colour_there():
    # the second push throws the object 30 cm away from the robot (x), not sideways along the push as predicted
    obj, neighbour, perception, push, root, robot, recorder = lost_behind_a_new_face((30, 30, 200), out_of_view=False)
    thrown = []

    def off_path(k: int) -> None:
        if k == 2:
            obj.move(-0.16 if push.started[-1][0] is ArmSide.RIGHT else 0.16)  # undo the scripted throw along y
            obj.patch.centre_base = obj.patch.centre_base + np.array([0.3, 0.0, 0.0])
            obj.descriptors = np.random.default_rng(11).uniform(0, 60, obj.descriptors.shape).astype(np.float32)
            thrown.append(len(perception.objects))

    push.on_push = off_path
    lanes = trace(root, robot, ["Verify and accumulate", "Found where the push took it", "Find it by colour where something moved"])
    assert thrown, "the second push never ran"
    # the verification of the second push: no motion, its old place empty, but the only moved hypothesis lies 30 cm off the
    # push's path: no follow (the verification goes on, "pushing again"; the gaze and the search look for it after)
    assert Status.FAILURE not in lanes["Verify and accumulate"] and set(lanes["Found where the push took it"]) == {Status.INVALID}
    assert not any("out of its features' sight" in r for r in read(explore.RECOVERIES) or [])
    assert any("push 2 moved nothing" in r for r in read(explore.RECOVERIES))
    assert [r.moved for r in read(explore.HISTORY)][:2] == [True, False]


def explore_node(root, name: str):
    return next(n for n in root.iterate() if n.name == name)


def changes_of(lane: list[Status]) -> list[Status]:
    return [s for i, s in enumerate(lane) if i == 0 or s != lane[i - 1]]


def test_after_a_missed_push_the_next_hypothesis_is_one_in_reach_before_one_only_a_bring_back_reaches():
    # the poster (largest, in reach) does not move; of the two left, the far can (larger) only a sweep would reach
    obj, poster, can = an_object(-0.08, seed=1), an_object(0.1, n=50, seed=2), an_object(0.3, n=40, seed=3)
    perception = ScriptedPerception([obj, poster, can], order=[1, 2, 0])
    push = ScriptedPush(obj, ticks=2)
    push.throws = {ArmSide.RIGHT: 0.16, ArmSide.LEFT: 0.05}  # the left arm's push of the poster nudges the object to y -0.13
    push.reach = within(0.2)
    push.bring_back = (ArmSide.LEFT, 0.08)
    root, robot, _ = build([obj, poster, can], perception, push, Params(explore=ExploreParams(pushes=2), gaze=QUICK_GAZE))
    lanes = trace(root, robot, ["Verify and accumulate", "Bring object back", "Push"])
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    history = read(explore.HISTORY)
    assert [r.moved for r in history] == [False, True, True] and push.brought == []  # the object next, never the can
    assert abs(push.started[1][1][1] + 0.13) < 0.03  # the second push is the object's, where the first left it
    assert set(lanes["Bring object back"]) == {Status.INVALID}
    assert any("moved nothing: next hypothesis (30 features)" in r for r in read(explore.RECOVERIES))


def a_look_alike_behind(forward: bool):
    """Test scene 25 scripted: the first push throws the object 16 cm towards +y showing a face never seen (new
    descriptors), and a look-alike neighbour (the object's old features and colour) comes into view 15 cm behind where it
    stood, against the push: its features agree on a motion no push makes. Returns the object, the twin, the push, the
    tree and its ports."""
    obj = an_object(-0.08, seed=1)
    twin = an_object(-0.23, seed=1)  # the same geometry and descriptors as the object before the push
    perception = ColouredPerception([obj, twin], [(200, 30, 30), (200, 30, 30)])
    perception.visible[1] = False
    push = ScriptedPush(obj)

    def new_face(k: int) -> None:
        if k == 1:
            obj.descriptors = np.random.default_rng(11).uniform(0, 60, obj.descriptors.shape).astype(np.float32)
            perception.visible[1] = True
            robot.stereo.patches.append(twin.patch)

    push.on_push = new_face
    params = Params(explore=ExploreParams(pushes=3, forward_pushes=forward), gaze=QUICK_GAZE)
    root, robot, recorder = build([obj], perception, push, params)
    return obj, twin, push, root, robot, recorder


@pytest.mark.parametrize("forward", [True, False])
def test_a_motion_to_a_look_alike_behind_the_push_s_start_is_passed_over_and_the_object_followed_where_it_went(forward):
    obj, twin, push, root, robot, recorder = a_look_alike_behind(forward)
    follow = "Found where the push took it"
    lanes = trace(root, robot, ["Verify and accumulate", follow, "Push"])
    history = read(explore.HISTORY)
    if not forward:  # as before: the model follows the twin, which no push moves, and the next pushes go to it
        assert history[0].moved and history[0].measured_end[1] == pytest.approx(-0.23, abs=0.03)
        assert abs(push.started[1][1][1] - twin.patch.centre_base[1]) < 0.03
        assert root.status == Status.FAILURE and not any(r.moved for r in history[1:])  # pushes at the twin move nothing
        return
    assert root.status == Status.SUCCESS, root.tip().feedback_message
    # the first push verified nothing (the twin's motion passed over); in that very tick the model followed the object
    verify = lanes["Verify and accumulate"]
    failed = first(verify, Status.FAILURE)
    assert lanes[follow][failed] == Status.SUCCESS and changes(lanes[follow])[:2] == [Status.INVALID, Status.SUCCESS]
    assert verify.count(Status.FAILURE) == 1
    assert [r.moved for r in history] == [False, True, True, True]
    assert any(c[0] == "log_text" and c[1][0] == "explore/verify" and "motions that no push makes" in c[1][1]
               for c in recorder.calls)
    line = next(r for r in read(explore.RECOVERIES) if r.startswith("push 1 took the object out of its features' sight"))
    assert "1 moved off the push's path" in line  # the twin, behind the start
    # every later push went to the object where it was thrown, never to the twin
    assert abs(push.started[1][1][1] - (-0.08 + 0.16)) < 0.03
    assert all(abs(xy[1] - twin.patch.centre_base[1]) > 0.1 for _, xy in push.started)
    model = read(explore.MODEL)
    assert np.median([f.position[1] for f in model.confirmed]) == pytest.approx(obj.patch.centre_base[1], abs=0.02)
