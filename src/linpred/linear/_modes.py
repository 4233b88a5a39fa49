"""Rank tests on a pair of matrices (PBH), relative to the scale of the data, and pole placement on them.

Shared by the gain design (uncontrollable modes of ``(A, B)``, ``place_gain``)
and the observers (unobservable modes of ``(F, C)``, placement on the dual
pair ``(F^T, C^T)``).
"""

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["balancing", "place", "unreachable"]


def balancing(M: NDArray[np.float64]) -> NDArray[np.float64]:
    """Diagonal ``d`` with ``diag(d)^{-1} M diag(d)`` balanced (LAPACK gebal, scaling only, powers of 2)."""
    from scipy.linalg import matrix_balance

    _, (d, _) = matrix_balance(M, permute=False, separate=True)
    return d


def unreachable(A: NDArray[np.float64], B: NDArray[np.float64], tol: float) -> NDArray[np.complex128]:
    """Eigenvalues ``lambda`` of ``A`` with ``sigma_min([lambda I - A, B]) <= tol ||[A, B]||_2``, A balanced first."""
    d = balancing(A)
    A, B = A * d / d[:, None], B / d[:, None]
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    eigenvalues = np.linalg.eigvals(A).astype(complex)
    defect = np.array([np.linalg.svd(np.hstack([lam * np.eye(n) - A, B]), compute_uv=False)[-1]
                       for lam in eigenvalues])
    return eigenvalues[defect <= tol * scale]


def place(A: NDArray[np.float64], B: NDArray[np.float64], poles: NDArray[Any],
          tol: float) -> NDArray[np.float64] | None:
    """``K`` with ``eig(A - B K) = poles`` (python-control's sign), or None where no gain places them.

    :func:`control.place` (Tits-Yang) needs ``B`` of full column rank; for a
    ``B`` without it the placement runs on a basis of its columns: with
    ``B = U S V^T`` of rank ``r``, ``K_r`` placed for ``B V_r = U_r S_r`` gives
    ``K = V_r K_r`` (``B K = B V_r K_r``). A pole repeated more often than ``r`` is placed
    through the strongest input direction alone by Ackermann's formula, if
    that direction reaches every mode (PBH test with `tol`); else None.
    `poles`: real, or in conjugate pairs.
    """
    import control

    _, s, Vt = np.linalg.svd(B)
    rank = int(np.sum(s > s[0] * max(B.shape) * np.finfo(float).eps)) if s.size and s[0] > 0 else 0
    scale = max(np.abs(poles).max(), np.linalg.norm(A, 2), 1e-300)
    multiplicity = int((np.abs(poles[:, None] - poles[None, :]) <= 1e-12 * scale).sum(axis=1).max())
    if 0 < multiplicity <= rank:
        if rank == B.shape[1]:
            return np.asarray(control.place(A, B, poles))  # python-control's own gain, as documented
        basis = Vt[:rank].T  # (m, r): B @ basis = U_r S_r, full column rank
        return basis @ np.asarray(control.place(A, B @ basis, poles))
    direction = Vt[0]
    if rank == 0 or unreachable(A, B @ direction[:, None], tol).size:
        return None
    return np.outer(direction, np.asarray(control.acker(A, B @ direction[:, None], poles)).ravel())
