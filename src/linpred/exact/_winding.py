"""The spectrum of the lifted loop through its ``(n + m)`` characteristic matrix: evaluation, Newton, a certified count.

The nonzero eigenvalues of the lifted matrix ``M`` are the roots of
``det T(z)``, ``T(z) = z E_x + sum_l T_l z^{-l}``
(:meth:`~linpred.exact.lifted.LiftedLoop.characteristic_coefficients`), and
``det(z I - M) = z^S det T(z)``. On a circle ``|z| = r`` the number of
eigenvalues outside is ``n`` minus the winding number of ``det T``: the
argument principle, a discrete Nyquist criterion.

Counting it from samples of the phase is only right if no sampled step
hides a whole turn (a double eigenvalue near the circle turns the phase by
``2 pi`` over an arc shorter than the spacing). The count here cannot
alias: on each arc from ``theta_k`` of length ``h`` the characteristic matrix
is written ``T(theta) = T_k (I + E(theta))`` with the bound

    ||E(theta)|| <= sum_{1 <= j < q} h^j / j! ||T_k^-1 T_k^(j)|| + ||T_k^-1|| R(h),
    R(h) = r h^q / q! + sum_l ||T_l|| r^-l min((l h)^q / q!, 1 + sum_{j < q} (l h)^j / j!)

(``q = 6``; derivatives in ``theta``, exact at the point; ``R`` bounds
Taylor's remainder of each ``e^{-i l theta}``, split by row blocks, plus a
rounding allowance). The sum is local: it is large only where ``T`` varies
fast, near ``z = 1`` for a predictor's history weights or near an
eigenvalue; the global remainder is small once the spacing is below about
``1 / max(lags)``. Where the bound is below ``0.9 sin(pi / p)`` (``p = n +
m``) every eigenvalue of ``I + E`` keeps its argument below ``pi / p``, so
the phase of ``det T`` moves by less than ``pi`` over the arc and the
principal argument of ``det T_{k+1} / det T_k`` is the
true increment. Arcs where the bound fails are halved (all of them at once)
until it holds everywhere, or the work exceeds a budget (then the count is
left undecided: None). The points go where they are needed: near
eigenvalues close to the circle.
"""

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Characteristic"]

_ORDER = 6  # Taylor terms taken exactly at each point (derivatives 0 .. 5); the rest is bounded
_FACTORIALS = np.cumprod(np.r_[1.0, np.arange(1.0, _ORDER + 1)])
#: Where ``x^q / q! = 1 + sum_{j < q} x^j / j!``: beyond it the second bound of Taylor's remainder is the smaller.
_CROSSING = float(max(r.real for r in np.roots(np.r_[1 / _FACTORIALS[_ORDER], -1 / _FACTORIALS[_ORDER - 1:0:-1],
                                                     -2.0]) if abs(r.imag) < 1e-9))
# The cost model, in nanoseconds of one core (measured: numpy's batched small-matrix routines are
# overhead-bound, hence the constant per point): the callers compare it with the dense solve's.
_OVERHEAD = 5e4  # one vectorized round
_MAX_POINTS = 2 ** 20  # a hard cap on the points of one count, whatever the budget
_FIRST = 0.05  # the first grid: the smallest (power of two) whose global remainder leaves room for the local terms
_POINT, _CUBE = 2e3, 60.0  # one point of the count: _POINT + _CUBE p^3
_EVALUATION = 0.6  # direct evaluation, per (order, lag, entry)
_FFT = 0.7  # per (order, point, entry) and log2(points)
_ARC = 500.0  # the bound of one arc
_NEWTON = 3e3  # one Newton step of one start, besides the evaluation


def _inverse_powers(w: NDArray[np.complex128], count: int) -> NDArray[Any]:
    """``w^-l`` for ``l = 0 .. count - 1``, shape (q, count) (a running product: faster than complex powers)."""
    powers = np.empty((w.size, count), complex)
    powers[:, 0] = 1
    powers[:, 1:] = 1 / w[:, None]
    return np.cumprod(powers, axis=1)


class Characteristic:
    """``T(z)`` of a lifted loop, evaluated at points, on circles (FFT) and by Newton's method.

    Parameters
    ----------
    T : numpy.ndarray, shape (L + 1, p, p)
        Coefficients ``T_0, ..., T_L`` (see the module documentation).
    n : int
        Size of the ``x`` block (``E_x`` is the identity there).
    """

    def __init__(self, T: NDArray[np.float64], n: int) -> None:
        self.T, self.n, self.p, self.depth = T, n, T.shape[1], T.shape[0]
        self.flat = T.reshape(self.depth, -1).astype(complex)  # complex @ complex: BLAS (complex @ real is not)
        self.norms = np.linalg.norm(T, axis=(1, 2))  # Frobenius: bounds the 2-norm
        self.work = 0.0  # modelled cost so far (ns), for the callers' budgets

    def values(self, z: ArrayLike) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """``T(z)`` and ``T'(z)`` at the points `z` (shape (q,)), each of shape (q, p, p)."""
        z = np.asarray(z, complex).ravel()
        powers = _inverse_powers(z, self.depth)
        Tz = (powers @ self.flat).reshape(z.size, self.p, self.p)
        lags = np.arange(self.depth)
        dT = ((-lags * powers / z[:, None]) @ self.flat).reshape(Tz.shape)
        diagonal = np.arange(self.n)
        Tz[:, diagonal, diagonal] += z[:, None]
        dT[:, diagonal, diagonal] += 1
        self.work += z.size * 2 * _EVALUATION * self.depth * self.p ** 2 + _OVERHEAD
        return Tz, dT

    def newton(self, z: ArrayLike, rtol: float = 1e-14, max_iterations: int = 50) -> NDArray[np.complex128]:
        """Newton's method on ``det T`` from every start in `z` at once; NaN where it does not converge.

        The step is ``-1 / trace(T(z)^{-1} T'(z))``. A start so close to 0
        that ``z^-l`` overflows for the deepest lags (``T(z)`` not finite)
        is dropped (NaN), not taken for an eigenvalue.
        """
        z = np.array(z, dtype=complex, ndmin=1)
        done = np.zeros(z.size, bool)
        for _ in range(max_iterations):
            live = np.flatnonzero(~done & np.isfinite(z) & (z != 0))
            if live.size == 0:
                break
            w = z[live]
            with np.errstate(all="ignore"):  # overflow of z^-l near 0 is expected: such starts are dropped below
                Tz, dT = self.values(w)
                finite = np.isfinite(Tz).all(axis=(1, 2)) & np.isfinite(dT).all(axis=(1, 2))
                Tz[~finite], dT[~finite] = np.eye(self.p), 0
                _, logdet = np.linalg.slogdet(Tz)
                exact = ~np.isfinite(logdet)  # z is an eigenvalue to working precision
                Tz[exact] = np.eye(self.p)
                step = 1 / np.trace(np.linalg.solve(Tz, dT), axis1=1, axis2=2)
            self.work += w.size * (_NEWTON + _CUBE * self.p ** 3)
            step[exact] = 0
            step[~finite] = np.nan
            z[live] = w - step
            done[live] = np.abs(step) <= rtol * np.abs(z[live])
        z[~done] = np.nan
        return z

    # -- the certified count ---------------------------------------------------------------------

    def _scaled(self, radius: float) -> tuple[NDArray[np.complex128], list[tuple[Any, ...]]]:
        """The ``u`` columns of ``T(radius w)`` in powers of ``w^-1`` (the only ones with lags) and, per row block
        (``x``, ``u``), the sums giving ``R(h)``."""
        lags = np.arange(self.depth, dtype=float)
        # A small radius makes radius^-l overflow (inf, and inf * 0 = nan): outside_count checks the result and
        # gives the count up (None), so the overflow is expected here.
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            scale = np.exp(-lags * np.log(radius))
            scaled = (self.T[:, :, self.n:] * scale[:, None, None]).reshape(self.depth, -1).astype(complex)
            blocks = []
            for rows, corner in ((slice(0, self.n), radius), (slice(self.n, None), 0.0)):
                norms = np.linalg.norm(self.T[:, rows], axis=(1, 2)) * scale
                rounding = 64 * np.finfo(float).eps * (corner + norms.sum()) * self.p
                below = np.cumsum(norms * lags ** _ORDER)
                above = np.cumsum((norms * lags ** np.arange(_ORDER)[:, None])[:, ::-1], axis=1)[:, ::-1]
                blocks.append((corner, below, above, rounding))
        return scaled, blocks

    @staticmethod
    def _remainder(h: NDArray[np.float64], block: tuple[Any, ...]) -> NDArray[np.float64]:
        """``R(h)`` of one row block for every arc length in `h`: Taylor's remainder after ``_ORDER`` terms, bounded.

        ``|e^{-i x} - sum_{j < q} (-i x)^j / j!| <= min(x^q / q!, 1 + sum_{j < q} x^j / j!)``,
        the first bound below ``x = _CROSSING``; summed over the lags with the
        cumulative sums of :meth:`_scaled` (``O(q)`` per arc). The ``z E_x``
        term adds ``radius h^q / q!`` to the ``x`` block.
        """
        corner, below, above, rounding = block
        depth, q = below.size, _ORDER
        split = np.minimum(np.ceil(_CROSSING / np.maximum(h, 1e-300)), depth).astype(np.int64)  # first lag past it
        near = np.where(split > 0, below[np.maximum(split - 1, 0)], 0.0)
        at = np.minimum(split, depth - 1)
        powers = h ** np.arange(q)[:, None] / _FACTORIALS[:q, None]
        far = np.where(split < depth, above[0, at] + np.sum(powers * above[:, at], axis=0), 0.0)
        return (corner + near) * h ** q / _FACTORIALS[q] + far + 2 * rounding

    def _points(self, theta: NDArray[np.float64], radius: float, scaled: NDArray[np.complex128],
                fft: NDArray[np.complex128] | None = None) -> tuple[NDArray[np.complex128], NDArray[np.float64]]:
        """At angles `theta`: the phase of ``det T``, bounds of ``||T^-1 T^(j)||`` (``1 <= j < q``) and the norms of
        the two column blocks of ``T^-1`` (those that multiply the ``x`` and the ``u`` rows).

        Derivatives in ``theta``: exact for the first; for the higher ones
        ``||T^-1 T^(j)|| <= ||X_x|| ||T^(j)_x|| + ||X_u|| ||T^(j)_u||`` (``X_x``, ``X_u``
        the column blocks of ``T^-1``), no solve. Only the ``u`` columns have lags
        (`scaled`, or their derivatives `fft`, shape (q, points, p, m)); the ``x``
        columns are ``T_0`` plus ``radius e^{i theta}`` on the diagonal. Infinite norms
        where ``T`` is singular. Returns ``(sign, norms)``, norms of shape (q + 1, points).
        """
        count, p, q, n = theta.size, self.p, _ORDER, self.n
        w = np.exp(1j * theta)
        if fft is None:
            powers = _inverse_powers(w, self.depth)
            weights = (-1j * np.arange(self.depth)) ** np.arange(q)[:, None, None] * powers  # (q, count, depth)
            columns = (weights.reshape(q * count, self.depth) @ scaled).reshape(q, count, p, p - n)
            self.work += count * _EVALUATION * q * self.depth * p * (p - n)
        else:
            columns = fft
        diagonal = np.arange(n)
        values = np.empty((count, p, p), complex)
        values[:, :, :n] = self.T[0, :, :n]
        values[:, diagonal, diagonal] += radius * w[:, None]
        values[:, :, n:] = columns[0]
        first = np.zeros((count, p, p), complex)
        first[:, diagonal, diagonal] = 1j * radius * w[:, None]
        first[:, :, n:] = columns[1]
        sign, logdet = np.linalg.slogdet(values)
        singular = ~np.isfinite(logdet)
        values[singular] = np.eye(p)
        solved = np.linalg.solve(values, np.concatenate([np.broadcast_to(np.eye(p), values.shape), first], axis=2))
        squares = solved.real ** 2 + solved.imag ** 2
        norms = np.empty((q + 1, count))
        norms[0] = np.sqrt(squares[:, :, p:].sum(axis=(1, 2)))
        norms[q - 1] = np.sqrt(squares[:, :, :n].sum(axis=(1, 2)))
        norms[q] = np.sqrt(squares[:, :, n:p].sum(axis=(1, 2)))
        higher = columns[2:].real ** 2 + columns[2:].imag ** 2  # (q - 2, count, p, m)
        corner = n * radius ** 2  # |radius i^j e^{i theta}|^2 on the n diagonal entries of the x block
        norms[1:q - 1] = (norms[q - 1] * np.sqrt(higher[:, :, :n].sum(axis=(2, 3)) + corner)
                          + norms[q] * np.sqrt(higher[:, :, n:].sum(axis=(2, 3))))
        norms[:, singular] = np.inf
        self.work += count * (_POINT + _CUBE * p ** 3) + _OVERHEAD  # small batched factorizations
        return sign, norms

    def grid_work(self, points: int) -> float:
        """Modelled work of one uniform grid of the count (FFT of the derivatives and the points)."""
        p = self.p
        return (_ORDER * points * p * (p - self.n) * _FFT * np.log2(points) + points * (_POINT + _CUBE * p ** 3)
                + _OVERHEAD)

    def first_grid(self, radius: float = 1.0) -> int:
        """Points of the count's first uniform grid on the circle of `radius`."""
        _, blocks = self._scaled(radius)
        points = 64
        while points < 2 * self.depth or (points < 64 * self.depth and sum(
                self._remainder(np.array([2 * np.pi / points]), block)[0] for block in blocks) > _FIRST):
            points *= 2
        return points

    def outside_count(self, radius: float = 1.0, budget: float = np.inf,
                      max_points: int | None = None) -> int | None:
        """Number of eigenvalues with ``|z| > radius`` (see the module documentation); None if undecided.

        Parameters
        ----------
        radius : float
            Radius of the circle (> 0).
        budget : float, optional
            Most work (in the units of :attr:`work`) to spend; beyond it the
            count is given up (None). Default: no limit.
        max_points : int, optional
            Most points on the circle (default ``64 max(lags)``, at least 4096
            and at most ``2^20``).
        """
        start = self.work
        max_points = min(_MAX_POINTS, max(64 * self.depth, 4096)) if max_points is None else max_points
        scaled, blocks = self._scaled(radius)
        if not (np.all(np.isfinite(scaled)) and all(np.isfinite(block[3]) for block in blocks)):
            return None  # radius**-l overflows: no circle this small can be sampled
        depth, p = self.depth, self.p
        limit = 0.9 * np.sin(np.pi / max(p, 2))  # ||E|| below sin(pi / p): the phase moves by less than pi per arc
        orders = np.arange(1, _ORDER)

        def certified(theta: NDArray[np.float64], norms: NDArray[np.float64],
                      arcs: NDArray[np.intp]) -> NDArray[np.bool_]:
            """Whether the bound holds on each arc of `arcs` (from either end); arc k: theta[k] -> theta[k + 1]."""
            following = (arcs + 1) % theta.size
            h = (theta[following] - theta[arcs]) % (2 * np.pi)
            h[h == 0] = 2 * np.pi  # a single point: the whole circle
            powers = h ** orders[:, None] / _FACTORIALS[orders, None]
            rest = self._remainder(h, blocks[0]), self._remainder(h, blocks[1])
            self.work += arcs.size * _ARC
            ends = []
            for end in (arcs, following):
                ends.append(np.sum(powers * norms[:-2, end], axis=0) + norms[-2, end] * rest[0]
                            + norms[-1, end] * rest[1] <= limit)
            return ends[0] | ends[1]

        points = self.first_grid(radius)
        if self.grid_work(points) > budget:
            return None  # the first grid alone costs more than allowed: do not start
        while True:  # uniform grids by FFT while many arcs fail
            if points > max_points:
                return None
            theta = 2 * np.pi * np.arange(points) / points
            derivatives = ((-1j * np.arange(depth)) ** np.arange(_ORDER)[:, None])[:, :, None] * scaled
            fft = np.fft.fft(derivatives, n=points, axis=1).reshape(_ORDER, points, p, p - self.n)
            self.work += self.grid_work(points) - points * (_POINT + _CUBE * p ** 3) - _OVERHEAD
            sign, norms = self._points(theta, radius, scaled, fft)
            ok = certified(theta, norms, np.arange(points))
            if np.count_nonzero(~ok) <= points / 8 or self.work - start > budget or 2 * points > max_points:
                break
            points *= 2
        while True:  # then halve the failing arcs, all at once; only the new halves are checked
            bad = np.flatnonzero(~ok)
            if bad.size == 0:
                steps = np.angle(np.roll(sign, -1) / sign)
                turns = steps.sum() / (2 * np.pi)
                if abs(turns - round(turns)) > 0.25:  # cannot happen when the bounds hold; rounding gone wrong
                    return None
                return self.n - round(turns)
            if self.work - start > budget or theta.size + bad.size > max_points:
                return None
            h = (np.append(theta[1:], theta[0] + 2 * np.pi) - theta)[bad]
            if np.any(h < 1e-15):
                return None  # an eigenvalue on the circle to working precision
            middle = theta[bad] + h / 2
            new_sign, new_norms = self._points(middle, radius, scaled)
            where = bad + 1
            theta = np.insert(theta, where, middle)
            sign = np.insert(sign, where, new_sign)
            norms = np.insert(norms, where, new_norms, axis=1)
            ok = np.insert(ok, where, False)
            halves = np.concatenate([where - 1, where]) + np.concatenate([np.arange(bad.size)] * 2)
            ok[halves] = certified(theta, norms, halves)
