"""Hostile world files and options: each is refused with exit status 2, one line on standard error, nothing written.

The validation cases call ``app.cli.main`` in-process (the CLI's startup cost paid once); a
representative subset runs the real command line in a child process, where the pybullet banner and
any traceback would show.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomli_w

from app.cli import main
from tests.app.faults.conftest import WORLDS, listing, run_cli

TABLETOP = tomllib.loads((WORLDS / "tabletop.toml").read_text(encoding="utf-8"))
REACH = tomllib.loads((WORLDS / "reach_static.toml").read_text(encoding="utf-8"))
UPPER_BODY = (WORLDS / "robots" / "xperience_upper_body.urdf").read_text(encoding="utf-8")


def _set(doc: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    doc = copy.deepcopy(doc)
    *parents, leaf = dotted.split(".")
    node: Any = doc
    for part in parents:
        node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
    if isinstance(node, list):
        node[int(leaf)] = value
    else:
        node[leaf] = value
    return doc


def _urdf_without(text: str, joint: str) -> str:
    start = text.index(f'<joint name="{joint}"')
    return text[:start] + text[text.index("</joint>", start) + len("</joint>"):]


# (case id, world document or raw bytes, extra files {name: text}, text expected in the error)
SCHEMA_CASES = [
    ("huge box", _set(TABLETOP, "objects.0.size", [1e6, 0.1, 0.1]), "objects[0].size"),
    ("tiny box", _set(TABLETOP, "objects.0.size", [1e-9, 0.1, 0.1]), "objects[0].size"),
    ("negative size", _set(TABLETOP, "objects.0.size", [0.1, -0.1, 0.1]), "objects[0].size"),
    ("nan size", _set(TABLETOP, "objects.0.size", [float("nan"), 0.1, 0.1]), "objects[0].size"),
    ("inf size", _set(TABLETOP, "objects.0.size", [float("inf"), 0.1, 0.1]), "objects[0].size"),
    ("size of 2", _set(TABLETOP, "objects.0.size", [0.1, 0.1]), "objects[0].size"),
    ("size of strings", _set(TABLETOP, "objects.0.size", ["a", "b", "c"]), "objects[0].size"),
    ("boolean size", _set(TABLETOP, "objects.0.size", [True, 0.1, 0.1]), "objects[0].size[0]: expected a number"),
    ("mass 1e-300", _set(TABLETOP, "objects.0.mass", 1e-300), "objects[0].mass"),
    ("mass zero", _set(TABLETOP, "objects.0.mass", 0.0), "objects[0].mass"),
    ("mass 1e6", _set(TABLETOP, "objects.0.mass", 1e6), "objects[0].mass"),
    ("boolean mass", _set(TABLETOP, "objects.0.mass", True), "expected a number"),
    ("tiny table", _set(TABLETOP, "table.size", [1e-9, 1e-9]), "table.size"),
    ("huge table", _set(TABLETOP, "table.size", [1e6, 1.0]), "table.size"),
    ("table height true", _set(TABLETOP, "table.height", True), "table.height: expected a number, got the boolean true"),
    ("table height string", _set(TABLETOP, "table.height", "high"), "table.height"),
    ("table far away", _set(TABLETOP, "table.position", [1e6, 0.0]), "table.position"),
    ("thin table", _set(TABLETOP, "table.thickness", 1e-9), "table.thickness"),
    ("box overhangs", _set(TABLETOP, "objects.0.position", [0.62 + 0.3 - 0.01, -0.08]), "overhangs the table top"),
    ("object off the table", _set(TABLETOP, "objects.0.position", [3.0, 0.0]), "off the table top"),
    ("cylinder overhangs", _set(TABLETOP, "objects.1.position", [0.62, 0.5 - 0.01]), "overhangs the table top"),
    ("boxes overlap", _set(TABLETOP, "objects.1.position", [0.58, -0.08]), "overlaps objects[0]"),
    ("same spot", _set(_set(TABLETOP, "objects.2.position", [0.58, -0.08]), "objects.2.yaw_deg", 15.0), "overlaps objects[0]"),
    ("duplicate names", _set(TABLETOP, "objects.1.name", TABLETOP["objects"][0]["name"]), "duplicate name"),
    ("bad object name", _set(TABLETOP, "objects.0.name", "a/b"), "objects[0].name"),
    ("long object name", _set(TABLETOP, "objects.0.name", "n" * 65), "objects[0].name"),
    ("unknown shape", _set(TABLETOP, "objects.0.shape", "sphere"), "objects[0].shape"),
    ("missing shape", {**TABLETOP, "objects": [{k: v for k, v in TABLETOP["objects"][0].items() if k != "shape"}]}, "shape"),
    ("unknown key", _set(TABLETOP, "table.colour", [1, 0, 0]), "table.colour: unknown key"),
    ("unknown top key", _set(TABLETOP, "gravity", 9.81), "gravity: unknown key"),
    ("unknown task", _set(TABLETOP, "task.name", "dance"), "unknown task"),
    ("reach without object", {**_set(REACH, "objects", []), "events": []}, "task reach needs an object"),
    ("explore without object", _set(_set(TABLETOP, "objects", []), "task.name", "explore"), "task explore needs an object"),
    ("move unknown object", _set(TABLETOP, "events", [{"kind": "move_object", "object": "ghost", "start_s": 1.0,
                                                          "duration_s": 1.0, "displacement_m": [0.0, 0.01]}]), "no object named"),
    ("push on missing link", _set(TABLETOP, "events", [{"kind": "push", "start_s": 1.0, "duration_s": 0.5, "link": "tail",
                                                           "displacement_m": [0.0, 0.1, 0.0]}]), "no (movable) link 'tail'"),
    ("push on root link", _set(TABLETOP, "events", [{"kind": "push", "start_s": 1.0, "duration_s": 0.5, "link": "torso",
                                                        "displacement_m": [0.0, 0.1, 0.0]}]), "no (movable) link"),
    ("push far", _set(TABLETOP, "events", [{"kind": "push", "start_s": 1.0, "duration_s": 0.5,
                                               "displacement_m": [0.0, 1e9, 0.0]}]), "events[0].displacement_m"),
    ("unknown event", _set(TABLETOP, "events", [{"kind": "explode", "start_s": 1.0}]), "events[0].kind"),
    ("huge max_sim_s", _set(TABLETOP, "run.max_sim_s", 1e9), "run.max_sim_s"),
    ("negative max_sim_s", _set(TABLETOP, "run.max_sim_s", -1.0), "run.max_sim_s"),
    ("tick above control", _set(TABLETOP, "params.control.control_hz", 10.0), "params.control"),
    ("seed negative", _set(TABLETOP, "seed", -1), "seed"),
    ("seed huge", _set(TABLETOP, "seed", 2**40), "seed"),
    ("long description", _set(TABLETOP, "description", "d" * 5000), "description"),
    ("empty description", _set(TABLETOP, "description", ""), "description"),
    ("long urdf path", _set(TABLETOP, "robot.urdf", "robots/" + "x" * 5000 + ".urdf"), "robot.urdf"),
    ("long urdf part", _set(TABLETOP, "robot.urdf", "robots/" + "x" * 300 + ".urdf"), "robot.urdf: path too long"),
    ("missing urdf", _set(TABLETOP, "robot.urdf", "robots/none.urdf"), "robot.urdf"),
    ("urdf is a folder", _set(TABLETOP, "robot.urdf", "robots"), "robot.urdf"),
    ("long param string", _set(TABLETOP, "params.reach.skill", "s" * 5000), "longer than 1024 characters"),
    ("colour out of range", _set(TABLETOP, "floor_color", [2.0, 0.0, 0.0]), "floor_color"),
    ("posture out of range", _set(TABLETOP, "robot.home_left", [9.0] * 7), "robot.home_left"),
    ("stereo near beyond far", _set(_set(TABLETOP, "robot.stereo.near", 6.0), "robot.stereo.far", 5.0), "near must be below far"),
    ("image too wide", _set(TABLETOP, "robot.stereo.width_px", 100000), "robot.stereo.width_px"),
    ("carry without partner", _set(_set(TABLETOP, "task.name", "carry"), "robot.urdf", "robots/xperience_mobile.urdf"), "carry"),
    ("carry on fixed robot", _set(_set(_set(TABLETOP, "task.name", "carry"), "carry", {}), "partner", {}), "mobile base"),
    ("too many objects", _set(TABLETOP, "objects", [TABLETOP["objects"][0]] * 33), "objects"),
]
RAW_CASES = [
    ("not toml", b"this is = = not toml", "invalid TOML"),
    ("not utf-8", b"description = \"\xff\xfe\"\n", "not a UTF-8 text file"),
    ("empty file", b"", "description: required key is missing"),
    ("deep arrays", b"description = 'x'\nseed = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested"),
    ("deep tables", b"description = 'x'\nparams = " + b"{a = " * 200 + b"1" + b"}" * 200 + b"\n", "params"),
    ("binary", bytes(range(256)) * 4, "UTF-8"),
]
URDF_CASES = [
    ("urdf not xml", "this is not xml", "not a URDF file (XML error"),
    ("urdf not a robot", "<sdf><model/></sdf>", "root element is <sdf>"),
    ("urdf without arm joints", _urdf_without(UPPER_BODY, "left_iiwa_joint_3"), "lacks the joint 'left_iiwa_joint_3'"),
    ("urdf without head", _urdf_without(UPPER_BODY, "head_pan"), "lacks the joint 'head_pan'"),
    ("urdf without palm", UPPER_BODY.replace('link="right_palm"', 'link="right_paw"').replace('name="right_palm"', 'name="right_paw"'),
     "lacks the link 'right_palm'"),
]


def _expect_refused(argv: list[str], folder: Path, expected: str, capsys) -> None:
    before = listing(folder)
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("error: "), captured.err
    assert expected in captured.err, captured.err
    assert listing(folder) == before, "nothing is written"


@pytest.mark.parametrize("case, doc, expected", SCHEMA_CASES, ids=[c[0] for c in SCHEMA_CASES])
def test_hostile_world_document(tmp_path, capsys, case, doc, expected):
    path = tmp_path / "w.toml"
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "out" / "r.rrd")]):
        _expect_refused(command, tmp_path, expected, capsys)


@pytest.mark.parametrize("case, raw, expected", RAW_CASES, ids=[c[0] for c in RAW_CASES])
def test_hostile_world_bytes(tmp_path, capsys, case, raw, expected):
    path = tmp_path / "w.toml"
    path.write_bytes(raw)
    _expect_refused(["run", str(path), "--out", str(tmp_path / "r.rrd")], tmp_path, expected, capsys)


@pytest.mark.parametrize("case, urdf, expected", URDF_CASES, ids=[c[0] for c in URDF_CASES])
def test_hostile_robot_model(tmp_path, capsys, case, urdf, expected):
    (tmp_path / "bad.urdf").write_text(urdf, encoding="utf-8")
    path = tmp_path / "w.toml"
    path.write_text(tomli_w.dumps(_set(TABLETOP, "robot.urdf", "bad.urdf")), encoding="utf-8")
    _expect_refused(["run", str(path), "--out", str(tmp_path / "r.rrd")], tmp_path, expected, capsys)


OPTION_CASES = [
    (["--max-sim-s", "1e9"], "--max-sim-s"),
    (["--max-sim-s", "0"], "--max-sim-s"),
    (["--max-sim-s", "nan"], "--max-sim-s"),
    (["--max-sim-s=-inf"], "--max-sim-s"),
    (["--seed", "-3"], "--seed"),
    (["--seed", str(2**33)], "--seed"),
    (["--seed", "x"], "invalid int value"),
]


@pytest.mark.parametrize("options, expected", OPTION_CASES, ids=[" ".join(o) for o, _ in OPTION_CASES])
def test_hostile_options(tmp_path, capsys, options, expected):
    argv = ["run", str(WORLDS / "tabletop.toml"), "--out", str(tmp_path / "r.rrd"), *options]
    if expected == "invalid int value":  # argparse's own error: a SystemExit(2) with one line
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and expected in err
        assert listing(tmp_path) == {}
        return
    _expect_refused(argv, tmp_path, expected, capsys)


def test_long_world_file_name_and_missing_file(tmp_path, capsys):
    _expect_refused(["validate", str(tmp_path / ("w" * 300 + ".toml"))], tmp_path, "path too long", capsys)
    _expect_refused(["run", str(tmp_path / "absent.toml")], tmp_path, "no such world file", capsys)
    _expect_refused(["validate", str(tmp_path)], tmp_path, "no such world file", capsys)


def test_a_world_outside_worlds_finds_the_shipped_robot(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text(tomli_w.dumps(TABLETOP), encoding="utf-8")
    assert main(["validate", str(path)]) == 0
    assert capsys.readouterr().out.startswith("ok: ")


@pytest.mark.sim
def test_the_real_command_line_refuses_in_one_line(tmp_path):
    """A child process per kind of refusal: no pybullet banner, no traceback, nothing written."""
    cases = {
        "huge.toml": (tomli_w.dumps(_set(TABLETOP, "objects.0.size", [1e6, 0.1, 0.1])), "objects[0].size"),
        "overlap.toml": (tomli_w.dumps(_set(TABLETOP, "objects.1.position", [0.58, -0.08])), "overlaps"),
        "deep.toml": ("description = 'x'\nseed = " + "[" * 5000 + "]" * 5000 + "\n", "nested"),
        "urdf.toml": (tomli_w.dumps(_set(TABLETOP, "robot.urdf", "huge.toml")), "not a URDF"),
    }
    for name, (text, _) in cases.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    before = listing(tmp_path)
    for name, (_, expected) in cases.items():
        done = run_cli("run", str(tmp_path / name), cwd=tmp_path)
        assert done.returncode == 2, done.stderr
        assert done.stdout == "" and done.stderr.count("\n") == 1 and expected in done.stderr, done.stderr
    done = run_cli("run", str(WORLDS / "tabletop.toml"), "--max-sim-s", "1e9", cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "at most 3600" in done.stderr, done.stderr
    assert listing(tmp_path) == before, "nothing written, not even recordings/"
