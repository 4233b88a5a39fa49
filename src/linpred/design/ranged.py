"""Gains for a stated range of delays: proved stable on all of it, the fastest found (``robust_gain(delay_range=...)``).

:func:`~linpred.robust_gain` with `delay_range` lands here. The problem (the
sampled plants of the range, the certificate, the linearization) is in
:mod:`._range`; the starts, the checks and the search are the margin
design's (:mod:`._common`). See :ref:`theory-robust-gain`.
"""

import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._result import Result
from .._validation import positive_scalar, show_progress, shown
from ..analysis.sampled.stability import Engine, loop_stability
from ..blas import limited
from ..errors import DesignAccuracyWarning, DesignInfeasibleError
from ..exact._sensitivity import GainFamily
from ..linear.controllers import METHODS, PredictorFeedback
from ..linear.system import DelaySystem
from ._ascent import Run, ascend
from ._effort import price
from ._range import FLOOR, INFEASIBLE, DelayRange, RangeProblem, certify, check_delay_range, dominant
from .gains import _require_stabilizable
from ._common import (EXPLORE, MAX_ITERATIONS, RADIUS, _check_decay, _check_plant, _check_plants, _price_line,
                      _require_sampled_decay, _search, _starts)

__all__ = ["RangeDesign"]

#: Evaluations (each on every sampled plant), certificate rounds, decays tried for a start.
RANGE_BUDGET, ROUNDS, LADDER = 60, 3, 8
#: Faster decays tried after a decay-maximizing ascent, and the evaluations of each of its starts.
CONTINUATION, TRIAL = 8, 12


@dataclass(frozen=True, eq=False, repr=False)
class RangeDesign(Result):
    """A gain designed for a stated range of delays: stable on all of it (proved), the fastest found.

    Attributes
    ----------
    K : numpy.ndarray, shape (m, n)
        The gain, ``u = K x``.
    objective : str
        ``"decay"`` (no decay stated: the nominal decay was maximized) or
        ``"rate"`` (the decay was met and the worst rate over the range maximized).
    low, high : numpy.ndarray, shape (m,)
        The range of input delays, in seconds.
    factors : tuple of float or None
        ``(low, high)`` when the range is a common factor of the model's delays.
    certified : bool
        Whether the loop is proved stable on the whole range (always True
        for a returned design: :func:`~linpred.robust_gain` refuses otherwise).
    certificate : str
        What was proved: for factors, along the family of every delay by one
        factor (the certified first crossing, ``linpred.exact.edges.first_crossing``); for
        a box, on the whole box (``linpred.exact.edges.certify_box``).
    held : tuple of float or None
        For factors: the common factors between which the loop is proved
        stable, searched from 0 to twice the range's upper factor (the
        range held, beyond the one asked for).
    decay : float or None
        The required decay (None when it was maximized).
    achieved_decay : float
        ``-max Re eig(A + B K)``.
    worst_rate : float
        The smallest decay rate ``-ln rho / dt`` of the loop over the
        range, SAMPLED (not certified): over the sampled plants of the
        design and a finer set of the range with its ends (201 factors, or
        9 delays per uncertain channel of a box).
    worst_delays : numpy.ndarray, shape (m,)
        The input delays of the plant of `worst_rate`.
    dt : float
    method : str
    plant : DelaySystem
        The model the predictor is built on.
    plants : tuple of DelaySystem
        The extra plants the loop must also be stable on.
    plant_radii : numpy.ndarray
        Spectral radius of the loop on each of `plants`.
    samples : int
        Sampled plants the ascent judged its steps on (certificate failures included).
    start_names : tuple of str
    start_gains : tuple of numpy.ndarray
    start_values : numpy.ndarray
        The objective at each start (NaN where the start breaks a requirement).
    iterations, evaluations : int
        Steps of the final ascent; evaluations (each on every sampled plant) of all of them.
    rounds : int
        Certificates checked (one more for each plant the samples missed).
    seconds : float
    converged : bool
    message : str
    gain_norm, start_gain_norm, input_h2, start_input_h2, peak_input, start_peak_input : float
        The price against the best start (see :class:`~linpred.results.RobustDesign`).
    max_gain_norm : float or None

    Examples
    --------
    An integrator whose delay is between half and twice the model's 0.2 s:

    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    >>> design = linpred.robust_gain(sys, 0.1, delay_range=(0.5, 2.0), decay=1.0)
    >>> design.certified, design.factors, bool(design.worst_rate > 0), bool(design.held[1] >= 2.0)
    (True, (0.5, 2.0), True, True)
    """

    K: np.ndarray
    objective: str
    low: np.ndarray
    high: np.ndarray
    factors: tuple[float, float] | None
    certified: bool
    certificate: str
    held: tuple[float, float] | None
    decay: float | None
    achieved_decay: float
    worst_rate: float
    worst_delays: np.ndarray
    dt: float
    method: str
    plant: DelaySystem
    plants: tuple
    plant_radii: np.ndarray
    samples: int
    start_names: tuple
    start_gains: tuple
    start_values: np.ndarray
    iterations: int
    evaluations: int
    rounds: int
    seconds: float
    converged: bool
    message: str
    gain_norm: float
    start_gain_norm: float
    input_h2: float
    start_input_h2: float
    peak_input: float
    start_peak_input: float
    max_gain_norm: float | None = None

    _repr_fields = ("objective", "achieved_decay", "worst_rate", "certified")

    def __float__(self) -> float:
        return float(self.achieved_decay if self.objective == "decay" else self.worst_rate)

    def _value(self, name: str) -> Any:
        return None if name == "seconds" else getattr(self, name)  # wall time is not part of what was found

    @property
    def worst_plant(self) -> DelaySystem:
        """The plant of `worst_rate`: the model with `worst_delays`."""
        return self.plant.with_delays(self.worst_delays)

    def controller(self, dt: float | None = None) -> PredictorFeedback:
        """The :class:`~linpred.PredictorFeedback` with this gain, on the design's model.

        Parameters
        ----------
        dt : float, optional
            Sample period; default the design's (at another period the range is not the one proved here).

        Returns
        -------
        PredictorFeedback

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
        >>> linpred.robust_gain(sys, 0.1, delay_range=(0.5, 2.0), decay=1.0).controller().dt
        0.1
        """
        return PredictorFeedback(self.plant, self.K, self.dt if dt is None else dt, method=self.method)

    @property
    def summary(self) -> str:
        """The design in words: the range and its proof, the decay, the worst rate, the price, the optimizer."""
        span = (f"every delay by one factor in [{self.factors[0]:.6g}, {self.factors[1]:.6g}]"
                if self.factors is not None else
                "the delays " + ", ".join(f"[{lo:.4g}, {hi:.4g}]" for lo, hi in zip(self.low, self.high)) + " s")
        head = (f"Gain for {span}, dt={self.dt:g}, {self.method} predictor: "
                + ("PROVED stable on the whole range" if self.certified else "NOT proved stable on the whole range")
                + f" ({self.certificate}); ")
        if self.objective == "decay":
            head += f"nominal decay {self.achieved_decay:.6g} maximized."
        else:
            head += f"decay >= {self.decay:.6g} (achieved {self.achieved_decay:.6g}), worst rate maximized."
        lines = [head]
        lines.append(f"Worst decay rate over the range {self.worst_rate:.6g} (SAMPLED, not certified: over "
                     f"{self.samples} design samples and a finer set with the range's ends), on the plant with "
                     "delays " + ", ".join(f"{d:.4g}" for d in self.worst_delays) + " s.")
        if self.held is not None:
            lines.append(f"Proved stable for every common factor of the delays in [{self.held[0]:.6g}, "
                         f"{self.held[1]:.6g}] (the range held).")
        lines.append("Starts: " + ", ".join(f"{name} {value:.4g}" for name, value in
                                            zip(self.start_names, self.start_values)) + ".")
        best = int(np.nanargmax(self.start_values)) if np.any(np.isfinite(self.start_values)) else 0
        lines.append(_price_line(self.gain_norm, self.start_gain_norm, self.input_h2, self.start_input_h2,
                                 self.peak_input, self.start_peak_input, self.start_names[best], self.max_gain_norm))
        if self.plants:
            lines.append(f"Stable on {int((self.plant_radii < 1).sum())} of the {len(self.plants)} extra plants "
                         "(spectral radii " + ", ".join(f"{r:.6g}" for r in self.plant_radii) + ").")
        verdict = "converged" if self.converged else "NOT CONVERGED"
        lines.append(f"{verdict} after {self.iterations} steps ({self.evaluations} evaluations, {self.rounds} "
                     f"certificate(s), {self.seconds:.3g} s): {self.message}.")
        return "\n".join(lines)


def range_gain(plant: DelaySystem, dt: float, decay: float | None, delay_range: ArrayLike,
                plants: Sequence[DelaySystem], method: str, start: ArrayLike | Sequence[ArrayLike] | None,
                max_gain_norm: float | None, progress: bool | None) -> RangeDesign:
    """:func:`~linpred.robust_gain` with `delay_range`: checks, the design, the refusals."""
    began = time.perf_counter()
    plant = _check_plant(plant)
    dt = positive_scalar(dt, "dt")
    if decay is not None:
        decay = positive_scalar(decay, "decay")
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}; found {shown(method)}.")
    span = check_delay_range(delay_range, plant)
    extra = _check_plants(plants, plant)
    bound = None if max_gain_norm is None else positive_scalar(max_gain_norm, "max_gain_norm")
    show = show_progress(progress)
    _require_stabilizable(plant.A, plant.B, "robust_gain")
    if decay is not None:
        _check_decay(plant, decay)
    bar = None
    if show:
        from tqdm import tqdm  # only when a bar is drawn

        # Without a decay the continuation's trials add evaluations beyond the budget: no total then.
        bar = tqdm(total=RANGE_BUDGET if decay is not None else None, desc="robust_gain", unit="evaluation",
                   file=sys.stderr)
    try:
        with limited("loop"):
            result = _range_design(plant, dt, decay, span, extra, method, start, bound, bar)
    finally:
        if bar is not None:
            bar.close()
    result = replace(result, seconds=time.perf_counter() - began)
    if not result.converged:
        warnings.warn(f"robust_gain did not converge: {result.message}. The gain returned is the best found "
                      "(proved stable on the whole range).", DesignAccuracyWarning, stacklevel=3)
    return result


def _range_starts(problem: RangeProblem, span: DelayRange, start: Any) -> tuple[list[str], list[Any]]:
    """The starting points: at the decay if given, else at the largest decay of a ladder (halving from ``1 / D``)
    at which a built-in start is stable on every sampled plant (the user's starts as given)."""
    family, decay = problem.family, problem.decay
    model = family.model
    names, points = [], []

    def add(candidates: list[tuple[str, NDArray[np.float64]]]) -> None:
        for name, K in candidates:
            if problem.repairer is not None:
                repaired = problem.repairer.repair(K)
                if repaired is None:
                    continue
                K = repaired
            point = problem.evaluate(K)
            if point is not None:
                names.append(name)
                points.append(point)

    if decay is not None:
        add(_starts(model, decay, start))
        return names, points
    if start is not None:
        add([item for item in _starts(model, 1.0, start) if item[0].startswith("start")])
    user = len(points)

    def feasible(level: float) -> bool:
        """Add the built-in starts at `level`; whether one of them holds the sampled range."""
        before = len(points)
        add(_starts(model, level, None))
        return any(point.merit > INFEASIBLE / 2 for point in points[before:])

    level, found, last = 1.0 / max(float(span.high.max()), family.dt), False, len(points)
    for _ in range(LADDER):  # down until a start holds the sampled range
        last = len(points)
        found = feasible(level)
        if found:
            break
        level /= 2
    for _ in range(LADDER if found else 0):  # then up while one does: the fastest of them
        mark = len(points)
        faster = feasible(2 * level)
        if not faster:
            del names[mark:], points[mark:]
            break
        level, found, last = 2 * level, faster, mark
    return names[:user] + names[last:], points[:user] + points[last:]


def _range_design(plant: DelaySystem, dt: float, decay: float | None, span: DelayRange,
                  plants: tuple[DelaySystem, ...], method: str, start: ArrayLike | Sequence[ArrayLike] | None,
                  max_gain_norm: float | None, bar: Any) -> RangeDesign:
    """The ascents on the sampled plants, the certificate after each, the result (see :func:`~linpred.robust_gain`)."""
    family = GainFamily(plant, dt, method)
    family.controller(np.zeros((plant.m, plant.n)))  # a dt that does not divide the delays is named here
    if decay is not None:
        _require_sampled_decay(family, decay, start)
    problem = RangeProblem(family, span, "decay" if decay is None else "rate", decay, plants, max_gain_norm)
    problem.progress = bar
    names, points = _range_starts(problem, span, start)
    if not points:
        raise ValueError("robust_gain: no starting gain gives a predictor that can be built (the prediction "
                         "horizon overflows floating point: see PredictorFeedback). Ask for a smaller decay.")
    values = np.array([p.merit if p.merit > INFEASIBLE / 2 else np.nan for p in points])
    best = _search(problem, points, RANGE_BUDGET)
    if decay is None and best.point.merit > INFEASIBLE / 2:
        best = _faster(problem, best)
    reach = (0.0, 2 * span.factors[1]) if span.factors else None  # a factor range: the range held, beyond it
    rounds, proof = 0, None
    while best.point.merit > INFEASIBLE / 2 and (decay is None or best.point.worst > 0):
        proof = certify(best.point.controller, plant, span, reach=reach)
        rounds += 1
        if proof.certified or proof.failed is None or rounds > ROUNDS:
            break
        problem.add_sample(proof.failed)  # a plant the samples missed: judge every step on it too
        point = problem.evaluate(best.point.K)
        assert point is not None  # the same gain as before
        best = ascend(problem, point, radius=best.radius, max_iterations=MAX_ITERATIONS,
                      max_evaluations=EXPLORE + max(RANGE_BUDGET - problem.evaluations, 0))
    point = best.point
    controller = point.controller
    if proof is None or proof.failed is not None:  # none yet, or of an earlier gain
        proof = certify(controller, plant, span, reach=reach)
    if not (proof.certified and point.merit > INFEASIBLE / 2 and (decay is None or point.worst > 0)):
        _refuse_range(plant, span, decay, point, proof.edges, max_gain_norm, plants)
    held = proof.edges
    fine = [plant.with_delays(d) for d in span.fine()] + problem.samples
    engine = Engine(controller)
    radii = np.array([abs(dominant(engine, engine.loop(p), p)[0]) for p in fine])
    worst = int(np.argmax(radii))
    extra_radii = np.array([loop_stability(p, controller).spectral_radius for p in plants])
    best_start = points[int(np.nanargmax(values))] if np.any(np.isfinite(values)) else points[0]
    own, first = (price(plant, K, dt, method) for K in (point.K, best_start.K))
    return RangeDesign(point.K.copy(), problem.objective, span.low, span.high, span.factors, True, span.proof,
                       held, decay, point.decay, float(-np.log(radii[worst]) / dt), fine[worst].delays.copy(), dt,
                       method, plant, plants, extra_radii, len(problem.samples), tuple(names),
                       tuple(p.K.copy() for p in points), values, best.iterations, problem.evaluations, rounds, 0.0,
                       best.converged, best.reason, own.gain_norm, first.gain_norm, own.input_h2, first.input_h2,
                       own.peak_input, first.peak_input, max_gain_norm)


def _faster(problem: RangeProblem, run: Run) -> Run:
    """Continuation of a decay-maximizing run: a faster decay tried by the worst-rate problem at that decay.

    Maximizing the decay drives the eigenvalues of ``A + B K`` together, where
    their gradients fail, and the ascent stops short in the basin of its
    start (on two coupled channels, at 0.96 where 4.07 holds the range). At
    a decay ``(1 + s)`` times the one found, the worst-rate problem (which
    holds the decay by Newton steps) starts from the gain found and the
    built-in starts at that decay, and stops as soon as every sampled plant
    decays at ``FLOOR`` of it; then the decay ascent goes on from there.
    ``s`` starts at 1/2 and is halved at each failure (down to 1/50, at
    most `CONTINUATION` tries).
    """
    family, span = problem.family, problem.span
    share, tries = 0.5, 0
    while tries < CONTINUATION and share >= 0.02:
        tries += 1
        target = run.point.decay * (1 + share)
        trial = RangeProblem(family, span, "rate", target, problem.plants, problem.max_gain_norm)
        trial.samples, trial.goal, trial.progress = problem.samples, FLOOR * target, problem.progress
        assert trial.repairer is not None
        gains = [run.point.K] + [K for _, K in _starts(family.model, target, None)]
        repaired = [K for K in (trial.repairer.repair(K) for K in gains) if K is not None]
        starts = [point for point in (trial.evaluate(K) for K in repaired) if point is not None]
        found = _search(trial, starts, (len(starts) + 1) * TRIAL, TRIAL) if starts else None
        problem.evaluations += trial.evaluations
        if found is None or not trial.at_cap(found.point):
            share /= 2
            continue
        point = problem.evaluate(found.point.K)
        if point is None or point.merit <= run.point.merit:
            share /= 2
            continue
        problem.scale = max(1.0, float(np.abs(point.K).max()))
        run = ascend(problem, point, radius=RADIUS, max_evaluations=EXPLORE)
    return run


def _refuse_range(plant: DelaySystem, span: DelayRange, decay: float | None, point: Any,
                  held: tuple[float, float] | None, max_gain_norm: float | None,
                  plants: tuple[DelaySystem, ...]) -> None:
    """Raise :class:`DesignInfeasibleError`: no gain found holds the range and the requirements; name the best
    found (the range it holds, its norm against the bound, whether the extra plants are stable)."""
    asked = (f"every delay by a factor in [{span.factors[0]:g}, {span.factors[1]:g}]" if span.factors else
             "the box of delays " + ", ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(span.low, span.high)) + " s")
    at = f" at `decay` = {decay:g}" if decay is not None else ""
    bound = f" with ||K||_2 <= {max_gain_norm:g}" if max_gain_norm is not None else ""
    found = (f"the best gain found is proved stable for common factors in [{held[0]:.4g}, {held[1]:.4g}]"
             if held is not None else "the best gain found is not proved stable on all of it (worst sampled rate "
             f"{point.worst:.4g})")
    if max_gain_norm is not None:
        found += f", with ||K||_2 = {np.linalg.norm(point.K, 2):.4g}"
    if plants:
        stable = all(loop_stability(extra, point.controller, count=1).stable for extra in plants)
        found += ", stable on every extra plant" if stable else ", NOT stable on every extra plant"
    raise DesignInfeasibleError(f"robust_gain: no gain found{at}{bound} is stable for {asked}: {found}. Ask for a "
                                "narrower range" + (", a smaller decay" if decay is not None else "")
                                + (", a larger norm bound" if max_gain_norm is not None else "") + ".")
