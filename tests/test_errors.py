"""Bad input gets a clear error naming the argument, the expectation, the finding and the fix."""

import control
import numpy as np
import pytest

import linpred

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
    with pytest.raises(linpred.NotStabilizableError, match=r"not stabilizable; no gain moves the eigenvalues "
                                                           r"\[2\.\+0\.j\]") as info:
        linpred.lqr_gain((A, B), np.eye(2), [[1.0]])
    np.testing.assert_allclose(info.value.eigenvalues, [2.0])
    with pytest.raises(linpred.NotStabilizableError, match=r"eigenvalues \[2\.\+0\.j\] of A are uncontrollable"):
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
                                         r"delay 0 is 0\.2 = 1\.33333 samples of dt=0\.15\. Use method='continuous'"):
        linpred.PredictorFeedback(sys, K2, 0.15)
    with pytest.raises(TypeError, match=r"`sys` must be a linpred\.DelaySystem; found StateSpace"):
        linpred.PredictorFeedback(control.ss(A2, B2, np.eye(2), 0), K2, 0.1)
    ctrl = linpred.PredictorFeedback(sys, K2, 0.1)
    with pytest.raises(ValueError, match=r"`x` must have shape \(2,\); found \(3,\)"):
        ctrl.control([1.0, 2.0, 3.0], ctrl.new_history())
    with pytest.raises(ValueError, match=r"`history` must be an InputHistory with m=1, length >= 2"):
        ctrl.control([1.0, 2.0], linpred.InputHistory(1, 1, state_size=2))


def test_simulate_rejects(sys):
    ctrl = linpred.PredictorFeedback(sys, K2, 0.1)
    with pytest.raises(ValueError, match=r"`T` must be finite and >= 0; found -1\.0"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], -1.0, 0.1)
    with pytest.raises(ValueError, match=r"`dt` must be finite and > 0; found 0\.0"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.0)
    with pytest.raises(ValueError, match=r"`x0` must have shape \(2,\); found \(3,\)\. Give one initial value per state"):
        linpred.simulate(sys, ctrl, [1.0, 0.0, 0.0], 1.0, 0.1)
    with pytest.raises(ValueError, match=r"`controller` samples every dt=0\.1 but `dt`=0\.05"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.05)
    with pytest.raises(ValueError, match=r"`controller` was built for n=2 states and m=2 inputs; the plant `sys` has "
                                         r"n=2, m=1"):
        linpred.simulate(sys, linpred.NominalFeedback(np.zeros((2, 2))), [1.0, 0.0], 1.0, 0.1)
    with pytest.raises(TypeError, match=r"`controller` must be a linpred\.PredictorFeedback or "
                                        r"linpred\.NominalFeedback; found function"):
        linpred.simulate(sys, lambda x: -x, [1.0, 0.0], 1.0, 0.1)
    with pytest.raises(ValueError, match=r"`u_history` must hold one entry per input channel, 1 in all; "
                                         r"found shape \(2,\)"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=[0.0, 1.0])
    with pytest.raises(ValueError, match=r"`u_history\[0\]` must return one number U_0\(theta\); at theta=-0\.2 it "
                                         r"returned shape \(2,\)"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=[lambda th: [th, th]])
    with pytest.raises(ValueError, match=r"`u_history\[0\]` must be finite; found nan at theta=-0\.1"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=[lambda th: np.nan if th > -0.15 else 0.0])
    with pytest.raises(TypeError, match=r"`u_history\[0\]` must be a number or a callable"):
        linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, 0.1, u_history=["zero"])
