"""The linearization of a nonlinear delayed plant at an equilibrium: design on it, validate on the plant.

At an equilibrium ``f(t, x_eq, u_eq) = 0`` the plant
``X' = f(t, X, U(t - D))`` is, to first order in ``x = X - x_eq`` and
``u = U - u_eq``, the :class:`~linpred.DelaySystem`
``x' = A x + sum_i b_i u_i(t - D_i)`` with ``A = df/dx`` and ``B = df/du``
at the equilibrium, and the same delays (a delay does not change the
Jacobian, only when the input arrives).

The Jacobians come from central differences with the step chosen for
double precision, and from the complex step when ``f`` accepts complex
arguments and agrees with the differences (exact to rounding: there is no
subtraction). Both are checked: the difference quotients at two steps
estimate the error, and one-sided quotients that do not come together as
the step halves reveal a point where ``f`` is not differentiable.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

from .._result import Result
from .._validation import real_array
from ..linear.system import DelaySystem
from .system import NonlinearDelaySystem, format_values

__all__ = ["Jacobians", "jacobians", "linearize"]

EPS = np.finfo(float).eps
#: Central differences with step h have truncation error ~ h^2 and rounding ~ eps / h: best near eps^(1/3).
STEP = EPS ** (1 / 3)
#: Complex step: small enough that h^2 vanishes beside eps, any size works (there is no cancellation).
COMPLEX_STEP = 1e-20


@dataclass(frozen=True, eq=False, repr=False)
class Jacobians(Result):
    """``A = df/dx`` and ``B = df/du`` of a plant at a point, with how they were computed and their error.

    Attributes
    ----------
    A : numpy.ndarray, shape (n, n)
    B : numpy.ndarray, shape (n, m)
    method : str
        ``"complex step"`` or ``"central differences"``.
    step : numpy.ndarray, shape (n + m,)
        The step used for each of ``x_eq`` then ``u_eq`` (relative to its size for central differences).
    error : float
        Estimated largest absolute error of an entry of ``[A B]``.
    residual : numpy.ndarray, shape (n,)
        ``f(t, x_eq, u_eq)``: zero at an equilibrium.

    Examples
    --------
    >>> import math
    >>> from linpred.nonlinear import NonlinearDelaySystem, jacobians
    >>> pendulum = NonlinearDelaySystem(lambda t, x, u: [x[1], math.sin(x[0]) + u[0]], 2, [0.1])
    >>> found = jacobians(pendulum, [0.0, 0.0], [0.0])
    >>> found.A.round(10), found.method, bool(found.error < 1e-8)
    (array([[0., 1.],
           [1., 0.]]), 'central differences', True)
    """

    A: np.ndarray
    B: np.ndarray
    method: str
    step: np.ndarray
    error: float
    residual: np.ndarray

    _repr_fields = ("method", "error")

    @property
    def summary(self) -> str:
        """The Jacobians' sizes, method and error in words."""
        n, m = self.B.shape
        return (f"Jacobians A ({n} x {n}) and B ({n} x {m}) by {self.method}; estimated error of an entry "
                f"<= {self.error:.2g}; |f| at the point {np.abs(self.residual).max(initial=0.0):.2g}.")


def _evaluate(plant: NonlinearDelaySystem, t: float, z: NDArray[Any], dtype: DTypeLike = float) -> NDArray[Any]:
    """``f(t, x, u)`` at ``z = [x; u]`` as an array (complex arguments for the complex step)."""
    n = plant.n
    x, u = z[:n].tolist(), z[n:].tolist()
    with np.errstate(all="ignore"):
        return np.asarray(plant.f(t, x, u), dtype=dtype)


def _real(plant: NonlinearDelaySystem, t: float, z: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    """``f`` at ``z`` in real arithmetic; an error raised by ``f`` itself is named with the point."""
    try:
        with np.errstate(all="ignore"):  # a non-finite value is reported by the checks, with the point
            return plant.rhs(t, z[:plant.n], z[plant.n:]) if what == "at" else _evaluate(plant, t, z)
    except (TypeError, ValueError) as exc:
        if str(exc).startswith("`f`"):  # linpred's own check of the output
            raise
        raise ValueError(f"`f` must be finite {what} the point to differentiate it; at {format_values(z)} (x then "
                         f"u, t={t:g}) it raised {type(exc).__name__} ({exc}).") from exc
    except ArithmeticError as exc:
        raise ValueError(f"`f` must be finite {what} the point to differentiate it; at {format_values(z)} (x then "
                         f"u, t={t:g}) it raised {type(exc).__name__} ({exc}).") from exc


def _complex_step(plant: NonlinearDelaySystem, t: float, z: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The Jacobian by the complex step, or None when ``f`` does not take complex arguments."""
    n = plant.n
    columns = []
    for k in range(z.size):
        probe = z.astype(complex)
        probe[k] += 1j * COMPLEX_STEP
        try:
            value = _evaluate(plant, t, probe, complex)
        except Exception:  # noqa: BLE001 - math.cos(complex), comparisons, int(): f does not take complex numbers
            return None
        if value.shape != (n,) or not np.all(np.isfinite(value)):
            return None
        columns.append(value.imag / COMPLEX_STEP)
    return np.array(columns).T


def jacobians(plant: NonlinearDelaySystem, x_eq: ArrayLike, u_eq: ArrayLike, *, t: float = 0.0) -> Jacobians:
    """``df/dx`` and ``df/du`` of a nonlinear plant at ``(t, x_eq, u_eq)``, with their method and error.

    Central differences at the steps ``h_k = eps^(1/3) max(1, |z_k|)`` and
    ``h_k / 2`` (``z = [x_eq; u_eq]``); their difference bounds the error of
    the finer one. When ``f`` also accepts complex arguments and its complex
    step agrees with the differences within that error, the complex step is
    returned (error about ``eps`` times the entries: no subtraction).

    Parameters
    ----------
    plant : NonlinearDelaySystem
    x_eq : array_like, shape (n,)
    u_eq : array_like, shape (m,)
    t : float, optional
        Time at which ``f`` is differentiated (for a time-varying ``f``).

    Returns
    -------
    Jacobians

    Raises
    ------
    ValueError
        If ``f`` is not finite at or near the point, or not differentiable
        there (the one-sided difference quotients of a direction do not come
        together as the step halves).

    Examples
    --------
    >>> import numpy as np
    >>> from linpred.nonlinear import NonlinearDelaySystem, jacobians
    >>> plant = NonlinearDelaySystem(lambda t, x, u: np.array([x[0] ** 2 + np.sin(u[0])]), 1, [0.5])
    >>> found = jacobians(plant, [1.0], [0.0])       # d(x^2)/dx = 2, d(sin u)/du = cos 0 = 1
    >>> found.A, found.B, found.method
    (array([[2.]]), array([[1.]]), 'complex step')
    """
    if not isinstance(plant, NonlinearDelaySystem):
        raise TypeError(f"`plant` must be a linpred.nonlinear.NonlinearDelaySystem; found {type(plant).__name__}. "
                        "A DelaySystem is linear already.")
    n, m = plant.n, plant.m
    x_eq = real_array(x_eq, "x_eq", (n,), fix=f"Give the equilibrium state, one value per state ({n}).")
    u_eq = real_array(u_eq, "u_eq", (m,), fix=f"Give the equilibrium input, one value per channel ({m}).")
    t = float(real_array(t, "t", ()))
    z = np.concatenate([x_eq, u_eq])
    f0 = _real(plant, t, z, "at")  # checked: n finite real numbers
    h = STEP * np.maximum(1.0, np.abs(z))
    quotients: dict[tuple[float, float], NDArray[np.float64]] = {}
    for scale in (1.0, 0.5):
        for sign in (1.0, -1.0):
            rows = []
            for k in range(z.size):
                probe = z.copy()
                probe[k] += sign * scale * h[k]
                value = _real(plant, t, probe, "near")
                if value.shape != (n,) or not np.all(np.isfinite(value)):
                    raise ValueError(f"`f` must be finite near the point to differentiate it; at "
                                     f"{format_values(probe)} (x then u, t={t:g}) it returned {value.tolist()!r:.80}.")
                rows.append(value)
            quotients[scale, sign] = (np.array(rows).T - f0[:, None]) * sign / (scale * h)
    central = {scale: (quotients[scale, 1.0] + quotients[scale, -1.0]) / 2 for scale in (1.0, 0.5)}
    size = max(1.0, float(np.abs(central[0.5]).max(initial=0.0)))
    rounding = EPS * (np.abs(f0).max(initial=0.0) + size * np.abs(z).max(initial=1.0)) / (0.5 * h.min())
    error = float(np.abs(central[1.0] - central[0.5]).max(initial=0.0)) + rounding
    _check_differentiable(quotients, error, z, n)
    J, method, step = central[0.5], "central differences", 0.5 * h
    exact = _complex_step(plant, t, z)
    if exact is not None and np.abs(exact - J).max(initial=0.0) <= 10 * error:
        J, method, step = exact, "complex step", np.full(z.size, COMPLEX_STEP)
        error = float(4 * EPS * max(1.0, np.abs(exact).max(initial=0.0)))
    return Jacobians(J[:, :n], J[:, n:], method, step, error, f0)


def _check_differentiable(quotients: dict[tuple[float, float], NDArray[np.float64]], error: float,
                          z: NDArray[np.float64], n: int) -> None:
    """Raise when the one-sided quotients of a direction stay apart as the step halves (a kink or a jump)."""
    gap = {scale: np.abs(quotients[scale, 1.0] - quotients[scale, -1.0]) for scale in (1.0, 0.5)}
    # Differentiable: forward minus backward is h f'' + O(h^3), halving with the step. A kink keeps it.
    kink = (gap[0.5] > 0.75 * gap[1.0]) & (gap[0.5] > 100 * error + 1e-6 * np.abs(quotients[0.5, 1.0]).max())
    if np.any(kink):
        row, k = (int(i) for i in np.argwhere(kink)[0])
        which = f"x_eq[{k}]" if k < n else f"u_eq[{k - n}]"
        raise ValueError(f"`f` is not differentiable at the point in the direction of {which} = {z[k]:g}: "
                         f"component {row} has one-sided slopes {quotients[0.5, 1.0][row, k]:.6g} and "
                         f"{quotients[0.5, -1.0][row, k]:.6g}, which do not come together as the step halves "
                         f"(a kink: abs, min, max or a switch). Linearize at a point where f is smooth.")


def linearize(plant: NonlinearDelaySystem, x_eq: ArrayLike, u_eq: ArrayLike, *, t: float = 0.0) -> DelaySystem:
    """The linear delayed plant ``x' = A x + sum_i b_i u_i(t - D_i)`` of a nonlinear one at an equilibrium.

    ``A = df/dx`` and ``B = df/du`` at ``(t, x_eq, u_eq)`` (:func:`jacobians
    <linpred.nonlinear.jacobians>` gives them with their method and error),
    the same delays and signal names; ``x = X - x_eq`` and ``u = U - u_eq``.
    Design a gain on it, then drive the nonlinear plant with a
    :class:`~linpred.PredictorFeedback` built on it: ``simulate`` runs a
    linear controller on a nonlinear plant (feed it ``X - x_eq`` by
    choosing coordinates with the equilibrium at the origin).

    Parameters
    ----------
    plant : NonlinearDelaySystem
    x_eq : array_like, shape (n,)
        Equilibrium state.
    u_eq : array_like, shape (m,)
        Equilibrium input.
    t : float, optional
        Time of the linearization (for a time-varying ``f``).

    Returns
    -------
    DelaySystem

    Raises
    ------
    ValueError
        If ``(x_eq, u_eq)`` is not an equilibrium (``|f|`` above what the
        Jacobians' size and the rounding allow), or ``f`` is not finite or
        not differentiable there.

    Examples
    --------
    >>> import math, linpred
    >>> from linpred.nonlinear import NonlinearDelaySystem
    >>> pendulum = NonlinearDelaySystem(lambda t, x, u: [x[1], math.sin(x[0]) - 0.1 * x[1] + u[0]], 2, [0.2],
    ...                                 states=["angle", "rate"], inputs=["torque"])
    >>> upright = linpred.linearize(pendulum, [0.0, 0.0], [0.0])
    >>> upright.A.round(8), upright.delays, upright.input_labels
    (array([[ 0. ,  1. ],
           [ 1. , -0.1]]), array([0.2]), ('torque',))
    """
    found = jacobians(plant, x_eq, u_eq, t=t)
    z = np.concatenate([np.asarray(x_eq, dtype=float), np.asarray(u_eq, dtype=float)])
    scale = max(1.0, float(np.abs(np.hstack([found.A, found.B])).max(initial=0.0))) * max(1.0, np.abs(z).max())
    residual = float(np.abs(found.residual).max(initial=0.0))
    if residual > 1e3 * EPS * scale:
        raise ValueError(f"`x_eq`, `u_eq` must be an equilibrium, f(t, x_eq, u_eq) = 0; found f = "
                         f"{format_values(found.residual)} (largest {residual:.3g}). A linear plant cannot hold the "
                         "offset: solve f = 0 first (e.g. scipy.optimize.root) and linearize there.")
    return DelaySystem(found.A, found.B, plant.delays, states=plant.state_labels, inputs=plant.input_labels)
