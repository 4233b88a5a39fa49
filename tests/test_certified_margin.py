"""The mismatch margin is a certificate: every delay error inside it is stable, whatever the search's grid.

Checked against dense eigenvalues of the lifted matrix (not the characteristic
matrix the certificate reads) on scans much finer than the search's grid,
on random designs and on a robust design that sits on marginal modes.
"""

import inspect

import numpy as np
import pytest

import linpred
from linpred.analysis.sampled.stability import Engine
from linpred.exact import edges

#: The hostile case of the issue: robust_gain(..., decay=1, delay_error="each") returned this gain, with a
#: margin of 0.6969 by the grid, while channel 0's relative error in [-0.62532, -0.62480] and channel 1's in
#: [-0.61468, -0.60474] make the loop unstable.
MODEL = linpred.DelaySystem([[0.0, 1.0], [2.0, 0.5]], np.eye(2), [0.4, 0.9])
ROBUST_K = np.array([[-3.5914088376395643, -1.3207691564680875], [0.21032952095642402, -1.2264015143663303]])
DT = 0.05
#: How close the certified edge is to the first dense crossing (relative errors).
EDGE_TOL = 1e-5


def radius(plant, ctrl, delta, weights):
    loop = linpred.lifted_loop(plant.with_delays(plant.delays * (1 + delta * weights)), ctrl)
    return float(np.abs(np.linalg.eigvals(loop.M)).max())


def scan(plant, ctrl, result, weights, spacing, fine=1e-6, near=1e-4):
    """Radii on ``[lower, upper]`` every `spacing` and every `fine` within `near` of each edge; the first
    dense crossings just beyond the edges that were found."""
    lower, upper = result.lower, result.upper
    inside = np.concatenate([np.arange(lower, upper, spacing), np.arange(lower, lower + near, fine),
                             np.arange(upper - near, upper, fine), [upper]])
    inside = inside[(inside >= lower) & (inside <= upper)]
    radii = np.array([radius(plant, ctrl, d, weights) for d in inside])
    beyond = {}
    for side, edge, mode in ((-1, lower, result.lower_mode), (1, upper, result.upper_mode)):
        if mode is not None:
            points = edge + side * np.arange(1, 11) * (EDGE_TOL / 10)
            beyond[side] = [radius(plant, ctrl, d, weights) for d in points]
    return inside, radii, beyond


def check(plant, ctrl, result, weights, spacing):
    inside, radii, beyond = scan(plant, ctrl, result, weights, spacing)
    assert result.certified
    assert np.all(radii < 1), f"unstable inside the margin at delta = {inside[np.argmax(radii)]} ({radii.max()})"
    for side, found in beyond.items():  # lost within EDGE_TOL beyond the edge (a transversal crossing)
        assert max(found) >= 1, (side, max(found))


def test_the_reproducer_is_certified_where_the_grid_was_not():
    ctrl = linpred.PredictorFeedback(MODEL, ROBUST_K, DT)
    for channel, window in ((0, (-0.62532, -0.62480)), (1, (-0.61468, -0.60474))):
        weights = np.eye(2)[channel]
        result = linpred.mismatch_margin(MODEL, ctrl, channel=channel, limit=0.1)  # the windows are below 0
        assert result.certified and "proved stable on the whole interval" in result.summary
        # The window the grid stepped over is outside the certified interval, its start within EDGE_TOL.
        assert window[1] - 1e-5 <= result.lower < window[1] + EDGE_TOL
        assert radius(MODEL, ctrl, window[1] - 1e-6, weights) >= 1 or radius(MODEL, ctrl, window[1] - 1e-5,
                                                                              weights) >= 1
        deltas = np.concatenate([np.linspace(result.lower, result.upper, 201), result.lower + np.arange(20) * 1e-6])
        assert max(radius(MODEL, ctrl, d, weights) for d in deltas) < 1


def test_the_clearance_leaves_every_error_it_covers_stable():
    rng = np.random.default_rng(24)
    plant = linpred.DelaySystem(rng.standard_normal((3, 3)) * 0.5, rng.standard_normal((3, 2)), [0.25, 0.4])
    ctrl = linpred.PredictorFeedback(plant, linpred.lqr_gain(plant, np.eye(3), np.eye(2)), 0.05)
    family = edges.DelayErrors.channel(plant, None)
    c, slack = family.lipschitz(0.05, 1.0)
    for a in (0.0, 0.3):
        loop = linpred.lifted_loop(family.plant(a), ctrl)
        length = edges.clearance(loop.characteristic_coefficients(), loop.dynamic, c, slack)
        assert 0 < length < np.inf
        assert all(radius(plant, ctrl, a + d, np.ones(2)) < 1 for d in np.linspace(-length, length, 15))


def test_the_characteristic_matrix_moves_no_faster_than_the_bound_across_sample_boundaries():
    rng = np.random.default_rng(25)
    plant = linpred.DelaySystem(rng.standard_normal((2, 2)), rng.standard_normal((2, 2)), [0.3, 0.5])
    ctrl = linpred.PredictorFeedback(plant, linpred.lqr_gain(plant, np.eye(2), np.eye(2)), 0.1)
    family = edges.DelayErrors.channel(plant, None)
    c, slack = family.lipschitz(0.1, 1.0)
    theta = rng.uniform(0, 2 * np.pi, 64)
    z = np.exp(1j * theta)

    def T(delta):
        loop = linpred.lifted_loop(family.plant(delta), ctrl)
        coefficients = loop.characteristic_coefficients()
        values = np.einsum("lij,ql->qij", coefficients, z[:, None] ** -np.arange(coefficients.shape[0]))
        values[:, np.arange(2), np.arange(2)] += z[:, None]
        return values

    # delta 0.15 puts channel 0's delay at 3.45 samples, 0.2 at 3.6; 0.3 at 3.9 and channel 1's at 6.5 (past 6).
    ratios = []
    for a, b in ((0.15, 0.2), (-0.05, 0.05), (0.1, 0.3), (0.0, 0.16)):
        moved = np.linalg.norm(T(b) - T(a), ord=2, axis=(1, 2))
        bound = 2 * np.abs(np.sin(theta / 2)) * c * abs(b - a) + slack
        assert np.all(moved <= bound), (a, b)
        ratios.append((moved / bound).max())
    assert max(ratios) > 0.2  # the bound is not vacuous


def test_an_output_feedback_margin_says_it_is_searched_on_the_grid_only():
    sensed = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]], output_delays=[0.3])
    observer = linpred.ObserverPredictorFeedback(sensed, [[-4.0]], 0.05, observer_poles=[-8.0])
    result = linpred.mismatch_margin(sensed, observer, delays="output")
    assert not result.certified and "can be missed" in result.summary


def test_both_searches_are_one_and_use_one_stability_rule(monkeypatch):
    from linpred.design import _problem
    from linpred.exact._sensitivity import GainFamily

    assert _problem.first_crossing is edges.first_crossing and _problem.STEP is edges.STEP
    assert inspect.signature(linpred.mismatch_margin).parameters["step"].default == edges.STEP
    calls = []
    rule = Engine.unstable

    def counted(self, loop):
        calls.append(type(self))
        return rule(self, loop)

    monkeypatch.setattr(Engine, "unstable", counted)
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, [[-2.0]], 0.05), limit=0.5)
    by_margin = len(calls)
    family = GainFamily(sys, 0.05, "discrete")
    problem = _problem.RobustProblem(family, [edges.DelayErrors.channel(sys, None)], 0.5, ())
    problem.evaluate(np.array([[-2.0]]))
    assert by_margin > 0 and len(calls) > by_margin


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_random_designs_survive_dense_scans(seed):
    rng = np.random.default_rng(100 + seed)
    n, m = int(rng.integers(2, 4)), int(rng.integers(1, 3))
    while True:
        plant = linpred.DelaySystem(rng.standard_normal((n, n)) * 0.6, rng.standard_normal((n, m)),
                                    rng.integers(2, 10, m) * 0.05)
        if not linpred.uncontrollable_modes(plant).size:
            break
    K = (linpred.place_gain(plant, -rng.uniform(1.0, 3.0, n)) if seed % 2 else
         linpred.lqr_gain(plant, np.eye(n), np.eye(m)))
    ctrl = linpred.PredictorFeedback(plant, K, 0.05)
    # One direction per design (all delays by one factor, or one channel), searched to 50 %: each scan is
    # about 1e4 dense spectra, so four designs cover both kinds of direction in CI's time.
    channel = None if seed % 2 == 0 else int(rng.integers(m))
    weights = np.ones(m) if channel is None else np.eye(m)[channel]
    result = linpred.mismatch_margin(plant, ctrl, channel=channel, limit=0.5)
    check(plant, ctrl, result, weights, 1e-4)


@pytest.mark.slow
def test_robust_gain_on_the_reproducer_reports_a_margin_dense_scans_confirm():
    design = linpred.robust_gain(MODEL, DT, decay=1.0, delay_error="each")
    ctrl = design.controller()
    assert design.margin == min(float(result) for result in design.margins)
    for channel, result in enumerate(design.margins):
        check(MODEL, ctrl, result, np.eye(2)[channel], 1e-4)
