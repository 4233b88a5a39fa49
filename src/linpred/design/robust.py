"""Gains that maximize the exact delay-mismatch margin of the predictor loop at a required nominal decay.

The margin of :func:`~linpred.mismatch_margin` depends strongly on the gain,
not only on the decay it gives the delay-free loop: on a 4-state, 3-input
plant with delays 0.3/0.7/1.2 s sampled at 20 ms, pole placement with the
slowest pole at -1 tolerates delay errors of 34 %, the gain found here at
the same decay 77 % or more. :func:`robust_gain` maximizes the margin
directly on the exact lifted loop (:mod:`._problem`), from several
delay-free starts (pole placement and LQR at the required decay, and the
user's), and reports the margin as :func:`~linpred.mismatch_margin`
recomputes it.
"""

import numbers
import sys
import time
from collections.abc import Sequence
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._result import Result
from ..blas import limited
from .._validation import check_gain, positive_scalar, show_progress, shown
from ..analysis.sampled.robustness import mismatch_margin
from ..analysis.sampled.stability import Engine, loop_stability
from .gains import _require_stabilizable, lqr_gain, place_gain, uncontrollable_modes
from ..errors import DesignAccuracyWarning, DesignInfeasibleError
from ..exact.edges import DelayErrors, first_crossing
from ..linear.controllers import METHODS, PredictorFeedback
from ..linear.system import DelaySystem
from ._ascent import Run, ascend
from ._effort import price
from ._problem import RobustProblem
from ._range import FLOOR, INFEASIBLE, DelayRange, RangeProblem, certify, check_delay_range, dominant
from ..exact._sensitivity import GainFamily

__all__ = ["RangeDesign", "RobustDesign", "robust_gain"]

#: Steps of the final ascent; margin evaluations of each start's first ascent, and of the whole design.
MAX_ITERATIONS, EXPLORE, BUDGET = 50, 12, 60
#: Initial trust-region radius, relative to the largest entry of the starting gain.
RADIUS = 0.05
#: Certified upper edge of a capped margin: searched up to this relative error (delays 5x the model's).
UPPER_LIMIT = 4.0
#: Design for a range: evaluations (each on every sampled plant), certificate rounds, decays tried for a start.
RANGE_BUDGET, ROUNDS, LADDER = 60, 3, 8
#: Faster decays tried after a decay-maximizing ascent, and the evaluations of each of its starts.
CONTINUATION, TRIAL = 8, 12


@dataclass(frozen=True, eq=False, repr=False)
class RobustDesign(Result):
    """A gain that maximizes the delay-mismatch margin of the predictor loop at a required decay.

    Attributes
    ----------
    K : numpy.ndarray, shape (m, n)
        The gain, ``u = K x``.
    margin : float
        The mismatch margin of the loop with this gain, as
        :func:`~linpred.mismatch_margin` computes it (the smallest over
        `margins`); ``float(design)`` gives it.
    margins : tuple of MismatchMargin
        One per delay error considered: every delay by one factor, or each
        channel's alone.
    decay : float
        The required decay: ``max Re eig(A + B K) <= -decay``.
    achieved_decay : float
        ``-max Re eig(A + B K)`` (at least `decay`).
    dt : float
    method : str
        Predictor law (``"discrete"`` or ``"continuous"``).
    delay_error : None, int or str
        Which delays were wrong: None (all, one factor), a channel, or ``"each"``.
    plant : DelaySystem
        The model the predictor is built on.
    plants : tuple of DelaySystem
        The extra plants the loop must also be stable on.
    plant_radii : numpy.ndarray
        Spectral radius of the loop on each of `plants` (below 1: stable).
    start_names : tuple of str
        The starting gains: ``"start"`` (the user's), ``"place"`` (poles at
        ``-decay (1, 1.5, 2, ...)``), ``"place-clustered"`` (at ``-decay (1,
        1.1, 1.2, ...)``), ``"lqr"`` (LQR on ``A + decay I``).
    start_gains : tuple of numpy.ndarray
        Each start, moved (if need be) onto the required decay.
    start_margins : numpy.ndarray
        The margin of each start (by the search of :func:`~linpred.mismatch_margin`).
    iterations : int
        Steps of the ascent that gave the result.
    evaluations : int
        Margin evaluations of all the ascents together.
    seconds : float
        Wall time of the design.
    converged : bool
        Whether the ascent stopped at a local maximum (False: it ran out of
        steps or evaluations while still improving; a warning said so).
    message : str
        Why the ascent stopped.
    gain_norm, start_gain_norm : float
        The price of the margin: ``||K||_2`` of the design and of the best
        start (the one of largest margin).
    input_h2, start_input_h2 : float
        The H2 norm from the load disturbance to the inputs on the nominal
        loop (:func:`~linpred.h2_norm` with ``outputs="u"``: the RMS input
        under unit white noise), of the design and of the best start.
    peak_input, start_peak_input : float
        The largest ``|u_i|`` of the nominal loop from a unit initial state
        ``x(0) = e_j`` (the worst ``j``), of the design and of the best start.
    max_gain_norm : float or None
        The bound on ``||K||_2`` the design kept, if one was given.
    upper_edge : float
        Where the margin reached its largest value (1, every delay from 0 to
        twice the model's, `delay_error` None): the certified edge with
        longer delays, searched up to 4 (five times the model's delays;
        stable for every common factor in ``[0, 1 + upper_edge]``); NaN
        otherwise.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2])
    >>> design = linpred.robust_gain(sys, 0.1, decay=0.5)
    >>> bool(design.margin >= max(design.start_margins)), bool(design.achieved_decay >= 0.5)
    (True, True)
    >>> ctrl = design.controller()
    >>> ctrl.dt, bool((ctrl.gain == design.K).all())
    (0.1, True)
    """

    K: np.ndarray
    margin: float
    margins: tuple
    decay: float
    achieved_decay: float
    dt: float
    method: str
    delay_error: object
    plant: DelaySystem
    plants: tuple
    plant_radii: np.ndarray
    start_names: tuple
    start_gains: tuple
    start_margins: np.ndarray
    iterations: int
    evaluations: int
    seconds: float
    converged: bool
    message: str
    gain_norm: float = np.nan
    start_gain_norm: float = np.nan
    input_h2: float = np.nan
    start_input_h2: float = np.nan
    peak_input: float = np.nan
    start_peak_input: float = np.nan
    max_gain_norm: float | None = None
    upper_edge: float = np.nan

    _repr_fields = ("margin", "decay", "dt", "converged")

    def __float__(self) -> float:
        return float(self.margin)

    def _value(self, name: str) -> Any:
        return None if name == "seconds" else getattr(self, name)  # wall time is not part of what was found

    def controller(self, dt: float | None = None) -> PredictorFeedback:
        """The :class:`~linpred.PredictorFeedback` with this gain, on the design's model.

        Parameters
        ----------
        dt : float, optional
            Sample period; default the design's (at another period the
            margin is not the one certified here).

        Returns
        -------
        PredictorFeedback

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2])
        >>> design = linpred.robust_gain(sys, 0.1, decay=0.5)
        >>> design.controller().method
        'discrete'
        """
        return PredictorFeedback(self.plant, self.K, self.dt if dt is None else dt, method=self.method)

    @property
    def summary(self) -> str:
        """The design in words: margin, decay, starts, and how the optimizer ended."""
        which = ("every channel's delay (one factor)" if self.delay_error is None else
                 "each channel's delay alone" if self.delay_error == "each" else
                 f"the delay of channel {self.delay_error}")
        best = int(np.argmax(self.start_margins))
        lines = [f"Robust gain for decay >= {self.decay:.6g} (achieved {self.achieved_decay:.6g}) at dt={self.dt:g}, "
                 f"{self.method} predictor: mismatch margin {self.margin:.6g} (+-{100 * self.margin:.3g} %) of "
                 f"{which}, {self.margin / self.start_margins[best]:.3g}x that of the best start "
                 f"({self.start_names[best]}, {self.start_margins[best]:.4g})." if self.start_margins[best] > 0 else
                 f"Robust gain for decay >= {self.decay:.6g} (achieved {self.achieved_decay:.6g}) at dt={self.dt:g}, "
                 f"{self.method} predictor: mismatch margin {self.margin:.6g} of {which}."]
        lines.append("Starts: " + ", ".join(f"{name} {margin:.4g}" for name, margin in
                                            zip(self.start_names, self.start_margins)) + ".")
        if np.isfinite(self.upper_edge):
            lines.append(f"The margin is at its largest value: with longer delays the loop is proved stable up to "
                         f"{1 + self.upper_edge:.6g} times the model's (every common factor in [0, "
                         f"{1 + self.upper_edge:.6g}])" + (", the search limit." if self.upper_edge >= UPPER_LIMIT
                                                             else "."))
        lines.append(_price_line(self.gain_norm, self.start_gain_norm, self.input_h2, self.start_input_h2,
                                 self.peak_input, self.start_peak_input, self.start_names[best], self.max_gain_norm))
        if self.plants:
            stable = self.plant_radii < 1
            lines.append(f"Stable on {int(stable.sum())} of the {len(self.plants)} extra plants (spectral radii "
                         + ", ".join(f"{r:.6g}" for r in self.plant_radii) + ")."
                         + ("" if stable.all() else " NOT stable on every plant: no gain found achieves that."))
        verdict = "converged" if self.converged else "NOT CONVERGED"
        lines.append(f"{verdict} after {self.iterations} steps ({self.evaluations} margin evaluations, "
                     f"{self.seconds:.3g} s): {self.message}.")
        return "\n".join(lines)


def _price_line(norm: float, start_norm: float, h2: float, start_h2: float, peak: float, start_peak: float,
                start: str, bound: float | None) -> str:
    """The price of the design against its best start, in words."""
    return (f"Price: gain norm ||K||_2 {norm:.4g} against {start_norm:.4g} for {start}"
            + (f" (bound {bound:.4g})" if bound is not None else "")
            + f"; H2 norm from the load disturbance to the inputs {h2:.4g} against {start_h2:.4g}; peak input of a "
            f"unit state step {peak:.4g} against {start_peak:.4g}.")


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
        for a returned design: :func:`robust_gain` refuses otherwise).
    certificate : str
        What was proved: for factors, along the family of every delay by one
        factor (:func:`~linpred.exact.edges.first_crossing`, certified); for
        a box, on the whole box (:func:`~linpred.exact.edges.certify_box`).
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
        The price against the best start (see :class:`RobustDesign`).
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


def _check_delay_error(delay_error: object, delays: NDArray[np.float64]) -> list[int | None]:
    """The error directions: all channels by one factor (None), one channel (int) or each channel alone ("each").

    A relative error of a zero delay is zero: a direction made only of undelayed channels has no margin to maximize.
    """
    m, delayed = delays.size, [int(i) for i in np.flatnonzero(delays > 0)]
    if delay_error is None:
        if not delayed:
            raise ValueError("robust_gain: every delay of `plant` is zero, so a relative delay error leaves the "
                             "loop as it is and there is no mismatch margin to maximize. Use lqr_gain or "
                             "place_gain for a delay-free plant.")
        return [None]
    if isinstance(delay_error, str):
        if delay_error != "each":
            raise ValueError(f"`delay_error` must be None (every delay by one factor), a channel index or "
                             f"'each' (every channel's delay alone); found {shown(delay_error)}.")
        undelayed = sorted(set(range(m)) - set(delayed))
        if undelayed:
            raise ValueError(f"robust_gain: delay_error='each' maximizes the smallest of the per-channel margins, "
                             f"but channel(s) {undelayed} of `plant` have no delay, whose relative error is "
                             f"always zero. Give delay_error=None (every delay by one factor) or one delayed "
                             f"channel ({delayed}).")
        return list(range(m))
    if isinstance(delay_error, bool) or not isinstance(delay_error, numbers.Integral):
        raise TypeError(f"`delay_error` must be None, a channel index or 'each'; found {shown(delay_error)}.")
    if not 0 <= int(delay_error) < m:
        raise ValueError(f"`delay_error` must be a channel index in [0, {m - 1}]; found {delay_error}.")
    if int(delay_error) not in delayed:
        raise ValueError(f"robust_gain: channel {int(delay_error)} of `plant` has no delay, whose relative error "
                         f"is always zero: there is no margin to maximize. Choose a delayed channel ({delayed}) "
                         "or delay_error=None.")
    return [int(delay_error)]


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


def robust_gain(plant: DelaySystem, dt: float, *, decay: float | None = None, delay_range: ArrayLike | None = None,
                delay_error: int | str | None = None, plants: Sequence[DelaySystem] = (), method: str = "discrete",
                start: ArrayLike | Sequence[ArrayLike] | None = None, max_gain_norm: float | None = None,
                progress: bool | None = None) -> RobustDesign | RangeDesign:
    """The gain ``K`` that maximizes the delay-mismatch margin at a required decay, or holds a stated delay range.

    Maximizes the margin of :func:`~linpred.mismatch_margin` (the largest
    ``eps`` such that the sampled loop stays stable for every relative
    delay error in ``[-eps, eps]``, the predictor built on `plant` and left
    as designed) subject to ``max Re eig(A + B K) <= -decay`` and, with
    `plants`, to stability of the loop on each of them. The optimization
    runs on the exact lifted loop: the spectral radius at the margin's edges
    has a gradient from the left and right eigenvectors of the loop matrix,
    and the predictor's kernel depends smoothly on ``K`` (differentiated by
    complex steps). Steps come from linear programs in a trust region,
    checked on the true margin and the true eigenvalues, from pole placement
    at ``-decay (1, 1.5, 2, ...)`` and at ``-decay (1, 1.1, 1.2, ...)``, LQR
    on the plant shifted by `decay` and the user's `start`; a margin within
    0.01 of its largest possible value (1: delays from 0 to twice the
    model's) ends the search. The margin reported is recomputed by
    :func:`~linpred.mismatch_margin`, which proves it on the whole interval. Where it reaches 1 (every
    delay error of one factor), the certified edge with longer delays is
    reported beyond it (`upper_edge`, searched up to five times the model's
    delays).

    With `delay_range` the loop must be stable for every delay in the
    range, proved on all of it (not tested on a grid): as factors of the
    model's delays, along the family of every delay by one factor (the
    certified first crossing each way from the model lies beyond the
    range's ends); as an ``(m, 2)`` box of per-channel delays, on the whole
    box (covered by balls in which no eigenvalue can reach the unit circle,
    at most 3 uncertain channels). Without `decay` the nominal decay of
    ``A + B K`` is maximized under that requirement (each sampled plant of
    the range must decay at least 1 % as fast); with it the decay is met
    and the smallest decay rate ``-ln rho / dt`` over sampled plants of the
    range is maximized. The ascent judges its steps on the sampled plants;
    the proof follows it, and a plant where the proof fails joins the
    samples before the ascent goes on. The result is a
    :class:`RangeDesign`; its worst rate is sampled (over the design's
    samples and a finer set with the range's ends), its stability proved.
    See :ref:`theory-robust-gain`.

    Parameters
    ----------
    plant : DelaySystem
        The model the predictor is built on, and the nominal plant.
    dt : float
        Sample period (with ``method="discrete"`` it must divide every delay).
    decay : float, optional
        Required decay of the delay-free loop (> 0), ``max Re eig(A + B K)
        <= -decay``. Needed without `delay_range`.
    delay_range : array_like, optional
        The delays the loop must tolerate: ``(low, high)`` factors of the
        model's delays (``0 <= low <= 1 <= high``), or an ``(m, 2)`` array of
        per-channel delays in seconds, each row holding the model's delay.
    delay_error : None, int or "each", optional
        Which delays are uncertain: None (default) every delay by the same
        relative error; an integer, that channel's delay alone; ``"each"``,
        every channel's alone (the smallest of the per-channel margins is
        maximized). Not with `delay_range`.
    plants : sequence of DelaySystem, optional
        Further plants (other matrices or delays, the model's dimensions)
        the loop must also be stable on.
    method : {"discrete", "continuous"}, optional
        Predictor law (see :class:`~linpred.PredictorFeedback`).
    start : array_like, shape (m, n), or sequence of them, optional
        Extra starting gains; each is moved onto the required decay first.
    max_gain_norm : float, optional
        Bound on ``||K||_2`` (> 0), a constraint of the ascent; the
        summary states the price against the best start (gain norm, H2 norm
        from the load to the inputs, peak input of a unit state step).
    progress : bool, optional
        Draw a progress bar (tqdm) of the margin evaluations on standard
        error, out of the design's budget of 60. None (default): only when
        standard error is a terminal; False: never.

    Returns
    -------
    RobustDesign or RangeDesign
        :class:`RangeDesign` with `delay_range`.

    Raises
    ------
    NotStabilizableError
        If `plant` has unstable modes no input reaches.
    ValueError
        If `decay` is beyond what any gain reaches (the message gives the
        largest reachable), or beyond what the sampled loop reaches: no
        starting gain at that decay gives a stable nominal sampled loop (the
        message gives the largest decay at which one does); if `plants` have
        other dimensions, `delay_error` is not a delayed channel, or a start
        cannot be brought onto the decay, or `delay_range` is not a range
        around the model's delays.
    DesignInfeasibleError
        If no gain found holds the whole `delay_range` (at the decay, if
        given), or keeps `max_gain_norm` (the message names the best found).

    Warns
    -----
    DesignAccuracyWarning
        If the optimizer ran out of steps while still improving, or found
        no gain stable on every extra plant; the result says so too.

    Examples
    --------
    A double integrator with a 0.5 s input delay, sampled at 0.1 s, decaying
    at least like ``e^{-2 t}``: pole placement at -2, -3 tolerates delay
    errors of 19 %, the robust gain 31 %.

    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    >>> design = linpred.robust_gain(sys, 0.1, decay=2.0)
    >>> round(design.margin, 2), design.start_names
    (0.31, ('place', 'place-clustered', 'lqr'))
    >>> placed = linpred.PredictorFeedback(sys, linpred.place_gain(sys, [-2.0, -3.0]), 0.1)
    >>> round(float(linpred.mismatch_margin(sys, placed)), 2)
    0.19
    >>> bool(abs(float(linpred.mismatch_margin(sys, design.controller())) - design.margin) < 1e-12)  # recomputed
    True

    For an integrator whose delay is between half and twice the model's
    0.2 s, the fastest nominal decay (``A + B K = K``: the decay is ``-K``):

    >>> integrator = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    >>> ranged = linpred.robust_gain(integrator, 0.1, delay_range=(0.5, 2.0))
    >>> ranged.objective, ranged.certified, bool(abs(ranged.K[0, 0] + ranged.achieved_decay) < 1e-12)
    ('decay', True, True)
    """
    if delay_range is None:
        if decay is None:
            raise TypeError("robust_gain needs `decay` (the required decay: the margin is maximized), "
                            "`delay_range` (the delays to tolerate: the decay is maximized), or both.")
        return _robust_gain(plant, dt, decay, delay_error, plants, method, start, strict=True, progress=progress,
                            max_gain_norm=max_gain_norm)
    if delay_error is not None:
        raise ValueError(f"`delay_error` = {shown(delay_error)} chooses the direction of the margin, and "
                         "`delay_range` states the delays themselves: give one of them (per-channel delays go in "
                         "an (m, 2) `delay_range`).")
    return _range_gain(plant, dt, decay, delay_range, plants, method, start, max_gain_norm, progress)


def _robust_gain(plant: DelaySystem, dt: float, decay: float, delay_error: int | str | None,
                 plants: Sequence[DelaySystem] | DelaySystem, method: str,
                 start: ArrayLike | Sequence[ArrayLike] | None, strict: bool, stacklevel: int = 3,
                 progress: bool | None = False, max_gain_norm: float | None = None) -> RobustDesign:
    """:func:`robust_gain`; with ``strict=False`` a start that cannot meet the decay is dropped, not refused."""
    began = time.perf_counter()
    plant = _check_plant(plant)
    dt = positive_scalar(dt, "dt")
    decay = positive_scalar(decay, "decay")
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}; found {shown(method)}.")
    channels = _check_delay_error(delay_error, plant.delays)
    plants = _check_plants(plants, plant)
    bound = None if max_gain_norm is None else positive_scalar(max_gain_norm, "max_gain_norm")
    show = show_progress(progress)
    _check_decay(plant, decay)
    bar = None
    if show:
        from tqdm import tqdm  # only when a bar is drawn

        bar = tqdm(total=BUDGET, desc="robust_gain", unit="evaluation", file=sys.stderr)
    try:
        with limited("loop"):
            result = _priced(_design(plant, dt, decay, delay_error, channels, plants, method, start, strict, bar,
                                     bound))
    finally:
        if bar is not None:
            bar.close()
    result = replace(result, seconds=time.perf_counter() - began)
    if bound is not None and result.gain_norm > bound:
        raise DesignInfeasibleError(f"robust_gain: no gain found at `decay` = {decay:g} keeps ||K||_2 <= "
                                    f"`max_gain_norm` = {bound:g}; the smallest norm found is "
                                    f"{result.gain_norm:.4g} (margin {result.margin:.4g}). Allow a larger norm or "
                                    "ask for a smaller decay.")
    if not result.converged or np.any(result.plant_radii >= 1):
        problem = result.message if not result.converged else "no gain found is stable on every extra plant"
        warnings.warn(f"robust_gain did not converge: {problem}. The gain returned is the best found "
                      f"(margin {result.margin:.4g}, certified by mismatch_margin).", DesignAccuracyWarning,
                      stacklevel=stacklevel)
    return result


def _priced(design: RobustDesign) -> RobustDesign:
    """`design` with its price (:mod:`._effort`) and the best start's."""
    best = design.start_gains[int(np.argmax(design.start_margins))]
    own, start = (price(design.plant, K, design.dt, design.method) for K in (design.K, best))
    return replace(design, gain_norm=own.gain_norm, start_gain_norm=start.gain_norm, input_h2=own.input_h2,
                   start_input_h2=start.input_h2, peak_input=own.peak_input, start_peak_input=start.peak_input)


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


def _search(problem: Any, points: list[Any], budget: int, explore: int | None = None) -> Run:
    """`explore` (default `EXPLORE`) evaluations from every start (the best final gain need not come from the best
    start), then the most promising run continued with what is left of `budget`."""
    explore = EXPLORE if explore is None else explore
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


def _design(plant: DelaySystem, dt: float, decay: float, delay_error: int | str | None, channels: list[int | None],
            plants: tuple[DelaySystem, ...], method: str, start: ArrayLike | Sequence[ArrayLike] | None,
            strict: bool, bar: Any = None, max_gain_norm: float | None = None) -> RobustDesign:
    """The ascents from every start and the certified best (see :func:`robust_gain`); `bar` counts evaluations."""
    family = GainFamily(plant, dt, method)
    family.controller(np.zeros((plant.m, plant.n)))  # a dt that does not divide the delays is named here
    _require_sampled_decay(family, decay, start)
    problem = RobustProblem(family, [DelayErrors.channel(plant, channel) for channel in channels], decay, plants)
    problem.progress, problem.max_gain_norm = bar, max_gain_norm

    names, points = [], []
    for name, K in _starts(plant, decay, start):
        repaired = problem.repair(K)
        if repaired is None:
            if strict and name.startswith("start"):
                raise ValueError(f"`{name}` cannot be brought onto the required decay: max Re eig(A + B K) = "
                                 f"{np.linalg.eigvals(plant.A + plant.B @ K).real.max():.6g} > -{decay:g}, and "
                                 "Newton steps on the eigenvalues did not fix it. Give a gain that meets the decay.")
            continue
        point = problem.evaluate(repaired)
        if point is not None:
            names.append(name)
            points.append(point)
    if not points:
        raise ValueError(f"robust_gain: no starting gain at `decay` = {decay:g} gives a predictor that can be built "
                         "(the prediction horizon overflows floating point: see PredictorFeedback). Ask for a "
                         "smaller decay.")

    best = _search(problem, points, BUDGET)
    K = best.point.K
    controller = family.controller(K)
    margins = tuple(mismatch_margin(controller.model, controller, channel=channel) for channel in channels)
    radii = np.array([loop_stability(extra, controller).spectral_radius for extra in plants])
    upper_edge = np.nan
    if delay_error is None and float(margins[0]) >= problem.cap - 1e-12:  # capped: the upper edge beyond it
        errors = DelayErrors.channel(plant, None)
        upper_edge = first_crossing(Engine(controller), errors, 1.0, UPPER_LIMIT,
                                    certify=errors.lipschitz(dt, UPPER_LIMIT)).distance
    result = RobustDesign(K.copy(), min(float(m) for m in margins), margins, decay,
                          float(-np.linalg.eigvals(plant.A + plant.B @ K).real.max()), dt, method, delay_error,
                          plant, plants, radii, tuple(names), tuple(p.K.copy() for p in points),
                          np.array([p.margin for p in points]), best.iterations, problem.evaluations,
                          0.0, best.converged, best.reason, max_gain_norm=max_gain_norm, upper_edge=upper_edge)
    return result


def _range_gain(plant: DelaySystem, dt: float, decay: float | None, delay_range: ArrayLike,
                plants: Sequence[DelaySystem], method: str, start: ArrayLike | Sequence[ArrayLike] | None,
                max_gain_norm: float | None, progress: bool | None) -> RangeDesign:
    """:func:`robust_gain` with `delay_range`: checks, the design, the refusals."""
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

        bar = tqdm(total=RANGE_BUDGET, desc="robust_gain", unit="evaluation", file=sys.stderr)
    try:
        with limited("loop"):
            result = _range_design(plant, dt, decay, span, extra, method, start, bound, bar)
    finally:
        if bar is not None:
            bar.close()
    result = replace(result, seconds=time.perf_counter() - began)
    if not result.converged:
        warnings.warn(f"robust_gain did not converge: {result.message}. The gain returned is the best found "
                      "(proved stable on the whole range).", DesignAccuracyWarning, stacklevel=2)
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

    def feasible(level: float) -> list[int]:
        before = len(points)
        add(_starts(model, level, None))
        return [i for i in range(before, len(points)) if points[i].merit > INFEASIBLE / 2]

    level, found, last = 1.0 / max(float(span.high.max()), family.dt), [], len(points)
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
    """The ascents on the sampled plants, the certificate after each, and the result (see :func:`robust_gain`)."""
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
    if not (proof.certified and point.merit > INFEASIBLE / 2):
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
        trial.samples, trial.goal = problem.samples, FLOOR * target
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
