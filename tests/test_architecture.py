"""The house rules, read from the source: layers, rooms of ``app/``, no import circle, no hidden import.

Every ``import`` of every module under ``app/``, ``behaviours/`` and ``skills/`` is read with
:mod:`ast` (function bodies included), so a new upward import, a new circle or an import tucked into
a function fails here, naming the module and the line.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("app", "behaviours", "skills")

#: Third-party packages each layer must never import.
FORBIDDEN = {
    "skills": {"pybullet", "py_trees", "rerun", "app", "behaviours"},
    "behaviours": {"pybullet", "rerun", "app"},
}

#: The rooms of ``app/`` from the top down; a room imports only rooms of its own rank or below.
APP_RANKS = {
    "app.launch": 7,
    "app.cli": 6,
    "app.bench": 5,
    "app.coaching": 4,
    "app.run": 3,
    "app.figures": 2,
    "app.session": 2,
    "app.sim": 1,
    "app.telemetry": 1,
    "app.docs": 1,
    "app.world": 0,
    "app.experience": 0,
    "app.storage": 0,
    "app.params": 0,
    "app.egl_probe": 0,
}

#: Imports that may stay inside a function: optional peers, absent unless their extra is installed.
OPTIONAL_PEERS = {"pyransac3d", "movement_primitives", "pytransform3d", "matplotlib", "ray"}
#: Imports deferred on purpose, by importing module: the console entry starts the EGL probe before app.cli's ~3 s of imports.
DEFERRED_BY_DESIGN = {"app.launch": {"app.cli"}}


@dataclass(frozen=True)
class Import:
    module: str  # the importing module, dotted
    target: str  # the imported module, dotted (a project submodule when the name is one)
    line: int
    in_function: bool
    type_only: bool = False  # under ``if TYPE_CHECKING:``: never executed, so it cannot close a circle


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))}


def _resolve(name: str, modules: dict[str, Path]) -> str:
    """The longest project module that ``name`` names or lies in (``app.sim.build_simulation`` -> ``app.sim``)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        candidate = ".".join(parts[:k])
        if candidate in modules:
            return candidate
    return name


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> list[Import]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    in_function: set[int] = set()
    type_only: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            in_function.update(id(n) for n in ast.walk(node) if isinstance(n, (ast.Import, ast.ImportFrom)))
        if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
            type_only.update(id(n) for n in ast.walk(node) if isinstance(n, (ast.Import, ast.ImportFrom)))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            # a relative import gets a leading dot, which no rule accepts: the project imports absolutely
            prefix = "." * node.level + (node.module or "")
            names = [f"{prefix}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            found.append(Import(module, _resolve(name, modules), node.lineno, id(node) in in_function, id(node) in type_only))
    return found


@pytest.fixture(scope="module")
def graph() -> tuple[dict[str, Path], list[Import]]:
    modules = project_modules()
    edges = [imp for module, path in modules.items() for imp in imports_of(module, path, modules)]
    return modules, edges


def _room(module: str) -> str | None:
    for room in sorted(APP_RANKS, key=len, reverse=True):
        if module == room or module.startswith(room + "."):
            return room
    return None


def test_every_app_module_lives_in_a_ranked_room(graph):
    modules, _ = graph
    homeless = [m for m in modules if m.startswith("app.") and _room(m) is None]
    assert not homeless, f"modules of app/ outside every room of APP_RANKS: {homeless}"


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layers_never_import_upwards_or_the_engines(graph, layer):
    _, edges = graph
    bad = [f"{e.module}:{e.line} imports {e.target}" for e in edges
           if e.module.split(".")[0] == layer and e.target.split(".")[0] in FORBIDDEN[layer]]
    assert not bad, "\n".join(bad)


def test_app_rooms_import_only_their_rank_or_below(graph):
    _, edges = graph
    bad = []
    for e in edges:
        src, dst = _room(e.module), _room(e.target)
        if src is not None and dst is not None and src != dst and APP_RANKS[dst] > APP_RANKS[src]:
            bad.append(f"{e.module}:{e.line} ({src}, rank {APP_RANKS[src]}) imports {e.target} ({dst}, rank {APP_RANKS[dst]})")
    assert not bad, "\n".join(bad)


def find_circles(successors: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(successors.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(successors):
        if v not in index:
            visit(v)
    return circles


def test_no_import_circle_among_the_project_modules(graph):
    modules, edges = graph
    successors: dict[str, set[str]] = {m: set() for m in modules}
    for e in edges:
        # a package's __init__ re-exporting its own submodules is how packages work, not a circle
        if e.target in modules and e.target != e.module and not e.target.startswith(e.module + ".") and not e.type_only:
            successors[e.module].add(e.target)
    circles = find_circles(successors)
    assert not circles, f"import circles: {circles}"


def test_relative_imports_are_not_used(graph):
    _, edges = graph
    relative = [f"{e.module}:{e.line}" for e in edges if e.target.startswith(".")]
    assert not relative, f"import absolutely: {relative}"


def test_no_import_hidden_in_a_function_except_optional_peers(graph):
    _, edges = graph
    hidden = [f"{e.module}:{e.line} imports {e.target}" for e in edges
              if e.in_function and e.target.split(".")[0] not in OPTIONAL_PEERS
              and e.target not in DEFERRED_BY_DESIGN.get(e.module, set())]
    assert not hidden, "import at module level instead:\n" + "\n".join(hidden)


def test_the_checker_sees_a_circle_an_upward_import_and_a_hidden_one(tmp_path):
    """The rules above can fail: planted violations are all found."""
    modules = {"app.run": tmp_path / "run.py", "app.cli": tmp_path / "cli.py", "app.world": tmp_path / "world.py"}
    modules["app.run"].write_text("from app.cli import main\n")
    modules["app.cli"].write_text("from app.run import run_world\n")
    modules["app.world"].write_text("def load():\n    import numpy\n    from . import storage\nif TYPE_CHECKING:\n    import app.run\n")
    edges = [imp for m, p in modules.items() for imp in imports_of(m, p, modules)]
    assert {(e.module, e.target) for e in edges if e.module != "app.world"} == {("app.run", "app.cli"), ("app.cli", "app.run")}
    upward = [e for e in edges if e.module != "app.world" and APP_RANKS[_room(e.target)] > APP_RANKS[_room(e.module)]]
    assert [(e.module, e.target) for e in upward] == [("app.run", "app.cli")]
    assert find_circles({e.module: {e.target} for e in edges if e.module != "app.world"}) == [["app.cli", "app.run"]]
    assert find_circles({"a": {"b"}, "b": {"c"}, "c": set()}) == []
    hidden = [(e.target, e.in_function, e.type_only) for e in edges if e.module == "app.world"]
    assert sorted(hidden) == [("..storage", True, False), ("app.run", False, True), ("numpy", True, False)]
