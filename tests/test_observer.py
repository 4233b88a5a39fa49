"""ObserverPredictorFeedback: the observer's gain, the estimate it keeps, and the runs it drives."""

import warnings

import numpy as np
import pytest
from scipy.linalg import expm

import linpred
from linpred.linear.observer import ObserverHistory

DOUBLE_A, DOUBLE_B = [[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]

#: (input delays, sensor delays, dt): integer, fractional and distinct sensor delays, and a zero input delay
#: whose observer step reads u_k itself (D + Dy below one sample).
CASES = {
    "whole": ([0.2, 0.35], [0.1, 0.1], 0.05),
    "fractional": ([0.2, 0.35], [0.07, 0.13], 0.05),
    "feedthrough": ([0.0, 0.1], [0.0, 0.02], 0.05),
    "undelayed sensors": ([0.15, 0.3], [0.0, 0.0], 0.05),
}


def plant_and_gain(seed, delays, output_delays):
    rng = np.random.default_rng(seed)
    n, m, p = 3, len(delays), len(output_delays)
    A = rng.standard_normal((n, n)) * 0.5
    plant = linpred.DelaySystem(A, rng.standard_normal((n, m)), delays, C=rng.standard_normal((p, n)),
                                output_delays=output_delays)
    return plant, linpred.lqr_gain(plant, np.eye(n), np.eye(m))


def consistent_history(plant, x0):
    """x(theta) = e^{A theta} x0 before t = 0: the plant's own trajectory with zero inputs (as the zero u_history)."""
    return lambda theta: expm(plant.A * theta) @ x0


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
@pytest.mark.parametrize("design", ["poles", "zero gain"])
def test_an_exact_initial_estimate_gives_the_state_feedback_run(case, design):
    delays, output_delays, dt = CASES[case]
    plant, K = plant_and_gain(1, delays, output_delays)
    options = {"observer_poles": [-3.0, -4.0, -5.0]} if design == "poles" else {"L": np.zeros((3, 2))}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", linpred.errors.UnstableGainWarning)  # L = 0 leaves an unstable A unobserved
        ctrl = linpred.ObserverPredictorFeedback(plant, K, dt, **options)
    x0 = np.array([1.0, -0.5, 0.3])
    before = consistent_history(plant, x0)
    run = linpred.simulate(plant, ctrl, x0, 4.0, x_history=before, initial_estimate=before(-ctrl.observer_delay))
    state = linpred.simulate(plant, linpred.PredictorFeedback(plant, K, dt, method=ctrl.method), x0, 4.0)
    np.testing.assert_allclose(run.x, state.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(run.u, state.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(run.estimates, run.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(run.predictions, state.predictions, rtol=0, atol=1e-10)


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_the_estimation_error_obeys_the_observer_dynamics(case):
    """Matched and noiseless, x_hat(t_k) - x(t_k) = e^{A Dy} e_k with e_{k+1} = (F - L C_eff) e_k, once t_k >= Dy."""
    delays, output_delays, dt = CASES[case]
    plant, K = plant_and_gain(2, delays, output_delays)
    ctrl = linpred.ObserverPredictorFeedback(plant, K, dt, observer_poles=[-2.0, -3.0, -4.0])
    x0 = np.array([1.0, -0.5, 0.3])
    run = linpred.simulate(plant, ctrl, x0, 3.0, x_history=consistent_history(plant, x0))
    error = run.estimates - run.x
    shift = expm(plant.A * ctrl.observer_delay)
    step = shift @ ctrl.error_dynamics @ np.linalg.inv(shift)
    np.testing.assert_allclose(step @ error[:, :-1], error[:, 1:], rtol=0, atol=1e-12 * np.abs(error).max())
    decay = np.log(np.linalg.norm(error[:, -1]) / np.linalg.norm(error[:, -21])) / (20 * dt)
    assert decay == pytest.approx(-2.0, rel=0.05)  # the slowest observer pole
    held = linpred.simulate(plant, ctrl, x0, 3.0)  # x held at x0 before 0: the error obeys it once t_k >= Dy
    first = int(np.ceil(ctrl.observer_delay / dt))
    error = held.estimates - held.x
    np.testing.assert_allclose(step @ error[:, first:-1], error[:, first + 1:], atol=1e-12 * np.abs(error).max())


def test_observer_poles_are_placed_at_their_sampled_images():
    plant = linpred.DelaySystem(DOUBLE_A, DOUBLE_B, [0.2], C=[[1.0, 0.0]], output_delays=[0.1])
    K = linpred.place_gain(plant, [-1.0, -2.0])
    for poles in ([-4.0, -5.0], [-3.0 + 2.0j, -3.0 - 2.0j], [-4.0, -4.0]):  # a double pole with one output: Ackermann
        ctrl = linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=poles)
        achieved = np.sort_complex(np.linalg.eigvals(ctrl.error_dynamics))
        np.testing.assert_allclose(achieved, np.sort_complex(np.exp(np.array(poles) * 0.05)), atol=1e-7)
    two = linpred.DelaySystem(DOUBLE_A, np.eye(2), [0.1, 0.3], C=np.eye(2), output_delays=[0.05, 0.1])
    ctrl = linpred.ObserverPredictorFeedback(two, -np.eye(2), 0.05, observer_poles=[-6.0, -6.0])  # rank 2: place
    np.testing.assert_allclose(np.linalg.eigvals(ctrl.error_dynamics), np.exp(-0.3), atol=1e-12)
    # two sensors of the same state, with the same delay (C of rank one): placed on a basis of the outputs
    same = linpred.DelaySystem(DOUBLE_A, DOUBLE_B, [0.2], C=[[1.0, 0.0], [2.0, 0.0]], output_delays=[0.1, 0.1])
    for poles in ([-3.0, -4.0], [-3.0, -3.0]):
        ctrl = linpred.ObserverPredictorFeedback(same, K, 0.05, observer_poles=poles)
        achieved = np.sort_complex(np.linalg.eigvals(ctrl.error_dynamics))
        np.testing.assert_allclose(achieved, np.sort_complex(np.exp(np.array(poles) * 0.05)), atol=1e-7)


def test_the_controller_is_immutable_configuration_and_compares_by_value():
    plant = linpred.DelaySystem(DOUBLE_A, DOUBLE_B, [0.2], C=[[1.0, 0.0]], output_delays=[0.1])
    K = linpred.place_gain(plant, [-1.0, -2.0])
    ctrl = linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=[-4.0, -5.0])
    same = linpred.ObserverPredictorFeedback(plant, K, 0.05, L=ctrl.observer_gain)
    assert ctrl == same and hash(ctrl) == hash(same) and isinstance(ctrl, linpred.loop.Controller)
    assert ctrl != linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=[-4.0, -6.0])
    with pytest.raises(AttributeError, match="ObserverPredictorFeedback is immutable"):
        ctrl.observer_gain = np.zeros((2, 1))
    for array in (ctrl.observer_gain, ctrl.error_dynamics, ctrl.control_kernel, ctrl.observer_kernel):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
    assert not hasattr(ctrl, "kernel")  # the kernel contract reads the state: this law reads the outputs
    assert repr(ctrl).startswith("ObserverPredictorFeedback(DelaySystem(n=2, m=1, delays=[0.2], p=1")


def test_a_loop_of_your_own_and_batches():
    plant, K = plant_and_gain(3, [0.2, 0.35], [0.07, 0.13])
    ctrl = linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=[-3.0, -4.0, -5.0])
    x0 = np.array([1.0, 0.0, -1.0])
    run = linpred.simulate(plant, ctrl, x0, 1.0, initial_estimate=[0.5, 0.5, 0.5])
    history = ctrl.new_history(estimate=[0.5, 0.5, 0.5])
    u = [ctrl.step(k * 0.05, run.y[:, k], history) for k in range(run.t.size)]
    np.testing.assert_allclose(np.array(u).T, run.u, rtol=0, atol=1e-13)
    noise = np.random.default_rng(1).standard_normal((2, 2, 21)) * 0.01
    batch = linpred.simulate(plant, ctrl, np.stack([x0, -x0], 1), 1.0, measurement_noise=noise,
                             initial_estimate=np.stack([x0, 0 * x0], 1))
    single = linpred.simulate(plant, ctrl, -x0, 1.0, measurement_noise=noise[:, 1], initial_estimate=0 * x0)
    for name in ("x", "u", "y", "estimates", "predictions"):
        np.testing.assert_allclose(getattr(batch.trace(1), name), getattr(single, name), rtol=0, atol=1e-13)
    assert "estimate error |x - x_hat|" in single.summary


def test_the_history_is_the_controllers_and_needs_the_measurement():
    plant = linpred.DelaySystem(DOUBLE_A, DOUBLE_B, [0.2], C=[[1.0, 0.0]], output_delays=[0.1])
    K = linpred.place_gain(plant, [-1.0, -2.0])
    ctrl = linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=[-4.0, -5.0])
    history = ctrl.new_history()
    assert isinstance(history, ObserverHistory) and history.estimate.tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match=r"`y` must be the 1 measured output\(s\) y_k, shape \(1,\): "
                                         r"ObserverPredictorFeedback reads the plant's outputs, not its state; found "
                                         r"shape \(2,\)"):
        ctrl.control(0.0, [1.0, 0.0], history)
    with pytest.raises(ValueError, match=r"push\(\) steps the observer with the measurement y_k, .* call control"):
        history.push([1.0])
    with pytest.raises(ValueError, match=r"`history` must be the ObserverHistory of this controller"):
        ctrl.control(0.0, [1.0], linpred.PredictorFeedback(plant, K, 0.05).new_history())
    with pytest.raises(ValueError, match=r"`estimate` must have shape \(2,\); found \(3,\)"):
        ctrl.new_history(estimate=[1.0, 2.0, 3.0])


def test_the_kalman_gain_gives_the_error_covariance_of_a_monte_carlo_run():
    """Steady state: the covariance of x_hat - x over 3000 independent noisy traces is dlqe's P (Wishart error)."""
    rng = np.random.default_rng(20260417)
    A, B, C = np.array([[0.0, 1.0], [-2.0, -0.3]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    W, V, dt, traces, steps = np.array([[4.0]]), np.array([[0.01]]), 0.05, 3000, 120
    for sensor in (0.0, 0.1):  # the estimate of x(t_k) covers 2 samples the measurements do not
        plant = linpred.DelaySystem(A, B, [0.2], C=C, output_delays=[sensor])
        ctrl = linpred.ObserverPredictorFeedback(plant, linpred.place_gain(plant, [-1.0, -1.5]), dt, noise=(W, V))
        d = rng.standard_normal((1, traces, steps + 1)) * np.sqrt(W[0, 0])
        v = rng.standard_normal((1, traces, steps + 1)) * np.sqrt(V[0, 0])
        x0 = rng.standard_normal((2, traces))
        run = linpred.simulate(plant, ctrl, x0, steps * dt, disturbance=d, measurement_noise=v, initial_estimate=x0)
        error = run.estimates[:, :, -1] - run.x[:, :, -1]
        sample = error @ error.T / traces
        F, G = expm(A * dt), linpred.linear._flow.flow(A, B, dt)[1]
        expected = ctrl.error_covariance.copy()  # of x(t_k - Dy); then the steps the estimate predicts over
        for _ in range(round(sensor / dt)):
            expected = F @ expected @ F.T + G @ W @ G.T
        spread = np.sqrt((np.outer(np.diag(expected), np.diag(expected)) + expected ** 2) / traces)
        assert np.all(np.abs(sample - expected) < 4 * spread), (sample, expected)
        assert np.max(np.abs(np.linalg.eigvals(ctrl.error_dynamics))) < 1


@pytest.mark.parametrize("options, error, match", [
    ({}, ValueError, r"Give exactly one of `observer_poles` .*, `L` .* or `noise=\(W, V\)` .*; found none"),
    ({"L": np.zeros((2, 1)), "observer_poles": [-1, -2]}, ValueError, r"found `observer_poles` and `L`"),
    ({"L": np.zeros((1, 2))}, ValueError, r"`L` must have shape \(2, 1\); found \(1, 2\)\. The observer gain has one "
                                          r"row per state \(2\) and one column per measured output \(1\)"),
    ({"observer_poles": [-1.0]}, ValueError, r"`observer_poles` must hold one continuous-time pole per state, 2 in "
                                             r"all; found shape \(1,\)"),
    ({"observer_poles": [-1 + 1j, -2]}, ValueError, r"`observer_poles` must come in complex-conjugate pairs"),
    ({"observer_poles": ["a", "b"]}, TypeError, r"`observer_poles` must be real or complex numbers"),
    ({"noise": ([[1.0]],)}, ValueError, r"`noise` must be a pair \(W, V\)"),
    ({"noise": ([[1.0, 0.0]], [[1.0]])}, ValueError, r"`W` must have shape \(1, 1\); found \(1, 2\)"),
    ({"noise": ([[-1.0]], [[1.0]])}, ValueError, r"`W` must be positive semidefinite \(a covariance\); found "
                                                 r"smallest eigenvalue -1"),
    ({"noise": ([[1.0]], [[0.0]])}, ValueError, r"`V` must be positive definite \(every measurement is noisy\)"),
])
def test_bad_observer_designs_are_named(options, error, match):
    plant = linpred.DelaySystem(DOUBLE_A, DOUBLE_B, [0.2], C=[[1.0, 0.0]], output_delays=[0.1])
    with pytest.raises(error, match=match):
        linpred.ObserverPredictorFeedback(plant, [[-1.0, -2.0]], 0.05, **options)


def test_a_sensor_delay_too_long_for_the_history_is_named():
    plant = linpred.DelaySystem(DOUBLE_A, DOUBLE_B, [0.2], C=[[1.0, 0.0]], output_delays=[1e7])
    with pytest.raises(ValueError, match=r"input plus sensor delay 0 \(1e\+07\) spans 1e\+09 samples of dt=0\.01, "
                                         r"more than 1e\+08: the history would not fit in memory"):
        linpred.ObserverPredictorFeedback(plant, [[-1.0, -2.0]], 0.01, observer_poles=[-3.0, -4.0])


def test_asymmetric_covariances_and_unobservable_modes_are_named():
    two = linpred.DelaySystem(DOUBLE_A, np.eye(2), [0.1, 0.2], C=np.eye(2))
    with pytest.raises(ValueError, match=r"`V` must be symmetric; found asymmetry 0.5"):
        linpred.ObserverPredictorFeedback(two, -np.eye(2), 0.05, noise=(np.eye(2), [[1.0, 0.5], [0.0, 1.0]]))
    # x2 is unstable and unmeasured; x1 is measured
    blind = linpred.DelaySystem([[-1.0, 0.0], [0.0, 2.0]], np.eye(2), [0.1, 0.2], C=[[1.0, 0.0]])
    with pytest.raises(ValueError, match=r"\(observer_poles\): the modes s = \[2\.\+0\.j\] of A "
                                         r"\(z = \[1\.105171\+0\.j\] of the sampled plant\) are unobservable "
                                         r"from the outputs C"):
        linpred.ObserverPredictorFeedback(blind, -3 * np.eye(2), 0.05, observer_poles=[-3.0, -4.0])
    with pytest.raises(ValueError, match=r"\(noise\): the modes s = \[2\.\+0\.j\] .* are undetectable"):
        linpred.ObserverPredictorFeedback(blind, -3 * np.eye(2), 0.05, noise=(np.eye(2), [[1.0]]))
    # a decaying unmeasured mode: no placement, but a Kalman gain
    decaying = linpred.DelaySystem([[-1.0, 0.0], [0.0, -2.0]], np.eye(2), [0.1, 0.2], C=[[1.0, 0.0]])
    with pytest.raises(ValueError, match=r"are unobservable .* if they decay, design with noise=\(W, V\)"):
        linpred.ObserverPredictorFeedback(decaying, -np.eye(2), 0.05, observer_poles=[-3.0, -4.0])
    ctrl = linpred.ObserverPredictorFeedback(decaying, -np.eye(2), 0.05, noise=(np.eye(2), [[1.0]]))
    assert np.max(np.abs(np.linalg.eigvals(ctrl.error_dynamics))) < 1


def test_an_observer_gain_that_destabilizes_the_error_warns_at_the_callers_line():
    plant = linpred.DelaySystem(DOUBLE_A, DOUBLE_B, [0.2], C=[[1.0, 0.0]], output_delays=[0.1])
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"the observer gain `L` leaves the estimation error "
                                                         r"unstable: F - L C_eff has spectral radius") as caught:
        linpred.ObserverPredictorFeedback(plant, [[-1.0, -2.0]], 0.05, L=[[-1.0], [0.0]])
    assert caught[0].filename == __file__
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"`observer_poles` \(some with Re >= 0\)"):
        linpred.ObserverPredictorFeedback(plant, [[-1.0, -2.0]], 0.05, observer_poles=[1.0, -2.0])
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"A \+ B K is not Hurwitz") as caught:
        linpred.ObserverPredictorFeedback(plant, [[1.0, 2.0]], 0.05, observer_poles=[-3.0, -4.0])
    assert caught[0].filename == __file__ and len(caught) == 1
    with pytest.raises(TypeError, match=r"`model` must be a linpred.DelaySystem with the outputs C"):
        linpred.ObserverPredictorFeedback((DOUBLE_A, DOUBLE_B), [[-1.0, -2.0]], 0.05, L=[[1.0], [1.0]])


def test_the_controller_alone_as_a_statespace_reproduces_the_run():
    import control

    plant, K = plant_and_gain(4, [0.2, 0.35], [0.07, 0.13])
    ctrl = linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=[-3.0, -4.0, -5.0])
    estimate = np.array([0.3, -0.2, 0.1])
    run = linpred.simulate(plant, ctrl, [1.0, 0.0, -1.0], 2.0, initial_estimate=estimate)
    inner = ctrl.to_statespace()
    assert (inner.nstates, inner.ninputs, inner.noutputs) == (3 + ctrl.history_length * 2, 2, 2)
    start = np.zeros(inner.nstates)
    start[:3] = estimate
    response = control.forced_response(inner, run.t, run.y, X0=start)
    np.testing.assert_allclose(response.outputs, run.u, rtol=0, atol=1e-12)


class Delegate:
    """The observer behind the bare contract (no kernels to find): the generic loop runs it."""

    measures, batched, predicts = "output", True, True

    def __init__(self, inner):
        self.inner = inner
        self.dt, self.m, self.n, self.p, self.history_length = inner.dt, inner.m, inner.n, inner.p, inner.history_length

    def load_history(self, past, traces=None, estimate=None):
        return self.inner.load_history(past, traces=traces, estimate=estimate)

    def control(self, t, y, history):
        return self.inner.control(t, y, history)

    def estimate(self, t, y, history):
        return self.inner.estimate(t, y, history)

    def predict(self, t, y, history):
        return self.inner.predict(t, y, history)


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_the_fused_loop_is_the_generic_loop(case):
    delays, output_delays, dt = CASES[case]
    plant, K = plant_and_gain(5, delays, output_delays)
    ctrl = linpred.ObserverPredictorFeedback(plant, K, dt, observer_poles=[-3.0, -4.0, -5.0])
    rng = np.random.default_rng(8)
    options = {"disturbance": 0.1 * rng.standard_normal((2, 41)),
               "measurement_noise": 0.01 * rng.standard_normal((2, 41)),
               "initial_estimate": [0.1, 0.2, 0.3], "u_history": rng.standard_normal((2, 3)),
               "x_history": lambda theta: np.array([1.0, theta, theta ** 2])}
    x0 = np.array([1.0, -0.5, 0.3])
    fused, generic = (linpred.simulate(plant, law, x0, 40 * dt, **options) for law in (ctrl, Delegate(ctrl)))
    for name in ("x", "u", "y", "estimates", "predictions"):
        np.testing.assert_allclose(getattr(fused, name), getattr(generic, name), rtol=0, atol=1e-12)
    batch = np.stack([x0, 2 * x0], 1)
    fused, generic = (linpred.simulate(plant, law, batch, 40 * dt, measurement_noise=lambda t: np.full((2, 2), t))
                      for law in (ctrl, Delegate(ctrl)))
    for name in ("x", "u", "y", "estimates", "predictions"):
        np.testing.assert_allclose(getattr(fused, name), getattr(generic, name), rtol=0, atol=1e-12)


def test_a_diverging_output_feedback_run_stops_at_its_last_finite_sample():
    plant = linpred.DelaySystem([[3.0]], [[1.0]], [0.5], C=[[1.0]], output_delays=[0.1])
    ctrl = linpred.ObserverPredictorFeedback(plant.with_delays([0.1]), [[-4.0]], 0.05, observer_poles=[-6.0])
    with pytest.warns(linpred.errors.DivergenceWarning):
        run = linpred.simulate(plant, ctrl, [1.0], 400.0)
    assert run.status == "diverged" and run.y.shape[1] == run.t.size == run.estimates.shape[1] == run.x.shape[1]
    assert np.all(np.isfinite(run.x)) and run.predictions.shape[-1] == run.t.size
    both = linpred.simulate(plant, ctrl, [[1.0, 1e-300]], 400.0, on_divergence="ignore")
    assert both.status == "diverged" and np.isnan(both.y[0, 0, -1]) and np.isnan(both.estimates[0, 0, -1])


def _three_states():
    """n = 3 states, m = 1 input, p = 1 output, undelayed sensor: C_eff = C and F, G the plain ZOH pair."""
    return linpred.DelaySystem(np.diag([0.1, -1.0, -2.0]), [[1.0], [1.0], [1.0]], [0.2], C=[[1.0, 1.0, 0.5]])


def _zoh(plant, dt):
    from scipy.linalg import expm

    n, m = plant.n, plant.m
    block = expm(np.block([[plant.A, plant.B], [np.zeros((m, n + m))]]) * dt)
    return block[:n, :n], block[:n, n:]


def test_noise_on_the_state_is_dlqes_identity_entry_and_on_the_inputs_its_G():
    import control

    plant, dt, V = _three_states(), 0.1, np.array([[0.5]])
    F, G = _zoh(plant, dt)
    W_state = np.diag([1.0, 2.0, 0.5])
    by_shape = linpred.ObserverPredictorFeedback(plant, [[-1.0, 0.0, 0.0]], dt, noise=(W_state, V))
    expected, P, _ = control.dlqe(F, np.eye(3), plant.C, W_state, V)
    assert np.allclose(by_shape.observer_gain, expected, rtol=1e-9, atol=1e-12)
    assert np.allclose(by_shape.error_covariance, P, rtol=1e-9, atol=1e-12)
    on_inputs = linpred.ObserverPredictorFeedback(plant, [[-1.0, 0.0, 0.0]], dt, noise=([[2.0]], V))
    assert np.allclose(on_inputs.observer_gain, control.dlqe(F, G, plant.C, [[2.0]], V)[0], rtol=1e-9, atol=1e-12)


def test_a_square_plant_reads_a_square_W_on_the_inputs_unless_told_state():
    import control

    two = linpred.DelaySystem(DOUBLE_A, [[1.0, 0.0], [0.5, 1.0]], [0.1, 0.2], C=[[1.0, 0.0]])
    F, G = _zoh(two, 0.05)
    W, V = np.diag([1.0, 3.0]), np.array([[0.1]])
    read = {on: linpred.ObserverPredictorFeedback(two, -np.eye(2), 0.05, noise=(W, V), noise_on=on).observer_gain
            for on in (None, "input", "state")}
    assert np.allclose(read[None], read["input"]) and not np.allclose(read["input"], read["state"])
    assert np.allclose(read["state"], control.dlqe(F, np.eye(2), two.C, W, V)[0], rtol=1e-9, atol=1e-12)
    assert np.allclose(read["input"], control.dlqe(F, G, two.C, W, V)[0], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("kwargs, error, message", [
    ({"noise": (np.eye(2), [[1.0]])}, ValueError,
     r"`W` must have shape \(1, 1\); found \(2, 2\)\. `W` is per input channel: the covariance of the load "
     r"disturbance d_k on the m = 1 inputs .* For process noise on the n = 3 states give W of shape \(3, 3\)\.$"),
    ({"noise": (np.eye(3), [[1.0]]), "noise_on": "input"}, ValueError,
     r"`W` must have shape \(1, 1\); found \(3, 3\)\. `W` is per input channel.* with noise_on='state'\.$"),
    ({"noise": ([[1.0]], [[1.0]]), "noise_on": "state"}, ValueError,
     r"`W` must have shape \(3, 3\); found \(1, 1\)\. `W` is on the state \(noise_on='state'\).* give W of shape "
     r"\(1, 1\) with noise_on='input'"),
    ({"noise": (np.eye(3), [[1.0]]), "noise_on": "sensor"}, ValueError,
     r"`noise_on` must be 'input' \(W per input channel, 1 x 1\), 'state' \(W on the state, 3 x 3\) or None"),
    ({"observer_poles": [-2.0, -3.0, -4.0], "noise_on": "state"}, ValueError,
     r"`noise_on` = 'state' applies to noise=\(W, V\), which is not given"),
])
def test_the_process_noise_says_where_it_enters(kwargs, error, message):
    with pytest.raises(error, match=message):
        linpred.ObserverPredictorFeedback(_three_states(), [[-1.0, 0.0, 0.0]], 0.1, **kwargs)
