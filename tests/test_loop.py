"""The lifted sampled loop: realization, spectrum and errors, against simulation and independent constructions."""


import control
import numpy as np
import pytest

import linpred
from linpred.exact import loop as loop_module
from _reference import block_flow, fitted_rate, history_callables, padded_matrix, random_plant


def loops(rng):
    """(plant, controller) pairs: matched and mismatched, both methods and the nominal law, fractional delays."""
    model, K = random_plant(rng, 3, [0.2, 0.4])
    A_error = model.A + 0.05 * rng.standard_normal((3, 3))
    slower = linpred.DelaySystem(A_error, model.B, [0.23, 0.37])  # fractional in samples of 0.1
    return {
        "discrete-matched": (model, linpred.PredictorFeedback(model, K, 0.1)),
        "discrete-mismatched": (slower, linpred.PredictorFeedback(model, K, 0.1)),
        "continuous-mismatched": (slower, linpred.PredictorFeedback(model, K, 0.1, method="continuous")),
        "continuous-fractional-model": (model.with_delays([0.3, 0.0]),
                                        linpred.PredictorFeedback(model.with_delays([0.25, 0.15]), K, 0.1,
                                                                  method="continuous")),
        "nominal": (slower, linpred.NominalFeedback(K, dt=0.1)),
    }


CASES = list(loops(np.random.default_rng(0)))


@pytest.mark.parametrize("name", CASES)
def test_forced_response_equals_simulate(name, rng):
    plant, ctrl = loops(np.random.default_rng(0))[name]
    dt = 0.1
    loop = linpred.lifted_loop(plant, ctrl)
    x0 = rng.standard_normal(plant.n)
    history = rng.standard_normal((plant.m, int(loop.lags.max()) + 2))  # extra lags are never read
    run = linpred.simulate(plant, ctrl, x0, 4.0, dt, u_history=history_callables(history, dt))
    ss = linpred.closed_loop(plant, ctrl)
    steps = run.t.size
    response = control.forced_response(ss, np.arange(steps) * dt, np.zeros((plant.m, steps)),
                                       X0=loop.state(x0, history))
    scale = np.abs(run.x).max()
    assert np.allclose(response.outputs[:plant.n], run.x, rtol=0, atol=1e-10 * scale)
    assert np.allclose(response.outputs[plant.n:], run.u, rtol=0, atol=1e-10 * scale)


@pytest.mark.parametrize("name", ["discrete-mismatched", "nominal"])
def test_disturbance_response_equals_simulate(name, rng):
    plant, ctrl = loops(np.random.default_rng(0))[name]
    dt, steps = 0.1, 41
    d = rng.standard_normal((plant.m, steps))
    x0 = rng.standard_normal(plant.n)
    run = linpred.simulate(plant, ctrl, x0, (steps - 1) * dt, dt, disturbance=d)
    response = control.forced_response(linpred.closed_loop(plant, ctrl), run.t, d,
                                       X0=linpred.lifted_loop(plant, ctrl).state(x0))
    scale = np.abs(run.x).max()
    assert np.allclose(response.outputs[:plant.n], run.x, rtol=0, atol=1e-10 * scale)


def test_disturbance_without_delays_is_the_delay_free_sampled_loop(rng):
    sys, K = random_plant(rng, 3, [0.0, 0.0])
    dt, steps = 0.1, 30
    F, G = block_flow(sys.A, sys.B, dt)
    d = rng.standard_normal((2, steps))
    x0 = rng.standard_normal(3)
    reference = control.forced_response(control.ss(F + G @ K, G, np.eye(3), 0, dt), np.arange(steps) * dt, d, X0=x0)
    for ctrl in (linpred.NominalFeedback(K, dt=dt), linpred.PredictorFeedback(sys, K, dt)):
        loop = linpred.closed_loop(sys, ctrl)
        assert loop.nstates == 3  # no delay, no memory
        response = control.forced_response(loop, np.arange(steps) * dt, d, X0=x0)
        assert np.allclose(response.outputs[:3], reference.outputs, atol=1e-12)
        assert np.allclose(response.outputs[3:], K @ reference.outputs, atol=1e-12)


@pytest.mark.parametrize("name", CASES)
def test_spectrum_equals_padded_lifted_matrix(name):
    plant, ctrl = loops(np.random.default_rng(0))[name]
    result = linpred.loop_stability(plant, ctrl, count=5)
    dense = np.linalg.eigvals(padded_matrix(plant, ctrl, 0.1))
    radius = np.abs(dense).max()
    assert abs(result.spectral_radius - radius) <= 1e-10 * radius
    assert result.rate == pytest.approx(np.log(radius) / 0.1, rel=1e-10)
    top = dense[np.argsort(-np.abs(dense))][:4]
    for mode in result.modes[np.abs(result.modes) > 0.1 * radius][:4]:  # not the nilpotent cluster of a match
        assert np.abs(top - mode).min() <= 1e-9 * radius


def test_minimal_state_sizes():
    model = linpred.DelaySystem(np.zeros((2, 2)), np.eye(2), [0.2, 0.5])
    ctrl = linpred.PredictorFeedback(model, -np.eye(2), 0.1)
    assert list(linpred.lifted_loop(model, ctrl).lags) == [2, 5]  # not L = 5 for both
    plant = model.with_delays([0.35, 0.3])  # channel 0 reaches 4 lags (3.5 cells); channel 1: the controller's 5
    loop = linpred.lifted_loop(plant, ctrl)
    assert list(loop.lags) == [4, 5]
    assert np.allclose(loop.window[loop.offsets[0]:loop.offsets[0] + 4], [0.1, 0.1, 0.1, 0.05])
    # Channel 1's plant window has 3 cells but the controller reads 5: Gamma_2 integrates its 0.5 s of memory.
    assert np.allclose(loop.window[loop.offsets[1]:], [0.1] * 5) and np.allclose(loop.memory, [0.35, 0.5])


def test_matched_discrete_spectrum_is_that_of_F_plus_GK(rng):
    sys, K = random_plant(rng, 3, [0.2, 0.1, 0.3])
    dt = 0.1
    ctrl = linpred.PredictorFeedback(sys, K, dt)
    loop = linpred.lifted_loop(sys, ctrl)
    F, G = block_flow(sys.A, sys.B, dt)
    target = np.linalg.eigvals(F + G @ K)
    found = np.linalg.eigvals(loop.M)
    big = found[np.argsort(-np.abs(found))][:3]
    assert np.allclose(np.sort_complex(big), np.sort_complex(target), atol=1e-9)
    # The rest is nilpotent: after d_m steps the state obeys x_{k+1} = (F + G K) x_k exactly.
    Cx = loop.C[:sys.n]
    power = np.linalg.matrix_power(loop.M, 3)
    assert np.allclose(Cx @ loop.M @ power, (F + G @ K) @ Cx @ power, atol=1e-12)


@pytest.mark.parametrize("scale", [1.3, 3.5])
def test_rate_matches_long_simulation(scale):
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.05)
    plant = sys.with_delays([0.3 * scale])
    result = linpred.loop_stability(plant, ctrl)
    run = linpred.simulate(plant, ctrl, [1.0], 60.0, 0.05)
    assert result.stable == (result.rate < 0)
    assert fitted_rate(run) == pytest.approx(result.rate, rel=0.02, abs=2e-3)
    assert (scale > 3) == (not result.stable)  # both signs occur among the cases


def test_controller_statespace_reproduces_the_controller(rng):
    sys, K = random_plant(rng, 3, [0.2, 0.3])
    ctrl = linpred.PredictorFeedback(sys, K, 0.1, method="continuous")
    inner = linpred.exact.controller_statespace(ctrl)
    xs = rng.standard_normal((sys.n, 12))
    history = ctrl.new_history()
    expected = np.column_stack([ctrl.step(0.1 * k, x, history) for k, x in enumerate(xs.T)])
    response = control.forced_response(inner, np.arange(12) * 0.1, xs)
    assert np.allclose(control.poles(ctrl.to_statespace()), control.poles(inner))
    assert np.allclose(response.outputs, expected, atol=1e-12)


def test_controller_poles_approach_the_internal_roots_of_the_continuous_law():
    # The pitfall of the theory page (docs/theory.md): a = b = D = 1, K = -2 has internal roots at 0.0751 +- 4.927i.
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    target = 0.0751 + 4.927j
    nearest = []
    for dt in (0.01, 0.005):
        ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt, method="continuous")
        s = np.log(control.poles(linpred.exact.controller_statespace(ctrl)).astype(complex)) / dt
        nearest.append(s[np.argmin(np.abs(s - target))])
    assert np.abs(nearest[1] - target) < 0.02  # unstable inside the controller: Re s > 0 ...
    assert nearest[1].real > 0
    assert abs(2 * nearest[1] - nearest[0] - target) < 2e-3  # ... and first order in dt (Richardson)


def test_bad_input():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    wide = linpred.DelaySystem(np.eye(2), np.eye(2), [0.3, 0.3])
    with pytest.raises(ValueError, match=r"built for n=1 states and m=1 inputs; `plant` has n=2, m=2"):
        linpred.closed_loop(wide, ctrl)
    with pytest.raises(ValueError, match=r"no sample period \(dt=None\).*NominalFeedback\(K, dt=0.01\)"):
        linpred.loop_stability(sys, linpred.NominalFeedback([[-2.0]]))
    with pytest.raises(TypeError, match=r"takes 2 positional arguments but 3 were given"):
        linpred.loop_stability(sys, ctrl, 0.05)  # no `dt` argument: the controller's own
    nonlinear = linpred.nonlinear.NominalFeedback([lambda t, x: -x[0]])
    with pytest.raises(TypeError, match=r"exact loop analysis is for linear plants"):
        linpred.closed_loop(sys, nonlinear)
    with pytest.raises(TypeError, match=r"`plant` must be a linpred.DelaySystem; found StateSpace"):
        linpred.loop_stability(control.ss(1, 1, 1, 0), ctrl)
    with pytest.raises(TypeError, match=r"`count` must be a positive integer"):
        linpred.loop_stability(sys, ctrl, count=2.5)
    with pytest.raises(ValueError, match=r"no sample period"):
        linpred.exact.controller_statespace(linpred.NominalFeedback([[-2.0]]))


def gamma2(run, delays):
    """Gamma_2 at every sample of a run: |x|^2 plus the exact energy of the held inputs in each window."""
    from linpred.analysis.runs.decay import input_energy
    return np.sum(run.x ** 2, axis=0) + input_energy(run.u, run.u_past, run.dt, delays)


@pytest.mark.parametrize("method", ["discrete", "continuous"])
def test_worst_case_is_attained_by_its_maximizer(method, rng):
    model, K = random_plant(rng, 2, [0.2, 0.3])
    plant = model.with_delays([0.25, 0.3]) if method == "continuous" else model  # fractional plant delay
    ctrl = linpred.PredictorFeedback(model, K, 0.1, method=method)
    worst = linpred.worst_case_decay(plant, ctrl, 1.5)
    assert worst.ratio[0] == 1.0
    for k in (2, 6, 15):
        history = worst.u_history[k]
        run = linpred.simulate(plant, ctrl, worst.x0[k], 1.5, 0.1, u_history=history_callables(history, 0.1))
        gamma = gamma2(run, plant.delays)
        assert gamma[0] == pytest.approx(1.0, rel=1e-10)  # the maximizer is normalized
        assert gamma[k] / gamma[0] == pytest.approx(worst.ratio[k], rel=1e-9)


def test_random_initial_data_never_exceed_the_worst_case(rng):
    model, K = random_plant(rng, 3, [0.2, 0.1, 0.3])
    plant = linpred.DelaySystem(model.A * 1.05, model.B, [0.25, 0.1, 0.34])
    ctrl = linpred.PredictorFeedback(model, K, 0.1)
    worst = linpred.worst_case_decay(plant, ctrl, 3.0)
    loop = linpred.lifted_loop(plant, ctrl)
    weight = np.where(loop.window > 0, loop.window, loop.dt)
    Z = rng.standard_normal((loop.M.shape[0], 200))
    start = weight @ Z ** 2
    best = np.zeros(worst.t.size)
    for k in range(worst.t.size):
        best[k] = np.max(weight @ Z ** 2 / start)
        Z = loop.M @ Z
    assert best[0] == pytest.approx(1.0)
    assert np.all(best <= worst.ratio * (1 + 1e-10))
    assert np.all(worst.ratio <= worst.mu * np.exp(-worst.rate * worst.t) * (1 + 1e-12))
    assert np.isclose(worst.ratio * np.exp(worst.rate * worst.t), worst.mu, rtol=1e-12).any()  # tight
    assert worst.rate == pytest.approx(-2 * linpred.loop_stability(plant, ctrl).rate, rel=1e-12)


def test_certificate_bounds_the_exact_worst_case(rng):
    # The certificate bounds the continuous-time loop; the continuous law at small dt is within O(dt) of it.
    sys, K = random_plant(rng, 2, [0.2, 0.3])
    ctrl = linpred.PredictorFeedback(sys, K, 0.02, method="continuous")
    worst = linpred.worst_case_decay(sys, ctrl, 4.0)
    certificate = linpred.decay_certificate(sys, K)
    assert np.all(worst.ratio <= certificate.bound(worst.t, 1.0))
    assert worst.ratio.max() > 1  # a transient the certificate must cover


@pytest.mark.parametrize("name", CASES)
def test_characteristic_matrix_carries_the_spectrum(name, rng):
    plant, ctrl = loops(np.random.default_rng(0))[name]
    loop = linpred.lifted_loop(plant, ctrl)
    T = loop.characteristic_coefficients()
    for z in rng.standard_normal(3) + 1j * rng.standard_normal(3):
        Tz = np.tensordot(z ** -np.arange(T.shape[0]), T, axes=1)
        Tz[:plant.n, :plant.n] += z * np.eye(plant.n)
        expected = np.linalg.det(z * np.eye(loop.M.shape[0]) - loop.M)
        assert z ** int(loop.lags.sum()) * np.linalg.det(Tz) == pytest.approx(expected, rel=1e-9)


def test_outside_count_equals_dense_count(rng):
    from linpred.analysis.sampled.stability import outside_count
    model, K = random_plant(rng, 3, [0.3, 0.5, 0.2])
    ctrl = linpred.PredictorFeedback(model, K, 0.02)
    for scale in (0.6, 1.0, 1.15, 1.4, 2.0):
        loop = linpred.lifted_loop(model.with_delays(model.delays * scale), ctrl)
        moduli = np.abs(np.linalg.eigvals(loop.M))
        for radius in (1.0, 0.9):
            gap = np.abs(moduli - radius).min()
            count = outside_count(loop, radius)
            if count is None:
                assert gap < 0.02  # unresolved only with an eigenvalue close to the circle
            else:
                assert count == np.sum(moduli > radius)
    assert outside_count(loop, 1.0, max_points=64) is None  # too few points to resolve: says so


def test_worst_case_integrates_over_the_memory_the_controller_reads(rng):
    # Model delays longer than the plant's: the controller reads inputs older than the plant's window, so the
    # plant's Gamma_2 has an infinite supremum (x0 = 0, only such an input nonzero). Gamma_2 then integrates each
    # channel over the loop's memory, and the maximizer attains the ratio in that functional, by simulation.
    model, K = random_plant(rng, 2, [0.3, 0.4])
    plant = model.with_delays([0.15, 0.4])
    ctrl = linpred.PredictorFeedback(model, K, 0.1)
    loop = linpred.lifted_loop(plant, ctrl)
    assert list(loop.lags) == [3, 4] and np.allclose(loop.memory, [0.3, 0.4])
    worst = linpred.worst_case_decay(plant, ctrl, 1.0)
    assert np.allclose(worst.memory, [0.3, 0.4]) and "channel(s) [0]" in worst.summary and "0.3 s" in worst.summary
    for k in (2, 7):  # early samples still read the initial history
        run = linpred.simulate(plant, ctrl, worst.x0[k], 1.0, 0.1, u_history=history_callables(worst.u_history[k], 0.1))
        gamma = gamma2(run, worst.memory)
        assert gamma[0] == pytest.approx(1.0, rel=1e-10)
        assert gamma[k] / gamma[0] == pytest.approx(worst.ratio[k], rel=1e-9)
    # With the plant's own window the same data would not be normalized: the old input is invisible to it.
    lone = np.zeros_like(worst.u_history[0])
    lone[0, 2] = 1.0  # u_{-3} of channel 0: outside the plant's 0.15 s window, read by the controller
    run = linpred.simulate(plant, ctrl, [0.0, 0.0], 1.0, 0.1, u_history=history_callables(lone, 0.1))
    assert gamma2(run, plant.delays)[0] == 0 and gamma2(run, plant.delays)[1] > 0  # the plant's ratio: infinite


def test_refine_mode_converges_to_the_dense_eigenvalues(rng):
    from linpred.analysis.sampled.stability import refine_mode
    plant, ctrl = loops(np.random.default_rng(0))["continuous-mismatched"]
    loop = linpred.lifted_loop(plant, ctrl)
    dense = np.linalg.eigvals(loop.M)
    for mode in dense[np.argsort(-np.abs(dense))][:4]:
        found = refine_mode(loop, mode * (1 + 1e-3 * (1 + 1j)))
        assert abs(found - mode) <= 1e-11 * abs(mode)


def test_internal_controller_poles_cancel_in_the_exact_loop():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], 0.02)
    assert np.abs(control.poles(linpred.exact.controller_statespace(ctrl))).max() > 1  # unstable inside ...
    F, G = np.exp(0.02), np.expm1(0.02)
    assert linpred.loop_stability(sys, ctrl).spectral_radius == pytest.approx(F - 2 * G, rel=1e-10)  # ... not in loop


def long_delay_loops(rng):
    """Loops of order above 100 (dt = 0.01): matched, mismatched in A and delays (fractional), stable and not."""
    model, K = random_plant(rng, 3, [0.4, 0.7])
    ctrl = linpred.PredictorFeedback(model, K, 0.01)
    cases = [(model, ctrl), (model.with_delays([0.423, 0.737]), ctrl),
             (linpred.DelaySystem(model.A * 1.05, model.B, [0.381, 0.7]), ctrl),
             (model.with_delays([0.4, 1.8]), ctrl),
             (model.with_delays([0.434, 0.75]), linpred.PredictorFeedback(model, K, 0.01, method="continuous")),
             (model.with_delays([0.41, 0.72]), linpred.NominalFeedback(K, dt=0.01))]
    return cases


@pytest.mark.parametrize("share", [0.4, np.inf], ids=["budget", "no-budget"])
def test_certified_spectrum_equals_dense_eigenvalues(rng, monkeypatch, share):
    from linpred.analysis.sampled import stability
    monkeypatch.setattr(stability, "_SHARE", share)  # no-budget: the certified path is taken wherever it decides
    methods, verdicts = [], set()
    for plant, ctrl in long_delay_loops(rng):
        result = linpred.loop_stability(plant, ctrl, count=6)
        dense = np.linalg.eigvals(linpred.lifted_loop(plant, ctrl).M)
        dense = dense[np.argsort(-np.abs(dense))]
        radius = np.abs(dense[0])
        assert abs(result.spectral_radius - radius) <= 1e-10 * radius
        for k, mode in enumerate(result.modes):  # each mode is the k-th largest eigenvalue
            assert abs(abs(mode) - abs(dense[k])) <= 1e-10 * radius
            assert np.abs(dense - mode).min() <= 1e-9 * radius
        above = dense[np.abs(dense) > result.certified_radius * (1 + 1e-9)]  # the promise: all of them in `modes`
        assert above.size <= len(result.modes)
        assert all(np.abs(result.modes - z).min() <= 1e-9 * radius for z in above)
        if result.method == "certified" and result.certified_radius < np.abs(result.modes).min():
            assert above.size == len(result.modes)  # a circle below the modes: exactly they are above it
        methods.append(result.method)
        verdicts.add(result.stable)
    # Mismatched: the fast path, both verdicts. (Matched, the zero eigenvalue is a Jordan block of order ~70:
    # rounding spreads it on a circle of radius ~eps^(1/70) ~ 0.6 for LAPACK and det T alike; either method.)
    assert verdicts == {True, False}
    if share == np.inf:
        assert set(methods[1:]) == {"certified"}


def test_missed_dominant_mode_falls_back_to_dense(rng, monkeypatch):
    from linpred.analysis.sampled import stability
    plant, ctrl = long_delay_loops(rng)[1]
    dense = np.abs(np.linalg.eigvals(linpred.lifted_loop(plant, ctrl).M)).max()
    seeds = stability.Engine.seeds
    monkeypatch.setattr(stability, "_SHARE", np.inf)  # the certified path is tried whatever it costs
    monkeypatch.setattr(stability.Engine, "seeds", lambda *args: (lambda z: z[np.abs(z) < np.abs(z).max() * 0.995])(
        seeds(*args)))  # the candidates miss the dominant modes
    result = linpred.loop_stability(plant, ctrl)
    assert result.method == "dense"  # the count outside the circle caught the miss
    assert abs(result.spectral_radius - dense) <= 1e-12 * dense


def test_mode_on_the_unit_circle_is_left_to_the_dense_spectrum():
    # x0' = u0(t - 1.2), x1' = -x1 + u1(t - 0.9) and u0 = 0: z = 1 is an eigenvalue exactly.
    plant = linpred.DelaySystem(np.diag([0.0, -1.0]), np.eye(2), [1.2, 0.9])
    with pytest.warns(linpred.errors.UnstableGainWarning, match="not Hurwitz"):
        ctrl = linpred.PredictorFeedback(plant, [[0.0, 0.0], [0.0, -1.0]], 0.01)
    result = linpred.loop_stability(plant, ctrl)
    assert result.method == "dense" and result.order > 200
    assert result.spectral_radius == pytest.approx(1.0, abs=1e-12)


def test_lifted_order_is_capped_with_a_clear_error():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    nominal = linpred.NominalFeedback([[-2.0]], dt=1e-5)
    size = 1 + int(np.ceil(0.3 / 1e-5))
    assert size > loop_module.MAX_ORDER  # was a MemoryError (671 GiB) from numpy
    for analysis in (linpred.lifted_loop, linpred.closed_loop, linpred.loop_stability):
        with pytest.raises(ValueError, match=rf"`dt` = 1e-05 would have order {size}.*larger `dt`"):
            analysis(sys, nominal)
    with pytest.raises(ValueError, match=r"would have order 10001"):  # a plant far slower than the model
        linpred.loop_stability(sys.with_delays([1000.0]), ctrl)


def test_worst_case_decay_refuses_hours_of_work_naming_T_and_dt():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    with pytest.raises(ValueError, match=r"`T` = 1e\+06 at `dt` = 0.1 is 10000001 samples.*Shorten `T`"):
        linpred.worst_case_decay(sys, ctrl, 1e6)


def test_worst_case_decay_structured_products_match_dense_powers():
    rng = np.random.default_rng(3)
    sys = linpred.DelaySystem(rng.standard_normal((3, 3)) * 0.5, rng.standard_normal((3, 2)), [0.2, 0.4])
    ctrl = linpred.PredictorFeedback(sys, linpred.lqr_gain(sys, np.eye(3), np.eye(2)), 0.1)
    plant = sys.with_delays([0.27, 0.43])  # fractional window cells: shift rows scaled by r_i
    worst = linpred.worst_case_decay(plant, ctrl, 2.0)
    loop = linpred.lifted_loop(plant, ctrl)
    scale = np.sqrt(np.where(loop.window > 0, loop.window, loop.dt))
    scaled = loop.M * scale[:, None] / scale[None, :]
    dense = [np.linalg.norm(np.linalg.matrix_power(scaled, k), 2) ** 2 for k in range(worst.t.size)]
    np.testing.assert_allclose(worst.ratio, dense, rtol=1e-10)
