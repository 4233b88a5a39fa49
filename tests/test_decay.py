"""verify_decay: exact Gamma for held inputs, rates against the spectrum, honest reports for growing loops."""

import numpy as np
import pytest

import linpred
from linpred.analysis.runs.decay import decay_norm
from _reference import block_flow


def held_energy(record, past, dt, t, delay):
    """integral_{t - delay}^t U^2 for the held record (cell j on [(j - past) dt, (j - past + 1) dt)), cell by cell."""
    total = 0.0
    for j, value in enumerate(record):
        lo, hi = (j - past) * dt, (j - past + 1) * dt
        overlap = min(hi, t) - max(lo, t - delay)
        if overlap > 0:
            total += overlap * value ** 2
    return total


def test_gamma_is_exact_for_held_inputs_and_fractional_delays(rng):
    """Delays off the grid, below one sample, and zero: each window integral summed exactly, history included."""
    dt, delays = 0.01, [0.237, 0.004, 0.0, 0.05]
    sys = linpred.DelaySystem(-np.eye(2), rng.standard_normal((2, 4)), delays)
    run = linpred.simulate(sys, linpred.NominalFeedback(rng.standard_normal((4, 2))), rng.standard_normal(2), 0.5, dt,
                           u_history=[lambda th: np.sin(9 * th), 2.0, -1.0, lambda th: th])
    past = run.u_past.shape[1]
    for norm, power in (("paper", 1), ("quadratic", 2)):
        gamma = decay_norm(run.x, run.u, run.u_past, run.dt, sys.delays, norm)
        for k in (0, 1, 7, 23, 50):
            expected = np.linalg.norm(run.x[:, k]) ** power + sum(
                held_energy(np.r_[run.u_past[i, ::-1], run.u[i]], past, dt, run.t[k], d) for i, d in enumerate(delays))
            assert gamma[k] == pytest.approx(expected, rel=1e-12)


def test_gamma_keeps_relative_accuracy_over_a_long_decay():
    """Window sums, not differences of running sums: Gamma far below its start is still exact."""
    sys = linpred.DelaySystem([[-1.0]], [[1.0]], [0.5])
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-9.0]], 0.01), [1.0], 10.0, 0.01)
    gamma = decay_norm(run.x, run.u, run.u_past, run.dt, sys.delays, "quadratic")
    k = run.t.size - 1
    expected = run.x[0, k] ** 2 + 0.01 * np.sum(run.u[0, k - 50:k] ** 2)
    assert gamma[k] < 1e-30 * gamma[0]
    assert gamma[k] == pytest.approx(expected, rel=1e-12)


@pytest.fixture
def design(rng):
    A = rng.standard_normal((3, 3)) * 0.8
    B = rng.standard_normal((3, 2))
    sys = linpred.DelaySystem(A, B, [0.4, 0.8])
    return sys, linpred.place_gain(sys, [-1.0, -2.0, -3.0])


def first_order_rate_error(sys, K):
    """d(rate)/d(dt) of the sampled loop F + G K at dt = 0.

    F + G K = e^{(A + BK) dt} - B K (A + B K) dt^2 / 2 + O(dt^3), so the
    rightmost eigenvalue lambda (eigenvectors v, w) moves by
    -lambda w^H B K v / (2 w^H v) dt in the exponent.
    """
    lam, V = np.linalg.eig(sys.A + sys.B @ K)
    W = np.linalg.inv(V).conj().T
    j = np.argmax(lam.real)
    v, w = V[:, j], W[:, j]
    return float((lam[j] * (w.conj() @ sys.B @ K @ v) / (2 * w.conj() @ v)).real)


@pytest.mark.parametrize("method", ["discrete", "continuous"])
def test_predictor_decay_rate_is_minus_the_spectral_abscissa(design, rng, method):
    """The error is the first-order sampling error c dt (c from F + G K): it shrinks with dt."""
    sys, K = design
    c = first_order_rate_error(sys, K)
    x0 = rng.standard_normal(3)
    errors = []
    for dt in (0.04, 0.02, 0.01):
        run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt, method=method), x0, 16.0, dt,
                               u_history=[0.5, -0.3])
        report = linpred.verify_decay(run)
        assert report.expected_rate == pytest.approx(1.0, rel=1e-9)
        assert abs(report.rate - 1.0) <= 1.5 * abs(c) * dt, (dt, report.rate, c)
        assert report.holds and "decays at rate" in report.summary
        quadratic = linpred.verify_decay(run, norm="quadratic")
        assert quadratic.expected_rate == pytest.approx(2.0, rel=1e-9)
        assert abs(quadratic.rate - 2.0) <= 3 * abs(c) * dt
        errors.append(report.rate - 1.0)
    assert abs(errors[0]) > abs(errors[1]) > abs(errors[2])
    if method == "discrete":
        assert errors[-1] / 0.01 == pytest.approx(c, rel=0.1)


def test_discrete_loop_rate_is_that_of_F_plus_GK(design, rng):
    """After the longest delay the sampled loop is x_{k+1} = (F + G K) x_k: its rate, to fitting accuracy."""
    sys, K = design
    dt = 0.05
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt), rng.standard_normal(3), 20.0, dt)
    F, G = block_flow(sys.A, sys.B, dt)
    sampled = -np.log(np.abs(np.linalg.eigvals(F + G @ K)).max()) / dt
    assert linpred.verify_decay(run).rate == pytest.approx(sampled, rel=1e-4)


def test_mu_is_the_smallest_constant_over_the_run(design, rng):
    sys, K = design
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.01), rng.standard_normal(3), 8.0, 0.01,
                           u_history=[1.0, lambda th: np.cos(4 * th)])
    report = linpred.verify_decay(run)
    # Gamma recomputed cell by cell from the recorded samples, independently of decay_norm.
    past, record = run.u_past.shape[1], [np.r_[run.u_past[i, ::-1], run.u[i]] for i in range(sys.m)]
    k = np.arange(run.t.size)
    gamma = np.array([np.linalg.norm(run.x[:, j]) + sum(held_energy(record[i], past, run.dt, run.t[j], d)
                                                        for i, d in enumerate(sys.delays)) for j in k])
    bound = gamma[0] * np.exp(-report.rate * run.t[k])
    assert np.all(gamma <= report.mu * bound * (1 + 1e-10))           # the bound holds at every sample
    assert np.any(gamma > 0.98 * report.mu * bound)                    # and no smaller constant would


def test_history_counts_in_gamma_at_zero():
    sys = linpred.DelaySystem(np.zeros((2, 2)), np.eye(2), [0.3, 0.5])
    run = linpred.simulate(sys, linpred.NominalFeedback(-np.eye(2)), [3.0, 4.0], 2.0, 0.01, u_history=[2.0, -1.0])
    report = linpred.verify_decay(run)
    assert report.gamma[0] == pytest.approx(5.0 + 4.0 * 0.3 + 1.0 * 0.5, rel=1e-12)


def test_growing_uncompensated_loop_is_reported_as_growing(design, rng):
    """The paper's Gamma then grows like the input energy: twice the rightmost root's real part."""
    sys, _ = design
    K = linpred.place_gain(sys, [-3.0, -4.0, -5.0])
    abscissa = linpred.uncompensated_roots(sys, K, count=1).abscissa
    assert abscissa > 0
    run = linpred.simulate(sys, linpred.NominalFeedback(K), rng.standard_normal(3), 10.0, 0.001)
    report = linpred.verify_decay(run)
    assert not report.holds
    assert report.rate < 0 and report.rate == pytest.approx(-2 * abscissa, rel=0.02)
    assert "grows" in report.summary and "unstable" in report.summary


def test_stable_uncompensated_loop_decays_at_its_own_rate():
    """x' = x + u(t - 0.5), K = -2: roots -0.326 +- 1.94i; the envelope fit follows the oscillation's peaks."""
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    run = linpred.simulate(sys, linpred.NominalFeedback([[-2.0]]), [1.0], 40.0, 0.001)
    report = linpred.verify_decay(run)
    roots = linpred.uncompensated_roots(sys.with_delays([0.5 + 0.0005]), [[-2.0]], count=1)  # hold adds dt / 2
    assert report.rate == pytest.approx(-roots.abscissa, rel=0.02)
    assert not report.holds and "promises 1" in report.summary


def test_bad_arguments_are_named(design):
    sys, K = design
    run = linpred.simulate(sys, linpred.NominalFeedback(K), [1.0, 0.0, 0.0], 1.0, 0.01)
    with pytest.raises(TypeError, match=r"verify_decay: `run` must be a linpred.results.SimulationResult"):
        linpred.verify_decay(run.x)
    with pytest.raises(ValueError, match=r"`norm` must be one of \('paper', 'quadratic'\); found 'l2'"):
        linpred.verify_decay(run, norm="l2")
    with pytest.raises(ValueError, match=r"`tail` must be a fraction of the run in \(0, 1\]; found 2.0"):
        linpred.verify_decay(run, tail=2.0)


def test_nonlinear_runs_are_refused_by_type():
    from linpred.examples import unicycle
    import linpred.nonlinear as nl

    case = unicycle()
    run = linpred.simulate(case.plant, nl.PredictorFeedback(case.plant, case.kappas, dt=0.05), case.x0, 1.5, 0.05)
    with pytest.raises(TypeError, match=r"verify_decay: `run` must be a run of a linear plant \(DelaySystem\) under "
                                        r"a linear controller with a gain .*found a NonlinearDelaySystem"):
        linpred.verify_decay(run)
    with pytest.raises(TypeError, match=r"decay_certificate: `run` must be a run of a linear plant"):
        linpred.decay_certificate(run)


def test_zero_data_is_refused(design):
    sys, K = design
    zero = linpred.simulate(sys, linpred.NominalFeedback(K), np.zeros(3), 1.0, 0.01)
    with pytest.raises(ValueError, match=r"Gamma\(0\) = 0"):
        linpred.verify_decay(zero)


@pytest.mark.parametrize("T", [0.02, 0.5, 1.6])
def test_runs_too_short_to_decide_are_not_called_unstable(design, rng, T):
    """Longest delay 0.8: before 2 D + a few samples there is no window on which the ideal loop is known."""
    sys, K = design
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.01), rng.standard_normal(3), T, 0.01)
    report = linpred.verify_decay(run)
    assert not report.decided and not report.holds and np.isnan(report.rate)
    assert "too early to decide" in report.summary and "unstable" not in report.summary
    assert "grows" not in report.summary
    longer = linpred.verify_decay(linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.01),
                                                   rng.standard_normal(3), 2.0, 0.01))
    assert longer.decided and longer.holds


def test_close_eigenvalues_are_a_window_effect_not_a_failure():
    """A + B K = diag(-1, -1.3), the slow mode barely excited: on [1.2, 12] Gamma_2 still follows the fast mode, so
    the fit misses 2 alpha = 2 by over 20%; the ideal loop fitted on the same window misses it alike, so it holds."""
    sys = linpred.DelaySystem(np.zeros((2, 2)), np.eye(2), [0.3, 0.6])
    K = np.diag([-1.0, -1.3])
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.005, method="continuous"), [0.01, 1.0], 12.0,
                           0.005)
    report = linpred.verify_decay(run, norm="quadratic", tail=0.9)
    assert abs(report.rate - report.expected_rate) > 0.2 * report.expected_rate  # the window effect is real
    assert report.decided and report.holds
    assert abs(report.rate - report.window_rate) <= 0.05 * report.window_rate
    assert "the ideal loop itself fits" in report.summary or "weakly excited by this initial data" in report.summary


def test_marginal_closed_loop_summary_does_not_divide_by_zero():
    sys = linpred.DelaySystem([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]], [0.2])
    with pytest.warns(linpred.errors.UnstableGainWarning):
        run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[0.0, 0.0]], 0.01), [1.0, 0.0], 5.0, 0.01)
    report = linpred.verify_decay(run)
    assert report.expected_rate == pytest.approx(0.0, abs=1e-12) and not report.holds
    assert "A + B K" in report.summary


def test_a_loop_that_neither_decays_nor_grows_is_not_called_growing():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.3])
    report = linpred.verify_decay(linpred.simulate(sys, linpred.NominalFeedback([[0.0]], dt=0.1), [1.0], 5.0))
    assert not report.holds
    assert report.summary.startswith("Gamma(t) = |X(t)| + sum_i int_{t-D_i}^t U_i^2 neither decays nor grows")
    assert "not exponentially stable" in report.summary and "grows:" not in report.summary


def test_a_slowest_mode_not_excited_decays_faster_and_holds():
    """A + B K = diag(-1, -3), decoupled: x0 orthogonal to the slow eigenvector e_1 keeps x_1 = 0 for ever, so
    Gamma decays at 3 (the fast mode), faster than the promised 1: that holds, and the summary says why."""
    plant = linpred.DelaySystem(np.zeros((2, 2)), np.eye(2), [0.3, 0.5])
    K = np.diag([-1.0, -3.0])
    run = linpred.simulate(plant, linpred.PredictorFeedback(plant, K, 0.01), [0.0, 1.0], 10.0)
    for norm, fast in (("paper", 3.0), ("quadratic", 6.0)):
        report = linpred.verify_decay(run, norm=norm)
        assert report.holds and report.rate == pytest.approx(fast, rel=0.03)
        assert report.rate > 2 * report.expected_rate
        assert "faster than the" in report.summary and "(a lower bound: this holds)" in report.summary
        assert "The slowest mode of A + B K (eigenvalue -1) is not excited by this initial data" in report.note
        assert f"a rate {fast:g} for Gamma" in report.note
    excited = linpred.verify_decay(linpred.simulate(plant, linpred.PredictorFeedback(plant, K, 0.01), [1.0, 1.0], 10.0))
    assert excited.holds and excited.rate == pytest.approx(1.0, rel=0.02) and excited.note == ""


def test_a_coarse_sampled_loop_decays_faster_and_holds():
    """x' = u(t - 0.5), K = -1, dt = 0.1: the discrete loop after the delay is x_{k+1} = 0.9 x_k, rate
    -ln(0.9) / 0.1 = 1.054 > 1: holds (it used to fail as 'off by 5%'), the note names the sampled loop."""
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.5])
    run = linpred.simulate(plant, linpred.PredictorFeedback(plant, [[-1.0]], 0.1), [1.0], 20.0)
    report = linpred.verify_decay(run, rtol=0.02)
    sampled = -np.log(0.9) / 0.1
    assert report.holds and report.rate == pytest.approx(sampled, rel=1e-6)
    assert f"whose rate {sampled:.4g} for Gamma exceeds that of A + B K" in report.note


def test_an_uncompensated_loop_faster_than_designed_holds_and_says_why():
    """x' = -x + u(t - 0.1), K = -1: A + B K = -2, but the delayed loop's root is -2.25 (a short delay speeds it)."""
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.1])
    run = linpred.simulate(plant, linpred.NominalFeedback([[-1.0]], dt=0.001), [1.0], 10.0)
    report = linpred.verify_decay(run)
    root = linpred.uncompensated_roots(plant.with_delays([0.1005]), [[-1.0]], count=1).abscissa  # hold adds dt / 2
    assert report.holds and report.rate == pytest.approx(-root, rel=0.01) and -root > 2.2
    assert "Without prediction the loop is X' = A X + sum_i b_i k_i^T X(t - D_i)" in report.note


def test_slower_than_promised_still_fails():
    """The bound is one-sided, not absent: x' = x + u(t - 0.5) without prediction decays at 0.33 < 1."""
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    report = linpred.verify_decay(linpred.simulate(plant, linpred.NominalFeedback([[-2.0]], dt=0.001), [1.0], 40.0))
    assert not report.holds and "slower than A + B K promises 1" in report.summary


def test_a_sign_flipped_gain_is_named_in_the_report():
    """control.place returns K for u = -K x: used as is, A + B K is unstable while A - B K is stable."""
    import control

    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    K = control.place(A, B, [-1.0, -2.0])
    plant = linpred.DelaySystem(A, B, [0.3])
    with pytest.warns(linpred.errors.UnstableGainWarning, match=r"opposite sign is stabilizing .*control\.place and "
                                                          r"control\.lqr return K for u = -K x\. Pass -K"):
        controller = linpred.PredictorFeedback(plant, K, dt=0.1)
    report = linpred.verify_decay(linpred.simulate(plant, controller, [1.0, 0.0], 3.0, on_divergence="ignore"))
    assert not report.holds and "Pass -K" in report.summary
    fine = linpred.verify_decay(linpred.simulate(plant, linpred.NominalFeedback([[0.0, 0.0]], dt=0.1), [1.0, 0.0], 3.0))
    assert "Pass -K" not in fine.summary  # K = 0: no sign to flip


def test_a_decay_below_the_floating_point_range_is_fitted_up_to_there():
    """x' = -5 x + u(t - 0.1), K = -5, dt = 0.1: the sampled loop is x_{k+1} = (F + G K) x_k with F + G K =
    2 e^{-1/2} - 1, rate 15.46; |x| passes 1e-308 near t = 46 and then sticks at the smallest subnormal. The fit
    stops there (it used to call a 200 s run 'too early to decide', or a constant Gamma 'not stable')."""
    plant = linpred.DelaySystem([[-5.0]], [[1.0]], [0.1])
    run = linpred.simulate(plant, linpred.PredictorFeedback(plant, [[-5.0]], dt=0.1), [1.0], 200.0)
    report = linpred.verify_decay(run)
    assert report.decided and report.holds
    assert report.rate == pytest.approx(-np.log(2 * np.exp(-0.5) - 1) / 0.1, rel=1e-6)
    assert report.t[-1] < 50 and "fell below the floating-point range" in report.note
    assert np.all(report.gamma >= np.finfo(float).tiny)


def test_tiny_and_huge_initial_data():
    """|x| of 1e-300 is computed without squaring into underflow (the input energy, 1e-600, vanishes beside it: Gamma
    is |x|, which decays at the sampled loop's -ln(0.9) / 0.1); data whose Gamma(0) is out of range is refused."""
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    controller = linpred.PredictorFeedback(plant, [[-1.0]], dt=0.1)
    tiny = linpred.verify_decay(linpred.simulate(plant, controller, [1e-300], 10.0))
    assert tiny.gamma[0] == 1e-300 and tiny.holds and tiny.rate == pytest.approx(-np.log(0.9) / 0.1, rel=1e-9)
    for x0, norm, found in ((1e-300, "quadratic", "0"), (1e200, "quadratic", "inf")):
        with pytest.raises(ValueError, match=rf"verify_decay: Gamma\(0\) = {found} is outside the floating-point "
                                             r"range .*scaled into a moderate range"):
            linpred.verify_decay(linpred.simulate(plant, controller, [x0], 2.0), norm=norm)
    with pytest.raises(ValueError,
                       match=r"Gamma overflows at t = 0.1 though the run stays finite \(\|x\| up to 1e\+200"):
        linpred.verify_decay(linpred.simulate(plant, controller, [1e200], 2.0))  # |x| fits, U^2 does not
