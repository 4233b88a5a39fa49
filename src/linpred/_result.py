"""The one base of every result type: a summary in words, short printing, comparison, read-only arrays.

A result is what an analysis or a simulation returns. Every one of them

- says what it found in words: ``result.summary``, and ``str(result)`` is
  that summary (so ``print(result)`` reads as a sentence);
- has a short one-line ``repr`` (the class and its headline numbers);
- renders its summary in Jupyter (``_repr_html_``, ``_repr_pretty_``);
- compares with ``==`` by identity or by value without raising (arrays
  element by element, NaN equal to NaN), and hashes consistently with that;
- holds its arrays read-only.

Subclasses are frozen dataclasses declared with
``@dataclass(frozen=True, eq=False, repr=False)`` (so that the base's
comparison and printing are kept), or classes with ``__slots__`` that call
:meth:`Result._freeze` on their arrays. They define ``summary`` and may list
the fields their ``repr`` shows in ``_repr_fields``.
"""

import dataclasses
import html
import numbers
from typing import Any, TypeVar

import numpy as np

__all__ = ["Result"]

T = TypeVar("T")


def _freeze(value: T) -> T:
    """`value` with every NumPy array in it (also inside tuples and lists) marked read-only."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif isinstance(value, (tuple, list)):
        for item in value:
            _freeze(item)
    return value


def _same(a: object, b: object) -> bool:
    """Whether two field values are equal: arrays by shape and entries (NaN equal to NaN); never raises."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        try:
            return bool(np.array_equal(a, b, equal_nan=True))
        except TypeError:  # object or string arrays: NaN has no meaning there
            return bool(np.array_equal(a, b))
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, numbers.Number) and isinstance(b, numbers.Number):
        return bool(a == b) or (a != a and b != b)  # NaN equals NaN
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - an object whose == raises or is ambiguous: equal only if identical
        return False


def _hashable(value: object) -> object:
    """The part of a field value that goes into the hash: scalars and strings; None for the rest."""
    if isinstance(value, (str, bool, numbers.Number)) and not isinstance(value, np.ndarray):
        return None if value != value else value  # NaN != NaN would break hash-equality consistency
    return None


def _short(value: object) -> str:
    """A field value as the one-line ``repr`` shows it."""
    if isinstance(value, np.ndarray):
        return f"<array {value.shape}>" if value.size > 4 else np.array2string(value, precision=6, separator=", ")
    if isinstance(value, float) or isinstance(value, np.floating):
        return f"{float(value):.6g}"
    if isinstance(value, complex) or isinstance(value, np.complexfloating):
        return f"{complex(value):.6g}"
    if isinstance(value, Result):
        return f"<{type(value).__name__}>"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Result:
    """Base of every result type of linpred (see the module documentation for its promises).

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> result = linpred.loop_stability(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> isinstance(result, linpred.results.Result), str(result) == result.summary, result == result
    (True, True, True)
    """

    __slots__ = ()

    #: Field names the one-line ``repr`` shows (default: every field that is a number, a string or a bool).
    _repr_fields: tuple[str, ...] = ()

    def _field_names(self) -> tuple[str, ...]:
        """Names of the fields that make up the result's value (dataclass fields, or the slots)."""
        if dataclasses.is_dataclass(self):
            return tuple(field.name for field in dataclasses.fields(self))
        names = []
        for cls in reversed(type(self).__mro__):
            names += [name for name in getattr(cls, "__slots__", ()) if name not in names]
        return tuple(names)

    def _value(self, name: str) -> Any:
        """The value of field `name` as compared (subclasses with lazy fields override this)."""
        return getattr(self, name)

    def __post_init__(self) -> None:
        for name in self._field_names():
            _freeze(getattr(self, name))

    def __setstate__(self, state: Any) -> None:
        # Unpickled and deep-copied results cross process boundaries in sweeps: their copied arrays are
        # frozen again. `state` is the instance dict, or (dict, slots) for classes with __slots__.
        if isinstance(state, tuple):
            state = {**(state[0] or {}), **(state[1] or {})}
        for name, value in state.items():
            object.__setattr__(self, name, _freeze(value))

    @property
    def summary(self) -> str:
        """What the result says, in words (a few lines)."""
        raise NotImplementedError(f"{type(self).__name__} must define `summary`.")

    def __str__(self) -> str:
        return self.summary

    def __repr__(self) -> str:
        names = self._repr_fields or tuple(name for name in self._field_names() if not name.startswith("_")
                                           and isinstance(getattr(self, name), (str, bool, numbers.Number)))
        return f"{type(self).__name__}(" + ", ".join(f"{name}={_short(getattr(self, name))}" for name in names) + ")"

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.summary)}</pre>"

    def _repr_pretty_(self, printer: Any, cycle: bool) -> None:
        printer.text(repr(self) if cycle else self.summary)

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if type(other) is not type(self):
            return NotImplemented
        return all(_same(self._value(name), other._value(name)) for name in self._field_names())

    def __ne__(self, other: object) -> bool:
        equal = self.__eq__(other)
        return equal if equal is NotImplemented else not equal

    def __hash__(self) -> int:
        return hash((type(self).__name__,) + tuple(_hashable(self._value(name)) for name in self._field_names()))
