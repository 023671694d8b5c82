"""The recorder's per-tick rows that are computed incrementally (for speed): a blackboard array changed in place, the
tree's running tick statistics, the node keys of a tree that grows after its first tick."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from app.telemetry import RerunRecorder, read_chunks_by_entity
from tests.recording_checks import column_values


def test_an_array_changed_in_place_is_logged_an_unchanged_one_is_not(tmp_path: Path) -> None:
    out = tmp_path / "bb.rrd"
    target = np.array([0.5, 0.1, 0.8])
    big = np.zeros((10, 3))
    with RerunRecorder(out, world_name="bb", seed=0) as rec:
        for tick in range(4):
            rec.set_time(tick, tick / 30.0)
            if tick == 2:
                target[1] = 0.25  # the same object, new values
                big[0, 0] = 1.0  # summarised by shape: its summary does not change
            rec.log_blackboard({"/target": target, "/big": big})
    texts = [t for row in column_values(read_chunks_by_entity(out)["/bt/blackboard"], "text") for t in row]
    assert texts[0].splitlines() == ["/big = array(10, 3) float64", "/target = [0.5 0.1 0.8]"]
    assert texts[1:] == ["/target = [0.5  0.25 0.8 ]"]


def test_tick_statistics_are_over_every_tick(tmp_path: Path) -> None:
    out = tmp_path / "stats.rrd"
    times = [2.0, 0.5, 6.0, 1.5]
    with RerunRecorder(out, world_name="stats", seed=0) as rec:
        for tick, ms in enumerate(times):
            rec.set_time(tick, tick / 30.0)
            rec.log_tick_time(ms)
    chunks = read_chunks_by_entity(out)["/bt/stats"]
    ticks = [row[0] for row in column_values(chunks, "ticks")]
    means = [row[0] for row in column_values(chunks, "mean_tick_ms")]
    maxima = [row[0] for row in column_values(chunks, "max_tick_ms")]
    assert ticks == [1, 2, 3, 4]
    assert np.allclose(means, [np.mean(times[: k + 1]) for k in range(len(times))])
    assert maxima == [2.0, 2.0, 6.0, 6.0]


def test_a_node_added_after_the_first_tick_gets_its_own_lane(tmp_path: Path) -> None:
    out = tmp_path / "tree.rrd"
    root = py_trees.composites.Sequence("Root", memory=False, children=[py_trees.behaviours.Running("A")])
    with RerunRecorder(out, world_name="tree", seed=0) as rec:
        for tick in range(3):
            rec.set_time(tick, tick / 30.0)
            if tick == 1:
                root.add_child(py_trees.behaviours.Success("B"))
            root.tick_once()
            rec.log_tree(root)
    lanes = sorted(p for p in read_chunks_by_entity(out) if p.startswith("/bt/status/"))
    assert lanes == ["/bt/status/00_Root", "/bt/status/01_A", "/bt/status/02_B"]
    assert root.children[0].status == Status.RUNNING
