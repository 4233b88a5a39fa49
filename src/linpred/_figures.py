"""Figures through pyplot, the checks every plot shares, and the drawing of a time response.

This module sits low in the package (it imports only NumPy, and matplotlib
on first use), so that :meth:`linpred.results.SimulationResult.plot` and
:mod:`linpred.plot` draw a run with the same code. New figures are created
through :mod:`matplotlib.pyplot`: they display inline in Jupyter when a
cell ends with a plot, appear on ``plt.show()`` in a script, and stay open
until ``plt.close(fig)``.

A run is read by its attributes only (``t``, ``x``, ``u``, ``status``,
``traces``, ``state_labels``, ``input_labels``), so nothing here imports the
result type.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["subplots"]

TIME = "time t [s]"
#: Colour of the marks where a run stops (divergence, loss of resolution).
STOP = "tab:red"


def subplots(rows: int = 1, cols: int | None = None, *, width: float | None = None, height: float | None = None,
             sharex: bool = True, sharey: bool | Literal["row", "col", "all", "none"] = False,
             ) -> tuple[Figure, np.ndarray]:
    """A new pyplot figure with a grid of axes.

    Parameters
    ----------
    rows : int, optional
        Rows of axes.
    cols : int, optional
        Columns of axes. Without it the axes are stacked in one column and
        returned as a 1-D array.
    width : float, optional
        Figure width in inches (default 6.4 for one column, 4.2 per column
        otherwise).
    height : float, optional
        Figure height in inches (default: 2.2 per row, at least 3.6).
    sharex : bool, optional
        Whether the axes share the horizontal axis.
    sharey : bool or {"row", "col"}, optional
        Whether (or along which direction) the axes share the vertical axis;
        ``"row"`` puts the panels of one row on one scale.

    Returns
    -------
    fig : matplotlib.figure.Figure
        A pyplot figure: shown inline in Jupyter at the end of the cell, or
        by ``plt.show()``; save it with ``fig.savefig(path)`` and release it
        with ``plt.close(fig)``.
    axes : numpy.ndarray of matplotlib.axes.Axes
        Shape ``(rows,)`` without `cols`, else ``(rows, cols)``.

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from linpred.plot import subplots
    >>> fig, axes = subplots(2)
    >>> axes.shape, fig in map(plt.figure, plt.get_fignums())
    ((2,), True)
    >>> fig, axes = subplots(2, 3, sharey="row")
    >>> axes.shape
    (2, 3)
    >>> plt.close("all")
    """
    import matplotlib.pyplot as plt

    columns = 1 if cols is None else cols
    width = width or (6.4 if columns == 1 else 4.2 * columns)
    fig, axes = plt.subplots(rows, columns, figsize=(width, height or max(3.6, 2.2 * rows)), layout="constrained",
                             sharex=sharex, sharey=sharey, squeeze=False)
    return fig, axes[:, 0] if cols is None else axes


def new_axes(ax: Axes | None) -> Axes:
    """`ax`, or the axes of a new one-axes pyplot figure when it is None."""
    return subplots(1)[1][0] if ax is None else ax


def add_legend(ax: Axes, handles: list[Artist] | None = None) -> None:
    """The legend every linpred plot uses (of `handles`, or of every labelled artist)."""
    if handles is None:
        ax.legend(loc="best", fontsize="small")
    else:
        ax.legend(handles=handles, loc="best", fontsize="small")


def finish(ax: Axes, xlabel: str, ylabel: str, title: str | None = None, *, legend: bool = True) -> Axes:
    """Label the axes, add a title, a light grid and a legend; return `ax`."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if legend:
        add_legend(ax)
    return ax


def labels_for(labels: Any, names: Sequence[str]) -> list[str]:
    """`labels` as a list, one per plotted signal, or the signals' own `names` when it is None."""
    labels = list(names) if labels is None else list(labels)
    if len(labels) != len(names):
        raise ValueError(f"`labels` must hold one name per plotted signal, {len(names)} in all; found {len(labels)}.")
    return labels


def indices(selected: Any, count: int, name: str) -> list[int]:
    """`selected` (an int, a sequence of ints or None for all) checked against `count` signals."""
    selected = list(range(count)) if selected is None else [int(c) for c in np.atleast_1d(selected)]
    bad = [c for c in selected if not 0 <= c < count]
    if bad:
        raise ValueError(f"`{name}` must index the {count} signals of the result (0 to {count - 1}); found {bad}.")
    return selected


def check_type(value: Any, kinds: type | tuple[type, ...], name: str, fix: str) -> None:
    """Raise TypeError unless `value` is an instance of `kinds`."""
    if not isinstance(value, kinds):
        names = " or ".join(k.__name__ for k in (kinds if isinstance(kinds, tuple) else (kinds,)))
        raise TypeError(f"`{name}` must be a {names}; found {type(value).__name__}. {fix}")


def mark_stops(ax: Axes, times: Any, values: Any, note: str, *, line: bool = True) -> Artist:
    """Red crosses where curves stop (at `times`, `values`), a dotted line at the first time, `note` in the legend.

    The note is a legend entry, so it is never hidden behind the legend;
    the dotted line stays in view when the crosses are clipped away by the
    vertical limits. Returns the artist that carries the note.
    """
    times, values = np.ravel(times), np.ravel(values)
    crosses, = ax.plot(times, values, linestyle="none", marker="x", markersize=8, color=STOP, zorder=4,
                       label="_stops" if line else note)
    if not line:
        return crosses
    return ax.axvline(times.min(), color=STOP, linestyle=":", linewidth=1.2, label=note)


def _last_finite(values: np.ndarray) -> np.ndarray:
    """Index of the last sample where each curve (last axis) is finite."""
    finite = np.isfinite(values)
    return values.shape[-1] - 1 - np.argmax(finite[..., ::-1], axis=-1)


def mark_divergence(ax: Axes, result: Any, values: np.ndarray) -> list[Artist]:
    """Mark where the drawn `values` of a run that did not succeed stop; the artists that carry the note.

    One run ends at its last finite sample: every curve is marked there. In
    a batch, the traces that diverged are NaN from that sample on: each is
    marked at its own last finite sample.
    """
    t = result.t
    if result.status == "success" or not t.size:
        return []
    if result.traces is None:
        note = f"{result.status} after t = {t[-1]:g} s"
        return [mark_stops(ax, np.full(values.shape[0], t[-1]), values[:, -1], note)]
    diverged = ~np.all(np.isfinite(result.x), axis=(0, 2))
    if not diverged.any():
        return []
    last = _last_finite(values[:, diverged])  # (signals, diverged traces)
    picked = np.take_along_axis(values[:, diverged], last[..., None], axis=-1)[..., 0]
    first = float(t[_last_finite(result.x[:, diverged]).min()])
    note = f"{int(diverged.sum())} of {result.traces} traces diverged (the first after t = {first:g} s)"
    return [mark_stops(ax, t[last], picked, note, line=False)]


def finish_run(ax: Axes, result: Any, values: np.ndarray, ylabel: str, title: str | None, yscale: str | None,
               ylim: Any, *, legend: bool = True) -> list[Artist]:
    """Scale, limits, labels, and the marks of a run that stopped early; the artists that carry its note."""
    if yscale:
        ax.set_yscale(yscale)
    if ylim is not None:
        ax.set_ylim(ylim)
    notes = mark_divergence(ax, result, values)
    finish(ax, TIME, ylabel, title, legend=legend)
    return notes


def _draw(method: Callable[..., Any], t: np.ndarray, values: np.ndarray, label: str, **style: Any) -> Any:
    """One signal: a line, or for a batch (traces, time) one thin line per trace in one colour, labelled once."""
    if values.ndim == 1:
        return method(t, values, label=label, **style)
    lines = method(t, values.T, linewidth=0.8, alpha=0.6, **style)
    for line in lines[1:]:
        line.set_color(lines[0].get_color())
    lines[0].set_label(label)
    return lines


def _signals(result: Any, ax: Axes | None, values: np.ndarray, names: Sequence[str], selected: Any, what: str,
             labels: Any, ylabel: str, title: str | None, yscale: str | None, ylim: Any, *, held: bool) -> Axes:
    """Draw the `selected` rows of `values` (lines, or steps held over each sample when `held`)."""
    ax = new_axes(ax)
    selected = indices(selected, values.shape[0], what)
    for i, label in zip(selected, labels_for(labels, [names[i] for i in selected])):
        if held:
            _draw(ax.step, result.t, values[i], label, where="post")
        else:
            _draw(ax.plot, result.t, values[i], label)
    finish_run(ax, result, values[selected], ylabel, title, yscale, ylim)
    return ax


def draw_states(result: Any, ax: Axes | None = None, *, states: Any = None, labels: Any = None,
                ylabel: str = "state", title: str | None = None, yscale: str | None = None, ylim: Any = None) -> Axes:
    """The states of a run against time (see :func:`linpred.plot.plot_states`, which checks the type)."""
    return _signals(result, ax, result.x, result.state_labels, states, "states", labels, ylabel, title, yscale, ylim,
                    held=False)


def draw_inputs(result: Any, ax: Axes | None = None, *, channels: Any = None, labels: Any = None,
                ylabel: str = "input", title: str | None = None, yscale: str | None = None, ylim: Any = None) -> Axes:
    """The held inputs of a run as steps (see :func:`linpred.plot.plot_inputs`, which checks the type)."""
    return _signals(result, ax, result.u, result.input_labels, channels, "channels", labels, ylabel, title, yscale,
                    ylim, held=True)


def draw_reference(result: Any, ax: Axes) -> None:
    """The reference of a run, dashed, on the states' panel (one trace: a batch's references are not drawn)."""
    if result.r.ndim != 2:
        return
    names = getattr(result.controller, "output_names", None) or [f"r[{i}]" for i in range(result.r.shape[0])]
    for i, name in enumerate(names):
        ax.plot(result.t, result.r[i], linestyle="--", color="0.3", linewidth=1.0, label=f"reference {name}")
    ax.legend(loc="best", fontsize="small")


def draw_run(result: Any, axes: Any = None, *, title: str | None = None) -> np.ndarray:
    """States above, inputs below, on a new two-panel figure or on the two `axes` given; the two Axes."""
    if axes is None:
        axes = subplots(2)[1]
    else:
        axes = np.asarray(axes, dtype=object).ravel()
        if axes.size != 2 or not all(hasattr(ax, "plot") for ax in axes):
            raise ValueError(f"`axes` must be two matplotlib Axes (states, inputs); found {axes.size} objects of type "
                             f"{sorted({type(ax).__name__ for ax in axes})}. Leave it None for a new figure.")
    draw_states(result, axes[0], title=result.label if title is None else title)
    if result.r is not None:
        draw_reference(result, axes[0])
    draw_inputs(result, axes[1])
    if axes[0].get_shared_x_axes().joined(axes[0], axes[1]):
        axes[0].set_xlabel("")  # the panels share the time axis, labelled once at the bottom
    return axes
