"""The loop under relative delay errors, and the first loss of stability on one side, searched only as far as needed.

The optimizer compares candidate gains by their margin, and only up to the
margin it already has: a side need not be searched beyond the other side's
edge. The search is that of :func:`~linpred.mismatch_margin` (the same grid,
the same stability test at each point, a crossing refined on the mode that
crosses and checked on the dense spectrum) cut at `end`, so that where both
search the same range they return the same edge; the design's final margin
is recomputed by :func:`~linpred.mismatch_margin` all the same.
"""

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..analysis.loop import LiftedLoop, LinearLaw, lifted_loop
from ..analysis.stability import loop_stability, outside_count, refine_mode, spectrum
from ..linear.system import DelaySystem

#: Grid spacing of the outward search, as in mismatch_margin.
STEP = 0.02
#: Accuracy of the edges during the optimization (the final margin is recomputed to mismatch_margin's own).
XTOL = 1e-7


class ErrorDirection:
    """Plants whose delays are ``(1 + delta * weights) D``: all channels (weights 1) or one (a unit vector).

    Parameters
    ----------
    model : DelaySystem
    channel : int or None
        The channel whose delay is wrong; None for all by the same factor.
    """

    def __init__(self, model: DelaySystem, channel: int | None) -> None:
        self.model, self.channel = model, channel
        self.weights = np.ones(model.m) if channel is None else np.eye(model.m)[channel]

    def plant(self, delta: float) -> DelaySystem:
        """The plant with the delay error `delta` (``-1 <= delta``)."""
        return self.model.with_delays(self.model.delays * np.maximum(1 + delta * self.weights, 0.0))

    def loop(self, controller: LinearLaw, delta: float) -> LiftedLoop:
        """The lifted loop of `controller` on :meth:`plant` (`delta`)."""
        return lifted_loop(self.plant(delta), controller)


def is_unstable(loop: LiftedLoop) -> bool:
    """``rho(M) >= 1``: by the argument principle, or by the dense spectrum where that cannot decide."""
    count = outside_count(loop)
    return count > 0 if count is not None else spectrum(loop, 1).spectral_radius >= 1


def first_crossing(direction: ErrorDirection, controller: LinearLaw, sign: float,
                   end: float) -> tuple[float, bool]:
    """Distance ``e`` in ``(0, end]`` to the first error of sign `sign` where the loop loses stability, or `end`.

    Returns
    -------
    distance : float
        The edge's distance from 0, or `end` if the loop is stable on the whole searched range.
    found : bool
        Whether an edge was found (False: stable up to `end`).
    """
    grid = np.append(np.arange(STEP, end, STEP), end) if end > STEP else np.array([end])
    inside = 0.0
    for distance in grid:
        if is_unstable(direction.loop(controller, sign * distance)):
            return _crossing(direction, controller, sign, inside, distance), True
        inside = distance
    return float(end), False


def _unstable_modes(direction: ErrorDirection, controller: LinearLaw, delta: float) -> NDArray[np.complex128]:
    """Every eigenvalue with ``|z| >= 1`` (one per conjugate pair) of the loop at `delta`, certified or dense."""
    found = loop_stability(direction.plant(delta), controller, count=8)
    if found.certified_radius >= 1:  # more modes outside than were kept: take them all
        loop = direction.loop(controller, delta)
        found = spectrum(loop, loop.order)
    modes = found.modes
    return modes[(np.abs(modes) >= 1) & (modes.imag >= 0)]


def _crossing(direction: ErrorDirection, controller: LinearLaw, sign: float, inside: float,
              outside: float) -> float:
    """The distance in ``(inside, outside)`` where the radius first reaches 1.

    Stable at `inside` and not at `outside`: every mode outside the circle at
    `outside` crossed in between, and the first crossing is the earliest of
    theirs, each found by Brent's method on the modulus of that mode
    (followed by Newton's method). Where a mode is lost, bisection on the
    certified stability test instead.
    """
    edges = []
    for start in _unstable_modes(direction, controller, sign * outside):
        tracked = [start]

        def modulus(distance: float, tracked: list[complex] = tracked) -> float:
            z = refine_mode(direction.loop(controller, sign * distance), tracked[0])
            if z is None:
                raise ArithmeticError("Newton lost the mode")
            tracked[0] = z
            return abs(z) - 1

        try:
            if modulus(outside) < 0 or modulus(inside) >= 0:
                raise ArithmeticError("the mode does not cross in this interval")
            edges.append(brentq(modulus, inside, outside, xtol=XTOL))
        except (ArithmeticError, ValueError):  # lost, or followed onto another mode (no sign change left)
            edges = []
            break
    if edges:
        return float(min(edges))
    while outside - inside > XTOL:
        middle = (inside + outside) / 2
        if is_unstable(direction.loop(controller, sign * middle)):
            outside = middle
        else:
            inside = middle
    return float(outside)
