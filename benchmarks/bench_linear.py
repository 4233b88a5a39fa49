"""Linear core: controller step and a 20 s closed loop, n = 4, m = 3, delays (0.3, 0.7, 1.2), dt = 1e-3."""

import tracemalloc

import numpy as np
from scipy.linalg import expm

import linpred
from linpred.linear._flow import flow
from run import Row, median_time

DELAYS, DT, T = (0.3, 0.7, 1.2), 1e-3, 20.0


def case():
    rng = np.random.default_rng(4)
    A = rng.standard_normal((4, 4)) * 0.5
    B = rng.standard_normal((4, 3))
    sys = linpred.DelaySystem(A, B, DELAYS)
    K = linpred.lqr_gain(sys, np.eye(4), np.eye(3))
    return sys, K, rng.standard_normal(4)


class PlainLoop:
    """Baseline: the same precomputed kernel on a channel-major buffer that is shifted by copying."""

    def __init__(self, ctrl):
        self.lags = [int(round(d / DT)) for d in DELAYS]
        self.starts = np.concatenate([[0], np.cumsum(self.lags)])
        self.Kx = ctrl.state_gain.copy()
        self.Kz = np.hstack([ctrl.history_gain[:, j, :d] for j, d in enumerate(self.lags)])
        self.z = np.zeros(self.starts[-1])
        self.blocks = [self.z[a:b] for a, b in zip(self.starts[:-1], self.starts[1:])]

    def delayed(self):
        """u_{k - d_j} for every channel (the plant's input this step)."""
        return self.z[self.starts[1:] - 1]

    def step(self, x):
        u = self.Kx @ x + self.Kz @ self.z
        for j, block in enumerate(self.blocks):
            block[1:] = block[:-1]
            block[0] = u[j]
        return u


def plain_simulation(sys, ctrl, x0, steps):
    loop = PlainLoop(ctrl)
    F, G = flow(sys.A, sys.B, DT)
    x = np.empty((steps + 1, sys.n))
    x[0] = x0
    for k in range(steps):
        delayed = loop.delayed()
        loop.step(x[k])
        x[k + 1] = F @ x[k] + G @ delayed
    return x


def quadrature_step(sys, K, x, past, nodes_per_cell=2):
    """Baseline: the closed-form predictor evaluated by the trapezoid rule with expm at every node."""
    ctrl_chain = [sys.A]
    for i in sys.order:
        ctrl_chain.append(ctrl_chain[-1] + np.outer(sys.B[:, i], K[i]))
    u = np.zeros(sys.m)
    p, start = x.copy(), 0.0
    for c, i in enumerate(sys.order):
        stop = sys.delays[i]
        y = np.linspace(start, stop, int(round((stop - start) / DT)) * nodes_per_cell + 1)
        values = []
        for yy in y:
            v = sum(sys.B[:, j] * past[j, min(int((yy - sys.delays[j]) / DT), -1)] for j in sys.order[c:])
            values.append(expm(ctrl_chain[c] * (stop - yy)) @ v)
        p = expm(ctrl_chain[c] * (stop - start)) @ p + np.trapezoid(np.array(values), y, axis=0)
        u[i] = K[i] @ p
        start = stop
    return u


def rows(quick):
    sys, K, x0 = case()
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    history = ctrl.new_history()
    x = x0.copy()
    number = 2000 if quick else 20000
    step = median_time(lambda: ctrl.step(0.0, x, history), repeat=5, number=number)
    plain = PlainLoop(ctrl)
    plain_step = median_time(lambda: plain.step(x), repeat=5, number=number // 4)
    yield Row("controller step, m=3 (sum d_i = 2200)", step, plain_step, "s", "<= 5 us", "plain kernel loop")
    if not quick:  # its baseline takes 10 s
        past = np.zeros((3, ctrl.history_length))
        quad = median_time(lambda: quadrature_step(sys, K, x, past), repeat=3)
        yield Row("controller step", step, quad, "s", "", "trapezoid + expm per node")

    steps = int(round(T / DT))
    sim = median_time(lambda: linpred.simulate(sys, ctrl, x0, T, DT), repeat=3 if quick else 7)
    plain_sim = median_time(lambda: plain_simulation(sys, ctrl, x0, steps), repeat=1 if quick else 3)
    yield Row("simulate 20 s (20,000 steps)", sim, plain_sim, "s", "<= 0.1 s", "plain kernel loop")
    replay = median_time(lambda: linpred.simulate(sys, ctrl, x0, T, DT).predictions, repeat=1 if quick else 3)
    yield Row("simulate 20 s + all predictions", replay, plain_sim, "s", "", "plain kernel loop")

    # Memory: the controller's state is its kernel and its buffer; the time loop allocates nothing that stays.
    state_bytes = ctrl.kernel.nbytes + history._flat.nbytes
    reference = sys.n * 2200 * 8
    yield Row("controller memory (kernel + buffer)", state_bytes, reference, "B", "O(n sum d_i)",
              "n sum d_i doubles")
    tracemalloc.start()
    for _ in range(5000):
        ctrl.step(0.0, x, history)
    before = tracemalloc.get_traced_memory()[0]
    for _ in range(20000):
        ctrl.step(0.0, x, history)
    after, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    yield Row("memory growth, 20,000 more steps", after - before, before, "B", "flat (0)",
              "traced after 5,000 steps")
