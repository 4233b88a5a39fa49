"""Known time-varying input delays: ``D_i(t)``, its arrival map ``sigma_i(t) = t - D_i(t)`` and ``phi_i = sigma_i^-1``.

A channel's input decided at ``theta`` reaches the plant at ``phi(theta)``,
the instant ``t`` with ``t - D(t) = theta``. That instant is unique and
depends continuously on ``theta`` only while ``sigma`` increases strictly,
``1 - D'(t) > 0``; the checks here say where that, ``D >= 0`` or finiteness
fails. ``phi`` is computed by :func:`scipy.optimize.brentq` on a bracket
whose end signs are evaluated, never assumed (:meth:`DelaySchedule.phi`).

Sampled with period ``dt``, sample ``u_l`` (decided at ``l dt``) acts on the
channel over ``[phi(l dt), phi((l + 1) dt))``: :class:`Arrivals` keeps those
instants, once each.
"""

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, minimize_scalar

from .._validation import check_delays, positive_scalar, read_only
from ._sampling import SNAP, snap

__all__ = ["DelaySchedule", "PeriodicDelay", "Arrivals", "read_delays", "require_constant", "require_period",
           "period_samples", "mean_delays", "rescaled_delays",
           "step_switches", "step_plan", "horizon_events"]

#: Points per period of a periodic schedule on which its checks run.
PERIOD_POINTS = 20000
#: Grid spacing (seconds) of the checks of an aperiodic schedule.
RESOLUTION = 1e-3
#: Largest joint period, in samples, that is built phase by phase (the plant's step and the predictor's kernels
#: once per phase, the period map as a product of that many matrices): tens of seconds there for a small plant,
#: minutes and gigabytes beyond. Above it (periods incommensurate at this `dt`, e.g. 2.3 s and 2.9 s at dt = 1e-3:
#: lcm(2300, 2900) = 66700 samples) a simulation takes the loop sample by sample, as an aperiodic one, and the
#: analyses that need the period map refuse it.
MAX_PHASES = 20_000


class DelaySchedule:
    """A known time-varying input delay ``D(t)``, for one channel of a plant.

    Channel ``i`` of a plant whose delay is a schedule receives at ``t`` the
    input decided at ``sigma(t) = t - D(t)``. The predictor needs
    ``phi = sigma^-1``, which exists when ``sigma`` increases strictly:
    ``1 - D'(t) > 0`` (the input's arrival order is its sending order). The
    schedule is checked where it is used, over every step of a simulation
    and every prediction horizon, and a failure names the time.

    The checks, on a grid of spacing `resolution` over each span used:
    ``D`` finite, ``0 <= D <= bound``; every secant of ``D`` has slope
    ``< 1`` (a secant of slope ``>= 1`` on ``[t, t + h]`` proves ``D' >= 1``
    somewhere there, by the mean value theorem, so no refusal is spurious);
    with `derivative`, also ``1 - D'(t) > 0`` at the grid points. A
    violation of ``1 - D' > 0`` on an interval shorter than the grid spacing
    can pass the grid; ``phi`` stays certified regardless where it is
    computed (its bracket's end signs are evaluated).

    Parameters
    ----------
    delay : callable
        ``t -> D(t)`` in seconds, vectorized: called with an array of times
        ``t >= 0`` it returns an array of that shape (or a number, for a
        constant).
    bound : float
        An upper bound of ``D(t)`` for every ``t >= 0`` (> 0). It sizes the
        input history the plant and the predictor keep; a time where ``D``
        exceeds it is refused.
    derivative : callable, optional
        ``t -> D'(t)``, vectorized as `delay`: then ``1 - D'`` is checked
        directly as well.
    resolution : float, optional
        Spacing (seconds) of the grid of the checks (default ``1e-3``).

    Attributes
    ----------
    bound, resolution : float
    period : float or None
        None: an aperiodic schedule (:class:`PeriodicDelay` has one).
    mean, minimum : float or None
        The mean and the least value of ``D`` over a period (None: aperiodic).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> D = linpred.DelaySchedule(lambda t: 0.4 + 0.2 * np.sin(3 * t), bound=0.6,
    ...                           derivative=lambda t: 0.6 * np.cos(3 * t))
    >>> t = D.phi(1.0)                        # the instant the input sent at 1.0 arrives
    >>> bool(np.isclose(t - D(t), 1.0, rtol=0, atol=1e-13))
    True
    >>> linpred.DelaySchedule(lambda t: 0.9 + 0.8 * np.sin(2 * t), bound=1.7).check(0.0, 2.0)
    Traceback (most recent call last):
        ...
    ValueError: `delays` (schedule): 1 - D'(t) must be > 0 ...
    """

    period: float | None = None
    mean: float | None = None
    minimum: float | None = None

    def __init__(self, delay: Callable[[Any], ArrayLike], bound: float, *,
                 derivative: Callable[[Any], ArrayLike] | None = None, resolution: float = RESOLUTION) -> None:
        for value, name in ((delay, "delay"), (derivative, "derivative")):
            if value is not None and not callable(value):
                raise TypeError(f"`{name}` must be a callable t -> {'D' if name == 'delay' else 'dD/dt'}(t), "
                                f"vectorized over arrays of t; found {type(value).__name__}. For a constant delay "
                                "give the number itself to the plant.")
        self._delay, self._derivative = delay, derivative
        self.bound = positive_scalar(bound, "bound")
        self.resolution = positive_scalar(resolution, "resolution")
        self.label = "`delays` (schedule)"
        self._checked = (0.0, -1.0)  # the span checked so far (empty): a later check only covers what is new

    def _evaluate(self, function: Callable[[Any], ArrayLike], t: NDArray[np.float64], what: str) -> NDArray[np.float64]:
        """``function(t)`` as a float array of the shape of `t`, refused (naming the time) unless finite and real."""
        try:
            value = np.asarray(function(t))
        except Exception as exc:  # a user function failing is reported with the times it was given
            raise ValueError(f"{self.label}: {what} failed on t in [{t.min():g}, {t.max():g}]: "
                             f"{type(exc).__name__}: {exc}") from exc
        if value.dtype.kind not in "biuf":
            raise TypeError(f"{self.label}: {what} must return real numbers; found dtype {value.dtype}.")
        try:
            value = np.broadcast_to(value.astype(float), t.shape)
        except ValueError:
            raise ValueError(f"{self.label}: {what} must be vectorized: called with {t.size} times it returned shape "
                             f"{value.shape}, expected {t.shape}. Write it with numpy functions (np.sin, ...)."
                             ) from None
        bad = ~np.isfinite(value)
        if np.any(bad):
            at = float(t.flat[int(np.flatnonzero(bad)[0])])
            raise ValueError(f"{self.label}: {what} must be finite; found {value.flat[np.flatnonzero(bad)[0]]} "
                             f"at t = {at:.10g}.")
        return value

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        """``D(t)``, checked finite; the shape of `t`.

        Parameters
        ----------
        t : array_like
            Times (seconds), ``t >= 0``.

        Returns
        -------
        numpy.ndarray
        """
        return self._evaluate(self._delay, self._time(t), "D(t)")

    def _time(self, t: ArrayLike) -> NDArray[np.float64]:
        """Where the user's functions are evaluated: `t` itself, or ``t mod period`` for a periodic schedule."""
        t = np.asarray(t, dtype=float)
        return np.mod(t, self.period) if self.period else t

    def rate(self, t: ArrayLike) -> NDArray[np.float64] | None:
        """``D'(t)`` by the derivative given, or None without one.

        Parameters
        ----------
        t : array_like
            Times (seconds).

        Returns
        -------
        numpy.ndarray or None
        """
        if self._derivative is None:
            return None
        return self._evaluate(self._derivative, self._time(t), "D'(t)")

    def sigma(self, t: ArrayLike) -> NDArray[np.float64]:
        """``sigma(t) = t - D(t)``: when the input arriving at `t` was decided.

        Parameters
        ----------
        t : array_like
            Times (seconds).

        Returns
        -------
        numpy.ndarray
        """
        t = np.asarray(t, dtype=float)
        return t - self(t)

    def check(self, start: float, stop: float) -> None:
        """Check the schedule on ``[start, stop]``: ``0 <= D <= bound``, finite, ``1 - D' > 0`` (see the class).

        Parameters
        ----------
        start, stop : float
            The span (seconds), ``0 <= start <= stop``.

        Raises
        ------
        ValueError
            Naming the first time where a check fails.
        """
        lo, hi = self._checked
        if lo <= start and stop <= hi:
            return
        if lo <= start <= hi:  # extend the checked span from its end
            self._check(hi, stop)
            self._checked = (lo, stop)
        else:
            self._check(start, stop)
            self._checked = (start, stop)

    def _check(self, start: float, stop: float) -> None:
        points = max(2, math.ceil((stop - start) / self.resolution) + 1)
        t = np.linspace(start, stop, points)
        D = self(t)
        failures = []  # (index of the first grid point that fails, message): the earliest is raised
        low, high = np.flatnonzero(D < 0), np.flatnonzero(D > self.bound)
        if low.size:
            failures.append((low[0], f"D(t) must be >= 0 (an input cannot arrive before it is sent); found "
                                     f"D({t[low[0]]:.10g}) = {D[low[0]]:.6g}."))
        if high.size:
            failures.append((high[0], f"D(t) must stay below its bound {self.bound:g}; found "
                                      f"D({t[high[0]]:.10g}) = {D[high[0]]:.6g}. Give a larger bound."))
        slope = np.diff(D) / np.diff(t) if stop > start else np.zeros(0)
        steep = np.flatnonzero(~(slope < 1))
        if steep.size:
            i = steep[0]
            failures.append((i, f"1 - D'(t) must be > 0 (inputs must arrive in the order they are sent, t - D(t) "
                                f"increasing); D rises by {D[i + 1] - D[i]:.6g} over [{t[i]:.10g}, {t[i + 1]:.10g}] "
                                f"(slope {slope[i]:.6g} >= 1), so D'(t) >= 1 for some t there, near t = {t[i]:.6g}. "
                                "Slow the schedule down."))
        rate = self.rate(t)
        if rate is not None:
            bad = np.flatnonzero(~(1 - rate > 0))
            if bad.size:
                failures.append((bad[0], f"1 - D'(t) must be > 0 (inputs must arrive in the order they are sent, "
                                         f"t - D(t) increasing); found D'({t[bad[0]]:.10g}) = {rate[bad[0]]:.6g} by "
                                         "the derivative given. Slow the schedule down."))
        if failures:
            raise ValueError(f"{self.label}: {min(failures, key=lambda f: f[0])[1]}")

    def phi(self, s: float) -> float:
        """``phi(s) = sigma^-1(s)``: the instant the input decided at `s` arrives (``phi(s) >= 0``).

        Certified: ``phi(s)`` lies in ``[max(s, 0), max(s, 0) + bound]``,
        since ``sigma(t) <= t`` (``D >= 0``) and ``sigma(t + bound) >= t``
        (``D <= bound``); both end signs are evaluated, and ``sigma``
        increases strictly (``1 - D' > 0``), so the root
        :func:`scipy.optimize.brentq` finds there is the only one.

        Parameters
        ----------
        s : float
            Time the input is decided (seconds), with ``phi(s) >= 0``.

        Returns
        -------
        float
        """
        lo = max(float(s), 0.0)
        hi = lo + self.bound
        f_lo, f_hi = (float(v) for v in self.sigma(np.array([lo, hi])) - s)
        if f_lo == 0:
            return lo
        if f_hi == 0:
            return hi
        if not (f_lo < 0 < f_hi):
            where, value = (lo, f_lo) if f_lo > 0 else (hi, f_hi)
            raise ValueError(f"{self.label}: the arrival time of the input sent at {s:.10g} is not bracketed by "
                             f"[{lo:.10g}, {hi:.10g}]: sigma({where:.10g}) - {s:.10g} = {value:.3g}, which needs "
                             f"0 <= D <= bound = {self.bound:g} there.")
        return float(brentq(lambda t: float(self.sigma(np.array([t]))[0]) - s, lo, hi, xtol=1e-14,
                            rtol=4 * np.finfo(float).eps))

    def rescaled(self, mean: float = 1.0, amplitude: float = 1.0) -> "DelaySchedule":
        """The schedule ``mean * Dbar + amplitude * (D(t) - Dbar)``, ``Dbar`` its mean over a period.

        Its mean scaled by `mean`, its variation about the mean by
        `amplitude` (``amplitude = 0``: the constant ``mean * Dbar``); checked
        as a new schedule. Periodic schedules only: an aperiodic one has no
        mean.

        Parameters
        ----------
        mean, amplitude : float, optional
            Factors (default 1: unchanged).

        Returns
        -------
        DelaySchedule

        Raises
        ------
        ValueError
            For an aperiodic schedule, or where the new schedule fails a check
            (``D >= 0``, ``1 - D' > 0``), naming the time.

        Examples
        --------
        >>> import numpy as np, linpred
        >>> D = linpred.PeriodicDelay(lambda t: 0.5 + 0.1 * np.sin(2 * np.pi * t), 1.0)
        >>> longer = D.rescaled(mean=1.2, amplitude=1.5)     # 0.6 + 0.15 sin(2 pi t)
        >>> round(longer.mean, 12), round(float(longer(0.25)), 12)
        (0.6, 0.75)
        """
        if self.mean is None or self.period is None:
            raise ValueError(f"{self.label} is aperiodic (linpred.DelaySchedule): it has no mean over a period to "
                             "scale. Use linpred.PeriodicDelay(D, period).")
        center, delay, rate = self.mean, self._delay, self._derivative
        mean, amplitude = float(mean), float(amplitude)
        return PeriodicDelay(lambda t: mean * center + amplitude * (np.asarray(delay(t), dtype=float) - center),
                             self.period, derivative=None if rate is None else
                             lambda t: amplitude * np.asarray(rate(t), dtype=float))

    def samples_per_period(self, dt: float) -> int | None:
        """Whole samples of `dt` in the period, or None (aperiodic, or a period not a multiple of `dt`).

        Parameters
        ----------
        dt : float
            Sample period.

        Returns
        -------
        int or None
        """
        if self.period is None:
            return None
        if self.period == 0:  # a constant: any period
            return 1
        ratio = float(snap(self.period / dt))
        return int(ratio) if ratio == round(ratio) else None

    def __repr__(self) -> str:
        return f"DelaySchedule(bound={self.bound:g})"


class PeriodicDelay(DelaySchedule):
    """A periodic time-varying input delay: ``D(t) = delay(t mod period)``.

    Checked once at construction over one period (then for every ``t``):
    ``D`` finite and ``>= 0``, ``delay(period) = delay(0)`` (no jump at the
    wrap), secants of slope below 1 on a grid of ``PERIOD_POINTS``
    points of the period, and ``1 - D' > 0`` at those points with
    `derivative` (see :class:`DelaySchedule`). Its `bound` is the grid's
    largest value plus the grid spacing, a true bound since ``D' < 1``.
    Sampled every `dt` with a period of ``N_p`` whole samples, the plant's
    flows and the predictor's kernels are computed for ``N_p`` phases once,
    and the loop's stability is exact (:func:`~linpred.loop_stability`).

    Parameters
    ----------
    delay : callable
        ``t -> D(t)`` for ``t`` in ``[0, period]``, vectorized.
    period : float
        Period (seconds, > 0).
    derivative : callable, optional
        ``t -> D'(t)`` on ``[0, period]``, vectorized.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> D = linpred.PeriodicDelay(lambda t: 0.5 + 0.1 * np.sin(2 * np.pi * t), 1.0)
    >>> float(D(0.25)), float(D(1.25)), D.samples_per_period(0.01)
    (0.6, 0.6, 100)
    """

    def __init__(self, delay: Callable[[Any], ArrayLike], period: float, *,
                 derivative: Callable[[Any], ArrayLike] | None = None) -> None:
        period = positive_scalar(period, "period")
        super().__init__(delay, 1.0, derivative=derivative, resolution=period / (PERIOD_POINTS - 1))
        self.period = period
        ends = self._evaluate(delay, np.array([0.0, period]), "D(t)")
        if abs(ends[1] - ends[0]) > 1e-9 * max(1.0, abs(ends[0])):
            raise ValueError(f"{self.label}: a periodic delay must have D(period) = D(0); found D(0) = {ends[0]:.10g} "
                             f"and D({period:g}) = {ends[1]:.10g}. Check the period.")
        grid = self(np.linspace(0.0, period, PERIOD_POINTS))
        self.bound = float(grid.max()) + self.resolution
        self.mean = float(grid[:-1].mean())  # the periodic trapezoid rule
        self.minimum = self._least(grid)
        self.check(0.0, period)

    def _least(self, grid: NDArray[np.float64]) -> float:
        """``min D`` over a period: the grid's least value refined by Brent's method between its neighbours."""
        step = self.resolution
        at = int(np.argmin(grid)) * step
        found = minimize_scalar(lambda t: float(self(np.array([t]))[0]), bounds=(at - step, at + step),
                                method="bounded", options={"xatol": 1e-12 * max(1.0, abs(at))})
        return float(min(grid.min(), found.fun))

    def __repr__(self) -> str:
        return f"PeriodicDelay(period={self.period:g}, bound={self.bound:g})"


class Constant(DelaySchedule):
    """A constant delay seen as a schedule (a channel of a plant whose other channels vary): any period fits."""

    def __init__(self, value: float) -> None:
        self.value = float(value)
        super().__init__(lambda t: self.value, max(self.value, np.finfo(float).tiny))
        self.period, self.mean, self.minimum = 0.0, self.value, self.value

    def check(self, start: float, stop: float) -> None:
        """Nothing to check: the value was checked when the plant was built."""

    def phi(self, s: float) -> float:
        return float(s) + self.value

    def rescaled(self, mean: float = 1.0, amplitude: float = 1.0) -> "DelaySchedule":
        """The constant ``mean * value`` (a constant has no variation to scale)."""
        return Constant(self.value * float(mean))

    def __repr__(self) -> str:
        return f"{self.value:g}"


def read_delays(delays: Any, m: int | None) -> tuple[NDArray[np.float64], tuple[DelaySchedule, ...] | None]:
    """The delays of a plant: ``(values, None)`` when all are numbers, else ``(values, schedules)``.

    `values` holds the constant delays and NaN for the scheduled channels;
    `schedules` one :class:`DelaySchedule` per channel (a constant channel
    as :class:`Constant`).
    """
    if isinstance(delays, DelaySchedule):
        delays = [delays]
    if not (isinstance(delays, Sequence) and any(isinstance(d, DelaySchedule) for d in delays)):
        return check_delays(delays, m), None
    if m is not None and len(delays) != m:
        raise ValueError(f"`delays` must hold one delay per input channel, {m} in all; found {len(delays)}. Give "
                         "a number or a schedule (linpred.DelaySchedule, linpred.PeriodicDelay) per column of B.")
    values = np.full(len(delays), np.nan)
    schedules: list[DelaySchedule] = []
    for i, d in enumerate(delays):
        if isinstance(d, DelaySchedule):
            d.label = f"`delays[{i}]` (schedule of channel {i})"
            schedules.append(d)
        else:
            values[i] = check_delays([d], 1, f"delays[{i}]")[0]
            schedules.append(Constant(values[i]))
    return read_only(values), tuple(schedules)


def require_constant(plant: Any, schedules: tuple[DelaySchedule, ...] | None) -> None:
    """Raise the one error of a computation that needs constant delays, given a plant with delay schedules."""
    if schedules is None:
        return
    varying = [i for i, s in enumerate(schedules) if not isinstance(s, Constant)]
    raise TypeError(f"{type(plant).__name__} has time-varying input delays (channel{'s' if len(varying) > 1 else ''} "
                    f"{', '.join(map(str, varying))}: see `plant.schedules`), and this computation needs constant "
                    "delays (`plant.delays`). With delay schedules: linpred.simulate, linpred.PredictorFeedback, and "
                    "linpred.loop_stability, linpred.mismatch_margin and linpred.stability_map (periodic schedules, "
                    "a period of whole samples) work; for the other "
                    "analyses, build the plant with constant delays (for instance the schedule's mean).")


def require_period(schedules: Sequence[DelaySchedule] | None, dt: float, name: str) -> int:
    """:func:`period_samples` of `schedules`, or the error that names the channel with no period of whole samples.

    Parameters
    ----------
    schedules : sequence of DelaySchedule or None
        One per channel (a plant's ``schedules``; None: constant delays, one sample a period).
    dt : float
        Sample period.
    name : str
        What holds them, for the message (e.g. ```plant```).

    Returns
    -------
    int
        Samples in the joint period.
    """
    for i, s in enumerate(schedules or ()):
        if s.period is None:
            raise ValueError(f"{name} has an aperiodic delay schedule on channel {i} (linpred.DelaySchedule): its loop "
                             "has no period map, which this analysis needs. Give that channel a "
                             "linpred.PeriodicDelay(D, period) with a period of whole samples, or simulate the loop "
                             "(linpred.simulate).")
        if s.samples_per_period(dt) is None:
            whole = max(1, round(s.period / dt))
            raise ValueError(f"{name}: the delay schedule of channel {i} has period {s.period:g} s = "
                             f"{s.period / dt:.6g} samples of dt={dt:g}, not a whole number, so the loop has no "
                             f"period map. Sample with a dt that divides the period (e.g. dt={s.period / whole:g}, "
                             f"{whole} samples a period).")
    phases = period_samples(schedules or (), dt)
    if phases is None:  # every channel has a period of whole samples: their joint one is too long
        counts = [s.samples_per_period(dt) for s in schedules or ()]
        raise ValueError(f"{name}: the joint period of the delay schedules is lcm{tuple(counts)} = "
                         f"{math.lcm(*[c for c in counts if c is not None])} samples of dt={dt:g}, above the "
                         f"{MAX_PHASES} this analysis builds one by one (a lifted map per sample, minutes and "
                         "gigabytes). Give the channels commensurate periods (whose least common multiple is a few "
                         "periods), or simulate the loop (linpred.simulate), which takes it sample by sample.")
    return phases


def mean_delays(plant: Any) -> NDArray[np.float64]:
    """Each channel's delay of `plant`, a schedule by its mean over a period (the caller has checked the periods).

    Parameters
    ----------
    plant : DelaySystem

    Returns
    -------
    numpy.ndarray, shape (m,)
    """
    if plant.schedules is None:
        return np.asarray(plant.delays, dtype=float)
    return np.array([float(s.mean) if s.mean is not None else np.nan for s in plant.schedules])


def rescaled_delays(plant: Any, mean: ArrayLike, amplitude: ArrayLike | None = None) -> Any:
    """The delays of `plant` with each channel's mean scaled by ``mean[i]`` and its variation by ``amplitude[i]``.

    A constant delay ``D`` becomes ``mean[i] D``; a schedule,
    :meth:`DelaySchedule.rescaled` (kept as it is where both factors are 1).
    What ``plant.with_delays`` takes.

    Parameters
    ----------
    plant : DelaySystem
    mean : array_like, shape (m,)
    amplitude : array_like, shape (m,), optional
        Default: ones.

    Returns
    -------
    numpy.ndarray or list
        The numbers for a plant with constant delays, else one number or schedule per channel.
    """
    mean = np.asarray(mean, dtype=float)
    amplitude = np.ones(mean.shape) if amplitude is None else np.asarray(amplitude, dtype=float)
    if plant.schedules is None:
        return plant.delays * mean
    delays: list[Any] = []
    for i, (s, f, g) in enumerate(zip(plant.schedules, mean, amplitude)):
        if isinstance(s, Constant):
            delays.append(s.value * f)
            continue
        try:
            delays.append(s if f == 1 and g == 1 else s.rescaled(f, g))
        except ValueError as exc:
            raise ValueError(f"The delay schedule of channel {i} with its mean scaled by {f:g} and its variation by "
                             f"{g:g} is not a delay: {exc}") from None
    return delays


def period_samples(schedules: Sequence[DelaySchedule], dt: float) -> int | None:
    """Samples in the joint period of `schedules` at `dt` (their least common multiple), or None.

    None if one is aperiodic, or if the joint period exceeds :data:`MAX_PHASES` samples: the loop is then taken
    sample by sample, as an aperiodic one (each channel's instants still repeat with its own period).
    """
    counts = [s.samples_per_period(dt) for s in schedules]
    if any(c is None for c in counts):
        return None
    phases = math.lcm(*[c for c in counts if c is not None])
    return phases if phases <= MAX_PHASES else None


class Arrivals:
    """Where the held samples of one channel act, sampled every `dt`: ``u_l`` over ``[phi(l dt), phi((l+1) dt))``.

    Every instant is computed once (kept by sample index; for a periodic
    schedule of ``N`` whole samples, one period of them, shifted by whole
    periods of the schedule's own: ``phi(s + period) = phi(s) + period``).
    """

    def __init__(self, schedule: DelaySchedule, dt: float) -> None:
        self.schedule, self.dt = schedule, float(dt)
        self._own = schedule.samples_per_period(dt) if schedule.period else None
        self._instants: dict[int, float] = {}

    def instant(self, l: int) -> float:
        """``phi(l dt)``: when sample ``u_l`` starts to act (``>= 0``; callers ask only for those)."""
        if self._own is not None:
            whole, phase = divmod(l, self._own)
            return self._phase_instant(phase) + whole * float(self.schedule.period or 0.0)
        return self._phase_instant(l)

    def _phase_instant(self, l: int) -> float:
        value = self._instants.get(l)
        if value is None:
            value = self._instants[l] = self.schedule.phi(l * self.dt)
        return value

    def acting(self, t: float) -> int:
        """The sample acting at `t` (>= 0): ``floor(sigma(t) / dt)``, a ratio within 1e-9 of a whole number snapped."""
        return int(math.floor(float(snap(self.schedule.sigma(np.array([t]))[0] / self.dt))))


def step_switches(arrivals: list[Arrivals], k: int, dt: float) -> list[tuple[float, int, int]]:
    """The switches of the delayed inputs during step ``[t_k, t_{k+1})``: ``(offset, channel, lag)``, sorted.

    The first entry of each channel, at offset 0, is the sample acting at ``t_k``.
    """
    t0, t1 = k * dt, (k + 1) * dt
    events = []
    for j, arrival in enumerate(arrivals):
        first = arrival.acting(t0)
        events.append((0.0, j, k - first))
        l = first + 1
        while True:
            start = arrival.instant(l)
            if start >= t1 - SNAP * dt:
                break
            events.append((min(max(start - t0, 0.0), dt), j, k - l))
            l += 1
    return sorted(events)


def step_plan(arrivals: list[Arrivals], k: int, dt: float) -> list[tuple[float, float, tuple[int, ...]]]:
    """The pieces of step ``[t_k, t_{k+1}]`` on which every delayed input is constant: ``(start, stop, lags)``.

    Offsets from ``t_k``; ``lags[j]``: channel ``j`` holds ``u_{k - lags[j]}``
    on the piece (pieces of length 0 left out).
    """
    lags = [0] * len(arrivals)
    pieces = []
    start = 0.0
    for offset, j, lag in step_switches(arrivals, k, dt) + [(dt, -1, 0)]:
        if offset > start:
            pieces.append((start, offset, tuple(lags)))
            start = offset
        if j >= 0:
            lags[j] = lag
    return pieces


def horizon_events(arrivals: list[Arrivals], k: int, dt: float) -> list[tuple[float, int, int, int]]:
    """What a prediction from ``t_k`` meets up to the last horizon ``max_i phi_i(t_k)``, in time order.

    Entries ``(time, kind, channel, sample)``: kind 0, channel ``j``
    switches to sample ``u_l`` at ``phi_j(t_l)`` (the first entry of each
    channel at ``t_k``, the sample acting then); kind 1, the prediction of
    channel ``j`` is read at its horizon ``phi_j(t_k)``. A sample ``l < k``
    is held (known); ``l >= k`` is decided by the channel's law at its
    arrival instant.
    """
    t0 = k * dt
    horizon = [arrival.instant(k) for arrival in arrivals]
    end = max(horizon)
    events = []
    for j, arrival in enumerate(arrivals):
        l = arrival.acting(t0)
        events.append((t0, 0, j, l))
        l += 1
        while (start := arrival.instant(l)) < end:
            events.append((max(start, t0), 0, j, l))
            l += 1
        events.append((horizon[j], 1, j, k))
    return sorted(events)
