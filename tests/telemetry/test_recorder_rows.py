"""The recorder's per-tick rows that are computed incrementally (for speed): a blackboard array changed in place, the
tree's running tick statistics, the node keys of a tree that grows after its first tick."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import py_trees
import pyarrow as pa
import pytest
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


def _scalar_rows(chunks: list) -> list[tuple[int, float, list[float]]]:
    """(tick, sim_time s, values) of every row of a Scalars entity, in time order."""
    rows = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        scalars = [n for n in batch.schema.names if n.endswith("scalars")][0]
        sim_ns = batch.column("sim_time").cast(pa.int64()).to_pylist()
        for tick, ns, values in zip(batch.column("tick").to_pylist(), sim_ns, batch.column(scalars).to_pylist()):
            rows.append((tick, ns * 1e-9, values))
    return sorted(rows)


def test_buffered_scalars_keep_every_row_at_the_time_it_was_logged_at(tmp_path: Path) -> None:
    out = tmp_path / "scalars.rrd"
    with RerunRecorder(out, world_name="scalars", seed=0) as rec:
        for tick in range(5):
            rec.set_time(tick, tick / 30.0)
            rec.log_scalar("forces/wrist_left_N", 10.0 * tick)
            if tick == 3:
                rec.log_scalar("forces/wrist_left_N", -1.0)  # a second sample in one tick: a second row at that time
            rec.log_robot_state({"a": 0.1 * tick, "b": -0.2 * tick})
    by_entity = read_chunks_by_entity(out)
    forces = _scalar_rows(by_entity["/metrics/forces/wrist_left_N"])
    assert [(t, round(s, 6)) for t, s, _ in forces] == [(0, 0.0), (1, round(1 / 30, 6)), (2, round(2 / 30, 6)),
                                                          (3, 0.1), (3, 0.1), (4, round(4 / 30, 6))]
    assert sorted(v[0] for _, _, v in forces) == [-1.0, 0.0, 10.0, 20.0, 30.0, 40.0]
    joints = _scalar_rows([c for c in by_entity["/metrics/joints/position"] if not c.is_static])
    assert [t for t, _, _ in joints] == [0, 1, 2, 3, 4]
    assert np.allclose([v for _, _, v in joints], [[0.1 * t, -0.2 * t] for t in range(5)])  # one value per series per row


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the .part file of a run not closed yet: no footer, by design
def test_a_flush_sends_the_buffered_rows_so_a_killed_run_keeps_them(tmp_path: Path) -> None:
    out = tmp_path / "killed.rrd"
    rec = RerunRecorder(out, world_name="killed", seed=0, compact=False)
    try:
        for tick in range(3):
            rec.set_time(tick, tick / 30.0)
            rec.log_tick_time(1.0 + tick)
        rec.flush()  # what the periodic flush does: the .part file now holds the rows, with no close
        chunks = read_chunks_by_entity(rec.partial_path)
        assert [v[0] for v in column_values(chunks["/bt/stats"], "ticks")] == [1, 2, 3]
        assert [v for _, _, v in _scalar_rows(chunks["/metrics/timing/tick_ms"])] == [[1.0], [2.0], [3.0]]
    finally:
        rec.close()


def test_rows_past_the_buffer_bound_are_sent_before_any_flush(tmp_path: Path, monkeypatch) -> None:
    from app.telemetry import recorder as recorder_module

    monkeypatch.setattr(recorder_module, "MAX_BUFFERED_ROWS", 4)
    out = tmp_path / "bound.rrd"
    rec = RerunRecorder(out, world_name="bound", seed=0, compact=False)
    try:
        sent = []
        monkeypatch.setattr(rec._rec, "send_columns", lambda path, **kw: sent.append(path))
        for tick in range(9):
            rec.set_time(tick, tick / 30.0)
            rec.log_scalar("x", float(tick))
        assert sent == ["/metrics/x", "/metrics/x"]  # rows 1-4 and 5-8; the ninth waits for the flush
        assert rec._buffered == 1
    finally:
        monkeypatch.undo()
        rec.close()
