"""The exact loop of an observer-based controller: the lifted matrix is the simulation; separation; mismatch."""

import numpy as np
import pytest
from scipy.linalg import expm

import linpred
from linpred.exact import LiftedLoop

#: (input delays, sensor delays, dt) of the model; the plant differs from it in every part.
CASES = {
    "whole": ([0.2, 0.35], [0.1, 0.1], 0.05),
    "fractional": ([0.2, 0.35], [0.07, 0.13], 0.05),
    "feedthrough": ([0.0, 0.1], [0.0, 0.02], 0.05),
}


def model_and_gain(seed, delays, output_delays):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((3, 3)) * 0.5
    model = linpred.DelaySystem(A, rng.standard_normal((3, 2)), delays, C=rng.standard_normal((2, 3)),
                                output_delays=output_delays)
    return model, linpred.lqr_gain(model, np.eye(3), np.eye(2))


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_the_lifted_loop_is_the_simulation_under_any_mismatch(case):
    delays, output_delays, dt = CASES[case]
    model, K = model_and_gain(3, delays, output_delays)
    ctrl = linpred.ObserverPredictorFeedback(model, K, dt, observer_poles=[-3.0, -4.0, -5.0])
    plant = linpred.DelaySystem(model.A * 1.1, model.B * 0.95, model.delays * 1.13 + 0.01, C=model.C * 0.9,
                                output_delays=model.output_delays * 1.3 + 0.011)
    loop = LiftedLoop(plant, ctrl)
    x0, estimate = np.array([1.0, -0.5, 0.3]), np.array([0.2, 0.1, 0.0])
    rng = np.random.default_rng(4)
    past, load = rng.standard_normal((2, ctrl.history_length)), 0.1 * rng.standard_normal((2, 41))

    def before(theta):
        return expm(model.A * theta) @ x0

    run = linpred.simulate(plant, ctrl, x0, 40 * dt, x_history=before, initial_estimate=estimate, disturbance=load,
                           u_history=past)
    z = loop.state(x0, past, estimate, before)
    outputs = []
    for k in range(41):
        outputs.append(loop.C @ z)
        z = loop.M @ z + loop.E @ load[:, k]
    outputs = np.array(outputs).T
    np.testing.assert_allclose(outputs[:3], run.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outputs[3:], run.u, rtol=0, atol=1e-12)
    x_back, history = loop.split(loop.state(x0, past))
    np.testing.assert_array_equal(x_back, x0)
    for j in range(2):  # a channel keeps the lags its plant, sensor and controller read
        kept = loop.lags[j]
        np.testing.assert_array_equal(history[j, :kept], past[j, :kept])


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_the_characteristic_matrix_is_singular_exactly_at_the_loops_eigenvalues(case):
    delays, output_delays, dt = CASES[case]
    model, K = model_and_gain(5, delays, output_delays)
    ctrl = linpred.ObserverPredictorFeedback(model, K, dt, observer_poles=[-3.0, -4.0, -5.0])
    loop = LiftedLoop(model.with_output_delays(model.output_delays + 0.03), ctrl)
    T = loop.characteristic_coefficients()
    mask = np.zeros(T.shape[1])
    mask[:loop.dynamic] = 1.0

    def smallest(z):
        value = z * np.diag(mask) + sum(T[l] * z ** -l for l in range(T.shape[0]))
        return np.linalg.svd(value, compute_uv=False)[-1] / np.linalg.norm(value, 2)

    eigenvalues = np.linalg.eigvals(loop.M)
    dominant = eigenvalues[np.argsort(-np.abs(eigenvalues))][:6]
    assert max(smallest(z) for z in dominant) < 1e-12
    assert min(smallest(z) for z in (1.2, -1.1, 1.05j, 0.8 + 0.8j)) > 1e-6  # no eigenvalue near (all inside)
    # det(z I - M) = z^S det T(z): the degrees agree (S register entries besides the 2 n dynamic coordinates)
    assert loop.order == loop.dynamic + int(loop.lags.sum())


@pytest.mark.parametrize("design", ["poles", "kalman", "gain"])
def test_matched_separation_in_the_dense_spectrum_of_a_small_loop(design):
    model, K = model_and_gain(6, [0.1, 0.15], [0.05, 0.1])
    options = {"poles": {"observer_poles": [-3.0, -4.0, -6.0]},
               "kalman": {"noise": (np.eye(2), 0.01 * np.eye(2))},
               "gain": {"L": 0.9 * linpred.ObserverPredictorFeedback(model, K, 0.05, observer_poles=[-2.0, -2.5, -3.0])
                        .observer_gain}}[design]
    ctrl = linpred.ObserverPredictorFeedback(model, K, 0.05, **options)
    sampled = model.sampled(0.05)
    expected = np.concatenate([np.linalg.eigvals(sampled.F + sampled.G @ K), np.linalg.eigvals(ctrl.error_dynamics)])
    found = np.linalg.eigvals(LiftedLoop(model, ctrl).M)
    found = found[np.argsort(-np.abs(found))][:6]
    np.testing.assert_allclose(np.sort(np.abs(found)), np.sort(np.abs(expected)), rtol=0, atol=1e-9)
