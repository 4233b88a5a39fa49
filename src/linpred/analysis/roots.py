"""Characteristic roots of linear delay equations ``x' = A0 x + sum_k A_k x(t - tau_k)``.

The roots are the zeros of ``det M(s)`` with the characteristic matrix

    M(s) = s I - A0 - sum_k A_k e^{-s tau_k}.

They are computed in two stages (Breda, Maset & Vermiglio 2005; Wu &
Michiels 2012 for the choice of size):

1. the infinitesimal generator of the delay equation, acting on functions
   on ``[-tau_max, 0]``, is discretized by Chebyshev collocation on ``N + 1``
   points; the eigenvalues of the ``n (N + 1)`` square matrix approximate the
   rightmost roots with spectral accuracy;
2. each approximation is refined by Newton's method on ``det M(s)``
   (step ``1 / trace(M(s)^{-1} M'(s))``), so that the returned roots are
   roots of the delay equation itself, not of its discretization.

Choice of ``N``. Every root with ``Re s >= r`` lies in the disc
``|s| <= R(r) = ||A0||_2 + sum_k ||A_k||_2 e^{-r tau_k}`` (take norms in
``s v = A0 v + sum_k A_k e^{-s tau_k} v``). Collocation on ``N + 1``
Chebyshev points resolves ``e^{s theta}`` on ``[-tau_max, 0]`` once
``N >~ |s| tau_max`` (the interpolation error then falls like ``(e/4)^N``),
so with ``N(r) = ceil(tau_max R(r)) + 10`` every root to the right of ``r``
has an approximation close enough for Newton to converge to it (a
heuristic rule, checked against Lambert W and independent searches in the
tests; the roots returned are verified by their residuals). The
abscissa ``r`` of the ``count``-th root is not known in advance: a first
pass with a small ``N`` estimates it, and a second pass with ``N(r)`` is
made when the first was too small. Roots found by a pass are roots, so the
passes only add to the set, ``r`` only moves right and two passes suffice.
"""

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .._validation import positive_scalar, read_only, real_array
from ..errors import IncompleteAnalysisWarning
from ..system import loop_terms

__all__ = ["CharacteristicRoots", "characteristic_roots", "uncompensated_roots", "spectral_abscissa"]

#: Smallest collocation size used by the automatic rule.
MIN_SIZE = 12
#: Largest matrix order ``n (N + 1)`` the automatic rule builds (about 2 s for one eigenvalue solve).
MAX_ORDER = 1600
#: Newton iterations per root; multiple roots converge linearly (halving the error per step).
NEWTON_STEPS = 60
#: Relative backward error above which a refined value is not taken for a root.
ACCEPT = 1e-9
#: Relative distance below which two refined values are the same root.
MERGE = 1e-7
#: Relative distance within which a discretized eigenvalue counts as an approximation of a root.
NEAR = 1e-3


@dataclass(frozen=True, eq=False)
class CharacteristicRoots:
    """Rightmost characteristic roots of a delay equation, with their accuracy.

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
        makes ``s`` an exact root. Of the order of machine precision for
        simple roots.
    discretization : int
        Collocation size ``N`` of the last discretization (``n (N + 1)``
        eigenvalues); 0 when there is no delay.

    Examples
    --------
    >>> import linpred
    >>> found = linpred.characteristic_roots([[-1.0]], [([[-1.0]], 1.0)], count=3)
    >>> found.roots.round(4)
    array([-0.605 +1.7882j, -0.605 -1.7882j, -2.0528+7.7184j])
    >>> bool(found.residuals.max() < 1e-12)
    True
    """

    roots: np.ndarray
    residuals: np.ndarray
    discretization: int

    @property
    def abscissa(self):
        """Largest real part among the roots (the spectral abscissa when ``count >= 1``)."""
        return float(self.roots[0].real)

    def __len__(self):
        return self.roots.size

    def __repr__(self):
        return (f"CharacteristicRoots(count={self.roots.size}, abscissa={self.abscissa:.6g}, "
                f"max residual={self.residuals.max():.2g}, N={self.discretization})")


def _check_count(count):
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"`count` must be an integer >= 1 (how many rightmost roots); found {count!r}.")
    return int(count)


def _check_size(N):
    if N is None:
        return None
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 2:
        raise ValueError(f"`N` must be None (automatic) or an integer >= 2 (collocation intervals); found {N!r}.")
    return int(N)


def check_terms(A0, terms):
    """Validate ``(A0, terms)``; fold zero delays into ``A0`` and merge equal delays.

    Returns
    -------
    A0 : numpy.ndarray, shape (n, n)
    matrices : numpy.ndarray, shape (q, n, n)
        One matrix per distinct positive delay.
    delays : numpy.ndarray, shape (q,)
        The distinct positive delays, ascending.
    """
    n = np.shape(A0)[0] if np.ndim(A0) == 2 else None
    A0 = real_array(A0, "A0", (n, n), fix="The undelayed matrix must be square, n x n.")
    n = A0.shape[0]
    if isinstance(terms, (str, bytes)) or not hasattr(terms, "__iter__"):
        raise TypeError(f"`terms` must be a sequence of pairs (A_k, tau_k); found {type(terms).__name__}.")
    merged = {}
    for k, term in enumerate(terms):
        if not (isinstance(term, (tuple, list)) and len(term) == 2):
            raise ValueError(f"`terms[{k}]` must be a pair (A_k, tau_k); found {term!r:.60}.")
        matrix = real_array(term[0], f"terms[{k}][0]", (n, n),
                            fix=f"Every delayed matrix must have the shape of A0, {n} x {n}.")
        tau = positive_scalar(term[1], f"terms[{k}][1]", allow_zero=True)
        if tau == 0:
            A0 = A0 + matrix
        else:
            merged[tau] = merged.get(tau, 0.0) + matrix
    delays = np.array(sorted(merged))
    matrices = np.array([merged[tau] for tau in delays]).reshape(-1, n, n)
    return A0, matrices, delays


def _characteristic_matrix(A0, matrices, delays, s):
    """``M(s)`` and ``M'(s)`` for an array of points `s`, shapes ``s.shape + (n, n)``."""
    s = np.asarray(s, dtype=complex)
    n = A0.shape[0]
    with np.errstate(over="ignore", invalid="ignore"):  # far-left Newton iterates overflow; they are dropped
        exps = np.exp(-s[..., None] * delays)  # (..., q)
        M = s[..., None, None] * np.eye(n) - A0 - np.einsum("...k,kij->...ij", exps, matrices)
        dM = np.eye(n) + np.einsum("...k,kij->...ij", exps * delays, matrices)
    return M, dM


def _scale(A0, matrices, delays, s):
    """Denominator of the backward error: ``|s| + ||A0|| + sum_k ||A_k|| |e^{-s tau_k}|``."""
    norms = np.array([np.linalg.norm(Ak, 2) for Ak in matrices])
    return np.abs(s) + np.linalg.norm(A0, 2) + np.abs(np.exp(-np.multiply.outer(s, delays))) @ norms


def _backward_errors(A0, matrices, delays, s):
    """Relative backward error of each point of `s` as a root (see :class:`CharacteristicRoots`)."""
    s = np.asarray(s, dtype=complex)
    if s.size == 0:
        return np.zeros(0)
    M, _ = _characteristic_matrix(A0, matrices, delays, s)
    return np.linalg.svd(M, compute_uv=False)[..., -1] / _scale(A0, matrices, delays, s)


def _chebyshev(N):
    """Chebyshev points ``x_j = cos(j pi / N)`` and the differentiation matrix on them (Trefethen)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.r_[2.0, np.ones(N - 1), 2.0] * (-1.0) ** np.arange(N + 1)
    D = np.outer(c, 1 / c) / (x[:, None] - x[None, :] + np.eye(N + 1))
    return x, D - np.diag(D.sum(axis=1))


def _interpolation_rows(x, points):
    """Lagrange basis on the nodes `x` evaluated at `points` (barycentric formula)."""
    w = (-1.0) ** np.arange(x.size)
    w[[0, -1]] *= 0.5
    rows = np.zeros((len(points), x.size))
    for r, p in enumerate(points):
        d = p - x
        hit = np.flatnonzero(d == 0)
        if hit.size:
            rows[r, hit[0]] = 1.0
        else:
            rows[r] = (w / d) / np.sum(w / d)
    return rows


def _generator_matrix(A0, matrices, delays, N):
    """Chebyshev collocation of the infinitesimal generator on ``[-tau_max, 0]``, order ``n (N + 1)``.

    Block row 0 is the equation at ``theta = 0``
    (``A0 phi(0) + sum_k A_k phi(-tau_k)``, with ``phi(-tau_k)``
    interpolated); rows ``1..N`` differentiate ``phi`` at the other nodes.
    """
    n, tau_max = A0.shape[0], delays.max()
    x, D = _chebyshev(N)  # theta_j = tau_max (x_j - 1) / 2, theta_0 = 0
    rows = _interpolation_rows(x, 1.0 - 2.0 * delays / tau_max)
    big = np.empty((n * (N + 1), n * (N + 1)))
    big[n:] = np.kron(D[1:] * (2.0 / tau_max), np.eye(n))
    top = np.einsum("kj,kab->ajb", rows, matrices).reshape(n, n * (N + 1))
    top[:, :n] += A0
    big[:n] = top
    return big


def _newton(A0, matrices, delays, s):
    """Refine the approximate roots `s` by Newton's method on ``det M(s)``; returns the refined values."""
    s = np.array(s, dtype=complex)
    active = np.ones(s.size, dtype=bool)
    for _ in range(NEWTON_STEPS):
        if not active.any():
            break
        M, dM = _characteristic_matrix(A0, matrices, delays, s[active])
        ok = np.all(np.isfinite(M), axis=(1, 2))
        trace = np.zeros(M.shape[0], dtype=complex)
        try:
            trace[ok] = np.einsum("cii->c", np.linalg.solve(M[ok], dM[ok]))
        except np.linalg.LinAlgError:  # an exactly singular M(s): s is a root already
            for c in np.flatnonzero(ok):
                try:
                    trace[c] = np.trace(np.linalg.solve(M[c], dM[c]))
                except np.linalg.LinAlgError:
                    trace[c] = np.inf
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(ok & (trace != 0), 1.0 / trace, np.nan)
        index = np.flatnonzero(active)
        s[index] -= np.where(np.isfinite(step), step, 0.0)
        finished = ~np.isfinite(step) | (np.abs(step) <= 1e-14 * np.maximum(1.0, np.abs(s[index])))
        s[index[~ok]] = np.nan
        active[index[finished]] = False
    return s


def _collect(refined, starts, passes):
    """Distinct roots (upper half plane) with multiplicities, from refined values and their starting points.

    Within one pass, the multiplicity of a root is the number of discretized
    eigenvalues near it; over passes the largest count is kept.
    """
    order = np.argsort(-refined.real, kind="stable")
    clusters, weights = [], []
    for z, z0, p in zip(refined[order], starts[order], passes[order]):
        scale = max(1.0, abs(z))
        if abs(z.imag) <= MERGE * scale:
            z = complex(z.real, 0.0)
        # A start near the root approximates it; a complex start near a real root stands for its conjugate too.
        weight = 0 if abs(z0 - z) > NEAR * scale else (2 if z.imag == 0 and z0.imag > 0 else 1)
        for c, root in enumerate(clusters):
            if abs(root - z) <= MERGE * scale:
                weights[c][p] = weights[c].get(p, 0) + weight
                break
        else:
            clusters.append(z)
            weights.append({p: weight})
    return clusters, [max(1, *w.values()) for w in weights]


def _expand(clusters, multiplicities):
    """All roots with multiplicity, conjugates added, sorted by decreasing real part."""
    roots = []
    for z, k in zip(clusters, multiplicities):
        roots += [z] * k + ([z.conjugate()] * k if z.imag != 0 else [])
    roots = np.array(roots, dtype=complex)
    return roots[np.lexsort((-roots.imag, -roots.real))]


def _envelope_size(A0, matrices, delays, r):
    """``N(r) = ceil(tau_max R(r)) + 10`` with the root bound ``R(r)`` (module docstring)."""
    norms = np.array([np.linalg.norm(Ak, 2) for Ak in matrices])
    with np.errstate(over="ignore"):
        bound = np.linalg.norm(A0, 2) + float(norms @ np.exp(-r * delays))
    return max(MIN_SIZE, int(min(math.ceil(delays.max() * bound), 10 ** 9)) + 10)


def _pass(A0, matrices, delays, N, count, found):
    """One discretization of size N; new roots are merged into `found` (list of (refined, start, N))."""
    n = A0.shape[0]
    eigenvalues = np.linalg.eigvals(_generator_matrix(A0, matrices, delays, N))
    upper = eigenvalues[eigenvalues.imag >= 0]
    starts = upper[np.argsort(-upper.real, kind="stable")][:count + n + 2]
    refined = _newton(A0, matrices, delays, starts)
    good = np.isfinite(refined)
    good[good] = _backward_errors(A0, matrices, delays, refined[good]) <= ACCEPT
    found += [(z, z0, N) for z, z0 in zip(refined[good], starts[good])]
    if len(found) == 0:
        return np.zeros(0, dtype=complex), starts
    clusters, multiplicities = _collect(*(np.array(column) for column in zip(*found)))
    return _expand(clusters, multiplicities), starts


def characteristic_roots(A0, terms=(), *, count=10, N=None):
    """Rightmost roots of ``det(s I - A0 - sum_k A_k e^{-s tau_k}) = 0``.

    These are the exponents ``s`` of the solutions ``x(t) = e^{s t} v`` of
    ``x'(t) = A0 x(t) + sum_k A_k x(t - tau_k)``; the equation is
    exponentially stable when every root has negative real part. Chebyshev
    collocation of the infinitesimal generator gives approximations that
    Newton's method on the characteristic matrix refines; see the module
    documentation for how the collocation size is chosen.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        Matrix of the undelayed term.
    terms : sequence of (array_like, float)
        Pairs ``(A_k, tau_k)`` with ``A_k`` of shape (n, n) and
        ``tau_k >= 0`` finite. Zero delays are added to ``A0`` and equal
        delays are merged.
    count : int, optional
        Number of rightmost roots to return (default 10). Without a delay
        there are only ``n`` roots, the eigenvalues of ``A0``.
    N : int, optional
        Collocation size (``N + 1`` Chebyshev points). Default: automatic,
        a first pass with ``N = max(12, ceil(2 count / n) + 10)`` and, if the
        root bound of the module documentation asks for more, a second one
        with ``N(r) = ceil(tau_max R(r)) + 10`` (``r``: real part of the
        ``count``-th root), capped at a matrix order ``n (N + 1) <= 1600``
        with an :class:`IncompleteAnalysisWarning`. With a fixed `N` one
        pass is made, and fewer than `count` roots come back if `N` is too
        small to resolve them.

    Returns
    -------
    CharacteristicRoots
        ``roots`` (decreasing real part), ``residuals`` (relative backward
        errors) and ``discretization`` (the ``N`` used).

    Raises
    ------
    ValueError
        If a matrix has the wrong shape or non-finite entries, a delay is
        negative or not finite, or `count` is not an integer >= 1.

    Notes
    -----
    The size rule is the envelope bound plus the resolution of Chebyshev
    interpolation (``N >~ |s| tau_max``): a heuristic for which
    approximations are accurate enough to start Newton's method, not a
    proof; the refined values themselves are verified roots (see
    `residuals`). A root of multiplicity ``k`` is computed to about
    ``eps^(1/k)`` relative accuracy, which is all its conditioning allows.

    Warns
    -----
    IncompleteAnalysisWarning
        If the automatic size hits its cap: roots left of the reported
        abscissa bound may be missing.

    Examples
    --------
    ``x' = -x(t - 1)``: the rightmost roots are Lambert W values
    ``W_k(-1)``.

    >>> import numpy as np, linpred
    >>> from scipy.special import lambertw
    >>> found = linpred.characteristic_roots([[0.0]], [([[-1.0]], 1.0)], count=2)
    >>> bool(np.allclose(found.roots, [lambertw(-1, 0), lambertw(-1, -1)], rtol=1e-12))
    True
    >>> found.discretization
    14
    """
    count = _check_count(count)
    N = _check_size(N)
    A0, matrices, delays = check_terms(A0, terms)
    n = A0.shape[0]
    if delays.size == 0:
        roots = np.linalg.eigvals(A0).astype(complex)
        roots = roots[np.lexsort((-roots.imag, -roots.real))][:count]
        return CharacteristicRoots(read_only(roots), read_only(_backward_errors(A0, matrices, delays, roots)), 0)
    found = []
    if N is not None:
        roots, _ = _pass(A0, matrices, delays, N, count, found)
    else:
        cap = MAX_ORDER // n - 1
        N = min(cap, max(MIN_SIZE, math.ceil(2 * count / n) + 10))
        while True:
            roots, starts = _pass(A0, matrices, delays, N, count, found)
            # Abscissa of the count-th root; while too few are found, of the count-th approximation.
            r = roots[count - 1].real if roots.size >= count else starts[-1].real
            needed = _envelope_size(A0, matrices, delays, r)
            if needed <= N and roots.size >= count:
                break
            if N == cap:
                warnings.warn(
                    f"characteristic_roots: capturing every root with real part >= {r:.4g} needs N = {needed}, "
                    f"above the cap N = {cap} (matrix order {MAX_ORDER}); roots to the left of the first ones "
                    "may be missing. Ask for fewer roots (`count`) or pass `N` explicitly.",
                    IncompleteAnalysisWarning, stacklevel=2)
                break
            N = min(cap, max(needed, math.ceil(1.5 * N)))
    if roots.size == 0:
        raise ValueError(f"characteristic_roots: no approximation of the discretization with N={N} converged to a "
                         "root. Pass a larger `N`, or leave it to the automatic rule (N=None).")
    roots = roots[:count]
    return CharacteristicRoots(read_only(roots), read_only(_backward_errors(A0, matrices, delays, roots)), N)


def uncompensated_roots(sys, K, *, count=10, N=None):
    """Rightmost roots of the loop closed without prediction, ``U_i(t) = k_i^T X(t)``.

    The loop is ``X'(t) = A X(t) + sum_i b_i k_i^T X(t - D_i)``, with
    characteristic function ``det(s I - A - sum_i b_i k_i^T e^{-s D_i})``.
    Channels with a zero delay act at once (their term joins ``A``);
    channels with equal delays share one term.

    Parameters
    ----------
    sys : DelaySystem
        The plant.
    K : array_like, shape (m, n)
        Gain, ``u = K x``.
    count : int, optional
        Number of rightmost roots (default 10).
    N : int, optional
        Collocation size; see :func:`characteristic_roots`.

    Returns
    -------
    CharacteristicRoots

    Examples
    --------
    An unstable plant ``x' = x + u(t - 1)`` with ``K = -2``: fine without
    delay (``1 - 2 = -1``), unstable with it.

    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    >>> found = linpred.uncompensated_roots(sys, [[-2.0]], count=2)
    >>> round(found.abscissa, 6)
    0.469354
    """
    A, terms = loop_terms(sys, K)
    return characteristic_roots(A, terms, count=count, N=N)


def spectral_abscissa(A0, terms=(), *, N=None):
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
