"""The push and sweep geometry (behaviours.push) the coach demonstrates and LearnedPush predicts from."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from behaviours.ports import ArmSide
from behaviours.push import (
    PULL_FIELDS,
    TALL_FIELDS,
    LearnedPush,
    PushParams,
    aimed_end,
    coaching_config,
    contact_offset,
    held_query,
    push_direction,
    push_end,
    push_grid,
    push_meets,
    push_turn,
    sideways,
    sweep_direction,
    sweep_end,
    sweep_grid,
    tall_palm_height,
    tall_time_scale,
    uses_tall_push,
)

OTHER = {ArmSide.LEFT: ArmSide.RIGHT, ArmSide.RIGHT: ArmSide.LEFT}


def _reach_box(side: ArmSide, p: PushParams) -> tuple[np.ndarray, np.ndarray]:
    """What LearnedPush.reachable accepts for ``side``: the coached grid's bounding box and the margin."""
    grid = push_grid(side, p)
    return grid.min(axis=0) - p.reach_margin_m, grid.max(axis=0) + p.reach_margin_m


def _in_box(xy: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> bool:
    return bool(np.all(xy >= box[0] - 1e-9) and np.all(xy <= box[1] + 1e-9))


def _positions(side: ArmSide, p: PushParams, n: int = 400, seed: int = 3) -> np.ndarray:
    """Random object positions (n, 2) in ``side``'s reach on its own side of the target point."""
    low, high = _reach_box(side, p)
    xy = np.random.default_rng(seed).uniform(low, high, size=(n, 2))
    own = (xy[:, 1] - p.target_point_m[1]) * (1 if side is ArmSide.LEFT else -1) > p.at_target_m
    return xy[own]


@pytest.mark.parametrize("side", list(ArmSide))
def test_a_push_from_the_targets_row_ends_at_the_aimed_end_past_the_target(side):
    p = PushParams()
    start = np.array([p.target_point_m[0], p.target_point_m[1] - 0.15 * sideways(side)[1]])
    assert np.allclose(push_direction(start, side, p), sideways(side))
    assert np.allclose(push_end(start, side, p), aimed_end(side, p) + sideways(side) * p.end_slip_m)
    # past the target, away from the arm
    assert (aimed_end(side, p)[1] - p.target_point_m[1]) * sideways(side)[1] == pytest.approx(p.end_beyond_target_m)


@pytest.mark.parametrize("side", list(ArmSide))
def test_the_push_turns_towards_the_targets_row_within_the_bound(side):
    p = PushParams()
    for xy in _positions(side, p):
        d = push_direction(xy, side, p)
        assert np.linalg.norm(d) == pytest.approx(1.0)
        angle = np.degrees(np.arccos(np.clip(d @ sideways(side), -1, 1)))
        assert angle <= p.max_turn_deg + 1e-9
        # an object nearer the torso than the target's row is pushed away from it, a farther one towards it
        dx = xy[0] - p.target_point_m[0]
        if abs(dx) > 0.01:
            assert np.sign(d[0]) == -np.sign(dx)
            assert np.sign(push_turn(xy, side, p)) == -np.sign(dx)


@pytest.mark.parametrize("side", list(ArmSide))
def test_every_push_of_the_reach_ends_where_the_other_arm_can_push_next(side):
    p = PushParams()
    other = _reach_box(OTHER[side], p)
    for xy in _positions(side, p):
        for height in (None, 0.04, 0.2):
            end = push_end(xy, side, p, height)
            assert _in_box(end, other), (xy, end)
            # past the target sideways, and no farther from the target's row than the object was
            assert (end[1] - p.target_point_m[1]) * sideways(side)[1] > 0
            assert abs(end[0] - p.target_point_m[0]) <= abs(xy[0] - p.target_point_m[0]) + 1e-9


def test_repeated_pushes_bring_a_drifted_object_back_to_the_targets_row():
    """Alternating arms from where the book of the issue ended (x = 0.43): the ends converge on the target's row."""
    p = PushParams()
    xy, side = np.array([0.43, -0.1]), ArmSide.RIGHT
    rows = []
    for _ in range(5):
        xy = push_end(xy, side, p)
        rows.append(abs(xy[0] - p.target_point_m[0]))
        side = OTHER[side]
    assert rows[-1] < 0.01 and all(b <= a + 1e-9 for a, b in zip(rows, rows[1:]))


def test_an_object_lower_than_the_palm_ends_shorter_by_the_finger_setback():
    p = PushParams()
    xy = np.array([0.56, -0.12])
    tall, low = push_end(xy, ArmSide.RIGHT, p, 0.15), push_end(xy, ArmSide.RIGHT, p, p.hand_height_m / 2)
    assert np.allclose(tall - low, sideways(ArmSide.RIGHT) * p.finger_setback_m)
    assert np.allclose(push_end(xy, ArmSide.RIGHT, p), tall)  # unknown height: the plate's contact


def test_an_object_past_the_aimed_end_is_still_pushed_forward():
    p = PushParams()
    xy = np.array([0.56, 0.08])  # already beyond the right arm's aimed end
    end = push_end(xy, ArmSide.RIGHT, p)
    assert end[1] > xy[1]


def test_sweeps_go_straight_to_the_target_and_their_positions_lie_outside_the_push_reach():
    p = PushParams()
    target = np.asarray(p.target_point_m)
    for side in ArmSide:
        grid = sweep_grid(side, p)
        assert len(grid) == len(p.sweep_positions_m)
        box = _reach_box(side, p)
        for xy in grid:
            assert not _in_box(xy, box), xy
            d = sweep_direction(xy, p)
            assert np.allclose(d, (target - xy) / np.linalg.norm(target - xy))
            end = sweep_end(xy, p)
            assert np.linalg.norm(end - target) < np.linalg.norm(xy - target)
            # the swept object lies where a push skill reaches it
            assert _in_box(end, box) or _in_box(end, _reach_box(OTHER[side], p))
    assert sweep_grid(ArmSide.LEFT, p.model_copy(update={"sweep_positions_m": ()})).shape == (0, 2)


def _stand_in(queries: np.ndarray) -> SimpleNamespace:
    """What LearnedPush reads of an MPG for reach: its database's queries (n, 2)."""
    return SimpleNamespace(database=SimpleNamespace(queries=np.asarray(queries, dtype=float)))


def test_bring_back_names_the_arm_whose_sweep_reaches_the_object():
    p = PushParams()
    models = {side: _stand_in(push_grid(side, p)) for side in ArmSide}
    sweeps = {side: _stand_in(sweep_grid(side, p)) for side in ArmSide}
    skill = LearnedPush(None, models, p, None, sweeps)
    close_right, far_left, beyond = np.array([0.35, -0.05]), np.array([0.58, 0.38]), np.array([0.9, 0.0])
    assert not any(skill.reachable(s, close_right) for s in ArmSide)
    assert skill.bring_back_side(close_right) is ArmSide.RIGHT
    assert skill.bring_back_side(far_left) is ArmSide.LEFT
    assert skill.bring_back_side(beyond) is None
    # equally near a sweep position of each arm: the arm on the object's side (the other one would extrapolate)
    assert skill.bring_back_side(np.array([0.36, -0.04])) is ArmSide.RIGHT
    assert skill.bring_back_side(np.array([0.36, 0.04])) is ArmSide.LEFT
    assert LearnedPush(None, models, p, None).bring_back_side(close_right) is None
    with pytest.raises(RuntimeError, match="no sweep or pull skill"):
        LearnedPush(None, models, p, None).start_bring_back(ArmSide.RIGHT, close_right)


def test_tall_objects_are_pushed_slower_and_others_at_the_coached_speed():
    p = PushParams(tall_time_scale=2.0)
    assert tall_time_scale(None, p) == 1.0 and tall_time_scale(p.tall_from_m, p) == 1.0
    assert tall_time_scale(p.tall_from_m + 0.01, p) == 2.0
    assert tall_time_scale(p.tall_from_m + 0.01, PushParams()) == PushParams().tall_time_scale


def test_the_coaching_config_leaves_out_what_only_the_run_uses():
    p = PushParams()
    assert coaching_config(p.model_copy(update={"reach_margin_m": 0.1, "tall_time_scale": 3.0})) == coaching_config(p)
    assert coaching_config(p.model_copy(update={"max_turn_deg": 10.0})) != coaching_config(p)
    assert coaching_config(p.model_copy(update={"grid_x_m": (0.5,)})) != coaching_config(p)


def test_a_held_query_meets_the_object_only_while_its_push_line_passes_near_its_centre():
    p = PushParams()
    models = {side: _stand_in(push_grid(side, p)) for side in ArmSide}
    skill = LearnedPush(None, models, p, None)
    box = _reach_box(ArmSide.RIGHT, p)
    inside = np.array([0.55, -0.1])
    assert skill.meets(ArmSide.RIGHT, inside)  # the query is the centre itself
    # beyond the far edge of the range: the held query's (mostly sideways) push passes nearer the robot by the excess
    for excess, meets in ((0.01, True), (p.contact_offset_m - 0.005, True), (p.contact_offset_m + 0.01, False), (0.1, False)):
        far = np.array([box[1][0] + excess, -0.1])
        query = held_query(far, models[ArmSide.RIGHT].database.queries, p.reach_margin_m)
        assert query[0] == pytest.approx(box[1][0])
        offset = contact_offset(far, query, push_direction(query, ArmSide.RIGHT, p))
        assert offset == pytest.approx(excess * np.cos(push_turn(query, ArmSide.RIGHT, p)), abs=1e-9)
        assert skill.meets(ArmSide.RIGHT, far) is meets
    # a centre too far off, but a point of its surface (its features' median) under the palm: met
    far = np.array([box[1][0] + p.contact_offset_m + 0.03, -0.1])
    assert not skill.meets(ArmSide.RIGHT, far) and skill.meets(ArmSide.RIGHT, far, far - np.array([0.04, 0.0]))
    # beyond the range along the push (sideways): the push line still runs through the centre
    wide = np.array([0.55, box[0][1] - 0.05])
    assert contact_offset(wide, held_query(wide, models[ArmSide.RIGHT].database.queries, p.reach_margin_m),
                          push_direction(wide, ArmSide.RIGHT, p)) < p.contact_offset_m
    assert push_meets(SimpleNamespace(), ArmSide.RIGHT, np.array([5.0, 5.0]))  # a stand-in without meets always meets


def test_the_low_contact_push_is_for_objects_taller_than_tall_from_m_and_can_be_turned_off():
    p = PushParams()
    assert not uses_tall_push(None, p) and not uses_tall_push(p.tall_from_m, p)
    assert uses_tall_push(p.tall_from_m + 0.01, p)
    assert not uses_tall_push(p.tall_from_m + 0.01, p.model_copy(update={"tall_push": False}))
    # the pitched fingers' lowest corner sits at the clearance: higher pitch, palm lower (fingers swing up and out)
    flat = tall_palm_height(p, 0.0)
    assert flat == pytest.approx(p.tall_clearance_m + p.finger_length_m)
    assert p.tall_clearance_m < tall_palm_height(p) < flat and tall_palm_height(p, 60.0) < tall_palm_height(p, 30.0)


def test_the_families_coaching_fields_are_apart_so_a_new_field_of_one_never_makes_another_stale():
    p = PushParams()
    tall = p.model_copy(update={"tall_pitch_deg": 30.0})
    pull = p.model_copy(update={"pull_positions_m": ((0.8, 0.0), (0.8, 0.1)), "pull_approach_m": 0.07})
    assert coaching_config(tall, "push") == coaching_config(p, "push") == coaching_config(pull, "push")
    assert coaching_config(tall, "tall") != coaching_config(p, "tall") and coaching_config(pull, "tall") == coaching_config(p, "tall")
    assert coaching_config(pull, "pull") != coaching_config(p, "pull") and coaching_config(tall, "pull") == coaching_config(p, "pull")
    assert not set(coaching_config(p, "push")) & (TALL_FIELDS | PULL_FIELDS)
    # the run-time fields shape none of them
    run_only = p.model_copy(update={"tall_opening_m": 0.02, "contact_offset_m": 0.01, "tall_push": False})
    assert all(coaching_config(run_only, f) == coaching_config(p, f) for f in ("push", "tall", "pull"))


def test_a_far_object_is_brought_back_by_the_pull_coached_nearest_it():
    p = PushParams()
    models = {side: _stand_in(push_grid(side, p)) for side in ArmSide}
    sweeps = {side: _stand_in(sweep_grid(side, p)) for side in ArmSide}
    pulls = {ArmSide.RIGHT: _stand_in([[0.78, -0.02], [0.82, -0.12]])}
    far = np.array([0.84, -0.08])
    assert LearnedPush(None, models, p, None, sweeps).bring_back_side(far) is None  # the sweeps do not reach there
    skill = LearnedPush(None, models, p, None, sweeps, pulls=pulls)
    assert skill.bring_back_side(far) is ArmSide.RIGHT
    assert skill._nearest_bring_back(ArmSide.RIGHT, far)[1] == "pull"
    assert skill._nearest_bring_back(ArmSide.RIGHT, np.array([0.36, -0.04]))[1] == "sweep"
    assert skill.bring_back_side(np.array([0.8, 0.04])) is ArmSide.RIGHT  # left of the target, but the left arm has no pull
    assert skill.bring_back_side(np.array([1.0, 0.0])) is None
