"""The delayed linear plant over one sample period, exactly: ``x_{k+1} = F x_k + sum_l G_l u_{k-l} + G d_k``."""

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..loop._sampling import SNAP
from ..loop.history import Layout
from ..loop.schedule import Schedule
from ._flow import flow
from .sensor import Sensor, SensorMatrices

if TYPE_CHECKING:  # system.py builds this module's class: the plant is read through its protocol
    from ._model import LinearModel

__all__ = ["SampledPlant"]


class SampledPlant:
    """One exact step of ``X' = A X + sum_i b_i (U_i(t - D_i) + d_i(t))`` with held inputs.

    The step ``[t_k, t_{k+1}]`` is split where a delayed input switches
    (:meth:`Schedule.step_pieces <linpred.loop.schedule.Schedule.step_pieces>`);
    on each piece every input is constant, and the piece is integrated
    exactly by a block matrix exponential. The load disturbance ``d_k`` is
    held over the whole step (it enters after the delay line). This is what
    the linear family gives :func:`~linpred.simulate`
    (:meth:`DelaySystem.sampled <linpred.DelaySystem.sampled>`): `advance`
    for any controller, and `runner` for a controller with a ``kernel``.

    Parameters
    ----------
    sys : DelaySystem
        The plant.
    dt : float
        Sample period.

    Attributes
    ----------
    F : numpy.ndarray, shape (n, n)
        ``e^{A dt}``.
    G : numpy.ndarray, shape (n, m)
        ``integral_0^dt e^{A s} ds B``: the weight of ``d_k``.
    lag_matrices : numpy.ndarray, shape (max_lag + 1, n, m)
        ``x_{k+1} = F x_k + sum_l lag_matrices[l] u_{k-l} + G d_k`` (lag 0:
        the input computed at ``t_k``).
    max_lag : int
        Oldest input sample the step reads (also `history_length`).
    n, m : int

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.linear.plant import SampledPlant
    >>> plant = SampledPlant(linpred.DelaySystem([[0.0]], [[1.0]], [0.15]), dt=0.1)   # 1.5 samples
    >>> plant.max_lag, plant.lag_matrices[:, 0, 0].round(12)         # half a step each of u_{k-1}, u_{k-2}
    (2, array([0.  , 0.05, 0.05]))
    """

    #: The step takes a batch: ``x`` (n, B) and held inputs (..., B).
    batched = True

    def __init__(self, sys: "LinearModel", dt: float) -> None:
        self.schedule = Schedule(sys.delays, dt)
        with np.errstate(all="ignore"):
            self.F, self.G = flow(sys.A, sys.B, dt)
        if not (np.all(np.isfinite(self.F)) and np.all(np.isfinite(self.G))):
            growth = (float(np.abs(np.linalg.eigvals(sys.A)).max(initial=0.0) * dt) if np.all(np.isfinite(sys.A))
                      else np.inf)
            raise ValueError(f"e^(A dt) of the plant overflows at dt={dt:g} (|eig(A)| dt = {growth:.3g}): the sampled "
                             "plant cannot be represented in floating point. Use a smaller dt or rescale A.")
        self.system, self.n, self.m, self.dt = sys, sys.n, sys.m, float(dt)
        _, self.lag_matrices, _ = self.part(dt)
        self.max_lag = self.lag_matrices.shape[0] - 1
        # The held inputs [u_k; u_{k-1}; ...] in the layout of Layout.held_inputs: one product per step.
        self.input_matrix = self.lag_matrices.transpose(1, 0, 2).reshape(self.n, -1)
        self._gather()
        self._sensor: SensorMatrices | None = None

    def part(self, stop: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The step from ``t_k`` to ``t_k + stop``, ``0 < stop <= dt``: ``F_s x_k + sum_l lags[l] u_{k-l} + G_s d_k``.

        Parameters
        ----------
        stop : float
            Time after ``t_k`` (seconds).

        Returns
        -------
        F_s : numpy.ndarray, shape (n, n)
        lags : numpy.ndarray, shape (max_lag + 1, n, m)
            Weights of the held inputs, lag 0 the input computed at ``t_k``
            (the lags of the whole step, so that every part has one shape).
        G_s : numpy.ndarray, shape (n, m)
            Weight of the load held from ``t_k``.
        """
        A, B, dt = self.system.A, self.system.B, self.dt
        n, m = B.shape
        pieces = [(offset, length, [self.schedule.held.lag_channel(index)[0] for index in take])
                  for offset, length, take in self.schedule.step_pieces()]
        deepest = max((lag for _, _, lags in pieces for lag in lags), default=0)
        lags = np.zeros((deepest + 1, n, m))
        # A piece [a, b] of [0, stop] weighs its input by the integral of e^{A tau} B over tau in
        # [stop - b, stop - a]: Gamma(stop - a) - Gamma(stop - b), Gamma(tau) = integral_0^tau e^{A s} ds B.
        # One exponential per switch instant (not two per piece); a difference loses at most eps |G| absolutely.
        F_s, G_s = (self.F, self.G) if stop == dt else flow(A, B, stop)  # the whole step: computed already
        gamma = {0.0: np.zeros((n, m)), stop: G_s}
        for offset, length, held in pieces:
            end = min(offset + length, stop)
            if end - offset <= SNAP * dt:
                continue
            for tau in (stop - offset, stop - end):
                if tau not in gamma:
                    gamma[tau] = flow(A, B, tau)[1]
            weight = gamma[stop - offset] - gamma[stop - end]
            for j, lag in enumerate(held):
                lags[lag, :, j] += weight[:, j]
        return F_s, lags, G_s

    @property
    def history_length(self) -> int:
        """Oldest held input the step reads (``max_lag``)."""
        return self.max_lag

    def _gather(self) -> None:
        """The form the fused loop uses: ``x_{k+1} = matrix @ [data[gather]; u_k]``, data ``[x_k; u_{k-1}; ...]``."""
        n, m = self.n, self.m
        layout = Layout(n, m, self.max_lag)
        lags, channels = np.nonzero(np.any(self.lag_matrices[1:] != 0, axis=1))
        self.gather = np.concatenate([np.arange(n), layout.column(lags + 1, channels)]).astype(int)
        self.matrix = np.hstack([self.F, self.lag_matrices[lags + 1, :, channels].T, self.lag_matrices[0]])

    def advance(self, t: float, x: NDArray[np.float64], held: NDArray[np.float64],
                d: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """The state at ``t_{k+1}`` from the state `x` at ``t_k``, the held inputs and the load.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (the plant is time-invariant).
        x : numpy.ndarray, shape (n,) or (n, B)
        held : numpy.ndarray, shape (>= (max_lag + 1) m,) or (..., B)
            ``[u_k; u_{k-1}; ...]``: entry ``l m + j`` is ``u_{k-l}[j]``.
        d : numpy.ndarray, shape (m,) or (m, B), optional
            Load disturbance held over the step.

        Returns
        -------
        numpy.ndarray, shape of `x`

        Examples
        --------
        >>> import numpy as np, linpred
        >>> from linpred.linear.plant import SampledPlant
        >>> plant = SampledPlant(linpred.DelaySystem([[0.0]], [[1.0]], [0.1]), dt=0.1)   # x' = u(t - 0.1)
        >>> plant.advance(0.0, np.array([1.0]), np.array([5.0, 2.0]))                   # u_k = 5, u_{k-1} = 2
        array([1.2])
        """
        step = self.F @ x + self.input_matrix @ held[:self.input_matrix.shape[1]]
        return step if d is None else step + self.G @ d

    def sensor(self, x0: NDArray[np.float64],
               before: Callable[[float], NDArray[np.float64]] | None = None) -> Sensor:
        """The plant's measured outputs over a run from `x0`: ``y_j(t_k) = c_j^T x(t_k - Dy_j)``, exactly.

        Parameters
        ----------
        x0 : numpy.ndarray, shape (n,) or (n, B)
            State at ``t = 0``.
        before : callable, optional
            ``theta -> x(theta)`` for ``theta < 0`` (shape of `x0`); default:
            the state held at `x0`.

        Returns
        -------
        Sensor
            With ``output()`` (the measurements at the current sample) and
            ``record(x, held, d)`` (after each step's input is known); see
            :class:`~linpred.linear.sensor.Sensor`.

        Examples
        --------
        >>> import numpy as np, linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.0], C=[[2.0]], output_delays=[0.1])
        >>> sensor = plant.sampled(0.1).sensor(np.array([1.0]))
        >>> sensor.output()                                   # 2 x(-0.1), the state held at x0
        array([2.])
        """
        return Sensor(self.sensor_matrices(), x0, before)

    def sensor_matrices(self) -> SensorMatrices:
        """What every run of this plant's sensor shares (computed once): ``s(k) = Sx x_k + Su [u_k; ...] + Sd d_k``.

        Returns
        -------
        SensorMatrices
        """
        if self._sensor is None:
            self._sensor = SensorMatrices(self.system, self.dt, self.max_lag, self.part)
        return self._sensor

    def runner(self, controller: Any, sensing: Any = None) -> Callable[..., Any] | None:
        """The fused time loop for one of linpred's linear controllers, or None (the generic loop runs it).

        The controller gives it (its private ``_fused_loop``: the controllers'
        files build on this one, so the plant does not import them).

        A :class:`~linpred.PredictorFeedback` or :class:`~linpred.NominalFeedback`
        (``u_k = kernel @ [x_k; u_{k-1}; ...]``) runs as one product for the
        law and one for the plant per step; an
        :class:`~linpred.ObserverPredictorFeedback` (with `sensing`) as one
        product for the input and the next estimate, the plant's step and
        its sensor's.

        Parameters
        ----------
        controller : Controller
        sensing : Sensing, optional
            What an output-feedback loop needs (the sensor, the state
            before ``t = 0``, the noise, the initial estimate).

        Returns
        -------
        callable or None
            ``run(x0, past, d, steps)`` (see :func:`linpred.linear._loop.run`),
            or with `sensing` ``run(x0, past, d, steps)`` that also returns
            ``y`` and the estimates (:func:`linpred.linear._observed.run`).
        """
        fused = getattr(controller, "_fused_loop", None)
        return None if fused is None else fused(self, sensing)

    def __repr__(self) -> str:
        return f"SampledPlant(n={self.n}, m={self.m}, max_lag={self.max_lag})"
