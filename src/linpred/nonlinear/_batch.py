"""B trajectories of a nonlinear loop at once: RK4 on arrays with a trailing batch axis.

The user's ``f(t, x, u)`` receives ``x`` of shape (n, B) and ``u`` of shape
(m, B) and returns (n, B); a law ``kappa(t, x)`` returns (B,). The loop is
the one of :mod:`._loop` with every list of floats replaced by an array over
the batch, in the same order of floating-point operations, so trace ``b``
reproduces the single run from ``x0[:, b]`` up to the last bits of the
elementary functions (NumPy's ``cos`` against :mod:`math`'s). Functions that
do not take a batch are detected on the first call (wrong shape, an error,
or other values than for one state) and the traces then run one by one.

The inputs live in one array ``record`` of shape (N + 1 + L, m, B), newest
first: row ``N - k`` holds ``u_k`` and row ``N + l`` the held input
``u_{-l}`` before ``t = 0``. At sample ``k`` the rows from ``N - k`` on are
``[u_k; u_{k-1}; ...; u_{k-L}]``, contiguous: the layout of
:meth:`Layout.held_inputs <linpred.loop.history.Layout.held_inputs>` that the
schedule's pieces index, so each piece reads its inputs with one fancy index
and no history is copied per step.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import VectorizationWarning, outside_stacklevel
from . import _rk4

if TYPE_CHECKING:
    from ._feedback import _Feedback
    from ._model import Law, NonlinearModel, Stepping, VectorField

#: What a run returns: ``x``, ``u``, predictions or None, the last sample, the reasons per trace, the estimate, the
#: plant steps per trace (see :func:`run_batch`).
BatchRun = tuple[Any, Any, Any, int, dict[int, str], _rk4.ErrorEstimate, Any]

__all__ = ["run_batch", "held", "with_laws"]

#: Smaller batches run one by one: below about 8 traces the per-call cost of NumPy outweighs the batch.
SMALL = 8


def held(f: VectorField, t: float, x: NDArray[np.float64], u: NDArray[np.float64], h: float,
         steps: int) -> NDArray[np.float64]:
    """:func:`._rk4.held` on arrays: `x` (n, B), `u` (m, B) held over ``[t, t + h]``."""
    h = h / steps
    h2, h6 = 0.5 * h, h / 6.0
    asarray = np.asarray
    for _ in range(steps):
        a = asarray(f(t, x, u))
        b = asarray(f(t + h2, x + h2 * a, u))
        c = asarray(f(t + h2, x + h2 * b, u))
        t = t + h
        d = asarray(f(t, x + h * c, u))
        x = x + h6 * (a + 2.0 * (b + c) + d)
    return x


def with_laws(f: VectorField, t: float, x: NDArray[np.float64], u: NDArray[np.float64], laws: Sequence[tuple[int, Law]],
              h: float, steps: int) -> NDArray[np.float64]:
    """:func:`._rk4.with_laws` on arrays: channel ``j`` of each ``(j, law)`` is ``law(t_s, x_s)`` at every stage."""
    h = h / steps
    h2, h6 = 0.5 * h, h / 6.0
    asarray = np.asarray

    def inputs(t: float, s: NDArray[np.float64]) -> NDArray[np.float64]:
        v = u.copy()  # a fresh array per stage: f may keep or return the one it is given
        for j, law in laws:
            v[j] = law(t, s)
        return v

    for _ in range(steps):
        a = asarray(f(t, x, inputs(t, x)))
        tm = t + h2
        s = x + h2 * a
        b = asarray(f(tm, s, inputs(tm, s)))
        s = x + h2 * b
        c = asarray(f(tm, s, inputs(tm, s)))
        t = t + h
        s = x + h * c
        d = asarray(f(t, s, inputs(t, s)))
        x = x + h6 * (a + 2.0 * (b + c) + d)
    return x


def run_batch(sampled: Stepping, controller: _Feedback, x0: NDArray[np.float64], past: NDArray[np.float64],
              disturbance: NDArray[np.float64] | None, steps: int, single: Callable[..., Any]) -> BatchRun:
    """Run B traces; returns ``x`` (n, B, N+1), ``u`` (m, B, N+1), predictions (m, n, B, N+1) or None,
    ``N``, the reasons per trace (trace -> text), the error estimate and the plant steps per trace.

    A trace that diverges is NaN from its first non-finite sample on (state,
    input or prediction: the samples the single run would drop); the others
    run to the end. `single` is the one-trace loop, used when a user
    function does not take a batch.
    """
    plant, dt, substeps = sampled.plant, sampled.dt, sampled.substeps
    n, m, size = plant.n, plant.m, x0.shape[1]
    length = past.shape[-1]
    record = np.zeros((steps + 1 + length, m, size))
    # Lag order: column l - 1 of `past` is u_{-l}, row steps + l of `record`.
    record[steps + 1:] = past.T[:, :, None] if past.ndim == 2 else past.transpose(2, 0, 1)
    flat = record.reshape(-1, size)
    width = (length + 1) * m
    pieces = sampled.pieces
    controller.check(0.0, x0[:, 0].tolist(), _held(past, m, 0))  # clear errors for wrong shapes, as one run
    if size < SMALL:
        return _one_by_one(sampled, controller, x0, past, disturbance, steps, single)
    problem = _vectorization_problem(plant, controller, x0, _first_inputs(pieces[0][2], flat[steps * m:],
                                                                          disturbance))
    if problem:
        warnings.warn(f"Running the {size} traces one by one: {problem}. Write f(t, x, u) and the laws for x of "
                      "shape (n, B) and u of shape (m, B) (NumPy functions, indexing x[i]) to run them at once.",
                      VectorizationWarning, stacklevel=outside_stacklevel())
        return _one_by_one(sampled, controller, x0, past, disturbance, steps, single)
    evaluate, f = controller.evaluate_batch, plant.f
    rows = [(offset, h, np.array(take)) for offset, h, take in pieces]
    X = np.empty((steps + 1, n, size))
    X[0] = x = x0
    P = np.empty((steps + 1, m, n, size)) if controller.predicts else None
    alive, last = np.ones(size, dtype=bool), np.full(size, steps)
    why: dict[int, str] = {}
    estimate = _rk4.ErrorEstimate((size,))
    isfinite = np.isfinite
    with np.errstate(all="ignore"):  # diverged traces carry inf and NaN until they are blanked below
        for k in range(steps + 1):
            t = k * dt
            window = flat[(steps - k) * m:(steps - k) * m + width]  # [u_k; u_{k-1}; ...; u_{k-L}]
            u, p = evaluate(t, x, window)
            record[steps - k] = u
            ok = isfinite(u).all(axis=0)
            if P is not None:
                P[k] = p
                ok &= isfinite(P[k]).all(axis=(0, 1))
            if not ok.all():
                _stop(alive, ok, last, why, k - 1, f"the inputs or predictions at t = {t:g} are not finite")
                if not alive.any():
                    break
            if k == steps:
                break
            d = 0.0 if disturbance is None else _load(disturbance, k)
            step = [(t + offset, h, window[r] + d) for offset, h, r in rows]
            new = _rk4.advance(held, f, step, x, substeps)
            ok = isfinite(new).all(axis=0)
            if not ok.all():
                _stop(alive, ok, last, why, k, f"the state at t = {t + dt:g} is not finite")
            if k % _rk4.STRIDE == 0:
                estimate.add(x, new, _rk4.advance(held, f, step, x, 2 * substeps),
                             _replay(f, step, x), alive)
            X[k + 1] = x = new
            if not alive.any():
                break
    inputs = record[steps::-1]  # u_0, ..., u_N
    for b in np.flatnonzero(~alive):
        X[last[b] + 1:, :, b] = np.nan
        inputs[last[b] + 1:, :, b] = np.nan
        if P is not None:
            P[last[b] + 1:, :, :, b] = np.nan
    predictions = None if P is None else P.transpose(1, 2, 3, 0)
    return (X.transpose(1, 2, 0), inputs.transpose(1, 2, 0), predictions, steps, why, estimate, last)


def _held(past: NDArray[np.float64], m: int, b: int) -> list[float]:
    """The flat held inputs ``[0 (u_k); u_{-1}; u_{-2}; ...]`` of trace `b` at ``t = 0`` (the controller's check)."""
    window = past if past.ndim == 2 else past[:, b]
    return [0.0] * m + window.T.ravel().tolist()


def _first_inputs(take: Sequence[int], held: NDArray[np.float64],
                  disturbance: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """Plant inputs on the first piece of the first step, (m, B), with ``u_0 = 0`` (a point to try ``f`` at)."""
    return held[np.array(take)] + (0.0 if disturbance is None else _load(disturbance, 0))


def _vectorization_problem(plant: NonlinearModel, controller: _Feedback, x0: NDArray[np.float64],
                           u0: NDArray[np.float64]) -> str | None:
    """None when ``f`` (and the predictor's model) and the laws take a batch; else what went wrong, in words.

    Each function is called once on the batch at ``t = 0`` and its output
    compared, in shape and on a few traces in value, with calls on one state.
    """
    size = x0.shape[1]
    calls: list[tuple[str, Callable[..., Any], tuple[NDArray[np.float64], ...], tuple[int, ...]]] = [
        ("f", plant.f, (x0, u0), (plant.n, size))]
    model = getattr(controller, "model", None)
    if model is not None and model.f is not plant.f:
        calls.append(("the predictor model's f", model.f, (x0, u0), (model.n, size)))
    calls += [(f"kappas[{i}]", kappa, (x0,), (size,)) for i, kappa in enumerate(controller.laws)]
    probes = sorted({0, size // 2, size - 1})
    for name, function, args, shape in calls:
        try:
            out = np.asarray(function(0.0, *args), dtype=float)
        except Exception as exc:  # noqa: BLE001 - any failure on arrays means: run the traces one by one
            return f"`{name}` raised {type(exc).__name__} ({exc}) for x of shape {x0.shape}"
        if out.shape != shape:
            return f"`{name}` returned shape {out.shape} for x of shape {x0.shape}, not {shape}"
        for b in probes:
            try:
                one = np.asarray(function(0.0, *(a[:, b].tolist() for a in args)), dtype=float)
            except Exception:  # noqa: BLE001 - the single runs will raise it with the usual message
                one = None
            if one is None or not np.allclose(out[..., b], one, rtol=1e-12, atol=1e-12 * np.abs(one).max(initial=1.0),
                                               equal_nan=True):
                return f"`{name}` gives other values for trace {b} of a batch than for that state alone"
    return None


def _replay(f: VectorField, step: list[tuple[float, float, NDArray[np.float64]]],
            x: NDArray[np.float64]) -> Callable[[int], NDArray[np.float64]]:
    """``replay(substeps)``: the plant step again, all traces (only for the recommendation of a warning)."""
    return lambda substeps: _rk4.advance(held, f, step, x, substeps)


def _load(disturbance: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """``d_k`` as (m, 1) when shared by the traces, (m, B) when one per trace."""
    return disturbance[:, k, None] if disturbance.ndim == 2 else disturbance[:, :, k]


def _stop(alive: NDArray[np.bool_], ok: NDArray[np.bool_] | np.bool_, last: NDArray[np.int_], why: dict[int, str],
          sample: int, reason: str) -> None:
    """Mark the live traces that are not `ok` as diverged after `sample`."""
    for b in np.flatnonzero(alive & ~ok):
        last[b], why[int(b)] = sample, reason
    alive &= ok


def _one_by_one(sampled: Stepping, controller: _Feedback, x0: NDArray[np.float64],
                past: NDArray[np.float64], disturbance: NDArray[np.float64] | None, steps: int,
                single: Callable[..., Any]) -> BatchRun:
    """The batch as B single runs, padded with NaN after a trace diverged: the same return values as run_batch."""
    n, m, size = sampled.n, sampled.m, x0.shape[1]
    x = np.full((n, size, steps + 1), np.nan)
    u = np.full((m, size, steps + 1), np.nan)
    predictions = np.full((m, n, size, steps + 1), np.nan) if controller.predicts else None
    last = np.empty(size, dtype=int)
    why: dict[int, str] = {}
    estimates = []
    for b in range(size):
        db = disturbance if disturbance is None or disturbance.ndim == 2 else disturbance[:, b]
        xb, ub, pb, last[b], reason, estimate = single(sampled, controller, x0[:, b], past if past.ndim == 2
                                                       else past[:, b], db, steps)
        x[:, b, :xb.shape[1]], u[:, b, :ub.shape[1]] = xb, ub
        if predictions is not None:
            predictions[:, :, b, :pb.shape[2]] = pb
        if reason:
            why[b] = reason
        estimates.append(estimate)
    return x, u, predictions, steps, why, _rk4.ErrorEstimate.stack(estimates), last
