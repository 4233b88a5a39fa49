"""The user guide's code names, linked to the API pages as Sphinx reads them.

The guide is written as plain Markdown in ``docs/guide/`` (it reads right on
GitHub too). When Sphinx reads one of its pages, an inline code span that is
a public name, or a call of one (```place_gain(plant, poles)```,
```linpred.simulate```, ```nl.PredictorFeedback```,
```DelaySystem.from_statespace(...)```), becomes a link to its API entry,
shown as written; so do a few other projects' names (``control.StateSpace``),
through intersphinx. Fenced code, headings and other spans are left alone.
"""

import inspect
import re

from linpred._public import public_objects

FENCE = re.compile(r"(`{3,}|~{3,})")
CODE = re.compile(r"(?<![`\\])`([^`\n]+)`(?!`)")
#: Prefixes the guide writes before public names, and the module they stand for.
PREFIXES = {"": "linpred", "linpred.": "linpred", "nl.": "linpred.nonlinear", "linpred.nonlinear.": "linpred.nonlinear",
            "plot.": "linpred.plot", "linpred.plot.": "linpred.plot", "linpred.examples.": "linpred.examples"}
#: Public modules with a page of their own (an ``automodule`` on the API page).
MODULES = {"linpred.nonlinear", "linpred.plot", "linpred.examples"}
#: Other projects' names the guide uses, linked through intersphinx (they must be in docs/_intersphinx).
EXTERNAL = {"control.StateSpace", "control.TimeResponseData", "control.place", "control.lqr", "control.poles",
            "control.forced_response", "control.interconnect", "functools.partial", "concurrent.futures.Executor"}


def _outside_fences(text):
    """``(line, in_code)`` for each line; fence lines count as code."""
    fence = None
    for line in text.splitlines():
        stripped = line.lstrip()
        opening = FENCE.match(stripped)
        if opening:
            if fence is None:
                fence = opening.group(1)
                yield line, True
                continue
            if stripped.startswith(fence[0] * len(fence)) and not stripped[len(fence):].strip(fence[0]).strip():
                fence = None
                yield line, True
                continue
        yield line, fence is not None


def code_targets():
    """``{(module, name): public path}`` of every public function and class."""
    targets = {}
    for path, obj in public_objects():
        module, name = path.rsplit(".", 1)
        targets[(module, name)] = path
        # The package's own short name wins (``PredictorFeedback`` is linpred.PredictorFeedback).
        targets.setdefault(("linpred", name), path)
        if inspect.isclass(obj):
            targets[(path, "")] = obj  # for members: ``DelaySystem.from_statespace``
    return targets


def _target(content, targets):
    """The public path `content` names (a dotted name, maybe called), or None."""
    match = None if any(char in content for char in "<>|") else re.fullmatch(r"([A-Za-z_][\w.]*)(\(.*\))?", content)
    if match is None:
        return None
    dotted = match.group(1)
    if dotted in MODULES or dotted in EXTERNAL:
        return dotted
    for prefix in sorted(PREFIXES, key=len, reverse=True):
        rest = dotted[len(prefix):].split(".") if dotted.startswith(prefix) else []
        path = targets.get((PREFIXES[prefix], rest[0])) if 1 <= len(rest) <= 2 and all(rest) else None
        if path is None:
            continue
        if len(rest) == 1:
            return path
        cls = targets.get((path, ""))
        if cls is not None and not rest[1].startswith("_") and hasattr(cls, rest[1]):
            return f"{path}.{rest[1]}"
    return None


def link_code(text, targets):
    """`text` with each inline code span that names a public object turned into a link to its entry."""
    def replace(match):
        target = _target(match.group(1), targets)
        return f"{{py:obj}}`{match.group(1)} <{target}>`" if target else match.group(0)

    out = []
    for line, in_code in _outside_fences(text):
        out.append(line if in_code or line.startswith("#") else CODE.sub(replace, line))
    return "\n".join(out) + "\n"
