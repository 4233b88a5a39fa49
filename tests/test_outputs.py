"""Plants with measured, delayed outputs: y_j(t) = c_j^T x(t - Dy_j), and the loop that hands them to a controller."""

import numpy as np
import pytest
from scipy.linalg import expm

import linpred
from linpred import nonlinear as nl


class Echo:
    """A user's output-feedback controller: u_k follows a fixed sequence and ignores y (open loop)."""

    measures = "output"
    history_length = 0

    def __init__(self, dt, m, p, inputs):
        self.dt, self.m, self.p, self.inputs = dt, m, p, inputs

    def control(self, t, y, history):
        return self.inputs[:, round(t / self.dt)]


def reference_state(A, B, delays, dt, u, d, x0, t, before=None):
    """x(t) by integrating between every switch instant (each input's t_k + D_i and each load's t_k): independent."""
    if t < 0:
        return x0 if before is None else before(t)
    n, m = B.shape
    switches = sorted({0.0, t} | {k * dt + D for k in range(u.shape[1]) for D in delays if 0 < k * dt + D < t}
                      | {k * dt for k in range(u.shape[1]) if 0 < k * dt < t})
    x = x0.copy()
    for a, b in zip(switches[:-1], switches[1:]):
        middle = (a + b) / 2
        held = np.array([u[i, int(np.floor((middle - delays[i]) / dt))] if middle >= delays[i] else 0.0
                         for i in range(m)])
        held = held + (0.0 if d is None else d[:, int(np.floor(middle / dt))])
        block = np.zeros((n + 1, n + 1))
        block[:n, :n], block[:n, n] = A, B @ held
        x = (expm(block * (b - a)) @ np.append(x, 1.0))[:n]
    return x


def random_outputs(seed, output_delays, delays=(0.13, 0.0)):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((3, 3)) * 0.6
    B = rng.standard_normal((3, len(delays)))
    C = rng.standard_normal((len(output_delays), 3))
    return linpred.DelaySystem(A, B, delays, C=C, output_delays=output_delays, outputs=["a", "b"][:len(output_delays)])


def test_the_default_plant_measures_its_whole_state_without_delay():
    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2])
    np.testing.assert_array_equal(plant.C, np.eye(2))
    assert plant.output_delays.tolist() == [0.0, 0.0] and plant.p == 2 and plant.output_labels == ("y[0]", "y[1]")
    assert plant == linpred.DelaySystem(plant.A, plant.B, [0.2], C=np.eye(2), output_delays=[0, 0])
    assert repr(plant) == "DelaySystem(n=2, m=1, delays=[0.2])"


def test_outputs_enter_equality_printing_and_the_derived_plants():
    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2], C=[[1.0, 0.0]], output_delays=[0.1],
                                outputs=["position"])
    assert plant != linpred.DelaySystem(plant.A, plant.B, [0.2]) and plant != plant.with_output_delays([0.2])
    assert plant != linpred.DelaySystem(plant.A, plant.B, [0.2], C=[[2.0, 0.0]], output_delays=[0.1],
                                        outputs=["position"])
    assert plant == plant.with_output_delays([0.1]) and len({plant, plant.with_delays([0.2])}) == 1
    moved = plant.with_delays([0.4])
    assert moved.delays.tolist() == [0.4] and moved.output_delays.tolist() == [0.1] and moved.C.tolist() == [[1, 0]]
    assert moved.output_labels == ("position",)
    assert plant.with_output_delays([0.3]).delays.tolist() == [0.2]
    text = str(plant)
    assert "Outputs (1): ['position'], y_j(t) = c_j^T X(t - Dy_j)" in text and "Output delays: position: 0.1" in text
    assert "C = [[1. 0.]]" in text
    assert repr(plant) == "DelaySystem(n=2, m=1, delays=[0.2], p=1, output_delays=[0.1])"
    for array in (plant.C, plant.output_delays):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0


@pytest.mark.parametrize("options, match", [
    ({"C": [[1.0, 0.0, 0.0]]}, r"`C` must have shape \(1, 2\); found \(1, 3\)\. C needs one column per state \(2\)"),
    ({"C": [1.0, 0.0]}, r"`C` must have shape \(any, 2\); found \(2,\)"),
    ({"C": np.zeros((0, 2))}, r"`C` must have at least one row \(one measured output\); found shape \(0, 2\)"),
    ({"C": [[1.0, np.nan]]}, r"`C` must be finite; found nan"),
    ({"C": [[1.0, 0.0]], "output_delays": [-0.1]}, r"`output_delays` must be finite and >= 0; found -0.1 for output 0"),
    ({"C": [[1.0, 0.0]], "output_delays": [np.nan]},
     r"`output_delays` must be finite and >= 0; found nan for output 0"),
    ({"C": [[1.0, 0.0]], "output_delays": [0.1, 0.2]},
     r"`output_delays` must hold one delay per measured output, 1 in all; found shape \(2,\)\. .* rows of C"),
    ({"output_delays": [0.1]}, r"`output_delays` must hold one delay per measured output, 2 in all"),
    ({"C": [[1.0, 0.0]], "outputs": ["a", "b"]}, r"`outputs` must hold 1 names"),
])
def test_bad_outputs_are_named(options, match):
    with pytest.raises(ValueError, match=match):
        linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2], **options)


@pytest.mark.parametrize("output_delays", [[0.0, 0.0], [0.1, 0.25], [0.07, 0.155], [0.0, 0.031]])
def test_measurements_are_the_state_at_the_delayed_instants(output_delays):
    """y_j(t_k) = c_j^T x(t_k - Dy_j), between samples too, checked against an independent integration."""
    plant, dt, steps = random_outputs(5, output_delays), 0.05, 30
    rng = np.random.default_rng(6)
    inputs, load = rng.standard_normal((plant.m, steps + 1)), 0.3 * rng.standard_normal((plant.m, steps + 1))
    x0 = np.array([1.0, -0.5, 0.2])
    run = linpred.simulate(plant, Echo(dt, plant.m, plant.p, inputs), x0, steps * dt, disturbance=load)
    np.testing.assert_allclose(run.u, inputs, rtol=0, atol=0)
    for k in range(0, steps + 1, 3):
        for j in range(plant.p):
            t = k * dt - plant.output_delays[j]
            expected = plant.C[j] @ reference_state(plant.A, plant.B, plant.delays, dt, inputs, load, x0, t)
            assert run.y[j, k] == pytest.approx(expected, rel=1e-11, abs=1e-12)
        np.testing.assert_allclose(run.x[:, k], reference_state(plant.A, plant.B, plant.delays, dt, inputs, load,
                                                                x0, k * dt), rtol=1e-11, atol=1e-12)


def test_the_state_before_zero_is_held_at_x0_unless_given():
    plant, dt = random_outputs(7, [0.2, 0.07]), 0.05
    zero = np.zeros((plant.m, 11))
    x0 = np.array([1.0, 2.0, 3.0])
    held = linpred.simulate(plant, Echo(dt, plant.m, plant.p, zero), x0, 0.5)
    np.testing.assert_allclose(held.y[0, :5], plant.C[0] @ x0, rtol=1e-14)  # t_k - 0.2 < 0 for k < 4 (and = 0)

    def before(theta):
        return x0 * np.cos(theta)

    given = linpred.simulate(plant, Echo(dt, plant.m, plant.p, zero), x0, 0.5, x_history=before)
    for k in range(4):
        for j in range(2):
            theta = k * dt - plant.output_delays[j]
            if theta < 0:
                assert given.y[j, k] == pytest.approx(plant.C[j] @ before(theta), rel=1e-14)


def test_measurement_noise_is_added_to_what_the_controller_receives_per_trace_too():
    plant, dt = random_outputs(8, [0.1, 0.0]), 0.05
    inputs = np.zeros((plant.m, 11))
    x0 = np.array([1.0, 0.0, -1.0])
    clean = linpred.simulate(plant, Echo(dt, plant.m, plant.p, inputs), x0, 0.5)
    noise = np.random.default_rng(2).standard_normal((plant.p, 11))
    noisy = linpred.simulate(plant, Echo(dt, plant.m, plant.p, inputs), x0, 0.5, measurement_noise=noise)
    np.testing.assert_allclose(noisy.y - clean.y, noise, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(noisy.x, clean.x)
    called = linpred.simulate(plant, Echo(dt, plant.m, plant.p, inputs), x0, 0.5, measurement_noise=lambda t: [t, -t])
    np.testing.assert_allclose(called.y - clean.y, [clean.t, -clean.t], atol=1e-15)
    per_trace = np.stack([noise, -noise], axis=1)
    batch = linpred.simulate(plant, Echo(dt, plant.m, plant.p, inputs), np.stack([x0, x0], 1), 0.5,
                             measurement_noise=per_trace)
    np.testing.assert_allclose(batch.y[:, 1] - clean.y, -noise, atol=1e-15)
    assert batch.trace(0).y.shape == (2, 11) and batch.estimates is None and noisy.estimates is None


def test_a_run_with_outputs_names_them_and_converts():
    plant, dt = random_outputs(9, [0.1, 0.0]), 0.05
    run = linpred.simulate(plant, Echo(dt, plant.m, plant.p, np.zeros((2, 11))), np.ones(3), 0.5)
    assert run.output_labels == ("a", "b")
    response = run.to_timeresponse()
    assert response.output_labels == ["a", "b"] and response.outputs.shape == (2, 11)
    state_run = linpred.simulate(plant, linpred.NominalFeedback(np.zeros((2, 3)), dt=dt), np.ones(3), 0.5)
    assert state_run.y is None and state_run.to_timeresponse().outputs.shape == (3, 11)


def test_options_for_outputs_are_refused_for_a_state_controller():
    plant = random_outputs(1, [0.1, 0.0])
    state = linpred.NominalFeedback(np.zeros((2, 3)), dt=0.05)
    for option, value in (("measurement_noise", np.zeros((2, 11))), ("x_history", lambda t: np.zeros(3)),
                          ("initial_estimate", np.zeros(3))):
        with pytest.raises(ValueError, match=rf"`{option}` applies to output-feedback controllers .* "
                                             r"NominalFeedback reads the state x_k itself"):
            linpred.simulate(plant, state, np.ones(3), 0.5, **{option: value})


def test_output_controllers_need_a_plant_with_the_same_outputs():
    plant, dt = random_outputs(1, [0.1, 0.0]), 0.05
    with pytest.raises(ValueError, match=r"`controller` reads p=1 measured outputs; `plant` has p=2"):
        linpred.simulate(plant, Echo(dt, 2, 1, np.zeros((2, 11))), np.ones(3), 0.5)
    pendulum = nl.NonlinearDelaySystem(lambda t, x, u: [x[1], np.sin(x[0]) + u[0]], 2, [0.1])
    with pytest.raises(TypeError, match=r"reads measured outputs \(measures = 'output'\), but `plant` "
                                        r"\(NonlinearDelaySystem\) has none"):
        linpred.simulate(pendulum, Echo(dt, 1, 1, np.zeros((1, 11))), [0.1, 0.0], 0.5)
    with pytest.raises(ValueError, match=r"`initial_estimate` is for a controller that estimates the state"):
        linpred.simulate(plant, Echo(dt, 2, 2, np.zeros((2, 11))), np.ones(3), 0.5, initial_estimate=np.ones(3))
    with pytest.raises(TypeError, match=r"`x_history` must be a callable theta -> x\(theta\)"):
        linpred.simulate(plant, Echo(dt, 2, 2, np.zeros((2, 11))), np.ones(3), 0.5, x_history=np.ones(3))
    with pytest.raises(ValueError, match=r"`x_history` must have shape \(3,\); found \(2,\)"):
        linpred.simulate(plant, Echo(dt, 2, 2, np.zeros((2, 11))), np.ones(3), 0.5, x_history=lambda t: [1.0, 2.0])
    with pytest.raises(ValueError, match=r"`measurement_noise` must have shape \(2, 11\); found \(3, 11\)\. Give one "
                                         r"value per output and sample"):
        linpred.simulate(plant, Echo(dt, 2, 2, np.zeros((2, 11))), np.ones(3), 0.5,
                         measurement_noise=np.zeros((3, 11)))
    with pytest.raises(ValueError, match=r"`measurement_noise` must return 2 real numbers v\(t\); at t=0"):
        linpred.simulate(plant, Echo(dt, 2, 2, np.zeros((2, 11))), np.ones(3), 0.5, measurement_noise=lambda t: [1.0])


def test_what_a_controller_measures_is_checked():
    class Odd(Echo):
        measures = "outputs"

    plant = random_outputs(1, [0.1, 0.0])
    with pytest.raises(ValueError, match=r"`controller.measures` must be one of \('state', 'output'\) "
                                         r"\(what its control\(t, ., history\) reads\); found 'outputs'"):
        linpred.simulate(plant, Odd(0.05, 2, 2, np.zeros((2, 11))), np.ones(3), 0.5)
    without_p = Echo(0.05, 2, 2, np.zeros((2, 11)))
    without_p.p = None
    with pytest.raises(TypeError, match=r"needs `p`, the number of outputs it reads \(an int >= 1\); found None"):
        linpred.simulate(plant, without_p, np.ones(3), 0.5)
