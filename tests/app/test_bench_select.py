"""A smoke run of the `select` study at tiny sizes: every figure present, consistent and JSON-able; the scene's parts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.bench.queries import CHOICES
from app.bench.select import IRRELEVANT, box_points, format_report, run_select_benchmark, study_for_tests


@pytest.fixture(scope="module")
def figures():
    return run_select_benchmark(study_for_tests(n_test=3))


def test_reports_three_query_choices_per_skill(figures):
    assert set(figures["skills"]) == {"reach", "grasp", "push"}
    for skill, r in figures["skills"].items():
        names = [c["name"] for c in r["candidates"]]
        assert set(IRRELEVANT) <= set(names) and {"object_x", "object_y", "object_z"} <= set(names)
        assert list(r["rows"]) == list(CHOICES)
        assert r["rows"]["hand"]["names"] == ["object_x", "object_y", "object_z"]
        assert r["rows"]["auto"]["names"] == r["selection"]["chosen"] and set(r["selection"]["chosen"]) <= set(names)
        assert not set(r["selection"]["constant"]) & set(r["rows"]["full"]["names"])
        for row in r["rows"].values():
            assert row["dim"] == len(row["names"]) and np.isfinite(row["goal_error_mm_mean"]) and row["goal_error_mm_mean"] > 0
        assert r["irrelevant_dropped"] == (not set(IRRELEVANT) & set(r["selection"]["chosen"]))
        assert r["ik_max_error_m"] < 1e-6
    grasp = [c["name"] for c in figures["skills"]["grasp"]["candidates"]]
    assert {"object_yaw", "object_height", "object_width", "table_height", "neighbour_count"} <= set(grasp)
    text = format_report(figures)
    assert "reach    auto" in text and "grasp_auto_vs_hand" in text and "push_auto_vs_hand" in text
    json.dumps(figures)


def test_box_points_lie_on_the_top_and_the_side_facing_the_robot():
    rng = np.random.default_rng(0)
    points = box_points(np.array([0.6, 0.0]), 0.72, 0.1, 0.05, 1.5, 0.3, 40, 0.0, rng)
    top, side = points[:40], points[40:]
    assert np.allclose(top[:, 2], 0.82) and side[:, 2].min() >= 0.72 and side[:, 2].max() <= 0.82
    assert side[:, 0].mean() < top[:, 0].mean(), "the side seen is the one towards the robot (-x)"
    c, s = np.cos(0.3), np.sin(0.3)
    local = (points[:, :2] - [0.6, 0.0]) @ np.array([[c, -s], [s, c]])  # back into the box's frame
    assert np.abs(local[:, 0]).max() <= 0.0375 + 1e-12 and np.abs(local[:, 1]).max() <= 0.025 + 1e-12


def test_unknown_skill_and_too_coarse_a_grid_are_refused():
    with pytest.raises(ValueError, match="unknown"):
        run_select_benchmark(study_for_tests(skills=("lift",)))
    with pytest.raises(ValueError, match="--grid-scale: 4 thins the reach grid to 1 demonstrations"):
        run_select_benchmark(study_for_tests(skills=("reach",), grid_scale=4))


def test_a_push_demonstration_follows_the_push_coach_waypoints_at_the_table_height():
    from app.bench.select import Coach, _push_demos
    from app.coaching.push import grid_positions, push_waypoints
    from behaviours.ports import ArmSide

    study = study_for_tests()
    coach = Coach(study)
    xy = grid_positions(ArmSide.RIGHT, study.params.push)[:3]
    demos = _push_demos(coach, xy, np.random.default_rng(1), 0.0)
    push = study.params.push
    for centre, source, path, target in zip(xy, demos.sources, demos.paths, demos.targets):
        waypoints = push_waypoints(centre, ArmSide.RIGHT, source.table_height_m, push)
        assert np.allclose(path[0], source.hand_start) and np.allclose(path[-1], waypoints[-1]) and np.allclose(target, waypoints[-1])
        assert np.isclose(target[2], source.table_height_m + push.hand_height_m)  # the push's height follows the table
        assert np.min(np.linalg.norm(path - waypoints[1], axis=1)) < 1e-9  # it passes the pre-push point
        assert len(path) == 1 + sum(round(d * study.rate_hz) for d in (push.approach_s, push.descend_s, push.push_s))
