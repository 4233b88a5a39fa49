"""Batches of nonlinear runs (x0 of shape (n, B)) against single runs, and the integration error estimate."""

import math
import warnings

import numpy as np
import pytest

import linpred
import linpred.nonlinear as nl
from linpred.errors import IntegrationAccuracyWarning, VectorizationWarning
from linpred.examples import unicycle
from linpred.nonlinear import _batch, _rk4

CASE = unicycle(delays=(0.3, 0.737))  # 0.737 / 0.01 splits every plant step and the horizon
DT, T = 0.01, 1.5


@pytest.fixture(autouse=True)
def vectorize_small_batches(monkeypatch):
    """Batches below _batch.SMALL run one by one (faster); the tests use small batches on the array path."""
    monkeypatch.setattr(_batch, "SMALL", 1)


def test_small_batches_run_one_by_one_silently(monkeypatch):
    monkeypatch.setattr(_batch, "SMALL", 8)
    calls = []
    plant = nl.NonlinearDelaySystem(lambda t, x, u: calls.append(type(x)) or [u[0] - x[0]], 1, [0.05])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = linpred.simulate(plant, nl.NominalFeedback([lambda t, x: -x[0]]), [[1.0, 2.0]], 0.2, DT)
    assert set(calls) == {list} and run.x.shape == (1, 2, 21)


def controllers():
    return {"predictor": nl.PredictorFeedback(CASE.plant, CASE.kappas, DT), "nominal": nl.NominalFeedback(CASE.kappas)}


def assert_traces_are_single_runs(run, ctrl, x0, histories, **kwargs):
    """Trace b of `run` equals simulate from x0[:, b] with histories[b], to 1e-12; NaN after a single run ends."""
    for b in range(x0.shape[1]):
        one = linpred.simulate(run.system, ctrl, x0[:, b], T, DT, u_history=histories[b], **kwargs)
        k = one.t.size
        np.testing.assert_allclose(run.x[:, b, :k], one.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.u[:, b, :k], one.u, rtol=0, atol=1e-12)
        if ctrl.predicts:
            np.testing.assert_allclose(run.predictions[:, :, b, :k], one.predictions, rtol=0, atol=1e-12)
        assert np.isnan(run.x[:, b, k:]).all() and np.isnan(run.u[:, b, k:]).all()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["predictor", "nominal"])
def test_batch_traces_equal_single_runs_with_a_shared_history(kind, rng):
    ctrl = controllers()[kind]
    x0 = rng.uniform(-0.6, 0.6, (3, 5))
    history = [lambda theta: 0.3 * math.sin(4 * theta), 0.2]
    with warnings.catch_warnings():
        warnings.simplefilter("error", VectorizationWarning)  # the unicycle vectorizes
        run = linpred.simulate(CASE.plant, ctrl, x0, T, DT, u_history=history)
    L = run.u_past.shape[1]
    assert run.status == "success"
    assert run.x.shape == (3, 5, run.t.size) and run.u.shape == (2, 5, run.t.size) and run.u_past.shape == (2, L)
    if ctrl.predicts:
        assert run.predictions.shape == (2, 3, 5, run.t.size)
    else:
        assert run.predictions is None
    assert_traces_are_single_runs(run, ctrl, x0, [history] * 5)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["predictor", "nominal"])
def test_batch_traces_equal_single_runs_with_a_history_per_trace(kind, rng):
    ctrl = controllers()[kind]
    L = max(ctrl.history_length, 74)  # the plant reads ceil(0.737 / 0.01) = 74 lags
    x0 = rng.uniform(-0.6, 0.6, (3, 4))
    past = rng.uniform(-0.5, 0.5, (2, 4, L))
    run = linpred.simulate(CASE.plant, ctrl, x0, T, DT, u_history=past)
    np.testing.assert_array_equal(run.u_past, past)
    assert_traces_are_single_runs(run, ctrl, x0, [past[:, b] for b in range(4)])


def test_batch_with_a_disturbance():
    ctrl = controllers()["predictor"]
    x0 = np.array([[0.5, -0.2], [0.5, 0.1], [0.5, 0.4]])
    steps = int(round(T / DT))
    d = 0.1 * np.sin(np.arange(steps + 1) * DT)[None, :] * np.array([[1.0], [-2.0]])
    run = linpred.simulate(CASE.plant, ctrl, x0, T, DT, disturbance=d)
    assert_traces_are_single_runs(run, ctrl, x0, [None, None], disturbance=d)


def blow_up_plant():
    """x' = x^2 + u: from x0 > 1 with u = -x it escapes in finite time, from x0 < 1 it decays."""
    return nl.NonlinearDelaySystem(lambda t, x, u: [x[0] * x[0] + u[0]], 1, [0.1])


@pytest.mark.filterwarnings("ignore::linpred.errors.IntegrationAccuracyWarning")  # a blow-up is inaccurate near its end
@pytest.mark.parametrize("kind", ["predictor", "nominal"])
def test_a_diverged_trace_is_nan_from_its_first_non_finite_sample(kind):
    plant, laws = blow_up_plant(), [lambda t, x: -x[0]]
    ctrl = nl.PredictorFeedback(plant, laws, DT) if kind == "predictor" else nl.NominalFeedback(laws)
    x0 = np.array([[0.5, 3.0, 0.2, 4.0]])
    with pytest.warns(linpred.errors.DivergenceWarning, match=r"2 of 4 traces diverged .*Diverged traces: \[1, 3\]"):
        run = linpred.simulate(plant, ctrl, x0, T, DT)
    assert run.status == "diverged" and run.t.size == int(round(T / DT)) + 1
    assert "trace 1: " in run.message and "trace 3: " in run.message
    np.testing.assert_array_equal(np.isfinite(run.x[0, :, -1]), [True, False, True, False])
    with pytest.warns(linpred.errors.DivergenceWarning):
        assert_traces_are_single_runs(run, ctrl, x0, [None] * 4)
    with pytest.raises(linpred.errors.SimulationDivergedError) as info:
        linpred.simulate(plant, ctrl, x0, T, DT, on_divergence="raise")
    assert info.value.result.x.shape == run.x.shape


@pytest.mark.slow
def test_functions_that_do_not_vectorize_run_one_by_one_with_a_warning(rng):
    """math.cos refuses arrays; float(k @ x) returns one number: both fall back, with the same traces."""
    scalar = nl.NonlinearDelaySystem(lambda t, x, u: [u[1] * math.cos(x[2]), u[1] * math.sin(x[2]), u[0]], 3,
                                     CASE.delays)
    laws = [CASE.kappas[0], lambda t, x: float(CASE.kappas[1](t, x))]
    x0 = rng.uniform(-0.6, 0.6, (3, 3))
    for plant, kappas, culprit in ((scalar, CASE.kappas, r"`f` raised TypeError"),
                                   (CASE.plant, laws, r"`kappas\[1\]` (raised|returned shape)")):
        ctrl = nl.PredictorFeedback(plant, kappas, DT)
        with pytest.warns(VectorizationWarning, match=f"Running the 3 traces one by one: {culprit}"):
            run = linpred.simulate(plant, ctrl, x0, T, DT)
        assert_traces_are_single_runs(run, ctrl, x0, [None] * 3)


def test_a_function_with_other_values_on_a_batch_falls_back():
    """sum(x) on a (n, B) array sums the rows: right shape, wrong values; the probe compares with single calls."""
    plant = nl.NonlinearDelaySystem(lambda t, x, u: [u[0] - 0.1 * sum(x)] * 2 if isinstance(x, list)
                                    else np.stack([u[0] - 0.1 * x.sum()] * 2), 2, [0.05])
    ctrl = nl.NominalFeedback([lambda t, x: -x[0]])
    x0 = np.array([[1.0, 2.0], [0.5, -1.0]])
    with pytest.warns(VectorizationWarning, match="other values for trace"):
        run = linpred.simulate(plant, ctrl, x0, 0.3, DT)
    one = linpred.simulate(plant, ctrl, x0[:, 1], 0.3, DT)
    np.testing.assert_array_equal(run.x[:, 1], one.x)


def test_bad_batch_input_is_refused():
    ctrl = controllers()["nominal"]
    with pytest.raises(ValueError,
                       match=r"`x0` must have shape \(3, any\); found \(2, 4\).*x0 of shape \(3, B\) for B runs"):
        linpred.simulate(CASE.plant, ctrl, np.zeros((2, 4)), T, DT)
    with pytest.raises(ValueError, match=r"`x0` must have shape \(3,\); found \(2,\)"):
        linpred.simulate(CASE.plant, ctrl, np.zeros(2), T, DT)
    with pytest.raises(ValueError, match=r"`u_history` must have shape \(2, 4, any\); found \(2, 3, 5\)"
                                         r".*B = 4 traces as in x0"):
        linpred.simulate(CASE.plant, ctrl, np.zeros((3, 4)), T, DT, u_history=np.zeros((2, 3, 5)))


# The integration error estimate.

def stiff_plant():
    """x' = -2000 x + u: at dt = 0.01, h lambda = -20 is far outside RK4's stability interval (-2.79, 0)."""
    return nl.NonlinearDelaySystem(lambda t, x, u: [-2000.0 * x[0] + u[0]], 1, [0.02])


def recommended(record):
    messages = [str(w.message) for w in record if issubclass(w.category, IntegrationAccuracyWarning)]
    assert len(messages) == 1, messages
    return int(messages[0].split("Pass substeps=")[1].split(" ")[0])


def test_a_stiff_plant_warns_with_the_substeps_that_fix_it():
    plant, ctrl = stiff_plant(), nl.NominalFeedback([lambda t, x: math.cos(3 * t)])
    with pytest.warns(IntegrationAccuracyWarning, match=r"estimated to be off by .* relative to the state "
                                                         r"\(tolerance 1e-06.*Pass substeps=\d+ to simulate") as record:
        run = linpred.simulate(plant, ctrl, [1.0], 0.05, DT)
    assert run.status == "success"  # five steps: a wrong answer that is still finite
    better = recommended(record)
    exact = linpred.simulate(plant, ctrl, [1.0], 0.05, DT, substeps=4 * better)
    assert np.abs(run.x - exact.x).max() > 1.0  # the run was indeed wrong
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntegrationAccuracyWarning)
        fixed = linpred.simulate(plant, ctrl, [1.0], 1.0, DT, substeps=better)
    reference = linpred.simulate(plant, ctrl, [1.0], 1.0, DT, substeps=4 * better)
    assert np.abs(fixed.x - reference.x).max() < 1e-6


def test_a_stiff_predictor_is_named_in_the_fix():
    plant = stiff_plant()
    with pytest.warns(IntegrationAccuracyWarning, match="build the PredictorFeedback with substeps="):
        linpred.simulate(plant, nl.PredictorFeedback(plant, [lambda t, x: 0.0], DT), [1.0], 0.05, DT,
                         on_divergence="ignore")


def test_the_unicycle_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntegrationAccuracyWarning)
        linpred.simulate(CASE.plant, nl.PredictorFeedback(CASE.plant, CASE.kappas, DT), CASE.x0, 6.0, DT)


def oscillator(omega):
    """x1' = -omega x2 + u, x2' = omega x1: RK4's error neither decays nor grows, it adds up step after step."""
    return nl.NonlinearDelaySystem(lambda t, x, u: [-omega * x[1] + u[0], omega * x[0]], 2, [0.05])


@pytest.mark.parametrize("omega", [20.0, 40.0])
def test_the_estimate_tracks_the_true_error(omega):
    """Neutral propagation: the accumulated relative error is the sum of local errors, which the figure estimates.

    With a constant |x| (a rotation) every step has about the same local error, so the sampled mean is the
    mean and the figure is the error at the end; the true error, against 64 substeps, is measured at the end
    and relative to |x|. Factor 2 covers the O(h) correction of Richardson's formula and the cos/sin shape
    of the error along the orbit.
    """
    plant, ctrl, T = oscillator(omega), nl.NominalFeedback([lambda t, x: 0.0]), 2.0
    with pytest.warns(IntegrationAccuracyWarning) as record:
        run = linpred.simulate(plant, ctrl, [1.0, 0.0], T, DT)
    message = str(record[0].message)
    figure = float(message.split("off by ")[1].split(" ")[0])
    reference = linpred.simulate(plant, ctrl, [1.0, 0.0], T, DT, substeps=64)
    true = np.abs(run.x[:, -1] - reference.x[:, -1]).max() / np.abs(reference.x).max()
    assert 0.5 < figure / true < 2.0, (figure, true)


def test_local_error_is_richardsons_on_a_closed_form():
    """x' = lambda x: RK4 multiplies by R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24; 16/15 (R(z) - R(z/2)^2) ~ R(z) - e^z."""
    z = -0.3
    R = np.polynomial.Polynomial([1, 1, 1 / 2, 1 / 6, 1 / 24])
    f = lambda t, x, u: [z * x[0]]  # noqa: E731
    coarse, fine = _rk4.held(f, 0.0, [1.0], [], 1.0, 1), _rk4.held(f, 0.0, [1.0], [], 1.0, 2)
    assert coarse[0] == pytest.approx(R(z), rel=1e-15) and fine[0] == pytest.approx(R(z / 2) ** 2, rel=1e-15)
    estimate = float(_rk4.local_error([1.0], coarse, fine, 0.0))  # relative to max(|x_k|, |x_{k+1}|) = 1
    assert estimate == pytest.approx(abs(R(z) - math.exp(z)), rel=0.1)
