"""Argument checks shared by every public entry point.

One helper per kind of check, so that every message has the same form:
what the argument must be, what was found, and how to fix it.
"""

import numbers

import numpy as np


def _shape_text(shape):
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def real_array(value, name, shape, *, fix=""):
    """Return `value` as a finite float array of the given shape (a copy).

    Parameters
    ----------
    value : array_like
        The argument as the user passed it.
    name : str
        Argument name used in the message.
    shape : tuple of int or None
        Expected shape; ``None`` accepts any length along that axis.
    fix : str, optional
        A sentence appended to shape errors that says how to fix the call.
    """
    try:
        array = np.array(value)
    except (TypeError, ValueError) as exc:  # ragged nested sequences
        raise TypeError(f"`{name}` must be a numeric array; found {type(value).__name__} ({exc}).") from None
    if array.dtype.kind == "c":
        raise ValueError(f"`{name}` must be real; found complex entries. Pass the real part if it is real.")
    if array.dtype.kind not in "biuf":
        raise TypeError(f"`{name}` must be a numeric array; found {type(value).__name__} of dtype {array.dtype}.")
    if array.ndim != len(shape) or any(s is not None and s != f for s, f in zip(shape, array.shape)):
        message = f"`{name}` must have shape {_shape_text(shape)}; found {array.shape}."
        raise ValueError(f"{message} {fix}".rstrip())
    array = array.astype(float)
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        where = tuple(int(b) for b in bad) if array.ndim > 1 else int(bad[0])
        raise ValueError(f"`{name}` must be finite; found {array[tuple(bad)]} at index {where}.")
    return array


def positive_scalar(value, name, *, allow_zero=False):
    """Return `value` as a finite positive float (or nonnegative if `allow_zero`)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a real number; found {type(value).__name__}.")
    value = float(value)
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        expected = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"`{name}` must be finite and {expected}; found {value}.")
    return value


def positive_integer(value, name):
    """Return `value` as a positive int; booleans and non-integral numbers are refused."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be a positive integer; found {value!r} of type {type(value).__name__}.")
    if value < 1:
        raise ValueError(f"`{name}` must be a positive integer; found {value}.")
    return int(value)


def read_only(array):
    """Mark `array` read-only and return it."""
    array.flags.writeable = False
    return array
