"""The time loop of a nonlinear plant: RK4 on Python floats between the instants where a delayed input switches.

:func:`linpred.simulate` checks the arguments, loads the history and builds
the result; for a linpred nonlinear controller on a nonlinear plant (the
plant's ``runner``), this module runs the loop on plain lists (one trace
here, a batch in :mod:`._batch`) and checks the integration error
(:class:`._rk4.ErrorEstimate`). Any other controller runs in the generic
loop of :mod:`linpred.loop`, through the plant's ``advance``.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import IntegrationAccuracyWarning, outside_stacklevel
from ..loop.history import InputHistory
from . import _rk4
from ._batch import run_batch

if TYPE_CHECKING:
    from ._feedback import _Feedback
    from ._model import Stepping

#: One trace: ``x``, ``u``, predictions or None, the last sample, the reason it stopped ("": it did not), the
#: error estimate.
SingleRun = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None, int, str, _rk4.ErrorEstimate]

__all__ = ["run"]


def _finite(values: Iterable[float]) -> bool:
    return all(map(math.isfinite, values))


def run(sampled: Stepping, controller: _Feedback, x0: NDArray[np.float64], past: NDArray[np.float64],
        disturbance: NDArray[np.float64] | None, steps: int) -> tuple[Any, Any, Any, int, dict[int, str]]:
    """Run the loop of a linpred nonlinear controller; returns ``x``, ``u``, predictions or None, the last sample, why.

    One trace (`x0` of shape (n,)): ``x`` (n, N'+1), ``u`` (m, N'+1); `why`
    is ``{0: reason}`` when the run stopped early, the arrays ending at the
    last sample with a finite state, finite inputs and finite predictions.
    A batch (`x0` of shape (n, B)): see :func:`._batch.run_batch`. Warns with
    :class:`~linpred.errors.IntegrationAccuracyWarning` when the estimated
    integration error exceeds :data:`._rk4.TOLERANCE`.
    """
    if x0.ndim == 2:
        x, u, ps, last, why, estimate, taken = run_batch(sampled, controller, x0, past, disturbance, steps, single)
    else:
        x, u, ps, last, reason, estimate = single(sampled, controller, x0, past, disturbance, steps)
        taken, why = last, ({0: reason} if reason else {})
    check_accuracy(estimate, taken, sampled.dt, sampled.substeps, controller)
    return x, u, ps, last, why


def single(sampled: Stepping, controller: _Feedback, x0: NDArray[np.float64], past: NDArray[np.float64],
           disturbance: NDArray[np.float64] | None, steps: int) -> SingleRun:
    """One trace: ``x``, ``u``, predictions, the last sample, the reason, the error estimate."""
    plant, dt, substeps = sampled.plant, sampled.dt, sampled.substeps
    m, f, pieces = plant.m, plant.f, sampled.pieces
    advance, estimate = _rk4.advance, _rk4.ErrorEstimate()
    history = InputHistory.from_samples(past)
    evaluate, push, vector = controller.evaluate, history.push, history.vector
    x = x0.tolist()
    d = [0.0] * m  # the disturbance, when given, replaces it before each step
    xs: list[list[float]] = [x]
    us: list[list[float]] = []
    ps: list[Any] | None = [] if controller.predicts else None
    controller.check(0.0, x, [0.0] * m + vector().tolist())
    reason = ""
    with np.errstate(all="ignore"):  # user functions written with NumPy overflow to inf, detected below
        for k in range(steps + 1):
            t = k * dt
            held = [0.0] * m + vector().tolist()
            try:
                u, P = evaluate(t, x, held)
            except _rk4.Diverged as exc:
                reason = f"the prediction at t = {t:g} failed: {exc}"
                break
            if not _finite(u):
                reason = f"the inputs at t = {t:g} are {u}"
                break
            if P is not None and not all(map(_finite, P)):
                reason = f"the prediction at t = {t:g} is not finite"
                break
            us.append(u)
            if ps is not None:
                ps.append(P)
            if k == steps:
                break
            held[:m] = u
            if disturbance is not None:
                d = disturbance[:, k].tolist()
            if k == 0:
                plant.rhs(t, x, [held[index] + d[j] for j, index in enumerate(pieces[0][2])])
            step = [(t + offset, h, [held[index] + dj for index, dj in zip(take, d)]) for offset, h, take in pieces]
            try:
                new = advance(_rk4.held, f, step, x, substeps)
            except _rk4.Diverged as exc:
                reason = f"the plant step from t = {t:g} failed: {exc}"
                break
            sampled.check(new, t + dt)
            if not _finite(new):
                reason = f"the state at t = {t + dt:g} is not finite"
                break
            if k % _rk4.STRIDE == 0:
                estimate.add(x, new, sampled.replay(step, x, 2 * substeps), functools.partial(sampled.replay, step, x))
            xs.append(new)
            x = new
            push(u)
    last = len(us) - 1
    n = plant.n
    x = np.array(xs[:last + 1], dtype=float).reshape(last + 1, n).T
    u = np.array(us, dtype=float).reshape(last + 1, m).T
    predictions = (None if ps is None else
                   np.array(ps[:last + 1], dtype=float).reshape(last + 1, m, n).transpose(1, 2, 0))
    return x, u, predictions, last, reason, estimate


def check_accuracy(estimate: _rk4.ErrorEstimate, taken: int | NDArray[np.int_], dt: float, substeps: int,
                   controller: object) -> None:
    """Warn when the estimated error of the plant integration exceeds :data:`._rk4.TOLERANCE`.

    Parameters
    ----------
    estimate : ErrorEstimate
    taken : int or numpy.ndarray of int
        Plant steps each trace took.
    dt : float
    substeps : int
    controller : Controller
    """
    figures = estimate.figures(taken)
    worst = int(np.argmax(figures)) if figures.ndim else None
    figure = float(np.max(figures))
    if not figure > _rk4.TOLERANCE:
        return
    trace = "" if worst is None else f" in trace {worst}"
    message = (f"The RK4 integration of the plant{trace} is estimated to be off by {figure:.2g} relative to the "
               f"state (tolerance {_rk4.TOLERANCE:g}; step doubling on one plant step in {_rk4.STRIDE}, "
               f"step h = dt / substeps = {dt / substeps:g}). ")
    better, after = estimate.recommend(figure, substeps)
    if better is None:
        message += (f"Even substeps={_rk4.MAX_REFINEMENT * substeps} leaves an estimated {after:.2g}: f is very "
                    "stiff or not smooth on this scale. Use a smaller dt or a model without the fast dynamics.")
    else:
        message += f"Pass substeps={better} to simulate (estimated error {after:.1g})"
        if getattr(controller, "substeps", better) < better:
            message += f", and build the PredictorFeedback with substeps={better}: it integrates with the same step"
        message += "."
    warnings.warn(message, IntegrationAccuracyWarning, stacklevel=outside_stacklevel())
