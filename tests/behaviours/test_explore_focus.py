"""The object at a focus point on its near side, and the search's loose chains of points.

Rules of :mod:`behaviours.explore_focus` on hand-made points, then the explore tree (the real factory)
ticked tick by tick against the scripted stand-ins of ``test_explore_tree``.
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_focus import near_side_at_focus, search_candidates
from behaviours.explore_params import ExploreParams
from behaviours.perception import in_front_of
from skills.vision.surfaces import HypothesisParams, loose_chains
from tests.behaviours.test_explore_tree import (QUICK_GAZE, TABLE, ScriptedObject, ScriptedPerception, ScriptedPush, an_object,
                                                build, changes, first, read, trace)
from tests.fakes import TexturedPatch

CAMERA = np.array([0.15, 0.0, 1.35])  # ScriptedPerception's viewpoint
TABLE_Z = TABLE.centre_base[2]
Y0 = -0.08
FOCUS = np.array([0.69, Y0])  # a box's centre: its top shows 4 points, its near face (x 0.58) the rest


def box_points(face_dy=(-0.03, 0.0, 0.03), face_z=(0.78, 0.80, 0.82, 0.84)) -> tuple[np.ndarray, np.ndarray]:
    """A large box at FOCUS seen from CAMERA: 4 sparse top points (7 cm apart, at z 0.86) and its near face's points."""
    top = np.array([[0.655 + dx, Y0 + dy, 0.86] for dx in (0.0, 0.07) for dy in (-0.035, 0.035)])
    face = np.array([[0.58, Y0 + dy, z] for dy in face_dy for z in face_z])
    return top, face


def test_the_near_side_rule_takes_the_points_at_the_focus_and_those_in_front_of_it_no_higher():
    top, face = box_points()
    ray = CAMERA + 0.78 * (np.array([*FOCUS, TABLE_Z]) - CAMERA)  # 12 cm short of the focus on the line of sight, z 0.86
    tall = np.array([[ray[0], ray[1], z] for z in (0.88, 0.90, 0.92)])  # a taller object's points in front: above the top
    far = np.array([[0.45, 0.25, 0.8]])  # elsewhere on the table
    points = np.vstack((top, face, tall, far))
    assert len(in_front_of(face, CAMERA, np.array([*FOCUS, TABLE_Z]), 0.08)) == len(face)  # the face stands in front
    assert len(in_front_of(tall, CAMERA, np.array([*FOCUS, TABLE_Z]), 0.08)) == len(tall)  # so does the tall one
    side = near_side_at_focus(points, CAMERA, FOCUS, TABLE_Z, ExploreParams())
    assert list(side) == list(range(len(top) + len(face)))  # the box: top and face, not the taller one, not the far point
    # with fewer points at the focus than focus_near_side_min_points, what stands in front hides it: no object
    assert len(near_side_at_focus(points[2:], CAMERA, FOCUS, TABLE_Z, ExploreParams(focus_near_side_min_points=3))) == 0
    assert len(near_side_at_focus(points, CAMERA, FOCUS, TABLE_Z, ExploreParams(focus_near_side=False))) == 0
    # a rise allowance as high as the tall object's top takes it too
    assert len(near_side_at_focus(points, CAMERA, FOCUS, TABLE_Z, ExploreParams(focus_near_side_rise_m=0.2))) == len(side) + 3


def test_loose_chains_are_the_points_no_hypothesis_took_that_chain_into_min_points():
    rng = np.random.default_rng(3)
    surface = rng.uniform(-0.05, 0.05, (20, 3))
    faces = np.column_stack((np.arange(12) * 0.02 + 0.3, np.zeros(12), np.zeros(12)))  # 2 cm apart: one chain
    scattered = np.column_stack((np.arange(6) * 0.1 - 0.6, np.ones(6), np.zeros(6)))  # 10 cm apart: no chain
    points = np.vstack((surface, faces, scattered))
    hypotheses = [np.arange(20)]
    chains = loose_chains(points, hypotheses, HypothesisParams(min_points=10, link_m=0.03))
    assert [list(c) for c in chains] == [list(range(20, 32))]
    candidates, loose = search_candidates(points, hypotheses, ExploreParams(min_features=10), HypothesisParams(link_m=0.03))
    assert loose == 1 and [len(c) for c in candidates] == [20, 12]
    candidates, loose = search_candidates(points, hypotheses, ExploreParams(search_loose_chains=False), HypothesisParams())
    assert loose == 0 and [len(c) for c in candidates] == [20]


class NearSideBox(ScriptedObject):
    """A large box at FOCUS: the points of :func:`box_points` (relative to its patch), random descriptors."""

    def __init__(self, rng: np.random.Generator) -> None:
        top, face = box_points()
        patch = TexturedPatch(np.array([0.6, Y0, 0.8]), seed=4)
        super().__init__(patch, len(top) + len(face), rng)
        self.local = np.vstack((top, face)) - patch.centre_base


class SurfacesMissIt(ScriptedPerception):
    """The scene's surfaces and the pool's find only the poster (object 1); the box's points are on no surface."""

    def hypotheses(self, scene):
        whole = super().hypotheses(scene)
        return [h for h in whole if len(h) == len(self.objects[1].local)] if len(scene.features) == self.total() else []

    def total(self) -> int:
        return sum(len(o.local) for k, o in enumerate(self.objects) if self.visible[k])


def test_a_box_named_by_a_focus_at_its_centre_is_taken_from_its_near_side_and_pushed():
    box, poster = NearSideBox(np.random.default_rng(5)), an_object(0.2, n=40, seed=2)
    perception, push = SurfacesMissIt([box, poster], order=[1]), ScriptedPush(box)
    params = Params(explore=ExploreParams(pushes=1, focus_xy_m=tuple(FOCUS)))
    root, robot, _ = build([box, poster], perception, push, params)
    lanes = trace(root, robot, ["Detect hypotheses", "Hypotheses at the focus", "Push"])
    detect, at_focus = lanes["Detect hypotheses"], lanes["Hypotheses at the focus"]
    assert changes(detect) == [Status.INVALID, Status.RUNNING, Status.FAILURE]
    assert first(at_focus, Status.SUCCESS) == first(detect, Status.FAILURE)  # the recovery's one tick
    assert Status.FAILURE not in at_focus
    assert first(lanes["Push"], Status.SUCCESS) > first(at_focus, Status.SUCCESS)
    assert root.status == Status.SUCCESS
    recoveries = read(explore.RECOVERIES)
    assert any("the 16 points there and on its near side taken as the object (only 1 linked at it)" in r for r in recoveries)  # top points 7 cm apart
    model = read(explore.MODEL)
    assert model.pushes == 1 and read(explore.HISTORY)[0].moved
    confirmed = np.array([f.position for f in model.confirmed])
    assert len(confirmed) >= 10 and np.all(np.abs(confirmed[:, 1] - box.patch.centre_base[1]) < 0.12)  # the box's, not the poster's


def test_without_the_near_side_rule_the_same_box_fails_at_the_focus_saying_what_was_seen():
    box, poster = NearSideBox(np.random.default_rng(5)), an_object(0.2, n=40, seed=2)
    perception, push = SurfacesMissIt([box, poster], order=[1]), ScriptedPush(box)
    params = Params(explore=ExploreParams(pushes=1, focus_xy_m=tuple(FOCUS), focus_near_side=False))
    root, robot, _ = build([box, poster], perception, push, params)
    lanes = trace(root, robot, ["Hypotheses at the focus"])
    assert root.status == Status.FAILURE and changes(lanes["Hypotheses at the focus"])[-1] == Status.FAILURE
    assert "1 points linked there, fewer than 10, and 0 there and on its near side" in root.tip().feedback_message
    assert push.started == []


class NoSurfaceAfterTheSecondPush(ScriptedPerception):
    """The object is a hypothesis until its second push; from then on no surface holds its points (a box's faces after
    a large push), though they still hang together (3 cm apart at most)."""

    def __init__(self, objects, push: ScriptedPush) -> None:
        super().__init__(objects)
        self.push = push

    def hypotheses(self, scene):
        return super().hypotheses(scene) if len(self.push.started) < 2 else []


@pytest.mark.parametrize("loose, status", [(True, Status.SUCCESS), (False, Status.FAILURE)])
def test_a_lost_object_on_no_surface_is_re_identified_among_the_loose_chains_of_points(loose, status):
    obj = an_object(-0.08, n=30, seed=1)
    obj.local = np.array([(0.0, y, z) for y in np.linspace(-0.04, 0.04, 6) for z in np.linspace(-0.03, 0.03, 5)])  # 1.5 cm apart
    push = ScriptedPush(obj)
    perception = NoSurfaceAfterTheSecondPush([obj], push)

    def take_away(k: int) -> None:
        if k == 2:  # the object leaves the view during the second push ...
            robot.stereo.patches.remove(obj.patch)
            perception.visible[0] = False

    def bring_elsewhere() -> None:  # ... and is seen again elsewhere once the head looks left, on no surface
        if not perception.visible[0] and len(push.started) == 2 and robot.head.position[0] > 0.2:
            obj.place(0.15)
            robot.stereo.patches.append(obj.patch)
            perception.visible[0] = True

    push.on_push, perception.on_capture = take_away, bring_elsewhere
    params = Params(explore=ExploreParams(pushes=3, search_loose_chains=loose), gaze=QUICK_GAZE.model_copy(update={"lost_ticks": 2}))
    root, robot, _ = build([obj], perception, push, params)
    centre, left = "Re-identify object from table centre", "Re-identify object from the table's left part"
    lanes = trace(root, robot, ["Relocate object", centre, left, "Object gone"])
    assert root.status == status
    assert first(lanes["Relocate object"], Status.FAILURE) <= first(lanes[centre], Status.FAILURE)
    if loose:  # found among the loose chains seen from the left, pushed on to the end
        assert first(lanes[centre], Status.FAILURE) < first(lanes[left], Status.SUCCESS)
        assert Status.FAILURE not in lanes["Object gone"] and Status.FAILURE not in lanes[left]
        assert any(r.startswith("search: object re-identified") for r in read(explore.RECOVERIES))
        assert read(explore.MODEL).pushes == 3 and abs(push.started[-1][1][1] - 0.15) < 0.2
    else:  # seen from the left too, but on no surface: not a candidate
        assert Status.SUCCESS not in lanes[left] and root.tip().name == "Object gone"
        assert "not seen in any of 4 views" in root.tip().feedback_message


class WholeScenesOnly(ScriptedPerception):
    """Hypotheses of whole scenes only: the points near the focus alone give none."""

    def hypotheses(self, scene):
        total = sum(len(o.local) for k, o in enumerate(self.objects) if self.visible[k])
        return super().hypotheses(scene) if len(scene.features) == total else []


def hidden_scene(uncover: bool):
    """A target at the focus point (0.62, 0.2) and, on the line of sight 30 % short of it, a hypothesis that hides it."""
    focus = np.array([0.62, 0.2, TABLE_Z])
    target = an_object(0.2, n=30, seed=3)
    target.patch.centre_base = np.array([0.62, 0.2, 0.8])
    front = an_object(0.0, n=30, seed=4)
    front.patch.centre_base = CAMERA + 0.7 * (focus - CAMERA)
    perception = WholeScenesOnly([front, target], order=[0, 1])
    perception.visible[1] = False  # hidden until the front one is pushed aside
    push = ScriptedPush(front, ticks=3)  # a push polled over 3 ticks

    def uncovered(k: int) -> None:
        if k == 1:  # the front one goes aside: the target shows
            perception.visible[1] = True
        else:  # from then on the pushes are the target's
            push.pushed = target

    push.on_push = uncovered
    params = Params(explore=ExploreParams(pushes=2, focus_xy_m=(0.62, 0.2), focus_uncover=uncover))
    return front, target, perception, push, params


def test_a_focus_hidden_behind_a_hypothesis_is_uncovered_by_pushing_that_aside_then_the_object_there_is_learned():
    front, target, perception, push, params = hidden_scene(uncover=True)
    root, robot, recorder = build([front, target], perception, push, params)
    names = ["Hypotheses at the focus", "Push aside what hides the focus", "Detect hypotheses after uncovering", "Push"]
    lanes = trace(root, robot, names)
    aside, again = lanes["Push aside what hides the focus"], lanes["Detect hypotheses after uncovering"]
    assert first(lanes["Hypotheses at the focus"], Status.FAILURE) == first(aside, Status.RUNNING)  # the recovery's turn
    assert changes(aside)[-2:] == [Status.RUNNING, Status.SUCCESS]
    assert first(aside, Status.SUCCESS) <= first(again, Status.SUCCESS) < first(lanes["Push"], Status.SUCCESS)  # same tick: the head is there
    assert root.status == Status.SUCCESS
    assert len(push.started) == 3  # one push aside, then the two of the target
    assert np.linalg.norm(push.started[0][1] - front.points()[:, :2].mean(axis=0)) < 0.25  # the first went to the front one
    model = read(explore.MODEL)
    assert model.pushes == 2
    assert np.median([f.position[1] for f in model.confirmed]) - target.patch.centre_base[1] == pytest.approx(0.0, abs=0.03)
    note = [r for r in read(explore.RECOVERIES) if "is hidden behind a hypothesis" in r]
    assert len(note) == 1 and "pushing it aside with the" in note[0]  # kept by the detection after uncovering
    assert any(c[0] == "log_text" and c[1][0] == "explore/target" and "pushing it aside" in c[1][1] for c in recorder.calls)


def test_with_uncovering_off_a_hidden_focus_fails_saying_what_was_seen_and_why_nothing_was_pushed():
    front, target, perception, push, params = hidden_scene(uncover=False)
    root, robot, _ = build([front, target], perception, push, params)
    trace(root, robot, ["Push aside what hides the focus"])
    assert root.status == Status.FAILURE and root.tip().name == "Push aside what hides the focus"
    assert "no hypothesis" in root.tip().feedback_message and "in front of it" in root.tip().feedback_message
    assert root.tip().feedback_message.endswith("uncovering the focus is off (explore.focus_uncover)")
    assert push.started == []
