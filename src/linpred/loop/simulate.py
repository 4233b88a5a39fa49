"""One entry point for every closed loop: ``simulate(plant, controller, x0, T)``.

The loop layer knows neither plant family. The plant says how it advances
over one sample period (``plant.sampled(dt)``: the exact step of a
:class:`~linpred.DelaySystem`, RK4 on the pieces of a
:class:`~linpred.nonlinear.NonlinearDelaySystem`), and the controller is
anything with the :class:`~linpred.loop.Controller` contract; the loop calls the
controller's ``control`` and the plant's ``advance`` (:mod:`._generic`),
unless the plant family has a fast path for that controller
(``sampled.runner(controller)``). Everything else is shared and lives here:
the argument checks, the input history before ``t = 0``, the disturbance,
what a divergence does, and the result.
"""

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import positive_integer, positive_scalar, real_array, shown
from ..errors import DivergenceWarning, SimulationDivergedError
from . import _generic
from ._sampling import sample_count
from .form_feedback import as_controller
from .history import initial_history
from .protocol import check_controller, measures_outputs, sample_period
from .result import SimulationResult, diverged_traces

__all__ = ["simulate"]

#: What ``on_divergence`` may ask for.
POLICIES = ("warn", "raise", "ignore")


def simulate(plant: Any, controller: Any, x0: ArrayLike, T: float, dt: float | None = None, *,
             u_history: Any = None, disturbance: ArrayLike | Callable[[float], ArrayLike] | None = None,
             on_divergence: str = "warn", substeps: int = 1, label: str | None = None,
             measurement_noise: ArrayLike | Callable[[float], ArrayLike] | None = None,
             x_history: Callable[[float], ArrayLike] | None = None,
             initial_estimate: ArrayLike | None = None,
             reference: ArrayLike | Callable[[float], ArrayLike] | None = None) -> SimulationResult:
    """Closed loop of a delayed plant and a sampled controller.

    The controller runs every `dt` and its output is held (zero-order
    hold); channel ``i`` reaches the plant ``D_i`` later. A linear plant is
    integrated exactly between samples (block matrix exponentials, computed
    once), including delays that are not multiples of `dt`, where the step
    is split at the instant the delayed input switches. A nonlinear plant
    is integrated by the classical fourth-order Runge-Kutta scheme (global
    error ``O(h^4)``, ``h = dt / substeps``) on the same pieces. The plant
    and the controller's model are separate, so a controller built for one
    model can drive a plant with other matrices, functions or delays.

    Parameters
    ----------
    plant : DelaySystem or NonlinearDelaySystem
        The simulated plant.
    controller : Controller
        A sampled controller for this kind of plant: linear
        (:class:`~linpred.PredictorFeedback`, :class:`~linpred.NominalFeedback`,
        :func:`~linpred.from_control`'s) or nonlinear (:mod:`linpred.nonlinear`),
        with the plant's dimensions. An object with only ``linear_form()``
        (no ``control``) runs as its :class:`~linpred.loop.FormFeedback`.
    x0 : array_like, shape (n,) or (n, B)
        Initial state, or ``B`` initial states run as one batch: the result's
        arrays then carry a trace axis, ``x`` (n, B, N + 1), ``u``
        (m, B, N + 1), predictions (m, n, B, N + 1). A linear batch whose
        traces share the history and the disturbance is composed exactly from
        ``n + 1`` runs (superposition: cost about ``n + 1`` runs whatever
        ``B``); with a history or a disturbance per trace the loop runs on
        ``(., B)`` blocks (cost about ``B`` runs for long histories).
        Nonlinear batches call ``f`` and the laws on arrays (see
        :class:`~linpred.nonlinear.NonlinearDelaySystem`).
    T : float
        Final time (>= 0); the run covers the samples ``k dt <= T``.
    dt : float, optional
        Sample period (> 0). Default: the controller's; required for a
        nominal law built without one.
    u_history : None, array_like of shape (m, L) or sequence of length m, optional
        Inputs before ``t = 0``: an array of held samples in lag order
        (column ``l - 1`` is ``u_{-l}``, as in ``SimulationResult.u_past``),
        or per channel a constant or a callable ``theta -> U_i(theta)``,
        sampled at ``theta = -l dt`` and held. Default: zeros. A batch takes
        one history for all traces, or an (m, B, L) array, one per trace.
    disturbance : array_like of shape (m, N + 1) or (m, B, N + 1), or callable, optional
        Load disturbance at the plant's input, after the delay line:
        ``X' = A X + sum_i b_i (U_i(t - D_i) + d_i(t))`` (a nonlinear ``f``
        receives ``u + d``). An array holds ``d(t_k)`` per sample, held over
        the step; a callable ``t -> d(t)`` (shape (m,)) is sampled at
        ``t_k`` (it may return (m, B) in a batch). The controller does not
        see it.
    on_divergence : {"warn", "raise", "ignore"}, optional
        What a run that leaves the floating-point range does: it always stops
        at the last finite sample with ``status == "diverged"``; "warn"
        (default) also issues a :class:`~linpred.errors.DivergenceWarning`,
        "raise" raises :class:`~linpred.errors.SimulationDivergedError`
        (holding the result).
    substeps : int, optional
        RK4 steps per piece of a sample period, nonlinear plants only
        (default 1; a linear plant is integrated exactly and refuses others).
    label : str, optional
        A name for the run, kept in the result.
    measurement_noise : array_like of shape (p, N + 1) or (p, B, N + 1), or callable, optional
        Output-feedback controllers only (``measures = "output"``, such as
        :class:`~linpred.ObserverPredictorFeedback`): noise added to the
        measurements ``y_j(t_k) = c_j^T x(t_k - Dy_j)`` that the controller
        receives. An array holds ``v(t_k)`` per sample; a callable
        ``t -> v(t)`` (shape (p,), or (p, B) in a batch) is sampled at ``t_k``.
    x_history : callable, optional
        Output-feedback controllers only: the plant's state before
        ``t = 0``, ``theta -> x(theta)`` (shape (n,), or (n, B) in a batch),
        which a delayed sensor still measures after ``t = 0``. Default: the
        state held at `x0`.
    initial_estimate : array_like of shape (n,) or (n, B), optional
        For a controller that estimates the state: its estimate at the
        start (for :class:`~linpred.ObserverPredictorFeedback`, of the state
        ``x(-max_j Dy_j)`` at its oldest measured instant; default zeros).
    reference : float, array_like of shape (p_r,), (p_r, N + 1) or (p_r, B, N + 1), or callable, optional
        For a controller that reads a reference (``p_r > 0``, such as
        :func:`~linpred.from_control`'s ``u = C(z) (r - y)``): ``r_k``, a
        constant, one value per sample, or a callable ``t -> r(t)`` sampled
        at ``t_k``; its ``control(t, w, history, r)`` receives it. Default:
        zero (and a 3-argument ``control`` is called as always).

    Returns
    -------
    SimulationResult
        Knows its `system` and `controller`; ``predictions`` when the
        controller predicts; ``y`` (the measurements it received) and
        ``estimates`` (its estimate of ``x(t_k)``) for an output-feedback
        controller; ``r``, the reference samples (None without one).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.05)
    >>> run = linpred.simulate(sys, ctrl, [1.0], T=3.0)
    >>> run.x.shape, run.u.shape, run.predictions.shape
    ((1, 61), (1, 61), (1, 1, 61))
    >>> bool(np.isclose(run.predictions[0, 0, 0], run.x[0, 10]))  # P(0) = x(D)
    True

    The same call runs a nonlinear plant:

    >>> from linpred.examples import unicycle
    >>> from linpred import nonlinear as nl
    >>> case = unicycle()
    >>> run = linpred.simulate(case.plant, nl.PredictorFeedback(case.plant, case.kappas, 0.01), case.x0, T=2.0)
    >>> run.status, run.predictions.shape
    ('success', (2, 3, 201))
    """
    given, controller = controller, as_controller(controller)
    _check_pair(plant, controller)
    dt = sample_period(dt, controller)
    T = _final_time(T)
    substeps = positive_integer(substeps, "substeps")
    if on_divergence not in POLICIES:
        raise ValueError(f"`on_divergence` must be one of {POLICIES}; found {shown(on_divergence)}.")
    n, m = plant.n, plant.m
    batch = np.ndim(np.asarray(x0, dtype=object)) == 2
    start = real_array(x0, "x0", (n, None) if batch else (n,),
                       fix=f"Give one initial value per state ({n}), or x0 of shape ({n}, B) for B runs at once.")
    if batch and start.shape[1] == 0:
        raise ValueError(f"`x0` of shape {start.shape} is an empty batch: no trace to run. Give x0 of shape ({n},) "
                         f"for one run, or ({n}, B) with B >= 1.")
    traces = start.shape[1] if batch else None
    steps = sample_count(T, dt)
    d = _samples(disturbance, "disturbance", m, steps, dt, traces)
    r = _reference(reference, controller, steps, dt, traces)
    sampled = plant.sampled(dt, substeps=substeps)
    past = initial_history(u_history, m, dt, max(controller.history_length, sampled.history_length), traces)
    sensing = _sensing(plant, controller, sampled, start, steps, dt, traces, measurement_noise, x_history,
                       initial_estimate)
    y = estimates = None
    if sensing is not None:
        fast = sampled.runner(controller, sensing) if r is None else None
        if fast is not None:
            x, u, predictions, last, why, y, estimates = fast(start, past, d, steps)
        else:
            x, u, predictions, last, why, y, estimates = _generic.run_measured(sampled, controller, start, past, d,
                                                                               steps, dt, sensing, r)
    else:
        fast = sampled.runner(controller) if r is None else None
        if fast is not None:
            x, u, predictions, last, why = fast(start, past, d, steps)
        else:
            x, u, predictions, last, why = _generic.run(sampled, controller, start, past, d, steps, dt, r)
    reason = why.get(0, "") if traces is None else diverged_traces(why, traces)
    status, message = "success", ""
    if reason:
        status = "diverged"
        message = reason if batch else (
            f"The loop diverged after t = {last * dt:g} ({reason}); the arrays stop at the last sample where "
            "the state and the inputs are finite. Shorten T, or check the gain, the laws and the delays.")
    t = np.arange(last + 1, dtype=float)
    t *= dt  # in place: no second array as long as the run
    result = SimulationResult(t, x, u, past, dt=dt, system=plant,
                              controller=given, predictions=predictions, label=label, status=status,
                              message=message, disturbance=None if d is None else d[..., :last + 1], y=y,
                              estimates=estimates, r=None if r is None else r[..., :last + 1])
    if reason and on_divergence == "raise":
        raise SimulationDivergedError(message, result)
    if reason and on_divergence == "warn":
        warnings.warn(message + ' Pass on_divergence="ignore" to silence this.', DivergenceWarning, stacklevel=2)
    return result


def _check_pair(plant, controller):
    """Raise unless `plant` is a plant and `controller` a controller of its dimensions."""
    if not all(member in dir(plant) for member in ("n", "m", "delays", "sampled")):  # dir: no property is read
        raise TypeError(f"`plant` must be a linpred.DelaySystem or a linpred.nonlinear.NonlinearDelaySystem; found "
                        f"{type(plant).__name__}. Build one with DelaySystem(A, B, delays).")
    check_controller(controller)
    if measures_outputs(controller):
        if getattr(plant, "p", None) is None:
            raise TypeError(f"`controller` reads measured outputs (measures = 'output'), but `plant` "
                            f"({type(plant).__name__}) has none: output feedback needs a linpred.DelaySystem with "
                            "C and output_delays. Drive this plant with a state-feedback controller.")
        if controller.p != plant.p:
            raise ValueError(f"`controller` reads p={controller.p} measured outputs; `plant` has p={plant.p} (rows of "
                             "C). Build the controller on a model with the plant's outputs.")
    if controller.m != plant.m:
        raise ValueError(f"`controller` drives {controller.m} input channels but `plant` has m = {plant.m}: one gain "
                         "row, or one law, per input channel of the plant.")
    n = getattr(controller, "n", None)
    if n is not None and n != plant.n:
        raise ValueError(f"`controller` was built for n={n} states; `plant` has n={plant.n}. Build the "
                         "controller for a model of this plant.")


def _final_time(T):
    """`T` as a float; a time vector gets a short error (T is the final time)."""
    if np.ndim(T) > 0 and not isinstance(T, str):
        raise TypeError(f"`T` must be the final time, one number; found a sequence of {np.size(T)} values. "
                        "Pass T=t[-1] (the samples are k dt, k dt <= T).")
    return positive_scalar(T, "T", allow_zero=True)


def _samples(signal, name, rows, steps, dt, traces, symbol="d"):
    """A signal given per sample (`disturbance`, `measurement_noise`) as a (rows, steps + 1) array, or None.

    An array is taken as it is ((rows, B, steps + 1) for one per trace); a
    callable ``t -> value`` is sampled at every ``t_k``.
    """
    if signal is None:
        return None
    shapes = [(rows,)] + ([] if traces is None else [(rows, traces)])
    if callable(signal):
        samples = []
        for k in range(steps + 1):
            value = np.asarray(signal(k * dt))
            if rows == 1 and value.shape == ():  # one channel or output: a number is its value
                value = value.reshape(1)
            if value.shape not in shapes or value.dtype.kind not in "biuf":
                note = "" if traces is None else f" (or ({rows}, {traces}), one per trace)"
                count = "1 real number" if rows == 1 else f"{rows} real numbers"
                raise ValueError(f"`{name}` must return {count} {symbol}(t){note}; at t={k * dt:g} it "
                                 f"returned {value!r:.80} (shape {value.shape}).")
            samples.append(value)
        signal = np.moveaxis(np.array(samples, dtype=float), 0, -1)
    per_trace = traces is not None and np.ndim(signal) == 3
    what = {"disturbance": "channel", "reference": "reference signal"}.get(name, "output")
    return real_array(signal, name, (rows, traces, steps + 1) if per_trace else (rows, steps + 1),
                      fix=f"Give one value per {what} and sample, {rows} x {steps + 1} for T = {steps * dt:g} "
                          f"({rows} x B x {steps + 1} for one per trace), or a callable t -> {symbol}(t).")


def _reference(reference, controller, steps, dt, traces):
    """The reference as a (p_r, steps + 1) or (p_r, B, steps + 1) array, or None; refused where nothing reads it."""
    if reference is None:
        return None
    p_r = getattr(controller, "p_r", 0)
    if not p_r:
        raise ValueError(f"`reference` is for a controller that reads one (p_r > 0, such as linpred.from_control's "
                         f"u = C(z) (r - y)); {type(controller).__name__} has no reference input. Leave `reference` "
                         "out, or shift the state you regulate to.")
    if not callable(reference) and np.ndim(reference) <= 1:
        value = real_array(reference, "reference", () if np.ndim(reference) == 0 else (p_r,),
                           fix=f"A constant reference is a number or one value per reference signal ({p_r}).")
        reference = np.broadcast_to(np.reshape(value, (-1, 1)), (p_r, steps + 1))
    return _samples(reference, "reference", p_r, steps, dt, traces, symbol="r")


def _sensing(plant, controller, sampled, x0, steps, dt, traces, noise, x_history, initial_estimate):
    """What the loop of an output-feedback controller needs (see :func:`_generic.run_measured`), or None.

    The options that only an output-feedback controller reads are refused
    for a state controller, rather than ignored.
    """
    if not measures_outputs(controller):
        for value, option in ((noise, "measurement_noise"), (x_history, "x_history"),
                              (initial_estimate, "initial_estimate")):
            if value is not None:
                raise ValueError(f"`{option}` applies to output-feedback controllers (measures = 'output', such as "
                                 f"linpred.ObserverPredictorFeedback); {type(controller).__name__} reads the state "
                                 f"x_k itself. Leave `{option}` out, or use an observer-based controller.")
        return None
    p, n = plant.p, plant.n
    if not callable(getattr(sampled, "sensor", None)) and getattr(plant, "time_varying", False):
        raise TypeError(f"`plant` has delay schedules, and an output-feedback controller ({type(controller).__name__}, "
                        "which reads measured outputs) runs on a plant with constant delays only: its sensor model "
                        "is sampled for constant input delays. Give the plant constant delays, or drive it with a "
                        "state-feedback controller (linpred.PredictorFeedback, which takes the schedules).")
    if not callable(getattr(sampled, "sensor", None)):
        raise TypeError(f"`plant` ({type(plant).__name__}) cannot measure its outputs in a sampled loop (its sampled "
                        "form has no `sensor`); output feedback needs a linpred.DelaySystem.")
    noise = _samples(noise, "measurement_noise", p, steps, dt, traces, symbol="v")
    if initial_estimate is not None:
        if getattr(controller, "load_history", None) is None:
            raise ValueError(f"`initial_estimate` is for a controller that estimates the state (one with "
                             f"`load_history`); {type(controller).__name__} has none. Leave it out.")
        initial_estimate = real_array(initial_estimate, "initial_estimate", x0.shape,
                                      fix=f"One estimated value per state ({n}), shaped as x0.")
    before = None
    if x_history is not None:
        if not callable(x_history):
            raise TypeError(f"`x_history` must be a callable theta -> x(theta) for theta < 0 (shape {x0.shape}); "
                            f"found {type(x_history).__name__}. For a constant state before t = 0, leave it out "
                            "(the state is then held at x0).")

        def before(theta):
            return real_array(x_history(theta), "x_history", x0.shape,
                              fix=f"x_history(theta) returns the state at theta < 0, shaped as x0 {x0.shape}; "
                                  f"at theta = {theta:g} it did not.")
    return _generic.Sensing(sampled.sensor, before, noise, initial_estimate)
