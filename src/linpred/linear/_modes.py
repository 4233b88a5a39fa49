"""Rank tests on a pair of matrices (PBH), relative to the scale of the data.

Shared by the gain design (uncontrollable modes of ``(A, B)``) and the
observers (unobservable modes of ``(F, C)``, the dual pair ``(F^T, C^T)``).
"""

import numpy as np
from numpy.typing import NDArray

__all__ = ["balancing", "unreachable"]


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
