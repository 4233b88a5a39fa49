"""Smith predictors (classic and filtered) and the SIMC PI: against closed forms and independent assemblies.

The lifted loop here is assembled in the test from the controller's
LinearForm and the plant's zero-order-hold step with a whole-sample delay
line, and checked against python-control's ``feedback`` of the same loop
built from transfer functions.
"""

import math

import control
import numpy as np
import pytest
from scipy.linalg import expm

import linpred
from linpred.loop.form import LinearForm

DT = 0.1


def zoh(A, B, tau):
    """``(e^{A tau}, int_0^tau e^{A s} ds B)`` by one exponential of the block matrix (independent of linpred)."""
    A, B = np.atleast_2d(A).astype(float), np.atleast_2d(B).astype(float)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    E = expm(block * tau)
    return E[:n, :n], E[:n, n:]


def lifted(form, F, G, C, d):
    """The loop on ``[x_k; xi_k; u_{k-1}; ...; u_{k-L}]`` for the plant ``x_{k+1} = F x_k + G u_{k-d}``, ``y = C x``."""
    n, q, m = F.shape[0], form.q, form.m
    L = max(form.history_length, d, 1)
    size = n + q + L * m

    def held(lag):
        return slice(n + q + (lag - 1) * m, n + q + lag * m)

    u = np.zeros((m, size))  # u_k as a row block over the lifted state
    u[:, :n] = form.D_w @ (C if form.measures == "output" else np.eye(n))
    u[:, n:n + q] = form.C_xi
    for lag in range(1, form.history_length + 1):
        u[:, held(lag)] += form.H[lag]
    M = np.zeros((size, size))
    M[:n, :n] = F
    if d == 0:
        M[:n] += G @ u
    else:
        M[:n, held(d)] += G
    M[n:n + q, :n] = form.B_w @ (C if form.measures == "output" else np.eye(n))
    M[n:n + q, n:n + q] += form.A_xi
    for lag in range(1, form.history_length + 1):
        M[n:n + q, held(lag)] += form.G[lag]
    M[n:n + q] += form.G[0] @ u
    M[held(1)] = u
    M[n + q + m:, n + q:size - m] = np.eye((L - 1) * m)
    return M


def delay_line(d):
    return control.tf([1.0], [1.0] + [0.0] * d, DT)


def clusters(values, floor=0.2, width=1e-3):
    """``(mean, count)`` of the groups of eigenvalues away from the origin, sorted.

    A repeated eigenvalue of a non-normal matrix (a filter's double pole, a
    delay line's zeros) splits by about eps^(1/multiplicity) in floating
    point; the mean of its group is well conditioned.
    """
    values = np.asarray(values)
    values = values[np.abs(values) > floor]
    groups = []
    for value in values[np.lexsort((values.imag, values.real))]:
        for group in groups:
            if abs(value - np.mean(group)) < width:
                group.append(value)
                break
        else:
            groups.append([value])
    return sorted(((complex(np.mean(g)), len(g)) for g in groups), key=lambda c: (c[0].real, c[0].imag))


def same_spectrum(first, second, tol=1e-9):
    """Whether two spectra have the same groups away from the origin, means within `tol`."""
    a, b = clusters(first), clusters(second)
    return len(a) == len(b) and all(ca == cb and abs(ma - mb) < tol for (ma, ca), (mb, cb) in zip(a, b))


def rate(x, start, stop):
    """Growth per sample of a run between two samples, from the largest |x| over the last ten samples before each."""
    size = np.abs(np.atleast_2d(x)).max(axis=0)
    return np.log(size[stop - 10:stop].max() / size[start - 10:start].max()) / (stop - start)


# --- setpoint response of the classic Smith predictor ------------------------------------------------------------

FIRST_ORDER = dict(A=[[-1.0]], B=[[2.0]])


def delay_free_loop(primary, steps, r=1.0, half=False):
    """The primary on the delay-free sampled plant, from python-control: ``y_k`` (and ``y`` half a step later)."""
    F, G = zoh(FIRST_ORDER["A"], FIRST_ORDER["B"], DT)
    plant = control.ss(F, G, [[1.0]], [[0.0]], DT)
    loop = control.feedback(plant * primary, 1)
    response = control.forced_response(loop, np.arange(steps + 1) * DT, np.full(steps + 1, r), return_x=True)
    y = np.asarray(response.outputs).ravel()
    if not half:
        return y
    inputs = control.forced_response(control.feedback(primary, plant), np.arange(steps + 1) * DT,
                                     np.full(steps + 1, r)).outputs.ravel()  # u_k of that loop
    F_h, G_h = zoh(FIRST_ORDER["A"], FIRST_ORDER["B"], DT / 2)
    return y, (F_h[0, 0] * y + G_h[0, 0] * inputs)  # y(t_k + dt/2)


def test_setpoint_response_is_the_delay_free_loops_shifted_by_whole_samples():
    primary = linpred.simc_pi(2.0, 1.0, 0.8, DT)
    plant = linpred.DelaySystem(FIRST_ORDER["A"], FIRST_ORDER["B"], [0.8], C=[[1.0]])
    smith = linpred.SmithPredictor(plant, primary, DT)
    run = linpred.simulate(plant, smith, [0.0], T=15.0, reference=1.0)
    free = delay_free_loop(primary, 150)
    assert np.array_equal(run.y[0, :8], np.zeros(8))
    assert np.abs(run.y[0, 8:] - free[:-8]).max() < 1e-12
    assert abs(free[-1] - 1) < 1e-3  # the loop settled: the comparison covers the whole response


@pytest.mark.parametrize("kind", [linpred.SmithPredictor, linpred.FilteredSmithPredictor])
def test_smith_predictors_declare_what_they_track(kind):
    """r is compared with the fed-back signals: the tracking error, step_info and the norms read them unasked."""
    plant = linpred.DelaySystem(FIRST_ORDER["A"], FIRST_ORDER["B"], [0.8], C=[[0.5]], outputs=["level"])
    primary = linpred.simc_pi(1.0, 1.0, 0.8, DT)
    smith = kind(plant, primary, DT)
    assert np.array_equal(smith.tracked_outputs, [[0.5]]) and smith.output_names == ("level",)
    run = linpred.simulate(plant, smith, [0.0], T=15.0, reference=1.0)
    assert np.array_equal(run.tracking_error, run.r - 0.5 * run.x)
    assert np.abs(run.tracking_error[0, -1]) < 1e-3  # the PI's integral: no offset
    info = linpred.step_info(run)
    assert info.outputs == ("level",)
    assert info.steady_state_error[0] == pytest.approx(linpred.step_info(run, outputs="level").steady_state_error[0])
    unasked = linpred.h2_norm(plant, smith, inputs="reference", outputs="tracking_error")
    named = linpred.h2_norm(plant, smith, inputs="reference", outputs="tracking_error", tracked=[[0.5]])
    assert unasked.outputs == ("e_level",) and unasked.value == named.value
    on_state = kind(plant, [[-1.0]], DT, measures="state")
    assert np.array_equal(on_state.tracked_outputs, np.eye(1)) and on_state.output_names == plant.state_labels


def test_setpoint_response_with_a_sensor_delay_is_shifted_by_both_delays():
    primary = linpred.simc_pi(2.0, 1.0, 0.8, DT)
    plant = linpred.DelaySystem(FIRST_ORDER["A"], FIRST_ORDER["B"], [0.5], C=[[1.0]], output_delays=[0.3])
    run = linpred.simulate(plant, linpred.SmithPredictor(plant, primary, DT), [0.0], T=15.0, reference=1.0)
    free = delay_free_loop(primary, 150)
    assert np.abs(run.y[0, 8:] - free[:-8]).max() < 1e-12
    assert np.abs(run.y[0, :8]).max() == 0


def test_setpoint_response_with_a_fractional_delay_is_the_delay_free_loop_between_samples():
    # D = 9.5 samples: y(t_k) = y_free(t_k - 9.5 dt), half a step after sample k - 10 of the delay-free loop.
    primary = linpred.simc_pi(2.0, 1.0, 0.95, DT)
    plant = linpred.DelaySystem(FIRST_ORDER["A"], FIRST_ORDER["B"], [0.95], C=[[1.0]])
    run = linpred.simulate(plant, linpred.SmithPredictor(plant, primary, DT), [0.0], T=15.0, reference=1.0)
    _, between = delay_free_loop(primary, 150, half=True)
    assert np.abs(run.y[0, 10:] - between[:-10]).max() < 1e-12
    assert np.abs(run.y[0, :10]).max() == 0  # t_9 = 0.9 < D: nothing has arrived yet


def test_setpoint_as_a_function_of_time():
    primary = linpred.simc_pi(2.0, 1.0, 0.8, DT)
    plant = linpred.DelaySystem(FIRST_ORDER["A"], FIRST_ORDER["B"], [0.8], C=[[1.0]])
    stepped = linpred.SmithPredictor(plant, primary, DT)
    run = linpred.simulate(plant, stepped, [0.0], T=12.0, reference=lambda t: 1.0 if t >= 2.0 - 1e-9 else 0.0)
    free = delay_free_loop(primary, 120)
    assert np.abs(run.y[0, 28:] - free[:-28]).max() < 1e-12 and np.abs(run.y[0, :28]).max() == 0


# --- x' = x + u(t - 1): the classic predictor cannot, the filtered one can --------------------------------------

UNSTABLE = linpred.DelaySystem([[1.0]], [[1.0]], [1.0], C=[[1.0]])
PRIMARIES = {"gain 0.5": [[0.5]], "gain 2": [[2.0]], "gain 5": [[5.0]],
             "PI": control.tf([2.0, -1.9], [1.0, -1.0], DT), "lead": control.tf([3.0, -2.4], [1.0, -0.5], DT)}


def unstable_parts():
    F, G = zoh([[1.0]], [[1.0]], DT)
    return F, G, np.array([[1.0]])


@pytest.mark.parametrize("name", list(PRIMARIES))
def test_classic_smith_on_an_unstable_plant_keeps_its_pole_whatever_the_primary(name):
    primary = PRIMARIES[name]
    smith = linpred.SmithPredictor(UNSTABLE, primary, DT)
    F, G, C = unstable_parts()
    M = lifted(smith.linear_form(), F, G, C, 10)
    values = np.linalg.eigvals(M)
    assert np.abs(values - math.exp(DT)).min() < 1e-9
    assert np.abs(values).max() >= math.exp(DT) * (1 - 1e-12)
    # python-control's loop: the plant with its delay line, the Smith predictor from its transfer functions.
    plant = control.ss(F, G, C, [[0.0]], DT)
    model = control.ss(F, G, C, [[0.0]], DT)
    Cp = control.ss([], [], [], primary, DT) if isinstance(primary, list) else control.ss(primary)
    K = control.feedback(Cp, model - model * delay_line(10))
    loop = control.feedback(plant * delay_line(10) * K, 1)
    assert loop.nstates == M.shape[0] + 10  # python-control's model has its own delay line; the lifted loop shares one
    # Its 20 delay states scatter around 0 to |z| ~ 0.14 and perturb the loop's poles near them to ~1e-7.
    assert same_spectrum(values, control.poles(loop), tol=1e-6)
    # Exactly: the plant's mode twice (plant minus delayed model, and the delayed model) and the delay-free loop.
    free = control.feedback(Cp * model, 1)
    assert same_spectrum(values, np.concatenate([[math.exp(DT)] * 2, control.poles(free)]))


def test_classic_smith_on_an_unstable_plant_grows_at_its_rate():
    smith = linpred.SmithPredictor(UNSTABLE, [[2.0]], DT)
    run = linpred.simulate(UNSTABLE, smith, [1.0], T=30.0)
    growth = rate(run.x, 250, 300)
    assert growth == pytest.approx(DT, rel=0.01)  # e^{dt} per sample


def test_filtered_smith_is_stable_on_the_unstable_plant_and_its_radius_is_the_runs_rate():
    fsp = linpred.FilteredSmithPredictor(UNSTABLE, [[1.5]], DT, filter_time=0.5)
    F, G, C = unstable_parts()
    M = lifted(fsp.linear_form(), F, G, C, 10)
    values = np.linalg.eigvals(M)
    radius = np.abs(values).max()
    assert radius < 1
    run = linpred.simulate(UNSTABLE, fsp, [1.0], T=30.0)
    assert rate(run.x, 250, 300) == pytest.approx(math.log(radius), rel=0.01)
    # python-control's loop: u = feedback(C, S) (r - F_r y) around the delayed plant.
    plant = control.ss(F, G, C, [[0.0]], DT) * delay_line(10)
    inner = control.feedback(control.ss([], [], [], [[1.5]], DT), fsp.prediction)
    loop = control.feedback(plant * inner, fsp.filters[0])
    assert loop.nstates == M.shape[0]
    assert same_spectrum(values, control.poles(loop))


def test_two_channels_with_one_delay_on_an_unstable_plant():
    A, B = np.array([[0.5, 1.0], [0.0, -1.0]]), np.eye(2)
    plant = linpred.DelaySystem(A, B, [0.5, 0.5], C=np.eye(2))
    K = linpred.place_gain(linpred.DelaySystem(A, B, [0.0, 0.0]), [-1.0, -1.5])
    F, G = zoh(A, B, DT)
    classic = lifted(linpred.SmithPredictor(plant, -K, DT).linear_form(), F, G, np.eye(2), 5)
    assert np.abs(np.linalg.eigvals(classic)).max() >= math.exp(0.5 * DT) * (1 - 1e-12)
    fsp = linpred.FilteredSmithPredictor(plant, -K, DT)
    radius = np.abs(np.linalg.eigvals(lifted(fsp.linear_form(), F, G, np.eye(2), 5))).max()
    assert radius < 1
    run = linpred.simulate(plant, fsp, [1.0, -1.0], T=30.0)
    assert rate(run.x, 250, 300) == pytest.approx(math.log(radius), rel=0.01)


def test_filtered_smith_prediction_is_g0_times_one_minus_delayed_filter():
    fsp = linpred.FilteredSmithPredictor(UNSTABLE, [[1.5]], DT)
    F, G, C = unstable_parts()
    G0 = control.ss(F, G, C, [[0.0]], DT)
    expected = G0 * (1 - delay_line(10) * fsp.filters[0])  # unstable realization, same transfer function
    for z in np.exp(1j * np.array([0.05, 0.4, 1.3, 3.0])):
        assert abs(fsp.prediction(z) - expected(z)) < 1e-9 * abs(expected(z))
    assert np.abs(np.linalg.eigvals(fsp.prediction.A)).max() < 1


def test_default_filter_meets_the_conditions_with_multiplicity():
    # A double pole at s = 1 (a Jordan block): 1 - z^-d F_r(z) and its derivative vanish at z = e^{dt}.
    plant = linpred.DelaySystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [0.4], C=[[1.0, 0.0]])
    fsp = linpred.FilteredSmithPredictor(plant, [[1.0]], DT)
    num, den = (np.asarray(c[0][0]) for c in (fsp.filters[0].num, fsp.filters[0].den))
    g = np.polysub(np.polymul(den, [1.0] + [0.0] * 4), num)  # z^4 den - num: the numerator of 1 - z^-4 F_r
    lam = math.exp(DT)
    scale = np.polyval(np.abs(g), lam)
    assert abs(np.polyval(g, lam)) < 1e-12 * scale
    assert abs(np.polyval(np.polyder(g), lam)) < 1e-11 * scale
    assert abs(np.polyval(np.polyder(g, 2), lam)) > 1e-3 * scale  # only as often as the pole's multiplicity
    assert float(fsp.filters[0].dcgain()) == pytest.approx(1.0, abs=1e-12)
    assert np.abs(np.linalg.eigvals(fsp.prediction.A)).max() < 1


def test_filtered_smith_rejects_a_constant_load_on_an_integrating_plant():
    # The classic predictor cannot remove a load's offset on an integrator; the filtered one with a PI can.
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.5], C=[[1.0]])
    primary = linpred.simc_pi(1.0, math.inf, 0.5, DT, tau_c=1.0)
    load = np.full((1, 601), 0.2)
    fsp = linpred.simulate(plant, linpred.FilteredSmithPredictor(plant, primary, DT), [0.0], T=60.0,
                           disturbance=load)
    classic = linpred.simulate(plant, linpred.SmithPredictor(plant, primary, DT), [0.0], T=60.0, disturbance=load)
    assert abs(fsp.y[0, -1]) < 1e-6
    assert classic.y[0, -1] == pytest.approx(0.5 * 0.2, abs=1e-6)  # the classic offset: delay times load


def test_default_filter_on_a_stable_plant_is_a_unit_gain_low_pass():
    plant = linpred.DelaySystem(FIRST_ORDER["A"], FIRST_ORDER["B"], [0.5], C=[[1.0]], output_delays=[0.3])
    beta = math.exp(-DT / 0.8)  # filter_time: the dead time, input plus sensor delay
    expected = control.tf([1 - beta, 0.0], [1.0, -beta], DT)
    fsp = linpred.FilteredSmithPredictor(plant, [[1.0]], DT)
    for z in (1.0, 0.5j, -1.0):
        assert abs(fsp.filters[0](z) - expected(z)) < 1e-12


def test_filtered_smith_with_a_unit_filter_is_the_classic_on_a_stable_plant():
    plant = linpred.DelaySystem(FIRST_ORDER["A"], FIRST_ORDER["B"], [0.75], C=[[1.0]], output_delays=[0.12])
    primary = linpred.simc_pi(2.0, 1.0, 0.87, DT)
    runs = [linpred.simulate(plant, cls(plant, primary, DT, **extra), [0.3], T=10.0, reference=1.0)
            for cls, extra in ((linpred.SmithPredictor, {}), (linpred.FilteredSmithPredictor, {"filter": 1.0}))]
    assert np.abs(runs[0].u - runs[1].u).max() < 1e-12


@pytest.mark.parametrize("kind", ["classic", "filtered"])
def test_matched_predictors_drive_the_delay_free_loop_on_two_channels_and_sensor_delays(kind, rng):
    # Matched and at rest, yhat = G0 u whatever the delays (fractional input and sensor delays here): the inputs
    # are those of the primary around the delay-free sampled model, which python-control computes.
    A = rng.normal(size=(3, 3)) - 2.5 * np.eye(3)
    B, C = rng.normal(size=(3, 2)), rng.normal(size=(2, 3))
    plant = linpred.DelaySystem(A, B, [0.25, 0.62], C=C, output_delays=[0.13, 0.3])
    primary = control.ss([[0.95, 0.0], [0.1, 0.8]], [[0.1, 0.0], [0.0, 0.2]], [[0.4, 0.1], [-0.2, 0.5]],
                         [[0.3, 0.0], [0.1, 0.2]], DT)
    r = np.array([1.0, -0.4])
    if kind == "classic":
        controller = linpred.SmithPredictor(plant, primary, DT)
    else:
        controller = linpred.FilteredSmithPredictor(plant, primary, DT,
                                                    filter=[control.tf([0.4], [1.0, -0.6], DT), 1.0])
    run = linpred.simulate(plant, controller, np.zeros(3), T=8.0, reference=r)
    F, G = zoh(A, B, DT)
    model = control.ss(F, G, C, np.zeros((2, 2)), DT)
    expected = control.forced_response(control.feedback(primary, model), np.arange(81) * DT,
                                       np.repeat(r[:, None], 81, axis=1)).outputs
    assert np.abs(run.u - expected).max() < 1e-12 * np.abs(expected).max()


# --- the form is what runs -----------------------------------------------------------------------------------

def form_recursion(form, w, r, u_past, steps):
    """``u_k`` from the LinearForm's matrices alone, for the measurements `w` (p_w, N + 1)."""
    L, m = form.history_length, form.m
    xi = np.zeros(form.q)
    u = np.zeros((m, steps + 1))
    past = [u_past[:, lag] if lag < u_past.shape[1] else np.zeros(m) for lag in range(L)]  # u_{k-1}, ...
    for k in range(steps + 1):
        u_k = form.C_xi @ xi + form.D_w @ w[:, k] + form.D_r @ r
        u_k += sum((form.H[lag] @ past[lag - 1] for lag in range(1, L + 1)), np.zeros(m))
        xi = (form.A_xi @ xi + form.B_w @ w[:, k] + form.B_r @ r + form.G[0] @ u_k
              + sum((form.G[lag] @ past[lag - 1] for lag in range(1, L + 1)), np.zeros(form.q)))
        past = [u_k] + past[:-1] if L else past
        u[:, k] = u_k
    return u


@pytest.mark.parametrize("kind", ["classic", "filtered"])
def test_the_form_is_what_simulate_runs(kind, rng):
    A = rng.normal(size=(3, 3)) - 3 * np.eye(3)
    B = rng.normal(size=(3, 2))
    plant = linpred.DelaySystem(A, B, [0.3, 0.55], C=rng.normal(size=(2, 3)), output_delays=[0.1, 0.2])
    primary = control.ss([[0.9]], [[0.1, -0.2]], [[0.5], [0.3]], [[0.4, 0.1], [-0.2, 0.6]], DT)
    r = np.array([1.0, -0.5])
    extra = {"filter": control.tf([0.3], [1.0, -0.7], DT)} if kind == "filtered" else {}
    cls = linpred.SmithPredictor if kind == "classic" else linpred.FilteredSmithPredictor
    controller = cls(plant, primary, DT, **extra)
    run = linpred.simulate(plant, controller, rng.normal(size=3), T=5.0, u_history=rng.normal(size=(2, 6)),
                           reference=r)
    expected = form_recursion(controller.linear_form(), run.y, r, run.u_past, 50)
    assert np.abs(run.u - expected).max() < 1e-12 * max(1.0, np.abs(expected).max())
    assert isinstance(controller.linear_form(), LinearForm) and controller.linear_form().measures == "output"


def test_state_measuring_smith_on_two_channels_and_a_batch(rng):
    A = np.array([[0.0, 1.0], [-2.0, -1.0]])
    plant = linpred.DelaySystem(A, np.eye(2), [0.2, 0.45])
    K = np.array([[-1.0, 0.0], [0.0, -2.0]])
    smith = linpred.SmithPredictor(plant, -K, DT, measures="state")
    assert smith.n == 2 and smith.linear_form().p_w == 2
    x0 = rng.normal(size=(2, 3))
    batch = linpred.simulate(plant, smith, x0, T=4.0)
    for b in range(3):
        one = linpred.simulate(plant, smith, x0[:, b], T=4.0)
        assert np.abs(batch.u[:, b] - one.u).max() < 1e-12
    expected = form_recursion(smith.linear_form(), one.x, np.zeros(2), one.u_past, 40)
    assert np.abs(one.u - expected).max() < 1e-12


# --- errors ---------------------------------------------------------------------------------------------------

def test_bad_primary_and_model():
    with pytest.raises(TypeError, match="`model` must be a linpred.DelaySystem"):
        linpred.SmithPredictor(np.eye(1), [[1.0]], DT)
    with pytest.raises(TypeError, match="`primary` must be a discrete control.StateSpace or control.Transfer"):
        linpred.SmithPredictor(UNSTABLE, "PI", DT)
    with pytest.raises(ValueError, match=r"`primary` must have shape \(1, 1\)"):
        linpred.SmithPredictor(UNSTABLE, [[1.0, 2.0]], DT)
    with pytest.raises(ValueError, match="`primary` must have 1 input"):
        linpred.SmithPredictor(UNSTABLE, control.tf([[[1.0]], [[1.0]]], [[[1.0, 0.5]], [[1.0, 0.5]]], DT), DT)
    with pytest.raises(ValueError, match="proper transfer function"):
        linpred.SmithPredictor(UNSTABLE, control.tf([1.0, 0.0, 0.0], [1.0, 0.5], DT), DT)
    with pytest.raises(ValueError, match="`measures` must be 'output'"):
        linpred.SmithPredictor(UNSTABLE, [[1.0]], DT, measures="y")
    smith = linpred.SmithPredictor(UNSTABLE, [[1.0]], DT)
    with pytest.raises(ValueError, match="one value per reference signal"):
        linpred.simulate(UNSTABLE, smith, [0.0], T=1.0, reference=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"`reference` must return 1 real number r\(t\); at t=0"):
        linpred.simulate(UNSTABLE, smith, [0.0], T=1.0, reference=lambda t: [t, 1.0])
    with pytest.raises(ValueError, match="`initial_estimate` is not taken by SmithPredictor"):
        linpred.simulate(UNSTABLE, smith, [0.0], T=1.0, initial_estimate=[0.0])


def test_continuous_primary_and_sample_period():
    pi = control.tf([1.0, 1.0], [1.0, 0.0])
    with pytest.raises(ValueError, match=r"continuous-time.*control.sample_system\(C, 0.1, 'zoh'\)"):
        linpred.SmithPredictor(UNSTABLE, pi, DT)
    with pytest.raises(ValueError, match=r"`primary` samples every dt = 0.05 but the predictor every dt = 0.1"):
        linpred.FilteredSmithPredictor(UNSTABLE, control.sample_system(pi, 0.05, "zoh"), DT)
    with pytest.raises(ValueError, match=r"`filter` samples every dt = 0.2"):
        linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT, filter=control.tf([0.5], [1.0, -0.5], 0.2))


def test_filter_conditions():
    with pytest.raises(ValueError, match=r"F_r\(1\) = 1 .*found F_r\(1\) = 0\.5"):
        linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT, filter=control.tf([0.25], [1.0, -0.5], DT))
    with pytest.raises(ValueError, match=r"must vanish, with the multiplicity of the pole.*z = 1\.10517"):
        linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT, filter=control.tf([0.5], [1.0, -0.5], DT))
    with pytest.raises(ValueError, match="must vanish"):  # the classic structure: F_r = 1
        linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT, filter=1.0)
    with pytest.raises(ValueError, match="must be stable"):
        linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT, filter=control.tf([-1.0], [1.0, -2.0], DT))
    with pytest.raises(ValueError, match="a sequence of 1"):
        linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT, filter=[1.0, 1.0])
    with pytest.raises(ValueError, match="`filter_time` sets the default filter"):
        linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT, filter=1.0, filter_time=1.0)
    with pytest.raises(ValueError, match="whole number of samples"):
        linpred.FilteredSmithPredictor(linpred.DelaySystem([[1.0]], [[1.0]], [0.95]), [[2.0]], DT)


def test_an_integrator_reached_through_two_delays_gets_a_filter_without_the_extra_zero():
    plant = linpred.DelaySystem([[0.0]], [[1.0, 0.5]], [0.3, 0.6], C=[[1.0]])
    fsp = linpred.FilteredSmithPredictor(plant, [[1.0], [1.0]], DT)
    assert np.abs(np.linalg.eigvals(fsp.prediction.A)).max() < 1
    assert fsp.filters[0].den[0][0].size == 2  # one condition (F_r(1) = 1 at the integrator): a first-order filter
    G0 = control.ss([[1.0]], [[DT, DT / 2]], [[1.0]], [[0.0, 0.0]], DT)
    for z in np.exp(1j * np.array([0.1, 1.0])):  # S = G0 - F_r G, channel by channel
        expected = G0(z) - fsp.filters[0](z) * G0(z) * np.array([[z ** -3, z ** -6]])
        assert np.abs(fsp.prediction(z) - expected).max() < 1e-9 * np.abs(expected).max()


def test_a_filter_cannot_cancel_one_unstable_pole_reached_through_two_delays():
    plant = linpred.DelaySystem([[0.5]], [[1.0, 1.0]], [0.3, 0.6], C=[[1.0]])
    with pytest.raises(ValueError, match="distinct delays"):
        linpred.FilteredSmithPredictor(plant, [[1.0], [1.0]], DT)


# --- SIMC ----------------------------------------------------------------------------------------------------

def test_simc_pi_is_the_zoh_sampled_rule():
    K, tau, theta = 2.0, 3.0, 0.5
    C = linpred.simc_pi(K, tau, theta, DT)
    Kc, tau_i = tau / (K * 2 * theta), min(tau, 8 * theta)  # tau_c = theta
    expected = control.sample_system(control.tf([Kc * tau_i, Kc], [tau_i, 0.0]), DT, "zoh")
    for z in (1.5, 0.3 + 0.8j, -0.7):
        assert abs(C(z) - expected(z)) < 1e-12 * abs(expected(z))
    short = linpred.simc_pi(K, 10.0, theta, DT, tau_c=0.2)  # tau_I = 4 (0.2 + 0.5) < tau
    assert short.num[0][0][0] == pytest.approx(10.0 / (K * 0.7))
    assert short.num[0][0][1] == pytest.approx(10.0 / (K * 0.7) * (DT / 2.8 - 1))


def test_simc_pi_integrating_plant_and_errors():
    C = linpred.simc_pi(0.5, math.inf, 1.0, DT, tau_c=2.0)  # Kc = 1 / (0.5 * 3), tau_I = 12
    assert C.num[0][0][0] == pytest.approx(1 / 1.5) and C.num[0][0][1] == pytest.approx((DT / 12 - 1) / 1.5)
    with pytest.raises(ValueError, match="`tau_c` is needed"):
        linpred.simc_pi(1.0, 1.0, 0.0, DT)
    with pytest.raises(ValueError, match="`K` must be the plant's gain"):
        linpred.simc_pi(0.0, 1.0, 1.0, DT)
    with pytest.raises(ValueError, match="`theta` must be finite and >= 0"):
        linpred.simc_pi(1.0, 1.0, -1.0, DT)


# --- the exact analyses answer for them directly ------------------------------------------------------------

@pytest.mark.parametrize("name", list(PRIMARIES))
def test_loop_stability_of_the_classic_smith_on_the_unstable_plant_is_at_least_e_dt(name):
    stability = linpred.loop_stability(UNSTABLE, linpred.SmithPredictor(UNSTABLE, PRIMARIES[name], DT))
    assert not stability.stable and stability.spectral_radius >= math.exp(DT) * (1 - 1e-12)


def test_exact_analyses_of_the_filtered_smith_and_the_predictor_match_their_runs():
    smith = linpred.SmithPredictor(UNSTABLE, [[2.0]], DT)
    radius = linpred.loop_stability(UNSTABLE, smith).spectral_radius
    assert rate(linpred.simulate(UNSTABLE, smith, [1.0], T=30.0).x, 250, 300) == pytest.approx(math.log(radius),
                                                                                               rel=0.01)
    for controller in (linpred.FilteredSmithPredictor(UNSTABLE, [[1.5]], DT, filter_time=0.5),
                       linpred.PredictorFeedback(UNSTABLE, [[-2.0]], DT)):
        stability = linpred.loop_stability(UNSTABLE, controller)
        assert stability.stable
        run = linpred.simulate(UNSTABLE, controller, [1.0], T=30.0)
        assert rate(run.x, 250, 300) == pytest.approx(math.log(stability.spectral_radius), rel=0.01)
        system = linpred.closed_loop(UNSTABLE, controller)
        assert np.abs(np.linalg.eigvals(system.A)).max() == pytest.approx(stability.spectral_radius, rel=1e-9)
        assert 0 < linpred.h2_norm(UNSTABLE, controller).value < linpred.hinf_norm(UNSTABLE, controller).value * 10
        assert float(linpred.mismatch_margin(UNSTABLE, controller)) > 0
    assert linpred.h2_norm(UNSTABLE, smith).value == math.inf


# --- PID ------------------------------------------------------------------------------------------------------

def pid(kp, ti, td, tf):
    """``kp (1 + 1 / (ti s) + td s / (tf s + 1))`` sampled with a zero-order hold (python-control)."""
    return control.sample_system(kp * (1 + control.tf([1.0], [ti, 0.0]) + control.tf([td, 0.0], [tf, 1.0])), DT,
                                 "zoh")


def test_a_python_control_pid_as_primary_and_alone():
    plant = linpred.DelaySystem([[0.0, 1.0], [-2.0, -3.0]], [[0.0], [2.0]], [0.8], C=[[1.0, 0.0]])
    C = pid(2.0, 1.5, 0.3, 0.05)
    smith = linpred.SmithPredictor(plant, C, DT)
    run = linpred.simulate(plant, smith, [0.0, 0.0], T=15.0, reference=1.0)
    # Matched: the inputs are the PID's around the delay-free sampled model (python-control).
    F, G = zoh(plant.A, plant.B, DT)
    model = control.ss(F, G, plant.C, [[0.0]], DT)
    expected = control.forced_response(control.feedback(C, model), np.arange(151) * DT, np.ones(151)).outputs
    assert np.abs(run.u[0] - expected).max() < 1e-11 * np.abs(expected).max()
    alone = linpred.from_control(C)
    M = lifted(alone.linear_form(), F, G, plant.C, 8)
    assert linpred.loop_stability(plant, alone).spectral_radius == pytest.approx(np.abs(np.linalg.eigvals(M)).max(),
                                                                                  rel=1e-9)


def test_equal_when_built_alike():
    # FormFeedback compares by its form (as linpred's other controllers by their configuration): runs and
    # scorecards holding one compare by value.
    one, again = (linpred.FilteredSmithPredictor(UNSTABLE, [[1.5]], DT) for _ in range(2))
    assert one == again and hash(one) == hash(again)
    assert one != linpred.FilteredSmithPredictor(UNSTABLE, [[2.0]], DT)
    assert linpred.SmithPredictor(UNSTABLE, [[1.5]], DT) != linpred.FilteredSmithPredictor(UNSTABLE, [[1.5]], DT)


def test_simc_pid_is_the_series_rule_with_a_zoh_sampled_filtered_derivative():
    K, tau1, tau2, theta = 2.0, 3.0, 0.8, 0.5
    C = linpred.simc_pid(K, tau1, tau2, theta, DT, filter_ratio=0.2)
    Kc, tau_i, tau_f = tau1 / (K * 2 * theta), min(tau1, 8 * theta), 0.2 * tau2
    # Independently: the PI of the rule and python-control's ZOH of the filtered derivative.
    lead = control.sample_system(control.tf([tau2, 1.0], [tau_f, 1.0]), DT, "zoh")
    for z in (1.5, 0.3 + 0.8j, -0.7):
        expected = Kc * (1 + DT / (tau_i * (z - 1))) * lead(z)
        assert abs(C(z) - expected) < 1e-12 * abs(expected)
    # On its plant with dead time, alone: stable, and a constant load leaves no offset.
    plant = linpred.DelaySystem([[-1 / tau1, 1 / tau1], [0.0, -1 / tau2]], [[0.0], [K / tau2]], [theta],
                                C=[[1.0, 0.0]])
    pid = linpred.from_control(C)
    assert linpred.loop_stability(plant, pid).stable
    run = linpred.simulate(plant, pid, [0.0, 0.0], T=40.0, disturbance=np.full((1, 401), 0.3))
    assert abs(run.y[0, -1]) < 1e-6
    with pytest.raises(ValueError, match="`tau1` must be"):
        linpred.simc_pid(K, -1.0, tau2, theta, DT)
    with pytest.raises(ValueError, match="`tau2` must be"):
        linpred.simc_pid(K, tau1, 0.0, theta, DT)


def test_export_writes_them_through_their_form(tmp_path):
    """The filtered predictor on the unstable plant exports, its loop stable (tests/test_export_forms.py runs it)."""
    fsp = linpred.FilteredSmithPredictor(UNSTABLE, [[1.5]], DT)
    out = linpred.export_c(fsp, tmp_path)
    assert (out.q, out.p_r, out.measures) == (fsp.linear_form().q, 1, "output")
    assert out.stability.stable and out.spectral_radius == linpred.loop_stability(UNSTABLE, fsp).spectral_radius
