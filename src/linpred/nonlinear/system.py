"""The nonlinear plant ``X'(t) = f(t, X(t), U_1(t - D_1), ..., U_m(t - D_m))``."""

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_integer, positive_scalar
from ..loop.plant import DelayedInputs
from ._model import Law, VectorField, check_returned, check_signature, float_list, format_values
from ._plant import SampledNonlinearPlant

__all__ = ["NonlinearDelaySystem", "VectorField", "Law"]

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
