"""Property tests: the invariants of the theory page (docs/theory.md) over random plants, delays, gains and histories.

Every example draws a seeded random plant (n = 1..4 states, m = 1..3 inputs,
generic hence controllable B), its LQR gain (``u = K x``), delays (unsorted,
equal, zero and, for the continuous law, off the sample grid) and an input
history of the form ``U_j(theta) = a_j cos(w_j theta)``. The references are
independent of the simulator: scipy block exponentials of the plant, a
piecewise-exact integration of the recorded held inputs between samples, and
python-control's sampled delay-free loop. Run time is bounded by the
hypothesis profile "ci" (tests/conftest.py).
"""

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import linpred
import linpred.nonlinear as nl
from _reference import block_flow, linear_as_nonlinear

DT = 0.1
settings_here = settings(suppress_health_check=[HealthCheck.too_slow])


def _plant(seed, n, delays):
    rng = np.random.default_rng(seed)
    m = len(delays)
    sys = linpred.DelaySystem(rng.standard_normal((n, n)) * 0.8, rng.standard_normal((n, m)), delays)
    return sys, linpred.lqr_gain(sys, np.eye(n), np.eye(m)), rng


def _history(rng, m):
    """Per channel ``theta -> a cos(w theta)``, and the same as a function of the sample index ``l < 0``."""
    a, w = rng.uniform(-1, 1, m), rng.uniform(0, 3, m)
    return [lambda theta, a=a[j], w=w[j]: a * np.cos(w * theta) for j in range(m)]


@st.composite
def cases(draw, *, on_grid, equal=False, m=None):
    """``(seed, n, delays)``: delays in samples of DT, whole (`on_grid`) or with fractions of a sample."""
    n = draw(st.integers(1, 4))
    m = m or draw(st.integers(1, 3))
    whole = st.integers(0, 5)
    step = whole if on_grid else st.builds(lambda d, r: d + r, whole, st.sampled_from([0.0, 0.25, 0.5, 0.37, 0.9]))
    samples = [draw(step)] * m if equal else draw(st.lists(step, min_size=m, max_size=m))
    return draw(st.integers(0, 2**32 - 1)), n, [DT * s for s in samples]


def _held_input(run, history, j, index):
    """Input of channel j held on ``[index dt, (index + 1) dt)``: the run's or the history's."""
    return run.u[j, index] if index >= 0 else history[j](index * run.dt)


def exact_state(sys, run, history, t):
    """``X(t)`` between samples: integrate the recorded held, delayed inputs exactly from the last sample."""
    dt = run.dt
    k = int(np.floor(t / dt + 1e-9))
    x, start = run.x[:, k].copy(), k * dt
    switches = {start + ((D / dt - np.floor(D / dt)) % 1.0) * dt for D in sys.delays}
    stops = sorted(s for s in switches if start + 1e-12 < s < t - 1e-12) + [t]
    for stop in stops:
        if stop - start <= 1e-12:
            continue
        middle = 0.5 * (start + stop)
        u = [_held_input(run, history, j, int(np.floor((middle - D) / dt))) for j, D in enumerate(sys.delays)]
        F, G = block_flow(sys.A, sys.B, stop - start)
        x, start = F @ x + G @ np.asarray(u), stop
    return x


def _scale(run):
    return 1.0 + np.abs(run.x).max()


@pytest.mark.slow
@settings_here
@given(cases(on_grid=True))
def test_discrete_predictions_are_the_future_samples(case):
    """Discrete law: P_i(t_k) = x_{k + d_i} at every sample, and x_{k+1} = (F + G K) x_k after d_m steps."""
    seed, n, delays = case
    sys, K, rng = _plant(seed, n, delays)
    history = _history(rng, sys.m)
    d = np.rint(np.asarray(delays) / DT).astype(int)
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, DT), rng.standard_normal(n), (d.max() + 15) * DT,
                           DT, u_history=history)
    N = run.t.size - 1
    for i in range(sys.m):
        np.testing.assert_allclose(run.predictions[i][:, :N + 1 - d[i]], run.x[:, d[i]:], rtol=0,
                                   atol=1e-10 * _scale(run))
    F, G = block_flow(sys.A, sys.B, DT)
    tail = run.x[:, d.max():]
    np.testing.assert_allclose(tail[:, 1:], (F + G @ K) @ tail[:, :-1], rtol=0, atol=1e-10 * _scale(run))


@pytest.mark.slow
@settings_here
@given(cases(on_grid=False))
def test_continuous_first_prediction_is_the_state_one_delay_ahead(case):
    """Continuous law: P_1(t_k) = X(t_k + D_1) exactly, also for D_1 off the sample grid."""
    seed, n, delays = case
    sys, K, rng = _plant(seed, n, delays)
    history = _history(rng, sys.m)
    ctrl = linpred.PredictorFeedback(sys, K, DT, method="continuous")
    T = max(delays) + 1.0
    run = linpred.simulate(sys, ctrl, rng.standard_normal(n), T, DT, u_history=history)
    first = sys.order[0]
    D1 = sys.delays[first]
    for k in range(0, run.t.size, 3):
        if run.t[k] + D1 <= run.t[-1]:
            np.testing.assert_allclose(run.predictions[first][:, k], exact_state(sys, run, history, run.t[k] + D1),
                                       rtol=0, atol=1e-10 * _scale(run))


@pytest.mark.slow
@settings_here
@given(cases(on_grid=False, equal=True))
def test_equal_delays_reduce_to_the_single_delay_predictor(case):
    """Equal delays: every channel's prediction is the single-delay one, e^{AD} x + integral, = X(t_k + D)."""
    seed, n, delays = case
    sys, K, rng = _plant(seed, n, delays)
    history = _history(rng, sys.m)
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, DT, method="continuous"), rng.standard_normal(n),
                           delays[0] + 1.0, DT, u_history=history)
    for k in range(0, run.t.size, 4):
        if run.t[k] + delays[0] <= run.t[-1]:
            expected = exact_state(sys, run, history, run.t[k] + delays[0])
            for i in range(sys.m):
                np.testing.assert_allclose(run.predictions[i][:, k], expected, rtol=0, atol=1e-10 * _scale(run))


@settings_here
@given(st.one_of(cases(on_grid=True, m=1), cases(on_grid=True, equal=True)))
def test_one_delay_on_the_grid_makes_both_laws_the_same_loop(case):
    """m = 1 (or equal delays) on the grid: both laws predict x_{k+d} exactly, so the loops coincide."""
    seed, n, delays = case
    sys, K, rng = _plant(seed, n, delays)
    history, x0 = _history(rng, sys.m), rng.standard_normal(n)
    T = max(delays) + 1.5
    runs = [linpred.simulate(sys, linpred.PredictorFeedback(sys, K, DT, method=method), x0, T, DT, u_history=history)
            for method in ("discrete", "continuous")]
    np.testing.assert_allclose(runs[1].x, runs[0].x, rtol=0, atol=1e-10 * _scale(runs[0]))
    np.testing.assert_allclose(runs[1].predictions, runs[0].predictions, rtol=0, atol=1e-10 * _scale(runs[0]))


@settings_here
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 3), st.sampled_from(["discrete", "continuous"]))
def test_zero_delays_match_python_control(seed, n, m, method):
    """All delays zero: the predictor is K x and the loop is python-control's c2d (zoh) + feedback."""
    sys, K, rng = _plant(seed, n, [0.0] * m)
    x0 = rng.standard_normal(n)
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, DT, method=method), x0, 3.0, DT)
    sampled = control.c2d(control.ss(sys.A, sys.B, np.eye(n), np.zeros((n, m))), DT, method="zoh")
    loop = control.feedback(sampled, control.ss([], [], [], K, DT), sign=1)
    reference = control.initial_response(loop, T=run.t, X0=x0).states
    np.testing.assert_allclose(run.x, reference, rtol=0, atol=1e-10 * _scale(run))
    np.testing.assert_allclose(run.predictions, np.broadcast_to(run.x, (m, n, run.t.size)), rtol=0, atol=1e-12)


# The coarsest step is coarse on purpose (the order is fitted over dt, 2 dt, 4 dt); its estimate may pass 1e-6.
@pytest.mark.filterwarnings("ignore::linpred.errors.IntegrationAccuracyWarning")
@settings(settings_here, max_examples=max(3, settings().max_examples // 4))
@given(st.one_of(cases(on_grid=False, m=1), cases(on_grid=False, equal=True)))
def test_nonlinear_module_on_a_linear_plant_converges_to_the_linear_predictor(case):
    """Linear f, one delay (or equal delays): the nonlinear loop (RK4, order 4) tends to the exact linear one.

    Both predictors are exact for a single delay, so the only difference is
    RK4's global error, O(h^4) with h = dt: halving dt must divide the error
    by about 16. We ask for at least 8 (order >= 3), unless the error is
    already at rounding level (1e-11 relative).
    """
    seed, n, delays = case
    sys, K, rng = _plant(seed, n, [round(d, 1) for d in delays])  # on the grids of both step sizes
    history, x0 = _history(rng, sys.m), rng.standard_normal(n)
    T = max(sys.delays) + 1.0
    errors = []
    for dt in (0.05, 0.025):
        linear = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt, method="continuous"), x0, T, dt,
                                  u_history=history)
        plant, laws = linear_as_nonlinear(sys, K)
        nonlinear = linpred.simulate(plant, nl.PredictorFeedback(plant, laws, dt), x0, T, dt, u_history=history)
        assert nonlinear.success
        errors.append(max(np.abs(nonlinear.x - linear.x).max(),
                          np.abs(nonlinear.predictions - linear.predictions).max()) / _scale(linear))
    assert errors[1] <= errors[0] / 8 or errors[1] < 1e-11, errors
    assert errors[0] < 1e-4, errors  # (h |A + B K|)^4 / 120 per unit time: h = 0.05 and |A + B K| ~ a few


def test_exact_state_reference_is_itself_exact():
    """The reference integrator against a closed form: x' = u(t - D), u = 1 before and after 0 -> x(t) = x0 + t."""
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.25])
    run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [2.0], 1.0, DT, u_history=[1.0])
    history = [lambda theta: 1.0]
    assert exact_state(sys, run, history, 0.37) == pytest.approx([2.0 + 0.25], abs=1e-14)  # input 1 until 0.25
