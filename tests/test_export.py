"""The exported C code, compiled with strict flags and driven beside the Python controller.

Where a C compiler is found, every case is compiled with ``-std=c99 -Wall
-Wextra -Werror -pedantic`` into a shared library, loaded with ctypes and
stepped over 10^4 random states (in one C loop) beside ``controller.step``:
double to 1e-13 of the size of the terms, float within the stated rounding
bound. Then the bad inputs, the design file and the command.
"""

import re
import subprocess
import warnings

import numpy as np
import pytest

import linpred
from linpred.__main__ import main
from linpred.export import _build, _checks
from linpred.linear._flow import flow

STEPS = 10_000


def _random_plant(rng, n, delays):
    A = rng.standard_normal((n, n)) * 0.5
    B = rng.standard_normal((n, len(delays)))
    return linpred.DelaySystem(A, B, delays)


def _case(label):
    """``(controller, plant)`` of each case, built afresh."""
    rng = np.random.default_rng(sum(map(ord, label)))
    if label == "discrete":
        plant = _random_plant(rng, 3, [0.2, 0.5])
        return linpred.PredictorFeedback(plant, linpred.lqr_gain(plant, np.eye(3), np.eye(2)), dt=0.1), plant
    if label == "continuous-fractional":
        plant = _random_plant(rng, 3, [0.25, 0.63])
        K = linpred.lqr_gain(plant, np.eye(3), np.eye(2))
        return linpred.PredictorFeedback(plant, K, dt=0.1, method="continuous"), plant
    if label == "three-channels":
        plant = _random_plant(rng, 4, [0.3, 0.7, 1.2])
        return linpred.PredictorFeedback(plant, linpred.lqr_gain(plant, np.eye(4), np.eye(3)), dt=0.05), plant
    if label == "m1":
        plant = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
        return linpred.PredictorFeedback(plant, [[-2.0]], dt=0.1), plant
    if label == "zero-delay":
        plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], np.eye(2), [0.0, 0.4])
        return linpred.PredictorFeedback(plant, linpred.place_gain(plant, [-1.0, -2.0]), dt=0.1), plant
    if label == "nominal":
        plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], np.eye(2), [0.1, 0.2])
        return linpred.NominalFeedback(linpred.place_gain(plant, [-1.0, -2.0]), dt=0.1), plant
    raise AssertionError(label)


CASES = ["discrete", "continuous-fractional", "three-channels", "m1", "zero-delay", "nominal"]


def _export(label, tmp_path, dtype):
    controller, plant = _case(label)
    out = linpred.export_c(controller, tmp_path / "code", name="ctl", dtype=dtype, plant=plant)
    return controller, plant, out


def _data(controller, history, x):
    return np.concatenate([x, history.vector()])


@pytest.mark.parametrize("label", CASES)
def test_double_matches_python_step(label, tmp_path, compiler):
    controller, _, out = _export(label, tmp_path, "double")
    code = _build.Compiled(out, tmp_path, compiler=compiler)
    rng = np.random.default_rng(18)
    xs = rng.standard_normal((STEPS, controller.n))
    u_c = code.run(code.new_state(), xs)
    history = controller.new_history()
    kernel = np.abs(controller.kernel)
    for k, x in enumerate(xs):
        scale = kernel @ np.abs(_data(controller, history, x))  # the size of the terms summed
        u = controller.step(k * controller.dt, x, history)
        assert np.all(np.abs(u_c[k] - u) <= 1e-13 * scale), (k, u_c[k], u)
    assert code.state_size == out.state_bytes


@pytest.mark.parametrize("label", CASES)
def test_float_within_the_stated_bound(label, tmp_path, compiler):
    """Each float output against the double kernel on the same data (the float code's own past inputs)."""
    controller, _, out = _export(label, tmp_path, "float")
    double = linpred.export_c(controller, tmp_path / "double", name="ctl")  # its bound: Python's own rounding
    code = _build.Compiled(out, tmp_path, compiler=compiler)
    rng = np.random.default_rng(180)
    xs = rng.standard_normal((STEPS, controller.n)).astype(np.float32)
    u_c = code.run(code.new_state(), xs).astype(float)
    history = controller.new_history()
    bound = out.rounding_bound + double.rounding_bound
    worst = 0.0
    for k, x in enumerate(xs.astype(float)):
        size = np.abs(_data(controller, history, x)).max()
        error = np.abs(u_c[k] - controller.control(k * controller.dt, x, history))
        assert np.all(error <= bound * size), (k, error, bound * size)
        worst = max(worst, float((error / (bound * size)).max()))
        history.push(u_c[k])
    assert worst > 1e-4, "errors at double level: the code did not run in single precision"
    assert code.state_size == out.state_bytes


@pytest.mark.parametrize("dtype", ["double", "float"])
def test_load_history_matches_new_history(dtype, tmp_path, compiler):
    controller, _, out = _export("three-channels", tmp_path, dtype)
    code = _build.Compiled(out, tmp_path, compiler=compiler)
    rng = np.random.default_rng(7)
    past = rng.standard_normal((controller.m, controller.history_length))
    real = np.float32 if dtype == "float" else np.float64
    past = past.astype(real).astype(float)  # representable in both
    xs = rng.standard_normal((200, controller.n)).astype(real)
    u_c = code.run(code.new_state(past), xs).astype(float)
    history = controller.new_history(past)
    tolerance = 1e-13 if dtype == "double" else 1e-4
    for k, x in enumerate(xs.astype(float)):
        u = controller.step(k * controller.dt, x, history)
        assert np.allclose(u_c[k], u, rtol=tolerance, atol=tolerance * np.abs(u).max()), k
    zero = code.run(code.new_state(np.zeros_like(past)), xs[:5])
    assert np.array_equal(zero, code.run(code.new_state(), xs[:5]))  # load_history(0) is init


def test_generated_code_has_no_dynamic_memory_and_no_vla(tmp_path, compiler):
    _, _, out = _export("three-channels", tmp_path, "double")
    for path in (out.header, out.source):
        text = path.read_text()
        assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\b", text)
        assert "#include <" not in text  # no header at all beyond its own
    strict = _build.FLAGS + ("-Wvla", "-Werror=vla")
    done = subprocess.run([compiler, *strict, "-c", str(out.source), "-o", str(tmp_path / "ctl.o")],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr


def test_structure_and_sizes(tmp_path):
    controller, _ = _case("zero-delay")
    out = linpred.export_c(controller, tmp_path / "out1", name="zd")
    assert out.depths.tolist() == [0, 4]  # channel 0 is undelayed: nothing held
    assert out.nonzeros == np.count_nonzero(controller.kernel)  # bands without inner zeros: only zeros skipped
    assert out.state_bytes == 8 * 4 + 4 * 1 + 4  # four doubles, one ring head, padding to 8
    assert out.state_bytes < 8 * (controller.n + controller.history_length * controller.m)
    controller, _ = _case("three-channels")
    out = linpred.export_c(controller, tmp_path / "out2", name="three")
    assert out.depths.tolist() == [6, 14, 24]  # exactly the delays in samples: not a full L x m block
    assert out.nonzeros < controller.kernel.size and out.flops == 2 * out.nonzeros


def test_header_states_the_design(tmp_path):
    controller, _ = _case("discrete")
    out = linpred.export_c(controller, tmp_path / "out1", name="pitch", dtype="float")
    text = out.header.read_text()
    assert f"linpred {linpred.__version__}" in text
    assert "#define PITCH_N 3" in text and "#define PITCH_M 2" in text and "#define PITCH_DT 0.1" in text
    assert f"#define PITCH_HISTORY {controller.history_length}" in text
    assert repr(float(controller.gain[0, 0])) in text and "delays D = [0.2, 0.5] s" in text
    assert f"{out.flops} flops per step" in text and f"state {out.state_bytes} B" in text
    shown = re.search(r"beta = \[([^\]]*)\] \(rounded up\)", text).group(1)
    shown = np.array([float(v) for v in shown.split(",")])
    assert np.all(shown >= out.rounding_bound) and np.allclose(shown, out.rounding_bound, rtol=1e-3)
    assert f"spectral radius {out.spectral_radius:.12g} (stable)" in text
    assert f"with the double\n *   kernel {out.spectral_radius_double:.12g}." in text
    assert "states x = (x[0], x[1], x[2]), inputs u = (u[0], u[1])" in text


def test_float_stability_is_of_the_rounded_kernel(tmp_path):
    controller, plant = _case("discrete")
    out = linpred.export_c(controller, tmp_path / "out1", dtype="float")
    F, G = flow(plant.A, plant.B, controller.dt)
    exact = np.abs(np.linalg.eigvals(F + G @ controller.gain)).max()  # matched discrete loop: eig(F + G K)
    assert abs(out.spectral_radius_double - exact) <= 1e-12
    assert 0 < abs(out.spectral_radius - out.spectral_radius_double) <= 1e-5  # the float kernel, not the double
    rounded = linpred.export_c(controller, tmp_path / "out2", dtype="double")
    assert rounded.stability is rounded.stability_double  # double stores the kernel as is


def test_float_stability_of_a_long_history_is_proved_from_the_double_modes(tmp_path):
    """The rounded kernel is a law linpred cannot resample: Newton starts from the double loop's modes, and the
    count proves the radius (certified, not all eigenvalues), which is the dense one of the rounded loop."""
    from linpred.linear.controllers import LinearFeedback

    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])
    controller = linpred.PredictorFeedback(model, linpred.place_gain(model, [-2.5, -3.0]), dt=0.004)
    plant = model.with_delays(model.delays * 1.25)
    out = linpred.export_c(controller, tmp_path, dtype="float", plant=plant)
    assert out.stability.method == out.stability_double.method == "certified" and out.stability.order > 300
    stored = LinearFeedback(controller.kernel.astype(np.float32).astype(float), controller.n, controller.m,
                            controller.history_length, controller.dt)
    dense = np.abs(np.linalg.eigvals(linpred.lifted_loop(plant, stored).M)).max()
    assert abs(out.spectral_radius - dense) <= 1e-10 * dense
    assert 0 < abs(out.spectral_radius - out.spectral_radius_double) <= 1e-5


def test_nominal_feedback_needs_plant_for_stability(tmp_path):
    K = [[-1.0, -2.0]]
    out = linpred.export_c(linpred.NominalFeedback(K, dt=0.1), tmp_path / "out1")
    assert out.stability is None and np.isnan(out.spectral_radius)
    assert out.depths.tolist() == [0] and out.state_bytes == 1 and out.history_length == 0
    assert "not computed" in out.summary
    assert out.rounding_bound[0] == pytest.approx(2 * np.finfo(float).eps / 2 / (1 - np.finfo(float).eps) * 3)


# --- bad input ---------------------------------------------------------------------------------------

def test_refuses_nonlinear_controller(tmp_path):
    case = linpred.examples.unicycle()
    ctrl = linpred.nonlinear.PredictorFeedback(case.plant, case.kappas, 0.01)
    with pytest.raises(TypeError, match="Only linear sampled laws export to C: a nonlinear law"):
        linpred.export_c(ctrl, tmp_path / "out1")


def test_refuses_nominal_feedback_without_dt(tmp_path):
    with pytest.raises(ValueError, match=r"no sample period.*NominalFeedback\(K, dt=\.\.\.\)"):
        linpred.export_c(linpred.NominalFeedback([[-1.0]]), tmp_path / "out1")


@pytest.mark.parametrize("name, message", [
    ("3ctrl", "must be a C identifier"), ("my-ctrl", "must be a C identifier"), ("", "must be a C identifier"),
    ("ctrl.h", "must be a C identifier"), ("int", "must not be a C keyword"), ("static", "must not be a C keyword"),
    ("_Bool", "must not be a C keyword"), ("_ctrl", "reserved for the C implementation"),
])
def test_refuses_bad_names(name, message, tmp_path):
    controller, _ = _case("m1")
    with pytest.raises(ValueError, match=message):
        linpred.export_c(controller, tmp_path / "out1", name=name)


def test_refuses_non_string_name(tmp_path):
    with pytest.raises(TypeError, match="`name` must be a string"):
        linpred.export_c(_case("m1")[0], tmp_path / "out1", name=3)


def test_refuses_unknown_dtype(tmp_path):
    with pytest.raises(ValueError, match=r"`dtype` must be one of \('double', 'float'\); found 'half'"):
        linpred.export_c(_case("m1")[0], tmp_path / "out1", dtype="half")


def test_refuses_a_file_as_directory(tmp_path):
    file = tmp_path / "taken"
    file.write_text("")
    with pytest.raises(NotADirectoryError, match="`directory` must be a directory .* found the file"):
        linpred.export_c(_case("m1")[0], file)


def test_refuses_an_unwritable_directory(tmp_path, monkeypatch):
    # Root may write anywhere, so the permission check itself is what is tested.
    monkeypatch.setattr(_checks.os, "access", lambda path, mode: False)
    with pytest.raises(PermissionError, match="is not writable. Give a directory you can write to"):
        linpred.export_c(_case("m1")[0], tmp_path)
    assert not list(tmp_path.iterdir())


def test_refuses_float_beyond_its_range(tmp_path):
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [100.0])
    with pytest.warns(linpred.errors.ConditioningWarning):
        controller = linpred.PredictorFeedback(plant, [[-2.0]], dt=1.0)
    assert np.abs(controller.kernel).max() > np.finfo(np.float32).max
    with pytest.raises(ValueError, match=r"dtype='float' refused: .* exceeds the kernel's own size .* beyond the "
                                         r"largest float 3.4e\+38"):
        linpred.export_c(controller, tmp_path / "out1", dtype="float")
    with warnings.catch_warnings():  # the stability analysis of this ill-conditioned loop warns as well
        warnings.simplefilter("ignore", linpred.errors.ConditioningWarning)
        assert np.isfinite(linpred.export_c(controller, tmp_path / "out2").rounding_bound).all()  # double carries it


class _IllConditioned:
    """A linear law whose double kernel is, by its own analysis, less accurate than its size."""

    dt, n, m, history_length = 0.1, 1, 1, 0
    kernel = np.array([[1.0]])
    gain = np.array([[1.0]])
    rounding_bound = np.array([2.0])


def test_refuses_float_of_an_inaccurate_kernel(tmp_path):
    with pytest.raises(ValueError, match=r"exceeds the kernel's own size .* the double-precision kernel itself "
                                         r"is that inaccurate"):
        linpred.export_c(_IllConditioned(), tmp_path / "out1", dtype="float")


# --- design files and the command --------------------------------------------------------------------

@pytest.mark.parametrize("label", ["discrete", "continuous-fractional"])
def test_design_round_trip(label, tmp_path):
    controller, _ = _case(label)
    path = linpred.save_design(tmp_path / "design.npz", controller)
    again = linpred.load_design(path)
    assert again.method == controller.method and again.dt == controller.dt
    assert np.array_equal(again.kernel, controller.kernel)
    assert again.model.state_labels == controller.model.state_labels


def test_design_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such design file"):
        linpred.load_design(tmp_path / "missing.npz")
    np.savez(tmp_path / "partial.npz", A=[[1.0]], B=[[1.0]])
    with pytest.raises(ValueError, match="lacks the array\\(s\\) delays, K, dt"):
        linpred.load_design(tmp_path / "partial.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="is not a design file"):
        linpred.load_design(tmp_path / "text.npz")
    np.savez(tmp_path / "method.npz", A=[[1.0]], B=[[1.0]], delays=[0.2], K=[[-1.0]], dt=0.1, method="exact")
    with pytest.raises(ValueError, match=r"`method` must be one of \('discrete', 'continuous'\); found 'exact'"):
        linpred.load_design(tmp_path / "method.npz")
    with pytest.raises(TypeError, match="must be a linpred.PredictorFeedback"):
        linpred.save_design(tmp_path / "x.npz", linpred.NominalFeedback([[1.0]]))


def test_a_file_that_is_not_a_saved_design_is_named_so(tmp_path, capsys):
    """np.load reads a text file as a pickle and advises allow_pickle: the message says what the file is not."""
    (tmp_path / "bad.npz").write_text("A = [[1.0]]\n")
    np.savez(tmp_path / "objects.npz", A=np.array([{"a": 1}], dtype=object))
    for name in ("bad.npz", "objects.npz"):
        with pytest.raises(ValueError, match="is not a design file saved by linpred.save_design") as info:
            linpred.load_design(tmp_path / name)
        assert "pickle" not in str(info.value)
    with pytest.raises(SystemExit):
        main(["export", str(tmp_path / "bad.npz"), "--out", str(tmp_path / "out")])
    error = capsys.readouterr().err
    assert "is not a design file saved by linpred.save_design: such a file is an .npz archive" in error
    assert "allow_pickle" not in error


def test_the_summary_compares_the_stored_kernel_with_the_double_one_only_for_float(tmp_path):
    controller, _ = _case("m1")
    double = linpred.export_c(controller, tmp_path / "double")
    last = double.summary.splitlines()[-1]
    assert last == (f"Sampled loop with the kernel as stored (double): stable, spectral radius "
                    f"{double.spectral_radius:.12g}.")
    single = linpred.export_c(controller, tmp_path / "float", dtype="float")
    gap = single.spectral_radius - single.spectral_radius_double
    assert single.summary.splitlines()[-1].endswith(
        f"; with the double kernel {single.spectral_radius_double:.12g} (the rounding to float moves it by "
        f"{gap:+.3g}).")


def test_command_writes_the_code(tmp_path, capsys):
    controller, _ = _case("zero-delay")
    design = linpred.save_design(tmp_path / "design", controller)
    assert main(["export", "--out", str(tmp_path / "out"), "--name", "cart", "--dtype", "float", str(design)]) == 0
    assert (tmp_path / "out" / "cart.h").exists() and (tmp_path / "out" / "cart.c").exists()
    printed = capsys.readouterr().out
    assert "Wrote cart.h and cart.c (float)" in printed and "spectral radius" in printed
    assert main(["export", "--out", str(tmp_path / "fast"), "--no-stability", str(design)]) == 0
    assert "stability not computed" in capsys.readouterr().out


def test_command_errors_are_the_usage_and_one_line(tmp_path, capsys):
    """As for every subcommand: the usage of `linpred export`, one `linpred: error:` line, exit status 2."""
    design = linpred.save_design(tmp_path / "design", _case("m1")[0])
    for argv, found in ((["--out", str(tmp_path), str(tmp_path / "missing.npz")], "linpred: error: `file`"),
                        (["--out", str(tmp_path), "--name", "int", str(design)], "must not be a C keyword")):
        with pytest.raises(SystemExit) as info:
            main(["export", *argv])
        error = capsys.readouterr().err
        lines = error.strip().splitlines()
        assert info.value.code == 2 and error.startswith("usage: linpred export ") and "Traceback" not in error
        assert [line for line in lines if "error:" in line] == [lines[-1]] and lines[-1].startswith("linpred: error: ")
        assert found in lines[-1]


def test_guide_shows_the_generated_header(tmp_path):
    """The header on the export guide page is what export_c writes for its example (the version line aside)."""
    from pathlib import Path

    guide = (Path(__file__).resolve().parents[1] / "docs" / "guide" / "export.md").read_text(encoding="utf-8")
    shown = re.search(r"```c\n(/\* cart\.h: .*?#endif /\* CART_H \*/)\n```", guide, re.DOTALL).group(1)
    plant = linpred.DelaySystem(A=[[0, 1], [0, 0]], B=np.eye(2), delays=[0.4, 0.9],
                                states=["position", "velocity"], inputs=["force", "thrust"])
    ctrl = linpred.PredictorFeedback(plant, linpred.place_gain(plant, [-2.5, -3.0]), dt=0.01)
    written = linpred.export_c(ctrl, tmp_path, name="cart", dtype="float").header.read_text().rstrip("\n")
    version = re.compile(r"generated by linpred \S+\.")
    shown, written = version.sub("", shown), version.sub("", written)
    # The text is the same; a number printed to 12 digits may differ in its last one between LAPACK builds.
    number = re.compile(r"\d+\.\d{6,}")
    assert number.sub("#", shown) == number.sub("#", written)
    np.testing.assert_allclose([float(v) for v in number.findall(shown)],
                               [float(v) for v in number.findall(written)], rtol=1e-11)


def test_stability_can_be_left_out_and_plant_is_checked(tmp_path):
    controller, _ = _case("m1")
    assert linpred.export_c(controller, tmp_path, stability=False).stability is None
    with pytest.raises(TypeError, match="`stability` must be True or False"):
        linpred.export_c(controller, tmp_path, stability="no")
    with pytest.raises(TypeError, match="`plant` must be a linpred.DelaySystem"):
        linpred.export_c(controller, tmp_path, plant=[[1.0]])
    with pytest.raises(ValueError, match="`plant` has n=2, m=2; the controller was built for n=1, m=1"):
        linpred.export_c(controller, tmp_path, plant=_case("zero-delay")[1])


class _DuckLaw:
    """A law-like object with a hand-made kernel (what check_controller reads)."""

    def __init__(self, kernel):
        self.kernel, self.history_length, self.n, self.m, self.dt = kernel, 0, 2, 1, 0.1


@pytest.mark.parametrize("kernel, message", [
    ([[np.nan, 1.0]], r"`controller.kernel` must be finite; found nan at index \(0, 0\)\.$"),
    ([[np.inf, np.nan]], r"found inf at index \(0, 0\) \(2 of its 2 entries are not finite\)"),
    ([[1.0, 2.0, 3.0]], r"`controller.kernel` must have shape \(1, 2\); found \(1, 3\)\. The kernel of a law on n = 2"),
])
def test_a_bad_kernel_is_described_as_found(kernel, message, tmp_path):
    with pytest.raises(ValueError, match=message) as info:
        _checks.check_controller(_DuckLaw(kernel))
    assert "found shape (1, 2)" not in str(info.value)
