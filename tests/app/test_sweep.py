"""``xperience sweep``: the grid is drawn and validated before anything runs; a small grid on two workers."""

from __future__ import annotations

import csv
import json

import pytest

from app.bench.sweep import parse_seeds, parse_setting, sweep_tasks
from app.cli import main
from app.world import WORLDS_DIR, WorldFileError

TABLETOP = WORLDS_DIR / "tabletop.toml"


def test_seeds_and_settings_parse_and_name_their_option_when_wrong():
    assert parse_seeds("3:6") == [3, 4, 5] and parse_seeds("7") == [7] and parse_seeds(None) is None
    assert parse_setting("params.gaze.gain=0.5,1") == ("params.gaze.gain", [0.5, 1])
    assert parse_setting('params.reach.skill="a",b') == ("params.reach.skill", ["a", "b"])
    for bad in ("5:5", "a:b", "-1"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)
    with pytest.raises(ValueError, match="--set"):
        parse_setting("params.gaze.gain")


def test_the_grid_is_every_world_seed_and_value_and_a_bad_value_stops_it_before_any_run():
    tasks = sweep_tasks([TABLETOP], [0, 1], [("params.gaze.gain", [0.5, 0.9]), ("params.gaze.tolerance_deg", [1.0, 2.0])])
    assert len(tasks) == 8 and len({t.key for t in tasks}) == 8
    run = tasks[-1].spec
    assert run.seed == 1 and run.world.seed == 1 and run.world.params.gaze.gain == 0.9 and run.world.params.gaze.tolerance_deg == 2.0
    with pytest.raises(WorldFileError, match="gain"):
        sweep_tasks([TABLETOP], None, [("params.gaze.gain", [0.5, 7.0])])  # gain <= 1
    assert main(["sweep", str(TABLETOP), "--set", "params.gaze.no_such_key=1"]) == 2


@pytest.mark.sim
def test_a_small_sweep_on_two_workers_writes_a_row_per_run_as_json_and_csv(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    code = main(["sweep", str(TABLETOP), "--seeds", "0:2", "--set", "params.gaze.gain=0.9", "--workers", "2", "--json", str(out)])
    assert code == 0, capsys.readouterr()
    document = json.loads(out.read_text())
    assert [r["seed"] for r in document["runs"]] == [0, 1] and all(r["status"] == "SUCCESS" for r in document["runs"])
    assert document["campaign"]["workers"] == 2 and document["campaign"]["errors"] == 0 and document["versions"]["numpy"]
    assert document["runs"][0]["params.gaze.gain"] == 0.9 and "fixated_object" in document["runs"][0]
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert [r["run"] for r in rows] == [r["run"] for r in document["runs"]]
    assert not list(tmp_path.glob("*.rrd")), "no recording unless --record-dir"
