"""Every public docstring is numpydoc, matches its signature, and its examples run.

Public means: a name in ``__all__`` of ``linpred``, ``linpred.nonlinear`` and
``linpred.plot`` (and of any module listed there that has an ``__all__``,
such as ``linpred.examples``), and every method and property of a public class
whose name does not start with ``_`` (inherited from a linpred base class
included, inherited from outside linpred not). As in python-control's
``control/tests/docstrings_test.py``, the ``name : type`` lines of the
Parameters section are matched against the signature, but in both directions
and with numpydoc's own parser rather than a regular expression:

* functions and methods: every parameter of the signature is documented
  under Parameters (or Other Parameters), ``a, b : type`` documents both
  ``a`` and ``b``, and nothing documented there is missing from the
  signature; Returns (or Yields) when the body returns a value; Examples
  with a ``>>>`` line for public functions;
* classes: the class docstring documents ``__init__``'s parameters the same
  way and has Examples; dataclasses (the result types) document their fields
  under Attributes, and every Attributes entry of a dataclass names a field
  or a public member;
* properties: a docstring.
"""

import ast
import dataclasses
import doctest
import importlib
import inspect
import json
import linecache
import pkgutil
import textwrap
import warnings
from importlib import metadata
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import linpred
from linpred._public import is_linpred, public_targets

MODULES = sorted(name for _, name, _ in pkgutil.walk_packages(linpred.__path__, "linpred."))


@pytest.mark.parametrize("name", MODULES)
def test_doctests_pass(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


# --- what is public -------------------------------------------------------------------------------

TARGETS = list(public_targets())


# --- the checks -------------------------------------------------------------------------------------

def _parse(kind, obj):
    """The numpydoc sections of `obj`, and the parser's complaints (as problems)."""
    problems = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            doc = ClassDoc(obj, config={"show_class_members": False}) if kind == "class" else FunctionDoc(obj)
        except ValueError as error:  # e.g. a section given twice
            return None, [f"numpydoc cannot parse the docstring: {error}"]
    problems += [f"numpydoc: {w.message}" for w in caught]
    return doc, problems


def _documented(doc, *sections):
    """Names documented in `sections`; ``a, b : type`` counts as ``a`` and ``b``; ``**kw`` as ``kw``."""
    names = {}
    for section in sections:
        for entry in doc[section]:
            for name in entry.name.split(","):
                names[name.strip().lstrip("*")] = entry
    return names


def _signature_names(obj, *, drop_first):
    parameters = list(inspect.signature(obj).parameters.values())
    if drop_first:
        parameters = parameters[1:]
    return [p.name for p in parameters if not p.name.startswith("_")]


def _returns_value(func):
    """True if the body of `func` (not of functions nested in it) returns a value or yields."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    except (OSError, TypeError):
        return False
    body = tree.body[0]
    stack = list(body.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue
        if isinstance(node, (ast.Yield, ast.YieldFrom)):
            return True
        if isinstance(node, ast.Return) and node.value is not None and not (
                isinstance(node.value, ast.Constant) and node.value.value is None):
            return True
        stack.extend(ast.iter_child_nodes(node))
    return False


def _undocumented(signature, documented, where):
    return [f"parameter {name!r} is not documented under {where}" for name in signature if name not in documented]


def _unknown(signature, documented, where):
    """Documented names that are not in the signature (with a hint for ``name: type``)."""
    problems = []
    for name, entry in documented.items():
        if name in signature:
            continue
        if ":" in name:
            problems.append(f"{where} entry {entry.name!r} is not numpydoc: write 'name : type' "
                            "with a space on each side of the colon")
        else:
            problems.append(f"{where} documents {name!r}, which is not in the signature {tuple(signature)}")
    return problems


def _match(signature, documented, where):
    """Both directions: signature names not documented, documented names not in the signature."""
    return _undocumented(signature, documented, where) + _unknown(signature, documented, where)


def _has_examples(doc):
    return any(line.lstrip().startswith(">>>") for line in doc["Examples"])


def _check_function(func, doc, *, method, require_examples):
    """`method`: the first parameter (``self`` or ``cls``) is not documented."""
    problems = []
    signature = _signature_names(func, drop_first=method)
    documented = _documented(doc, "Parameters", "Other Parameters")
    problems += _match(signature, documented, "Parameters")
    if _returns_value(func) and not (doc["Returns"] or doc["Yields"]):
        problems.append("returns a value but has no Returns section")
    if require_examples and not _has_examples(doc):
        problems.append("has no Examples section with a '>>>' line")
    return problems


def _check_class(cls, doc):
    problems = []
    if not _has_examples(doc):
        problems.append("has no Examples section with a '>>>' line")
    init = cls.__init__
    if init is object.__init__ or not is_linpred(init):
        signature = []  # the constructor comes from outside linpred (object, Exception, ...)
    else:
        signature = _signature_names(init, drop_first=True)
    if dataclasses.is_dataclass(cls):
        fields = [f.name for f in dataclasses.fields(cls)]
        attributes = _documented(doc, "Attributes")
        for field in fields:
            if field not in attributes:
                problems.append(f"dataclass field {field!r} is not documented under Attributes")
        for name, entry in attributes.items():
            if name not in fields and not hasattr(cls, name):
                problems.append(f"Attributes documents {entry.name!r}, which is neither a field nor a member")
        parameters = _documented(doc, "Parameters", "Other Parameters")
        # A field is a constructor parameter: documenting it under Attributes documents both.
        problems += _undocumented(signature, {**attributes, **parameters}, "Parameters or Attributes")
        problems += _unknown(signature, parameters, "Parameters")
    else:
        problems += _match(signature, _documented(doc, "Parameters", "Other Parameters"), "Parameters")
    return problems


def _listed_as_attribute(owner, name):
    """True if `name` is an entry of the Attributes section of `owner` or of a linpred base class."""
    for base in owner.__mro__:
        if is_linpred(base) and base.__dict__.get("__doc__"):
            doc, _ = _parse("class", base)
            if doc is not None and name in _documented(doc, "Attributes"):
                return True
    return False


def _problems(kind, obj, owner, name):
    own = obj.__dict__.get("__doc__") if kind == "class" else obj.__doc__
    if kind == "property":
        # numpydoc lets a class document its properties under Attributes (rendered there by Sphinx).
        if own and own.strip() or _listed_as_attribute(owner, name):
            return []
        return [f"has no docstring and is not listed under Attributes of {owner.__name__}"]
    if not (own and own.strip()):
        return ["has no docstring"]
    doc, problems = _parse(kind, obj)
    if doc is None:
        return problems
    if kind == "class":
        return problems + _check_class(obj, doc)
    return problems + _check_function(obj, doc, method=kind == "method", require_examples=kind == "function")


@pytest.mark.parametrize("name, kind, obj, owner", TARGETS, ids=[t[0] for t in TARGETS])
def test_public_docstring_matches_signature(name, kind, obj, owner):
    problems = _problems(kind, obj, owner, name.rsplit(".", 1)[-1])
    where = f"{obj.__module__}.{obj.__qualname__}" if kind != "property" else f"{owner.__module__}.{owner.__qualname__}"
    assert not problems, f"{kind} {name} (defined in {where}):\n  " + "\n  ".join(problems)


def test_public_api_is_walked():
    """The walk reaches every layer, methods and properties included (a guard against an empty walk)."""
    ids = {t[0] for t in TARGETS}
    for expected in ("linpred.DelaySystem", "linpred.DelaySystem.from_statespace", "linpred.simulate",
                     "linpred.nonlinear.NonlinearDelaySystem", "linpred.plot.plot_states",
                     "linpred.examples.unicycle", "linpred.examples.Example.delays"):
        assert expected in ids, f"{expected} is not among the checked objects"


def _doc_of(source, name):
    """Function ``f`` defined by `source`, with its source findable by :mod:`inspect`."""
    filename = f"<docstring checker case {name}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace = {}
    exec(compile(source, filename, "exec"), namespace)
    return namespace["f"]


@pytest.mark.parametrize("source, expected", [
    ('def f(a, b):\n    """X.\n\n    Parameters\n    ----------\n    a : int\n    """\n',
     ["parameter 'b' is not documented under Parameters"]),
    ('def f(a):\n    """X.\n\n    Parameters\n    ----------\n    a, c : int\n    """\n',
     ["Parameters documents 'c', which is not in the signature ('a',)"]),
    ('def f(a):\n    """X.\n\n    Parameters\n    ----------\n    a: int\n    """\n',
     ["parameter 'a' is not documented under Parameters",
      "Parameters entry 'a: int' is not numpydoc: write 'name : type' with a space on each side of the colon"]),
    ('def f(a, b, **kw):\n    """X.\n\n    Parameters\n    ----------\n    a, b : int\n    **kw : dict\n'
     '\n    Returns\n    -------\n    int\n    """\n    return a\n', []),
    ('def f():\n    """X."""\n    return 1\n', ["returns a value but has no Returns section"]),
    ('def f():\n    """X."""\n    def g():\n        return 1\n    return None\n', []),
])
def test_checker_finds_what_it_should(request, source, expected):
    """The checker itself: a missing name, an extra name, a colon without spaces, returns, nesting."""
    func = _doc_of(source, request.node.name)
    doc, problems = _parse("function", func)
    assert problems + _check_function(func, doc, method=False, require_examples=False) == expected


# --- one version string -----------------------------------------------------------------------------

def _installed_from_this_tree(dist):
    """True if the installed distribution `dist` is the package imported here (regular or editable)."""
    here = Path(linpred.__file__).resolve()
    if any(Path(dist.locate_file(f)).resolve() == here for f in dist.files or ()):
        return True
    url = json.loads(dist.read_text("direct_url.json") or "{}")
    if url.get("dir_info", {}).get("editable") and url.get("url", "").startswith("file://"):
        return here.is_relative_to(Path(unquote(urlparse(url["url"]).path)).resolve())
    return False


def test_version_is_the_installed_metadata_version():
    try:
        dist = metadata.distribution("linpred")
    except metadata.PackageNotFoundError:
        pytest.skip("linpred is not installed, so there is no metadata version to compare")
    if not _installed_from_this_tree(dist):
        pytest.skip(f"the installed linpred ({dist.read_text('direct_url.json')}) is another tree than "
                    f"the imported {linpred.__file__}")
    assert linpred.__version__ == metadata.version("linpred") == dist.version


def test_version_is_written_once():
    """pyproject.toml reads the version from _version.py (hatch); no second literal anywhere."""
    tomllib = pytest.importorskip("tomllib")
    root = Path(__file__).resolve().parents[1]
    project = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["hatch"]["version"]["path"] == "src/linpred/_version.py"
    namespace = {}
    exec((root / "src" / "linpred" / "_version.py").read_text(encoding="utf-8"), namespace)
    assert namespace["__version__"] == linpred.__version__
    literal = f'"{linpred.__version__}"'
    elsewhere = [str(path.relative_to(root)) for folder in ("src", "docs") for path in (root / folder).rglob("*.py")
                 if path.name != "_version.py" and literal in path.read_text(encoding="utf-8")]
    assert not elsewhere, f"the version {literal} is also written in {elsewhere}"


def test_theory_references_point_at_sections_that_exist():
    """Every :ref:`theory-...` of the package names a label of docs/theory.md; the designs and norms have theirs."""
    import re

    theory = (Path(__file__).resolve().parents[1] / "docs" / "theory.md").read_text(encoding="utf-8")
    labels = set(re.findall(r"^\((theory-[a-z0-9-]+)\)=$", theory, flags=re.M))
    used = {}
    for path in Path(linpred.__file__).parent.rglob("*.py"):
        for label in re.findall(r":ref:`(theory-[a-z0-9-]+)`", path.read_text(encoding="utf-8")):
            used.setdefault(label, path.name)
    missing = {label: where for label, where in used.items() if label not in labels}
    assert not missing, f"references to theory sections that do not exist: {missing}"
    for func, label in ((linpred.robust_gain, "theory-robust-gain"), (linpred.minimize_abscissa, "theory-abscissa"),
                        (linpred.h2_norm, "theory-norms"), (linpred.hinf_norm, "theory-norms")):
        assert f":ref:`{label}`" in func.__doc__, f"{func.__name__} does not point at its theory section"
        section = theory.split(f"({label})=")[1].split("\n(theory-")[0]
        assert func.__name__ in section, f"the section {label} does not treat {func.__name__}"
