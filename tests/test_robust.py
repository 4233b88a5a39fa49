"""robust_gain: a larger mismatch margin than pole placement at the same decay, confirmed by brute force."""

import warnings

import numpy as np
import pytest

import linpred
from linpred.analysis.sampled.stability import spectrum
from linpred.errors import DesignAccuracyWarning, NotStabilizableError


def _margin(sys, K, dt, *, method="discrete", **options):
    """mismatch_margin of the predictor with gain `K` built on `sys` (the reference the designs are held to)."""
    return float(linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, dt, method=method), **options))


def _benchmark():
    """The plant of benchmarks/bench_linear.py: n = 4, m = 3, delays 0.3/0.7/1.2."""
    rng = np.random.default_rng(4)
    A = rng.standard_normal((4, 4)) * 0.5
    B = rng.standard_normal((4, 3))
    return linpred.DelaySystem(A, B, [0.3, 0.7, 1.2])


def _masses():
    """Two unit masses pulled by magnets and joined by a spring (notebooks 1, 2 and 5)."""
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-0.5, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, -0.5, 0.0]])
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    return linpred.DelaySystem(A, B, [0.3, 0.8])


def _three_state():
    rng = np.random.default_rng(1)
    return linpred.DelaySystem(rng.standard_normal((3, 3)) * 0.7, rng.standard_normal((3, 2)), [0.2, 0.6])


CASES = {  # plant, dt, decay
    "benchmark": (_benchmark, 0.02, 1.0),
    "two-masses": (_masses, 0.05, 2.0),
    "three-state": (_three_state, 0.05, 2.0),
}


def _radius(sys, ctrl, delta):
    return spectrum(linpred.lifted_loop(sys.with_delays(sys.delays * (1 + delta)), ctrl), 1).spectral_radius


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_robust_gain_reaches_1_6x_the_margin_of_placement_confirmed_by_brute_force(name):
    make, dt, decay = CASES[name]
    sys = make()
    place = linpred.place_gain(sys, -decay * (1 + 0.5 * np.arange(sys.n)))
    baseline = _margin(sys, place, dt)
    design = linpred.robust_gain(sys, dt, decay=decay)
    assert design.margin >= 1.6 * baseline, design.summary
    assert np.linalg.eigvals(sys.A + sys.B @ design.K).real.max() <= -decay
    assert design.achieved_decay >= decay
    # Recomputed by mismatch_margin, not the optimizer's number (to rounding: BLAS threads change the last digits).
    assert design.margin == pytest.approx(_margin(sys, design.K, dt), rel=1e-12)
    # Brute force: the dense spectral radius on a fine grid inside the margin, and just outside its edge.
    ctrl = design.controller()
    inside = np.linspace(-design.margin, design.margin, 161) * (1 - 1e-6)
    assert max(_radius(sys, ctrl, delta) for delta in inside) < 1
    margin = design.margins[0]
    for edge, mode in ((margin.upper, margin.upper_mode), (margin.lower, margin.lower_mode)):
        if mode is not None and abs(edge) <= design.margin + 1e-12:
            assert _radius(sys, ctrl, edge * (1 + 1e-4)) > 1 > _radius(sys, ctrl, edge * (1 - 1e-4))


def test_a_margin_near_its_largest_value_ends_the_search():
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2])
    design = linpred.robust_gain(sys, 0.1, decay=0.5)
    assert design.margin >= 0.99 and design.converged and "largest the definition allows" in design.message
    assert str(design) == design.summary and "Starts: place" in design.summary


def _two_inputs():
    return linpred.DelaySystem([[0.0, 1.0], [1.0, 0.0]], np.eye(2), [0.2, 0.4])


@pytest.mark.parametrize("delay_error", [1, "each"])
def test_per_channel_margins_are_those_of_mismatch_margin(delay_error):
    sys, dt, decay = _two_inputs(), 0.1, 2.0
    design = linpred.robust_gain(sys, dt, decay=decay, delay_error=delay_error)
    channels = [1] if delay_error == 1 else [0, 1]
    expected = [_margin(sys, design.K, dt, channel=c) for c in channels]
    assert [float(m) for m in design.margins] == pytest.approx(expected, rel=1e-12)
    assert design.margin == pytest.approx(min(expected), rel=1e-12)
    place = linpred.place_gain(sys, [-2.0, -3.0])
    assert design.margin >= min(_margin(sys, place, dt, channel=c) for c in channels)
    assert ("channel 1" if delay_error == 1 else "each channel") in design.summary


def test_extra_plants_are_kept_stable():
    sys, dt = _two_inputs(), 0.1
    other = linpred.DelaySystem(1.3 * sys.A, sys.B, sys.delays * 1.5)
    design = linpred.robust_gain(sys, dt, decay=2.0, plants=[other])
    assert design.plant_radii.shape == (1,) and design.plant_radii[0] < 1
    assert linpred.loop_stability(other, design.controller()).stable
    assert "Stable on 1 of the 1 extra plants" in design.summary


def test_a_user_start_is_moved_onto_the_decay_and_used():
    sys, dt = _two_inputs(), 0.1
    start = linpred.place_gain(sys, [-1.9, -2.5])  # slower than asked: Newton steps move it onto the decay
    design = linpred.robust_gain(sys, dt, decay=2.0, start=start)
    assert design.start_names[0] == "start"
    assert np.linalg.eigvals(sys.A + sys.B @ design.start_gains[0]).real.max() <= -2.0


def test_the_continuous_law_takes_fractional_delays():
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.45])
    design = linpred.robust_gain(sys, 0.1, decay=2.0, method="continuous")
    assert design.method == "continuous" and design.controller().method == "continuous"
    assert design.margin == pytest.approx(float(_margin(sys, design.K, 0.1, method="continuous")),
                                          rel=1e-12)


def test_an_ascent_cut_short_says_so_and_warns(monkeypatch):
    import linpred.design.robust as robust

    monkeypatch.setattr(robust, "EXPLORE", 1)
    monkeypatch.setattr(robust, "BUDGET", 5)
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    with pytest.warns(DesignAccuracyWarning, match="robust_gain did not converge: the evaluation budget ran"):
        design = linpred.robust_gain(sys, 0.1, decay=2.0)
    assert not design.converged and "NOT CONVERGED" in design.summary


def test_the_tradeoff_falls_with_the_decay_and_beats_placement():
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    curve = linpred.robust_tradeoff(sys, 0.1, [1.0, 2.0, 3.0])
    assert np.all(np.diff(curve.margins) <= 1e-9) and np.all(curve.margins >= curve.place_margins)
    assert np.all(curve.lqr_decays >= curve.decays)
    assert len(curve.summary.splitlines()) == 4


# Bad input ------------------------------------------------------------------------------------------------


def test_a_decay_beyond_the_uncontrollable_modes_names_the_largest_reachable():
    sys = linpred.DelaySystem([[1.0, 0.0], [0.0, -0.5]], [[1.0], [0.0]], [0.2])
    with pytest.raises(ValueError, match=r"`decay` = 1 is not reachable.*largest reachable decay is 0\.5"):
        linpred.robust_gain(sys, 0.1, decay=1.0)


@pytest.mark.parametrize("dt", [0.1, 0.05])
def test_a_decay_the_sampled_loop_cannot_reach_names_the_largest_it_reaches(dt):
    """A scalar integrator: ``1 + dt K`` is stable for ``-2 / dt < K < 0``, so a decay of 2 / dt or more is not."""
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.3])
    with pytest.raises(ValueError, match=r"`decay` = 1e\+06 is not reachable by the sampled loop") as info:
        linpred.robust_gain(sys, dt, decay=1e6)
    largest = float(info.value.args[0].split("at which one does is ")[1].split(" ")[0])
    assert 0.99 * 2 / dt <= largest <= 2 / dt
    design = linpred.robust_gain(sys, dt, decay=0.9 * largest)  # below it the design runs and is stable
    assert design.margin > 0 and linpred.loop_stability(sys, design.controller()).stable


@pytest.mark.parametrize("delay_error, message", [
    ("each", r"delay_error='each' maximizes the smallest.*channel\(s\) \[0\] of `plant` have no delay"),
    (0, r"channel 0 of `plant` has no delay.*Choose a delayed channel \(\[1\]\)"),
])
def test_an_undelayed_channel_is_refused_at_once_in_robust_gains_words(delay_error, message):
    sys = linpred.DelaySystem([[0.0, 1.0], [1.0, 0.0]], np.eye(2), [0.0, 0.4])
    with pytest.raises(ValueError, match=message):
        linpred.robust_gain(sys, 0.1, decay=1.0, delay_error=delay_error)
    with pytest.raises(ValueError, match="every delay of `plant` is zero"):
        linpred.robust_gain(sys.with_delays([0.0, 0.0]), 0.1, decay=1.0)


def test_progress_is_drawn_on_request_and_never_with_false(capsys):
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2])
    design = linpred.robust_gain(sys, 0.1, decay=0.5, progress=True)
    drawn = capsys.readouterr().err
    assert "robust_gain" in drawn and f"{design.evaluations}/60" in drawn
    linpred.robust_gain(sys, 0.1, decay=0.5, progress=False)
    assert capsys.readouterr().err == ""
    with pytest.raises(TypeError, match="`progress` must be True, False or None"):
        linpred.robust_gain(sys, 0.1, decay=0.5, progress="yes")


def test_the_summary_states_the_price_against_the_best_start():
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    design = linpred.robust_gain(sys, 0.1, decay=2.0)
    best = design.start_gains[int(np.argmax(design.start_margins))]
    assert design.gain_norm == pytest.approx(np.linalg.svd(design.K, compute_uv=False)[0], rel=1e-12)
    assert design.start_gain_norm == pytest.approx(np.linalg.svd(best, compute_uv=False)[0], rel=1e-12)
    for K, value in ((design.K, design.input_h2), (best, design.start_input_h2)):
        loop = linpred.lifted_loop(sys, linpred.PredictorFeedback(sys, K, 0.1))
        from scipy.linalg import solve_discrete_lyapunov
        P = solve_discrete_lyapunov(loop.M, loop.E @ loop.E.T)
        C = loop.C[sys.n:]
        assert value == pytest.approx(np.sqrt(np.trace(C @ P @ C.T)), rel=1e-8)
    assert f"Price: gain norm ||K||_2 {design.gain_norm:.4g} against {design.start_gain_norm:.4g}" in design.summary


def test_an_unstabilizable_plant_is_refused():
    sys = linpred.DelaySystem([[1.0, 0.0], [0.0, 2.0]], [[1.0], [0.0]], [0.2])
    with pytest.raises(NotStabilizableError, match="not stabilizable"):
        linpred.robust_gain(sys, 0.1, decay=1.0)


def test_plants_of_other_dimensions_are_refused():
    sys = _two_inputs()
    with pytest.raises(ValueError, match=r"`plants\[0\]` has n=1 states and m=1 inputs; the model `plant` has n=2"):
        linpred.robust_gain(sys, 0.1, decay=1.0, plants=[linpred.DelaySystem([[0.0]], [[1.0]], [0.1])])
    with pytest.raises(TypeError, match=r"`plants\[0\]` must be a linpred.DelaySystem"):
        linpred.robust_gain(sys, 0.1, decay=1.0, plants=[np.eye(2)])


@pytest.mark.parametrize("kwargs, error, message", [
    ({"decay": 0.0}, ValueError, "`decay` must be finite and > 0"),
    ({"decay": 1.0, "delay_error": 2}, ValueError, r"`delay_error` must be a channel index in \[0, 1\]"),
    ({"decay": 1.0, "delay_error": "all"}, ValueError, "`delay_error` must be None"),
    ({"decay": 1.0, "method": "exact"}, ValueError, "`method` must be one of"),
    ({"decay": 1.0, "start": np.eye(3)}, ValueError, r"`start` must have shape \(2, 2\)"),
])
def test_bad_arguments_are_named(kwargs, error, message):
    with pytest.raises(error, match=message):
        linpred.robust_gain(_two_inputs(), 0.1, **kwargs)


def test_a_sample_period_that_does_not_divide_the_delays_is_named():
    with pytest.raises(ValueError, match="method='discrete' needs delays that are whole multiples of `dt`"):
        linpred.robust_gain(_two_inputs(), 0.15, decay=1.0)


@pytest.mark.parametrize("decays, message", [([2.0, 1.0], r"`decays` must be increasing; found 2 then 1"),
                                             ([1.0, 1.0], "`decays` must be increasing"),
                                             ([], "`decays` must hold at least one decay"),
                                             ([-1.0, 1.0], "`decays` must be finite and > 0")])
def test_decays_not_increasing_are_refused(decays, message):
    with pytest.raises(ValueError, match=message):
        linpred.robust_tradeoff(_two_inputs(), 0.1, decays)


def test_plot_tradeoff_takes_only_a_tradeoff():
    from linpred.plot import plot_tradeoff

    with pytest.raises(TypeError, match="`tradeoff` must be a RobustTradeoff"):
        plot_tradeoff([0.1, 0.2])


def test_no_warning_escapes_a_converged_design():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        linpred.robust_gain(linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2]), 0.1, decay=0.5)


def test_a_crossing_whose_mode_is_lost_falls_back_to_a_bisection(monkeypatch):
    """Newton that jumps between modes (no sign change for Brent) must not leak SciPy's ValueError."""
    from linpred.analysis.sampled.stability import Engine
    from linpred.exact import edges
    from linpred.design._problem import XTOL
    from linpred.exact._sensitivity import GainFamily

    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = GainFamily(sys, 0.05, "discrete").controller([[-2.0]])
    expected = edges.first_crossing(Engine(ctrl), edges.DelayErrors.channel(sys, None), 1, 3.0, xtol=XTOL).distance
    assert 1 < expected < 3
    flips = iter(range(10 ** 6))
    monkeypatch.setattr(Engine, "refine", lambda self, loop, z: (1.5 if next(flips) % 3 else 0.5) + 0j)
    edge = edges.first_crossing(Engine(ctrl), edges.DelayErrors.channel(sys, None), 1, 3.0, xtol=XTOL)
    assert edge.found and abs(edge.distance - expected) <= 2 * XTOL
