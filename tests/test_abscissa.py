"""minimize_abscissa: the best gain without prediction, against closed forms and an independent root computation."""

import warnings

import numpy as np
import pytest

import linpred
from linpred.errors import DesignAccuracyWarning, IncompleteAnalysisWarning, NotStabilizableError


def _unstable_three_state():
    """A plant on which BFGS from the LQR gain stalls at a poor local minimum."""
    rng = np.random.default_rng(2)
    return linpred.DelaySystem(rng.standard_normal((3, 3)) * 0.7, rng.standard_normal((3, 2)), [0.2, 0.6])


def _trapezoid_roots(sys, K, h):
    """Independent approximations of the rightmost roots: the DDE stepped by the trapezoidal rule.

    ``x' = A x + sum_i b_i k_i^T x(t - d_i h)`` becomes ``(I - h/2 A) x_{k+1} = (I + h/2 A) x_k
    + h/2 sum_i b_i k_i^T (x_{k+1-d_i} + x_{k-d_i})``, a linear recursion; the eigenvalues ``z`` of its
    companion matrix give ``s = ln(z) / h`` to ``O(h^2)`` (the rule is A-stable: no spurious right roots).
    """
    n = sys.n
    steps = np.rint(sys.delays / h).astype(int)
    assert np.allclose(steps * h, sys.delays)
    depth = int(steps.max())
    left = np.eye(n) - h / 2 * sys.A
    now = np.eye(n) + h / 2 * sys.A
    blocks = np.zeros((depth + 1, n, n))  # weight of x_{k-l}, l = 0..depth, in the right-hand side
    blocks[0] = now
    for i, d in enumerate(steps):
        term = h / 2 * np.outer(sys.B[:, i], K[i])
        if d == 0:
            left -= term
            blocks[0] += term
        else:
            blocks[d - 1] += term
            blocks[d] += term
    companion = np.zeros(((depth + 1) * n, (depth + 1) * n))
    companion[:n] = np.linalg.solve(left, np.hstack(list(blocks)))
    companion[n:, :-n] = np.eye(depth * n)
    z = np.linalg.eigvals(companion)
    return np.log(z[np.abs(z) > 1e-12].astype(complex)) / h


def _newton(sys, K, s, steps=50):
    """Newton's method on det Delta(s), Delta(s) = s I - A - sum_i b_i k_i^T e^{-s D_i}, by its own derivative."""
    n = sys.n
    for _ in range(steps):
        phase = np.exp(-s * sys.delays)
        Delta = s * np.eye(n) - sys.A - (sys.B * phase) @ K
        slope = np.eye(n) + (sys.B * (sys.delays * phase)) @ K
        step = 1 / np.trace(np.linalg.solve(Delta, slope))
        s = s - step
        if abs(step) < 1e-14 * max(1.0, abs(s)):
            break
    return s


def test_the_scalar_optimum_is_the_double_real_root():
    """x' = a x + k x(t - tau): the best k makes s = a - 1/tau a double root, k = -e^{a tau - 1} / tau."""
    a, tau = 1.0, 0.5
    best = linpred.minimize_abscissa(linpred.DelaySystem([[a]], [[1.0]], [tau]), starts=2)
    assert best.abscissa == pytest.approx(a - 1 / tau, abs=1e-4)
    assert best.K[0, 0] == pytest.approx(-np.exp(a * tau - 1) / tau, rel=1e-4)
    assert best.hurwitz and best.converged


@pytest.mark.slow
def test_several_starts_beat_a_single_start_and_an_independent_computation_confirms_the_abscissa():
    sys = _unstable_three_state()
    single = linpred.minimize_abscissa(sys, starts=1)
    several = linpred.minimize_abscissa(sys, starts=8)
    assert single.converged  # BFGS stopped: at a local minimum, not for want of iterations
    assert several.abscissa < single.abscissa - 0.3, (single.abscissa, several.abscissa)
    assert several.final_abscissas.min() == pytest.approx(several.abscissa, abs=1e-9)
    assert several.converged and several.evaluations <= 50  # certified root computations (289 when each step had one)
    # Independent: the trapezoid-stepped DDE, its rightmost approximations refined by Newton on det Delta.
    approximations = _trapezoid_roots(sys, several.K, 0.01)
    approximations = approximations[np.argsort(-approximations.real)][:6]
    refined = np.array([_newton(sys, several.K, s) for s in approximations])
    assert abs(refined.real.max() - several.abscissa) <= 1e-8 * max(1.0, abs(several.abscissa))
    assert abs(approximations.real.max() - several.abscissa) <= 1e-2  # O(h^2) from a method that shares nothing


def test_a_delay_stabilized_gain_is_named_so():
    """Position feedback on an undamped oscillator: A + B K is never Hurwitz, the delay supplies the damping."""
    sys = linpred.DelaySystem([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]], [1.0])
    best = linpred.minimize_abscissa(sys, mask=[[True, False]], starts=2)
    assert best.abscissa < -0.5 and not best.hurwitz and best.K[0, 1] == 0.0
    assert "NOT Hurwitz" in best.summary and "delay margin" in best.summary and "0 by definition" in best.summary
    assert linpred.delay_margin(sys, best.K).margin == 0


def test_an_optimizer_cut_short_says_so_and_warns(monkeypatch):
    import linpred.design.abscissa as abscissa

    monkeypatch.setattr(abscissa, "MAX_ITERATIONS", 1)
    monkeypatch.setattr(abscissa, "ROUNDS", 1)
    with pytest.warns(DesignAccuracyWarning, match="minimize_abscissa did not converge: the iteration limit"):
        best = linpred.minimize_abscissa(linpred.DelaySystem([[1.0]], [[1.0]], [0.5]), starts=1)
    assert not best.converged and "NOT CONVERGED" in best.summary


def test_a_mask_that_removes_every_way_to_stabilize_is_refused():
    sys = linpred.DelaySystem([[1.0, 0.0], [0.0, -1.0]], [[1.0, 0.0], [0.0, 1.0]], [0.2, 0.3])
    with pytest.raises(ValueError, match=r"`mask` leaves the unstable eigenvalues \[1\.\] of A fixed"):
        linpred.minimize_abscissa(sys, mask=[[False, False], [True, True]])
    best = linpred.minimize_abscissa(sys, mask=[[True, False], [False, True]], starts=1)  # decentralized
    assert best.K[0, 1] == best.K[1, 0] == 0.0 and best.abscissa < 0


@pytest.mark.parametrize("kwargs, error, message", [
    ({"mask": np.ones((2, 2), bool)}, ValueError, r"`mask` must have the shape of K, \(1, 2\)"),
    ({"mask": [[0.5, 1.0]]}, TypeError, "`mask` must be boolean"),
    ({"starts": 0}, ValueError, "`starts` must be a positive integer"),
])
def test_bad_arguments_are_named(kwargs, error, message):
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.3])
    with pytest.raises(error, match=message):
        linpred.minimize_abscissa(sys, **kwargs)


def test_an_unstabilizable_plant_is_refused():
    sys = linpred.DelaySystem([[1.0, 0.0], [0.0, 2.0]], [[1.0], [0.0]], [0.2])
    with pytest.raises(NotStabilizableError, match="not stabilizable"):
        linpred.minimize_abscissa(sys)
    with pytest.raises(TypeError, match="`plant` must be a linpred.DelaySystem"):
        linpred.minimize_abscissa((sys.A, sys.B))


def test_an_unbounded_abscissa_is_refused():
    """Without delay A + B K places every root anywhere: no best gain (it used to return K ~ -1.8e10, converged)."""
    plant = linpred.DelaySystem([[0.0, 1.0], [2.0, 0.5]], np.eye(2), [0.0, 0.0])
    with pytest.raises(ValueError, match=r"minimize_abscissa: channels \[0, 1\] act without delay and reach every "
                                         r"mode of A.*unbounded below.*place_gain or lqr_gain"):
        linpred.minimize_abscissa(plant)
    one = linpred.DelaySystem([[0.0, 1.0], [2.0, 0.5]], [[0.0, 1.0], [1.0, 0.0]], [0.0, 0.4])  # channel 0 suffices
    with pytest.raises(ValueError, match=r"channels \[0\] act without delay"):
        linpred.minimize_abscissa(one)
    # The undelayed channel masked to a part of its row: not refused, and the delayed optimum is bounded.
    best = linpred.minimize_abscissa(one, mask=[[True, False], [True, True]], starts=1)
    assert np.isfinite(best.abscissa) and best.abscissa > -1e3


def test_an_uncertified_final_root_computation_says_which_gain_and_what_to_do(monkeypatch):
    import linpred.design.abscissa as abscissa

    def unchecked(*args, **kwargs):  # the real roots, with the warning of a check that did not pass
        found = linpred.uncompensated_roots(*args, **kwargs)
        warnings.warn("characteristic_roots: the check was disabled.", IncompleteAnalysisWarning, stacklevel=2)
        return found

    monkeypatch.setattr(abscissa, "uncompensated_roots", unchecked)
    with pytest.warns(IncompleteAnalysisWarning, match=r"minimize_abscissa: the roots of the best gain found, "
                      r"K = \[\[-1\.\d+\]\], are not certified complete: characteristic_roots: .*the check was "
                      r"disabled.*uncompensated_roots\(plant, result.K"):
        best = linpred.minimize_abscissa(linpred.DelaySystem([[1.0]], [[1.0]], [0.5]), starts=1)
    assert best.abscissa == pytest.approx(-1.0, abs=1e-3)


def test_the_gain_returned_is_certified_by_an_independent_root_computation():
    sys = linpred.DelaySystem([[0.0, 1.0], [2.0, 0.5]], np.eye(2), [0.4, 0.9])
    best = linpred.minimize_abscissa(sys, starts=2)
    independent = linpred.uncompensated_roots(sys, best.K, count=4)
    assert np.isfinite(independent.complete_right_of) and independent.complete_right_of < best.abscissa
    assert abs(independent.abscissa - best.abscissa) <= 1e-9
    assert best.abscissa <= -1.559725  # the value before the trial points dropped dominated iterates


def test_the_abandoning_rule_needs_a_lag_of_more_than_twice_the_decrease_after_ten_iterations():
    from linpred.design.abscissa import ABANDON_AFTER, ABANDON_RATIO, _abandon

    assert (ABANDON_AFTER, ABANDON_RATIO) == (10, 2.0)
    rule = _abandon(start=1.0, incumbent=-2.0)  # a run from 1.0 while an earlier start reached -2.0
    assert rule(9, 0.9) == ""  # too early: however far behind
    assert rule(10, 0.0) == ""  # lags by 2.0, came down by 1.0: exactly twice, kept
    assert "abandoned after 10 iterations at 0.01" in rule(10, 0.01)  # lags 2.01 > 2 x 0.99
    assert rule(40, -1.0 + 1e-9) == ""  # lags 1, came down 2: kept at any iteration
    assert _abandon(start=1.0, incumbent=np.inf)(30, 0.99) == ""  # no earlier start: never


@pytest.mark.slow
def test_abandoning_cannot_drop_a_start_that_lags_but_comes_down_fast(monkeypatch):
    """The bench plant: lqr(R=10) and lqr(R=100) lag lqr(R=1) after 10 iterations, yet end below it: kept."""
    import linpred.design.abscissa as abscissa

    rng = np.random.default_rng(4)
    sys = linpred.DelaySystem(rng.standard_normal((4, 4)) * 0.5, rng.standard_normal((4, 3)), [0.3, 0.7, 1.2])
    best = linpred.minimize_abscissa(sys, starts=3)
    assert best.start_names[int(np.argmin(best.final_abscissas))] == "lqr(R=10)"
    monkeypatch.setattr(abscissa, "ABANDON_AFTER", 10 ** 6)  # never abandon: the same result
    assert linpred.minimize_abscissa(sys, starts=3).abscissa == pytest.approx(best.abscissa, abs=1e-12)
    monkeypatch.setattr(abscissa, "ABANDON_AFTER", 10)  # a rule that abandons on any lag drops the winner
    monkeypatch.setattr(abscissa, "ABANDON_RATIO", 0.0)
    strict = linpred.minimize_abscissa(sys, starts=3)
    assert strict.abscissa > best.abscissa + 0.1
    assert "abandoned" not in best.message


def test_trial_points_fall_back_to_the_certified_computation_when_newton_fails(monkeypatch):
    """Every fast path broken (no trial point converges, no step check): each value is certified instead."""
    import linpred.design.abscissa as abscissa

    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    usual = linpred.minimize_abscissa(sys, starts=1)

    def overflowing(A, B, delays, K, s):  # Delta and Delta' not finite: Newton's method finds no root
        return np.full((len(s), 1, 1), np.nan, complex), np.full((len(s), 1, 1), np.nan, complex)

    monkeypatch.setattr(abscissa, "characteristic_matrix", overflowing)
    forced = linpred.minimize_abscissa(sys, starts=1)
    assert forced.evaluations >= 3 * usual.evaluations  # the trial points and step checks were certified
    assert -1.0 - 1e-9 <= forced.abscissa < -0.9  # it descends toward the minimum, -1, on certified values
    assert abs(linpred.uncompensated_roots(sys, forced.K, count=3).abscissa - forced.abscissa) <= 1e-9
