"""The price of speed in robustness: the best mismatch margin for each required decay.

A faster delay-free loop leaves less room for delay errors. For a list of
required decays :func:`robust_tradeoff` runs :func:`~linpred.robust_gain`
at each (each design also starts from the previous one, moved onto the new
decay), and keeps the pole-placement and LQR designs it started from, so
that the curve can be drawn with the delay-free designs as points
(:func:`linpred.plot.plot_tradeoff`).
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._result import Result
from .._validation import positive_scalar, real_array
from ..linear.system import DelaySystem
from .robust import RobustDesign, _robust_gain

__all__ = ["RobustTradeoff", "robust_tradeoff"]


@dataclass(frozen=True, eq=False, repr=False)
class RobustTradeoff(Result):
    """The best mismatch margin against the required decay, with pole placement and LQR beside it.

    Attributes
    ----------
    decays : numpy.ndarray
        The required decays (increasing).
    margins : numpy.ndarray
        The margin of the robust gain at each decay (certified by
        :func:`~linpred.mismatch_margin`).
    designs : tuple of RobustDesign
        The designs themselves.
    place_margins : numpy.ndarray
        Margin of pole placement at ``-decay (1, 1.5, 2, ...)`` (NaN where it could not be placed).
    lqr_decays, lqr_margins : numpy.ndarray
        Decay achieved by LQR on ``A + decay I`` (faster than asked) and its margin.
    dt : float
    method : str

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    >>> curve = linpred.robust_tradeoff(sys, 0.1, [1.0, 2.0])
    >>> bool(curve.margins[0] >= curve.margins[1]), bool((curve.margins >= curve.place_margins).all())
    (True, True)
    """

    decays: np.ndarray
    margins: np.ndarray
    designs: tuple
    place_margins: np.ndarray
    lqr_decays: np.ndarray
    lqr_margins: np.ndarray
    dt: float
    method: str

    _repr_fields = ("dt", "method")

    @property
    def summary(self) -> str:
        """One line per decay: the robust margin, and those of placement and LQR."""
        lines = [f"Best delay-mismatch margin against the required decay (dt={self.dt:g}, {self.method} predictor):"]
        for decay, margin, place, lqr_decay, lqr in zip(self.decays, self.margins, self.place_margins,
                                                        self.lqr_decays, self.lqr_margins):
            lines.append(f"  decay {decay:.4g}: robust {margin:.4g}; pole placement {place:.4g}; LQR {lqr:.4g} "
                         f"(at decay {lqr_decay:.4g})")
        return "\n".join(lines)


def _start_margin(design: RobustDesign, name: str) -> float:
    """The margin of the named start of a design, or NaN if it had none."""
    return float(design.start_margins[design.start_names.index(name)]) if name in design.start_names else np.nan


def robust_tradeoff(plant: DelaySystem, dt: float, decays: ArrayLike, *, method: str = "discrete") -> RobustTradeoff:
    """The best delay-mismatch margin for each required decay, with pole placement and LQR at the same decays.

    Runs :func:`~linpred.robust_gain` at each decay, in increasing order;
    each run also starts from the previous design (moved onto its decay).
    The picture a designer chooses the decay from: draw it with
    :func:`linpred.plot.plot_tradeoff`.

    Parameters
    ----------
    plant : DelaySystem
        The model the predictor is built on.
    dt : float
        Sample period.
    decays : array_like, shape (k,)
        Required decays, positive and increasing.
    method : {"discrete", "continuous"}, optional
        Predictor law.

    Returns
    -------
    RobustTradeoff

    Raises
    ------
    ValueError
        If `decays` is empty, not increasing, or holds a value that is not
        positive (and as :func:`~linpred.robust_gain` for each decay).

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    >>> curve = linpred.robust_tradeoff(sys, 0.1, [1.0, 2.0])
    >>> curve.margins.round(2), curve.place_margins.round(2)
    (array([1.  , 0.31]), array([1.  , 0.19]))
    """
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem; found {type(plant).__name__}.")
    values = real_array(decays, "decays", (None,), fix="Give the required decays as a 1-D increasing sequence.")
    if values.size == 0:
        raise ValueError("`decays` must hold at least one decay; found none.")
    for value in values:
        positive_scalar(value, "decays")
    if np.any(np.diff(values) <= 0):
        i = int(np.flatnonzero(np.diff(values) <= 0)[0])
        raise ValueError(f"`decays` must be increasing; found {values[i]:g} then {values[i + 1]:g} at positions {i} "
                         f"and {i + 1}. Sort them (np.sort) and drop repeats (np.unique).")
    designs, previous = [], None
    for decay in values:
        design = _robust_gain(plant, dt, float(decay), None, (), method, previous, strict=False)
        designs.append(design)
        previous = design.K
    lqr = []
    for design in designs:
        K = design.start_gains[design.start_names.index("lqr")] if "lqr" in design.start_names else None
        lqr.append(np.nan if K is None else float(-np.linalg.eigvals(plant.A + plant.B @ K).real.max()))
    return RobustTradeoff(values, np.array([d.margin for d in designs]), tuple(designs),
                          np.array([_start_margin(d, "place") for d in designs]), np.array(lqr),
                          np.array([_start_margin(d, "lqr") for d in designs]), designs[0].dt, method)
