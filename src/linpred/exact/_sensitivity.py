"""First-order sensitivities in the gain ``K``: of the lifted loop's eigenvalues, of ``eig(A + B K)``, of delay roots.

Lifted loop. ``M`` is affine in the controller's row ``c`` (the kernel in
lifted coordinates): the plant rows get ``G_0 c`` (the input computed this
sample acts at once through ``G_0 = lag_matrices[0]``) and the head of each
channel's register gets ``c_j``, so ``dM = P dc`` with ``P = [G_0; e_heads]``.
For a simple eigenvalue ``z`` with ``M v = z v``, ``w^H M = z w^H``::

    dz = (w^H P) (dc v) / (w^H v),        d|z| = Re(conj(z) dz) / |z|,

and ``dc v`` is the kernel's derivative applied to ``v`` read in the kernel's
layout ``[x; u_{k-1}; ...]``. The kernel is a polynomial in ``K`` through the
chain ``F_l = F + sum_{j<=l} G_j k_j^T`` (or ``e^{A_l t}`` for the continuous
law), an analytic map, so its derivative is a complex step: ``Im(kernel(K +
i h E)) / h`` is exact to rounding for any tiny ``h`` (no cancellation).

Uncompensated loop. With ``Delta(s) = s I - A - sum_i b_i k_i^T e^{-s D_i}``,
``Delta(s) v = 0``, ``w^H Delta(s) = 0`` at a simple root ``s``::

    ds / dK[i, j] = (w^H b_i) e^{-s D_i} v_j / (w^H Delta'(s) v),   Delta'(s) = I + sum_i D_i b_i k_i^T e^{-s D_i}.

The theory page derives both (:ref:`theory-sensitivity`).
"""

import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import eig, lu_factor, lu_solve

from .loop import LiftedLoop
from ..linear import kernels as _kernels
from ..linear.controllers import PredictorFeedback
from ..linear.plant import SampledPlant
from ..linear.system import DelaySystem
from ..loop.schedule import Schedule

#: Imaginary step of the complex-step derivative (any tiny value: no subtraction, no cancellation).
COMPLEX_STEP = 1e-30


class GainFamily:
    """The predictor law built on one model at one sample period, as a smooth function of the gain.

    Parameters
    ----------
    model : DelaySystem
        The model the predictor is built on.
    dt : float
        Sample period.
    method : {"discrete", "continuous"}
        Predictor law.
    """

    def __init__(self, model: DelaySystem, dt: float, method: str) -> None:
        self.model, self.dt, self.method = model, dt, method
        self.schedule = Schedule(model.delays, dt)
        sampled = SampledPlant(model, dt)
        self._F, self._G = sampled.F, sampled.G

    def controller(self, K: NDArray[np.float64]) -> PredictorFeedback:
        """The :class:`~linpred.PredictorFeedback` with gain `K` (its construction warnings silenced)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return PredictorFeedback(self.model, K, self.dt, method=self.method)

    def kernel(self, K: NDArray[Any]) -> NDArray[Any]:
        """``u_k = kernel @ [x_k; u_{k-1}; ...]`` for a real or complex `K`, shape (m, n + L m)."""
        model = self.model
        if self.method == "discrete":
            H, _ = _kernels.discrete_kernel(self._F, self._G, K, self.schedule.whole, model.order)
        else:
            H, _ = _kernels.continuous_kernel(model.A, model.B, K, self.schedule, model.order)
        return np.einsum("in,inw->iw", K, H)

    def jacobian(self, K: NDArray[np.float64]) -> NDArray[np.float64]:
        """``d kernel[i, c] / d K[a, b]``, shape (m, n + L m, m, n), by complex steps."""
        m, n = K.shape
        columns = []
        for a in range(m):
            for b in range(n):
                step = K.astype(complex)
                step[a, b] += 1j * COMPLEX_STEP
                columns.append(self.kernel(step).imag / COMPLEX_STEP)
        return np.stack(columns, axis=-1).reshape(columns[0].shape + (m, n))


def eigenvectors(M: NDArray[np.float64], z: complex) -> tuple[NDArray[Any], NDArray[Any]]:
    """Right and left eigenvectors of `M` for its (simple) eigenvalue `z`.

    Two steps of inverse iteration from a fixed start (deterministic), with
    the shift a hair off `z` so that no pivot is exactly zero; the singular
    vectors of ``M - z I`` if that fails.
    """
    N = M.shape[0]
    shift = z + 1e-10 * max(abs(z), 1.0) * (1 + 1j)
    v = np.linspace(1.0, 2.0, N) + 0j
    w = v.copy()
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # LinAlgWarning: (M - z I) is nearly singular, as it should be
        try:
            factors = lu_factor(M - shift * np.eye(N), check_finite=False)
            for _ in range(2):
                v = lu_solve(factors, v, check_finite=False)
                v /= np.linalg.norm(v)
                w = lu_solve(factors, w, trans=2, check_finite=False)
                w /= np.linalg.norm(w)
        except (ValueError, np.linalg.LinAlgError):
            v = w = np.full(N, np.nan)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
        U, _, Vh = np.linalg.svd(M - z * np.eye(N))
        v, w = Vh[-1].conj(), U[:, -1]
    return v, w


def _input_rows(loop: LiftedLoop, plant: DelaySystem) -> NDArray[np.float64]:
    """``P`` of ``dM = P dc``, shape (N, m): ``G_0`` on the state rows, 1 at the head of each register."""
    P = np.zeros((loop.M.shape[0], loop.m))
    P[:loop.n] = SampledPlant(plant, loop.dt).lag_matrices[0]
    for j in range(loop.m):
        if loop.lags[j]:
            P[loop.offsets[j], j] = 1.0
    return P


def _kernel_layout(loop: LiftedLoop, vector: NDArray[np.complex128], width: int) -> NDArray[np.complex128]:
    """A lifted vector read in the kernel's layout ``[x; u_{k-1}; ...; u_{k-L}]`` (lags it does not keep: 0)."""
    n, m = loop.n, loop.m
    out = np.zeros(width, vector.dtype)
    out[:n] = vector[:n]
    length = (width - n) // m
    for j in range(m):
        lags = np.arange(1, min(length, loop.lags[j]) + 1)
        out[n + (lags - 1) * m + j] = vector[loop.offsets[j] + lags - 1]
    return out


def mode_gradient(loop: LiftedLoop, plant: DelaySystem, jacobian: NDArray[np.float64],
                  z: complex) -> NDArray[np.float64]:
    """``d|z| / dK``, shape (m, n), for a simple eigenvalue `z` of the lifted loop `loop` on `plant`.

    Parameters
    ----------
    loop : LiftedLoop
        The loop of the controller whose kernel `jacobian` differentiates.
    plant : DelaySystem
        The plant of `loop`.
    jacobian : numpy.ndarray, shape (m, n + L m, m, n)
        From :meth:`GainFamily.jacobian`.
    z : complex
        An eigenvalue of ``loop.M``.
    """
    v, w = eigenvectors(loop.M, z)
    weights = w.conj() @ _input_rows(loop, plant)
    dz = np.einsum("i,iwab,w->ab", weights, jacobian, _kernel_layout(loop, v, jacobian.shape[1])) / (w.conj() @ v)
    return (np.conj(z) * dz).real / abs(z)


def closed_loop_eigenvalues(A: NDArray[np.float64], B: NDArray[np.float64],
                            K: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues of ``A + B K`` with ``Im >= 0`` (one per conjugate pair) and the gradients of their real parts.

    Returns
    -------
    real : numpy.ndarray, shape (p,)
        ``Re lambda``.
    gradient : numpy.ndarray, shape (p, m, n)
        ``d Re lambda / dK``: ``Re((w^H B)^T v^T) / (w^H v)``.
    """
    lam, left, right = eig(A + B @ K, left=True, right=True)
    keep = np.flatnonzero(lam.imag >= 0)
    gradient = np.empty((keep.size,) + K.shape)
    for row, k in enumerate(keep):
        v, w = right[:, k], left[:, k]
        gradient[row] = (np.outer(w.conj() @ B, v) / (w.conj() @ v)).real
    return lam.real[keep], gradient


def root_gradient(A: NDArray[np.float64], B: NDArray[np.float64], delays: NDArray[np.float64], K: NDArray[np.float64],
                  s: complex) -> NDArray[np.complex128]:
    """``ds / dK``, shape (m, n) complex, for a simple root `s` of ``det(s I - A - sum_i b_i k_i^T e^{-s D_i})``."""
    n = A.shape[0]
    phase = np.exp(-s * delays)
    Delta = s * np.eye(n) - A - (B * phase) @ K
    U, _, Vh = np.linalg.svd(Delta)
    v, w = Vh[-1].conj(), U[:, -1]
    slope = np.eye(n) + (B * (delays * phase)) @ K
    return np.outer((w.conj() @ B) * phase, v) / (w.conj() @ slope @ v)


def characteristic_matrix(A: NDArray[np.float64], B: NDArray[np.float64], delays: NDArray[np.float64],
                          K: NDArray[np.float64],
                          s: NDArray[np.complex128]) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """``Delta(s)`` and ``Delta'(s)`` at the points `s` (shape (q,)), each of shape (q, n, n)."""
    n = A.shape[0]
    phase = np.exp(-np.multiply.outer(s, delays))  # (q, m)
    eye = np.eye(n)
    Delta = s[:, None, None] * eye - A - (B * phase[:, None, :]) @ K  # sum_i b_i e^{-s D_i} k_i^T
    slope = np.asarray(eye + (B * (phase * delays)[:, None, :]) @ K, dtype=complex)
    return Delta, slope


def refine_roots(A: NDArray[np.float64], B: NDArray[np.float64], delays: NDArray[np.float64], K: NDArray[np.float64],
                 s: ArrayLike, *, iterations: int = 20, rtol: float = 1e-13) -> NDArray[np.complex128]:
    """Roots of ``det Delta`` near the points `s`, by Newton's method (step ``1 / trace(Delta^-1 Delta')``).

    NaN where Newton's method does not converge.
    """
    s = np.array(s, dtype=complex, ndmin=1)
    active = np.ones(s.size, bool)
    for _ in range(iterations):
        if not active.any():
            break
        index = np.flatnonzero(active)
        with np.errstate(all="ignore"):
            Delta, slope = characteristic_matrix(A, B, delays, K, s[index])
            try:
                trace = np.einsum("qii->q", np.linalg.solve(Delta, slope))
            except np.linalg.LinAlgError:  # an exactly singular Delta: that point is a root already
                trace = np.full(index.size, np.inf)
            step = np.where(np.isfinite(trace) & (trace != 0), 1 / trace, 0.0)
        s[index] -= step
        active[index[np.abs(step) <= rtol * np.maximum(1.0, np.abs(s[index]))]] = False
    s[active | ~np.isfinite(s)] = np.nan
    return s
