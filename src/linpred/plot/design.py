"""The robustness-speed tradeoff: the best mismatch margin against the required decay.

It draws a :class:`~linpred.results.RobustTradeoff` and never designs: compute it
with :func:`~linpred.robust_tradeoff`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .._figures import check_type, finish, new_axes
from ..design.tradeoff import RobustTradeoff

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_tradeoff"]


def plot_tradeoff(tradeoff: RobustTradeoff, ax: Axes | None = None, *, title: str | None = None) -> Axes:
    """Draw the best delay-mismatch margin against the required decay, with placement and LQR as points.

    The robust gains' margins form the curve; pole placement at each
    decay is drawn at that decay, LQR on ``A + decay I`` at the faster decay
    it achieves. A margin of 1 is the most the definition allows (delays
    from 0 to twice the model's).

    Parameters
    ----------
    tradeoff : RobustTradeoff
        From :func:`~linpred.robust_tradeoff`.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    title : str, optional
        Default: a title naming what is drawn; ``""`` for none.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    TypeError
        If `tradeoff` is not a :class:`~linpred.results.RobustTradeoff`.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_tradeoff
    >>> sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    >>> curve = linpred.robust_tradeoff(sys, 0.1, [1.0, 2.0])
    >>> ax = plot_tradeoff(curve)
    >>> bool(np.allclose(ax.get_lines()[0].get_ydata(), curve.margins))
    True
    """
    check_type(tradeoff, RobustTradeoff, "tradeoff", "Pass the result of linpred.robust_tradeoff.")
    ax = new_axes(ax)
    ax.plot(tradeoff.decays, tradeoff.margins, marker="o", label="robust gain (robust_gain)")
    placed = np.isfinite(tradeoff.place_margins)
    ax.plot(tradeoff.decays[placed], tradeoff.place_margins[placed], linestyle="none", marker="s",
            label=r"pole placement at $-d\,(1, 1.5, 2, \dots)$")
    lqr = np.isfinite(tradeoff.lqr_margins)
    ax.plot(tradeoff.lqr_decays[lqr], tradeoff.lqr_margins[lqr], linestyle="none", marker="^",
            label=r"LQR on $A + d I$ (at the decay it achieves)")
    ax.axhline(1.0, color="gray", linestyle=":", linewidth=0.8)
    ax.set_ylim(0.0, 1.05)
    return finish(ax, r"required decay $d$: max Re eig$(A + BK) \leq -d$ [1/s]",
                  r"delay-mismatch margin $\varepsilon$ [-]",
                  f"Robustness against speed (dt = {tradeoff.dt:g} s)" if title is None else title)
