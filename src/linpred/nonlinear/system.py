"""The nonlinear plant ``X'(t) = f(t, X(t), U_1(t - D_1), ..., U_m(t - D_m))``."""

import inspect
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_integer, positive_scalar
from ..loop.plant import DelayedInputs
from ._plant import SampledNonlinearPlant

__all__ = ["NonlinearDelaySystem", "VectorField", "Law"]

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


class NonlinearDelaySystem(DelayedInputs):
    """A nonlinear plant whose input channels arrive after distinct delays.

    ``X'(t) = f(t, X(t), [U_1(t - D_1), ..., U_m(t - D_m)])``. Instances are
    immutable.

    Parameters
    ----------
    f : callable
        ``f(t, x, u) -> dx/dt``. `x` (length n) and `u` (length m, the inputs
        acting now, in the user's channel order) are passed as Python lists of
        floats, because indexing them is much faster than indexing small
        NumPy arrays: write ``f`` with indexing and :mod:`math` or NumPy
        functions, and use ``np.asarray(x)`` before whole-vector arithmetic
        (``2 * x`` repeats a list). Return any sequence of n real numbers
        (list, tuple or array); do not modify `x` or `u`. What is checked:
        the first call of a simulation or of :meth:`rhs` in full (a sequence
        of n finite real numbers); every later call of the integrator for its
        length (an output that changes length or becomes None raises, naming
        the time); every sample's state for finiteness (a non-finite state
        ends the run as "diverged"). Later calls are not checked for type:
        a complex or None entry makes that finiteness check raise a
        TypeError that does not name `f`.

        Batches: when ``simulate`` gets ``x0`` of shape (n, B), `f` is called
        with ``x`` an array (n, B) and ``u`` an array (m, B) (``t`` a float)
        and must return (n, B), e.g. a list of n arrays of length B: index
        ``x[i]`` and use NumPy functions. A function that cannot (it raises,
        returns another shape, or other values than for one state at a time,
        checked on the first call) makes the batch run trace by trace with a
        :class:`~linpred.errors.VectorizationWarning`. To serve both, branch
        on ``x.__class__ is list`` (see :func:`linpred.examples.unicycle`).
    n : int
        Number of states.
    delays : sequence of float or DelaySchedule, length m
        Delay of each input channel, in the order of `u`. Zero and equal
        delays are allowed. A channel's delay may vary on a known schedule
        (:class:`~linpred.DelaySchedule`, :class:`~linpred.PeriodicDelay`):
        see :ref:`theory-time-varying`.
    states, inputs : str or sequence of str, optional
        Signal names, as in python-control: a list of names or a prefix
        (default ``"x"`` and ``"u"``).

    Attributes
    ----------
    f : callable
    n, m : int
    delays : numpy.ndarray, shape (m,)
        In the user's channel order.
    order : numpy.ndarray of int, shape (m,)
        Stable permutation sorting the channels by ascending delay.
    state_labels, input_labels : tuple of str
        Signal names.

    Examples
    --------
    >>> import math
    >>> from linpred.nonlinear import NonlinearDelaySystem
    >>> def f(t, x, u):
    ...     return [u[1] * math.cos(x[2]), u[1] * math.sin(x[2]), u[0]]
    >>> plant = NonlinearDelaySystem(f, 3, [0.5, 1.0])
    >>> plant.m, plant.order
    (2, array([0, 1]))
    >>> plant.rhs(0.0, [0.0, 0.0, 0.0], [0.1, 2.0])
    array([2. , 0. , 0.1])
    """

    __slots__ = ("_f", "_n")

    def __init__(self, f: VectorField, n: int, delays: ArrayLike, *, states: str | Sequence[str] | None = None,
                 inputs: str | Sequence[str] | None = None) -> None:
        if not callable(f):
            raise TypeError(f"`f` must be a callable f(t, x, u) -> dx/dt; found {type(f).__name__}.")
        check_signature(f, "f", 3, "f(t, x, u) -> dx/dt")
        self._f = f
        self._n = positive_integer(n, "n")
        self._set_inputs(delays, None, self._n, states, inputs)

    @property
    def f(self) -> VectorField:
        """The vector field ``f(t, x, u)``."""
        return self._f

    @property
    def n(self) -> int:
        """Number of states."""
        return self._n

    def rhs(self, t: float, x: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """``f(t, x, u)`` with the arguments and the output checked, as an array.

        Parameters
        ----------
        t : float
        x : array_like, shape (n,)
        u : array_like, shape (m,)

        Returns
        -------
        numpy.ndarray, shape (n,)

        Raises
        ------
        ValueError
            If `f` returns the wrong shape or a non-finite value.
        """
        state, inputs = float_list(x, "x", self.n), float_list(u, "u", self.m)
        call = f"f(t={float(t):g}, x={format_values(state)}, u={format_values(inputs)})"
        return check_returned(self._f(float(t), state, inputs), "f", (self.n,), call)

    def with_delays(self, delays: ArrayLike) -> "NonlinearDelaySystem":
        """The same vector field with other delays (for robustness studies).

        Parameters
        ----------
        delays : sequence of float, length m
            The new delays, user's channel order.

        Returns
        -------
        NonlinearDelaySystem
            Same vector field and signal names.

        Examples
        --------
        >>> from linpred.nonlinear import NonlinearDelaySystem
        >>> NonlinearDelaySystem(lambda t, x, u: u, 1, [1.0]).with_delays([1.2]).delays
        array([1.2])
        """
        return NonlinearDelaySystem(self._f, self._n, delays, states=self._states, inputs=self._inputs)

    def sampled(self, dt: float, *, substeps: int = 1) -> SampledNonlinearPlant:
        """The plant over one sample period, by RK4: what :func:`~linpred.simulate` advances.

        Parameters
        ----------
        dt : float
            Sample period.
        substeps : int, optional
            RK4 steps per piece of the period (default 1).

        Returns
        -------
        SampledNonlinearPlant
            With ``advance(t, x, held, d)``; made for one simulation (it
            accumulates the integration-error estimate).

        Examples
        --------
        >>> from linpred.nonlinear import NonlinearDelaySystem
        >>> NonlinearDelaySystem(lambda t, x, u: u, 1, [0.15]).sampled(0.1).history_length   # reads u_{k-2}
        2
        """
        if self.time_varying:
            from .varying import VaryingSampledNonlinearPlant  # it reads this module's class

            return VaryingSampledNonlinearPlant(self, positive_scalar(dt, "dt"), positive_integer(substeps, "substeps"))
        return SampledNonlinearPlant(self, positive_scalar(dt, "dt"), positive_integer(substeps, "substeps"))

    def _key(self) -> tuple[Any, ...]:
        return (id(self._f), self._n, self._delay_key(), self._states, self._inputs)

    def __eq__(self, other: object) -> bool:
        """Equal plants have the same vector field (the same object), delays and signal names."""
        return type(other) is type(self) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        name = getattr(self._f, "__name__", type(self._f).__name__)
        return f"NonlinearDelaySystem(f={name}, n={self.n}, m={self.m}, delays=[{', '.join(self._delay_text())}])"

    def __str__(self) -> str:
        name = getattr(self._f, "__qualname__", type(self._f).__name__)
        delays = ", ".join(f"{label}: {delay}" for label, delay in zip(self._inputs, self._delay_text()))
        return "\n".join([f"<NonlinearDelaySystem>: X'(t) = f(t, X(t), U_1(t - D_1), ..., U_m(t - D_m)), f = {name}",
                          f"Inputs ({self.m}): {list(self._inputs)}", f"States ({self.n}): {list(self._states)}",
                          f"Delays: {delays}"])
