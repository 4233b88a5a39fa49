"""The time loop of an observer-based controller on a linear plant: a few products per step, nothing checked twice.

Per step: the sensor's measurements (a gather from its delay line), one
product for the input and the observer's next estimate together
(``u_k = K_c [xi_k; u_{k-1}; ...]``), one for the observer's next estimate
and the estimate of ``x(t_k)`` (both read a narrow band of the history:
those columns only), the plant's step (its fused form) and the sensor's
part of it. The predictions are linear maps of the same data, computed
after the run from the recorded estimates and inputs
(:func:`~linpred.linear._loop.replay_predictions`), only when read. The
generic loop of :mod:`linpred.loop._generic` gives the same run, with the
checks of a controller it does not know.
"""

import functools

import numpy as np

from ..loop.history import InputHistory
from ..loop.result import OVERFLOW, mark_diverged
from ._loop import _batched_predictions, replay_predictions

__all__ = ["run"]


def run(sampled, controller, x0, past, d, steps, sensing):
    """Run the loop; returns ``x, u, predictions, last, why, y, estimates`` as the generic loop does."""
    n, m, p = controller.n, controller.m, controller.p
    traces = x0.shape[1:]
    history = InputHistory.from_samples(past, state_size=n, traces=traces[0] if traces else None)
    law, width = controller.control_kernel, controller.control_kernel.shape[1]
    # The observer's step and the estimate read a band of the history only: their columns, gathered.
    maps = np.vstack([controller.observer_kernel, controller.estimate_kernel])
    columns = np.flatnonzero(np.any(maps != 0, axis=0))
    maps = maps[:, columns]
    gain, feed = controller.observer_gain, controller.observer_input if np.any(controller.observer_input) else None
    # The plant's step in the fused form x_{k+1} = matrix @ [x_k; held[gather]; u_k] (see SampledPlant).
    gather, matrix = sampled.gather[n:], sampled.matrix
    work = np.empty((sampled.gather.size + m,) + traces)
    sensor = sampled.sensor(x0, sensing.before)
    noise = sensing.noise
    if noise is not None and traces and noise.ndim == 2:
        noise = noise[:, None, :]
    loads = None
    if d is not None:  # G d_k, time first; a shared disturbance broadcasts over the traces
        loads = np.moveaxis(np.tensordot(sampled.G, d[:, None, :] if traces and d.ndim == 2 else d, axes=(1, 0)),
                            -1, 0)
    x, u = np.empty((steps + 1, n) + traces), np.empty((steps + 1, m) + traces)
    y, xi = np.empty((steps + 1, p) + traces), np.empty((steps + 1, n) + traces)
    estimates = np.empty((steps + 1, n) + traces)
    x[0] = x0
    xi[0] = 0.0 if sensing.estimate is None else sensing.estimate
    held = np.empty((m + history.length * m,) + traces)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps + 1):
            y[k] = sensor.output()
            if noise is not None:
                y[k] += noise[..., k]
            data = history.stacked(xi[k])
            u[k] = law @ data[:width]
            both = maps @ data.take(columns, axis=0)
            estimates[k] = both[n:]
            if k == steps:
                break
            upcoming = both[:n] + gain @ y[k]
            if feed is not None:
                upcoming += feed @ u[k]
            xi[k + 1] = upcoming
            work[:n] = x[k]
            data.take(gather, axis=0, out=work[n:-m])
            work[-m:] = u[k]
            x[k + 1] = matrix @ work
            if loads is not None:
                x[k + 1] += loads[k]
            held[:m] = u[k]
            held[m:] = history.vector()
            sensor.record(x[k], held, None if d is None else d[..., k])
            history.push(u[k])
    x, u, y, xi, estimates = (np.moveaxis(a, 0, -1) for a in (x, u, y, xi, estimates))
    predictions = functools.partial(_replayed, controller.prediction_kernel, xi, u, past, traces)
    if traces:
        return x, u, predictions, steps, mark_diverged(x, u, more=(y, estimates)), y, estimates
    finite = np.isfinite(x).all(axis=0) & np.isfinite(u).all(axis=0)
    if finite.all():
        return x, u, predictions, steps, {}, y, estimates
    last = int(np.argmin(finite)) - 1
    cut = functools.partial(_replayed, controller.prediction_kernel, xi[:, :last + 1], u[:, :last + 1], past, traces)
    return (x[:, :last + 1], u[:, :last + 1], cut, last, {0: OVERFLOW}, y[:, :last + 1],
            estimates[:, :last + 1])


def _replayed(kernel, xi, u, past, traces):
    """``kernel @ [xi_k; u_{k-1}; ...]`` for every sample (and trace), as `replay_predictions` returns it."""
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run's last samples may overflow
        return _batched_predictions(kernel, xi, u, past) if traces else replay_predictions(kernel, xi, u, past)
