"""Robustness plots: stability maps over model errors, the delay-mismatch margin, the controller's internal poles.

They draw results and never analyse: compute with
:func:`~linpred.stability_map`, :func:`~linpred.mismatch_margin`,
:func:`~linpred.loop_stability` and :meth:`~linpred.PredictorFeedback.to_statespace`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._figures import check_type, finish, new_axes
from .._validation import real_array
from ..analysis.sampled.robustness import MismatchMargin
from ..analysis.sampled.stability_map import StabilityMap

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_stability_map", "plot_mismatch_margin", "plot_controller_poles"]

#: Matplotlib gids of the margin edges and of the stable interval.
_EDGE = "linpred-margin"
_STABLE = "linpred-stable-interval"


def _parameter(margin: MismatchMargin) -> str:
    """The stability-map axis name of the delay error a margin is about."""
    errors = getattr(margin, "delays", "input")
    if errors == "both":
        return "every input and sensor delay"  # no axis of a map: refused by the caller
    name = "output_delay" if errors == "output" else "delay"
    return name if margin.channel is None else f"{name}[{margin.channel}]"


def _error_label(parameter: str) -> str:
    """Axis label for a stability-map parameter."""
    if parameter == "A":
        return "model error of A, a (plant (1 + a) A) [-]"
    if parameter == "delay":
        return r"relative error of every delay, $\delta$ (plant $D_i + \delta \bar D_i$) [-]"
    if parameter == "amplitude":
        return r"scale of every delay's variation, $\alpha$ [-]"
    if parameter.startswith("amplitude"):
        channel = int(parameter[10:-1])
        return f"scale of the variation of $D_{channel + 1}(t)$ (channel {channel}) [-]"
    if parameter == "output_delay":
        return r"relative error of every sensor delay (plant $(1 + \delta) D_{y,j}$) [-]"
    if parameter.startswith("output_delay"):
        output = int(parameter[13:-1])
        return f"relative error of the sensor delay of output {output} [-]"
    channel = int(parameter[6:-1])
    return f"relative error of $D_{channel + 1}$ (channel {channel}) [-]"


def _edges(margin: MismatchMargin) -> list[tuple[float, str]]:
    """The edges where stability is lost (those the search found), with their side."""
    return [(edge, side) for edge, mode, side in ((margin.lower, margin.lower_mode, "shorter"),
                                                 (margin.upper, margin.upper_mode, "longer")) if mode is not None]


def _margins(margin: object) -> list[MismatchMargin]:
    """`margin` as a list of MismatchMargin (one result or a sequence of them)."""
    margins: list[Any] = ([margin] if isinstance(margin, MismatchMargin) else
                          list(margin) if isinstance(margin, (list, tuple)) else [margin])
    for item in margins:
        check_type(item, MismatchMargin, "margin",
                   "Pass linpred.mismatch_margin(plant, controller, ...) or a list of them.")
    return margins


def plot_stability_map(map_result: StabilityMap, ax: Axes | None = None, *,
                       margin: MismatchMargin | Sequence[MismatchMargin] | None = None, colorbar: bool = True,
                       title: str | None = None) -> Axes:
    """Draw the loop's spectral radius over a grid of two model errors, the boundary ``rho = 1`` and the nominal point.

    Cells are colored by the spectral radius of the sampled loop (blue
    below 1: stable, red above: unstable, white at 1), the contour
    ``rho = 1`` is drawn where the grid crosses it, and the nominal model
    (no error) is marked by a star at ``(0, 0)``. Mismatch-margin edges, if
    given, are dashed lines on the axis of the delay error they concern.

    Parameters
    ----------
    map_result : StabilityMap
        From :func:`~linpred.stability_map`.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    margin : MismatchMargin or list of MismatchMargin, optional
        Margins from :func:`~linpred.mismatch_margin` at the map's ``dt``; a
        margin of every delay (``channel=None``) needs an axis ``"delay"``,
        one of channel ``i`` an axis ``"delay[i]"``.
    colorbar : bool, optional
        Whether to add a colorbar of the spectral radius.
    title : str, optional
        Default: a title naming what is drawn; ``""`` for none.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If a margin concerns a delay error that is not an axis of the map,
        or was computed at another sample period.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_stability_map
    >>> sys = linpred.DelaySystem([[0.5, 0.0], [0.0, -0.5]], np.eye(2), [0.2, 0.4])
    >>> ctrl = linpred.PredictorFeedback(sys, -np.eye(2), 0.1)
    >>> grid = linpred.stability_map(sys, ctrl, ("delay[0]", [-0.5, 0.0, 0.5]), ("A", [0.0, 0.1]))
    >>> ax = plot_stability_map(grid)
    >>> shown = ax.collections[0].get_array()  # the radii, one cell each (flat before matplotlib 3.8)
    >>> bool(np.array_equal(np.ravel(shown), np.ravel(grid.radius)))
    True
    """
    check_type(map_result, StabilityMap, "map_result", "Pass the result of linpred.stability_map.")
    margins = [] if margin is None else _margins(margin)
    parameters = (map_result.first[0], map_result.second[0])
    for item in margins:
        if _parameter(item) not in parameters:
            raise ValueError(f"`margin` concerns the error of {_parameter(item)!r} but the map's axes are "
                             f"{parameters[0]!r} and {parameters[1]!r}; pass margins of those errors "
                             "(mismatch_margin(..., channel=i) for 'delay[i]').")
        if not np.isclose(item.dt, map_result.dt, rtol=1e-12, atol=0):
            raise ValueError(f"`margin` was computed at dt={item.dt:g} but the map at dt={map_result.dt:g}: "
                             "they describe different sampled loops; compute both at one sample period.")
    from matplotlib.colors import TwoSlopeNorm

    x, y, radius = map_result.first[1], map_result.second[1], map_result.radius
    ax = new_axes(ax)
    spread = max(np.abs(radius - 1).max(), 1e-3)
    mesh = ax.pcolormesh(x, y, radius, shading="nearest", cmap="RdBu_r",
                         norm=TwoSlopeNorm(1.0, 1 - spread, 1 + spread))
    if colorbar:
        ax.figure.colorbar(mesh, ax=ax, label=r"spectral radius $\rho$ of the sampled loop")
    if min(x.size, y.size) > 1 and radius.min() < 1 < radius.max():
        ax.contour(x, y, radius, levels=[1.0], colors="black", linewidths=1.2)
        ax.plot([], [], color="black", label=r"stability boundary $\rho = 1$")
    ax.plot([0.0], [0.0], marker="*", markersize=12, color="gold", markeredgecolor="black", linestyle="none",
            label="nominal model (no error)")
    for item in margins:
        draw = ax.axvline if _parameter(item) == parameters[0] else ax.axhline
        label = f"mismatch margin of {_parameter(item)}: ({item.lower:.3g}, {item.upper:.3g})"
        for edge, _ in _edges(item):
            draw(edge, color="black", linestyle="--", gid=_EDGE, label=label)
            label = "_" + label
    return finish(ax, _error_label(parameters[0]), _error_label(parameters[1]),
                  f"Stability of the predictor loop under model errors (dt = {map_result.dt:g} s)"
                  if title is None else title)


def plot_mismatch_margin(margin: MismatchMargin, errors: ArrayLike | None = None, radius: Sequence[Any] | None = None,
                         ax: Axes | None = None, *, label: str | None = None, title: str | None = None) -> Axes:
    """Draw the delay-mismatch margin: the stable interval of delay errors, its edges, and optionally ``rho(delta)``.

    The interval ``(lower, upper)`` where the loop is stable is shaded and
    the edges where it loses stability (those the search found) are dashed.
    A precomputed curve of the spectral radius of the loop against the
    delay error (e.g. :func:`~linpred.loop_stability` over a
    :func:`~linpred.sweep`) is drawn with the line ``rho = 1``.

    Parameters
    ----------
    margin : MismatchMargin
        From :func:`~linpred.mismatch_margin`.
    errors : array_like, shape (k,), optional
        Relative delay errors ``delta`` of the curve.
    radius : array_like, shape (k,), optional
        Spectral radius at each error: numbers, or results that convert with
        ``float()`` such as :class:`~linpred.results.LoopStability`. Required with
        `errors`.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    label : str, optional
        Legend name of the curve (default ``"spectral radius"``).
    title : str, optional
        Default: a title naming what is drawn; ``""`` for none.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If only one of `errors` and `radius` is given, or their lengths differ.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_mismatch_margin
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], 0.05)
    >>> margin = linpred.mismatch_margin(sys, ctrl, limit=3.0)
    >>> errors = np.linspace(0.0, 2.0, 5)
    >>> rho = [linpred.loop_stability(sys.with_delays(sys.delays * (1 + e)), ctrl) for e in errors]
    >>> ax = plot_mismatch_margin(margin, errors, rho)
    >>> curve = ax.get_lines()[0]
    >>> bool(np.allclose(curve.get_ydata(), [float(r) for r in rho]))
    True
    """
    check_type(margin, MismatchMargin, "margin", "Pass the result of linpred.mismatch_margin.")
    if (errors is None) != (radius is None):
        raise ValueError("`errors` and `radius` go together: give both (the curve) or neither (the margin alone).")
    ax = new_axes(ax)
    if errors is not None and radius is not None:
        deltas = real_array(errors, "errors", (None,), fix="Give a 1-D sequence of relative delay errors.")
        try:
            values = [float(value) for value in radius]
        except (TypeError, ValueError):
            raise TypeError("`radius` must hold numbers or results that convert with float() (LoopStability); "
                            f"found {type(radius).__name__}.") from None
        rho = real_array(values, "radius", (deltas.size,), fix="Give one spectral radius per delay error.")
        ax.plot(deltas, rho, marker=".", label=label or "spectral radius")
        ax.axhline(1.0, color="black", linewidth=0.8, label=r"stability boundary $\rho = 1$")
    ax.axvspan(margin.lower, margin.upper, color="tab:green", alpha=0.08, gid=_STABLE,
               label=f"stable for errors in ({margin.lower:.3g}, {margin.upper:.3g})")
    for edge, side in _edges(margin):
        ax.axvline(edge, color="tab:red", linestyle="--", gid=_EDGE, label=f"edge, {side} delays: {edge:+.4g}")
    ax.axvline(0.0, color="gray", linestyle=":", label="nominal delays")
    which = "every delay" if margin.channel is None else f"the delay of channel {margin.channel}"
    return finish(ax, rf"relative error of {which}, $\delta$ [-]",
                  r"spectral radius $\rho$ [-]" if errors is not None else "",
                  f"Delay-mismatch margin {margin.margin:.3g} (dt = {margin.dt:g} s)" if title is None else title)


def plot_controller_poles(realization: Any, ax: Axes | None = None, *, title: str | None = None) -> Axes:
    """Draw the poles of a sampled controller's realization with the unit circle.

    The poles are the eigenvalues of the realization's state matrix (the
    controller's internal dynamics; for a predictor, its input-history
    recursion). They cancel in the exact loop, but grow in an implementation
    whose stored history drifts from the applied input when they lie
    outside the circle (see :func:`~linpred.exact.controller_statespace`).

    Parameters
    ----------
    realization : control.StateSpace or PredictorFeedback
        A discrete-time realization, e.g. ``ctrl.to_statespace()`` or
        :func:`~linpred.exact.controller_statespace`; or a controller with a
        ``to_statespace()`` method, whose realization is drawn.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    title : str, optional
        Default: a title naming what is drawn; ``""`` for none.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If the realization is continuous-time.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_controller_poles
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> inner = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1).to_statespace()
    >>> ax = plot_controller_poles(inner)
    >>> crosses = ax.collections[0].get_offsets()
    >>> drawn = np.sort_complex(crosses[:, 0] + 1j * crosses[:, 1])
    >>> bool(np.allclose(drawn, np.sort_complex(np.linalg.eigvals(inner.A))))
    True
    """
    import control

    if hasattr(realization, "to_statespace") and not isinstance(realization, control.StateSpace):
        realization = realization.to_statespace()
    check_type(realization, control.StateSpace, "realization",
               "Pass a PredictorFeedback or its to_statespace(); a NominalFeedback has no internal dynamics to draw.")
    if not realization.isdtime(strict=True):
        raise ValueError(f"`realization` must be discrete-time (a sampled controller); found dt={realization.dt!r}.")
    poles = np.linalg.eigvals(realization.A) if realization.nstates else np.zeros(0, complex)
    outside = int(np.sum(np.abs(poles) > 1))
    ax = new_axes(ax)
    ax.scatter(poles.real, poles.imag, marker="x", color="tab:purple", zorder=3,
               label=f"{poles.size} controller poles, {outside} outside the unit circle")
    angle = np.linspace(0.0, 2 * np.pi, 361)
    ax.plot(np.cos(angle), np.sin(angle), color="black", linewidth=0.8, label="unit circle")
    ax.set_aspect("equal", adjustable="datalim")
    name = "" if realization.dt is True else f" (dt = {realization.dt:g} s)"  # True: unspecified period
    return finish(ax, "Re z", "Im z", f"Internal poles of the controller{name}" if title is None else title)
