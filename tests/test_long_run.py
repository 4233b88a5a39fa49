"""Long runs: 10^6 samples of a marginally stable predictor loop stay exact, and memory stays flat.

The plant is the harmonic oscillator ``x1' = x2, x2' = -x1 + u(t - 0.5)``
sampled every ``dt = 0.01`` (the delay is d = 50 samples). The gain places the
eigenvalues of the sampled delay-free loop ``F + G K`` on the unit circle,
``exp(+-2i dt)``: with the exact discrete predictor the loop is
``x_{k+1} = (F + G K) x_k`` after d samples, so the state neither decays nor
grows and stays O(1) over 10^6 samples (10^4 s, about 3200 turns). Nothing
hides rounding growth behind a decaying state.
"""

import tracemalloc
import warnings

import control
import numpy as np
import pytest

import linpred
from _reference import block_flow

pytestmark = pytest.mark.slow  # 10^6 samples

DT, DELAY, STEPS = 0.01, 0.5, 10**6
A = np.array([[0.0, 1.0], [-1.0, 0.0]])
B = np.array([[0.0], [1.0]])


def _loop():
    sys = linpred.DelaySystem(A, B, [DELAY])
    F, G = block_flow(A, B, DT)
    K = -control.place(F, G, np.exp([2j * DT, -2j * DT]))  # python-control: u = -K x
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", linpred.errors.UnstableGainWarning)  # marginal on purpose
        ctrl = linpred.PredictorFeedback(sys, K, DT)
    return sys, ctrl, F + G @ K


def _relative_prediction_error(run, window):
    d = int(round(DELAY / DT))
    x, P = run.x, run.predictions[0]
    return np.abs(P[:, window] - x[:, window + d]).max() / np.abs(x[:, window + d]).max()


def test_a_million_samples_stay_exact():
    """At the start and at the end of 10^6 samples: P(t_k) = x_{k+d} to 1e-8 relative, state O(1), and
    the last state equals (F + G K)^(N - d) x_d computed independently by repeated squaring."""
    sys, ctrl, M = _loop()
    run = linpred.simulate(sys, ctrl, [1.0, 0.0], STEPS * DT, DT)
    N, d = run.t.size - 1, int(round(DELAY / DT))
    assert N == STEPS and run.success
    start, end = np.arange(0, 2000), np.arange(N - d - 2000, N - d + 1)
    assert _relative_prediction_error(run, start) < 1e-8
    assert _relative_prediction_error(run, end) < 1e-8
    assert 0.3 < np.abs(run.x[:, -2000:]).max() < 3.0  # neither decayed nor grown
    expected = np.linalg.matrix_power(M, N - d) @ run.x[:, d]
    np.testing.assert_allclose(run.x[:, -1], expected, rtol=0, atol=1e-8 * np.abs(expected).max())


def _traced(sys, ctrl, steps):
    """``(retained, peak, data)``: bytes one simulate allocated and still holds, its high-water mark, and the
    bytes of its result arrays (x, u, t, u_past); the lazy predictions read those, no copy."""
    tracemalloc.start()
    run = linpred.simulate(sys, ctrl, [1.0, 0.0], steps * DT, DT)
    retained, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    data = run.x.nbytes + run.u.nbytes + run.t.nbytes + run.u_past.nbytes
    return retained, peak, data


# tracemalloc slows the Python time loop about sixfold, so memory is measured on 1e4 and 5e4 samples (the same
# 1:5 ratio as 2e5 : 1e6): 4e4 extra samples turn any per-sample leak of 0.1 byte or more into > 4 KB.
SHORT, LONG = 10**4, 5 * 10**4


@pytest.fixture(scope="module")
def memory():
    sys, ctrl, _ = _loop()
    linpred.simulate(sys, ctrl, [1.0, 0.0], 100 * DT, DT)  # one-time allocations (caches) stay out of the figures
    return [_traced(sys, ctrl, steps) for steps in (SHORT, LONG)]


def test_memory_is_flat_beyond_the_result_arrays(memory):
    """What one simulate keeps beyond its result arrays (x, u, t, u_past) does not grow with the run length."""
    (short, _, data_short), (long, _, data_long) = memory
    growth = (long - data_long) - (short - data_short)
    assert abs(growth) < 4096, growth


def test_peak_memory_is_flat_beyond_the_result_arrays(memory):
    """The high-water mark of one simulate beyond its result arrays does not grow with the run length."""
    (_, short, data_short), (_, long, data_long) = memory
    growth = (long - data_long) - (short - data_short)
    assert abs(growth) < 4096, growth


def test_history_memory_is_the_data_and_loading_is_vectorized():
    """10^6 held samples of 3 channels: the buffer is 2 * 8 * m bytes a sample and nothing per sample besides."""
    length, m = 10**6, 3
    past = np.random.default_rng(7).standard_normal((m, length))
    tracemalloc.start()
    history = linpred.loop.InputHistory.from_samples(past, state_size=4)
    retained, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    data = 8 * (4 + 2 * length * m)
    assert history._flat.nbytes == data and retained < data + 64 * 1024
    np.testing.assert_array_equal(history.window(), past)   # lag order in, lag order out
    history.push([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(history.lag(1), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(history.lag(length), past[:, -2])
