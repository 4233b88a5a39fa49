"""Norms of the exact sampled loop from the load disturbance to the states or inputs: H2 and H-infinity.

The loop of :func:`~linpred.closed_loop` is ``z_{k+1} = M z_k + E d_k``,
``y_k = C z_k``, exact for any mismatch, with ``d_k`` a load disturbance at
the plant input (after the delay line) held over each sample.

- H2: ``||G||_2^2 = sum_k ||C M^(k-1) E||_F^2 = trace(C P C^T)``,
  ``P = M P M^T + E E^T`` (a discrete Lyapunov equation). ``E`` is about
  ``B dt``, so the sum is about ``dt`` times the continuous integral: the
  value divided by ``sqrt(dt)`` compares across sample periods.
- H-infinity: ``max_theta sigma_max(C (e^{i theta} I - M)^{-1} E)``. A
  ``gamma`` is a singular value of ``G(e^{i theta})`` exactly when
  ``e^{i theta}`` is an eigenvalue of the symplectic pencil
  ``[[M, E E^T / gamma^2], [0, I]] - z [[I, 0], [C^T C, M^T]]``, so the
  level set ``{theta : sigma_max = gamma}`` is computed, not sampled.
  Bruinsma and Steinbuch (Systems & Control Letters 14, 1990): evaluate
  ``sigma_max`` at the midpoints of the level set, raise ``gamma`` to the
  largest value seen, and repeat until the pencil at ``(1 + 2 rtol)`` times
  it has no eigenvalue on the unit circle. The result is a lower bound
  attained at a reported frequency and an upper bound within `rtol` of it.
"""

import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eigvals, solve_discrete_lyapunov

from ..._result import Result
from ..._validation import positive_scalar, shown
from ...linear.system import DelaySystem
from ...blas import limited
from ...exact.loop import AnalyzedLaw, _signals, checked_form, make_loop
from .stability import LoopStability, pair_stability

__all__ = ["H2Norm", "HinfNorm", "h2_norm", "hinf_norm"]

#: Largest lifted order of the H-infinity computation (a generalized eigenproblem of twice that order per step).
MAX_ORDER = 1500
#: Distance to the unit circle below which an eigenvalue of the pencil is on it.
CIRCLE_TOL = 1e-7
#: Narrowest bracket `hinf_norm` certifies: above the rounding of ``sigma_max`` and of the pencil's eigenvalues
#: (about 1e-13 relative, double precision times the conditioning of the lifted loop), with margin.
MIN_RTOL = 1e-10


@dataclass(frozen=True, eq=False, repr=False)
class H2Norm(Result):
    """The H2 norm of the sampled loop from the load disturbance to the chosen outputs.

    Attributes
    ----------
    value : float
        ``sqrt(sum_k ||C M^(k-1) E||_F^2)`` (``inf`` for an unstable loop);
        ``float(result)`` gives it.
    per_sqrt_dt : float
        ``value / sqrt(dt)``: about the continuous loop's H2 norm, comparable across sample periods.
    outputs : tuple of str
        The outputs measured.
    dt : float
    order : int
        Lifted order.
    method : str
        ``"lyapunov"`` (the discrete Lyapunov equation on the lifted loop,
        solved by :func:`scipy.linalg.solve_discrete_lyapunov`: the equation
        and the solver of ``control.norm(closed_loop(...), method="scipy")``,
        without its dense pole check) or ``"unstable"``.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> norm = linpred.h2_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> round(norm.value, 6), norm.method
    (0.377103, 'lyapunov')
    """

    value: float
    per_sqrt_dt: float
    outputs: tuple
    dt: float
    order: int
    method: str

    _repr_fields = ("value", "per_sqrt_dt", "dt")

    def __float__(self) -> float:
        return float(self.value)

    @property
    def summary(self) -> str:
        """The norm in words."""
        if not np.isfinite(self.value):
            return (f"H2 norm from the load disturbance to {', '.join(self.outputs)}: infinite, the sampled loop "
                    f"(dt={self.dt:g}) is UNSTABLE.")
        return (f"H2 norm from the load disturbance to {', '.join(self.outputs)}: {self.value:.6g} "
                f"({self.per_sqrt_dt:.6g} per sqrt(dt), dt={self.dt:g}; lifted order {self.order}, {self.method}).")


@dataclass(frozen=True, eq=False, repr=False)
class HinfNorm(Result):
    """The H-infinity norm of the sampled loop from the load disturbance to the chosen outputs, with its bounds.

    Attributes
    ----------
    value : float
        ``sigma_max(G(e^{i theta}))`` at `frequency`: a lower bound of the
        norm, attained (``inf`` for an unstable loop); ``float(result)`` gives it.
    upper : float
        An upper bound: the pencil at this level has no eigenvalue on the
        unit circle, so ``value <= norm <= upper``, ``upper = (1 + 2 rtol) value``.
    frequency : float
        Where the peak is, in rad/s (``theta / dt``, at most the Nyquist frequency ``pi / dt``).
    outputs : tuple of str
    dt : float
    order : int
    iterations : int
        Level-set steps.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> norm = linpred.hinf_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> round(norm.value, 5), norm.frequency, bool(norm.value <= norm.upper <= norm.value * (1 + 1e-5))
    (1.69972, 0.0, True)
    """

    value: float
    upper: float
    frequency: float
    outputs: tuple
    dt: float
    order: int
    iterations: int

    _repr_fields = ("value", "upper", "frequency", "dt")

    def __float__(self) -> float:
        return float(self.value)

    @property
    def summary(self) -> str:
        """The norm, its bounds and where the peak is, in words."""
        if not np.isfinite(self.value):
            return (f"H-infinity norm from the load disturbance to {', '.join(self.outputs)}: infinite, the sampled "
                    f"loop (dt={self.dt:g}) is UNSTABLE.")
        return (f"H-infinity norm from the load disturbance to {', '.join(self.outputs)}: {self.value:.6g}, attained "
                f"at {self.frequency:.6g} rad/s; certified below {self.upper:.6g} (level sets of the symplectic "
                f"pencil, {self.iterations} steps; dt={self.dt:g}, lifted order {self.order}).")


def _outputs(outputs: str | Sequence[str | int], names: Sequence[str], n: int) -> tuple[list[int], tuple[str, ...]]:
    """Indices and names of the chosen outputs: "x", "u", "xu", or a sequence of names or indices (repeats allowed)."""
    if isinstance(outputs, str) and outputs in ("x", "u", "xu"):
        chosen = list({"x": range(n), "u": range(n, len(names)), "xu": range(len(names))}[outputs])
        return chosen, tuple(names[i] for i in chosen)
    expected = (f"`outputs` must be 'x' (the states), 'u' (the inputs), 'xu' (both), or names or indices of the "
                f"loop's outputs {list(names)}")
    if isinstance(outputs, (str, numbers.Integral)):
        items: list[object] = [outputs]
    elif isinstance(outputs, Sequence) or (isinstance(outputs, np.ndarray) and outputs.ndim == 1):
        items = list(outputs)
    else:
        raise TypeError(f"{expected}; found {type(outputs).__name__} {shown(outputs)}.")
    index: list[int] = []
    for item in items:
        if isinstance(item, str) and item in names:
            index.append(names.index(item))
        elif isinstance(item, numbers.Integral) and not isinstance(item, bool) and 0 <= int(item) < len(names):
            index.append(int(item))
        else:
            raise ValueError(f"{expected}; found {shown(item)}.")
    if not index:
        raise ValueError("`outputs` must name at least one output; found an empty sequence.")
    return index, tuple(names[i] for i in index)


def _selected(plant: DelaySystem, controller: AnalyzedLaw, outputs: str | Sequence[str | int]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, tuple[str, ...],
                 LoopStability]:
    """The loop's ``M``, ``E``, the rows of ``C`` of the chosen outputs, ``dt``, their names, and its stability.

    The matrices of :func:`~linpred.closed_loop`, from one lifted loop (also the one whose stability is decided);
    its outputs by their labels there (repeats allowed: rows of ``C``, not a python-control subsystem).
    """
    loop = make_loop(plant, checked_form(plant, controller))
    states, inputs = _signals(plant, loop.n, loop.m)
    rows, names = _outputs(outputs, states + inputs, plant.n)
    return loop.M, loop.E, loop.C[rows], float(loop.dt), names, pair_stability(plant, controller, loop=loop)


def h2_norm(plant: DelaySystem, controller: AnalyzedLaw, *, outputs: str | Sequence[str | int] = "x") -> H2Norm:
    """H2 norm of the exact sampled loop from the load disturbance ``d`` to the chosen outputs.

    ``sqrt(sum_k ||h_k||_F^2)`` over the loop's impulse response ``h_k =
    C M^(k-1) E`` (:func:`~linpred.closed_loop`): the root-mean-square
    response to unit white noise on every input channel, per sample. Computed
    from the discrete Lyapunov equation ``P = M P M^T + E E^T`` on the lifted
    loop (the equation and the scipy solver of ``control.norm`` on
    :func:`~linpred.closed_loop`, without its dense pole check, which answers
    ``inf`` for a pole within 1e-5 of the unit circle). Stability is decided first
    by :func:`~linpred.loop_stability`; an unstable loop has an infinite norm.
    See :ref:`theory-norms`.

    Parameters
    ----------
    plant : DelaySystem
        The plant (may differ from the controller's model).
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        Linear sampled controller (its own ``dt``).
    outputs : str or sequence, optional
        ``"x"`` (the states, default), ``"u"`` (the inputs), ``"xu"`` (both),
        or output names (``"x[0]"``, ``"u[1]"``, the plant's labels) or indices.

    Returns
    -------
    H2Norm

    Examples
    --------
    Without delay the scalar loop is ``x_{k+1} = (F + G K) x_k + G d_k``:
    its H2 norm is ``G / sqrt(1 - (F + G K)^2)``.

    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.0])
    >>> norm = linpred.h2_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> F, G = np.exp(0.1), np.expm1(0.1)
    >>> bool(np.isclose(norm.value, G / np.sqrt(1 - (F - 2 * G) ** 2)))
    True
    """
    M, E, C, dt, names, stability = _selected(plant, controller, outputs)
    order = M.shape[0]
    if not stability.stable:
        return H2Norm(np.inf, np.inf, names, dt, order, "unstable")
    # python-control's checks are left out: the loop is proved stable, and it answers inf when a pole's modulus is
    # within 1e-5 of 1 or when rounding leaves the Gramian of a non-minimal loop (the lifted loop's unreachable
    # registers) an eigenvalue of -1e-18.
    with limited("dense" if order >= 1000 else "loop"):
        P = solve_discrete_lyapunov(M, E @ E.T)
    value = float(np.sqrt(max(np.trace(C @ P @ C.T), 0.0)))
    return H2Norm(value, value / np.sqrt(dt), names, dt, order, "lyapunov")


def _gain(M: NDArray[np.float64], E: NDArray[np.float64], C: NDArray[np.float64], theta: float) -> float:
    """``sigma_max(C (e^{i theta} I - M)^{-1} E)``."""
    z = np.exp(1j * theta)
    return float(np.linalg.svd(C @ np.linalg.solve(z * np.eye(M.shape[0]) - M, E), compute_uv=False)[0])


def _level_set(M: NDArray[np.float64], E: NDArray[np.float64], C: NDArray[np.float64],
               gamma: float) -> NDArray[np.float64]:
    """The angles in ``[0, pi]`` where ``sigma_max(G(e^{i theta})) = gamma``: the pencil's eigenvalues on the circle."""
    N = M.shape[0]
    S = np.block([[M, E @ E.T / gamma ** 2], [np.zeros((N, N)), np.eye(N)]])
    T = np.block([[np.eye(N), np.zeros((N, N))], [C.T @ C, M.T]])
    with np.errstate(all="ignore"):
        z = eigvals(S, T)
    z = z[np.isfinite(z)]
    on = z[np.abs(np.abs(z) - 1) <= CIRCLE_TOL]
    return np.unique(np.round(np.abs(np.angle(on)), 12))


def hinf_norm(plant: DelaySystem, controller: AnalyzedLaw, *, outputs: str | Sequence[str | int] = "x",
              rtol: float = 1e-6) -> HinfNorm:
    """H-infinity norm of the exact sampled loop from the load disturbance ``d`` to the chosen outputs, certified.

    ``max_theta sigma_max(G(e^{i theta}))`` with ``G(z) = C (z I - M)^{-1} E``
    the loop of :func:`~linpred.closed_loop`: the worst gain from a held
    disturbance to the outputs over all frequencies. Computed by the level-set
    method of Bruinsma and Steinbuch on the symplectic pencil of the lifted
    loop (see the module documentation), which brackets the norm: ``value``
    is attained at ``frequency``, and no frequency exceeds ``upper =
    (1 + 2 rtol) value``. python-control's own H-infinity norm needs Slycot
    for a discrete loop with poles at 0 (the lifted loop's registers have
    them), so this does not go through it. See :ref:`theory-norms`.

    Parameters
    ----------
    plant : DelaySystem
        The plant (may differ from the controller's model).
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        Linear sampled controller.
    outputs : str or sequence, optional
        As for :func:`h2_norm`.
    rtol : float, optional
        Relative width of the bracket (default 1e-6), from 1e-10 (below, the
        bracket would be narrower than the rounding of the values it
        compares) to 0.5.

    Returns
    -------
    HinfNorm

    Raises
    ------
    ValueError
        If `rtol` is outside ``[1e-10, 0.5]``, or if the lifted loop is larger than order 1500 (each step is a
        generalized eigenproblem of twice that order): use a larger ``dt``.

    Examples
    --------
    Without delay the scalar loop peaks at 0 rad/s, at ``G / (1 - (F + G K))``:

    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.0])
    >>> norm = linpred.hinf_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> F, G = np.exp(0.1), np.expm1(0.1)
    >>> bool(norm.value <= G / (1 - (F - 2 * G)) <= norm.upper), norm.frequency
    (True, 0.0)
    """
    rtol = positive_scalar(rtol, "rtol")
    if not MIN_RTOL <= rtol <= 0.5:
        raise ValueError(f"`rtol` must be between {MIN_RTOL:g} and 0.5; found {rtol:g}. Below {MIN_RTOL:g} the "
                         "bracket is narrower than the rounding of sigma_max and of the pencil's eigenvalues in double "
                         "precision, so it would certify nothing; above 0.5 it brackets nothing useful.")
    M, E, C, dt, names, stability = _selected(plant, controller, outputs)
    order = M.shape[0]
    if not stability.stable:
        return HinfNorm(np.inf, np.inf, np.nan, names, dt, order, 0)
    if order > MAX_ORDER:
        raise ValueError(f"hinf_norm: the lifted loop has order {order}, above {MAX_ORDER}: each step of the "
                         f"certified computation is a generalized eigenproblem of order {2 * order}. Use a larger "
                         "`dt` for the controller (the order is about n + sum_i D_i / dt).")
    with limited("dense" if order >= 1000 else "loop"):
        return _bracket(M, E, C, stability, rtol, names)


def _bracket(M: NDArray[np.float64], E: NDArray[np.float64], C: NDArray[np.float64], stability: LoopStability,
             rtol: float, names: tuple[str, ...]) -> HinfNorm:
    """The level-set iteration of :func:`hinf_norm` on a stable loop."""
    dt, order = stability.dt, stability.order
    # The most resonant pole, the largest |z| / (1 - |z|) of a stable loop: its dominant mode.
    candidates = [0.0, np.pi, abs(float(np.angle(stability.modes[0])))]
    values = [_gain(M, E, C, theta) for theta in candidates]
    best = int(np.argmax(values))
    value, theta = values[best], candidates[best]
    for iteration in range(1, 51):
        level = _level_set(M, E, C, (1 + 2 * rtol) * value)
        if level.size == 0:
            return HinfNorm(value, (1 + 2 * rtol) * value, theta / dt, names, dt, order, iteration)
        edges = np.concatenate([[0.0], level, [np.pi]])
        middles = (edges[:-1] + edges[1:]) / 2
        gains = [_gain(M, E, C, m) for m in middles]
        if max(gains) > value:
            k = int(np.argmax(gains))
            value, theta = gains[k], float(middles[k])
        else:  # the level set is rounding only: the bound holds to the circle tolerance
            return HinfNorm(value, (1 + 2 * rtol) * value, theta / dt, names, dt, order, iteration)
    return HinfNorm(value, (1 + 2 * rtol) * value, theta / dt, names, dt, order, 50)
