"""A trust-region ascent by linear programs for max-min problems with nonsmooth constraints.

Each step linearizes every constraint ``c_j(x) >= 0`` at the current point
and solves the linear program

    maximize dt  subject to  c_j + g_j . (dx, dt) + s_j >= 0,  s_j >= 0,  |dx_i| <= r scale,

with an elastic slack ``s`` (penalized) so that it always has a solution.
The step is then checked on the true functions: it is taken only if the
objective (the problem's merit) improves, and the radius ``r`` grows or
shrinks with the ratio of the achieved to the predicted improvement. At a
max-min optimum as many constraints are active as there are variables (a
vertex of the linearization), where linear programs converge fast; where
eigenvalues coalesce the linearization is poor, steps are refused and the
radius shrinks: the method stops there instead of stepping blindly (the
nonsmooth points HIFOO and HANSO treat by gradient sampling).
"""

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

#: Weight of the elastic slack against the objective's unit.
SLACK_WEIGHT = 100.0
#: The run stops when its last `WINDOW` evaluations together improved the merit by less than this.
PROGRESS_TOL, WINDOW = 2e-3, 6
#: The run stops when the radius falls below this (relative to the gain's scale).
MIN_RADIUS = 1e-4


@dataclass
class Run:
    """What one ascent did: its best point, the merit after each evaluation, its radius and why it stopped."""

    point: Any
    radius: float
    merits: list[float] = field(default_factory=list)
    iterations: int = 0
    converged: bool = False
    reason: str = ""
    last: tuple[float, float] | None = None  # the last step tried: (predicted, achieved) improvement of the merit


def ascend(problem: Any, start: Any, *, radius: float = 0.05, max_iterations: int = 50,
           max_evaluations: int | None = None, run: Run | None = None) -> Run:
    """Maximize ``problem.merit`` from `start` (a point of `problem`) by trust-region linear programs.

    `problem` provides ``linearize(point) -> (c, G, upper)`` (constraints
    ``c + G @ [dx; dt] >= 0`` and the largest ``dt``), ``candidate(point, dx)
    -> point or None`` (the true point after a step, None if it violates a
    hard constraint), ``refused(point, candidate) -> bool`` (a refused step
    added a constraint), ``scale`` (of the variables), ``evaluations`` (a
    counter) and ``at_cap(point)`` (the merit cannot grow any more). A
    `run` that stopped for want of evaluations is continued where it was.
    """
    if run is None:
        run = Run(start, radius, [start.merit])
    point, radius, linear = run.point, run.radius, None
    what = getattr(problem, "what", "margin")  # the merit's name in the messages
    budget = None if max_evaluations is None else problem.evaluations + max_evaluations
    run.converged, run.reason = False, ""
    for _ in range(max_iterations):
        if problem.at_cap(point):
            run.converged = True
            run.reason = getattr(problem, "cap_reason",
                                 "the margin is within 0.01 of the largest the definition allows (1)")
            break
        if len(run.merits) > WINDOW and run.merits[-1] - run.merits[-1 - WINDOW] < PROGRESS_TOL:
            run.converged = True
            run.reason = f"its last {WINDOW} evaluations improved the {what} by less than {PROGRESS_TOL:g}"
            break
        if radius < MIN_RADIUS:
            run.converged = True
            run.reason = (f"the trust region shrank below {MIN_RADIUS:g}: no step improves the {what} "
                          "(a local maximum, possibly at coalescing eigenvalues)")
            break
        if budget is not None and problem.evaluations >= budget:
            run.reason = (f"the evaluation budget ran out ({problem.evaluations} evaluations) while the "
                          f"{what} still improved" + _distance(run, radius, what))
            break
        run.iterations += 1
        if linear is None:
            linear = problem.linearize(point)
        c, G, upper = linear
        step, predicted = _step(c, G, upper, radius * problem.scale)
        if step is None or predicted <= 1e-9:
            radius /= 4
            continue
        candidate = problem.candidate(point, step)
        if candidate is None:
            radius /= 2
            continue
        gain = candidate.merit - point.merit
        run.last = (predicted, gain)
        if gain > 0:
            point, linear = candidate, None
            ratio = gain / predicted
            radius = min(2 * radius, 0.5) if ratio > 0.75 else radius / 2 if ratio < 0.25 else radius
        else:
            if problem.refused(point, candidate):  # a new constraint: linearize again
                linear = None
            radius /= 4
        run.merits.append(point.merit)
    else:
        run.reason = (f"the step limit ({max_iterations}) was reached while the {what} still improved"
                      + _distance(run, radius, what))
    run.point, run.radius = point, radius
    return run


def _distance(run: Run, radius: float, what: str) -> str:
    """How far a run cut short is from its stopping tests: its recent progress, its last step, its radius."""
    merits, parts = run.merits, []
    if len(merits) > 1:
        window = min(WINDOW, len(merits) - 1)
        parts.append(f"its last {window} evaluations gained {merits[-1] - merits[-1 - window]:.3g} in the {what}, "
                     f"where it stops below {PROGRESS_TOL:g} over {WINDOW}")
    if run.last is not None:
        parts.append(f"its last step gained {run.last[1]:.3g} where {run.last[0]:.3g} was predicted")
    parts.append(f"its trust radius is {radius:.3g} of the gain's scale, where it stops below {MIN_RADIUS:g}")
    return " (" + "; ".join(parts) + ")"


def _step(c: NDArray[np.float64], G: NDArray[np.float64], upper: float,
          bound: float) -> tuple[NDArray[np.float64] | None, float]:
    """The linear program's step ``(dx, dt)`` (None if it failed) and its predicted ``dt``."""
    keep = np.isfinite(c) & np.all(np.isfinite(G), axis=1)  # a defective eigenvalue has no gradient
    c, G = c[keep], G[keep]
    p, width = G.shape
    cost = np.concatenate([np.zeros(width - 1), [-1.0], np.full(p, SLACK_WEIGHT)])
    A_ub = np.hstack([-G, -np.eye(p)])
    bounds = [(-bound, bound)] * (width - 1) + [(None, upper)] + [(0, None)] * p
    result = linprog(cost, A_ub=A_ub, b_ub=c, bounds=bounds, method="highs")
    if result.status != 0:
        return None, 0.0
    return result.x[:width - 1], float(result.x[width - 1])
