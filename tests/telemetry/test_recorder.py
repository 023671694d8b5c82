"""Write a short recording with every kind of telemetry, read it back, verify it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import py_trees
import pytest
import rerun as rr
from py_trees.common import Status

from app.telemetry import (
    ObjectShape,
    RerunRecorder,
    read_chunks_by_entity,
    read_entity_paths,
    recording_id_for,
    sanitize_path,
    verify_recording,
)
from behaviours.ports import ImageFeatures, StereoFrame
from skills.vision.camera import PinholeIntrinsics, StereoCalibration
from tests.recording_checks import column_values

N_TICKS = 6


def _tree() -> py_trees.behaviour.Behaviour:
    return py_trees.composites.Sequence(
        "Main Task",
        memory=True,
        children=[
            py_trees.behaviours.StatusQueue("Gaze", queue=[Status.RUNNING, Status.SUCCESS], eventually=Status.SUCCESS),
            py_trees.behaviours.StatusQueue(
                "Push/left", queue=[Status.RUNNING, Status.FAILURE], eventually=Status.SUCCESS
            ),
            py_trees.behaviours.Success("Done"),
        ],
    )


def _frame(rng: np.random.Generator, t: float) -> StereoFrame:
    cal = StereoCalibration(PinholeIntrinsics.from_vertical_fov(320, 240, 50), 0.09, np.eye(4))
    img = lambda: rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)  # noqa: E731
    return StereoFrame(t, img(), img(), cal)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory, urdf_path: Path) -> dict:
    out = tmp_path_factory.mktemp("rec") / "run.rrd"
    rng = np.random.default_rng(0)
    root = _tree()
    shapes = {
        "red box": ObjectShape.box((0.1, 0.08, 0.06), (1.0, 0.0, 0.0)),
        "can": ObjectShape.cylinder(0.03, 0.12, (0, 0, 255)),
    }
    with RerunRecorder(out, world_name="tabletop", seed=3, jpeg_quality=70, task="look",
                       properties={"world": "worlds/tabletop.toml", "git_revision": "abc1234"}) as rec:
        joints = rec.log_robot_model(urdf_path)
        for tick in range(N_TICKS):
            rec.set_time(tick, tick / 30.0)
            rec.log_robot_state({name: 0.05 * tick for name in joints})
            box = np.eye(4)
            box[:3, 3] = (0.6, 0.01 * tick, 0.78)
            rec.log_objects({"red box": box, "can": np.eye(4)}, shapes if tick == 0 else None)
            root.tick_once()
            rec.log_tree(root)
            rec.log_stereo(_frame(rng, tick / 30.0))
            rec.log_image_features("left", ImageFeatures(rng.uniform(0, 300, (8, 2)), ["confirmed"] * 4 + ["candidate"] * 4))
            rec.log_points("points", rng.normal(size=(30, 3)), ["object"] * 30)
            rec.log_tick_time(0.5 * tick)
            rec.log_blackboard({"/object/name": "box", "/perception/count": tick // 2, "/arm/path": [1.0] * (tick + 1)})
            rec.log_text("run", f"tick {tick}")
        rec.log_table((0.62, 0.0), (0.6, 1.0), 0.72, 0.04, (0.55, 0.42, 0.3))
    return {"path": out, "joints": joints, "recorder": rec}


def test_close_is_idempotent_and_file_verifies(recording: dict) -> None:
    rec: RerunRecorder = recording["recorder"]
    assert rec.closed
    rec.close()
    rec.log_scalar("after_close", 1.0)  # a no-op, not an error
    ok, output = verify_recording(recording["path"])
    assert ok, output


def test_entity_paths(recording: dict) -> None:
    paths = read_entity_paths(recording["path"])
    for expected in (
        "/bt/graph",
        "/bt/graph/labels",
        "/bt/legend",
        "/bt/status/00_Main_Task",
        "/bt/status/01_Gaze",
        "/bt/status/02_Push_left",
        "/bt/status/03_Done",
        "/bt/blackboard",
        "/bt/stats",
        "/log/bt",
        "/log/run",
        "/world/camera/left/image",
        "/world/camera/right/image",
        "/world/camera/left/features",
        "/world/table",
        "/world/camera/left",
        "/world/camera/right",
        "/world/objects/red_box",
        "/world/objects/can",
        "/world/points",
        "/world/robot/joints",
        "/metrics/joints/position",
        "/metrics/timing/tick_ms",
    ):
        assert expected in paths, f"{expected} missing from {sorted(paths)}"
    assert any(p.startswith("/world/robot/") and "visual_geometries" in p for p in paths)
    assert not any("collision_geometries" in p for p in paths)  # never shown, so never stored


def test_joint_transforms_change_over_ticks(recording: dict) -> None:
    chunks = [c for c in read_chunks_by_entity(recording["path"])["/world/robot/joints"] if not c.is_static]
    child = [v[0] for v in column_values(chunks, "child_frame")]
    quats = [tuple(v[0]) for v in column_values(chunks, "quaternion")]
    trans = [tuple(v[0]) for v in column_values(chunks, "translation")]
    assert len(child) == N_TICKS * len(recording["joints"])
    per_frame: dict[str, set] = {}
    for frame, q, t in zip(child, quats, trans):
        per_frame.setdefault(frame, set()).add((q, t))
    # every moving joint got a distinct transform at every tick
    assert all(len(v) == N_TICKS for v in per_frame.values()), {k: len(v) for k, v in per_frame.items()}


def test_robot_root_attached_to_world(recording: dict) -> None:
    chunks = read_chunks_by_entity(recording["path"])["/world/robot/root"]
    assert column_values(chunks, "parent_frame") == [["tf#/world/robot"]]


def test_status_lanes_and_transitions(recording: dict) -> None:
    by_entity = read_chunks_by_entity(recording["path"])
    gaze = column_values([c for c in by_entity["/bt/status/01_Gaze"] if not c.is_static], "state")
    assert [s for row in gaze for s in row] == ["RUNNING", "SUCCESS", "SUCCESS"]  # the last repeated on close: a visible width
    lines = [s for row in column_values(by_entity["/log/bt"], "text") for s in row]
    assert "Gaze: INVALID -> RUNNING" in lines
    assert "Gaze: RUNNING -> SUCCESS" in lines
    levels = dict(zip(lines, [s for row in column_values(by_entity["/log/bt"], "level") for s in row]))
    assert levels["Push/left: RUNNING -> FAILURE"] == "WARN"  # a child's failure: its parent may recover
    assert not any(line.startswith("tick ") for line in lines)  # the timeline says when
    config = [c for c in by_entity["/bt/status/01_Gaze"] if c.is_static]
    assert column_values(config, "values") == [["SUCCESS", "FAILURE", "RUNNING", "INVALID"]]
    # the graph's structure (explicit positions) once, then only its colours when a status changed
    graph = by_entity["/bt/graph"]
    positions = [p for p in column_values(graph, "positions") if p is not None]
    assert len(positions) == 1 and len(positions[0]) == 4
    colors = [c for c in column_values(graph, "colors") if c is not None]
    assert 2 <= len(colors) <= N_TICKS


def test_annotation_context_names_every_class(recording: dict) -> None:
    chunks = read_chunks_by_entity(recording["path"])["/"]
    batch = chunks[-1].to_record_batch()
    name = [n for n in batch.schema.names if n.endswith("context")][0]
    labels = {entry["class_description"]["info"]["label"] for entry in batch.column(name).to_pylist()[0][0]}
    assert {"candidate", "confirmed", "excluded", "background", "hypothesis 0", "hypothesis 5"} <= labels
    ids = column_values(read_chunks_by_entity(recording["path"])["/world/camera/left/features"], "class_ids")
    assert ids and set(ids[0]) == {1, 2}  # candidate, confirmed


def test_blackboard_logs_changed_keys_only(recording: dict) -> None:
    texts = [t for row in column_values(read_chunks_by_entity(recording["path"])["/bt/blackboard"], "text") for t in row]
    assert texts[0].splitlines() == ["/arm/path = list of 1, last 1.0", "/object/name = 'box'", "/perception/count = 0"]
    assert texts[1].splitlines() == ["/arm/path = list of 2, last 1.0"]  # the name and the count did not change
    assert len(texts) == N_TICKS


def test_objects_static_geometry_and_moving_pose(recording: dict) -> None:
    chunks = read_chunks_by_entity(recording["path"])["/world/objects/red_box"]
    assert any(c.is_static for c in chunks)
    temporal = [c for c in chunks if not c.is_static]
    assert len(column_values(temporal, "translation")) == N_TICKS
    can = [c for c in read_chunks_by_entity(recording["path"])["/world/objects/can"] if not c.is_static]
    assert len(column_values(can, "translation")) == 1  # unchanged poses are not re-logged


def test_images_are_jpeg(recording: dict) -> None:
    chunks = read_chunks_by_entity(recording["path"])["/world/camera/left/image"]
    media = column_values(chunks, "media_type")
    assert media and all(m == ["image/jpeg"] for m in media)


def test_deterministic_recording_id() -> None:
    assert recording_id_for("tabletop", 3) == recording_id_for("tabletop", 3)
    assert recording_id_for("tabletop", 3) != recording_id_for("tabletop", 4)


def test_sanitize_path() -> None:
    assert sanitize_path("/hypotheses/0") == "hypotheses/0"
    assert sanitize_path("Push left (arm)") == "Push_left_arm"
    with pytest.raises(ValueError):
        sanitize_path("//")


def test_exception_in_with_block_leaves_valid_file(tmp_path: Path) -> None:
    out = tmp_path / "boom.rrd"
    with pytest.raises(RuntimeError):
        with RerunRecorder(out) as rec:
            for tick in range(3):
                rec.set_time(tick, tick / 30.0)
                rec.log_scalar("x", tick)
            raise RuntimeError("boom")
    ok, output = verify_recording(out)
    assert ok, output
    assert "/log/run" in read_entity_paths(out)  # the abort is logged


def test_uses_no_global_recording(tmp_path: Path) -> None:
    with RerunRecorder(tmp_path / "a.rrd") as rec:
        rec.log_scalar("x", 1.0)
        assert rr.get_global_data_recording() is None
        assert rr.get_thread_local_data_recording() is None


def test_a_live_viewer_that_is_not_there_costs_the_file_nothing(tmp_path: Path) -> None:
    from app.telemetry import LiveViewer

    out = tmp_path / "live.rrd"
    with RerunRecorder(out, task="look", live=LiveViewer(connect="127.0.0.1:1")) as rec:  # nothing listens on port 1
        rec.set_time(0, 0.0)
        rec.log_scalar("x", 1.0)
    ok, output = verify_recording(out)
    assert ok, output
    assert "/metrics/x" in read_entity_paths(out)


def test_recording_name_and_properties(recording: dict) -> None:
    chunks = read_chunks_by_entity(recording["path"])["/__properties/run"]
    assert column_values(chunks, "seed") == [[3]]
    assert column_values(chunks, "task") == [["look"]]
    assert column_values(chunks, "world") == [["worlds/tabletop.toml"]]
    assert column_values(chunks, "git_revision") == [["abc1234"]]


def _image_rows(path: Path) -> list[tuple[int, bytes]]:
    """(tick, JPEG bytes) of every left image row, in tick order."""
    rows = []
    for chunk in read_chunks_by_entity(path)["/world/camera/left/image"]:
        batch = chunk.to_record_batch()
        blob = next(n for n in batch.schema.names if n.endswith("blob"))
        for tick, value in zip(batch.column("tick").to_pylist(), batch.column(blob).to_pylist()):
            rows.append((tick, bytes(value[0])))
    return sorted(rows)


def test_images_encoded_on_the_recorders_thread_are_the_inline_rows(tmp_path: Path) -> None:
    recordings = {}
    for threaded in (False, True):
        rng = np.random.default_rng(5)
        out = tmp_path / f"threaded_{threaded}.rrd"
        with RerunRecorder(out, world_name="tabletop", seed=3, task="look", compact=False, encode_in_thread=threaded) as rec:
            for tick in range(4):
                rec.set_time(tick, tick / 30.0)
                frame = _frame(rng, tick / 30.0)
                rec.log_stereo(frame)
                frame.left[:] = 0  # the caller reuses its array at once: the thread encoded its own copy
        recordings[threaded] = _image_rows(out)
    assert [tick for tick, _ in recordings[True]] == [0, 1, 2, 3]
    assert recordings[True] == recordings[False]
    assert len({jpeg for _, jpeg in recordings[True]}) == 4
