"""Characteristic roots against Lambert W, an independent root search, and other discretizations."""

import numpy as np
import pytest
from scipy.special import lambertw

import linpred
from linpred.analysis.delay_equation import roots as roots_module
from _reference import lambert_roots, random_plant


@pytest.mark.parametrize("a, b, tau, count", [
    (0.5, -2.0, 1.0, 12),   # complex rightmost pair, unstable
    (-1.0, 3.0, 0.5, 9),    # b > 0: real rightmost root, odd count cuts a pair
    (1.0, -0.2, 2.0, 10),
    (0.0, -1.0, 1.0, 15),   # x' = -x(t - 1)
    (-2.0, -0.5, 3.7, 11),  # long delay, roots crowd near the axis
])
def test_scalar_roots_are_lambert_w_branches(a, b, tau, count):
    found = linpred.characteristic_roots([[a]], [([[b]], tau)], count=count)
    expected = lambert_roots(a, b, tau, count)
    assert found.roots.shape == (count,)
    np.testing.assert_allclose(found.roots, expected, rtol=0, atol=1e-10)
    assert found.residuals.max() < 1e-13


def test_residuals_are_relative_backward_errors(rng):
    A0 = rng.standard_normal((3, 3))
    terms = [(rng.standard_normal((3, 3)), 0.4), (rng.standard_normal((3, 3)), 1.1)]
    found = linpred.characteristic_roots(A0, terms, count=8)
    for s, residual in zip(found.roots, found.residuals):
        M = s * np.eye(3) - A0 - sum(Ak * np.exp(-s * tau) for Ak, tau in terms)
        scale = abs(s) + np.linalg.norm(A0, 2) + sum(np.linalg.norm(Ak, 2) * abs(np.exp(-s * tau)) for Ak, tau in terms)
        assert residual == pytest.approx(np.linalg.svd(M, compute_uv=False)[-1] / scale, rel=1e-6, abs=1e-17)
        assert residual < 1e-13


def independent_roots(A0, terms, box, spacing=0.25):
    """Every root in a box of the complex plane: secant iterations on det M(s) from a grid of starts."""
    n = A0.shape[0]

    def det(s):
        return np.linalg.det(s[:, None, None] * np.eye(n) - A0
                             - sum(Ak * np.exp(-s * tau)[:, None, None] for Ak, tau in terms))

    (re_lo, re_hi), (im_lo, im_hi) = box
    x, y = np.meshgrid(np.arange(re_lo, re_hi + spacing, spacing), np.arange(im_lo, im_hi + spacing, spacing))
    s0 = (x + 1j * y).ravel()
    s1 = s0 + 1e-3
    f0, f1 = det(s0), det(s1)
    with np.errstate(all="ignore"):
        for _ in range(60):
            step = np.where(f1 == f0, 0.0, f1 * (s1 - s0) / (f1 - f0))
            s0, s1 = s1, s1 - step
            ok = np.isfinite(s1) & (np.abs(s1) < 1e3)
            s0, s1, f0 = s0[ok], s1[ok], f1[ok]
            f1 = det(s1)
    scale = np.abs(s1) ** n + 1.0
    inside = (re_lo <= s1.real) & (s1.real <= re_hi) & (im_lo <= s1.imag) & (s1.imag <= im_hi) \
        & (np.abs(f1) < 1e-11 * scale)
    found = []
    for s in s1[inside]:
        if all(abs(s - f) > 1e-7 for f in found):
            found.append(s)
    return np.array(found)


def test_matrix_roots_match_an_independent_root_search(rng):
    """Every root to the right of the tenth one is found, and nothing else."""
    sys, K = random_plant(rng, 3, [0.4, 0.9])
    A0, terms = sys.A, [(np.outer(sys.B[:, i], K[i]), d) for i, d in enumerate(sys.delays)]
    found = linpred.characteristic_roots(A0, terms, count=10)
    r = found.roots[-1].real
    height = np.abs(found.roots.imag).max() + 3.0
    search = independent_roots(A0, terms, ((r - 1e-9, found.abscissa + 1.0), (-height, height)))
    # The box reaches Re = r: the independent search may also see the rest of a pair cut by `count`.
    assert len(search) >= 10
    for s in search:
        assert np.min(np.abs(found.roots - s)) < 1e-9 or abs(s.real - r) < 1e-9, s
    for s in found.roots:
        assert np.min(np.abs(search - s)) < 1e-8


def test_other_discretization_sizes_give_the_same_roots(rng):
    A0 = rng.standard_normal((4, 4)) * 0.5
    terms = [(rng.standard_normal((4, 4)), tau) for tau in (0.3, 0.7, 1.2)]
    automatic = linpred.characteristic_roots(A0, terms, count=10)
    for N in (automatic.discretization + 25, 2 * automatic.discretization):
        fixed = linpred.characteristic_roots(A0, terms, count=10, N=N)
        assert fixed.discretization == N
        np.testing.assert_allclose(fixed.roots, automatic.roots, rtol=1e-10, atol=1e-10)


def _root_bound_size(A0, terms, x):
    """The collocation size the root bound asks for right of ``x``: ``ceil(tau R(x)) + 11``, tau the longest delay.

    ``R(x) = ||A0|| + sum_k ||A_k|| e^{-x tau_k}`` bounds ``|s|`` for every root with ``Re s >= x``; this was
    the automatic rule before it started small and grew until the completeness check passed.
    """
    tau = max(t for _, t in terms)
    bound = np.linalg.norm(A0, 2) + sum(np.linalg.norm(Ak, 2) * np.exp(-x * t) for Ak, t in terms)
    return int(np.ceil(tau * bound)) + 11


def _plants():
    rng = np.random.default_rng(4)
    A, B = rng.standard_normal((4, 4)) * 0.5, rng.standard_normal((4, 3))
    sys = linpred.DelaySystem(A, B, [0.3, 0.7, 1.2])
    K = linpred.lqr_gain(sys, np.eye(4), np.eye(3))
    for gain in (K, 3 * K):  # the benchmark plant, and a gain that pushes its roots right and out
        yield sys.A, [(np.outer(sys.B[:, i], gain[i]), d) for i, d in enumerate(sys.delays)]
    for a, b, tau, _ in [(0.5, -2.0, 1.0, 0), (-2.0, -0.5, 3.7, 0), (0.0, -1e-4, 1.0, 0)]:
        yield np.array([[a]]), [(np.array([[b]]), tau)]


@pytest.mark.parametrize("count", [2, 3, 10])
def test_the_small_automatic_size_finds_the_roots_of_the_root_bound_size(count):
    """Same roots and certified edge as the (larger) size the root bound asks for, from a smaller size."""
    for k, (A0, terms) in enumerate(_plants()):
        automatic = linpred.characteristic_roots(A0, terms, count=count)
        N = _root_bound_size(A0, terms, automatic.complete_right_of)
        if k < 2:  # the matrix plants: the bound asks for far more (on scalar ones the first size can be larger)
            assert 2 * automatic.discretization < N
        N = max(N, automatic.discretization)
        bound = linpred.characteristic_roots(A0, terms, count=count, N=N)
        np.testing.assert_allclose(automatic.roots, bound.roots, rtol=1e-12, atol=1e-12)
        assert automatic.complete_right_of == pytest.approx(bound.complete_right_of, rel=1e-9)


def test_the_size_grows_until_the_completeness_check_passes(monkeypatch):
    """Decoupled oscillators ``x' = (a +- i w) x + b x(t - 1)``: roots near +-30i, beyond the first small size."""
    sizes = []
    real_pass = roots_module._pass

    def spy(eq, N, count, values):
        sizes.append(N)
        return real_pass(eq, N, count, values)

    monkeypatch.setattr(roots_module, "_pass", spy)
    a, w, b, count = -0.1, 30.0, 0.5, 10
    found = linpred.characteristic_roots([[a, w], [-w, a]], [(b * np.eye(2), 1.0)], count=count)
    assert len(sizes) >= 2 and sizes == sorted(sizes) and found.discretization == sizes[-1]
    expected = np.concatenate([lambert_roots(a + 1j * w, b, 1.0, count), lambert_roots(a - 1j * w, b, 1.0, count)])
    expected = expected[np.lexsort((-expected.imag, -expected.real))][:count]
    np.testing.assert_allclose(found.roots, expected, rtol=0, atol=1e-10)
    assert found.complete_right_of < found.roots[-1].real


def test_zero_and_equal_delays_fold_and_merge(rng):
    A0, A1, A2, A3 = (rng.standard_normal((2, 2)) for _ in range(4))
    split = linpred.characteristic_roots(A0, [(A1, 0.0), (A2, 0.5), (A3, 0.5)], count=6)
    merged = linpred.characteristic_roots(A0 + A1, [(A2 + A3, 0.5)], count=6)
    np.testing.assert_allclose(split.roots, merged.roots, rtol=1e-12, atol=1e-12)


def test_without_delay_the_roots_are_the_eigenvalues(rng):
    A0 = rng.standard_normal((4, 4))
    found = linpred.characteristic_roots(A0, [(np.eye(4), 0.0)], count=10)
    expected = np.linalg.eigvals(A0 + np.eye(4))
    assert found.discretization == 0 and found.roots.size == 4
    np.testing.assert_allclose(np.sort_complex(found.roots), np.sort_complex(expected), rtol=1e-12)
    assert linpred.spectral_abscissa(A0) == pytest.approx(np.linalg.eigvals(A0).real.max(), rel=1e-12)


def test_repeated_roots_are_listed_with_multiplicity():
    """Two identical decoupled loops: every Lambert root twice."""
    a, b, tau = 0.5, -2.0, 1.0
    found = linpred.characteristic_roots(np.diag([a, a]), [(np.diag([b, b]), tau)], count=8)
    expected = np.repeat(lambert_roots(a, b, tau, 4), 2)
    np.testing.assert_allclose(found.roots, expected[np.lexsort((-expected.imag, -expected.real))], atol=1e-10)


def test_uncompensated_roots_are_those_of_the_delayed_loop(rng):
    sys, K = random_plant(rng, 3, [0.2, 0.0, 0.2])  # a zero delay and two equal ones
    found = linpred.uncompensated_roots(sys, K, count=6)
    A0 = sys.A + np.outer(sys.B[:, 1], K[1])
    delayed = np.outer(sys.B[:, 0], K[0]) + np.outer(sys.B[:, 2], K[2])
    np.testing.assert_allclose(found.roots, linpred.characteristic_roots(A0, [(delayed, 0.2)], count=6).roots,
                               rtol=1e-12, atol=1e-12)
    small = linpred.uncompensated_roots(sys.with_delays([1e-6, 0.0, 1e-6]), K, count=1)
    assert small.abscissa == pytest.approx(np.linalg.eigvals(sys.A + sys.B @ K).real.max(), abs=1e-4)


def test_cap_on_the_discretization_warns(monkeypatch):
    monkeypatch.setattr(roots_module, "MAX_ORDER", 40)
    with pytest.warns(linpred.errors.IncompleteAnalysisWarning,
                      match=r"the cap N = 39 \(matrix order 40\) was reached before the completeness check passed"):
        found = linpred.characteristic_roots([[0.5]], [([[-2.0]], 1.0)], count=30)
    assert found.discretization == 39


@pytest.mark.parametrize("args, kwargs, error, match", [
    (([[1.0]], [([[1.0]], -0.5)]), {}, ValueError, r"`terms\[0\]\[1\]` must be finite and >= 0; found -0.5"),
    (([[1.0]], [([[1.0]], np.inf)]), {}, ValueError, r"`terms\[0\]\[1\]` must be finite and >= 0; found inf"),
    (([[1.0]], [([[1.0]], 0.5), ([[1.0]], np.nan)]), {}, ValueError, r"`terms\[1\]\[1\]` must be finite"),
    ((np.eye(2), [(np.eye(3), 0.5)]), {}, ValueError, r"`terms\[0\]\[0\]` must have shape \(2, 2\); found \(3, 3\)"),
    ((np.eye(2), [np.eye(2)]), {}, ValueError, r"`terms\[0\]` must be a pair \(A_k, tau_k\)"),
    ((np.ones((2, 3)), []), {}, ValueError, r"`A0` must have shape"),
    (([[1.0]], [([[np.nan]], 1.0)]), {}, ValueError, r"`terms\[0\]\[0\]` must be finite"),
    (([[1.0]], [([[1.0]], 1.0)]), {"count": 0}, ValueError, r"`count` must be a positive integer; found 0"),
    (([[1.0]], [([[1.0]], 1.0)]), {"count": 2.5}, TypeError, r"`count` must be a positive integer; found 2.5"),
    (([[1.0]], [([[1.0]], 1.0)]), {"count": True}, TypeError, r"`count` must be a positive integer; found True"),
    (([[1.0]], [([[1.0]], 1.0)]), {"N": 1}, ValueError, r"`N` must be None \(automatic\) or an integer >= 2"),
    (([[1.0]], [([[1.0]], 1.0)]), {"N": 20.0}, TypeError, r"`N` must be None \(automatic\) or an integer >= 2"),
    ((np.eye(500), [(np.eye(500), 1.0)]), {}, ValueError, r"order n \(N \+ 1\) = 500 x 13 = 6500, above 5000"),
    ((np.eye(2), [(np.eye(2), 1.0)]), {"N": 3000}, ValueError, r"above 5000.*Pass a smaller `N`"),
    (([[1.0]], 5), {}, TypeError, r"`terms` must be a sequence of pairs"),
])
def test_bad_input_names_the_argument(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        linpred.characteristic_roots(*args, **kwargs)


def test_uncompensated_roots_checks_the_gain():
    sys = linpred.DelaySystem(np.eye(2), np.eye(2)[:, :1], [0.5])
    with pytest.raises(ValueError, match=r"`gain_or_controller` must have shape \(1, 2\); found \(2, 1\).*u = K x"):
        linpred.uncompensated_roots(sys, [[1.0], [2.0]])
    with pytest.raises(TypeError, match=r"uncompensated_roots: `plant` must be a linpred.DelaySystem; found ndarray"):
        linpred.uncompensated_roots(np.eye(2), [[1.0, 2.0]])


def test_a_fixed_small_size_returns_only_the_roots_it_resolves():
    with pytest.warns(linpred.errors.IncompleteAnalysisWarning, match=r"only \d of the 10 roots asked for were found"):
        found = linpred.characteristic_roots([[0.5]], [([[-2.0]], 1.0)], count=10, N=3)
    assert 0 < found.roots.size < 10 and found.discretization == 3
    np.testing.assert_allclose(found.roots, lambert_roots(0.5, -2.0, 1.0, found.roots.size), atol=1e-10)


@pytest.mark.parametrize("a, b, tau, count", [
    (0.0, -1.0, 1.0, 3),     # used to repeat the first pair (a far start converging to its conjugate)
    (0.0, -1e-4, 1.0, 4),    # used to skip the third root (spurious far eigenvalues crowded out the starts)
    (-1.0, -1.0, 1e-6, 6),   # tiny delay: roots near -1.7e7, found in units of the delay
    (-0.1, -0.05, 50.0, 6),  # long delay
])
def test_reported_cases_are_the_rightmost_roots_each_once(a, b, tau, count):
    found = linpred.characteristic_roots([[a]], [([[b]], tau)], count=count)
    expected = lambert_roots(a, b, tau, count)
    np.testing.assert_allclose(found.roots, expected, rtol=1e-10)
    assert found.complete_right_of < found.roots[-1].real


def test_a_zero_delayed_term_is_dropped(rng):
    """uncompensated_roots with K = 0 is the open loop: the n eigenvalues of A, at once."""
    sys, K = random_plant(rng, 3, [0.5, 1.0])
    found = linpred.uncompensated_roots(sys, np.zeros_like(K), count=5)
    assert found.discretization == 0 and found.complete_right_of == -np.inf
    np.testing.assert_allclose(np.sort_complex(found.roots), np.sort_complex(np.linalg.eigvals(sys.A)), rtol=1e-12)


def test_double_root_is_listed_twice_and_verified():
    """x' = a x + b x(t - 1) with the real roots merged: b = -e^{a - 1} gives a double root at a - 1."""
    a = 0.3
    found = linpred.characteristic_roots([[a]], [([[-np.exp(a - 1)]], 1.0)], count=4)
    np.testing.assert_allclose(found.roots[:2].real, a - 1, rtol=1e-6)
    assert abs(found.roots[0] - found.roots[1]) < 1e-6 < abs(found.roots[2] - found.roots[0])
    s = found.roots[2:]  # Lambert W is on its branch cut here: check the equation itself
    np.testing.assert_allclose(s - a + np.exp(a - 1) * np.exp(-s), 0, atol=1e-12)
    assert s[0] == s[1].conjugate() and s[0].imag > 0
    assert np.isfinite(found.complete_right_of)


def test_roots_behave_as_an_array():
    found = linpred.characteristic_roots([[0.0]], [([[-1.0]], 1.0)], count=4)
    array = np.asarray(found)
    assert array.dtype == complex and array.shape == (4,)
    np.testing.assert_array_equal(array, found.roots)
    assert found[0] == found.roots[0] and len(found) == 4 and list(found) == list(found.roots)
    np.testing.assert_array_equal(np.array(found, dtype=complex, copy=True), found.roots)
    assert np.asarray(found, dtype=np.complex64).dtype == np.complex64
    assert "4 rightmost characteristic roots" in found.summary and "Verified" in found.summary


def test_a_skipped_root_is_reported(monkeypatch):
    """Make the multiplicity check drop a root: the argument principle notices the gap and warns."""
    real = roots_module.distinct_roots

    def lossy(eq, values, *needed):
        distinct, confirmed = real(eq, values, *needed)
        return distinct[:1] + distinct[2:], confirmed

    monkeypatch.setattr(roots_module, "distinct_roots", lossy)
    with pytest.warns(linpred.errors.IncompleteAnalysisWarning, match=r"argument principle counts \d+ roots"):
        found = linpred.characteristic_roots([[0.0]], [([[-1.0]], 1.0)], count=3)
    assert np.isnan(found.complete_right_of)


def test_zero_dimensional_integer_count_is_accepted():
    terms = [([[-1.0]], 1.0)]
    np.testing.assert_array_equal(linpred.characteristic_roots([[0.0]], terms, count=np.array(3)).roots,
                                  linpred.characteristic_roots([[0.0]], terms, count=3).roots)


def test_absurd_delay_is_refused_at_once():
    """x' = -x(t - 1e300): e^{-s tau} must cancel 1e300; refused in the checks, not after seconds of passes."""
    with pytest.raises(ValueError, match=r"the delayed term 0 times the longest delay has norm \|\|A_k\|\| tau_max = "
                                         r"1e\+300, above 1e\+12.*Check the time unit of the delays"):
        linpred.characteristic_roots([[0.0]], [([[-1.0]], 1e300)], count=3)


def test_largest_accepted_scaled_norm_is_still_right():
    tau = 1e12   # ||A_1|| tau_max at the limit
    found = linpred.characteristic_roots([[0.0]], [([[-1.0]], tau)], count=3)
    expected = [lambertw(-tau, k) / tau for k in (0, -1, 1)]
    np.testing.assert_allclose(found.roots, expected, rtol=1e-9)
