"""The best static gain without prediction: the ``K`` that minimizes the rightmost root of the delayed loop.

"Do I need a predictor at all?" is answered by the best gain applied
*without* prediction, ``U_i(t) = k_i^T X(t)`` through the delays, whose loop
``X' = A X + sum_i b_i k_i^T X(t - D_i)`` decays at the rate of its
rightmost characteristic root (:func:`~linpred.uncompensated_roots`). That
abscissa is a nonsmooth, nonconvex function of ``K``; it is minimized by
BFGS with a weak Wolfe line search on the root's analytic gradient (see
:mod:`._sensitivity`), from several starts, restarted where it stalls, as
TDS-CONTROL and HANSO do.

Cost. A certified root computation (the collocation grown until the argument
principle confirms that no root is missing) is made at each start and at the
end of each run only, once per point (a restart that ends where it began
reuses it). In between, the rightmost roots are followed by Newton's method
from their first-order prediction (a line search's trial points), and each
step is checked by one collocation at the certified size refined by Newton
(so a root that overtakes the followed ones is seen); a run whose end the
certified roots contradict is continued from there. Newton's method runs on
all followed points at once and stops refining a point once the roots that
matter lie clearly right of it (``DOMINATED`` of its steps), and, at a trial
point, once a root is seen beyond the value the line search would reject
(only the verdict is used there). Every start gets one run; a first run that
lags the best earlier start's by more than ``ABANDON_RATIO`` times its own
decrease after ``ABANDON_AFTER`` iterations is abandoned (:func:`_abandon`);
the ``PURSUED`` others whose runs ended lowest get up to ``ROUNDS``.
"""

import time
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._result import Result
from ..blas import limited
from .._validation import positive_integer
from ..analysis.delay_equation.roots import collocation_estimates, uncompensated_roots
from .gains import PBH_TOL, _require_stabilizable, lqr_gain
from ..errors import DesignAccuracyWarning, IncompleteAnalysisWarning
from ..linear._modes import unreachable
from ..linear.system import DelaySystem
from . import _bfgs
from ..exact._sensitivity import characteristic_matrix, root_gradient

__all__ = ["AbscissaDesign", "minimize_abscissa"]

#: Rightmost roots computed at each accepted step and followed by Newton's method between them.
FOLLOWED = 3
#: Relative step at which Newton's method stops following a root (the certified computations are exact to
#: rounding; between them the values need only decide line searches).
NEWTON_RTOL, NEWTON_STEPS = 1e-10, 20
#: Newton steps by which a trial point's iterate must lie left of a converged root to be dropped (it cannot
#: become the rightmost: a simple root is about one step away, a k-fold one k steps).
DOMINATED = 4.0
#: BFGS iterations per run; runs in all (restarts from where the last one stopped) of the starts whose first
#: run ended lowest, and how many of them get more than one.
MAX_ITERATIONS, ROUNDS, PURSUED = 60, 4, 3
#: A start's first run is abandoned, from this iteration on, when its abscissa lies above the best earlier
#: start's by more than this many times its own decrease (see :func:`_abandon`).
ABANDON_AFTER, ABANDON_RATIO = 10, 2.0


@dataclass(frozen=True, eq=False, repr=False)
class AbscissaDesign(Result):
    """The static gain that minimizes the rightmost characteristic root of the loop closed without prediction.

    Attributes
    ----------
    K : numpy.ndarray, shape (m, n)
        The gain, ``u(t) = K x(t)`` applied through the delays.
    abscissa : float
        Real part of the rightmost root of
        ``det(s I - A - sum_i b_i k_i^T e^{-s D_i})``; negative: the loop
        decays like ``exp(abscissa t)``.
    roots : numpy.ndarray of complex
        The rightmost roots (from :func:`~linpred.uncompensated_roots`).
    delay_free_abscissa : float
        ``max Re eig(A + B K)``: the same gain without delay.
    hurwitz : bool
        Whether ``A + B K`` is Hurwitz. If not, the delays do the
        stabilizing: the loop is unstable for shorter delays, and its
        delay margin is 0 by definition.
    mask : numpy.ndarray of bool, shape (m, n)
        The entries of ``K`` that were free (the others are 0).
    start_names : tuple of str
    start_abscissas : numpy.ndarray
        Abscissa of each start.
    final_abscissas : numpy.ndarray
        Abscissa each start's run reached (certified; for an abandoned run,
        where it was abandoned).
    iterations : int
        BFGS iterations of the run that gave the result.
    evaluations : int
        Certified root computations (:func:`~linpred.uncompensated_roots`
        calls) of all runs together; the steps between them are checked by
        cheaper collocation estimates.
    seconds : float
        Wall time.
    converged : bool
        Whether the best run stopped at a local minimum (False: at its
        iteration limit, still decreasing; a warning said so).
    message : str
        Why the best run stopped.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> best = linpred.minimize_abscissa(sys, starts=2)
    >>> bool(best.abscissa < 0), best.hurwitz
    (True, True)
    """

    K: np.ndarray
    abscissa: float
    roots: np.ndarray
    delay_free_abscissa: float
    hurwitz: bool
    mask: np.ndarray
    start_names: tuple
    start_abscissas: np.ndarray
    final_abscissas: np.ndarray
    iterations: int
    evaluations: int
    seconds: float
    converged: bool
    message: str

    _repr_fields = ("abscissa", "hurwitz", "converged")

    def __float__(self) -> float:
        return float(self.abscissa)

    def _value(self, name: str) -> Any:
        return None if name == "seconds" else getattr(self, name)  # wall time is not part of what was found

    @property
    def summary(self) -> str:
        """The gain's rightmost root, what its delay-free loop does, the starts, and how the optimizer ended."""
        rate = (f"the loop without prediction decays like exp({self.abscissa:.4g} t)" if self.abscissa < 0 else
                "the loop without prediction is NOT stable: no gain found stabilizes it")
        lines = [f"Best gain without prediction (u = K x through the delays, {int(self.mask.sum())} free entries): "
                 f"rightmost root {self.roots[0]:.6g}; {rate}."]
        if self.hurwitz:
            lines.append(f"Without delay, max Re eig(A + B K) = {self.delay_free_abscissa:.4g}: A + B K is Hurwitz.")
        else:
            lines.append(f"A + B K itself is NOT Hurwitz (max Re eig = {self.delay_free_abscissa:+.4g}): the delays do "
                         "the stabilizing, so the loop is unstable with shorter delays and its delay margin (the "
                         "largest scale c of the delays with stability on [0, c)) is 0 by definition, whatever "
                         "the abscissa here.")
        lines.append("Starts (abscissa before -> after): " + ", ".join(
            f"{name} {before:.4g} -> {after:.4g}" for name, before, after in
            zip(self.start_names, self.start_abscissas, self.final_abscissas)) + ".")
        verdict = "converged" if self.converged else "NOT CONVERGED"
        lines.append(f"{verdict} after {self.iterations} BFGS iterations ({self.evaluations} root computations, "
                     f"{self.seconds:.3g} s): {self.message}.")
        return "\n".join(lines)


class _Abscissa:
    """The rightmost root's real part as a function of the free entries of ``K``, with its gradient.

    Calling it follows the last roots by Newton's method (cheap: a line
    search's trial points). :meth:`estimate` checks a step by one collocation
    at the size of the last certified computation, refined by Newton (so a
    root that overtakes the followed ones is seen), and :meth:`exact`
    computes the rightmost roots with :func:`~linpred.uncompensated_roots`,
    certified complete (at every start and at the end of every run).
    """

    def __init__(self, plant: DelaySystem, mask: NDArray[np.bool_]) -> None:
        self.plant, self.mask = plant, mask
        self.free = np.flatnonzero(mask.ravel())
        self.followed = np.zeros(0, complex)
        self.base = np.zeros(mask.shape)  # the gain at which the followed roots are, and their derivatives
        self.slopes = np.zeros((0,) + mask.shape, complex)
        self.size = 0  # collocation size of the last exact computation
        self.evaluations = 0
        self.certified: dict[bytes, tuple[NDArray[np.complex128], int]] = {}  # the roots of exact(), by point

    def gain(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        K = np.zeros(self.mask.size)
        K[self.free] = x
        return K.reshape(self.mask.shape)

    def _result(self, K: NDArray[np.float64], root: complex) -> tuple[float, NDArray[np.float64]]:
        plant = self.plant
        with np.errstate(all="ignore"):
            try:
                gradient = root_gradient(plant.A, plant.B, plant.delays, K, root).real.ravel()[self.free]
            except np.linalg.LinAlgError:  # a value so far out that Delta overflows: no root to follow there
                return np.inf, np.zeros(self.free.size)
        # A multiple root has no gradient: a zero one makes BFGS stop there, at the kink it is.
        return float(root.real), gradient if np.all(np.isfinite(gradient)) else np.zeros(self.free.size)

    def exact(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """The certified rightmost roots at `x` (computed once per point: a pursued start's end is reused)."""
        K = self.gain(x)
        key = x.tobytes()
        if key not in self.certified:
            self.evaluations += 1
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    found = uncompensated_roots(self.plant, K, count=FOLLOWED)
                self.certified[key] = (np.asarray(found), found.discretization)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):  # a gain so large the roots overflow
                return np.inf, np.zeros(self.free.size)
        roots, self.size = self.certified[key]
        self._follow(K, roots[roots.imag >= 0])
        return self._result(K, roots[0])

    def _follow(self, K: NDArray[np.float64], roots: NDArray[np.complex128]) -> None:
        """Follow `roots` of the gain `K` from now on, predicted to first order at other gains."""
        plant = self.plant
        self.base, self.followed = K, roots
        slopes = np.zeros((roots.size,) + K.shape, complex)
        with np.errstate(all="ignore"):
            for k, s in enumerate(roots):
                try:
                    slopes[k] = root_gradient(plant.A, plant.B, plant.delays, K, s)
                except np.linalg.LinAlgError:
                    pass
        self.slopes = np.where(np.isfinite(slopes), slopes, 0.0)

    def estimate(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """The followed roots and the rightmost collocation values at `x`, refined, become the followed ones."""
        K = self.gain(x)
        plant = self.plant
        with np.errstate(all="ignore"):
            values = collocation_estimates(plant, K, self.size)[:FOLLOWED + 2]
        distinct = _distinct(self._rightmost(K, np.concatenate([self.followed, values]), FOLLOWED + 2))
        if not distinct.size or not np.all(np.isfinite(K)):
            return self.exact(x)
        self._follow(K, distinct[:FOLLOWED + 2])
        return self._result(K, self.followed[0])

    def _rightmost(self, K: NDArray[np.float64], starts: NDArray[np.complex128], keep: int = 1,
                   above: float = np.inf) -> NDArray[np.complex128]:
        """The roots Newton's method reaches from `starts` (as ``refine_roots``) that may be the `keep` rightmost.

        An iterate stops being refined once `keep` distinct converged roots (a conjugate pair is one) lie
        right of it by more than ``DOMINATED`` of its Newton steps: the points that wander left (a far root
        followed past where it is, a spurious collocation value) no longer set the number of iterations.
        Once an iterate lies right of `above` by more than ``DOMINATED`` of its steps, only it is returned:
        the abscissa exceeds `above`, and a line search that asked only that needs no more.
        """
        plant = self.plant
        s = np.array(starts, dtype=complex)
        state = np.zeros(s.size, int)  # 0: iterating, 1: converged, -1: dropped
        with np.errstate(all="ignore"):
            for _ in range(NEWTON_STEPS):
                index = np.flatnonzero(state == 0)
                if index.size == 0:
                    break
                Delta, slope = characteristic_matrix(plant.A, plant.B, plant.delays, K, s[index])
                try:
                    trace = np.einsum("qii->q", np.linalg.solve(Delta, slope))
                except np.linalg.LinAlgError:  # an exactly singular Delta: that point is a root already
                    trace = np.full(index.size, np.inf)
                step = 1 / trace
                now = s[index] - step
                s[index] = now
                size = np.abs(step)
                lost = ~(np.isfinite(step) & np.isfinite(now))  # Delta overflowed there: no root to find
                state[index[lost]] = -1
                state[index[~lost & (size <= NEWTON_RTOL * np.maximum(1.0, np.abs(now)))]] = 1
                beyond = index[~lost & (now.real - DOMINATED * size > above)]
                if beyond.size:
                    return s[beyond[:1]]
                done = s[state == 1] if keep == 1 else _distinct(s[state == 1])  # distinct: rightmost first
                if done.size >= keep:
                    edge = done.real.max() if keep == 1 else done[keep - 1].real
                    state[index[(state[index] == 0) & (now.real + DOMINATED * size < edge)]] = -1
        roots = s[state == 1]
        return roots[np.isfinite(roots)]

    def __call__(self, x: NDArray[np.float64], above: float = np.inf) -> tuple[float, NDArray[np.float64]]:
        """The abscissa at `x` and its gradient, or, once it is seen to exceed `above`, a value above it."""
        if self.followed.size == 0:
            return self.exact(x)
        K = self.gain(x)
        predicted = self.followed + np.einsum("kij,ij->k", self.slopes, K - self.base)
        roots = self._rightmost(K, predicted, above=above)
        if roots.size == 0:
            return self.estimate(x)
        if roots[0].real > above:  # the line search rejects this point on its value alone
            return float(roots[0].real), np.zeros(self.free.size)
        return self._result(K, roots[np.argmax(roots.real)])


def _distinct(roots: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """`roots` in the upper half-plane, rightmost first, each once (values within 1e-8 relative are one)."""
    roots = roots[np.isfinite(roots)]
    roots = np.where(roots.imag < 0, roots.conj(), roots)
    roots = roots[np.argsort(-roots.real, kind="stable")]
    near = np.abs(roots[:, None] - roots[None, :]) <= 1e-8 * np.maximum(1.0, np.abs(roots))[:, None]
    return roots[~np.tril(near, -1).any(axis=1)]


def _check_mask(mask: ArrayLike | None, plant: DelaySystem) -> NDArray[np.bool_]:
    if mask is None:
        return np.ones((plant.m, plant.n), bool)
    array = np.asarray(mask)
    if array.shape != (plant.m, plant.n):
        raise ValueError(f"`mask` must have the shape of K, ({plant.m}, {plant.n}) (one row per input, one column "
                         f"per state); found {array.shape}.")
    if array.dtype != bool:
        if array.dtype.kind not in "iu" or not np.isin(array, (0, 1)).all():
            raise TypeError(f"`mask` must be boolean (True: the entry of K is free, False: fixed at 0); found dtype "
                            f"{array.dtype}.")
        array = array.astype(bool)
    return array.copy()


def _check_mask_stabilizes(plant: DelaySystem, mask: NDArray[np.bool_]) -> None:
    """Refuse a pattern under which an unstable mode of ``A`` stays put for every gain (a fixed mode)."""
    A, B = plant.A, plant.B
    rng = np.random.default_rng(0)
    draws = [rng.standard_normal(mask.shape) * mask for _ in range(2)]
    scale = max(float(np.linalg.norm(A, 2)), 1.0)
    fixed = []
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9 * scale:
            continue
        moved = [np.linalg.svd(lam * np.eye(plant.n) - A - B @ K, compute_uv=False)[-1] for K in draws]
        if max(moved) <= 1e-8 * scale * (1 + max(np.abs(B @ K).max() for K in draws)):
            fixed.append(lam)
    if fixed:
        raise ValueError(f"`mask` leaves the unstable eigenvalues {np.array2string(np.array(fixed), precision=6)} "
                         "of A fixed: no gain with this pattern of zeros moves them (they are fixed modes of the "
                         "pattern), so none stabilizes the loop even without delay. Free entries of K that connect "
                         "an input to these modes.")


def _refuse_unbounded(plant: DelaySystem, mask: NDArray[np.bool_]) -> None:
    """Refuse a plant whose undelayed channels, with every entry of their rows free, reach every mode of ``A``.

    Their gain alone (the delayed ones at 0) then puts the eigenvalues of ``A + B K`` anywhere: the abscissa
    has no minimum, and the optimizer would only grow ``K`` without end.
    """
    undelayed = np.flatnonzero((plant.delays == 0) & mask.all(axis=1))
    if undelayed.size and unreachable(plant.A, plant.B[:, undelayed], PBH_TOL).size == 0:
        raise ValueError(f"minimize_abscissa: channels {undelayed.tolist()} act without delay and reach every mode "
                         "of A, so their gain alone places every root of the loop anywhere: the abscissa is "
                         "unbounded below and there is no best gain. Choose the undelayed loop's poles with "
                         "place_gain or lqr_gain instead, or model those channels' delays.")


def _starts(plant: DelaySystem, mask: NDArray[np.bool_], count: int) -> list[tuple[str, NDArray[np.float64]]]:
    """``[(name, K)]``: LQR with input weights 1, 10, 100, the zero gain, then seeded random gains, on the pattern."""
    starts = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for weight in (1.0, 10.0, 100.0):
            try:
                starts.append((f"lqr(R={weight:g})", lqr_gain(plant, np.eye(plant.n), weight * np.eye(plant.m)) * mask))
            except ValueError:
                pass
    starts.append(("zero", np.zeros(mask.shape)))
    size = max([float(np.abs(K).max()) for _, K in starts] + [1.0])
    seed = 0
    while len(starts) < count:
        starts.append((f"random[{seed}]", np.random.default_rng(seed).standard_normal(mask.shape) * size * mask))
        seed += 1
    return starts[:count]


def minimize_abscissa(plant: DelaySystem, *, mask: ArrayLike | None = None, starts: int = 8) -> AbscissaDesign:
    """The static gain ``u(t) = K x(t)`` through the delays, without prediction, whose rightmost root is leftmost.

    Minimizes the spectral abscissa of ``X'(t) = A X(t) + sum_i b_i k_i^T
    X(t - D_i)``, the real part of the rightmost root of
    ``det(s I - A - sum_i b_i k_i^T e^{-s D_i})``, over the entries of ``K``
    that `mask` leaves free. Each evaluation computes the rightmost roots
    (:func:`~linpred.uncompensated_roots` where it counts, Newton's method
    following them in between); a simple root ``s`` moves by
    ``ds = -(w^H dDelta v) / (w^H Delta'(s) v)``, the analytic gradient that
    BFGS (weak Wolfe line search, for a nonsmooth function) follows. Every
    start gets a run, abandoned after 10 iterations or more if it then lags
    the best earlier start's end by more than twice its own decrease; the
    three others whose runs ended lowest are restarted from where they
    stopped while that lowers the abscissa (up to three times); the best is
    returned, its roots certified by an independent
    :func:`~linpred.uncompensated_roots` call. See :ref:`theory-abscissa`.

    Parameters
    ----------
    plant : DelaySystem
        The plant with its delays.
    mask : array_like of bool, shape (m, n), optional
        True where the entry of ``K`` is free, False where it is fixed at 0
        (decentralized control). Default: all free.
    starts : int, optional
        Number of starting gains (default 8): LQR with input weights 1, 10
        and 100 (applied to the pattern), the zero gain, then seeded random
        gains of the LQR gain's size.

    Returns
    -------
    AbscissaDesign

    Raises
    ------
    NotStabilizableError
        If no gain stabilizes ``A + B K`` (unstable modes no input reaches).
    ValueError
        If `mask` has the wrong shape or leaves an unstable mode of ``A``
        fixed for every gain of its pattern; or if the abscissa is unbounded
        below: channels without delay, with their rows of `mask` free,
        reach every mode of ``A`` (their gain alone places every root
        anywhere, so no gain is best).

    Warns
    -----
    DesignAccuracyWarning
        If the best run stopped at its iteration limit while still improving.
    IncompleteAnalysisWarning
        If the roots of the gain returned could not be certified complete
        (the abscissa stated may then miss a root further right).

    Examples
    --------
    ``x' = a x + u(t - tau)`` with ``a = 1``, ``tau = 0.5``: the best
    proportional gain makes the rightmost root a double real root, at
    ``s = a - 1 / tau = -1`` with ``K = -e^{a tau - 1} / tau = -1.213``.

    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> best = linpred.minimize_abscissa(sys, starts=1)
    >>> round(best.abscissa, 3), best.K.round(3)
    (-1.0, array([[-1.213]]))
    """
    began = time.perf_counter()
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem; found {type(plant).__name__}. Build one with "
                        "DelaySystem(A, B, delays).")
    count = positive_integer(starts, "starts")
    mask = _check_mask(mask, plant)
    _require_stabilizable(plant.A, plant.B, "minimize_abscissa")
    _check_mask_stabilizes(plant, mask)
    _refuse_unbounded(plant, mask)
    with limited("loop"):
        result = _minimize(plant, mask, count)
    result = replace(result, seconds=time.perf_counter() - began)
    if not result.converged:
        warnings.warn(f"minimize_abscissa did not converge: {result.message}. The gain returned is the best found "
                      f"(abscissa {result.abscissa:.4g}).", DesignAccuracyWarning, stacklevel=2)
    return result


def _run(objective: _Abscissa, x: NDArray[np.float64], value: float, rounds: int,
         abandon: _bfgs.Abandon | None = None) -> _bfgs.Minimum:
    """Up to `rounds` BFGS runs from `x` (certified abscissa `value`); each step checked by an estimate.

    Each run's end is certified (:meth:`_Abscissa.exact`, which also moves
    the followed roots there) and the next run starts from it with a fresh
    quadratic model: HANSO's restart where the run agreed with the certified
    roots, a continuation on the new roots where one it did not see was
    further right. Runs stop when one no longer lowers the certified abscissa, or after `rounds` that stopped
    before their iteration limit (at most ``2 rounds`` in all), or when `abandon` ends one.
    """
    best = _bfgs.Minimum(x, value, np.zeros(x.size), 0, 0, True, "no run lowered the abscissa of the start")
    stopped = 0
    for _ in range(2 * rounds):  # a run cut by its iteration limit does not count: it goes on
        run = _bfgs.minimize(objective, x, verify=objective.estimate, max_iterations=MAX_ITERATIONS, abandon=abandon,
                             bounded=objective)
        exact, gradient = objective.exact(run.x)
        if not exact < value - 1e-12 * max(1.0, abs(value)):
            if run.converged:  # a fresh run found nothing lower: where the last one was cut is a minimum
                best.converged, best.reason = True, run.reason
            best.abandoned = run.abandoned
            break
        run.iterations += best.iterations
        run.value, run.gradient = exact, gradient
        best, x, value = run, run.x, exact
        stopped += run.converged
        if stopped == rounds or run.abandoned:
            break
    return best


def _abandon(start: float, incumbent: float) -> _bfgs.Abandon:
    """The rule that ends a first run whose abscissa stays clearly above the best run's before it.

    From its ``ABANDON_AFTER``-th iteration on, a run is abandoned when its gap to the incumbent (the lowest
    certified abscissa an earlier start's run reached) exceeds ``ABANDON_RATIO`` times the decrease it has
    made from its start: at its average pace so far it would need that many times its iterations again to
    draw level. A run that has come down at least half as far as it still lags is never abandoned.
    """
    def rule(iteration: int, value: float) -> str:
        if iteration >= ABANDON_AFTER and value - incumbent > ABANDON_RATIO * (start - value):
            return (f"abandoned after {iteration} iterations at {value:.4g}: {value - incumbent:.3g} above the best "
                    f"start's {incumbent:.4g}, more than {ABANDON_RATIO:g} times its own decrease {start - value:.3g}")
        return ""
    return rule


def _minimize(plant: DelaySystem, mask: NDArray[np.bool_], count: int) -> AbscissaDesign:
    """One run from every start, more from the most promising ones, and the best (see :func:`minimize_abscissa`)."""
    objective = _Abscissa(plant, mask)
    names: list[str] = []
    before: list[float] = []
    runs: list[_bfgs.Minimum] = []
    for name, K in _starts(plant, mask, count):
        x = K.ravel()[objective.free]
        value, _ = objective.exact(x)
        names.append(name)
        before.append(value)
        incumbent = min([run.value for run in runs], default=np.inf)
        runs.append(_run(objective, x, value, 1, _abandon(value, incumbent)))
    kept = [k for k in np.argsort([run.value for run in runs], kind="stable") if not runs[k].abandoned]
    for k in kept[:PURSUED]:
        objective.exact(runs[k].x)  # follow this start's roots again
        more = _run(objective, runs[k].x, runs[k].value, ROUNDS - 1)
        if more.value < runs[k].value:
            more.iterations += runs[k].iterations
            runs[k] = more
    after = [run.value for run in runs]
    best = runs[int(np.argmin(after))]
    K = objective.gain(best.x)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IncompleteAnalysisWarning)
        found = uncompensated_roots(plant, K, count=FOLLOWED)
    for warning in caught:
        if issubclass(warning.category, IncompleteAnalysisWarning):
            warnings.warn(f"minimize_abscissa: the roots of the best gain found, K = {np.array2string(K, precision=4)}"
                          f", are not certified complete: {warning.message} The abscissa stated "
                          f"({found.abscissa:.6g}) may miss a root further right: check it with "
                          "uncompensated_roots(plant, result.K, count=...) and a larger N.",
                          IncompleteAnalysisWarning, stacklevel=3)
        else:
            warnings.warn(warning.message, warning.category, stacklevel=3)
    delay_free = float(np.linalg.eigvals(plant.A + plant.B @ K).real.max())
    result = AbscissaDesign(K, found.abscissa, np.array(found.roots), delay_free, delay_free < 0, mask,
                            tuple(names), np.array(before), np.array(after), best.iterations, objective.evaluations,
                            0.0, best.converged, best.reason)
    return result
