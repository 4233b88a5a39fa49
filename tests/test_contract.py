"""The controller contract: any object with dt, m, history_length and control() runs on any plant.

What the loop promises a controller of your own: ``control(t, x, history)`` is
called at every sample with the measured state and the held inputs
(``history.lag(l)`` is ``u_{k-l}``, the u_history before t = 0), its output
is held and reaches channel i after D_i; batches run trace by trace unless
it declares ``batched = True``; linpred's own controllers obey the same
contract (a user-written copy of their law gives their run).
"""

import math

import numpy as np
import pytest

import linpred
import linpred.nonlinear as nl

PLANT = linpred.DelaySystem([[0.2, 1.0], [0.0, -0.5]], [[0.0, 1.0], [1.0, 0.3]], [0.3, 0.15])
K = linpred.place_gain(PLANT, [-1.0, -1.5])
DT = 0.05


def _quadratic(t, x, u):
    """A nonlinear plant whose linearization at 0 is PLANT, with a quadratic term (so the gap is O(|x0|^2))."""
    return [0.2 * x[0] + x[1] + u[1] + x[0] * x[1], -0.5 * x[1] + u[0] + 0.3 * u[1] + x[0] ** 2]


NONLINEAR = nl.NonlinearDelaySystem(_quadratic, 2, PLANT.delays)


class StateFeedback:
    """u_k = K x_k, written by a user: the least a controller is."""

    dt, m, history_length = DT, 2, 0

    def control(self, t, x, history):
        return K @ x


class KernelByHand:
    """A user's copy of a linpred controller's law, reading the history through lag(l) only."""

    m = 2

    def __init__(self, ctrl, batched=False):
        self.dt, self.history_length, self.kernel_copy = ctrl.dt, ctrl.history_length, ctrl.kernel
        self.batched = batched
        self.n = ctrl.n

    def control(self, t, x, history):
        lags = [history.lag(l) for l in range(1, self.history_length + 1)]
        return self.kernel_copy @ np.concatenate([x] + lags)


def test_a_user_controller_is_a_controller():
    assert isinstance(StateFeedback(), linpred.loop.Controller)
    assert not isinstance(object(), linpred.loop.Controller)


@pytest.mark.parametrize("plant", [PLANT, NONLINEAR], ids=["linear", "nonlinear"])
def test_state_feedback_by_hand_equals_nominal_feedback(plant):
    x0, steps = [1.0, -0.5], dict(substeps=2) if plant is NONLINEAR else {}
    mine = linpred.simulate(plant, StateFeedback(), x0, 4.0, **steps)
    theirs = linpred.simulate(plant, linpred.NominalFeedback(K, dt=DT), x0, 4.0, **steps)
    np.testing.assert_allclose(mine.x, theirs.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mine.u, theirs.u, rtol=1e-12, atol=1e-12)
    assert mine.controller.__class__ is StateFeedback and mine.predictions is None


@pytest.mark.parametrize("plant", [PLANT, NONLINEAR], ids=["linear", "nonlinear"])
def test_a_user_batch_runs_trace_by_trace(plant):
    x0 = np.array([[1.0, 0.0, -2.0], [0.5, 0.0, 1.0]]) * (0.1 if plant is NONLINEAR else 1.0)
    batch = linpred.simulate(plant, StateFeedback(), x0, 3.0)
    assert batch.x.shape == (2, 3, 61) and batch.success
    for b in range(3):
        one = linpred.simulate(plant, StateFeedback(), x0[:, b], 3.0)
        np.testing.assert_allclose(batch.trace(b).x, one.x, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("method", ["discrete", "continuous"])
def test_the_history_a_controller_reads_is_the_one_a_linpred_controller_reads(method):
    """lag(l) is u_{k-l}, also before t = 0 (u_history): a copy of the kernel gives the predictor's own run."""
    ctrl = linpred.PredictorFeedback(PLANT, K, DT, method=method)
    rng = np.random.default_rng(7)
    past = rng.normal(size=(2, ctrl.history_length))
    mine = linpred.simulate(PLANT, KernelByHand(ctrl), [1.0, 0.5], 3.0, u_history=past)
    theirs = linpred.simulate(PLANT, ctrl, [1.0, 0.5], 3.0, u_history=past)
    np.testing.assert_allclose(mine.x, theirs.x, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(mine.u_past, theirs.u_past)


def test_a_batched_user_controller_runs_the_batch_at_once():
    ctrl = linpred.PredictorFeedback(PLANT, K, DT)
    x0 = np.random.default_rng(3).normal(size=(2, 5))
    calls = []

    class Counting(KernelByHand):
        def control(self, t, x, history):
            calls.append(x.shape)
            return self.kernel_copy @ np.concatenate([x] + [history.lag(l) for l in range(1, self.history_length + 1)])

    batch = linpred.simulate(PLANT, Counting(ctrl, batched=True), x0, 1.0)
    assert set(calls) == {(2, 5)} and len(calls) == 21
    np.testing.assert_allclose(batch.x, linpred.simulate(PLANT, ctrl, x0, 1.0).x, rtol=1e-11, atol=1e-12)


def test_predictions_of_a_user_controller_are_recorded():
    class Predicting(StateFeedback):
        predicts = True

        def predict(self, t, x, history):
            return np.tile(x, (2, 1)) * t

    run = linpred.simulate(PLANT, Predicting(), [1.0, 0.0], 1.0)
    assert run.predictions.shape == (2, 2, 21)
    np.testing.assert_allclose(run.predictions[0, :, 4], run.x[:, 4] * run.t[4])


def test_a_linear_predictor_drives_a_nonlinear_plant_within_the_square_of_the_state():
    """Designed on the linearization; on the plant the run differs from the linear one by O(|x0|^2)."""
    model = linpred.linearize(NONLINEAR, [0.0, 0.0], [0.0, 0.0])
    np.testing.assert_allclose(model.A, PLANT.A, atol=1e-9)
    np.testing.assert_allclose(model.B, PLANT.B, atol=1e-9)
    ctrl = linpred.PredictorFeedback(model, K, DT)
    gaps = []
    for size in (1e-1, 1e-2, 1e-3):
        x0 = size * np.array([1.0, -0.5])
        real = linpred.simulate(NONLINEAR, ctrl, x0, 5.0)
        ideal = linpred.simulate(model, ctrl, x0, 5.0)
        assert real.predictions is not None and real.success
        gaps.append(np.abs(real.x - ideal.x).max() / size ** 2)
    # Quadratic: the gap over |x0|^2 tends to a constant (it would grow tenfold per step if linear in |x0|).
    assert 0 < gaps[-1] < 10 and abs(gaps[2] / gaps[1] - 1) < 0.1


def test_a_linear_predictor_runs_a_nonlinear_batch():
    ctrl = linpred.PredictorFeedback(PLANT, K, DT)
    x0 = np.array([[0.1, -0.2], [0.0, 0.1]])
    batch = linpred.simulate(NONLINEAR, ctrl, x0, 2.0)
    np.testing.assert_allclose(batch.trace(1).x, linpred.simulate(NONLINEAR, ctrl, x0[:, 1], 2.0).x, rtol=1e-13)
    assert batch.predictions.shape == (2, 2, 2, 41)


def test_a_nonlinear_controller_on_a_linear_plant_is_the_plant_wrapped_as_nonlinear():
    laws = [lambda t, x: K[0] @ np.asarray(x), lambda t, x: K[1] @ np.asarray(x)]
    wrapped = nl.NonlinearDelaySystem(lambda t, x, u: list(PLANT.A @ x + PLANT.B @ u), 2, PLANT.delays)
    ctrl = nl.PredictorFeedback(wrapped, laws, DT, substeps=4)
    exact = linpred.simulate(PLANT, ctrl, [1.0, 0.5], 3.0)
    rk4 = linpred.simulate(wrapped, ctrl, [1.0, 0.5], 3.0, substeps=4)
    np.testing.assert_allclose(exact.x, rk4.x, atol=1e-9)  # the plant: exact step against RK4 (order 4)
    np.testing.assert_allclose(exact.predictions, rk4.predictions, atol=1e-9)


class Missing:
    def __init__(self, **members):
        for name, value in members.items():
            setattr(self, name, value)


FULL = dict(dt=DT, m=2, history_length=0, control=lambda t, x, h: K @ x)


@pytest.mark.parametrize("drop", ["dt", "m", "history_length", "control"])
def test_a_controller_missing_a_member_is_named(drop):
    members = {k: v for k, v in FULL.items() if k != drop}
    with pytest.raises(TypeError, match=rf"`controller` must be a controller: an object with `dt`, `m`, "
                                        rf"`history_length` and a method `control\(t, x, history\) -> u` \(see "
                                        rf"linpred.loop.Controller\); found Missing, which has no `{drop}` \("):
        linpred.simulate(PLANT, Missing(**members), [1.0, 0.0], 1.0)


@pytest.mark.parametrize("members, error, match", [
    (dict(m=2.0), TypeError, r"`controller.m` must be the number of input channels it drives \(an int >= 1\); "
                             r"found 2.0 of type float"),
    (dict(m=True), TypeError, r"`controller.m` must be the number"),
    (dict(history_length=-1), ValueError, r"`controller.history_length` must be the number of past held inputs it "
                                          r"reads \(an int >= 0\); found -1"),
    (dict(dt=-0.1), ValueError, r"`controller.dt` must be finite and > 0; found -0.1"),
    (dict(control=3), TypeError, r"`controller.control` must be a method control\(t, x, history\) -> u; found int"),
    (dict(m=3), ValueError, r"`controller` drives 3 input channels but `plant` has m = 2"),
])
def test_controller_members_are_checked(members, error, match):
    with pytest.raises(error, match=match):
        linpred.simulate(PLANT, Missing(**(FULL | members)), [1.0, 0.0], 1.0)


@pytest.mark.parametrize("output, error, match", [
    (lambda x: K @ x[:1] if False else np.zeros(3), ValueError,
     r"`controller.control` must return shape \(2,\) \(one entry per input channel\); at t = 0 it returned shape "
     r"\(3,\)"),
    (lambda x: np.array([np.nan, 0.0]), ValueError,
     r"`controller.control` must return finite inputs; at t = 0 it returned \[nan, 0.0\] for the finite state "
     r"\[1.0, 0.0\]"),
    (lambda x: "fast", TypeError, r"`controller.control` must return real numbers, shape \(2,\); at t = 0 it "
                                  r"returned str 'fast'"),
    (lambda x: [True, False], TypeError, r"`controller.control` must return real numbers.*dtype bool"),
    (lambda x: [[1.0], [2.0, 3.0]], ValueError, r"`controller.control` must return an array of shape \(2,\); at "
                                                r"t = 0 it returned list"),
])
@pytest.mark.parametrize("plant", [PLANT, NONLINEAR], ids=["linear", "nonlinear"])
def test_what_control_returns_is_checked(plant, output, error, match):
    with pytest.raises(error, match=match):
        linpred.simulate(plant, Missing(**(FULL | dict(control=lambda t, x, h: output(x)))), [1.0, 0.0], 1.0)


def test_a_scalar_is_the_input_of_a_single_channel():
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.1])
    run = linpred.simulate(plant, Missing(dt=0.1, m=1, history_length=0, control=lambda t, x, h: -x[0]), [1.0], 1.0)
    expected = [1.0, 1.0]  # x' = u(t - 0.1), u = -x: x_{k+1} = x_k - 0.1 x_{k-1} with u_{-1} = 0
    while len(expected) < 11:
        expected.append(expected[-1] - 0.1 * expected[-2])
    np.testing.assert_allclose(run.x[0], expected, rtol=1e-13)


def test_a_diverging_user_loop_ends_as_diverged_not_as_an_error():
    plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.1])
    grow = Missing(dt=0.1, m=1, history_length=0, control=lambda t, x, h: 1e30 * x)
    with pytest.warns(linpred.errors.DivergenceWarning):
        run = linpred.simulate(plant, grow, [1.0], 5.0)
    assert run.status == "diverged" and np.all(np.isfinite(run.x))


@pytest.mark.parametrize("make", [
    lambda: linpred.PredictorFeedback(PLANT, K, DT),
    lambda: linpred.NominalFeedback(K, dt=DT),
    lambda: nl.PredictorFeedback(NONLINEAR, [lambda t, x: 0.0] * 2, DT),
    lambda: nl.NominalFeedback([lambda t, x: 0.0] * 2),
], ids=["predictor", "nominal", "nonlinear predictor", "nonlinear nominal"])
def test_linpred_controllers_are_immutable_and_hashable(make):
    ctrl = make()
    for name in ("dt", "kernel", "gain", "history_length", "laws", "anything"):
        with pytest.raises(AttributeError, match=rf"{type(ctrl).__name__} is immutable: `{name}` cannot be set on a "
                                                 r"built controller"):
            setattr(ctrl, name, 1.0)
    with pytest.raises(AttributeError, match="is immutable"):
        del ctrl.dt
    assert isinstance(hash(ctrl), int) and ctrl == ctrl


def test_linear_controllers_compare_by_configuration():
    a, b = linpred.PredictorFeedback(PLANT, K, DT), linpred.PredictorFeedback(PLANT, K.copy(), DT)
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != linpred.PredictorFeedback(PLANT, K, DT, method="continuous")
    assert a != linpred.PredictorFeedback(PLANT.with_delays([0.3, 0.2]), K, DT)
    assert linpred.NominalFeedback(K, dt=DT) != linpred.NominalFeedback(K, dt=2 * DT)
    assert a != linpred.NominalFeedback(K, dt=DT)


def test_vector_and_per_channel_laws_give_the_same_loop():
    def per(i):
        return lambda t, x: -1.5 * x[i] - 0.5 * math.sin(t) * x[1 - i]

    def vector(t, x):
        return [per(0)(t, x), per(1)(t, x)]

    x0 = [0.2, -0.1]
    for one, many in ((nl.PredictorFeedback(NONLINEAR, vector, DT),
                       nl.PredictorFeedback(NONLINEAR, [per(0), per(1)], DT)),
                      (nl.NominalFeedback(vector, m=2), nl.NominalFeedback([per(0), per(1)]))):
        a = linpred.simulate(NONLINEAR, one, x0, 3.0, DT)
        b = linpred.simulate(NONLINEAR, many, x0, 3.0, DT)
        np.testing.assert_array_equal(a.x, b.x)


def test_a_vector_law_of_the_wrong_length_is_named():
    with pytest.raises(ValueError, match=r"`kappas` must return a sequence of 2 numbers; kappas\(t=0, x=\[0.2, "
                                         r"-0.1\]\) returned shape \(3,\)"):
        linpred.simulate(NONLINEAR, nl.PredictorFeedback(NONLINEAR, lambda t, x: [0.0] * 3, DT), [0.2, -0.1], 1.0)
    with pytest.raises(ValueError, match=r"One vector law kappa\(t, x\) -> \(m,\) needs the number of channels"):
        nl.NominalFeedback(lambda t, x: [0.0, 0.0])
