"""The integrator of the nonlinear module: classical fourth-order Runge-Kutta on Python floats.

States are Python lists: for the few states of a typical plant, list
comprehensions over floats cost a fraction of the small-array overhead of
NumPy, and the user's ``f`` indexes lists faster than arrays. Every step
covers a piece of time on which the held inputs are constant (the callers
split the time axis where a delayed input switches), so the scheme keeps its
order 4 across switches.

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
    s = x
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
            x = s = [xi + h6 * (ai + 2.0 * (bi + ci) + di) for xi, ai, bi, ci, di in zip(x, a, b, c, d)]
    except (ArithmeticError, ValueError) as exc:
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
            x = s = [xi + h6 * (ai + 2.0 * (bi + ci) + di) for xi, ai, bi, ci, di in zip(x, a, b, c, d)]
    except (ArithmeticError, ValueError) as exc:
        if _diverged(exc, s, v):
            raise Diverged(f"{type(exc).__name__} ({exc})") from exc
        raise
    return x
