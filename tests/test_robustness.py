"""Delay-mismatch margins and stability maps against brute-force scans, simulation and each other."""

import numpy as np
import pytest

import linpred
from _reference import fitted_rate, padded_matrix, random_plant

DT = 0.05


@pytest.fixture(scope="module")
def design():
    """A design that loses stability both with shorter and with longer delays (edges near -0.35 and +0.38)."""
    return random_plant(np.random.default_rng(3), 2, [0.3, 0.5])


def brute_force_edges(sys, K, wrong, grid):
    """First loss of stability on each side of 0 on a fine grid, by dense eigenvalues of the padded loop."""
    ctrl = linpred.PredictorFeedback(sys, K, DT)

    def unstable(delta):
        plant = sys.with_delays(sys.delays * (1 + delta * wrong))
        return np.abs(np.linalg.eigvals(padded_matrix(plant, ctrl, DT))).max() >= 1

    edges = []
    for side in (-grid, grid):
        hits = [delta for delta in side if unstable(delta)]
        edges.append(hits[0] if hits else None)
    return edges


@pytest.mark.slow
def test_margin_against_brute_force_scan(design):
    sys, K = design
    result = linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, DT), step=0.02, xtol=1e-9)
    grid = np.arange(1, 226) * 0.002  # up to 0.45
    lower, upper = brute_force_edges(sys, K, np.ones(2), grid)
    assert lower is not None and upper is not None
    assert lower <= result.lower < lower + 0.002  # the scan's first unstable point is just past the edge
    assert upper - 0.002 < result.upper <= upper
    assert float(result) == pytest.approx(min(-result.lower, result.upper))
    for mode in (result.lower_mode, result.upper_mode):
        assert abs(abs(mode) - 1) < 1e-6  # the critical mode sits on the unit circle


@pytest.mark.slow
def test_per_channel_margin_against_brute_force_scan(design):
    sys, K = design
    result = linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, DT), channel=1, step=0.02, limit=1.0,
                                     xtol=1e-9)
    grid = np.arange(1, 101) * 0.01
    lower, upper = brute_force_edges(sys, K, np.array([0.0, 1.0]), grid)
    for found, scanned, end in ((result.lower, lower, -1.0), (result.upper, upper, 1.0)):
        if scanned is None:
            assert found == end and (result.lower_mode if end < 0 else result.upper_mode) is None
        else:
            assert abs(found - scanned) < 0.01
    assert result.channel == 1 and "channel 1" in result.summary


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_just_inside_decays_and_just_outside_grows(design, side):
    sys, K = design
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    result = linpred.mismatch_margin(sys, ctrl, step=0.02)
    edge = getattr(result, side)
    rates = []
    for delta in (0.97 * edge, 1.03 * edge):
        run = linpred.simulate(sys.with_delays(sys.delays * (1 + delta)), ctrl, [1.0, 0.0], 80.0, DT)
        rates.append(fitted_rate(run))
    assert rates[0] < 0 < rates[1]


def test_stability_map_agrees_with_loop_stability_and_the_margin(design):
    sys, K = design
    deltas = np.array([-0.5, -0.2, 0.0, 0.2, 0.5])
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    grid = linpred.stability_map(sys, ctrl, ("delay[0]", deltas), ("A", [0.0, 0.1]))
    assert grid.radius.shape == (2, 5)
    for row, a in enumerate([0.0, 0.1]):
        for column, delta in enumerate(deltas):
            plant = linpred.DelaySystem(sys.A * (1 + a), sys.B, sys.delays * [1 + delta, 1])
            assert grid.radius[row, column] == pytest.approx(linpred.loop_stability(plant, ctrl).spectral_radius,
                                                              rel=1e-12)
    common = linpred.stability_map(sys, ctrl, ("delay", [-0.3, 0.0, 0.3]), ("delay", [0.0]))
    assert common.stable.all()  # inside the common margin (about 0.35)
    assert "3 stable" in common.summary


def test_margin_is_zero_for_an_unstable_nominal_loop():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    with pytest.warns(linpred.errors.UnstableGainWarning):
        ctrl = linpred.PredictorFeedback(sys, [[-0.5]], DT)
    with pytest.warns(linpred.errors.IncompleteAnalysisWarning, match="already unstable"):
        result = linpred.mismatch_margin(sys, ctrl)  # F + G K = e^{h} - 0.5 (e^{h} - 1) > 1
    assert float(result) == 0.0


def test_bad_input(design):
    sys, K = design
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    with pytest.raises(ValueError, match=r"`channel` must be in \[0, 1\]; found 2"):
        linpred.mismatch_margin(sys, ctrl, channel=2)
    with pytest.raises(TypeError, match=r"`channel` must be an integer"):
        linpred.mismatch_margin(sys, ctrl, channel=True)
    with pytest.raises(ValueError, match=r"`step` must be finite and > 0"):
        linpred.mismatch_margin(sys, ctrl, step=0.0)
    with pytest.raises(TypeError, match=r"takes 2 positional arguments"):
        linpred.mismatch_margin(sys, K, DT)  # the old call shape: a controller, not (K, dt)
    with pytest.raises(TypeError, match=r"`controller` must be a linear sampled controller"):
        linpred.mismatch_margin(sys, K)
    with pytest.raises(ValueError, match=r"no sample period \(dt=None\).*NominalFeedback\(K, dt=0.01\)"):
        linpred.mismatch_margin(sys, linpred.NominalFeedback(K))
    with pytest.raises(ValueError, match=r"`first` parameter must be one of \['delay', 'A', 'delay\[0\]'"):
        linpred.stability_map(sys, ctrl, ("delay[5]", [0.0]), ("A", [0.0]))
    with pytest.raises(TypeError, match=r"`second` must be a pair \(parameter, values\)"):
        linpred.stability_map(sys, ctrl, ("A", [0.0]), [0.0, 0.1])
    with pytest.raises(ValueError, match=r"`second\[1\]` must be finite; found nan at index 0"):
        linpred.stability_map(sys, ctrl, ("A", [0.0]), ("delay", [np.nan]))


def test_zero_delay_channel_has_no_relative_margin():
    plant = linpred.DelaySystem(np.diag([0.5, -0.5]), np.eye(2), [0.3, 0.0])
    ctrl = linpred.PredictorFeedback(plant, -np.eye(2), 0.1)
    with pytest.raises(ValueError, match=r"Channel 1 of `plant` has no delay: a relative error of a zero delay.*\[0\]"):
        linpred.mismatch_margin(plant, ctrl, channel=1)
    common = linpred.mismatch_margin(plant, ctrl, limit=0.5)
    assert common.undelayed == (1,) and "Channel(s) [1] have no delay" in common.summary
    with pytest.raises(ValueError, match=r"Every delay of `plant` is zero"):
        linpred.mismatch_margin(plant.with_delays([0.0, 0.0]), linpred.NominalFeedback(-np.eye(2), dt=0.1))


@pytest.mark.slow
def test_edges_without_the_newton_fast_path_are_the_same(design, monkeypatch):
    from linpred.exact import edges
    sys, K = design
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    fast = linpred.mismatch_margin(sys, ctrl, xtol=1e-10)

    def fails(*args, **kwargs):
        raise ArithmeticError("lost")

    monkeypatch.setattr(edges, "brentq", fails)  # the fast path fails: bisection on the exact test
    slow = linpred.mismatch_margin(sys, ctrl, xtol=1e-10)
    assert slow.lower == pytest.approx(fast.lower, abs=2e-10)
    assert slow.upper == pytest.approx(fast.upper, abs=2e-10)
    assert slow.upper_mode == pytest.approx(fast.upper_mode, abs=1e-6)


@pytest.mark.parametrize("failure", ["brentq", "newton", "lapack"])
def test_any_failure_of_the_fast_path_falls_back_to_the_certified_bisection(design, monkeypatch, failure):
    # Was: the mode tracked by Newton jumped, both ends came out negative and SciPy's
    # "f(a) and f(b) must have different signs" escaped; only one exception type fell back.
    from linpred.exact._winding import Characteristic
    from linpred.exact import edges
    sys, K = design
    ctrl = linpred.PredictorFeedback(sys, K, DT)
    reference = linpred.mismatch_margin(sys, ctrl, xtol=1e-9)

    def brentq(*args, **kwargs):
        raise ValueError("f(a) and f(b) must have different signs")

    def newton(self, z, *args, **kwargs):
        return np.asarray(z, complex) * 0.5  # "converges" to a wrong mode: the sign check or the edge check fails

    def lapack(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")

    if failure == "brentq":
        monkeypatch.setattr(edges, "brentq", brentq)
    elif failure == "newton":
        monkeypatch.setattr(Characteristic, "newton", newton)
    else:
        monkeypatch.setattr(edges, "brentq", lapack)
    result = linpred.mismatch_margin(sys, ctrl, xtol=1e-9)
    assert result.lower == pytest.approx(reference.lower, abs=2e-9)
    assert result.upper == pytest.approx(reference.upper, abs=2e-9)
    assert abs(abs(result.upper_mode) - 1) < 1e-6


def test_margin_does_not_depend_on_step_beyond_its_resolution():
    # The mismatch guide's example (docs/guide/mismatch.md) with step=0.2 raised SciPy's ValueError.
    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])
    ctrl = linpred.PredictorFeedback(model, linpred.place_gain(model, [-2.5, -3.0]), dt=0.02)
    fine = linpred.mismatch_margin(model, ctrl)
    for step in (0.05, 0.2, 0.5):
        coarse = linpred.mismatch_margin(model, ctrl, step=step)
        assert coarse.lower == pytest.approx(fine.lower, abs=2e-8)
        assert coarse.upper == pytest.approx(fine.upper, abs=2e-8)
        assert f"spacing {step:g}" in coarse.summary


def test_mismatch_margin_refuses_a_grid_of_millions_of_points():
    two = linpred.DelaySystem(np.diag([0.5, -0.5]), np.eye(2), [0.2, 0.4])
    with pytest.raises(ValueError, match=r"`step` = 1e-07 over \[-1, `limit` = 1\] is 2e\+07 grid points"):
        linpred.mismatch_margin(two, linpred.PredictorFeedback(two, -np.eye(2), 0.1), step=1e-7)


@pytest.mark.parametrize("values, error, match", [
    ("abc", TypeError, r"`first\[1\]` must be a numeric array"),
    ([True, False], TypeError, r"`first\[1\]` must be a numeric array; found a boolean"),
    ([-2.0], ValueError, r"`first` values are relative delay errors and must be >= -1.*found -2"),
    ([0.1, np.nan], ValueError, r"`first\[1\]` must be finite; found nan at index 1"),
    ([], ValueError, r"`first` values must be a nonempty"),
])
def test_stability_map_axis_values_are_checked_by_name(values, error, match):
    two = linpred.DelaySystem(np.diag([0.5, -0.5]), np.eye(2), [0.2, 0.4])
    with pytest.raises(error, match=match):
        linpred.stability_map(two, linpred.PredictorFeedback(two, -np.eye(2), 0.1), ("delay", values), ("A", [0.0]))


def test_a_plant_whose_step_overflows_is_named():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.2])
    K = [[-2.0]]
    with pytest.raises(ValueError, match=r"e\^\(A dt\) of the plant overflows at dt=0.1 .*Use a smaller dt or rescale"):
        linpred.stability_map(sys, linpred.PredictorFeedback(sys, K, 0.1), ("A", [1e300]), ("delay", [0.0]))


def test_a_margin_at_the_search_limit_says_so_and_how_to_raise_it():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], 0.1)
    at_limit = linpred.mismatch_margin(sys, ctrl)
    assert at_limit.upper_mode is None and at_limit.margin == at_limit.upper == 1.0
    assert "margin 1, the search limit: no edge was found up to `limit` = 1" in at_limit.summary
    assert "pass a larger `limit`" in at_limit.summary and "+-100 %" not in at_limit.summary
    edged = linpred.mismatch_margin(sys, ctrl, limit=3.0)  # an edge inside the search: a margin, in percent
    assert edged.upper_mode is not None and "search limit" not in edged.summary
    assert f"margin {edged.margin:.6g} (+-{100 * edged.margin:.3g} %)" in edged.summary
