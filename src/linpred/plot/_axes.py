"""New headless figures and the argument checks and finishing touches every plot shares."""

import numpy as np

__all__ = ["subplots"]


def subplots(rows=1, cols=None, *, width=None, height=None, sharex=True, sharey=False):
    """A new headless figure with a grid of axes.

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
        Not a pyplot figure: it needs no display and is never shown by
        accident; save it with ``fig.savefig(path)``.
    axes : numpy.ndarray of matplotlib.axes.Axes
        Shape ``(rows,)`` without `cols`, else ``(rows, cols)``.

    Examples
    --------
    >>> from linpred.plot import subplots
    >>> fig, axes = subplots(2)
    >>> axes.shape
    (2,)
    >>> fig, axes = subplots(2, 3, sharey="row")
    >>> axes.shape
    (2, 3)
    """
    from matplotlib.figure import Figure

    columns = 1 if cols is None else cols
    width = width or (6.4 if columns == 1 else 4.2 * columns)
    fig = Figure(figsize=(width, height or max(3.6, 2.2 * rows)), layout="constrained")
    axes = fig.subplots(rows, columns, sharex=sharex, sharey=sharey, squeeze=False)
    return fig, axes[:, 0] if cols is None else axes


def new_axes(ax):
    """`ax`, or the axes of a new one-axes figure when it is None."""
    return subplots(1)[1][0] if ax is None else ax


def finish(ax, xlabel, ylabel, title=None, *, legend=True):
    """Label the axes, add a title, a light grid and a legend; return `ax`."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(loc="best", fontsize="small")
    return ax


def labels_for(labels, names):
    """`labels` as a list, one per plotted signal, or the signals' own `names` when it is None."""
    labels = list(names) if labels is None else list(labels)
    if len(labels) != len(names):
        raise ValueError(f"`labels` must hold one name per plotted signal, {len(names)} in all; found {len(labels)}.")
    return labels


def indices(selected, count, name):
    """`selected` (an int, a sequence of ints or None for all) checked against `count` signals."""
    selected = list(range(count)) if selected is None else [int(c) for c in np.atleast_1d(selected)]
    bad = [c for c in selected if not 0 <= c < count]
    if bad:
        raise ValueError(f"`{name}` must index the {count} signals of the result (0 to {count - 1}); found {bad}.")
    return selected


def check_type(value, kinds, name, fix):
    """Raise TypeError unless `value` is an instance of `kinds`."""
    if not isinstance(value, kinds):
        names = " or ".join(k.__name__ for k in (kinds if isinstance(kinds, tuple) else (kinds,)))
        raise TypeError(f"`{name}` must be a {names}; found {type(value).__name__}. {fix}")
