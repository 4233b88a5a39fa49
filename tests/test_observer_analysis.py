"""The exact analyses take an observer-based controller: separation (certified), sensor-delay mismatch, the API."""

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import linpred
from linpred.exact import LiftedLoop
from linpred.exact._winding import Characteristic
from linpred.analysis.sampled.stability import refine_mode
from linpred.linear._modes import unreachable


@st.composite
def observed_designs(draw):
    """A random plant with integer input and sensor delays, and how its observer is designed.

    ``design``: observer poles slower than the state feedback (the observer's error dominates), faster
    (the state feedback dominates), or a Kalman gain.
    """
    n, m, p = draw(st.integers(1, 3)), draw(st.integers(1, 2)), draw(st.integers(1, 2))
    dt = draw(st.sampled_from([0.05, 0.1]))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    A, B, C = 0.7 * rng.standard_normal((n, n)), rng.standard_normal((n, m)), rng.standard_normal((p, n))
    delays = dt * np.array(draw(st.lists(st.integers(0, 6), min_size=m, max_size=m)), dtype=float)
    output_delays = dt * np.array(draw(st.lists(st.integers(0, 4), min_size=p, max_size=p)), dtype=float)
    plant = linpred.DelaySystem(A, B, delays, C=C, output_delays=output_delays)
    design = draw(st.sampled_from(["slower", "faster", "kalman"]))
    spread = np.cumsum(rng.uniform(0.3, 1.0, n))  # distinct multiples of the reference rate
    return plant, dt, design, spread


def _generic(plant, dt):
    """Controllable and observable sampled pair, with margins: no input or output nearly blind to a mode."""
    sampled = plant.sampled(dt)
    return (unreachable(sampled.F, sampled.G, 1e-2).size == 0 and unreachable(sampled.F.T, plant.C.T, 1e-2).size == 0
            and np.linalg.norm(plant.B, axis=0).min() > 0.3 and np.linalg.norm(plant.C, axis=1).min() > 0.3)


def _observer(plant, K, dt, design, spread):
    """The observer-based controller and its poles (None for Kalman): slower or faster than ``eig(F + G K)``."""
    sampled = plant.sampled(dt)
    slowest = np.log(np.abs(np.linalg.eigvals(sampled.F + sampled.G @ K)).max()) / dt  # < 0
    if design == "kalman":
        return linpred.ObserverPredictorFeedback(plant, K, dt, noise=(np.eye(plant.m), 0.1 * np.eye(plant.p))), None
    # "slower": the slowest observer pole at 0.6 of the state feedback's slowest rate, the others faster than it;
    # "faster": every observer pole faster than the state feedback's slowest (both leave a gap to count in)
    poles = slowest * np.append(0.6, 1.2 + spread[1:]) if design == "slower" else slowest * (1.6 + spread)
    return linpred.ObserverPredictorFeedback(plant, K, dt, observer_poles=poles), poles


@settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(observed_designs(), st.integers(0, 2 ** 32 - 1))
def test_separation_matched_spectral_radius_certified(case, seed):
    """rho(loop) = max(rho(F + G K), rho(F - L C_eff)) to 1e-9; with observer_poles the latter is max |e^{p dt}|.

    Checked on the characteristic matrix ``T(z)`` of the lifted loop, not on its dense eigenvalues (which
    smear the zeros of the delay lines into a ring): ``det(z I - M) = z^S det T(z)`` is monic of degree
    ``2 n + S``, so separation with every other eigenvalue zero is the identity ``det T(z) =
    prod_i (z - lambda_i)`` over the ``2 n`` predicted modes, checked at random points; Newton on
    ``det T`` from the predicted dominant mode stays there.
    """
    plant, dt, design, spread = case
    if not _generic(plant, dt):
        return
    K = linpred.lqr_gain(plant, np.eye(plant.n), np.eye(plant.m))
    ctrl, poles = _observer(plant, K, dt, design, spread)
    sampled = plant.sampled(dt)
    candidates = np.concatenate([np.linalg.eigvals(sampled.F + sampled.G @ K), np.linalg.eigvals(ctrl.error_dynamics)])
    expected = np.abs(candidates).max()
    if poles is not None:
        assert np.abs(np.linalg.eigvals(ctrl.error_dynamics)).max() == pytest.approx(np.exp(poles.max() * dt),
                                                                                     rel=1e-9)
        assert bool(np.isclose(expected, np.exp(poles.max() * dt), rtol=1e-12)) == (design == "slower")
    loop = linpred.lifted_loop(plant, ctrl)
    char = Characteristic(loop.characteristic_coefficients(), loop.dynamic)
    rng = np.random.default_rng(seed)
    points = rng.uniform(0.6, 1.4, 6) * np.exp(2j * np.pi * rng.uniform(size=6))
    values, _ = char.values(points)
    predicted = np.prod(points[:, None] - candidates[None, :], axis=1)
    np.testing.assert_allclose(np.linalg.det(values), predicted, rtol=1e-9)
    dominant = candidates[np.argmax(np.abs(candidates))]
    found = refine_mode(loop, dominant, rtol=1e-12)
    assert found is not None and abs(found - dominant) <= 1e-9 * abs(dominant)
    assert linpred.loop_stability(plant, ctrl).spectral_radius == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("error, growing", [(0.45, False), (0.7, True), (-0.45, False), (-0.6, True)])
def test_under_sensor_delay_mismatch_the_exact_rate_is_the_simulated_one(error, growing):
    """A plant whose sensor is 45 %, 70 % slower (or 45 %, 60 % faster) than the model: stable inside the margin,
    growing outside; the rate of loop_stability against the rms growth of a 60 s run."""
    model = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]], output_delays=[0.3])
    ctrl = linpred.ObserverPredictorFeedback(model, [[-4.0]], 0.05, observer_poles=[-8.0])
    plant = model.with_output_delays(model.output_delays * (1 + error))
    exact = linpred.loop_stability(plant, ctrl)
    assert exact.stable is not growing
    run = linpred.simulate(plant, ctrl, [1.0], 60.0)
    window, half, last = 100, 600, 1200  # 5 s windows at t = 25-30 s and 55-60 s
    rms = [np.sqrt(np.mean(run.x[0, end - window:end] ** 2)) for end in (half, last + 1)]
    fitted = np.log(rms[1] / rms[0]) / (run.t[last] - run.t[half - 1])
    assert fitted == pytest.approx(exact.rate, rel=0.03)


def test_the_margin_to_sensor_delay_error_has_critical_modes_and_edges_that_hold():
    model = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]], output_delays=[0.3])
    ctrl = linpred.ObserverPredictorFeedback(model, [[-4.0]], 0.05, observer_poles=[-8.0])
    margin = linpred.mismatch_margin(model, ctrl, delays="output", xtol=1e-9)
    assert margin.delays == "output" and -0.6 < margin.lower < -0.4 and 0.5 < margin.upper < 0.7
    for edge, mode in ((margin.lower, margin.lower_mode), (margin.upper, margin.upper_mode)):
        assert abs(abs(mode) - 1) < 1e-6
        for factor, stable in ((1 - 1e-6, True), (1 + 1e-6, False)):
            plant = model.with_output_delays(model.output_delays * (1 + factor * edge))
            assert linpred.loop_stability(plant, ctrl).stable is stable
    assert "every sensor delay" in margin.summary
    both = linpred.mismatch_margin(model, ctrl, delays="both")
    inputs = linpred.mismatch_margin(model, ctrl)
    assert both.delays == "both" and inputs.delays == "input" and "every input and sensor delay" in both.summary
    assert both.upper != inputs.upper


def test_a_stability_map_over_sensor_and_input_delays_agrees_with_loop_stability():
    rng = np.random.default_rng(3)
    model = linpred.DelaySystem(0.5 * rng.standard_normal((2, 2)), rng.standard_normal((2, 2)), [0.1, 0.2],
                                C=rng.standard_normal((2, 2)), output_delays=[0.05, 0.1], outputs=["a", "b"])
    K = linpred.lqr_gain(model, np.eye(2), np.eye(2))
    ctrl = linpred.ObserverPredictorFeedback(model, K, 0.05, observer_poles=[-5.0, -6.0])
    grid = linpred.stability_map(model, ctrl, ("output_delay[1]", [-0.5, 0.0, 1.0]), ("delay", [0.0, 0.5]))
    for row, delta in enumerate([0.0, 0.5]):
        for column, sensed in enumerate([-0.5, 0.0, 1.0]):
            plant = model.with_delays(model.delays * (1 + delta)).with_output_delays(
                model.output_delays * [1.0, 1 + sensed])
            assert grid.radius[row, column] == pytest.approx(linpred.loop_stability(plant, ctrl).spectral_radius,
                                                             rel=1e-10)
    both = linpred.stability_map(model, ctrl, ("output_delay", [0.5]), ("A", [0.1]))
    plant = linpred.DelaySystem(model.A * 1.1, model.B, model.delays, C=model.C,
                                output_delays=model.output_delays * 1.5)
    assert both.radius[0, 0] == pytest.approx(linpred.loop_stability(plant, ctrl).spectral_radius, rel=1e-10)


def test_sensor_delay_errors_need_an_output_feedback_controller_and_a_delayed_output():
    model = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]], output_delays=[0.3])
    state = linpred.PredictorFeedback(model, [[-2.0]], 0.05)
    with pytest.raises(ValueError, match=r"delays='output' makes the sensor delays wrong, which a state-feedback "
                                         r"controller \(PredictorFeedback\) does not see"):
        linpred.mismatch_margin(model, state, delays="output")
    with pytest.raises(ValueError, match=r"`first` parameter 'output_delay' is a sensor-delay error, which a "
                                         r"state-feedback controller \(PredictorFeedback\) does not see"):
        linpred.stability_map(model, state, ("output_delay", [0.0]), ("delay", [0.0]))
    ctrl = linpred.ObserverPredictorFeedback(model, [[-2.0]], 0.05, observer_poles=[-6.0])
    with pytest.raises(ValueError, match=r"`delays` must be one of \('input', 'output', 'both'\)"):
        linpred.mismatch_margin(model, ctrl, delays="sensor")
    with pytest.raises(ValueError, match=r"`channel` must be in \[0, 0\]; found 1"):
        linpred.mismatch_margin(model, ctrl, delays="output", channel=1)
    with pytest.raises(ValueError, match=r"with delays='both' every input and sensor delay is wrong"):
        linpred.mismatch_margin(model, ctrl, delays="both", channel=0)
    instant = model.with_output_delays([0.0])
    with pytest.raises(ValueError, match=r"Every sensor delay of `plant` is zero"):
        linpred.mismatch_margin(instant, ctrl, delays="output")
    with pytest.raises(ValueError, match=r"`second` parameter must be one of \['delay', 'A', 'delay\[0\]', "
                                         r"'output_delay', 'output_delay\[0\]'\]; found 'output_delay\[1\]'"):
        linpred.stability_map(model, ctrl, ("delay", [0.0]), ("output_delay[1]", [0.0]))
    two = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0], [2.0]], output_delays=[0.3, 0.1])
    with pytest.raises(ValueError, match=r"`controller` reads p=1 measured outputs; `plant` has p=2"):
        linpred.loop_stability(two, ctrl)


def test_closed_loop_and_the_controller_alone_as_statespaces():
    import control

    model = linpred.DelaySystem([[1.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1], states=["x"],
                                inputs=["u"], outputs=["y"])
    ctrl = linpred.ObserverPredictorFeedback(model, [[-2.0]], 0.1, observer_poles=[-5.0])
    loop = linpred.closed_loop(model, ctrl)
    assert loop.state_labels == ["x", "x_hat", "u(k-1)", "u(k-2)", "u(k-3)", "y(k-1)", "y(k-2)"]
    assert loop.output_labels == ["x", "u"] and loop.input_labels == ["d[0]"]
    F, G = np.exp(0.1), np.expm1(0.1)
    poles = np.sort(np.abs(control.poles(loop)))[-2:]
    np.testing.assert_allclose(poles, np.sort([F - 2 * G, np.exp(-0.5)]), atol=1e-9)
    inner = linpred.exact.controller_statespace(ctrl)
    assert (inner.ninputs, inner.noutputs, inner.nstates) == (1, 1, 1 + ctrl.history_length)
    assert inner.input_labels == ["y"] and inner.output_labels == ["u"]


def test_worst_case_decay_of_an_output_feedback_loop_is_the_norm_of_the_matrix_powers():
    model = linpred.DelaySystem([[1.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
    ctrl = linpred.ObserverPredictorFeedback(model, [[-2.0]], 0.1, observer_poles=[-5.0])
    worst = linpred.worst_case_decay(model, ctrl, 2.0)
    loop = linpred.lifted_loop(model, ctrl)
    scale = np.sqrt(loop.window)
    for k in (1, 5, 20):
        power = np.linalg.matrix_power(loop.M, k)
        dense = np.linalg.norm(scale[:, None] * power / scale[None, :], 2) ** 2
        assert worst.ratio[k] == pytest.approx(dense, rel=1e-9)
    assert worst.ratio[0] == 1.0 and worst.x0.shape == (21, 1)


def test_condition_numbers_of_an_observer_loop_match_the_dense_eigenvectors():
    rng = np.random.default_rng(11)
    model = linpred.DelaySystem(0.5 * rng.standard_normal((2, 2)), rng.standard_normal((2, 2)), [0.1, 0.25],
                                C=rng.standard_normal((2, 2)), output_delays=[0.05, 0.1])
    K = linpred.lqr_gain(model, np.eye(2), np.eye(2))
    ctrl = linpred.ObserverPredictorFeedback(model, K, 0.05, observer_poles=[-5.0, -6.0])
    plant = model.with_delays([0.12, 0.3]).with_output_delays([0.07, 0.1])  # mismatched: simple modes
    result = linpred.loop_stability(plant, ctrl, count=4)
    assert isinstance(linpred.lifted_loop(plant, ctrl), LiftedLoop)
    w, left, right = scipy.linalg.eig(linpred.lifted_loop(plant, ctrl).M, left=True)
    dense = np.linalg.norm(left, axis=0) * np.linalg.norm(right, axis=0) / np.abs(np.sum(left.conj() * right, axis=0))
    for mode, condition in zip(result.modes, result.condition):
        assert condition == pytest.approx(dense[np.argmin(np.abs(w - mode))], rel=1e-6)
