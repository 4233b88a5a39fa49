"""The characteristic matrix of a delay equation, in units of its longest delay.

``M(s) = s I - A0 - sum_k A_k e^{-s tau_k}``. With ``s = s' / tau_max`` the
equation becomes ``M'(s') = s' I - A0 tau_max - sum_k A_k tau_max e^{-s' tau_k / tau_max}``
(``M = M' / tau_max``): the longest delay is 1, so the collocation, Newton's
stopping rule and the contours below do not depend on the time unit (a delay
of ``1e-6`` is no harder than a delay of 1). Everything here works in these
units; :mod:`linpred.analysis.delay_equation.roots` converts at the boundary.

The checks of the arguments (:func:`check_terms`) and the grouping of
refined values into distinct roots with their multiplicities
(:func:`distinct_roots`, confirmed on small circles by the argument
principle) live here too, beside the winding number they rely on.

Counting roots. ``det M`` is entire, so the number of its zeros inside a
closed polygon is the winding number of ``det M(s)`` along it (argument
principle). The phase is read from ``slogdet`` at points along the edges;
where it turns by more than ``MAX_TURN`` between neighbours, or the
derivative ``trace(M^{-1} M')`` of ``log det M`` at either end says that
it could, midpoints are inserted until neither holds. A zero on or very near an edge makes the
refinement fail, and the count is then reported as unknown.
"""

import functools
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..._validation import positive_scalar, real_array

#: Newton iterations per root; multiple roots converge linearly (halving the error per step).
NEWTON_STEPS = 60
#: Largest phase change of det M between neighbouring contour points [rad].
MAX_TURN = np.pi / 4
#: Largest ``||A_k|| tau_max`` accepted: beyond it the roots sit where ``e^{-s tau}`` cancels a coefficient
#: that large, and double precision no longer tells a root from its neighbourhood.
MAX_SCALED_NORM = 1e12
#: Rounds of midpoint insertion, and the largest number of points, of one winding count.
MAX_ROUNDS, MAX_POINTS = 40, 2_000_000
#: Relative distance below which refined values are the same simple root.
MERGE = 1e-7
#: Relative distance below which refined values may approximate one multiple root (a k-fold root is
#: only accurate to eps^(1/k)); the argument principle decides.
GROUP = 1e-4


class Equation:
    """``x' = A0 x + sum_k A_k x(t - tau_k)`` rescaled so that the longest delay is 1.

    Parameters
    ----------
    A0 : numpy.ndarray, shape (n, n)
    matrices : numpy.ndarray, shape (q, n, n)
        Nonzero, q >= 1.
    delays : numpy.ndarray, shape (q,)
        Distinct, positive, ascending.
    rescale : bool, optional
        False keeps the user's time unit (for residuals reported in it).
    """

    def __init__(self, A0: NDArray[np.float64], matrices: NDArray[np.float64], delays: NDArray[np.float64],
                 rescale: bool = True) -> None:
        self.unit = float(delays[-1]) if rescale else 1.0  # the longest delay: s = s' / unit
        self.n = A0.shape[0]
        with np.errstate(over="ignore"):
            self.A0, self.matrices = A0 * self.unit, matrices * self.unit
        self.delays = delays / self.unit
        if not (np.all(np.isfinite(self.A0)) and np.all(np.isfinite(self.matrices))):
            raise ValueError(f"characteristic_roots: the coefficients times the longest delay ({self.unit:.3g}) "
                             "overflow; rescale time so that delays and matrix entries are of moderate size.")
        self.norm0 = np.linalg.norm(self.A0, 2)
        self.norms = np.array([np.linalg.norm(Ak, 2) for Ak in self.matrices])
        if rescale and self.norms.max() > MAX_SCALED_NORM:
            k = int(np.argmax(self.norms))
            raise ValueError(f"characteristic_roots: the delayed term {k} times the longest delay has norm "
                             f"||A_k|| tau_max = {self.norms[k]:.3g}, above {MAX_SCALED_NORM:.0e}: its roots have "
                             f"|s| tau_max ~ ln({self.norms[k]:.3g}) where e^(-s tau) cancels that factor, beyond "
                             "what double precision resolves. Check the time unit of the delays (seconds vs "
                             "samples), or study the equation with the delay or the gain scaled down.")
        #: Size of the problem: distances are relative to max(|s|, floor).
        self.floor = min(1.0, self.norm0 + self.norms.sum())

    def bound(self, r: float) -> float:
        """``R(r) = ||A0|| + sum_k ||A_k|| e^{-r tau_k}``: every root with ``Re s >= r`` has ``|s| <= R(r)``."""
        with np.errstate(over="ignore"):
            return float(self.norm0 + self.norms @ np.exp(-r * self.delays))

    def matrix(self, s: ArrayLike) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """``M(s)`` and ``M'(s)`` for an array of points `s`, shapes ``s.shape + (n, n)``."""
        s = np.asarray(s, dtype=complex)
        with np.errstate(over="ignore", invalid="ignore"):  # far-left iterates overflow; callers drop them
            exps = np.exp(-s[..., None] * self.delays)
            M = s[..., None, None] * np.eye(self.n) - self.A0 - np.einsum("...k,kij->...ij", exps, self.matrices)
            dM = np.eye(self.n) + np.einsum("...k,kij->...ij", exps * self.delays, self.matrices)
        return M, dM

    def backward_errors(self, s: ArrayLike) -> NDArray[np.float64]:
        """``sigma_min(M(s)) / (|s| + ||A0|| + sum_k ||A_k|| |e^{-s tau_k}|)`` for each point of `s`."""
        s = np.asarray(s, dtype=complex)
        if s.size == 0:
            return np.zeros(0)
        M, _ = self.matrix(s)
        with np.errstate(over="ignore", invalid="ignore"):
            scale = np.abs(s) + self.norm0 + np.abs(np.exp(-np.multiply.outer(s, self.delays))) @ self.norms
        ok = np.all(np.isfinite(M), axis=(-2, -1)) & np.isfinite(scale)
        out = np.full(s.shape, np.inf)
        out[ok] = np.linalg.svd(M[ok], compute_uv=False)[..., -1] / scale[ok]
        return out

    def generator(self, N: int) -> NDArray[np.float64]:
        """Chebyshev collocation of the infinitesimal generator on ``[-1, 0]``, order ``n (N + 1)``."""
        return generator(self.A0, self.matrices, self.delays, N)

    def newton(self, s: ArrayLike) -> NDArray[np.complex128]:
        """Refine the approximate roots `s` by Newton's method on ``det M``, step ``1 / trace(M^{-1} M')``."""
        s = np.array(s, dtype=complex)
        active = np.ones(s.size, dtype=bool)
        for _ in range(NEWTON_STEPS):
            if not active.any():
                break
            index = np.flatnonzero(active)
            M, dM = self.matrix(s[index])
            ok = np.all(np.isfinite(M), axis=(1, 2))
            trace = np.full(index.size, np.inf, dtype=complex)
            try:
                trace[ok] = np.einsum("cii->c", np.linalg.solve(M[ok], dM[ok]))
            except np.linalg.LinAlgError:  # an exactly singular M(s): that s is a root already
                for c in np.flatnonzero(ok):
                    try:
                        trace[c] = np.trace(np.linalg.solve(M[c], dM[c]))
                    except np.linalg.LinAlgError:
                        pass
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(np.isfinite(trace) & (trace != 0), 1.0 / trace, 0.0)
            s[index] -= step
            finished = (step == 0) | (np.abs(step) <= 1e-14 * np.maximum(self.floor, np.abs(s[index])))
            s[index[~ok]] = np.nan
            active[index[finished]] = False
        return s

    def winding(self, vertices: NDArray[np.complex128], points_per_edge: int) -> int | None:
        """Number of roots inside the closed polygon `vertices` (counterclockwise), or None if undecided."""
        edges = []
        for a, b in zip(vertices, np.roll(vertices, -1)):
            edges.append(a + (b - a) * np.linspace(0.0, 1.0, points_per_edge, endpoint=False))
        path = np.concatenate(edges + [vertices[:1]])
        found = self._log_det(path)
        if found is None:
            return None
        phase, slope = found
        for _ in range(MAX_ROUNDS):
            turn = np.angle(phase[1:] * np.conj(phase[:-1]))
            # Refine where the phase turns too far, or where d log det / ds (from either end) says it could:
            # a step that turns by a full 2 pi looks small to the phase alone.
            step = np.diff(path)
            wide = np.flatnonzero((np.abs(turn) > MAX_TURN) | (np.abs(slope[:-1] * step) > MAX_TURN)
                                  | (np.abs(slope[1:] * step) > MAX_TURN))
            if wide.size == 0:
                return int(round(turn.sum() / (2 * np.pi)))
            if path.size + wide.size > MAX_POINTS:
                return None
            middle = (path[wide] + path[wide + 1]) / 2
            new = self._log_det(middle)
            if new is None:
                return None
            path = np.insert(path, wide + 1, middle)
            phase, slope = np.insert(phase, wide + 1, new[0]), np.insert(slope, wide + 1, new[1])
        return None

    def _log_det(self, s: NDArray[np.complex128]) -> tuple[NDArray[np.complex128], NDArray[np.complex128]] | None:
        """``det M(s) / |det M(s)|`` and ``d log det M / ds = trace(M^{-1} M')``, or None."""
        M, dM = self.matrix(s)
        if not np.all(np.isfinite(M)):
            return None
        sign, _ = np.linalg.slogdet(M)
        if np.any(sign == 0):
            return None
        try:
            slope = np.einsum("kii->k", np.linalg.solve(M, dM))
        except np.linalg.LinAlgError:
            return None
        return sign, slope


def generator(A0: NDArray[np.float64], matrices: NDArray[np.float64], delays: NDArray[np.float64],
              N: int) -> NDArray[np.float64]:
    """Chebyshev collocation of the generator of ``x' = A0 x + sum_k A_k x(t - tau_k)``, longest delay 1.

    Block row 0 is the equation at ``theta = 0``
    (``A0 phi(0) + sum_k A_k phi(-tau_k)``, with ``phi(-tau_k)``
    interpolated); rows ``1..N`` differentiate ``phi`` at the other nodes.
    """
    n = A0.shape[0]
    rows, lower = _frame(tuple(delays), n, N)
    top = np.einsum("kj,kab->ajb", rows, matrices).reshape(n, n * (N + 1))
    top[:, :n] += A0
    return np.vstack([top, lower])


@functools.lru_cache(maxsize=8)
def _frame(delays: tuple[float, ...], n: int, N: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """What the collocation shares between coefficients: the interpolation rows at the delays (nodes
    ``theta_j = (x_j - 1) / 2``, ``theta_0 = 0``) and the differentiation block rows ``1..N``."""
    x, D = _chebyshev(N)
    rows = _interpolation_rows(x, 1.0 - 2.0 * np.array(delays))
    rows.flags.writeable = False
    lower = np.kron(2.0 * D[1:], np.eye(n)).astype(float)
    lower.flags.writeable = False
    return rows, lower


def _chebyshev(N: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Chebyshev points ``x_j = cos(j pi / N)`` and the differentiation matrix on them (Trefethen)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.r_[2.0, np.ones(N - 1), 2.0] * (-1.0) ** np.arange(N + 1)
    D = np.outer(c, 1 / c) / (x[:, None] - x[None, :] + np.eye(N + 1))
    return x, D - np.diag(D.sum(axis=1))


def _interpolation_rows(x: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.float64]:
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


def check_terms(
    A0: ArrayLike, terms: Iterable[tuple[ArrayLike, float]]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Validate ``(A0, terms)``; fold zero delays into ``A0``, merge equal delays, drop zero matrices.

    Returns
    -------
    A0 : numpy.ndarray, shape (n, n)
    matrices : numpy.ndarray, shape (q, n, n)
        One nonzero matrix per distinct positive delay.
    delays : numpy.ndarray, shape (q,)
        The distinct positive delays, ascending.
    """
    n = np.shape(A0)[0] if np.ndim(A0) == 2 else None
    A0 = real_array(A0, "A0", (n, n), fix="The undelayed matrix must be square, n x n.")
    n = A0.shape[0]
    if n == 0:
        raise ValueError("`A0` must have at least one row and column (one state); found shape (0, 0).")
    if isinstance(terms, (str, bytes)) or not hasattr(terms, "__iter__"):
        raise TypeError(f"`terms` must be a sequence of pairs (A_k, tau_k); found {type(terms).__name__}.")
    merged: dict[float, NDArray[np.float64]] = {}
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
    delays = np.array([tau for tau in sorted(merged) if np.any(merged[tau] != 0)])  # a zero term has no effect
    matrices = np.array([merged[tau] for tau in delays]).reshape(-1, n, n)
    return A0, matrices, delays


def circle_count(eq: Equation, center: complex, radius: float) -> int | None:
    """Roots of det M in the disc ``|s - center| < radius`` (argument principle), or None."""
    vertices = center + radius * np.exp(2j * np.pi * np.arange(16) / 16)
    return eq.winding(vertices.astype(np.complex128), 4)


def distinct_roots(eq: Equation, values: NDArray[np.complex128],
                   needed: int | None = None) -> tuple[list[tuple[complex, int]], bool]:
    """Distinct roots ``(z, multiplicity)`` (upper half-plane, z real for a real root) from refined values.

    Returns the list and whether every multiplicity was confirmed by the argument principle. With
    `needed`, candidates are examined rightmost first only until the list holds the `needed` rightmost
    roots (with conjugates and multiplicities) and one root strictly left of them: the others cost their
    circles and are not asked for.
    """
    values = np.where(values.imag < 0, values.conj(), values)  # a conjugate of a root is a root
    values = values[np.argsort(-values.real, kind="stable")]
    groups: list[list[complex]] = []
    for z in values:
        for group in groups:
            if abs(group[0] - z) <= GROUP * max(eq.floor, abs(z)):
                group.append(z)
                break
        else:
            groups.append([z])
    centers = np.array([np.mean(g) for g in groups])
    out, confirmed = [], True
    for g, (group, c) in enumerate(zip(groups, centers)):
        others = np.delete(centers, g)
        others = np.abs(np.concatenate([others, others.conj()]) - c)
        radius = min(0.4 * others.min() if others.size else np.inf, 1e-3 * max(eq.floor, abs(c)))
        real = abs(c.imag) < radius  # the disc holds the root and its conjugate: a real root
        radius = radius if real else min(radius, 0.9 * abs(c.imag))
        center = complex(c.real, 0.0) if real else c
        count = circle_count(eq, center, radius)
        tight: list[complex] = []  # simple-root clusters inside the group
        for z in group:
            if all(abs(t - z) > MERGE * max(eq.floor, abs(z)) for t in tight):
                tight.append(z)
        if count is None:
            confirmed = False
            out += [(complex(t.real, 0.0) if real else t, 1) for t in tight]
        elif count == 0:
            confirmed = False  # values that passed the residual test near, not at, a root
        elif count == len(tight) == 1:
            out.append((center if real else tight[0], 1))
        else:
            simple = count == len(tight) and not real  # close simple roots, or stalled iterates of one multiple root?
            if simple:
                gap = min(abs(a - b) for i, a in enumerate(tight) for b in tight[i + 1:])
                simple = all(circle_count(eq, t, 0.4 * gap) == 1 for t in tight)
            out += [(t, 1) for t in tight] if simple else [(center, count)]
        if needed is not None and out:
            listed = expand(out)
            if listed.size > needed:
                r = listed[needed - 1].real
                if np.any(listed.real < r - GROUP * max(eq.floor, abs(r))):
                    break
    return out, confirmed


def expand(distinct: Iterable[tuple[complex, int]]) -> NDArray[np.complex128]:
    """All roots with multiplicity, conjugates added, sorted by decreasing real part."""
    listed: list[complex] = []
    for z, k in distinct:
        listed += [z] * k + ([z.conjugate()] * k if z.imag != 0 else [])
    roots = np.array(listed, dtype=complex)
    return roots[np.lexsort((-roots.imag, -roots.real))]
