"""Delay margins against closed forms and an independent sweep of the spectral abscissa."""

import numpy as np
import pytest
from scipy.special import lambertw

import linpred
from linpred.analysis import margin as margin_module
from conftest import random_plant


def scalar_margin(a, k, tau):
    """x' = a x - k x(t - c tau), k > |a|: stable iff c tau < arccos(a / k) / sqrt(k^2 - a^2)."""
    return np.arccos(a / k) / np.sqrt(k ** 2 - a ** 2) / tau


@pytest.mark.parametrize("a, k, tau", [(0.0, 1.0, 1.0), (1.0, 2.0, 0.5), (-0.5, 3.0, 2.0), (0.9, 1.0, 1.0),
                                       (-0.99, 1.0, 0.3), (-1.0, 5.0, 0.1)])
def test_scalar_margin_is_the_closed_form(a, k, tau):
    sys = linpred.DelaySystem([[a]], [[1.0]], [tau])
    assert linpred.delay_margin(sys, [[-k]]) == pytest.approx(scalar_margin(a, k, tau), rel=1e-12)


def test_decoupled_loops_take_the_smaller_margin():
    """Two scalar loops in one plant: several crossings, the smallest scale wins, whatever its phase."""
    (a1, k1, D1), (a2, k2, D2) = (0.5, 1.0, 0.4), (-0.9, 4.0, 1.3)
    sys = linpred.DelaySystem(np.diag([a1, a2]), np.eye(2), [D1, D2])
    expected = min(scalar_margin(a1, k1, D1), scalar_margin(a2, k2, D2))
    assert linpred.delay_margin(sys, np.diag([-k1, -k2])) == pytest.approx(expected, rel=1e-12)
    # Incommensurate delays: the crossing is found below max_scale, so the answer is exact and silent.
    sys = linpred.DelaySystem(np.diag([a1, a2]), np.eye(2), [D1, np.sqrt(2.0)])
    expected = min(scalar_margin(a1, k1, D1), scalar_margin(a2, k2, np.sqrt(2.0)))
    assert linpred.delay_margin(sys, np.diag([-k1, -k2])) == pytest.approx(expected, rel=1e-12)


def test_brief_excursion_between_grid_points_is_found(monkeypatch):
    """a = -0.99, k = 1: the root visits the right half plane for 0.28 rad of phase; a coarse grid steps over it."""
    monkeypatch.setattr(margin_module, "POINTS_PER_RADIAN", 1 / 0.7)
    sys = linpred.DelaySystem([[-0.99]], [[1.0]], [1.0])
    assert linpred.delay_margin(sys, [[-1.0]]) == pytest.approx(scalar_margin(-0.99, 1.0, 1.0), rel=1e-12)


@pytest.mark.parametrize("delays", [[0.3, 0.7], [0.5, 0.2, 0.9], [0.25, 0.0, 0.25]],
                         ids=["m2", "m3", "zero-and-equal"])
def test_margin_agrees_with_a_sweep_of_the_spectral_abscissa(delays, rng):
    """Stable at every sampled scale below the margin, a root on the imaginary axis at it, unstable just above."""
    sys, K = random_plant(rng, 3, delays)
    c = linpred.delay_margin(sys, K)
    assert 0 < c < np.inf

    assert np.all(linpred.abscissa_sweep(sys, K, np.linspace(0.01, 0.999, 40) * c) < 0)
    at, above = linpred.abscissa_sweep(sys, K, [c, c * 1.001])
    assert abs(at) < 1e-9
    assert above > 0


def test_abscissa_sweep_is_the_lambert_w_closed_form():
    """x' = -x(t - c): the rightmost root is W_0(-c) / c (principal branch), and -1 at c = 0."""
    scales = np.array([0.0, 0.2, 1.0, np.pi / 2, 3.0])
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    expected = [-1.0] + [(lambertw(-c, 0) / c).real for c in scales[1:]]
    np.testing.assert_allclose(linpred.abscissa_sweep(sys, [[-1.0]], scales), expected, rtol=0, atol=1e-12)


def test_abscissa_sweep_bad_input():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    with pytest.raises(ValueError, match=r"`scales` must be >= 0 \(they multiply the delays\); found -0.5"):
        linpred.abscissa_sweep(sys, [[-1.0]], [1.0, -0.5])
    with pytest.raises(ValueError, match=r"`scales` must have shape \(any,\); found \(1, 2\)"):
        linpred.abscissa_sweep(sys, [[-1.0]], [[1.0, 2.0]])
    with pytest.raises(TypeError, match=r"`sys` must be a linpred.DelaySystem; found list"):
        linpred.abscissa_sweep([[0.0]], [[-1.0]], [1.0])


def test_unstable_without_delay_has_margin_zero():
    sys = linpred.DelaySystem([[1.0, 0.0], [0.0, -1.0]], [[1.0], [0.0]], [0.5])
    assert linpred.delay_margin(sys, [[-0.5, 0.0]]) == 0.0


def test_delay_independent_stability_is_infinite(recwarn):
    # Commensurate delays: one period of the phases covers every scale, so inf is exact and silent.
    sys = linpred.DelaySystem(-3 * np.eye(2), np.eye(2), [0.4, 1.0])
    assert linpred.delay_margin(sys, [[-1.0, 0.5], [0.2, -1.0]]) == np.inf
    assert not recwarn.list
    assert linpred.delay_margin(sys.with_delays([0.0, 0.0]), [[-1.0, 0.5], [0.2, -1.0]]) == np.inf


def test_incommensurate_delays_without_crossing_warn():
    sys = linpred.DelaySystem(-3 * np.eye(2), np.eye(2), [1.0, np.sqrt(2.0)])
    with pytest.warns(linpred.IncompleteAnalysisWarning, match=r"only scales up to max_scale=5 were examined"):
        assert linpred.delay_margin(sys, [[-1.0, 0.5], [0.2, -1.0]], max_scale=5.0) == np.inf


def test_bad_input_names_the_argument():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    with pytest.raises(ValueError, match=r"`max_scale` must be finite and > 0; found -1.0"):
        linpred.delay_margin(sys, [[-1.0]], max_scale=-1.0)
    with pytest.raises(ValueError, match=r"`K` must have shape \(1, 1\); found \(1, 2\)"):
        linpred.delay_margin(sys, [[-1.0, 0.0]])
