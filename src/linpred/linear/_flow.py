"""The exact zero-order-hold flow of a linear system over a time span."""

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

__all__ = ["flow"]


def flow(M: NDArray[Any], B: NDArray[Any], tau: float) -> tuple[NDArray[Any], NDArray[Any]]:
    """Exact flow of ``p' = M p + B v`` over a time `tau` with constant ``v``.

    Returns ``(e^{M tau}, integral_0^tau e^{M s} ds B)`` from one matrix
    exponential of the block matrix ``[[M, B], [0, 0]] tau``. Real or complex
    (the dtype of `M` and `B`).
    """
    n, k = B.shape
    block = np.zeros((n + k, n + k), np.result_type(M, B))  # complex for a complex-step derivative
    block[:n, :n] = M
    block[:n, n:] = B
    E = expm(block * tau)
    return E[:n, :n], E[:n, n:]
