"""How wrong may the model be? Delay-mismatch margins of the sampled loop, exactly.

The controller is left as built; the plant differs by relative delay
errors, ``D (1 + delta)`` (all channels, or one), of its input delays or
(for an output-feedback controller) of its sensor delays. Stability maps
over two errors are in :mod:`.stability_map`. Each plant is analysed exactly on the lifted loop
(fractional plant delays included), by the same engine as
:func:`~linpred.loop_stability`: a certified count of the eigenvalues outside
the unit circle, or certified dominant modes, where that is cheaper than the
dense spectrum, the dense spectrum otherwise.
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass
from functools import partial

import numpy as np
from ..._result import Result
from ...blas import limited
from ..._validation import positive_scalar, shown
from ...errors import IncompleteAnalysisWarning
from ...linear.system import DelaySystem
from ...exact.edges import STEP, DelayErrors, first_crossing
from ...exact.loop import AnalyzedLaw
from ...loop.delay_schedule import mean_delays, require_period
from .stability import PeriodicEngine, engine_for

__all__ = ["MismatchMargin", "mismatch_margin"]

_MAX_POINTS = 10 ** 4  # grid points of the margin search (one stability test each)


#: Which delays a mismatch search makes wrong.
ERRORS = ("input", "output", "both")

#: Why a margin is not certified.
_SCHEDULES = ("the loop has delay schedules: the certificate bounds how the characteristic matrix T(z) of a "
              "constant-delay loop moves with the delays, and a period map has no such matrix")


def _check_channel(channel: int | None, plant: DelaySystem, delays: str = "input") -> int | None:
    """The channel whose delay is wrong (None: all); refused if its delay is zero (a relative error means nothing).

    With ``delays="output"`` the channel is an output and the delays are the sensor delays.
    """
    inputs = mean_delays(plant)
    values = plant.output_delays if delays == "output" else np.concatenate([inputs, plant.output_delays]) \
        if delays == "both" else inputs
    what, name = ("sensor delay", "output") if delays == "output" else ("delay", "channel")
    if channel is None:
        if not np.any(values > 0):
            raise ValueError(f"Every {what} of `plant` is zero: a relative delay error leaves them zero, so there is "
                             "no mismatch margin to compute. Give the plant its delays.")
        return None
    if delays == "both":
        raise ValueError("`channel` applies to delays='input' or delays='output'; with delays='both' every input "
                         "and sensor delay is wrong by the same factor. Leave `channel` out.")
    if isinstance(channel, bool) or not isinstance(channel, numbers.Integral):
        raise TypeError(f"`channel` must be an integer {name} index or None (all); found {shown(channel)}.")
    if not 0 <= channel < values.size:
        raise ValueError(f"`channel` must be in [0, {values.size - 1}]; found {channel}.")
    if values[channel] == 0:
        raise ValueError(f"{name.capitalize()} {channel} of `plant` has no {what}: a relative error of a zero delay is "
                         f"still zero, so its margin means nothing. Choose a delayed {name} "
                         f"({[i for i in range(values.size) if values[i] > 0]}) or channel=None.")
    return int(channel)


@dataclass(frozen=True, eq=False, repr=False)
class MismatchMargin(Result):
    """The delay-mismatch margin: stable for every relative delay error in ``(lower, upper)``.

    Attributes
    ----------
    margin : float
        ``min(-lower, upper)``: the loop is stable for every ``delta`` in
        ``[-margin, margin]`` (``float(result)`` gives it). Where `certified`,
        proved on the whole interval; otherwise tested on a grid of spacing
        `step` (see :func:`~linpred.mismatch_margin`).
    lower, upper : float
        The edges: stable for every error in ``[lower, upper]``, and stability
        is lost within `xtol` beyond an edge where a mode is given (``-1``
        or ``limit`` if it was not lost there; with delay schedules the
        search below 0 ends where the first wrong schedule touches zero).
    lower_mode, upper_mode : complex or None
        The eigenvalue of the lifted loop on the unit circle at each edge
        (None where no edge was found); ``ln(z) / dt`` is the continuous
        frequency of the oscillation that sets in.
    channel : int or None
        The channel (or output) whose delay is wrong (None: all, by the same factor).
    dt : float
    step : float
        Spacing of the outward search: its resolution.
    undelayed : tuple of int
        Channels with no delay, which a relative error leaves undelayed.
    delays : str
        Which delays are wrong: ``"input"``, ``"output"`` (the sensor
        delays) or ``"both"``.
    certified : bool
        Whether ``[lower, upper]`` is proved stable as a whole (every linear
        controller, input and sensor delays, no delay schedules); False:
        tested on the grid and at the crossings only, and a window of
        instability narrower than `step` can be missed.
    reason : str
        Why the margin is not certified (empty when it is).
    schedules : bool
        Whether the plant's delays are schedules: ``delta`` then shifts
        each wrong schedule by ``delta`` times its mean over a period,
        ``D(t) + delta Dbar`` (``D (1 + delta)`` for a constant delay), and
        the search below 0 ends where the first wrong schedule touches zero
        (``lower`` is then above ``-1`` when nothing is lost).

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> result = linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, [[-2.0]], 0.1), limit=0.5)
    >>> float(result), result.upper_mode is None  # nothing lost up to +50 %
    (0.5, True)
    """

    margin: float
    lower: float
    upper: float
    lower_mode: complex | None
    upper_mode: complex | None
    channel: int | None
    dt: float
    step: float = STEP
    undelayed: tuple[int, ...] = ()
    delays: str = "input"
    certified: bool = False
    reason: str = ""
    schedules: bool = False

    _repr_fields = ("margin", "lower", "upper", "channel")

    def __float__(self) -> float:
        return float(self.margin)

    @property
    def summary(self) -> str:
        """The margin and its edges in words."""
        which = {"input": ("every channel's delay", f"the delay of channel {self.channel}") if not self.schedules
                 else ("every channel's delay (a schedule shifted by delta times its mean)",
                       f"the delay of channel {self.channel} (a schedule shifted by delta times its mean)"),
                 "output": ("every sensor delay", f"the sensor delay of output {self.channel}"),
                 "both": ("every input and sensor delay", "")}[self.delays][self.channel is not None]
        bound = (f"margin {self.margin:.6g}, the search limit: no edge was found up to `limit` = {self.upper:g}, "
                 "so the margin may be larger; pass a larger `limit` to mismatch_margin (e.g. limit=2) to search "
                 "further" if self.upper_mode is None and self.margin >= self.upper else
                 f"margin {self.margin:.6g} (+-{100 * self.margin:.3g} %)")
        parts = [f"Stable for relative errors of {which} in ({self.lower:.6g}, {self.upper:.6g}): {bound}, "
                 f"dt={self.dt:g}."]
        for side, edge, mode in (("shorter", self.lower, self.lower_mode), ("longer", self.upper, self.upper_mode)):
            if mode is None:
                parts.append(f"No loss of stability found with {side} delays up to {edge:+.6g}.")
            else:
                s = np.log(complex(mode)) / self.dt
                parts.append(f"With {side} delays it is lost at {edge:+.6g} through z = {mode:.6g} "
                             f"(oscillation at {abs(s.imag):.4g} rad/s).")
        if self.certified:
            parts.append(f"Searched on a grid of spacing {self.step:g}, and proved stable on the whole interval "
                         "between its points.")
        else:
            parts.append(f"Searched on a grid of spacing {self.step:g}: a window of instability narrower than that "
                         f"between two stable points can be missed (not certified: {self.reason}).")
        if self.undelayed:
            parts.append(f"Channel(s) {list(self.undelayed)} have no delay and stay undelayed.")
        return " ".join(parts)


def mismatch_margin(plant: DelaySystem, controller: AnalyzedLaw, *, channel: int | None = None, step: float = STEP,
                    limit: float = 1.0, xtol: float = 1e-8, delays: str = "input",
                    certify: bool | None = None) -> MismatchMargin:
    """Largest ``eps`` such that the loop stays stable for every delay error ``delta`` in ``[-eps, eps]``.

    `controller` (built on some model, sampled every ``controller.dt``) is
    left as designed and drives the plants with the delays of `plant`
    scaled by ``1 + delta`` (only channel `channel`'s, or all): its input
    delays, or with ``delays="output"`` its sensor delays (an
    output-feedback controller reads measurements that old), or with
    ``delays="both"`` all of them by the same factor. Both signs
    are searched: from ``delta = 0`` outwards on a grid of spacing `step`,
    each plant is tested exactly (the eigenvalues of the lifted loop outside
    the unit circle, counted by the certified path of
    :func:`~linpred.loop_stability` or from the dense spectrum), until one
    is unstable. The crossing is then refined to `xtol`: Brent's method on
    the modulus of each mode outside the circle there (Newton's method on
    the ``(n + m)`` characteristic matrix), the earliest crossing taken;
    whatever goes wrong, bisection on the exact stability test.

    A grid can step over a window of instability. The interval is then
    proved stable as a whole (``certified``), for every linear controller
    (state or output feedback) and wrong input delays, sensor delays or
    both: the characteristic matrix ``T(z)`` moves with the delays at a rate
    bounded in closed form (continuously across the points where an input
    delay crosses a whole sample; piece by piece where a sensor delay does,
    ``det T`` continuous across), and from ``delta = 0`` each step covers
    the errors over which that movement stays below the smallest singular
    value of ``T`` along the unit circle (bounded between the points where
    it is computed), so no eigenvalue can reach the circle
    (``linpred.exact.edges``; the one assumption on floating point is
    that LAPACK's singular values are exact to a stated rounding allowance).
    The edges are where the proof ends: at most about `xtol` before a point
    proved unstable, a window the grid missed included, or, where a mode
    only touches the circle, at the touch.

    Periodic delay schedules (:class:`~linpred.PeriodicDelay`) on the plant,
    the controller's model or both: every plant is decided by the spectrum of
    its period map (:func:`~linpred.loop_stability`'s ``"periodic"``), and
    ``delta`` shifts each wrong schedule by ``delta`` times its mean over a
    period, ``D(t) + delta Dbar`` (its variation kept, so ``1 - D' > 0``
    holds for every ``delta``; ``D (1 + delta)`` for a constant delay).
    Below 0 the search ends where the first wrong schedule touches zero. The
    certificate does not apply to a period map (it has no characteristic
    matrix ``T(z)``): the result is not `certified`, and says so.

    The certificate of wrong sensor delays costs far more than the search:
    their rows of ``T`` move at a rate that does not vanish at ``z = 1``,
    where the smallest singular value of ``T`` is only about the slowest
    mode's distance to 1, so the proof's steps are short (a thousand times
    the grid search on a small loop at ``dt = 0.02``). It is therefore made
    on request, ``certify=True``, and so is that of an output-feedback
    controller (several to hundreds of times the grid search: a
    controller's integrator leaves ``T`` nearly singular near ``z = 1``); by
    default (``certify=None``) wrong input delays of a state-feedback
    controller are certified and the rest searched on the grid, saying so.

    Parameters
    ----------
    plant : DelaySystem
        The nominal plant (often the controller's model), whose delays are
        perturbed.
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        Linear sampled controller, left as built.
    channel : int, optional
        Only this channel's delay is wrong (it must have one: a relative error
        of a zero delay means nothing); with ``delays="output"``, this
        output's sensor delay. Default: all, common factor (undelayed
        channels stay undelayed).
    step : float, optional
        Grid spacing of the outward search (> 0).
    limit : float, optional
        Largest error searched above 0; below 0 the search stops at ``-1``
        (zero delay; with schedules, where the first one touches zero).
    xtol : float, optional
        Absolute accuracy of the edges.
    delays : {"input", "output", "both"}, optional
        Which delays of `plant` are wrong; the sensor delays only matter to
        an output-feedback controller.
    certify : bool, optional
        Whether to prove the interval (see above): True always (not possible
        with delay schedules: refused), False never (the grid search alone,
        faster), None (default) where it is cheap: wrong input delays of a
        state-feedback controller.

    Returns
    -------
    MismatchMargin

    Warns
    -----
    IncompleteAnalysisWarning
        If the nominal loop (``delta = 0``) is already unstable (margin 0).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> result = linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, [[-2.0]], 0.05), limit=3.0)
    >>> result.lower, 1 < result.upper < 3, float(result)  # no edge with shorter delays
    (-1.0, True, 1.0)
    >>> bool(abs(abs(result.upper_mode) - 1) < 1e-6)  # the critical mode is on the unit circle
    True

    The sensor delays of an output-feedback loop:

    >>> sensed = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]], output_delays=[0.3])
    >>> observer = linpred.ObserverPredictorFeedback(sensed, [[-4.0]], 0.05, observer_poles=[-8.0])
    >>> late = linpred.mismatch_margin(sensed, observer, delays="output")
    >>> late.delays, round(late.lower, 3), round(late.upper, 3)      # the sensor delay may be 0.3 s +- 52 %
    ('output', -0.518, 0.588)
    >>> late.certified, late.reason[:27]   # searched on the grid by default
    (False, 'the sensor delays are wrong')
    >>> proved = linpred.mismatch_margin(sensed, observer, delays="output", certify=True)
    >>> proved.certified, bool(abs(proved.upper - late.upper) < 1e-5)   # proved on the whole interval
    (True, True)

    The same predictor (built for a constant 0.3 s) on a plant whose delay
    swings by 0.05 s about that mean: the search below 0 ends where the
    delay touches zero, ``-min D / mean D = -0.833``, and the edge above is
    close to the constant plant's (1.554):

    >>> D = linpred.PeriodicDelay(lambda t: 0.3 + 0.05 * np.sin(2 * np.pi * t), 1.0)
    >>> varying = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    >>> result = linpred.mismatch_margin(varying, linpred.PredictorFeedback(sys, [[-2.0]], 0.05), limit=3.0)
    >>> result.schedules, result.certified, round(result.lower, 3), round(result.upper, 3)
    (True, False, -0.833, 1.555)
    """
    engine = engine_for(plant, controller)
    dt, outputs = engine.dt, engine.form.measures == "output"
    if delays not in ERRORS:
        raise ValueError(f"`delays` must be one of {ERRORS} (which delays of `plant` are wrong); found "
                         f"{shown(delays)}.")
    if delays != "input" and not outputs:
        raise ValueError(f"delays={shown(delays)} makes the sensor delays wrong, which a state-feedback controller "
                         f"({type(controller).__name__}) does not see (it reads the state). Use an output-feedback "
                         "controller (linpred.ObserverPredictorFeedback), or delays='input'.")
    step, limit, xtol = (positive_scalar(v, name) for v, name in ((step, "step"), (limit, "limit"), (xtol, "xtol")))
    points = (1 + limit) / step
    if points > _MAX_POINTS:
        raise ValueError(f"`step` = {step:g} over [-1, `limit` = {limit:g}] is {points:.3g} grid points, more than "
                         f"{_MAX_POINTS}: the search could take hours. Use a larger `step` or a smaller `limit`.")
    require_period(plant.schedules, dt, "`plant`")
    channel = _check_channel(channel, plant, delays)
    size = plant.p if delays == "output" else plant.m
    picked = np.ones(size) if channel is None else np.eye(size)[channel]
    wrong = (np.zeros(plant.m) if delays == "output" else picked,
             np.ones(plant.p) if delays == "both" else picked if delays == "output" else np.zeros(plant.p))
    undelayed = tuple(int(i) for i in np.flatnonzero(mean_delays(plant) == 0)) \
        if channel is None and delays != "output" else ()
    family = DelayErrors(plant, *wrong)
    if certify not in (None, True, False):
        raise TypeError(f"`certify` must be True, False or None (certify where cheap: wrong input delays); found "
                        f"{shown(certify)}.")
    reason = _SCHEDULES if isinstance(engine, PeriodicEngine) else ""
    if reason and certify:
        raise ValueError(f"certify=True cannot be met: {reason}. Leave `certify` out for the grid search.")
    if not reason and certify is False:
        reason = "certify=False: the grid search alone was asked for"
    elif not reason and certify is None and delays != "input":
        reason = ("the sensor delays are wrong, whose certificate costs about a thousand times the grid search "
                  "(their rows of T(z) move fast where T is nearly singular, near z = 1); ask for it with "
                  "certify=True")
    elif not reason and certify is None and outputs:
        reason = ("the controller measures outputs, whose certificate costs several to hundreds of times the grid "
                  "search (a controller's integrator leaves T(z) nearly singular near z = 1); ask for it with "
                  "certify=True")
    bound = None if reason else family.lipschitz(dt, max(limit, 1.0), measured=outputs)
    result = partial(MismatchMargin, channel=channel, dt=dt, step=step, undelayed=undelayed, delays=delays,
                     certified=not reason, reason=reason, schedules=bool(plant.time_varying))
    with limited():
        if engine.unstable(engine.loop(plant)):
            warnings.warn("The nominal loop (no delay error) is already unstable: the mismatch margin is 0. "
                          "Check the gain (F + G K must be Schur) and the plant.", IncompleteAnalysisWarning,
                          stacklevel=2)
            return result(0.0, 0.0, 0.0, None, None)
        lower, upper = (first_crossing(engine, family, sign, end, step=step, xtol=xtol, certify=bound)
                        for sign, end in ((-1.0, family.shortest), (1.0, limit)))
    return result(min(lower.distance, upper.distance), -lower.distance, upper.distance, lower.mode, upper.mode)
