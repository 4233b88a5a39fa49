"""The integrator of the nonlinear module: classical fourth-order Runge-Kutta on Python floats.

States are Python lists: for the few states of a typical plant, list
comprehensions over floats cost a fraction of the small-array overhead of
NumPy, and the user's ``f`` indexes lists faster than arrays. Every step
covers a piece of time on which the held inputs are constant (the callers
split the time axis where a delayed input switches), so the scheme keeps its
order 4 across switches.

An output of ``f`` whose length differs from the state's raises (the last
combination of a step zips the state with all four stage outputs strictly;
the stages before it need not, since a short or long stage output reaches
that zip), so a vector field that changes its output length after the
checked first call is caught rather than truncated.

Both steppers turn an error that the user's functions raise on non-finite
arguments (``math.cos(inf)``) or on float overflow into :class:`Diverged`,
and let any other error through.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # the types of the user functions
    from ._model import Law, VectorField

__all__ = ["Diverged", "held", "with_laws", "advance", "ErrorEstimate", "STRIDE", "TOLERANCE", "FLOOR"]

#: Every STRIDE-th plant step is also integrated with twice the substeps (the error estimate).
STRIDE = 32
#: Estimated plant integration error, relative to the largest state of the run, above which simulate warns.
TOLERANCE = 1e-6
#: States below FLOOR times the largest checked state count as that size in the relative error.
FLOOR = 1e-6
#: Largest factor by which the recommended substeps may exceed the current ones.
MAX_REFINEMENT = 1024

#: A state: a list of floats (one run) or an array (n, B) (a batch).
State = TypeVar("State")


class Diverged(ArithmeticError):
    """The solution left the floating-point range inside a step."""


def _diverged(exc: BaseException, *vectors: Iterable[float]) -> bool:
    """Whether `exc` (raised by ``f`` or a law) is a symptom of divergence rather than a bug."""
    if isinstance(exc, OverflowError):
        return True
    try:
        return not all(math.isfinite(v) for vector in vectors for v in vector)
    except TypeError:
        return False


def _check_outputs(exc: BaseException, n: int, t: float, outputs: Iterable[Any]) -> None:
    """Raise a clear error if `exc` came from an output of ``f`` that is not a sequence of `n` numbers.

    ``f`` is checked in full on first use only; afterwards the strict ``zip``
    that ends every step catches an output whose length changed.
    """
    for value in outputs:
        try:
            found = len(value)
        except TypeError:
            raise TypeError(f"`f` must return a sequence of {n} numbers at every call; a call near t = {t:g} "
                            f"returned {type(value).__name__} (it returned {n} numbers on first use).") from exc
        if found != n:
            raise ValueError(f"`f` must return a sequence of {n} numbers at every call; a call near t = {t:g} "
                             f"returned {found} (it returned {n} on first use).") from exc


def held(f: VectorField, t: float, x: list[float], u: list[float], h: float, steps: int) -> list[float]:
    """Integrate ``x' = f(t, x, u)`` with constant `u` over ``[t, t + h]`` in `steps` RK4 steps.

    Parameters
    ----------
    f : callable
        ``f(t, x, u)`` returning a sequence of ``len(x)`` numbers.
    t : float
        Start time.
    x : list of float
        State at `t` (not modified).
    u : list of float
        Inputs, constant on the interval.
    h : float
        Length of the interval.
    steps : int
        Number of equal RK4 steps.

    Returns
    -------
    list of float
        The state at ``t + h``.
    """
    h = h / steps
    h2, h6 = 0.5 * h, h / 6.0
    s = a = b = c = d = x
    try:
        for _ in range(steps):
            a = f(t, x, u)
            s = [xi + h2 * ai for xi, ai in zip(x, a)]
            b = f(t + h2, s, u)
            s = [xi + h2 * bi for xi, bi in zip(x, b)]
            c = f(t + h2, s, u)
            t = t + h
            s = [xi + h * ci for xi, ci in zip(x, c)]
            d = f(t, s, u)
            x = s = [xi + h6 * (ai + 2.0 * (bi + ci) + di) for xi, ai, bi, ci, di in zip(x, a, b, c, d, strict=True)]
    except (ArithmeticError, ValueError, TypeError) as exc:
        _check_outputs(exc, len(x), t, (a, b, c, d))
        if _diverged(exc, s, u):
            raise Diverged(f"{type(exc).__name__} ({exc})") from exc
        raise
    return x


def with_laws(f: VectorField, t: float, x: list[float], u: list[float], laws: Sequence[tuple[int, Law]], h: float,
              steps: int) -> list[float]:
    """Like :func:`held`, with the inputs of some channels given by laws of the current state.

    At every stage ``(t_s, x_s)``, input ``j`` of each ``(j, law)`` in `laws`
    is ``law(t_s, x_s)``; the other entries of `u` are held.

    Parameters
    ----------
    f : callable
    t : float
    x : list of float
    u : list of float
        Held inputs; the entries of the law channels are ignored.
    laws : sequence of (int, callable)
        Channel and law ``kappa(t, x) -> float``.
    h : float
    steps : int

    Returns
    -------
    list of float
    """
    h = h / steps
    h2, h6 = 0.5 * h, h / 6.0
    s, v = x, u
    a = b = c = d = x
    try:
        for _ in range(steps):
            v = u[:]  # a fresh list per stage: f may keep or return the one it is given
            for j, law in laws:
                v[j] = law(t, x)
            a = f(t, x, v)
            tm = t + h2
            s = [xi + h2 * ai for xi, ai in zip(x, a)]
            v = u[:]
            for j, law in laws:
                v[j] = law(tm, s)
            b = f(tm, s, v)
            s = [xi + h2 * bi for xi, bi in zip(x, b)]
            v = u[:]
            for j, law in laws:
                v[j] = law(tm, s)
            c = f(tm, s, v)
            t = t + h
            s = [xi + h * ci for xi, ci in zip(x, c)]
            v = u[:]
            for j, law in laws:
                v[j] = law(t, s)
            d = f(t, s, v)
            x = s = [xi + h6 * (ai + 2.0 * (bi + ci) + di) for xi, ai, bi, ci, di in zip(x, a, b, c, d, strict=True)]
    except (ArithmeticError, ValueError, TypeError) as exc:
        _check_outputs(exc, len(x), t, (a, b, c, d))
        if _diverged(exc, s, v):
            raise Diverged(f"{type(exc).__name__} ({exc})") from exc
        raise
    return x


def advance(stepper: Callable[[VectorField, float, State, Any, float, int], State], f: VectorField,
            pieces: Iterable[tuple[float, float, Any]], x: State, steps: int) -> State:
    """The state after consecutive pieces ``(t, h, u)`` of constant inputs, `steps` RK4 steps on each.

    `stepper` is :func:`held` (lists) or its batch twin (arrays).
    """
    for t, h, u in pieces:
        x = stepper(f, t, x, u, h, steps)
    return x


class ErrorEstimate:
    """Step-doubling (Richardson) estimate of the plant integration error, per trace.

    On every :data:`STRIDE`-th plant step the loop integrates the step again
    with twice the substeps; for RK4 the local error of the step is then
    ``16/15 |x_h - x_{h/2}|`` (step doubling for order 4), taken relative to
    the state's size on the step, ``max(|x_k|, |x_{k+1}|, FLOOR |x|_peak)``
    (infinity norms; ``|x|_peak`` the largest checked state so far, so that
    a state decaying to zero does not count rounding as error).
    The run's figure is the mean relative local error of the checked steps
    times the number of steps: the relative error accumulated when the loop
    neither damps nor amplifies it. A contracting loop forgets early errors
    (the figure then overestimates); an error concentrated in a few steps is
    over- or underestimated by up to a factor STRIDE.

    Parameters
    ----------
    size : tuple of int
        ``()`` for one run, ``(B,)`` for a batch.
    """

    def __init__(self, size: tuple[int, ...] = ()) -> None:
        self.total, self.checked, self.peak = np.zeros(size), np.zeros(size, dtype=int), np.zeros(size)
        self.worst = 0.0
        #: ``(replay, trace or None, x, floor)`` of the checked step with the largest local error.
        self.replay: tuple[Callable[[int], Any], int | None, Any, Any] | None = None

    def add(self, x: Any, coarse: Any, fine: Any, replay: Callable[[int], Any], alive: Any = True) -> None:
        """Record one checked step from `x`: the state with the run's substeps and with twice as many.

        `replay(steps)` integrates the step again (for the recommendation);
        `alive` masks traces that already diverged.
        """
        with np.errstate(invalid="ignore"):
            self.peak = np.where(alive, np.maximum(self.peak, np.abs(x).max(axis=0)), self.peak)
        local = np.where(alive, local_error(x, coarse, fine, FLOOR * self.peak), 0.0)
        self.total += local
        self.checked += alive
        top = float(local.max())
        if top > self.worst:
            column = int(np.argmax(local)) if local.ndim else None
            self.worst, self.replay = top, (replay, column, x, FLOOR * self.peak)

    @classmethod
    def stack(cls, estimates: Sequence[ErrorEstimate]) -> ErrorEstimate:
        """One batch estimate from the estimates of single runs."""
        out = cls((len(estimates),))
        for b, one in enumerate(estimates):
            out.total[b], out.checked[b] = one.total, one.checked
            if one.worst > out.worst:
                out.worst, out.replay = one.worst, one.replay
        return out

    def figures(self, taken: int | NDArray[np.int_]) -> NDArray[np.float64]:
        """The estimated relative error of each trace after `taken` plant steps (int or array of int)."""
        return self.total / np.maximum(self.checked, 1) * taken

    def recommend(self, figure: float, substeps: int) -> tuple[int | None, float]:
        """Smallest ``substeps * 2**j`` whose estimated error is below :data:`TOLERANCE`, and that estimate.

        Replays the checked step with the largest local error at finer
        substeps and scales `figure` by the ratio of its local errors;
        ``(None, estimate at the finest tried)`` when even
        ``MAX_REFINEMENT * substeps`` does not reach the tolerance.
        """
        assert self.replay is not None, "a figure above the tolerance comes from a checked step"
        replay, column, x, floor = self.replay
        estimate, steps = figure, substeps
        while steps < MAX_REFINEMENT * substeps:
            steps *= 2
            local = local_error(x, replay(steps), replay(2 * steps), floor)
            estimate = figure * float(local if column is None else local[column]) / self.worst
            if estimate <= TOLERANCE:
                return steps, estimate
        return None, estimate


def local_error(x: Any, coarse: Any, fine: Any, floor: Any) -> NDArray[np.float64]:
    """Richardson's local error of an RK4 step from `x` (the step, and the step halved), relative, per trace.

    States smaller than `floor` count as `floor`.
    """
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        change = np.abs(np.subtract(coarse, fine)).max(axis=0) * (16.0 / 15.0)
        size = np.maximum(np.maximum(np.abs(x).max(axis=0), np.abs(fine).max(axis=0)), floor)
        local = np.where(change == 0, 0.0, change / size)
    return np.where(np.isnan(local), np.inf, local)
