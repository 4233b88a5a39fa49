"""Plots of simulations and analyses (matplotlib, imported on first use).

Every function draws on a given :class:`matplotlib.axes.Axes` or on a new
pyplot figure, and returns the Axes; those that draw several panels return
them as a NumPy array of Axes (as :func:`matplotlib.pyplot.subplots`). So a
notebook cell that ends with ``plot.plot_states(run)`` shows the figure
inline, a script shows it with ``plt.show()``, and it is saved with
``ax.figure.savefig(path)``. New figures stay open until
``plt.close(ax.figure)`` (or ``plt.close("all")``): close them in a loop that
draws many. :meth:`linpred.results.SimulationResult.plot` draws a run (states and
inputs) with the same code.

Time responses: :func:`plot_states`, :func:`plot_inputs`,
:func:`plot_input_panels`, :func:`plot_predictions`, :func:`plot_comparison`.
Analyses: :func:`plot_roots`, :func:`plot_decay`, :func:`plot_margin_sweep`.
Robustness: :func:`plot_stability_map`, :func:`plot_mismatch_margin`,
:func:`plot_controller_poles`. Design: :func:`plot_tradeoff`. Plots draw results and never analyse.
"""

from .._figures import subplots
from .analysis import plot_decay, plot_margin_sweep, plot_roots
from .design import plot_tradeoff
from .robustness import plot_controller_poles, plot_mismatch_margin, plot_stability_map
from .responses import plot_comparison, plot_input_panels, plot_inputs, plot_predictions, plot_states

__all__ = ["subplots", "plot_states", "plot_inputs", "plot_input_panels", "plot_predictions", "plot_comparison",
           "plot_roots", "plot_decay", "plot_margin_sweep", "plot_stability_map", "plot_mismatch_margin",
           "plot_controller_poles", "plot_tradeoff"]
