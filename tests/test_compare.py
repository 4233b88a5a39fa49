"""compare: both loops, their spectra and the delay margin, with options routed where they belong."""

import numpy as np
import pytest

import linpred
from conftest import random_plant


def test_compare_runs_both_loops_and_analyses(rng):
    sys, K = random_plant(rng, 3, [0.3, 0.6])
    x0 = rng.standard_normal(3)
    history = [0.5, lambda th: np.cos(3 * th)]
    both = linpred.compare(sys, K, x0, 4.0, 0.01, method="continuous", u_history=history, count=5)
    predictor = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.01, method="continuous"), x0, 4.0, 0.01,
                                 u_history=history)
    nominal = linpred.simulate(sys, linpred.NominalFeedback(K), x0, 4.0, 0.01, u_history=history)
    np.testing.assert_array_equal(both.predictor.x, predictor.x)
    np.testing.assert_array_equal(both.uncompensated.x, nominal.x)
    np.testing.assert_array_equal(both.uncompensated.u_past, nominal.u_past)
    np.testing.assert_allclose(both.roots.roots, linpred.uncompensated_roots(sys, K, count=5).roots, rtol=1e-12)
    assert both.delay_margin == linpred.delay_margin(sys, K)
    np.testing.assert_allclose(np.sort_complex(both.closed_loop_eigenvalues),
                               np.sort_complex(np.linalg.eigvals(sys.A + sys.B @ K)), rtol=1e-12)
    assert both.closed_loop_eigenvalues[0].real == np.linalg.eigvals(sys.A + sys.B @ K).real.max()
    # A margin above 1 means stable at the nominal delays (scale 1).
    assert both.delay_margin <= 1 or both.roots.abscissa < 0
    assert "predictor:" in both.summary and f"delay margin {both.delay_margin:.4g}" in both.summary


def test_compare_checks_its_arguments(rng):
    sys, K = random_plant(rng, 2, [0.3])
    with pytest.raises(ValueError, match=r"`K` must have shape \(1, 2\)"):
        linpred.compare(sys, K.T, [1.0, 0.0], 1.0, 0.1)
    with pytest.raises(ValueError, match=r"`method` must be one of"):
        linpred.compare(sys, K, [1.0, 0.0], 1.0, 0.1, method="euler")
    with pytest.raises(ValueError, match=r"`count` must be an integer >= 1"):
        linpred.compare(sys, K, [1.0, 0.0], 1.0, 0.1, count=0)
