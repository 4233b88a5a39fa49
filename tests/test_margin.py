"""Delay margins against closed forms and an independent sweep of the spectral abscissa."""

import re

import numpy as np
import pytest
from scipy.special import lambertw

import linpred
from linpred.analysis.delay_equation import margin as margin_module
from linpred.errors import IncompleteAnalysisWarning
from _reference import random_plant, scalar_delay_margin


@pytest.mark.parametrize("a, k, tau", [(0.0, 1.0, 1.0), (1.0, 2.0, 0.5), (-0.5, 3.0, 2.0), (0.9, 1.0, 1.0),
                                       (-0.99, 1.0, 0.3), (-1.0, 5.0, 0.1)])
def test_scalar_margin_is_the_closed_form(a, k, tau):
    sys = linpred.DelaySystem([[a]], [[1.0]], [tau])
    assert float(linpred.delay_margin(sys, [[-k]])) == pytest.approx(scalar_delay_margin(a, k, tau), rel=1e-12)


def test_decoupled_loops_take_the_smaller_margin():
    """Two scalar loops in one plant: several crossings, the smallest scale wins, whatever its phase."""
    (a1, k1, D1), (a2, k2, D2) = (0.5, 1.0, 0.4), (-0.9, 4.0, 1.3)
    sys = linpred.DelaySystem(np.diag([a1, a2]), np.eye(2), [D1, D2])
    expected = min(scalar_delay_margin(a1, k1, D1), scalar_delay_margin(a2, k2, D2))
    assert float(linpred.delay_margin(sys, np.diag([-k1, -k2]))) == pytest.approx(expected, rel=1e-12)
    # Incommensurate delays: the scan passes Omega times the crossing's scale, so the answer is exact and silent.
    sys = linpred.DelaySystem(np.diag([a1, a2]), np.eye(2), [D1, np.sqrt(2.0)])
    expected = min(scalar_delay_margin(a1, k1, D1), scalar_delay_margin(a2, k2, np.sqrt(2.0)))
    assert float(linpred.delay_margin(sys, np.diag([-k1, -k2]))) == pytest.approx(expected, rel=1e-12)


def test_brief_excursion_between_grid_points_is_found(monkeypatch):
    """a = -0.99, k = 1: the root visits the right half plane for 0.28 rad of phase; a coarse grid steps over it."""
    monkeypatch.setattr(margin_module, "POINTS_PER_RADIAN", 1 / 0.7)
    sys = linpred.DelaySystem([[-0.99]], [[1.0]], [1.0])
    assert float(linpred.delay_margin(sys, [[-1.0]])) == pytest.approx(scalar_delay_margin(-0.99, 1.0, 1.0), rel=1e-12)


@pytest.mark.parametrize("delays", [[0.3, 0.7], [0.5, 0.2, 0.9], [0.25, 0.0, 0.25]],
                         ids=["m2", "m3", "zero-and-equal"])
def test_margin_agrees_with_a_sweep_of_the_spectral_abscissa(delays, rng):
    """Stable at every sampled scale below the margin, a root on the imaginary axis at it, unstable just above."""
    sys, K = random_plant(rng, 3, delays)
    c = float(linpred.delay_margin(sys, K))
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
    with pytest.raises(TypeError, match=r"abscissa_sweep: `plant` must be a linpred.DelaySystem; found list"):
        linpred.abscissa_sweep([[0.0]], [[-1.0]], [1.0])


def test_unstable_without_delay_has_margin_zero():
    sys = linpred.DelaySystem([[1.0, 0.0], [0.0, -1.0]], [[1.0], [0.0]], [0.5])
    assert float(linpred.delay_margin(sys, [[-0.5, 0.0]])) == 0.0


def test_delay_independent_stability_is_infinite(recwarn):
    # Commensurate delays: one period of the phases covers every scale, so inf is exact and silent.
    sys = linpred.DelaySystem(-3 * np.eye(2), np.eye(2), [0.4, 1.0])
    assert float(linpred.delay_margin(sys, [[-1.0, 0.5], [0.2, -1.0]])) == np.inf
    assert not recwarn.list
    assert float(linpred.delay_margin(sys.with_delays([0.0, 0.0]), [[-1.0, 0.5], [0.2, -1.0]])) == np.inf


def test_incommensurate_delays_without_crossing_warn():
    sys = linpred.DelaySystem(-3 * np.eye(2), np.eye(2), [1.0, np.sqrt(2.0)])
    with pytest.warns(IncompleteAnalysisWarning, match=r"not commensurate; the scan stopped at .*scale 5, "
                                                               r"and no crossing was found"):
        result = linpred.delay_margin(sys, [[-1.0, 0.5], [0.2, -1.0]], max_scale=5.0)
    assert float(result) == np.inf and not result.complete and result.examined_scale == pytest.approx(5.0)
    assert "INCOMPLETE: scales above 5 were not all examined" in result.summary


def test_bad_input_names_the_argument():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    with pytest.raises(ValueError, match=r"`max_scale` must be finite and > 0; found -1.0"):
        linpred.delay_margin(sys, [[-1.0]], max_scale=-1.0)
    with pytest.raises(TypeError, match=r"`max_scale` must be a real number; found '10' of type str"):
        linpred.delay_margin(sys, [[-1.0]], max_scale="10")
    with pytest.raises(ValueError, match=r"`gain_or_controller` must have shape \(1, 1\); found \(1, 2\)"):
        linpred.delay_margin(sys, [[-1.0, 0.0]])


@pytest.mark.parametrize("a, k, tau", [(0.0, 1.0, 0.001), (0.5, 1.0, 1e-4), (-0.5, 2.0, 1e3)])
def test_a_single_delay_of_any_size_is_commensurate(a, k, tau, recwarn):
    """x' = u(t - 0.001), u = -x used to give inf with a warning: the true margin is 1000 pi / 2."""
    result = linpred.delay_margin(linpred.DelaySystem([[a]], [[1.0]], [tau]), [[-k]])
    assert float(result) == pytest.approx(scalar_delay_margin(a, k, tau), rel=1e-12)
    assert result.frequency == pytest.approx(np.sqrt(k ** 2 - a ** 2), rel=1e-10)
    np.testing.assert_allclose(result.critical_delays, [float(result) * tau], rtol=1e-15)
    assert result.complete and not recwarn.list


@pytest.mark.parametrize("D", [[0.1, 0.3], [1e-4, 1.0], [1e-3, 0.7, 2.9, 0.05], [0.2, np.sqrt(2.0), np.pi]],
                         ids=["float-thirds", "magnitudes", "four", "incommensurate"])
def test_decoupled_scalar_loops_any_delays(D, recwarn):
    """n = m decoupled loops: the margin is the smallest closed-form margin, silently and completely."""
    m = len(D)
    rng = np.random.default_rng(len(D))
    a = rng.uniform(-0.9, 0.9, m)
    k = rng.uniform(1.0, 3.0, m)
    result = linpred.delay_margin(linpred.DelaySystem(np.diag(a), np.eye(m), D), -np.diag(k))
    expected = min(scalar_delay_margin(a_i, k_i, d) for a_i, k_i, d in zip(a, k, D))
    assert float(result) == pytest.approx(expected, rel=1e-10)
    assert result.complete and not recwarn.list


@pytest.mark.slow
def test_ten_states_agree_with_the_abscissa_sweep(rng):
    sys, K = random_plant(rng, 10, [0.05, 0.12])
    result = linpred.delay_margin(sys, K)
    c = float(result)
    assert result.complete and 0 < c < np.inf
    below, at, above = linpred.abscissa_sweep(sys, K, [0.99 * c, c, 1.01 * c])
    assert below < 0 < above and abs(at) < 1e-8
    roots = linpred.uncompensated_roots(sys.with_delays(c * sys.delays), K, count=4)
    assert np.min(np.abs(roots.roots - 1j * result.frequency)) < 1e-8


def test_marginal_gain_has_margin_zero():
    """A + B K with eigenvalues +-i: not exponentially stable at c = 0, so no scale is safe."""
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    result = linpred.delay_margin(sys, [[-1.0, 0.0]])
    assert float(result) == 0.0 and result.complete and "not Hurwitz" in result.summary


def test_result_converts_and_describes_itself():
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [2.0])
    result = linpred.delay_margin(sys, [[-1.0]])
    assert f"{result:.4f}" == f"{np.pi / 4:.4f}" and float(result) == pytest.approx(np.pi / 4, rel=1e-12)
    assert result.critical_delays == pytest.approx([np.pi / 2], rel=1e-12)
    assert result.phase_range[0] == 0 and result.phase_range[1] >= result.margin * result.frequency
    assert "delay margin 0.7854" in result.summary and "omega = 1 rad/s" in result.summary
    assert "DelayMargin(margin=0.785398" in repr(result)


def test_a_controllers_gain_is_read_and_the_critical_delays_are_stated():
    """x' = -2 x(t - c 0.5): margin pi / 2 (critical delay pi / 4 s), the same from K, a predictor or a nominal law."""
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.5])
    results = [linpred.delay_margin(plant, gain) for gain in
               ([[-2.0]], linpred.PredictorFeedback(plant, [[-2.0]], dt=0.1), linpred.NominalFeedback([[-2.0]]))]
    assert results[0] == results[1] == results[2]
    assert float(results[0]) == pytest.approx(np.pi / 2, rel=1e-12)
    np.testing.assert_allclose(results[0].critical_delays, [np.pi / 4], rtol=1e-12)
    assert "up to the critical delays 0.7854 s (nominal 0.5 s)" in results[0].summary
    assert repr(results[0]) == "DelayMargin(margin=1.5708, critical_delays=[0.7854] s, frequency=2, complete=True)"
    scales = [0.5, 1.0]
    np.testing.assert_array_equal(linpred.abscissa_sweep(plant, linpred.NominalFeedback([[-2.0]]), scales),
                                  linpred.abscissa_sweep(plant, [[-2.0]], scales))


def test_a_sign_flipped_gain_is_named_when_the_margin_is_zero():
    import control

    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    plant = linpred.DelaySystem(A, B, [0.3])
    K = control.place(A, B, [-1.0, -2.0])  # u = -K x
    result = linpred.delay_margin(plant, K)
    assert float(result) == 0.0 and result.complete
    assert "A + B K is not Hurwitz" in result.summary and "Pass -K" in result.summary
    assert "Complete:" not in result.summary  # nothing was scanned
    assert float(linpred.delay_margin(plant, -K)) > 0
    unstable = linpred.delay_margin(linpred.DelaySystem([[1.0]], [[1.0]], [0.3]), [[-0.5]])  # -K is no better
    assert float(unstable) == 0.0 and "Pass -K" not in unstable.summary


class _Law:
    """A user's controller without a gain (a static law it computes some other way)."""
    dt, m, history_length = 0.1, 1, 0

    def control(self, t, x, history):
        return -x


def test_controllers_without_a_gain_are_refused_by_name():
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.5])
    for call in (linpred.delay_margin, linpred.uncompensated_roots, linpred.decay_certificate,
                 lambda p, c: linpred.abscissa_sweep(p, c, [1.0])):
        with pytest.raises(TypeError, match=r"`gain_or_controller` must be a gain K of shape \(1, 1\) or a linear "
                                            r"controller with a `gain` attribute \(u = K x\); "
                                            r"found a _Law without one"):
            call(plant, _Law())
    with pytest.raises(TypeError, match=r"`gain_or_controller` must be a numeric array; found str"):
        linpred.delay_margin(plant, "-1")
    with pytest.raises(ValueError, match=r"`gain_or_controller` is a PredictorFeedback with a gain of shape \(1, 2\)"):
        other = linpred.DelaySystem(-np.eye(2), [[1.0], [1.0]], [0.5])
        linpred.delay_margin(plant, linpred.PredictorFeedback(other, [[-1.0, -1.0]], dt=0.1))


def test_a_scan_of_hours_is_refused_and_a_marginal_design_is_named():
    sys = linpred.DelaySystem(-3 * np.eye(2), np.eye(2), [1.0, np.sqrt(2.0)])
    with pytest.raises(ValueError, match=r"`max_scale` = 1e\+09 asks for a scan of 1.16e\+09 turns .*Pass "
                                         r"max_scale <= 1.729e\+04"):
        linpred.delay_margin(sys, [[-1.0, 0.5], [0.2, -1.0]], max_scale=1e9)
    marginal = linpred.delay_margin(linpred.DelaySystem([[1.0]], [[1.0]], [1.0]), [[-1.0 - 1e-13]])
    assert float(marginal) == 0.0 and re.search(r"spectral abscissa -\S+e-14, 0 to rounding", marginal.summary)
