"""mismatch_margin and stability_map with periodic delay schedules: the period map of the engine, its meaning checked.

The plant of the issue: ``x' = x + u(t - D(t))``, ``D(t) = 1 + 0.12 sin(2 pi t)`` (period 1 s), ``K = -8``.
Every expectation is computed independently: plants whose schedules are written out by hand (not by the
rescaling the analyses use), the dense spectrum of their loops, long runs.
"""

import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

import linpred
from linpred.errors import IncompleteAnalysisWarning

AMPLITUDE = 0.12


def _plant(mean=1.0, amplitude=AMPLITUDE):
    """The issue's plant with its schedule written out: ``mean + amplitude sin(2 pi t)``."""
    D = linpred.PeriodicDelay(lambda t: mean + amplitude * np.sin(2 * np.pi * t), 1.0,
                              derivative=lambda t: 2 * np.pi * amplitude * np.cos(2 * np.pi * t))
    return linpred.DelaySystem([[1.0]], [[1.0]], [D])


def _controllers(dt):
    plant = _plant()
    return (linpred.PredictorFeedback(plant, [[-8.0]], dt),  # knows the schedule
            linpred.PredictorFeedback(plant.with_delays([1.0]), [[-8.0]], dt))  # constant, at the mean delay


def _period_rate(x, N, first):
    """Per-sample growth factor of a run: the dominant root of a 2-term recurrence fitted to every N-th sample."""
    y = x[first::N]
    alpha, beta = np.linalg.lstsq(np.column_stack([y[1:-1], y[:-2]]), y[2:], rcond=None)[0]
    return np.abs(np.roots([1.0, -alpha, -beta])).max() ** (1.0 / N)


@pytest.mark.slow
@pytest.mark.parametrize("which, shift, amplitude", [(0, 0.1, 0.0), (0, 0.0, 0.25), (1, -0.1, -0.5)],
                         ids=["scheduled, 10 % longer", "scheduled, larger swing", "constant, shorter, smaller swing"])
def test_map_radius_predicts_the_growth_of_a_long_run(which, shift, amplitude):
    ctrl = _controllers(0.01)[which]
    grid = linpred.stability_map(_plant(), ctrl, ("delay", [shift]), ("amplitude", [amplitude]))
    assert grid.methods[0, 0] == "periodic"
    rho = grid.radius[0, 0]
    assert abs(np.log(rho)) * 6000 > 10  # a decided case: the run grows or decays by e^10 at least
    plant = _plant(1.0 + shift, AMPLITUDE * (1 + amplitude))
    run = linpred.simulate(plant, ctrl, [1.0], T=60.0, u_history=[0.5])
    assert abs(np.log(_period_rate(run.x[0], 100, 1500)) / np.log(rho) - 1) <= 0.01


def test_map_axes_scale_the_mean_and_the_variation():
    scheduled, at_mean = _controllers(0.05)
    for ctrl in (scheduled, at_mean):
        grid = linpred.stability_map(_plant(), ctrl, ("delay", [-0.1, 0.0, 0.15]), ("amplitude", [-1.0, -0.5, 0.2]))
        for row, amplitude in enumerate([-1.0, -0.5, 0.2]):
            for column, shift in enumerate([-0.1, 0.0, 0.15]):
                plant = _plant(1.0 + shift, AMPLITUDE * (1 + amplitude))
                expected = linpred.loop_stability(plant, ctrl).spectral_radius
                assert abs(grid.radius[row, column] - expected) <= 1e-12 * expected
                if amplitude == -1.0 and ctrl is at_mean:  # a constant delay: the lifted matrix of the constant engine
                    # (the period map is a product of 20 steps: its eigenvalue is exact to rounding times its
                    # condition, about 1e-8 here)
                    lifted = linpred.lifted_loop(plant.with_delays([1.0 + shift]), ctrl).M
                    dense = np.abs(np.linalg.eigvals(lifted)).max()
                    assert abs(grid.radius[row, column] - dense) <= 1e-7 * dense
    # errors on the same delay multiply, as for constant delays: (1 + 0.1)(1 + 0.1) = 1.21
    twice = linpred.stability_map(_plant(), scheduled, ("delay", [0.1]), ("delay", [0.1]))
    assert abs(twice.radius[0, 0] - linpred.loop_stability(_plant(1.21), scheduled).spectral_radius) <= 1e-12


def test_constant_delay_predictor_at_the_mean_is_unstable_where_the_scheduled_one_is_stable():
    scheduled, at_mean = _controllers(0.01)
    grid = [linpred.stability_map(_plant(), ctrl, ("amplitude", [-1.0, 0.0]), ("delay", [0.0])) for ctrl in
            (scheduled, at_mean)]
    # on the plant of the issue (amplitude error 0): the scheduled predictor converges, the one at the mean does not
    assert grid[0].stable[0, 1] and not grid[1].stable[0, 1]
    # on a plant whose delay is the constant mean (amplitude error -1) the roles swap
    assert not grid[0].stable[0, 0] and grid[1].stable[0, 0]
    assert grid[1].radius[0, 1] > 1.004 and grid[0].radius[0, 1] < 0.93
    with pytest.warns(IncompleteAnalysisWarning, match="already unstable"):
        assert float(linpred.mismatch_margin(_plant(), at_mean, limit=0.2)) == 0.0


def _scan(plant_at, ctrl, lower, upper, points=17):
    """Stable at `points` errors strictly inside (lower, upper); whether unstable 1e-6 outside each edge."""
    inside = np.linspace(lower, upper, points + 2)[1:-1]
    assert all(linpred.loop_stability(plant_at(delta), ctrl).stable for delta in inside)
    return [not linpred.loop_stability(plant_at(edge), ctrl).stable for edge in (lower - 1e-6, upper + 1e-6)]


@pytest.mark.slow
def test_margin_of_a_schedule_is_checked_by_a_dense_scan():
    scheduled, at_mean = _controllers(0.02)
    result = linpred.mismatch_margin(_plant(), scheduled, limit=0.5)
    assert result.schedules and not result.certified and "period map has no such matrix" in result.reason
    assert "shifted by delta times its mean" in result.summary and "not certified" in result.summary
    assert 0.03 < result.margin < 0.5 and result.lower_mode is not None and result.upper_mode is not None
    assert abs(abs(result.upper_mode) - 1) <= 1e-5 and abs(abs(result.lower_mode) - 1) <= 1e-5
    # the plant of delta, written out: D(t) + delta Dbar, Dbar = 1
    assert _scan(lambda delta: _plant(1.0 + delta), scheduled, result.lower, result.upper) == [True, True]
    # "my constant-delay predictor against the real varying delay": a plant whose delay swings less
    small = _plant(1.0, 0.03)
    constant = linpred.mismatch_margin(small, at_mean, limit=0.5)
    assert not constant.certified and constant.margin > 0.02
    found = _scan(lambda delta: _plant(1.0 + delta, 0.03), at_mean, constant.lower, constant.upper)
    assert found == [constant.lower_mode is not None, constant.upper_mode is not None]


def test_constant_schedules_give_the_constant_delay_margin():
    # a "schedule" that does not vary: the period map's edge (bisection, uncertified) is the crossing of the
    # lifted loop's dense spectrum, an independent computation, and the certified constant-delay margin ends
    # at most a little before it
    model = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(model, [[-2.0]], 0.05)
    constant = linpred.mismatch_margin(model, ctrl, limit=3.0)
    flat = linpred.DelaySystem([[1.0]], [[1.0]], [linpred.PeriodicDelay(lambda t: 0.3 + 0 * t, 0.1)])
    periodic = linpred.mismatch_margin(flat, ctrl, limit=3.0)
    assert constant.certified and not periodic.certified and periodic.schedules
    assert periodic.lower == constant.lower == -1.0 and periodic.lower_mode is None

    def radius(delta):
        return np.abs(np.linalg.eigvals(linpred.lifted_loop(model.with_delays([0.3 * (1 + delta)]), ctrl).M)).max()

    crossing = brentq(lambda delta: radius(delta) - 1, periodic.upper - 1e-3, periodic.upper + 1e-3, xtol=1e-12)
    assert abs(periodic.upper - crossing) <= 1e-8
    assert crossing - 1e-5 <= constant.upper <= crossing + 1e-9
    assert abs(periodic.upper_mode - constant.upper_mode) <= 1e-5


def test_margin_search_below_zero_ends_where_the_schedule_touches_zero():
    # D(t) = 0.2 + 0.1 sin(2 pi t): mean 0.2, least 0.1, so shifts by delta * 0.2 keep D >= 0 down to delta = -0.5
    D = linpred.PeriodicDelay(lambda t: 0.2 + 0.1 * np.sin(2 * np.pi * t), 1.0)
    plant = linpred.DelaySystem([[0.2]], [[1.0]], [D])
    ctrl = linpred.PredictorFeedback(plant.with_delays([0.2]), [[-1.0]], 0.05)
    result = linpred.mismatch_margin(plant, ctrl, limit=0.1, step=0.05)
    assert result.lower_mode is None and abs(result.lower + 0.5) <= 1e-8
    assert linpred.loop_stability(linpred.DelaySystem([[0.2]], [[1.0]], [linpred.PeriodicDelay(
        lambda t: 0.1 + 0.1 * np.sin(2 * np.pi * t), 1.0)]), ctrl).stable


# --- bad input -------------------------------------------------------------------------------------------------

def test_periods_of_no_whole_number_of_samples_are_refused_naming_the_channel():
    D = linpred.PeriodicDelay(lambda t: 0.3 + 0.1 * np.sin(2 * np.pi * t), 1.0)
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    two = linpred.DelaySystem(np.eye(2), np.eye(2), [0.2, D])
    law = linpred.NominalFeedback(-np.eye(2), dt=0.03)
    named = (r"`plant`: the delay schedule of channel 1 has period 1 s = 33\.3333 samples of dt=0\.03, not a whole "
             r"number.*dt=0\.030303, 33 samples a period")
    for call in (lambda: linpred.loop_stability(two, law), lambda: linpred.mismatch_margin(two, law),
                 lambda: linpred.stability_map(two, law, ("delay", [0.0]), ("amplitude", [0.0]))):
        with pytest.raises(ValueError, match=named):
            call()
    ctrl = linpred.PredictorFeedback(plant, [[-2.0]], 0.03)  # it runs (kernels by sample), the analysis refuses
    with pytest.raises(ValueError, match=r"`controller`'s model: the delay schedule of channel 0 has period 1 s"):
        linpred.loop_stability(plant.with_delays([0.3]), ctrl)


def test_aperiodic_schedules_are_refused_by_the_analyses_that_need_a_period():
    D = linpred.DelaySchedule(lambda t: 0.3 + 0.1 * np.sin(3 * t), 0.4)
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    law = linpred.NominalFeedback([[-2.0]], dt=0.05)
    named = r"`plant` has an aperiodic delay schedule on channel 0 \(linpred.DelaySchedule\).*linpred.PeriodicDelay"
    for call in (lambda: linpred.loop_stability(plant, law), lambda: linpred.mismatch_margin(plant, law),
                 lambda: linpred.stability_map(plant, law, ("delay", [0.0]), ("A", [0.0]))):
        with pytest.raises(ValueError, match=named):
            call()
    with pytest.raises(ValueError, match=r"`controller`'s model has an aperiodic delay schedule on channel 0"):
        linpred.loop_stability(plant.with_delays([0.3]), linpred.PredictorFeedback(plant, [[-2.0]], 0.05))
    with pytest.raises(ValueError, match=r"is aperiodic \(linpred.DelaySchedule\): it has no mean"):
        D.rescaled(1.1)


def test_analyses_of_constant_loops_refuse_a_scheduled_predictor_naming_the_ones_that_take_it():
    scheduled, _ = _controllers(0.05)
    constant = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    named = (r"`controller` \(VaryingPredictorFeedback\) is built on a model with delay schedules.*"
             r"linpred.loop_stability, linpred.mismatch_margin and linpred.stability_map take it")
    for call in (lambda: linpred.worst_case_decay(constant, scheduled, T=1.0),
                 lambda: linpred.h2_norm(constant, scheduled), lambda: linpred.lifted_loop(constant, scheduled)):
        with pytest.raises(TypeError, match=named):
            call()


def test_schedule_axes_are_checked_by_name():
    scheduled, _ = _controllers(0.05)
    constant = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    with pytest.raises(ValueError, match=r"`first` parameter 'amplitude' scales the variation of a delay schedule.*"
                                         r"no varying delay there"):
        linpred.stability_map(constant, scheduled, ("amplitude", [0.0]), ("delay", [0.0]))
    with pytest.raises(ValueError, match=r"`second` values are relative errors of the variation.*found -1\.5"):
        linpred.stability_map(_plant(), scheduled, ("delay", [0.0]), ("amplitude", [-1.5]))
    # D' = 2 pi 0.12 (1 + alpha) reaches 1 beyond alpha = 0.33: that point is not a delay
    with pytest.raises(ValueError, match=r"At delay = 0, amplitude = 0\.5 of the map: The delay schedule of channel 0 "
                                         r"with its mean scaled by 1 and its variation by 1\.5 is not a delay: .*"
                                         r"1 - D'\(t\) must be > 0"):
        linpred.stability_map(_plant(), scheduled, ("delay", [0.0]), ("amplitude", [0.0, 0.5]))
    with pytest.raises(ValueError, match=r"`first` parameter must be one of \[.*'amplitude\[0\]'\]; found 'swing'"):
        linpred.stability_map(_plant(), scheduled, ("swing", [0.0]), ("delay", [0.0]))


def test_output_feedback_on_a_scheduled_plant_is_refused():
    model = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]])
    observer = linpred.ObserverPredictorFeedback(model, [[-2.0]], 0.05, observer_poles=[-6.0])
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [linpred.PeriodicDelay(
        lambda t: 0.3 + 0.05 * np.sin(2 * np.pi * t), 1.0)], C=[[1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TypeError, match=r"output-feedback controller has no exact loop sample by sample \(a "
                                            r"plant with delay schedules"):
            linpred.loop_stability(plant, observer)


@pytest.mark.slow
def test_notebook_11s_margins_and_map_say_what_its_text_says():
    """Notebook 11, section 3: the schedule-aware predictor holds a shift of -14 % to +12 % of the mean delay,
    the mean-delay one a fraction of a percent, and on the map the latter is stable only for smaller swings."""
    plant = _plant()
    known = linpred.PredictorFeedback(plant, [[-4.0]], dt=0.05)
    at_mean = linpred.PredictorFeedback(plant.with_delays([1.0]), [[-4.0]], dt=0.05)
    margin = linpred.mismatch_margin(plant, known, limit=0.5)
    assert (round(margin.lower, 2), round(margin.upper, 2)) == (-0.14, 0.12) and not margin.certified
    assert linpred.mismatch_margin(plant, at_mean, limit=0.5).margin < 0.005
    swings = np.array([-1.0, -0.5, 0.25])
    grid = linpred.stability_map(plant, at_mean, ("amplitude", swings), ("delay", [0.0]))
    assert grid.stable[0].tolist() == [True, True, False]  # shape (second, first)
    for swing, radius in zip(swings, grid.radius[0]):  # each point is the loop on that plant, by loop_stability
        rescaled = linpred.DelaySystem([[1.0]], [[1.0]], [plant.schedules[0].rescaled(1.0, 1.0 + swing)])
        assert radius == pytest.approx(linpred.loop_stability(rescaled, at_mean).spectral_radius, rel=1e-9)
