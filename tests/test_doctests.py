"""Every Examples section in the package runs and gives the output it shows."""

import doctest
import importlib
import pkgutil

import pytest

import linpred

MODULES = sorted(name for _, name, _ in pkgutil.iter_modules(linpred.__path__, "linpred.")
                 if name != "linpred.__main__")


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    failures, _ = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert failures == 0
