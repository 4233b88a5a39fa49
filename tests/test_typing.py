"""The public API carries type hints: the share is measured here, not claimed.

The walk is the docstring test's (:func:`linpred._public.public_targets`):
every public function, and every method and property of a public class
defined in linpred. A callable counts as annotated when each of its
parameters is (``*args`` and ``**kwargs`` included; not ``self`` or ``cls``)
and its return is (``__init__`` excepted: PEP 484 lets it omit ``-> None``).
A class is counted through its constructor; a class whose constructor comes
from outside linpred (an exception or warning class without its own
``__init__``, the ``Controller`` protocol) has nothing to annotate and is
left out of the count. A property is counted through its getter's return.
"""

import inspect

import pytest

from linpred._public import is_linpred, public_targets

#: Public callables left without full annotations, each with the reason. The test below fails if one is left
#: out of this list, or if one listed here has been annotated since (then delete its entry).
UNANNOTATED: dict[str, str] = {}

#: The least share of annotated public callables (issue 15).
LEAST_SHARE = 0.9


def _callable_of(kind, obj):
    """The function whose annotations count for a target, or None when there is nothing to annotate."""
    if kind != "class":
        return obj
    init = obj.__init__
    if init is object.__init__ or not inspect.isfunction(init) or not is_linpred(init):
        return None  # the constructor comes from outside linpred (object, Exception, Protocol)
    return init


def _missing(kind, func):
    """Names of what `func` leaves unannotated: parameters, and ``return``."""
    parameters = list(inspect.signature(func).parameters.values())
    if kind in ("method", "property", "class") and parameters and parameters[0].name in ("self", "cls"):
        parameters = parameters[1:]
    missing = [p.name for p in parameters if p.annotation is inspect.Parameter.empty]
    if func.__name__ != "__init__" and inspect.signature(func).return_annotation is inspect.Signature.empty:
        missing.append("return")
    return missing


def _census():
    """``{public path: what is unannotated}`` over every counted public callable (an empty list: annotated)."""
    found = {}
    for name, kind, obj, _ in public_targets():
        func = _callable_of(kind, obj)
        if func is not None:
            found[name] = _missing(kind, func)
    return found


CENSUS = _census()


def test_the_walk_counts_functions_methods_and_properties():
    for expected in ("linpred.simulate", "linpred.DelaySystem", "linpred.DelaySystem.from_statespace",
                     "linpred.results.SimulationResult.plot", "linpred.nonlinear.NonlinearDelaySystem",
                     "linpred.plot.plot_states", "linpred.examples.unicycle"):
        assert expected in CENSUS, f"{expected} is not counted"
    assert len(CENSUS) > 100


def test_public_api_is_annotated():
    annotated = sum(not missing for missing in CENSUS.values())
    share = annotated / len(CENSUS)
    assert share >= LEAST_SHARE, (f"{annotated} of {len(CENSUS)} public callables are annotated ({share:.1%}), "
                                  f"below {LEAST_SHARE:.0%}")


def test_every_unannotated_callable_has_a_reason():
    unannotated = {name: missing for name, missing in CENSUS.items() if missing}
    without_reason = {name: missing for name, missing in unannotated.items() if name not in UNANNOTATED}
    assert not without_reason, "annotate these, or give the reason in UNANNOTATED:\n  " + "\n  ".join(
        f"{name}: {', '.join(missing)}" for name, missing in sorted(without_reason.items()))
    stale = sorted(set(UNANNOTATED) - set(unannotated))
    assert not stale, f"annotated (or gone) since: delete them from UNANNOTATED: {stale}"


@pytest.mark.parametrize("source, expected", [
    ("def f(a: int, *args: float, b: str = '', **kw: int) -> None: ...", []),
    ("def f(a, b: int): ...", ["a", "return"]),
    ("def f(*args, **kwargs) -> int: ...", ["args", "kwargs"]),
    ("def __init__(self, a: int): ...", []),
])
def test_missing_finds_what_it_should(source, expected):
    namespace = {}
    exec(source, namespace)  # a fixed snippet, to check the checker
    func = next(value for key, value in namespace.items() if key != "__builtins__")
    assert _missing("method" if "self" in source else "function", func) == expected
