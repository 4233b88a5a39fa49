"""The C export of controllers with a state of their own or a reference input, through their linear form.

Each case (integral action, feedforward tracking, the classic and the
filtered Smith predictor, a python-control PI, forms without a reference or
without a state) is compiled with ``-std=c99 -Wall -Wextra -Werror
-pedantic``, loaded with ctypes and stepped over 10^4 random ``(w_k, r_k)``
beside the Python controller (double), or checked one step at a time from
the code's own state against the form's recursion evaluated in NumPy from
the form's matrices (float, within the stated bounds).
"""

import re
import subprocess

import numpy as np
import pytest

import linpred
from linpred.export import _build
from linpred.loop.form import LinearForm

STEPS = 10_000
DT = 0.1


def _case(label):
    """``(controller, plant)``: the plant is None where the controller has no model."""
    if label in ("tracking", "feedforward", "tracking-output"):
        sensors = {"output_delays": [0.2]} if label == "tracking-output" else {}
        plant = linpred.DelaySystem([[0.0, 1.0], [-1.0, -0.5]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]], **sensors)
        if label == "feedforward":
            K = linpred.place_gain(plant, [-1.0, -2.0])
            return linpred.TrackingFeedback(plant, K, DT, outputs=0, integral=False), plant
        K = linpred.place_gain(linpred.with_integrators(plant, 0), [-1.0, -1.5, -2.0])
        if label == "tracking-output":
            return linpred.TrackingFeedback(plant, K, DT, outputs=0, measures="output",
                                            observer_poles=[-3.0, -4.0]), plant
        return linpred.TrackingFeedback(plant, K, DT, outputs=0), plant
    if label == "tracking-two":
        plant = linpred.DelaySystem([[-0.5, 1.0, 0.0], [0.0, -1.0, 0.5], [0.2, 0.0, -0.8]],
                                    [[1.0, 0.0], [0.0, 0.3], [0.0, 1.0]], [0.2, 0.5],
                                    C=[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        K = linpred.lqr_gain(linpred.with_integrators(plant, [0, 1]), np.eye(5), np.eye(2))
        return linpred.TrackingFeedback(plant, K, DT, outputs=[0, 1]), plant
    if label == "smith":
        plant = linpred.DelaySystem([[-1.0]], [[1.0]], [1.0], C=[[1.0]])
        return linpred.SmithPredictor(plant, linpred.simc_pi(1.0, 1.0, 1.0, DT), DT), plant
    if label == "smith-two":  # fractional input delays, two sensor delays, a static primary
        plant = linpred.DelaySystem([[-1.0, 0.3], [0.0, -0.7]], [[1.0, 0.0], [0.2, 1.0]], [0.45, 0.8],
                                    C=np.eye(2), output_delays=[0.1, 0.25])
        return linpred.SmithPredictor(plant, [[0.8, 0.0], [0.0, 0.6]], DT), plant
    if label == "filtered-smith":  # x' = x + u(t - 1): unstable
        plant = linpred.DelaySystem([[1.0]], [[1.0]], [1.0], C=[[1.0]])
        return linpred.FilteredSmithPredictor(plant, [[1.5]], DT), plant
    if label == "pi":
        plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.5], C=[[1.0]], output_delays=[0.2])
        return linpred.from_control(linpred.simc_pi(1.0, 1.0, 0.7, DT)), plant
    if label == "no-reference":  # an integrator on x with a past input read: p_r = 0
        form = LinearForm.build(DT, A_xi=[[0.9]], B_w=[[-0.1, 0.2]], C_xi=[[1.0]], D_w=[[-0.5, 0.1]],
                                H=[[[0.0]], [[0.0]], [[0.3]]], G=[[[0.05]]])
        return linpred.loop.FormFeedback(form), None
    if label == "static-output":  # q = 0, p_r = 0, no past input: the state struct is empty
        return linpred.loop.FormFeedback(LinearForm.build(DT, measures="output", D_w=[[-1.5, 0.25]])), None
    raise AssertionError(label)


CASES = ["tracking", "tracking-two", "tracking-output", "feedforward", "smith", "smith-two", "filtered-smith", "pi",
         "no-reference", "static-output"]


def _export(label, tmp_path, dtype, **options):
    controller, plant = _case(label)
    out = linpred.export_c(controller, tmp_path / "code", name="ctl", dtype=dtype, plant=plant, **options)
    return controller, controller.linear_form(), out


def _signals(form, rng, real=np.float64):
    """Random ``w_k`` and ``r_k``, rows (steps, p_w) and (steps, p_r), representable in `real`."""
    return (rng.standard_normal((STEPS, form.p_w)).astype(real).astype(float),
            rng.standard_normal((STEPS, form.p_r)).astype(real).astype(float))


def _recursion(form, xi, w, r, past):
    """``(u_k, xi_{k+1})`` of the form from its matrices; `past` (L, m) holds ``u_{k-1}, ..., u_{k-L}``."""
    u = form.C_xi @ xi + form.D_w @ w + form.D_r @ r
    nxt = form.A_xi @ xi + form.B_w @ w + form.B_r @ r
    for lag in range(1, form.history_length + 1):
        u = u + form.H[lag] @ past[lag - 1]
        nxt = nxt + form.G[lag] @ past[lag - 1]
    return u, nxt + form.G[0] @ u


def _absolute(form):
    """The form with every matrix in absolute value: its recursion on ``|data|`` is the size of the terms summed."""
    return LinearForm.build(form.dt, measures=form.measures, **{
        key: np.abs(getattr(form, key)) for key in ("A_xi", "B_w", "B_r", "G", "C_xi", "D_w", "D_r", "H")})


@pytest.mark.parametrize("label", CASES)
def test_double_matches_the_python_controller(label, tmp_path, compiler):
    """10^4 random steps: u_k to 1e-13 of the size of its terms, xi_k to 1e-12 of the state's size so far."""
    controller, form, out = _export(label, tmp_path, "double")
    code = _build.CompiledForm(out, tmp_path, compiler=compiler)
    ws, rs = _signals(form, np.random.default_rng(26))
    u_c, xi_c = code.run_form(code.new_state(), ws, rs)
    history = controller.new_history()
    absolute = _absolute(form)
    largest = 0.0
    for k in range(STEPS):
        data = (history.state, ws[k], rs[k], history.window().T)
        u_size, xi_size = _recursion(absolute, *(np.abs(d) for d in data))
        u = controller.control(k * DT, ws[k], history, rs[k])
        history.push(u)
        assert np.all(np.abs(u_c[k] - u) <= 1e-13 * u_size), (k, u_c[k], u)
        largest = max(largest, float(np.abs(history.state).max(initial=0.0)))
        assert np.all(np.abs(xi_c[k] - history.state) <= 1e-12 * (xi_size + largest)), (k, xi_c[k], history.state)
    assert np.abs(u_c).max() > 1.0  # the inputs are not trivially zero
    assert code.state_size == out.state_bytes


@pytest.mark.parametrize("label", CASES)
def test_float_within_the_stated_bounds(label, tmp_path, compiler):
    """Each step of the float code against the form's recursion in double from the code's own state and inputs."""
    _, form, out = _export(label, tmp_path, "float")
    double = linpred.export_c(form, tmp_path / "double", name="ctl", stability=False)  # Python's own rounding
    code = _build.CompiledForm(out, tmp_path, compiler=compiler)
    ws, rs = _signals(form, np.random.default_rng(27), np.float32)
    u_c, xi_c = (a.astype(float) for a in code.run_form(code.new_state(), ws, rs))
    beta = out.rounding_bound + double.rounding_bound
    eta = out.state_bound + double.state_bound
    m, L = form.m, form.history_length
    past = np.zeros((L, m))
    xi = np.zeros(form.q)
    worst = 0.0
    for k in range(STEPS):
        size = max(np.abs(xi).max(initial=0.0), np.abs(ws[k]).max(), np.abs(rs[k]).max(initial=0.0),
                   np.abs(past).max(initial=0.0))
        u, nxt = _recursion(form, xi, ws[k], rs[k], past)
        assert np.all(np.abs(u_c[k] - u) <= beta * size), (k, u_c[k], u, beta * size)
        assert np.all(np.abs(xi_c[k] - nxt) <= eta * size), (k, xi_c[k], nxt, eta * size)
        worst = max(worst, float((np.abs(u_c[k] - u) / (beta * size)).max()))
        xi, past = xi_c[k], np.vstack([u_c[k], past])[:L]
    assert worst > 1e-4, "errors at double level: the code did not run in single precision"
    assert code.state_size == out.state_bytes


@pytest.mark.parametrize("dtype", ["double", "float"])
def test_load_history_and_xi_match_the_controller(dtype, tmp_path, compiler):
    controller, form, out = _export("tracking-two", tmp_path, dtype)
    code = _build.CompiledForm(out, tmp_path, compiler=compiler)
    rng = np.random.default_rng(8)
    real = np.float32 if dtype == "float" else np.float64
    past = rng.standard_normal((form.m, form.history_length)).astype(real).astype(float)
    xi0 = rng.standard_normal(form.q).astype(real).astype(float)
    ws, rs = (a[:200] for a in _signals(form, rng, real))
    state = code.new_state(past, xi0)
    assert np.array_equal(code.xi(state), xi0)
    u_c = code.run(state, ws, rs).astype(float)
    history = controller.load_history(past, estimate=xi0)
    tolerance = 1e-13 if dtype == "double" else 1e-4
    for k in range(200):
        u = controller.control(k * DT, ws[k], history, rs[k])
        history.push(u)
        assert np.allclose(u_c[k], u, rtol=tolerance, atol=tolerance * np.abs(u).max()), k
    zero = code.run(code.new_state(np.zeros_like(past), np.zeros(form.q)), ws[:5], rs[:5])
    assert np.array_equal(zero, code.run(code.new_state(), ws[:5], rs[:5]))  # loading zeros is init


def test_only_the_lags_read_are_held_and_zero_blocks_skipped(tmp_path):
    controller, form, out = _export("smith", tmp_path, "double")
    assert [lag for lag in range(1, 11) if np.any(form.G[lag]) or np.any(form.H[lag])] == [10]
    assert out.lags == (10,) and out.depths.tolist() == [10]  # the delayed model reads u_(k-10) only
    assert out.state_bytes == 8 * (form.q + 10) + 8  # xi, the ring, its head and padding
    source = out.source.read_text()
    assert "u_(k-10..k-10)[0]" in source and "u_(k-1.." not in source  # lags 1..9 neither stored nor multiplied
    dense = form.q * (form.q + form.p_w + form.p_r + form.m + 10 * form.m) + form.m * (form.q + form.p_w + form.p_r)
    assert out.nonzeros < dense / 2 and out.flops == 2 * out.nonzeros
    assert "r + 0" in source and "w + 0" in source  # both the measurement and the reference are read
    controller, form, out = _export("tracking", tmp_path / "two", "double")
    assert out.lags == (1, 2, 3) and out.depths.tolist() == [3] and out.q == 1 and out.p_r == 1


def test_header_states_the_controller(tmp_path):
    controller, form, out = _export("tracking-output", tmp_path, "double")
    text = out.header.read_text()
    assert "TrackingFeedback (integral action) tracking (y[0])" in text
    assert "void ctl_step(ctl_state *s, const double *w, const double *r, double *u);" in text
    assert "void ctl_load_xi(ctl_state *s, const double *xi);" in text and "void ctl_xi(const ctl_state" in text
    for macro, value in (("Q", form.q), ("W", 1), ("R", 1), ("M", 1), ("HISTORY", form.history_length)):
        assert f"#define CTL_{macro} {value} " in text
    assert f"q = {form.q} controller states xi = ({', '.join(form.labels)})" in text
    assert "w_k = the measured outputs y_k; r_k the reference (1 signal(s))" in text
    assert "sensor delays Dy = [0.2] s" in text and f"{out.flops} flops per step" in text
    assert f"state {out.state_bytes} B" in text and f"lags {_ranges(out.lags)}" in text
    for symbol, values in (("beta", out.rounding_bound), ("eta", out.state_bound)):
        shown = re.search(rf"{symbol} = \[([^\]]*)\] \(rounded up", text).group(1)
        shown = np.array([float(v) for v in shown.split(",")])
        assert np.all(shown >= values) and np.allclose(shown, values, rtol=1e-3)
    exact = linpred.loop_stability(_case("tracking-output")[1], _case("tracking-output")[0]).spectral_radius
    assert f"spectral radius {exact:.12g} (stable)" in text
    assert "A controller with a state of its own (q=3, p_r=1 reference(s), reading the measured outputs)" \
        in out.summary


def _ranges(lags):
    return f"{lags[0]}..{lags[-1]}" if len(lags) > 1 else f"{lags[0]}"


def test_without_a_reference_r_may_be_null(tmp_path, compiler):
    controller, form, out = _export("no-reference", tmp_path, "double")
    text = out.header.read_text()
    assert "#define CTL_R 0  /* references r_k (0: r is not read, pass NULL) */" in text
    assert "(void)r;" in out.source.read_text() and out.stability is None  # no model: no loop
    _, _, static = _export("static-output", tmp_path / "static", "double")
    assert static.state_bytes == 1 and "unsigned char unused;" in static.header.read_text()
    assert _build.CompiledForm(static, tmp_path, compiler=compiler).state_size == 1


def test_float_stability_is_of_the_rounded_form(tmp_path):
    controller, plant = _case("smith")
    out = linpred.export_c(controller, tmp_path / "float", dtype="float")
    assert out.stability_double.spectral_radius == linpred.loop_stability(plant, controller).spectral_radius
    rounded = linpred.loop_stability(plant, controller.linear_form().rounded(np.float32)).spectral_radius
    assert out.spectral_radius == rounded and out.spectral_radius != out.spectral_radius_double
    assert abs(out.spectral_radius - out.spectral_radius_double) <= 1e-5


def test_generated_code_has_no_dynamic_memory_and_no_vla(tmp_path, compiler):
    _, _, out = _export("smith-two", tmp_path, "double")
    for path in (out.header, out.source):
        text = path.read_text()
        assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\b", text)
        assert "#include <" not in text
    strict = _build.FLAGS + ("-Wvla", "-Werror=vla")
    done = subprocess.run([compiler, *strict, "-c", str(out.source), "-o", str(tmp_path / "ctl.o")],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr


# --- refusals ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("anti_windup", [None, 2.0, "conditional"])
def test_refuses_a_saturated_controller(anti_windup, tmp_path):
    plant = _case("tracking")[1]
    K = linpred.place_gain(linpred.with_integrators(plant, 0), [-1.0, -1.5, -2.0])
    ctrl = linpred.TrackingFeedback(plant, K, DT, outputs=0, saturation=2.0, anti_windup=anti_windup)
    windup = "" if anti_windup is None else re.escape(f", anti_windup={anti_windup!r}")
    with pytest.raises(ValueError, match=rf"\(TrackingFeedback\) clips its input to actuator limits \(saturation="
                                         rf"\(\[-2.0\], \[2.0\]\){windup}\): the saturated loop is not linear.*"
                                         r"Build it without saturation="):
        linpred.export_c(ctrl, tmp_path)
    assert not list(tmp_path.iterdir())  # refused before anything is written


def test_refuses_a_plant_of_other_dimensions(tmp_path):
    controller, _ = _case("pi")
    other = linpred.DelaySystem(np.eye(2), np.eye(2)[:, :1], [0.1], C=np.eye(2))
    with pytest.raises(ValueError, match=r"`plant` has m=1, p=2; the controller was built for m=1, p=1"):
        linpred.export_c(controller, tmp_path, plant=other)
    controller, _ = _case("tracking")
    with pytest.raises(ValueError, match=r"`plant` has n=1, m=1; the controller was built for n=2, m=1"):
        linpred.export_c(controller, tmp_path, plant=_case("smith")[1])


def test_refuses_float_beyond_its_range(tmp_path):
    form = LinearForm.build(DT, A_xi=[[0.5]], B_w=[[1e39]], C_xi=[[1.0]], D_w=[[1.0]], D_r=[[1.0]])
    with pytest.raises(ValueError, match=r"dtype='float' refused: the rounding bound of output 1 .* beyond the "
                                         r"largest float .* \(Outputs 0..0 are u_k, 1.. the next state "
                                         r"xi_\(k\+1\)\.\)"):
        linpred.export_c(linpred.loop.FormFeedback(form), tmp_path, dtype="float")


@pytest.mark.parametrize("label", ["tracking", "smith", "pi"])
def test_design_files_refuse_them_and_point_at_export_c(label, tmp_path):
    controller, _ = _case(label)
    with pytest.raises(TypeError, match=rf"found {type(controller).__name__}, a controller with a state of its own "
                                        r"or a reference input.*linpred.export_c\(controller, directory\)"):
        linpred.save_design(tmp_path / "design.npz", controller)
    assert not list(tmp_path.iterdir())
