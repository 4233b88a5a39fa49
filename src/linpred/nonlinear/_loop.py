"""The time loop of a nonlinear plant: RK4 on Python floats between the instants where a delayed input switches.

:func:`linpred.simulate` checks the arguments, loads the history and builds
the result; this module only runs the loop.
"""

import math

import numpy as np

from ..sampled.history import InputHistory
from . import _rk4

__all__ = ["run"]


def _finite(values):
    return all(map(math.isfinite, values))


def run(plant, controller, x0, past, disturbance, schedule, steps, dt, substeps):
    """Run the loop; returns ``x`` (n, N'+1), ``u`` (m, N'+1), predictions or None, the last sample, the reason.

    `reason` is empty on success; on divergence the arrays end at the last
    sample with a finite state, finite inputs and finite predictions.
    """
    m, f, held = plant.m, plant.f, _rk4.held
    pieces = schedule.step_pieces()
    history = InputHistory.from_samples(past)
    evaluate, push, vector = controller._evaluate, history.push, history.vector
    x = x0.tolist()
    d = [0.0] * m if disturbance is None else None
    xs, us, ps = [x], [], [] if controller.predicts else None
    controller._validate(0.0, x, [0.0] * m + vector().tolist())
    reason = ""
    with np.errstate(all="ignore"):  # user functions written with NumPy overflow to inf, detected below
        for k in range(steps + 1):
            t = k * dt
            src = [0.0] * m + vector().tolist()
            try:
                u, P = evaluate(t, x, src)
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
            src[:m] = u
            if disturbance is not None:
                d = disturbance[:, k].tolist()
            if k == 0:
                plant.rhs(t, x, [src[index] + d[j] for j, index in enumerate(pieces[0][2])])
            try:
                for offset, h, take in pieces:
                    x = held(f, t + offset, x, [src[index] + dj for index, dj in zip(take, d)], h, substeps)
            except _rk4.Diverged as exc:
                reason = f"the plant step from t = {t:g} failed: {exc}"
                break
            if not _finite(x):
                reason = f"the state at t = {t + dt:g} is not finite"
                break
            xs.append(x)
            push(u)
    last = len(us) - 1
    n = plant.n
    x = np.array(xs[:last + 1], dtype=float).reshape(last + 1, n).T
    u = np.array(us, dtype=float).reshape(last + 1, m).T
    if ps is not None:
        ps = np.array(ps[:last + 1], dtype=float).reshape(last + 1, m, n).transpose(1, 2, 0)
    return x, u, ps, last, reason
