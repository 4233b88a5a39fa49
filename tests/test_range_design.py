"""robust_gain for a stated delay range (proved on all of it), the capped margin's upper edge, the effort bound."""

import warnings

import numpy as np
import pytest

import linpred
from linpred.analysis.sampled.stability import Engine
from linpred.design.ranged import RangeDesign
from linpred.design.robust import robust_gain
from linpred.errors import DesignAccuracyWarning, DesignInfeasibleError
from linpred.exact.edges import certify_box


def _integrator():
    return linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])


def _two_inputs():
    return linpred.DelaySystem([[0.0, 1.0], [1.0, 0.0]], np.eye(2), [0.2, 0.4])


def _three_state():
    rng = np.random.default_rng(1)
    return linpred.DelaySystem(rng.standard_normal((3, 3)) * 0.7, rng.standard_normal((3, 2)), [0.2, 0.6])


CASES = {  # plant, dt, decay, range of common factors
    "double-integrator": (_integrator, 0.1, 2.0, (0.7, 1.3)),
    "two-inputs": (_two_inputs, 0.1, 2.0, (0.5, 3.0)),
    "three-state": (_three_state, 0.1, 1.0, (0.6, 1.6)),
}


def _stable(sys, K, dt, factor):
    ctrl = linpred.PredictorFeedback(sys, K, dt)
    return linpred.loop_stability(sys.with_delays(sys.delays * factor), ctrl, count=1).spectral_radius < 1


def _dense(low, high):
    """Factors of [low, high]: spacing 1e-4 within 0.01 of each end, 0.005 between."""
    return np.unique(np.concatenate([np.linspace(low, low + 0.01, 101), np.arange(low, high, 0.005),
                                     np.linspace(high - 0.01, high, 101)]))


def _held(sys, K, dt, limit):
    """The certified common factors of mismatch_margin, from 0 to 1 + limit."""
    margin = linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, dt), limit=limit)
    assert margin.certified
    return 1 + margin.lower, 1 + margin.upper


def _starts(sys, decay):
    place = linpred.place_gain(sys, -decay * (1 + 0.5 * np.arange(sys.n)))
    lqr = linpred.lqr_gain((sys.A + decay * np.eye(sys.n), sys.B), np.eye(sys.n), np.eye(sys.m))
    return {"place": place, "lqr": lqr}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_a_range_design_is_stable_on_the_whole_range_and_holds_what_placement_and_lqr_do_not(name):
    make, dt, decay, (low, high) = CASES[name]
    sys = make()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DesignAccuracyWarning)
        design = robust_gain(sys, dt, delay_range=(low, high), decay=decay)
    # The three-state plant's ascent still improves when its budget ends: said in the result and warned.
    assert design.converged or ("evaluation budget ran out" in design.message
                                and any(w.category is DesignAccuracyWarning for w in caught))
    assert isinstance(design, RangeDesign) and design.certified and design.objective == "rate"
    assert np.linalg.eigvals(sys.A + sys.B @ design.K).real.max() <= -decay
    assert design.achieved_decay >= decay
    assert all(_stable(sys, design.K, dt, f) for f in _dense(low, high)), design.summary
    assert design.held[0] <= low and design.held[1] >= high
    assert 0 < design.worst_rate <= min(-np.log(linpred.loop_stability(sys.with_delays(sys.delays * f),
                                                                        design.controller(), count=1)
                                                .spectral_radius) / dt for f in (low, 1.0, high)) + 1e-12
    for start, K in _starts(sys, decay).items():  # at the same decay their proved range misses part of it
        lower, upper = _held(sys, K, dt, high - 1)
        assert lower > low or upper < high, (start, lower, upper)


@pytest.mark.slow
def test_without_a_decay_the_nominal_decay_is_maximized_and_beats_placement_at_that_decay():
    sys, dt, (low, high) = _integrator(), 0.1, (0.7, 1.3)
    design = robust_gain(sys, dt, delay_range=(low, high))
    assert design.objective == "decay" and design.decay is None and design.certified
    assert design.achieved_decay >= 2.0  # a gain at decay 2 holds it (the range design at decay 2 finds one)
    assert all(_stable(sys, design.K, dt, f) for f in _dense(low, high))
    for start, K in _starts(sys, design.achieved_decay).items():
        lower, upper = _held(sys, K, dt, high - 1)
        assert lower > low or upper < high, (start, lower, upper)
    assert "nominal decay" in design.summary and "SAMPLED, not certified" in design.summary


@pytest.mark.slow
def test_a_capped_margin_reports_its_upper_edge_past_twice_the_delays():
    sys, dt = _two_inputs(), 0.1
    design = robust_gain(sys, dt, decay=2.0)
    assert design.margin == 1.0 and design.upper_edge > 1.0
    edge = 1 + design.upper_edge
    assert all(_stable(sys, design.K, dt, f) for f in np.linspace(edge - 1e-2, edge - 1e-4, 50))
    assert not _stable(sys, design.K, dt, edge + 1e-4)
    assert f"{edge:.6g} times the model's" in design.summary


@pytest.mark.slow
def test_an_uncapped_margin_has_no_upper_edge():
    design = robust_gain(_integrator(), 0.1, decay=2.0)
    assert design.margin < 1 and np.isnan(design.upper_edge)


@pytest.mark.slow
def test_the_gain_norm_bound_is_kept_and_its_price_stated():
    sys, dt = _three_state(), 0.1
    free = robust_gain(sys, dt, decay=1.0)  # margin 1 at ||K||_2 = 6.0, from a start of norm 4.1
    bound = 0.5 * (free.gain_norm + free.start_gain_norm)
    design = robust_gain(sys, dt, decay=1.0, max_gain_norm=bound)
    assert design.gain_norm <= bound < free.gain_norm and design.max_gain_norm == bound
    assert design.achieved_decay >= 1.0 and design.margin <= free.margin
    assert f"(bound {bound:.4g})" in design.summary and "peak input of a unit state step" in design.summary
    # The peak input, independently: the simulated loop from each unit initial state.
    peak = max(np.abs(linpred.simulate(sys, design.controller(), np.eye(3)[j], T=30.0).u).max() for j in range(3))
    assert design.peak_input == pytest.approx(peak, rel=1e-9)


@pytest.mark.slow
def test_a_gain_norm_no_gain_at_the_decay_keeps_is_refused():
    with pytest.raises(DesignInfeasibleError, match=r"no gain found at `decay` = 2 keeps \|\|K\|\|_2 <= "
                                                     r"`max_gain_norm` = 5; the smallest norm found is 5\.6"):
        robust_gain(_integrator(), 0.1, decay=2.0, max_gain_norm=5.0)


def test_a_range_no_gain_holds_at_the_decay_is_refused_naming_the_best_range():
    # A scalar plant: the decay fixes the gain (K <= -3), and its proved range ends at 2.23.
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    with pytest.raises(DesignInfeasibleError, match=r"no gain found at `decay` = 2 is stable for every delay by a "
                                                     r"factor in \[0\.5, 2\.6\].*common factors in \[0, 2\.23"):
        robust_gain(sys, 0.05, delay_range=(0.5, 2.6), decay=2.0)


@pytest.mark.slow
def test_a_box_of_per_channel_delays_is_proved_on_the_whole_box():
    sys, dt = _two_inputs(), 0.1
    box = np.array([[0.1, 0.4], [0.2, 0.9]])
    design = robust_gain(sys, dt, delay_range=box, decay=2.0)
    assert design.certified and design.factors is None and "whole box" in design.summary
    ctrl = design.controller()
    for d0 in np.linspace(0.1, 0.4, 13):
        for d1 in np.linspace(0.2, 0.9, 15):
            assert linpred.loop_stability(sys.with_delays([d0, d1]), ctrl, count=1).spectral_radius < 1


def test_the_box_certificate_stops_at_an_unstable_plant():
    sys, dt = _integrator(), 0.1
    ctrl = linpred.PredictorFeedback(sys, linpred.place_gain(sys, [-2.0, -3.0]), dt)  # holds factors 0.81 to 1.19
    engine = Engine(ctrl)
    held = certify_box(engine, sys, np.array([0.45]), np.array([0.55]), dt)
    assert held.certified and held.failed is None
    lost = certify_box(engine, sys, np.array([0.45]), np.array([0.75]), dt)
    assert not lost.certified and lost.unstable
    assert linpred.loop_stability(sys.with_delays(lost.failed), ctrl, count=1).spectral_radius >= 1


@pytest.mark.parametrize("kwargs, error, message", [
    ({"delay_range": (1.2, 2.0)}, ValueError, r"0 <= low <= 1 <= high"),
    ({"delay_range": (0.5, 0.9)}, ValueError, r"0 <= low <= 1 <= high"),
    ({"delay_range": np.ones((3, 2))}, ValueError, r"shape \(m, 2\) = \(2, 2\); found shape \(3, 2\)"),
    ({"delay_range": [[0.3, 0.5], [0.0, 1.0]]}, ValueError, r"row 0 is \[0\.3, 0\.5\] s, which must hold channel 0"),
    ({"delay_range": "wide"}, TypeError, r"`delay_range` must be \(low, high\) factors"),
    ({"delay_range": (0.5, np.inf)}, ValueError, "`delay_range` must be finite"),
    ({"delay_range": (0.5, 2.0), "delay_error": 1}, ValueError, "`delay_error` = 1 chooses the direction"),
    ({}, TypeError, "robust_gain needs `decay`"),
    ({"decay": 1.0, "max_gain_norm": -1.0}, ValueError, "`max_gain_norm` must be finite and > 0"),
])
def test_bad_ranges_are_named(kwargs, error, message):
    with pytest.raises(error, match=message):
        robust_gain(_two_inputs(), 0.1, **kwargs)


def test_a_box_of_many_uncertain_channels_is_refused():
    sys = linpred.DelaySystem(np.zeros((4, 4)), np.eye(4), [0.1, 0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match="makes 4 channels' delays uncertain independently"):
        robust_gain(sys, 0.1, delay_range=np.column_stack([sys.delays * [0.8, 0.5, 0.5, 0.5], sys.delays * 2]),
                    decay=1.0)


@pytest.mark.slow
def test_a_range_with_a_gain_norm_no_gain_at_the_decay_keeps_is_refused():
    with pytest.raises(DesignInfeasibleError, match=r"no gain found at `decay` = 2 with \|\|K\|\|_2 <= 5 is stable "
                                                     r"for every delay by a factor in \[0\.9, 1\.1\].*"
                                                     r"with \|\|K\|\|_2 = 5\.6"):
        robust_gain(_integrator(), 0.1, delay_range=(0.9, 1.1), decay=2.0, max_gain_norm=5.0)


@pytest.mark.slow
def test_a_range_design_keeps_the_extra_plants_stable():
    sys, dt = _two_inputs(), 0.1
    other = linpred.DelaySystem(1.3 * sys.A, sys.B, sys.delays * 1.5)
    design = robust_gain(sys, dt, delay_range=(0.8, 1.25), decay=2.0, plants=[other])
    assert design.certified and design.plant_radii.shape == (1,) and design.plant_radii[0] < 1
    assert linpred.loop_stability(other, design.controller()).stable
    assert "Stable on 1 of the 1 extra plants" in design.summary


@pytest.mark.slow
def test_progress_of_a_range_design_is_drawn_on_request(capsys):
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    design = robust_gain(sys, 0.1, delay_range=(0.5, 2.0), decay=1.0, progress=True)
    assert f"{design.evaluations}/60" in capsys.readouterr().err
    robust_gain(sys, 0.1, delay_range=(0.5, 2.0), decay=1.0, progress=False)
    assert capsys.readouterr().err == ""
