"""The integrator of the nonlinear module: classical fourth-order Runge-Kutta on Python floats.

States are Python lists: for the few states of a typical plant, list
comprehensions over floats cost a fraction of the small-array overhead of
NumPy, and the user's ``f`` indexes lists faster than arrays. Every step
covers a piece of time on which the held inputs are constant (the callers
split the time axis where a delayed input switches), so the scheme keeps its
order 4 across switches.

An output of ``f`` whose length differs from the state's raises (strict
``zip`` in every stage), so a vector field that changes its output length
after the checked first call is caught rather than truncated.

Both steppers turn an error that the user's functions raise on non-finite
arguments (``math.cos(inf)``) or on float overflow into :class:`Diverged`,
and let any other error through.
"""

import math

__all__ = ["Diverged", "held", "with_laws"]


class Diverged(ArithmeticError):
    """The solution left the floating-point range inside a step."""


def _diverged(exc, *vectors):
    """Whether `exc` (raised by ``f`` or a law) is a symptom of divergence rather than a bug."""
    if isinstance(exc, OverflowError):
        return True
    try:
        return not all(math.isfinite(v) for vector in vectors for v in vector)
    except TypeError:
        return False


def _check_outputs(exc, n, t, outputs):
    """Raise a clear error if `exc` came from an output of ``f`` that is not a sequence of `n` numbers.

    ``f`` is checked in full on first use only; afterwards the strict ``zip``
    of every stage catches an output whose length changed, at no extra cost.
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


def held(f, t, x, u, h, steps):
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
            s = [xi + h2 * ai for xi, ai in zip(x, a, strict=True)]
            b = f(t + h2, s, u)
            s = [xi + h2 * bi for xi, bi in zip(x, b, strict=True)]
            c = f(t + h2, s, u)
            t = t + h
            s = [xi + h * ci for xi, ci in zip(x, c, strict=True)]
            d = f(t, s, u)
            x = s = [xi + h6 * (ai + 2.0 * (bi + ci) + di) for xi, ai, bi, ci, di in zip(x, a, b, c, d, strict=True)]
    except (ArithmeticError, ValueError, TypeError) as exc:
        _check_outputs(exc, len(x), t, (a, b, c, d))
        if _diverged(exc, s, u):
            raise Diverged(f"{type(exc).__name__} ({exc})") from exc
        raise
    return x


def with_laws(f, t, x, u, laws, h, steps):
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
            s = [xi + h2 * ai for xi, ai in zip(x, a, strict=True)]
            v = u[:]
            for j, law in laws:
                v[j] = law(tm, s)
            b = f(tm, s, v)
            s = [xi + h2 * bi for xi, bi in zip(x, b, strict=True)]
            v = u[:]
            for j, law in laws:
                v[j] = law(tm, s)
            c = f(tm, s, v)
            t = t + h
            s = [xi + h * ci for xi, ci in zip(x, c, strict=True)]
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
