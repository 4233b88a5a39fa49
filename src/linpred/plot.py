"""Plots of simulation results (matplotlib, imported on first use).

Every function draws on a given :class:`matplotlib.axes.Axes` or on a new
one, and returns the Axes. New figures are plain
:class:`matplotlib.figure.Figure` objects, not pyplot figures: they need no
display, are never shown by accident, and are saved with
``ax.figure.savefig(path)``.
"""

import numpy as np

__all__ = ["subplots", "plot_states", "plot_inputs"]


def subplots(rows=1, *, width=6.4, height=None, sharex=True):
    """A new headless figure with `rows` axes stacked vertically.

    Parameters
    ----------
    rows : int, optional
    width : float, optional
        Figure width in inches.
    height : float, optional
        Figure height in inches (default: 2.2 per row, at least 3.6).
    sharex : bool, optional
        Whether the axes share the time axis.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : numpy.ndarray of matplotlib.axes.Axes, shape (rows,)

    Examples
    --------
    >>> from linpred.plot import subplots
    >>> fig, axes = subplots(2)
    >>> axes.shape
    (2,)
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height or max(3.6, 2.2 * rows)), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def _axes(ax):
    return subplots(1)[1][0] if ax is None else ax


def _finish(ax, result, ylabel, title, yscale, ylim):
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    if yscale:
        ax.set_yscale(yscale)
    if ylim is not None:
        ax.set_ylim(ylim)
    if title:
        ax.set_title(title)
    if result.status != "success":
        ax.annotate(f"{result.status} after t = {result.t[-1]:g} s" if result.t.size else result.status,
                    xy=(0.02, 0.04), xycoords="axes fraction", fontsize="small", color="tab:red")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


def _labels(labels, count, default):
    labels = [default.format(i + 1) for i in range(count)] if labels is None else list(labels)
    if len(labels) != count:
        raise ValueError(f"`labels` must hold one name per plotted signal, {count} in all; found {len(labels)}.")
    return labels


def _channels(channels, count, name):
    channels = list(range(count)) if channels is None else [int(c) for c in np.atleast_1d(channels)]
    bad = [c for c in channels if not 0 <= c < count]
    if bad:
        raise ValueError(f"`{name}` must index the {count} signals of the result (0 to {count - 1}); found {bad}.")
    return channels


def plot_states(result, ax=None, *, states=None, labels=None, ylabel="state", title=None, yscale=None, ylim=None):
    """Plot the sampled states of a run against time.

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    states : sequence of int, optional
        Which states (default: all).
    labels : sequence of str, optional
        Legend entries, one per plotted state, with units if known
        (default ``X_1, X_2, ...``).
    ylabel : str, optional
        Vertical axis label.
    title : str, optional
    yscale : str, optional
        A matplotlib scale, e.g. ``"symlog"`` for a loop that blows up.
    ylim : (float, float), optional
        Vertical limits; curves that leave them are clipped (a loop that
        blows up stays readable).

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import linpred
    >>> from linpred.plot import plot_states
    >>> sys = linpred.DelaySystem([[-1.0]], [[1.0]], [0.5])
    >>> run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], T=1.0, dt=0.1)
    >>> ax = plot_states(run, labels=["x [m]"], title="free decay")
    >>> ax.get_xlabel(), [line.get_label() for line in ax.get_lines()]
    ('time t [s]', ['x [m]'])
    """
    ax = _axes(ax)
    states = _channels(states, result.x.shape[0], "states")
    for i, label in zip(states, _labels(labels, len(states), "$X_{}$")):
        ax.plot(result.t, result.x[i], label=label)
    return _finish(ax, result, ylabel, title, yscale, ylim)


def plot_inputs(result, ax=None, *, channels=None, labels=None, ylabel="input", title=None, yscale=None, ylim=None):
    """Plot the held inputs of a run: ``u[:, k]`` is drawn as a step on ``[t_k, t_{k+1})``.

    The curves are the inputs as computed, ``U_i(t)``; channel ``i`` acts on
    the plant ``D_i`` later.

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    channels : sequence of int, optional
        Which input channels (default: all).
    labels : sequence of str, optional
        Legend entries, one per plotted channel (default ``U_1, U_2, ...``).
    ylabel : str, optional
        Vertical axis label.
    title : str, optional
    yscale : str, optional
        A matplotlib scale.
    ylim : (float, float), optional
        Vertical limits.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import linpred
    >>> from linpred.plot import plot_inputs
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-1.0]], dt=0.1), [1.0], T=1.0, dt=0.1)
    >>> ax = plot_inputs(run, labels=["U [N]"])
    >>> ax.get_legend().get_texts()[0].get_text()
    'U [N]'
    """
    ax = _axes(ax)
    channels = _channels(channels, result.u.shape[0], "channels")
    for i, label in zip(channels, _labels(labels, len(channels), "$U_{}$")):
        ax.step(result.t, result.u[i], where="post", label=label)
    return _finish(ax, result, ylabel, title, yscale, ylim)
