"""The time loop of a linear plant, one trajectory or a batch, and the replay of its predictions.

Per step the loop costs one product for the control and one for the plant
(:class:`~linpred.linear.plant.SampledPlant`). A batch of ``B`` initial
states picks the cheaper exact route by what varies across it:

- one history and one disturbance for all traces (only ``x0`` varies): the
  loop is linear in its initial data, so trace ``b`` is
  ``sum_i x0[i, b] r_i + r_h`` with ``r_i`` the response to the unit state
  ``e_i`` (zero history, no disturbance) and ``r_h`` the response to the
  history and the disturbance alone. Cost: ``n + 1`` single runs and one
  product of size ``n B (N + 1)`` per signal, so about ``n + 1`` runs plus
  writing the output, whatever ``B``. If a basis response leaves the
  floating-point range (an unstable loop over a long horizon), the
  combination is meaningless where the traces themselves stay finite, and
  the batch runs on blocks instead;
- a history or a disturbance per trace: the loop itself runs on ``(., B)``
  blocks (the kernel times a ``(n + L m, B)`` block per step). That product
  is bound by memory traffic: about ``B`` times the cost of one run for long
  histories.
"""

import functools

import numpy as np

from ..loop.history import InputHistory, Layout
from ..loop.result import OVERFLOW, mark_diverged

__all__ = ["run", "replay_predictions"]



def run(sampled, controller, x0, past, d, steps):
    """Run the loop of a controller with a ``kernel`` for `x0` of shape (n,) or (n, B).

    Returns ``x``, ``u`` (signal first, time last, traces in the middle for
    a batch), the predictions (a callable, evaluated on first access, or
    None), the last sample every trace reached, and the per-trace reasons
    of an early stop (a dict, empty when none stopped).
    """
    kernel = _predicting(controller)
    if x0.ndim == 1:
        x, u, last, reason = _loop(sampled, controller, x0, past, d, steps)
        x, u = x[:, :last + 1], u[:, :last + 1]
        predictions = None if kernel is None else functools.partial(replay_predictions, kernel, x, u, past)
        return x, u, predictions, last, ({0: reason} if reason else {})
    if past.ndim == 2 and (d is None or d.ndim == 2):
        superposed = _superposed(sampled, controller, x0, past, d, steps, kernel)
        if superposed is not None:
            return superposed
    return _batched(sampled, controller, x0, past, d, steps, kernel)


def _predicting(controller):
    """The controller's prediction kernel when it predicts (a linear map of the same data), else None."""
    return getattr(controller, "prediction_kernel", None) if getattr(controller, "predicts", False) else None


def _loop(sampled, controller, x0, past, d, steps):
    """The time loop on time-major storage; returns ``x``, ``u`` (views, time last), the last sample, the reason.

    `x0` is (n,) or (n, B); `past` (m, L) or (m, B, L); `d` None, (m, N + 1)
    or (m, B, N + 1). A trace that overflows carries inf or NaN from then on;
    the others are unaffected (each column of a product depends on its own
    column only).
    """
    n, m = controller.n, controller.m
    traces = x0.shape[1:]
    history = InputHistory.from_samples(past, state_size=n, traces=traces[0] if traces else None)
    x = np.empty((steps + 1, n) + traces)
    u = np.empty((steps + 1, m) + traces)
    x[0] = x0
    q = sampled.gather.size
    work = np.empty((q + m,) + traces)  # [x_k; lagged inputs; u_k]
    head, u_k = work[:q], work[q:]
    # The controller reads a prefix of the stacked data when the plant needs older inputs.
    kernel, matrix, gather = controller.kernel, sampled.matrix, sampled.gather
    width = history.layout.width
    if kernel.shape[1] < width:
        kernel = np.hstack([kernel, np.zeros((m, width - kernel.shape[1]))])
    loads = None
    if d is not None:  # G d_k, time first; a shared disturbance broadcasts over the traces
        if traces and d.ndim == 2:
            d = d[:, None, :]
        loads = np.moveaxis(np.tensordot(sampled.G, d, axes=(1, 0)), -1, 0)
    dot, stacked, push = np.dot, history.stacked, history.push
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps):
            data = stacked(x[k])
            dot(kernel, data, out=u_k)
            data.take(gather, axis=0, out=head)  # the method: np.take's wrapper costs a microsecond a step
            dot(matrix, work, out=x[k + 1])
            if loads is not None:
                x[k + 1] += loads[k]
            push(u_k)
            u[k] = u_k
        u[steps] = kernel @ stacked(x[steps])
    x, u = np.moveaxis(x, 0, -1), np.moveaxis(u, 0, -1)
    if traces:  # the batch marks its diverged traces (mark_diverged)
        return x, u, None, OVERFLOW
    # A loop that left the floating-point range stays out (inf and NaN propagate through every product), so
    # the last sample tells; the full mask, an array as long as the run, is only built when it did.
    if np.isfinite(x[:, -1]).all() and np.isfinite(u[:, -1]).all():
        return x, u, steps, ""
    finite = np.isfinite(x).all(axis=0) & np.isfinite(u).all(axis=0)
    return x, u, int(np.argmin(finite)) - 1, OVERFLOW


def _superposed(sampled, controller, x0, past, d, steps, kernel):
    """A batch over `x0` with shared history and disturbance, from the n + 1 basis responses; None if one overflowed."""
    n = controller.n
    basis = [_loop(sampled, controller, e, np.zeros_like(past), None, steps) for e in np.eye(n)]
    free = _loop(sampled, controller, np.zeros(n), past, d, steps)
    if min(run_[2] for run_ in basis + [free]) < steps:
        return None  # a trace whose own run stays finite would read NaN: run the blocks instead
    X = np.stack([b[0] for b in basis], axis=1)  # (n, n basis, N + 1)
    U = np.stack([b[1] for b in basis], axis=1)
    with np.errstate(over="ignore", invalid="ignore"):  # (B, n) @ (signal, n, N + 1): one product per signal
        x = np.matmul(x0.T, X)
        x += free[0][:, None]
        u = np.matmul(x0.T, U)
        u += free[1][:, None]
    why = mark_diverged(x, u, OVERFLOW)  # finite basis runs, but a large x0 can still overflow the combination
    predictions = None
    if kernel is not None:
        predictions = functools.partial(_superposed_predictions, kernel, X, U, x0, free[0], free[1], past, x)
    return x, u, predictions, steps, why


def _superposed_predictions(kernel, X, U, x0, x_free, u_free, past, x):
    """Predictions of a superposed batch: the same combination of the basis runs' predictions (NaN where `x` is)."""
    zero = np.zeros_like(past)
    with np.errstate(over="ignore", invalid="ignore"):
        P = np.stack([replay_predictions(kernel, X[:, i], U[:, i], zero) for i in range(X.shape[1])], axis=2)
        P = np.matmul(x0.T, P) + replay_predictions(kernel, x_free, u_free, past)[:, :, None]
    P[:, :, np.isnan(x).any(axis=0)] = np.nan  # a diverged trace, from its first non-finite sample on
    return P


def _batched(sampled, controller, x0, past, d, steps, kernel):
    """A batch with a history or a disturbance per trace (or a diverging basis): the loop on (., B) blocks."""
    x, u, _, reason = _loop(sampled, controller, x0, past, d, steps)
    why = mark_diverged(x, u, reason)
    predictions = None
    if kernel is not None:
        predictions = functools.partial(_batched_predictions, kernel, x, u, past)
    return x, u, predictions, steps, why


def _batched_predictions(kernel, x, u, past):
    """Predictions of a batch, trace by trace (NaN stays NaN)."""
    with np.errstate(invalid="ignore"):
        return np.stack([replay_predictions(kernel, x[:, b], u[:, b], past if past.ndim == 2 else past[:, b])
                         for b in range(x.shape[1])], axis=2)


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
    rows, n, width = prediction_kernel.shape
    m = u.shape[0]  # the input channels (the kernel may hold another number of maps of the same data)
    layout = Layout(n, m, (width - n) // m)
    samples = x.shape[1]
    flat = prediction_kernel.reshape(rows * n, width)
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
    return out.reshape(samples, rows, n).transpose(1, 2, 0)
