"""Gain design on the exact loop: robust_gain and minimize_abscissa on the plant of bench_linear (n=4, m=3)."""

import time
import warnings

import numpy as np

import linpred
from bench_linear import case
from linpred.blas import limited
from run import Row, median_time


def _once(func):
    start = time.perf_counter()
    result = func()
    return result, time.perf_counter() - start


def rows(quick):
    sys, _, _ = case()
    yield from abscissa_rows(sys)
    if not quick:  # robust_gain takes minutes on a loaded machine
        yield from robust_rows(sys)


def robust_rows(sys):
    dt, decay = 0.02, 1.0
    place = linpred.place_gain(sys, [-1.0, -1.5, -2.0, -2.5])
    with limited("loop"):  # as robust_gain runs: the loops are small and BLAS threads only contend
        controller = linpred.PredictorFeedback(sys, place, dt)
        baseline = median_time(lambda: linpred.mismatch_margin(sys, controller), repeat=3)
        margin = float(linpred.mismatch_margin(sys, controller))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        design, seconds = _once(lambda: linpred.robust_gain(sys, dt, decay=decay))
    state = "converged" if design.converged else "NOT converged"
    yield Row(f"robust_gain, decay 1, dt=0.02 (margin {design.margin:.3g} vs placement {margin:.3g}: "
              f"{design.margin / margin:.2f}x; {design.evaluations} margin evaluations, {state})", seconds, baseline,
              "s", "<= 30x", "one mismatch_margin call (placement gain, single-threaded BLAS)")


def abscissa_rows(sys):
    gain = linpred.lqr_gain(sys, np.eye(4), np.eye(3))
    with limited("loop"):
        roots = median_time(lambda: linpred.uncompensated_roots(sys, gain, count=2), repeat=7)
    best, seconds = _once(lambda: linpred.minimize_abscissa(sys, starts=8))
    yield Row(f"minimize_abscissa, 8 starts (abscissa {best.abscissa:.4g}; {best.evaluations} certified root "
              "computations)", seconds, roots, "s", "<= 100x", "one uncompensated_roots call (count=2)")
