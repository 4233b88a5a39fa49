"""The top level holds what a user calls; results, errors, the controller contract have one home each.

A name that left the top level in 0.4 does not vanish silently: ``linpred.X``
raises an AttributeError that names its new home, ``from linpred import X``
an ImportError that does.
"""

import importlib
import inspect

import pytest

import linpred
from linpred._result import Result


def test_every_top_level_name_is_there_and_the_list_stays_short():
    for name in linpred.__all__:
        assert getattr(linpred, name) is not None
    assert len(linpred.__all__) == len(set(linpred.__all__)) <= 56


def test_the_top_level_holds_no_result_and_no_error():
    for name in linpred.__all__:
        obj = getattr(linpred, name)
        if inspect.isclass(obj):
            assert not issubclass(obj, (Result, BaseException)), name


def test_every_result_a_public_function_returns_is_in_results():
    results = {getattr(linpred.results, name) for name in linpred.results.__all__}
    assert all(issubclass(cls, Result) for cls in results)
    assert Result in results and linpred.results.LoopStability in results


def test_every_result_class_of_the_package_is_in_results_or_its_namespace():
    """A Result subclass defined anywhere (a new analysis' result) is listed in linpred.results, or in the
    namespace whose function returns it (linpred.nonlinear's Jacobians)."""
    import pkgutil

    for module in pkgutil.walk_packages(linpred.__path__, "linpred."):
        importlib.import_module(module.name)
    found, stack = set(), [Result]
    while stack:
        for cls in stack.pop().__subclasses__():
            if cls.__module__.startswith("linpred.") and not cls.__name__.startswith("_"):
                found.add(cls)
            stack.append(cls)
    listed = {getattr(linpred.results, name) for name in linpred.results.__all__}
    listed |= {getattr(linpred.nonlinear, name) for name in linpred.nonlinear.__all__}
    assert sorted(cls.__name__ for cls in found - listed) == []


@pytest.mark.parametrize("name", sorted(linpred.MOVED))
def test_a_moved_name_says_where_it_went(name):
    home = linpred.MOVED[name]
    module = importlib.import_module(home)
    assert name in module.__all__ and name not in linpred.__all__
    with pytest.raises(AttributeError, match=rf"linpred\.{name} moved to {home}\.{name} in linpred 0\.4") as info:
        getattr(linpred, name)
    assert info.value.name == name
    assert not hasattr(linpred, name)  # an AttributeError, so hasattr and getattr(..., default) still work
    with pytest.raises(ImportError, match=rf"linpred\.{name} moved to {home}\.{name}"):
        exec(f"from linpred import {name}", {})
    with pytest.raises(ImportError, match=rf"linpred\.{name} moved to {home}\.{name}"):
        exec(f"from linpred import simulate, {name}", {})
    assert getattr(linpred, name, "default") == "default"


def test_an_unknown_name_is_a_plain_attribute_error():
    with pytest.raises(AttributeError, match=r"^module 'linpred' has no attribute 'nothing_here'$"):
        linpred.nothing_here  # noqa: B018


def test_each_public_object_has_one_public_home():
    homes = {}
    for module in [linpred] + [getattr(linpred, name) for name in linpred.__all__
                               if inspect.ismodule(getattr(linpred, name))]:
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                homes.setdefault(id(obj), []).append(f"{module.__name__}.{name}")
    twice = [paths for paths in homes.values() if len(paths) > 1]
    assert not twice, twice


def test_the_nonlinear_namesakes_stay_in_their_module():
    from linpred import nonlinear

    assert nonlinear.PredictorFeedback is not linpred.PredictorFeedback
    assert nonlinear.NominalFeedback is not linpred.NominalFeedback
    for name in nonlinear.__all__:
        obj = getattr(nonlinear, name)
        assert all(getattr(linpred, top) is not obj for top in linpred.__all__), name
