"""The loop for any controller on any plant: per sample, the controller's ``control``, then the plant's ``advance``.

:func:`~linpred.simulate` runs this loop unless the plant family has a fast
path for the controller (``sampled.runner(controller)``: the fused matrix
loop of a linear law on a linear plant, the list-based predictor of a
nonlinear law on a nonlinear plant). Every runner returns the same
``(x, u, predictions, last, why)``: arrays indexed signal first and time
last (traces in the middle for a batch), the last sample reached, and the
reasons of the traces that stopped early (trace -> text; trace 0 for a
single run).

An output-feedback controller (``measures = "output"``) runs in the same
loop (:func:`run_measured`): at each sample the plant's sensor gives the
measurements ``y_k`` (plus the noise), the controller receives them in place
of the state, and once the input is known the sensor records the part of the
step it will deliver later. The loop also returns ``y`` and the
controller's ``estimate`` of the state.
"""

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from .protocol import history_for
from .result import mark_diverged

__all__ = ["run", "run_measured", "Sensing"]


class Sensing(NamedTuple):
    """What the loop of an output-feedback controller needs besides the plant's step."""

    #: ``sensor(x0, before) -> object`` with ``output()`` and ``record(x, held, d)`` (the plant family's).
    sensor: Callable[..., Any]
    #: ``theta -> x(theta)`` before ``t = 0`` (None: held at ``x0``).
    before: Callable[[float], np.ndarray] | None
    #: Measurement noise, (p, N + 1) or (p, B, N + 1), or None.
    noise: np.ndarray | None
    #: Initial estimate for the controller, shaped as ``x0``, or None.
    estimate: np.ndarray | None

    def trace(self, b):
        """The same for trace `b` of a batch run trace by trace."""
        whole = self.before
        before = None if whole is None else (lambda theta: whole(theta)[:, b])
        noise = self.noise if self.noise is None or self.noise.ndim == 2 else self.noise[:, b]
        return Sensing(self.sensor, before, noise, None if self.estimate is None else self.estimate[:, b])

#: Inputs or states beyond this size make a non-finite control a divergence, not a faulty controller.
HUGE = 1e100


def run(sampled, controller, x0, past, d, steps, dt, reference=None):
    """Run the loop for `x0` of shape (n,), or (n, B) as a batch.

    A controller that declares ``batched = True`` runs the batch at once on
    a plant whose step takes arrays (``sampled.batched``); otherwise the
    traces run one by one. With a `reference` ((p_r, N + 1) or (p_r, B, N +
    1)) the controller receives ``r_k`` as a fourth argument of ``control`` (and of ``predict``).
    """
    return _dispatch(sampled, controller, x0, past, d, steps, dt, None, reference)[:5]


def run_measured(sampled, controller, x0, past, d, steps, dt, sensing, reference=None):
    """The loop of an output-feedback controller: as :func:`run`, and also ``y`` and the estimates (or None)."""
    return _dispatch(sampled, controller, x0, past, d, steps, dt, sensing, reference)


def _dispatch(sampled, controller, x0, past, d, steps, dt, sensing, reference):
    if x0.ndim == 1:
        return _run(sampled, controller, x0, past, d, steps, dt, sensing, reference)
    if getattr(controller, "batched", False) and getattr(sampled, "batched", False):
        x, u, p, _, why, y, e = _run(sampled, controller, x0, past, d, steps, dt, sensing, reference)
        return x, u, p, steps, why, y, e
    return _one_by_one(sampled, controller, x0, past, d, steps, dt, sensing, reference)


def _one_by_one(sampled, controller, x0, past, d, steps, dt, sensing, reference):
    size = x0.shape[1]
    records = None
    why = {}
    for b in range(size):
        run_b = _run(sampled, controller, x0[:, b], past if past.ndim == 2 else past[:, b],
                     d if d is None or d.ndim == 2 else d[:, b], steps, dt,
                     None if sensing is None else sensing.trace(b),
                     reference if reference is None or reference.ndim == 2 else reference[:, b])
        last = run_b[3]
        if records is None:  # NaN beyond a trace's last sample
            records = [None if a is None else np.full(a.shape[:-1] + (size, steps + 1), np.nan)
                       for a in run_b[:3] + run_b[5:]]
        for record, a in zip(records, run_b[:3] + run_b[5:]):
            if record is not None:
                record[..., b, :last + 1] = a
        if run_b[4]:
            why[b] = run_b[4][0]
    assert records is not None  # a batch has at least one trace
    x, u, p, y, e = records
    return x, u, p, steps, why, y, e


def _run(sampled, controller, x0, past, d, steps, dt, sensing, reference=None):
    """One trace, or a batch run at once (then every column is its own trace and a diverged one is NaN)."""
    n, m = sampled.n, sampled.m
    traces = x0.shape[1:]
    history = history_for(controller, past, traces[0] if traces else None,
                          None if sensing is None else sensing.estimate)
    predicts = bool(getattr(controller, "predicts", False))
    x = np.empty((steps + 1, n) + traces)
    u = np.empty((steps + 1, m) + traces)
    p = np.empty((steps + 1, m, predicted_size(controller, n)) + traces) if predicts else None
    y = e = None
    if sensing is not None:
        y = np.empty((steps + 1, controller.p) + traces)
        e = np.empty((steps + 1, n) + traces) if callable(getattr(controller, "estimate", None)) else None
    x[0] = x0
    with np.errstate(all="ignore"):  # a diverging loop overflows in the controller and the plant: reported below
        sensor = None if sensing is None else sensing.sensor(x0, sensing.before)
        last, reason = _steps(sampled, controller, (x, u, p, y, e), history, d, steps, dt, traces,
                              sensor, None if sensing is None else sensing.noise, reference)
    finish = getattr(sampled, "finish", None)
    if finish is not None:
        finish(last, controller)
    x, u = np.moveaxis(x[:last + 1], 0, -1), np.moveaxis(u[:last + 1], 0, -1)
    p, y, e = (None if a is None else np.moveaxis(a[:last + 1], 0, -1) for a in (p, y, e))
    if traces:
        return x, u, p, last, mark_diverged(x, u, more=(y, e)), y, e
    return x, u, p, last, ({0: reason} if reason else {}), y, e


def _steps(sampled, controller, records, history, d, steps, dt, traces, sensor, noise, reference):
    """The time loop, filling the records (time first); returns the last sample reached and why it stopped.

    With a `sensor` the controller reads the measurements (plus the `noise`)
    in place of the state, and the sensor records each step once its input
    is known. With a `reference` it also receives ``r_k``.
    """
    n, m = sampled.n, sampled.m
    x, u, p, y, e = records
    for k in range(steps + 1):
        t = k * dt
        if sensor is None:
            seen = x[k].copy()
        else:
            seen = sensor.output() if noise is None else sensor.output() + noise[..., k]
            y[k] = seen
            if e is not None:
                e[k] = _read_array(controller.estimate(t, seen.copy(), history), (n,) + traces, "estimate", t)
        if reference is None:
            value = controller.control(t, seen.copy(), history)
        else:
            value = controller.control(t, seen.copy(), history, reference[..., k].copy())
        if traces:  # a diverged trace carries NaN on (marked at the end)
            u_k = _read_array(value, (m,) + traces, "control", t)
        else:  # one run stops at its last finite sample
            u_k = _read_control(controller, value, t, x[k], history)
            if u_k is None:
                return k - 1, f"the inputs at t = {t:g} are not finite (the state reached {_size(x[k]):.3g})"
        u[k] = u_k
        if p is not None:
            if reference is None:
                predicted = controller.predict(t, seen.copy(), history)
            else:
                predicted = controller.predict(t, seen.copy(), history, reference[..., k].copy())
            p[k] = _read_array(predicted, p.shape[1:], "predict", t)
        if k == steps:
            break
        held = np.concatenate([u_k, history.vector()])
        if sensor is not None:
            sensor.record(x[k], held, None if d is None else d[..., k])
        try:
            new = sampled.advance(t, x[k], held, None if d is None else d[..., k])
        except ArithmeticError as exc:
            return k, f"the plant step from t = {t:g} failed: {exc}"
        if traces:
            new = np.where(np.isfinite(new).all(axis=0), new, np.nan)  # a diverged trace stays NaN
        elif not np.all(np.isfinite(new)):
            return k, f"the state at t = {t + dt:g} is not finite"
        x[k + 1] = new
        history.push(u_k)
    return steps, ""


def predicted_size(controller, n):
    """How many values ``predict`` gives per channel: ``len(controller.prediction_labels)``, else the states ``n``."""
    labels = getattr(controller, "prediction_labels", None)
    return n if labels is None else len(labels)


def _size(x):
    with np.errstate(invalid="ignore"):
        return float(np.nanmax(np.abs(x), initial=0.0))


def _read_array(value, shape, method, t):
    """What the controller's `method` returned at `t`, as a float array of `shape`, or a clear error."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged sequences
        raise ValueError(f"`controller.{method}` must return an array of shape {shape}; at t = {t:g} it returned "
                         f"{type(value).__name__} ({exc}).") from None
    if array.dtype.kind not in "iuf":
        raise TypeError(f"`controller.{method}` must return real numbers, shape {shape}; at t = {t:g} it returned "
                        f"{type(value).__name__} {value!r:.60} (dtype {array.dtype}).")
    if array.shape == () and shape == (1,):
        array = array.reshape(1)
    if array.shape != shape:
        raise ValueError(f"`controller.{method}` must return shape {shape} (one entry per input channel"
                         f"{', per trace' if len(shape) > 1 and method == 'control' else ''}); at t = {t:g} it "
                         f"returned shape {array.shape}.")
    return array.astype(float)


def _read_control(controller, value, t, x, history):
    """``u_k`` of one run as a float array; None when it is not finite because the loop diverged (huge values)."""
    u = _read_array(value, (history.m,), "control", t)
    if np.all(np.isfinite(u)):
        return u
    if _size(x) > HUGE or _size(history.vector()) > HUGE:
        return None
    raise ValueError(f"`controller.control` must return finite inputs; at t = {t:g} it returned {u.tolist()} for the "
                     f"finite state {np.asarray(x).tolist()}. Check the controller ({controller!r:.60}).")
