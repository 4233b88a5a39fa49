"""Delay margin of the loop closed without prediction.

Scaling every delay by a common factor ``c``, the uncompensated loop is
``X'(t) = A X(t) + sum_i b_i k_i^T X(t - c D_i)``. At ``c = 0`` it is
``A + B K``; as ``c`` grows, stability can only be lost when a
characteristic root crosses the imaginary axis, at some ``s = i omega``:

    det(i omega I - A - sum_i b_i k_i^T e^{-i omega c D_i}) = 0.

``s = 0`` is never a root (``A + B K`` is nonsingular when it is Hurwitz),
and roots come in conjugate pairs, so ``omega > 0``. With the phase
``theta = omega c`` this reads: ``i omega`` is an eigenvalue of

    M(theta) = A + sum_i b_i k_i^T e^{-i theta D_i},

a crossing at the scale ``c = theta / omega``. :func:`delay_margin` scans
``theta`` and follows the ``n`` eigenvalue branches of ``M(theta)``;
every zero of a branch's real part (with positive imaginary part) is a
crossing, and the margin is the smallest ``theta / omega``.

Why the scan is finite. Every crossing frequency obeys
``omega <= Omega = ||A||_2 + sum_i ||b_i k_i^T||_2``, so a crossing at a
scale below ``c`` has ``theta < Omega c``: once a crossing is known, the
scan stops at ``Omega`` times its scale, and a scan up to ``theta`` covers
every scale up to ``theta / Omega``. When the delays are commensurate
(all multiples of some ``g``, found from their ratios; one delay always is),
``M(theta)`` has period ``2 pi / g`` and a crossing at ``theta`` repeats at
``theta + 2 pi / g`` with a larger scale: one period suffices, and no
crossing in it means that no scale destabilizes the loop. The scan is
capped at ``MAX_TURNS`` turns of the longest delay's phase ``theta D_max``
(its cost is the number of grid points, 64 per turn); a period longer than
that, or incommensurate delays, leave the scales above the cap over
``Omega`` unexamined, and the result says so.

Why no crossing is missed. The grid moves every phase ``theta D_i`` by at
most ``pi / 32`` per step; branches are matched between grid points by
nearest eigenvalues (an assignment problem when that is ambiguous). Sign
changes of a branch's real part are bracketed and solved by Brent's method;
a branch that approaches the axis and turns back between grid points (a
local extremum of its real part within twice the change over one step of
the axis) is maximized (or minimized) in between, so that a brief
excursion into the right half plane is found too. This assumes that the
branches move smoothly on the scale of the grid, which holds unless an
eigenvalue of ``M(theta)`` is extremely sensitive (nearly defective); then
raise ``POINTS_PER_RADIAN``. A root that only touches the axis without
crossing it may be missed; such a loop is not exponentially stable at that
scale, but it is stable on both sides of it.
"""

import math
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..._result import Result
from ..._validation import positive_scalar, read_only, real_array, sign_hint
from ...errors import IncompleteAnalysisWarning
from ...linear.system import DelaySystem, loop_terms
from ._characteristic import check_terms
from ._crossings import Branches, crossings_in, period_of, track
from .._gain import GainOrController, read_gain
from .roots import characteristic_roots

__all__ = ["DelayMargin", "delay_margin", "abscissa_sweep"]

#: Largest scan, in turns of the longest delay's phase ``theta D_max``.
MAX_TURNS = 2000
#: Largest scan a `max_scale` may ask for (a minute or two for a few states).
MAX_ASKED_TURNS = 10 * MAX_TURNS
#: Grid points per radian of the fastest phase ``theta * max(D_i)``: a step of pi / 32 there.
POINTS_PER_RADIAN = 32 / np.pi
#: Grid points per block of the scan (the scan can stop after any block).
BLOCK = 2048


@dataclass(frozen=True, eq=False, repr=False)
class DelayMargin(Result):
    """Delay margin of the uncompensated loop, with the crossing that sets it and what the scan covered.

    ``float(result)`` is the margin; ``format(result, ".3g")`` formats it.

    Attributes
    ----------
    margin : float
        Largest ``c`` such that the loop with delays ``c D_i`` is stable for
        every scale in ``[0, c)``: 0 if ``A + B K`` is not Hurwitz, ``inf`` if
        no scale destabilizes the loop.
    frequency : float
        Critical frequency ``omega`` [rad/s]: at scale `margin` the loop has
        the roots ``+-i omega``; ``nan`` without a crossing.
    delays : numpy.ndarray, shape (m,)
        The nominal delays ``D_i`` (user's channel order).
    phase_range : tuple of float
        The phases ``theta`` scanned, ``(0, theta_end)``.
    examined_scale : float
        Every scale up to this one was examined (``inf``: all of them, one
        period of commensurate delays).
    complete : bool
        True when `margin` is certain: the scan covered every scale below it.
    note : str
        How the answer was reached, in words.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.001])
    >>> result = linpred.delay_margin(plant, [[-1.0]])  # x' = -x(t - 0.001 c): stable for c < 1000 pi / 2
    >>> bool(np.isclose(float(result), 500 * np.pi, rtol=1e-12)), round(result.frequency, 12), result.complete
    (True, 1.0, True)
    >>> result.critical_delays.round(6)
    array([1.570796])
    >>> print(result.summary)
    delay margin 1571: the loop without prediction is stable for delays c D_i with c < 1571,
    that is up to the critical delays 1.571 s (nominal 0.001 s).
    At that scale a root crosses the imaginary axis at s = +-1j (omega = 1 rad/s).
    Complete: every scale up to the margin was examined (phases theta in [0, 6283]).
    >>> result
    DelayMargin(margin=1570.8, critical_delays=[1.571] s, frequency=1, complete=True)
    """

    margin: float
    frequency: float
    delays: np.ndarray
    phase_range: tuple[float, float]
    examined_scale: float
    complete: bool
    note: str

    @property
    def critical_delays(self) -> NDArray[np.float64]:
        """``margin * D_i`` [s]: the delays at which the loop loses stability (inf without a crossing)."""
        with np.errstate(invalid="ignore"):
            return read_only(np.where(self.delays == 0, 0.0, self.margin * self.delays))

    def __float__(self) -> float:
        return float(self.margin)

    def __format__(self, spec: str) -> str:
        return format(self.margin, spec)

    @property
    def summary(self) -> str:
        """A few lines: the margin, the crossing, what was examined."""
        c = self.margin
        if c == 0:
            first = f"delay margin 0: {self.note}."
        elif math.isinf(c):
            first = f"delay margin inf: no delay scale destabilizes the loop without prediction ({self.note})."
        else:
            first = (f"delay margin {c:.4g}: the loop without prediction is stable for delays c D_i with c < {c:.4g}, "
                     f"that is up to the critical delays {_seconds(self.critical_delays)} "
                     f"(nominal {_seconds(self.delays)}).")
        lines = [first]
        if math.isfinite(self.frequency):
            lines.append(f"At that scale a root crosses the imaginary axis at s = +-{self.frequency:.4g}j "
                         f"(omega = {self.frequency:.4g} rad/s).")
        lo, hi = self.phase_range
        if hi == 0:  # nothing to scan: A + B K unstable, or no delayed term
            return lines[0]
        if self.complete:
            lines.append(f"Complete: every scale up to the margin was examined (phases theta in [{lo:g}, {hi:.4g}]).")
        else:
            lines.append(f"INCOMPLETE: scales above {self.examined_scale:.4g} were not all examined ({self.note}).")
        return "\n".join(lines)

    def __repr__(self) -> str:
        delays = "[" + ", ".join(f"{d:.4g}" for d in self.critical_delays[:6]) + (", ...]" if self.delays.size > 6
                                                                                   else "]")
        return (f"DelayMargin(margin={self.margin:.6g}, critical_delays={delays} s, frequency={self.frequency:.6g}, "
                f"complete={self.complete})")


def _seconds(delays: NDArray[np.float64]) -> str:
    """Delays as ``0.4, 0.9 s`` (at most six, then ``...``)."""
    return ", ".join(f"{d:.4g}" for d in delays[:6]) + (", ..." if delays.size > 6 else "") + " s"


def delay_margin(plant: DelaySystem, gain_or_controller: GainOrController, *,
                 max_scale: float | None = None) -> DelayMargin:
    """Largest common scale ``c`` of the delays for which the uncompensated loop stays stable.

    The loop ``U_i(t) = k_i^T X(t)`` with delays ``c D_i`` is
    ``X'(t) = A X(t) + sum_i b_i k_i^T X(t - c D_i)``. The margin is the
    largest ``c`` such that the loop is exponentially stable for every scale
    in ``[0, c)``: the first scale at which a characteristic root reaches the
    imaginary axis. See the module documentation for the method, why it does
    not miss crossings and how far it looks.

    Parameters
    ----------
    plant : DelaySystem
        The plant, with the nominal delays ``D_i`` (``c = 1``).
    gain_or_controller : array_like, shape (m, n), or controller
        The gain ``K`` (``u = K x``), or a linear controller whose ``gain``
        is read (:class:`~linpred.PredictorFeedback`, :class:`~linpred.NominalFeedback`).
    max_scale : float, optional
        Examine every scale up to this one (a scan up to ``theta = Omega max_scale``)
        instead of the automatic range: one period of the phases when the delays
        are commensurate, at most ``MAX_TURNS`` turns of the longest delay's phase.

    Returns
    -------
    DelayMargin
        Converts with ``float()``; holds the critical frequency and delays
        (``critical_delays``, in seconds), the scanned range and whether it
        covered every scale below the margin.

    Raises
    ------
    TypeError
        If `plant` is not a DelaySystem, `gain_or_controller` is a controller
        without a gain (a nonlinear one), or `max_scale` is not a number.
    ValueError
        If the gain has the wrong shape, or `max_scale` is not positive and
        finite or asks for a scan of more than ``MAX_ASKED_TURNS`` turns.

    Warns
    -----
    IncompleteAnalysisWarning
        If the scan stopped before covering every scale below the margin it
        returns (then the margin lies between ``examined_scale`` and the value).

    Examples
    --------
    ``x' = -x(t - c)`` is stable exactly for ``c < pi / 2``:

    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    >>> bool(np.isclose(float(linpred.delay_margin(plant, [[-1.0]])), np.pi / 2, rtol=1e-12))
    True
    >>> float(linpred.delay_margin(plant, [[1.0]]))  # A + B K = 1: unstable without delay
    0.0
    >>> float(linpred.delay_margin(linpred.DelaySystem([[-2.0]], [[1.0]], [1.0]), [[-1.0]]))  # any delay
    inf

    A controller's gain is read:

    >>> read = linpred.delay_margin(plant, linpred.NominalFeedback([[-1.0]]))
    >>> float(read) == float(linpred.delay_margin(plant, [[-1.0]]))
    True
    """
    plant, K = read_gain(plant, gain_or_controller, "delay_margin")
    if max_scale is not None:
        max_scale = positive_scalar(max_scale, "max_scale")
    A, terms = loop_terms(plant, K)
    A0, matrices, delays = check_terms(A, terms)
    nominal = read_only(np.array(plant.delays, dtype=float))
    closed = A0 + matrices.sum(axis=0)
    abscissa = np.linalg.eigvals(closed).real.max()
    if abscissa >= -1e-12 * max(1.0, float(np.linalg.norm(closed, 2))):
        hint = sign_hint(plant.A, plant.B, K).strip()
        return DelayMargin(0.0, math.nan, nominal, (0.0, 0.0), math.inf, True,
                           f"A + B K is not Hurwitz (spectral abscissa {abscissa:.3g}"
                           + (", 0 to rounding" if abscissa < 0 else "") + "), so the loop is not exponentially stable "
                           "even without delay, and a delay margin means nothing" + (f". {hint[:-1]}" if hint else ""))
    if delays.size == 0:
        return DelayMargin(math.inf, math.nan, nominal, (0.0, 0.0), math.inf, True,
                           "no delayed term acts: the loop is A + B K at every scale")
    branches = Branches(A0, matrices, delays)
    Omega = np.linalg.norm(A0, 2) + sum(np.linalg.norm(Ak, 2) for Ak in matrices)
    period = period_of(delays)
    cap = Omega * max_scale if max_scale is not None else 2 * np.pi * MAX_TURNS / delays.max()
    end = min(period, cap)
    turns = end * delays.max() / (2 * np.pi)
    if turns > MAX_ASKED_TURNS:
        largest = MAX_ASKED_TURNS * 2 * np.pi / (delays.max() * Omega)
        raise ValueError(f"delay_margin: `max_scale` = {max_scale:g} asks for a scan of {turns:.3g} turns of the "
                         f"longest delay's phase ({64 * turns:.3g} eigenvalue problems), more than {MAX_ASKED_TURNS}: "
                         f"hours of work. Pass max_scale <= {largest:.4g}, or leave it out (automatic range).")
    step = 1.0 / (POINTS_PER_RADIAN * delays.max())
    margin, omega, start = math.inf, math.nan, 0.0
    tracked = branches.eigenvalues(0.0)  # last two rows of the grid, tracked
    thetas = np.array([0.0])
    while start < end and start < Omega * margin:
        stop = min(end, start + BLOCK * step)
        grid = np.linspace(start, stop, max(2, math.ceil((stop - start) / step) + 1))[1:]
        rows = track(tracked[-1], branches.eigenvalues(grid))[1:]
        values = np.vstack([tracked, rows])
        thetas = np.concatenate([thetas[-len(tracked):], grid])
        for theta, w in crossings_in(branches, thetas, values):
            if theta / w < margin:
                margin, omega = theta / w, w
        tracked, start = values[-2:], stop
    full_period = period <= cap
    complete = start >= Omega * margin or full_period
    examined = math.inf if full_period else start / Omega
    if full_period:
        note = f"one period of the commensurate delays, theta up to {period:.4g}"
    else:
        why = "not commensurate" if math.isinf(period) else f"commensurate with a period theta = {period:.4g}"
        note = f"the delays are {why}; the scan stopped at theta = {start:.4g}, scale {start / Omega:.4g}"
    if not complete:
        found = (f"the first crossing found is at scale {margin:.6g}" if math.isfinite(margin) else
                 "no crossing was found")
        warnings.warn(f"delay_margin: {note}, and {found}: the margin may be smaller, between {examined:.6g} and "
                      f"{margin:.6g}. Pass a larger `max_scale` to examine more.", IncompleteAnalysisWarning,
                      stacklevel=2)
    return DelayMargin(float(margin), float(omega), nominal, (0.0, float(start)), examined, bool(complete), note)


def abscissa_sweep(plant: DelaySystem, gain_or_controller: GainOrController, scales: ArrayLike, *,
                   N: int | None = None) -> NDArray[np.float64]:
    """Spectral abscissa of the uncompensated loop when every delay is scaled by ``c``, for each ``c`` in `scales`.

    The loop with delays ``c D_i`` is ``X'(t) = A X(t) + sum_i b_i k_i^T X(t - c D_i)``;
    its spectral abscissa is the rightmost root of :func:`~linpred.uncompensated_roots`
    on ``plant.with_delays(c * plant.delays)``. It starts at ``max Re eig(A + B K)``
    for ``c = 0`` and crosses zero at the :func:`delay_margin`.

    Parameters
    ----------
    plant : DelaySystem
        The plant, with the nominal delays ``D_i`` (``c = 1``).
    gain_or_controller : array_like, shape (m, n), or controller
        The gain ``K`` (``u = K x``), or a linear controller whose ``gain`` is read.
    scales : array_like, shape (k,)
        Delay scales ``c >= 0``.
    N : int, optional
        Collocation size; see :func:`~linpred.characteristic_roots`.

    Returns
    -------
    numpy.ndarray, shape (k,)
        The spectral abscissa [1/s] at each scale: negative where the loop is
        exponentially stable.

    Raises
    ------
    TypeError
        If `plant` is not a DelaySystem or `gain_or_controller` has no gain.
    ValueError
        If the gain has the wrong shape, or `scales` is not a 1-D sequence of
        finite numbers ``>= 0``.

    Examples
    --------
    ``x' = -x(t - c)`` loses stability at ``c = pi / 2``:

    >>> import linpred
    >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    >>> linpred.abscissa_sweep(plant, [[-1.0]], [0.0, 1.0, 2.0]).round(4)
    array([-1.    , -0.3181,  0.0864])
    """
    plant, K = read_gain(plant, gain_or_controller, "abscissa_sweep")
    scales = real_array(scales, "scales", (None,), fix="Give a 1-D sequence of delay scales c >= 0.")
    if np.any(scales < 0):
        raise ValueError(f"`scales` must be >= 0 (they multiply the delays); found {scales[scales < 0][0]:g}.")
    A, terms = loop_terms(plant, K)
    return read_only(np.array([characteristic_roots(A, [(M, c * d) for M, d in terms], count=1, N=N).abscissa
                               for c in scales]))
