"""Known time-varying input delays: schedules, the exact sampled plant, the predictor, the periodic analysis."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import linpred
from linpred.linear.varying import _flows

A2 = np.array([[0.5, 1.0], [0.0, 0.3]])
B2 = np.array([[1.0, 0.0], [0.3, 1.0]])


def _two_channel():
    D1 = linpred.DelaySchedule(lambda t: 0.4 + 0.2 * np.sin(3 * t), 0.6, derivative=lambda t: 0.6 * np.cos(3 * t))
    D2 = linpred.DelaySchedule(lambda t: 0.9 + 0.3 * np.cos(2 * t), 1.2, derivative=lambda t: -0.6 * np.sin(2 * t))
    return linpred.DelaySystem(A2, B2, [D1, D2]), (lambda t: 0.4 + 0.2 * np.sin(3 * t),
                                                  lambda t: 0.9 + 0.3 * np.cos(2 * t))


def _arrival(D, s):
    """phi(s) by bisection on t - D(t) = s (independent of the package's brentq), to 1e-15."""
    lo, hi = max(s, 0.0), max(s, 0.0) + 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mid - D(mid) < s else (lo, mid)
        if hi - lo < 1e-15:
            break
    return 0.5 * (lo + hi)


def _reference(A, B, delays, u, dt, x0, until, first=0):
    """X on [0, until] by solve_ivp (rtol 1e-12) between the switch instants of the held inputs `u` (m, N).

    Column c of `u` is the sample decided at (c + first) dt (a negative `first`: the history before t = 0).
    """
    m = B.shape[1]
    switches = {0.0, until}
    for D in delays:
        for l in range(first, first + u.shape[1] + 1):
            if l * dt >= -D(0.0) - dt and l * dt <= until:
                t = _arrival(D, l * dt) if l * dt > -D(0.0) else 0.0
                if 0 < t < until:
                    switches.add(t)
    edges = sorted(switches)

    def held(t):
        v = np.zeros(m)
        for j, D in enumerate(delays):
            c = int(np.floor((t - D(t)) / dt + 1e-12)) - first
            v[j] = u[j, c] if 0 <= c < u.shape[1] else 0.0
        return v

    pieces, x = [], np.asarray(x0, float)
    for a, b in zip(edges[:-1], edges[1:]):
        v = held(0.5 * (a + b))
        sol = solve_ivp(lambda t, x, v=v: A @ x + B @ v, (a, b), x, rtol=1e-12, atol=1e-14, method="DOP853",
                        dense_output=True)
        pieces.append((a, b, sol.sol))
        x = sol.y[:, -1]

    def state(t):
        for a, b, sol in pieces:
            if a <= t <= b:
                return sol(t)
        raise AssertionError(t)
    return state


# --- schedules ---------------------------------------------------------------------------------------------------

def test_phi_inverts_sigma():
    D = linpred.DelaySchedule(lambda t: 0.4 + 0.2 * np.sin(3 * t), 0.6)
    for s in np.linspace(-0.3, 5.0, 23):
        t = D.phi(s)
        if s >= -0.4:
            assert abs(t - D(t) - s) <= 1e-13
            assert abs(t - _arrival(lambda x: 0.4 + 0.2 * np.sin(3 * x), s)) <= 1e-12


@pytest.mark.parametrize("derivative", [None, lambda t: 1.6 * np.sin(2 * t)])
def test_steep_schedule_refused_naming_the_time(derivative):
    # D' = 1.6 sin 2t >= 1 first at t = arcsin(1 / 1.6) / 2 = 0.3375...
    D = linpred.DelaySchedule(lambda t: 1.0 - 0.8 * np.cos(2 * t), 1.8, derivative=derivative)
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [D])
    named = r"`delays\[0\]` \(schedule of channel 0\): 1 - D'\(t\) must be > 0.*0\.33[78]"
    with pytest.raises(ValueError, match=named):
        linpred.simulate(plant, linpred.NominalFeedback([[-1.0]], dt=0.01), [1.0], T=2.0)
    with pytest.raises(ValueError, match=r"`delays` \(schedule\): 1 - D'\(t\) must be > 0.*0\.33[78]"):
        linpred.PeriodicDelay(lambda t: 1.0 - 0.8 * np.cos(2 * t), np.pi, derivative=derivative)


def test_schedule_checks_name_the_time():
    with pytest.raises(ValueError, match=r"D\(t\) must be >= 0.*D\(0\.250"):
        linpred.PeriodicDelay(lambda t: 0.1 * np.cos(2 * np.pi * t), 1.0)
    with pytest.raises(ValueError, match=r"must be finite.*t = 0\.5"):
        linpred.DelaySchedule(lambda t: np.where(t >= 0.5, np.nan, 0.2), 1.0).check(0.0, 1.0)
    with pytest.raises(ValueError, match=r"D\(period\) = D\(0\)"):
        linpred.PeriodicDelay(lambda t: 0.2 + 0.01 * t, 1.0)
    with pytest.raises(ValueError, match="below its bound 0.5"):
        linpred.DelaySchedule(lambda t: 0.2 + 0.1 * t, 0.5).check(0.0, 5.0)
    with pytest.raises(ValueError, match="vectorized"):
        linpred.DelaySchedule(lambda t: [0.1, 0.2], 0.5).check(0.0, 1.0)
    with pytest.raises(TypeError, match="`delay` must be a callable"):
        linpred.DelaySchedule(0.3, 0.5)


def test_scheduled_plant_refused_by_constant_delay_analyses(tmp_path):
    plant, _ = _two_channel()
    K = -np.eye(2)
    assert plant.time_varying and len(plant.schedules) == 2
    assert not linpred.DelaySystem(A2, B2, [0.4, 0.9]).time_varying
    for call in (lambda: plant.delays, lambda: linpred.delay_margin(plant, K),
                 lambda: linpred.uncompensated_roots(plant, K),
                 lambda: linpred.lifted_loop(plant, linpred.NominalFeedback(K, dt=0.1))):
        with pytest.raises(TypeError, match=r"time-varying input delays \(channels 0, 1"):
            call()
    with pytest.raises(TypeError, match="VaryingPredictorFeedback.*is a predictor on a model with delay schedules"):
        linpred.export_c(linpred.PredictorFeedback(plant, K, 0.1), tmp_path)


def test_batched_flows_match_expm():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    spans = np.array([0.0, 1e-4, 0.01, 0.3, 2.0, 6.0])
    F, G = _flows(A, B, spans)
    for i, tau in enumerate(spans):
        M = np.zeros((5, 5))
        M[:3, :3], M[:3, 3:] = A, B
        E = expm(M * tau)
        assert np.abs(F[i] - E[:3, :3]).max() <= 1e-13 * np.abs(E).max()
        assert np.abs(G[i] - E[:3, 3:]).max() <= 1e-13 * np.abs(E).max()


# --- the exact plant and the predictor ---------------------------------------------------------------------------

def _crossing():
    """A schedule that crosses a constant delay every pi/3 s: the horizons change order."""
    D1 = linpred.DelaySchedule(lambda t: 0.3 + 0.2 * np.sin(3 * t), 0.5)
    return linpred.DelaySystem(A2, B2, [D1, 0.3]), (lambda t: 0.3 + 0.2 * np.sin(3 * t), lambda t: 0.3 + 0 * t)


@pytest.mark.slow
@pytest.mark.parametrize("case, dt, T", [(_two_channel, 0.01, 3.0), (_crossing, 0.02, 4.0)],
                         ids=["issue", "crossing"])
def test_matched_predictions_are_the_state_at_the_arrival_instants(case, dt, T):
    plant, delays = case()
    K = linpred.place_gain(linpred.DelaySystem(A2, B2, [0.4, 0.9]), [-1.0, -1.5])
    ctrl = linpred.PredictorFeedback(plant, K, dt)
    assert type(ctrl).__name__ == "VaryingPredictorFeedback"
    run = linpred.simulate(plant, ctrl, [1.0, -0.5], T=T, u_history=[0.3, lambda theta: np.cos(5 * theta)])
    horizons = np.array([[_arrival(D, k * dt) for k in range(run.t.size)] for D in delays])
    state = _reference(A2, B2, delays, np.hstack([run.u_past[:, ::-1], run.u]), dt, [1.0, -0.5],
                       horizons.max() + 1e-9, first=-run.u_past.shape[1])
    x_ref = np.array([state(t) for t in run.t]).T
    scale = np.abs(x_ref).max()
    assert np.abs(run.x - x_ref).max() <= 1e-9 * scale
    # a prediction reads inputs decided up to phi_i(t_k) - D_j, which the run has for t_k <= T - max D
    decided = run.t <= T - 1.2
    assert decided.sum() > 90
    for i in range(2):
        p_ref = np.array([state(t) for t in horizons[i][decided]]).T
        assert np.abs(run.predictions[i][:, decided] - p_ref).max() <= 1e-8 * scale
    if case is _crossing:  # the order of the horizons changes during the run
        ahead = horizons[0][decided] > horizons[1][decided]
        assert ahead.any() and (~ahead).any()


def test_a_batch_runs_as_its_traces():
    plant, _ = _crossing()
    ctrl = linpred.PredictorFeedback(plant, -np.eye(2), 0.05)
    x0 = np.array([[1.0, -0.5, 0.2], [0.3, 0.8, -1.0]])
    batch = linpred.simulate(plant, ctrl, x0, T=1.0)
    for b in range(3):
        one = linpred.simulate(plant, ctrl, x0[:, b], T=1.0)
        assert np.abs(batch.x[:, b] - one.x).max() <= 1e-12 and np.abs(batch.u[:, b] - one.u).max() <= 1e-12


def test_constant_schedules_reduce_to_the_discrete_predictor():
    # a "schedule" that does not vary, delays of whole samples: the exact sampled-data predictor of constant delays
    A, B = np.array([[0.0, 1.0], [2.0, -1.0]]), np.array([[1.0, 0.0], [0.5, 1.0]])
    K = np.array([[-2.0, -1.0], [-0.5, -3.0]])
    schedules = [linpred.PeriodicDelay(lambda t: 0.3 + 0 * t, 0.5), linpred.PeriodicDelay(lambda t: 0.1 + 0 * t, 0.5)]
    varying = linpred.PredictorFeedback(linpred.DelaySystem(A, B, schedules), K, 0.05)
    constant = linpred.PredictorFeedback(linpred.DelaySystem(A, B, [0.3, 0.1]), K, 0.05)
    L = constant.history_length
    for k in range(varying.phases):
        kernel = varying.kernel_at(k)
        assert np.abs(kernel[:, :constant.kernel.shape[1]] - constant.kernel).max() <= 1e-12
        assert not np.any(kernel[:, 2 + L * 2:])
    # the period map of a constant-delay loop has the spectral radius of its lifted matrix
    plant = linpred.DelaySystem(A, B, [0.32, 0.1])
    from linpred.analysis.sampled.periodic import periodic_stability
    exact = np.abs(np.linalg.eigvals(linpred.lifted_loop(plant, constant).M)).max()
    assert abs(periodic_stability(plant, constant).spectral_radius - exact) <= 1e-10 * exact


def _period_rate(x, N, first):
    """Per-sample growth factor of a run: the dominant root of a 2-term recurrence fitted to x at every N-th sample.

    A periodic loop sampled once per period is a constant linear recurrence; its dominant Floquet mode (or pair)
    outgrows the others, so that y_{q+2} = alpha y_{q+1} + beta y_q holds for it to rounding.
    """
    y = x[first::N]
    alpha, beta = np.linalg.lstsq(np.column_stack([y[1:-1], y[:-2]]), y[2:], rcond=None)[0]
    return np.abs(np.roots([1.0, -alpha, -beta])).max() ** (1.0 / N)


@pytest.mark.slow
def test_period_map_predicts_the_growth_of_a_long_run():
    D = linpred.PeriodicDelay(lambda t: 1.0 + 0.12 * np.sin(2 * np.pi * t), 1.0,
                              derivative=lambda t: 0.24 * np.pi * np.cos(2 * np.pi * t))
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    scheduled = linpred.PredictorFeedback(plant, [[-8.0]], dt=0.01)
    at_mean = linpred.PredictorFeedback(plant.with_delays([1.0]), [[-8.0]], dt=0.01)
    results = []
    for ctrl in (scheduled, at_mean):
        result = linpred.loop_stability(plant, ctrl)
        assert result.method == "periodic"
        run = linpred.simulate(plant, ctrl, [1.0], T=60.0, u_history=[0.5])
        measured = _period_rate(run.x[0], 100, 1500)
        assert abs(np.log(measured) / np.log(result.spectral_radius) - 1) <= 0.01
        results.append((result, measured))
    (scheduled_result, scheduled_rate), (mean_result, mean_rate) = results
    assert scheduled_result.stable and scheduled_rate < 1
    assert not mean_result.stable and mean_rate > 1
    # matched, the scheduled predictor compensates the schedule; constant plant and model at the mean are stable
    assert linpred.loop_stability(plant.with_delays([1.0]), at_mean).stable


# --- nonlinear ---------------------------------------------------------------------------------------------------

def _unicycle_with_schedules():
    from linpred import nonlinear as nl
    from linpred.examples import unicycle

    case = unicycle()
    D1 = linpred.DelaySchedule(lambda t: 0.5 * (1 + 0.3 * np.sin(t)), 0.65, derivative=lambda t: 0.15 * np.cos(t))
    D2 = linpred.DelaySchedule(lambda t: 1.0 * (1 + 0.3 * np.sin(t)), 1.3, derivative=lambda t: 0.3 * np.cos(t))
    return case, nl.NonlinearDelaySystem(case.plant.f, 3, [D1, D2])


def test_nonlinear_predictor_with_schedules_converges_at_rk4_order():
    from linpred import nonlinear as nl

    case, plant = _unicycle_with_schedules()
    dt, k = 0.2, 3
    rng = np.random.default_rng(7)

    def prediction(substeps):
        ctrl = nl.PredictorFeedback(plant, case.kappas, dt, substeps=substeps)
        history = ctrl.new_history(rng_history)
        return ctrl.predict(k * dt, [0.5, -0.3, 0.8], history)

    rng_history = rng.normal(scale=0.5, size=(2, nl.PredictorFeedback(plant, case.kappas, dt).history_length))
    reference = prediction(64)
    substeps = np.array([1, 2, 4, 8])
    errors = np.array([np.abs(prediction(s) - reference).max() for s in substeps])
    order = -np.polyfit(np.log(substeps), np.log(errors), 1)[0]
    assert 3.7 <= order <= 4.3, (errors, order)


def test_nonlinear_predictor_on_a_linear_field_is_the_exact_linear_predictor():
    from linpred import nonlinear as nl

    plant, _ = _two_channel()
    K = linpred.place_gain(linpred.DelaySystem(A2, B2, [0.4, 0.9]), [-1.0, -1.5])
    model = nl.NonlinearDelaySystem(lambda t, x, u: (A2 @ np.asarray(x) + B2 @ np.asarray(u)).tolist(), 2,
                                    list(plant.schedules))
    laws = [lambda t, x, i=i: float(K[i] @ np.asarray(x)) for i in range(2)]
    dt, k = 0.05, 7
    linear = linpred.PredictorFeedback(plant, K, dt)
    nonlinear = nl.PredictorFeedback(model, laws, dt, substeps=8)
    past = np.random.default_rng(2).normal(size=(2, max(linear.history_length, nonlinear.history_length)))
    x = [0.4, -1.0]
    exact = linear.predict(k * dt, x, linear.new_history(past))
    rk4 = nonlinear.predict(k * dt, x, nonlinear.new_history(past))
    assert np.abs(rk4 - exact).max() <= 1e-9 * np.abs(exact).max()
    # the plants too: one step of each from the same held inputs
    held = np.concatenate([past[:, 0], past.T.ravel()])
    exact_step = plant.sampled(dt).advance(k * dt, np.array(x), held)
    rk4_step = model.sampled(dt, substeps=8).advance(k * dt, np.array(x), held)
    assert np.abs(rk4_step - exact_step).max() <= 1e-10 * np.abs(exact_step).max()


def test_checks_cover_each_span_once_and_still_refuse_later_violations():
    calls = []

    def delay(t):
        calls.append(np.size(t))
        return 0.5 + 0.6 * np.maximum(t - 3.0, 0.0) ** 2  # D' = 1.2 (t - 3) reaches 1 at t = 3.8333...

    D = linpred.DelaySchedule(delay, 5.0)
    D.check(0.0, 1.0)
    D.check(0.2, 0.9)  # inside the span checked: no evaluation
    assert len(calls) == 1
    D.check(0.5, 2.0)  # only [1, 2] is new
    assert calls[-1] == 1001
    with pytest.raises(ValueError, match=r"1 - D'\(t\) must be > 0.*near t = 3\.83"):
        D.check(2.0, 5.0)


def test_period_map_of_a_model_and_a_plant_with_different_periods():
    # plant period 0.5 s (50 samples), model period 0.2 s (20 samples): the loop's period is their lcm, 1 s
    plant = linpred.DelaySystem([[0.5]], [[1.0]], [linpred.PeriodicDelay(lambda t: 0.4 + 0.05 * np.sin(4 * np.pi * t),
                                                                         0.5)])
    model = linpred.DelaySystem([[0.5]], [[1.0]], [linpred.PeriodicDelay(lambda t: 0.4 + 0.02 * np.cos(10 * np.pi * t),
                                                                         0.2)])
    ctrl = linpred.PredictorFeedback(model, [[-3.0]], dt=0.01)
    from linpred.analysis.sampled.periodic import period_map
    assert period_map(plant, ctrl).phases == 100
    result = linpred.loop_stability(plant, ctrl)
    run = linpred.simulate(plant, ctrl, [1.0], T=30.0, u_history=[0.2])
    assert abs(np.log(_period_rate(run.x[0], 100, 500)) / np.log(result.spectral_radius) - 1) <= 0.01
    # and on a plant with constant delays
    constant = linpred.loop_stability(plant.with_delays([0.4]), ctrl)
    run = linpred.simulate(plant.with_delays([0.4]), ctrl, [1.0], T=30.0, u_history=[0.2])
    assert abs(np.log(_period_rate(run.x[0], 20, 500)) / np.log(constant.spectral_radius) - 1) <= 0.01


def test_arrivals_of_channels_with_different_periods_repeat_with_their_own_period():
    # joint period 1 s (100 samples); each channel's instants repeat with its own period (0.5 s, 0.2 s)
    from linpred.linear.varying import channel_arrivals

    a = linpred.PeriodicDelay(lambda t: 0.4 + 0.05 * np.sin(4 * np.pi * t), 0.5)
    b = linpred.PeriodicDelay(lambda t: 0.3 + 0.02 * np.cos(10 * np.pi * t), 0.2)
    arrivals, phases = channel_arrivals(linpred.DelaySystem(np.eye(2), np.eye(2), [a, b]), 0.01)
    assert phases == 100
    for l in (30, 130, 250, 377):
        assert abs(arrivals[0].instant(l) - a.phi(l * 0.01)) <= 1e-12
        assert abs(arrivals[1].instant(l) - b.phi(l * 0.01)) <= 1e-12
