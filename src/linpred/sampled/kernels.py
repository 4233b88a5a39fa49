"""Prediction kernels: the predictors as one linear map of the sampled data.

Both predictor laws reduce to

    P_i(t_k) = H_i [x_k; u_{k-1}; u_{k-2}; ...; u_{k-L}]

where ``u_{k-l}`` is the input vector (user's channel order) computed ``l``
samples ago and held for one sample. Column ``n + (l - 1) m + j`` of ``H_i``
weighs ``u_{k-l, j}``. The kernels are built once, segment by segment of the
prediction horizon (DESIGN.md, recursive form), in ascending-delay order:

    P_c = T_c P_{c-1} + (weights of the channels j >= c still in the pipe)

with ``T_c`` the flow of the chain matrix over segment ``c``. Only the
segment flow and the weights differ between the two laws.
"""

import numpy as np
from scipy.linalg import expm

from ._sampling import flow


def column(lag, channel, n, m):
    """Column of the stacked data vector that holds ``u_{k-lag}[channel]``."""
    return n + (lag - 1) * m + channel


def chain(base, inputs, K, order):
    """``[M_0, ..., M_m]`` with ``M_0 = base``, ``M_c = M_{c-1} + inputs[:, i] K[i]`` in `order`."""
    matrices = [base]
    for i in order:
        matrices.append(matrices[-1] + np.outer(inputs[:, i], K[i]))
    return matrices


def _assemble(n, m, length, order, stops, segment):
    """Run the segment recursion; `segment(c, start, stop, channels, kernel)` updates `kernel` in place."""
    kernel = np.zeros((n, n + length * m))
    kernel[:, :n] = np.eye(n)
    kernels = np.zeros((m, n, n + length * m))
    start = 0
    for c, i in enumerate(order):
        stop = stops[i]
        if stop > start:
            segment(c, start, stop, order[c:], kernel)
        kernels[i] = kernel
        start = stop
    return kernels


def discrete_kernel(F, G, K, steps, order):
    """Exact sampled-data predictor ``xhat_{k + d_i}`` for integer delays `steps`.

    On the steps ``s`` in ``[d_{c-1}, d_c)`` the prediction flows with
    ``F_c = F + sum_{j<c} G_j k_j^T`` and picks up ``G_j u_{k+s-d_j, j}`` from
    every channel ``j >= c``, whose input is still in the pipe.

    Returns
    -------
    kernels : ndarray, shape (m, n, n + L m)
    chain : list of ndarray
        ``F_0, ..., F_m`` in ascending-delay order.
    """
    n, m = G.shape
    chain_matrices = chain(F, G, K, order)
    length = int(max(steps, default=0))

    def segment(c, start, stop, channels, kernel):
        Fc = chain_matrices[c]
        kernel[:] = np.linalg.matrix_power(Fc, stop - start) @ kernel
        powers = G[:, channels]  # Fc^q G_j, q = 0 for the last step of the segment
        for q in range(stop - start):
            lags = steps[channels] - stop + 1 + q
            kernel[:, column(lags, channels, n, m)] += powers
            powers = Fc @ powers

    return _assemble(n, m, length, order, steps, segment), chain_matrices


def continuous_kernel(A, B, K, tau, dt, order):
    """The paper's continuous predictor evaluated exactly on zero-order-held history.

    `tau` holds the delays in units of `dt` (not necessarily integers). The
    sample ``u_{k-l, j}`` is the actuator state ``u_j(y, t_k)`` for ``y`` in
    ``[tau_j - l, tau_j - l + 1)`` (units of `dt`); its weight on segment
    ``[start, stop]`` is ``integral e^{A_c (stop - y) dt} b_j dt dy`` over the
    part of that cell inside the segment, computed from block-matrix
    exponentials: full cells by one step ``e^{A_c dt}`` each, the at most two
    cut cells directly.

    Returns
    -------
    kernels : ndarray, shape (m, n, n + L m)
    chain : list of ndarray
        ``A_0, ..., A_m`` in ascending-delay order.
    """
    n, m = B.shape
    chain_matrices = chain(A, B, K, order)
    length = int(np.ceil(max(tau, default=0.0)))

    def segment(c, start, stop, channels, kernel):
        Ac = chain_matrices[c]
        kernel[:] = expm(Ac * (stop - start) * dt) @ kernel
        step, one_cell = flow(Ac, B[:, channels], dt)  # e^{A_c dt}, weights of a full cell at the top
        for position, j in enumerate(channels):
            first, last = int(np.floor(tau[j] - stop)) + 1, int(np.ceil(tau[j] - start))
            full_first = int(np.ceil(tau[j] + 1 - stop))
            full_last = int(np.floor(tau[j] - start))
            if full_last >= full_first:
                offset = expm(Ac * (stop - (tau[j] - full_first + 1)) * dt)
                weight = offset @ one_cell[:, position]
                for lag in range(full_first, full_last + 1):
                    kernel[:, column(lag, j, n, m)] += weight
                    weight = step @ weight
            for lag in sorted({first, last}):
                if full_first <= lag <= full_last:
                    continue
                lo, hi = max(start, tau[j] - lag), min(stop, tau[j] - lag + 1)
                if hi > lo:
                    _, cut = flow(Ac, B[:, [j]], (hi - lo) * dt)
                    kernel[:, column(lag, j, n, m)] += expm(Ac * (stop - hi) * dt) @ cut[:, 0]

    return _assemble(n, m, length, order, tau, segment), chain_matrices
