"""Read a recording back (tests, summaries) and verify it with the ``rerun`` CLI."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from rerun.chunk import RrdReader

__all__ = ["read_annotation_labels", "read_blueprint_names", "read_entity_paths", "read_chunks_by_entity", "read_rows",
           "rerun_cli", "verify_recording"]


def read_entity_paths(rrd_path: str | Path, *, include_static: bool = True) -> set[str]:
    """Entity paths holding data in the recording(s) of ``rrd_path`` (blueprints excluded)."""
    return set(read_chunks_by_entity(rrd_path, include_static=include_static))


def read_chunks_by_entity(rrd_path: str | Path, *, include_static: bool = True) -> dict[str, list]:
    """Chunks of the recording grouped by entity path, as ``rerun.chunk.Chunk`` objects."""
    out: dict[str, list] = defaultdict(list)
    for chunk in RrdReader(Path(rrd_path)).stream():
        if chunk.is_empty or (chunk.is_static and not include_static):
            continue
        out[str(chunk.entity_path)].append(chunk)
    return dict(out)


def read_rows(rrd_path: str | Path) -> dict[str, int]:
    """Rows (logged time points, static ones included) per entity path."""
    return {path: sum(c.num_rows for c in chunks) for path, chunks in read_chunks_by_entity(rrd_path).items()}


def read_times(rrd_path: str | Path, entity: str, timeline: str = "sim_time") -> list[float]:
    """The times (sorted; seconds for a duration timeline, else the raw values) at which ``entity`` was logged."""
    times: list[float] = []
    for chunk in read_chunks_by_entity(rrd_path, include_static=False).get(entity, []):
        batch = chunk.to_record_batch()
        if timeline not in batch.schema.names:
            continue
        column = batch.column(timeline)
        values = column.cast("int64").to_pylist() if str(column.type).startswith("duration") else column.to_pylist()
        scale = 1e-9 if str(column.type).startswith("duration") else 1.0
        times.extend(scale * float(v) for v in values if v is not None)
    return sorted(times)


def read_blueprint_names(rrd_path: str | Path) -> set[str]:
    """Names of the views and containers of the blueprint(s) stored in the recording."""
    reader = RrdReader(Path(rrd_path))
    names: set[str] = set()
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            for column in batch.schema.names:
                if column.endswith(":display_name"):
                    for value in batch.column(column).to_pylist():
                        names.update(v for v in (value if isinstance(value, list) else [value]) if v)
    return names


def read_annotation_labels(rrd_path: str | Path, entity: str = "/") -> set[str]:
    """Class labels of the (last) annotation context at ``entity``."""
    labels: set[str] = set()
    for chunk in read_chunks_by_entity(rrd_path).get(entity, []):
        batch = chunk.to_record_batch()
        for column in batch.schema.names:
            if column.endswith("AnnotationContext:context"):
                rows = [r for r in batch.column(column).to_pylist() if r]
                if rows:
                    labels = {entry["class_description"]["info"]["label"] for entry in rows[-1][0]}
    return labels


def rerun_cli() -> list[str]:
    """The command that runs the installed ``rerun`` CLI: the binary next to the interpreter,
    else ``python -m rerun``."""
    exe = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "rerun"]


def verify_recording(rrd_path: str | Path, *, check_footers: bool = True, timeout_s: float = 120.0) -> tuple[bool, str]:
    """Run ``rerun rrd verify [--check-footers false] <rrd>``; returns (passed, CLI output)."""
    path = Path(rrd_path)
    if not path.is_file():
        return False, f"no such file: {path}"
    cmd = [*rerun_cli(), "rrd", "verify", "--check-footers", "true" if check_footers else "false", str(path)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"{' '.join(cmd)}: {exc}"
    output = (proc.stdout + proc.stderr).strip()
    return proc.returncode == 0, output
