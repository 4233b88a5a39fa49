"""Nonlinear predictor on the paper's unicycle (D = 0.5, 1; dt = 0.01): one prediction, its error, the 20 s loops,
batches of runs (x0 of shape (3, B)) against one run.

The baseline is the straightforward implementation: RK4 on NumPy arrays,
re-integrating the predictor ODE at every sample, with the vector field
returning an array and the held inputs read by index.
"""

import numpy as np

import linpred
import linpred.nonlinear as nl
from linpred.examples import unicycle
from run import Row, median_time

DT, T = 0.01, 20.0
CASE = unicycle()


def f_array(t, x, u):
    return np.array([u[1] * np.cos(x[2]), u[1] * np.sin(x[2]), u[0]])


def rk4(rhs, y, p, h):
    a = rhs(y, p)
    b = rhs(y + h / 2, p + h / 2 * a)
    c = rhs(y + h / 2, p + h / 2 * b)
    d = rhs(y + h, p + h * c)
    return p + h / 6 * (a + 2 * b + 2 * c + d)


def baseline_predict(t, x, past):
    """P_1, P_2 by RK4 on arrays; `past[l - 1]` is u_{k-l} (delays are whole multiples of DT here)."""
    (D1, D2), (k1, k2) = CASE.delays, CASE.kappas
    d1, d2 = int(round(D1 / DT)), int(round(D2 / DT))
    p, P1 = np.array(x, dtype=float), None
    for q in range(d2):
        if q == d1:
            P1 = p
        held = past[d2 - q - 1, 1]
        if q < d1:
            u = np.array([past[d1 - q - 1, 0], held])
            p = rk4(lambda y, s, u=u: f_array(t + y, s, u), q * DT, p, DT)
        else:
            p = rk4(lambda y, s, held=held: f_array(t + y, s, np.array([k1(t + y, s), held])), q * DT, p, DT)
    return [P1, p], [k1(t + D1, P1), k2(t + D2, p)]


def baseline_loop(steps):
    """The predictor loop and the uncompensated loop, both with array RK4 and a shifted input array."""
    (k1, k2), d2 = CASE.kappas, int(round(CASE.delays[1] / DT))
    d1 = int(round(CASE.delays[0] / DT))
    for predict in (True, False):
        past, x = np.zeros((d2, 2)), CASE.x0.copy()
        for k in range(steps):
            t = k * DT
            u = baseline_predict(t, x, past)[1] if predict else [k1(t, x), k2(t, x)]
            acting = np.array([past[d1 - 1, 0], past[d2 - 1, 1]])
            x = rk4(lambda y, s, acting=acting: f_array(y, s, acting), t, x, DT)
            past = np.vstack([u, past[:-1]])
            if not np.all(np.isfinite(x)) or np.abs(x).max() > 1e100:
                break


def cases(count, rng):
    """Random states and held histories of the size the unicycle loop produces."""
    ctrl = nl.PredictorFeedback(CASE.plant, CASE.kappas, DT)
    out = []
    for _ in range(count):
        history = ctrl.new_history()
        history.fill(rng.uniform(-0.7, 0.7, (2, ctrl.history_length)))
        out.append((rng.uniform(0, 10), rng.uniform(-0.6, 0.6, 3), history))
    return ctrl, out


def rows(quick):
    rng = np.random.default_rng(4)
    ctrl, samples = cases(5 if quick else 20, rng)
    reference = nl.PredictorFeedback(CASE.plant, CASE.kappas, DT, substeps=256)
    t, x, history = samples[0]
    number = 20 if quick else 100
    ours = median_time(lambda: ctrl.predict(t, x, history), repeat=5, number=number)
    past = history.window().T.copy()  # rows: lags
    plain = median_time(lambda: baseline_predict(t, x, past), repeat=5, number=max(number // 5, 4))
    yield Row("unicycle prediction, P1 and P2 (100 RK4 steps)", ours, plain, "s",
              "<= 0.5 ms (published 2-9 ms)", "RK4 on arrays")

    ours_err, plain_err = [], []
    for t, x, history in samples:
        exact = reference.predict(t, x, history)
        ours_err.append(np.abs(ctrl.predict(t, x, history) - exact).max())
        plain_err.append(np.abs(np.array(baseline_predict(t, x, history.window().T)[0]) - exact).max())
    yield Row(f"prediction error, max of {len(samples)} states (vs 256 substeps)", max(ours_err), max(plain_err),
              "", "<= 1e-6 (published ~3e-2 mean)", "RK4 on arrays")

    def reproduction():
        linpred.simulate(CASE.plant, nl.PredictorFeedback(CASE.plant, CASE.kappas, DT), CASE.x0, T, DT)
        linpred.simulate(CASE.plant, nl.NominalFeedback(CASE.kappas), CASE.x0, T, DT)

    if not quick:  # its baseline takes 10 s
        whole = median_time(reproduction, repeat=3)
        plain_whole = median_time(lambda: baseline_loop(int(round(T / DT))), repeat=1)
        yield Row("unicycle reproduction, both loops, T = 20 s", whole, plain_whole, "s", "<= 2 s", "RK4 on arrays")
    yield from batch_rows(quick)


def batch_rows(quick):
    """1024 predictor runs of the unicycle at once against one run; throughput over batch sizes (same process)."""
    ctrl = nl.PredictorFeedback(CASE.plant, CASE.kappas, DT)
    rng = np.random.default_rng(11)
    horizon = 1.0 if quick else 4.0
    one = median_time(lambda: linpred.simulate(CASE.plant, ctrl, CASE.x0, horizon, DT), repeat=3 if quick else 5)
    x0 = rng.uniform(-0.6, 0.6, (3, 1024))
    batch = median_time(lambda: linpred.simulate(CASE.plant, ctrl, x0, horizon, DT), repeat=1)
    yield Row(f"unicycle predictor, 1024 runs batched, T = {horizon:g} s (vs one run)", batch, one, "s",
              "<= 130x one run (>= 8x throughput)", "one run")
    # Throughput in runs per second of simulated time: shorter T for the large sizes keeps this row quick.
    for size in (1, 4, 16, 64, 256, 1024, 4096):
        T = horizon if size <= 1024 else horizon / 4
        start = x0[:, :1].repeat(size, 1) if size > 1024 else x0[:, :size]
        elapsed = median_time(lambda start=start, T=T: linpred.simulate(CASE.plant, ctrl, start, T, DT), repeat=1)
        rate = size * T / elapsed / (horizon / one)  # runs per second, in units of the single run's rate
        yield Row(f"  throughput, B = {size} (T = {T:g} s), runs / s over one run's", rate, 1.0, "",
                  "", "one run")
