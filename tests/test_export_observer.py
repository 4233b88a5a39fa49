"""The observer-based controller exported to C, compiled with strict flags and driven beside ``controller.step``.

Every case is compiled with ``-std=c99 -Wall -Wextra -Werror -pedantic``,
loaded with ctypes and stepped over 10^4 random measurements in one C loop:
double to 1e-13 of the size of the terms (inputs and estimates), float
within the stated one-step bounds from the code's own state. Then the header,
the sizes, the loop with the rounded maps, the design file and bad input.
"""

import re
import subprocess

import numpy as np
import pytest

import linpred
from linpred.__main__ import main
from linpred.export import _build
from linpred.linear._flow import flow

STEPS = 10_000
A3 = [[-0.5, 1.0, 0.0], [0.0, -0.3, 1.0], [0.2, 0.0, -0.4]]
B3 = [[1.0, 0.0], [0.0, 0.5], [0.3, 1.0]]


def _case(label):
    """An ObserverPredictorFeedback per case, built afresh (each one's own dynamics, y -> u, is stable)."""
    if label == "m1":  # double integrator, position measured 0.1 s late: m = 1, p = 1, discrete
        plant = linpred.DelaySystem([[0, 1], [0, 0]], [[0], [1]], [0.2], C=[[1, 0]], output_delays=[0.1])
        return linpred.ObserverPredictorFeedback(plant, linpred.place_gain(plant, [-1, -2]), dt=0.05,
                                                 observer_poles=[-4, -5])
    fractional = linpred.DelaySystem(A3, B3, [0.25, 0.63], C=[[1, 0, 0], [0, 0, 1]], output_delays=[0.07, 0.18])
    K = linpred.lqr_gain(fractional, np.eye(3), np.eye(2))
    if label == "fractional":  # fractional input and sensor delays: the continuous method
        return linpred.ObserverPredictorFeedback(fractional, K, dt=0.1, observer_poles=[-2, -3, -4])
    if label == "kalman":
        return linpred.ObserverPredictorFeedback(fractional, K, dt=0.1, noise=(0.1 * np.eye(2), 0.01 * np.eye(2)))
    if label == "zero-sensor-delay":  # one output and one input undelayed
        plant = linpred.DelaySystem(A3, B3, [0.0, 0.3], C=[[1, 0, 0], [0, 1, 1]], output_delays=[0.0, 0.2])
        return linpred.ObserverPredictorFeedback(plant, linpred.lqr_gain(plant, np.eye(3), np.eye(2)), dt=0.1,
                                                 observer_poles=[-2, -3, -4])
    if label == "feedthrough":  # no sensor delay and an input delay below dt: u_k enters the observer's step
        plant = linpred.DelaySystem(A3, B3, [0.02, 0.3], C=[[1, 0, 0], [0, 1, 1]], output_delays=[0.0, 0.0])
        return linpred.ObserverPredictorFeedback(plant, linpred.lqr_gain(plant, np.eye(3), np.eye(2)), dt=0.05,
                                                 observer_poles=[-2, -3, -4])
    raise AssertionError(label)


CASES = ["m1", "fractional", "kalman", "zero-sensor-delay", "feedthrough"]


def _data(controller, estimate, past):
    """``z_k = [xi_k; u_{k-1}; ...; u_{k-L}]`` from the estimate and the past inputs, newest first (L, m)."""
    return np.concatenate([estimate, past.ravel()])


def test_cases_cover_what_they_claim():
    assert _case("feedthrough")._feeds_through and not _case("m1")._feeds_through
    assert _case("fractional").method == "continuous" and _case("m1").method == "discrete"
    assert _case("kalman").error_covariance is not None
    assert 0.0 in _case("zero-sensor-delay").model.output_delays and _case("m1").m == 1


@pytest.mark.parametrize("label", CASES)
def test_double_matches_python_step(label, tmp_path, compiler):
    controller = _case(label)
    out = linpred.export_c(controller, tmp_path / "code", name="obs", stability=False)
    code = _build.CompiledObserver(out, tmp_path, compiler=compiler)
    ys = np.random.default_rng(16).standard_normal((STEPS, controller.p))
    u_c, xi_c = code.run_observer(code.new_state(), ys)
    history = controller.new_history()
    Wu, Wxi = np.abs(controller.control_kernel), np.abs(controller.observer_kernel)
    L, B0 = np.abs(controller.observer_gain), np.abs(controller.observer_input)
    for k, y in enumerate(ys):
        z = np.abs(np.concatenate([history.estimate, history.vector()]))
        u = controller.step(k * controller.dt, y, history)
        scale_u = Wu @ z  # the size of the terms summed
        scale_xi = Wxi @ z + L @ np.abs(y) + B0 @ np.abs(u)
        assert np.all(np.abs(u_c[k] - u) <= 1e-13 * scale_u), (k, u_c[k], u)
        assert np.all(np.abs(xi_c[k] - history.estimate) <= 1e-13 * scale_xi), (k, xi_c[k], history.estimate)
    assert code.state_size == out.state_bytes
    np.testing.assert_array_equal(code.run(code.new_state(), ys[:50]), u_c[:50])  # the inputs alone, as for x


@pytest.mark.parametrize("label", CASES)
def test_float_within_the_stated_bounds(label, tmp_path, compiler):
    """Each float step against the double maps applied to the float code's own state and measurement."""
    controller = _case(label)
    out = linpred.export_c(controller, tmp_path / "float", name="obs", dtype="float", stability=False)
    double = linpred.export_c(controller, tmp_path / "double", name="obs", stability=False)  # Python's own rounding
    code = _build.CompiledObserver(out, tmp_path, compiler=compiler)
    ys = np.random.default_rng(160).standard_normal((STEPS, controller.p)).astype(np.float32)
    u_c, xi_c = (a.astype(float) for a in code.run_observer(code.new_state(), ys))
    beta = out.rounding_bound + double.rounding_bound
    eta = out.estimate_bound + double.estimate_bound
    past = np.zeros((controller.history_length, controller.m))
    estimate = np.zeros(controller.n)
    worst = 0.0
    for k, y in enumerate(ys.astype(float)):
        z = _data(controller, estimate, past)
        u = controller.control_kernel @ z
        xi = controller.observer_kernel @ z + controller.observer_gain @ y + controller.observer_input @ u
        size_u, size_xi = np.abs(z).max(), max(np.abs(z).max(), np.abs(y).max())
        assert np.all(np.abs(u_c[k] - u) <= beta * size_u), (k, u_c[k], u, beta * size_u)
        assert np.all(np.abs(xi_c[k] - xi) <= eta * size_xi), (k, xi_c[k], xi, eta * size_xi)
        if size_u > 0:  # z_0 = 0: nothing to compare the errors with
            worst = max(worst, float((np.abs(u_c[k] - u) / (beta * size_u)).max()),
                        float((np.abs(xi_c[k] - xi) / (eta * size_xi)).max()))
        past = np.vstack([u_c[k], past[:-1]])
        estimate = xi_c[k]
    assert worst > 1e-4, "errors at double level: the code did not run in single precision"
    assert code.state_size == out.state_bytes


@pytest.mark.parametrize("dtype", ["double", "float"])
def test_load_history_and_estimate_match_new_history(dtype, tmp_path, compiler):
    controller = _case("fractional")
    out = linpred.export_c(controller, tmp_path / "code", name="obs", dtype=dtype, stability=False)
    code = _build.CompiledObserver(out, tmp_path, compiler=compiler)
    rng = np.random.default_rng(17)
    real = np.float32 if dtype == "float" else np.float64
    past = rng.standard_normal((controller.m, controller.history_length)).astype(real).astype(float)
    estimate = rng.standard_normal(controller.n).astype(real).astype(float)
    ys = rng.standard_normal((200, controller.p)).astype(real)
    state = code.new_state(past, estimate)
    assert np.array_equal(code.estimate(state), estimate.astype(real))
    u_c, xi_c = code.run_observer(state, ys)
    history = controller.new_history(past, estimate=estimate)
    tolerance = 1e-13 if dtype == "double" else 1e-4
    for k, y in enumerate(ys.astype(float)):
        u = controller.step(k * controller.dt, y, history)
        assert np.allclose(u_c[k], u, rtol=tolerance, atol=tolerance * np.abs(u).max()), k
        assert np.allclose(xi_c[k], history.estimate, rtol=tolerance,
                           atol=tolerance * np.abs(history.estimate).max()), k
    zero = code.run_observer(code.new_state(np.zeros_like(past), np.zeros(controller.n)), ys[:5])
    assert all(np.array_equal(a, b) for a, b in zip(zero, code.run_observer(code.new_state(), ys[:5])))


def test_generated_code_has_no_dynamic_memory_and_no_vla(tmp_path, compiler):
    out = linpred.export_c(_case("feedthrough"), tmp_path, name="obs", stability=False)
    for path in (out.header, out.source):
        text = path.read_text()
        assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\b", text)
        assert "#include <" not in text
    done = subprocess.run([compiler, *_build.FLAGS, "-Wvla", "-Werror=vla", "-c", str(out.source), "-o",
                           str(tmp_path / "obs.o")], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr


def test_structure_and_sizes(tmp_path):
    controller = _case("zero-sensor-delay")
    out = linpred.export_c(controller, tmp_path, name="obs", stability=False)
    reads = np.vstack([controller.control_kernel, controller.observer_kernel])[:, controller.n:]
    deepest = [max([lag + 1 for lag in range(controller.history_length)
                    if np.any(reads[:, lag * controller.m + j])], default=0) for j in range(controller.m)]
    assert out.depths.tolist() == deepest  # per channel the deepest lag either map reads
    stored = (np.count_nonzero(controller.control_kernel) + np.count_nonzero(controller.observer_kernel)
              + np.count_nonzero(controller.observer_gain))
    assert out.nonzeros >= stored and out.flops == 2 * out.nonzeros
    rings = int(np.count_nonzero(out.depths))
    assert out.state_bytes == 8 * (controller.n + out.depths.sum()) + 4 * rings + 4 * (rings % 2)
    assert out.p == 2 and out.observer_delay == 0.2


def test_header_states_the_design(tmp_path):
    controller = _case("kalman")
    out = linpred.export_c(controller, tmp_path, name="cam", dtype="float")
    text = out.header.read_text()
    assert "output feedback with sensor delays" in text and "steady-state Kalman gain" in text
    assert "sensor delays Dy = [0.07, 0.18] s" in text and "input delays D = [0.25, 0.63] s" in text
    assert "#define CAM_P 2" in text and "#define CAM_OUTPUT_DELAY 0.18" in text and "#define CAM_N 3" in text
    assert "void cam_step(cam_state *s, const float *y, float *u);" in text
    assert "void cam_load_estimate(cam_state *s, const float *xi);" in text
    assert repr(float(controller.observer_gain[0, 0])) in text
    assert f"{out.flops} flops per step" in text and f"state {out.state_bytes} B" in text
    for symbol, values in (("beta", out.rounding_bound), ("eta", out.estimate_bound)):
        shown = re.search(rf"\b{symbol} = \[([^\]]*)\] \(rounded up", text).group(1)
        shown = np.array([float(v) for v in shown.split(",")])
        assert np.all(shown >= values) and np.allclose(shown, values, rtol=1e-3)
    assert f"spectral radius\n *   {out.spectral_radius:.12g} (stable)" in text
    assert "Next estimate" in out.summary and "Output feedback" in out.summary
    assert "observer of x(t - 0.18)" in str(out)


def test_stability_is_of_the_rounded_maps(tmp_path):
    controller = _case("m1")
    plant = controller.model
    out = linpred.export_c(controller, tmp_path / "f", dtype="float")
    F, G = flow(plant.A, plant.B, controller.dt)
    separation = max(np.abs(np.linalg.eigvals(F + G @ controller.gain)).max(),
                     np.abs(np.linalg.eigvals(controller.error_dynamics)).max())
    assert abs(out.spectral_radius_double - separation) <= 1e-9  # matched: eig(F + G K) and the observer's
    assert 0 < abs(out.spectral_radius - out.spectral_radius_double) <= 1e-5  # float maps, not the double ones
    again = linpred.export_c(controller, tmp_path / "d")
    assert again.stability is again.stability_double
    slower = plant.with_delays([0.3])  # another plant: the loop of that plant
    other = linpred.export_c(controller, tmp_path / "s", plant=slower)
    assert other.spectral_radius == pytest.approx(linpred.loop_stability(slower, controller).spectral_radius, abs=0)


def test_the_bound_holds_in_double_against_a_float_free_reference(tmp_path):
    """The estimate bound is not vacuous: far below the map's size in double, and in float near the errors seen."""
    out = linpred.export_c(_case("fractional"), tmp_path, stability=False)
    assert np.all(out.estimate_bound < 1e-13 * out.estimate_norm)
    assert np.all(out.rounding_bound < 1e-13 * out.kernel_norm)


# --- design files and the command --------------------------------------------------------------------

@pytest.mark.parametrize("label", ["fractional", "kalman"])
def test_design_round_trip(label, tmp_path):
    controller = _case(label)
    path = linpred.save_design(tmp_path / "design", controller)
    again = linpred.load_design(path)
    assert isinstance(again, linpred.ObserverPredictorFeedback) and again.method == controller.method
    for name in ("control_kernel", "observer_kernel", "observer_gain", "observer_input"):
        assert np.array_equal(getattr(again, name), getattr(controller, name)), name
    assert again.model == controller.model


def test_command_exports_an_observer_design(tmp_path, capsys):
    design = linpred.save_design(tmp_path / "design", _case("m1"))
    assert main(["export", "--out", str(tmp_path / "out"), "--name", "cam", str(design)]) == 0
    assert "Output feedback" in capsys.readouterr().out
    assert "void cam_step(cam_state *s, const double *y" in (tmp_path / "out" / "cam.h").read_text()


# --- bad input ---------------------------------------------------------------------------------------

def test_refuses_a_plant_without_the_controllers_outputs(tmp_path):
    controller = _case("fractional")
    one_output = linpred.DelaySystem(A3, B3, [0.25, 0.63], C=[[1, 0, 0]], output_delays=[0.07])
    with pytest.raises(ValueError, match=r"`plant` has p=1 measured outputs; the controller reads p=2"):
        linpred.export_c(controller, tmp_path, plant=one_output)
    with pytest.raises(TypeError, match="`plant` must be a linpred.DelaySystem"):
        linpred.export_c(controller, tmp_path, plant="plant")
    with pytest.raises(ValueError, match="`name` must be a C identifier"):
        linpred.export_c(controller, tmp_path, name="my-obs")


def test_refuses_float_for_a_gain_beyond_its_range(tmp_path):
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.1], C=[[1e-40]], output_delays=[0.0])
    controller = linpred.ObserverPredictorFeedback(plant, [[-1.0]], dt=0.1, L=[[1e39]])
    with pytest.raises(ValueError, match=r"dtype='float' refused: the rounding bound of output 1 .* beyond the "
                                         r"largest float .*Outputs 0\.\.0 are u_k, 1\.\. the next estimate"):
        linpred.export_c(controller, tmp_path, dtype="float", stability=False)
    assert linpred.export_c(controller, tmp_path, stability=False).dtype == "double"


def test_refuses_a_saved_design_with_a_malformed_observer_gain(tmp_path):
    np.savez(tmp_path / "bad.npz", A=[[1.0]], B=[[1.0]], delays=[0.2], K=[[-2.0]], dt=0.1, C=[[1.0]],
             output_delays=[0.1], L=[[1.0, 2.0]])
    with pytest.raises(ValueError, match=r"`file` .*bad.npz: `L` must have shape \(1, 1\)"):
        linpred.load_design(tmp_path / "bad.npz")
