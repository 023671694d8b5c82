"""What a task's recording must hold, read from the README's "Opening a recording" table, so the
README and the recordings cannot drift apart.

:func:`assert_task_recording` reads a recording back and asserts every entity path the README lists
for the task, the task blueprint's view names, the annotation context's classes and, given the
number of pushes, one histogram row per push.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path

from app.telemetry import view_names
from app.telemetry.readback import read_annotation_labels, read_blueprint_names, read_rows

README = Path(__file__).resolve().parents[1] / "README.md"
_ROW = re.compile(r"^\|\s*(?P<paths>`[^|]+`)\s*\|\s*(?P<tasks>[a-z, ]+)\s*\|")
CLASSES = {"candidate", "confirmed", "excluded", "background", "object", "hypothesis 0"}
HISTOGRAMS = ("/histograms/accumulated", "/histograms/snapshot", "/histograms/color")


def column_values(chunks: list, suffix: str) -> list:
    """Every row's value of the column whose name ends in ``suffix``, over ``chunks`` (read-back recording chunks)."""
    values: list = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n.endswith(suffix)]
        assert names, f"no column ending in {suffix!r} in {batch.schema.names}"
        values.extend(batch.column(names[0]).to_pylist())
    return values


def _expand(pattern: str) -> list[str]:
    """``/a/{b,c}/d`` -> ``/a/b/d``, ``/a/c/d`` (every brace group)."""
    parts = re.split(r"\{([^}]*)\}", pattern)
    choices = [[p] if i % 2 == 0 else p.split(",") for i, p in enumerate(parts)]
    return ["".join(c) for c in itertools.product(*choices)]


def readme_entities(task: str) -> list[str]:
    """Entity path patterns the README lists for ``task`` (``all`` rows included)."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Opening a recording", 1)[1].split("\n## ", 1)[0]
    out: list[str] = []
    for line in section.splitlines():
        match = _ROW.match(line)
        if match is None:
            continue
        tasks = {t.strip() for t in match["tasks"].split(",")}
        if task in tasks or "all" in tasks:
            for path in re.findall(r"`([^`]+)`", match["paths"]):
                out.extend(_expand(path))
    return out


def _present(pattern: str, paths: set[str]) -> bool:
    """Whether ``pattern`` (a path, or one with a ``<placeholder>`` or a trailing ``...``) has data."""
    cut = min((i for i in (pattern.find("<"), pattern.find("...")) if i >= 0), default=-1)
    if cut < 0:
        return pattern in paths or any(p.startswith(pattern + "/") for p in paths)
    prefix = pattern[:cut]
    return any(p.startswith(prefix) and len(p) > len(prefix) for p in paths)


def assert_task_recording(recording: Path, task: str, pushes: int = 0) -> None:
    """The recording of ``task`` holds what the README promises (see the module docstring)."""
    rows = read_rows(recording)
    paths = set(rows)
    expected = readme_entities(task)
    assert expected, f"the README lists no entity for {task!r}"
    missing = [p for p in expected if not _present(p, paths)]
    assert not missing, f"{task}: README paths missing from {recording}: {missing}"
    views = set(view_names(task))
    assert views <= read_blueprint_names(recording), f"{task}: views missing: {views - read_blueprint_names(recording)}"
    assert CLASSES <= read_annotation_labels(recording), "the annotation context names the point classes"
    for histogram in HISTOGRAMS if pushes else ():
        assert rows.get(histogram, 0) >= pushes, f"{histogram}: {rows.get(histogram, 0)} rows for {pushes} pushes"
