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
    c, slack, constant = family.lipschitz(0.05, 1.0)
    assert constant == 0  # no sensor delay is wrong
    for a in (0.0, 0.3):
        loop = linpred.lifted_loop(family.plant(a), ctrl)
        length = edges.clearance(loop.characteristic_coefficients(), loop.dynamic, c, slack, constant)
        assert 0 < length < np.inf
        assert all(radius(plant, ctrl, a + d, np.ones(2)) < 1 for d in np.linspace(-length, length, 15))


def test_the_characteristic_matrix_moves_no_faster_than_the_bound_across_sample_boundaries():
    rng = np.random.default_rng(25)
    plant = linpred.DelaySystem(rng.standard_normal((2, 2)), rng.standard_normal((2, 2)), [0.3, 0.5])
    ctrl = linpred.PredictorFeedback(plant, linpred.lqr_gain(plant, np.eye(2), np.eye(2)), 0.1)
    family = edges.DelayErrors.channel(plant, None)
    c, slack, constant = family.lipschitz(0.1, 1.0)
    assert constant == 0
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


def test_an_output_feedback_margin_is_certified_and_a_period_map_says_it_is_searched_on_the_grid_only():
    sensed = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]], output_delays=[0.3])
    observer = linpred.ObserverPredictorFeedback(sensed, [[-4.0]], 0.05, observer_poles=[-8.0])
    result = linpred.mismatch_margin(sensed, observer, delays="output", certify=True)
    assert result.certified and not result.reason and "proved stable on the whole interval" in result.summary
    searched = linpred.mismatch_margin(sensed, observer, delays="output")  # by default: the grid, saying so
    assert not searched.certified and "certify=True" in searched.reason and "can be missed" in searched.summary
    assert abs(searched.upper - result.upper) < 1e-5 and abs(searched.lower - result.lower) < 1e-5
    inputs = linpred.mismatch_margin(sensed, observer)  # output feedback: on request
    assert not inputs.certified and "measures outputs" in inputs.reason
    assert linpred.mismatch_margin(sensed, observer, certify=True).certified
    state = linpred.PredictorFeedback(linpred.DelaySystem([[1.0]], [[1.0]], [0.3]), [[-2.0]], 0.05)
    assert linpred.mismatch_margin(state.model, state).certified  # state feedback: by default
    assert not linpred.mismatch_margin(state.model, state, certify=False).certified
    with pytest.raises(TypeError, match=r"`certify` must be True, False or None .*found 'yes'"):
        linpred.mismatch_margin(sensed, observer, certify="yes")
    D = linpred.PeriodicDelay(lambda t: 0.3 + 0.05 * np.sin(2 * np.pi * t), 1.0)
    constant = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    result = linpred.mismatch_margin(linpred.DelaySystem([[1.0]], [[1.0]], [D]),
                                     linpred.PredictorFeedback(constant, [[-2.0]], 0.05), limit=0.2)
    assert not result.certified and "can be missed" in result.summary and "period map" in result.reason
    with pytest.raises(ValueError, match=r"certify=True cannot be met: the loop has delay schedules"):
        linpred.mismatch_margin(linpred.DelaySystem([[1.0]], [[1.0]], [D]),
                                linpred.PredictorFeedback(constant, [[-2.0]], 0.05), limit=0.2, certify=True)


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


# --- output feedback: input-delay errors through any linear form, and sensor-delay errors ----------------------

def perturbed(plant, delta, inputs, outputs):
    """The plant with its input delays ``D (1 + delta inputs)`` and sensor delays ``Dy (1 + delta outputs)``."""
    return plant.with_delays(plant.delays * (1 + delta * inputs)).with_output_delays(
        plant.output_delays * (1 + delta * outputs))


def output_radius(plant, ctrl, delta, inputs, outputs):
    return float(np.abs(np.linalg.eigvals(linpred.lifted_loop(perturbed(plant, delta, inputs, outputs), ctrl).M)).max())


def characteristic(loop, z):
    """``T(z)`` of a lifted loop at the points `z`, from its coefficients."""
    coefficients = loop.characteristic_coefficients()
    values = np.einsum("lij,ql->qij", coefficients, z[:, None] ** -np.arange(coefficients.shape[0]))
    values[:, np.arange(loop.dynamic), np.arange(loop.dynamic)] += z[:, None]
    return values


def random_observer(rng, dt=0.1):
    n, m, p = 2, int(rng.integers(1, 3)), int(rng.integers(1, 3))
    plant = linpred.DelaySystem(rng.standard_normal((n, n)) * 0.7, rng.standard_normal((n, m)),
                                rng.uniform(0.05, 0.6, m), C=rng.standard_normal((p, n)),
                                output_delays=rng.uniform(0.05, 0.4, p))
    return plant, linpred.ObserverPredictorFeedback(plant, linpred.place_gain(plant, -rng.uniform(1, 3, n)), dt,
                                                     observer_poles=-rng.uniform(2, 5, n))


def test_the_bound_bounds_an_observer_loops_input_delay_errors_across_sample_boundaries():
    """Finite differences of T along delta never exceed the bound with the sensor's rows; the state-feedback
    bound (without them) is exceeded: the sensor's rows move with the input delays too."""
    rng = np.random.default_rng(31)
    theta = rng.uniform(0, 2 * np.pi, 64)
    z = np.exp(1j * theta)
    ratios, without = [], []
    for _ in range(12):
        plant, ctrl = random_observer(rng)
        weights = np.ones(plant.m) if rng.random() < 0.5 else np.eye(plant.m)[0]
        family = edges.DelayErrors(plant, weights)
        c, slack, constant = family.lipschitz(ctrl.dt, 1.0, measured=True)
        bare = family.lipschitz(ctrl.dt, 1.0)
        assert constant == 0 and bare[0] < c
        for _ in range(8):  # steps up to 0.3 cross whole samples (delays up to 0.6 s at dt 0.1); short ones too
            a = rng.uniform(-0.9, 0.9)
            b = float(np.clip(a + rng.uniform(-0.3, 0.3) * rng.choice([1.0, 0.01]), -0.95, 1.0))
            moved = np.linalg.norm(characteristic(linpred.lifted_loop(family.plant(b), ctrl), z)
                                   - characteristic(linpred.lifted_loop(family.plant(a), ctrl), z), ord=2, axis=(1, 2))
            rate = 2 * np.abs(np.sin(theta / 2)) * abs(b - a)
            ratios.append((moved / (rate * c + slack)).max())
            without.append((moved / (rate * bare[0] + bare[1])).max())
    assert max(ratios) <= 1
    assert max(ratios) > 0.5  # not vacuous
    assert max(without) > 1  # the state-feedback bound does not hold here


def test_the_bound_bounds_sensor_delay_errors_within_a_piece_and_T_jumps_between_pieces():
    rng = np.random.default_rng(32)
    theta = rng.uniform(0, 2 * np.pi, 64)
    z = np.exp(1j * theta)
    ratios, jumps = [], []
    for _ in range(12):
        plant, ctrl = random_observer(rng)
        outputs = np.ones(plant.p) if rng.random() < 0.5 else np.eye(plant.p)[0]
        inputs = np.ones(plant.m) if rng.random() < 0.5 else np.zeros(plant.m)  # delays="both" or "output"
        family = edges.DelayErrors(plant, inputs, outputs)
        c, slack, constant = family.lipschitz(ctrl.dt, 1.0)
        assert constant > 0
        for _ in range(8):
            sign, a = rng.choice([-1.0, 1.0]), rng.uniform(0, 0.9)
            lo, hi = family.piece(ctrl.dt, sign, a)
            assert lo <= a <= hi
            inner = 1e-6 * (min(hi, 0.95) - lo)  # off the ends, which the sampled plant may snap to the next piece
            b = rng.choice([rng.uniform(lo, min(hi, 0.95)), lo + inner, min(hi, 0.95) - inner])
            Ta, Tb = (characteristic(linpred.lifted_loop(family.plant(sign * d), ctrl), z) for d in (a, b))
            moved = np.linalg.norm(Tb - Ta, ord=2, axis=(1, 2))
            ratios.append((moved / ((2 * np.abs(np.sin(theta / 2)) * c + constant) * abs(b - a) + slack)).max())
        lo, hi = family.piece(ctrl.dt, 1.0, 0.0)
        if hi < 0.9:  # across the piece's end T jumps, its determinant (the spectrum) does not
            Ta, Tb = (characteristic(linpred.lifted_loop(family.plant(hi + d), ctrl), z) for d in (-1e-7, 1e-7))
            jumps.append(np.abs(Tb - Ta).max())
            det_a, det_b = np.linalg.det(Ta), np.linalg.det(Tb)
            assert np.abs(det_b - det_a).max() <= 1e-4 * np.abs(det_a).max()
    assert max(ratios) <= 1 and max(ratios) > 0.5
    assert jumps and max(jumps) > 1e-2


#: A second-order plant for python-control's PI: (s^2 + 1.5 s + 1) y = u(t - D), measured as y(t - Dy).
SECOND_ORDER = np.array([[0.0, 1.0], [-1.0, -1.5]])


def control_pi(kp, Ti, dt=0.05):
    import control

    return control.sample_system(control.tf([kp * Ti, kp], [Ti, 0.0]), dt, "zoh")


def smith_design(rng):
    """A Smith predictor around a PI tuned hard enough that shorter delays lose it (edge about -0.557)."""
    plant = linpred.DelaySystem(SECOND_ORDER, [[0.0], [1.0]], [0.8], C=[[1.0, 0.0]], output_delays=[0.1])
    return plant, linpred.SmithPredictor(plant, control_pi(4.0, 1.5), 0.05)


def pi_design(rng):
    """python-control's PI on the plant with drawn input and sensor delays (longer ones lose it)."""
    plant = linpred.DelaySystem(SECOND_ORDER, [[0.0], [1.0]], [rng.uniform(0.2, 0.5)], C=[[1.0, 0.0]],
                                output_delays=[rng.uniform(0.1, 0.3)])
    return plant, linpred.from_control(control_pi(2.0, 2.0))


def observer_design(rng):
    n = int(rng.integers(2, 4))
    while True:
        plant = linpred.DelaySystem(rng.standard_normal((n, n)) * 0.6, rng.standard_normal((n, 1)),
                                    [rng.integers(2, 10) * 0.05], C=rng.standard_normal((1, n)),
                                    output_delays=[rng.uniform(0.05, 0.3)])
        if not linpred.uncontrollable_modes(plant).size:
            break
    K = linpred.place_gain(plant, -rng.uniform(1.0, 3.0, n))
    return plant, linpred.ObserverPredictorFeedback(plant, K, 0.05, observer_poles=-rng.uniform(3.0, 6.0, n))


@pytest.mark.slow
@pytest.mark.parametrize("design, delays", [(observer_design, "input"), (observer_design, "output"),
                                            (smith_design, "input"), (pi_design, "both")])
def test_output_feedback_margins_survive_dense_scans(design, delays):
    rng = np.random.default_rng(200 + ["input", "output", "both"].index(delays) + 7 * (design is smith_design))
    plant, ctrl = design(rng)
    assert linpred.loop_stability(plant, ctrl).stable
    result = linpred.mismatch_margin(plant, ctrl, limit=0.5, delays=delays, certify=True)
    assert result.certified and "proved stable on the whole interval" in result.summary
    inputs = np.zeros(plant.m) if delays == "output" else np.ones(plant.m)
    outputs = np.zeros(plant.p) if delays == "input" else np.ones(plant.p)
    lower, upper = result.lower, result.upper
    inside = np.concatenate([np.arange(lower, upper, 1e-4), np.arange(lower, lower + 1e-4, 1e-6),
                             np.arange(upper - 1e-4, upper, 1e-6), [upper]])
    inside = inside[(inside >= lower) & (inside <= upper)]
    radii = np.array([output_radius(plant, ctrl, d, inputs, outputs) for d in inside])
    assert np.all(radii < 1), f"unstable inside the margin at delta = {inside[np.argmax(radii)]} ({radii.max()})"
    found = 0
    for side, edge, mode in ((-1, lower, result.lower_mode), (1, upper, result.upper_mode)):
        if mode is not None:  # lost within EDGE_TOL beyond the edge
            found += 1
            points = edge + side * np.arange(1, 11) * (EDGE_TOL / 10)
            assert max(output_radius(plant, ctrl, d, inputs, outputs) for d in points) >= 1, side
    assert found  # an edge was checked
