"""The measured outputs of a linear plant in a sampled loop: ``y_j(t_k) = c_j^T x(t_k - Dy_j)``, exactly.

Write the sensor delay in samples, ``Dy_j = (d_j + r_j) dt`` with ``0 <= r_j < 1``.
The instant ``t_k - Dy_j`` is ``t_{k - d_j - 1} + (1 - r_j) dt``: the point a
fraction ``1 - r_j`` into the plant step that started ``d_j + 1`` samples
earlier (the end of that step when ``r_j = 0``). So at every step ``k``, once
its input is known, the sensor computes

    s_j(k) = c_j^T x(t_k + (1 - r_j) dt)                 (the exact part of the step, split where inputs switch)

and delivers it ``d_j + 1`` samples later: ``y_j(t_k) = s_j(k - d_j - 1)``. No
state between samples is stored and nothing is interpolated: a linear plant's
state inside a step is an exact linear map of the state at its start, the held
inputs and the load. Before ``t = 0`` the plant's state is the given history
(the state held at ``x0`` by default).
"""

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..loop._sampling import delay_in_samples

if TYPE_CHECKING:
    from ._model import LinearModel

__all__ = ["Sensor", "SensorMatrices"]


class SensorMatrices:
    """What every run of one sampled plant's sensor shares: ``s(k) = Sx x_k + Su [u_k; u_{k-1}; ...] + Sd d_k``.

    Built by :meth:`SampledPlant.sensor_matrices
    <linpred.linear.plant.SampledPlant.sensor_matrices>` from its plant, period and steps.

    Parameters
    ----------
    sys : DelaySystem
        The plant (its ``C`` and sensor delays).
    dt : float
        Sample period.
    max_lag : int
        Oldest held input a step reads.
    part : callable
        ``stop -> (F_s, lags, G_s)``: the step from ``t_k`` to ``t_k + stop``
        (:meth:`SampledPlant.part <linpred.linear.plant.SampledPlant.part>`).

    Attributes
    ----------
    whole : numpy.ndarray of int, shape (p,)
        ``d_j``: ``y_j(t_k) = s_j(k - d_j - 1)``.
    fraction : numpy.ndarray, shape (p,)
        ``1 - r_j``: where in its step ``s_j`` is taken.
    Sx, Su, Sd : numpy.ndarray
        Shapes (p, n), (p, (max_lag + 1) m) and (p, m).
    """

    def __init__(self, sys: "LinearModel", dt: float, max_lag: int,
                 part: Callable[[float], tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]) -> None:
        _, whole, frac = delay_in_samples(sys.output_delays, dt, "sensor delay")
        p, n, m = sys.p, sys.n, sys.m
        self.whole, self.fraction, self.C, self.dt = whole, 1.0 - frac, sys.C, dt
        self.Sx = np.zeros((p, n))
        self.Su = np.zeros((p, (max_lag + 1) * m))
        self.Sd = np.zeros((p, m))
        for fraction in np.unique(self.fraction):
            rows = np.flatnonzero(self.fraction == fraction)
            F_s, lags, G_s = part(fraction * dt)
            self.Sx[rows] = sys.C[rows] @ F_s
            self.Su[rows] = sys.C[rows] @ lags.transpose(1, 0, 2).reshape(n, -1)
            self.Sd[rows] = sys.C[rows] @ G_s
        self.depth = int(whole.max()) + 1
        self.columns = np.flatnonzero(np.any(self.Su != 0, axis=0))  # the held inputs a step's part reads
        self.Su_used = self.Su[:, self.columns]


class Sensor:
    """The sensor's delay line over one run (a batch: a trailing trace axis).

    Built by :meth:`SampledPlant.sensor <linpred.linear.plant.SampledPlant.sensor>`.
    :meth:`output` reads the measurements at the current sample;
    :meth:`record` adds the part of the step just taken, once its input is known.
    """

    def __init__(self, matrices: SensorMatrices, x0: NDArray[np.float64],
                 before: Callable[[float], NDArray[np.float64]] | None = None) -> None:
        self.matrices = matrices
        depth, p = matrices.depth, matrices.C.shape[0]
        # Entry (position + l - 1) p + j holds s_j(k - l); stored twice, depth rows apart, so that no index wraps.
        self._flat = np.empty((2 * depth * p,) + x0.shape[1:])
        self._position = 0
        self._delivered = matrices.whole * p + np.arange(p)
        rows = self._flat.reshape((2 * depth, p) + x0.shape[1:])
        for lag in range(1, depth + 1):  # s_j(-lag) = c_j^T x(theta), theta = (1 - r_j - lag) dt <= 0
            theta = (matrices.fraction - lag) * matrices.dt
            for j in range(p):
                state = x0 if theta[j] >= 0 or before is None else before(float(theta[j]))
                rows[lag - 1, j] = rows[lag - 1 + depth, j] = matrices.C[j] @ state
        self._rows = rows

    def output(self) -> NDArray[np.float64]:
        """The measurements ``y_j(t_k) = c_j^T x(t_k - Dy_j)`` at the current sample, shape (p,) or (p, B)."""
        return self._flat.take(self._delivered + self._position * self._delivered.size, axis=0)

    def record(self, x: NDArray[np.float64], held: NDArray[np.float64], d: NDArray[np.float64] | None = None) -> None:
        """Add ``s(k)`` from the state `x` at ``t_k``, the held inputs ``[u_k; u_{k-1}; ...]`` and the load `d`."""
        matrices = self.matrices
        s = matrices.Sx @ x + matrices.Su_used @ held.take(matrices.columns, axis=0)
        if d is not None:
            s += matrices.Sd @ d
        depth = matrices.depth
        self._position = position = (self._position - 1) % depth
        self._rows[position] = s
        self._rows[position + depth] = s
