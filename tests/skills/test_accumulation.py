"""Feature verification and accumulation over pushes, on a synthetic rigid object and a static background."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills.learning.accumulation import AccumulationParams, FeatureSet, FeatureState, ObjectModel, match_features
from skills.vision.rigid_motion import RigidMotionParams

CENTRE = np.array([0.6, 0.0, 0.8])


class Scene:
    """An object's features (moving rigidly) and background features (static), each with a SIFT-like descriptor."""

    def __init__(self, seed: int = 0, n_object: int = 30, n_background: int = 20) -> None:
        self.rng = np.random.default_rng(seed)
        self.object_points = CENTRE + self.rng.uniform(-0.04, 0.04, (n_object, 3))
        self.background = CENTRE + [0.0, 0.3, 0.0] + self.rng.uniform(-0.1, 0.1, (n_background, 3))
        self.object_desc = self.descriptors(n_object)
        self.background_desc = self.descriptors(n_background)

    def descriptors(self, n: int) -> np.ndarray:
        d = self.rng.uniform(0, 1, (n, 128)) ** 4 * 255  # sparse-ish, SIFT-like magnitudes
        return (d / np.linalg.norm(d, axis=1, keepdims=True) * 512).astype(np.float32)

    def push(self, angle: float = 0.3, shift=(0.04, -0.02, 0.0)) -> None:
        rotation = Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()
        centre = self.object_points.mean(axis=0)
        self.object_points = (self.object_points - centre) @ rotation.T + centre + np.asarray(shift)

    def frame(self, visible_object=None, extra: FeatureSet | None = None) -> FeatureSet:
        idx = np.arange(len(self.object_points)) if visible_object is None else np.asarray(visible_object)
        points = np.vstack([self.object_points[idx], self.background])
        desc = np.vstack([self.object_desc[idx], self.background_desc])
        if extra is not None:
            points, desc = np.vstack([points, extra.points_base]), np.vstack([desc, extra.descriptors])
        points = points + self.rng.normal(0, 0.001, points.shape)
        return FeatureSet(points, points[:, :2] * 100, desc)


def hypothesis(scene: Scene, n_object: int = 20, n_background: int = 5) -> FeatureSet:
    points = np.vstack([scene.object_points[:n_object], scene.background[:n_background]])
    desc = np.vstack([scene.object_desc[:n_object], scene.background_desc[:n_background]])
    return FeatureSet(points, points[:, :2] * 100, desc)


def model_for(scene: Scene, **accumulation) -> ObjectModel:
    return ObjectModel.from_hypothesis(hypothesis(scene), AccumulationParams(**accumulation), RigidMotionParams())


def test_first_push_confirms_the_object_features_and_drops_the_background():
    scene = Scene()
    model = model_for(scene)
    before = scene.frame()
    scene.push()
    outcome = model.update(before, scene.frame(), np.random.default_rng(0))
    assert outcome.moved and outcome.confirmed == 20 and outcome.dropped_candidates == 5
    assert len(model.confirmed) == 20
    np.testing.assert_allclose([f.position for f in model.confirmed], scene.object_points[:20], atol=0.005)


def test_a_push_that_does_not_move_the_object_changes_nothing():
    scene = Scene()
    model = model_for(scene)
    before = scene.frame()
    outcome = model.update(before, scene.frame(), np.random.default_rng(0))
    assert not outcome.moved
    assert [f.state for f in model.features] == [FeatureState.CANDIDATE] * 25
    assert model.pushes == 0


def test_points_that_moved_with_the_object_become_candidates_and_are_confirmed_after_the_next_push():
    scene = Scene(n_object=40)
    model = model_for(scene)
    before = scene.frame()
    scene.push()
    outcome = model.update(before, scene.frame(), np.random.default_rng(0))
    # The 20 object points outside the hypothesis moved in unison: candidates now, not confirmed yet.
    assert outcome.candidates_added >= 20
    candidates = model.of_state(FeatureState.CANDIDATE)
    assert len(candidates) == outcome.candidates_added
    assert all(f.state is not FeatureState.CONFIRMED for f in candidates)
    before = scene.frame()
    scene.push(angle=-0.2, shift=(-0.03, 0.03, 0.0))
    second = model.update(before, scene.frame(), np.random.default_rng(1))
    assert second.moved and second.confirmed >= 20
    assert len(model.confirmed) >= 40


def test_strikes_exclude_from_motion_estimation_then_discard():
    scene = Scene()
    model = model_for(scene)
    rng = np.random.default_rng(0)
    before = scene.frame()
    scene.push()
    model.update(before, scene.frame(), rng)
    liar = next(f for f in model.confirmed if f.id == 0)  # feature 0 will be seen where the object is not
    states = []
    for k in range(4):
        before = scene.frame()
        scene.push(angle=0.15 * (-1) ** k, shift=(0.03 * (-1) ** k, 0.02, 0.0))
        after = scene.frame()
        after.points_base[0] += [0.0, 0.0, 0.08]  # feature 0's match lands 8 cm off the object's motion
        uv = liar.uv.copy()
        outcome = model.update(before, after, rng)
        assert outcome.moved
        if liar in model.features:  # seen, but not where the motion puts it: visible, not observed, its uv the old one
            assert liar.visible and not liar.observed and np.array_equal(liar.uv, uv)
        states.append(liar.state if liar in model.features else "discarded")
    assert states == [FeatureState.CONFIRMED, FeatureState.EXCLUDED, FeatureState.EXCLUDED, "discarded"]


def test_a_feature_that_looks_different_enough_gets_a_second_descriptor():
    scene = Scene()
    model = model_for(scene, new_descriptor_distance=50.0)
    rng = np.random.default_rng(0)
    before = scene.frame()
    scene.push()
    after = scene.frame()
    after.descriptors[3] = after.descriptors[3] + np.float32(12.0) * (np.arange(128) % 2)  # a viewpoint change
    outcome = model.update(before, after, rng)
    assert outcome.descriptors_added >= 1
    assert len(next(f for f in model.features if f.id == 3).descriptors) == 2


def test_match_features_is_mutual_and_ratio_tested():
    scene = Scene()
    lists = [d[None] for d in scene.object_desc[:5]]
    target = np.vstack([scene.object_desc[[2, 0, 4]], scene.background_desc[:3]])
    assert match_features(lists, target, AccumulationParams()).tolist() == [1, -1, 0, -1, 2]


def test_bad_feature_sets_are_rejected():
    with pytest.raises(ValueError, match=r"descriptors \(n, 128\)"):
        FeatureSet(np.zeros((3, 3)), np.zeros((3, 2)), np.zeros((3, 64), np.float32))


def _textured(seed: int = 3, size: int = 240) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    image = np.full((size, size), 128, np.uint8)
    for _ in range(160):
        centre = (int(rng.integers(size)), int(rng.integers(size)))
        axes = (int(rng.integers(3, 14)), int(rng.integers(3, 14)))
        cv2.ellipse(image, centre, axes, float(rng.uniform(0, 180)), 0, 360, int(rng.integers(256)), -1, cv2.LINE_AA)
    return image


def test_a_turn_of_the_object_is_matched_by_describing_the_after_frame_at_other_keypoint_angles():
    import cv2

    from skills.learning.accumulation import describe_rotated
    from skills.vision.stereo import StereoMatchParams, harris_points, sift_descriptors

    stereo = StereoMatchParams()
    image = _textured()
    centre = np.array([120.0, 120.0])
    uv = harris_points(image, stereo.model_copy(update={"max_corners": 80}))
    uv = uv[np.linalg.norm(uv - centre, axis=1) < 70]
    uv, before_desc = sift_descriptors(image, uv, stereo.sift_size_px)
    turn = 35.0  # degrees, counter-clockwise in the image
    warp = cv2.getRotationMatrix2D((float(centre[0]), float(centre[1])), turn, 1.0)
    turned = cv2.warpAffine(image, warp, image.shape[::-1], flags=cv2.INTER_LINEAR, borderValue=128)
    uv_after = uv @ warp[:, :2].T + warp[:, 2]
    uv_after, after_desc = sift_descriptors(turned, uv_after, stereo.sift_size_px)

    def points(p):  # the image plane as a table top 0.5 mm per pixel
        return np.column_stack([p * 0.0005, np.full(len(p), 0.8)])

    before = FeatureSet(points(uv), uv, before_desc)
    after = FeatureSet(points(uv_after), uv_after, after_desc)
    params = AccumulationParams()
    upright = match_features([d[None] for d in before_desc], after_desc, params)
    assert (upright >= 0).sum() < 0.25 * len(uv)  # upright SIFT loses most of a 35 degree turn
    model = ObjectModel.from_hypothesis(before, params, RigidMotionParams())
    rotated = describe_rotated(turned, uv_after, after_desc, params.rotation_search_deg, stereo.sift_size_px)
    outcome = model.update(before, after, np.random.default_rng(0), rotated)
    assert outcome.moved and abs(outcome.angle_deg) in (30.0, 40.0)  # the grid angles nearest the turn
    assert outcome.confirmed >= 0.6 * len(uv)


def test_a_texture_repeated_on_the_object_is_matched_without_the_ratio_test():
    scene = Scene()
    model = model_for(scene)
    before = scene.frame()
    scene.push()
    after = scene.frame()
    # every object feature appears a second time 5 cm away (the same texture on another face): no match passes the ratio test
    twins = FeatureSet(after.points_base[:30] + [0.0, 0.0, 0.05], after.uv[:30], after.descriptors[:30])
    after = FeatureSet(np.vstack([after.points_base, twins.points_base]), np.vstack([after.uv, twins.uv]),
                       np.vstack([after.descriptors, twins.descriptors]))
    assert (match_features([np.stack(f.descriptors) for f in model.features], after.descriptors, model.accumulation)[:20] < 0).all()
    outcome = model.update(before, after, np.random.default_rng(0))
    assert outcome.moved and outcome.confirmed == 20


def test_a_motion_the_caller_finds_implausible_is_passed_over_and_the_model_left_unchanged():
    # the push moved the object 4 cm along +x; a caller that knows the push went along -y rejects that motion
    scene = Scene()
    model = model_for(scene)
    before = scene.frame()
    scene.push()
    after = scene.frame()
    seen = []

    def plausible(motion) -> bool:
        seen.append(motion.translation.copy())
        return False

    outcome = model.update(before, after, np.random.default_rng(0), plausible=plausible)
    assert not outcome.moved and outcome.implausible >= 1 and seen
    assert [f.state for f in model.features] == [FeatureState.CANDIDATE] * 25 and model.pushes == 0
    # the same push with a caller that accepts it: verified as without one, nothing passed over
    scene = Scene()
    model = model_for(scene)
    before = scene.frame()
    scene.push()
    outcome = model.update(before, scene.frame(), np.random.default_rng(0), plausible=lambda motion: True)
    assert outcome.moved and outcome.confirmed == 20 and outcome.implausible == 0
