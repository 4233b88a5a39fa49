"""Bad input to the nonlinear module: every message names the argument, the expectation and what was found."""

import math

import numpy as np
import pytest

import linpred
import linpred.nonlinear as nl
from linpred.examples import unicycle

CASE = unicycle()


def good_f(t, x, u):
    return [u[0], -x[1] + u[1]]


PLANT = nl.NonlinearDelaySystem(good_f, 2, [0.1, 0.2])
LAWS = [lambda t, x: -x[0], lambda t, x: -x[1]]


@pytest.mark.parametrize("args, error, message", [
    (("f", 2, [0.1]), TypeError, r"`f` must be a callable f\(t, x, u\) -> dx/dt; found str"),
    ((lambda t, x: x, 2, [0.1]), TypeError, r"`f` must be callable as f\(t, x, u\) -> dx/dt, with 3 positional "
                                            r"arguments; found <lambda>\(t, x\)"),
    ((good_f, 0, [0.1]), ValueError, r"`n` must be a positive integer; found 0"),
    ((good_f, 2.0, [0.1]), TypeError, r"`n` must be a positive integer; found 2.0 of type float"),
    ((good_f, 2, []), ValueError, r"`delays` must hold one delay per input channel; found none"),
    ((good_f, 2, [0.1, -1.0]), ValueError, r"`delays` must be finite and >= 0; found -1.0 for channel 1"),
    ((good_f, 2, [0.1, np.inf]), ValueError, r"`delays` must be finite and >= 0; found inf"),
    ((good_f, 2, ["a"]), TypeError, r"`delays` must be real numbers"),
])
def test_system_arguments(args, error, message):
    with pytest.raises(error, match=message):
        nl.NonlinearDelaySystem(*args)


@pytest.mark.parametrize("f, message", [
    (lambda t, x, u: [u[0]], r"`f` must return a sequence of 2 numbers; f\(t=0, x=\[1, 2\], u=\[0, 0\]\) "
                             r"returned shape \(1,\)"),
    (lambda t, x, u: [[u[0], u[1]]], r"`f` must return a sequence of 2 numbers; .* returned shape \(1, 2\)"),
    (lambda t, x, u: [math.nan, 0.0], r"`f` must return finite values; f\(t=0, .*\) returned \[nan, 0.0\]"),
    (lambda t, x, u: ["a", "b"], r"`f` must return a sequence of 2 numbers \(real\); .* dtype <U1"),
    (lambda t, x, u: None, r"`f` must return a sequence of 2 numbers \(real\); .* returned NoneType"),
])
@pytest.mark.parametrize("predict", [False, True], ids=["nominal", "predictor"])
def test_bad_vector_field_is_caught_on_first_use(f, message, predict):
    plant = nl.NonlinearDelaySystem(f, 2, [0.1, 0.2])
    ctrl = nl.PredictorFeedback(plant, LAWS, 0.05) if predict else nl.NominalFeedback(LAWS)
    with pytest.raises((ValueError, TypeError), match=message):
        linpred.simulate(plant, ctrl, [1.0, 2.0], 1.0, 0.05)


@pytest.mark.parametrize("law, message", [
    (lambda t, x: [1.0, 2.0], r"`kappas\[1\]` must return one number; kappas\[1\]\(t=0, x=\[1, 2\]\) returned "
                              r"shape \(2,\)\. Return a float, not an array\."),
    (lambda t, x: np.array([1.0]), r"`kappas\[1\]` must return one number; .* returned shape \(1,\)"),
    (lambda t, x: math.inf, r"`kappas\[1\]` must return finite values; kappas\[1\]\(t=0, x=\[1, 2\]\) returned inf"),
    (lambda t, x: 1j, r"`kappas\[1\]` must return one number \(real\); .* dtype complex128"),
])
@pytest.mark.parametrize("predict", [False, True], ids=["nominal", "predictor"])
def test_bad_law_is_caught_on_first_use(law, message, predict):
    laws = [LAWS[0], law]
    ctrl = nl.PredictorFeedback(PLANT, laws, 0.05) if predict else nl.NominalFeedback(laws)
    with pytest.raises((ValueError, TypeError), match=message):
        linpred.simulate(PLANT, ctrl, [1.0, 2.0], 1.0, 0.05)
    with pytest.raises((ValueError, TypeError), match=message):  # the real-time calls check too
        ctrl.control(0.0, [1.0, 2.0], ctrl.new_history())


@pytest.mark.parametrize("kappas, error, message", [
    (LAWS[:1], ValueError, r"`kappas` must hold one law per input channel, m = 2 in all; found 1\. "
                           r"Give the laws in the order of the plant's inputs u, or one vector law"),
    (lambda x: -x, TypeError, r"`kappas` must be callable as kappa\(t, x\) -> \(m,\), with 2 positional arguments; "
                              r"found <lambda>\(x\)"),
    ([LAWS[0], lambda t: t], TypeError, r"`kappas\[1\]` must be callable as kappa\(t, x\) -> float, with 2 positional "
                                       r"arguments; found <lambda>\(t\)"),
    ([LAWS[0], 3.0], TypeError, r"`kappas\[1\]` must be a callable kappa\(t, x\) -> float; found float"),
    (5, TypeError, r"`kappas` must be a callable kappa\(t, x\) -> float per channel, or one callable "
                   r"kappa\(t, x\) -> \(m,\) for all channels; found int"),
])
def test_predictor_arguments(kappas, error, message):
    with pytest.raises(error, match=message):
        nl.PredictorFeedback(PLANT, kappas, 0.05)


def test_predictor_refuses_linear_plant_and_bad_sampling():
    linear = linpred.DelaySystem([[0.0]], [[1.0]], [0.1])
    with pytest.raises(TypeError, match=r"`plant` must be a linpred.nonlinear.NonlinearDelaySystem; found "
                                        r"DelaySystem\. For a linear plant use linpred.PredictorFeedback\."):
        nl.PredictorFeedback(linear, LAWS[:1], 0.05)
    with pytest.raises(ValueError, match=r"`dt` must be finite and > 0; found 0.0"):
        nl.PredictorFeedback(PLANT, LAWS, 0.0)
    with pytest.raises(ValueError, match=r"`substeps` must be a positive integer; found 0"):
        nl.PredictorFeedback(PLANT, LAWS, 0.05, substeps=0)


def test_nominal_feedback_with_wrong_number_of_laws():
    with pytest.raises(ValueError, match=r"`controller` drives 3 input channels but `plant` has m = 2: one gain "
                                         r"row, or one law, per input channel"):
        linpred.simulate(PLANT, nl.NominalFeedback(LAWS + LAWS[:1]), [1.0, 2.0], 1.0, 0.05)


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(dt=0.0), ValueError, r"`dt` must be finite and > 0; found 0.0"),
    (dict(dt=-0.1), ValueError, r"`dt` must be finite and > 0; found -0.1"),
    (dict(T=-1.0), ValueError, r"`T` must be finite and >= 0; found -1.0"),
    (dict(T=math.nan), ValueError, r"`T` must be finite and >= 0; found nan"),
    (dict(x0=[1.0]), ValueError, r"`x0` must have shape \(2,\); found \(1,\)\. Give one initial value per state"),
    (dict(x0=[1.0, math.nan]), ValueError, r"`x0` must be finite; found nan at index 1"),
    (dict(u_history=[0.0]), ValueError, r"`u_history` must hold one entry per input channel, 2 in all"),
    (dict(substeps=1.5), TypeError, r"`substeps` must be a positive integer; found 1.5"),
])
def test_simulate_arguments(kwargs, error, message):
    args = dict(x0=[1.0, 2.0], T=1.0, dt=0.05) | kwargs
    ctrl = nl.NominalFeedback(LAWS)
    with pytest.raises(error, match=message):
        linpred.simulate(PLANT, ctrl, args.pop("x0"), args.pop("T"), args.pop("dt"), **args)


def test_simulate_refuses_mismatched_objects():
    with pytest.raises(ValueError, match=r"`controller` samples every dt=0.05 but `dt`=0.1"):
        linpred.simulate(PLANT, nl.PredictorFeedback(PLANT, LAWS, 0.05), [1.0, 2.0], 1.0, 0.1)
    with pytest.raises(ValueError, match=r"`controller` was built for n=3 states; `plant` has n=2"):
        linpred.simulate(PLANT, nl.PredictorFeedback(CASE.plant, CASE.kappas, 0.05), [1.0, 2.0], 1.0, 0.05)


def test_real_time_calls_check_their_arguments():
    ctrl = nl.PredictorFeedback(PLANT, LAWS, 0.05)
    with pytest.raises(ValueError, match=r"`history` must be an InputHistory of one trace with m=2 and length >= 4; "
                                         r"found InputHistory\(m=2, length=1\)\. Create it with new_history\(\)\."):
        ctrl.predict(0.0, [1.0, 2.0], linpred.loop.InputHistory(2, 1))
    with pytest.raises(ValueError, match=r"`x` must have shape \(2,\); found \(3,\)"):
        ctrl.predict(0.0, [1.0, 2.0, 3.0], ctrl.new_history())


def test_rhs_checks_its_arguments():
    with pytest.raises(ValueError, match=r"`u` must have shape \(2,\); found \(1,\)"):
        PLANT.rhs(0.0, [1.0, 2.0], [0.0])


def _simulate(plant, ctrl, x0, T, dt):
    # nonlinear.simulate folds into linpred.simulate: use whichever this tree has.
    return getattr(nl, "simulate", linpred.simulate)(plant, ctrl, x0, T, dt)


@pytest.mark.parametrize("args, error, message", [
    ((good_f, True, [0.1]), TypeError, r"`n` must be a positive integer; found True of type bool"),
    ((good_f, np.array(0), [0.1]), ValueError, r"`n` must be a positive integer; found 0"),
    ((good_f, "2", [0.1]), TypeError, r"`n` must be a positive integer; found '2' of type str"),
    ((good_f, 2, [True, 0.1]), TypeError, r"`delays` must be real numbers .* found a boolean"),
    ((good_f, 2, [[0.1], [0.2, 0.3]]), ValueError, r"`delays` must be a rectangular array"),
    ((good_f, 2, [0.1j]), ValueError, r"`delays` must be real"),
])
def test_system_rejects_hostile_input(args, error, message):
    with pytest.raises(error, match=message):
        nl.NonlinearDelaySystem(*args)


def test_numpy_state_count_is_accepted():
    for n in (np.int64(2), np.array(2)):
        plant = nl.NonlinearDelaySystem(good_f, n, np.array([0.1, 0.2]))
        assert plant.n == 2 and type(plant.n) is int


def _changes_after(calls, late):
    """A vector field that is correct for its first `calls` calls, then returns `late(u)`."""
    count = [0]

    def f(t, x, u):
        count[0] += 1
        return [u[0], -x[1] + u[1]] if count[0] <= calls else late(x, u)
    return f


@pytest.mark.parametrize("late, error, message", [
    (lambda x, u: [u[0]], ValueError,
     r"`f` must return a sequence of 2 numbers at every call; a call near t = [\d.]+ returned 1 "
     r"\(it returned 2 on first use\)"),
    (lambda x, u: [u[0], -x[1], 0.0], ValueError, r"a call near t = [\d.]+ returned 3 \(it returned 2"),
    (lambda x, u: None, TypeError, r"`f` must return a sequence of 2 numbers at every call; a call near "
                                   r"t = [\d.]+ returned NoneType"),
])
@pytest.mark.parametrize("predict", [False, True], ids=["nominal", "predictor"])
def test_output_length_change_after_first_use_is_caught(late, error, message, predict):
    plant = nl.NonlinearDelaySystem(_changes_after(40, late), 2, [0.1, 0.2])
    ctrl = nl.PredictorFeedback(plant, LAWS, 0.05) if predict else nl.NominalFeedback(LAWS)
    with pytest.raises(error, match=message):
        _simulate(plant, ctrl, [1.0, 2.0], 2.0, 0.05)


def _law_changes_after(calls, late):
    count = [0]

    def law(t, x):
        count[0] += 1
        return -x[0] if count[0] <= calls else late
    return law


@pytest.mark.parametrize("late, error", [(1j, TypeError), (None, TypeError), (np.ones(2), ValueError),
                                         ("1.5", TypeError), (True, TypeError), (np.bool_(False), TypeError)],
                         ids=["complex", "None", "array", "numeric string", "bool", "numpy bool"])
@pytest.mark.parametrize("predict", [False, True], ids=["nominal", "predictor"])
def test_later_non_real_law_output_is_named(late, error, predict):
    plant = nl.NonlinearDelaySystem(lambda t, x, u: [u[0]], 1, [0.1])
    laws = [_law_changes_after(40, late)]
    ctrl = nl.PredictorFeedback(plant, laws, 0.05) if predict else nl.NominalFeedback(laws)
    with pytest.raises(error, match=r"`kappas\[0\]` must return one number.*a later call "
                                                      r"kappas\[0\]\(t=[\d.]+, \.\.\.\) returned"):
        _simulate(plant, ctrl, [1.0], 2.0, 0.05)


def test_later_complex_vector_field_output_is_named():
    plant = nl.NonlinearDelaySystem(_changes_after(40, lambda x, u: [u[0], 1j]), 2, [0.1, 0.2])
    with pytest.raises(TypeError, match=r"`f` must return real numbers at every call; the state it gave for t = "):
        _simulate(plant, nl.NominalFeedback(LAWS), [1.0, 2.0], 2.0, 0.05)
