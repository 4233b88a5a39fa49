"""One entry point for every closed loop: ``simulate(plant, controller, x0, T)``.

The plant's type picks the integrator: a :class:`~linpred.DelaySystem` is
integrated exactly over each sample period (:class:`SampledPlant`), a
:class:`~linpred.nonlinear.NonlinearDelaySystem` by RK4 on the pieces of the
period where no delayed input switches. Everything else is shared and lives
here: the argument checks, the input history before ``t = 0``, the
disturbance, what a divergence does, and the result.
"""

import functools
import warnings

import numpy as np

from .._validation import positive_integer, positive_scalar, real_array
from ..errors import DivergenceWarning, SimulationDivergedError
from ..nonlinear._batch import batch_history
from ..nonlinear.system import NonlinearDelaySystem
from ..system import DelaySystem
from ._sampling import sample_count
from .controllers import _LinearFeedback
from .history import InputHistory, Layout, initial_history
from .plant import SampledPlant
from .protocol import Controller
from .result import SimulationResult
from .schedule import Schedule

__all__ = ["simulate"]

#: What ``on_divergence`` may ask for.
POLICIES = ("warn", "raise", "ignore")


def simulate(plant, controller, x0, T, dt=None, *, u_history=None, disturbance=None, on_divergence="warn",
             substeps=1, label=None):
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
        (:class:`~linpred.PredictorFeedback`, :class:`~linpred.NominalFeedback`)
        or nonlinear (:mod:`linpred.nonlinear`), with the plant's dimensions.
    x0 : array_like, shape (n,)
        Initial state.
    T : float
        Final time (>= 0); the run covers the samples ``k dt <= T``.
    dt : float, optional
        Sample period (> 0). Default: the controller's; required for a
        nominal law built without one.
    u_history : None, array_like of shape (m, L) or sequence of length m, optional
        Inputs before ``t = 0``: an array of held samples in lag order
        (column ``l - 1`` is ``u_{-l}``, as in ``SimulationResult.u_past``),
        or per channel a constant or a callable ``theta -> U_i(theta)``,
        sampled at ``theta = -l dt`` and held. Default: zeros.
    disturbance : array_like of shape (m, N + 1) or callable, optional
        Load disturbance at the plant's input, after the delay line:
        ``X' = A X + sum_i b_i (U_i(t - D_i) + d_i(t))`` (a nonlinear ``f``
        receives ``u + d``). An array holds ``d(t_k)`` per sample, held over
        the step; a callable ``t -> d(t)`` (shape (m,)) is sampled at
        ``t_k``. The controller does not see it.
    on_divergence : {"warn", "raise", "ignore"}, optional
        What a run that leaves the floating-point range does: it always stops
        at the last finite sample with ``status == "diverged"``; "warn"
        (default) also issues a :class:`~linpred.errors.DivergenceWarning`,
        "raise" raises :class:`~linpred.errors.SimulationDivergedError`
        (holding the result).
    substeps : int, optional
        RK4 steps per piece of a sample period, nonlinear plants only
        (default 1).
    label : str, optional
        A name for the run, kept in the result.

    Returns
    -------
    SimulationResult
        Knows its `system` and `controller`; ``predictions`` when the
        controller predicts.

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
    linear = _check_pair(plant, controller)
    dt = _sample_period(dt, controller)
    T = positive_scalar(T, "T", allow_zero=True)
    substeps = positive_integer(substeps, "substeps")
    if linear and substeps != 1:
        raise ValueError(f"`substeps` applies to nonlinear plants only (RK4 steps); found substeps={substeps} for a "
                         "linear plant, which is integrated exactly. Leave it at 1.")
    if on_divergence not in POLICIES:
        raise ValueError(f"`on_divergence` must be one of {POLICIES}; found {on_divergence!r}.")
    n, m = plant.n, plant.m
    batch = np.ndim(np.asarray(x0, dtype=object)) == 2
    x0 = real_array(x0, "x0", (n, None) if batch else (n,),
                    fix=f"Give one initial value per state ({n}), or x0 of shape ({n}, B) for B runs at once.")
    steps = sample_count(T, dt)
    d = _disturbance(disturbance, m, steps, dt)
    schedule = Schedule(plant.delays, dt)
    length = max(controller.history_length, schedule.history_length)
    past = batch_history(u_history, m, dt, length, x0.shape[1]) if batch else initial_history(u_history, m, dt, length)

    if linear:
        x, u, last, reason = _linear_loop(SampledPlant(plant, dt), controller, x0, past, d, steps)
        x, u = x[:, :last + 1], u[:, :last + 1]
        predictions = None
        if controller.predicts:
            predictions = functools.partial(replay_predictions, controller.prediction_kernel, x, u, past)
    else:
        from ..nonlinear._loop import run

        x, u, predictions, last, reason = run(plant, controller, x0, past, d, schedule, steps, dt, substeps)
    status, message = "success", ""
    if reason:
        status = "diverged"
        message = reason if batch else (
            f"The loop diverged after t = {last * dt:g} ({reason}); the arrays stop at the last sample where "
            "the state and the inputs are finite. Shorten T, or check the gain, the laws and the delays.")
    result = SimulationResult(dt * np.arange(last + 1), x, u, past, dt=dt, system=plant,
                              controller=controller, predictions=predictions, label=label, status=status,
                              message=message, disturbance=None if d is None else d[:, :last + 1])
    if reason and on_divergence == "raise":
        raise SimulationDivergedError(message, result)
    if reason and on_divergence == "warn":
        warnings.warn(message + ' Pass on_divergence="ignore" to silence this.', DivergenceWarning, stacklevel=2)
    return result


def _check_pair(plant, controller):
    """Whether the loop is linear; raise unless `plant` and `controller` fit together."""
    if not isinstance(plant, (DelaySystem, NonlinearDelaySystem)):
        raise TypeError(f"`plant` must be a linpred.DelaySystem or a linpred.nonlinear.NonlinearDelaySystem; found "
                        f"{type(plant).__name__}. Build one with DelaySystem(A, B, delays).")
    if not isinstance(controller, Controller):
        raise TypeError(f"`controller` must be a linpred controller (PredictorFeedback, NominalFeedback, or their "
                        f"linpred.nonlinear versions); found {type(controller).__name__}.")
    linear = isinstance(plant, DelaySystem)
    if linear != isinstance(controller, _LinearFeedback):
        kind, other = ("linear", "linpred.nonlinear") if linear else ("nonlinear", "linear linpred")
        raise TypeError(f"`controller` is a {type(controller).__module__}.{type(controller).__name__}, which cannot "
                        f"drive a {kind} plant. Use a controller of the {kind} family, or wrap a linear plant as a "
                        f"NonlinearDelaySystem to run {other} controllers on it.")
    if controller.m != plant.m:
        raise ValueError(f"`controller` drives {controller.m} input channels but `plant` has m = {plant.m}: one gain "
                         "row, or one law kappas[i], per input channel of the plant.")
    if controller.n is not None and controller.n != plant.n:
        raise ValueError(f"`controller` was built for n={controller.n} states; `plant` has n={plant.n}. Build the "
                         "controller for a model of this plant.")
    return linear


def _sample_period(dt, controller):
    if dt is None:
        if controller.dt is None:
            raise ValueError(f"`dt` is needed: the controller {controller!r} has no sample period of its own. "
                             "Pass dt=..., or build the controller with one.")
        return controller.dt
    dt = positive_scalar(dt, "dt")
    if controller.dt is not None and not np.isclose(controller.dt, dt, rtol=1e-12, atol=0):
        raise ValueError(f"`controller` samples every dt={controller.dt:g} but `dt`={dt:g}. "
                         "Simulate with the controller's own sample period (leave `dt` out).")
    return dt


def _disturbance(disturbance, m, steps, dt):
    """The disturbance as an (m, steps + 1) array of held values, or None."""
    if disturbance is None:
        return None
    if callable(disturbance):
        samples = []
        for k in range(steps + 1):
            value = np.asarray(disturbance(k * dt))
            if value.shape != (m,) or value.dtype.kind not in "biuf":
                raise ValueError(f"`disturbance` must return {m} real numbers d(t); at t={k * dt:g} it returned "
                                 f"{value!r:.80} (shape {value.shape}).")
            samples.append(value)
        disturbance = np.array(samples, dtype=float).T
    return real_array(disturbance, "disturbance", (m, steps + 1),
                      fix=f"Give one value per channel and sample, {m} x {steps + 1} for T = {steps * dt:g}, "
                          "or a callable t -> d(t).")


def _linear_loop(sampled, controller, x0, past, d, steps):
    """The time loop: per step one product for the control and one for the plant.

    Returns ``x`` (n, steps + 1), ``u`` (m, steps + 1), the last finite
    sample and the reason it stopped early ("" when it did not). Columns are
    contiguous (Fortran order), so each step writes one in place.
    """
    n, m = controller.n, controller.m
    history = InputHistory.from_samples(past, state_size=n)
    x = np.empty((n, steps + 1), order="F")
    u = np.empty((m, steps + 1), order="F")
    x[:, 0] = x0
    q = sampled.gather.size
    work = np.empty(q + m)  # [x_k; lagged inputs; u_k]
    head, u_k = work[:q], work[q:]
    # The controller reads a prefix of the stacked data when the plant needs older inputs.
    kernel, matrix, gather = controller.kernel, sampled.matrix, sampled.gather
    width = history.layout.width
    if kernel.shape[1] < width:
        kernel = np.hstack([kernel, np.zeros((m, width - kernel.shape[1]))])
    loads = None if d is None else sampled.G @ d
    dot, take, stacked, push = np.dot, np.take, history.stacked, history.push
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps):
            data = stacked(x[:, k])
            dot(kernel, data, out=u_k)
            take(data, gather, out=head)
            dot(matrix, work, out=x[:, k + 1])
            if loads is not None:
                x[:, k + 1] += loads[:, k]
            push(u_k)
            u[:, k] = u_k
        u[:, steps] = kernel @ stacked(x[:, steps])
    finite = np.isfinite(x).all(axis=0) & np.isfinite(u).all(axis=0)
    if finite.all():
        return x, u, steps, ""
    return x, u, int(np.argmin(finite)) - 1, "the state or an input left the floating-point range"


def replay_predictions(prediction_kernel, x, u, past, chunk=128):
    """``P_i(t_k)`` for every sample, from the recorded states and inputs, with the controller's own map.

    Parameters
    ----------
    prediction_kernel : numpy.ndarray, shape (m, n, n + L m)
        Map from ``[x_k; u_{k-1}; ...; u_{k-L}]`` to the predictions.
    x : numpy.ndarray, shape (n, N + 1)
        States.
    u : numpy.ndarray, shape (m, N + 1)
        Inputs.
    past : numpy.ndarray, shape (m, L')
        Inputs before ``t = 0`` in lag order, ``L' >= L``.
    chunk : int
        Samples per matrix product: small chunks keep the windows in cache.

    Returns
    -------
    numpy.ndarray, shape (m, n, N + 1)
    """
    m, n, width = prediction_kernel.shape
    layout = Layout(n, m, (width - n) // m)
    samples = x.shape[1]
    flat = prediction_kernel.reshape(m * n, width)
    out = x.T @ flat[:, :n].T
    if layout.length:
        # Newest first, as in the data vector: the window of sample k starts at u_{k-1}.
        record = np.concatenate([u[:, ::-1].T.ravel(), past[:, :layout.length].T.ravel()])
        windows = np.lib.stride_tricks.sliding_window_view(record, layout.length * m)[::m]
        weights = flat[:, n:].T
        for start in range(0, samples, chunk):
            stop = min(samples, start + chunk)
            # windows[samples - k] is [u_{k-1}; ...; u_{k-L}]: rows for k = stop - 1 down to start
            out[start:stop] += (windows[samples - stop + 1:samples - start + 1] @ weights)[::-1]
    return out.reshape(samples, m, n).transpose(1, 2, 0)
