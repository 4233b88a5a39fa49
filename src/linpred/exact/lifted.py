"""The sampled loop of any linear controller on a linear plant as one finite linear system, exact under mismatch.

A controller in its :class:`~linpred.loop.form.LinearForm` drives a plant
integrated exactly over each step (split where a delayed input switches),
measured, for output feedback, through sensors that are exact linear maps of
the state and the held inputs (:mod:`linpred.linear.sensor`). Both are
linear, so the loop is ``z_{k+1} = M z_k + E d_k + R r_k`` on

    z_k = [x_k; xi_k; u_{k-1}[0], ..., u_{k-N_0}[0]; ...; s_0(k-1), ..., s_0(k-d_0-1); ...]

the plant's state, the controller's state, per input channel (user's order)
its held inputs newest first, then per output the sensor's values in flight
(``s_j(k - l) = c_j^T x(t_{k-l} + (1 - r_j) dt)``, delivered as ``y_j(t_k)
= s_j(k - d_j - 1)``; none when the controller measures the state). Channel
``i`` keeps as many inputs as the plant, its sensor or the controller reads,
and at least the cells of its delay window. The plant may differ from the
controller's model in ``A``, ``B``, ``C``, the input delays and the sensor
delays (fractional in samples included).

The nonzero spectrum is that of the characteristic matrix ``T(z) = z E_d +
sum_l T_l z^{-l}`` on ``[x; xi; u_k; s(k)]`` (``E_d`` the identity on ``x``
and ``xi``, the loop's ``dynamic`` coordinates): ``det(z I - M) = z^S det
T(z)``, ``S`` the number of register entries (:ref:`theory-lifted-loop`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..loop.form import LinearForm, linear_form_of

__all__ = ["LiftedLoop", "MAX_ORDER", "PlantStep", "check_order", "lagged_reach"]

#: Largest lifted order: ``M`` is dense (200 MB here) and its spectrum costs ``O(N^3)`` (about a minute).
MAX_ORDER = 5000


class _Sensor(Protocol):
    """What the loop reads of a sampled plant's sensor (:class:`~linpred.linear.sensor.SensorMatrices`)."""

    whole: NDArray[np.int_]
    fraction: NDArray[np.float64]
    C: NDArray[np.float64]
    Sx: NDArray[np.float64]
    Su: NDArray[np.float64]
    Sd: NDArray[np.float64]


def check_order(order: int, dt: float, n: int, held: int, delays: ArrayLike) -> None:
    """Refuse a lifted loop of more than :data:`MAX_ORDER` states, naming what makes it that large.

    Parameters
    ----------
    order : int
        The loop's order.
    dt : float
        Sample period.
    n : int
        States besides the registers (the plant's and the controller's).
    held : int
        Register entries (held inputs and values in flight).
    delays : array_like
        The plant's input delays.
    """
    if order > MAX_ORDER:
        shown = ", ".join(f"{float(delay):g}" for delay in np.ravel(delays))
        raise ValueError(f"The lifted loop at `dt` = {float(dt):g} would have order {order} ({n} plant and "
                         f"controller states plus {held} held inputs and values in flight for the delays [{shown}] "
                         f"and the controller's history), more than {MAX_ORDER}: its dense matrix would not fit in "
                         "memory or take minutes to analyse. Use a controller with a larger `dt` (the order is about "
                         "n + sum_i D_i / dt).")


def lagged_reach(weights: NDArray[np.float64]) -> NDArray[np.int_]:
    """Deepest lag ``l >= 1`` each channel of `weights` (L + 1, rows, m) reads (0: none), shape (m,)."""
    used = np.any(weights[1:] != 0, axis=1)  # (L, m)
    if used.shape[0] == 0:
        return np.zeros(weights.shape[2], dtype=int)
    return np.where(used.any(axis=0), used.shape[0] - np.argmax(used[::-1], axis=0), 0).astype(int)


@dataclass(frozen=True)
class PlantStep:
    """One sample of a sampled plant: ``x_{k+1} = F x_k + sum_l lag_matrices[l] u_{k-l} + G d_k``.

    What :class:`LiftedLoop` reads of the plant (a
    :class:`~linpred.linear.plant.SampledPlant` has these members); given
    explicitly, it is one sample of a plant with delay schedules
    (:class:`~linpred.exact.period.PeriodicLoop`).

    Attributes
    ----------
    F : numpy.ndarray, shape (n, n)
    G : numpy.ndarray, shape (n, m)
        Weight of the load held over the step.
    lag_matrices : numpy.ndarray, shape (L + 1, n, m)
        Weights of the held inputs, lag 0 the input computed at ``t_k``.
    delays : numpy.ndarray, shape (m,)
        The channels' delays (for a schedule: its bound), named in messages.
    """

    F: NDArray[np.float64]
    G: NDArray[np.float64]
    lag_matrices: NDArray[np.float64]
    delays: NDArray[np.float64]


class LiftedLoop:
    """The loop ``z_{k+1} = M z_k + E d_k + R r_k + V v_k``, ``[x_k; u_k] = C z_k``, of a linear controller on a plant.

    Build it with :func:`~linpred.lifted_loop`, which checks the arguments.
    The state feedback laws are the case ``q = 0`` measuring the state:
    then ``z_k = [x_k; held inputs]``.

    Parameters
    ----------
    plant : DelaySystem
        The plant, with the controller's dimensions.
    controller : LinearForm or linear sampled controller
        The controller's form, or an object with ``linear_form()``.
    step : PlantStep, optional
        The plant's step to use instead of ``plant.sampled(dt)``'s: one
        sample of a plant with delay schedules (state feedback only; every
        held input then weighs ``dt`` in `window`).
    sampled : SampledPlant, optional
        ``plant.sampled(dt)`` computed before (a caller that meets the same
        plant again keeps it); ignored with `step`.
    least : array_like of int, shape (m,), optional
        Held inputs to keep per channel at least (one register layout for
        the samples of a period).

    Attributes
    ----------
    M : numpy.ndarray, shape (N, N)
        Lifted loop matrix (built on first use).
    E : numpy.ndarray, shape (N, m)
        Load disturbance input (on ``x`` and on the sensor's newest values).
    R : numpy.ndarray, shape (N, p_r)
        Reference input.
    V : numpy.ndarray, shape (N, p_w)
        Measurement noise input (on what the controller measures; its
        direct term on ``u_k`` is the form's ``D_w``).
    C : numpy.ndarray, shape (n + m, N)
        Outputs ``x_k`` then ``u_k`` (the controller's row is ``C[n:]``).
    lags, offsets : numpy.ndarray of int, shape (m + p,)
        The registers: per input channel its held inputs, then per output
        its values in flight (``p = 0`` for a state-feedback law); entry
        ``l - 1`` of register ``r`` sits at ``offsets[r] + l - 1``.
    window : numpy.ndarray, shape (N,)
        Weights of ``Gamma_2 = |x|^2 + sum_i int_{t - memory_i}^t U_i^2``
        (and the controller's state and stored measurements): 1 on ``x``
        and ``xi``; on the held inputs ``dt``, or ``r_i dt`` on the one cell
        the plant's window holds a fraction ``r_i`` of when the loop keeps
        no more than that window; ``dt`` on each stored measurement.
    memory : numpy.ndarray, shape (m,)
        Per channel, the age of the oldest input the loop keeps, in
        seconds: the plant's delay when that is all it keeps.
    dynamic : int
        ``n + q``: the coordinates ``[x; xi]`` on which ``T`` has its ``z`` term.
    form : LinearForm
        The controller.
    order, n, m, p, q : int
    dt : float

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.25])
    >>> loop = linpred.lifted_loop(sys, linpred.PredictorFeedback(sys, [[-1.0]], 0.1, method="continuous"))
    >>> loop.lags, loop.window  # 2.5 cells: two full, half of a third
    (array([3]), array([1.  , 0.1 , 0.1 , 0.05]))
    """

    def __init__(self, plant: Any, controller: Any, *, step: PlantStep | None = None,
                 least: ArrayLike | None = None, sampled: Any = None) -> None:
        form = controller if isinstance(controller, LinearForm) else linear_form_of(controller)
        n, m, q, dt = plant.n, plant.m, form.q, form.dt
        outputs = form.measures == "output"
        p = plant.p if outputs else 0
        windows = None
        if step is None:
            plant.delays  # noqa: B018  (a plant with delay schedules refuses here: it is given `step` by sample)
            sampled = plant.sampled(dt) if sampled is None else sampled
            schedule = sampled.schedule
            windows = [schedule.cells(j, 0.0, schedule.tau[j]) for j in range(m)]
            step = PlantStep(sampled.F, sampled.G, sampled.lag_matrices, plant.delays)
        elif outputs:
            raise TypeError("An output-feedback controller has no exact loop sample by sample (a plant with delay "
                            "schedules, a period map): its sensor model is for constant input delays. Analyse a "
                            "state-feedback controller (linpred.PredictorFeedback, linpred.NominalFeedback), or "
                            "simulate the loop.")
        cells = np.zeros(m, dtype=int) if windows is None else np.array([held.size for held, _, _ in windows],
                                                                          dtype=int)
        plant_lags = step.lag_matrices
        reads = [plant_lags, form.H, form.G]
        sensor: _Sensor | None = None
        if outputs:
            sensor = sampled.sensor_matrices()
            sensor_lags = sensor.Su.reshape(p, -1, m).transpose(1, 0, 2)  # (lags + 1, p, m)
            reads.append(sensor_lags)
        deepest = np.max([lagged_reach(weights) for weights in reads], axis=0)
        if least is not None:
            deepest = np.maximum(deepest, np.asarray(least, dtype=int))
        lags = np.concatenate([np.maximum(cells, deepest), [] if sensor is None else sensor.whole + 1]).astype(int)
        dynamic = n + q
        offsets = dynamic + np.concatenate([[0], np.cumsum(lags)[:-1]]).astype(int)
        size = dynamic + int(lags.sum())
        check_order(size, dt, dynamic, int(lags.sum()), step.delays)
        self.n, self.m, self.p, self.q, self.dt, self.order, self.dynamic = n, m, p, q, dt, size, dynamic
        self.lags, self.offsets, self.form = lags, offsets, form

        def rows(own: NDArray[np.float64] | None, columns: slice, weights: NDArray[np.float64]) -> NDArray[np.float64]:
            """A block of rows: `own` on `columns`, the lagged `weights` (L + 1, rows, m) on the held inputs."""
            block = np.zeros((weights.shape[1], size))
            if own is not None:
                block[:, columns] = own
            for j in range(m):
                reach = min(weights.shape[0] - 1, lags[j])
                block[:, offsets[j]:offsets[j] + reach] += weights[1:reach + 1, :, j].T
            return block

        # w_k: the state, or y_j(t_k) = s_j(k - d_j - 1)
        measured = (np.arange(n) if sensor is None else offsets[m:] + sensor.whole).astype(int)
        c = rows(form.C_xi, slice(n, dynamic), form.H)  # u_k = C_xi xi_k + D_w w_k + sum_l H_l u_{k-l}
        c[:, measured] += form.D_w
        xi = rows(form.A_xi, slice(n, dynamic), form.G)  # xi_{k+1} = A_xi xi_k + B_w w_k + sum_l G_l u_{k-l}
        xi[:, measured] += form.B_w
        blocks = {"x": rows(step.F, slice(0, n), plant_lags), "xi": xi, "u": c}
        now = {"x": plant_lags[0], "xi": form.G[0]}  # the weights of the input u_k computed this sample
        E = np.zeros((size, m))
        E[:n] = step.G
        if sensor is not None:  # s(k) = Sx x_k + Su [u_k; u_{k-1}; ...] + Sd d_k
            blocks["s"] = rows(sensor.Sx, slice(0, n), sensor_lags)
            now["s"] = sensor_lags[0]
            E[offsets[m:]] = sensor.Sd
        self._rows, self._now, self._E, self._sensor = blocks, now, E, sensor
        self.C = np.vstack([np.eye(n, size), c])
        self._reference = {"x": now["x"] @ form.D_r, "xi": form.B_r + form.G[0] @ form.D_r, "u": form.D_r}
        # Measurement noise v_k enters where w_k does: w_k + v_k in u_k (D_w) and in xi_{k+1} (B_w).
        self._noise = {"x": now["x"] @ form.D_w, "xi": form.B_w + form.G[0] @ form.D_w, "u": form.D_w}
        if sensor is not None:
            self._reference["s"] = now["s"] @ form.D_r
            self._noise["s"] = now["s"] @ form.D_w
        memory = np.array(step.delays, dtype=float)
        window = np.zeros(size)
        window[:dynamic] = 1.0
        for j in range(m):
            if lags[j] > cells[j]:  # the loop holds inputs older than the plant's window: all of them count
                memory[j] = lags[j] * dt
                window[offsets[j]:offsets[j] + lags[j]] = dt
            elif windows is not None:
                held, lo, hi = windows[j]
                window[offsets[j] + held - 1] = (hi - lo) * dt
        for r in range(m, m + p):
            window[offsets[r]:offsets[r] + lags[r]] = dt
        self.window, self.memory = window, memory
        self._M: NDArray[np.float64] | None = None

    def _stacked(self, values: dict[str, NDArray[np.float64]], columns: int) -> NDArray[np.float64]:
        """``z_{k+1}``'s rows from the values of ``x, xi`` and the registers' heads (``u_k``, ``s(k)``)."""
        n, m, dynamic = self.n, self.m, self.dynamic
        out = np.zeros((self.order, columns))
        out[:n], out[n:dynamic] = values["x"], values["xi"]
        heads = self.offsets
        live = self.lags[:m] > 0  # a channel that keeps no input has no head
        out[heads[:m][live]] = values["u"][live]
        if "s" in values:
            out[heads[m:]] = values["s"]
        return out

    @property
    def M(self) -> NDArray[np.float64]:
        """The lifted loop matrix, shape (N, N) (dense; built on first use, then kept)."""
        if self._M is None:
            rows, now, c = self._rows, self._now, self._rows["u"]
            M = self._stacked({name: rows[name] + now[name] @ c if name in now else rows[name] for name in rows},
                              self.order)
            for offset, lag in zip(self.offsets, self.lags):
                shift = np.arange(offset + 1, offset + lag)
                M[shift, shift - 1] = 1.0  # the registers shift by one sample
            self._M = M
        return self._M

    @property
    def E(self) -> NDArray[np.float64]:
        """Disturbance input, shape (N, m): ``G`` on ``x``, the sensor's weight of the load on its newest values."""
        return self._E.copy()

    @property
    def R(self) -> NDArray[np.float64]:
        """Reference input, shape (N, p_r): ``D_r`` through the input computed this sample, and ``B_r``."""
        return self._stacked(self._reference, self.form.p_r)

    @property
    def V(self) -> NDArray[np.float64]:
        """Measurement noise input, shape (N, p_w): ``v_k`` added to what the controller measures, ``w_k + v_k``.

        ``z_{k+1} = M z_k + V v_k`` and ``u_k = C[n:] z_k + D_w v_k``: the
        noise enters where ``w_k`` enters the controller, through ``D_w`` (and
        the input it computes) and ``B_w``.
        """
        return self._stacked(self._noise, self.form.p_w)

    @property
    def rows(self) -> NDArray[np.float64]:
        """``[P; Gamma]``, shape (n + q + m + p, N): the dynamic rows without the current input, the current values.

        ``[x_{k+1}; xi_{k+1}] = P z_k + (weights of u_k)`` and ``[u_k; s(k)] =
        Gamma z_k`` (``s(k)`` without its ``u_k`` term): the rows whose left
        null vectors of ``T`` give the left eigenvectors of ``M``.
        """
        return np.vstack(list(self._rows.values()))

    def characteristic_coefficients(self) -> NDArray[np.float64]:
        """``T(z) = z E_d + sum_l T_l z^{-l}`` on ``[x; xi; u_k; s(k)]``: the spectrum without the registers.

        An eigenvector of ``M`` holds ``u_{k-l}[j] = z^{-l} u[j]`` and ``s_j(k
        - l) = z^{-l} s[j]``, so the nonzero eigenvalues of ``M`` are the
        ``z`` with ``det T(z) = 0`` and ``det(z I - M) = z^S det T(z)``,
        ``S = sum(lags)``.

        Returns
        -------
        numpy.ndarray, shape (max(lags) + 1, n + q + m + p, n + q + m + p)
            ``T_0, T_1, ...``; ``E_d`` is the identity on the first ``dynamic`` coordinates.
        """
        dynamic, m = self.dynamic, self.m
        size = dynamic + m + self.p
        T = np.zeros((int(self.lags.max(initial=0)) + 1, size, size))
        current = slice(dynamic, dynamic + m)
        start = 0
        for name, rows in self._rows.items():
            out = slice(start, start + rows.shape[0])
            start += rows.shape[0]
            T[0, out, :dynamic] = -rows[:, :dynamic]
            if name in self._now:
                T[0, out, current] = -self._now[name]
            for r, (offset, lag) in enumerate(zip(self.offsets, self.lags)):
                T[1:lag + 1, out, dynamic + r] = -rows[:, offset:offset + lag].T  # u[j] for r < m, s[r - m] after
        T[0, dynamic:, dynamic:] += np.eye(size - dynamic)
        return T

    def state(self, x0: ArrayLike, u_history: ArrayLike | None = None, estimate: ArrayLike | None = None,
              x_history: Callable[[float], ArrayLike] | None = None) -> NDArray[np.float64]:
        """The lifted state ``z_0`` for the initial data of :func:`~linpred.simulate`.

        Parameters
        ----------
        x0 : array_like, shape (n,)
        u_history : array_like, shape (m, L), optional
            Held inputs in lag order, ``u_history[:, l - 1] = u_{-l}``; lags
            beyond ``lags[i]`` are not read by the loop. Default: zeros.
        estimate : array_like, shape (q,), optional
            The controller's initial state ``xi_0`` (an observer's estimate; default zeros).
        x_history : callable, optional
            ``theta -> x(theta)`` before ``t = 0``, which the sensors still
            measure (default: held at `x0`).

        Returns
        -------
        numpy.ndarray, shape (N,)
        """
        n, m = self.n, self.m
        x = np.asarray(x0, dtype=float)
        z = np.zeros(self.order)
        z[:n] = x
        if estimate is not None:
            z[n:self.dynamic] = estimate
        if u_history is not None:
            held = np.asarray(u_history, dtype=float)
            for j in range(m):
                keep = min(self.lags[j], held.shape[1])
                z[self.offsets[j]:self.offsets[j] + keep] = held[j, :keep]
        sensor = self._sensor
        if sensor is not None:
            for j in range(self.p):
                for lag in range(1, self.lags[m + j] + 1):
                    theta = (sensor.fraction[j] - lag) * self.dt
                    value = x if theta >= 0 or x_history is None else np.asarray(x_history(theta), dtype=float)
                    z[self.offsets[m + j] + lag - 1] = sensor.C[j] @ value
        return z

    def split(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The initial data ``(x0, u_history)`` a lifted state stands for (``xi`` is ``z[n:dynamic]``).

        Parameters
        ----------
        z : numpy.ndarray, shape (order,)
            A lifted state.

        Returns
        -------
        x0 : numpy.ndarray, shape (n,)
        u_history : numpy.ndarray, shape (m, max(lags[:m]))
            Held inputs in lag order, ready for ``simulate(..., u_history=...)``.
        """
        history = np.zeros((self.m, int(self.lags[:self.m].max(initial=0))))
        for j in range(self.m):
            history[j, :self.lags[j]] = z[self.offsets[j]:self.offsets[j] + self.lags[j]]
        return z[:self.n].copy(), history
