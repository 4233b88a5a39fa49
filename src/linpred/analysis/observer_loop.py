"""The sampled loop of an observer-based controller as one finite linear system, exact under any mismatch.

:class:`~linpred.ObserverPredictorFeedback` is linear in the measurements
and the held inputs, and a linear plant's sensor is an exact linear map of
its state and inputs (:mod:`linpred.linear.sensor`), so the loop is still
``z_{k+1} = M z_k + E d_k``, now on

    z_k = [x_k; xi_k; u_{k-1}[0], ..., u_{k-N_0}[0]; ...; s_0(k-1), ..., s_0(k-d_0-1); ...]

(the plant's state, the observer's estimate, per input channel its held
inputs newest first, per output the sensor's values in flight: ``s_j(k - l)
= c_j^T x(t_{k-l} + (1 - r_j) dt)``, delivered as ``y_j(t_k) = s_j(k - d_j -
1)``). Channel ``i`` keeps as many inputs as the plant, its sensor or the
controller reads, and at least the cells of its delay window. The plant may
differ from the controller's model in ``A``, ``B``, ``C``, the input delays
and the sensor delays.

The nonzero spectrum is that of the characteristic matrix ``T(z) = z E_xi +
sum_l T_l z^{-l}`` on ``[x; xi; u_k; s(k)]`` (``E_xi`` the identity on ``x``
and ``xi``): ``det(z I - M) = z^S det T(z)``, ``S`` the number of register
entries. Matched, it is ``eig(F + G K)`` together with ``eig(F - L C_eff)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..linear.plant import SampledPlant
from ..linear.sensor import SensorMatrices
from ..loop.schedule import Schedule

if TYPE_CHECKING:
    from ..linear.observer import ObserverPredictorFeedback
    from ..linear.system import DelaySystem

__all__ = ["ObserverLoop"]


def _reach(columns: NDArray[np.float64], m: int) -> NDArray[np.int_]:
    """Deepest lag (>= 1) each channel's columns of a lag-major block ``[u_{k-1}; u_{k-2}; ...]`` read, shape (m,)."""
    used = np.flatnonzero(np.any(columns != 0, axis=0))
    deepest = np.zeros(m, dtype=int)
    for column in used:
        lag, channel = divmod(int(column), m)
        deepest[channel] = max(deepest[channel], lag + 1)
    return deepest


class ObserverLoop:
    """The loop ``z_{k+1} = M z_k + E d_k``, ``[x_k; u_k] = C z_k`` of an observer-based controller on a plant.

    Build it with :func:`~linpred.lifted_loop`, which checks the arguments.

    Parameters
    ----------
    plant : DelaySystem
        The plant, with the controller's dimensions (``n``, ``m``, ``p``).
    controller : ObserverPredictorFeedback
        The controller.

    Attributes
    ----------
    M : numpy.ndarray, shape (N, N)
        Lifted loop matrix (built on first use).
    E : numpy.ndarray, shape (N, m)
        Load disturbance input (on ``x`` and on the sensor's newest values).
    C : numpy.ndarray, shape (n + m, N)
        Outputs ``x_k`` then ``u_k``.
    lags, offsets : numpy.ndarray of int, shape (m + p,)
        The registers: per input channel its held inputs, then per output
        its values in flight; entry ``l - 1`` of register ``r`` sits at
        ``offsets[r] + l - 1``.
    window : numpy.ndarray, shape (N,)
        Weights of ``Gamma_2``: 1 on ``x`` and on the estimate, ``dt`` on
        each held input the loop keeps (as :class:`~linpred.LiftedLoop`: the
        fraction inside the plant's window on its oldest cell when the loop
        keeps no more than that window), ``dt`` on each stored measurement.
    memory : numpy.ndarray, shape (m,)
        Per channel, the age of the oldest input the loop keeps, in seconds
        (the plant's delay when that is all it keeps).
    dynamic : int
        ``2 n``: the coordinates ``[x; xi]`` on which ``T`` has its ``z`` term.
    order, n, m, p : int
    dt : float

    Examples
    --------
    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[1.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
    >>> ctrl = linpred.ObserverPredictorFeedback(plant, [[-2.0]], dt=0.1, observer_poles=[-5.0])
    >>> loop = linpred.lifted_loop(plant, ctrl)
    >>> loop.order, loop.lags                    # x, xi; 3 held inputs (D + Dy = 0.3); 2 values in flight
    (7, array([3, 2]))
    >>> F, G = np.exp(0.1), np.expm1(0.1)
    >>> sorted(np.abs(np.linalg.eigvals(loop.M)).round(6))[-2:] == sorted([round(F - 2 * G, 6), round(np.exp(-0.5), 6)])
    True
    """

    n: int
    m: int
    p: int
    dt: float
    order: int
    dynamic: int
    lags: NDArray[np.int_]
    offsets: NDArray[np.int_]
    memory: NDArray[np.float64]
    window: NDArray[np.float64]
    C: NDArray[np.float64]

    def __init__(self, plant: DelaySystem, controller: ObserverPredictorFeedback) -> None:
        n, m, p, dt = plant.n, plant.m, plant.p, float(controller.dt)
        sampled = SampledPlant(plant, dt)
        sensor = SensorMatrices(sampled)
        schedule = Schedule(plant.delays, dt)
        windows = [schedule.cells(j, 0.0, schedule.tau[j]) for j in range(m)]
        reads = [controller.control_kernel[:, n:], controller.observer_kernel[:, n:]]
        deepest = np.max([_reach(block, m) for block in reads], axis=0)
        plant_reach = _reach(sampled.lag_matrices[1:].transpose(1, 0, 2).reshape(n, -1), m)
        sensor_reach = _reach(sensor.Su[:, m:], m)
        cells = np.array([lags.size for lags, _, _ in windows], dtype=int)
        lags = np.concatenate([np.maximum.reduce([cells, deepest, plant_reach, sensor_reach]),
                               sensor.whole + 1]).astype(int)
        offsets = 2 * n + np.concatenate([[0], np.cumsum(lags)[:-1]]).astype(int)
        size = 2 * n + int(lags.sum())
        self.n, self.m, self.p, self.dt, self.order, self.dynamic = n, m, p, dt, size, 2 * n
        self.lags, self.offsets = lags, offsets
        self.memory = np.array(plant.delays, dtype=float)

        def place(row_block: NDArray[np.float64], weights: NDArray[np.float64], layout_m: int, first_lag: int) -> None:
            """Add the lag-major `weights` (rows, lags m) into `row_block`'s register columns from lag `first_lag`."""
            for column in np.flatnonzero(np.any(weights != 0, axis=0)):
                lag, j = divmod(int(column), layout_m)
                lag += first_lag
                if lag == 0:
                    continue
                row_block[:, offsets[j] + lag - 1] += weights[:, column]

        # u_k = c z: the controller's law on [xi_k; u_{k-1}; ...]
        c = np.zeros((m, size))
        c[:, n:2 * n] = controller.control_kernel[:, :n]
        place(c, controller.control_kernel[:, n:], m, 1)
        # x_{k+1} = F x_k + sum_{l >= 1} Lambda_l u_{k-l} + Lambda_0 u_k + G d_k
        plant_rows = np.zeros((n, size))
        plant_rows[:, :n] = sampled.F
        place(plant_rows, sampled.input_matrix[:, m:], m, 1)
        # xi_{k+1} = Phi [xi_k; u_{k-1}; ...] + Lambda0_o u_k + L y_k, y_j(t_k) = s_j(k - d_j - 1)
        observer_rows = np.zeros((n, size))
        observer_rows[:, n:2 * n] = controller.observer_kernel[:, :n]
        place(observer_rows, controller.observer_kernel[:, n:], m, 1)
        for j in range(p):
            observer_rows[:, offsets[m + j] + sensor.whole[j]] += controller.observer_gain[:, j]
        # s(k) = Sx x_k + Su [u_k; u_{k-1}; ...] + Sd d_k
        sensor_rows = np.zeros((p, size))
        sensor_rows[:, :n] = sensor.Sx
        place(sensor_rows, sensor.Su[:, m:], m, 1)
        self._rows: dict[str, NDArray[np.float64]] = {"x": plant_rows, "xi": observer_rows, "u": c, "s": sensor_rows}
        self._now: dict[str, NDArray[np.float64]] = {"x": sampled.lag_matrices[0], "xi": controller.observer_input,
                                                     "s": sensor.Su[:, :m]}
        self.C = np.vstack([np.eye(n, size), c])
        self._E = np.zeros((size, m))
        self._E[:n] = sampled.G
        self._E[offsets[m:]] = sensor.Sd
        self._sensor = sensor
        window = np.zeros(size)
        window[:2 * n] = 1.0
        for j in range(m):
            held, lo, hi = windows[j]
            if lags[j] > cells[j]:  # the loop holds inputs older than the plant's window (D + Dy): all of them count
                self.memory[j] = lags[j] * dt
                window[offsets[j]:offsets[j] + lags[j]] = dt
            else:
                window[offsets[j] + held - 1] = (hi - lo) * dt
        for j in range(p):
            window[offsets[m + j]:offsets[m + j] + lags[m + j]] = dt
        self.window = window
        self._M: NDArray[np.float64] | None = None

    @property
    def M(self) -> NDArray[np.float64]:
        """The lifted loop matrix, shape (N, N) (dense; built on first use, then kept)."""
        if self._M is None:
            n, m, rows, now = self.n, self.m, self._rows, self._now
            M = np.zeros((self.order, self.order))
            M[:n] = rows["x"] + now["x"] @ rows["u"]
            M[n:2 * n] = rows["xi"] + now["xi"] @ rows["u"]
            heads = self.offsets
            M[heads[:m]] = rows["u"]
            M[heads[m:]] = rows["s"] + now["s"] @ rows["u"]
            for offset, lag in zip(self.offsets, self.lags):
                shift = np.arange(offset + 1, offset + lag)
                M[shift, shift - 1] = 1.0  # the registers shift by one sample
            self._M = M
        return self._M

    @property
    def rows(self) -> NDArray[np.float64]:
        """``[P; Gamma]``, shape (2 n + m + p, N): the dynamic rows without the current values, then the current values.

        ``[x_{k+1}; xi_{k+1}] = P z_k + (weights of u_k)`` and ``[u_k; s(k)] =
        Gamma z_k`` (``s(k)`` without its ``u_k`` term): the rows whose left
        null vectors of ``T`` give the left eigenvectors of ``M``.
        """
        rows = self._rows
        return np.vstack([rows["x"], rows["xi"], rows["u"], rows["s"]])

    @property
    def E(self) -> NDArray[np.float64]:
        """Disturbance input, shape (N, m): ``G`` on ``x``, the sensor's weight of the load on its newest values."""
        return self._E.copy()

    def characteristic_coefficients(self) -> NDArray[np.float64]:
        """``T(z) = z E_xi + sum_l T_l z^{-l}`` on ``[x; xi; u_k; s(k)]``: the spectrum without the registers.

        An eigenvector of ``M`` holds ``u_{k-l}[j] = z^{-l} u[j]`` and ``s_j(k
        - l) = z^{-l} s[j]``, so the nonzero eigenvalues of ``M`` are the
        ``z`` with ``det T(z) = 0`` and ``det(z I - M) = z^S det T(z)``.

        Returns
        -------
        numpy.ndarray, shape (max(lags) + 1, 2 n + m + p, 2 n + m + p)
        """
        n, m, p = self.n, self.m, self.p
        size = 2 * n + m + p
        T = np.zeros((int(self.lags.max(initial=0)) + 1, size, size))
        blocks = {"x": slice(0, n), "xi": slice(n, 2 * n), "u": slice(2 * n, 2 * n + m), "s": slice(2 * n + m, size)}
        for name, rows in self._rows.items():
            out = blocks[name]
            T[0, out, :2 * n] = -rows[:, :2 * n]
            if name in self._now:
                T[0, out, blocks["u"]] = -self._now[name]
            for r, (offset, lag) in enumerate(zip(self.offsets, self.lags)):
                column = 2 * n + r  # u[j] for r < m, s[j - m] after
                T[1:lag + 1, out, column] = -rows[:, offset:offset + lag].T
        T[0, blocks["u"], blocks["u"]] += np.eye(m)
        T[0, blocks["s"], blocks["s"]] += np.eye(p)
        return T

    def state(self, x0: ArrayLike, u_history: ArrayLike | None = None, estimate: ArrayLike | None = None,
              x_history: Callable[[float], ArrayLike] | None = None) -> NDArray[np.float64]:
        """The lifted state ``z_0`` for the initial data of :func:`~linpred.simulate`.

        Parameters
        ----------
        x0 : array_like, shape (n,)
        u_history : array_like, shape (m, L), optional
            Held inputs in lag order (default zeros).
        estimate : array_like, shape (n,), optional
            The controller's initial estimate (default zeros).
        x_history : callable, optional
            ``theta -> x(theta)`` before ``t = 0`` (default: held at `x0`).

        Returns
        -------
        numpy.ndarray, shape (N,)
        """
        n, m = self.n, self.m
        x = np.asarray(x0, dtype=float)
        z = np.zeros(self.order)
        z[:n] = x
        if estimate is not None:
            z[n:2 * n] = estimate
        if u_history is not None:
            held = np.asarray(u_history, dtype=float)
            for j in range(m):
                keep = min(self.lags[j], held.shape[1])
                z[self.offsets[j]:self.offsets[j] + keep] = held[j, :keep]
        sensor = self._sensor
        for j in range(self.p):
            for lag in range(1, self.lags[m + j] + 1):
                theta = (sensor.fraction[j] - lag) * self.dt
                value = x if theta >= 0 or x_history is None else np.asarray(x_history(theta), dtype=float)
                z[self.offsets[m + j] + lag - 1] = sensor.C[j] @ value
        return z

    def split(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(x0, u_history)`` of a lifted state (the estimate is ``z[n:2 n]``, the stored measurements follow).

        Parameters
        ----------
        z : numpy.ndarray, shape (order,)

        Returns
        -------
        x0 : numpy.ndarray, shape (n,)
        u_history : numpy.ndarray, shape (m, max(lags[:m]))
        """
        history = np.zeros((self.m, int(self.lags[:self.m].max(initial=0))))
        for j in range(self.m):
            history[j, :self.lags[j]] = z[self.offsets[j]:self.offsets[j] + self.lags[j]]
        return z[:self.n].copy(), history
