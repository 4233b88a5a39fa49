"""Delay-free design in the convention u = K x, against independent computations."""

import control
import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

import linpred


@pytest.mark.parametrize("m", [1, 2, 3])
def test_place_gain_puts_the_poles(m, rng):
    A, B = rng.standard_normal((4, 4)), rng.standard_normal((4, m))
    poles = np.array([-1.0, -2.0, -0.5 + 1j, -0.5 - 1j])
    K = linpred.place_gain((A, B), poles)
    assert K.shape == (m, 4)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A + B @ K)), np.sort_complex(poles), atol=1e-8)
    np.testing.assert_allclose(K, -control.place(A, B, poles))  # python-control's u = -K x, flipped


@pytest.mark.parametrize("m", [1, 2, 3])
def test_lqr_gain_solves_the_riccati_equation(m, rng):
    A, B = rng.standard_normal((4, 4)), rng.standard_normal((4, m))
    Q, R = np.diag([1.0, 2.0, 3.0, 4.0]), np.eye(m) * 0.5
    S = solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(linpred.lqr_gain((A, B), Q, R), -np.linalg.solve(R, B.T @ S), rtol=1e-8, atol=1e-10)


def test_every_gain_function_accepts_systems(rng):
    A, B = rng.standard_normal((3, 3)), rng.standard_normal((3, 2))
    delayed = linpred.DelaySystem(A, B, [0.1, 0.2])
    statespace = control.ss(A, B, np.eye(3), 0)
    poles = [-1.0, -2.0, -3.0]
    for plant in (delayed, statespace):
        np.testing.assert_allclose(linpred.place_gain(plant, poles), linpred.place_gain((A, B), poles))
        np.testing.assert_allclose(linpred.lqr_gain(plant, np.eye(3), np.eye(2)),
                                   linpred.lqr_gain((A, B), np.eye(3), np.eye(2)))
        assert linpred.is_stabilizable(plant)


@pytest.mark.parametrize("A, B, stabilizable, uncontrollable", [
    ([[1.0, 0.0], [0.0, -2.0]], [[1.0], [0.0]], True, [-2.0]),   # the stuck mode is stable
    ([[1.0, 0.0], [0.0, 2.0]], [[1.0], [0.0]], False, [2.0]),    # the stuck mode is unstable
    ([[-1.0, 0.0], [0.0, 0.0]], [[1.0], [0.0]], False, [0.0]),   # marginal counts as not stable
    ([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], True, []),        # double integrator: controllable
    ([[2.0, 1.0], [0.0, 2.0]], [[0.0], [1.0]], True, []),        # Jordan block reached through its end
    ([[2.0, 1.0], [0.0, 2.0]], [[1.0], [0.0]], False, [2.0, 2.0]),  # ... and not through its start
])
def test_pbh_test_cases(A, B, stabilizable, uncontrollable):
    assert linpred.is_stabilizable((A, B)) is stabilizable
    np.testing.assert_allclose(np.sort(linpred.uncontrollable_modes((A, B)).real), uncontrollable, atol=1e-12)


def test_pbh_tolerance_is_relative():
    """A mode reached through an input of size 1e-6 is controllable; one reached through 1e-12 is not."""
    A = [[1.0, 0.0], [0.0, 3.0]]
    assert linpred.is_stabilizable((A, [[1.0], [1e-6]]))
    assert not linpred.is_stabilizable((A, [[1.0], [1e-12]]))
    assert linpred.is_stabilizable((A, [[1.0], [1e-12]]), tol=1e-13)
