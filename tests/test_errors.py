"""Bad input gets a clear error naming the argument, the expectation, the finding and the fix."""

import re

import control
import numpy as np
import pytest

import linpred
from linpred.__main__ import main

A2 = [[0.0, 1.0], [0.0, 0.0]]
B2 = [[0.0], [1.0]]
K2 = [[-1.0, -2.0]]


@pytest.fixture
def sys():
    return linpred.DelaySystem(A2, B2, [0.2])


@pytest.mark.parametrize("A, B, delays, error, match", [
    ([[0.0, 1.0, 2.0], [0.0, 0.0, 1.0]], B2, [0.1], ValueError,
     r"`A` must have shape \(2, 2\); found \(2, 3\)\. The state matrix must be square"),
    ([0.0, 1.0], B2, [0.1], ValueError, r"`A` must have shape \(any, any\); found \(2,\)"),
    (A2, [[1.0], [0.0], [0.0]], [0.1], ValueError,
     r"`B` must have shape \(2, any\); found \(3, 1\)\. B needs one row per state"),
    (A2, [1.0, 0.0], [0.1], ValueError, r"for a single input use B\.reshape\(-1, 1\)"),
    ([[np.nan, 0.0], [0.0, 0.0]], B2, [0.1], ValueError, r"`A` must be finite; found nan at index \(0, 0\)"),
    (A2, [[np.inf], [0.0]], [0.1], ValueError, r"`B` must be finite; found inf"),
    (A2, B2, [0.1, 0.2], ValueError, r"`delays` must hold one delay per input channel, 1 in all; found shape \(2,\)"),
    (A2, B2, [-0.1], ValueError, r"`delays` must be finite and >= 0; found -0\.1 for channel 0"),
    (A2, B2, [np.nan], ValueError, r"`delays` must be finite and >= 0; found nan"),
    (A2, B2, ["soon"], TypeError, r"`delays` must be real numbers"),
    ([["a", "b"], ["c", "d"]], B2, [0.1], TypeError, r"`A` must be a numeric array"),
    ([[1j, 0], [0, 0]], B2, [0.1], ValueError, r"`A` must be real"),
])
def test_delay_system_rejects(A, B, delays, error, match):
    with pytest.raises(error, match=match):
        linpred.DelaySystem(A, B, delays)


def test_from_statespace_rejects_discrete_time():
    discrete = control.ss(A2, B2, [[1.0, 0.0]], [[0.0]], 0.1)
    with pytest.raises(ValueError, match=r"`sys` must be continuous-time; found a discrete-time system with dt=0\.1"):
        linpred.DelaySystem.from_statespace(discrete, [0.2])
    with pytest.raises(TypeError, match=r"`sys` must be a control\.StateSpace; found list"):
        linpred.DelaySystem.from_statespace([A2, B2], [0.2])


def test_gain_functions_reject(sys):
    with pytest.raises(ValueError, match=r"`poles` must hold one eigenvalue per state, 2 in all; found shape \(3,\)"):
        linpred.place_gain(sys, [-1, -2, -3])
    with pytest.raises(ValueError, match=r"`poles` must come in complex-conjugate pairs"):
        linpred.place_gain(sys, [-1 + 1j, -2])
    with pytest.raises(TypeError, match=r"`plant` must be a linpred.DelaySystem, a control.StateSpace or a pair "
                                        r"\(A, B\); found a list of length 3"):
        linpred.place_gain([sys.A, sys.B, sys.B], [-1, -2])
    with pytest.raises(ValueError, match=r"`Q` must have shape \(2, 2\); found \(1, 1\)\. Q weighs the states"):
        linpred.lqr_gain(sys, [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match=r"`R` must be positive definite; found smallest eigenvalue 0"):
        linpred.lqr_gain(sys, np.eye(2), [[0.0]])
    with pytest.raises(ValueError, match=r"`Q` must be symmetric"):
        linpred.lqr_gain(sys, [[1.0, 1.0], [0.0, 1.0]], [[1.0]])


def test_unstabilizable_pair_lists_the_modes():
    A = [[1.0, 0.0], [0.0, 2.0]]
    B = [[1.0], [0.0]]
    with pytest.raises(linpred.errors.NotStabilizableError, match=r"not stabilizable; no gain moves the eigenvalues "
                                                           r"\[2\.\+0\.j\]") as info:
        linpred.lqr_gain((A, B), np.eye(2), [[1.0]])
    np.testing.assert_allclose(info.value.eigenvalues, [2.0])
    with pytest.raises(linpred.errors.NotStabilizableError, match=r"eigenvalues \[2\.\+0\.j\] of A are uncontrollable"):
        linpred.place_gain((A, B), [-1.0, -2.0])


def test_controllers_reject(sys):
    with pytest.raises(ValueError, match=r"`K` must have shape \(1, 2\); found \(2, 1\)\. linpred uses u = K x"):
        linpred.PredictorFeedback(sys, [[1.0], [2.0]], 0.1)
    with pytest.raises(ValueError, match=r"`dt` must be finite and > 0; found 0\.0"):
        linpred.PredictorFeedback(sys, K2, 0.0)
    with pytest.raises(ValueError, match=r"`dt` must be finite and > 0; found -0\.1"):
        linpred.PredictorFeedback(sys, K2, -0.1)
    with pytest.raises(ValueError, match=r"`method` must be one of \('discrete', 'continuous'\); found 'exact'"):
        linpred.PredictorFeedback(sys, K2, 0.1, method="exact")
    with pytest.raises(ValueError, match=r"method='discrete' needs delays that are whole multiples of `dt`; "
                                         r"delay 0 is 0\.2 = 1\.333333333 samples of dt=0\.15\. "
                                         r"Use method='continuous'"):
        linpred.PredictorFeedback(sys, K2, 0.15)
    with pytest.raises(TypeError, match=r"`sys` must be a linpred\.DelaySystem; found StateSpace"):
        linpred.PredictorFeedback(control.ss(A2, B2, np.eye(2), 0), K2, 0.1)
    ctrl = linpred.PredictorFeedback(sys, K2, 0.1)
    with pytest.raises(ValueError, match=r"`x` must have shape \(2,\); found \(3,\)"):
        ctrl.control(0.0, [1.0, 2.0, 3.0], ctrl.new_history())
    with pytest.raises(ValueError, match=r"`history` must be an InputHistory with m=1 and length >= 2"):
        ctrl.control(0.0, [1.0, 2.0], linpred.loop.InputHistory(1, 1, state_size=2))


def test_simulate_rejects(sys):
    ctrl = linpred.PredictorFeedback(sys, K2, 0.1)
    with pytest.raises(ValueError, match=r"`T` must be finite and >= 0; found -1\.0"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], -1.0, 0.1)
    with pytest.raises(ValueError, match=r"`dt` must be finite and > 0; found 0\.0"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.0)
    with pytest.raises(ValueError,
                       match=r"`x0` must have shape \(2,\); found \(3,\)\. Give one initial value per state"):
        linpred.simulate(sys, ctrl, [1.0, 0.0, 0.0], 1.0, 0.1)
    with pytest.raises(ValueError, match=r"`controller` samples every dt=0\.1 but `dt`=0\.05"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.05)
    with pytest.raises(ValueError, match=r"`controller` drives 2 input channels but `plant` has m = 1"):
        linpred.simulate(sys, linpred.NominalFeedback(np.zeros((2, 2))), [1.0, 0.0], 1.0, 0.1)
    with pytest.raises(TypeError, match=r"`controller` must be a controller: an object with `dt`, `m`, "
                                        r"`history_length` and a method `control\(t, x, history\) -> u` "
                                        r"\(see linpred.loop.Controller\); found function, which has no `dt`, `m`, "
                                        r"`history_length`, `control`\."):
        linpred.simulate(sys, lambda x: -x, [1.0, 0.0], 1.0, 0.1)
    with pytest.raises(ValueError, match=r"`u_history` must hold one entry per input channel, 1 in all; "
                                         r"found shape \(2,\)"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=[0.0, 1.0])
    with pytest.raises(ValueError, match=r"`u_history\[0\]` must return one real number U_0\(theta\); at "
                                         r"theta=-0\.1 it returned shape \(2,\)"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=[lambda th: [th, th]])
    with pytest.raises(ValueError, match=r"`u_history\[0\]` must be finite; found nan at theta=-0\.1"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=[lambda th: np.nan if th > -0.15 else 0.0])
    with pytest.raises(TypeError, match=r"`u_history\[0\]` must be a number or a callable"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=["zero"])


# --- Hostile input (issue 10): every case below used to pass silently or fail inside numpy. ---

@pytest.mark.parametrize("A, B, delays, error, match", [
    (np.zeros((0, 0)), np.zeros((0, 1)), [0.1], ValueError,
     r"`A` must have at least one state; found shape \(0, 0\)\. A plant without states has nothing to predict"),
    ([[0.0, 1.0], [0.0]], B2, [0.1], ValueError,
     r"`A` must be a rectangular array; found nested sequences of different lengths\. Give every row"),
    (A2, [[0.0], [1.0, 2.0]], [0.1], ValueError, r"`B` must be a rectangular array"),
    (A2, B2, [True], TypeError, r"`delays` must be real numbers \(delays in seconds\); found a boolean in \[True\]\. "
                                r"Write the number itself \(1\.0 rather than True\)"),
    (A2, B2, True, TypeError, r"`delays` must be real numbers .* found a boolean in True"),
    (A2, B2, np.array([False]), TypeError, r"`delays` must be real numbers .* found a boolean"),
    (A2, B2, [1j], ValueError, r"`delays` must be real; found complex entries"),
    (A2, B2, "0.1", TypeError, r"`delays` must be real numbers .* found str of dtype <U3"),
    (A2, B2, None, TypeError, r"`delays` must be real numbers .* found NoneType"),
    (A2, B2, [0.1, [0.2]], ValueError, r"`delays` must be a rectangular array"),
    ([[True, False], [False, True]], B2, [0.1], TypeError, r"`A` must be a numeric array; found a boolean"),
    ([[0, 1], [0, 0.0]], [[0.0], [True]], [0.1], TypeError, r"`B` must be a numeric array; found a boolean"),
])
def test_delay_system_rejects_hostile_input(A, B, delays, error, match):
    with pytest.raises(error, match=match):
        linpred.DelaySystem(A, B, delays)


def test_zero_state_statespace_is_refused():
    with pytest.raises(ValueError, match=r"`A` must have at least one state; found shape \(0, 0\)"):
        linpred.DelaySystem.from_statespace(control.ss([], [], [], [[1.0]]), [0.1])


def test_from_statespace_names_an_unspecified_sampling_period():
    discrete = control.ss(A2, B2, [[1.0, 0.0]], [[0.0]], True)
    with pytest.raises(ValueError, match=r"discrete-time system with unspecified sampling period \(dt=True\)"):
        linpred.DelaySystem.from_statespace(discrete, [0.2])


@pytest.mark.parametrize("value", [np.float64(0.1), np.array(0.1), np.int64(1), np.array(1)])
def test_numpy_scalars_and_0d_arrays_are_numbers(sys, value):
    delays = linpred.DelaySystem(A2, B2, value).delays
    np.testing.assert_array_equal(delays, [float(value)])
    ctrl = linpred.PredictorFeedback(sys, K2, value, method="continuous")
    assert ctrl.dt == float(value) and type(ctrl.dt) is float
    run = linpred.simulate(sys, ctrl, np.array([1, 0]), np.array(2.0), value)
    assert run.t[-1] == pytest.approx(2.0)


def test_integer_arrays_are_converted():
    sys = linpred.DelaySystem(np.array([[0, 1], [0, 0]]), np.array([[0], [1]]), np.array([1]))
    assert sys.A.dtype == sys.B.dtype == sys.delays.dtype == np.float64
    ctrl = linpred.PredictorFeedback(sys, np.array([[-1, -2]]), 1)
    assert ctrl.gain.dtype == np.float64


@pytest.mark.parametrize("value, error, match", [
    (True, TypeError, r"`dt` must be a real number; found True of type bool"),
    (np.bool_(True), TypeError, r"`dt` must be a real number; found .* of type bool"),
    ("0.1", TypeError, r"`dt` must be a real number; found '0\.1' of type str"),
    (0.1j, TypeError, r"`dt` must be a real number; found 0\.1j of type complex"),
    (np.array([0.1]), TypeError, r"`dt` must be a real number; found array\(\[0\.1\]\) of type ndarray"),
    (np.inf, ValueError, r"`dt` must be finite and > 0; found inf"),
    (-1e300, ValueError, r"`dt` must be finite and > 0; found -1e\+300"),
])
def test_sample_period_rejects(sys, value, error, match):
    with pytest.raises(error, match=match):
        linpred.PredictorFeedback(sys, K2, value)
    with pytest.raises(error, match=match):
        linpred.simulate(sys, linpred.NominalFeedback(K2), [1.0, 0.0], 1.0, value)


@pytest.mark.parametrize("T", [True, False, "1", np.bool_(False)])
def test_final_time_rejects_non_numbers(sys, T):
    with pytest.raises(TypeError, match=r"`T` must be a real number; found .* of type (bool|str)"):
        linpred.simulate(sys, linpred.NominalFeedback(K2), [1.0, 0.0], T, 0.1)


@pytest.mark.parametrize("T", [np.linspace(0, 10, 1001), [0.0, 1.0], np.array([2.0])])
def test_a_time_vector_is_not_a_final_time(sys, T):
    with pytest.raises(TypeError, match=r"^`T` must be the final time, one number; found a sequence of \d+ values\. "
                                        r"Pass T=t\[-1\] \(the samples are k dt, k dt <= T\)\.$"):
        linpred.simulate(sys, linpred.NominalFeedback(K2), [1.0, 0.0], T, 0.1)


@pytest.mark.parametrize("K, error, match", [
    ([[1j, 0.0]], ValueError, r"`K` must be real; found complex entries"),
    ([[1.0, 2.0], [3.0]], ValueError, r"`K` must be a rectangular array; found nested sequences"),
    ([[True, False]], TypeError, r"`K` must be a numeric array; found a boolean"),
    ("K", TypeError, r"`K` must be a numeric array; found str"),
    ([[1e400, 0.0]], ValueError, r"`K` must be finite; found inf at index \(0, 0\)"),
])
def test_gain_rejects_hostile_input(sys, K, error, match):
    with pytest.raises(error, match=match):
        linpred.PredictorFeedback(sys, K, 0.1)
    with pytest.raises(error, match=match):
        linpred.NominalFeedback(K)


@pytest.mark.parametrize("x0, error, match", [
    ([True, False], TypeError, r"`x0` must be a numeric array; found a boolean"),
    ([1.0, [0.0]], ValueError, r"`x0` must be a rectangular array"),
    ([1j, 0.0], ValueError, r"`x0` must be real"),
])
def test_initial_state_rejects_hostile_input(sys, x0, error, match):
    with pytest.raises(error, match=match):
        linpred.simulate(sys, linpred.PredictorFeedback(sys, K2, 0.1), x0, 1.0, 0.1)


# Found by the audit in sampled/*: named errors, not numpy's or float()'s.

def test_complex_from_a_history_callable_is_named(sys):
    with pytest.raises((TypeError, ValueError), match=r"`u_history\[0\]`"):
        linpred.simulate(sys, linpred.PredictorFeedback(sys, K2, 0.1), [1.0, 0.0], 1.0, 0.1,
                         u_history=[lambda theta: 1j])


def test_none_from_a_history_callable_is_a_type_error(sys):
    with pytest.raises(TypeError, match=r"`u_history\[0\]`.*NoneType"):
        linpred.simulate(sys, linpred.PredictorFeedback(sys, K2, 0.1), [1.0, 0.0], 1.0, 0.1,
                         u_history=[lambda theta: None])


def test_string_from_a_history_callable_is_named(sys):
    with pytest.raises(TypeError, match=r"`u_history\[0\]`"):
        linpred.simulate(sys, linpred.PredictorFeedback(sys, K2, 0.1), [1.0, 0.0], 1.0, 0.1,
                         u_history=[lambda theta: "a"])


def test_boolean_history_entry_is_refused(sys):
    with pytest.raises(TypeError, match=r"`u_history\[0\]`"):
        linpred.simulate(sys, linpred.PredictorFeedback(sys, K2, 0.1), [1.0, 0.0], 1.0, 0.1, u_history=[True])


@pytest.mark.parametrize("T", [1e300, 1e12])
def test_huge_horizon_is_refused_clearly(sys, T):
    with pytest.raises(ValueError, match=r"`T`"):
        linpred.simulate(sys, linpred.NominalFeedback(K2), [1.0, 0.0], T, 0.1)


def test_absurd_sample_period_is_refused_clearly(sys):
    with pytest.raises(ValueError, match=r"`dt`"):
        linpred.PredictorFeedback(sys, K2, 1e-300)


def test_nominal_feedback_without_inputs_is_refused():
    with pytest.raises(ValueError, match=r"`K`"):
        linpred.NominalFeedback(np.zeros((0, 2)))


# --- Command line: the subcommand's usage, one `linpred: error:` line and exit status 2, never a traceback. ---

@pytest.mark.parametrize("argv, match", [
    (["demo", "--T", "0"], r"argument --T: expected a finite time > 0, found 0"),
    (["demo", "--T", "-1"], r"argument --T: expected a finite time > 0, found -1"),
    (["demo", "--dt", "0"], r"argument --dt: expected a finite time > 0, found 0"),
    (["demo", "--dt", "nan"], r"argument --dt: expected a finite time > 0, found nan"),
    (["demo", "--dt", "inf"], r"argument --dt: expected a finite time > 0, found inf"),
    (["demo", "--dt", "fast"], r"argument --dt: expected a time in seconds, found 'fast'"),
    (["demo", "--T", "1e9"], r"--T 1e\+09 / --dt 0\.01 asks for 1e\+11 samples; at most 1e\+07: raise --dt"),
    (["demo", "--dt", "0.3", "--T", "1"], r"argument --dt: 0\.3 s does not divide the delays 0\.4 s and 0\.9 s, "
                                          r"which --method discrete .* needs; .* or --method continuous"),
    (["demo", "--dt", "5"], r"argument --dt: 5 s does not divide the delays"),
    (["demo", "--dt", "1e-9", "--T", "1e-3"], r"--dt 1e-09 makes the 0\.9 s delay span 9e\+08 samples; at most"),
    (["demo", "--T", "1", "--dt", "1e-7"], r"--T 1 with --dt 1e-07 is 1e\+07 samples of a predictor that reads "
                                           r"9e\+06 held inputs per channel at each: about 3\.6e\+14 multiply-adds "
                                           r"\(4\.2 days at 1e9 per second\) and 3\.5 GB of memory, beyond the "
                                           r"1e\+11 multiply-adds"),
    (["demo", "--T", "0.5", "--dt", "0.7", "--method", "continuous"], r"--T 0\.5 is shorter than --dt 0\.7"),
    (["unicycle", "--T", "0.5", "--dt", "0.7"], r"--T 0\.5 is shorter than --dt 0\.7: the run would hold the "
                                                r"initial sample only"),
    (["unicycle", "--T", "0.1", "--dt", "1e-6"], r"about 4e\+11 multiply-adds"),
    (["demo", "--method", "exact"], r"argument --method: invalid choice: 'exact' \(choose from"),
    (["demo", "--T", "1", "--bogus", "3"], r"unrecognized arguments: --bogus 3"),
    (["demo", "extra"], r"unrecognized arguments: extra"),
    (["unicycle", "--T", "-2"], r"argument --T: expected a finite time > 0"),
    (["unicycle", "--dt", "fast"], r"argument --dt: expected a time in seconds, found 'fast'"),
    (["unicycle", "--T", "1e6"], r"--T 1e\+06 / --dt 0\.01 asks for 1e\+08 samples"),
    (["unicycle", "--dt", "1e-8", "--T", "1e-6"], r"--dt 1e-08 makes the 1 s delay span 1e\+08 samples"),
    (["unicycle", "--outdir", "x"], r"unrecognized arguments: --outdir x"),
    (["unicycle", "--out"], r"argument --out: expected one argument"),
    (["export"], r"the following arguments are required: design, --out"),
    (["export", "d.npz", "--out", ".", "--dtype", "half"], r"argument --dtype: invalid choice: 'half'"),
    ([], r"the following arguments are required: command"),
    (["simulate"], r"argument command: invalid choice: 'simulate'"),
])
def test_cli_rejects_bad_arguments_with_the_usage_of_the_subcommand_and_one_line(argv, match, capsys, tmp_path,
                                                                                monkeypatch):
    monkeypatch.chdir(tmp_path)  # unicycle writes to the current directory by default
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert "Traceback" not in captured.err and captured.out == ""
    called = argv and argv[0] in ("demo", "unicycle", "export")
    usage = "usage: linpred " + (argv[0] + " " if called else "[-h] [--version]")
    assert lines[0].startswith(usage), lines[0]
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1 and errors[0] == lines[-1] and lines[-1].startswith("linpred: error: "), lines
    assert re.search(match, lines[-1]), lines[-1]
    assert not list(tmp_path.iterdir())  # no work was done, nothing written


def test_cli_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out == f"linpred {linpred.__version__}\n"


def test_cli_demo_runs_any_dt_with_the_continuous_predictor(capsys):
    assert main(["demo", "--dt", "0.3", "--T", "1", "--method", "continuous"]) == 0
    out = capsys.readouterr().out
    assert "continuous predictor, dt = 0.3 s" in out and out.splitlines()[-1].split()[0] == "0.90"


def test_cli_rejects_an_out_path_that_is_a_file_or_cannot_be_created(tmp_path, capsys, monkeypatch):
    file = tmp_path / "figures"
    file.write_text("")
    for out, match in ((file, r"--out .*figures: is a file, not a directory"),
                       (file / "sub", r"--out .*figures/sub: cannot create the directory \(Not a directory\)")):
        with pytest.raises(SystemExit) as info:
            main(["unicycle", "--out", str(out), "--T", "0.1"])
        assert info.value.code == 2
        assert re.search(match, capsys.readouterr().err)
    monkeypatch.setattr("os.access", lambda path, mode: False)  # root ignores permission bits: simulate them
    with pytest.raises(SystemExit) as info:
        main(["unicycle", "--out", str(tmp_path), "--T", "0.1"])
    assert info.value.code == 2
    assert "the directory is not writable; give another --out" in capsys.readouterr().err


def test_cli_table_stops_at_the_last_sample(capsys):
    assert main(["demo", "--T", "0.035"]) == 0  # 0.035 is between the samples 0.03 and 0.04
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    assert [row[0] for row in rows] == ["0.00", "0.03"]


@pytest.mark.parametrize("args, kwargs, error, match", [
    ((True, 2), {}, TypeError, r"`m` must be a positive integer; found True of type bool"),
    ((1.5, 2), {}, TypeError, r"`m` must be a positive integer; found 1\.5 of type float"),
    (("2", 2), {}, TypeError, r"`m` must be a positive integer; found '2' of type str"),
    ((0, 2), {}, ValueError, r"`m` must be a positive integer; found 0"),
    ((-1, 2), {}, ValueError, r"`m` must be a positive integer; found -1"),
    ((1, -1), {}, ValueError, r"`length` must be a nonnegative integer; found -1"),
    ((1, 2.0), {}, TypeError, r"`length` must be a nonnegative integer; found 2\.0 of type float"),
    ((1, 2), {"state_size": True}, TypeError, r"`state_size` must be a nonnegative integer; found True"),
    ((1, 2), {"traces": 0}, ValueError, r"`traces` must be a positive integer; found 0"),
])
def test_input_history_rejects_hostile_sizes(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        linpred.loop.InputHistory(*args, **kwargs)


def test_input_history_accepts_numpy_integers_and_zero_length():
    history = linpred.loop.InputHistory(np.int64(2), np.array(0))
    assert (history.m, history.length) == (2, 0)


@pytest.mark.parametrize("past, error, match", [
    ([[1.0, 2.0], [3.0]], ValueError, r"`past` must be a rectangular array"),
    ([1.0, 2.0, 3.0], ValueError, r"`past` must have shape \(any, any\); found \(3,\)\. Give held inputs as an "
                                  r"\(m, length\) array"),
    ([[1j, 2.0]], ValueError, r"`past` must be real; found complex entries"),
    ([[np.nan, 1.0]], ValueError, r"`past` must be finite; found nan at index \(0, 0\)"),
    ("ab", TypeError, r"`past` must be a numeric array"),
])
def test_history_from_samples_rejects(past, error, match):
    with pytest.raises(error, match=match):
        linpred.loop.InputHistory.from_samples(past)


def test_history_push_and_lag_reject_wrong_arguments():
    history = linpred.loop.InputHistory(2, 3)
    for u, found in [(1.0, r"\(\)"), ([1.0, 2.0, 3.0], r"\(3,\)"), (np.ones((2, 1)), r"\(2, 1\)")]:
        with pytest.raises(ValueError, match=rf"`u` must have shape \(2,\) \(one entry per channel\); found {found}"):
            history.push(u)
    with pytest.raises(TypeError, match=r"`lag` must be an integer in \[1, 3\]; found 1\.5 of type float"):
        history.lag(1.5)
    with pytest.raises(TypeError, match=r"`lag` must be an integer in \[1, 3\]; found True"):
        history.lag(True)
    history.push([1.0, 2.0])
    np.testing.assert_array_equal(history.lag(np.int64(1)), [1.0, 2.0])
    batch = linpred.loop.InputHistory(2, 3, traces=4)
    with pytest.raises(ValueError, match=r"`u` must have shape \(2, 4\) \(one entry per channel, per trace\)"):
        batch.push(np.ones(2))


def test_the_order_refusal_prints_plain_numbers():
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [np.float64(400.0)])
    with pytest.raises(ValueError, match=r"for the delays \[400\]") as info:
        linpred.loop_stability(plant, linpred.NominalFeedback([[-1.0]], dt=0.01))
    assert "np." not in str(info.value)


@pytest.mark.parametrize("call, shown", [
    (lambda s, c: linpred.mismatch_margin(s, c, channel=np.float64(0.5)), "found 0.5"),
    (lambda s, c: linpred.h2_norm(s, c, outputs=[np.int64(99)]), "found 99"),
    (lambda s, c: linpred.robust_gain(s, 0.1, decay=1.0, delay_error=np.float64(0.0)), "found 0.0"),
    (lambda s, c: linpred.mismatch_margin(s, c, delays=np.str_("sensor")), "found 'sensor'"),
    (lambda s, c: linpred.loop_stability(s, c, count=np.float64(2.5)), "found 2.5"),
])
def test_messages_show_numpy_scalars_as_plain_numbers(sys, call, shown):
    ctrl = linpred.PredictorFeedback(sys, K2, 0.1)
    with pytest.raises((TypeError, ValueError)) as info:
        call(sys, ctrl)
    assert shown in str(info.value) and "np." not in str(info.value)
