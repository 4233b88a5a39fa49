"""One exact engine for every linear sampled controller: the linear form, the one lifted loop, python-control's
controllers and references, each against an independent construction (python-control's own loop with
whole-sample delays z^-d, a lifted matrix assembled here from the formulas, separation, or a hand-written loop)."""

import control
import numpy as np
import pytest
import scipy.linalg

import linpred
from linpred.exact import lifted
from linpred.loop.form import LinearForm, linear_form_of

DT = 0.1
A = np.array([[0.0, 1.0], [-1.0, -1.5]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])


def pi_controller(kp=2.0, Ti=2.0, dt=DT):
    """A PI controller kp (1 + 1 / (Ti s)) sampled with a zero-order hold, as python-control makes it."""
    return control.sample_system(control.tf([kp * Ti, kp], [Ti, 0.0]), dt, "zoh")


def delay(samples, dt=DT):
    """z^-d as a python-control transfer function."""
    return control.tf([1.0], [1.0] + [0.0] * samples, dt)


def zoh_plant(dt=DT, outputs=C):
    return control.sample_system(control.ss(A, B, outputs, 0.0), dt, "zoh")


def flow(dt):
    """F = e^(A dt), G = int_0^dt e^(A s) ds B by one block exponential (scipy, not linpred)."""
    n, m = B.shape
    block = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return block[:n, :n], block[:n, n:]


# --- a PI from python-control on a delayed plant ------------------------------------------------

@pytest.mark.parametrize("input_samples, output_samples", [(3, 2), (5, 1), (0, 4)])
def test_pi_spectral_radius_is_that_of_python_controls_own_loop(input_samples, output_samples):
    # the design plant's delays (3, 2), then plants whose delays are not those: longer input, shorter sensor, ...
    plant = linpred.DelaySystem(A, B, [input_samples * DT], C=C, output_delays=[output_samples * DT])
    Cz = pi_controller()
    ctrl = linpred.from_control(Cz)
    reference = control.feedback(delay(output_samples) * zoh_plant() * delay(input_samples) * Cz, 1)
    expected = np.abs(control.poles(reference)).max()
    found = linpred.loop_stability(plant, ctrl)
    assert found.spectral_radius == pytest.approx(expected, rel=0, abs=1e-10)
    dense = np.abs(np.linalg.eigvals(linpred.lifted_loop(plant, ctrl).M)).max()
    assert dense == pytest.approx(expected, rel=0, abs=1e-10)


def test_pi_loop_at_fractional_delays_steps_as_the_simulation():
    plant = linpred.DelaySystem(A, B, [0.33], C=C, output_delays=[0.17])  # 3.3 and 1.7 samples
    ctrl = linpred.from_control(pi_controller())
    loop = linpred.lifted_loop(plant, ctrl)
    x0 = np.array([1.0, -0.5])
    run = linpred.simulate(plant, ctrl, x0, 3.0, reference=0.7)
    z, r = loop.state(x0), np.array([0.7])
    for k in range(run.t.size):  # [x_k; u_k] = C z_k + [0; D_r] r_k
        np.testing.assert_allclose(loop.C @ z + np.concatenate([[0.0, 0.0], loop.form.D_r @ r]),
                                   np.concatenate([run.x[:, k], run.u[:, k]]), rtol=0, atol=1e-12)
        z = loop.M @ z + loop.R @ r


def test_pi_simulation_is_python_controls_forced_response():
    plant = linpred.DelaySystem(A, B, [0.3], C=C, output_delays=[0.2])
    Cz = pi_controller()
    rng = np.random.default_rng(4)
    t = np.arange(81) * DT
    r, d = rng.standard_normal(t.size), 0.3 * rng.standard_normal(t.size)
    run = linpred.simulate(plant, linpred.from_control(Cz), [0.0, 0.0], t[-1], reference=r[None], disturbance=d[None])
    P, Din, Dout = zoh_plant(), delay(3), delay(2)
    to_y = control.forced_response(control.feedback(Dout * P * Din * Cz, 1), t, r).outputs \
        + control.forced_response(control.feedback(Dout * P, Din * Cz), t, d).outputs
    to_u = control.forced_response(control.feedback(Cz, Dout * P * Din), t, r).outputs \
        - control.forced_response(control.feedback(Cz * Dout * P, Din), t, d).outputs
    np.testing.assert_allclose(run.y[0], to_y, rtol=0, atol=1e-10)
    np.testing.assert_allclose(run.u[0], to_u, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(run.r, r[None])


def test_mismatch_margin_and_h2_norm_answer_for_a_pi():
    plant = linpred.DelaySystem(A, B, [0.3], C=C, output_delays=[0.2])
    Cz = pi_controller()
    ctrl = linpred.from_control(Cz)
    margin = linpred.mismatch_margin(plant, ctrl)
    assert 0.1 < margin.upper < 1 and abs(abs(margin.upper_mode) - 1) < 1e-6
    for factor, stable in ((0.99, True), (1.01, False)):
        assert linpred.loop_stability(plant.with_delays([0.3 * (1 + factor * margin.upper)]), ctrl).stable is stable
    # H2 from the load disturbance to x: python-control's loop with the state as output, by a Lyapunov equation
    P = zoh_plant(outputs=np.vstack([np.eye(2), C]))
    sensor = control.append(control.ss([], [], [], np.eye(2), DT), delay(2))
    pick_y = control.ss([], [], [], [[0.0, 0.0, 1.0]], DT)
    loop = control.feedback(sensor * P, control.ss(delay(3)) * control.ss(Cz) * pick_y)
    gram = scipy.linalg.solve_discrete_lyapunov(loop.A, loop.B @ loop.B.T)
    expected = np.sqrt(np.trace(loop.C[:2] @ gram @ loop.C[:2].T))
    assert linpred.h2_norm(plant, ctrl).value == pytest.approx(expected, rel=1e-9)


def test_from_control_checks_its_argument():
    continuous = control.tf([2.0, 1.0], [1.0, 0.0])
    with pytest.raises(ValueError, match=r"continuous-time.*control.sample_system\(C, dt, 'zoh'\) \(or 'tustin'\)"):
        linpred.from_control(continuous)
    with pytest.raises(ValueError, match=r"`dt`=0.05 differs from the sample period of `C` \(0.1\)"):
        linpred.from_control(pi_controller(), dt=0.05)
    with pytest.raises(ValueError, match=r"unspecified period \(dt=True\); give the period"):
        linpred.from_control(control.tf([1.0], [1.0, -0.5], True))
    assert linpred.from_control(control.tf([1.0], [1.0, -0.5], True), dt=0.2).dt == 0.2
    with pytest.raises(TypeError, match=r"`C` must be a discrete-time control.StateSpace or control.TransferFunction"):
        linpred.from_control(np.eye(2))
    with pytest.raises(ValueError, match=r"`measures` must be one of \('state', 'output'\)"):
        linpred.from_control(pi_controller(), measures="y")
    plant = linpred.DelaySystem(A, B, [0.3], C=C, output_delays=[0.2])
    with pytest.raises(ValueError, match=r"`controller` samples every dt=0.1 but `dt`=0.05"):
        linpred.simulate(plant, linpred.from_control(pi_controller()), [0.0, 0.0], 1.0, dt=0.05)
    with pytest.raises(ValueError, match=r"`C` cannot be realized in state space .*control.append"):
        linpred.from_control(control.tf([[[1.0], [0.0]], [[0.0], [1.0, 0.5]]],
                                        [[[1.0, -0.5], [1.0]], [[1.0], [1.0, 0.2]]], DT))
    two = linpred.from_control(control.append(control.ss(pi_controller()), control.ss(pi_controller())))
    with pytest.raises(ValueError, match=r"`controller` drives m=2 inputs; `plant` has m=1"):
        linpred.loop_stability(plant, two)
    with pytest.raises(ValueError, match=r"`controller` reads p=2 measured outputs; `plant` has p=1"):
        linpred.simulate(plant, two, [0.0, 0.0], 1.0)
    wide = linpred.DelaySystem(A, np.eye(2), [0.3, 0.1], C=C, output_delays=[0.2])
    with pytest.raises(ValueError, match=r"`controller` reads p=2 measured outputs; `plant` has p=1"):
        linpred.loop_stability(wide, two)
    state = linpred.from_control(pi_controller(), measures="state")  # one input: reads x of one state
    with pytest.raises(ValueError, match=r"`controller` was built for n=1 states and m=1 inputs; `plant` has n=2"):
        linpred.closed_loop(plant, state)


# --- a user's controller that gives only its linear form ----------------------------------------

class UserPI:
    """A PI on the first state, u = -kp x0 + xi, xi+ = xi - ki dt x0: only linear_form(), no linpred base."""

    def __init__(self, kp, ki, dt):
        self.kp, self.ki, self.dt = kp, ki, dt

    def linear_form(self):
        return LinearForm.build(self.dt, A_xi=[[1.0]], B_w=[[-self.ki * self.dt, 0.0]], C_xi=[[1.0]],
                                D_w=[[-self.kp, 0.0]])


def hand_loop(kp, ki, dt, d):
    """The lifted matrix of UserPI on the plant with a delay of d whole samples, from the formulas:
    z = [x; xi; u_(k-1), ..., u_(k-d)], x+ = F x + G u_(k-d), xi+ = xi - ki dt x0, u_k = -kp x0 + xi."""
    F, G = flow(dt)
    size = 3 + d
    M = np.zeros((size, size))
    u = np.zeros(size)
    u[0], u[2] = -kp, 1.0
    M[:2, :2] = F
    M[2, 0], M[2, 2] = -ki * dt, 1.0
    if d:
        M[:2, 2 + d] += G[:, 0]
        M[3] = u
        M[np.arange(4, size), np.arange(3, size - 1)] = 1.0
    else:
        M[:2] += np.outer(G[:, 0], u)
    return M, u


@pytest.mark.parametrize("d", [0, 4])
def test_a_users_linear_form_is_analyzed_and_simulated_exactly(d):
    user = UserPI(1.5, 1.0, DT)
    plant = linpred.DelaySystem(A, B, [d * DT])
    M, u_row = hand_loop(1.5, 1.0, DT, d)
    expected = np.abs(np.linalg.eigvals(M)).max()
    assert linpred.loop_stability(plant, user).spectral_radius == pytest.approx(expected, rel=0, abs=1e-10)
    assert linpred.closed_loop(plant, user).nstates == M.shape[0]
    run = linpred.simulate(plant, user, [1.0, 0.0], 4.0)
    assert type(run.controller) is UserPI and run.r is None
    z = np.zeros(M.shape[0])
    z[:2] = [1.0, 0.0]
    for k in range(run.t.size):
        np.testing.assert_allclose(run.x[:, k], z[:2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.u[0, k], u_row @ z, rtol=0, atol=1e-12)
        z = M @ z


def test_linear_form_of_says_what_to_provide():
    class Bare:
        dt, m, history_length = 0.1, 1, 0

        def control(self, t, x, history):
            return -x

    class Wrong:
        def linear_form(self):
            return np.eye(2)

    with pytest.raises(TypeError, match=r"must be a linear sampled controller: an object with a method "
                                        r"`linear_form\(\)` that returns a linpred.loop.form.LinearForm .*found Bare"):
        linear_form_of(Bare())
    with pytest.raises(TypeError, match=r"`controller.linear_form\(\)` must return a linpred.loop.form.LinearForm .*"
                                        r"Wrong's returned ndarray"):
        linpred.loop_stability(linpred.DelaySystem(A, B, [0.2]), Wrong())
    form = LinearForm.build(DT, D_w=[[1.0]])
    assert linear_form_of(form) is form


# --- linpred's own controllers in the one loop --------------------------------------------------

def design(rng):
    model = linpred.DelaySystem(A, np.array([[0.0, 1.0], [1.0, 0.5]]), [0.2, 0.4], C=[[1.0, 0.0], [0.0, 1.0]],
                                output_delays=[0.1, 0.2])
    return model, linpred.place_gain(model, [-1.0, -1.5])


def test_state_laws_give_their_kernel_as_form(rng):
    model, K = design(rng)
    for ctrl in (linpred.PredictorFeedback(model, K, DT), linpred.NominalFeedback(K, dt=DT)):
        form = ctrl.linear_form()
        assert (form.q, form.measures, form.history_length) == (0, "state", ctrl.history_length)
        np.testing.assert_array_equal(form.kernel, ctrl.kernel)
        np.testing.assert_array_equal(form.H[1:].transpose(1, 2, 0), ctrl.history_gain)
    with pytest.raises(ValueError, match=r"no sample period \(dt=None\).*NominalFeedback\(K, dt=0.01\)"):
        linpred.NominalFeedback(K).linear_form()


def test_observer_form_is_its_maps(rng):
    model, K = design(rng)
    ctrl = linpred.ObserverPredictorFeedback(model, K, DT, observer_poles=[-4.0, -5.0])
    form = ctrl.linear_form()
    n, m, L = ctrl.n, ctrl.m, ctrl.history_length
    assert (form.q, form.measures, form.p_w, form.history_length) == (n, "output", ctrl.p, L)
    data = rng.standard_normal(n + L * m)
    xi, held = data[:n], data[n:].reshape(L, m)  # held[l - 1] = u_(k-l)
    y, u = rng.standard_normal(ctrl.p), rng.standard_normal(m)
    np.testing.assert_allclose(form.C_xi @ xi + sum(form.H[l] @ held[l - 1] for l in range(1, L + 1)),
                               ctrl.control_kernel @ data, rtol=0, atol=1e-13)
    next_xi = form.A_xi @ xi + form.B_w @ y + form.G[0] @ u + sum(form.G[l] @ held[l - 1] for l in range(1, L + 1))
    np.testing.assert_allclose(next_xi, ctrl.observer_kernel @ data + ctrl.observer_gain @ y
                               + ctrl.observer_input @ u, rtol=0, atol=1e-13)
    assert not form.D_w.any()


def nonzero_spectrum(M, floor=0.1):
    z = np.linalg.eigvals(M)
    return np.sort_complex(z[np.abs(z) > floor])


def test_matched_loops_have_the_separated_spectrum(rng):
    model, K = design(rng)
    F, G = flow(DT)[0], scipy.linalg.expm(np.block([[A, model.B], [np.zeros((2, 4))]]) * DT)[:2, 2:]
    closed = np.linalg.eigvals(F + G @ K)
    predictor = linpred.lifted_loop(model, linpred.PredictorFeedback(model, K, DT))
    np.testing.assert_allclose(nonzero_spectrum(predictor.M), np.sort_complex(closed), rtol=0, atol=1e-9)
    observer = linpred.ObserverPredictorFeedback(model, K, DT, observer_poles=[-4.0, -5.0])
    loop = linpred.lifted_loop(model, observer)
    expected = np.concatenate([closed, np.exp(np.array([-4.0, -5.0]) * DT)])
    np.testing.assert_allclose(nonzero_spectrum(loop.M), np.sort_complex(expected), rtol=0, atol=1e-8)
    assert loop.dynamic == 4 and loop.q == 2 and loop.p == 2 and predictor.p == 0


def test_nominal_law_loop_is_the_hand_assembled_one_under_mismatch(rng):
    # u_k = K x_k on a plant with other matrices and whole delays of 2 and 4 samples: z = [x; u0 lags; u1 lags]
    model, K = design(rng)
    B_plant = model.B + 0.1 * rng.standard_normal((2, 2))
    A_plant = A + 0.1 * rng.standard_normal((2, 2))
    plant = linpred.DelaySystem(A_plant, B_plant, [0.2, 0.4])
    block = scipy.linalg.expm(np.block([[A_plant, B_plant], [np.zeros((2, 4))]]) * DT)
    F, G = block[:2, :2], block[:2, 2:]
    M = np.zeros((8, 8))
    M[:2, :2] = F
    M[:2, 3] += G[:, 0]   # u0 arrives 2 samples late: u_(k-2)[0] at index 2 + 1
    M[:2, 7] += G[:, 1]   # u1 arrives 4 samples late: u_(k-4)[1] at index 4 + 3
    M[2, :2], M[4, :2] = K[0], K[1]
    M[3, 2] = M[5, 4] = M[6, 5] = M[7, 6] = 1.0
    loop = linpred.lifted_loop(plant, linpred.NominalFeedback(K, dt=DT))
    np.testing.assert_allclose(loop.M, M, rtol=0, atol=1e-13)


# --- one order guard --------------------------------------------------------------------------

def test_the_state_and_the_observer_loop_share_one_order_guard(rng, monkeypatch):
    model, K = design(rng)
    far = model.with_delays([60.0, 0.4])  # 600 samples at dt = 0.1 ... 6000 at 0.01
    state = linpred.PredictorFeedback(model, K, 0.01)
    observer = linpred.ObserverPredictorFeedback(model, K, 0.01, observer_poles=[-4.0, -5.0])
    for ctrl, order in ((state, 2 + 6000 + 40), (observer, 4 + 6000 + 60 + 11 + 21)):
        with pytest.raises(ValueError, match=rf"`dt` = 0.01 would have order {order} .*delays \[60, 0.4\]"
                                             r".*more than 5000.*larger `dt`") as error:
            linpred.loop_stability(far, ctrl)
        assert "np.float64" not in str(error.value)
    monkeypatch.setattr(lifted, "MAX_ORDER", 5)  # the one guard, for every loop
    for ctrl in (linpred.NominalFeedback(K, dt=DT), observer, linpred.from_control(control.append(
            control.ss(pi_controller()), control.ss(pi_controller())))):
        with pytest.raises(ValueError, match=r"would have order \d+ .*more than 5"):
            linpred.lifted_loop(model, ctrl)


# --- references ---------------------------------------------------------------------------------

def test_a_reference_is_given_as_a_constant_an_array_or_a_function():
    plant = linpred.DelaySystem(A, B, [0.3], C=C, output_delays=[0.2])
    ctrl = linpred.from_control(pi_controller())
    runs = [linpred.simulate(plant, ctrl, [0.0, 0.0], 2.0, reference=r)
            for r in (0.5, [0.5], np.full((1, 21), 0.5), lambda t: 0.5)]
    for run in runs[1:]:
        np.testing.assert_array_equal(run.u, runs[0].u)
        np.testing.assert_array_equal(run.r, runs[0].r)
    assert runs[0].r.shape == (1, 21) and np.all(runs[0].r == 0.5)
    assert linpred.simulate(plant, ctrl, [0.0, 0.0], 2.0).r is None
    batch = linpred.simulate(plant, ctrl, np.zeros((2, 3)), 2.0, reference=np.full((1, 3, 21), 0.5))
    np.testing.assert_allclose(batch.u[:, 1], runs[0].u, rtol=0, atol=1e-14)
    assert batch.trace(2).r.shape == (1, 21)


def test_a_reference_is_refused_where_no_controller_reads_it():
    plant = linpred.DelaySystem(A, B, [0.3], C=C, output_delays=[0.2])
    with pytest.raises(ValueError, match=r"`reference` is for a controller that reads one \(p_r > 0.*"
                                         r"NominalFeedback has no reference input"):
        linpred.simulate(plant, linpred.NominalFeedback([[-1.0, -1.0]], dt=DT), [0.0, 0.0], 1.0, reference=1.0)
    with pytest.raises(ValueError, match=r"`reference` must"):
        linpred.simulate(plant, linpred.from_control(pi_controller()), [0.0, 0.0], 1.0, reference=[1.0, 2.0])
