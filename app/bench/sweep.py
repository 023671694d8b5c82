"""``xperience sweep WORLD... [--seeds A:B] [--set KEY=V1,V2,...]``: a grid of runs as one campaign.

The grid is every world file x every seed x every combination of the ``--set`` values (a dotted key
of the world file, e.g. ``params.reach.track_every_ticks=1,3``). Each run is a world model built
and validated here, before anything runs (a bad key or value stops the sweep with exit status 2),
and run without a recording unless ``--record-dir`` is given; the table lists each run's status and
task figures, and the JSON and a CSV beside it hold them all.
"""

from __future__ import annotations

import copy
import csv
import itertools
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from app.bench.campaign import Backend, CampaignResult, Outcome, Task, package_versions, run_campaign
from app.coaching import ensure_task_skills
from app.run import run_world
from app.world import World, load_world, parse_world

#: Summary keys that describe a run rather than measure it (not figures in the table).
RUN_KEYS = ("status", "task", "world", "seed", "recording", "final_object_poses", "error")


@dataclass(frozen=True)
class SweepRun:
    """One run of the grid: the world file it came from, its seed, the values set and the resulting world."""

    name: str  # also its task key and its recording's name
    world_path: Path
    seed: int
    settings: dict[str, Any]
    world: World


@dataclass(frozen=True)
class SweepInputs:
    record_dir: Path | None = None


def parse_seeds(text: str | None) -> list[int] | None:
    """``"A:B"`` -> seeds A, A+1, ..., B-1 (as Python's range); ``"N"`` -> [N]; None -> None (each world's own seed)."""
    if text is None:
        return None
    try:
        if ":" in text:
            first, last = (int(v) for v in text.split(":", 1))
            seeds = list(range(first, last))
        else:
            seeds = [int(text)]
    except ValueError:
        raise ValueError(f"--seeds: expected A:B (seeds A to B-1) or N, got {text!r}") from None
    if not seeds or min(seeds) < 0 or max(seeds) >= 2**32:
        raise ValueError(f"--seeds: expected a non-empty range within [0, 2^32), got {text!r}")
    return seeds


def _value(text: str) -> Any:
    """A TOML value (``3``, ``0.5``, ``true``, ``"left"``); a bare word stays a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_setting(text: str) -> tuple[str, list[Any]]:
    """``"params.group.key=v1,v2"`` -> ("params.group.key", [v1, v2])."""
    key, sep, values = text.partition("=")
    if not sep or not key.strip() or not values.strip():
        raise ValueError(f"--set: expected KEY=V1,V2,... (e.g. params.reach.track_every_ticks=1,3), got {text!r}")
    return key.strip(), [_value(v.strip()) for v in values.split(",")]


def _set(doc: dict[str, Any], dotted: str, value: Any) -> None:
    *tables, leaf = dotted.split(".")
    for name in tables:
        doc = doc.setdefault(name, {})
        if not isinstance(doc, dict):
            raise ValueError(f"--set {dotted}: {name} is not a table")
    doc[leaf] = value


def _label(value: Any) -> str:
    return str(value).replace(" ", "")


def sweep_tasks(worlds: list[Path], seeds: list[int] | None, settings: list[tuple[str, list[Any]]]) -> list[Task]:
    """The grid, drawn up front: every world x seed x combination of the settings, each validated into a world model."""
    tasks = []
    keys = [key for key, _ in settings]
    for world_path in worlds:
        load_world(world_path)  # the file itself first: one clear message for a bad file
        doc = tomllib.loads(Path(world_path).read_text(encoding="utf-8"))
        for seed in seeds if seeds is not None else [doc.get("seed", 0)]:
            for values in itertools.product(*(vs for _, vs in settings)):
                data = copy.deepcopy(doc)
                data["seed"] = seed
                chosen = dict(zip(keys, values))
                for key, value in chosen.items():
                    _set(data, key, value)
                name = "-".join([Path(world_path).stem, f"seed{seed}", *(f"{k.split('.')[-1]}={_label(v)}" for k, v in chosen.items())])
                world = parse_world(data, f"{world_path} ({name})")
                tasks.append(Task(name, SweepRun(name, Path(world_path), int(seed), chosen, world)))
    return tasks


def run_sweep_task(inputs: SweepInputs, run: SweepRun) -> dict[str, Any]:
    """A campaign task: one world of the grid, without a recording unless asked; its summary."""
    out = None
    if inputs.record_dir is not None:
        out = inputs.record_dir / f"{run.name}.rrd"
    summary = run_world(run.world_path, out, world=run.world, record=out is not None).summary
    return {k: v for k, v in summary.items() if k != "final_object_poses"}


def sweep_rows(tasks: list[Task], result: CampaignResult) -> list[dict[str, Any]]:
    """One row per run: its key, world, seed, the values set, its status and its figures (an error for a run that raised)."""
    done = result.by_key()
    rows = []
    for task in tasks:
        run: SweepRun = task.spec
        row: dict[str, Any] = {"run": task.key, "world": str(run.world_path), "seed": run.seed, **run.settings}
        outcome = done.get(task.key)
        if outcome is None:
            row["status"] = "NOT RUN"
        elif not outcome.ok():
            row.update(status="ERROR", error=(outcome.error or "").splitlines()[0])
        else:
            row.update({"status": outcome.value.get("status")},
                       **{k: v for k, v in outcome.value.items() if k not in RUN_KEYS})
            if outcome.value.get("error"):
                row["error"] = outcome.value["error"]
        if outcome is not None:
            row["cpu_s"] = round(outcome.cpu_s, 2)
        rows.append(row)
    return rows


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """The rows' scalar columns as CSV (nested figures are in the JSON), written through a temporary file and a rename."""
    columns: list[str] = []
    for row in rows:
        for key, value in row.items():
            if key not in columns and not isinstance(value, (dict, list)):
                columns.append(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: v for k, v in row.items() if k in columns})
    tmp.replace(path)


def run_sweep(worlds: list[Path], seeds: list[int] | None, settings: list[tuple[str, list[Any]]], backend: Backend,
              record_dir: Path | None = None, partial: Path | None = None, resume: bool = False,
              progress: Callable[[str], None] | None = None, coach_progress: Callable[[str], None] | None = None
              ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Build the grid, coach what its worlds lack, run it as one campaign; the rows and the JSON document.

    Raises
    ------
    app.world.WorldFileError
        For a bad world file or a ``--set`` the schema rejects, before anything runs.
    """
    tasks = sweep_tasks(worlds, seeds, settings)
    for world_path in dict.fromkeys(worlds):  # each world file's skills once, before the workers need them
        ensure_task_skills(load_world(world_path), world_path, coach_progress)

    def line(outcome: Outcome, done: int, total: int) -> str:
        status = outcome.value.get("status") if outcome.ok() else "ERROR " + (outcome.error or "").splitlines()[0]
        return f"{outcome.key} ({done}/{total}): {status}, {outcome.wall_s:.1f} s wall"

    result = run_campaign("sweep", tasks, run_sweep_task, SweepInputs(record_dir), backend, partial, resume,
                          None if progress is None else lambda o, d, t: progress(line(o, d, t)))
    rows = sweep_rows(tasks, result)
    document = {"worlds": [str(w) for w in worlds], "seeds": seeds, "settings": {k: v for k, v in settings}, "runs": rows,
                "campaign": result.summary(), "versions": package_versions()}
    return rows, document

