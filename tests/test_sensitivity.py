"""The gradients the designs follow, against finite differences of the quantities they differentiate."""

import warnings

import numpy as np
import pytest

import linpred
from linpred.analysis.sampled.stability import spectrum
from linpred.exact._sensitivity import (GainFamily, closed_loop_eigenvalues, mode_gradient, refine_roots,
                                            root_gradient)


def _plant(seed=3, n=3, delays=(0.2, 0.5)):
    rng = np.random.default_rng(seed)
    sys = linpred.DelaySystem(rng.standard_normal((n, n)) * 0.6, rng.standard_normal((n, len(delays))), delays)
    return sys, linpred.lqr_gain(sys, np.eye(n), np.eye(len(delays)))


@pytest.mark.parametrize("method", ["discrete", "continuous"])
def test_a_complex_gain_keeps_the_real_kernel_and_its_derivative_is_the_complex_step(method):
    sys, K = _plant(delays=(0.2, 0.5) if method == "discrete" else (0.23, 0.5))
    family = GainFamily(sys, 0.1, method)
    assert np.array_equal(family.kernel(K), linpred.PredictorFeedback(sys, K, 0.1, method=method).kernel)
    jacobian = family.jacobian(K)
    h = 1e-6
    for a, b in [(0, 0), (1, 2), (0, 1)]:
        E = np.zeros_like(K)
        E[a, b] = h
        central = (family.kernel(K + E) - family.kernel(K - E)) / (2 * h)
        assert np.abs(jacobian[:, :, a, b] - central).max() <= 1e-7 * np.abs(central).max()


def _radius(sys, plant, K, dt):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = linpred.PredictorFeedback(sys, K, dt)
    return spectrum(linpred.lifted_loop(plant, ctrl), 3)


@pytest.mark.parametrize("scale", [1.0, 1.3, 0.8])
def test_spectral_radius_gradient_matches_central_differences(scale):
    """d rho / dK from eigenvectors and the complex-step kernel, on mismatched plants (fractional delays too)."""
    sys, K = _plant()
    dt = 0.05
    plant = sys.with_delays(sys.delays * scale)
    family = GainFamily(sys, dt, "discrete")
    stability = _radius(sys, plant, K, dt)
    z = stability.modes[0]
    assert abs(abs(stability.modes[1]) - abs(z)) > 1e-6 or abs(stability.modes[1] - np.conj(z)) < 1e-12  # simple
    loop = linpred.lifted_loop(plant, family.controller(K))
    gradient = mode_gradient(loop, plant, family.jacobian(K), z)
    h = 1e-6
    central = np.zeros_like(K)
    for a in range(K.shape[0]):
        for b in range(K.shape[1]):
            E = np.zeros_like(K)
            E[a, b] = h
            central[a, b] = (_radius(sys, plant, K + E, dt).spectral_radius
                             - _radius(sys, plant, K - E, dt).spectral_radius) / (2 * h)
    assert np.abs(gradient - central).max() <= 1e-6 * np.abs(central).max()


def test_closed_loop_eigenvalue_gradient_matches_central_differences():
    sys, K = _plant(seed=5, n=4, delays=(0.1, 0.3))
    real, gradient = closed_loop_eigenvalues(sys.A, sys.B, K)
    h = 1e-7
    for a, b in [(0, 0), (1, 3)]:
        E = np.zeros_like(K)
        E[a, b] = h
        up, _ = closed_loop_eigenvalues(sys.A, sys.B, K + E)
        down, _ = closed_loop_eigenvalues(sys.A, sys.B, K - E)
        central = (np.sort(up) - np.sort(down)) / (2 * h)
        assert np.allclose(np.sort(gradient[:, a, b]), np.sort(central), rtol=1e-6, atol=1e-8)


def test_rightmost_root_gradient_matches_central_differences():
    """ds/dK = -(w^H dDelta v) / (w^H Delta'(s) v), against roots recomputed by uncompensated_roots."""
    sys, K = _plant(seed=11, delays=(0.3, 0.7))
    K = 0.4 * K

    def rightmost(K):
        return linpred.uncompensated_roots(sys, K, count=2)[0]

    s = rightmost(K)
    gradient = root_gradient(sys.A, sys.B, sys.delays, K, s)
    h = 1e-6
    for a in range(K.shape[0]):
        for b in range(K.shape[1]):
            E = np.zeros_like(K)
            E[a, b] = h
            central = (rightmost(K + E) - rightmost(K - E)) / (2 * h)
            assert abs(gradient[a, b] - central) <= 1e-6 * np.abs(gradient).max()


def test_newton_on_the_characteristic_matrix_returns_the_roots():
    """x' = -x(t - 1): the rightmost roots are Lambert W values."""
    from scipy.special import lambertw

    A, B = np.zeros((1, 1)), np.ones((1, 1))
    exact = np.array([lambertw(-1, 0), lambertw(-1, 1)])
    found = refine_roots(A, B, np.array([1.0]), -np.ones((1, 1)), exact + 0.05)
    assert np.allclose(found, exact, rtol=1e-12)
