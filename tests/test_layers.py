"""The package's parts import each other in one direction only: no cycle, lazy imports included.

A part is a subpackage of linpred or a top-level module. The graph is read
from the source with ``ast`` (every ``import`` statement, also inside
functions), so that an upward import hidden in a function body counts.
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


def test_the_loop_layer_knows_neither_plant_family():
    edges = graph()
    assert not edges["loop"] & {"linear", "nonlinear", "analysis", "design", "plot"}, edges["loop"]


def test_the_cycle_finder_finds_a_planted_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
