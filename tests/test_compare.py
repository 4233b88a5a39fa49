"""compare: both loops, their spectra and the delay margin, the twin built from the controller, clear refusals."""

import numpy as np
import pytest
from scipy.special import lambertw

import linpred
import linpred.nonlinear as nl
from _reference import random_plant


def test_compare_against_closed_forms():
    """x' = u(t - 1), K = -2: eig(A + B K) = -2, roots W_k(-2), margin pi / 4; the (discrete) predictor run is
    x = 1 until t = 1 (zero history), then exactly x_{k+1} = (F + G K) x_k = (1 - 2 dt) x_k; the uncompensated run is
    x = 1 - 2 (t - 1) on [1, 2] (method of steps)."""
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    both = linpred.compare(plant, linpred.PredictorFeedback(plant, [[-2.0]], dt=0.01), [1.0], 4.0, count=5)
    np.testing.assert_allclose(both.closed_loop_eigenvalues, [-2.0], rtol=1e-15)
    expected = np.array([lambertw(-2.0, k) for k in range(-5, 6)])
    expected = expected[np.lexsort((-expected.imag, -expected.real))][:5]
    np.testing.assert_allclose(both.roots.roots, expected, rtol=1e-10)
    assert float(both.delay_margin) == pytest.approx(np.pi / 4, rel=1e-12) and both.delay_margin.complete
    t, x = both.predictor.t, both.predictor.x[0]
    np.testing.assert_allclose(x[t <= 1.0], 1.0, rtol=1e-14)
    np.testing.assert_allclose(x[t >= 1.0], 0.98 ** np.arange(np.sum(t >= 1.0)), rtol=1e-12)
    t, x = both.uncompensated.t, both.uncompensated.x[0]
    segment = (t >= 1.0) & (t <= 2.0)
    # Sampled nominal law: u_k = -2 x_k held, so on [1, 2] x grows by -2 dt x_{k-100} per step: the held
    # samples of x = 1 give exactly 1 - 2 (t - 1).
    np.testing.assert_allclose(x[segment], 1.0 - 2.0 * (t[segment] - 1.0), atol=1e-12)
    assert both.uncompensated.dt == 0.01 and both.same_gain
    assert "delay margin 0.7854 (critical delays 0.7854 s)" in both.summary and "unstable" in both.summary
    assert "uncompensated (the same K)" in both.summary


def test_the_twin_uses_the_controllers_gain_and_period(rng):
    plant, K = random_plant(rng, 3, [0.2, 0.5])
    controller = linpred.PredictorFeedback(plant, K, dt=0.05, method="continuous")
    both = linpred.compare(plant, controller, [1.0, 0.0, -1.0], 2.0, count=3)
    twin = both.uncompensated.controller
    assert isinstance(twin, linpred.NominalFeedback) and twin.dt == 0.05
    np.testing.assert_array_equal(twin.gain, K)
    assert both.predictor.controller is controller
    assert both.roots == linpred.uncompensated_roots(plant, K, count=3)


def test_a_separate_uncompensated_gain_is_used_and_said():
    """x' = u(t - 1): K = -2 is unstable without prediction (margin pi / 4 < 1); K_u = -0.5 is stable (margin pi)."""
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    both = linpred.compare(plant, linpred.PredictorFeedback(plant, [[-2.0]], dt=0.01), [1.0], 20.0, count=2,
                           uncompensated_gain=[[-0.5]])
    np.testing.assert_array_equal(both.uncompensated.controller.gain, [[-0.5]])
    np.testing.assert_array_equal(both.gain, [[-2.0]])
    np.testing.assert_array_equal(both.uncompensated_gain, [[-0.5]])
    assert float(both.delay_margin) == pytest.approx(np.pi, rel=1e-12)
    expected = lambertw(-0.5, 0)  # s = -0.5 e^{-s}: W_0(-0.5), a complex pair
    assert both.roots.abscissa == pytest.approx(expected.real, rel=1e-10)
    np.testing.assert_allclose(both.closed_loop_eigenvalues, [-2.0])  # the predictor keeps its own gain
    assert not both.same_gain
    assert "predictor (K = [[-2]])" in both.summary
    assert "uncompensated (its own gain K_u = [[-0.5]], max Re eig(A + B K_u) = -0.5)" in both.summary
    assert np.abs(both.uncompensated.x[:, -1]).max() < 1e-2


def test_a_controller_on_another_model_is_noted():
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    model = plant.with_delays([0.9])
    both = linpred.compare(plant, linpred.PredictorFeedback(model, [[-1.0]], dt=0.1), [1.0], 3.0, count=2)
    assert "built on another model than `plant`" in both.summary
    same = linpred.compare(plant, linpred.PredictorFeedback(plant, [[-1.0]], dt=0.1), [1.0], 3.0, count=2)
    assert same.note == ""


def test_an_output_feedback_controller_is_noted():
    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2], C=[[1.0, 0.0]], output_delays=[0.1])
    K = linpred.place_gain(plant, [-1.0, -2.0])
    both = linpred.compare(plant, linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=[-3.0, -4.0]),
                           [1.0, 0.0], 2.0, count=2)
    assert "estimates the state from delayed outputs" in both.note and "built on another model" not in both.note


class _NoGain:
    dt, m, history_length = 0.1, 1, 0

    def control(self, t, x, history):
        return -x


class _NoPeriod(_NoGain):
    dt, n, gain, kernel = None, 1, np.array([[-1.0]]), np.array([[-1.0]])
    predicts = True


def test_compare_checks_its_arguments(rng):
    plant, K = random_plant(rng, 2, [0.3])
    controller = linpred.PredictorFeedback(plant, K, dt=0.1)
    with pytest.raises(TypeError, match=r"compare: `controller` must be a controller .*found a ndarray"):
        linpred.compare(plant, K, [1.0, 0.0], 1.0)
    with pytest.raises(TypeError, match=r"compare: `plant` must be a linpred.DelaySystem; found tuple"):
        linpred.compare((plant.A, plant.B), controller, [1.0, 0.0], 1.0)
    with pytest.raises(ValueError, match=r"`uncompensated_gain` must have shape \(1, 2\); found \(2, 1\)"):
        linpred.compare(plant, controller, [1.0, 0.0], 1.0, uncompensated_gain=K.T)
    with pytest.raises(ValueError, match=r"`count` must be a positive integer; found 0"):
        linpred.compare(plant, controller, [1.0, 0.0], 1.0, count=0)
    with pytest.raises(ValueError, match=r"does not predict\. compare builds the uncompensated twin"):
        linpred.compare(plant, linpred.NominalFeedback(K, dt=0.1), [1.0, 0.0], 1.0)
    other = linpred.DelaySystem(np.eye(3), np.ones((3, 1)), [0.3])
    with pytest.raises(ValueError, match=r"compare: `controller` is a PredictorFeedback with a gain of shape "
                                         r"\(1, 2\) .*`plant` has m=1, n=3"):
        linpred.compare(other, controller, [1.0, 0.0, 0.0], 1.0)
    scalar = linpred.DelaySystem([[0.0]], [[1.0]], [0.3])
    with pytest.raises(TypeError, match=r"found a _NoGain without one"):
        linpred.compare(scalar, _NoGain(), [1.0], 1.0)
    with pytest.raises(ValueError, match=r"`controller` has no sample period \(dt=None\)"):
        linpred.compare(scalar, _NoPeriod(), [1.0], 1.0)


def test_a_nonlinear_controller_is_refused_with_the_reason():
    from linpred.examples import unicycle

    case = unicycle()
    plant = linpred.DelaySystem(np.zeros((3, 3)), np.ones((3, 2)), case.delays)
    controller = nl.PredictorFeedback(case.plant, case.kappas, dt=0.05)
    for call in (lambda: linpred.compare(plant, controller, np.ones(3), 1.0),
                 lambda: linpred.uncompensated_roots(plant, controller),
                 lambda: linpred.delay_margin(plant, controller)):
        with pytest.raises(TypeError, match=r"built on a NonlinearDelaySystem, whose nonlinear laws have no gain"):
            call()
