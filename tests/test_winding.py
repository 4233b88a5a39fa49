"""The certified count, the engine's budget and the edges of the exact-loop analyses (issues 19 and 20)."""

import warnings

import numpy as np
import pytest

import linpred
from linpred.exact import _spectrum
from linpred.analysis.sampled import stability
from linpred.exact._winding import Characteristic
from linpred.analysis.sampled.stability import outside_count


def doubled(gains, delta=0.0, dt=0.05):
    """Two decoupled copies of x' = x + u(t - 0.5): with equal gains every eigenvalue of the loop is double."""
    plant = linpred.DelaySystem(np.eye(2), np.eye(2), [0.5, 0.5])
    ctrl = linpred.PredictorFeedback(plant, np.diag(gains), dt)
    return plant.with_delays(plant.delays * (1 + delta)), ctrl


def test_the_doubled_loop_has_the_margin_of_one_copy():
    # Was: outside_count saw 2 eigenvalues outside where there were none (the phase turned by 2 pi between two
    # FFT points), and the margin was 0 or SciPy's "f(a) and f(b) must have different signs".
    one = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    single = linpred.mismatch_margin(one, linpred.PredictorFeedback(one, [[-3.0]], 0.05))
    double = linpred.mismatch_margin(*doubled([-3.0, -3.0]))
    # The certified edge ends at most about xtol (1e-8) before the crossing for a simple mode; at a double mode
    # the smallest singular value of T shrinks faster than the mode moves, so the proof may end a little earlier.
    assert double.lower == pytest.approx(single.lower, abs=1e-7) and double.lower >= single.lower
    assert double.upper == pytest.approx(single.upper, abs=1e-7) and double.upper <= single.upper
    assert 0.3 < float(double) < 0.6


@pytest.mark.parametrize("split", [0.0, 1e-9, 1e-6, 1e-3], ids=["double", "1e-9", "1e-6", "1e-3"])
def test_count_is_right_with_double_and_nearly_double_modes_near_the_circle(split):
    one = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    edge = linpred.mismatch_margin(one, linpred.PredictorFeedback(one, [[-3.0]], 0.05), xtol=1e-12).upper
    checked = 0
    for offset in (-1e-2, -1e-4, -1e-6, -1e-8, 1e-8, 1e-6, 1e-4, 1e-2):  # the (nearly) double pair crosses at edge
        plant, ctrl = doubled([-3.0, -3.0 * (1 + split)], edge + offset)
        loop = linpred.lifted_loop(plant, ctrl)
        moduli = np.abs(np.linalg.eigvals(loop.M))
        for radius in (1.0, 0.999):
            count = outside_count(loop, radius)
            if count is None:  # undecided only with an eigenvalue at rounding distance of the circle
                assert np.abs(moduli - radius).min() < 1e-10
            else:
                assert count == np.sum(moduli > radius), (offset, radius)
                checked += 1
        assert linpred.loop_stability(plant, ctrl).stable == (moduli.max() < 1)
    assert checked >= 14


def test_count_of_a_double_eigenvalue_on_the_circle_is_undecided_not_wrong():
    plant = linpred.DelaySystem(np.zeros((2, 2)), np.eye(2), [0.6, 0.6])  # x' = u(t - 0.6), K = 0: z = 1, twice
    with pytest.warns(linpred.errors.UnstableGainWarning):
        ctrl = linpred.PredictorFeedback(plant, np.zeros((2, 2)), 0.005)
    loop = linpred.lifted_loop(plant, ctrl)
    assert outside_count(loop, 1.0) is None
    assert outside_count(loop, 1.01) == 0 and outside_count(loop, 0.99) == 2
    result = linpred.loop_stability(plant, ctrl)
    assert result.method == "dense" and result.spectral_radius == pytest.approx(1.0, abs=1e-12)


def test_count_matches_dense_over_random_loops_and_circles(rng):
    from _reference import random_plant
    for trial in range(6):
        sys, K = random_plant(rng, 3, [0.2, 0.35])
        ctrl = linpred.PredictorFeedback(sys, K, 0.01, method=("discrete", "continuous")[trial % 2])
        plant = sys.with_delays(sys.delays * rng.uniform(0.5, 1.6, 2))
        loop = linpred.lifted_loop(plant, ctrl)
        moduli = np.abs(np.linalg.eigvals(loop.M))
        for radius in (1.0, float(np.quantile(moduli, 0.97)) * 1.0001, 0.7):
            count = outside_count(loop, radius)
            assert count is None or count == np.sum(moduli > radius)  # never wrong
            if radius == 1.0 and np.abs(moduli - radius).min() > 1e-4:
                assert count is not None  # and decided on the unit circle, away from eigenvalues


def test_count_gives_up_within_its_budget():
    plant, ctrl = doubled([-3.0, -3.0], 0.3)
    loop = linpred.lifted_loop(plant, ctrl)
    char = Characteristic(loop.characteristic_coefficients(), loop.n)
    assert char.outside_count(1.0, budget=1.0) is None  # any count costs more than this
    spent = char.work
    assert char.outside_count(1.0) == 0 and char.work > spent  # unbounded: it decides


def test_certified_path_never_costs_much_more_than_the_dense_solve(monkeypatch):
    # The modelled work of a failed certified attempt stays within its share of the dense solve's.
    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])
    ctrl = linpred.PredictorFeedback(model, linpred.place_gain(model, [-2.5, -3.0]), dt=0.004)
    plant = model.with_delays(model.delays * 1.25)
    loop = linpred.lifted_loop(plant, ctrl)
    spent = []
    original = Characteristic.outside_count

    def count(self, radius=1.0, budget=np.inf, max_points=None):
        start = self.work
        original(self, radius, budget, max_points)
        spent.append((self.work, self.work - start, budget))
        # pretend it never decides: the dense spectrum answers
    monkeypatch.setattr(Characteristic, "outside_count", count)
    result = linpred.loop_stability(plant, ctrl)
    assert result.method == "dense" and spent
    for total, work, budget in spent:
        assert work <= budget + 2e6  # one round past the budget at most
        assert total <= stability._SHARE * stability.dense_work(loop.order) + 2e6


def test_large_orders_take_the_certified_path_and_agree_with_dense():
    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])
    K = linpred.place_gain(model, [-2.5, -3.0])
    ctrl = linpred.PredictorFeedback(model, K, dt=0.004)
    for scale in (0.9, 1.25):
        plant = model.with_delays(model.delays * scale)
        result = linpred.loop_stability(plant, ctrl)
        dense = np.abs(np.linalg.eigvals(linpred.lifted_loop(plant, ctrl).M)).max()
        assert result.method == "certified" and result.order > 300
        assert abs(result.spectral_radius - dense) <= 1e-10 * dense
    grid = linpred.stability_map(model, ctrl, ("delay", [-0.1, 0.25]), ("A", [0.0, 0.02]))
    assert np.all(grid.methods == "certified") and list(grid.stable[0]) == [True, False]
    for (row, column), radius in np.ndenumerate(grid.radius):
        scale, stretch = [0.0, 0.02][row], [-0.1, 0.25][column]
        plant = linpred.DelaySystem(model.A * (1 + scale), model.B, model.delays * (1 + stretch))
        dense = np.abs(np.linalg.eigvals(linpred.lifted_loop(plant, ctrl).M)).max()
        assert abs(radius - dense) <= 1e-10 * dense


@pytest.mark.slow
def test_given_seeds_prove_a_law_linpred_cannot_resample_and_bad_ones_fall_back_to_dense():
    """A kernel law has no coarse loop to seed Newton (dense by default); the modes of a nearby loop do instead."""
    from linpred.linear.controllers import LinearFeedback

    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])
    ctrl = linpred.PredictorFeedback(model, linpred.place_gain(model, [-2.5, -3.0]), dt=0.004)
    plant = model.with_delays(model.delays * 1.25)
    law = LinearFeedback(ctrl.kernel, ctrl.n, ctrl.m, ctrl.history_length, ctrl.dt)
    reference = linpred.loop_stability(plant, ctrl)
    assert reference.method == "certified" and linpred.loop_stability(plant, law).method == "dense"
    seeded = stability.pair_stability(plant, law, seeds=reference.modes)
    assert seeded.method == "certified" and seeded.order > 300
    assert abs(seeded.spectral_radius - reference.spectral_radius) <= 1e-13 * reference.spectral_radius
    dense = np.abs(np.linalg.eigvals(linpred.lifted_loop(plant, law).M)).max()
    assert abs(seeded.spectral_radius - dense) <= 1e-10 * dense
    missed = stability.pair_stability(plant, law, seeds=[0.05])  # Newton finds a small mode: the count refuses it
    assert missed.method == "dense" and abs(missed.spectral_radius - dense) <= 1e-12 * dense


def test_certified_radius_keeps_its_promise_for_a_small_count():
    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])
    K = linpred.place_gain(model, [-2.5, -3.0])
    plant = model.with_delays(model.delays * 1.1)
    ctrl = linpred.PredictorFeedback(model, K, dt=0.004)
    dense = np.linalg.eigvals(linpred.lifted_loop(plant, ctrl).M)
    for count in (1, 2, 3, 10):
        result = linpred.loop_stability(plant, ctrl, count=count)
        above = dense[np.abs(dense) > result.certified_radius * (1 + 1e-9)]
        assert len(result.modes) <= count + 1 and above.size <= len(result.modes)  # + 1: a conjugate pair whole
        assert all(np.abs(result.modes - z).min() <= 1e-9 for z in above)


def test_matched_loop_says_its_trailing_modes_are_meaningless():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    for method in ("continuous", "discrete"):
        result = linpred.loop_stability(sys, linpred.PredictorFeedback(sys, [[-2.0]], 0.1, method=method))
        assert result.condition[0] < 100 and np.all(result.condition[1:] > 1e8)
        assert "modes[1:] are ill-conditioned" in result.summary
    mismatched = linpred.loop_stability(sys.with_delays([0.35]), linpred.PredictorFeedback(sys, [[-2.0]], 0.1))
    assert np.all(mismatched.condition < 1e8) and "ill-conditioned" not in mismatched.summary


def test_condition_numbers_match_the_dense_eigenvectors(rng):
    import scipy.linalg
    from _reference import random_plant
    sys, K = random_plant(rng, 3, [0.2, 0.3])
    plant = sys.with_delays([0.25, 0.33])
    ctrl = linpred.PredictorFeedback(sys, K, 0.05, method="continuous")
    result = linpred.loop_stability(plant, ctrl, count=4)
    w, left, right = scipy.linalg.eig(linpred.lifted_loop(plant, ctrl).M, left=True)
    dense = np.linalg.norm(left, axis=0) * np.linalg.norm(right, axis=0) / np.abs(np.sum(left.conj() * right, axis=0))
    for mode, condition in zip(result.modes, result.condition):
        assert condition == pytest.approx(dense[np.argmin(np.abs(w - mode))], rel=1e-6)


def test_worst_case_long_horizon_does_not_underflow():
    # x' = -5 x, no delay, dt = 0.1: ratio = e^{-k}, so mu = 1 exactly. Was 1.75 from T = 75 (subnormal Grams).
    sys = linpred.DelaySystem([[-5.0]], [[1.0]], [0.0])
    for T in (70.0, 75.0, 400.0):
        worst = linpred.worst_case_decay(sys, linpred.NominalFeedback([[0.0]], dt=0.1), T)
        assert worst.mu == pytest.approx(1.0, abs=1e-11)
        assert worst.log_ratio[-1] == pytest.approx(-T * 10, rel=1e-12)


def test_worst_case_of_a_strongly_unstable_loop_has_no_overflow_warning():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a raw NumPy overflow warning fails the test
        worst = linpred.worst_case_decay(sys, linpred.NominalFeedback([[3.0]], dt=0.1), 200.0)
        assert "grows" in worst.summary and "log_ratio" in worst.summary
    assert np.isinf(worst.ratio[-1]) and np.all(np.isfinite(worst.log_ratio)) and np.isfinite(worst.mu)
    rho = linpred.loop_stability(sys, linpred.NominalFeedback([[3.0]], dt=0.1)).spectral_radius
    slope = np.polyfit(worst.t[-500:], worst.log_ratio[-500:], 1)[0]
    assert worst.rate == pytest.approx(-2 * np.log(rho) / 0.1) and slope == pytest.approx(-worst.rate, rel=1e-3)


def test_worst_case_lanczos_path_equals_dense_powers(rng):
    from _reference import random_plant
    sys, K = random_plant(rng, 3, [0.2, 0.4])
    plant = linpred.DelaySystem(sys.A * 1.02, sys.B, [0.2137, 0.43])
    ctrl = linpred.PredictorFeedback(sys, K, 0.005)
    worst = linpred.worst_case_decay(plant, ctrl, 0.5)
    loop = linpred.lifted_loop(plant, ctrl)
    assert loop.order > 64  # the Lanczos and Cholesky path, not the small dense one
    scale = np.sqrt(loop.window)
    scaled = loop.M * scale[:, None] / scale[None, :]
    power, reference = np.eye(loop.order), []
    for _ in worst.t:
        reference.append(np.linalg.norm(power, 2) ** 2)
        power = scaled @ power
    np.testing.assert_allclose(worst.ratio, reference, rtol=1e-10)
    for k in (3, 40, 100):  # each maximizer attains its ratio
        z = loop.state(worst.x0[k], worst.u_history[k])
        assert loop.window @ z ** 2 == pytest.approx(1.0, rel=1e-12)
        assert loop.window @ (np.linalg.matrix_power(loop.M, k) @ z) ** 2 == pytest.approx(worst.ratio[k], rel=1e-9)


def test_analyses_run_on_one_blas_thread_unless_told(monkeypatch):
    from threadpoolctl import threadpool_info

    from linpred.analysis.sampled import worst_case
    seen = []
    original = worst_case._top

    def top(G, start, max_iterations=40):
        seen.append(max(info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"))
        return original(G, start, max_iterations)
    monkeypatch.setattr(worst_case, "_top", top)
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], 0.1)
    linpred.worst_case_decay(sys, ctrl, 0.2)
    assert set(seen) == {1}
    try:
        linpred.blas.set_blas_threads(2)
        seen.clear()
        linpred.worst_case_decay(sys, ctrl, 0.2)
        assert set(seen) == {2}
    finally:
        linpred.blas.set_blas_threads(None)
    monkeypatch.setenv("LINPRED_BLAS_THREADS", "3")
    assert linpred.blas.blas_threads() == 3
    monkeypatch.setenv("LINPRED_BLAS_THREADS", "many")
    with pytest.raises(ValueError, match=r"LINPRED_BLAS_THREADS must be a positive integer; found 'many'"):
        linpred.blas.blas_threads()
    with pytest.raises(ValueError, match=r"`threads` must be >= 1"):
        linpred.blas.set_blas_threads(0)
    with pytest.raises(TypeError, match=r"`threads` must be a positive integer or None; found True"):
        linpred.blas.set_blas_threads(True)


def test_worst_case_when_lapack_selection_returns_nothing():
    # Found by the property test: a Gram matrix whose eigenvalues all sit at 1 within rounding made LAPACK's
    # selected top eigenvalue come back empty (an IndexError escaped).
    from test_analysis_properties import design
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", linpred.errors.UnstableGainWarning)
        _, plant, _, ctrl = design(0, 1, [0.3, 0.0], 0.01, "discrete", 1.0, 1.0, True)
    worst = linpred.worst_case_decay(plant, ctrl, 0.3)
    loop = linpred.lifted_loop(plant, ctrl)
    scale = np.sqrt(loop.window)
    scaled = loop.M * scale[:, None] / scale[None, :]
    reference = [np.linalg.norm(np.linalg.matrix_power(scaled, k), 2) ** 2 for k in range(worst.t.size)]
    np.testing.assert_allclose(worst.ratio, reference, rtol=1e-10)


@pytest.mark.parametrize("z, lags", [(0.3 + 0.2j, 300), (0.05, 150), (0.9j, 700), (1.2, 700)])
def test_left_eigenvector_recursion_in_blocks_equals_the_plain_one(z, lags, rng):
    h = rng.standard_normal(lags) + 0j
    plain, b = np.zeros(lags, complex), 0.0
    for i in range(lags - 1, -1, -1):
        b = (h[i] + b) / z
        plain[i] = b
    np.testing.assert_allclose(_spectrum._backward(h, z), plain, rtol=1e-12)


def test_left_eigenvector_recursion_of_several_modes_at_once_equals_each_alone(rng):
    """One block length for all rows (the smallest they need): each row is the plain recursion with its own z."""
    z = np.array([0.3 + 0.2j, 0.05, 0.9j, 1.2])
    h = rng.standard_normal((z.size, 150)) + 1j * rng.standard_normal((z.size, 150))  # 0.05^-150: still finite
    batched = _spectrum._backward(h, z)
    for row, zi in zip(range(z.size), z):
        plain, b = np.zeros(h.shape[1], complex), 0.0
        for i in range(h.shape[1] - 1, -1, -1):
            b = (h[row, i] + b) / zi
            plain[i] = b
        np.testing.assert_allclose(batched[row], plain, rtol=1e-12)


def _deep_characteristic():
    """A predictor loop with 300 lags: z^-l overflows for |z| below about 0.1."""
    sys = linpred.DelaySystem([[0.0, 1.0], [1.0, 0.0]], np.eye(2), [0.5, 1.5])
    loop = linpred.lifted_loop(sys, linpred.PredictorFeedback(sys, linpred.lqr_gain(sys, np.eye(2), np.eye(2)), 0.005))
    return loop, Characteristic(loop.characteristic_coefficients(), loop.dynamic)


def test_newton_drops_starts_where_the_characteristic_matrix_overflows_without_a_warning():
    """From |z| = 1e-6, z^-300 overflows: that start is no eigenvalue (it was taken for one, exact to rounding)."""
    loop, char = _deep_characteristic()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        found = char.newton([1e-6, 1e-3 + 1e-3j])
    assert np.all(np.isnan(found))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        z = np.linalg.eigvals(loop.M)
        top = z[np.argmax(np.abs(z))]
        assert abs(char.newton([top * (1 + 1e-6)])[0] - top) <= 1e-9 * abs(top)  # a start near a mode still converges


def test_a_count_on_a_circle_too_small_to_sample_is_undecided_without_a_warning():
    _, char = _deep_characteristic()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert char.outside_count(0.05) is None
