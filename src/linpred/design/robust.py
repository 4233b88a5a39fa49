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
from .._validation import positive_scalar, show_progress, shown
from ..analysis.sampled.robustness import mismatch_margin
from ..analysis.sampled.stability import Engine, loop_stability
from ..errors import DesignAccuracyWarning, DesignInfeasibleError
from ..exact.edges import DelayErrors, first_crossing
from ..linear.controllers import METHODS, PredictorFeedback
from ..linear.system import DelaySystem
from ._common import (EXPLORE, _check_decay, _check_plant, _check_plants, _price_line, _require_sampled_decay,
                      _search, _starts)
from ._effort import price
from ._problem import RobustProblem
from .ranged import RangeDesign, range_gain
from ..exact._sensitivity import GainFamily

__all__ = ["RobustDesign", "robust_gain"]

#: Margin evaluations of the whole design (each start's first ascent: `EXPLORE`, of :mod:`._common`).
BUDGET = 60
#: Certified upper edge of a capped margin: searched up to this relative error (delays 5x the model's).
UPPER_LIMIT = 4.0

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
    :class:`~linpred.results.RangeDesign`; its worst rate is sampled (over the design's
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
        :class:`~linpred.results.RangeDesign` with `delay_range`.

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
    return range_gain(plant, dt, decay, delay_range, plants, method, start, max_gain_norm, progress)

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

    best = _search(problem, points, BUDGET, EXPLORE)  # read here: a test cuts them short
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
