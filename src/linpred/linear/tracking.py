"""Reference tracking: integral action in the predictor loop, and the feedforward law without it.

The tracked outputs are ``C_r x`` (``p_r <= m`` rows). Integral action
augments the plant with ``zeta' = r - C_r X`` (:func:`with_integrators`, the
plant a design function takes); the sampled controller
(:class:`TrackingFeedback`) integrates what it measures,

    zeta_{k+1} = zeta_k + dt (r_k - C_r x_k)        (or r_k - y_k, measuring outputs)

and predicts the augmented state ``[x; zeta]`` over each input delay on the
sampled augmented plant: the model's exact flow, that discrete integrator,
and ``r`` held at ``r_k`` over the horizon (delays that are all the same
fraction of ``dt`` past whole samples: on the grid where the inputs
switch). Then ``u_k = K_x P_x + K_I P_zeta`` per channel. A constant equilibrium of the loop has ``zeta_{k+1} =
zeta_k``, so ``r = C_r x`` whatever the model error and the load
(:ref:`theory-tracking`).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import check_gain, positive_scalar, read_only, real_array, shown
from ..errors import NotStabilizableError, UnstableGainWarning, outside_stacklevel
from ..loop.form import LinearForm
from ..loop._sampling import SNAP, delay_in_samples
from ..loop.form_feedback import FormFeedback, StateHistory
from ..loop.step_info import tracked_outputs
from . import kernels as _kernels
from ._flow import flow
from .controllers import PredictorFeedback
from .observer import ObserverPredictorFeedback
from .system import DelaySystem

__all__ = ["TrackingFeedback", "with_integrators", "tracked_outputs"]

#: Relative tolerance of the rank test of ``[[A, B], [C_r, 0]]`` (a transmission zero at ``s = 0``).
ZERO_TOL = 1e-9
#: What `anti_windup` may be besides a back-calculation gain.
ANTI_WINDUP = ("conditional",)


def _check_trackable(model: DelaySystem, C_r: NDArray[np.float64], labels: tuple[str, ...]) -> None:
    """Refuse tracked outputs the inputs cannot hold at an arbitrary constant setpoint, saying why."""
    n, m, p_r = model.n, model.m, C_r.shape[0]
    if p_r > m:
        raise ValueError(f"Cannot track {p_r} outputs {list(labels)} with {m} input(s): every tracked output needs "
                         f"its own input direction at steady state (p_r <= m). Track at most {m} output(s), or add "
                         "inputs.")
    system = np.block([[model.A, model.B], [C_r, np.zeros((p_r, m))]])
    singular = np.linalg.svd(system, compute_uv=False)
    scale = max(float(singular[0]), np.finfo(float).tiny)
    if singular[n + p_r - 1] <= ZERO_TOL * scale:
        raise NotStabilizableError(
            f"The tracked outputs {list(labels)} have a transmission zero at s = 0: [[A, B], [C_r, 0]] has rank "
            f"below n + p_r = {n + p_r} (smallest singular value {singular[n + p_r - 1]:.3g}, relative "
            f"{singular[n + p_r - 1] / scale:.3g}), so no constant input holds C_r x at every setpoint and the "
            "plant augmented with their integrals is not stabilizable (its mode s = 0 cannot be moved). Track other "
            "outputs, or fewer.", np.array([0.0 + 0.0j]))


def with_integrators(model: DelaySystem, outputs: Any) -> DelaySystem:
    """The plant augmented with the integrals of the tracking errors: the model a design function takes.

    ``[X; zeta]' = [[A, 0], [-C_r, 0]] [X; zeta] + [B; 0] U(t - D)`` (the
    same input delays), ``n + p_r`` states, the integrators last, named
    ``int(e_<output>)``. A gain designed on it by :func:`~linpred.place_gain`,
    :func:`~linpred.lqr_gain`, :func:`~linpred.lmi_gain` or
    :func:`~linpred.robust_gain` is ``K = [K_x, K_I]``, for
    :class:`TrackingFeedback`.

    Parameters
    ----------
    model : DelaySystem
        The plant's model.
    outputs : str, int, sequence of them, or array_like of shape (p_r, n)
        The tracked outputs: rows of ``model.C`` by label or index, or the
        matrix ``C_r``.

    Returns
    -------
    DelaySystem
        ``n + p_r`` states, the model's inputs and delays; it measures its state.

    Raises
    ------
    ValueError
        More tracked outputs than inputs.
    NotStabilizableError
        A transmission zero at ``s = 0`` (``[[A, B], [C_r, 0]]`` not of full
        row rank): the augmented pair is not stabilizable.

    Examples
    --------
    >>> import linpred
    >>> plant = linpred.DelaySystem([[0.0, 1.0], [0.0, -1.0]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]])
    >>> augmented = linpred.with_integrators(plant, 0)
    >>> augmented.n, augmented.state_labels[-1], augmented.A[2]
    (3, 'int(e_y[0])', array([-1., -0., 0.]))
    >>> K = linpred.place_gain(augmented, [-1.0, -1.5, -2.0])
    >>> K.shape
    (1, 3)
    """
    if not isinstance(model, DelaySystem):
        raise TypeError(f"`model` must be a linpred.DelaySystem; found {type(model).__name__}.")
    C_r, labels, _ = tracked_outputs(model, outputs)
    _check_trackable(model, C_r, labels)
    n, m, p_r = model.n, model.m, C_r.shape[0]
    A = np.block([[model.A, np.zeros((n, p_r))], [-C_r, np.zeros((p_r, p_r))]])
    B = np.vstack([model.B, np.zeros((p_r, m))])
    return DelaySystem(A, B, model.delays, states=model.state_labels + tuple(f"int(e_{label})" for label in labels),
                       inputs=model.input_labels)


def _feedforward(model: DelaySystem, C_r: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(N_x, N_u)``: the least-norm steady state ``A N_x + B N_u = 0``, ``C_r N_x = I``."""
    n, m, p_r = model.n, model.m, C_r.shape[0]
    system = np.block([[model.A, model.B], [C_r, np.zeros((p_r, m))]])
    solution = np.linalg.lstsq(system, np.vstack([np.zeros((n, p_r)), np.eye(p_r)]), rcond=None)[0]
    return solution[:n], solution[n:]


def _lagged(kernel: NDArray[np.float64], width: int, m: int, length: int,
            first: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """``[first; lag 1; ...; lag length]`` of a kernel whose history columns start at `width`, (length + 1, rows, m)."""
    history = np.zeros((kernel.shape[0], length * m))
    given = kernel[:, width:]
    history[:, :given.shape[1]] = given
    lags = history.reshape(kernel.shape[0], length, m).transpose(1, 0, 2)
    return np.concatenate([np.zeros((1, kernel.shape[0], m)) if first is None else first[None], lags])


def _limits(saturation: Any, m: int) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``(lo, hi)`` per channel from `saturation` (a bound ``u_max``, or a pair ``(u_min, u_max)``), or None."""
    if saturation is None:
        return None
    pair = isinstance(saturation, (tuple, list)) and len(saturation) == 2
    fix = (f"Give u_max (a number or {m} numbers: |u_i| <= u_max_i) or a pair (u_min, u_max), each a number or {m} "
           "numbers.")
    lo, hi = saturation if pair else (None, saturation)
    hi = np.broadcast_to(real_array(hi, "saturation", () if np.ndim(hi) == 0 else (m,), fix=fix), (m,)).copy()
    lo = -hi if lo is None else np.broadcast_to(
        real_array(lo, "saturation", () if np.ndim(lo) == 0 else (m,), fix=fix), (m,)).copy()
    if np.any(~(lo < hi)):
        i = int(np.flatnonzero(~(lo < hi))[0])
        raise ValueError(f"`saturation` must have u_min < u_max on every channel; channel {i} has u_min = {lo[i]:g}, "
                         f"u_max = {hi[i]:g}. {fix}")
    return read_only(lo), read_only(hi)


class TrackingFeedback(FormFeedback):
    """Predictor feedback that tracks a reference: integral action on the measured error, or feedforward.

    With integral action (``integral=True``, the default) the controller
    keeps ``zeta``, the discrete integral of the measured tracking error,
    ``zeta_{k+1} = zeta_k + dt (r_k - C_r x_k)`` (``r_k - y_k`` of the
    tracked rows when it measures outputs), and applies
    ``u_k = K_x P_x(t_k) + K_I P_zeta(t_k)``: the prediction of ``[x; zeta]``
    over each channel's delay on the sampled augmented plant (the model's
    exact flow, that discrete integrator, ``r`` held at ``r_k`` over the
    horizon, and the other channels' future inputs by their laws). Matched,
    after the delays the loop is the sampled augmented plant under ``K``;
    with any model error and any constant load that the loop tolerates, the
    steady state has ``C_r x = r`` (:ref:`theory-tracking`). Design ``K``
    on :func:`with_integrators`. Delays (plus the sensor delay, measuring
    outputs) must be whole multiples of `dt`, or, measuring the state, all
    the same fraction ``f`` of `dt` past whole samples, ``D_i = (w_i + f)
    dt`` (one input channel always is): the inputs then switch on the grid
    ``t_j + f dt``, and on it ``[X(t_j + f dt); zeta_{j+1}]`` is a sampled
    augmented plant, ``F_a = [[F, 0], [-dt C_r F_(1-f), I]]``, ``G_a = [G;
    -dt C_r G_(1-f)]`` (``F_(1-f), G_(1-f)`` the flow over the rest of the
    step, to the sample the integrator reads); the prediction is exact on it
    and ``P_i(t_k) = [X(t_k + D_i); zeta_{k + w_i + 1}]``. Channels whose
    delays have different fractions switch at different instants within a
    sample, which no sampled augmented plant describes: refused.

    Without integral action (``integral=False``) ``K`` is ``(m, n)`` and the
    law is the predictor in the coordinates of the steady state,
    ``u_k = N_u r_k + kernel @ [x_k - N_x r_k; u_{k-1} - N_u r_k; ...]``
    with ``A N_x + B N_u = 0``, ``C_r N_x = I`` (least norm when ``p_r <
    m``): exact, zero error for a matched model and no load. It has no
    integrator, so a constant load ``d`` leaves an offset: the fixed point
    of ``z = M z + E d + R r`` of the lifted loop
    (:func:`~linpred.lifted_loop`), in general not zero, and so does a
    model error (the steady state uses the model's ``N_x, N_u``).

    Saturated actuators: with `saturation` the controller returns
    ``sat(v_k)``, the law's value ``v_k`` clipped to the limits, and that
    applied input is what the history holds, so the predictor uses the
    inputs actually sent. `anti_windup` then keeps the integrators from
    winding up while an input is at its limit:

    - a number ``k_aw > 0`` (1/s): back-calculation,
      ``zeta_{k+1} += dt k_aw K_I^+ (sat(v_k) - v_k)`` (``K_I^+`` the
      pseudo-inverse), which pulls the integral term ``K_I zeta`` back
      toward the limit with time constant ``1 / k_aw`` (the classical PI
      back-calculation for one channel);
    - ``"conditional"``: conditional integration, ``zeta`` frozen at every
      sample where some input is at its limit.

    For a step from rest either keeps the overshoot at about that of the
    unsaturated loop (within 2 percentage points in the tests' example),
    whereas without anti-windup the integrator charges while the input is
    at its limit: the response overshoots (23% there), or an unstable plant
    runs away (notebook 9). Saturation makes the loop nonlinear: it runs in
    :func:`~linpred.simulate` only, and :meth:`linear_form` (which every
    exact analysis reads) is the unsaturated loop.

    Parameters
    ----------
    model : DelaySystem
        The model the predictor (and the observer) is built on.
    K : array_like, shape (m, n + p_r), or (m, n) with ``integral=False``
        ``[K_x, K_I]``, from a design on ``with_integrators(model, outputs)``.
    dt : float
        Sample period.
    outputs : str, int, sequence of them, or array_like of shape (p_r, n)
        The tracked outputs: rows of ``model.C`` by label or index, or
        ``C_r`` (state feedback only).
    measures : {"state", "output"}, optional
        ``"output"``: an observer estimates the state from the delayed
        measurements (as :class:`~linpred.ObserverPredictorFeedback`, with
        one of `observer_poles`, `L`, `noise`), and the integrators
        integrate ``r_k - y_k`` of the tracked rows, which must have the
        largest sensor delay.
    integral : bool, optional
        Integral action (default) or the feedforward law.
    saturation : float, array_like or pair, optional
        Actuator limits: ``u_max`` (``|u_i| <= u_max_i``) or ``(u_min, u_max)``.
    anti_windup : float or "conditional", optional
        With `saturation` and integral action: the back-calculation gain
        ``k_aw`` or conditional integration (default: none, the integrators
        wind up).
    observer_poles, L, noise : optional
        The observer, with ``measures="output"`` (see
        :class:`~linpred.ObserverPredictorFeedback`).

    Attributes
    ----------
    model : DelaySystem
    gain : numpy.ndarray
        ``K``.
    tracked_outputs : numpy.ndarray, shape (p_r, n)
        ``C_r``; ``run.tracking_error`` is ``r - C_r x``.
    output_names : tuple of str
    integral : bool
    saturation : tuple of numpy.ndarray or None
        ``(u_min, u_max)`` per channel.
    anti_windup : float, str or None
    N_x, N_u : numpy.ndarray
        The steady state per unit reference, ``(n, p_r)`` and ``(m, p_r)``.
    augmented : tuple of numpy.ndarray
        ``(F_a, G_a)``, the sampled augmented plant ``[x; zeta]_{k+1} = F_a
        [x; zeta]_k + G_a u(delayed) + [0; dt I] r_k`` (with integral action;
        with fractional delays the pair on the shifted grid, above).
    control_kernel : numpy.ndarray
        ``u_k = control_kernel @ [xi_k; w_k; r_k; u_{k-1}; ...]`` before saturation (the form's).
    prediction_kernel : numpy.ndarray, shape (m, n + p_r, q + p_w + p_r + L m), or None
        ``[P_x; P_zeta]_i(t_k) = prediction_kernel[i] @ [xi_k; w_k; r_k;
        u_{k-1}; ...]``, the predictions ``u_k`` applies ``K`` to (None
        without integral action); :func:`~linpred.simulate` records them as
        ``run.predictions``, shape (m, n + p_r, N + 1).
    prediction_labels : tuple of str or None
        What each row of a prediction is: the model's states, then ``int(e_<output>)``.

    Examples
    --------
    A delayed double integrator's position held at 1 against a load:

    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2], C=[[1.0, 0.0]])
    >>> K = linpred.place_gain(linpred.with_integrators(plant, 0), [-1.0, -1.5, -2.0])
    >>> ctrl = linpred.TrackingFeedback(plant, K, dt=0.05, outputs=0)
    >>> run = linpred.simulate(plant, ctrl, [0.0, 0.0], T=30.0, reference=1.0, disturbance=lambda t: [0.3])
    >>> bool(abs(run.tracking_error[0, -1]) < 1e-6)
    True
    >>> ctrl.linear_form().q  # the integrator is the controller's state
    1
    """

    model: DelaySystem
    gain: NDArray[np.float64]
    tracked_outputs: NDArray[np.float64]
    output_names: tuple[str, ...]
    integral: bool
    saturation: tuple[NDArray[np.float64], NDArray[np.float64]] | None
    anti_windup: float | str | None
    N_x: NDArray[np.float64]
    N_u: NDArray[np.float64]
    augmented: tuple[NDArray[np.float64], NDArray[np.float64]] | None
    control_kernel: NDArray[np.float64]
    prediction_kernel: NDArray[np.float64] | None
    prediction_labels: tuple[str, ...] | None
    _integrators: slice
    _back: NDArray[np.float64] | None

    def __init__(self, model: DelaySystem, K: ArrayLike, dt: float, *, outputs: Any, measures: str = "state",
                 integral: bool = True, saturation: Any = None, anti_windup: float | str | None = None,
                 observer_poles: ArrayLike | None = None, L: ArrayLike | None = None,
                 noise: tuple[ArrayLike, ArrayLike] | None = None) -> None:
        if not isinstance(model, DelaySystem) or model.time_varying:
            raise TypeError(f"`model` must be a linpred.DelaySystem with constant delays; found {model!r:.80}.")
        if measures not in ("state", "output"):
            raise ValueError(f"`measures` must be 'state' or 'output'; found {measures!r}.")
        observer = {"observer_poles": observer_poles, "L": L, "noise": noise}
        if measures == "state" and any(value is not None for value in observer.values()):
            given = [name for name, value in observer.items() if value is not None]
            raise ValueError(f"`{given[0]}` designs an observer, which only measures='output' uses; leave it out, or "
                             "pass measures='output'.")
        if not isinstance(integral, (bool, np.bool_)):  # integral="no" is truthy: integral action by mistake
            raise TypeError(f"`integral` must be True (integral action) or False (the feedforward law); found "
                            f"{shown(integral)} of type {type(integral).__name__}.")
        dt = positive_scalar(dt, "dt")
        C_r, names, rows = tracked_outputs(model, outputs)
        if measures == "output" and rows is None:
            raise ValueError("With measures='output' the tracked outputs must be measured: name rows of the model's "
                             f"C by label or index (its outputs are {list(model.output_labels)}), not a matrix C_r.")
        _check_trackable(model, C_r, names)
        n, m, p_r = model.n, model.m, C_r.shape[0]
        if integral and np.shape(K) == (m, n):
            raise ValueError(f"`K` has shape ({m}, {n}), a gain on the state alone; integral action needs K = [K_x, "
                             f"K_I] of shape ({m}, {n + p_r}), designed on linpred.with_integrators(model, outputs). "
                             "For the feedforward law without integrators pass integral=False.")
        K = check_gain(K, n + (p_r if integral else 0), m)
        limits = _limits(saturation, m)
        if anti_windup is not None:
            if limits is None or not integral:
                why = "no `saturation` is given" if limits is None else "integral=False has no integrator"
                raise ValueError(f"`anti_windup` acts on the integrators while an input saturates, but {why}. Leave "
                                 "it out, or give the actuator limits with saturation=... and integral action.")
            if isinstance(anti_windup, str):
                if anti_windup not in ANTI_WINDUP:
                    raise ValueError(f"`anti_windup` must be a back-calculation gain k_aw > 0 (1/s) or "
                                     f"'conditional'; found {anti_windup!r}.")
            else:
                anti_windup = positive_scalar(anti_windup, "anti_windup")
        N_x, N_u = _feedforward(model, C_r)
        prediction: NDArray[np.float64] | None = None
        if integral:
            form, augmented, prediction = _integral_form(model, K, dt, C_r, rows, names, measures, observer)
            integrators = slice(form.q - p_r, form.q)
            back = np.linalg.pinv(K[:, n:]) * dt * anti_windup if isinstance(anti_windup, float) else None
        else:
            form, augmented = _feedforward_form(model, K, dt, N_x, N_u, measures, observer), None
            integrators, back = slice(0, 0), None
        super().__init__(form)
        self._set(model=model, gain=read_only(K), tracked_outputs=read_only(C_r), output_names=names,
                  integral=bool(integral), saturation=limits, anti_windup=anti_windup, N_x=read_only(N_x),
                  N_u=read_only(N_u), augmented=augmented, control_kernel=self._maps[:m], _integrators=integrators,
                  _back=back, prediction_kernel=None if prediction is None else read_only(prediction),
                  prediction_labels=model.state_labels + tuple(f"int(e_{name})" for name in names) if integral
                  else None)

    @property
    def predicts(self) -> bool:
        """Whether it predicts: with integral action (``run.predictions`` holds ``[P_x; P_zeta]`` per channel)."""
        return self.prediction_kernel is not None

    def predict(self, t: float, w: ArrayLike, history: StateHistory, r: ArrayLike | None = None
                ) -> NDArray[np.float64]:
        """The predictions ``[P_x; P_zeta]`` of every channel at ``t_k``, what ``u_k`` applies ``K`` to.

        Row ``i`` is the prediction of the augmented state ``[x; zeta]`` at
        ``t_k + D_i`` on the sampled augmented plant (``r`` held at ``r_k``).
        Matched, with no load and a constant reference, it is the realized
        ``x_{k + d_i}`` and the integrator ``zeta_{k + d_i}`` (fractional
        delays ``(w_i + f) dt``: ``X(t_k + D_i)`` and ``zeta_{k + w_i + 1}``); measuring
        outputs ``l`` samples late, ``zeta`` integrates ``r - y`` and its
        prediction is the integral up to ``x(t_k + D_i)``, the value the
        integrator reaches ``l`` samples later, ``zeta_{k + d_i + l}``.
        Call it with the data of the sample before its input is pushed (as
        :func:`~linpred.simulate` does, recording it as ``run.predictions``).

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        w : array_like, shape (p_w,) or (p_w, B)
            The state ``x_k``, or the measured outputs ``y_k``.
        history : StateHistory
            The controller's history at ``t_k`` (its state ``xi_k`` and the held inputs).
        r : array_like, shape (p_r,) or (p_r, B), optional
            The reference ``r_k`` (default zero).

        Returns
        -------
        numpy.ndarray, shape (m, n + p_r) or (m, n + p_r, B)
            Per channel, the plant's states then the integrators (``prediction_labels``).

        Raises
        ------
        ValueError
            For the feedforward law (``integral=False``), which does not predict here.

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.1])
        >>> ctrl = linpred.TrackingFeedback(plant, [[-2.0, 3.0]], 0.05, outputs=0)
        >>> ctrl.predict(0.0, [1.0], ctrl.new_history(), [0.0])  # x stays 1; zeta falls by 2 dt x
        array([[ 1. , -0.1]])
        """
        if self.prediction_kernel is None:
            raise ValueError("TrackingFeedback with integral=False does not predict here (it is a PredictorFeedback "
                             "in the coordinates of the steady state); only integral action records predictions.")
        return np.asarray(self.prediction_kernel @ self._data(w, history, r))

    def control(self, t: float, w: ArrayLike, history: StateHistory, r: ArrayLike | None = None) -> NDArray[np.float64]:
        """The applied input ``u_k = sat(v_k)``; the next state waits in `history` for the push of ``u_k``.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        w : array_like, shape (p_w,) or (p_w, B)
            The state ``x_k``, or the measured outputs ``y_k``.
        history : StateHistory
            From :meth:`new_history` (``simulate`` makes it).
        r : array_like, shape (p_r,) or (p_r, B), optional
            The reference ``r_k`` (default zero).

        Returns
        -------
        numpy.ndarray, shape (m,) or (m, B)

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.1])
        >>> ctrl = linpred.TrackingFeedback(plant, [[-2.0, 10.0]], 0.1, outputs=0, saturation=0.5)
        >>> ctrl.control(0.0, [0.0], ctrl.new_history(), [1.0])  # the law asks for more than the limit
        array([0.5])
        """
        v = super().control(t, w, history, r)
        if self.saturation is None:
            return v
        lo, hi = self.saturation
        batch = (slice(None),) + (None,) * (v.ndim - 1)
        u = np.clip(v, lo[batch], hi[batch])
        if self.anti_windup is not None:
            upcoming = history.upcoming.copy()
            part = self._integrators
            if self._back is not None:
                upcoming[part] += self._back @ (u - v)
            else:
                held = np.any(u != v, axis=0)
                upcoming[part] = np.where(held, history.state[part], upcoming[part])
            history.prepare(upcoming)
        return u

    def __repr__(self) -> str:
        kind = "integral" if self.integral else "feedforward"
        return (f"TrackingFeedback({self.model!r}, outputs={list(self.output_names)}, dt={self.dt:g}, {kind}, "
                f"measures={self.measures!r})")


def _steps(delays: NDArray[np.float64], dt: float, what: str, measures: str) -> tuple[NDArray[np.int_], float]:
    """``(whole, f)``: the delays are ``(whole_i + f) dt`` with one fraction ``f`` in ``[0, 1)``, or the error."""
    tau, whole, frac = delay_in_samples(delays, dt, what)
    f = float(frac[0]) if frac.size else 0.0
    if np.all(np.abs(frac - f) <= SNAP * np.maximum(tau, 1.0)):
        if f == 0 or measures == "state":
            return whole, f
        raise ValueError(f"Integral action with an observer needs input plus sensor delays that are whole multiples "
                         f"of `dt`; channel 0's is {delays[0]:.10g} = {tau[0]:.10g} samples of dt={dt:.10g}. Use a "
                         "dt that divides every delay, measure the state, or integral=False (feedforward, any delay).")
    i = int(np.flatnonzero(np.abs(frac - f) > SNAP * np.maximum(tau, 1.0))[0])
    raise ValueError(f"Integral action predicts the sampled augmented plant sample by sample, which needs every {what} "
                     f"to be the same fraction of `dt` past a whole number of samples (the inputs then switch on one "
                     f"grid, shifted from the samples); channel 0's is {tau[0]:.10g} samples of dt={dt:.10g}, channel "
                     f"{i}'s {tau[i]:.10g}. Use a dt that divides every delay (or their differences), or "
                     "integral=False (feedforward, any delay).")


def _shifted(kernels: NDArray[np.float64], F_f: NDArray[np.float64], G_f: NDArray[np.float64],
             C_r: NDArray[np.float64], dt: float, whole: NDArray[np.int_], n: int) -> NDArray[np.float64]:
    """The kernels on the shifted grid, read from ``[x_k; zeta_k; r_k; u_{k-1}; ...; u_{k-L-1}]``.

    `kernels` (m, size, size + L m) predict from the shifted state ``[X(t_k + f dt); zeta_{k+1}; r_k]`` and
    ``u_{k-1}, ..., u_{k-L}``; that state is ``X(t_k + f dt) = F_f x_k + sum_c G_f[:, c] u_{k - w_c - 1, c}``
    (the input acting on ``[t_k, t_k + f dt)``), ``zeta_{k+1} = zeta_k + dt (r_k - C_r x_k)``, ``r_k``.
    """
    m, size, width = kernels.shape
    p_r = C_r.shape[0]
    length = (width - size) // m
    wider = size + (length + 1) * m
    T = np.zeros((width, wider))
    T[:n, :n] = F_f
    for c in range(m):
        T[:n, size + int(whole[c]) * m + c] += G_f[:, c]
    T[n:n + p_r, :n] = -dt * C_r
    T[n:n + p_r, n:n + p_r] = np.eye(p_r)
    T[n:n + p_r, n + p_r:size] = dt * np.eye(p_r)
    T[n + p_r:size, n + p_r:size] = np.eye(p_r)
    T[size:, size:width] = np.eye(width - size)
    return np.asarray(kernels @ T)


def _integral_form(model: DelaySystem, K: NDArray[np.float64], dt: float, C_r: NDArray[np.float64],
                   rows: list[int] | None, names: tuple[str, ...], measures: str, observer: dict[str, Any]
                   ) -> tuple[LinearForm, tuple[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]:
    """The form of the integral predictor, the sampled augmented pair ``(F_a, G_a)`` and the prediction kernel."""
    n, m, p_r = model.n, model.m, C_r.shape[0]
    lag = 0.0
    if measures == "output":
        lag = float(model.output_delays.max())
        assert rows is not None  # checked by the caller
        early = [names[i] for i, row in enumerate(rows) if model.output_delays[row] != lag]
        if early:
            raise ValueError(f"With measures='output' the integrators integrate r_k - y_k, so every tracked output "
                             f"must be measured at the oldest instant the observer estimates (sensor delay {lag:g}); "
                             f"{early} are measured sooner. Track outputs with the largest sensor delay, or measure "
                             "the state.")
    steps, f = _steps(model.delays + lag, dt, "input delay" if measures == "state" else "input plus sensor delay",
                      measures)
    warn_if_unstable(model, K, C_r)
    F, G = flow(model.A, model.B, dt)
    size = n + 2 * p_r  # [x; zeta; r]: the reference is a constant state of the prediction
    F_s = np.zeros((size, size))
    F_s[:n, :n] = F
    F_s[n:n + p_r, :n] = -dt * C_r
    F_s[n:n + p_r, n:n + p_r] = np.eye(p_r)
    F_s[n:n + p_r, n + p_r:] = dt * np.eye(p_r)
    F_s[n + p_r:, n + p_r:] = np.eye(p_r)
    G_s = np.vstack([G, np.zeros((2 * p_r, m))])
    if f > 0:  # on the grid t_j + f dt where the inputs switch: [X(t_j + f dt); zeta_{j+1}], X(t_{j+1}) inside the step
        F_rest, G_rest = flow(model.A, model.B, (1 - f) * dt)
        F_s[n:n + p_r, :n] = -dt * C_r @ F_rest
        G_s[n:n + p_r] = -dt * C_r @ G_rest
    K_s = np.hstack([K, np.zeros((m, p_r))])
    with np.errstate(over="ignore", invalid="ignore"):
        kernels, _ = _kernels.discrete_kernel(F_s, G_s, K_s, steps, model.order)
        if f > 0:
            kernels = _shifted(kernels, *flow(model.A, model.B, f * dt), C_r, dt, steps, n)
        law = np.einsum("in,inw->iw", K_s, kernels)  # (m, size + L m)
    if not np.all(np.isfinite(law)):
        raise ValueError(f"TrackingFeedback: the prediction over the delays {model.delays + lag} overflows floating "
                         "point (the model's unstable modes grow too much over the horizon). Use shorter delays.")
    x, zeta, ref = slice(0, n), slice(n, n + p_r), slice(n + p_r, size)
    length = (kernels.shape[2] - size) // m
    augmented = (read_only(F_s[:n + p_r, :n + p_r].copy()), read_only(G_s[:n + p_r].copy()))
    if measures == "state":
        form = LinearForm.build(dt, D_w=law[:, x], C_xi=law[:, zeta], D_r=law[:, ref],
                                H=_lagged(law, size, m, length), A_xi=np.eye(p_r), B_w=-dt * C_r,
                                B_r=dt * np.eye(p_r), labels=tuple(f"int(e_{name})" for name in names))
        return form, augmented, _prediction_kernel(kernels[:, :n + p_r], form, [zeta], [x], ref, size)
    with warnings.catch_warnings():  # only its observer is used: its predictor's gain K_x need not be Hurwitz
        warnings.filterwarnings("ignore", message="A \\+ B K is not Hurwitz", category=UnstableGainWarning)
        estimator = ObserverPredictorFeedback(model, K[:, :n], dt, **observer)
    length = max(length, estimator.history_length)
    selection = np.zeros((p_r, model.p))
    selection[np.arange(p_r), rows] = 1.0
    obs_A = estimator.observer_kernel[:, :n]
    form = LinearForm.build(
        dt, measures="output", D_w=np.zeros((m, model.p)), C_xi=np.hstack([law[:, x], law[:, zeta]]),
        D_r=law[:, ref], H=_lagged(law, size, m, length),
        A_xi=np.block([[obs_A, np.zeros((n, p_r))], [np.zeros((p_r, n)), np.eye(p_r)]]),
        B_w=np.vstack([estimator.observer_gain, -dt * selection]),
        B_r=np.vstack([np.zeros((n, p_r)), dt * np.eye(p_r)]),
        G=np.concatenate([_lagged(estimator.observer_kernel, n, m, length, estimator.observer_input),
                          np.zeros((length + 1, p_r, m))], axis=1),
        labels=tuple(f"{label}_hat" for label in model.state_labels) + tuple(f"int(e_{name})" for name in names))
    return form, augmented, _prediction_kernel(kernels[:, :n + p_r], form, [x, zeta], [], ref, size)


def _prediction_kernel(kernels: NDArray[np.float64], form: LinearForm, state: list[slice], measured: list[slice],
                       ref: slice, width: int) -> NDArray[np.float64]:
    """The predictions ``[P_x; P_zeta]`` as a map of the form's data ``[xi_k; w_k; r_k; u_{k-1}; ...]``.

    `kernels` (m, n + p_r, width + L m) act on ``[x; zeta; r; u_{k-1}; ...]``; `state` and `measured` are
    their columns that ``xi_k`` and ``w_k`` hold, in order.
    """
    m, rows = kernels.shape[:2]
    history = kernels[:, :, width:]
    total = form.q + form.p_w + form.p_r + form.history_length * m
    out = np.zeros((m, rows, total))
    out[:, :, :form.q] = np.concatenate([kernels[:, :, part] for part in state], axis=2)
    if measured:
        out[:, :, form.q:form.q + form.p_w] = np.concatenate([kernels[:, :, part] for part in measured], axis=2)
    start = form.q + form.p_w
    out[:, :, start:start + form.p_r] = kernels[:, :, ref]
    out[:, :, start + form.p_r:start + form.p_r + history.shape[2]] = history
    return out


def warn_if_unstable(model: DelaySystem, K: NDArray[np.float64], C_r: NDArray[np.float64]) -> None:
    """Warn with UnstableGainWarning when ``K`` does not stabilize the continuous augmented plant."""
    n, p_r = model.n, C_r.shape[0]
    A = np.block([[model.A, np.zeros((n, p_r))], [-C_r, np.zeros((p_r, p_r))]])
    B = np.vstack([model.B, np.zeros((p_r, model.m))])
    abscissa = np.linalg.eigvals(A + B @ K).real.max()
    if abscissa >= 0:
        warnings.warn(f"TrackingFeedback: A_a + B_a K of the plant augmented with the integrators is not Hurwitz "
                      f"(spectral abscissa {abscissa:.4g} >= 0): the tracking loop will not settle. Design K = [K_x, "
                      "K_I] on linpred.with_integrators(model, outputs).", UnstableGainWarning,
                      stacklevel=outside_stacklevel())


def _feedforward_form(model: DelaySystem, K: NDArray[np.float64], dt: float, N_x: NDArray[np.float64],
                      N_u: NDArray[np.float64], measures: str, observer: dict[str, Any]) -> LinearForm:
    """The predictor (or observer-predictor) form with ``D_r = N_u - kernel_x N_x - sum_l H_l N_u``."""
    if measures == "state":
        whole = np.all(delay_in_samples(model.delays, dt)[2] == 0)
        base = PredictorFeedback(model, K, dt, method="discrete" if whole else "continuous").linear_form()
        direct = base.D_w
    else:
        base = ObserverPredictorFeedback(model, K, dt, **observer).linear_form()
        direct = base.C_xi  # the estimate of the (delayed) state, N_x r at the steady state
    D_r = N_u - direct @ N_x - np.einsum("lij,jr->ir", base.H[1:], N_u)
    return LinearForm.build(dt, measures=base.measures, D_w=base.D_w, A_xi=base.A_xi, B_w=base.B_w,
                            B_r=np.zeros((base.q, N_u.shape[1])), G=base.G, C_xi=base.C_xi, D_r=D_r, H=base.H,
                            labels=base.labels)
