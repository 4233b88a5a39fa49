"""The predictor laws against the theory: invariants 1-4 of the theory page (docs/theory.md) and closed forms."""

import control
import numpy as np
import pytest
from scipy.linalg import expm

import linpred
from _reference import block_flow, random_plant

DT = 0.01


def future(run, lags):
    """x[:, k + lag] for every k where it exists, channel by channel."""
    return [run.x[:, lag:] for lag in lags]


def test_discrete_predictions_are_the_future_samples(plant, rng):
    """Invariant 1, sampled: P_i(t_k) = x_{k + d_i} at every sample."""
    sys, K = plant
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    run = linpred.simulate(sys, ctrl, rng.standard_normal(sys.n), 3.0, DT,
                           u_history=[0.3 * (i + 1) for i in range(sys.m)])
    steps = np.round(sys.delays / DT).astype(int)
    scale = np.abs(run.x).max()
    for i, ahead in enumerate(future(run, steps)):
        predicted = run.predictions[i][:, :ahead.shape[1]]
        np.testing.assert_allclose(predicted, ahead, rtol=1e-9, atol=1e-9 * scale)


def test_discrete_loop_is_F_plus_GK_after_longest_delay(plant, rng):
    """Invariant 2, sampled: x_{k+1} = (F + G K) x_k once k >= d_m."""
    sys, K = plant
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, DT), rng.standard_normal(sys.n), 2.0, DT,
                           u_history=[lambda theta: np.sin(7 * theta)] * sys.m)
    F, G = block_flow(sys.A, sys.B, DT)
    longest = int(round(sys.delays.max() / DT))
    x = run.x[:, longest:]
    np.testing.assert_allclose((F + G @ K) @ x[:, :-1], x[:, 1:], rtol=1e-10, atol=1e-12 * np.abs(x).max())


def test_discrete_loop_follows_the_sampled_chain(plant, rng):
    """Invariant 3, sampled: with zero history, x_k = F_l^(k - d_l) x_{d_l} between d_l and d_{l+1}."""
    sys, K = plant
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    run = linpred.simulate(sys, ctrl, rng.standard_normal(sys.n), 1.0, DT)
    bounds = np.concatenate([[0], np.round(np.sort(sys.delays) / DT).astype(int)])
    for l, (start, stop) in enumerate(zip(bounds[:-1], bounds[1:])):
        for k in range(start, stop + 1):
            expected = np.linalg.matrix_power(ctrl.chain[l], k - start) @ run.x[:, start]
            np.testing.assert_allclose(run.x[:, k], expected, rtol=1e-10, atol=1e-12)


def test_continuous_first_prediction_is_exact(plant, rng):
    """P_1(t_k) = X(t_k + D_1) exactly: the whole horizon of P_1 is history."""
    sys, K = plant
    ctrl = linpred.PredictorFeedback(sys, K, DT, method="continuous")
    run = linpred.simulate(sys, ctrl, rng.standard_normal(sys.n), 2.0, DT,
                           u_history=[lambda theta: np.cos(5 * theta)] * sys.m)
    first = sys.order[0]
    ahead = future(run, [int(round(sys.delays[first] / DT))])[0]
    np.testing.assert_allclose(run.predictions[first][:, :ahead.shape[1]], ahead, rtol=1e-9,
                               atol=1e-9 * np.abs(run.x).max())


def chain_closed_form(sys, K, x0, t):
    """X(t) of the ideal continuous loop with zero history (invariant 3): e^{A_l (t - D_l)} X(D_l)."""
    order = sys.order
    bounds = np.concatenate([[0.0], sys.delays[order], [np.inf]])
    Al, x, out = sys.A.copy(), np.asarray(x0, float), []
    for l in range(sys.m + 1):
        for s in t[(t >= bounds[l]) & (t < bounds[l + 1])]:
            out.append(expm(Al * (s - bounds[l])) @ x)
        if l < sys.m:
            x = expm(Al * (bounds[l + 1] - bounds[l])) @ x
            Al = Al + np.outer(sys.B[:, order[l]], K[order[l]])
    return np.array(out).T


@pytest.mark.slow
@pytest.mark.parametrize("delays", [[0.4, 0.2, 0.6], [0.3, 0.3, 0.0]], ids=["distinct", "equal-zero"])
def test_continuous_loop_converges_to_chain_closed_form_at_order_one(delays, rng):
    """Invariants 2-3: the sampled continuous law tends to the ideal loop as O(dt)."""
    sys, K = random_plant(rng, 3, delays)
    x0 = rng.standard_normal(3)
    steps = np.array([0.02, 0.01, 0.005, 0.0025])
    errors = []
    for dt in steps:
        run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt, method="continuous"), x0, 1.5, dt)
        exact = chain_closed_form(sys, K, x0, run.t)
        errors.append(np.abs(run.x - exact).max() / np.abs(exact).max())
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 0.9 < order < 1.1, (order, errors)
    assert errors[-1] < 1e-2


def test_equal_delays_reduce_to_single_delay_predictor(rng):
    """Invariant 4: with one common delay, P = e^{AD} x + integral e^{A(D-y)} B u(y) dy (both laws)."""
    D, n, m = 0.3, 3, 2
    sys, K = random_plant(rng, n, [D, D])
    past = rng.standard_normal((m, int(round(D / DT))))
    x = rng.standard_normal(n)
    F, G = block_flow(sys.A, sys.B, DT)
    d = past.shape[1]
    # u_{k-l} is past[:, d - l]; continuous cell of lag l is y in [D - l dt, D - (l-1) dt].
    discrete = np.linalg.matrix_power(F, d) @ x + sum(
        np.linalg.matrix_power(F, l - 1) @ G @ past[:, d - l] for l in range(1, d + 1))
    for method in ("discrete", "continuous"):
        ctrl = linpred.PredictorFeedback(sys, K, DT, method=method)
        history = ctrl.new_history()
        history.fill(past[:, ::-1])  # lag order
        P = ctrl.predict(0.0, x, history)
        np.testing.assert_allclose(P[0], P[1], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P[0], discrete, rtol=1e-10, atol=1e-12)  # ZOH: both laws coincide


def test_all_zero_delays_match_python_control(rng):
    """Invariant 4: no delay, the loop is python-control's ZOH discretization closed with K."""
    sys, K = random_plant(rng, 4, [0.0, 0.0])
    x0 = rng.standard_normal(4)
    plant = control.c2d(control.ss(sys.A, sys.B, np.eye(4), 0), DT, method="zoh")
    closed = control.ss(plant.A + plant.B @ K, plant.B, np.eye(4), 0, DT)
    reference = control.initial_response(closed, np.arange(201) * DT, x0)
    for ctrl in (linpred.PredictorFeedback(sys, K, DT), linpred.PredictorFeedback(sys, K, DT, method="continuous"),
                 linpred.NominalFeedback(K)):
        run = linpred.simulate(sys, ctrl, x0, 2.0, DT)
        np.testing.assert_allclose(run.x, reference.states, rtol=1e-10, atol=1e-12)
    # ... and it approaches the continuous delay-free loop A + B K as dt -> 0.
    fine = linpred.simulate(sys, linpred.NominalFeedback(K), x0, 2.0, 1e-4)
    continuous = control.initial_response(control.ss(sys.A + sys.B @ K, sys.B, np.eye(4), 0), fine.t, x0)
    assert np.abs(fine.x - continuous.states).max() < 1e-3 * np.abs(continuous.states).max()


def gauss_legendre(f, a, b, cells, nodes=8):
    """Integral of the vector function f over [a, b], split into `cells` equal cells."""
    z, w = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(a, b, cells + 1)
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        y = (hi - lo) / 2 * z + (hi + lo) / 2
        total = total + sum(wi * f(yi) for wi, yi in zip(w, y)) * (hi - lo) / 2
    return total


def test_two_inputs_match_paper_explicit_formulas(rng):
    """The paper's explicit two-input predictors, evaluated by quadrature with expm at each node."""
    n, D1, D2, dt = 3, 0.2, 0.5, 0.01
    sys, K = random_plant(rng, n, [D1, D2])
    A, b1, b2 = sys.A, sys.B[:, 0], sys.B[:, 1]
    k1, k2 = K
    A1 = A + np.outer(b1, k1)
    x = rng.standard_normal(n)
    past = rng.standard_normal((2, int(round(D2 / dt))))

    def U(j, theta):  # held input of channel j at time theta < 0 (t = 0)
        return past[j, int(np.floor(theta / dt + 1e-12)) + past.shape[1]]

    D21 = D2 - D1
    cells1, cells21 = int(round(D1 / dt)), int(round(D21 / dt))
    # Integrals split at the cell edges so each piece has a constant input.
    i1 = gauss_legendre(lambda th: expm(A * -th) @ b1 * U(0, th), -D1, 0.0, cells1)
    i2 = gauss_legendre(lambda th: expm(A * (-th - D21)) @ b2 * U(1, th), -D2, -D21, cells1)
    i3 = gauss_legendre(lambda th: expm(A1 * -th) @ b2 * U(1, th), -D21, 0.0, cells21)
    P1 = expm(A * D1) @ x + i1 + i2
    P2 = expm(A1 * D21) @ P1 + i3
    ctrl = linpred.PredictorFeedback(sys, K, dt, method="continuous")
    history = ctrl.new_history()
    history.fill(past[:, ::-1])  # lag order
    P = ctrl.predict(0.0, x, history)
    np.testing.assert_allclose(P[0], P1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(P[1], P2, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ctrl.control(0.0, x, history), [k1 @ P1, k2 @ P2], rtol=1e-10, atol=1e-12)
    # The chain exposed is A_0, A_1, A_2 in ascending-delay order.
    np.testing.assert_allclose(ctrl.chain[1], A1)
    np.testing.assert_allclose(ctrl.chain[2], A + sys.B @ K)


def test_continuous_predictor_matches_ode_integration_for_fractional_delays(rng):
    """Three channels with delays off the grid: the kernel equals a direct ODE solve of the predictor."""
    from scipy.integrate import solve_ivp

    dt = 0.01
    sys, K = random_plant(rng, 3, [0.237, 0.0415, 0.1])
    ctrl = linpred.PredictorFeedback(sys, K, dt, method="continuous")
    past = rng.standard_normal((3, ctrl.history_length))
    history = ctrl.new_history()
    history.fill(past[:, ::-1])  # lag order
    x = rng.standard_normal(3)
    P = ctrl.predict(0.0, x, history)
    order, L = sys.order, ctrl.history_length

    def held(j, y):  # u_j(y, 0) = U_j(y - D_j): sample floor((y - D_j)/dt)
        return past[j, int(np.floor((y - sys.delays[j]) / dt)) + L]

    p, y0 = x.copy(), 0.0
    for c, i in enumerate(order):
        Ac = ctrl.chain[c]
        # Breakpoints: every cell edge of every channel, so the integrand is smooth between them.
        edges = sorted({y0, sys.delays[i]} | {e for j in order[c:] for e in sys.delays[j] - dt * np.arange(L + 1)
                                              if y0 < e < sys.delays[i]})
        for lo, hi in zip(edges[:-1], edges[1:]):
            mid = (lo + hi) / 2
            v = sum(sys.B[:, j] * held(j, mid) for j in order[c:])
            p = solve_ivp(lambda y, q, Ac=Ac, v=v: Ac @ q + v, (lo, hi), p, rtol=1e-12, atol=1e-14,
                          method="DOP853").y[:, -1]
        np.testing.assert_allclose(P[i], p, rtol=1e-9, atol=1e-11)
        y0 = sys.delays[i]


def test_transition_is_chain_product(plant):
    """Phi(D_i, 0) = e^{A_{i-1}(D_i - D_{i-1})} ... e^{A_0 D_1}, exposed per channel in the user's order."""
    sys, K = plant
    ctrl = linpred.PredictorFeedback(sys, K, DT, method="continuous")
    Phi, start = np.eye(sys.n), 0.0
    for c, i in enumerate(sys.order):
        Phi = expm(ctrl.chain[c] * (sys.delays[i] - start)) @ Phi
        start = sys.delays[i]
        np.testing.assert_allclose(ctrl.transition[i], Phi, rtol=1e-10, atol=1e-12)


def test_step_loop_matches_simulate(rng):
    """The real-time API (step + history) produces the same inputs as simulate."""
    sys, K = random_plant(rng, 3, [0.05, 0.12])
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    run = linpred.simulate(sys, ctrl, [1.0, -1.0, 0.5], 0.5, DT)
    history = ctrl.new_history()
    for k in range(run.t.size):
        u = ctrl.step(run.t[k], run.x[:, k], history)
        np.testing.assert_allclose(u, run.u[:, k], rtol=1e-12, atol=1e-14)


def test_unstable_gain_warns_not_raises():
    sys = linpred.DelaySystem([[1.0, 0.0], [0.0, -1.0]], [[1.0], [0.0]], [0.1])
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"spectral abscissa 0\.5"):
        ctrl = linpred.PredictorFeedback(sys, [[-0.5, 0.0]], DT)
    assert ctrl.kernel.shape == (1, 2 + 10)


# --- Floating-point limits: overflow refused, rounding bound warned and checked -------------------------------

@pytest.mark.parametrize("method", ["continuous", "discrete"])
@pytest.mark.parametrize("A, delay, dt, rate, exponent", [
    ([[1.0]], 1e3, 1.0, "1", "1000"),     # the reproducers
    ([[10.0]], 100.0, 1.0, "10", "1000"),
    ([[10.0]], 100.0, 0.01, "10", "1000"),  # a faster sample rate does not help
])
def test_overflowing_horizon_is_refused_with_the_delay_and_growth(A, delay, dt, rate, exponent, method):
    sys = linpred.DelaySystem(A, [[1.0]], [delay])
    with pytest.raises(ValueError, match=rf"delay D_0 = {delay:g} of channel 0 overflows floating point: .*"
                                         rf"exp\({rate} \* {delay:g}\) = exp\({exponent}\).*"
                                         r"exp\(max Re eig\(A\) \* D\) overflows\. Use shorter delays.*"
                                         r"a faster sample rate does not help"):
        linpred.PredictorFeedback(sys, [[-2.0 * A[0][0]]], dt, method=method)


@pytest.mark.filterwarnings("ignore::linpred.errors.UnstableGainWarning")  # eig of this extreme A + B K rounds to 0
def test_overflow_found_only_in_the_kernel_is_refused_too():
    """Growth by non-normality (exp(0) per eigenvalue, a huge Jordan coupling): caught after the computation."""
    sys = linpred.DelaySystem([[0.0, 1e308], [0.0, 0.0]], [[0.0], [1.0]], [10.0])
    with pytest.raises(ValueError, match=r"delay D_0 = 10 of channel 0 overflows floating point"):
        linpred.PredictorFeedback(sys, [[-1e-308, -2.0]], 1.0)


def _exact_scalar_prediction(a, b, D, dt, x, past):
    """P = e^{a D} x + sum_l e^{a (l-1) dt} g u_{k-l}, g = b (e^{a dt} - 1) / a, in long double."""
    a, b, D, dt = (np.longdouble(v) for v in (a, b, D, dt))
    lags = np.arange(past.size, dtype=np.longdouble)
    g = b * np.expm1(a * dt) / a
    return np.exp(a * D) * np.longdouble(x) + np.sum(np.exp(a * lags * dt) * g * past.astype(np.longdouble))


@pytest.mark.parametrize("method", ["continuous", "discrete"])
def test_rounding_bound_holds_against_long_double(method, rng):
    assert np.finfo(np.longdouble).eps < 1e-18, "needs an extended-precision long double"
    a, b, D, dt = 1.0, 1.0, 16.0, 0.25
    ctrl = linpred.PredictorFeedback(linpred.DelaySystem([[a]], [[b]], [D]), [[-2.0]], dt, method=method)
    worst = 0.0
    for trial in range(40):
        past = rng.standard_normal(ctrl.history_length)
        exact_rest = _exact_scalar_prediction(a, b, D, dt, 0.0, past)
        # Half the trials cancel: x chosen so that the prediction is tiny next to the data.
        x = float(-exact_rest / np.exp(np.longdouble(a * D))) if trial % 2 else rng.standard_normal()
        history = linpred.loop.InputHistory.from_samples(past[None, :], state_size=1)
        computed = ctrl.predict(0.0, [x], history)[0, 0]
        exact = _exact_scalar_prediction(a, b, D, dt, x, past)
        data = max(abs(x), np.abs(past).max())
        worst = max(worst, float(abs(np.longdouble(computed) - exact)) / data)
    assert worst <= ctrl.rounding_bound[0]
    assert worst >= ctrl.rounding_bound[0] / 1e4   # the bound is not vacuous


def test_rounding_bound_holds_for_a_non_symmetric_plant(rng):
    """2 states, A = V diag(0.8, -0.3) V^{-1} with V^{-1} exact: exponentials in long double from the eigenvalues."""
    V, Vinv = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[1.0, -1.0], [0.0, 1.0]])
    lam, b = np.array([0.8, -0.3]), np.array([0.0, 1.0])
    A, D, dt = V @ np.diag(lam) @ Vinv, 25.0, 0.5
    sys = linpred.DelaySystem(A, b[:, None], [D])
    with pytest.warns(linpred.errors.ConditioningWarning, match=r"relative error of about"):
        ctrl = linpred.PredictorFeedback(sys, linpred.place_gain(sys, [-1.0, -1.5]), dt)
    Vl, Vil, laml = V.astype(np.longdouble), Vinv.astype(np.longdouble), lam.astype(np.longdouble)

    def expA(t):
        return Vl @ np.diag(np.exp(laml * np.longdouble(t))) @ Vil

    g = Vl @ np.diag(np.expm1(laml * np.longdouble(dt)) / laml) @ Vil @ b.astype(np.longdouble)
    worst = 0.0
    for _ in range(20):
        x, past = rng.standard_normal(2), rng.standard_normal(ctrl.history_length)
        exact = expA(D) @ x.astype(np.longdouble)
        for lag, u in enumerate(past):
            exact = exact + expA(lag * dt) @ g * np.longdouble(u)
        computed = ctrl.predict(0.0, x, linpred.loop.InputHistory.from_samples(past[None, :], state_size=2))[0]
        data = max(np.abs(x).max(), np.abs(past).max())
        worst = max(worst, float(np.abs(computed.astype(np.longdouble) - exact).max()) / data)
    assert worst <= ctrl.rounding_bound[0]


def test_conditioning_warning_just_above_the_threshold_and_not_below():
    sys_above, sys_below = (linpred.DelaySystem([[1.0]], [[1.0]], [D]) for D in (18.0, 17.0))
    with pytest.warns(linpred.errors.ConditioningWarning, match=r"channel 0 \(delay 18\) to a relative error of about "
                                                         r"[\d.e-]+ \(bound; tolerance 1e-06\).*shorter delays"):
        above = linpred.PredictorFeedback(sys_above, [[-2.0]], 0.5)
    assert 1e-6 < above.rounding_bound[0] < 3e-6
    below = linpred.PredictorFeedback(sys_below, [[-2.0]], 0.5)   # RuntimeWarnings and others fail via pytest config
    assert 3e-7 < below.rounding_bound[0] <= 1e-6


def test_float32_sample_period_is_read_as_its_decimal():
    """np.float32(0.1) is 0.10000000149 in float64: 0.2 must still be 2 samples for the discrete method."""
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2])
    ctrl = linpred.PredictorFeedback(sys, [[-1.0, -2.0]], np.float32(0.1))
    reference = linpred.PredictorFeedback(sys, [[-1.0, -2.0]], 0.1)
    assert ctrl.dt == 0.1 and ctrl.history_length == 2
    np.testing.assert_array_equal(ctrl.kernel, reference.kernel)


def test_discrete_method_refusal_shows_the_ratio_in_full():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    with pytest.raises(ValueError,
                       match=r"delay 0 is 0\.2 = 1\.9999\d+ samples of dt=0\.1000001\. Use method='continuous'"):
        linpred.PredictorFeedback(sys, [[-1.0]], 0.1000001)
