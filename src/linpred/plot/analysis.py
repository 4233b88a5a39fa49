"""Analysis plots: characteristic roots, the decay of Gamma(t) against its bounds, delay-margin sweeps."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .._figures import check_type, finish, new_axes
from .._validation import real_array
from ..analysis.runs.certificate import DecayCertificate
from ..analysis.compare import Comparison
from ..analysis.runs.decay import NORMS, DecayReport
from ..analysis.delay_equation.margin import DelayMargin
from ..analysis.delay_equation.roots import CharacteristicRoots
from ..analysis.sampled.worst_case import WorstCaseDecay

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_roots", "plot_decay", "plot_margin_sweep"]

#: Matplotlib gids of the reference lines that a sweep draws once per axes, and of its margin line.
_REFERENCE = "linpred-reference"
_MARGIN = "linpred-margin"


def plot_roots(roots: CharacteristicRoots | Comparison, eigenvalues: ArrayLike | None = None, ax: Axes | None = None,
               *, title: str | None = None) -> Axes:
    """Plot the uncompensated loop's roots beside the compensated spectrum ``eig(A + B K)`` in the complex plane.

    The uncompensated roots (crosses) are those of
    ``det(s I - A - sum_i b_i k_i^T e^{-s D_i})``; the eigenvalues of
    ``A + B K`` (open circles) are the spectrum of the predictor loop after
    the longest delay. The imaginary axis, the stability boundary, is drawn
    and the right half-plane shaded.

    Parameters
    ----------
    roots : CharacteristicRoots or Comparison
        From :func:`~linpred.uncompensated_roots`, or a
        :func:`~linpred.compare` result (which also supplies `eigenvalues`).
    eigenvalues : array_like of complex, optional
        ``eig(A + B K)``; not allowed with a Comparison, which has its own.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    title : str, optional
        Default: a title naming what is drawn; ``""`` for none.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_roots
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    >>> found = linpred.uncompensated_roots(sys, [[-2.0]], count=3)
    >>> ax = plot_roots(found, [-1.0])
    >>> crosses = ax.collections[0].get_offsets()
    >>> bool(np.allclose(crosses[:, 0] + 1j * crosses[:, 1], found.roots))
    True
    >>> ax.get_xlabel()
    'Re s [1/s]'
    """
    if isinstance(roots, Comparison):
        if eigenvalues is not None:
            raise ValueError("`eigenvalues` must be None when `roots` is a Comparison, which carries eig(A + B K) "
                             "itself; pass comparison.roots to plot other eigenvalues.")
        found, eigenvalues = roots.roots.roots, roots.closed_loop_eigenvalues
    else:
        check_type(roots, (CharacteristicRoots, Comparison), "roots",
                   "Pass linpred.uncompensated_roots(sys, K) or the result of linpred.compare.")
        found = roots.roots
    ax = new_axes(ax)
    ax.scatter(found.real, found.imag, marker="x", color="tab:red", zorder=3,
               label=f"uncompensated loop: {found.size} rightmost roots")
    if eigenvalues is not None:
        try:
            eigenvalues = np.asarray(eigenvalues, dtype=complex).ravel()
        except (TypeError, ValueError):
            raise TypeError(f"`eigenvalues` must be numbers, e.g. np.linalg.eigvals(A + B @ K); found "
                            f"{type(eigenvalues).__name__}.") from None
        ax.scatter(eigenvalues.real, eigenvalues.imag, marker="o", facecolors="none", edgecolors="tab:blue",
                   zorder=3, label="eig(A + B K): predictor loop after the longest delay")
    left, right = ax.get_xlim()
    right = max(right, 0.15 * (right - left))
    ax.axvspan(0, right, color="tab:red", alpha=0.06, label="unstable half-plane")
    ax.axvline(0, color="black", linewidth=0.8, label="imaginary axis")
    ax.set_xlim(left, right)
    return finish(ax, "Re s [1/s]", "Im s [rad/s]",
                  "Characteristic roots with and without prediction" if title is None else title)


def plot_decay(report: DecayReport, certificate: DecayCertificate | None = None, ax: Axes | None = None, *,
               worst: WorstCaseDecay | None = None, title: str | None = None) -> Axes:
    """Plot ``Gamma(t)`` on a log scale with the measured bound, and the exact worst case and certified bound if given.

    The measured bound is ``mu Gamma(0) e^{-rate t}`` with the constants of
    the :class:`~linpred.results.DecayReport`; the certified bound is
    ``certificate.bound(t, Gamma(0))``. The exact worst case of the sampled
    loop, ``worst.ratio[k] Gamma_2(0)`` at ``worst.t[k]``, is the largest
    ``Gamma_2(t_k)`` any initial data of the run's size can reach: the run
    lies below it and the certificate above it. Both concern the quadratic
    norm ``Gamma_2``, so they are compared only with a report measured with
    ``norm="quadratic"``.

    Parameters
    ----------
    report : DecayReport
        From :func:`~linpred.verify_decay`.
    certificate : DecayCertificate, optional
        From :func:`~linpred.decay_certificate` for the same plant and gain.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    worst : WorstCaseDecay, optional
        From :func:`~linpred.worst_case_decay` for the run's plant and
        controller.
    title : str, optional
        Default: a title naming what is drawn; ``""`` for none.

    Returns
    -------
    matplotlib.axes.Axes
        Lines in order: the run, the measured bound, then the worst case
        and the certified bound when given.

    Raises
    ------
    ValueError
        If a certificate or a worst case is given with a report of another
        norm than ``"quadratic"``, or a worst case at another sample period.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_decay
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> K = [[-2.0]]
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt=0.01), [1.0], T=5.0, dt=0.01)
    >>> report = linpred.verify_decay(run, norm="quadratic")
    >>> ax = plot_decay(report, linpred.decay_certificate(sys, K))
    >>> gamma, measured, certified = ax.get_lines()
    >>> bool(np.allclose(measured.get_ydata(), report.mu * report.gamma[0] * np.exp(-report.rate * report.t)))
    True
    >>> worst = linpred.worst_case_decay(sys, run.controller, 5.0)
    >>> ax = plot_decay(report, worst=worst)
    >>> bool(np.allclose(ax.get_lines()[2].get_ydata(), worst.ratio * report.gamma[0]))
    True
    >>> plot_decay(linpred.verify_decay(run), linpred.decay_certificate(sys, K))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: `certificate` bounds the quadratic norm ... but `report` measured norm='paper' ...
    """
    check_type(report, DecayReport, "report", "Pass the result of linpred.verify_decay.")
    for value, kind, name, verb, source in ((certificate, DecayCertificate, "certificate", "bounds",
                                             "linpred.decay_certificate"),
                                            (worst, WorstCaseDecay, "worst", "is the worst case of",
                                             "linpred.worst_case_decay")):
        if value is None:
            continue
        check_type(value, kind, name, f"Pass the result of {source}.")
        if report.norm != "quadratic":
            raise ValueError(f"`{name}` {verb} the quadratic norm {NORMS['quadratic']} but `report` measured "
                             f"norm={report.norm!r} ({NORMS[report.norm]}); compare like with like: "
                             "verify_decay(run, norm='quadratic').")
    if worst is not None and report.t.size > 1 and not np.isclose(worst.dt, report.t[1] - report.t[0], rtol=1e-9):
        raise ValueError(f"`worst` samples the loop every {worst.dt:g} s but the run every "
                         f"{report.t[1] - report.t[0]:g} s: compute worst_case_decay with the run's controller.")
    name = r"\Gamma_2" if report.norm == "quadratic" else r"\Gamma"
    t, gamma = report.t, report.gamma
    ax = new_axes(ax)
    ax.plot(t, gamma, label=f"${name}(t)$, simulated")
    ax.plot(t, report.mu * gamma[0] * np.exp(-report.rate * t), linestyle="--",
            label=rf"measured: ${report.mu:.3g}\,{name}(0)\,e^{{-{report.rate:.3g}\,t}}$")
    if worst is not None:
        ax.plot(worst.t, worst.ratio * gamma[0], color="tab:red",
                label=rf"exact worst case: $\sup\,{name}(t_k)$ over data with this ${name}(0)$")
    if certificate is not None:
        ax.plot(t, certificate.bound(t, gamma[0]), linestyle=":", color="black",
                label=rf"certified: ${certificate.mu:.3g}\,{name}(0)\,e^{{-{certificate.rate:.3g}\,t}}$")
    ax.set_yscale("log")
    state = "|X(t)|^2" if report.norm == "quadratic" else "|X(t)|"
    formula = rf"${name}(t) = {state} + \sum_i \int_{{t - D_i}}^t U_i^2$"
    return finish(ax, "time t [s]", f"${name}(t)$ (log scale)", f"Decay of {formula}" if title is None else title)


def plot_margin_sweep(scales: ArrayLike, abscissae: ArrayLike, ax: Axes | None = None, *,
                      margin: DelayMargin | float | None = None, label: str | None = None,
                      title: str | None = None) -> Axes:
    """Plot precomputed spectral abscissae of the uncompensated loop against a common scale ``c`` of the delays.

    Draws only: compute the curve with :func:`~linpred.abscissa_sweep` and
    the margin with :func:`~linpred.delay_margin`. The loop with delays
    ``c D_i`` is stable where the curve is below zero; the margin, if given,
    is marked by a dashed line of the curve's color (its value in the
    legend), and ``c = 1`` (the nominal delays) is marked too. Several gains
    can share one axes (pass `ax` and `label`).

    Parameters
    ----------
    scales : array_like, shape (k,)
        The delay scales ``c >= 0``.
    abscissae : array_like, shape (k,)
        The spectral abscissa [1/s] at each scale.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new pyplot figure).
    margin : DelayMargin or float, optional
        The delay margin, to mark (default: none marked).
    label : str, optional
        Name of the gain in the legend (default ``"spectral abscissa"``),
        followed by its margin.
    title : str, optional
        Default: a title naming what is drawn; ``""`` for none.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If `scales` and `abscissae` are not 1-D arrays of one length, or a
        scale is negative.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.plot import plot_margin_sweep
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    >>> scales = [0.0, 1.0, 2.0]
    >>> curve = linpred.abscissa_sweep(sys, [[-1.0]], scales)
    >>> ax = plot_margin_sweep(scales, curve, margin=linpred.delay_margin(sys, [[-1.0]]))
    >>> ax.get_lines()[0].get_ydata().round(4)
    array([-1.    , -0.3181,  0.0864])
    >>> bool(np.isclose(ax.get_lines()[1].get_xdata()[0], np.pi / 2))  # the margin
    True
    """
    c = real_array(scales, "scales", (None,), fix="Give a 1-D sequence of delay scales c >= 0.")
    alpha = real_array(abscissae, "abscissae", (c.size,),
                       fix="Give one spectral abscissa per scale, e.g. linpred.abscissa_sweep(sys, K, scales).")
    if np.any(c < 0):
        raise ValueError(f"`scales` must be >= 0 (they multiply the delays); found {c[c < 0][0]:g}.")
    edge = None
    if margin is not None:
        check_type(margin, (DelayMargin, int, float), "margin", "Pass linpred.delay_margin(sys, K) or a number.")
        edge = float(margin)
    ax = new_axes(ax)
    name = label or "spectral abscissa"
    legend = name if edge is None else f"{name}, delay margin c = {edge:.3g}"
    line, = ax.plot(c, alpha, label=legend)
    if edge is not None and math.isfinite(edge):
        ax.axvline(edge, color=line.get_color(), linestyle="--", label="_margin", gid=_MARGIN)
    if not any(artist.get_gid() == _REFERENCE for artist in ax.get_lines()):
        ax.axhline(0, color="black", linewidth=0.8, label="stability boundary", gid=_REFERENCE)
        ax.axvline(1, color="gray", linestyle=":", label="nominal delays (c = 1)", gid=_REFERENCE)
    return finish(ax, "delay scale c (delays c D_i) [-]", "spectral abscissa [1/s]",
                  "Uncompensated loop as the delays grow" if title is None else title)
