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


def test_repeated_poles_beyond_rank_b_are_placed():
    """Double integrator, double pole at -1: the closed form K = [-1, -2] ((s + 1)^2 = s^2 + 2 s + 1)."""
    K = linpred.place_gain(([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]), [-1.0, -1.0])
    np.testing.assert_allclose(K, [[-1.0, -2.0]], rtol=1e-12)
    A, B = np.zeros((2, 2)), np.array([[1.0, 1.0], [0.0, 1.0]])  # rank 2: Tits-Yang handles a double pole
    np.testing.assert_allclose(np.linalg.eigvals(A + B @ linpred.place_gain((A, B), [-2.0, -2.0])), [-2.0, -2.0],
                               atol=1e-7)


@pytest.mark.parametrize("B", [[[0.0, 0.0], [1.0, 1.0]], [[0.0, 0.0], [1.0, 0.0]], [[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]]],
                         ids=["repeated column", "zero column", "three columns of rank two"])
@pytest.mark.parametrize("poles", [[-1.0, -2.0], [-1.0, -1.0], [-1.0 + 1.0j, -1.0 - 1.0j]],
                         ids=["distinct", "double", "complex"])
def test_an_input_matrix_without_full_column_rank_is_placed(B, poles):
    """Tits-Yang refuses B with dependent columns ("The poles you've chosen can't be placed"): linpred places on a
    basis of its columns, and the gain acts through B exactly as placed."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    K = linpred.place_gain((A, B), poles)
    achieved = np.sort_complex(np.linalg.eigvals(A + np.array(B) @ K))
    np.testing.assert_allclose(achieved, np.sort_complex(np.array(poles, complex)), atol=1e-7)


def test_random_rank_deficient_inputs_are_placed(rng):
    for _ in range(20):
        n, r = 4, 2
        A = rng.standard_normal((n, n))
        B = rng.standard_normal((n, r)) @ rng.standard_normal((r, 3))  # three inputs of rank two
        poles = -np.sort(rng.uniform(0.5, 3.0, n))
        K = linpred.place_gain((A, B), poles)
        np.testing.assert_allclose(np.sort(np.linalg.eigvals(A + B @ K).real), np.sort(poles), rtol=1e-6)


def test_ill_conditioned_placement_warns_with_the_achieved_error():
    n = 12  # chain of integrators, poles -1 .. -12: coefficients up to 12! and a badly conditioned eigenproblem
    A, B = np.diag(np.ones(n - 1), 1), np.eye(n)[:, -1:]
    poles = -np.arange(1.0, n + 1)
    with pytest.warns(linpred.errors.DesignAccuracyWarning, match=r"miss the requested poles by up to .* relative"):
        K = linpred.place_gain((A, B), poles)
    achieved = np.sort(np.linalg.eigvals(A + B @ K).real)
    assert np.abs(achieved - np.sort(poles)).max() / 12 > linpred.design.gains.PLACE_RTOL  # the warning is true


def test_lqr_weights_are_tested_relative_to_their_scale():
    """x' = x + u, R = r: S = r (1 + sqrt(1 + 1/r)), K = -S / r, for r from 1e-14 to 1e14."""
    for r in (1e-14, 1.0, 1e14):
        K = linpred.lqr_gain(([[1.0]], [[1.0]]), [[1.0]], [[r]])
        assert K[0, 0] == pytest.approx(-(1 + np.sqrt(1 + 1 / r)), rel=1e-8)


def test_lqr_cross_weight_matches_python_control(rng):
    A, B = rng.standard_normal((3, 3)), rng.standard_normal((3, 2))
    Q, R, N = np.eye(3) * 2, np.eye(2), 0.3 * rng.standard_normal((3, 2))
    K_ct, _, _ = control.lqr(A, B, Q, R, N)
    np.testing.assert_allclose(linpred.lqr_gain((A, B), Q, R, N=N), -K_ct, rtol=1e-8, atol=1e-10)
    with pytest.raises(ValueError, match=r"`Q` must make Q - N R\^-1 N' positive semidefinite"):
        linpred.lqr_gain((A, B), Q, R, N=10 * np.ones((3, 2)))


@pytest.mark.parametrize("A, modes", [([[0.0]], r"\[0\.\+0\.j\]"), ([[0.0, 1.0], [-1.0, 0.0]], r"0\.\+1\.j")])
def test_lqr_refuses_undetectable_marginal_modes(A, modes):
    n = len(A)
    with pytest.raises(ValueError, match=rf"lqr_gain: Q does not weigh the modes .*{modes}.* on the imaginary axis"):
        linpred.lqr_gain((A, np.eye(n)[:, -1:]), np.zeros((n, n)), [[1.0]])
    K = linpred.lqr_gain((A, np.eye(n)[:, -1:]), np.eye(n), [[1.0]])  # weighted: stabilizes
    assert np.linalg.eigvals(np.array(A) + np.eye(n)[:, -1:] @ K).real.max() < 0


def test_plant_forms_are_checked():
    with pytest.raises(TypeError, match=r"`plant` must be a linpred.DelaySystem, a control.StateSpace or a pair "
                                        r"\(A, B\); found str"):
        linpred.is_stabilizable("plant")
    with pytest.raises(ValueError, match=r"`plant` must be continuous-time; found a discrete-time StateSpace"):
        linpred.place_gain(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1), [0.1])
    with pytest.raises(ValueError, match=r"`A` must have at least one state"):
        linpred.is_stabilizable((np.zeros((0, 0)), np.zeros((0, 1))))


def test_poles_in_the_right_half_plane_warn_with_the_likely_intent():
    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"poles \[1, 2\] include some with Re >= 0.*not decay "
                                                          r"rates\. Did you mean \[-1, -2\]\?"):
        K = linpred.place_gain((A, B), [1.0, 2.0])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A + B @ K).real), [1.0, 2.0], rtol=1e-9)  # still placed
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"Did you mean \[-1\+2j, -1-2j\]\?"):
        linpred.place_gain((A, B), [1 + 2j, 1 - 2j])
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"poles \[0, -1\] include some") as record:
        linpred.place_gain((A, B), [0.0, -1.0])
    assert "Did you mean" not in str(record[0].message)


def test_a_python_control_gain_gets_the_sign_hint_where_a_stable_one_would_not():
    import control

    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    plant = linpred.DelaySystem(A, B, [0.3])
    for K in (control.place(A, B, [-1.0, -2.0]), control.lqr(A, B, np.eye(2), np.eye(1))[0]):
        with pytest.warns(linpred.errors.UnstableGainWarning, match=r"not Hurwitz .*The gain with the opposite sign is "
                                                              r"stabilizing .*Pass -K"):
            linpred.PredictorFeedback(plant, K, dt=0.1)
        with pytest.raises(linpred.errors.DesignInfeasibleError, match=r"not Hurwitz .*Pass -K"):
            linpred.decay_certificate(plant, K)
    with pytest.warns(linpred.errors.UnstableGainWarning) as record:  # unstable either way: no hint
        linpred.PredictorFeedback(linpred.DelaySystem([[1.0]], [[1.0]], [0.3]), [[-0.5]], dt=0.1)
    assert "opposite sign" not in str(record[0].message)
