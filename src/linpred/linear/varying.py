"""Linear plants with known time-varying input delays, sampled exactly, and their predictor.

Channel ``j`` receives at ``t`` the input decided at ``sigma_j(t) = t - D_j(t)``;
with zero-order hold, sample ``u_l`` acts on it over ``[phi_j(t_l),
phi_j(t_{l+1}))`` (:class:`~linpred.loop.delay_schedule.Arrivals`). Between two
consecutive switch instants, of any channel, every delayed input is constant
and the flow of ``X' = A X + B v`` is exact (block matrix exponentials).

For a periodic plant (every schedule periodic with a joint period of ``N_p``
whole samples, :func:`~linpred.loop.delay_schedule.period_samples`) the
switch pattern repeats, so the step maps and the predictor's kernels are
computed for the ``N_p`` phases once; otherwise at each sample, once.
"""

import math
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from .._validation import check_gain, positive_scalar, read_only, warn_if_not_hurwitz
from ..errors import outside_stacklevel
from ..loop.form import LinearForm
from ..loop.delay_schedule import Arrivals, DelaySchedule, horizon_events, period_samples, step_plan
from ..loop.history import InputHistory
from ..loop.protocol import SampledController

if TYPE_CHECKING:  # system.py builds this module's plant: the plant is read through its protocol
    from ._model import LinearModel as DelaySystem

__all__ = ["VaryingSampledPlant", "VaryingPredictorFeedback", "channel_arrivals", "prediction_kernel"]


def schedules_of(sys: Any) -> tuple[DelaySchedule, ...]:
    """The delay schedules of a plant built with some (the caller has checked ``sys.time_varying``)."""
    schedules = sys.schedules
    assert schedules is not None, "a plant with delay schedules"
    return tuple(schedules)


def channel_arrivals(sys: Any, dt: float) -> tuple[list[Arrivals], int | None]:
    """The :class:`Arrivals` of each channel of `sys` at `dt`, and the joint period in samples (None: aperiodic)."""
    phases = period_samples(schedules_of(sys), dt)
    return [Arrivals(s, dt) for s in schedules_of(sys)], phases


#: Degree of the Taylor polynomial of the batched exponential, and the largest norm ``||M tau||_1`` it is used
#: at: the remainder is below 0.5^19 / 19! < 1e-22 relative.
_DEGREE, _SCALED = 18, 0.5


def _flows(A: NDArray[np.float64], B: NDArray[np.float64], spans: NDArray[np.float64]
           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(e^{A tau}, integral_0^tau e^{A s} ds B)`` for every `tau` in `spans`, as stacks.

    The exponential of the block matrix ``M = [[A, B], [0, 0]]`` times each
    ``tau``: while every ``||M tau||_1 <= 0.5`` (the gaps between switch
    instants, a fraction of a sample), all at once by the Taylor polynomial
    of degree 18 summed from the powers of ``M`` (scipy's ``expm`` runs a
    Python loop over a stack, ~100 times slower for these small blocks);
    otherwise by ``scipy.linalg.expm`` one by one.
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    spans = np.asarray(spans, dtype=float)
    if float(np.abs(spans).max(initial=0.0)) * float(np.abs(M).sum(axis=0).max()) > _SCALED:
        E = np.array([expm(M * tau) for tau in spans])  # long spans (rare: a switch gap of many samples)
    else:
        powers = [np.eye(n + m)]
        for q in range(1, _DEGREE + 1):
            powers.append(powers[-1] @ M / q)
        E = np.einsum("eq,qab->eab", spans[:, None] ** np.arange(_DEGREE + 1), np.array(powers))
    return E[:, :n, :n], E[:, :n, n:]


def _check_step(sys: Any, k: int, dt: float) -> None:
    """Check the aperiodic schedules of `sys` over the step ``[t_k, t_{k+1}]``."""
    for s in schedules_of(sys):
        if s.period is None:
            s.check(k * dt, (k + 1) * dt)


class VaryingSampledPlant:
    """One exact step of ``X' = A X + sum_j b_j (U_j(t - D_j(t)) + d_j(t))`` with held inputs.

    ``x_{k+1} = F x_k + input_matrix(k) [u_k; u_{k-1}; ...] + G d_k``: the
    step is cut at every switch instant of a delayed input and each piece
    weighs its inputs by ``Gamma(dt - a) - Gamma(dt - b)``, ``Gamma(tau) =
    integral_0^tau e^{A s} ds B`` (one batched block exponential per step).
    Periodic schedules: the ``N_p`` step maps are computed at construction;
    otherwise each step's once, when first reached, after the schedules are
    checked on it (:meth:`DelaySchedule.check <linpred.DelaySchedule.check>`).
    What :meth:`DelaySystem.sampled <linpred.DelaySystem.sampled>` returns for
    a plant with delay schedules.

    Parameters
    ----------
    sys : DelaySystem
        A plant with delay schedules.
    dt : float
        Sample period.

    Attributes
    ----------
    F, G : numpy.ndarray
        ``e^{A dt}`` and ``integral_0^dt e^{A s} ds B``.
    phases : int or None
        ``N_p``, or None for aperiodic schedules.
    max_lag : int
        Oldest held input a step reads (``history_length``).
    n, m : int
    dt : float

    Examples
    --------
    >>> import numpy as np, linpred
    >>> D = linpred.PeriodicDelay(lambda t: 0.15 + 0.05 * np.sin(2 * np.pi * t), 1.0)
    >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [D]).sampled(0.1)
    >>> plant.phases, plant.max_lag
    (10, 2)
    >>> float(plant.input_matrix(0).sum())            # x' = u(t - D(t)): dt of input in all
    0.1
    """

    #: The step takes a batch: ``x`` (n, B) and held inputs (..., B).
    batched = True

    def __init__(self, sys: "DelaySystem", dt: float) -> None:
        self.system, self.n, self.m, self.dt = sys, sys.n, sys.m, positive_scalar(dt, "dt")
        F, G = _flows(sys.A, sys.B, np.array([self.dt]))
        self.F, self.G = F[0], G[0]
        self.arrivals, self.phases = channel_arrivals(sys, self.dt)
        self._matrices: dict[int, NDArray[np.float64]] = {}
        if self.phases is None:
            self.max_lag = max(math.ceil(s.bound / self.dt) + 1 for s in schedules_of(sys))
        else:
            plans = [step_plan(self.arrivals, p, self.dt) for p in range(self.phases)]
            self.max_lag = max(max(lags) for plan in plans for _, _, lags in plan)
            for p, plan in enumerate(plans):
                self._matrices[p] = self._assemble(plan)

    @property
    def history_length(self) -> int:
        """Oldest held input the step reads (``max_lag``)."""
        return self.max_lag

    def _assemble(self, pieces: list[tuple[float, float, tuple[int, ...]]]) -> NDArray[np.float64]:
        """The matrix ``(n, (max_lag + 1) m)`` of the held inputs ``[u_k; u_{k-1}; ...]`` in one step."""
        dt, m = self.dt, self.m
        offsets = sorted({start for start, _, _ in pieces} | {dt})
        _, gamma = _flows(self.system.A, self.system.B, dt - np.array(offsets))  # Gamma(dt - a) per switch offset
        at = dict(zip(offsets, gamma))
        matrix = np.zeros((self.n, (self.max_lag + 1) * m))
        for start, stop, lags in pieces:
            weight = at[start] - at[stop]
            for j, lag in enumerate(lags):
                if not 0 <= lag <= self.max_lag:
                    raise ValueError(f"The delay of channel {j} reaches {lag} samples back, beyond the "
                                     f"{self.max_lag} its bound allows: D exceeds its bound. Give a larger bound.")
                matrix[:, lag * m + j] += weight[:, j]
        return matrix

    def input_matrix(self, k: int) -> NDArray[np.float64]:
        """Weights ``(n, (max_lag + 1) m)`` of ``[u_k; u_{k-1}; ...]`` in step `k`.

        Parameters
        ----------
        k : int
            Sample index.

        Returns
        -------
        numpy.ndarray
        """
        key = k if self.phases is None else k % self.phases
        matrix = self._matrices.get(key)
        if matrix is None:
            _check_step(self.system, k, self.dt)
            matrix = self._matrices[key] = self._assemble(step_plan(self.arrivals, k, self.dt))
        return matrix

    def lag_matrices_at(self, k: int) -> NDArray[np.float64]:
        """Weights of ``u_k, u_{k-1}, ...`` in step `k` by lag: shape (max_lag + 1, n, m).

        ``x_{k+1} = F x_k + sum_l lag_matrices_at(k)[l] u_{k-l} + G d_k``
        (:meth:`input_matrix` by lag, as ``SampledPlant.lag_matrices``).

        Parameters
        ----------
        k : int
            Sample index (for periodic schedules, its phase ``k mod phases`` is what counts).

        Returns
        -------
        numpy.ndarray
            A view of the input matrix (do not write to it).
        """
        return self.input_matrix(k).reshape(self.n, -1, self.m).transpose(1, 0, 2)

    def advance(self, t: float, x: NDArray[np.float64], held: NDArray[np.float64],
                d: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """The state at ``t_{k+1}`` from the state `x` at ``t_k``, the held inputs and the load.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (a multiple of `dt`).
        x : numpy.ndarray, shape (n,) or (n, B)
        held : numpy.ndarray, shape (>= (max_lag + 1) m,) or (..., B)
            ``[u_k; u_{k-1}; ...]``: entry ``l m + j`` is ``u_{k-l}[j]``.
        d : numpy.ndarray, shape (m,) or (m, B), optional
            Load disturbance held over the step.

        Returns
        -------
        numpy.ndarray, shape of `x`
        """
        matrix = self.input_matrix(int(round(t / self.dt)))
        step = self.F @ x + matrix @ held[:matrix.shape[1]]
        return step if d is None else step + self.G @ d

    def runner(self, controller: Any, sensing: Any = None) -> None:
        """No fused loop: :func:`~linpred.simulate` runs ``control`` and :meth:`advance` (returns None).

        Parameters
        ----------
        controller : Controller
        sensing : Sensing, optional
        """
        return None

    def __repr__(self) -> str:
        return f"VaryingSampledPlant(n={self.n}, m={self.m}, phases={self.phases}, max_lag={self.max_lag})"


def prediction_kernel(A: NDArray[np.float64], B: NDArray[np.float64], K: NDArray[np.float64],
                      arrivals: list[Arrivals], k: int, dt: float, length: int) -> NDArray[np.float64]:
    """``P_i(t_k) = H_i [x_k; u_{k-1}; ...; u_{k-length}]``, the exact prediction of ``X(phi_i(t_k))``: ``(m, n, W)``.

    The prediction flows from ``t_k`` through the switch instants of every
    channel, in time order, up to the last horizon ``max_i phi_i(t_k)``:
    channel ``j`` switches to sample ``u_l`` at ``phi_j(t_l)``, a held input
    (known, ``l < k``) or, for ``l >= k``, the chain's nominal law
    ``k_j^T X(phi_j(t_l))``, the prediction carried so far (the
    input that channel will be given, exactly, in the matched loop).
    ``P_i`` is read at ``phi_i(t_k)``. The order of the horizons is that of
    the instants, whatever it is at this sample.
    """
    n, m = B.shape
    width = n + length * m
    t0 = k * dt
    events = horizon_events(arrivals, k, dt)
    times = np.array([time for time, *_ in events])
    F, G = _flows(A, B, np.diff(times, prepend=t0))
    state = np.zeros((n, width))
    state[:, :n] = np.eye(n)
    held = np.zeros((m, width))
    kernels = np.zeros((m, n, width))
    for e, (_, kind, j, l) in enumerate(events):
        state = F[e] @ state + G[e] @ held
        if kind:
            kernels[j] = state
        elif l < k:
            lag = k - l
            if lag > length:
                raise ValueError(f"The delay of channel {j} reaches {lag} samples back at t = {t0:g}, beyond the "
                                 f"{length} its bound allows: D exceeds its bound. Give a larger bound.")
            held[j] = 0.0
            held[j, n + (lag - 1) * m + j] = 1.0
        else:
            held[j] = K[j] @ state
    return kernels


class VaryingPredictorFeedback(SampledController):
    """Predictor feedback for known time-varying delays: ``u_k[i] = k_i^T P_i(t_k)``, ``P_i(t_k) = X(phi_i(t_k))``.

    What :class:`~linpred.PredictorFeedback` builds on a model with delay
    schedules. Each channel's prediction is the state at the instant its
    current input takes effect, ``phi_i(t_k)``, computed from the held past
    inputs and, for the channels that act sooner, the inputs the chain's
    nominal laws will give them (:func:`prediction_kernel`): exact for the
    sampled plant, so that in the matched loop ``P_i(t_k) = x(phi_i(t_k))``
    and, once the initial history has passed through the delays, the state
    at each arrival instant is the one the nominal law acted on.

    Cost: per sample one product ``kernel(k) @ [x_k; u_{k-1}; ...; u_{k-L}]``
    (``m (n + L m)`` multiply-adds, ``L`` about ``max_j bound_j / dt``).
    The kernels are computed once per sample: for periodic schedules of
    ``N_p`` samples, all ``N_p`` at construction (then reused); otherwise
    when a sample is first reached, by a sweep over the ``E`` switch
    instants in ``[t_k, max_i phi_i(t_k)]`` (``E`` about ``sum_j
    (max_i D_i) / dt``; one batched exponential of ``E`` blocks of size
    ``n + m``, and ``E`` updates of cost ``O((n + m) n W)``).

    Parameters
    ----------
    sys : DelaySystem
        A model with delay schedules (:class:`~linpred.DelaySchedule`).
    K : array_like, shape (m, n)
        Nominal gain, ``u = K x``.
    dt : float
        Sample period.

    Attributes
    ----------
    model : DelaySystem
    gain : numpy.ndarray, shape (m, n)
    phases : int or None
        ``N_p`` for periodic schedules, else None.
    history_length : int
        ``L``.
    n, m : int
    dt : float

    Examples
    --------
    >>> import numpy as np, linpred
    >>> D = linpred.PeriodicDelay(lambda t: 0.3 + 0.1 * np.sin(2 * np.pi * t), 1.0)
    >>> model = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    >>> ctrl = linpred.PredictorFeedback(model, [[-2.0]], dt=0.05)
    >>> type(ctrl).__name__, ctrl.phases, ctrl.history_length
    ('VaryingPredictorFeedback', 20, 8)
    >>> run = linpred.simulate(model, ctrl, [1.0], T=2.0)
    >>> bool(np.allclose(run.u[0], -2.0 * run.predictions[0, 0]))   # u_k = k^T P(t_k)
    True
    """

    #: A linear law takes a batch: ``x`` of shape (n, B) and a history with B traces.
    batched = True
    predicts = True

    # Set once in ``__init__`` (through ``_set``: the controller is immutable).
    dt: float
    n: int
    model: "DelaySystem"
    gain: NDArray[np.float64]
    phases: int | None
    _arrivals: list[Arrivals]
    _kernels: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]]

    def __init__(self, sys: "DelaySystem", K: ArrayLike, dt: float, *, method: str = "discrete") -> None:
        if method != "discrete":
            raise ValueError(f"`method` must be 'discrete' for a model with delay schedules (the exact sampled-data "
                             f"predictor); found {method!r}.")
        dt = positive_scalar(dt, "dt")
        K = check_gain(K, sys.n, sys.m)
        warn_if_not_hurwitz(sys.A, sys.B, K, stacklevel=outside_stacklevel())
        arrivals, phases = channel_arrivals(sys, dt)
        if phases is None:
            length = max(math.ceil(s.bound / dt) + 1 for s in schedules_of(sys))
        else:
            length = max(max(k - arrival.acting(k * dt) for arrival in arrivals) for k in range(phases))
        self._set(model=sys, gain=read_only(K), dt=dt, n=sys.n, m=sys.m, phases=phases, history_length=length,
                  _arrivals=arrivals, _kernels={})
        if phases is not None:
            for p in range(phases):
                self._kernel(p)

    def _kernel(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(control kernel (m, W), prediction kernel (m, n, W))`` at sample `k`, each computed once."""
        key = k if self.phases is None else k % self.phases
        found = self._kernels.get(key)
        if found is None:
            sys = self.model
            if self.phases is None:
                for s in schedules_of(sys):
                    if s.period is None:
                        s.check(k * self.dt, k * self.dt + s.bound)
            with warnings.catch_warnings():
                warnings.simplefilter("error", RuntimeWarning)
                predictions = prediction_kernel(sys.A, sys.B, self.gain, self._arrivals, key, self.dt,
                                                self.history_length)
            found = self._kernels[key] = (read_only(np.einsum("in,inw->iw", self.gain, predictions)),
                                          read_only(predictions))
        return found

    def kernel_at(self, k: int) -> NDArray[np.float64]:
        """``u_k = kernel_at(k) @ [x_k; u_{k-1}; ...; u_{k-L}]``, shape (m, n + L m).

        Parameters
        ----------
        k : int
            Sample index.

        Returns
        -------
        numpy.ndarray
        """
        return self._kernel(k)[0]

    def linear_form_at(self, k: int) -> LinearForm:
        """The law at sample `k` as a :class:`~linpred.loop.form.LinearForm` (no state, measures ``x_k``).

        What the exact periodic loop reads (:class:`~linpred.exact.period.PeriodicLoop`):
        one form per phase.

        Parameters
        ----------
        k : int
            Sample index: the law of ``t_k``.

        Returns
        -------
        LinearForm
            ``D_w`` and ``H`` from :meth:`kernel_at`.
        """
        return LinearForm.from_kernel(self.kernel_at(k), self.m, self.history_length, self.dt)

    def prediction_kernel_at(self, k: int) -> NDArray[np.float64]:
        """``P_i(t_k) = prediction_kernel_at(k)[i] @ [x_k; u_{k-1}; ...]``, shape (m, n, n + L m).

        Parameters
        ----------
        k : int
            Sample index.

        Returns
        -------
        numpy.ndarray
        """
        return self._kernel(k)[1]

    def _data(self, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=float)
        if not isinstance(history, InputHistory) or history.m != self.m or history.length < self.history_length:
            raise ValueError(f"`history` must be an InputHistory with m={self.m} and length >= {self.history_length}; "
                             f"found {history!r}. Create it with new_history().")
        if x.shape[0] != self.n:
            raise ValueError(f"`x` must have {self.n} rows (one per state); found shape {x.shape}.")
        return np.concatenate([x, history.vector()[:self.history_length * self.m]])

    def control(self, t: float, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """The input ``u_k`` at ``t = t_k`` for the state `x` and the held inputs in `history`.

        Parameters
        ----------
        t : float
            Sample time ``t_k = k dt``.
        x : array_like, shape (n,) or (n, B)
        history : InputHistory
            Inputs ``u_{k-1}, ...``.

        Returns
        -------
        numpy.ndarray, shape (m,) or (m, B)
        """
        return self.kernel_at(int(round(t / self.dt))) @ self._data(x, history)

    def predict(self, t: float, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """Predictions ``P_i(t_k) = X(phi_i(t_k))``, shape (m, n) (or (m, n, B)), user's channel order.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : array_like, shape (n,) or (n, B)
        history : InputHistory

        Returns
        -------
        numpy.ndarray
        """
        return self.prediction_kernel_at(int(round(t / self.dt))) @ self._data(x, history)

    def __repr__(self) -> str:
        return f"VaryingPredictorFeedback({self.model!r}, dt={self.dt:g})"

