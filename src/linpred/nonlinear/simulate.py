"""Closed loop of a delayed nonlinear plant and a sampled controller (RK4 between switches)."""

import math

import numpy as np

from .._validation import positive_integer, positive_scalar, real_array
from ..sampled._sampling import sample_count
from ..sampled.history import InputHistory, initial_history
from ..sampled.result import SimulationResult
from ..sampled.schedule import SwitchGrid
from . import _rk4
from .controllers import NominalFeedback, PredictorFeedback
from .system import NonlinearDelaySystem

__all__ = ["simulate"]


def _check_controller(controller, plant, dt):
    if not isinstance(controller, (PredictorFeedback, NominalFeedback)):
        raise TypeError(f"`controller` must be a linpred.nonlinear.PredictorFeedback or NominalFeedback; found "
                        f"{type(controller).__name__}. Linear controllers run with linpred.simulate.")
    if controller.m != plant.m:
        raise ValueError(f"`kappas` of the controller must hold one law per input channel of `plant`, m = {plant.m} "
                         f"in all; found {controller.m}.")
    if controller.n is not None and controller.n != plant.n:
        raise ValueError(f"`controller` predicts n={controller.n} states; the plant has n={plant.n}. Build the "
                         "controller for a model of this plant.")
    if controller.dt is not None and not np.isclose(controller.dt, dt, rtol=1e-12, atol=0):
        raise ValueError(f"`controller` samples every dt={controller.dt:g} but `dt`={dt:g}. "
                         "Simulate with the controller's own sample period.")


def simulate(plant, controller, x0, T, dt, *, u_history=None, substeps=1):
    """Closed loop of a delayed nonlinear plant and a sampled controller.

    The controller runs every `dt` and its output is held (zero-order
    hold); channel ``i`` reaches the plant ``D_i`` later. Between samples
    the plant is integrated by the classical fourth-order Runge-Kutta
    scheme (global error ``O(h^4)``, ``h = dt / substeps``), one step per
    piece of the period on which no delayed input switches: a delay that is
    not a multiple of `dt` splits the step at the exact switch instant.

    A loop that leaves the floating-point range stops early with status
    ``"diverged"``: the state or an input became non-finite, or ``f`` or a
    law raised :class:`OverflowError` (or failed on non-finite arguments).

    Parameters
    ----------
    plant : NonlinearDelaySystem
        The simulated plant.
    controller : PredictorFeedback or NominalFeedback
        Sampled controller with one law per input of `plant` (and, if it
        has one, the same `dt`). Its model may differ from `plant`.
    x0 : array_like, shape (n,)
        Initial state.
    T : float
        Final time (>= 0); the run covers the samples ``k dt <= T``.
    dt : float
        Sample period (> 0).
    u_history : sequence of length m, optional
        Inputs before ``t = 0``, per channel a constant or a callable
        ``theta -> U_i(theta)``, sampled at ``theta = -l dt`` and held.
        Default: zeros.
    substeps : int, optional
        RK4 steps per piece of a sample period for the plant (default 1).

    Returns
    -------
    SimulationResult
        ``predictions[i, :, k] = P_i(t_k)`` for a predictor, else None.

    Examples
    --------
    >>> import numpy as np
    >>> from linpred import nonlinear as nl
    >>> plant = nl.NonlinearDelaySystem(lambda t, x, u: [x[0] ** 2 + u[0]], 1, [0.1])
    >>> laws = [lambda t, x: -x[0] ** 2 - x[0]]    # delay-free loop x' = -x
    >>> run = nl.simulate(plant, nl.PredictorFeedback(plant, laws, 0.01), [0.5], T=2.0, dt=0.01)
    >>> run.x.shape, run.predictions.shape, run.status
    ((1, 201), (1, 1, 201), 'success')
    >>> bool(np.isclose(run.predictions[0, 0, 0], run.x[0, 10]))   # P(0) = x(D)
    True
    """
    if not isinstance(plant, NonlinearDelaySystem):
        raise TypeError(f"`plant` must be a linpred.nonlinear.NonlinearDelaySystem; found {type(plant).__name__}. "
                        "Linear plants run with linpred.simulate.")
    dt = positive_scalar(dt, "dt")
    T = positive_scalar(T, "T", allow_zero=True)
    substeps = positive_integer(substeps, "substeps")
    _check_controller(controller, plant, dt)
    n, m = plant.n, plant.m
    x0 = real_array(x0, "x0", (n,), fix=f"Give one initial value per state ({n}).")
    grid = SwitchGrid(plant.delays, dt)
    length = max(controller.history_length, grid.history_length)
    past = initial_history(u_history, m, dt, length)
    history = InputHistory.from_samples(past)

    steps = sample_count(T, dt)
    x, u, predictions, reason = _run(plant, controller, x0.tolist(), history, grid.step_pieces(), steps, dt,
                                     substeps)
    last = len(u) - 1
    status, message = "success", ""
    if reason:
        status = "diverged"
        message = (f"The loop diverged after t = {last * dt:g} ({reason}); the arrays stop at the last sample "
                   "where the state and the inputs are finite. Shorten T, or check the laws and the delays.")
    x = np.array(x[:last + 1], dtype=float).reshape(last + 1, n)
    u = np.array(u, dtype=float).reshape(last + 1, m)
    if predictions is not None:
        predictions = np.array(predictions[:last + 1], dtype=float).reshape(last + 1, m, n).transpose(1, 2, 0)
    return SimulationResult(dt * np.arange(last + 1), x.T, u.T, dt=dt, delays=plant.delays, u_past=past,
                            predictions=predictions, status=status, message=message,
                            system=plant, controller=controller)


def _finite(values):
    return all(map(math.isfinite, values))


def _run(plant, controller, x, history, pieces, steps, dt, substeps):
    """The time loop on Python lists; returns ``(x, u, predictions, reason)``, `reason` empty on success.

    On divergence the lists end at the last sample with a finite state and
    finite inputs (`x` may hold one more state).
    """
    m, f, held = plant.m, plant.f, _rk4.held
    evaluate, push, window = controller._evaluate, history.push, history.window
    xs, us, ps = [x], [], [] if controller.predicts else None
    controller._validate(0.0, x, [0.0] * m + window().ravel().tolist())
    with np.errstate(all="ignore"):  # user functions written with NumPy overflow to inf, detected below
        for k in range(steps + 1):
            t = k * dt
            src = [0.0] * m + window().ravel().tolist()
            try:
                u, P = evaluate(t, x, src)
            except _rk4.Diverged as exc:
                return xs, us, ps, f"the prediction at t = {t:g} failed: {exc}"
            if not _finite(u):
                return xs, us, ps, f"the inputs at t = {t:g} are {u}"
            if P is not None and not all(map(_finite, P)):
                return xs, us, ps, f"the prediction at t = {t:g} is not finite"
            us.append(u)
            if ps is not None:
                ps.append(P)
            if k == steps:
                break
            if k == 0:
                plant.rhs(t, x, [u[index] if index < m else src[index] for index in pieces[0][2]])
            src[:m] = u
            try:
                for offset, h, take in pieces:
                    x = held(f, t + offset, x, [src[index] for index in take], h, substeps)
            except _rk4.Diverged as exc:
                return xs, us, ps, f"the plant step from t = {t:g} failed: {exc}"
            if not _finite(x):
                return xs, us, ps, f"the state at t = {t + dt:g} is not finite"
            xs.append(x)
            push(u)
    return xs, us, ps, ""
