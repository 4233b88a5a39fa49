"""Exact worst-case decay of the sampled loop: the weighted operator norm of ``M^k``, for every sample.

With ``Gamma_2 = |x|^2 + sum_i int_{t - D_i}^t U_i^2`` on the lifted state
``z`` of :class:`~linpred.exact.lifted.LiftedLoop`, ``Gamma_2 = z^T W z``
with ``W`` diagonal (:attr:`LiftedLoop.window`): 1 on ``x``, ``dt`` on each
held input fully inside its channel's window, ``r_i dt`` on the one the
window holds a fraction ``r_i`` of. The worst ratio over all initial data is

    sup_z Gamma_2(t_k) / Gamma_2(0) = ||W^{1/2} M^k W^{-1/2}||_2^2 = lambda_max(G_k),

attained by the top eigenvector of ``G_k = S^{kT} S^k``, ``S = W^{1/2} M W^{-1/2}``.

The window is the loop's memory. If the controller reads inputs older than
every cell of the plant's delay window (a model delay longer than the
plant's), those inputs are initial data of the loop that the plant's
``Gamma_2`` does not see: with ``x0 = 0`` and only such an input nonzero,
``Gamma_2(0) = 0 < Gamma_2(t_1)`` and the supremum is infinite. Then
channel ``i``'s window is the controller's, ``[t - L_i dt, t]``
(:attr:`LiftedLoop.memory`): the functional measures every input the loop
still holds, and the maximizer attains the ratio in that functional.

Computation. ``G_{k+1} = S^T G_k S`` costs ``O((n + m) N^2)``: ``S`` is a
shift plus ``n + m`` dense rows. Its largest eigenvalue comes from Lanczos'
method started at the previous maximizer, and is proved by a Cholesky
factorization of ``mu I - G`` with ``mu`` just above it (``mu`` is an upper
bound iff that matrix is positive definite); when the proof fails, from the
dense symmetric eigenproblem. All in scaled form (``G_k`` normalized, its
logarithmic scale kept), so long horizons neither underflow nor overflow.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eigh
from scipy.linalg.lapack import dpotrf

from ..._result import Result
from ...blas import limited
from ..._validation import positive_scalar
from ...loop._sampling import sample_count
from ...exact.loop import AnalyzedLaw, AnalyzedLoop, _check, make_loop
from .stability import Engine

if TYPE_CHECKING:
    from ...linear.system import DelaySystem

__all__ = ["WorstCaseDecay", "worst_case_decay"]

_BUDGET = 1.2e11  # modelled nanoseconds of one core beyond which the analysis takes minutes
_SMALL = 64  # below this order every sample takes the dense symmetric eigenproblem (as cheap as Lanczos)
_PROOF = 1e-11  # relative margin above the Lanczos value that the Cholesky factorization must prove


@dataclass(frozen=True, eq=False, repr=False)
class WorstCaseDecay(Result):
    """The exact worst case of ``Gamma_2(t_k) / Gamma_2(0)`` over all initial data, per sample.

    Attributes
    ----------
    t : numpy.ndarray, shape (K + 1,)
        Sample times ``k dt``.
    ratio : numpy.ndarray, shape (K + 1,)
        ``sup Gamma_2(t_k) / Gamma_2(0)`` (``ratio[0] = 1``); ``inf`` or 0
        where it leaves the floating-point range (`log_ratio` holds it).
    log_ratio : numpy.ndarray, shape (K + 1,)
        Its natural logarithm, computed in scaled form: finite however long
        the horizon.
    mu, rate : float
        ``rate = -2 ln(rho) / dt`` (``rho`` the spectral radius of the loop:
        no larger rate bounds the ratio for all time; negative for a growing
        loop) and the smallest ``mu`` with ``ratio <= mu exp(-rate t)`` on the
        horizon.
    x0 : numpy.ndarray, shape (K + 1, n)
        Row ``k``: the initial state of the data that attains ``ratio[k]``
        (with ``Gamma_2(0) = 1``).
    u_history : numpy.ndarray, shape (K + 1, m, L)
        The matching held inputs in lag order, ``u_history[k, :, l - 1] = u_{-l}``.
    dt : float
    memory : numpy.ndarray, shape (m,)
        The window of each channel's input integral in ``Gamma_2``, in
        seconds: the plant's delay, or the age of the oldest input the
        controller reads when that is older than the plant's window (see the
        module documentation).
    delays : numpy.ndarray, shape (m,)
        The plant's delays.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> worst = linpred.worst_case_decay(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1), 2.0)
    >>> worst.x0.shape, worst.u_history.shape  # per sample: the data that attains the ratio
    ((21, 1), (21, 1, 3))
    """

    t: np.ndarray
    ratio: np.ndarray
    log_ratio: np.ndarray
    mu: float
    rate: float
    x0: np.ndarray
    u_history: np.ndarray
    dt: float
    memory: np.ndarray
    delays: np.ndarray

    _repr_fields = ("mu", "rate", "dt")

    @property
    def summary(self) -> str:
        """The bound in words."""
        k = int(np.argmax(self.log_ratio))
        horizon = f"on [0, {self.t[-1]:g}]"
        if self.rate >= 0:
            text = (f"Worst case over all initial data: Gamma_2(t) <= {self.mu:.4g} Gamma_2(0) "
                    f"exp({-self.rate:+.4g} t) {horizon}, tight (exact at some sample); the largest ratio, "
                    f"{self.ratio[k]:.4g}, is reached at t = {self.t[k]:g} from the data in x0[{k}], u_history[{k}].")
        else:
            text = (f"Worst case over all initial data: the loop grows, Gamma_2(t) <= {self.mu:.4g} Gamma_2(0) "
                    f"exp({-self.rate:+.4g} t) {horizon} (tight); at t = {self.t[-1]:g} the ratio is "
                    f"exp({self.log_ratio[-1]:.6g}) from the data in x0[{len(self.t) - 1}], "
                    f"u_history[{len(self.t) - 1}].")
        if not np.all(np.isfinite(self.ratio[np.isfinite(self.log_ratio)])):
            text += " The ratio leaves the floating-point range on the horizon: `log_ratio` holds it."
        wider = np.flatnonzero(self.memory > self.delays * (1 + 1e-12))
        if wider.size:
            text += (f" Gamma_2 integrates channel(s) {[int(i) for i in wider]} over the controller's memory "
                     f"({', '.join(f'{self.memory[i]:g} s' for i in wider)}), longer than the plant's delay: the "
                     "controller reads older inputs, which the plant's window would not count.")
        return text


def worst_case_decay(plant: DelaySystem, controller: AnalyzedLaw, T: float) -> WorstCaseDecay:
    """Exact ``sup Gamma_2(t_k) / Gamma_2(0)`` over all initial states and input histories, at every sample.

    ``Gamma_2 = |x|^2 + sum_i int_{t - D_i}^t U_i^2``, ``D_i`` the plant's
    delays; where the controller reads inputs older than the plant's window
    (a model delay longer than the plant's), channel ``i`` is integrated over
    the controller's memory instead (``memory`` in the result and its
    summary say so): with the plant's window the supremum would be infinite.
    The maximizing data attain each ratio exactly in this functional.

    The norm and the weighted operator norm that gives the supremum: :ref:`theory-gamma`.

    Parameters
    ----------
    plant : DelaySystem
        The plant, possibly different from the controller's model.
    controller : PredictorFeedback or NominalFeedback
        Linear sampled controller (its sample period is the loop's).
    T : float
        Horizon (>= 0); samples ``k dt <= T``.

    Returns
    -------
    WorstCaseDecay

    Notes
    -----
    Per sample ``O((n + m) N^2)`` for the Gram matrix (order ``N``), a few
    matrix-vector products and a Cholesky factorization (``N^3 / 3``) that
    proves the value (``mu I - G`` positive definite just above the Lanczos
    value). Computed in scaled form, so that
    neither a long decay nor a growing loop leaves the floating-point range
    (see `log_ratio`).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> worst = linpred.worst_case_decay(sys, ctrl, 3.0)
    >>> float(worst.ratio[0]), bool(np.all(worst.ratio <= worst.mu * np.exp(-worst.rate * worst.t) * (1 + 1e-12)))
    (1.0, True)
    """
    T = positive_scalar(T, "T", allow_zero=True)
    _check(plant, controller)
    loop = make_loop(plant, controller)
    size = loop.order
    steps = sample_count(T, loop.dt)
    # Per sample: Cholesky (N^3 / 3 flops), the congruence (about 8 (n + m) N^2), Lanczos, Python overhead.
    per_sample = size ** 3 / 12 + (2 * (loop.n + loop.m) + 3) * size ** 2 + 1e5
    if (steps + 1) * per_sample > _BUDGET:
        raise ValueError(f"`T` = {T:g} at `dt` = {loop.dt:g} is {steps + 1} samples of a lifted loop of order {size}: "
                         f"about {(steps + 1) * per_sample / 1e9:.3g} s of dense linear algebra, more than "
                         f"{_BUDGET / 1e9:.0f} s. Shorten `T`, or use a controller with a larger `dt` (the order is "
                         "about n + sum_i D_i / dt).")
    with limited():
        log_ratio, data = _gram_sequence(loop, steps)
        radius = Engine(controller).stability(loop, plant, 1).spectral_radius
    lead = np.argmax(np.abs(data) > 1e-12 * np.abs(data).max(axis=1, keepdims=True), axis=1)
    data *= np.sign(data[np.arange(steps + 1), lead])[:, None]  # a definite sign for the maximizer
    data /= np.sqrt(loop.window)
    with np.errstate(divide="ignore"):
        rate = -2 * np.log(radius) / loop.dt if radius > 0 else np.inf
    t = loop.dt * np.arange(steps + 1)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        ratio = np.exp(log_ratio)
        mu = float(np.exp(np.max(log_ratio + rate * t))) if np.isfinite(rate) else np.inf
    x0 = data[:, :loop.n]
    u_history = np.stack([loop.split(z)[1] for z in data])
    return WorstCaseDecay(t, ratio, log_ratio, mu, float(rate), x0, u_history, loop.dt, loop.memory.copy(),
                          np.array(plant.delays, dtype=float))


def _gram_sequence(loop: AnalyzedLoop, steps: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(log lambda_max(G_k), top eigenvector of G_k)`` for ``k = 0 .. steps`` (see the module documentation)."""
    size = loop.order
    scale = np.sqrt(loop.window)
    congruence = _Congruence(loop.M * scale[:, None] / scale[None, :], loop)
    log_ratio = np.empty(steps + 1)
    data = np.empty((steps + 1, size))
    G, log_scale = np.eye(size), 0.0
    vector = None
    for k in range(steps + 1):
        if k:
            G = congruence(G)
            peak = G.diagonal().max()  # positive semidefinite: the largest entry is on the diagonal
            if not peak > 0 or not np.isfinite(peak):  # M^k = 0 exactly (or a non-finite loop)
                log_ratio[k:], data[k:] = -np.inf if peak == 0 else np.nan, data[k - 1]
                break
            G /= peak
            log_scale += np.log(peak)
        value, vector = _top(G, vector)
        log_ratio[k], data[k] = np.log(value) + log_scale, vector
    log_ratio[0] = 0.0  # exactly: the eigenvalue of the identity
    return log_ratio, data


class _Congruence:
    """``G -> S^T G S`` for ``S`` = shift rows (``S[q, q - 1] = f_q``) plus dense rows ``D``, in ``O(p N^2)``."""

    def __init__(self, S: NDArray[np.float64], loop: AnalyzedLoop) -> None:
        size = S.shape[0]
        self.shifts = np.concatenate([np.arange(o + 1, o + l) for o, l in zip(loop.offsets, loop.lags)]).astype(int)
        self.dense = np.setdiff1d(np.arange(size), self.shifts)
        self.f = S[self.shifts, self.shifts - 1]
        self.D = S[self.dense]
        weight = np.zeros(size)
        weight[self.shifts] = self.f
        spans = [(o + 1, o + l) for o, l in zip(loop.offsets, loop.lags) if l > 1]  # shift rows [a, b) per channel
        # J^T G J moves the block of G on the shift rows up-left by one, weighted by f f^T (1 but near a partial cell).
        self.pairs = [(a, b, c, d, np.outer(weight[a:b], weight[c:d])) for a, b in spans for c, d in spans]
        self.spare, self.product = np.zeros((size, size)), np.empty((size, size))
        self.p = self.dense.size
        self.left = np.zeros((size, 2 * self.p))
        self.left[:, self.p:] = self.D.T
        self.right = np.zeros((2 * self.p, size))
        self.right[:self.p] = self.D

    def __call__(self, G: NDArray[np.float64]) -> NDArray[np.float64]:
        new, self.spare = self.spare, G  # the old matrix becomes the next call's buffer
        new[:] = 0.0
        for a, b, c, d, weights in self.pairs:
            np.multiply(G[a:b, c:d], weights, out=new[a - 1:b - 1, c - 1:d - 1])
        # J^T G_{:, dense} D + its transpose + D^T G_dd D = [Y', D^T] [D; Y'^T], Y' = J^T G_{:, dense} + D^T G_dd / 2.
        left = self.left
        left[:, :self.p] = 0.0
        left[self.shifts - 1, :self.p] = self.f[:, None] * G[np.ix_(self.shifts, self.dense)]
        left[:, :self.p] += 0.5 * self.D.T @ G[np.ix_(self.dense, self.dense)]
        self.right[self.p:] = left[:, :self.p].T
        new += np.matmul(left, self.right, out=self.product)
        return new


def _top(G: NDArray[np.float64], start: NDArray[np.float64] | None,
         max_iterations: int = 40) -> tuple[float, NDArray[np.float64]]:
    """Largest eigenvalue of the symmetric PSD `G` and its eigenvector: Lanczos from `start`, proved by Cholesky.

    The Lanczos value is a lower bound (a Rayleigh quotient); ``mu`` just
    above it is an upper bound iff ``mu I - G`` is positive definite, which
    one Cholesky factorization decides. Without a proof (or for small
    orders), the dense symmetric eigenproblem.
    """
    size = G.shape[0]
    if size >= _SMALL and start is not None:
        found = _lanczos(G, start, max_iterations)
        if found is not None:
            value, vector = found
            if value > 0:
                shifted = -G
                shifted[np.diag_indices(size)] += value * (1 + _PROOF)
                if dpotrf(shifted, lower=1, overwrite_a=1, clean=0)[1] == 0:
                    return value, vector
    values, vectors = eigh(G, subset_by_index=[size - 1, size - 1], driver="evr", check_finite=False)
    if values.size == 0:  # LAPACK's selection can return nothing for a tight cluster (all eigenvalues ~1)
        values, vectors = np.linalg.eigh(G)
        values, vectors = values[-1:], vectors[:, -1:]
    return max(float(values[0]), 0.0), vectors[:, 0]


def _lanczos(G: NDArray[np.float64], start: NDArray[np.float64],
             max_iterations: int) -> tuple[float, NDArray[np.float64]] | None:
    """Lanczos with full reorthogonalization from `start`: ``(value, vector)`` of the top Ritz pair, or None."""
    size = G.shape[0]
    basis = np.empty((max_iterations + 1, size))
    basis[0] = start / np.linalg.norm(start)
    tridiagonal = np.zeros((max_iterations, max_iterations))
    for j in range(max_iterations):
        w = G @ basis[j]
        tridiagonal[j, j] = basis[j] @ w
        used = basis[:j + 1]
        w -= (used @ w) @ used
        w -= (used @ w) @ used  # twice is enough (Kahan, Parlett)
        norm = np.linalg.norm(w)
        values, vectors = np.linalg.eigh(tridiagonal[:j + 1, :j + 1])
        if norm * abs(vectors[-1, -1]) <= 1e-10 * values[-1] or norm <= 1e-300 * values[-1]:  # the residual
            return float(values[-1]), vectors[:, -1] @ used
        tridiagonal[j, j + 1] = tridiagonal[j + 1, j] = norm if j + 1 < max_iterations else 0.0
        basis[j + 1] = w / norm
    return None
