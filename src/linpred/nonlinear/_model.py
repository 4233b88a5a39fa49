"""What the nonlinear family's files share, a floor below all of them: the user's functions and the plant's shape.

The plant (:class:`~linpred.nonlinear.NonlinearDelaySystem`) builds its
sampled forms, which run the time loops; so the sampled plants and the loops
read the plant, and the loops the sampled plant, through the protocols here
(:class:`NonlinearModel`, :class:`Stepping`) rather than importing the files
that build them. The types of the user's ``f`` and laws and the checks of
what they return sit here too: every file of the family reads them.
"""

import inspect
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..loop.delay_schedule import DelaySchedule

__all__ = ["VectorField", "Law", "NonlinearModel", "Stepping", "check_returned", "check_signature", "float_list",
           "format_values"]

#: ``f(t, x, u) -> dx/dt``, `x` and `u` lists of floats (arrays (n, B) and (m, B) in a batch), n numbers back.
VectorField = Callable[[float, Any, Any], Any]
#: A nominal law ``kappa(t, x) -> float`` of one channel (``-> (m,)`` for a vector law), `x` as for `f`.
Law = Callable[[float, Any], Any]


def format_values(values: Iterable[float]) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def check_returned(value: object, name: str, shape: tuple[int, ...], call: str) -> NDArray[np.float64]:
    """Return what a user function returned as a finite float array of `shape`, or raise naming it.

    Parameters
    ----------
    value : object
        The returned value.
    name : str
        The function as the user knows it (``"f"``, ``"kappas[1]"``).
    shape : tuple of int
        Expected shape: ``(n,)`` for a vector field, ``()`` for a law.
    call : str
        The call that produced `value`, quoted in the message.
    """
    expected = "one number" if shape == () else f"a sequence of {shape[0]} numbers"
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must return {expected}; {call} returned {type(value).__name__} ({exc}).") from None
    if array.dtype.kind not in "iuf":
        raise TypeError(f"`{name}` must return {expected} (real); {call} returned {type(value).__name__} "
                        f"{value!r:.40} of dtype {array.dtype}.")
    if array.shape != shape:
        fix = " Return a float, not an array." if shape == () else ""
        raise ValueError(f"`{name}` must return {expected}; {call} returned shape {array.shape}.{fix}")
    array = array.astype(float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"`{name}` must return finite values; {call} returned {array.tolist()}.")
    return array


def check_signature(function: Callable[..., Any], name: str, arguments: int, expected: str) -> None:
    """Raise a TypeError naming `function` when it cannot take `arguments` positional arguments."""
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):  # builtins and C functions without a signature: their first call tells
        return
    try:
        signature.bind(*range(arguments))
    except TypeError:
        raise TypeError(f"`{name}` must be callable as {expected}, with {arguments} positional arguments; found "
                        f"{getattr(function, '__name__', type(function).__name__)}{signature}.") from None


def float_list(value: ArrayLike, name: str, length: int) -> list[float]:
    """`value` as a list of `length` Python floats (the form the integrator passes to user functions)."""
    array = np.asarray(value, dtype=float)
    if array.shape != (length,):
        raise ValueError(f"`{name}` must have shape ({length},); found {array.shape}.")
    return array.tolist()


class NonlinearModel(Protocol):
    """What the sampled plants and the loops read of a :class:`~linpred.nonlinear.NonlinearDelaySystem`."""

    @property
    def f(self) -> VectorField: ...

    @property
    def n(self) -> int: ...

    @property
    def m(self) -> int: ...

    @property
    def delays(self) -> NDArray[np.float64]: ...

    @property
    def schedules(self) -> tuple[DelaySchedule, ...] | None: ...

    def rhs(self, t: float, x: ArrayLike, u: ArrayLike) -> NDArray[np.float64]: ...


class Stepping(Protocol):
    """What the time loops read of a sampled plant (:class:`~linpred.nonlinear._plant.SampledNonlinearPlant`)."""

    plant: NonlinearModel
    dt: float
    substeps: int
    n: int
    m: int
    pieces: Sequence[tuple[float, float, Any]]

    def check(self, state: list[float], t: float) -> None: ...

    def replay(self, step: list[tuple[float, float, list[float]]], x: list[float], substeps: int) -> list[float]: ...
