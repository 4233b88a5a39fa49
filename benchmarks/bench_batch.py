"""Batches of the linear benchmark case: 1000 trajectories (n = 4, m = 3, delays 0.3/0.7/1.2, dt = 1e-3, 5 s).

One history for all traces is composed by superposition from n + 1 runs; a
history per trace runs the loop on (., B) blocks, whose product is bound by
memory traffic (the figure is stated, with B = 100 to keep the run short).
Each figure is against one trajectory measured in the same run.
"""

import numpy as np

import linpred
from bench_linear import case
from run import Row, median_time

DT, T = 1e-3, 5.0


def rows(quick):
    sys, K, x0 = case()
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    rng = np.random.default_rng(5)
    traces = 200 if quick else 1000
    X0 = rng.standard_normal((sys.n, traces))
    history = [0.1, -0.2, 0.3]
    one = median_time(lambda: linpred.simulate(sys, ctrl, x0, T, u_history=history), repeat=3 if quick else 5)
    batch = median_time(lambda: linpred.simulate(sys, ctrl, X0, T, u_history=history), repeat=1 if quick else 3)
    yield Row(f"{traces} trajectories, one history (superposed)", batch, one, "s", "<= 20x one run",
              "one trajectory")
    per_trace = 20 if quick else 100
    H = rng.standard_normal((sys.m, per_trace, ctrl.history_length))
    blocks = median_time(lambda: linpred.simulate(sys, ctrl, X0[:, :per_trace], T, u_history=H), repeat=1)
    yield Row(f"{per_trace} trajectories, a history each (batched loop)", blocks, one, "s", "stated",
              "one trajectory")
