"""The nonlinear predictor and simulator against the linear module, closed forms and convergence orders."""

import math

import numpy as np
import pytest

import linpred
import linpred.nonlinear as nl
from _reference import DELAY_CASES, linear_as_nonlinear, random_plant


@pytest.mark.parametrize("delays", list(DELAY_CASES.values()) + [[0.237, 0.0415, 0.1]],
                         ids=list(DELAY_CASES) + ["m3-fractional"])
def test_linear_f_agrees_with_linear_continuous_predictor(delays, rng):
    """Same law as linpred.PredictorFeedback(method="continuous"): the loops differ by the RK4 error only."""
    dt, T = 0.01, 1.5
    sys, K = random_plant(rng, 3, delays)
    x0 = rng.standard_normal(3)
    history = [lambda theta, c=c: math.sin(5 * theta + c) for c in range(sys.m)]
    exact = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt, method="continuous"), x0, T, dt,
                             u_history=history)
    plant, kappas = linear_as_nonlinear(sys, K)
    errors = []
    for substeps in (1, 2):
        run = linpred.simulate(plant, nl.PredictorFeedback(plant, kappas, dt, substeps=substeps), x0, T, dt,
                          u_history=history, substeps=substeps)
        assert run.status == "success"
        scale = np.abs(exact.x).max()
        errors.append(max(np.abs(run.x - exact.x).max(), np.abs(run.predictions - exact.predictions).max(),
                          np.abs(run.u - exact.u).max() / np.abs(exact.u).max() * scale) / scale)
    assert errors[0] < 1e-7, errors
    assert errors[0] / errors[1] > 10, errors  # RK4: halving the step divides the error by about 16


def escape_plant(delays=(0.4, 0.9025)):
    """x1' = x1^2 + U1(t - D1), x2' = x2 (x1^2 + U1(t - D1)) + U2(t - D2).

    With z = (x1, x2 e^{-x1}): z2' = e^{-x1} U2.
    """
    def f(t, x, u):
        drift = x[0] * x[0] + u[0]
        return [drift, x[1] * drift + u[1]]

    def a(t):
        return 1.0 + 0.5 * math.cos(t)

    def kappa1(t, x):  # x1' = -a(t) x1
        return -x[0] * x[0] - a(t) * x[0]

    def kappa2(t, x):  # with kappa1 acting: x2' = -x2 a(t) x1 + kappa2 = -b x2
        return a(t) * x[0] * x[1] - 2.0 * x[1]

    return nl.NonlinearDelaySystem(f, 2, delays), [kappa1, kappa2]


def escape_closed_form(x0, delays, t):
    """X(t) of the ideal loop with zero input histories, phase by phase (derivation in escape_plant)."""
    (D1, D2), (x10, x20) = delays, x0
    t = np.asarray(t, dtype=float)

    def coast(s):  # U = 0: x1' = x1^2, x2' = x2 x1'
        x1 = x10 / (1 - x10 * s)
        return x1, x20 * np.exp(x1 - x10)

    def turning(s):  # x1' = -a(s) x1 after D1, a = 1 + cos(s) / 2
        return x1D1 * np.exp(-(s - D1 + 0.5 * (np.sin(s) - np.sin(D1))))

    x1D1, x2D1 = coast(D1)
    x1 = np.where(t < D1, coast(np.minimum(t, D1))[0], turning(t))
    x2 = np.where(t < D1, coast(np.minimum(t, D1))[1], x2D1 * np.exp(turning(t) - x1D1))
    x2 = np.where(t < D2, x2, x2D1 * np.exp(turning(D2) - x1D1) * np.exp(-2.0 * (t - D2)))
    return np.array([x1, x2])


@pytest.mark.slow
def test_nonlinear_loop_converges_to_closed_form_at_order_one():
    """Coasting phase exact (RK4), then the sampled predictor loop tends to the ideal loop as O(dt).

    D2 = 0.9025 is not a multiple of any dt used, so the plant steps are split at the switch instants.
    """
    plant, kappas = escape_plant()
    x0 = [0.5, 0.3]
    steps = np.array([0.02, 0.01, 0.005])
    errors, prediction_errors, coast_errors = [], [], []
    for dt in steps:
        run = linpred.simulate(plant, nl.PredictorFeedback(plant, kappas, dt), x0, 4.0, dt)
        exact = escape_closed_form(x0, plant.delays, run.t)
        coast = run.t <= plant.delays[0]
        coast_errors.append(np.abs(run.x[:, coast] - exact[:, coast]).max())
        errors.append(np.abs(run.x - exact).max() / np.abs(exact).max())
        # The predictions are the future states of the ideal loop, to the same order.
        prediction_errors.append(max(np.abs(run.predictions[i] - escape_closed_form(x0, plant.delays, run.t + D)).max()
                                     for i, D in enumerate(plant.delays)) / np.abs(exact).max())
    for e in (errors, prediction_errors):
        order = np.polyfit(np.log(steps), np.log(e), 1)[0]
        assert 0.85 < order < 1.15, (order, e)
    assert errors[-1] < 5e-3
    assert max(coast_errors) < 1e-8, coast_errors


def test_prediction_is_fourth_order_in_the_step(rng):
    """Prediction error against a much finer integration of the same predictor ODE, same held inputs."""
    from linpred.examples import unicycle

    case = unicycle(delays=(0.5, 0.98))  # 0.98 / 0.05 = 19.6: pieces of 0.6 dt and 0.4 dt
    dt = 0.05
    x = rng.uniform(-0.6, 0.6, 3).tolist()
    reference = nl.PredictorFeedback(case.plant, case.kappas, dt, substeps=256)
    history = reference.new_history()
    history.fill(rng.uniform(-0.5, 0.5, (2, reference.history_length)))
    exact = reference.predict(1.7, x, history)
    substeps = np.array([1, 2, 4, 8])
    errors = [np.abs(nl.PredictorFeedback(case.plant, case.kappas, dt, substeps=int(s)).predict(1.7, x, history)
                     - exact).max() for s in substeps]
    order = -np.polyfit(np.log(substeps), np.log(errors), 1)[0]
    assert 3.6 < order < 4.4, (order, errors)


def test_plant_integration_is_fourth_order(rng):
    """The plant between samples: RK4 on the switch pieces, against a much finer integration."""
    plant, kappas = escape_plant()
    ctrl = nl.NominalFeedback(kappas)
    x0 = rng.uniform(0.1, 0.4, 2)
    exact = linpred.simulate(plant, ctrl, x0, 2.0, 0.05, substeps=256, u_history=[0.3, -0.2]).x
    substeps = np.array([1, 2, 4])
    errors = [np.abs(linpred.simulate(plant, ctrl, x0, 2.0, 0.05, substeps=int(s), u_history=[0.3, -0.2]).x
                     - exact).max() for s in substeps]
    order = -np.polyfit(np.log(substeps), np.log(errors), 1)[0]
    assert 3.6 < order < 4.4, (order, errors)


def test_held_inputs_switch_at_the_exact_delayed_instants():
    """x' = u integrates the held inputs exactly; delays off the grid switch inside a step."""
    dt, T, delays = 0.01, 0.5, np.array([0.0, 0.013, 0.0371])
    plant = nl.NonlinearDelaySystem(lambda t, x, u: u, 3, delays)
    laws = [lambda t, x, c=c: math.cos(3 * t + c) for c in range(3)]
    before = [0.7, -0.4, 0.25]
    run = linpred.simulate(plant, nl.NominalFeedback(laws), np.zeros(3), T, dt, u_history=before)
    for j in range(3):
        # u[j, k] acts on [t_k + D_j, t_{k+1} + D_j); the constant history on [0, D_j).
        for k in (10, 33, 50):
            t = run.t[k]
            overlap = np.clip(np.minimum(run.t + dt + delays[j], t) - (run.t + delays[j]), 0, None)
            expected = before[j] * min(delays[j], t) + run.u[j] @ overlap
            assert abs(run.x[j, k] - expected) < 1e-13, (j, k, run.x[j, k] - expected)


def test_real_time_calls_reproduce_simulate():
    """control/step on an InputHistory give the inputs and predictions of simulate."""
    plant, kappas = escape_plant(delays=(0.05, 0.12))
    ctrl = nl.PredictorFeedback(plant, kappas, 0.01)
    run = linpred.simulate(plant, ctrl, [0.4, 0.2], 0.5, 0.01, u_history=[0.1, 0.2])
    history = ctrl.new_history(u_history=[0.1, 0.2])
    assert isinstance(history, linpred.loop.InputHistory)
    for k, t in enumerate(run.t):
        np.testing.assert_allclose(ctrl.predict(t, run.x[:, k], history), run.predictions[:, :, k], rtol=1e-13)
        np.testing.assert_allclose(ctrl.step(t, run.x[:, k], history), run.u[:, k], rtol=1e-13)


def escape_f(kind):
    """x' = x^2 + u written three ways; each leaves the float range differently."""
    return {
        "math-overflow": lambda t, x, u: [math.exp(x[0]) + u[0]],                # OverflowError
        "numpy-inf": lambda t, x, u: np.array([np.exp(x[0]) + u[0]]),            # inf, RuntimeWarning silenced
        "math-domain": lambda t, x, u: [x[0] * x[0] + math.cos(x[0]) + u[0]],  # cos(inf): ValueError
    }[kind]


@pytest.mark.filterwarnings("ignore::linpred.errors.IntegrationAccuracyWarning")  # a blow-up is inaccurate near its end
@pytest.mark.parametrize("kind", ["math-overflow", "numpy-inf", "math-domain"])
@pytest.mark.parametrize("predict", [False, True], ids=["nominal", "predictor"])
def test_blow_up_stops_with_status_diverged(kind, predict):
    plant = nl.NonlinearDelaySystem(escape_f(kind), 1, [0.2])
    laws = [lambda t, x: 0.0]
    ctrl = nl.PredictorFeedback(plant, laws, 0.01) if predict else nl.NominalFeedback(laws)
    run = linpred.simulate(plant, ctrl, [1.0], 5.0, 0.01, on_divergence="ignore")
    assert run.status == "diverged" and not run.success
    assert run.message.startswith("The loop diverged after t = ")
    assert run.t[-1] < 5.0 and run.x.shape == (1, run.t.size) and run.u.shape == (1, run.t.size)
    assert np.all(np.isfinite(run.x)) and np.all(np.isfinite(run.u))
    if predict:
        assert run.predictions.shape == (1, 1, run.t.size) and np.all(np.isfinite(run.predictions))


def test_an_error_of_f_at_finite_arguments_is_not_divergence():
    def f(t, x, u):
        if t > 0.3:
            raise ValueError("model undefined here")
        return [u[0]]

    plant = nl.NonlinearDelaySystem(f, 1, [0.1])
    with pytest.raises(ValueError, match="model undefined here"):
        linpred.simulate(plant, nl.NominalFeedback([lambda t, x: -x[0]]), [1.0], 1.0, 0.01)


def test_zero_delays_reduce_to_the_nominal_loop():
    """With no delay the predictions are the measured state and the predictor is the nominal law."""
    plant, kappas = escape_plant(delays=(0.0, 0.0))
    predictor = linpred.simulate(plant, nl.PredictorFeedback(plant, kappas, 0.01), [0.5, 0.3], 2.0, 0.01)
    nominal = linpred.simulate(plant, nl.NominalFeedback(kappas), [0.5, 0.3], 2.0, 0.01)
    np.testing.assert_array_equal(predictor.x, nominal.x)
    np.testing.assert_array_equal(predictor.predictions, np.stack([predictor.x, predictor.x]))


def test_equal_delays_give_equal_predictions():
    plant, kappas = escape_plant(delays=(0.3, 0.3))
    run = linpred.simulate(plant, nl.PredictorFeedback(plant, kappas, 0.01), [0.5, 0.3], 1.0, 0.01,
                      u_history=[lambda theta: math.sin(9 * theta), 0.2])
    np.testing.assert_array_equal(run.predictions[0], run.predictions[1])
    np.testing.assert_allclose(run.predictions[0][:, :-30], run.x[:, 30:], rtol=0, atol=1e-12)
