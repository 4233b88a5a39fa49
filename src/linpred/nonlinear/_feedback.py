"""What the nonlinear controllers share, below the controllers and the time loops: the laws and the checked call.

:class:`_Feedback` is the base of :class:`~linpred.nonlinear.PredictorFeedback`,
:class:`~linpred.nonlinear.NominalFeedback` and the predictor for delay
schedules; the time loops (``_loop.py``, ``_batch.py``) read it, and the
controllers' files build on it.
"""

import numbers
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..loop.history import InputHistory
from ..loop.protocol import SampledController
from ._model import Law, check_returned, check_signature, float_list, format_values

__all__ = ["Laws", "check_laws", "read_inputs"]

#: The laws as given: one per channel, or one vector law.
Laws = Sequence[Law] | Law
LAW = "a callable kappa(t, x) -> float per channel, or one callable kappa(t, x) -> (m,) for all channels"


class _Component:
    """Channel `channel` of a vector law, ``kappa(t, x)[channel]`` (one per channel: each reads like a scalar law)."""

    __slots__ = ("law", "channel")

    def __init__(self, law: Law, channel: int) -> None:
        self.law, self.channel = law, channel

    def __call__(self, t: float, x: Any) -> Any:
        return self.law(t, x)[self.channel]

    def __repr__(self) -> str:
        return f"{getattr(self.law, '__name__', 'kappa')}(t, x)[{self.channel}]"


def check_laws(kappas: Laws, m: int | None = None) -> tuple[Laws, tuple[Law, ...], Law | None]:
    """The laws as ``(given, per-channel callables, vector law or None)``, checked; `m` channels if given."""
    if callable(kappas):
        check_signature(kappas, "kappas", 2, "kappa(t, x) -> (m,)")
        if m is None:
            raise ValueError("One vector law kappa(t, x) -> (m,) needs the number of channels: give "
                             "NominalFeedback(kappa, m=...) (or a list of m per-channel laws).")
        return kappas, tuple(_Component(kappas, j) for j in range(m)), kappas
    try:
        laws = tuple(kappas)
    except TypeError:
        raise TypeError(f"`kappas` must be {LAW}; found {type(kappas).__name__}.") from None
    if m is not None and len(laws) != m:
        raise ValueError(f"`kappas` must hold one law per input channel, m = {m} in all; found {len(laws)}. "
                         "Give the laws in the order of the plant's inputs u, or one vector law kappa(t, x) -> (m,).")
    if not laws:
        raise ValueError("`kappas` must hold at least one law kappa_i(t, x); found none.")
    for i, kappa in enumerate(laws):
        if not callable(kappa):
            raise TypeError(f"`kappas[{i}]` must be a callable kappa(t, x) -> float; found {type(kappa).__name__}.")
        check_signature(kappa, f"kappas[{i}]", 2, "kappa(t, x) -> float")
    return laws, laws, None


def read_inputs(values: Sequence[Any], times: Sequence[float]) -> list[float]:
    """The laws' outputs `values` as floats; anything but a real number (None, 1j, "1.5", True, an array) is named.

    The laws are checked in full on first use (:meth:`PredictorFeedback.check`);
    later calls cost one type test per value: a Python or NumPy float passes
    at once, an int is converted, the rest is refused with the time of the call.
    """
    out = []
    for i, (value, t) in enumerate(zip(values, times)):
        if type(value) is float or isinstance(value, np.floating):
            out.append(float(value))
        elif isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
            out.append(float(value))
        else:
            check_returned(value, f"kappas[{i}]", (), f"a later call kappas[{i}](t={t:g}, ...)")
            out.append(float(value))  # a 0-d array or a one-element sequence of a real number
    return out


class _Feedback(SampledController):
    """What both controllers share: laws, sampling, and the checked per-sample call."""

    predicts = False
    # Set once by _set in __init__ (immutable afterwards).
    kappas: Laws
    laws: tuple[Law, ...]
    vector_law: Law | None
    m: int
    dt: float | None
    n: int | None
    history_length: int
    # Defined by each controller: the full check and the unchecked call of the time loop.
    check: Callable[[float, list[float], list[float]], None]
    evaluate: Callable[[float, list[float], list[float]], tuple[list[float], Any]]
    evaluate_batch: Callable[[float, NDArray[np.float64], NDArray[np.float64]], tuple[NDArray[np.float64], Any]]

    def __init__(self, kappas: Laws, laws: tuple[Law, ...], vector: Law | None, dt: float | None,
                 history_length: int, n: int | None) -> None:
        self._set(kappas=kappas, laws=laws, vector_law=vector, m=len(laws), dt=dt, n=n,
                  history_length=history_length)

    def _held(self, t: float, x: ArrayLike, history: InputHistory) -> tuple[float, list[float], list[float]]:
        """Checked arguments of the public calls, as ``(t, x list, held list)`` (held: ``[0 (u_k); u_{k-1}; ...]``)."""
        if not isinstance(history, InputHistory) or history.m != self.m or history.length < self.history_length \
                or history.traces is not None:
            raise ValueError(f"`history` must be an InputHistory of one trace with m={self.m} and length >= "
                             f"{self.history_length}; found {history!r}. Create it with new_history().")
        x = float_list(x, "x", self.n if self.n is not None else np.size(x))
        held = [0.0] * self.m + history.vector().tolist()
        t = float(t)
        self.check(t, x, held)
        return t, x, held

    def _check_laws(self, t: float, x: list[float]) -> list[float]:
        """The laws at ``(t, x)`` with every output checked (shape, real, finite), as floats."""
        if self.vector_law is not None:
            out = check_returned(self.vector_law(t, x), "kappas", (self.m,), f"kappas(t={t:g}, x={format_values(x)})")
            return out.tolist()
        return [float(check_returned(kappa(t, x), f"kappas[{i}]", (), f"kappas[{i}](t={t:g}, x={format_values(x)})"))
                for i, kappa in enumerate(self.laws)]

    def control(self, t: float, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """The inputs ``U_i(t_k)`` for the state `x` measured at time `t`, user's channel order.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : array_like, shape (n,)
            Measured state ``X(t_k)``.
        history : InputHistory
            Held inputs ``u_{k-1}, u_{k-2}, ...``; push the result into it
            after applying it (or use :meth:`step`).

        Returns
        -------
        numpy.ndarray, shape (m,)

        Raises
        ------
        ValueError, TypeError
            If ``f`` or a law returns a wrong shape, a non-number or a
            non-finite value (checked at every call of this method).
        ArithmeticError
            If the prediction leaves the floating-point range.
        """
        return np.array(self.evaluate(*self._held(t, x, history))[0])
