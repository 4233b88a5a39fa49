"""Argument checks shared by every public entry point.

One helper per kind of check, so that every message has the same form:
what the argument must be, what was found, and how to fix it.
"""

import numbers
import warnings

import numpy as np

from .errors import UnstableGainWarning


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


def check_delays(delays, m, name="delays"):
    """Return `delays` as a read-only float array of length `m`, each finite and >= 0."""
    array = np.atleast_1d(np.asarray(delays))
    if array.dtype.kind not in "biuf":
        raise TypeError(f"`{name}` must be real numbers; found {delays!r}.")
    if array.ndim != 1 or array.shape[0] != m:
        raise ValueError(
            f"`{name}` must hold one delay per input channel, {m} in all; found shape {array.shape}. "
            f"Give a sequence of {m} nonnegative numbers in the order of the columns of B."
        )
    delays = array.astype(float)
    bad = ~np.isfinite(delays) | (delays < 0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"`{name}` must be finite and >= 0; found {delays[i]} for channel {i}. "
            "A delay is the time an input takes to reach the plant."
        )
    return read_only(delays)


def check_plant_matrices(A, B):
    """Return ``A`` (n, n) and ``B`` (n, m) as finite float arrays, or raise naming the culprit."""
    n = np.shape(A)[0] if np.ndim(A) == 2 else None
    A = real_array(A, "A", (n, n), fix="The state matrix must be square, n x n.")
    B = real_array(B, "B", (A.shape[0], None),
                   fix="B needs one row per state and one column per input; "
                       "for a single input use B.reshape(-1, 1).")
    if A.shape[0] == 0:
        raise ValueError("`A` must have at least one state; found shape (0, 0). A plant needs n >= 1 states.")
    if B.shape[1] == 0:
        raise ValueError(f"`B` must have at least one column (one input channel); found shape {B.shape}.")
    return A, B


def check_gain(K, n, m, name="K"):
    """Return `K` as a finite ``(m, n)`` array (``u = K x``)."""
    return real_array(K, name, (m, n), fix=f"linpred uses u = K x: one row per input ({m}) and one column "
                                           f"per state ({n}). If K came from control.place or control.lqr, "
                                           "use -K or linpred.place_gain / linpred.lqr_gain.")


def warn_if_not_hurwitz(closed_loop, stacklevel=2):
    """Warn with :class:`UnstableGainWarning` when `closed_loop` has an eigenvalue with ``Re >= 0``."""
    abscissa = np.linalg.eigvals(closed_loop).real.max()
    if abscissa >= 0:
        warnings.warn(f"A + B K is not Hurwitz (spectral abscissa {abscissa:.4g} >= 0): even a perfect "
                      "predictor will not stabilize this loop.", UnstableGainWarning, stacklevel=stacklevel + 1)


def plant_matrices(plant, name="plant"):
    """Return the checked ``A`` (n, n) and ``B`` (n, m) of a plant given in any of the accepted forms.

    Parameters
    ----------
    plant : DelaySystem, control.StateSpace or (A, B)
        A :class:`~linpred.DelaySystem`, a continuous-time
        :class:`control.StateSpace`, or a tuple or list of two arrays.
    name : str, optional
        Argument name used in the messages.

    Returns
    -------
    A, B : numpy.ndarray
    """
    import control

    from .system import DelaySystem

    if isinstance(plant, DelaySystem):
        return plant.A, plant.B
    if isinstance(plant, control.StateSpace):
        if plant.dt not in (0, None):
            raise ValueError(f"`{name}` must be continuous-time; found a discrete-time StateSpace with "
                             f"dt={plant.dt}. Pass the continuous model.")
        return check_plant_matrices(plant.A, plant.B)
    if isinstance(plant, (tuple, list)) and len(plant) == 2:
        return check_plant_matrices(*plant)
    found = f"a {type(plant).__name__} of length {len(plant)}" if isinstance(plant, (tuple, list)) else \
        type(plant).__name__
    raise TypeError(f"`{name}` must be a linpred.DelaySystem, a control.StateSpace or a pair (A, B); found "
                    f"{found}. For matrices, pass them as one argument: f((A, B), ...).")
