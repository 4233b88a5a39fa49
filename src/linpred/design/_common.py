"""What the margin design and the range design share: the checks of their arguments, the starts, the search.

The starts are pole placement at ``-decay (1, 1.5, 2, ...)`` and at
``-decay (1, 1.1, 1.2, ...)``, LQR on ``A + decay I`` and the user's; the
search gives each start a few evaluations of the trust-region ascent
(:mod:`._ascent`) and continues the most promising one.
"""

import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_gain
from ..analysis.sampled.stability import loop_stability
from ..exact._sensitivity import GainFamily
from ..linear.system import DelaySystem
from ._ascent import Run, ascend
from ._problem import RobustProblem
from .gains import _require_stabilizable, lqr_gain, place_gain, uncontrollable_modes

#: Steps of the final ascent; evaluations of each start's first ascent.
MAX_ITERATIONS, EXPLORE = 50, 12
#: Initial trust-region radius, relative to the largest entry of the starting gain.
RADIUS = 0.05


def _price_line(norm: float, start_norm: float, h2: float, start_h2: float, peak: float, start_peak: float,
                start: str, bound: float | None) -> str:
    """The price of the design against its best start, in words."""
    return (f"Price: gain norm ||K||_2 {norm:.4g} against {start_norm:.4g} for {start}"
            + (f" (bound {bound:.4g})" if bound is not None else "")
            + f"; H2 norm from the load disturbance to the inputs {h2:.4g} against {start_h2:.4g}; peak input of a "
            f"unit state step {peak:.4g} against {start_peak:.4g}.")


def _check_plant(plant: object) -> DelaySystem:
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem (the model the predictor is built on); found "
                        f"{type(plant).__name__}. Build one with DelaySystem(A, B, delays).")
    return plant


def _check_plants(plants: Any, model: DelaySystem) -> tuple[DelaySystem, ...]:
    if isinstance(plants, DelaySystem):
        plants = (plants,)
    try:
        plants = tuple(plants)
    except TypeError:
        raise TypeError(f"`plants` must be a sequence of linpred.DelaySystem; found {type(plants).__name__}.") from None
    for i, plant in enumerate(plants):
        if not isinstance(plant, DelaySystem):
            raise TypeError(f"`plants[{i}]` must be a linpred.DelaySystem; found {type(plant).__name__}.")
        if (plant.n, plant.m) != (model.n, model.m):
            raise ValueError(f"`plants[{i}]` has n={plant.n} states and m={plant.m} inputs; the model `plant` has "
                             f"n={model.n}, m={model.m}. Every plant must have the model's dimensions (the same "
                             "states and inputs, other matrices or delays).")
    return plants


def _check_decay(plant: DelaySystem, decay: float) -> None:
    """Refuse a decay no gain reaches: the uncontrollable modes stay where they are."""
    _require_stabilizable(plant.A, plant.B, "robust_gain")  # the tolerance every design function uses
    modes = uncontrollable_modes(plant)
    if modes.size == 0:
        return
    slowest = float(modes.real.max())
    if decay > -slowest:
        raise ValueError(f"`decay` = {decay:g} is not reachable: the uncontrollable eigenvalue "
                         f"{modes[np.argmax(modes.real)]:.6g} of A stays where it is for every gain, so "
                         f"max Re eig(A + B K) >= {slowest:.6g}. The largest reachable decay is {-slowest:.6g}.")


def _starts(plant: DelaySystem, decay: float, start: Any) -> list[tuple[str, NDArray[np.float64]]]:
    """``[(name, K)]``: the user's starts, pole placement at ``-decay (1, 1.5, 2, ...)`` and clustered at
    ``-decay (1, 1.1, 1.2, ...)``, and LQR on ``A + decay I``."""
    starts = []
    if start is not None:
        given = [start] if np.ndim(start) == 2 else list(start)
        for i, K in enumerate(given):
            name = "start" if len(given) == 1 else f"start[{i}]"
            starts.append((name, check_gain(K, plant.n, plant.m, name=name)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an ill-conditioned placement is still a start
        for name, spread in (("place", 0.5), ("place-clustered", 0.1)):
            try:
                starts.append((name, place_gain(plant, -decay * (1 + spread * np.arange(plant.n)))))
            except ValueError:  # uncontrollable (stable) modes: LQR still works
                pass
        try:
            starts.append(("lqr", lqr_gain((plant.A + decay * np.eye(plant.n), plant.B), np.eye(plant.n),
                                           np.eye(plant.m))))
        except ValueError:
            pass
    return starts


def _nominally_stable(family: GainFamily, decay: float, starts: list[tuple[str, NDArray[np.float64]]]) -> bool:
    """Whether one of `starts`, moved onto `decay`, gives a predictor whose nominal sampled loop is stable."""
    problem = RobustProblem(family, [], decay, ())
    for _, K in starts:
        repaired = problem.repair(K)
        if repaired is None:
            continue
        try:
            controller = family.controller(repaired)
        except ValueError:  # an overflowing horizon
            continue
        if loop_stability(family.model, controller, count=1).spectral_radius < 1:
            return True
    return False


def _require_sampled_decay(family: GainFamily, decay: float, start: Any) -> None:
    """Refuse a decay at which no start gives a stable nominal sampled loop, naming the largest at which one does.

    ``A + B K`` may decay as fast as asked while the sampled loop ``F + G K`` is unstable (a scalar integrator:
    ``1 + dt K`` leaves the unit disk for ``K < -2 / dt``); from such starts every margin is 0. The largest decay
    is found by bisection (to 1 %) on the built-in starts at each decay.
    """
    model = family.model
    if _nominally_stable(family, decay, _starts(model, decay, start)):
        return
    low, high = decay, decay
    for _ in range(60):
        low /= 2
        if _nominally_stable(family, low, _starts(model, low, None)):
            break
    else:
        raise ValueError(f"`decay` = {decay:g} is not reachable by the sampled loop at dt={family.dt:g}: no starting "
                         f"gain gives a stable nominal sampled loop at any decay down to {low:.3g}. Sample faster "
                         "(a smaller `dt`).")
    while high > 1.01 * low:
        middle = np.sqrt(low * high)
        if _nominally_stable(family, middle, _starts(model, middle, None)):
            low = middle
        else:
            high = middle
    raise ValueError(f"`decay` = {decay:g} is not reachable by the sampled loop at dt={family.dt:g}: at that decay "
                     "no starting gain (pole placement, LQR, and `start` if given) gives a stable nominal sampled "
                     "loop, so every delay error, even none, is unstable. The largest decay at which one does is "
                     f"{low:.3g} (to 1 %). Ask for at most that, or sample faster (a smaller `dt`).")


def _search(problem: Any, points: list[Any], budget: int, explore: int = EXPLORE) -> Run:
    """`explore` evaluations from every start (the best final gain need not come from the best start), then the
    most promising run continued with what is left of `budget`."""
    runs = []
    for point in points:
        problem.scale = max(1.0, float(np.abs(point.K).max()))
        runs.append(ascend(problem, point, radius=RADIUS, max_evaluations=explore))
        if problem.at_cap(runs[-1].point):
            break
    best = max(runs, key=lambda run: run.point.merit)
    if not best.converged:
        problem.scale = max(1.0, float(np.abs(best.point.K).max()))
        best = ascend(problem, None, max_iterations=MAX_ITERATIONS,
                      max_evaluations=max(budget - problem.evaluations, 0), run=best)
    return best
