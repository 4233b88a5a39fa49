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


# From the reference, and to the tracking error r - C_r x.

#: A 10% model error on an unstable plant whose position is tracked (as in test_tracking.py).
TRACK_MODEL = linpred.DelaySystem([[0.0, 1.0], [0.5, -1.0]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]])
TRACK_PLANT = linpred.DelaySystem([[0.0, 1.1], [0.55, -1.1]], [[0.0], [0.9]], [0.3], C=[[1.0, 0.0]])


def _tracking(integral=True):
    if integral:
        K = linpred.place_gain(linpred.with_integrators(TRACK_MODEL, 0), [-0.8, -2.0, -3.0])
    else:
        K = linpred.place_gain(TRACK_MODEL, [-1.0, -2.0])
    return linpred.TrackingFeedback(TRACK_MODEL, K, 0.05, outputs=0, integral=integral)


def _pulse(rows, steps):
    """A unit pulse at k = 0 on every row, (rows, steps + 1)."""
    pulse = np.zeros((rows, steps + 1))
    pulse[:, 0] = 1.0
    return pulse


def _error_response(plant, loop, C_r, theta, source):
    """``G(e^{i theta})`` from `source` ("load": d, else r) to ``e = r - C_r x``, from the lifted matrices."""
    B = loop.E if source == "load" else loop.R
    X = np.linalg.solve(np.exp(1j * theta) * np.eye(loop.order) - loop.M, B)[:plant.n]
    direct = np.zeros((C_r.shape[0], B.shape[1])) if source == "load" else np.eye(C_r.shape[0])
    return direct - C_r @ X


@pytest.mark.parametrize("outputs", ["tracking_error", "xu"])
def test_h2_norm_from_the_reference_is_the_sum_of_squares_of_the_simulated_pulse_response(outputs):
    """A unit reference pulse at k = 0 from rest: sum_k ||output_k||^2 of the run (direct terms e_0 = 1, D_r)."""
    ctrl, steps = _tracking(), 1600
    run = linpred.simulate(TRACK_PLANT, ctrl, [0.0, 0.0], T=steps * 0.05, reference=_pulse(1, steps))
    signal = run.tracking_error if outputs == "tracking_error" else np.vstack([run.x, run.u])
    assert np.abs(signal[:, -50:]).max() < 1e-10 * np.abs(signal).max()  # the response has died out
    norm = linpred.h2_norm(TRACK_PLANT, ctrl, inputs="reference", outputs=outputs)
    assert norm.value == pytest.approx(np.sqrt(np.sum(signal ** 2)), rel=1e-9)
    assert norm.inputs == "reference" and np.isnan(norm.per_sqrt_dt) and "from the reference" in norm.summary
    if outputs == "tracking_error":
        assert norm.outputs == ("e_y[0]",) and abs(run.tracking_error[0, 0] - 1.0) == 0


def test_h2_norm_from_the_load_to_the_tracking_error_is_the_simulated_sum_and_minus_the_tracked_state():
    ctrl, steps = _tracking(), 1600
    run = linpred.simulate(TRACK_PLANT, ctrl, [0.0, 0.0], T=steps * 0.05, reference=0.0,
                           disturbance=_pulse(1, steps))
    norm = linpred.h2_norm(TRACK_PLANT, ctrl, outputs="tracking_error")
    assert norm.value == pytest.approx(np.sqrt(np.sum(run.tracking_error ** 2)), rel=1e-9)
    assert norm.value == pytest.approx(linpred.h2_norm(TRACK_PLANT, ctrl, outputs=["x[0]"]).value, rel=1e-12)
    assert norm.per_sqrt_dt == pytest.approx(norm.value / np.sqrt(0.05), rel=1e-14)


@pytest.mark.parametrize("source", ["reference", "load"])
def test_hinf_norm_to_the_tracking_error_lies_between_a_dense_grid_maximum_and_one_percent_above(source):
    ctrl = _tracking()
    loop = linpred.lifted_loop(TRACK_PLANT, ctrl)
    theta = np.linspace(0.0, np.pi, 20001)
    grid = max(np.linalg.svd(_error_response(TRACK_PLANT, loop, ctrl.tracked_outputs, t, source),
                             compute_uv=False)[0] for t in theta)
    norm = linpred.hinf_norm(TRACK_PLANT, ctrl, inputs=source, outputs="tracking_error")
    # value is attained and upper certified: value <= norm <= upper = (1 + 2 rtol) value, and grid <= norm
    assert grid <= norm.upper <= 1.01 * grid and grid <= norm.value * (1 + 2e-6) and norm.value <= norm.upper
    assert norm.inputs == source and f"from {'the reference' if source == 'reference' else 'the load'}" in norm.summary


def test_an_integral_controller_has_no_error_at_dc_from_the_reference_nor_from_a_constant_load():
    """G(1) from r and from d to e is zero under the model error; the feedforward law leaves a load error."""
    import linpred.analysis.sampled.norms as norms

    for integral in (True, False):
        ctrl = _tracking(integral)
        loop = linpred.lifted_loop(TRACK_PLANT, ctrl)
        C_r = ctrl.tracked_outputs
        from_r = _error_response(TRACK_PLANT, loop, C_r, 0.0, "reference")
        from_d = _error_response(TRACK_PLANT, loop, C_r, 0.0, "load")
        realized = [norms._gain(*norms._selected(TRACK_PLANT, ctrl, "tracking_error", source, None)[:3], 0.0)
                    for source in ("reference", "load")]  # the realization the norms take, z^-1 G(z) from r
        assert realized == pytest.approx([np.abs(from_r).max(), np.abs(from_d).max()], rel=1e-9, abs=1e-12)
        if integral:
            assert np.abs(from_r).max() < 1e-12 and np.abs(from_d).max() < 1e-12
        else:  # the model error and the load leave offsets
            assert np.abs(from_r).max() > 1e-3 and np.abs(from_d).max() > 0.1


def test_a_python_control_pi_tracks_the_outputs_named_by_tracked():
    import control

    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
    pi = linpred.from_control(control.sample_system(control.tf([1.0, 0.5], [2.0, 0.0]), 0.1, "zoh"))
    steps = 800
    run = linpred.simulate(plant, pi, [0.0], T=steps * 0.1, reference=_pulse(1, steps))
    error = run.r - plant.C @ run.x
    for tracked in ("y[0]", [0], [[1.0]]):
        norm = linpred.h2_norm(plant, pi, inputs="reference", outputs="tracking_error", tracked=tracked)
        assert norm.value == pytest.approx(np.sqrt(np.sum(error ** 2)), rel=1e-9)
    assert linpred.hinf_norm(plant, pi, outputs="tracking_error", tracked=0).value > 0


def test_the_reference_and_the_tracking_error_are_refused_where_there_are_none():
    plant, ctrl = _loop()
    with pytest.raises(ValueError, match=r"`inputs`='reference' needs .*but PredictorFeedback reads no reference"):
        linpred.h2_norm(plant, ctrl, inputs="reference")
    with pytest.raises(ValueError, match=r"'tracking_error' needs .*reads no reference"):
        linpred.hinf_norm(plant, ctrl, outputs="tracking_error")
    with pytest.raises(ValueError, match=r"`tracked` names .*reads no reference"):
        linpred.h2_norm(plant, ctrl, tracked=0)
    with pytest.raises(ValueError, match=r"`inputs` must be one of \('load', 'reference'\).*found 'noise'"):
        linpred.h2_norm(plant, ctrl, inputs="noise")
    import control

    siso = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2], C=[[1.0]])
    pi = linpred.from_control(control.sample_system(control.tf([1.0, 0.5], [2.0, 0.0]), 0.1, "zoh"))
    with pytest.raises(ValueError, match=r"outputs FormFeedback tracks are not known.*tracked=\.\.\."):
        linpred.h2_norm(siso, pi, outputs="tracking_error")
    assert linpred.h2_norm(siso, pi, inputs="reference").outputs == ("x[0]",)  # no error asked: nothing to know
    with pytest.raises(ValueError, match=r"`tracked` gives 2 tracked output\(s\).*reads 1 reference signal"):
        linpred.h2_norm(siso, pi, outputs="tracking_error", tracked=[[1.0], [2.0]])
    with pytest.raises(ValueError, match=r"found 'e_y\[0\]'"):  # the errors' names need the tracked outputs
        linpred.h2_norm(siso, pi, outputs=["e_y[0]"])
    assert linpred.h2_norm(siso, pi, outputs=["e_y[0]", "u[0]"], tracked=0).outputs == ("e_y[0]", "u[0]")


def test_a_smith_predictor_from_the_reference_to_the_error_is_its_simulated_pulse_response():
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [1.0], C=[[1.0]])
    smith = linpred.SmithPredictor(plant, linpred.simc_pi(1.0, 1.0, 0.5, 0.1), 0.1)
    mismatched = plant.with_delays([1.1])
    steps = 1500
    run = linpred.simulate(mismatched, smith, [0.0], T=steps * 0.1, reference=_pulse(1, steps))
    error = run.r - plant.C @ run.x
    assert np.abs(error[:, -50:]).max() < 1e-10
    norm = linpred.h2_norm(mismatched, smith, inputs="reference", outputs="tracking_error", tracked="y[0]")
    assert norm.value == pytest.approx(np.sqrt(np.sum(error ** 2)), rel=1e-9)
    loop = linpred.lifted_loop(mismatched, smith)
    grid = max(abs(_error_response(plant, loop, plant.C, t, "reference")[0, 0]) for t in np.linspace(0, np.pi, 5001))
    peak = linpred.hinf_norm(mismatched, smith, inputs="reference", outputs="tracking_error", tracked=0)
    assert grid <= peak.upper <= 1.01 * grid and peak.outputs == ("e_y[0]",)
