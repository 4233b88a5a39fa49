"""Output feedback: one step of the observer-based controller against the state-feedback step, and the exact loop.

Case: n = 4, m = 3, input delays (0.3, 0.7, 1.2) as in bench_linear, two
measured outputs (a random C) with sensor delays (0.05, 0.1), LQR gain,
observer poles -4, -5, -6, -7. The step and a 5 s run at dt = 1e-3 (history
of about 1300 samples per channel); loop_stability at dt = 0.01 (lifted
order 275: x and the estimate, 40 + 80 + 130 held inputs, 6 + 11 values in
flight), against the same analysis of the state-feedback loop (order 224)
and against all eigenvalues of the lifted matrix.
"""

import numpy as np
from run import Row, median_time

import linpred

DELAYS, SENSORS, DT = (0.3, 0.7, 1.2), (0.05, 0.1), 1e-3


def case(dt=DT):
    rng = np.random.default_rng(4)
    A = rng.standard_normal((4, 4)) * 0.5
    B = rng.standard_normal((4, 3))
    C = rng.standard_normal((2, 4))
    plant = linpred.DelaySystem(A, B, DELAYS, C=C, output_delays=SENSORS)
    K = linpred.lqr_gain(plant, np.eye(4), np.eye(3))
    observer = linpred.ObserverPredictorFeedback(plant, K, dt, observer_poles=[-4.0, -5.0, -6.0, -7.0])
    return plant, K, observer, rng.standard_normal(4)


def rows(quick):
    plant, K, observer, x0 = case()
    state = linpred.PredictorFeedback(plant, K, DT)
    number = 2000 if quick else 20000
    x, y = x0.copy(), plant.C @ x0
    history = state.new_history()
    state_step = median_time(lambda: state.step(0.0, x, history), repeat=5, number=number)
    memory = observer.new_history()
    observer_step = median_time(lambda: observer.step(0.0, y, memory), repeat=5, number=number)
    yield Row("observer controller step, m=3, p=2", observer_step, state_step, "s", "<= 3x",
              "state-feedback step (same case)")
    runs = 1 if quick else 3
    fused = median_time(lambda: linpred.simulate(plant, observer, x0, 5.0), repeat=runs)
    state_run = median_time(lambda: linpred.simulate(plant, state, x0, 5.0), repeat=runs)
    yield Row("simulate 5 s output feedback (5,000 steps)", fused, state_run, "s", "", "state feedback, fused loop")

    plant, K, observer, _ = case(0.01)
    state = linpred.PredictorFeedback(plant, K, 0.01)
    loop = linpred.lifted_loop(plant, observer)
    repeat = 3 if quick else 7
    exact = median_time(lambda: linpred.loop_stability(plant, observer), repeat=repeat)
    yield Row(f"loop_stability, output feedback, dt=0.01 (order {loop.order})", exact,
              median_time(lambda: linpred.loop_stability(plant, state), repeat=repeat), "s", "",
              "loop_stability, state feedback")
    yield Row("loop_stability, output feedback, dt=0.01", exact,
              median_time(lambda: np.linalg.eigvals(linpred.lifted_loop(plant, observer).M), repeat=repeat), "s",
              "", "eigvals of the lifted matrix")
