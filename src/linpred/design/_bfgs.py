"""BFGS with a weak Wolfe line search, for nonsmooth functions such as a spectral abscissa.

Lewis and Overton (Math. Programming 141, 2013) show that BFGS with an
inexact line search that asks only for the *weak* Wolfe conditions
(sufficient decrease, and a directional derivative that has grown enough)
works on nonsmooth functions, where a strong Wolfe search (SciPy's) fails
at the kinks. The search brackets by doubling and bisection. The run ends
when the line search cannot find a step (at a kink whose neighbourhood
the quadratic model no longer describes), when the gradient is tiny, or
when the value stops decreasing.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Sufficient decrease and curvature constants of the weak Wolfe conditions.
ARMIJO, CURVATURE = 1e-4, 0.9

#: ``f(x) -> (value, gradient)``.
Objective = Callable[[NDArray[np.float64]], tuple[float, NDArray[np.float64]]]


#: ``f(x, above) -> (value, gradient)``, which may return any value above `above` (and any gradient) once it
#: knows that the value exceeds `above`: a trial point the line search rejects on its value alone.
Bounded = Callable[[NDArray[np.float64], float], tuple[float, NDArray[np.float64]]]
#: ``abandon(iteration, value) -> reason``: a non-empty reason ends the run after that iteration.
Abandon = Callable[[int, float], str]
#: Trial steps of one line search, and how many of them may double the step.
LINE_STEPS, DOUBLINGS = 15, 5


@dataclass
class Minimum:
    """The end of one run: point, value, gradient, iterations, evaluations and why it stopped."""

    x: np.ndarray
    value: float
    gradient: np.ndarray
    iterations: int
    evaluations: int
    converged: bool
    reason: str
    abandoned: bool = False


#: A step of the line search: ``(t, x_t, f_t, g_t, evaluations, wolfe)``.
Step = tuple[float, NDArray[np.float64], float, NDArray[np.float64], int, bool]


def _weak_wolfe(func: Bounded, x: NDArray[np.float64], value: float, slope: float, direction: NDArray[np.float64],
                verify: Objective | None) -> Step | None:
    """A step along `direction`: ``(t, x_t, f_t, g_t, evaluations, wolfe)`` or None if nothing decreases.

    ``wolfe`` is False when only the sufficient decrease holds (the slope
    kept its sign over every doubling: the steep side of a kink, or a
    quadratic model far too small). With `verify`, a step is taken only on
    the exact function's value.
    """
    low, high, t, best = 0.0, np.inf, 1.0, None
    for count in range(1, LINE_STEPS + 1):
        trial = x + t * direction
        bound = value + ARMIJO * t * slope
        f, g = func(trial, bound)
        if verify is not None and np.isfinite(f) and f <= bound and g @ direction >= CURVATURE * slope:
            f, g = verify(trial)
        if not np.isfinite(f) or f > bound:
            high = t
        elif g @ direction < CURVATURE * slope:
            low, best = t, (t, trial, f, g)
            if count > DOUBLINGS and not np.isfinite(high):
                break  # the slope keeps its sign (the steep side of a kink): the decrease found will do
        else:
            return t, trial, f, g, count, True
        t = (low + high) / 2 if np.isfinite(high) else 2 * low
    if best is None:
        return None
    # A sufficient decrease without the curvature condition (a kink): take it if the exact function agrees.
    f, g = best[2:] if verify is None else verify(best[1])
    return (best[0], best[1], f, g, count + 1, False) if f <= value + ARMIJO * best[0] * slope else None


def minimize(func: Objective, x0: ArrayLike, *, verify: Objective | None = None, max_iterations: int = 100,
             gtol: float = 1e-8, ftol: float = 1e-7, abandon: Abandon | None = None,
             bounded: Bounded | None = None) -> Minimum:
    """Minimize ``func(x) -> (value, gradient)`` from `x0` by BFGS with a weak Wolfe line search.

    `verify(x) -> (value, gradient)`, if given, is the exact function: `func`
    may be a cheap local model of it (roots followed by Newton's method),
    and every step is taken only after `verify` confirms it. `abandon`, if
    given, is asked after every iteration whether the run is worth going on
    (a run it stops is returned with ``abandoned`` set and its reason).
    `bounded`, if given, is `func` told the value above which the line
    search rejects a trial point (it may stop computing there).

    Returns
    -------
    Minimum
    """
    x = np.asarray(x0, dtype=float)
    value, gradient = (func if verify is None else verify)(x)
    evaluations = 1
    if not np.isfinite(value):
        return Minimum(x, value, gradient, 0, evaluations, False, "the function is not finite at the start")
    H = np.eye(x.size) / max(float(np.linalg.norm(gradient)), 1.0)
    for iteration in range(1, max_iterations + 1):
        if np.linalg.norm(gradient) <= gtol:
            return Minimum(x, value, gradient, iteration - 1, evaluations, True, "the gradient vanished")
        direction = -H @ gradient
        slope = float(gradient @ direction)
        if slope >= 0:  # H lost positive definiteness to rounding: restart it
            H = np.eye(x.size) / max(float(np.linalg.norm(gradient)), 1.0)
            direction, slope = -H @ gradient, -float((H @ gradient) @ gradient)
        found = _weak_wolfe(bounded or (lambda trial, _: func(trial)), x, value, slope, direction, verify)
        if found is None:
            return Minimum(x, value, gradient, iteration, evaluations + LINE_STEPS, True,
                           "no step decreases the value (a kink of the function: a nonsmooth local minimum)")
        t, new_x, new_value, new_gradient, count, wolfe = found
        evaluations += count
        s, y = new_x - x, new_gradient - gradient
        decrease = value - new_value
        x, value, gradient = new_x, new_value, new_gradient
        if not wolfe and t >= 2 ** DOUBLINGS:
            H = H * t  # the model's steps were far too short: lengthen them as the search did
        elif s @ y > 1e-12 * np.linalg.norm(s) * np.linalg.norm(y):
            rho = 1 / (s @ y)
            V = np.eye(x.size) - rho * np.outer(s, y)
            H = V @ H @ V.T + rho * np.outer(s, s)
        if decrease <= ftol * max(1.0, abs(value)):
            return Minimum(x, value, gradient, iteration, evaluations, True, "the value stopped decreasing")
        reason = abandon(iteration, value) if abandon is not None else ""
        if reason:
            return Minimum(x, value, gradient, iteration, evaluations, False, reason, abandoned=True)
    return Minimum(x, value, gradient, max_iterations, evaluations, False,
                   f"the iteration limit ({max_iterations}) was reached while the value still decreased")
