"""The zero-order-hold simulator: exact between samples, any delay, plant separate from the model."""

import warnings

import control
import numpy as np
import pytest
from scipy.linalg import expm

import linpred
from linpred.errors import DivergenceWarning, SimulationDivergedError
from _reference import block_flow, random_plant


def replay(sys, run, fine, every_fine_step=False):
    """Independent replay: integrate the plant at a step `fine` that divides dt and every delay.

    Each fine step sees constant delayed inputs U_i(t - D_i) looked up from the
    recorded samples, so the replay needs no step splitting at all. Returns the
    states at the coarse samples, or at every fine step.
    """
    dt = run.dt
    ratio = int(round(dt / fine))
    past = run.u_past[:, ::-1]  # chronological
    record = np.hstack([past, run.u])  # column past.shape[1] + k is u_k

    def held(i, theta):
        return record[i, int(np.floor(theta / dt + 1e-9)) + past.shape[1]]

    F, G = block_flow(sys.A, sys.B, fine)
    x = run.x[:, 0].copy()
    states = [x.copy()]
    for j in range((run.t.size - 1) * ratio):
        t = j * fine
        v = np.array([held(i, t - sys.delays[i]) for i in range(sys.m)])
        x = F @ x + G @ v
        if every_fine_step or (j + 1) % ratio == 0:
            states.append(x.copy())
    return np.array(states).T


@pytest.mark.parametrize("delays", [[0.035, 0.0725], [0.0025, 0.05], [0.0, 0.0475]],
                         ids=["both-fractional", "sub-sample", "zero-and-fractional"])
def test_fractional_delays_are_exact(delays, rng):
    """A delay off the grid gives the trajectory of an exact replay of the held inputs at a finer step."""
    sys, K = random_plant(rng, 3, delays)
    ctrl = linpred.PredictorFeedback(sys, K, 0.01, method="continuous")
    run = linpred.simulate(sys, ctrl, rng.standard_normal(3), 1.0, 0.01,
                           u_history=[0.5, lambda theta: np.sin(40 * theta)])
    np.testing.assert_allclose(run.x, replay(sys, run, 0.0025), rtol=1e-11, atol=1e-12 * np.abs(run.x).max())


def test_continuous_first_prediction_is_exact_off_the_grid(rng):
    """P_1(t_k) = X(t_k + D_1) also when t_k + D_1 falls between samples."""
    sys, K = random_plant(rng, 3, [0.0725, 0.035])
    ctrl = linpred.PredictorFeedback(sys, K, 0.01, method="continuous")
    run = linpred.simulate(sys, ctrl, rng.standard_normal(3), 1.0, 0.01, u_history=[0.2, -0.4])
    fine = replay(sys, run, 0.0025, every_fine_step=True)  # x at multiples of 0.0025
    ahead = int(round(0.035 / 0.0025))
    samples = np.arange(0, fine.shape[1] - ahead, 4) // 4
    np.testing.assert_allclose(run.predictions[1][:, samples], fine[:, 4 * samples + ahead], rtol=1e-9, atol=1e-12)


def test_controller_model_and_plant_are_separate(rng):
    """A controller built for one model drives a plant with other matrices and delays."""
    model, K = random_plant(rng, 3, [0.05, 0.1])
    plant = linpred.DelaySystem(model.A * 1.1, model.B, [0.07, 0.125])  # longer delays, one fractional
    ctrl = linpred.PredictorFeedback(model, K, 0.01)
    run = linpred.simulate(plant, ctrl, rng.standard_normal(3), 1.0, 0.01, u_history=[1.0, -1.0])
    np.testing.assert_allclose(run.x, replay(plant, run, 0.0025), rtol=1e-11, atol=1e-12)
    # The inputs are the controller's law applied to the recorded data.
    history = ctrl.new_history(u_history=[1.0, -1.0])
    for k in range(run.t.size):
        np.testing.assert_allclose(ctrl.step(run.t[k], run.x[:, k], history), run.u[:, k], rtol=1e-12, atol=1e-14)
    assert run.u_past.shape == (2, 13)  # the plant reaches back ceil(0.125 / 0.01) samples


def test_zero_gain_is_the_open_loop_closed_form(rng):
    A = rng.standard_normal((3, 3))
    sys = linpred.DelaySystem(A, rng.standard_normal((3, 2)), [0.3, 0.0])
    x0 = rng.standard_normal(3)
    run = linpred.simulate(sys, linpred.NominalFeedback(np.zeros((2, 3))), x0, 2.0, 0.05)
    expected = np.array([expm(A * t) @ x0 for t in run.t]).T
    np.testing.assert_allclose(run.x, expected, rtol=1e-10, atol=1e-12)


def test_constant_history_acts_until_the_delay_elapses():
    """x' = u(t - D) with u = 0 from t = 0 and u = c before: x grows by c D, then stays."""
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.45])
    run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], 1.0, 0.1, u_history=[2.0])
    expected = 1.0 + 2.0 * np.minimum(run.t, 0.45)
    np.testing.assert_allclose(run.x[0], expected, rtol=1e-13)


def test_callable_history_is_sampled_at_the_sample_instants():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.3])
    run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [0.0], 0.3, 0.1, u_history=[lambda th: th])
    np.testing.assert_allclose(run.u_past, [[-0.1, -0.2, -0.3]])  # lag order: u_{-1} first
    # x(0.3) = sum of the held samples times dt.
    np.testing.assert_allclose(run.x[0, -1], -0.06, rtol=1e-13)


def test_result_shapes_and_timeresponse(rng):
    sys, K = random_plant(rng, 2, [0.1, 0.2, 0.0])
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.05), [1.0, 0.0], 1.02, 0.05)
    assert run.t.shape == (21,) and run.x.shape == (2, 21) and run.u.shape == (3, 21)
    assert run.predictions.shape == (3, 2, 21)
    np.testing.assert_allclose(run.t[-1], 1.0)
    response = run.to_timeresponse()
    assert isinstance(response, control.TimeResponseData)
    np.testing.assert_array_equal(response.states, run.x)
    np.testing.assert_array_equal(response.inputs, run.u)
    with pytest.raises(ValueError, match="read-only"):
        run.x[0, 0] = 1.0
    nominal = linpred.simulate(sys, linpred.NominalFeedback(K), [1.0, 0.0], 1.0, 0.05)
    assert nominal.predictions is None


def test_growing_loop_stops_with_diverged_status():
    sys = linpred.DelaySystem([[400.0]], [[1.0]], [0.1])
    with pytest.warns(DivergenceWarning, match=r"The loop diverged after t = .*on_divergence=\"ignore\""):
        run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], 5.0, 0.01)
    assert run.status == "diverged" and not run.success
    assert "floating-point range" in run.message
    assert np.all(np.isfinite(run.x)) and run.t.size == run.x.shape[1] < 501
    np.testing.assert_allclose(run.x[0, -1], np.exp(400.0 * run.t[-1]), rtol=1e-9)


def test_input_history_matches_a_naive_queue(rng):
    history = linpred.loop.InputHistory(m=2, length=5, state_size=3)
    queue = [np.zeros(2)] * 5
    for _ in range(23):
        u = rng.standard_normal(2)
        history.push(u)
        queue = [u] + queue[:-1]
        x = rng.standard_normal(3)
        np.testing.assert_array_equal(history.window(), np.array(queue).T)
        np.testing.assert_array_equal(history.stacked(x), np.concatenate([x] + queue))
        np.testing.assert_array_equal(history.lag(5), queue[4])


def test_divergence_policy_warns_raises_or_stays_silent():
    sys = linpred.DelaySystem([[400.0]], [[1.0]], [0.1])
    ctrl = linpred.NominalFeedback([[0.0]])
    with pytest.raises(SimulationDivergedError, match=r"The loop diverged after t = ") as caught:
        linpred.simulate(sys, ctrl, [1.0], 5.0, 0.01, on_divergence="raise")
    assert caught.value.result.status == "diverged" and np.all(np.isfinite(caught.value.result.x))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = linpred.simulate(sys, ctrl, [1.0], 5.0, 0.01, on_divergence="ignore")
    np.testing.assert_array_equal(quiet.x, caught.value.result.x)
    with pytest.raises(ValueError, match=r"`on_divergence` must be one of \('warn', 'raise', 'ignore'\); found 'stop'"):
        linpred.simulate(sys, ctrl, [1.0], 5.0, 0.01, on_divergence="stop")


def test_result_is_immutable_unpacks_and_names_its_signals():
    plant = control.ss([[0, 1], [-1, 0]], [[0], [1]], np.eye(2), 0, states=["angle", "rate"], inputs=["torque"])
    sys = linpred.DelaySystem.from_statespace(plant, [0.2])
    ctrl = linpred.PredictorFeedback(sys, [[-1.0, -1.0]], 0.1)
    run = linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, label="predictor")
    t, x, u = run
    assert t is run.t and x is run.x and u is run.u
    assert run.system is sys and run.controller is ctrl
    assert run.state_labels == ("angle", "rate") and run.input_labels == ("torque",)
    response = run.to_timeresponse()
    assert response.state_labels == ["angle", "rate"] and response.input_labels == ["torque"]
    assert run.summary.startswith("predictor: PredictorFeedback(") and "torque" in run.summary
    with pytest.raises(AttributeError, match="SimulationResult is immutable; `x` cannot be set"):
        run.x = x


def test_dt_defaults_to_the_controller_and_a_memoryless_law_needs_one():
    sys = linpred.DelaySystem([[-1.0]], [[1.0]], [0.3])
    run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]], dt=0.1), [1.0], 1.0)
    assert run.dt == 0.1 and run.t.size == 11
    with pytest.raises(ValueError, match=r"`dt` is needed: the controller NominalFeedback\(m=1, n=1\) has no sample "
                                         r"period of its own"):
        linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], 1.0)


def test_results_survive_pickling_read_only(rng):
    """Sweeps send results between processes: a pickled run is the same run, still immutable."""
    import pickle

    sys, K = random_plant(rng, 2, [0.1, 0.25])
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.05), [1.0, -1.0], 1.0)
    copy = pickle.loads(pickle.dumps(run))
    np.testing.assert_array_equal(copy.x, run.x)
    np.testing.assert_array_equal(copy.predictions, run.predictions)
    assert copy.system.delays.tolist() == [0.1, 0.25] and not copy.u_past.flags.writeable
    with pytest.raises(AttributeError, match="immutable"):
        copy.u = run.u


def test_constant_disturbance_settles_at_the_lifted_steady_state():
    """A step load on a mismatched predictor loop settles where (I - M) z = [G; 0] d says."""
    model = linpred.DelaySystem([[0.0, 1.0], [0.0, -0.5]], [[0.0], [1.0]], [0.3])
    plant = linpred.DelaySystem([[0.0, 1.0], [0.2, -0.5]], [[0.0], [1.2]], [0.33])
    ctrl = linpred.PredictorFeedback(model, linpred.place_gain(model, [-1.0, -1.5]), 0.05)
    d = np.array([0.7])
    run = linpred.simulate(plant, ctrl, [0.0, 0.0], 40.0, disturbance=lambda t: d)
    loop = linpred.closed_loop(plant, ctrl)
    M, G = loop.A, loop.B
    steady = np.linalg.solve(np.eye(M.shape[0]) - M, G @ d)
    np.testing.assert_allclose(run.x[:, -1], steady[:2], rtol=0, atol=1e-9 * np.abs(steady[:2]).max())
    np.testing.assert_allclose(run.disturbance, np.full((1, run.t.size), 0.7))


def test_disturbance_without_delays_matches_python_control(rng):
    """No delays: the loop with a held load d_k is python-control's sampled loop (F + G K, G) driven by d."""
    sys, K = random_plant(rng, 3, [0.0, 0.0])
    dt, T = 0.1, 3.0
    d = rng.standard_normal((2, 31))
    F, G = block_flow(sys.A, sys.B, dt)
    reference = control.forced_response(control.ss(F + G @ K, G, np.eye(3), 0, dt), np.arange(31) * dt, d,
                                        X0=[1.0, 0.0, -1.0])
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt), [1.0, 0.0, -1.0], T, disturbance=d)
    np.testing.assert_allclose(run.x, reference.outputs, rtol=1e-10, atol=1e-12)


def test_nonlinear_plant_receives_input_plus_disturbance():
    """f gets u + d: a linear f driven through the nonlinear module matches the exact linear loop."""
    import linpred.nonlinear as nl

    A, B = np.array([[0.0, 1.0], [-1.0, -0.3]]), np.array([[0.0], [1.0]])
    linear = linpred.DelaySystem(A, B, [0.2])
    plant = nl.NonlinearDelaySystem(lambda t, x, u: [x[1], -x[0] - 0.3 * x[1] + u[0]], 2, [0.2])
    d = lambda t: [np.sin(3 * t)]  # noqa: E731
    exact = linpred.simulate(linear, linpred.NominalFeedback([[-1.0, -1.0]], dt=0.01), [1.0, 0.0], 2.0, disturbance=d)
    run = linpred.simulate(plant, nl.NominalFeedback([lambda t, x: -x[0] - x[1]], dt=0.01), [1.0, 0.0], 2.0,
                           disturbance=d, substeps=4)
    np.testing.assert_allclose(run.x, exact.x, rtol=0, atol=1e-9)


@pytest.mark.parametrize("disturbance, error, match", [
    (np.zeros((2, 11)), ValueError, r"`disturbance` must have shape \(1, 11\); found \(2, 11\)\. Give one value per "
                                    r"channel and sample, 1 x 11 for T = 1"),
    (np.full((1, 11), np.nan), ValueError, r"`disturbance` must be finite; found nan"),
    (lambda t: [1.0, 2.0], ValueError, r"`disturbance` must return 1 real number d\(t\); at t=0"),
    (lambda t: ["a"], ValueError, r"`disturbance` must return 1 real number d"),
    (lambda t: "a", ValueError, r"`disturbance` must return 1 real number d"),
])
def test_bad_disturbance_is_named(disturbance, error, match):
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    with pytest.raises(error, match=match):
        linpred.simulate(sys, linpred.NominalFeedback([[-1.0]], dt=0.1), [1.0], 1.0, disturbance=disturbance)


def test_a_one_channel_disturbance_may_return_a_number():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    ctrl = linpred.NominalFeedback([[-1.0]], dt=0.1)
    number = linpred.simulate(sys, ctrl, [1.0], 1.0, disturbance=lambda t: np.sin(t))
    vector = linpred.simulate(sys, ctrl, [1.0], 1.0, disturbance=lambda t: [np.sin(t)])
    np.testing.assert_array_equal(number.x, vector.x)
    assert np.any(number.x != linpred.simulate(sys, ctrl, [1.0], 1.0).x)


def test_float32_and_float16_delays_mean_their_decimals():
    """As for dt: np.float32(0.3) is the delay 0.3 (three samples of 0.1), not 0.30000001192092896."""
    A, B, C = [[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]]
    plant = linpred.DelaySystem(A, B, np.array([0.3], dtype=np.float32), C=C,
                                output_delays=np.array([0.1], dtype=np.float16))
    assert plant.delays[0] == 0.3 and plant.output_delays[0] == 0.1
    ctrl = linpred.PredictorFeedback(plant, [[-1.0, -2.0]], np.float32(0.1))  # discrete: whole multiples
    plain = linpred.PredictorFeedback(linpred.DelaySystem(A, B, [0.3]), [[-1.0, -2.0]], 0.1)
    assert ctrl.history_length == 3 and np.array_equal(ctrl.kernel, plain.kernel)


def test_a_float32_sample_period_means_its_decimal_everywhere():
    """np.float32(0.1) is read as 0.1 by every entry point (one validator), so 0.2 is two whole samples."""
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    dt = np.float32(0.1)
    for ctrl in (linpred.NominalFeedback([[-1.0]], dt=dt), linpred.PredictorFeedback(sys, [[-1.0]], dt)):
        assert ctrl.dt == 0.1
        run = linpred.simulate(sys, ctrl, [1.0], 1.0)
        assert run.t.size == 11 and run.dt == 0.1
