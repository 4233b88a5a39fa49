"""Linear batches: every trace is the single run from its initial data, whichever exact route the batch takes."""

import numpy as np
import pytest

import linpred
from linpred.errors import DivergenceWarning, UnstableGainWarning
from _reference import random_plant


@pytest.fixture
def loop(rng):
    sys, K = random_plant(rng, 3, [0.2, 0.05, 0.35])
    return sys, linpred.PredictorFeedback(sys, K, 0.05, method="continuous")


def assert_traces_are_single_runs(batch, runs):
    for b, single in enumerate(runs):
        scale = np.abs(single.x).max()
        np.testing.assert_allclose(batch.x[:, b], single.x, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(batch.u[:, b], single.u, rtol=0, atol=1e-10 * np.abs(single.u).max())
        np.testing.assert_allclose(batch.predictions[:, :, b], single.predictions, rtol=0, atol=1e-10 * scale)


def test_shared_history_batch_is_superposed_exactly(loop, rng):
    """Only x0 varies: the batch is composed from n + 1 basis runs; each trace equals its own run."""
    sys, ctrl = loop
    X0 = rng.standard_normal((3, 6))
    history = [0.3, lambda th: np.sin(5 * th), -0.1]
    d = rng.standard_normal((3, 41))
    batch = linpred.simulate(sys, ctrl, X0, 2.0, u_history=history, disturbance=d)
    assert batch.x.shape == (3, 6, 41) and batch.u.shape == (3, 6, 41) and batch.predictions.shape == (3, 3, 6, 41)
    assert batch.traces == 6 and batch.u_past.shape == (3, ctrl.history_length)
    assert_traces_are_single_runs(batch, [linpred.simulate(sys, ctrl, X0[:, b], 2.0, u_history=history,
                                                           disturbance=d) for b in range(6)])


def test_histories_and_disturbances_per_trace_run_the_batched_loop(loop, rng):
    sys, ctrl = loop
    X0 = rng.standard_normal((3, 4))
    H = rng.standard_normal((3, 4, ctrl.history_length))
    D = rng.standard_normal((3, 4, 21))
    batch = linpred.simulate(sys, ctrl, X0, 1.0, u_history=H, disturbance=D)
    assert batch.u_past.shape == (3, 4, ctrl.history_length) and batch.disturbance.shape == (3, 4, 21)
    assert_traces_are_single_runs(batch, [linpred.simulate(sys, ctrl, X0[:, b], 1.0, u_history=H[:, b],
                                                           disturbance=D[:, b]) for b in range(4)])
    shared = linpred.simulate(sys, ctrl, X0, 1.0, u_history=H, disturbance=D[:, 0])  # one disturbance for all
    single = linpred.simulate(sys, ctrl, X0[:, 2], 1.0, u_history=H[:, 2], disturbance=D[:, 0])
    np.testing.assert_allclose(shared.x[:, 2], single.x, rtol=0, atol=1e-10 * np.abs(single.x).max())


def test_a_trace_matches_its_single_run_object_and_converts(loop, rng):
    sys, ctrl = loop
    batch = linpred.simulate(sys, ctrl, rng.standard_normal((3, 3)), 1.0)
    one = batch.trace(1)
    assert one.traces is None and one.x.shape == (3, 21) and one.success
    response = batch.to_timeresponse()
    assert response.ntraces == 3 and response.states.shape == (3, 3, 21)
    assert "3 traces" in batch.summary
    with pytest.raises(IndexError, match=r"`b` must be an integer trace index in \[0, 3\); found 3"):
        batch.trace(3)
    with pytest.raises(ValueError, match="`trace` applies to a batch run"):
        one.trace(0)


def test_a_diverging_trace_is_nan_from_then_on_and_named():
    """Per-trace histories: one trace overflows (a huge history, a fast mode), the others run to the end."""
    sys = linpred.DelaySystem([[30.0]], [[1.0]], [0.3])
    ctrl = linpred.NominalFeedback([[-1.0]], dt=0.1)
    H = np.zeros((1, 3, 3))
    H[0, 1] = 1e300
    with pytest.warns(DivergenceWarning, match=r"1 of 3 traces diverged \(trace 1: .*Diverged traces: \[1\]"):
        batch = linpred.simulate(sys, ctrl, np.ones((1, 3)), 2.0, u_history=H)
    assert np.all(np.isfinite(batch.x[:, [0, 2]])) and np.isnan(batch.x[0, 1, -1])
    assert batch.status == "diverged" and batch.trace(0).success and not batch.trace(1).success


def test_a_superposed_batch_whose_basis_overflows_runs_its_traces_as_blocks():
    """One history for all: the unit-x0 basis overflows, yet x0 = 0 and small traces stay finite in their own runs."""
    sys = linpred.DelaySystem([[40.0]], [[1.0]], [0.3])
    ctrl = linpred.NominalFeedback([[-1.0]], dt=0.1)  # unstable: e^{40 t} from the unit state
    x0 = np.array([[0.0, 1e-300, 1.0]])
    singles = [linpred.simulate(sys, ctrl, x0[:, b], 20.0, on_divergence="ignore") for b in range(3)]
    assert singles[0].success and not singles[2].success  # zero stays zero; the unit state overflows
    with pytest.warns(DivergenceWarning, match=r"traces diverged"):
        batch = linpred.simulate(sys, ctrl, x0, 20.0)
    for b, single in enumerate(singles):
        reached = single.t.size
        np.testing.assert_allclose(batch.x[:, b, :reached], single.x, rtol=1e-12, atol=0)
        assert np.all(np.isnan(batch.x[:, b, reached:]))
    assert batch.trace(0).success and np.all(batch.x[0, 0] == 0.0)


def test_an_empty_batch_is_refused(loop):
    sys, ctrl = loop
    with pytest.raises(ValueError, match=r"`x0` of shape \(3, 0\) is an empty batch: no trace to run\. Give x0 of "
                                         r"shape \(3,\) for one run, or \(3, B\) with B >= 1\."):
        linpred.simulate(sys, ctrl, np.zeros((3, 0)), 1.0)


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(x0=np.zeros((3, 2, 2))), ValueError, r"`x0` must have shape \(3,\); found \(3, 2, 2\)"),
    (dict(x0=np.zeros((2, 4))), ValueError, r"`x0` must have shape \(3, any\); found \(2, 4\)\. .*or x0 of shape "
                                            r"\(3, B\) for B runs at once"),
    (dict(u_history=np.zeros((3, 5, 2))), ValueError, r"`u_history` must have shape \(3, 4, any\); found \(3, 5, 2\)"),
    (dict(disturbance=np.zeros((3, 5, 21))), ValueError, r"`disturbance` must have shape \(3, 4, 21\); found "
                                                         r"\(3, 5, 21\)"),
])
def test_bad_batches_are_named(loop, kwargs, error, match):
    sys, ctrl = loop
    args = dict(x0=np.zeros((3, 4))) | kwargs
    with pytest.raises(error, match=match):
        linpred.simulate(sys, ctrl, args.pop("x0"), 1.0, **args)


def test_a_history_per_trace_needs_a_batch(loop):
    sys, ctrl = loop
    with pytest.raises(ValueError, match=r"`u_history` must have shape \(3, any\); found \(3, 2, 4\)\. .*needs x0 of "
                                         r"shape \(n, B\)"):
        linpred.simulate(sys, ctrl, np.zeros(3), 1.0, u_history=np.zeros((3, 2, 4)))


def test_decay_analyses_take_one_trace_of_a_batch(loop, rng):
    sys, ctrl = loop
    batch = linpred.simulate(sys, ctrl, rng.standard_normal((3, 2)), 6.0)
    with pytest.raises(ValueError, match=r"verify_decay: `run` is a batch of 2 traces; .*Pass run.trace\(b\)"):
        linpred.verify_decay(batch)
    single = linpred.simulate(sys, ctrl, batch.x[:, 1, 0], 6.0)
    assert linpred.verify_decay(batch.trace(1)).rate == pytest.approx(linpred.verify_decay(single).rate, rel=1e-9)


def test_superposed_batch_that_overflows_is_reported_as_diverged():
    # A shared-history batch is a superposition of finite basis runs; a huge x0 overflowed only in the
    # combination and the run said "success" with inf in x.
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    with pytest.warns(UnstableGainWarning):
        unstable = linpred.PredictorFeedback(sys, [[0.5]], 0.1)
    with pytest.warns(DivergenceWarning, match=r"1 of 3 traces diverged \(trace 1"):
        run = linpred.simulate(sys, unstable, [[1.0, 1e300, -1.0]], 50.0)
    assert run.status == "diverged"
    assert np.all(np.isfinite(run.x[:, [0, 2]]))
    first = int(np.argmin(np.isfinite(run.x[0, 1])))
    assert first > 0 and np.all(np.isnan(run.x[0, 1, first:]))
    with pytest.warns(DivergenceWarning) as single:  # the same sample as the single run
        alone = linpred.simulate(sys, unstable, [1e300], 50.0)
    assert alone.t[alone.x.shape[1] - 1] == pytest.approx(run.t[first - 1]) and single
    assert np.all(np.isnan(run.predictions[:, :, 1, first:])) and np.all(np.isfinite(run.predictions[:, :, [0, 2]]))


@pytest.mark.parametrize("b", [1.0, True, "0", None])
def test_trace_index_of_the_wrong_type_is_a_type_error(b):
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    runs = linpred.simulate(sys, ctrl, [[1.0, 2.0, -1.0]], 1.0)
    with pytest.raises(TypeError, match=r"`b` must be an integer trace index in \[0, 3\); found"):
        runs.trace(b)
