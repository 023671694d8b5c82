"""Issue 18: re-identifying an object without texture by colour, place and size; its motion from the centroids."""

from __future__ import annotations

import numpy as np
import pytest

from skills.learning.accumulation import AccumulationParams, FeatureSet, FeatureState, ObjectModel
from skills.vision.reidentify import RegionMatch, RegionReidentifyParams, centroid_motion, centroid_slide, refine_motion, reidentify_by_region, spread
from skills.vision.rigid_motion import RigidMotion, RigidMotionParams

PARAMS = RegionReidentifyParams()


def box_points(centre_xy, size_xy, yaw_deg: float, rng: np.random.Generator, n: int = 80, z: float = 0.78) -> np.ndarray:
    """Points (n, 3) on the top of a box of footprint ``size_xy`` at ``centre_xy`` turned by ``yaw_deg``, with 2 mm noise."""
    local = rng.uniform(-0.5, 0.5, (n, 2)) * np.asarray(size_xy)
    t = np.radians(yaw_deg)
    rotation = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    xy = local @ rotation.T + np.asarray(centre_xy)
    return np.column_stack((xy, np.full(n, z))) + rng.normal(0, 0.002, (n, 3))


def test_the_object_is_the_hypothesis_of_its_colour_near_where_it_was():
    rng = np.random.default_rng(0)
    own = box_points((0.50, -0.20), (0.10, 0.06), 20, rng)
    seen_again = box_points((0.53, -0.18), (0.10, 0.06), 20, rng, n=40)  # another view: 3.6 cm off, half the points
    same_colour_far = box_points((0.50, 0.25), (0.10, 0.06), 0, rng)
    other_colour_near = box_points((0.56, -0.22), (0.08, 0.08), 0, rng)
    found = reidentify_by_region(own, [0.9, 0.1, 0.05], [other_colour_near, seen_again, same_colour_far], False, PARAMS)
    assert isinstance(found, RegionMatch) and found.index == 1
    assert found.distance_m == pytest.approx(0.036, abs=0.01) and found.candidates == 1
    # after a push the same-coloured object 45 cm away is still out of reach, the view 3.6 cm away in it
    found = reidentify_by_region(own, [0.9, 0.1, 0.05], [other_colour_near, seen_again, same_colour_far], True, PARAMS)
    assert isinstance(found, RegionMatch) and found.index == 1


def test_a_push_widens_the_place_and_the_colour_still_decides():
    rng = np.random.default_rng(1)
    own = box_points((0.50, -0.20), (0.10, 0.06), 0, rng)
    pushed = box_points((0.50, -0.02), (0.10, 0.06), 40, rng)  # 18 cm away and turned
    neighbour = box_points((0.45, -0.10), (0.10, 0.06), 0, rng)  # nearer, but another colour
    assert isinstance(reidentify_by_region(own, [0.08, 0.7], [pushed, neighbour], False, PARAMS), str)  # beyond still_radius_m
    found = reidentify_by_region(own, [0.08, 0.7], [pushed, neighbour], True, PARAMS)
    assert isinstance(found, RegionMatch) and found.index == 0


def test_no_answer_without_a_colour_or_for_a_much_smaller_hypothesis():
    rng = np.random.default_rng(2)
    own = box_points((0.50, -0.20), (0.14, 0.10), 0, rng)
    crumb = box_points((0.50, -0.20), (0.02, 0.02), 0, rng)  # a 2 cm piece of the table's edge of the same hue
    reason = reidentify_by_region(own, [None, 0.05], [own.copy(), crumb], False, PARAMS)
    assert isinstance(reason, str) and "colour, place and size" in reason
    assert spread(crumb, PARAMS.spread_percentile) < PARAMS.min_size_ratio * spread(own, PARAMS.spread_percentile)
    with pytest.raises(ValueError):
        reidentify_by_region(own, [0.1], [own, crumb], False, PARAMS)


@pytest.mark.parametrize("yaw_deg", [-25.0, 0.0, 30.0])
def test_the_centroid_motion_recovers_a_push_of_an_oblong_box(yaw_deg: float):
    rng = np.random.default_rng(3)
    before = box_points((0.50, -0.20), (0.14, 0.06), 10, rng, n=150)
    after = box_points((0.58, -0.12), (0.14, 0.06), 10 + yaw_deg, rng, n=120)  # other points of the same box
    motion = centroid_motion(before, after, PARAMS)
    assert np.degrees(motion.angle_rad) == pytest.approx(abs(yaw_deg), abs=6.0)  # the axis of 150 random points: a few deg
    moved = motion.apply(np.array([[0.50, -0.20, 0.78]]))[0]
    assert np.linalg.norm(moved[:2] - [0.58, -0.12]) < 0.01 and moved[2] == pytest.approx(0.78, abs=0.002)


def test_a_round_footprint_gives_a_translation_only():
    rng = np.random.default_rng(4)
    angles = rng.uniform(0, 2 * np.pi, 200)
    disc = np.column_stack((0.04 * np.cos(angles), 0.04 * np.sin(angles), np.full(200, 0.8)))
    motion = centroid_motion(disc + [0.5, -0.2, 0], disc[::-1] + [0.6, -0.1, 0], PARAMS)
    assert np.degrees(motion.angle_rad) < 1e-6
    assert np.allclose(motion.translation[:2], [0.1, 0.1], atol=0.005)
    with pytest.raises(ValueError):
        centroid_motion(disc[:2], disc, PARAMS)


def test_refining_aligns_two_views_of_a_pushed_box():
    rng = np.random.default_rng(5)
    before = box_points((0.50, -0.20), (0.14, 0.06), 0, rng, n=200)
    after = box_points((0.55, -0.13), (0.14, 0.06), 12, rng, n=150)  # other points of the same box, pushed and turned
    refined = refine_motion(before, after, centroid_motion(before, after, PARAMS), PARAMS)
    corner = refined.apply(np.array([[0.57, -0.17, 0.78]]))[0]  # a corner of the box's footprint, where it went
    t = np.radians(12.0)
    expected = np.array([0.55 + 0.07 * np.cos(t) - 0.03 * np.sin(t), -0.13 + 0.07 * np.sin(t) + 0.03 * np.cos(t)])
    assert np.linalg.norm(corner[:2] - expected) < 0.01
    assert np.degrees(refined.angle_rad) == pytest.approx(12.0, abs=4.0)


def test_a_model_whose_descriptors_all_look_alike_follows_a_motion_from_its_regions():
    """Uniform edges give near-identical descriptors: the ratio test matches none; the region motion verifies the push."""
    rng = np.random.default_rng(6)
    points = box_points((0.50, -0.20), (0.10, 0.06), 0, rng, n=40)
    alike = (np.full((40, 128), 30.0) + rng.normal(0, 0.5, (40, 128))).astype(np.float32)
    uv = rng.uniform(0, 300, (40, 2))
    before = FeatureSet(points, uv, alike)
    motion = RigidMotion(np.eye(3), np.array([0.06, 0.02, 0.0]), np.ones(40, bool))
    after = FeatureSet(motion.apply(points), uv, alike[rng.permutation(40)])
    def model() -> ObjectModel:
        return ObjectModel.from_hypothesis(before, AccumulationParams(), RigidMotionParams())

    alone = model().update(before, after, np.random.default_rng(0))  # the descriptors alone: a motion, but not the push's
    assert alone.motion is None or np.linalg.norm(alone.motion.apply(points) - motion.apply(points), axis=1).mean() > 0.03
    followed = model()
    outcome = followed.update(before, after, np.random.default_rng(0), prior=motion)
    assert outcome.moved and outcome.motion is motion and outcome.confirmed >= 30 and followed.pushes == 1


def test_the_slide_keeps_a_motion_s_centroid_translation_and_drops_its_turn():
    points = box_points((0.50, -0.20), (0.10, 0.06), 0, np.random.default_rng(7))
    t = np.radians(80.0)  # a spurious turn about a far axis: the centroid still moves by what the motion says
    turn = RigidMotion(np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]]), np.zeros(3), np.ones(1, bool))
    slide = centroid_slide(points, turn)
    centre = points.mean(axis=0)
    assert slide.angle_rad == 0.0 and slide.translation[2] == 0.0
    assert np.allclose(slide.apply(centre[None])[0][:2], turn.apply(centre[None])[0][:2])


def test_a_push_verified_by_regions_keeps_the_confirmed_features_and_takes_the_object_s_new_points_as_candidates():
    """Issue 18: no re-seed after a region-verified push; the features near the object's points where the motion puts them are
    seen again whatever their descriptors, the object's other points join as candidates, a neighbour's points do not."""
    rng = np.random.default_rng(8)
    points = box_points((0.50, -0.20), (0.10, 0.06), 0, rng, n=40)

    def alike(n: int) -> np.ndarray:  # uniform edges: descriptors that all look alike, redrawn in every frame
        return (np.full((n, 128), 30.0) + rng.normal(0, 0.5, (n, 128))).astype(np.float32)

    neighbour = box_points((0.50, 0.10), (0.06, 0.06), 0, rng, n=15)
    before = FeatureSet(np.vstack([points, neighbour]), rng.uniform(0, 300, (55, 2)), alike(55))
    model = ObjectModel.from_hypothesis(FeatureSet(points, before.uv[:40], before.descriptors[:40]), AccumulationParams(),
                                        RigidMotionParams())
    motion = RigidMotion(np.eye(3), np.array([0.06, 0.02, 0.0]), np.ones(40, bool))
    # after the push 30 of the old points are seen again (jittered by a mm), 12 new ones on its top, the neighbour still
    seen = motion.apply(points[:30]) + rng.normal(0, 0.001, (30, 3))
    new = box_points((0.56, -0.18), (0.10, 0.06), 0, rng, n=12, z=0.84)
    after = FeatureSet(np.vstack([seen, new, neighbour]), rng.uniform(0, 300, (57, 2)), alike(57))
    members = np.arange(42)  # the object by its regions: the seen and the new points
    ids = {f.id for f in model.features}
    outcome = model.update(before, after, np.random.default_rng(0), prior=motion, members=members)
    assert outcome.moved and outcome.motion is motion
    assert outcome.confirmed == 30 and outcome.dropped_candidates == 10  # the 10 the after frame did not see are dropped
    confirmed = {f.id for f in model.confirmed}
    assert confirmed <= ids and len(confirmed) == 30  # the model's own features, not a new model's
    assert outcome.candidates_added == 12  # the object's new points; none of the neighbour's 15
    added = np.array([f.position for f in model.of_state(FeatureState.CANDIDATE)])
    assert np.all(np.linalg.norm(added[:, None] - new[None], axis=2).min(axis=1) < 1e-9)
    # the next region-verified push: the confirmed features stay confirmed (nothing seeded anew), the candidates confirm
    motion2 = RigidMotion(np.eye(3), np.array([0.05, 0.0, 0.0]), np.ones(42, bool))
    later = np.array([f.position for f in model.features])
    after2 = FeatureSet(motion2.apply(later) + rng.normal(0, 0.001, later.shape), rng.uniform(0, 300, (42, 2)), alike(42))
    outcome2 = model.update(after, after2, np.random.default_rng(0), prior=motion2, members=np.arange(42))
    assert outcome2.confirmed == 12 and confirmed <= {f.id for f in model.confirmed} and len(model.confirmed) == 42
    assert model.pushes == 2
