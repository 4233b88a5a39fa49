"""H2 and H-infinity norms of the exact sampled loop, against a Markov-parameter sum and a dense frequency grid."""

import numpy as np
import pytest

import linpred


def _loop(scale=1.15, dt=0.1):
    """A 3-state, 2-input predictor loop on a plant whose delays are `scale` times the model's (fractional)."""
    rng = np.random.default_rng(17)
    model = linpred.DelaySystem(rng.standard_normal((3, 3)) * 0.5, rng.standard_normal((3, 2)), [0.2, 0.5])
    ctrl = linpred.PredictorFeedback(model, linpred.lqr_gain(model, np.eye(3), np.eye(2)), dt)
    return model.with_delays(model.delays * scale), ctrl


def _markov_h2(system):
    """sqrt(sum_k ||C M^(k-1) E||_F^2), summed until the terms no longer count."""
    M, E, C = np.asarray(system.A), np.asarray(system.B), np.asarray(system.C)
    total, state = 0.0, E.copy()
    for _ in range(100000):
        term = np.sum((C @ state) ** 2)
        total += term
        state = M @ state
        if term <= 1e-18 * total and np.abs(state).max() <= 1e-12 * np.abs(E).max():
            break
    return np.sqrt(total)


def _rows(system, rows):
    """The system restricted to the output `rows`, from its matrices (python-control 0.10.1 has no list indexing)."""
    import control

    C = np.asarray(system.C)[rows]
    return control.ss(system.A, system.B, C, np.zeros((C.shape[0], system.ninputs)), system.dt)


def _grid_max(system, points=20001):
    M, E, C = np.asarray(system.A), np.asarray(system.B), np.asarray(system.C)
    eye = np.eye(M.shape[0])
    theta = np.linspace(0.0, np.pi, points)
    gains = [np.linalg.svd(C @ np.linalg.solve(np.exp(1j * t) * eye - M, E), compute_uv=False)[0] for t in theta]
    return max(gains), theta[int(np.argmax(gains))]


@pytest.mark.parametrize("outputs, rows", [("x", slice(0, 3)), ("u", slice(3, 5)), ("xu", slice(0, 5)),
                                           (["x[1]", "u[0]"], [1, 3])])
def test_h2_norm_is_the_markov_parameter_sum(outputs, rows):
    plant, ctrl = _loop()
    norm = linpred.h2_norm(plant, ctrl, outputs=outputs)
    reference = _markov_h2(_rows(linpred.closed_loop(plant, ctrl), rows))
    assert abs(norm.value - reference) <= 1e-10 * reference
    assert norm.per_sqrt_dt == pytest.approx(norm.value / np.sqrt(0.1), rel=1e-14)
    assert norm.method == "lyapunov"


@pytest.mark.parametrize("outputs, rows", [("x", slice(0, 3)), ("u", slice(3, 5)), (["x[1]", "u[0]"], [1, 3])])
def test_h2_norm_is_python_controls_on_the_closed_loop(outputs, rows):
    """The same Lyapunov equation and solver as ``control.norm(..., method="scipy")``: the same value, to rounding."""
    import control

    plant, ctrl = _loop()
    expected = control.norm(_rows(linpred.closed_loop(plant, ctrl), rows), p=2, method="scipy", print_warning=False)
    assert np.isfinite(expected)
    assert linpred.h2_norm(plant, ctrl, outputs=outputs).value == pytest.approx(expected, rel=1e-14, abs=0)


def test_h2_norm_per_sqrt_dt_compares_across_sample_periods():
    """E is about B dt: value / sqrt(dt) tends to the continuous H2 norm, so two periods agree to O(dt)."""
    norms = [linpred.h2_norm(*_loop(scale=1.0, dt=dt)).per_sqrt_dt for dt in (0.05, 0.025)]
    assert abs(norms[0] - norms[1]) <= 0.05 * norms[1]


@pytest.mark.parametrize("scale", [1.0, 1.15, 0.8])
def test_hinf_norm_lies_between_a_dense_grid_maximum_and_one_percent_above(scale):
    plant, ctrl = _loop(scale)
    norm = linpred.hinf_norm(plant, ctrl)
    peak, theta = _grid_max(_rows(linpred.closed_loop(plant, ctrl), slice(0, 3)))
    assert peak * (1 - 1e-9) <= norm.value <= norm.upper <= 1.01 * peak
    assert norm.upper <= norm.value * (1 + 2.1e-6)
    assert abs(norm.frequency - theta / 0.1) <= 2 * np.pi / 20000 / 0.1 + 1e-9 or norm.value <= peak * (1 + 1e-6)


def test_an_unstable_loop_has_infinite_norms():
    plant, ctrl = _loop(scale=3.0)
    assert not linpred.loop_stability(plant, ctrl).stable
    for func in (linpred.h2_norm, linpred.hinf_norm):
        norm = func(plant, ctrl)
        assert norm.value == np.inf and "UNSTABLE" in norm.summary


def test_bad_outputs_are_named():
    plant, ctrl = _loop()
    with pytest.raises(ValueError, match=r"`outputs` must be 'x'.*found 'y\[0\]'"):
        linpred.h2_norm(plant, ctrl, outputs=["y[0]"])
    with pytest.raises(ValueError, match="`outputs` must name at least one output"):
        linpred.hinf_norm(plant, ctrl, outputs=[])
    with pytest.raises(ValueError, match="`rtol` must be finite and > 0"):
        linpred.hinf_norm(plant, ctrl, rtol=0)
    with pytest.raises(TypeError, match=r"`outputs` must be 'x'.*found float 1.5"):
        linpred.h2_norm(plant, ctrl, outputs=1.5)
    with pytest.raises(TypeError, match=r"`outputs` must be 'x'.*found float 1.5"):
        linpred.hinf_norm(plant, ctrl, outputs=1.5)


@pytest.mark.parametrize("rtol", [1e-300, 1e-11, 0.6])
def test_hinf_norm_refuses_a_bracket_floating_point_cannot_certify(rtol):
    plant, ctrl = _loop()
    with pytest.raises(ValueError, match=r"`rtol` must be between 1e-10 and 0.5; found .*rounding"):
        linpred.hinf_norm(plant, ctrl, rtol=rtol)


@pytest.mark.parametrize("twice, once", [(["x[0]", "x[0]"], ["x[0]"]), ([0, 0], [0]), (["u[1]", 4], ["u[1]"])])
def test_a_repeated_output_counts_twice_in_both_norms(twice, once):
    """Two copies of one output row: the impulse response's Frobenius norm and its sigma_max both grow by sqrt(2)."""
    plant, ctrl = _loop()
    for func in (linpred.h2_norm, linpred.hinf_norm):
        doubled, single = func(plant, ctrl, outputs=twice), func(plant, ctrl, outputs=once)
        assert doubled.value == pytest.approx(np.sqrt(2) * single.value, rel=1e-8)
        assert doubled.outputs == (once[0] if isinstance(once[0], str) else "x[0]",) * 2


def test_the_norms_select_matrix_rows_not_statespace_indexing(monkeypatch):
    """python-control 0.10.1 refuses ``system[[1, 3], :]`` (system indices must be integers or slices)."""
    import control

    plant, ctrl = _loop()
    expected = _markov_h2(_rows(linpred.closed_loop(plant, ctrl), [1, 3]))

    def refuse(self, key):
        raise TypeError("system indices must be integers or slices")

    monkeypatch.setattr(control.StateSpace, "__getitem__", refuse)
    assert linpred.h2_norm(plant, ctrl, outputs=["x[1]", "u[0]"]).value == pytest.approx(expected, rel=1e-10)
    assert linpred.hinf_norm(plant, ctrl, outputs=[1, 3]).value > 0


def test_h2_norm_of_an_output_feedback_loop_where_python_control_answers_inf():
    """A stable observer loop whose Gramian python-control finds indefinite by rounding: the Lyapunov solution."""
    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2], C=[[1.0, 0.0]], output_delays=[0.1])
    ctrl = linpred.ObserverPredictorFeedback(plant, linpred.place_gain(plant, [-1.0, -2.0]), 0.01,
                                             observer_poles=[-3.0, -4.0])
    assert linpred.loop_stability(plant, ctrl).stable
    norm = linpred.h2_norm(plant, ctrl)
    reference = _markov_h2(_rows(linpred.closed_loop(plant, ctrl), slice(0, 2)))
    assert norm.method == "lyapunov" and abs(norm.value - reference) <= 1e-10 * reference


def test_hinf_norm_of_an_output_feedback_loop_lies_above_the_grid():
    plant = linpred.DelaySystem([[0.0, 1.0], [-1.0, 0.2]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]], output_delays=[0.2])
    ctrl = linpred.ObserverPredictorFeedback(plant, linpred.place_gain(plant, [-1.0, -1.5]), 0.05,
                                             observer_poles=[-2.0, -2.5])
    norm = linpred.hinf_norm(plant, ctrl)
    grid, _ = _grid_max(_rows(linpred.closed_loop(plant, ctrl), slice(0, 2)))
    assert grid <= norm.value * (1 + 1e-9) and norm.value <= grid * 1.01
