"""linpred.sweep of unicycle runs (nonlinear predictor, dt = 0.01, T = 4 s) on 2 worker processes vs serially.

Both figures come from the same run and the same grid: initial headings
spread over [-1, 1] rad. The pool is started (and its workers have imported
linpred) before the clock starts, as in a session that sweeps more than once;
the pool's start-up is reported in its own row. The machine may be shared, so
pooled and serial sweeps alternate and each figure is the fastest of its
rounds: both then meet about the same background load, and the minimum is the
least disturbed by it. A last row measures the machine's own ceiling with
the standard library alone: the same pool mapping a pure-Python loop of about
the same length, against that loop run serially. On a machine whose two
CPUs are really free both ratios approach 0.5; the sweep's own overhead is the
gap between the first row and the ceiling.
"""

import functools
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import linpred
import linpred.nonlinear as nl
from linpred.examples import unicycle
from run import Row

DT, T, WORKERS = 0.01, 4.0, 2


def seconds(func):
    start = time.perf_counter()
    func()
    return time.perf_counter() - start


def busy(count):
    """A pure-Python loop: the work a process pool divides best."""
    total = 0
    for i in range(count):
        total += i * i
    return total


def rows(quick):
    case = unicycle()
    run = functools.partial(linpred.simulate, case.plant, nl.PredictorFeedback(case.plant, case.kappas, DT), T=T, dt=DT)
    count = 8 if quick else 64
    points = linpred.grid(x0=[[0.5, 0.5, heading] for heading in np.linspace(-1.0, 1.0, count)])
    start = time.perf_counter()
    with ProcessPoolExecutor(WORKERS) as pool:
        linpred.sweep(abs, [0] * WORKERS, executor=pool)  # the workers exist and have imported linpred
        startup = time.perf_counter() - start
        loops = [2_000_000] * count  # about one unicycle run each
        times = np.array([[seconds(lambda: linpred.sweep(run, points, executor=pool)),
                           seconds(lambda: linpred.sweep(run, points)),
                           seconds(lambda: list(pool.map(busy, loops))),
                           seconds(lambda: list(map(busy, loops)))] for _ in range(2 if quick else 3)])
    pooled, serial, pooled_loop, serial_loop = times.min(axis=0)
    yield Row(f"sweep of {count} unicycle runs (T = 4 s), {WORKERS} worker processes", pooled, serial, "s",
              "<= 0.6x serial", "the same sweep, serial")
    yield Row(f"  process pool start-up ({WORKERS} workers), once per session", startup, serial, "s",
              "", "the same sweep, serial")
    yield Row(f"  ceiling of this machine: pool.map of {count} pure-Python loops", pooled_loop, serial_loop, "s",
              "~0.5 on 2 free CPUs", "the same loops, serial")
