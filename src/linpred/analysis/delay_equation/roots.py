"""Characteristic roots of linear delay equations ``x' = A0 x + sum_k A_k x(t - tau_k)``.

The roots are the zeros of ``det M(s)``, ``M(s) = s I - A0 - sum_k A_k e^{-s tau_k}``,
computed in units of the longest delay (see :mod:`._characteristic`) in
three stages:

1. Chebyshev collocation of the infinitesimal generator on ``N + 1`` points
   (Breda, Maset & Vermiglio 2005); its eigenvalues approximate the
   rightmost roots with spectral accuracy;
2. each approximation in the upper half-plane is refined by Newton's method
   on ``det M``; a value that converges into the lower half-plane is the
   conjugate of a root and is folded back, values within ``GROUP`` of each
   other are one candidate, and the argument principle on a small circle
   around it gives the number of roots there (its multiplicity, or two
   close simple roots told apart by smaller circles);
3. the result is checked: the winding number of ``det M`` along a rectangle
   whose left edge lies between the ``count``-th root and the next one to
   its left must equal the number of roots found to the right of that edge.
   When it does not (or cannot be decided) an
   :class:`~linpred.errors.IncompleteAnalysisWarning` says so.

Choice of ``N``. Every root with ``Re s >= r`` lies in the disc
``|s| <= R(r) = ||A0||_2 + sum_k ||A_k||_2 e^{-r tau_k}`` (take norms in
``s v = A0 v + sum_k A_k e^{-s tau_k} v``). With the longest delay 1,
collocation resolves ``e^{s theta}`` on ``[-1, 0]`` once ``N >~ |s|``, so
``N = R(r) + 10`` is enough for the roots right of ``r``, but that bound is
loose: Newton's method reaches the roots from far coarser approximations.
The automatic rule therefore starts small (``N ~ pi count / n + 10``, where
the ``count``-th root is expected) and grows ``N`` by ``GROWTH`` until the
check of stage 3 passes; the check, not the size, certifies the result.
"""

import math
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

from ..._result import Result
from ..._validation import positive_integer, read_only, shown
from ...errors import IncompleteAnalysisWarning
from ...linear.system import DelaySystem, loop_terms
from ._characteristic import GROUP, Equation, check_terms, distinct_roots, expand, generator
from .._gain import GainOrController, read_gain

__all__ = ["CharacteristicRoots", "characteristic_roots", "uncompensated_roots", "spectral_abscissa"]

#: Smallest collocation size used by the automatic rule.
MIN_SIZE = 12
#: Factor by which the automatic rule grows the collocation size until the completeness check passes.
GROWTH = 1.5
#: Largest matrix order ``n (N + 1)`` the automatic rule builds (about 2 s for one eigenvalue solve).
MAX_ORDER = 1600
#: Largest matrix order accepted at all, also with an explicit `N` (an error beyond: minutes of work).
HARD_ORDER = 5000
#: Relative backward error above which a refined value is not taken for a root.
ACCEPT = 1e-9


@dataclass(frozen=True, eq=False, repr=False)
class CharacteristicRoots(Result):
    """Rightmost characteristic roots of a delay equation, with their accuracy; behaves as an array of roots.

    ``np.asarray(found)``, ``found[k]``, ``len(found)`` and iteration give
    the complex roots.

    Attributes
    ----------
    roots : numpy.ndarray of complex, shape (count,)
        Sorted by decreasing real part (a conjugate pair: positive imaginary
        part first). A root of multiplicity ``k`` appears ``k`` times. The
        last pair may be cut by `count`.
    residuals : numpy.ndarray, shape (count,)
        Relative backward error of each root,
        ``sigma_min(M(s)) / (|s| + ||A0||_2 + sum_k ||A_k||_2 |e^{-s tau_k}|)``:
        the smallest relative perturbation of the coefficient matrices that
        makes ``s`` an exact root.
    discretization : int
        Collocation size ``N`` of the last discretization; 0 without delay.
    complete_right_of : float
        The argument principle confirmed that every root with a larger real
        part is in `roots` (``-inf`` without delay: all ``n`` roots are
        listed); ``nan`` when that could not be confirmed (a warning said why).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> found = linpred.characteristic_roots([[-1.0]], [([[-1.0]], 1.0)], count=3)
    >>> np.asarray(found).round(4)
    array([-0.605 +1.7882j, -0.605 -1.7882j, -2.0528+7.7184j])
    >>> len(found), bool(found.residuals.max() < 1e-12), bool(found.complete_right_of < found[2].real)
    (3, True, True)
    >>> print(found.summary)
    3 rightmost characteristic roots (collocation N = 20), rightmost -0.605+1.788j: stable (abscissa -0.605).
    Verified by the argument principle: no other root has real part > -2.35.
    Largest relative backward error ...
    """

    roots: np.ndarray
    residuals: np.ndarray
    discretization: int
    complete_right_of: float

    _repr_fields = ("count", "abscissa", "discretization", "complete_right_of")

    @property
    def count(self) -> int:
        """Number of roots held."""
        return int(self.roots.size)

    @property
    def abscissa(self) -> float:
        """Largest real part among the roots (the spectral abscissa)."""
        return float(self.roots[0].real)

    def __array__(self, dtype: DTypeLike | None = None, copy: bool | None = None) -> NDArray[Any]:
        if copy:
            return np.array(self.roots, dtype=dtype, copy=True)
        return np.asarray(self.roots, dtype=dtype)

    def __len__(self) -> int:
        return self.roots.size

    def __getitem__(self, index: Any) -> Any:
        return self.roots[index]

    def __iter__(self) -> Iterator[complex]:
        return iter(self.roots)

    @property
    def summary(self) -> str:
        """A few lines: how many roots, stability, what was verified."""
        verdict = "stable" if self.abscissa < 0 else "not exponentially stable"
        lines = [f"{len(self)} rightmost characteristic roots (collocation N = {self.discretization}), rightmost "
                 f"{self.roots[0]:.4g}: {verdict} (abscissa {self.abscissa:.4g})."]
        if self.complete_right_of == -np.inf:
            lines.append("No delay: these are all the roots (the eigenvalues of A0).")
        elif np.isnan(self.complete_right_of):
            lines.append("NOT verified that no root is missing (see the warning issued with this result).")
        else:
            lines.append(f"Verified by the argument principle: no other root has real part > "
                         f"{self.complete_right_of:.4g}.")
        lines.append(f"Largest relative backward error {self.residuals.max():.2g}.")
        return "\n".join(lines)


def _check_size(N: object) -> int | None:
    if N is None:
        return None
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)):
        raise TypeError(f"`N` must be None (automatic) or an integer >= 2 (collocation intervals); found {shown(N)}.")
    if N < 2:
        raise ValueError(f"`N` must be None (automatic) or an integer >= 2 (collocation intervals); found {shown(N)}.")
    return int(N)


def _next_real_part(eq: Equation, roots: NDArray[np.complex128], count: int) -> tuple[float, float | None]:
    """Real part of the count-th root and of the first root strictly left of it (None if none found)."""
    r = roots[min(count, roots.size) - 1].real
    left = roots.real[roots.real < r - GROUP * max(eq.floor, abs(r))]
    return r, (left.max() if left.size else None)


def _pass(eq: Equation, N: int, count: int, values: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """One discretization of size N; returns the refined roots, added to `values`."""
    eigenvalues = np.linalg.eigvals(eq.generator(N))
    upper = eigenvalues[eigenvalues.imag >= 0]
    upper = upper[np.argsort(-upper.real, kind="stable")]
    # Collocation resolves |s| <~ N - 10; eigenvalues beyond are spurious and can lie right of true roots,
    # so they must not crowd out the resolved ones (a few are kept: Newton may still reach a root from them).
    resolved = np.abs(upper) <= max(N - 10, N / 2)
    starts = np.concatenate([upper[resolved][:count + eq.n + 2], upper[~resolved][:eq.n + 2]])
    refined = eq.newton(starts)
    refined = refined[np.isfinite(refined)]
    return np.concatenate([values, refined[eq.backward_errors(refined) <= ACCEPT]])


def _verify(eq: Equation, roots: NDArray[np.complex128], count: int) -> tuple[float | None, str]:
    """Left edge ``x`` of a region checked by the argument principle to hold exactly the roots found, or a reason."""
    r, next_left = _next_real_part(eq, roots, count)
    gap = (r - next_left) / 2 if next_left is not None else 1e-3 * max(eq.floor, abs(r))
    x = r - gap
    right = 1.05 * max(eq.bound(0.0), 0.0) + eq.floor  # no root has Re s > R(0)
    height = 1.05 * eq.bound(x) + eq.floor  # nor |Im s| > R(x) when Re s >= x
    if not np.isfinite(height) or 20 * height > 1e6:
        return None, f"the region to check (|Im s| <= {height / eq.unit:.3g}) is too large"
    vertices = np.array([x - 1j * height, right - 1j * height, right + 1j * height, x + 1j * height])
    inside = eq.winding(vertices, max(64, int(20 * height)))
    expected = int(np.sum(roots.real > x))
    if inside is None:
        return None, "the argument principle could not be evaluated (a root lies very near the contour)"
    if inside != expected:
        return None, (f"the argument principle counts {inside} roots with real part > {x / eq.unit:.6g}, "
                      f"but {expected} were found")
    return x, ""


def characteristic_roots(A0: ArrayLike, terms: Iterable[tuple[ArrayLike, float]] = (), *, count: int = 10,
                         N: int | None = None) -> CharacteristicRoots:
    """Rightmost roots of ``det(s I - A0 - sum_k A_k e^{-s tau_k}) = 0``, each once (or with its multiplicity).

    These are the exponents ``s`` of the solutions ``x(t) = e^{s t} v`` of
    ``x'(t) = A0 x(t) + sum_k A_k x(t - tau_k)``; the equation is
    exponentially stable when every root has negative real part. Chebyshev
    collocation gives approximations that Newton's method refines; the
    argument principle confirms the multiplicities and that no root is
    skipped (see the module documentation).

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        Matrix of the undelayed term.
    terms : sequence of (array_like, float)
        Pairs ``(A_k, tau_k)`` with ``A_k`` of shape (n, n) and
        ``tau_k >= 0`` finite. Zero delays are added to ``A0``, equal
        delays are merged, zero matrices are dropped.
    count : int, optional
        Number of rightmost roots to return (default 10). Without a delay
        there are only ``n`` roots, the eigenvalues of ``A0``.
    N : int, optional
        Collocation size (``N + 1`` Chebyshev points). Default: automatic,
        from the root bound of the module documentation, capped at a matrix
        order ``n (N + 1) <= 1600`` (then with a warning). With a fixed `N`
        one pass is made, and fewer than `count` roots come back if `N` is
        too small to resolve them.

    Returns
    -------
    CharacteristicRoots
        Array-like: ``roots`` (decreasing real part), ``residuals``
        (relative backward errors), ``discretization`` (the ``N`` used) and
        ``complete_right_of`` (the real part right of which the list is
        verified complete).

    Raises
    ------
    TypeError
        If `count` or `N` is not an integer (``1.5``, ``True``).
    ValueError
        If a matrix has the wrong shape or non-finite entries, a delay is
        negative or not finite, `count` is below 1, or the collocation matrix
        would exceed order 5000 (too many states, or too large an `N`).

    Warns
    -----
    IncompleteAnalysisWarning
        If fewer than `count` roots were found, or the argument principle
        did not confirm that no root is missing (the message gives the
        count it found); the roots returned are roots all the same.

    Notes
    -----
    A root of multiplicity ``k`` is computed to about ``eps^(1/k)``
    relative accuracy, which is all its conditioning allows.

    Examples
    --------
    ``x' = -x(t - 1)``: the rightmost roots are Lambert W values ``W_k(-1)``.

    >>> import numpy as np, linpred
    >>> from scipy.special import lambertw
    >>> found = linpred.characteristic_roots([[0.0]], [([[-1.0]], 1.0)], count=3)
    >>> expected = [lambertw(-1, 0), lambertw(-1, -1), lambertw(-1, 1)]
    >>> bool(np.allclose(found, expected, rtol=1e-12))
    True
    """
    count = positive_integer(count, "count")
    N = _check_size(N)
    A0, matrices, delays = check_terms(A0, terms)
    n = A0.shape[0]
    if delays.size == 0:
        roots = np.linalg.eigvals(A0).astype(complex)
        roots = roots[np.lexsort((-roots.imag, -roots.real))][:count]
        errors = [np.linalg.svd(s * np.eye(n) - A0, compute_uv=False)[-1] / (abs(s) + np.linalg.norm(A0, 2) or 1.0)
                  for s in roots]
        return CharacteristicRoots(read_only(roots), read_only(np.array(errors)), 0, -math.inf)
    cap = max(MIN_SIZE, MAX_ORDER // n - 1)
    largest = cap if N is None else N
    if n * (largest + 1) > HARD_ORDER:
        raise ValueError(f"characteristic_roots: the collocation matrix would have order n (N + 1) = {n} x "
                         f"{largest + 1} = {n * (largest + 1)}, above {HARD_ORDER} (minutes of work). "
                         + ("Pass a smaller `N`." if N is not None else
                            "Reduce the model (n states) first, e.g. by balanced truncation."))
    eq = Equation(A0, matrices, delays)
    values = np.zeros(0, dtype=complex)
    problems = []
    left: float | None = None
    reason = ""
    if N is not None:
        values = _pass(eq, N, count, values)
        distinct, confirmed = distinct_roots(eq, values, count)
        if distinct:
            left, reason = _verify(eq, expand(distinct), count)
    else:
        # Delay-branch roots come about 2 pi apart on each of n branches: the count-th has |s| ~ pi count / n.
        N = min(cap, max(MIN_SIZE, math.ceil(np.pi * count / n) + 10))
        while True:
            values = _pass(eq, N, count, values)
            distinct, confirmed = distinct_roots(eq, values, count)
            roots = expand(distinct) if distinct else np.zeros(0, dtype=complex)
            left, reason = None, ""
            # The check needs a root left of the count-th one, to put the edge of its region between them.
            if roots.size >= count and (N == cap or _next_real_part(eq, roots, count)[1] is not None):
                left, reason = _verify(eq, roots, count)
                if left is not None:
                    break
            if N == cap:
                problems.append(f"the cap N = {cap} (matrix order {MAX_ORDER}) was reached before the completeness "
                                "check passed; ask for fewer roots (`count`) or pass a larger `N`")
                break
            N = min(cap, math.ceil(GROWTH * N))
    if not distinct:
        raise ValueError(f"characteristic_roots: no approximation of the discretization with N={N} converged to a "
                         "root. Pass a larger `N`, or leave it to the automatic rule (N=None).")
    roots = expand(distinct)
    if roots.size < count:
        problems.append(f"only {roots.size} of the {count} roots asked for were found")
    if not confirmed:
        problems.append("the multiplicity of a root could not be confirmed")
    if reason:
        problems.append(reason)
    if problems:
        warnings.warn("characteristic_roots: " + "; ".join(problems) + ". The roots returned are roots, but "
                      "roots to the right of the last one may be missing or repeated.",
                      IncompleteAnalysisWarning, stacklevel=2)
    roots = roots[:count]
    roots = roots / eq.unit
    residuals = Equation(A0, matrices, delays, rescale=False).backward_errors(roots)
    return CharacteristicRoots(read_only(roots), read_only(residuals), N,
                               math.nan if left is None else float(left / eq.unit))



def uncompensated_roots(plant: DelaySystem, gain_or_controller: GainOrController, *, count: int = 10,
                        N: int | None = None) -> CharacteristicRoots:
    """Rightmost roots of the loop closed without prediction, ``U_i(t) = k_i^T X(t)``.

    The loop is ``X'(t) = A X(t) + sum_i b_i k_i^T X(t - D_i)``, with
    characteristic function ``det(s I - A - sum_i b_i k_i^T e^{-s D_i})``.
    Channels with a zero delay act at once (their term joins ``A``);
    channels with equal delays share one term.

    Parameters
    ----------
    plant : DelaySystem
        The plant.
    gain_or_controller : array_like, shape (m, n), or controller
        The gain ``K`` (``u = K x``), or a linear controller
        (:class:`~linpred.PredictorFeedback`, :class:`~linpred.NominalFeedback`)
        whose ``gain`` is read.
    count : int, optional
        Number of rightmost roots (default 10).
    N : int, optional
        Collocation size; see :func:`characteristic_roots`.

    Returns
    -------
    CharacteristicRoots

    Raises
    ------
    TypeError
        If `plant` is not a DelaySystem, or `gain_or_controller` is a
        controller without a gain (a nonlinear one, say).
    ValueError
        If the gain does not have the shape ``(m, n)`` of the plant.

    Examples
    --------
    An unstable plant ``x' = x + u(t - 1)`` with ``K = -2``: fine without
    delay (``1 - 2 = -1``), unstable with it.

    >>> import linpred
    >>> plant = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    >>> found = linpred.uncompensated_roots(plant, [[-2.0]], count=2)
    >>> round(found.abscissa, 6)
    0.469354

    A controller's gain is read (its predictor plays no part here):

    >>> controller = linpred.PredictorFeedback(plant, [[-2.0]], dt=0.1)
    >>> linpred.uncompensated_roots(plant, controller, count=2) == found
    True
    """
    plant, K = read_gain(plant, gain_or_controller, "uncompensated_roots")
    A, terms = loop_terms(plant, K)
    return characteristic_roots(A, terms, count=count, N=N)


def collocation_estimates(plant: DelaySystem, K: NDArray[np.float64], N: int) -> NDArray[np.complex128]:
    """Eigenvalues of the size-`N` collocation (at least ``MIN_SIZE``) of the loop closed without prediction.

    Only those that collocation resolves (``|s| tau_max <= max(N - 10, N / 2)``), in the closed upper
    half-plane, rightmost first, in the plant's time unit: cheap approximations of the rightmost roots,
    neither refined nor checked (for an optimizer that follows roots between certified computations).
    """
    N = max(N, MIN_SIZE)
    A0 = plant.A + plant.B[:, plant.delays == 0] @ K[plant.delays == 0]
    delays = np.unique(plant.delays[plant.delays > 0])
    if delays.size == 0:
        values = np.linalg.eigvals(A0).astype(complex)
    else:
        unit = float(delays[-1])
        matrices = np.array([plant.B[:, plant.delays == d] @ K[plant.delays == d] for d in delays]) * unit
        values = np.linalg.eigvals(generator(A0 * unit, matrices, delays / unit, N))
        values = values[np.abs(values) <= max(N - 10, N / 2)] / unit
    values = values[values.imag >= 0]
    return values[np.argsort(-values.real, kind="stable")]


def spectral_abscissa(A0: ArrayLike, terms: Iterable[tuple[ArrayLike, float]] = (), *,
                      N: int | None = None) -> float:
    """Largest real part of the characteristic roots of ``x' = A0 x + sum_k A_k x(t - tau_k)``.

    Without `terms` it is the spectral abscissa of the matrix `A0`
    (``max Re eig(A0)``). For the loop closed without prediction use
    ``uncompensated_roots(sys, K, count=1).abscissa``.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        Matrix of the undelayed term.
    terms : sequence of (array_like, float), optional
        Pairs ``(A_k, tau_k)``; see :func:`characteristic_roots`.
    N : int, optional
        Collocation size; see :func:`characteristic_roots`.

    Returns
    -------
    float
        Negative exactly when the equation is exponentially stable.

    Examples
    --------
    >>> import linpred
    >>> linpred.spectral_abscissa([[-1.0, 5.0], [0.0, -2.0]])
    -1.0
    >>> round(linpred.spectral_abscissa([[0.0]], [([[-1.0]], 1.0)]), 6)  # x' = -x(t - 1): stable
    -0.318132
    >>> round(linpred.spectral_abscissa([[0.0]], [([[-1.0]], 2.0)]), 6)  # delay above pi/2: unstable
    0.086408
    """
    return characteristic_roots(A0, terms, count=1, N=N).abscissa
