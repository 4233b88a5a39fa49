"""Output feedback: a discrete observer at the oldest measured instant, then the predictor over every delay.

The plant is measured late: ``y_j(t) = c_j^T x(t - Dy_j)``. Let ``Dy = max_j
Dy_j`` and ``tau_k = t_k - Dy``, the oldest instant the measurements at
``t_k`` speak of. The state ``xi(t) = x(t - Dy)`` obeys the plant with input
delays ``D_i + Dy``, and every input that moves it up to ``tau_{k+1}`` was
computed by ``t_k`` (or is ``u_k`` itself), so it is known. The controller
keeps an estimate ``xi_k`` of ``x(tau_k)`` and, per sample:

1. ``u_k = K P`` with the predictor of :class:`~linpred.PredictorFeedback`
   built on ``DelaySystem(A, B, D + Dy)`` and started from ``xi_k``: it
   predicts ``x(t_k + D_i)``, covering the sensor delay and each input delay;
2. measurement ``j`` speaks of ``x(tau_k + delta_j)``, ``delta_j = Dy -
   Dy_j >= 0``: exactly ``c_j^T (e^{A delta_j} x(tau_k) + known inputs)``,
   so its predicted value is ``C_eff xi_k + W_z (held inputs)`` with
   ``C_eff`` row ``j`` = ``c_j^T e^{A delta_j}`` (``C_eff = C`` for equal
   sensor delays);
3. the observer steps to the next instant on the sampled plant, exactly
   (split where a delayed input switches), corrected by the innovation:
   ``xi_{k+1} = F xi_k + sum_l G_l u_{k-l} + L (y_k - C_eff xi_k - W_z
   (held inputs))``.

Matched, the estimation error obeys ``e_{k+1} = (F - L C_eff) e_k`` whatever
the loop does, and the loop's nonzero spectrum is ``eig(F + G K)`` together
with ``eig(F - L C_eff)`` (separation). Every map is linear in ``[xi_k;
u_{k-1}; ...; u_{k-L}]`` and computed once; the estimate lives in the
history object the loop keeps (``ObserverHistory``), so the controller
itself stays immutable.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import (
    check_gain,
    positive_scalar,
    read_only,
    real_array,
)
from ..errors import UnstableGainWarning, outside_stacklevel
from ..loop.form import LinearForm
from ..loop._sampling import delay_in_samples
from ..loop.form_feedback import StateHistory, checked_past
from ..loop.history import InputHistory, initial_history
from ..loop.protocol import SampledController
from . import _observed, kernels as _kernels
from ._modes import place, unreachable
from .controllers import PredictorFeedback
from .plant import SampledPlant
from .system import DelaySystem
from .._validation import shown

if TYPE_CHECKING:
    import control as _control  # the class has a method `control`: the module needs another name there

__all__ = ["ObserverHistory", "ObserverPredictorFeedback"]

#: Relative tolerance of the observability (PBH) test on ``(F, C_eff)``.
PBH_TOL = 1e-9
#: Relative tolerance of the symmetry and definiteness checks of the noise covariances.
COVARIANCE_RTOL = 1e-10


class ObserverPredictorFeedback(SampledController):
    """Predictor feedback from measured, delayed outputs: an observer in front of the predictor.

    The model's outputs ``y_j(t) = c_j^T x(t - Dy_j)`` (its ``C`` and
    ``output_delays``) are estimated back to the oldest measured instant
    ``t_k - max_j Dy_j`` by a discrete observer of the sampled plant; the
    predictor then covers the sensor delay and each input delay, and
    ``u_k = K P`` (see the module notes, and :ref:`theory-output-feedback`). It implements
    the :class:`~linpred.loop.Controller` contract with ``measures = "output"``:
    :func:`~linpred.simulate` hands it the measurements ``y_k`` (shape
    (p,)), and keeps its estimate in the history object it creates
    (:meth:`new_history`).

    The observer gain ``L`` (error dynamics ``F - L C_eff``, the prediction
    form of python-control's ``dlqe``) comes from exactly one of:

    - `observer_poles`: continuous-time poles ``p``, placed at ``e^{p dt}``
      by :func:`control.place` on the dual pair ``(F^T, C_eff^T)``
      (``control.acker`` for a pole repeated more than ``p`` times with
      one output);
    - `L`: the gain itself;
    - `noise` ``= (W, V)``: the steady-state Kalman gain of
      :func:`control.dlqe` for a load disturbance ``d_k`` at the plant's
      input of covariance ``W`` (held per sample, as ``disturbance`` in
      :func:`~linpred.simulate`: it enters as ``G d_k``), or process noise
      ``w_k`` on the sampled state of covariance ``W`` (``x_{k+1} = F x_k +
      ... + w_k``: dlqe's ``G`` is the identity), and measurement noise of
      covariance ``V``. Exact for sensor delays that are equal and
      multiples of ``dt``; otherwise the gain ignores the noise between the
      measured instants (still a valid observer).

    Parameters
    ----------
    model : DelaySystem
        The model: ``A``, ``B``, input delays, and the outputs ``C`` with
        their ``output_delays``.
    K : array_like, shape (m, n)
        Nominal gain, ``u = K x``.
    dt : float
        Sample period.
    observer_poles : array_like, shape (n,), optional
        Continuous-time poles of the estimation error (conjugate pairs).
    L : array_like, shape (n, p), optional
        Observer gain.
    noise : tuple of array_like, optional
        ``(W, V)``: covariance ``W`` of the process noise per sample
        (symmetric positive semidefinite) and ``V`` (p, p) of the
        measurement noise (symmetric positive definite). ``W`` of shape
        (m, m) is a load disturbance per input channel, (n, n) noise on the
        state; see `noise_on`.
    noise_on : {"input", "state"}, optional
        Where the process noise of `noise` enters: ``"input"``, ``W`` is
        (m, m), per input channel (through ``G``); ``"state"``, ``W`` is
        (n, n), on the sampled state. Default: read from the shape of ``W``;
        when ``n == m`` a square ``W`` is read as ``"input"``: pass
        ``noise_on="state"`` for noise on the state.
    method : {"discrete", "continuous"}, optional
        The predictor's law (see :class:`~linpred.PredictorFeedback`).
        Default: "discrete" when every ``D_i + max_j Dy_j`` is a multiple of
        `dt`, else "continuous".

    Attributes
    ----------
    model : DelaySystem
    gain : numpy.ndarray, shape (m, n)
        ``K``.
    observer_gain : numpy.ndarray, shape (n, p)
        ``L``.
    observer_output : numpy.ndarray, shape (p, n)
        ``C_eff``: row ``j`` is ``c_j^T e^{A (Dy - Dy_j)}``.
    error_dynamics : numpy.ndarray, shape (n, n)
        ``F - L C_eff``: the estimation error's step, matched.
    error_covariance : numpy.ndarray or None
        With `noise`: the steady-state covariance of ``xi_k - x(tau_k)``
        (``P`` of ``dlqe``); else None.
    observer_delay : float
        ``Dy = max_j Dy_j``, the age of the estimated state.
    predictor : PredictorFeedback
        The predictor on ``DelaySystem(A, B, D + Dy)``, run from the estimate.
    observer_kernel : numpy.ndarray, shape (n, n + L m)
        ``xi_{k+1} = observer_kernel @ [xi_k; u_{k-1}; ...; u_{k-L}] +
        observer_input @ u_k + L y_k``.
    observer_input : numpy.ndarray, shape (n, m)
        Weight of ``u_k`` in the observer's step (zero unless a delay
        ``D_i + Dy`` is shorter than `dt`).
    control_kernel : numpy.ndarray, shape (m, n + L m)
        ``u_k = control_kernel @ [xi_k; u_{k-1}; ...]``.
    estimate_kernel : numpy.ndarray, shape (n, n + L m)
        The estimate of ``x(t_k)`` from the same data.
    prediction_kernel : numpy.ndarray, shape (m, n, n + L m)
        ``P_i(t_k)``, the predictions of ``x(t_k + D_i)``.
    n, m, p, history_length, dt, method
        Dimensions, ``L`` (past inputs read), sample period, predictor law.
    measures : str
        ``"output"``.

    Raises
    ------
    ValueError
        None or more than one of `observer_poles`, `L`, `noise`; an
        unobservable mode with `observer_poles` (or an undetectable one with
        `noise`), named; wrong shapes; covariances not symmetric or not
        definite.

    Warns
    -----
    UnstableGainWarning
        If ``L`` leaves ``F - L C_eff`` unstable (the estimate diverges), or
        ``A + B K`` is not Hurwitz.

    Examples
    --------
    A double integrator whose position is measured 0.1 s late, pushed
    through a 0.2 s input delay:

    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[0, 1], [0, 0]], [[0], [1]], [0.2], C=[[1, 0]], output_delays=[0.1])
    >>> K = linpred.place_gain(plant, [-1, -2])
    >>> ctrl = linpred.ObserverPredictorFeedback(plant, K, dt=0.05, observer_poles=[-4, -5])
    >>> ctrl.p, ctrl.measures, ctrl.observer_delay
    (1, 'output', 0.1)
    >>> bool(np.allclose(np.sort(np.linalg.eigvals(ctrl.error_dynamics).real), np.exp(np.array([-5, -4]) * 0.05)))
    True
    >>> run = linpred.simulate(plant, ctrl, [1.0, 0.0], T=10.0)
    >>> run.y.shape, run.estimates.shape
    ((1, 201), (2, 201))
    >>> bool(np.abs(run.x[:, -1]).max() < 1e-3)
    True
    """

    #: The loop hands this controller the measured outputs, not the state.
    measures = "output"
    #: It takes a batch: ``y`` of shape (p, B) and a history with B traces.
    batched = True
    #: It records its predictions ``P_i(t_k)``.
    predicts = True

    # Set once in __init__ (the controller is immutable): declared for the type checker.
    model: DelaySystem
    predictor: PredictorFeedback
    gain: NDArray[np.float64]
    observer_gain: NDArray[np.float64]
    observer_output: NDArray[np.float64]
    error_dynamics: NDArray[np.float64]
    error_covariance: NDArray[np.float64] | None
    observer_kernel: NDArray[np.float64]
    observer_input: NDArray[np.float64]
    control_kernel: NDArray[np.float64]
    estimate_kernel: NDArray[np.float64]
    prediction_kernel: NDArray[np.float64]
    observer_delay: float
    dt: float
    n: int
    m: int
    p: int
    history_length: int
    method: str
    _stacked: NDArray[np.float64]
    _feeds_through: bool

    def __init__(self, model: DelaySystem, K: ArrayLike, dt: float, *, observer_poles: ArrayLike | None = None,
                 L: ArrayLike | None = None, noise: tuple[ArrayLike, ArrayLike] | None = None,
                 noise_on: str | None = None, method: str | None = None) -> None:
        if not isinstance(model, DelaySystem):
            raise TypeError(f"`model` must be a linpred.DelaySystem with the outputs C and output_delays; found "
                            f"{type(model).__name__}. Build one with DelaySystem(A, B, delays, C=..., "
                            "output_delays=...).")
        given = [name for name, value in (("observer_poles", observer_poles), ("L", L), ("noise", noise))
                 if value is not None]
        if len(given) != 1:
            found = "none" if not given else " and ".join(f"`{name}`" for name in given)
            raise ValueError(f"Give exactly one of `observer_poles` (continuous-time poles of the estimation error), "
                             f"`L` (the observer gain) or `noise=(W, V)` (covariances: the Kalman gain); found "
                             f"{found}.")
        dt = positive_scalar(dt, "dt")
        n, m, p = model.n, model.m, model.p
        K = check_gain(K, n, m)
        level = outside_stacklevel()
        lag = float(model.output_delays.max())
        delayed = DelaySystem(model.A, model.B, model.delays + lag, states=model.state_labels,
                              inputs=model.input_labels)
        if method is None:
            method = "continuous" if np.any(delay_in_samples(delayed.delays, dt, "input plus sensor delay")[2] > 0) \
                else "discrete"
        predictor = PredictorFeedback(delayed, K, dt, method=method)  # its warnings name the user's line

        sampled = SampledPlant(delayed, dt)
        schedule = sampled.schedule
        length = max(predictor.history_length, sampled.max_lag)
        width = n + length * m
        # The measurements, as seen from the oldest instant: [C_eff, W_z] row j = c_j^T (flow over Dy - Dy_j).
        measured = np.vstack([model.C[j] @ _kernels.held_flow(model.A, model.B, schedule,
                                                              (lag - model.output_delays[j]) / dt, length)
                              for j in range(p)])
        C_eff = measured[:, :n]
        observer_gain, covariance = _observer_gain(sampled.F, sampled.G, C_eff, dt, observer_poles, L,
                                                   (noise, noise_on), level)
        step = np.zeros((n, width))  # xi_{k+1} before the correction and u_k: F xi_k + sum_{l >= 1} G_l u_{k-l}
        step[:, :n] = sampled.F
        step[:, n:n + sampled.max_lag * m] = sampled.input_matrix[:, m:]
        control_kernel = np.zeros((m, width))
        control_kernel[:, :predictor.kernel.shape[1]] = predictor.kernel
        prediction_kernel = np.zeros((m, n, width))
        prediction_kernel[:, :, :predictor.kernel.shape[1]] = predictor.prediction_kernel
        observer_kernel = step - observer_gain @ measured
        self._set(model=model, gain=read_only(K), dt=dt, n=n, m=m, p=p, history_length=length, method=method,
                  predictor=predictor, observer_delay=lag, observer_gain=read_only(observer_gain),
                  observer_output=read_only(C_eff), error_dynamics=read_only(sampled.F - observer_gain @ C_eff),
                  error_covariance=None if covariance is None else read_only(covariance),
                  observer_kernel=read_only(observer_kernel), observer_input=read_only(sampled.lag_matrices[0].copy()),
                  control_kernel=read_only(control_kernel), prediction_kernel=read_only(prediction_kernel),
                  estimate_kernel=read_only(_kernels.held_flow(model.A, model.B, schedule, lag / dt, length)),
                  _stacked=np.vstack([control_kernel, observer_kernel]),
                  _feeds_through=bool(np.any(sampled.lag_matrices[0])))
        self._stacked.flags.writeable = False
        radius = np.max(np.abs(np.linalg.eigvals(self.error_dynamics)))
        if radius >= 1:
            source = "the observer gain `L`" if L is not None else "`observer_poles` (some with Re >= 0)"
            warnings.warn(f"ObserverPredictorFeedback: {source} leaves the estimation error unstable: F - L C_eff "
                          f"has spectral radius {radius:.6g} >= 1, so the estimate drifts away from the state. Place "
                          "the observer's poles in the left half-plane with observer_poles=..., or use "
                          "noise=(W, V).", UnstableGainWarning, stacklevel=level)

    def _fused_loop(self, sampled: SampledPlant, sensing: Any = None) -> Callable[..., Any] | None:
        """The fused output-feedback loop on `sampled` (what its ``runner`` gives), or None without `sensing`."""
        if sensing is None or (self.n, self.m) != (sampled.n, sampled.m):
            return None
        return lambda x0, past, d, steps: _observed.run(sampled, self, x0, past, d, steps, sensing)

    def _configuration(self) -> tuple[Any, ...]:
        return (self.model, self.gain.tobytes(), self.dt, self.method, self.observer_gain.tobytes())

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, ObserverPredictorFeedback) and type(other) is type(self)
                and self._configuration() == other._configuration())

    def __hash__(self) -> int:
        return hash((type(self).__name__,) + self._configuration())

    def load_history(self, past: NDArray[np.float64], *, traces: int | None = None,
                     estimate: ArrayLike | None = None) -> ObserverHistory:
        """The memory the loop keeps for this controller: held inputs `past` (lag order) and the estimate.

        Parameters
        ----------
        past : numpy.ndarray, shape (m, L') or (m, B, L'), ``L' >= history_length``
            Held inputs before ``t = 0``, ``[..., l - 1]`` is ``u_{-l}``.
        traces : int, optional
            ``B`` for a batch.
        estimate : array_like, shape (n,) or (n, B), optional
            Initial estimate of ``x(-observer_delay)`` (default zeros).

        Returns
        -------
        ObserverHistory

        Examples
        --------
        >>> import numpy as np, linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.1], C=[[1.0]])
        >>> ctrl = linpred.ObserverPredictorFeedback(plant, [[-1.0]], dt=0.1, L=[[0.5]])
        >>> ctrl.load_history(np.zeros((1, 1)), estimate=[2.0]).estimate
        array([2.])
        """
        return ObserverHistory(self, checked_past(past, self.m, self.history_length, traces), traces, estimate)

    def new_history(self, u_history: ArrayLike | None = None, *,
                    estimate: ArrayLike | None = None) -> ObserverHistory:
        """An ``ObserverHistory`` for a loop of your own: held inputs `u_history` and the initial `estimate`.

        Parameters
        ----------
        u_history : None, array_like or sequence, optional
            Inputs before ``t = 0`` (see :func:`~linpred.simulate`). Default: zeros.
        estimate : array_like, shape (n,), optional
            Initial estimate of ``x(-observer_delay)`` (default zeros).

        Returns
        -------
        ObserverHistory

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.1], C=[[1.0]])
        >>> ctrl = linpred.ObserverPredictorFeedback(plant, [[-1.0]], dt=0.1, L=[[0.5]])
        >>> history = ctrl.new_history(estimate=[1.0])
        >>> ctrl.step(0.0, [1.0], history)             # u_0 = K P from the estimate; the observer moves on
        array([-1.])
        """
        return self.load_history(initial_history(u_history, self.m, self.dt, self.history_length),
                                 estimate=estimate)

    def _data(self, y: ArrayLike, history: InputHistory) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``[xi_k; u_{k-1}; ...; u_{k-L}]`` (light checks: this runs every sample)."""
        if not isinstance(history, ObserverHistory) or (history.controller is not self and history.controller != self):
            raise ValueError(f"`history` must be the ObserverHistory of this controller; found {history!r}. "
                             "Create it with new_history() (simulate does so itself).")
        y = np.asarray(y, dtype=float)
        shape = (self.p,) if history.traces is None else (self.p, history.traces)
        if y.shape != shape:
            raise ValueError(f"`y` must be the {self.p} measured output(s) y_k, shape {shape}: "
                             f"ObserverPredictorFeedback reads the plant's outputs, not its state; found shape "
                             f"{y.shape}.")
        return y, history.stacked(history.estimate)[:self.n + self.history_length * self.m]

    def control(self, t: float, y: ArrayLike, history: ObserverHistory) -> NDArray[np.float64]:
        """The input ``u_k`` from the estimate in `history`; the measurement `y` corrects it at the next push.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (the law is time-invariant).
        y : array_like, shape (p,) or (p, B)
            The measurements ``y_j(t_k) = c_j^T x(t_k - Dy_j)``.
        history : ObserverHistory
            Inputs ``u_{k-1}, ...`` and the estimate; push ``u_k`` into it
            (that also steps the observer), or use :meth:`step`.

        Returns
        -------
        numpy.ndarray, shape (m,) or (m, B)

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.0], C=[[1.0]])
        >>> ctrl = linpred.ObserverPredictorFeedback(plant, [[-2.0]], dt=0.1, L=[[0.5]])
        >>> history = ctrl.new_history(estimate=[1.0])
        >>> ctrl.control(0.0, [3.0], history)
        array([-2.])
        """
        measured, data = self._data(y, history)
        out = self._stacked @ data
        history.prepare(out[self.m:] + self.observer_gain @ measured)
        return out[:self.m]

    def estimate(self, t: float, y: ArrayLike, history: ObserverHistory) -> NDArray[np.float64]:
        """The estimate of the state ``x(t_k)`` now, from the observer's estimate and the held inputs.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        y : array_like, shape (p,) or (p, B)
            The measurements (checked, not used: the estimate is that before the correction).
        history : ObserverHistory

        Returns
        -------
        numpy.ndarray, shape (n,) or (n, B)
        """
        return self.estimate_kernel @ self._data(y, history)[1]

    def predict(self, t: float, y: ArrayLike, history: ObserverHistory) -> NDArray[np.float64]:
        """Predictions ``P_i(t_k)`` of ``x(t_k + D_i)``, shape (m, n) (a batch: (m, n, B)).

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        y : array_like, shape (p,) or (p, B)
            The measurements (checked, not used).
        history : ObserverHistory

        Returns
        -------
        numpy.ndarray
        """
        return self.prediction_kernel @ self._data(y, history)[1]

    def linear_form(self) -> LinearForm:
        """The controller as the exact analyses read it: ``xi`` is the estimate, its update the observer.

        ``u_k = C_xi xi_k + sum_l H_l u_{k-l}`` (``[C_xi, H_1, ...]`` is
        ``control_kernel``) and ``xi_{k+1} = A_xi xi_k + B_w y_k + sum_l G_l
        u_{k-l}`` (``[A_xi, G_1, ...]`` is ``observer_kernel``, ``B_w`` the
        observer gain ``L``, ``G_0`` ``observer_input``); no direct term from
        ``y_k``. Any object with this method is analyzed exactly.

        Returns
        -------
        LinearForm
            Measures the outputs, ``q = n``.

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
        >>> form = linpred.ObserverPredictorFeedback(plant, [[-1.0]], dt=0.1, L=[[0.5]]).linear_form()
        >>> form.measures, form.q, form.history_length, form.B_w
        ('output', 1, 3, array([[0.5]]))
        """
        form = self.__dict__.get("_form")
        if form is not None:  # computed once: the controller is immutable
            return form
        n, m, L = self.n, self.m, self.history_length

        def lagged(kernel: NDArray[np.float64], first: NDArray[np.float64]) -> NDArray[np.float64]:
            """``[first; lag 1; ...; lag L]`` of a lag-major kernel's history columns, shape (L + 1, rows, m)."""
            history = kernel[:, n:].reshape(kernel.shape[0], L, m).transpose(1, 0, 2)
            return np.concatenate([first[None], history])

        form = LinearForm.build(self.dt, measures="output", D_w=np.zeros((m, self.p)),
                                A_xi=self.observer_kernel[:, :n], B_w=self.observer_gain,
                                G=lagged(self.observer_kernel, self.observer_input),
                                C_xi=self.control_kernel[:, :n], H=lagged(self.control_kernel, np.zeros((m, m))),
                                labels=tuple(f"{label}_hat" for label in self.model.state_labels))
        self._set(_form=form)
        return form

    def to_statespace(self) -> _control.StateSpace:
        """The controller alone as a discrete-time :class:`control.StateSpace` from ``y_k`` to ``u_k``.

        Its state is ``[xi_k; u_{k-1}; ...; u_{k-L}]`` (the estimate, then the
        held inputs lag-major, as the kernels read them); no feedthrough:
        ``u_k`` depends on ``y_k`` only through the next estimate.

        Returns
        -------
        control.StateSpace
            ``n + L m`` states, ``p`` inputs (the outputs' names), ``m``
            outputs (the inputs' names).

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
        >>> inner = linpred.ObserverPredictorFeedback(plant, [[-1.0]], dt=0.1, L=[[0.5]]).to_statespace()
        >>> inner.nstates, inner.ninputs, inner.noutputs, inner.dt
        (4, 1, 1, 0.1)
        """
        return self.linear_form().statespace(list(self.model.output_labels), list(self.model.input_labels))

    def __repr__(self) -> str:
        return f"ObserverPredictorFeedback({self.model!r}, dt={self.dt:g}, method={self.method!r})"


class ObserverHistory(StateHistory):
    """The held inputs and the estimate ``xi_k`` of an :class:`ObserverPredictorFeedback`, advanced by `push`.

    Created by :meth:`ObserverPredictorFeedback.new_history` (or by
    :func:`~linpred.simulate`). :meth:`ObserverPredictorFeedback.control <linpred.ObserverPredictorFeedback.control>`
    leaves the corrected next estimate here; :meth:`push` adds the weight of
    the input actually applied, moves the estimate on and stores the input
    (as for any controller state: ``linpred.loop.form_feedback.StateHistory``).

    Attributes
    ----------
    controller : ObserverPredictorFeedback
    estimate : numpy.ndarray, shape (n,) or (n, B)
        ``xi_k``, the estimate of ``x(t_k - observer_delay)``.
    """

    steps = "steps the observer with the measurement y_k, which control(t, y, history) receives"

    def __init__(self, controller: ObserverPredictorFeedback, past: ArrayLike, traces: int | None = None,
                 estimate: ArrayLike | None = None) -> None:
        super().__init__(past, controller.n, controller.observer_input if controller._feeds_through else None,
                         traces, estimate, name="estimate")
        self.controller = controller

    @property
    def estimate(self) -> NDArray[np.float64]:
        """``xi_k``, the estimate of ``x(t_k - observer_delay)``."""
        return self.state


def _observer_gain(F: NDArray[np.float64], G: NDArray[np.float64], C_eff: NDArray[np.float64], dt: float,
                   observer_poles: ArrayLike | None, L: ArrayLike | None, noise: tuple[object, object],
                   level: int) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """``(L, P)``: the observer gain of the chosen design, and the Kalman error covariance (None otherwise).

    `noise` is ``(noise, noise_on)`` as the user gave them.
    """
    n, p = F.shape[0], C_eff.shape[0]
    if noise[1] is not None and noise[0] is None:
        raise ValueError(f"`noise_on` = {shown(noise[1])} applies to noise=(W, V), which is not given: drop it, "
                         "or design the Kalman gain with noise=(W, V).")
    if L is not None:
        fix = (f"The observer gain has one row per state ({n}) and one column per measured output ({p}): "
               "xi_(k+1) = F xi_k + ... + L (y_k - C xi_k).")
        return real_array(L, "L", (n, p), fix=fix), None
    if observer_poles is not None:
        return _placed(F, C_eff, dt, observer_poles), None
    return _kalman(F, G, C_eff, dt, noise)


def _unobservable(F: NDArray[np.float64], C_eff: NDArray[np.float64], dt: float, func: str, stable_ok: bool) -> None:
    """Raise naming the modes of the sampled plant that the measurements do not see (unstable ones, if `stable_ok`)."""
    modes = unreachable(F.T, C_eff.T, PBH_TOL)
    if stable_ok:
        modes = modes[np.abs(modes) >= 1 - PBH_TOL]
    if modes.size:
        s = np.log(modes.astype(complex)) / dt
        kind = "undetectable (unobservable and not decaying)" if stable_ok else "unobservable"
        fix = ("Measure these modes (add an output that sees them), or remove them from the model."
               if stable_ok else "Measure these modes, or, if they decay, design with noise=(W, V), which only needs "
                                 "the unstable ones observed.")
        raise ValueError(f"ObserverPredictorFeedback ({func}): the modes s = {np.array2string(s, precision=6)} of A "
                         f"(z = {np.array2string(modes, precision=6)} of the sampled plant) are {kind} from the "
                         f"outputs C (PBH test on (F, C)): no observer gain moves them. {fix}")


def _placed(F: NDArray[np.float64], C_eff: NDArray[np.float64], dt: float,
            observer_poles: object) -> NDArray[np.float64]:
    n = F.shape[0]
    poles = np.atleast_1d(np.asarray(observer_poles))
    if poles.dtype.kind not in "iufc":
        raise TypeError(f"`observer_poles` must be real or complex numbers; found {shown(observer_poles)}.")
    if poles.ndim != 1 or poles.size != n:
        raise ValueError(f"`observer_poles` must hold one continuous-time pole per state, {n} in all; found shape "
                         f"{poles.shape}.")
    poles = poles.astype(complex)
    if not np.all(np.isfinite(poles)):
        raise ValueError(f"`observer_poles` must be finite; found {observer_poles}.")
    if np.abs(np.sort_complex(poles) - np.sort_complex(poles.conj())).max() > 1e-12 * max(np.abs(poles).max(), 1):
        raise ValueError(f"`observer_poles` must come in complex-conjugate pairs for a real gain; found "
                         f"{observer_poles}.")
    _unobservable(F, C_eff, dt, "observer_poles", stable_ok=False)
    z = np.exp(poles * dt)
    target = z.real if np.all(poles.imag == 0) else z
    placed = place(F.T, C_eff.T, target, PBH_TOL)
    if placed is None:
        multiplicity = (np.abs(z[:, None] - z[None, :]) <= 1e-12).sum(axis=1).max()
        raise ValueError(f"`observer_poles` repeats a pole {multiplicity} times, more than the rank "
                         f"{np.linalg.matrix_rank(C_eff)} of C, and no single output direction sees every mode: the "
                         "placement is not defined. Move the repeated poles apart slightly (for example by 1e-3 "
                         "relative).")
    return placed.T


def _covariance(value: ArrayLike, name: str, size: int, definite: bool, fix: str = "") -> NDArray[np.float64]:
    array = real_array(value, name, (size, size), fix=fix or f"`{name}` is a covariance: {size} x {size}.")
    scale = max(np.abs(array).max(), np.finfo(float).tiny)
    asymmetry = np.abs(array - array.T).max()
    if asymmetry > COVARIANCE_RTOL * scale:
        raise ValueError(f"`{name}` must be symmetric; found asymmetry {asymmetry:.3g} for entries up to "
                         f"{scale:.3g}. Pass (W + W.T) / 2 if the asymmetry is rounding.")
    smallest = np.linalg.eigvalsh((array + array.T) / 2).min()
    if definite and smallest <= COVARIANCE_RTOL * scale:
        raise ValueError(f"`{name}` must be positive definite (every measurement is noisy); found smallest "
                         f"eigenvalue {smallest:.3g}. A noise-free output makes the Kalman gain singular: give it "
                         "a small variance.")
    if smallest < -COVARIANCE_RTOL * scale:
        raise ValueError(f"`{name}` must be positive semidefinite (a covariance); found smallest eigenvalue "
                         f"{smallest:.3g}.")
    return (array + array.T) / 2


def _kalman(F: NDArray[np.float64], G: NDArray[np.float64], C_eff: NDArray[np.float64], dt: float,
            given: tuple[object, object]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    import control

    noise, noise_on = given
    n, m = G.shape
    if not isinstance(noise, (tuple, list)) or len(noise) != 2:
        raise ValueError(f"`noise` must be a pair (W, V): the covariance W of the process noise per sample "
                         f"(m x m on the inputs, or n x n on the state) and V of the measurement noise (p x p); "
                         f"found {type(noise).__name__}"
                         + (f" of length {len(noise)}." if isinstance(noise, (tuple, list)) else "."))
    if noise_on not in (None, "input", "state"):
        raise ValueError(f"`noise_on` must be 'input' (W per input channel, {m} x {m}), 'state' (W on the state, "
                         f"{n} x {n}) or None (read from the shape of W); found {shown(noise_on)}.")
    explicit, noise_on = noise_on is not None, noise_on or ("state" if np.shape(noise[0]) == (n, n) and n != m
                                                            else "input")
    entry = G if noise_on == "input" else np.eye(n)
    fix = (f"`W` is per input channel: the covariance of the load disturbance d_k on the m = {m} inputs (it enters "
           f"as G d_k). For process noise on the n = {n} states give W of shape ({n}, {n})"
           + (" with noise_on='state'." if n == m or explicit else ".")
           if noise_on == "input" else
           f"`W` is on the state (noise_on='state'): the covariance of the process noise on the n = {n} states. For "
           f"a load disturbance per input channel give W of shape ({m}, {m}) with noise_on='input'.")
    W = _covariance(noise[0], "W", entry.shape[1], definite=False, fix=fix)
    V = _covariance(noise[1], "V", C_eff.shape[0], definite=True)
    _unobservable(F, C_eff, dt, "noise", stable_ok=True)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            L, P, _ = control.dlqe(F, entry, C_eff, W, V)
        L, P = np.asarray(L, dtype=float), np.asarray(P, dtype=float)
    # What dlqe can raise, none of which may leave linpred: LinAlgError and ControlDimension are ValueErrors,
    # ControlArgument a TypeError; slycot's errors (when installed) are ArithmeticError, ValueError, RuntimeError.
    except (ValueError, TypeError, ArithmeticError, RuntimeError) as exc:
        raise ValueError(f"ObserverPredictorFeedback (noise): the steady-state Kalman filter does not exist "
                         f"({type(exc).__name__}: {exc}). Usually a mode on the unit circle that the disturbance "
                         "does not excite: give W a small weight on every input, or place the poles with "
                         "observer_poles=...") from None
    if not (np.all(np.isfinite(L)) and np.max(np.abs(np.linalg.eigvals(F - L @ C_eff))) < 1):
        raise ValueError("ObserverPredictorFeedback (noise): the Kalman gain does not stabilize the estimation error "
                         "(a mode on the unit circle the disturbance does not excite). Give W a small weight on "
                         "every input, or place the poles with observer_poles=...")
    return L, P
