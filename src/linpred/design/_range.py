"""Design for a stated range of delays: the range, its sampled plants, its certificate, and the ascent's problem.

A range is either a common factor of the model's delays, ``D f`` for ``f``
in ``[low, high]`` (certified by :func:`~linpred.exact.edges.first_crossing`
on the family ``D (1 + delta)`` from the model outwards: the range is
proved stable when the first crossing on each side lies beyond its end),
or a box of per-channel delays (certified by
:func:`~linpred.exact.edges.certify_box`, the whole box, not a grid). The
ascent works on a set of sampled plants of the range (:meth:`DelayRange.samples`),
where each step is judged; the certificate is checked after the ascent,
and a plant where it fails joins the samples before the ascent goes on.

In the variables ``(K, t)`` the problem is, with ``objective="decay"``
(no decay stated), to maximize the nominal decay ``t`` with
``Re eig(A + B K) <= -t`` and the rate ``-ln rho / dt`` of every sampled
plant at least ``FLOOR t``; with ``objective="rate"``, to maximize the
smallest rate ``t`` over the sampled plants with ``Re eig(A + B K) <=
-decay``. Both may bound ``||K||_2`` and require the extra plants stable.
"""

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import product
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import shown
from ..analysis.sampled.stability import _DENSE_ORDER, Engine
from ..exact._sensitivity import GainFamily, closed_loop_eigenvalues, mode_gradient
from ..exact.edges import DelayErrors, certify_box, first_crossing
from ..exact._spectrum import _sorted_modes
from ..exact.loop import lifted_loop
from ..linear.controllers import PredictorFeedback
from ..linear.system import DelaySystem
from ._effort import gain_norm
from ._problem import MODES, RobustProblem

#: Sampled plants of a factor range (its ends and the model included), and per uncertain channel of a box.
SAMPLES, BOX_SAMPLES = 21, 3
#: Channels of a box that may be uncertain at most (the certificate's cells grow with the power of it).
BOX_CHANNELS = 3
#: With no decay stated, every sampled plant must decay at least this share of the nominal decay.
FLOOR = 0.01
#: Sampled plants whose modes are constraints of each step (the slowest).
ACTIVE = 8
#: Merit of a point that breaks a hard requirement (less its violation).
INFEASIBLE = -1e6


@dataclass(frozen=True)
class DelayRange:
    """Input delays in ``[low, high]`` (seconds, per channel); `factors` when that is ``D [low, high]``."""

    low: NDArray[np.float64]
    high: NDArray[np.float64]
    factors: tuple[float, float] | None
    model_delays: NDArray[np.float64]

    def samples(self) -> list[NDArray[np.float64]]:
        """Delays of the sampled plants: the factor range at ``SAMPLES`` points with its ends and 1, or the model
        and a box's grid."""
        if self.factors is not None:
            low, high = self.factors
            below = max(2, int(round(SAMPLES * (1 - low) / (high - low)))) if low < 1 else 0
            points = np.unique(np.concatenate([np.linspace(low, 1, below), np.linspace(1, high, SAMPLES - below)]))
            return [self.model_delays * f for f in points]
        axes = [np.linspace(lo, hi, BOX_SAMPLES) if hi > lo else np.array([lo]) for lo, hi in zip(self.low, self.high)]
        return [self.model_delays.copy()] + [np.array(point) for point in product(*axes)]

    def fine(self) -> list[NDArray[np.float64]]:
        """A finer set for the reported worst rate: 201 points of a factor range, 9 per uncertain channel of a box."""
        if self.factors is not None:
            return [self.model_delays * f for f in np.linspace(*self.factors, 201)]
        axes = [np.linspace(lo, hi, 9) if hi > lo else np.array([lo]) for lo, hi in zip(self.low, self.high)]
        return [np.array(point) for point in product(*axes)]

    @property
    def proof(self) -> str:
        """What certifies the range, in words."""
        if self.factors is not None:
            return "along the family of every delay by one common factor, by the certified first crossing each way"
        return "on the whole box, by covering it with balls no eigenvalue crosses"


def check_delay_range(delay_range: Any, plant: DelaySystem) -> DelayRange:
    """`delay_range` as a :class:`DelayRange`: ``(low, high)`` factors, or an ``(m, 2)`` array of delays in seconds."""
    try:
        values = np.array(delay_range, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"`delay_range` must be (low, high) factors of the model's delays or an (m, 2) array of "
                        f"per-channel delays in seconds; found {shown(delay_range)}.") from None
    m, D = plant.m, plant.delays
    if not np.all(np.isfinite(values)):
        raise ValueError(f"`delay_range` must be finite; found {shown(delay_range)}.")
    if values.shape == (2,):
        first, last = float(values[0]), float(values[1])
        if not 0 <= first <= 1 <= last or first == last:
            raise ValueError(f"`delay_range` = ({first:g}, {last:g}) as factors of the model's delays must have "
                             "0 <= low <= 1 <= high and low < high: the predictor is built on the model, whose "
                             "delays (factor 1) must lie in the range. Give factors around 1, or build `plant` on a "
                             "delay inside the range.")
        if not np.any(D > 0):
            raise ValueError("`delay_range` as factors scales the model's delays, and every delay of `plant` is "
                             "zero. Give an (m, 2) array of delays in seconds.")
        return DelayRange(D * first, D * last, (first, last), D)
    if values.shape != (m, 2):
        raise ValueError(f"`delay_range` must be (low, high) factors of the model's delays (shape (2,)) or per-"
                         f"channel delays in seconds of shape (m, 2) = ({m}, 2); found shape {values.shape}.")
    low, high = values[:, 0], values[:, 1]
    outside = np.flatnonzero((low < 0) | (low > D) | (D > high))
    if outside.size:
        i = int(outside[0])
        raise ValueError(f"`delay_range` row {i} is [{low[i]:g}, {high[i]:g}] s, which must hold channel {i}'s model "
                         f"delay {D[i]:g} s and not go below 0: the predictor is built on the model, whose delays "
                         "must lie in the range. Widen the row or build `plant` on delays inside the range.")
    if not np.any(high > low):
        raise ValueError("`delay_range` has no width: every row has low == high. Give the interval of each uncertain "
                         "channel's delay.")
    delayed = D > 0
    ratios = np.concatenate([low[delayed] / D[delayed], high[delayed] / D[delayed]])
    if np.all(low[~delayed] == 0) and np.all(high[~delayed] == 0) and np.allclose(
            low[delayed] / D[delayed], ratios[0], rtol=1e-12, atol=0) and np.allclose(
            high[delayed] / D[delayed], ratios[-1], rtol=1e-12, atol=0) and ratios[0] < ratios[-1]:
        return DelayRange(D * ratios[0], D * ratios[-1], (float(ratios[0]), float(ratios[-1])), D)
    uncertain = int(np.count_nonzero(high > low))
    if uncertain > BOX_CHANNELS:
        raise ValueError(f"`delay_range` makes {uncertain} channels' delays uncertain independently; the certificate "
                         f"of a box (its cells grow with the power of that number) takes at most {BOX_CHANNELS}. "
                         "Give (low, high) factors of every delay at once, or fix some channels (low == high).")
    return DelayRange(low.copy(), high.copy(), None, D)


@dataclass
class Certificate:
    """Whether the range is proved stable, and if not where it fails (delays of a plant outside the samples)."""

    certified: bool
    failed: NDArray[np.float64] | None
    edges: tuple[float, float] | None = None  # of a factor range: the factors proved as far as searched


def certify(controller: PredictorFeedback, model: DelaySystem, span: DelayRange,
            reach: tuple[float, float] | None = None) -> Certificate:
    """Prove the loop stable on `span` (:func:`first_crossing` each way from the model, or :func:`certify_box`).

    With `reach` ``(low, high)`` factors, a factor range is searched that far
    each way, and the certified edges are reported (the range held).
    """
    engine = Engine(controller)
    if engine.unstable(engine.loop(model)):
        return Certificate(False, model.delays.copy(), (1.0, 1.0))
    if span.factors is None:
        box = certify_box(engine, model, span.low, span.high, controller.dt)
        return Certificate(box.certified, box.failed)
    family = DelayErrors.channel(model, None)
    low, high = span.factors if reach is None else reach
    lipschitz = family.lipschitz(controller.dt, max(high - 1, 1.0))
    edges, failed = [1.0, 1.0], None
    for index, (sign, end) in enumerate(((-1.0, 1 - low), (1.0, high - 1))):
        if end <= 0:
            continue
        edge = first_crossing(engine, family, sign, end, certify=lipschitz)
        edges[index] = 1 + sign * edge.distance
        if edge.found and edge.distance < (span.factors[1] - 1 if sign > 0 else 1 - span.factors[0]):
            failed = span.model_delays * (1 + sign * min(edge.distance + 1e-6, end))
    return Certificate(failed is None, failed, (edges[0], edges[1]))


def dominant(engine: Engine, loop: Any, plant: DelaySystem) -> NDArray[np.complex128]:
    """The ``2 MODES`` largest eigenvalues of `loop` by decreasing modulus: as the engine finds them, without
    their condition numbers where it would take the dense spectrum."""
    if loop.order < _DENSE_ORDER:
        return _sorted_modes(np.linalg.eigvals(loop.M))[:2 * MODES]
    return engine.stability(loop, plant, 2 * MODES).modes


@dataclass
class RangePoint:
    """A gain with its controller, the rate and top modes of each sampled plant, and what it breaks."""

    K: np.ndarray
    controller: PredictorFeedback
    rates: NDArray[np.float64]
    modes: list[NDArray[np.complex128]]
    loops: list[Any]
    decay: float
    violation: float
    objective: str

    @property
    def worst(self) -> float:
        return float(self.rates.min())

    @property
    def merit(self) -> float:
        """The nominal decay or the worst rate where every requirement holds; below INFEASIBLE otherwise."""
        if self.objective == "rate":
            return self.worst if self.violation <= 0 else INFEASIBLE - self.violation
        if self.violation <= 0 and self.worst > 0:
            return self.decay
        return INFEASIBLE - max(self.violation, -self.worst, 0.0)


class RangeProblem:
    """The functions :func:`._ascent.ascend` needs to design for a range (see the module documentation)."""

    def __init__(self, family: GainFamily, span: DelayRange, objective: str, decay: float | None,
                 plants: Sequence[DelaySystem], max_gain_norm: float | None) -> None:
        self.family, self.span, self.objective, self.plants = family, span, objective, plants
        self.dt, self.max_gain_norm = family.dt, max_gain_norm
        model = family.model
        self.samples = [model.with_delays(d) for d in span.samples()]
        self.decay = decay
        self.repairer = RobustProblem(family, [], decay, ()) if decay is not None else None
        self.evaluations, self.scale, self.progress = 0, 1.0, None
        self.what = "nominal decay" if objective == "decay" else "worst rate"  # the merit, in the ascent's messages
        self.goal: float | None = None  # a merit that ends the ascent (the continuation's test of a faster decay)
        self.cap_reason = "the worst rate reached what was asked of it"

    def add_sample(self, delays: NDArray[np.float64]) -> None:
        self.samples.append(self.family.model.with_delays(delays))

    def evaluate(self, K: NDArray[np.float64]) -> RangePoint | None:
        """The :class:`RangePoint` of gain `K`, or None if its predictor cannot be built (an overflowing horizon)."""
        self.evaluations += 1
        if self.progress is not None:
            self.progress.update(1)
        try:
            controller = self.family.controller(K)
        except ValueError:
            return None
        engine = Engine(controller)
        rates, modes, loops = [], [], []
        for plant in self.samples:
            loop = engine.loop(plant)
            z = dominant(engine, loop, plant)
            loops.append(loop)
            modes.append(z[(z.imag >= 0) & (np.abs(z) > 1e-12)][:MODES])
            radius = float(np.abs(z[0]))
            rates.append(-np.log(radius) / self.dt if radius > 0 else np.inf)
        violation = 0.0
        for plant in self.plants:
            radius = engine.stability(engine.loop(plant), plant, 1).spectral_radius
            violation = max(violation, np.log(radius) / self.dt if radius > 0 else -np.inf)
        if self.max_gain_norm is not None:
            violation = max(violation, gain_norm(K)[0] - self.max_gain_norm)
        model = self.family.model
        decay = float(-np.linalg.eigvals(model.A + model.B @ K).real.max())
        return RangePoint(K, controller, np.array(rates), modes, loops, decay, violation, self.objective)

    def candidate(self, point: RangePoint, step: NDArray[np.float64]) -> RangePoint | None:
        K = point.K + step.reshape(point.K.shape)
        if self.repairer is not None:
            repaired = self.repairer.repair(K)
            if repaired is None:
                return None
            K = repaired
        return self.evaluate(K)

    def at_cap(self, point: RangePoint) -> bool:
        """Whether the point reached `goal` (a worst rate that is enough), when one is set."""
        return self.goal is not None and point.merit >= self.goal

    def refused(self, point: RangePoint, candidate: RangePoint) -> bool:
        return False

    def linearize(self, point: RangePoint) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """``(c, G, upper)``: the constraints ``c + G @ [dK; dt] >= 0`` at `point`, and the largest ``dt``."""
        K, controller = point.K, point.controller
        jacobian = self.family.jacobian(K)
        rate_objective = self.objective == "rate"
        t = point.worst if rate_objective else point.decay
        floor = t if rate_objective else FLOOR * max(point.decay, 0.0)
        rows: list[NDArray[np.float64]] = []
        values: list[float] = []

        def add(loop: Any, plant: DelaySystem, modes: NDArray[np.complex128], floor: float, slope: float) -> None:
            for z in modes:
                rate_gradient = -mode_gradient(loop, plant, jacobian, z) / (abs(z) * self.dt)
                rows.append(np.append(rate_gradient.ravel(), slope))
                values.append(-np.log(abs(z)) / self.dt - floor)

        for index in np.argsort(point.rates)[:ACTIVE]:
            add(point.loops[index], self.samples[index], point.modes[index], floor, -1.0 if rate_objective else 0.0)
        for plant in self.plants:
            loop = lifted_loop(plant, controller)
            found = Engine(controller).stability(loop, plant, 2 * MODES).modes
            add(loop, plant, found[(found.imag >= 0) & (np.abs(found) > 1e-12)][:MODES], 0.0, 0.0)
        model = self.family.model
        real, gradient = closed_loop_eigenvalues(model.A, model.B, K)
        for value, row in zip(real, gradient):
            if rate_objective:
                assert self.repairer is not None
                rows.append(np.append(-row.ravel(), 0.0))
                values.append(self.repairer.target - value)
            else:
                rows.append(np.append(-row.ravel(), -1.0))
                values.append(-value - point.decay)
        if self.max_gain_norm is not None:
            norm, norm_gradient = gain_norm(K)
            rows.append(np.append(-norm_gradient.ravel(), 0.0))
            values.append(self.max_gain_norm - norm)
        return np.array(values), np.array(rows), max(1.0, abs(t))
