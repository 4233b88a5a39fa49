"""Audit, round 5: hostile inputs to the linear-form export, the norms from the reference, tracking, schedules.

Each test pins a failure found by trying to break the new features: the fix's message (pytest.raises(match=...))
or the corrected answer against an independent computation.
"""

import dataclasses
import subprocess

import numpy as np
import pytest

import linpred
from linpred.export import _build
from linpred.export._emit import comment_text
from linpred.loop.form import LinearForm

DT = 0.1
EVIL = {"states": ["p*/os", "v\u00e9\u0142"], "inputs": ["f/*orce??/"], "outputs": ["pos */ evil\u00e9"]}


def _evil_plant(**options):
    return linpred.DelaySystem([[0.0, 1.0], [-1.0, -0.5]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]], **EVIL, **options)


def _pi_form(**changes):
    form = LinearForm.build(DT, measures="output", A_xi=[[1.0]], B_w=[[-0.1]], B_r=[[0.1]], C_xi=[[1.0]],
                            D_w=[[-2.0]], D_r=[[2.0]])
    return dataclasses.replace(form, **changes)


# --- C export: the user's labels in comments ----------------------------------------------------------------------

@pytest.mark.parametrize("text", ["a*/b", "a/*b", "/*/", "*/*/", "x/**/y", "\u00e9*\u2215/", "ok", "a??/", "???/*"])
def test_comment_text_is_ascii_and_cannot_close_or_open_a_comment(text):
    safe = comment_text(text)
    assert safe.isascii() and "*/" not in safe and "/*" not in safe and "??" not in safe
    assert safe.replace(" ", "") == text.encode("ascii", "backslashreplace").decode().replace(" ", "")


def _controllers():
    plant = _evil_plant()
    K = linpred.place_gain(linpred.with_integrators(plant, 0), [-1.0, -1.5, -2.0])
    sensed = _evil_plant(output_delays=[0.1])
    return {
        "tracking": linpred.TrackingFeedback(plant, K, DT, outputs=0),
        "predictor": linpred.PredictorFeedback(plant, linpred.place_gain(plant, [-1.0, -2.0]), dt=DT),
        "observer": linpred.ObserverPredictorFeedback(sensed, linpred.place_gain(sensed, [-1.0, -2.0]), dt=DT,
                                                      observer_poles=[-3.0, -4.0]),
        "smith": linpred.SmithPredictor(plant, [[0.5]], DT),
    }


@pytest.mark.parametrize("label", ["tracking", "predictor", "observer", "smith"])
def test_labels_with_comment_delimiters_and_non_ascii_export_and_compile(label, tmp_path, compiler):
    """Labels with ``*/``, ``/*`` and non-ASCII letters were written raw: a UnicodeEncodeError, or code after ``*/``."""
    out = linpred.export_c(_controllers()[label], tmp_path, name="ctl")
    for file in (out.header, out.source):
        text = file.read_bytes().decode("ascii")
        assert text.count("/*") == text.count("*/")  # every comment closes where it was meant to
    header = out.header.read_text()
    assert "v\\xe9\\u0142" in header  # the label, escaped, is still legible
    result = subprocess.run([compiler, *_build.FLAGS, "-fsyntax-only", str(out.source)], capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stderr


# --- A LinearForm is checked however it is built --------------------------------------------------------------------

@pytest.mark.parametrize(("changes", "error", "match"), [
    ({"A_xi": np.eye(2), "labels": ("a", "b")}, ValueError, r"`B_w` must have shape \(2, 1\); found \(1, 1\)"),
    ({"A_xi": np.array([[np.nan]])}, ValueError, r"`A_xi` must be finite; found nan"),
    ({"D_w": np.array([[np.inf]])}, ValueError, r"`D_w` must be finite; found inf"),
    ({"A_xi": np.ones((1, 2))}, ValueError, r"`A_xi` must be square"),
    ({"G": np.zeros((3, 2, 1))}, ValueError, r"`G` must have shape \(1, 1, 1\); found \(3, 2, 1\)"),
    ({"H": np.ones((1, 1, 1))}, ValueError, r"`H\[0\]` must exist and be zero"),
    ({"H": np.zeros((2, 2, 2)), "G": np.zeros((2, 1, 2))}, ValueError, r"`H` must have shape \(any, 1, 1\)"),
    ({"D_r": np.zeros(1)}, ValueError, r"`D_r` must have shape \(1, any\); found \(1,\)"),
    ({"B_r": np.zeros((1, 2))}, ValueError, r"`B_r` must have shape \(1, 1\); found \(1, 2\)"),
    ({"A_xi": [[1.0, 2.0]]}, ValueError, r"`A_xi` must be square"),
    ({"A_xi": np.array([[True]])}, TypeError, r"`A_xi` must be a numeric array; found a boolean"),
    ({"A_xi": np.array([[1j]])}, ValueError, r"`A_xi` must be real"),
    ({"dt": -1.0}, ValueError, r"`dt` must be finite and > 0; found -1.0"),
    ({"dt": "0.1"}, TypeError, r"`dt` must be a real number"),
    ({"measures": "foo"}, ValueError, r"`measures` of a LinearForm must be one of \('state', 'output'\); found 'foo'"),
    ({"measures": np.array(["state"])}, ValueError, r"`measures` of a LinearForm must be one of"),
    ({"labels": "a"}, TypeError, r"`labels` must be a tuple of strings"),
    ({"labels": (1,)}, TypeError, r"`labels` must be a tuple of strings"),
])
def test_a_form_built_directly_is_checked(changes, error, match):
    """``LinearForm(...)`` (or ``dataclasses.replace``) skipped every check of ``build``: NumPy errors deep inside an
    analysis, an AttributeError for a list, or a NaN loop reported as an answer."""
    with pytest.raises(error, match=match):
        _pi_form(**changes)


def test_a_form_of_lists_is_stored_as_read_only_arrays():
    form = _pi_form(A_xi=[[0.5]], labels=["z"])
    assert isinstance(form.A_xi, np.ndarray) and not form.A_xi.flags.writeable and form.labels == ("z",)
    assert float(form.A_xi[0, 0]) == 0.5


class _Garbage:
    """A user's controller whose ``linear_form()`` builds a form with the wrong shapes."""

    def linear_form(self):
        return _pi_form(C_xi=np.ones((2, 1)))


@pytest.mark.parametrize("call", [
    lambda plant, c, tmp: linpred.loop_stability(plant, c),
    lambda plant, c, tmp: linpred.export_c(c, tmp, name="g"),
    lambda plant, c, tmp: linpred.simulate(plant, c, [0.0], 1.0, reference=1.0),
    lambda plant, c, tmp: linpred.h2_norm(plant, c, inputs="reference", tracked=0),
])
def test_a_controller_whose_form_is_garbage_is_refused_by_name(call, tmp_path):
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.5], C=[[1.0]])
    with pytest.raises(ValueError, match=r"`C_xi` must have shape \(1, 1\); found \(2, 1\)"):
        call(plant, _Garbage(), tmp_path)


def test_rounding_a_form_to_float32_that_overflows_says_so():
    with pytest.raises(ValueError, match=r"float32 cannot hold the form's `A_xi`: its entries reach 1e\+300"):
        _pi_form(A_xi=np.array([[1e300]])).rounded(np.float32)


# --- Batches with a reference -------------------------------------------------------------------------------------

def test_a_batch_with_one_reference_of_several_signals_matches_the_runs_one_by_one():
    """A batch with ``reference`` of shape (p_r,) and p_r > 1 raised NumPy's broadcast error from inside the loop."""
    plant = linpred.DelaySystem([[-1.0, 0.3], [0.0, -0.7]], np.eye(2), [0.2, 0.4], C=np.eye(2))
    controller = linpred.SmithPredictor(plant, 0.5 * np.eye(2), DT)
    x0 = np.random.default_rng(5).standard_normal((2, 3))
    batch = linpred.simulate(plant, controller, x0, 2.0, reference=[1.0, -2.0])
    for b in range(3):
        one = linpred.simulate(plant, controller, x0[:, b], 2.0, reference=[1.0, -2.0])
        assert np.allclose(batch.x[:, b], one.x, rtol=1e-12, atol=1e-12)
        assert np.allclose(batch.u[:, b], one.u, rtol=1e-12, atol=1e-12)
    assert np.abs(batch.x[:, :, -1]).max() > 0.1  # the reference moved the state


def test_a_reference_of_the_wrong_shape_for_a_batch_step_is_refused_by_name():
    plant = linpred.DelaySystem([[-1.0, 0.3], [0.0, -0.7]], np.eye(2), [0.2, 0.4], C=np.eye(2))
    controller = linpred.SmithPredictor(plant, 0.5 * np.eye(2), DT)
    history = controller.load_history(np.zeros((2, 3, controller.history_length)), traces=3)
    with pytest.raises(ValueError, match=r"`r` must be the reference r_k, shape \(2, 3\) \(or \(2,\), one for every "
                                         r"trace\); found shape \(3,\)"):
        controller.control(0.0, np.zeros((2, 3)), history, np.zeros(3))


# --- Tracked outputs and integral action: booleans, and the argument named -----------------------------------------

@pytest.mark.parametrize("outputs", [True, np.True_, [True], [0, False]])
def test_tracked_outputs_refuse_booleans(outputs):
    """``outputs=True`` tracked the output of index 1 (True == 1): a silent wrong choice on a plant with p >= 2."""
    plant = linpred.DelaySystem(np.diag([-1.0, -2.0]), np.eye(2), [0.1, 0.2], C=np.eye(2))
    K = np.zeros((2, 3))
    with pytest.raises(TypeError, match=r"`outputs` must name outputs by label or index, or give C_r; found a boolean"):
        linpred.with_integrators(plant, outputs)
    with pytest.raises(TypeError, match=r"`outputs` must name outputs .* found a boolean"):
        linpred.TrackingFeedback(plant, K, DT, outputs=outputs)


@pytest.mark.parametrize(("tracked", "error", "match"), [
    (True, TypeError, r"`tracked` must name outputs by label or index, or give C_r; found a boolean in True"),
    ("nope", ValueError, r"`tracked` names 'nope', which is not an output of the model"),
    (5, ValueError, r"`tracked` holds the index 5, but the model has p=1 outputs"),
    ([0, 0], ValueError, r"`tracked` names the same output twice"),
    ([[1.0, 0.0, 0.0]], ValueError, r"`tracked` must have shape \(any, 2\); found \(1, 3\)"),
])
def test_norms_name_tracked_in_its_messages(tracked, error, match):
    """The norms' `tracked=` errors said "`outputs` ...", naming another argument of the same call."""
    plant = linpred.DelaySystem([[0.0, 1.0], [-1.0, -0.5]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]])
    pi = linpred.from_control(linpred.simc_pi(1.0, 1.0, 0.3, DT))
    with pytest.raises(error, match=match):
        linpred.h2_norm(plant, pi, inputs="reference", outputs="tracking_error", tracked=tracked)


@pytest.mark.parametrize("integral", ["no", 1, 0, None])
def test_integral_must_be_a_bool(integral):
    """``integral="no"`` is truthy: it built integral action."""
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2], C=[[1.0]])
    with pytest.raises(TypeError, match=r"`integral` must be True \(integral action\) or False \(the feedforward "
                                        r"law\); found"):
        linpred.TrackingFeedback(plant, [[-1.0, 1.0]], DT, outputs=0, integral=integral)


# --- Joint periods of delay schedules ------------------------------------------------------------------------------

def _incommensurate(P1=2.3, P2=2.9):
    D1 = linpred.PeriodicDelay(lambda t: 0.03 + 0.01 * np.sin(2 * np.pi * t / P1), P1)
    D2 = linpred.PeriodicDelay(lambda t: 0.02 + 0.005 * np.cos(2 * np.pi * t / P2), P2)
    return linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], np.eye(2), [D1, D2])


def test_a_joint_period_beyond_the_limit_is_refused_by_the_analyses_at_once():
    """lcm(2300, 2900) = 66700 phases at dt = 1e-3 were built one by one: minutes and gigabytes, with no guard."""
    plant = _incommensurate()
    controller = linpred.PredictorFeedback(plant, -np.eye(2), dt=1e-3)  # fast: taken sample by sample
    assert controller.phases is None
    match = r"joint period of the delay schedules is lcm\(2300, 2900\) = 66700 samples of dt=0.001, above the 20000"
    with pytest.raises(ValueError, match=match):
        linpred.loop_stability(plant, controller)
    with pytest.raises(ValueError, match=match):
        linpred.mismatch_margin(plant, controller)
    constant = linpred.PredictorFeedback(plant.with_delays([0.03, 0.02]), -np.eye(2), dt=1e-3)
    with pytest.raises(ValueError, match=r"`plant`: the joint period .* = 66700 samples"):
        linpred.loop_stability(plant, constant)


def test_the_period_of_plant_and_model_together_is_guarded(monkeypatch):
    """Each schedule within the limit, their loop's lcm beyond it."""
    import linpred.exact.period as period

    monkeypatch.setattr(period, "MAX_PHASES", 100)
    model = linpred.DelaySystem([[0.0]], [[1.0]], [linpred.PeriodicDelay(lambda t: 0.03 + 0.01 * np.sin(
        2 * np.pi * t / 0.13), 0.13)])
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [linpred.PeriodicDelay(lambda t: 0.03 + 0.01 * np.sin(
        2 * np.pi * t / 0.17), 0.17)])
    with pytest.raises(ValueError, match=r"The loop's period is lcm\(13, 17\) = 221 samples .* above the 100"):
        linpred.loop_stability(plant, linpred.PredictorFeedback(model, [[-1.0]], dt=0.01))


def test_a_run_beyond_the_limit_is_the_run_phase_by_phase(monkeypatch):
    """Sample by sample (above the limit) and phase by phase (below) are the same exact loop."""
    import linpred.loop.delay_schedule as schedules

    plant = _incommensurate(0.3, 0.5)  # lcm(3, 5) = 15 phases at dt = 0.1
    x0 = [1.0, -0.5]
    by_phase = linpred.simulate(plant, linpred.PredictorFeedback(plant, -np.eye(2), dt=DT), x0, 3.0)
    monkeypatch.setattr(schedules, "MAX_PHASES", 10)
    controller = linpred.PredictorFeedback(plant, -np.eye(2), dt=DT)
    assert controller.phases is None and plant.sampled(DT).phases is None
    by_sample = linpred.simulate(plant, controller, x0, 3.0)
    assert np.allclose(by_sample.x, by_phase.x, rtol=1e-12, atol=1e-13)
    assert np.allclose(by_sample.u, by_phase.u, rtol=1e-12, atol=1e-13)
    assert np.abs(by_phase.u).max() > 0.1


# --- The API move: every name that left the top level says where it went ------------------------------------------

@pytest.mark.parametrize(("name", "home"), [
    *[(name, "linpred.errors") for name in ("NotStabilizableError", "DesignInfeasibleError", "UnstableGainWarning",
                                            "DesignAccuracyWarning", "IncompleteAnalysisWarning",
                                            "SimulationDivergedError", "DivergenceWarning", "VectorizationWarning",
                                            "IntegrationAccuracyWarning", "ConditioningWarning", "SweepError")],
    ("set_blas_threads", "linpred.blas"), ("blas_threads", "linpred.blas"),
])
def test_the_errors_and_the_blas_knobs_say_where_they_went(name, home):
    """They left the top level with the layout, but linpred.NotStabilizableError was a bare "no attribute"."""
    with pytest.raises(AttributeError, match=rf"linpred\.{name} moved to {home}\.{name} in linpred 0\.4"):
        getattr(linpred, name)
    with pytest.raises(ImportError, match=rf"moved to {home}\.{name}"):
        exec(f"from linpred import {name}", {})


def test_the_removed_observer_loop_names_its_replacement():
    with pytest.raises(AttributeError, match=r"linpred\.ObserverLoop was removed in linpred 0\.4: use "
                                             r"linpred\.exact\.LiftedLoop"):
        linpred.ObserverLoop  # noqa: B018
    assert not hasattr(linpred, "ObserverLoop")


# --- What a controller says about itself, and what its step is given ------------------------------------------------

def _declaring(**members):
    """A python-control PI on ``x' = -x + u(t - 0.3)`` whose class declares `members` (tracked_outputs, ...)."""
    kind = type("Declaring", (linpred.loop.FormFeedback,), members)
    return kind(linpred.from_control(linpred.simc_pi(1.0, 1.0, 0.3, DT)).linear_form())


@pytest.mark.parametrize(("members", "error", "match"), [
    ({"tracked_outputs": np.array([[np.nan]])}, ValueError, r"`Declaring\.tracked_outputs` must be finite; found nan"),
    ({"tracked_outputs": "y"}, TypeError, r"`Declaring\.tracked_outputs` must be a numeric array"),
    ({"tracked_outputs": np.ones(1)}, ValueError, r"`Declaring\.tracked_outputs` must have shape \(any, any\)"),
    ({"tracked_outputs": np.ones((1, 1)), "output_names": ("a", "b")}, ValueError,
     r"`Declaring\.output_names` must name each of the 1 tracked output\(s\) .* found \('a', 'b'\)"),
    ({"tracked_outputs": np.ones((1, 1)), "output_names": "a"}, ValueError, r"`Declaring\.output_names` must name"),
])
def test_a_controller_declaring_garbage_tracked_outputs_is_refused_by_name(members, error, match):
    """NaN gave a NaN norm and NaN step figures silently; a string NumPy's ValueError; surplus names an IndexError."""
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.3], C=[[1.0]])
    controller = _declaring(**members)
    with pytest.raises(error, match=match):
        linpred.h2_norm(plant, controller, inputs="reference", outputs="tracking_error")
    run = linpred.simulate(plant, controller, [0.0], 1.0, reference=1.0)
    with pytest.raises(error, match=match):
        run.tracking_error  # noqa: B018
    with pytest.raises(error, match=match):
        linpred.step_info(run)


def test_a_declared_matrix_with_its_names_is_read():
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.3], C=[[1.0]])
    controller = _declaring(tracked_outputs=np.ones((1, 1)), output_names=("level",))
    norm = linpred.h2_norm(plant, controller, inputs="reference", outputs="tracking_error")
    assert norm.outputs == ("e_level",)
    same = linpred.h2_norm(plant, controller, inputs="reference", outputs="tracking_error", tracked=[[1.0]])
    assert norm.value == same.value


@pytest.mark.parametrize(("w", "r", "match"), [
    ([1.0], ["a"], r"`r` must be real numbers; found list \['a'\]"),
    (["a"], [1.0], r"`w` must be real numbers; found list \['a'\]"),
    ([1.0], [1.0, 2.0], r"`r` must be the reference r_k, shape \(1,\); found shape \(2,\)\.$"),
])
def test_the_step_of_a_form_controller_names_what_it_was_given(w, r, match):
    """A string reached NumPy ("could not convert string to float"); the shape message offered a batch shape."""
    controller = linpred.TrackingFeedback(linpred.DelaySystem([[0.0]], [[1.0]], [0.1]), [[-2.0, 3.0]], 0.05, outputs=0)
    for method in (controller.predict, controller.control):
        with pytest.raises(ValueError, match=match):
            method(0.0, w, controller.new_history(), r)


# --- Delay schedules where a constant loop is needed ----------------------------------------------------------------

def _scheduled():
    D = linpred.PeriodicDelay(lambda t: 0.3 + 0.1 * np.sin(2 * np.pi * t), 1.0)
    return linpred.DelaySystem([[1.0]], [[1.0]], [D], C=[[1.0]])


def test_export_refuses_a_scheduled_predictor_saying_why(tmp_path):
    """It said "must be a linear sampled law ... (linpred.PredictorFeedback, ...)" of a PredictorFeedback."""
    controller = linpred.PredictorFeedback(_scheduled(), [[-2.0]], dt=0.05)
    with pytest.raises(TypeError, match=r"is a predictor on a model with delay schedules: its law changes from "
                                        r"sample to sample .* Export the predictor of the model with constant delays"):
        linpred.export_c(controller, tmp_path)


def test_simulate_refuses_output_feedback_on_a_scheduled_plant_saying_why():
    """It said "`plant` (DelaySystem) cannot measure its outputs ...; output feedback needs a linpred.DelaySystem"."""
    plant = _scheduled()
    smith = linpred.SmithPredictor(plant.with_delays([0.3]), [[0.5]], 0.05)
    with pytest.raises(TypeError, match=r"`plant` has delay schedules, and an output-feedback controller "
                                        r"\(SmithPredictor, which reads measured outputs\) runs on a plant with "
                                        r"constant delays only"):
        linpred.simulate(plant, smith, [1.0], 1.0, reference=1.0)


def test_hinf_norm_refuses_a_loop_too_large_before_computing_its_stability(monkeypatch):
    """The order guard came after the stability verdict: 2 minutes of eigenvalues (order 2003), then the refusal."""
    import linpred.analysis.sampled.norms as norms

    def never(*args, **kwargs):
        raise AssertionError("the stability of a loop hinf_norm refuses was computed")

    monkeypatch.setattr(norms, "pair_stability", never)
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [16.0], C=[[1.0]])
    controller = linpred.TrackingFeedback(plant, [[-0.01, 0.001]], 0.01, outputs=0)
    with pytest.raises(ValueError, match=r"hinf_norm: the lifted loop has order 1603, above 1500"):
        linpred.hinf_norm(plant, controller, inputs="reference", outputs="tracking_error")  # + 1: the direct term
    with pytest.raises(ValueError, match=r"hinf_norm: the lifted loop has order 1602, above 1500"):
        linpred.hinf_norm(plant, controller)  # from the load: no direct term


# --- Step figures ---------------------------------------------------------------------------------------------------

def test_step_info_of_an_output_that_never_rises_to_90_percent_reports_it():
    """A static Smith primary leaves a steady-state error: python-control's step_info raised an IndexError.

    On ``x' = -x + u(t - 0.3)`` with ``C = 0.5`` the Smith loop is ``y/r = C G / (1 + C G0)`` delayed: its DC gain
    is 0.5 / 1.5 = 1/3, reached with the time constant 1 / 1.5 s.
    """
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.3], C=[[1.0]])
    run = linpred.simulate(plant, linpred.SmithPredictor(plant, [[0.5]], DT), [0.0], 15.0, reference=1.0)
    info = run.step_info()
    assert np.isnan(info.rise_time[0]) and info.settling_time[0] == np.inf and info.overshoot[0] == 0.0
    assert abs(info.steady_state_error[0] - 2 / 3) < 1e-6 and abs(info.peak[0] - 1 / 3) < 1e-6
    assert "rise nan s, settling inf s" in info.summary


@pytest.mark.parametrize(("options", "error", "match"), [
    ({"rise_limits": (0.9, 0.1)}, ValueError, r"`rise_limits` must be two fractions 0 <= low < high <= 1"),
    ({"rise_limits": (0.1, 2.0)}, ValueError, r"`rise_limits` must be two fractions"),
    ({"rise_limits": (0.1,)}, ValueError, r"`rise_limits` must have shape \(2,\); found \(1,\)"),
    ({"rise_limits": (np.nan, 0.9)}, ValueError, r"`rise_limits` must be finite"),
    ({"rise_limits": "ab"}, TypeError, r"`rise_limits` must be a numeric array"),
    ({"settling_threshold": -1}, ValueError, r"`settling_threshold` must be finite and > 0; found -1"),
    ({"settling_threshold": 1.5}, ValueError, r"`settling_threshold` a fraction below 1; found .*1\.5"),
    ({"settling_threshold": True}, TypeError, r"`settling_threshold` must be a real number"),
])
def test_step_info_checks_its_fractions(options, error, match):
    """Reversed limits gave a negative rise time (-3 s) silently; (0.1,) an IndexError; a string a UFuncTypeError."""
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.3], C=[[1.0]])
    run = linpred.simulate(plant, linpred.TrackingFeedback(plant, [[-1.0, 1.0]], DT, outputs=0), [0.0], 10.0,
                           reference=1.0)
    with pytest.raises(error, match=match):
        run.step_info(**options)


def test_a_norm_output_named_twice_is_refused_not_the_first_taken():
    """A state labelled "e_y" and the tracking error of y: outputs="e_y" measured the state, silently."""
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.3], C=[[1.0]], states=["e_y"], outputs=["y"])
    controller = linpred.TrackingFeedback(plant, [[-1.0, 1.0]], DT, outputs=0)
    with pytest.raises(ValueError, match=r"`outputs` names 'e_y', which is the name of several of the loop's outputs "
                                         r"\(indices \[0, 2\]"):
        linpred.h2_norm(plant, controller, inputs="reference", outputs="e_y")
    by_index = linpred.h2_norm(plant, controller, inputs="reference", outputs=[2])
    assert by_index.value == linpred.h2_norm(plant, controller, inputs="reference", outputs="tracking_error").value
    assert by_index.value > 1.0  # the error's own pulse (1 at k = 0) is in it: not the state's norm


def test_export_describes_a_user_controller_with_odd_members(tmp_path):
    """A FormFeedback subclass with `output_names` of numbers, or a `primary` that is no python-control system:
    a TypeError from str.join, an AttributeError from `primary.nstates`."""
    form = _pi_form()
    kind = type("Mine", (linpred.loop.FormFeedback,), {"output_names": (1,), "primary": 0.5, "integral": True})
    out = linpred.export_c(kind(form), tmp_path, name="mine")
    assert "Mine (integral action) tracking (1)" in out.header.read_text()
    del kind.output_names
    out = linpred.export_c(kind(form), tmp_path / "two", name="mine")
    assert "mine.h: Mine, a linear sampled controller" in out.header.read_text()


@pytest.mark.parametrize(("past", "options", "match"), [
    (np.zeros((2, 10)), {}, r"`past` must have shape \(1, any\); found \(2, 10\)"),  # was a history of 2 channels
    (np.zeros((1, 5)), {}, r"`past` must hold at least the 10 lags the controller reads; found 5"),
    (np.full((1, 10), np.nan), {}, r"`past` must be finite"),
    ("a", {}, r"`past` must be a numeric array"),
    (np.zeros((1, 2, 10)), {"traces": 3}, r"`past` must have shape \(1, 3, any\); found \(1, 2, 10\)"),
])
def test_load_history_of_a_form_controller_checks_the_held_inputs(past, options, match):
    """``past`` of 2 rows for 1 channel built a 2-channel history: the step then read lags 1..5 of both channels
    interleaved as lags 1..10 of one, silently; too few lags raised NumPy's shape error at the first step."""
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [1.0], C=[[1.0]])
    smith = linpred.SmithPredictor(plant, [[0.5]], DT)
    with pytest.raises((ValueError, TypeError), match=match):
        smith.load_history(past, **options)


def test_load_history_names_the_estimate():
    controller = linpred.TrackingFeedback(linpred.DelaySystem([[0.0]], [[1.0]], [0.1]), [[-2.0, 3.0]], 0.05, outputs=0)
    with pytest.raises(ValueError, match=r"`estimate` must have shape \(1,\); found \(2,\)"):
        controller.load_history(np.zeros((1, controller.history_length)), estimate=[1.0, 2.0])
    history = controller.load_history(np.zeros((1, controller.history_length)), estimate=[0.5])
    assert history.state.tolist() == [0.5]


@pytest.mark.parametrize("letter", "ABCD")
def test_from_control_names_the_system_with_a_nan(letter):
    """The message named the form's `A_xi`, `B_w`, ..., which the user never wrote."""
    import control

    matrices = {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]}
    matrices[letter] = [[np.nan]]
    with pytest.raises(ValueError, match=rf"`C` must have finite matrices; its {letter} holds nan"):
        linpred.from_control(control.ss(*matrices.values(), DT))


def test_load_history_of_the_observer_predictor_checks_the_held_inputs():
    """The same class of fault in ObserverPredictorFeedback.load_history: a 2-channel history for 1 channel."""
    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.3], C=[[1.0, 0.0]], output_delays=[0.1])
    controller = linpred.ObserverPredictorFeedback(plant, [[-2.0, -3.0]], dt=DT, observer_poles=[-4.0, -5.0])
    L = controller.history_length
    with pytest.raises(ValueError, match=rf"`past` must have shape \(1, any\); found \(2, {L}\)"):
        controller.load_history(np.zeros((2, L)))
    with pytest.raises(ValueError, match=rf"`past` must hold at least the {L} lags the controller reads"):
        controller.load_history(np.zeros((1, L - 1)))
    assert controller.load_history(np.ones((1, L))).window().tolist() == [[1.0] * L]
