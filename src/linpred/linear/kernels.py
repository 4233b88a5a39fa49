"""Prediction kernels: the predictors as one linear map of the sampled data.

Both predictor laws reduce to

    P_i(t_k) = H_i [x_k; u_{k-1}; u_{k-2}; ...; u_{k-L}]

where ``u_{k-l}`` is the input vector (user's channel order) computed ``l``
samples ago and held for one sample. Column ``n + (l - 1) m + j`` of ``H_i``
weighs ``u_{k-l, j}`` (:class:`~linpred.loop.history.Layout`). The kernels are built once, segment by segment of the
prediction horizon (the recursion of :ref:`theory-continuous-predictor`), in ascending-delay order:

    P_c = T_c P_{c-1} + (weights of the channels j >= c still in the pipe)

with ``T_c`` the flow of the chain matrix over segment ``c``. Only the
segment flow and the weights differ between the two laws.
"""

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray
from scipy.linalg import expm

from ..loop._sampling import SNAP
from ._flow import flow
from ..loop.history import Layout
from ..loop.schedule import Schedule

#: The arrays here are real, or complex for a complex gain (a complex-step derivative in `K`).
Array = NDArray[Any]
#: ``segment(c, start, stop, channels, kernel)``: one step of the recursion, updating `kernel` in place.
Segment = Callable[[int, Any, Any, NDArray[np.intp], Array], None]


def chain(base: Array, inputs: Array, K: Array, order: NDArray[np.intp]) -> list[Array]:
    """``[M_0, ..., M_m]`` with ``M_0 = base``, ``M_c = M_{c-1} + inputs[:, i] K[i]`` in `order`."""
    matrices = [base]
    for i in order:
        matrices.append(matrices[-1] + np.outer(inputs[:, i], K[i]))
    return matrices


def _assemble(n: int, m: int, length: int, order: NDArray[np.intp], stops: Array, segment: Segment,
              dtype: DTypeLike = float) -> Array:
    """Run the segment recursion; `segment(c, start, stop, channels, kernel)` updates `kernel` in place.

    `dtype` is complex for a complex gain (a complex-step derivative in `K`: every map here is analytic).
    """
    kernel = np.zeros((n, n + length * m), dtype)
    kernel[:, :n] = np.eye(n)
    kernels = np.zeros((m, n, n + length * m), dtype)
    start = 0
    for c, i in enumerate(order):
        stop = stops[i]
        if stop > start:
            segment(c, start, stop, order[c:], kernel)
        kernels[i] = kernel
        start = stop
    return kernels


def discrete_kernel(F: Array, G: Array, K: Array, steps: NDArray[np.int_],
                    order: NDArray[np.intp]) -> tuple[Array, list[Array]]:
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
    layout = Layout(n, m, length)

    def segment(c: int, start: int, stop: int, channels: NDArray[np.intp], kernel: Array) -> None:
        Fc = chain_matrices[c]
        kernel[:] = np.linalg.matrix_power(Fc, stop - start) @ kernel
        powers = G[:, channels]  # Fc^q G_j, q = 0 for the last step of the segment
        for q in range(stop - start):
            lags = steps[channels] - stop + 1 + q
            kernel[:, layout.column(lags, channels)] += powers
            powers = Fc @ powers

    return _assemble(n, m, length, order, steps, segment, np.result_type(F, G, K)), chain_matrices


def continuous_kernel(A: Array, B: Array, K: Array, schedule: Schedule,
                      order: NDArray[np.intp]) -> tuple[Array, list[Array]]:
    """The paper's continuous predictor evaluated exactly on zero-order-held history.

    `schedule` (a :class:`~linpred.loop.schedule.Schedule`) says where
    each held sample acts: ``u_{k-l, j}`` is the actuator state
    ``u_j(y, t_k)`` on its cell ``y in [tau_j - l, tau_j - l + 1)`` (units of
    `dt`). Its weight on segment ``[start, stop]`` is
    ``integral e^{A_c (stop - y) dt} b_j dt dy`` over the part of the cell
    inside the segment, from block-matrix exponentials: full cells by one
    step ``e^{A_c dt}`` each, the at most two cut cells directly.

    Returns
    -------
    kernels : ndarray, shape (m, n, n + L m)
    chain : list of ndarray
        ``A_0, ..., A_m`` in ascending-delay order.
    """
    n, m = B.shape
    chain_matrices = chain(A, B, K, order)
    layout = Layout(n, m, int(np.ceil(max(schedule.tau, default=0.0))))

    def segment(c: int, start: float, stop: float, channels: NDArray[np.intp], kernel: Array) -> None:
        _held_segment(chain_matrices[c], B, schedule, layout, channels, start, stop, kernel)

    return _assemble(n, m, layout.length, order, schedule.tau, segment, np.result_type(A, B, K)), chain_matrices


def _held_segment(Ac: Array, B: Array, schedule: Schedule, layout: Layout, channels: Sequence[int] | NDArray[np.intp],
                  start: float, stop: float, kernel: Array) -> None:
    """Carry `kernel` (the map from the data to ``p(start)``) to ``p(stop)`` under ``p' = A_c p + sum b_j u_j``.

    The held inputs of `channels` act on their cells inside ``[start, stop]``
    (units of ``dt``); the other channels contribute nothing there.
    """
    dt = schedule.dt
    kernel[:] = expm(Ac * (stop - start) * dt) @ kernel
    step, one_cell = flow(Ac, B[:, channels], dt)  # e^{A_c dt}, weights of a full cell at the top
    for position, j in enumerate(channels):
        weight = None
        for lag, lo, hi in zip(*schedule.cells(j, start, stop)):
            if abs(hi - lo - 1) <= SNAP:  # full cells are consecutive: carry the weight down one step
                weight = expm(Ac * (stop - hi) * dt) @ one_cell[:, position] if weight is None else step @ weight
                kernel[:, layout.column(lag, j)] += weight
            else:
                _, cut = flow(Ac, B[:, [j]], (hi - lo) * dt)
                kernel[:, layout.column(lag, j)] += expm(Ac * (stop - hi) * dt) @ cut[:, 0]


def held_flow(A: Array, B: Array, schedule: Schedule, stop: float, length: int) -> NDArray[np.float64]:
    """``x(t + stop dt)`` from ``x(t)`` and held inputs that are all known: the map ``(n, n + length m)``.

    The start ``t`` is where `schedule` measures from: ``u_{k-l, j}`` acts on
    ``y in [tau_j - l, tau_j - l + 1)``. Every channel must still read its
    history over ``[0, stop]`` (``stop <= min_j tau_j``): nothing in the
    horizon depends on a law.

    Parameters
    ----------
    A, B : numpy.ndarray
    schedule : Schedule
    stop : float
        Horizon in units of ``dt``.
    length : int
        Lags of the data vector (at least those the horizon reads).

    Returns
    -------
    numpy.ndarray, shape (n, n + length m)
    """
    n, m = B.shape
    layout = Layout(n, m, length)
    kernel = np.zeros((n, layout.width))
    kernel[:, :n] = np.eye(n)
    if stop > 0:
        _held_segment(A, B, schedule, layout, list(range(m)), 0.0, stop, kernel)
    return kernel


#: Natural logarithm of the largest double: an exponential beyond it overflows.
LOG_MAX = float(np.log(np.finfo(float).max))
#: Rounding bound (relative to the data) above which the construction warns with ConditioningWarning.
CONDITIONING_TOLERANCE = 1e-6


def horizon_sizes(A: Array, B: Array, K: Array, delays: NDArray[np.float64],
                  order: NDArray[np.intp]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """What the chain's exponentials do over each channel's horizon ``[0, D_i]`` (user's order), segment by segment.

    Returns
    -------
    total : numpy.ndarray, shape (m,)
        ``sum_c max Re eig(A_c) (D_c - D_{c-1})``: the rate estimate of ``log ||Phi(D_i, 0)||``.
    largest : numpy.ndarray, shape (m,)
        The largest single-segment exponent: above :data:`LOG_MAX` that
        segment's exponential overflows whatever the rest of the chain does.
    size : numpy.ndarray, shape (m,)
        ``s_i = sum_c ||A_c||_1 (D_c - D_{c-1})``, the exponents' size (see :func:`rounding_bound`).
    """
    chain_matrices = chain(A, B, K, order)
    total, largest, size = (np.zeros(B.shape[1]) for _ in range(3))
    running, worst, norm, start = 0.0, -np.inf, 0.0, 0.0
    for c, i in enumerate(order):
        span = delays[i] - start
        if span > 0:
            exponent = np.linalg.eigvals(chain_matrices[c]).real.max() * span
            running, worst = running + exponent, max(worst, exponent)
            with np.errstate(over="ignore"):  # an infinite size makes an infinite bound, which reads so
                norm += np.linalg.norm(chain_matrices[c], 1) * span
        total[i], largest[i], size[i], start = running, worst, norm, delays[i]
    return total, largest, size


def rounding_bound(kernels: Array, sizes: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``beta_i = eps (w + s_i) ||H_i||_inf``: rounding error of ``P_i = H_i z`` relative to ``||z||_inf``.

    ``w`` is the length of the data vector ``z = [x_k; u_{k-1}; ...]``.
    With the unit roundoff ``u = eps / 2``, the dot products contribute at
    most ``gamma_w |H| |z| ~ w u |H| |z|`` (Higham, *Accuracy and Stability
    of Numerical Algorithms*, 2nd ed., eq. (3.11)); the kernel's own error is
    at most ``(L + s_i) u |H|``: each of the up to ``L`` carried cell weights
    adds one rounding, and a relative rounding of the exponent
    ``A_c (D_c - D_{c-1})`` changes its exponential by that much times the
    exponent's size, summed into ``s_i`` (:func:`horizon_sizes`). Both are
    below ``eps (w + s_i) / 2 ||H_i||_inf ||z||_inf``, so the bound has a
    factor 2 to spare. First order in ``eps``; the kernel part is exact to
    first order for a scalar or normal ``A_c`` (a strongly non-normal chain
    can exceed it), and checked in the tests against extended precision.
    """
    width = kernels.shape[2]
    with np.errstate(over="ignore"):  # a bound beyond the float range is infinite, and reads so
        norms = np.abs(kernels).sum(axis=2).max(axis=1)
        return np.finfo(float).eps * (width + sizes) * norms, norms
