"""Exact loop analysis under mismatch: loop_stability, worst_case_decay and mismatch_margin, down to dt = 1e-3.

Each row against a baseline measured in the same run: the dense spectrum of the
same lifted matrix (or of the padded one), or the same call at dt = 0.01.
Timings are single-process wall times; linpred's analyses run on one BLAS thread
(linpred.blas), the dense baselines too (set below), so that both sides
compete for the same core.
"""

import time

import numpy as np
from bench_linear import DELAYS, case
from run import Row, median_time
from threadpoolctl import threadpool_limits

import linpred
from linpred.exact.loop import lifted_loop
from linpred.analysis.sampled.stability import outside_count, spectrum
from linpred.linear.plant import SampledPlant


def padded_matrix(plant, ctrl, dt):
    """Baseline lifted matrix on ``[x_k; u_{k-1}; ...; u_{k-L}]``, every channel padded to the longest lag."""
    n, m = plant.n, plant.m
    sampled = SampledPlant(plant, dt)
    L = max(ctrl.history_length, sampled.max_lag, 1)
    W = np.zeros((m, n + L * m))
    W[:, :ctrl.kernel.shape[1]] = ctrl.kernel
    M = np.zeros((n + L * m, n + L * m))
    M[:n, :n] = sampled.F
    for lag in range(1, sampled.max_lag + 1):
        M[:n, n + (lag - 1) * m:n + lag * m] += sampled.lag_matrices[lag]
    M[:n] += sampled.lag_matrices[0] @ W
    M[n:n + m] = W
    M[n + m:, n:-m] = np.eye((L - 1) * m)
    return M


def dense_margin(sys, ctrl, dt, step, xtol):
    """Baseline margin: the same outward grid and a bisection, each test a dense spectrum of the padded loop."""
    def unstable(delta):
        plant = sys.with_delays(sys.delays * (1 + delta))
        return np.abs(np.linalg.eigvals(padded_matrix(plant, ctrl, dt))).max() >= 1

    edges = []
    for end in (-1.0, 1.0):
        inside, edge = 0.0, end
        for delta in np.append(np.arange(step, 1.0, step), 1.0) * end:
            if unstable(delta):
                outside = delta
                while abs(outside - inside) > xtol:
                    middle = (inside + outside) / 2
                    inside, outside = (inside, middle) if unstable(middle) else (middle, outside)
                edge = outside
                break
            inside = delta
        edges.append(edge)
    return min(-edges[0], edges[1])


def timed(func):
    """``(result, seconds)`` of one call (for the slow rows, where a warm-up call would double the run)."""
    start = time.perf_counter()
    result = func()
    return result, time.perf_counter() - start


def readme_model():
    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])
    return model, linpred.place_gain(model, [-2.5, -3.0])


def suite_loops():
    """The long-delay loops of tests/test_loop.py and tests/test_winding.py (orders 110 to 820)."""
    rng = np.random.default_rng(20261212)
    A = rng.standard_normal((3, 3)) * 0.8
    model = linpred.DelaySystem(A, rng.standard_normal((3, 2)), [0.4, 0.7])
    K = linpred.lqr_gain(model, np.eye(3), np.eye(2))
    ctrl = linpred.PredictorFeedback(model, K, 0.01)
    loops = [(model, ctrl), (model.with_delays([0.423, 0.737]), ctrl),
             (linpred.DelaySystem(model.A * 1.05, model.B, [0.381, 0.7]), ctrl), (model.with_delays([0.4, 1.8]), ctrl),
             (model.with_delays([0.434, 0.75]), linpred.PredictorFeedback(model, K, 0.01, method="continuous")),
             (model.with_delays([0.41, 0.72]), linpred.NominalFeedback(K, dt=0.01))]
    readme, Kr = readme_model()
    for dt in (0.004, 0.002):
        fine = linpred.PredictorFeedback(readme, Kr, dt=dt)
        loops += [(readme.with_delays(readme.delays * 0.9), fine), (readme.with_delays(readme.delays * 1.25), fine)]
    return loops


def stability_rows(quick, repeat):
    sys, K, _ = case()
    dt = 0.01
    ctrl = linpred.PredictorFeedback(sys, K, dt)
    plant = sys.with_delays(np.array(DELAYS) * 1.05)  # 5 % slower delays, fractional in samples
    result = linpred.loop_stability(plant, ctrl)
    padded = padded_matrix(plant, ctrl, dt)
    reference = np.abs(np.linalg.eigvals(padded)).max()
    yield Row(f"loop_stability, dt=0.01, +5 % delays ({result.method}; order {result.order} vs padded "
              f"{padded.shape[0]})",
              median_time(lambda: linpred.loop_stability(plant, ctrl), repeat=repeat),
              median_time(lambda: np.linalg.eigvals(padded_matrix(plant, ctrl, dt)), repeat=repeat), "s",
              ">= 3x faster (ratio <= 0.33)", "np.linalg.eigvals of the padded lifted matrix (built in the run)")
    yield Row("  spectral radius, relative difference", abs(result.spectral_radius - reference) / reference, 1.0, "",
              "<= 1e-10", "relative to 1")
    loop = lifted_loop(plant, ctrl)
    yield Row("  its dense fallback (all eigenvalues of the minimal lifted matrix)",
              median_time(lambda: spectrum(lifted_loop(plant, ctrl)), repeat=repeat),
              median_time(lambda: np.linalg.eigvals(padded_matrix(plant, ctrl, dt)), repeat=repeat), "s", "",
              "np.linalg.eigvals of the padded lifted matrix (built in the run)")
    assert outside_count(loop) == int(np.sum(np.abs(np.linalg.eigvals(loop.M)) > 1))
    yield Row("  stable? by the argument principle (outside_count)", median_time(lambda: outside_count(loop),
                                                                                 repeat=repeat),
              median_time(lambda: np.linalg.eigvals(loop.M), repeat=repeat), "s", "",
              "dense eigenvalues of the minimal lifted matrix")
    for dt in (0.005,) if quick else (0.005, 1e-3):  # --quick: not the order-2314 loop (its dense baseline: 15 s)
        ctrl = linpred.PredictorFeedback(sys, K, dt)
        loop = lifted_loop(plant, ctrl)
        result = linpred.loop_stability(plant, ctrl)
        eigenvalues, dense = timed(lambda loop=loop: np.linalg.eigvals(loop.M))
        assert abs(result.spectral_radius - np.abs(eigenvalues).max()) <= 1e-10
        yield Row(f"loop_stability, dt={dt:g}, +5 % delays ({result.method}; order {result.order})",
                  median_time(lambda ctrl=ctrl: linpred.loop_stability(plant, ctrl), repeat=repeat), dense, "s", "<= 2",
                  "np.linalg.eigvals of the same lifted matrix")
    worst, times = 0.0, []
    for plant, ctrl in suite_loops():
        loop = lifted_loop(plant, ctrl)
        fast = median_time(lambda plant=plant, ctrl=ctrl: linpred.loop_stability(plant, ctrl), repeat=3)
        dense = median_time(lambda loop=loop: np.linalg.eigvals(loop.M), repeat=3)
        times.append((fast, dense))
        worst = max(worst, fast / dense)
    slowest = max(times, key=lambda pair: pair[0] / pair[1])
    yield Row(f"loop_stability, the test suite's {len(times)} long-delay loops: the worst ratio", slowest[0],
              slowest[1], "s", "<= 2", "np.linalg.eigvals of the same lifted matrix")


def small_loop_rows(repeat):
    """The fixed cost of the small loops: loop_stability and the norms against twice the dense spectrum plus 1 ms."""
    sys, K, _ = case()
    plant = sys.with_delays(np.array(DELAYS) * 1.05)
    for dt in (0.1, 0.05, 0.02):
        ctrl = linpred.PredictorFeedback(sys, K, dt)
        loop = lifted_loop(plant, ctrl)
        dense = median_time(lambda loop=loop: np.linalg.eigvals(loop.M), repeat=4 * repeat)
        budget = 2 * dense + 1e-3
        yield Row(f"loop_stability, dt={dt:g}, +5 % delays (order {loop.order}; dense eig {dense * 1e3:.2g} ms)",
                  median_time(lambda ctrl=ctrl: linpred.loop_stability(plant, ctrl), repeat=4 * repeat), budget, "s",
                  "<= 1", "2 x np.linalg.eigvals of its lifted matrix + 1 ms")
        if dt == 0.1:
            for name, func in (("h2_norm", linpred.h2_norm), ("hinf_norm", linpred.hinf_norm)):
                seconds = median_time(lambda func=func, ctrl=ctrl: func(plant, ctrl), repeat=2 * repeat)
                yield Row(f"{name}, dt={dt:g}, +5 % delays (order {loop.order}; {seconds / dense:.0f} dense eig)",
                          seconds, budget, "s", "<= 1", "2 x np.linalg.eigvals of its lifted matrix + 1 ms")


def worst_case_rows(quick, repeat):
    model, K = readme_model()
    for dt, T in ((0.005, 5.0),) if quick else ((0.005, 5.0), (1e-3, 0.1)):
        ctrl = linpred.PredictorFeedback(model, K, dt=dt)
        loop = lifted_loop(model, ctrl)
        dense = median_time(lambda loop=loop: np.linalg.eigvals(loop.M), repeat=3) if dt >= 0.005 else \
            timed(lambda loop=loop: np.linalg.eigvals(loop.M))[1]
        value = median_time(lambda ctrl=ctrl, T=T: linpred.worst_case_decay(model, ctrl, T), repeat=1 if quick else 3) \
            if dt >= 0.005 else timed(lambda ctrl=ctrl, T=T: linpred.worst_case_decay(model, ctrl, T))[1]
        yield Row(f"worst_case_decay, README model, dt={dt:g}, T={T:g} ({int(round(T / dt)) + 1} samples, "
                  f"order {loop.order})", value, dense, "s", "<= 20" if dt == 0.005 else "",
                  "one np.linalg.eigvals of its lifted matrix")
    ctrl = linpred.PredictorFeedback(model, K, dt=1e-3)
    try:
        linpred.worst_case_decay(model, ctrl, 5.0)
        refused = "ran"
    except ValueError as error:
        refused = str(error).split(":")[1].split(",")[0].strip()
    yield Row(f"  dt=1e-3, T=5 is refused before any work ({refused})",
              median_time(lambda: _refusal(model, ctrl), repeat=3), 1.0, "s", "", "1 s")


def _refusal(model, ctrl):
    try:
        linpred.worst_case_decay(model, ctrl, 5.0)
    except ValueError:
        pass


def margin_rows(quick, repeat):
    sys, K, _ = case()
    dt = 0.02
    ctrl = linpred.PredictorFeedback(sys, K, dt)
    margin = linpred.mismatch_margin(sys, ctrl, xtol=1e-6)
    slow = dense_margin(sys, ctrl, dt, 0.02, 1e-6)
    # The certified margin ends where its proof ends: never past the dense crossing (bisected to 1e-6), and a
    # few xtol before it at most.
    assert -1e-6 <= slow - float(margin) <= 1e-5, (slow, float(margin))
    yield Row(f"mismatch_margin, dt=0.02 (margin {float(margin):.4g})",
              median_time(lambda: linpred.mismatch_margin(sys, ctrl, xtol=1e-6), repeat=1 if quick else 3),
              median_time(lambda: dense_margin(sys, ctrl, dt, 0.02, 1e-6), repeat=1), "s", "<= 3 s",
              "same grid + bisection, dense spectrum of the padded loop")
    if quick:  # the fine-step margins take half a minute
        return
    coarse = linpred.PredictorFeedback(sys, K, 0.01)
    base_margin, base = timed(lambda: float(linpred.mismatch_margin(sys, coarse, xtol=1e-6)))
    for dt in (0.005, 1e-3):
        ctrl = linpred.PredictorFeedback(sys, K, dt)
        value, seconds = timed(lambda ctrl=ctrl: float(linpred.mismatch_margin(sys, ctrl, xtol=1e-6)))
        yield Row(f"mismatch_margin, dt={dt:g} (margin {value:.5g}; {base_margin:.5g} at dt=0.01)", seconds, base,
                  "s", "<= 10 (dt=1e-3)", "the same call at dt=0.01")


def rows(quick):
    repeat = 3 if quick else 9
    with threadpool_limits(1, user_api="blas"):  # baselines on one thread, as linpred's analyses
        yield from small_loop_rows(repeat)
        yield from stability_rows(quick, repeat)
        yield from worst_case_rows(quick, repeat)
        yield from margin_rows(quick, repeat)
