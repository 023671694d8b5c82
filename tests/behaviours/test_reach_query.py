"""The reach tree with grasp libraries indexed by automatically chosen queries of other dimensions.

The same scripted stand-ins as ``test_reach_tree.py`` (point-mass arm, fake stereo on a textured
patch); the synthetic libraries are indexed by 2 and by 5 named signals instead of the seed's 3
(the object's position): the tree measures whatever signals the skill names through the one
provider (:func:`behaviours.signals.measure`), with no per-skill query code.
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from behaviours import reach as reach_module
from behaviours.signals import SignalParams, SignalSources, measure
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import MPG, GPParams, TrajectoryDatabase
from skills.motion.minimum_jerk import minimum_jerk
from tests.behaviours.test_reach_tree import OBJECT, TABLE, ReachRobot, build, joints_for, node, read, tick_until
from tests.fakes import TexturedPatch

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING
ABOVE = np.array([0.0, 0.0, 0.05])  # the goal puts the hand 5 cm above the object


def _library(folder, skill: str, names: tuple[str, ...]) -> None:
    """Left and right primitives over a 3 x 3 grid of object positions, each indexed by ``names``.

    The goal depends on the object's x and y only; the other signals vary over the demonstrations
    (as coaching would record them) without moving the goal.
    """
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 101)
    extra = {"object_z": lambda: OBJECT[2] + rng.uniform(-0.005, 0.005), "object_height": lambda: rng.uniform(0.08, 0.18),
             "hand_start_z": lambda: 0.98 + rng.uniform(-0.01, 0.01), "session_clock": lambda: rng.uniform(0.0, 30.0)}
    for side, bulge in (("left", 0.12), ("right", -0.04)):
        queries, dmps = [], []
        for x in (0.56, 0.62, 0.68):
            for y in (-0.06, 0.0, 0.06):
                values = {"object_x": x, "object_y": y}
                queries.append([values[n] if n in values else extra[n]() for n in names])
                goal = joints_for(np.array([x, y, OBJECT[2]]) + ABOVE)
                path, _, _ = minimum_jerk(np.zeros(7), goal, t, 1.0)
                s = t / t[-1]
                path[:, 0] += bulge * 64 * s**3 * (1 - s) ** 3
                dmps.append(fit_dmp(t, path))
        model = MPG(TrajectoryDatabase.from_dmps(np.array(queries), dmps), GPParams(n_restarts=0), query_names=names)
        model.save(folder / f"{skill}_{side}" / "mpg.npz")


@pytest.mark.parametrize("names", [("object_x", "object_y"),
                                   ("object_x", "object_y", "object_z", "object_height", "hand_start_z")])
def test_a_library_indexed_by_another_query_reaches_grasps_and_returns(tmp_path, names):
    _library(tmp_path, "fake", names)
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, _ = build(robot, tmp_path, lift_s=0.3, settle_s=0.1, close_s=0.2, return_s=0.5)
    loader, reach = node(root, "Load grasp library"), node(root, "Reach")
    tick_until(root, robot, lambda: loader.status == S, limit=150)
    assert f"query {list(names)}" in loader.feedback_message
    tick_until(root, robot, lambda: reach.status == R, limit=30)
    library = read(reach_module.LIBRARY)
    sources = reach.sources()
    assert library["right"].query(sources).shape == (len(names),)
    assert sources.hand_start is not None and sources.object_points is not None and sources.table_height_m == TABLE.centre_base[2]
    controller = read(reach_module.CONTROLLER)
    seen = read(reach_module.OBJECT)
    expected = joints_for(np.array([seen[0], seen[1], OBJECT[2]]) + ABOVE)  # the library's goals follow x and y only
    # within 1 cm: 9 demonstrations over 5 dimensions, three of which vary without moving the goal, interpolate less well
    assert np.abs(controller.dmp.goal[:3] - expected[:3]).max() < 0.01, "the goal is the object's, whatever the query's layout"
    close = node(root, "Close gripper")
    tick_until(root, robot, lambda: close.status == R, limit=400)
    assert reach.status == S
    robot.arm.load_n = 3.0  # the fingers closed on the object
    tick_until(root, robot, lambda: root.status != R, limit=200)
    assert root.status == S and read(reach_module.RECORD).grasped


def test_a_library_indexed_by_a_signal_the_tree_cannot_measure_fails_to_load(tmp_path):
    _library(tmp_path, "fake", ("object_x", "object_y"))
    for side in ("left", "right"):
        path = tmp_path / f"fake_{side}" / "mpg.npz"
        model = MPG.load(path)
        MPG(model.database, model.params, model.gp.hyper, query_names=("object_x", "floor_colour")).save(path)
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    root, _, _ = build(robot, tmp_path)
    loader = node(root, "Load grasp library")
    tick_until(root, robot, lambda: root.status == F, limit=150)
    assert loader.status == F and "cannot measure" in loader.feedback_message and "floor_colour" in loader.feedback_message


def test_the_provider_measures_each_signal_from_its_source():
    params = SignalParams()
    rng = np.random.default_rng(2)
    yaw = 0.4
    along, across = (g.ravel() for g in np.meshgrid(np.linspace(-0.06, 0.06, 25), np.linspace(-0.02, 0.02, 9)))  # a 12 x 4 cm top
    points = np.column_stack([0.6 + along * np.cos(yaw) - across * np.sin(yaw), along * np.sin(yaw) + across * np.cos(yaw),
                              rng.uniform(0.72, 0.82, len(along))])
    sources = SignalSources(object_position=np.array([0.6, 0.0, 0.77]), object_points=points,
                            others=[np.array([0.6, 0.0, 0.77]), np.array([0.9, 0.0, 0.77]), np.array([0.6, 0.2, 0.77])],
                            hand_start=np.array([0.4, -0.3, 1.0]), table_height_m=0.72, clock_s=12.5, draw=0.25)
    names = ("object_x", "object_yaw", "object_height", "object_width", "hand_start_y", "neighbour_distance", "neighbour_count",
             "table_height", "random_draw", "session_clock")
    v = dict(zip(names, measure(names, sources, params)))
    assert v["object_x"] == 0.6 and v["hand_start_y"] == -0.3 and v["table_height"] == 0.72
    assert v["object_yaw"] == pytest.approx(yaw, abs=1e-9)
    assert v["object_height"] == pytest.approx(0.095, abs=0.01)
    assert v["object_width"] == pytest.approx(0.108, abs=0.01)  # 90 % of the 12 cm spread
    assert v["neighbour_distance"] == pytest.approx(0.2) and v["neighbour_count"] == 2  # the object itself is no neighbour
    assert v["random_draw"] == 0.25 and v["session_clock"] == 12.5
    turned = SignalSources(object_position=sources.object_position, object_points=points @ np.diag([-1.0, -1.0, 1.0]))
    assert measure(["object_yaw"], turned)[0] == pytest.approx(yaw, abs=1e-9), "a box turned by pi has the same yaw"
    with pytest.raises(ValueError, match="unknown 'floor_colour'"):
        measure(["floor_colour"], sources)
    with pytest.raises(ValueError, match="needs hand_start"):
        measure(["hand_start_x"], SignalSources(object_position=np.zeros(3)))
    alone = SignalSources(object_position=np.zeros(3))
    assert measure(["neighbour_distance", "neighbour_count"], alone, params).tolist() == [params.neighbour_horizon_m, 0.0]
