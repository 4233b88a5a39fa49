"""The figure of a :class:`~linpred.analysis.scorecard.Scorecard`: its runs and its exact figures."""

from __future__ import annotations

import numpy as np

from .._figures import subplots
from ..analysis.scorecard import COLUMNS, Scorecard
from ..linear.system import DelaySystem

__all__ = ["draw_scorecard"]

#: The exact figures drawn as bars (spectral radius against 1, margins, norms).
BARS = ("spectral radius", "mismatch margin", "Hinf load->x", "noise gain H2 v->u")


def draw_scorecard(card: Scorecard, title: str | None = None) -> np.ndarray:
    """Top: the load-step outputs, the setpoint outputs, the load-step inputs; bottom: the exact figures as bars."""
    fig, axes = subplots(2, 4, width=15.0, height=6.8, sharex=False)
    for name, run, tracked in zip(card.names, card.runs, card.setpoint_runs):
        plant = run.system
        assert isinstance(plant, DelaySystem), "compare runs every loop on its DelaySystem `plant`"
        C = plant.C
        axes[0, 0].plot(run.t, (C @ run.x).T, label=name)
        axes[0, 2].plot(run.t, run.u.T, label=name)
        if tracked is not None:
            axes[0, 1].plot(tracked.t, (C @ tracked.x).T, label=name)
    heads = ("load step: output y (run)", "unit setpoint: output y (run)", "load step: input u (run)")
    for ax, head in zip(axes[0, :3], heads):
        ax.set_title(head)
        ax.set_xlabel("t [s]")
        peak = max((abs(line.get_ydata()).max() for line in ax.get_lines()
                    if np.all(np.isfinite(line.get_ydata()))), default=1.0)
        ax.set_ylim(-1.5 * peak, 1.5 * peak)  # a diverging run is clipped, not squashing the rest
        if ax.get_lines():
            ax.legend(fontsize="small")
    axes[0, 3].axis("off")
    axes[0, 3].text(0, 1, "\n".join(f"{column}: {card.best(column)}" for column in
                                    ("decay rate", "load IAE", "setpoint IAE", "mismatch margin",
                                     "noise gain H2 v->u")
                                    if not np.all(np.isnan(card.values[:, list(COLUMNS).index(column)]))),
                    va="top", fontsize="small", transform=axes[0, 3].transAxes)
    axes[0, 3].set_title("best by")
    positions = np.arange(len(card.names))
    for ax, column in zip(axes[1], BARS):
        values = card.values[:, list(COLUMNS).index(column)]
        finite = np.isfinite(values)
        top = values[finite].max() if finite.any() else 1.0
        ax.bar(positions, np.where(finite, values, 1.1 * top), color=[f"C{i}" for i in range(len(values))])
        for i in np.flatnonzero(~finite):
            ax.text(i, 1.1 * top, "inf", ha="center", va="bottom")
        if column == "spectral radius":
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xticks(positions, card.names, rotation=30, ha="right", fontsize="small")
        ax.set_title(f"{column} (exact)")
    fig.suptitle(f"{len(card.names)} controllers on one plant" if title is None else title)
    return axes
