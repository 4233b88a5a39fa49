"""Crossings of the imaginary axis by the eigenvalue branches of ``M(theta) = A + sum_i b_i k_i^T e^{-i theta D_i}``.

The scan primitives of :func:`~linpred.delay_margin` (see
:mod:`linpred.analysis.delay_equation.margin` for why the scan finds every crossing): the
period of ``M`` in ``theta`` for commensurate delays, the branches
tracked from one grid point to the next, and the sign changes (and brief
excursions) of their real parts, solved by Brent's method.
"""

import math
from fractions import Fraction

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, linear_sum_assignment, minimize_scalar

__all__ = ["Branches", "crossings_in", "period_of", "track"]

#: Largest denominator of the delay ratios that counts as commensurate (the period's cost is capped anyway).
MAX_DENOMINATOR = 10 ** 6


def period_of(delays: NDArray[np.float64]) -> float:
    """Period in ``theta`` of ``M(theta)`` when the delays are commensurate, else inf."""
    longest = delays.max()
    denominator = 1
    for d in delays:
        ratio = Fraction(d / longest).limit_denominator(MAX_DENOMINATOR)
        if ratio == 0 or abs(float(ratio) - d / longest) > 1e-12 * d / longest:  # 0.1 / 0.3 in floats is 1/3
            return math.inf
        denominator = math.lcm(denominator, ratio.denominator)
    return 2 * math.pi * denominator / longest


class Branches:
    """Eigenvalues of ``M(theta) = A0 + sum_k A_k e^{-i theta tau_k}``."""

    def __init__(self, A0: NDArray[np.float64], matrices: NDArray[np.float64], delays: NDArray[np.float64]) -> None:
        self.A0, self.matrices, self.delays = A0, matrices, delays

    def eigenvalues(self, thetas: ArrayLike) -> NDArray[np.complex128]:
        phases = np.exp(-1j * np.multiply.outer(np.atleast_1d(thetas), self.delays))
        return np.linalg.eigvals(self.A0 + np.einsum("tk,kij->tij", phases, self.matrices))

    def nearest(self, theta: float, guess: complex) -> complex:
        """The eigenvalue of ``M(theta)`` nearest to `guess`."""
        values = self.eigenvalues(theta)[0]
        return values[np.argmin(np.abs(values - guess))]


def track(previous: NDArray[np.complex128], rows: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Order each row of eigenvalues like the row before it (nearest neighbours, or an assignment)."""
    out = np.empty((rows.shape[0] + 1, rows.shape[1]), dtype=complex)
    out[0] = previous
    for k, row in enumerate(rows):
        distance = np.abs(out[k][:, None] - row[None, :])
        match = distance.argmin(axis=1)
        if np.unique(match).size < match.size:
            match = linear_sum_assignment(distance)[1]
        out[k + 1] = row[match]
    return out


def crossings_in(branches: Branches, thetas: NDArray[np.float64],
                 values: NDArray[np.complex128]) -> list[tuple[float, float]]:
    """Crossings ``(theta, omega)`` of the tracked branches `values` (shape (points, n)) on the grid `thetas`."""
    crossings: list[tuple[float, float]] = []

    def crossing(lo: float, hi: float, guess_lo: complex, guess_hi: complex) -> None:
        def real_part(theta: float) -> float:
            weight = (theta - lo) / (hi - lo)
            return branches.nearest(theta, (1 - weight) * guess_lo + weight * guess_hi).real

        if real_part(lo) * real_part(hi) > 0:
            return
        theta = brentq(real_part, lo, hi, xtol=1e-15 * max(1.0, hi), rtol=4 * np.finfo(float).eps)
        weight = (theta - lo) / (hi - lo)
        omega = branches.nearest(theta, (1 - weight) * guess_lo + weight * guess_hi).imag
        if omega > 0:
            crossings.append((theta, omega))

    re = values.real
    for j in range(values.shape[1]):
        for k in np.flatnonzero((re[:-1, j] < 0) != (re[1:, j] < 0)):
            crossing(thetas[k], thetas[k + 1], values[k, j], values[k + 1, j])
        # Excursions between grid points: local extrema close to the axis.
        inner = re[1:-1, j]
        change = np.maximum(np.abs(inner - re[:-2, j]), np.abs(inner - re[2:, j]))
        peak = (inner >= re[:-2, j]) & (inner >= re[2:, j]) & (inner < 0) & (inner + 2 * change >= 0)
        dip = (inner <= re[:-2, j]) & (inner <= re[2:, j]) & (inner > 0) & (inner - 2 * change <= 0)
        for k in np.flatnonzero(peak | dip) + 1:
            sign = 1.0 if re[k, j] < 0 else -1.0
            guess = values[k, j]
            lo, hi = thetas[k - 1], thetas[k + 1]
            best = minimize_scalar(lambda t, sign=sign, guess=guess: -sign * branches.nearest(t, guess).real,
                                   bounds=(lo, hi),
                                   method="bounded", options={"xatol": 1e-12 * max(1.0, hi)})
            middle = best.x
            extreme = branches.nearest(middle, guess)
            if sign * extreme.real >= 0:
                crossing(lo, middle, values[k - 1, j], extreme)
                crossing(middle, hi, extreme, values[k + 1, j])
    return crossings
