"""World files: every shipped world validates; malformed ones give one line naming the field, exit 2."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli import main
from app.world import WORLDS_DIR, WorldFileError, load_world, parse_world, shipped_worlds

SHIPPED = sorted(WORLDS_DIR.glob("*.toml"))
TABLETOP = tomllib.loads((WORLDS_DIR / "tabletop.toml").read_text())


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_world_validates(path: Path):
    world = load_world(path)
    assert world.description
    assert main(["validate", str(path)]) == 0


def test_worlds_lists_each_shipped_world_with_its_description(capsys):
    assert main(["worlds"]) == 0
    out = capsys.readouterr().out
    for path, description in shipped_worlds():
        assert path.stem in out and description in out
        assert not description.startswith("INVALID")


def _set(document: dict, dotted: str, value) -> dict:
    """A copy of ``document`` with ``dotted`` (``objects.2.size``) set to ``value``."""
    doc = copy.deepcopy(document)
    node = doc
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node[int(part)] if part.isdigit() else node.setdefault(part, {})
    last = parts[-1]
    if last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return doc


MALFORMED = [
    ("objects.2.size", [0.1, -0.2, 0.04], "objects[2].size: expected 3 lengths in metres within [0.005, 0.5]"),
    ("objects.0.size", [0.1, 0.2], "objects[0].size: expected 3 lengths in metres within [0.005, 0.5]"),
    ("objects.1.shape", "cone", "objects[1].shape: unknown shape 'cone'"),
    ("objects.1.radius", 0.0, "objects[1].radius"),
    ("objects.0.position", [5.0, 5.0], "objects[0].position"),
    ("objects.0.mass", float("nan"), "objects[0].mass: expected a finite number"),
    ("objects.0.colour", [1, 0, 0], "objects[0].colour: unknown key"),
    ("robot.home_left", [0.0] * 6, "robot.home_left: expected 7 joint angles"),
    ("robot.stereo.width_px", "wide", "robot.stereo.width_px"),
    ("robot.stereo.baseline", -0.09, "robot.stereo.baseline"),
    ("task.name", "dance", "task.name: unknown task 'dance'"),
    ("run.tick_hz", 0, "run.tick_hz"),
    ("params.gaze.tolerance_deg", -2.0, "params.gaze.tolerance_deg"),
    ("params.gaze.tolerence_deg", 2.0, "params.gaze.tolerence_deg: unknown key"),
    ("table.size", [0.6, float("inf")], "table.size[1]: expected a finite number"),
    ("table.size", [0.6, -1.0], "table.size: expected 2 lengths in metres within [0.2, 3]"),
    ("seed", -1, "seed"),
]


@pytest.mark.parametrize("field,value,message", MALFORMED, ids=[f"{m[0]}={m[1]}" for m in MALFORMED])
def test_malformed_world_exits_2_with_one_line_naming_the_field(tmp_path, capsys, field, value, message):
    path = tmp_path / "x.toml"
    path.write_text(tomli_w.dumps(_set(TABLETOP, field, value)))
    (tmp_path / "robots").symlink_to(WORLDS_DIR / "robots")
    before = set(tmp_path.iterdir())
    assert main(["run", str(path), "--out", str(tmp_path / "out.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: ")
    assert message in err
    assert set(tmp_path.iterdir()) == before, "nothing may be written for a bad world"
    assert main(["validate", str(path)]) == 2


def test_not_toml_and_missing_file_are_one_line_errors(tmp_path, capsys):
    path = tmp_path / "broken.toml"
    path.write_text("seed = [1,\n")
    assert main(["validate", str(path)]) == 2
    assert "invalid TOML" in capsys.readouterr().err
    assert main(["validate", str(tmp_path / "absent.toml")]) == 2
    assert "no such world file" in capsys.readouterr().err


def test_overrides_out_of_range_are_rejected_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "rec.rrd"
    assert main(["run", str(WORLDS_DIR / "tabletop.toml"), "--max-sim-s", "nan", "--out", str(out)]) == 2
    assert "--max-sim-s" in capsys.readouterr().err
    assert main(["run", str(WORLDS_DIR / "tabletop.toml"), "--seed", "-3", "--out", str(out)]) == 2
    assert "--seed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_defaults_come_from_the_seed():
    world = parse_world({"description": "minimal"})
    assert world.robot.stereo.baseline == pytest.approx(0.09)  # the Karlsruhe head's 9 cm
    assert world.run.tick_hz == pytest.approx(30.0)  # the camera rate
    assert world.params.control.control_hz == pytest.approx(1000.0)
    assert world.params.gaze.tolerance_deg == pytest.approx(2.0)


_toml_scalars = st.one_of(
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.booleans(),
)
_toml_values = st.recursive(
    _toml_scalars,
    lambda children: st.one_of(st.lists(children, max_size=4), st.dictionaries(st.text(max_size=6), children, max_size=4)),
    max_leaves=12,
)
_known_keys = st.sampled_from(["seed", "objects", "robot", "table", "task", "run", "params", "description", "floor_color"])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.dictionaries(st.one_of(_known_keys, st.text(max_size=6)), _toml_values, max_size=6))
def test_random_junk_never_raises_anything_but_a_one_line_world_error(data):
    try:
        parse_world(data, "junk.toml")
    except WorldFileError as error:
        text = str(error)
        assert text.startswith("junk.toml: ") and "\n" not in text


@settings(max_examples=100, deadline=None)
@given(field=st.sampled_from([m[0] for m in MALFORMED]), junk=_toml_values)
def test_junk_in_any_known_field_never_raises_anything_but_a_world_error(field, junk):
    try:
        parse_world(_set(TABLETOP, field, junk), "junk.toml")
    except WorldFileError as error:
        assert "\n" not in str(error)
