"""Reference tracking: integral action in the predictor loop, feedforward, anti-windup, refusals."""

import numpy as np
import pytest
from scipy.linalg import expm

import linpred

DT = 0.05
#: The model: an unstable plant with one delayed input, its position tracked.
MODEL = linpred.DelaySystem([[0.0, 1.0], [0.5, -1.0]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]])
#: The plant: 10% error in A and B.
PLANT = linpred.DelaySystem([[0.0, 1.1], [0.55, -1.1]], [[0.0], [0.9]], [0.3], C=[[1.0, 0.0]])
POLES = [-0.8, -2.0, -3.0]


def _gain():
    return linpred.place_gain(linpred.with_integrators(MODEL, 0), POLES)


def _fixed_point(plant, ctrl, d, r):
    """The steady state of ``z = M z + E d + R r`` of the lifted loop."""
    loop = linpred.lifted_loop(plant, ctrl)
    return loop, np.linalg.solve(np.eye(loop.order) - loop.M, loop.E @ d + loop.R @ r)


def _sampled_pair(A, B, dt):
    """``(e^{A dt}, int_0^dt e^{A s} ds B)`` by one exponential of the block matrix (independent of linpred)."""
    n, m = B.shape
    block = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return block[:n, :n], block[:n, n:]


@pytest.mark.slow
def test_integral_predictor_has_no_offset_under_load_and_model_error_and_the_rate_is_the_spectral_radius():
    ctrl = linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=0)
    d, r = np.array([0.5]), np.array([1.0])
    loop, z = _fixed_point(PLANT, ctrl, d, r)
    eigenvalues = np.linalg.eigvals(loop.M)
    rho = np.abs(eigenvalues).max()
    assert rho < 1 and abs(eigenvalues[np.argmax(np.abs(eigenvalues))].imag) == 0  # a real dominant mode
    assert abs(r[0] - PLANT.C[0] @ z[:2]) < 1e-12  # the fixed point has no error
    run = linpred.simulate(PLANT, ctrl, [0.0, 0.0], T=60.0, reference=1.0, disturbance=lambda t: d)
    assert np.abs(run.tracking_error[:, -200:]).max() < 1e-9
    assert np.allclose(run.tracking_error, run.r - PLANT.C @ run.x, atol=0)
    gap = np.linalg.norm(run.x - z[:2, None], axis=0)
    window = np.flatnonzero((gap < 1e-4) & (gap > 1e-8))
    measured = np.polyfit(window, np.log(gap[window]), 1)[0]
    assert measured == pytest.approx(np.log(rho), rel=0.01)


@pytest.mark.slow
def test_the_plain_predictor_offset_under_a_load_is_the_lifted_fixed_point():
    K_x = linpred.place_gain(MODEL, [-1.0, -2.0])
    d = np.array([0.5])
    for plant in (MODEL, PLANT):
        ctrl = linpred.PredictorFeedback(MODEL, K_x, DT)
        _, z = _fixed_point(plant, ctrl, d, np.zeros(0))
        run = linpred.simulate(plant, ctrl, [0.0, 0.0], T=60.0, disturbance=lambda t: d)
        assert np.abs(run.x[:, -1] - z[:2]).max() < 1e-10
        assert abs(z[0]) > 0.1  # a real offset
    F, G = _sampled_pair(MODEL.A, MODEL.B, DT)  # matched, not the delay-free loop's -(A + B K)^-1 B d
    assert np.abs(z[:2] - np.linalg.solve(np.eye(2) - F - G @ K_x, G @ d)).max() > 1e-3


def test_feedforward_tracks_without_load_and_its_offset_under_a_load_is_the_fixed_point():
    K_x = linpred.place_gain(MODEL, [-1.0, -2.0])
    ctrl = linpred.TrackingFeedback(MODEL, K_x, DT, outputs="y[0]", integral=False)
    assert ctrl.linear_form().q == 0 and ctrl.linear_form().p_r == 1
    assert np.allclose(MODEL.A @ ctrl.N_x + MODEL.B @ ctrl.N_u, 0, atol=1e-14) and ctrl.N_x[0, 0] == pytest.approx(1)
    _, z = _fixed_point(MODEL, ctrl, np.zeros(1), np.array([2.0]))
    assert abs(z[0] - 2.0) < 1e-12
    run = linpred.simulate(MODEL, ctrl, [0.0, 0.0], T=40.0, reference=2.0)
    assert abs(run.tracking_error[0, -1]) < 1e-10
    d = np.array([0.5])
    _, z = _fixed_point(MODEL, ctrl, d, np.array([2.0]))
    run = linpred.simulate(MODEL, ctrl, [0.0, 0.0], T=60.0, reference=2.0, disturbance=lambda t: d)
    assert np.abs(run.x[:, -1] - z[:2]).max() < 1e-10 and abs(z[0] - 2.0) > 0.1


#: Two inputs with distinct delays, both outputs tracked.
MIMO = linpred.DelaySystem([[0.1, 1.0, 0.0], [0.0, -0.5, 1.0], [0.2, 0.0, -1.0]],
                           [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [0.2, 0.4], C=[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("design", ["place", "lqr"])
def test_matched_spectrum_is_the_sampled_augmented_plant_under_K(design):
    augmented = linpred.with_integrators(MIMO, ["y[0]", "y[1]"])
    assert augmented.n == 5 and np.array_equal(augmented.delays, MIMO.delays)
    if design == "place":
        K = linpred.place_gain(augmented, [-0.8, -1.0, -1.3, -1.6, -2.0])
    else:
        K = linpred.lqr_gain(augmented, np.eye(5), np.eye(2))
    dt = 0.02
    ctrl = linpred.TrackingFeedback(MIMO, K, dt, outputs=["y[0]", "y[1]"])
    F, G = _sampled_pair(MIMO.A, MIMO.B, dt)
    F_a = np.block([[F, np.zeros((3, 2))], [-dt * MIMO.C, np.eye(2)]])
    G_a = np.vstack([G, np.zeros((2, 2))])
    expected = np.linalg.eigvals(F_a + G_a @ K)
    found = np.linalg.eigvals(linpred.lifted_loop(MIMO, ctrl).M)
    found = found[np.argsort(-np.abs(found))]
    assert np.abs(found[5:]).max() < 0.5  # the rest: zeros of the input memory (smeared by eigvals)
    assert np.abs(np.sort_complex(found[:5]) - np.sort_complex(expected)).max() < 1e-12
    continuous = linpred.PredictorFeedback(augmented, K, dt)  # the continuous augmented design's loop
    reference = np.abs(np.linalg.eigvals(linpred.lifted_loop(augmented, continuous).M)).max()
    assert np.log(np.abs(expected).max()) == pytest.approx(np.log(reference), rel=0.05)  # O(dt): rectangle integrator
    assert linpred.loop_stability(MIMO, ctrl).stable


def test_the_observer_based_tracking_loop_separates_and_has_no_offset():
    model = MODEL.with_output_delays([0.1])
    plant = PLANT.with_output_delays([0.1])
    ctrl = linpred.TrackingFeedback(model, _gain(), DT, outputs=0, measures="output", observer_poles=[-3.0, -4.0])
    form = ctrl.linear_form()
    assert (form.measures, form.q, ctrl.p) == ("output", 3, 1)
    F, G = _sampled_pair(MODEL.A, MODEL.B, DT)
    F_a = np.block([[F, np.zeros((2, 1))], [-DT * MODEL.C, np.eye(1)]])
    expected = np.concatenate([np.linalg.eigvals(F_a + np.vstack([G, [[0.0]]]) @ _gain()),
                               np.exp(np.array([-3.0, -4.0]) * DT)])
    found = np.linalg.eigvals(linpred.lifted_loop(model, ctrl).M)
    found = found[np.argsort(-np.abs(found))]
    assert np.abs(np.sort_complex(found[:5]) - np.sort_complex(expected)).max() < 1e-10
    assert np.abs(found[5:]).max() < 0.1
    run = linpred.simulate(plant, ctrl, [0.0, 0.0], T=60.0, reference=1.0, disturbance=lambda t: [0.5])
    assert np.abs(run.tracking_error[:, -100:]).max() < 1e-9


def _anti_windup_runs():
    model = linpred.DelaySystem([[-0.2]], [[1.0]], [0.5])
    K = linpred.place_gain(linpred.with_integrators(model, 0), [-1.5, -2.0])
    runs = {}
    for name, options in {"linear": {}, "none": {"saturation": 0.5}, "back": {"saturation": 0.5, "anti_windup": 2.0},
                          "conditional": {"saturation": 0.5, "anti_windup": "conditional"}}.items():
        ctrl = linpred.TrackingFeedback(model, K, 0.05, outputs=0, **options)
        runs[name] = linpred.simulate(model, ctrl, [0.0], T=40.0, reference=2.0)
    return runs


def test_anti_windup_bounds_the_overshoot_and_without_it_the_windup_is_visible():
    runs = _anti_windup_runs()
    overshoot = {name: run.x[0].max() / 2.0 - 1.0 for name, run in runs.items()}
    assert np.abs(runs["none"].u).max() <= 0.5 and np.abs(runs["linear"].u).max() > 2.0  # the actuator saturates
    assert overshoot["none"] > 0.2  # windup: the integrator charged while the input was at its limit
    for name in ("back", "conditional"):
        assert overshoot[name] <= max(overshoot["linear"], 0.0) + 0.02  # documented: about the unsaturated loop's
        assert abs(runs[name].tracking_error[0, -1]) < 1e-6
    assert overshoot["none"] > 5 * max(overshoot["back"], overshoot["conditional"], 0.02)


def test_conditional_integration_freezes_the_integrator_while_saturated_and_history_holds_the_applied_input():
    model = linpred.DelaySystem([[-0.2]], [[1.0]], [0.5])
    K = linpred.place_gain(linpred.with_integrators(model, 0), [-1.5, -2.0])
    ctrl = linpred.TrackingFeedback(model, K, 0.05, outputs=0, saturation=0.5, anti_windup="conditional")
    history = ctrl.new_history()
    x = np.array([0.0])
    for k in range(5):
        before = history.state.copy()
        u = ctrl.control(k * 0.05, x, history, [2.0])
        history.push(u)
        assert abs(u[0]) == 0.5 and history.lag(1)[0] == u[0]
        assert np.array_equal(history.state, before)  # saturated: zeta frozen
    free = linpred.TrackingFeedback(model, K, 0.05, outputs=0)
    history = free.new_history()
    u = free.control(0.0, [0.25], history, [1.0])
    history.push(u)
    assert history.state[0] == pytest.approx(0.05 * (1.0 - 0.25), abs=1e-15)  # zeta_1 = dt (r_0 - C_r x_0)


def test_refusals_name_why():
    one_input = linpred.DelaySystem(np.diag([-1.0, -2.0]), [[1.0], [1.0]], [0.1])
    with pytest.raises(ValueError, match=r"Cannot track 2 outputs .* with 1 input"):
        linpred.with_integrators(one_input, [0, 1])
    blocked = linpred.DelaySystem(np.diag([-1.0, -2.0]), [[1.0], [1.0]], [0.1], C=[[2.0, -4.0]])
    with pytest.raises(linpred.errors.NotStabilizableError, match=r"transmission zero at s = 0"):
        linpred.with_integrators(blocked, 0)
    with pytest.raises(linpred.errors.NotStabilizableError, match=r"transmission zero at s = 0"):
        linpred.TrackingFeedback(blocked, [[-1.0, -1.0, 1.0]], 0.1, outputs=0)
    with pytest.raises(ValueError, match=r"not an output of the model"):
        linpred.with_integrators(MODEL, "speed")
    with pytest.raises(ValueError, match=r"the same fraction of `dt`.*channel 1's 5.714"):  # 2.857 and 5.714 samples
        linpred.TrackingFeedback(MIMO, np.zeros((2, 5)), 0.07, outputs=[0, 1])
    with pytest.raises(ValueError, match=r"with an observer needs input plus sensor delays that are whole multiples"):
        linpred.TrackingFeedback(MODEL.with_output_delays([0.1]), _gain(), 0.07, outputs=0, measures="output",
                                 observer_poles=[-3.0, -4.0])
    with pytest.raises(ValueError, match=r"no `saturation` is given"):
        linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=0, anti_windup=1.0)
    with pytest.raises(ValueError, match=r"back-calculation gain"):
        linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=0, saturation=1.0, anti_windup="clamp")
    with pytest.raises(ValueError, match=r"u_min < u_max"):
        linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=0, saturation=(1.0, -1.0))
    with pytest.raises(ValueError, match=r"must be measured"):
        linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=[[1.0, 0.0]], measures="output", L=[[0.5], [0.5]])
    with pytest.raises(ValueError, match=r"integral action needs K = \[K_x, K_I\] of shape \(1, 3\)"):
        linpred.TrackingFeedback(MODEL, [[-1.0, -1.0]], DT, outputs=0)
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"not Hurwitz") as caught:
        linpred.TrackingFeedback(MODEL, [[0.0, 0.0, 1.0]], DT, outputs=0)
    assert caught[0].filename == __file__  # the warning names the user's line


def test_step_info_of_a_first_order_decay_is_its_closed_form():
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.0])
    dt, T = 0.01, 12.0
    run = linpred.simulate(plant, linpred.NominalFeedback([[0.0]], dt=dt), [1.0], T=T)  # x = e^-t
    info = linpred.step_info(run, [[1.0]])
    assert info.target[0] == pytest.approx(np.exp(-T), rel=1e-12) and info.initial[0] == 1.0
    assert info.rise_time[0] == pytest.approx(np.log(9.0), abs=dt)  # 90% to 10% of the way
    assert info.settling_time[0] == pytest.approx(np.log(50.0), abs=dt)
    assert info.overshoot[0] == 0.0
    e = np.exp(-T)
    assert info.iae[0] == pytest.approx(1 - e - T * e, rel=1e-4)  # int |e^-T - e^-t| dt
    assert info.itae[0] == pytest.approx(1 - (1 + T) * e - T ** 2 * e / 2, rel=1e-4)


def test_step_info_and_plot_of_a_tracking_run():
    import matplotlib.pyplot as plt

    K_x = linpred.place_gain(MODEL, [-1.0, -2.0])
    ctrl = linpred.TrackingFeedback(MODEL, K_x, DT, outputs=0, integral=False)
    run = linpred.simulate(MODEL, ctrl, [0.0, 0.0], T=20.0, reference=2.0, disturbance=lambda t: [0.5])
    info = run.step_info()
    assert info.outputs == ("y[0]",) and info.target[0] == 2.0
    assert info.steady_state_error[0] == run.tracking_error[0, -1] and abs(info.steady_state_error[0]) > 0.1
    assert info.overshoot[0] == pytest.approx(100 * max(run.x[0].max() - 2.0, 0) / 2.0, abs=1e-9)
    assert "overshoot" in info.summary and info.as_dict()["output"] == ["y[0]"]
    states, _ = run.plot()
    assert [line.get_label() for line in states.get_lines()].count("reference y[0]") == 1
    plt.close(states.figure)
    with pytest.raises(ValueError, match=r"`outputs` is needed"):
        linpred.step_info(linpred.simulate(MODEL, linpred.NominalFeedback(K_x, dt=DT), [1.0, 0.0], T=1.0))
    with pytest.raises(ValueError, match=r"run.trace\(b\)"):
        linpred.step_info(linpred.simulate(MODEL, ctrl, [[0.0, 1.0], [0.0, 0.0]], T=1.0, reference=1.0))


def test_export_c_writes_a_tracking_controller_and_refuses_a_saturated_one(tmp_path):
    """Its form exports (tests/test_export_forms.py runs the code); the clipped loop is not linear: refused."""
    for K, integral in ((_gain(), True), (linpred.place_gain(MODEL, [-1.0, -2.0]), False)):
        ctrl = linpred.TrackingFeedback(MODEL, K, DT, outputs=0, integral=integral)
        out = linpred.export_c(ctrl, tmp_path / str(integral), plant=PLANT)
        assert (out.q, out.p_r) == (1 if integral else 0, 1)
        assert out.spectral_radius == linpred.loop_stability(PLANT, ctrl).spectral_radius
    ctrl = linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=0, saturation=1.0, anti_windup="conditional")
    with pytest.raises(ValueError, match=r"clips its input to actuator limits .* the saturated loop is not linear"):
        linpred.export_c(ctrl, tmp_path / "saturated")


@pytest.mark.slow
def test_the_exact_analyses_answer_for_the_tracking_controller():
    ctrl = linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=0)
    loop = linpred.lifted_loop(PLANT, ctrl)
    h, total = loop.E.copy(), 0.0
    for _ in range(3000):  # sum_k ||C_x M^(k-1) E||^2, the impulse response from the load to x
        total += float(np.sum((loop.C[:2] @ h) ** 2))
        h = loop.M @ h
    assert linpred.h2_norm(PLANT, ctrl).value == pytest.approx(np.sqrt(total), rel=1e-9)
    margin = linpred.mismatch_margin(MODEL, ctrl)
    assert 0 < margin.margin < np.inf
    for delta in (-0.98 * margin.margin, 0.98 * margin.margin):
        assert linpred.loop_stability(MODEL.with_delays(MODEL.delays * (1 + delta)), ctrl).stable
    closed = linpred.closed_loop(PLANT, ctrl)
    assert "int(e_y[0])" in closed.state_labels


@pytest.mark.parametrize("anti_windup", [2.0, "conditional"])
def test_a_saturated_batch_runs_as_its_traces(anti_windup):
    model = linpred.DelaySystem([[-0.2]], [[1.0]], [0.5])
    K = linpred.place_gain(linpred.with_integrators(model, 0), [-1.5, -2.0])
    ctrl = linpred.TrackingFeedback(model, K, 0.05, outputs=0, saturation=(-0.3, 0.5), anti_windup=anti_windup)
    x0 = np.array([[0.0, 1.5, -1.0]])
    batch = linpred.simulate(model, ctrl, x0, T=10.0, reference=2.0)
    for b in range(3):
        one = linpred.simulate(model, ctrl, x0[:, b], T=10.0, reference=2.0)
        assert np.allclose(batch.x[:, b], one.x, rtol=1e-12, atol=1e-14)  # the same loop, up to rounding
        assert np.allclose(batch.u[:, b], one.u, rtol=1e-12, atol=1e-14)
    assert batch.u.max() == 0.5 and batch.u.min() == -0.3


def test_feedforward_with_an_observer_and_outputs_given_as_a_matrix():
    model = MODEL.with_output_delays([0.1])
    K_x = linpred.place_gain(MODEL, [-1.0, -2.0])
    ctrl = linpred.TrackingFeedback(model, K_x, DT, outputs="y[0]", measures="output", integral=False,
                                    observer_poles=[-3.0, -4.0])
    assert (ctrl.linear_form().measures, ctrl.linear_form().q) == ("output", 2)
    _, z = _fixed_point(model, ctrl, np.zeros(1), np.array([1.5]))
    assert abs(z[0] - 1.5) < 1e-12  # matched, no load: no offset
    assert np.array_equal(linpred.with_integrators(MODEL, [[1.0, 0.0]]).A, linpred.with_integrators(MODEL, 0).A)
    with pytest.raises(ValueError, match=r"call control first"):
        _ = ctrl.new_history().upcoming


@pytest.mark.parametrize("measures", ["state", "output"])
def test_the_predictions_are_the_realized_state_and_integrators_one_delay_later(measures):
    """Matched, no load, a constant reference: P_x,i(t_k) = x_{k + d_i} and P_zeta,i(t_k) = zeta_{k + d_i + l}.

    ``zeta_k = dt sum_{j<k} (r_j - y_j)`` is the controller's integrator of what it measures (``y = C_r x``
    measuring the state); measuring outputs ``l`` samples late, the integral up to ``x_{k + d_i}`` is the one it
    holds ``l`` samples after that.
    """
    outputs, dt = ["y[0]", "y[1]"], 0.02
    model = MIMO if measures == "state" else MIMO.with_output_delays([0.06, 0.06])
    K = linpred.place_gain(linpred.with_integrators(MIMO, outputs), [-0.8, -1.0, -1.3, -1.6, -2.0])
    observer = {} if measures == "state" else {"observer_poles": [-3.0, -3.5, -4.0]}
    ctrl = linpred.TrackingFeedback(model, K, dt, outputs=outputs, measures=measures, **observer)
    run = linpred.simulate(model, ctrl, [0.0, 0.0, 0.0], T=4.0, reference=[1.0, -0.5])
    P, N = run.predictions, run.t.size
    assert P.shape == (2, 5, N) and ctrl.prediction_labels[3:] == ("int(e_y[0])", "int(e_y[1])")
    measured, lag = (MIMO.C @ run.x, 0) if measures == "state" else (run.y, 3)
    zeta = np.concatenate([np.zeros((2, 1)), dt * np.cumsum(run.r - measured, axis=1)], axis=1)  # zeta_0..zeta_N+1
    for i, d in enumerate(np.rint(MIMO.delays / dt).astype(int)):
        assert np.abs(P[i, :3, :N - d] - run.x[:, d:]).max() <= 1e-12 * np.abs(run.x).max()
        assert np.abs(P[i, 3:, :N - d - lag] - zeta[:, d + lag:N]).max() <= 1e-12 * np.abs(zeta).max()
    assert np.abs(P[1, :3, :N - 20] - run.x[:, 10:N - 10]).max() > 0.01  # the channels predict different horizons


def test_the_feedforward_law_does_not_record_predictions():
    ctrl = linpred.TrackingFeedback(MODEL, linpred.place_gain(MODEL, [-1.0, -2.0]), DT, outputs=0, integral=False)
    assert not ctrl.predicts and ctrl.prediction_kernel is None
    assert linpred.simulate(MODEL, ctrl, [0.0, 0.0], T=1.0, reference=1.0).predictions is None
    with pytest.raises(ValueError, match="integral=False does not predict"):
        ctrl.predict(0.0, [0.0, 0.0], ctrl.new_history(), [1.0])


#: The two-input plant with delays 11.5 and 21.5 samples of dt = 0.02: one fraction, f = 1/2.
HALF = MIMO.with_delays([0.23, 0.43])


@pytest.mark.parametrize("model, dt, f", [(HALF, 0.02, 0.5), (MODEL, 0.021, 0.3 / 0.021 - 14)])
def test_fractional_delays_matched_spectrum_is_the_augmented_plant_on_the_shifted_grid(model, dt, f):
    """Delays (w_i + f) dt: the inputs switch at t_j + f dt, and on that grid [X(t_j + f dt); zeta_{j+1}] moves by
    F_a = [[F, 0], [-dt C_r F_(1-f), I]], G_a = [G; -dt C_r G_(1-f)] (the flow over the rest of the step)."""
    outputs = [0, 1][:model.p]
    n, p_r = model.n, len(outputs)
    augmented = linpred.with_integrators(model, outputs)
    K = linpred.place_gain(augmented, [-0.8, -1.0, -1.3, -1.6, -2.0][:n + p_r])
    ctrl = linpred.TrackingFeedback(model, K, dt, outputs=outputs)
    F, G = _sampled_pair(model.A, model.B, dt)
    F_rest, G_rest = _sampled_pair(model.A, model.B, (1 - f) * dt)
    C_r = model.C[outputs]
    F_a = np.block([[F, np.zeros((n, p_r))], [-dt * C_r @ F_rest, np.eye(p_r)]])
    G_a = np.vstack([G, -dt * C_r @ G_rest])
    expected = np.linalg.eigvals(F_a + G_a @ K)
    found = np.linalg.eigvals(linpred.lifted_loop(model, ctrl).M)
    found = found[np.argsort(-np.abs(found))]
    assert np.abs(found[n + p_r:]).max() < 0.5
    assert np.abs(np.sort_complex(found[:n + p_r]) - np.sort_complex(expected)).max() < 1e-12
    assert np.allclose(ctrl.augmented[0], F_a, rtol=1e-12, atol=1e-14)
    continuous = linpred.PredictorFeedback(augmented, K, dt, method="continuous")  # any delays
    reference = np.abs(np.linalg.eigvals(linpred.lifted_loop(augmented, continuous).M)).max()
    assert np.log(np.abs(expected).max()) == pytest.approx(np.log(reference), rel=0.05)


@pytest.mark.slow
def test_fractional_delays_leave_no_offset_under_a_load_and_a_model_error():
    outputs = [0, 1]
    K = linpred.place_gain(linpred.with_integrators(HALF, outputs), [-0.8, -1.0, -1.3, -1.6, -2.0])
    ctrl = linpred.TrackingFeedback(HALF, K, 0.02, outputs=outputs)
    plant = linpred.DelaySystem(HALF.A * 1.1, HALF.B * 0.9, HALF.delays * 1.05, C=HALF.C)  # delays off the grid too
    assert linpred.loop_stability(plant, ctrl).stable
    d = np.array([0.3, -0.2])
    run = linpred.simulate(plant, ctrl, [0.0, 0.0, 0.0], T=60.0, reference=[1.0, -0.5], disturbance=lambda t: d)
    assert np.abs(run.tracking_error[:, -200:]).max() < 1e-9
    assert np.abs(run.tracking_error[:, :50]).max() > 0.1  # it did have an error to remove


def test_fractional_delays_predict_the_state_where_the_input_switches_and_the_integrator_after_it():
    """Matched: P_x,i(t_k) = X(t_{k + w_i} + f dt) (one flow of f dt from the run's samples) and
    P_zeta,i(t_k) = zeta_{k + w_i + 1}."""
    dt, f, whole = 0.02, 0.5, np.array([11, 21])
    K = linpred.place_gain(linpred.with_integrators(HALF, [0, 1]), [-0.8, -1.0, -1.3, -1.6, -2.0])
    ctrl = linpred.TrackingFeedback(HALF, K, dt, outputs=[0, 1])
    run = linpred.simulate(HALF, ctrl, [0.3, 0.0, -0.2], T=3.0, reference=[1.0, -0.5])
    P, N = run.predictions, run.t.size
    F_f, G_f = _sampled_pair(HALF.A, HALF.B, f * dt)
    u = np.concatenate([np.zeros((2, 30)), run.u], axis=1)  # u[:, 30 + k] = u_k, zero before t = 0
    zeta = np.concatenate([np.zeros((2, 1)), dt * np.cumsum(run.tracking_error, axis=1)], axis=1)
    for i, w in enumerate(whole):
        k = np.arange(N - w)
        acting = np.stack([u[c, 30 + k + w - whole[c] - 1] for c in range(2)])  # on [t_{k+w}, t_{k+w} + f dt)
        between = F_f @ run.x[:, k + w] + G_f @ acting
        assert np.abs(P[i, :3, :N - w] - between).max() <= 1e-12 * np.abs(between).max()
        assert np.abs(P[i, 3:, :N - w - 1] - zeta[:, w + 1:N]).max() <= 1e-12 * np.abs(zeta).max()


def test_plot_predictions_of_a_tracking_run_draws_the_plants_states():
    import matplotlib.pyplot as plt
    from linpred.plot import plot_predictions

    ctrl = linpred.TrackingFeedback(MODEL, _gain(), DT, outputs=0)
    run = linpred.simulate(MODEL, ctrl, [0.0, 0.0], T=3.0, reference=1.0)
    ax = plot_predictions(run)
    lines = ax.get_lines()
    assert len(lines) == 4  # x[0], x[1] and their predictions: the integrator has no realized curve here
    assert np.allclose(lines[1].get_ydata(), run.predictions[0, 0, :run.t.size - 6])
    plt.close(ax.figure)
    with pytest.raises(ValueError, match="states"):
        plot_predictions(run, states=[2])
