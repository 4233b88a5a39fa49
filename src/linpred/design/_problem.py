"""The robust-gain problem: maximize the mismatch margin ``t`` over ``K`` subject to the decay and extra plants.

In the variables ``(K, t)`` the problem is to maximize ``t`` such that

- the loop is stable at the delay errors ``+-t`` (each error direction): for
  the few largest modes ``z`` of the lifted loop there, the rate
  ``-ln|z| / dt >= 0``;
- it is stable at the errors inside ``(-t, t)`` where a step once lost
  stability (an inner bump of the radius: points added as they are met);
- every eigenvalue of ``A + B K`` has ``Re <= -decay``;
- the loop is stable on each extra plant;
- with a bound, ``||K||_2 <= max_gain_norm``.

Every constraint is linearized at the current gain (:mod:`._sensitivity`),
the step comes from :func:`._ascent.ascend`, and each candidate is judged
by its true margin (:func:`linpred.exact.edges.first_crossing`, on the
grid only: the final design is certified by
:func:`~linpred.mismatch_margin`) and true eigenvalues: the decay is met
exactly at every accepted gain (a violated eigenvalue is moved back by
Newton steps before the margin is computed).
"""

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exact.loop import LiftedLoop, lifted_loop
from ..analysis.sampled.stability import Engine, loop_stability, refine_mode
from ..exact.edges import STEP, DelayErrors, first_crossing
from ..linear.controllers import PredictorFeedback
from ..linear.system import DelaySystem
from ..exact._sensitivity import GainFamily, closed_loop_eigenvalues, mode_gradient
from ._effort import gain_norm

#: Modes per point whose rate is a constraint (two modes crossing at once make the optimum nonsmooth).
MODES = 3
#: The decay is aimed at with this relative margin, so that rounding never leaves an eigenvalue above -decay.
BACKOFF = 1e-9
#: Step of the central difference of a mode in the delay error.
DELTA_STEP = 1e-7
#: A margin this close to its largest possible value (1) is taken as reached.
CAP_TOL = 0.01
#: Accuracy of the edges during the optimization (the final margin is recomputed to mismatch_margin's own).
XTOL = 1e-7
#: Plants (with their sampled plants) one design run keeps: the grid's errors recur at every gain.
KEPT = 512


class Samples:
    """The plants of one design run's error families and their sampled plants, each built once.

    Every gain of the ascent is tested on the same grid of delay errors, and
    a plant's step over one sample (``e^{A dt}`` and the blocks of each
    held input) depends only on ``(A, B, delays, dt)``, not on the gain: the
    last `KEPT` of them are kept (per run, not globally).

    Parameters
    ----------
    dt : float
        Sample period.
    """

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self._plants: OrderedDict[tuple[int, float], DelaySystem] = OrderedDict()
        self._sampled: OrderedDict[tuple[bytes, ...], Any] = OrderedDict()

    @staticmethod
    def _kept(store: OrderedDict[Any, Any], key: Any, build: Any) -> Any:
        """``store[key]``, built by ``build()`` if absent; the least recently used entries beyond `KEPT` dropped."""
        if key in store:
            store.move_to_end(key)
            return store[key]
        value = store[key] = build()
        if len(store) > KEPT:
            store.popitem(last=False)
        return value

    def plant(self, family: DelayErrors, delta: float) -> DelaySystem:
        """``family.plant(delta)``, the same object each time (`family` lives as long as the run)."""
        return self._kept(self._plants, (id(family), float(delta)), lambda: family.plant(delta))

    def sampled(self, plant: DelaySystem) -> Any:
        """``plant.sampled(dt)``, built once per ``(A, B, delays, C, sensor delays)``; None for delay schedules."""
        if plant.time_varying:
            return None
        key = (plant.A.tobytes(), plant.B.tobytes(), plant.delays.tobytes(), plant.A.shape, plant.C.tobytes(),
               plant.output_delays.tobytes(), plant.C.shape)  # the sensor's too, for an output-feedback loop
        return self._kept(self._sampled, key, lambda: plant.sampled(self.dt))


class _Family:
    """A :class:`~linpred.exact.edges.DelayErrors` whose plants come from a run's :class:`Samples`."""

    def __init__(self, family: DelayErrors, samples: Samples) -> None:
        self.family, self.samples = family, samples

    def plant(self, delta: float) -> DelaySystem:
        return self.samples.plant(self.family, delta)


class _Engine(Engine):
    """The controller's :class:`~linpred.analysis.sampled.stability.Engine`, its loops on the run's sampled plants."""

    def __init__(self, controller: PredictorFeedback, samples: Samples) -> None:
        super().__init__(controller)
        self.samples = samples

    def loop(self, plant: DelaySystem) -> Any:
        return LiftedLoop(plant, self.form, sampled=self.samples.sampled(plant))


@dataclass
class Point:
    """A gain with its controller, margin (searched as far as needed), decay and extra-plant verdicts."""

    K: np.ndarray
    controller: PredictorFeedback
    margin: float
    edges: dict[tuple[int, int], float]
    violation: float

    @property
    def merit(self) -> float:
        """The margin where every extra plant is stable; below -1 (by the worst rate of growth) otherwise."""
        return self.margin if self.violation <= 0 else -1.0 - self.violation


def _top_modes(plant: DelaySystem, controller: PredictorFeedback) -> NDArray[np.complex128]:
    """The `MODES` largest nonzero eigenvalues of the lifted loop, one per conjugate pair (certified or dense)."""
    z = loop_stability(plant, controller, count=2 * MODES).modes
    return z[(z.imag >= 0) & (np.abs(z) > 1e-12)][:MODES]


class RobustProblem:
    """The functions :func:`._ascent.ascend` needs, for one model, sample period, decay and set of errors.

    Parameters
    ----------
    family : GainFamily
    directions : list of DelayErrors
    decay : float
    plants : tuple of DelaySystem
    """

    def __init__(self, family: GainFamily, directions: Sequence[DelayErrors], decay: float,
                 plants: Sequence[DelaySystem]) -> None:
        self.family, self.directions, self.decay, self.plants = family, directions, decay, plants
        self.dt = family.dt
        self.cap = 1.0  # the margin's largest value: delta = -1 is a zero delay, and +1 the search limit
        self.inner: list[tuple[float, int]] = []  # (delta, direction) where a refused step had lost stability
        self.evaluations = 0
        self.progress: Any = None  # a tqdm bar advanced by each margin evaluation, when shown
        self.scale = 1.0
        self.target = -decay - BACKOFF * max(1.0, decay)
        self.max_gain_norm: float | None = None  # a bound on ||K||_2, if any
        self.samples = Samples(self.dt)
        self._families = [_Family(direction, self.samples) for direction in directions]

    # The true functions ------------------------------------------------------------------------------------

    def evaluate(self, K: NDArray[np.float64], order: dict[tuple[int, int], float] | None = None) -> Point | None:
        """The :class:`Point` of gain `K`, or None if its predictor cannot be built (an overflowing horizon)."""
        self.evaluations += 1
        try:
            controller = self.family.controller(K)
        except ValueError:
            return None
        violation = 0.0
        for plant in self.plants:
            radius = loop_stability(plant, controller, count=1).spectral_radius
            violation = max(violation, np.log(radius) / self.dt if radius > 0 else -np.inf)
        if self.max_gain_norm is not None:
            violation = max(violation, gain_norm(K)[0] - self.max_gain_norm)
        sides = [(index, sign) for index in range(len(self.directions)) for sign in (1, -1)]
        if order is not None:  # the side that bound last time first: its edge cuts the others' search
            sides.sort(key=lambda side: order.get(side, np.inf))
        margin = self.cap
        edges: dict[tuple[int, int], float] = {}
        engine = _Engine(controller, self.samples)
        for index, sign in sides:
            edge = first_crossing(engine, self._families[index], sign, margin, xtol=XTOL)  # type: ignore[arg-type]
            if edge.found:
                edges[index, sign] = edge.distance
                margin = min(margin, edge.distance)
        if self.progress is not None:
            self.progress.update(1)
        return Point(K, controller, margin, edges, violation)

    def repair(self, K: NDArray[np.float64], iterations: int = 6) -> NDArray[np.float64] | None:
        """`K` moved by Newton steps until ``max Re eig(A + B K) <= -decay``; None if that fails."""
        A, B = self.family.model.A, self.family.model.B
        for _ in range(iterations):
            real, gradient = closed_loop_eigenvalues(A, B, K)
            bad = real > self.target
            if not bad.any():
                return K
            rows = gradient[bad].reshape(int(bad.sum()), -1)
            if not np.all(np.isfinite(rows)):  # a defective eigenvalue: no Newton step
                return None
            step, *_ = np.linalg.lstsq(rows, (self.target - real[bad]) * (1 + 1e-6), rcond=None)
            K = K + step.reshape(K.shape)
        return K if np.linalg.eigvals(A + B @ K).real.max() <= -self.decay else None

    def candidate(self, point: Point, step: NDArray[np.float64]) -> Point | None:
        """The point after `step` (decay restored), or None if the decay cannot be restored or the law overflows."""
        K = self.repair(point.K + step.reshape(point.K.shape))
        return None if K is None else self.evaluate(K, order=point.edges)

    def at_cap(self, point: Point) -> bool:
        return point.violation <= 0 and point.margin >= self.cap - CAP_TOL

    def refused(self, point: Point, candidate: Point) -> bool:
        """Remember where a refused candidate lost stability well inside the margin; True if a point was added."""
        added = False
        for (index, sign), edge in candidate.edges.items():  # the edges found (not the ends of a search)
            if edge < point.margin - STEP and edge < point.edges.get((index, sign), np.inf) - 2 * STEP:
                self.inner.append((sign * min(edge + STEP / 4, point.margin - STEP / 4), index))
                added = True
        return added

    # The linearization -------------------------------------------------------------------------------------

    def linearize(self, point: Point) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """``(c, G, upper)``: the constraints ``c + G @ [dK; dt] >= 0`` at `point`, and the largest ``dt``."""
        K, t, controller = point.K, point.margin, point.controller
        jacobian = self.family.jacobian(K)
        rows: list[NDArray[np.float64]] = []
        values: list[float] = []

        def add(loop: LiftedLoop, plant: DelaySystem, sign: int = 0, direction: DelayErrors | None = None,
                delta: float = 0.0) -> None:
            for z in _top_modes(plant, controller):
                rate_gradient = -mode_gradient(loop, plant, jacobian, z) / (abs(z) * self.dt)
                if not np.all(np.isfinite(rate_gradient)):  # a defective eigenvalue: no gradient to follow
                    continue
                slope = 0.0
                if sign and direction is not None:  # the endpoint moves with t: d rate / dt = sign * d rate / d delta
                    hi, lo = min(delta + DELTA_STEP, 1.0), max(delta - DELTA_STEP, -1.0)
                    up, down = (refine_mode(lifted_loop(direction.plant(d), controller), z) for d in (hi, lo))
                    if up is not None and down is not None:
                        slope = -sign * (abs(up) - abs(down)) / (hi - lo) / (abs(z) * self.dt)
                rows.append(np.append(rate_gradient.ravel(), slope))
                values.append(-np.log(abs(z)) / self.dt)

        for direction in self.directions:
            for sign in (1, -1):
                delta = sign * t
                add(lifted_loop(direction.plant(delta), controller), direction.plant(delta), sign, direction, delta)
        for delta, index in self.inner:
            if abs(delta) < t:
                direction = self.directions[index]
                add(lifted_loop(direction.plant(delta), controller), direction.plant(delta))
        for plant in self.plants:
            add(lifted_loop(plant, controller), plant)
        real, gradient = closed_loop_eigenvalues(self.family.model.A, self.family.model.B, K)
        for value, row in zip(real, gradient):
            rows.append(np.append(-row.ravel(), 0.0))
            values.append(self.target - value)
        if self.max_gain_norm is not None:
            norm, norm_gradient = gain_norm(K)
            rows.append(np.append(-norm_gradient.ravel(), 0.0))
            values.append(self.max_gain_norm - norm)
        return np.array(values), np.array(rows), self.cap - t
