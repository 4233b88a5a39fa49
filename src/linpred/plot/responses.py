"""Time responses: states, inputs, predictions, and two loops side by side."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._figures import (add_legend, check_type, draw_inputs, draw_states, finish_run, indices, labels_for,
                        new_axes, subplots)
from .._validation import check_delays, shown
from ..analysis.compare import Comparison
from ..analysis.scorecard import Scorecard
from ..loop.result import SimulationResult

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes

__all__ = ["plot_states", "plot_inputs", "plot_input_panels", "plot_predictions", "plot_comparison"]


def _check_result(result: Any, name: str = "result") -> None:
    check_type(result, SimulationResult, name, "Pass the result of linpred.simulate.")


def plot_states(result: SimulationResult, ax: Axes | None = None, *, states: ArrayLike | None = None,
                labels: Sequence[str] | None = None, ylabel: str = "state", title: str | None = None,
                yscale: str | None = None, ylim: tuple[float, float] | None = None) -> Axes:
    """Plot the sampled states of a run against time.

    A run that stopped early (``status != "success"``) is marked where it
    stopped: red crosses at the ends of its curves, a dotted line at that
    time, and the note (``"diverged after t = ... s"``) as a legend entry,
    so that it stays in view whatever the limits and the legend's place. In
    a batch, each trace that diverged is marked at its last finite sample.

    Parameters
    ----------
    result : SimulationResult
        A run, or a batch (every trace drawn, one colour per state).
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    states : sequence of int, optional
        Which states (default: all).
    labels : sequence of str, optional
        Legend entries, one per plotted state, with units if known
        (default: the plant's state names).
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
    _check_result(result)
    return draw_states(result, ax, states=states, labels=labels, ylabel=ylabel, title=title, yscale=yscale, ylim=ylim)


def plot_inputs(result: SimulationResult, ax: Axes | None = None, *, channels: ArrayLike | None = None,
                labels: Sequence[str] | None = None, ylabel: str = "input", title: str | None = None,
                yscale: str | None = None, ylim: tuple[float, float] | None = None) -> Axes:
    """Plot the held inputs of a run: ``u[:, k]`` is drawn as a step on ``[t_k, t_{k+1})``.

    The curves are the inputs as computed, ``U_i(t)``; channel ``i`` acts on
    the plant ``D_i`` later.

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    channels : sequence of int, optional
        Which input channels (default: all).
    labels : sequence of str, optional
        Legend entries, one per plotted channel (default: the plant's input names).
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
    _check_result(result)
    return draw_inputs(result, ax, channels=channels, labels=labels, ylabel=ylabel, title=title, yscale=yscale,
                       ylim=ylim)


def plot_input_panels(result: SimulationResult, *, channels: ArrayLike | None = None,
                      labels: Sequence[str] | None = None, title: str | None = None) -> np.ndarray:
    """Plot each input channel of a run on its own axes, stacked, sharing the time axis.

    Parameters
    ----------
    result : SimulationResult
    channels : sequence of int, optional
        Which input channels (default: all), one panel each.
    labels : sequence of str, optional
        One name per plotted channel, with units: the panel's vertical
        label and legend entry (default: the plant's input names).
    title : str, optional
        Title of the top panel.

    Returns
    -------
    numpy.ndarray of matplotlib.axes.Axes
        One panel per channel, top to bottom, on a new pyplot figure
        (``axes[0].figure``).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_input_panels
    >>> sys = linpred.DelaySystem([[0, 1], [0, 0]], np.eye(2), [0.2, 0.4])
    >>> K = linpred.place_gain(sys, [-1, -2])
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.1), [1, 0], T=2.0, dt=0.1)
    >>> axes = plot_input_panels(run, labels=["$U_1$ [N]", "$U_2$ [N]"])
    >>> [ax.get_ylabel() for ax in axes]
    ['$U_1$ [N]', '$U_2$ [N]']
    """
    _check_result(result)
    channels = indices(channels, result.u.shape[0], "channels")
    labels = labels_for(labels, [result.input_labels[i] for i in channels])
    axes = subplots(len(channels))[1]
    for k, (ax, i, label) in enumerate(zip(axes, channels, labels)):
        draw_inputs(result, ax, channels=[i], labels=[label], ylabel=label, title=title if k == 0 else None)
        if k < len(channels) - 1:
            ax.set_xlabel("")  # the panels share the time axis, labelled once at the bottom
    return axes


def plot_predictions(result: SimulationResult, ax: Axes | None = None, *, channel: int = 0,
                     delays: ArrayLike | None = None, states: ArrayLike | None = None,
                     labels: Sequence[str] | None = None, title: str | None = None, markers: int = 40) -> Axes:
    """Plot the predictions ``P_i(t_k)`` at the times ``t_k + D_i`` they predict, over the realized state.

    A predictor computes ``P_i(t_k)``, its estimate of ``X(t_k + D_i)``.
    Drawn at ``t_k + D_i`` (open markers, in the color of their state), it
    lies on the state curve that the run later realized (lines) when the
    prediction is exact: for the
    discrete linear predictor at every sample, for the continuous and
    nonlinear ones up to the sampling error of the later channels.
    Predictions of times beyond the end of the run are left out.

    Parameters
    ----------
    result : SimulationResult
        A run with a predictor (``result.predictions`` is not None).
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    channel : int, optional
        The channel ``i`` whose prediction is drawn (user's order, from 0).
    delays : sequence of float, optional
        The delays the controller predicted over (default
        ``result.delays``, those of the simulated plant); pass the
        controller model's delays when they differ.
    states : sequence of int, optional
        Which states (default: all).
    labels : sequence of str, optional
        Names of the plotted states, with units (default: the plant's state names).
    title : str, optional
        Default: names the channel and its delay; ``""`` for none.
    markers : int, optional
        About how many prediction markers to draw per state (every sample
        is kept in the line's data).

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If `result` holds no predictions, or `channel`, `delays` or
        `states` do not fit it.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_predictions
    >>> sys = linpred.DelaySystem([[0, 1], [0, 0]], np.eye(2), [0.2, 0.5])
    >>> K = linpred.place_gain(sys, [-1, -2])
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.1), [1, 0], T=3.0, dt=0.1)
    >>> ax = plot_predictions(run, channel=1, states=[0])
    >>> state, predicted = ax.get_lines()
    >>> bool(np.allclose(predicted.get_xdata(), run.t[:-5] + 0.5))
    True
    >>> bool(np.allclose(predicted.get_ydata(), run.x[0, 5:]))   # P_2(t_k) = x(t_k + 0.5)
    True
    """
    _check_result(result)
    if result.traces is not None:
        raise ValueError(f"`result` is a batch of {result.traces} traces; plot_predictions draws one trajectory. "
                         "Pass result.trace(b) for trace b.")
    if result.predictions is None:
        raise ValueError("`result` holds no predictions: it was simulated with a controller that does not predict "
                         "(NominalFeedback). Simulate with a PredictorFeedback to plot its predictions.")
    m = result.predictions.shape[0]
    n = min(result.predictions.shape[1], result.x.shape[0])  # a tracking controller also predicts its integrators
    if isinstance(channel, bool) or not isinstance(channel, (int, np.integer)):
        raise TypeError(f"`channel` must be one channel index, an int from 0 to {m - 1}; found {shown(channel)}.")
    channel = indices(channel, m, "channel")[0]
    predicted_over = result.delays if delays is None else check_delays(delays, m)
    states = indices(states, n, "states")
    labels = labels_for(labels, [result.state_labels[i] for i in states])
    D = float(predicted_over[channel])
    shift = int(np.count_nonzero(result.t + D <= result.t[-1] + 1e-9 * result.dt))
    every = max(1, shift // max(1, int(markers)))
    from matplotlib.lines import Line2D

    i = channel + 1
    marker: dict[str, Any] = {"linestyle": "none", "marker": "o", "markerfacecolor": "none"}
    ax = new_axes(ax)
    handles: list[Artist] = []
    for j, label in zip(states, labels):
        line, = ax.plot(result.t, result.x[j], label=label)
        ax.plot(result.t[:shift] + D, result.predictions[channel, j, :shift], markevery=every, color=line.get_color(),
                label=f"{label} predicted {D:g} s earlier ($P_{i}$)", **marker)
        handles.append(line)
    handles.append(Line2D([], [], color="gray", label=f"predicted {D:g} s earlier ($P_{i}$)", **marker))
    if title is None:
        title = f"Prediction $P_{i}(t - D_{i})$ against the state $X(t)$, $D_{i}$ = {D:g} s"
    handles += finish_run(ax, result, result.x[states], "state", title, None, None, legend=False)
    add_legend(ax, handles)  # one entry for the markers of every state
    return ax


def plot_comparison(comparison: Comparison | Scorecard, *, states: ArrayLike | None = None,
                    labels: Sequence[str] | None = None,
                    input_labels: Sequence[str] | None = None, ylim: tuple[float, float] | None = None,
                    input_ylim: tuple[float, float] | None = None, title: str | None = None) -> np.ndarray:
    """Plot the predictor loop and the uncompensated loop of a :func:`~linpred.compare` side by side.

    Left column: with the predictor; right column: the same gain without
    compensation. Top row: states; bottom row: inputs.

    For the :class:`~linpred.analysis.scorecard.Scorecard` of a dict of
    controllers: the top row has the load-step outputs, the setpoint outputs
    and the load-step inputs of every controller (runs) and which is best by
    what; the bottom row the spectral radius, the mismatch margin, the
    H-infinity norm and the noise gain as bars (exact). `title` applies; the
    other options are for the two-loop figure.

    Parameters
    ----------
    comparison : Comparison or Scorecard
        The result of :func:`linpred.compare`.
    states : sequence of int, optional
        Which states (default: all).
    labels : sequence of str, optional
        Names of the plotted states, with units (default: the plant's state names).
    input_labels : sequence of str, optional
        Names of the input channels, with units (default: the plant's input names).
    ylim, input_ylim : (float, float), optional
        Vertical limits of the state row and of the input row (both columns):
        an uncompensated loop that blows up is clipped instead of squashing
        the scale.
    title : str, optional
        Figure title (default: says what is compared; ``""`` for none).

    Returns
    -------
    numpy.ndarray of matplotlib.axes.Axes, shape (2, 2) (a Scorecard: (2, 4))
        ``axes[0]`` the states, ``axes[1]`` the inputs; column 0 with the
        predictor, column 1 without; on a new pyplot figure
        (``axes[0, 0].figure``).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_comparison
    >>> sys = linpred.DelaySystem([[0, 1], [0, 0]], np.eye(2), [0.4, 0.9])
    >>> controller = linpred.PredictorFeedback(sys, linpred.place_gain(sys, [-2.5, -3.0]), dt=0.05)
    >>> both = linpred.compare(sys, controller, [1, 1], T=5.0, count=2)
    >>> axes = plot_comparison(both, ylim=(-5, 5))
    >>> [ax.get_title().splitlines()[0] for ax in axes[0]]
    ['with predictor', 'uncompensated']
    """
    if isinstance(comparison, Scorecard):
        from .scorecard import draw_scorecard

        return draw_scorecard(comparison, title)
    check_type(comparison, Comparison, "comparison", "Pass the result of linpred.compare.")
    fig, axes = subplots(2, 2, width=11.0, height=6.4)
    runs = (comparison.predictor, comparison.uncompensated)
    heads = (f"with predictor\nmax Re eig(A + B K) = {comparison.closed_loop_eigenvalues[0].real:.3g}",
             f"uncompensated\nrightmost root {comparison.roots.roots[0]:.3g}, "
             f"delay margin {comparison.delay_margin:.3g}")
    for column, (run, head) in enumerate(zip(runs, heads)):
        draw_states(run, axes[0, column], states=states, labels=labels, title=head, ylim=ylim)
        draw_inputs(run, axes[1, column], labels=input_labels, ylim=input_ylim)
        axes[0, column].set_xlabel("")
    default = ("The same gain with and without delay compensation" if comparison.same_gain else
               "Predictor feedback beside another gain without compensation")
    fig.suptitle(default if title is None else title)
    return axes
