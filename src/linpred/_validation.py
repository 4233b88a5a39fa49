"""Argument checks shared by every public entry point.

One helper per kind of check, so that every message has the same form:
what the argument must be, what was found, and how to fix it.
"""

import numbers
import sys
import warnings
from collections.abc import Iterable, Sequence
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import UnstableGainWarning

ArrayT = TypeVar("ArrayT", bound=np.ndarray)


def _shape_text(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def _has_bool(value: object) -> bool:
    """Whether `value` is or holds a boolean (a Python list ``[True, 0.5]`` converts silently to floats)."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype.kind == "b"
    return isinstance(value, (list, tuple)) and any(_has_bool(v) for v in value)


def _as_array(value: object, name: str, what: str) -> NDArray[Any]:
    """``np.array(value)``, with ragged nested sequences, booleans and non-numbers refused by name."""
    if _has_bool(value):
        raise TypeError(f"`{name}` must be {what}; found a boolean in {shown(value)}. "
                        "Write the number itself (1.0 rather than True).")
    try:
        array = np.array(value)
    except ValueError:  # ragged nested sequences
        raise ValueError(f"`{name}` must be a rectangular array; found nested sequences of different "
                         "lengths. Give every row the same number of entries.") from None
    except TypeError as exc:
        raise TypeError(f"`{name}` must be {what}; found {type(value).__name__} ({exc}).") from None
    if array.dtype.kind == "c":
        raise ValueError(f"`{name}` must be real; found complex entries. Pass the real part if it is real.")
    if array.dtype.kind not in "iuf":
        raise TypeError(f"`{name}` must be {what}; found {type(value).__name__} of dtype {array.dtype}.")
    return array


def real_array(value: object, name: str, shape: Sequence[int | None], *, fix: str = "") -> NDArray[np.float64]:
    """Return `value` as a finite float array of the given shape (a copy).

    Booleans, strings, complex numbers and ragged nested sequences are
    refused; integer arrays, NumPy scalars and 0-d arrays are accepted.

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
    array = _as_array(value, name, "a numeric array")
    if array.ndim != len(shape) or any(s is not None and s != f for s, f in zip(shape, array.shape)):
        message = f"`{name}` must have shape {_shape_text(shape)}; found {array.shape}."
        raise ValueError(f"{message} {fix}".rstrip())
    array = array.astype(float)
    if not np.all(np.isfinite(array)):
        if array.ndim == 0:
            raise ValueError(f"`{name}` must be finite; found {array.item()}.")
        bad = np.argwhere(~np.isfinite(array))[0]
        where = tuple(int(b) for b in bad) if array.ndim > 1 else int(bad[0])
        count = int(np.count_nonzero(~np.isfinite(array)))
        others = f" ({count} of its {array.size} entries are not finite)" if count > 1 else ""
        raise ValueError(f"`{name}` must be finite; found {array[tuple(bad)]} at index {where}{others}.")
    return array


def _scalar(value: object) -> object:
    """A 0-d real or integer NumPy array as its Python number; anything else unchanged."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        return value.item()
    return value


def _as_printed(array: NDArray[Any]) -> NDArray[np.float64]:
    """`array` as float64; a lower-precision NumPy float read as the decimal it prints as (``np.float32(0.1)``: 0.1)."""
    if array.dtype.kind == "f" and np.finfo(array.dtype).precision < np.finfo(float).precision:
        printed = [np.format_float_positional(v, unique=True, trim="0") for v in array.ravel()]
        return np.array([float(v) for v in printed]).reshape(array.shape)
    return array.astype(float)


def positive_scalar(value: object, name: str, *, allow_zero: bool = False) -> float:
    """Return `value` as a finite positive float (or nonnegative if `allow_zero`).

    Python and NumPy real numbers and 0-d arrays are accepted; booleans,
    strings and complex numbers are refused with :class:`TypeError`. A
    lower-precision NumPy float is read as the decimal it prints as:
    ``float(np.float32(0.1))`` is ``0.10000000149011612``, of which no delay of
    0.2 is a whole multiple; the user meant 0.1.
    """
    value = _scalar(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a real number; found {shown(value)} of type {type(value).__name__}.")
    value = float(_as_printed(np.asarray(value))) if isinstance(value, np.floating) else float(value)
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        expected = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"`{name}` must be finite and {expected}; found {value}.")
    return value


def positive_integer(value: object, name: str, *, allow_zero: bool = False) -> int:
    """Return `value` as a positive int (nonnegative if `allow_zero`); booleans and non-integral numbers are refused."""
    value = _scalar(value)
    kind = "a nonnegative integer" if allow_zero else "a positive integer"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be {kind}; found {shown(value)} of type {type(value).__name__}.")
    if value < (0 if allow_zero else 1):
        raise ValueError(f"`{name}` must be {kind}; found {value}.")
    return int(value)


def read_only(array: ArrayT) -> ArrayT:
    """Mark `array` read-only and return it."""
    array.flags.writeable = False
    return array


def check_delays(delays: object, m: int | None, name: str = "delays", *,
                 outputs: bool = False) -> NDArray[np.float64]:
    """Return `delays` as a read-only float array of length `m`, each finite and >= 0.

    A boolean is refused (``True`` is not a delay); a scalar is accepted for
    ``m = 1``. With ``m=None`` any number of delays, at least one, is accepted.
    With `outputs`, the delays are sensor delays, one per row of ``C``, and
    the messages say so.
    """
    what, where = ("measured output", "rows of C") if outputs else ("input channel", "columns of B")
    array = np.atleast_1d(_as_array(delays, name, "real numbers (delays in seconds)"))
    if m is None and array.shape == (0,):
        raise ValueError(f"`{name}` must hold one delay per {what}; found none. "
                         "A plant needs at least one input.")
    if m is None and array.ndim == 1:
        m = array.shape[0]
    if array.ndim != 1 or array.shape[0] != m:
        raise ValueError(
            f"`{name}` must hold one delay per {what}, {m} in all; found shape {array.shape}. "
            f"Give a sequence of {m} nonnegative numbers in the order of the {where}."
        )
    delays = _as_printed(array)  # np.float32(0.3) is the delay 0.3, a whole number of samples of dt = 0.1
    bad = ~np.isfinite(delays) | (delays < 0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        meaning = ("A sensor delay is the age of a measurement when it reaches the controller." if outputs
                   else "A delay is the time an input takes to reach the plant.")
        raise ValueError(
            f"`{name}` must be finite and >= 0; found {delays[i]} for {'output' if outputs else 'channel'} {i}. "
            f"{meaning}"
        )
    return read_only(delays)


def check_plant_matrices(A: ArrayLike, B: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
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


def check_gain(K: object, n: int, m: int, name: str = "K") -> NDArray[np.float64]:
    """Return `K` as a finite ``(m, n)`` array (``u = K x``)."""
    return real_array(K, name, (m, n), fix=f"linpred uses u = K x: one row per input ({m}) and one column "
                                           f"per state ({n}). If K came from control.place or control.lqr, "
                                           "use -K or linpred.place_gain / linpred.lqr_gain.")


def sign_hint(A: NDArray[np.float64], B: NDArray[np.float64], K: NDArray[np.float64]) -> str:
    """A sentence for a message about a gain `K` with ``A + B K`` not Hurwitz when ``A - B K`` is: a flipped sign.

    python-control's ``place`` and ``lqr`` return the gain of ``u = -K x``;
    linpred's convention is ``u = K x``. Returns ``""`` when ``A - B K`` is
    not Hurwitz either (or ``K`` is zero).
    """
    if not np.any(K):
        return ""
    if np.linalg.eigvals(A - B @ K).real.max() < 0:
        return (" The gain with the opposite sign is stabilizing (max Re eig(A - B K) < 0): linpred uses u = K x, "
                "while control.place and control.lqr return K for u = -K x. Pass -K, or design with "
                "linpred.place_gain / linpred.lqr_gain, which flip the sign for you.")
    return ""


def warn_if_not_hurwitz(A: NDArray[np.float64], B: NDArray[np.float64], K: NDArray[np.float64],
                        stacklevel: int = 2) -> None:
    """Warn with :class:`UnstableGainWarning` when ``A + B K`` has an eigenvalue with ``Re >= 0``."""
    abscissa = np.linalg.eigvals(A + B @ K).real.max()
    if abscissa >= 0:
        warnings.warn(f"A + B K is not Hurwitz (spectral abscissa {abscissa:.4g} >= 0): even a perfect "
                      "predictor will not stabilize this loop." + sign_hint(A, B, K), UnstableGainWarning,
                      stacklevel=stacklevel + 1)


def signal_names(names: str | Iterable[str] | None, count: int, prefix: str, name: str) -> tuple[str, ...]:
    """Names of `count` signals, as python-control takes them: None (``prefix[i]``), a prefix string, or a list.

    Parameters
    ----------
    names : None, str or sequence of str
        None gives ``"x[0]", "x[1]", ...`` with the default `prefix`; a
        string is a prefix; a sequence gives one name per signal.
    count : int
        Number of signals.
    prefix : str
        Default prefix.
    name : str
        Argument name used in messages.

    Returns
    -------
    tuple of str
    """
    if names is None or isinstance(names, str):
        return tuple(f"{names or prefix}[{i}]" for i in range(count))
    try:
        names = tuple(names)
    except TypeError:
        raise TypeError(f"`{name}` must be None, a prefix string or a sequence of {count} names; "
                        f"found {type(names).__name__}.") from None
    if len(names) != count or not all(isinstance(label, str) for label in names):
        raise ValueError(f"`{name}` must hold {count} names (strings), one per signal; found {names!r:.80}.")
    if len(set(names)) != count:
        raise ValueError(f"`{name}` must hold distinct names; found {names!r:.80}.")
    return names


def show_progress(progress: object) -> bool:
    """Whether to draw a progress bar: `progress` itself, or with None (auto) whether standard error is a terminal."""
    if progress is None:  # auto: a bar on a terminal, none in CI logs or files
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not isinstance(progress, bool):
        raise TypeError(f"`progress` must be True, False or None (auto); found {type(progress).__name__}.")
    return progress


def _plain(value: object) -> object:
    if isinstance(value, np.generic) or (isinstance(value, np.ndarray) and value.ndim == 0):
        return value.item()
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


def shown(value: object) -> str:
    """``repr(value)`` with NumPy scalars (also inside a list or tuple) shown as the Python numbers or strings
    they hold: ``400.0``, not ``np.float64(400.0)``. For messages."""
    return repr(_plain(value))
