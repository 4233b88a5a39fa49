"""The package's parts and files import each other in one direction only: no cycle, lazy imports included.

A part is a subpackage of linpred or a top-level module. The graphs are read
from the source with ``ast`` (every ``import`` statement, also inside
functions and under ``TYPE_CHECKING``), so that an upward import hidden in a
function body or a type-only import counts.
"""

import ast
import pathlib

import linpred

ROOT = pathlib.Path(linpred.__file__).parent


def _part(module):
    """The part of a dotted module name inside linpred (``linpred.loop.history`` -> ``loop``), or None."""
    names = module.split(".")
    return names[1] if names[0] == "linpred" and len(names) > 1 else None


def _imports(path):
    """Dotted names of the linpred modules that the file at `path` imports."""
    module = "linpred." + ".".join(path.relative_to(ROOT).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    package = package.removesuffix(".__init__")
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")
            if node.level:
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            found.append(target)
            found += [f"{target}.{alias.name}" for alias in node.names]  # `from . import _loop` names a module
    return module, [name for name in found if name and name.startswith("linpred")]


def graph():
    """``{part: {parts it imports}}`` over the whole package."""
    edges = {}
    for path in ROOT.rglob("*.py"):
        module, targets = _imports(path)
        source = _part(module.removesuffix(".__init__")) if module != "linpred.__init__" else None
        if source is None:  # linpred/__init__.py re-exports everything: it is the top, not a part
            continue
        parts = {_part(target) for target in targets}
        edges.setdefault(source, set()).update(
            part for part in parts
            if part and part != source and ((ROOT / part).is_dir() or (ROOT / f"{part}.py").exists()))
    return edges


def _known(name):
    """The linpred module that dotted `name` is (or holds, for ``from module import attribute``), or None."""
    while name.count("."):
        relative = name.removeprefix("linpred").lstrip(".").replace(".", "/")
        if (ROOT / f"{relative}.py").exists() or (ROOT / relative / "__init__.py").exists():
            return name
        name = name.rsplit(".", 1)[0]
    return None


def file_graph():
    """``{module: {modules it imports}}`` over every file of the package but ``linpred/__init__.py``.

    A package's ``__init__.py`` counts as a file of its own; ``from . import x`` names the module ``x``, not
    the package.
    """
    edges = {}
    for path in ROOT.rglob("*.py"):
        module, targets = _imports(path)
        module = module.removesuffix(".__init__")
        if module == "linpred":
            continue
        found = {_known(target) for target in targets} - {None, module, "linpred"}
        # `from .sub import a` names the module `a`: the package `sub` on its own only when nothing below it is named
        edges[module] = {target for target in found if not any(other.startswith(target + ".") for other in found)}
    return edges


def _floor(edges, module):
    """The file-level floor of a module: 0 for a module that imports none, else one above its highest import."""
    floors = {}

    def visit(node):
        if node not in floors:
            floors[node] = 0
            floors[node] = 1 + max((visit(nxt) for nxt in edges.get(node, ())), default=-1)
        return floors[node]

    return visit(module)


def _cycle(edges):
    """One cycle of the graph as a list of parts, or None."""
    state = {}

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "open":
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt, path + [nxt])
                if found:
                    return found
        state[node] = "done"
        return None

    for node in sorted(edges):
        if node not in state:
            found = visit(node, [node])
            if found:
                return found
    return None


def test_the_graph_is_read_from_the_source():
    edges = graph()
    assert {"loop", "linear", "nonlinear", "analysis", "plot"} <= set(edges)
    assert "loop" in edges["linear"] and "linear" in edges["analysis"]  # it sees real imports


def test_no_import_cycle_between_parts():
    cycle = _cycle(graph())
    assert cycle is None, "import cycle between parts: " + " -> ".join(cycle)


def test_no_import_cycle_between_files():
    cycle = _cycle(file_graph())
    assert cycle is None, "import cycle between files: " + " -> ".join(cycle)


def test_the_file_graph_is_read_from_the_source():
    edges = file_graph()
    assert "linpred.loop.form" in edges["linpred.exact.lifted"]  # from ..loop.form import ...
    assert "linpred.export._emit" in edges["linpred.export.c"] and "linpred.export._emit" in edges[
        "linpred.export._observer"]
    assert "linpred.linear.kernels" in edges["linpred.linear.controllers"]  # from . import kernels as _kernels


# The floors, bottom up: each part imports only parts on floors below it (and its own files).
FLOORS = [
    {"_version", "errors", "_figures"},
    {"_validation", "_result", "_public"},
    {"_cvx", "blas"},
    {"loop"},
    {"linear"},
    {"nonlinear"},
    {"exact"},
    {"analysis", "sweeps"},
    {"design"},
    {"export", "plot", "examples"},
    {"results", "__main__"},  # results gathers what the analyses, the design and the export return
]


def test_the_parts_sit_on_their_floors():
    edges = graph()
    level = {part: floor for floor, parts in enumerate(FLOORS) for part in parts}
    assert set(edges) <= set(level), f"parts without a floor: {set(edges) - set(level)}"
    upward = {(part, other) for part, others in edges.items() for other in others if level[other] >= level[part]}
    assert not upward, f"imports that do not go down a floor: {sorted(upward)}"


def test_the_analyses_are_grouped_by_engine():
    edges = file_graph()
    groups = ("sampled", "delay_equation", "runs")
    for module, targets in edges.items():
        for group in groups:
            if module.startswith(f"linpred.analysis.{group}."):
                others = {g for g in groups if g != group and any(t.startswith(f"linpred.analysis.{g}.")
                                                                  for t in targets)}
                assert not others, f"{module} reads the engine of {others}"
    assert not any(t.startswith("linpred.analysis") for m, ts in edges.items() if m.startswith("linpred.exact")
                   for t in ts), "the exact layer imports an analysis"


def test_the_loop_layer_knows_neither_plant_family():
    edges = graph()
    assert not edges["loop"] & {"linear", "nonlinear", "analysis", "design", "plot"}, edges["loop"]


def test_the_cycle_finder_finds_a_planted_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_file_level_finder_finds_a_planted_cycle(tmp_path, monkeypatch):
    package = tmp_path / "linpred"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "a.py").write_text("from . import b\n")
    (package / "sub" / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                          "    from .c import C\n")
    (package / "sub" / "c.py").write_text("def f():\n    from linpred.sub.a import g\n")
    (package / "d.py").write_text("from .sub import a\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", package)
    edges = file_graph()
    assert edges["linpred.d"] == {"linpred.sub.a"}
    assert _cycle(edges) == ["linpred.sub.a", "linpred.sub.b", "linpred.sub.c", "linpred.sub.a"]
    (package / "sub" / "c.py").write_text("")  # the lazy import removed: no cycle
    assert _cycle(file_graph()) is None
    assert _floor(file_graph(), "linpred.d") == 3
