"""Issue 18: the push query of an object outlined by region edge points is its footprint's centre (ExploreParams.outline_footprint).

Through the real ``explore`` tree with the rendered uniform box of tests/behaviours/test_untextured_tree.py (its scenes
carrying their region labels, tests/behaviours/test_outline_centre.py): the first push is queried at the footprint
centre of the hypothesis' edge points, the second at that of the learned model's features; with the flag off at the
point PushParams.surface_to_centre_m behind the points' median, as before.
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from app.params import Params
from behaviours import explore
from behaviours.explore_params import ExploreParams
from behaviours.push import PushParams
from tests.behaviours.test_explore_tree import ScriptedPush, first, read
from tests.behaviours.test_outline_centre import LabelledPerception, push_uniform_box
from tests.behaviours.test_untextured_tree import UniformBox


class RecordingPush(ScriptedPush):
    """The scripted push, noting where the box's true centre stood at each start."""

    def __init__(self, box: UniformBox, throw_m: float) -> None:
        super().__init__(box, throw_m=throw_m)
        self.truth: list[np.ndarray] = []

    def start(self, side, object_xy, height_m=None):
        self.truth.append(self.pushed.centre_base[:2].copy())
        super().start(side, object_xy, height_m)


def push_twice(outline_footprint: bool):
    return push_uniform_box(2, RecordingPush, outline_footprint=outline_footprint)


@pytest.mark.parametrize("outline_footprint", [True, False])
def test_a_uniform_box_is_pushed_at_its_footprint_centre_only_with_the_flag_on(outline_footprint):
    root, lanes, push, perception = push_twice(outline_footprint)
    assert root.status == Status.SUCCESS  # hypothesis, two pushes, two verifications: tick by tick as without the flag
    assert Status.FAILURE not in lanes["Find hypotheses"]
    assert first(lanes["Find hypotheses"], Status.SUCCESS) < first(lanes["Push"], Status.SUCCESS)
    assert lanes["Verify and accumulate"].count(Status.SUCCESS) == 2
    assert [r.moved for r in read(explore.HISTORY)] == [True, True]
    assert root.session.model_outlined is outline_footprint
    assert (root.session.footprint is not None) is outline_footprint
    errors = [float(np.linalg.norm(np.asarray(q) - t)) for (_, q), t in zip(push.started, push.truth)]
    assert len(errors) == 2
    if outline_footprint:  # the hypothesis' footprint (push 1), then the model's (push 2): at the box's centre
        assert max(errors) < 0.01
    else:  # 3 cm behind the outline's median along the line of sight: centimetres off
        assert min(errors) > 0.01


def test_the_footprint_centre_of_a_hypothesis_and_its_fallbacks():
    box = UniformBox(-0.06)
    perception = LabelledPerception(box)
    scene = perception.capture()
    every = np.arange(len(scene.features))
    push = PushParams()
    on = explore.hypothesis_centre_xy(scene, every, push, footprint=Params().footprint, footprint_min_share=0.8)
    off = explore.hypothesis_centre_xy(scene, every, push)
    assert np.linalg.norm(on - box.centre_base[:2]) < 0.01 < np.linalg.norm(off - box.centre_base[:2])
    # point features only (labels unknown): not outlined, the shift as before
    bare = explore.Scene(scene.features, scene.image, scene.camera_position)
    assert np.allclose(explore.hypothesis_centre_xy(bare, every, push, footprint=Params().footprint, footprint_min_share=0.8), off)
    assert not explore.outlined(bare, every, 0.8) and explore.outlined(scene, every, 0.8)


@pytest.mark.parametrize("height", [0.10, 0.15, 0.18, 0.22])
def test_a_uniform_cylinders_height_from_its_outline_picks_the_push_as_its_true_height(height):
    """Issue 13 point 2 with outline points: the top rim's points give the top, so the tall push's choice is right."""
    from skills.vision.footprint import outline_footprint as fit
    from tests.skills.test_footprint import TABLE_Z, cylinder_outline
    from behaviours.push import uses_tall_push

    rng = np.random.default_rng(int(height * 100))
    points = cylinder_outline([0.6, -0.1], 0.035, height, rng, strays=0)
    measured = explore.feature_height(points, TABLE_Z, ExploreParams().height_percentile)
    assert measured == pytest.approx(height, abs=0.006)
    assert uses_tall_push(measured, PushParams()) is uses_tall_push(height, PushParams())
    assert fit(points) is not None


def test_region_outline_joins_the_regions_points_near_the_hypothesis_and_the_offset_turns_with_the_sight():
    from skills.learning.accumulation import FeatureSet

    points = np.array([[0.60, 0.00, 0.8], [0.60, 0.01, 0.8], [0.60, 0.08, 0.8],  # the hypothesis (0, 1); its other edge (2)
                       [0.60, 0.30, 0.8], [0.62, 0.04, 0.8], [0.58, 0.04, 0.8]])  # its region far (3); another region (4); a point feature (5)
    labels = np.array([3, 3, 3, 3, 5, -1])
    scene = explore.Scene(FeatureSet(points, np.zeros((6, 2)), np.zeros((6, 128), np.float32)), region_labels=labels)
    assert list(explore.region_outline(scene, np.array([0, 1]), 0.09)) == [0, 1, 2]
    assert list(explore.region_outline(scene, np.array([5]), 0.09)) == [5]  # no edge point: the hypothesis alone
    camera = np.zeros(2)
    assert np.allclose(explore.offset_from_sight([0.6, 0.0], camera, [0.03, 0.01]), [0.63, 0.01])
    assert np.allclose(explore.offset_from_sight([0.0, 0.6], camera, [0.03, 0.01]), [-0.01, 0.63])  # turned with the sight
