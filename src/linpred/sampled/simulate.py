"""Exact zero-order-hold simulation of a delayed linear plant in closed loop."""

import numpy as np

from .._validation import positive_scalar, real_array
from ..system import DelaySystem
from ._sampling import delay_in_samples, flow, sample_count
from .controllers import _LinearFeedback
from .history import InputHistory, initial_history
from .kernels import column
from .result import SimulationResult

__all__ = ["simulate"]


class SampledPlant:
    """``x_{k+1} = F x_k + sum over channels of the held inputs that act during the step``, exactly.

    Channel ``i`` with delay ``D_i = (d_i + r_i) dt``, ``0 <= r_i < 1``, feeds
    ``u_{k-d_i-1}`` on ``[t_k, t_k + r_i dt)`` and ``u_{k-d_i}`` on the rest
    of the step; each part is integrated exactly (two block exponentials), as
    if the step were split where the delayed input switches.

    Attributes
    ----------
    matrix : numpy.ndarray, shape (n, n + q + m)
        ``x_{k+1} = matrix @ [x_k; gathered lagged inputs (q); u_k]``.
    gather : numpy.ndarray of int, shape (n + q,)
        Positions of ``x_k`` and of the lagged inputs in the stacked vector
        ``[x_k; u_{k-1}; u_{k-2}; ...]`` of an :class:`InputHistory`.
    max_lag : int
        Oldest input sample the plant reads.
    """

    def __init__(self, sys, dt):
        n, m = sys.n, sys.m
        _, whole, frac = delay_in_samples(sys.delays, dt)
        F, G = flow(sys.A, sys.B, dt)
        terms = []  # (lag, channel, column of the input matrix)
        for i in range(m):
            if frac[i] == 0:
                terms.append((whole[i], i, G[:, i]))
            else:
                late, new = flow(sys.A, sys.B[:, [i]], (1 - frac[i]) * dt)
                _, old = flow(sys.A, sys.B[:, [i]], frac[i] * dt)
                terms += [(whole[i], i, new[:, 0]), (whole[i] + 1, i, late @ old[:, 0])]
        lagged = [(lag, i, g) for lag, i, g in terms if lag >= 1]
        current = np.zeros((n, m))
        for lag, i, g in terms:
            if lag == 0:
                current[:, i] += g
        self.matrix = np.hstack([F] + [g[:, None] for _, _, g in lagged] + [current])
        self.gather = np.array(list(range(n)) + [column(lag, i, n, m) for lag, i, _ in lagged], dtype=int)
        self.max_lag = max((lag for lag, _, _ in terms), default=0)
        self.F = F
        self.lag_matrices = np.zeros((self.max_lag + 1, n, m))  # x_{k+1} = F x_k + sum_l lag_matrices[l] u_{k-l}
        for lag, i, g in terms:
            self.lag_matrices[lag, :, i] += g


def _check_controller(controller, sys, dt):
    if not isinstance(controller, _LinearFeedback):
        raise TypeError(f"`controller` must be a linpred.PredictorFeedback or linpred.NominalFeedback; found "
                        f"{type(controller).__name__}. Nonlinear controllers run with linpred.nonlinear.simulate.")
    if (controller.n, controller.m) != (sys.n, sys.m):
        raise ValueError(f"`controller` was built for n={controller.n} states and m={controller.m} inputs; the plant "
                         f"`sys` has n={sys.n}, m={sys.m}. Build the controller for a model of this plant.")
    if controller.dt is not None and not np.isclose(controller.dt, dt, rtol=1e-12, atol=0):
        raise ValueError(f"`controller` samples every dt={controller.dt:g} but `dt`={dt:g}. "
                         "Simulate with the controller's own sample period.")


def simulate(sys, controller, x0, T, dt, *, u_history=None):
    """Closed loop of a delayed plant and a sampled controller, exact between samples.

    The controller runs every `dt` and its output is held (zero-order
    hold); channel ``i`` reaches the plant ``D_i`` later. The plant between
    samples is integrated exactly (block matrix exponentials, computed once),
    including delays that are not multiples of `dt`, where the step is split
    at the instant the delayed input switches. The plant and the
    controller's model are separate, so a controller built for one model can
    drive a plant with other matrices or delays.

    Parameters
    ----------
    sys : DelaySystem
        The simulated plant.
    controller : PredictorFeedback or NominalFeedback
        Sampled controller with the plant's dimensions (and, if it has one,
        the same `dt`).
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

    Returns
    -------
    SimulationResult
        With ``predictions`` when the controller predicts.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.05)
    >>> run = linpred.simulate(sys, ctrl, [1.0], T=3.0, dt=0.05)
    >>> run.x.shape, run.u.shape, run.predictions.shape
    ((1, 61), (1, 61), (1, 1, 61))
    >>> bool(np.isclose(run.predictions[0, 0, 0], run.x[0, 10]))  # P(0) = x(D)
    True
    """
    if not isinstance(sys, DelaySystem):
        raise TypeError(f"`sys` must be a linpred.DelaySystem; found {type(sys).__name__}. "
                        "Build one with DelaySystem(A, B, delays) or DelaySystem.from_statespace(sys, delays).")
    dt = positive_scalar(dt, "dt")
    T = positive_scalar(T, "T", allow_zero=True)
    _check_controller(controller, sys, dt)
    n, m = sys.n, sys.m
    x0 = real_array(x0, "x0", (n,), fix=f"Give one initial value per state ({n}).")
    steps = sample_count(T, dt)
    plant = SampledPlant(sys, dt)
    length = max(controller.history_length, plant.max_lag)
    past = initial_history(u_history, m, dt, length)

    x, u = _run(plant, controller, x0, past, steps)
    finite = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(u), axis=1)
    status, message, last = "success", "", steps
    if not finite.all():
        last = int(np.argmin(finite)) - 1
        status = "diverged"
        message = (f"The loop left the floating-point range after t = {last * dt:g}; the arrays stop at the last "
                   "finite sample. Shorten T or check the gain.")
        x, u = x[:last + 1], u[:last + 1]
    predictions = None
    if controller.predicts:
        record = np.vstack([past.T, u])
        predictions = lambda: replay_predictions(controller.prediction_kernel, x, record, length)  # noqa: E731
    return SimulationResult(dt * np.arange(last + 1), x.T, u.T, dt=dt, delays=sys.delays, u_past=past,
                            predictions=predictions, status=status, message=message,
                            system=sys, controller=controller)


def _run(plant, controller, x0, past, steps):
    """The time loop: per step one product for the control and one for the plant."""
    n, m = controller.n, controller.m
    history = InputHistory.from_samples(past, state_size=n)
    x = np.empty((steps + 1, n))
    u = np.empty((steps + 1, m))
    x[0] = x0
    q = plant.gather.size
    work = np.empty(q + m)  # [x_k; lagged inputs; u_k]
    head, u_k = work[:q], work[q:]
    # The controller reads a prefix of the stacked data when the plant needs older inputs.
    kernel, matrix, gather = controller.kernel, plant.matrix, plant.gather
    if kernel.shape[1] < n + history.length * m:
        kernel = np.hstack([kernel, np.zeros((m, n + history.length * m - kernel.shape[1]))])
    dot, take, stacked, push = np.dot, np.take, history.stacked, history.push
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps):
            data = stacked(x[k])
            dot(kernel, data, out=u_k)
            take(data, gather, out=head)
            dot(matrix, work, out=x[k + 1])
            push(u_k)
            u[k] = u_k
        u[steps] = kernel @ stacked(x[steps])
    return x, u


def replay_predictions(prediction_kernel, x, record, offset, chunk=128):
    """``P_i(t_k)`` for every sample, from the recorded states and inputs.

    Parameters
    ----------
    prediction_kernel : numpy.ndarray, shape (m, n, n + L m)
        Map from ``[x_k; u_{k-1}; ...; u_{k-L}]`` to the predictions.
    x : numpy.ndarray, shape (N + 1, n)
        States, time first.
    record : numpy.ndarray, shape (offset + N + 1, m)
        Held inputs in time order; row ``offset + k`` is ``u_k``.
    offset : int
        Number of samples before ``t = 0`` in `record` (``>= L``).
    chunk : int
        Samples per matrix product: small chunks keep the copied windows in cache.

    Returns
    -------
    numpy.ndarray, shape (m, n, N + 1)
    """
    m, n, width = prediction_kernel.shape
    length = (width - n) // m
    samples = x.shape[0]
    flat = prediction_kernel.reshape(m * n, width)
    out = x @ flat[:, :n].T
    if length:
        # Oldest-first weights, to match windows cut from the time-ordered record.
        weights = flat[:, n:].reshape(m * n, length, m)[:, ::-1, :].reshape(m * n, length * m)
        inputs = record[offset - length:offset + samples - 1].reshape(-1)
        windows = np.lib.stride_tricks.sliding_window_view(inputs, length * m)[::m]
        for start in range(0, samples, chunk):
            out[start:start + chunk] += windows[start:start + chunk] @ weights.T
    return out.reshape(samples, m, n).transpose(1, 2, 0)
