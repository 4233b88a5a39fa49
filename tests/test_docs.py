"""Every public docstring is numpydoc with a runnable example, and every example runs."""

import dataclasses
import doctest
import importlib
import inspect
import pkgutil

import pytest

import linpred

MODULES = sorted(name for _, name, _ in pkgutil.walk_packages(linpred.__path__, "linpred.")
                 if not name.endswith("__main__"))


@pytest.mark.parametrize("name", MODULES)
def test_doctests_pass(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def public_objects():
    for name in linpred.__all__:
        obj = getattr(linpred, name)
        if inspect.isfunction(obj) or (inspect.isclass(obj) and not issubclass(obj, (Exception, Warning))):
            yield name, obj


@pytest.mark.parametrize("name, obj", list(public_objects()), ids=[n for n, _ in public_objects()])
def test_public_docstrings_are_numpydoc_with_examples(name, obj):
    doc = inspect.getdoc(obj) or ""
    assert "Examples\n--------" in doc, f"{name} has no Examples section"
    parameters = [p for p in inspect.signature(obj).parameters if p not in ("self", "args", "kwargs")]
    if parameters:
        # Result types (frozen dataclasses) document their fields as Attributes.
        section = "Attributes\n----------" if dataclasses.is_dataclass(obj) else "Parameters\n----------"
        assert section in doc, f"{name} has no {section.splitlines()[0]} section"
        missing = [p for p in parameters if p not in doc]
        assert not missing, f"{name} does not document {missing}"
    if inspect.isfunction(obj):
        assert "Returns\n-------" in doc, f"{name} documents no return value"
