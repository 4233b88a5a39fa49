"""What robust_gain reuses within one design run, and how a run cut short says how far it is from converged."""

import warnings

import numpy as np
import pytest

import linpred
import linpred.design._problem as problem_module
from linpred.design._problem import RobustProblem, Samples
from linpred.errors import DesignAccuracyWarning
from linpred.exact._sensitivity import GainFamily
from linpred.exact.edges import DelayErrors


def _plant():
    rng = np.random.default_rng(3)
    return linpred.DelaySystem(rng.standard_normal((3, 3)) * 0.6, rng.standard_normal((3, 2)), [0.2, 0.5])


def test_a_kept_sampled_plant_is_the_one_sampling_builds():
    plant, dt = _plant(), 0.05
    samples, errors = Samples(dt), DelayErrors.channel(plant, None)
    for delta in (0.13, -0.4, 0.13):  # fractional delays in samples, and one met again
        perturbed = samples.plant(errors, delta)
        direct = errors.plant(delta)
        np.testing.assert_allclose(perturbed.delays, direct.delays, rtol=0, atol=1e-15)
        kept, fresh = samples.sampled(perturbed), direct.sampled(dt)
        for name in ("F", "G", "lag_matrices", "input_matrix"):
            np.testing.assert_allclose(getattr(kept, name), getattr(fresh, name), rtol=0, atol=1e-15)
        controller = linpred.PredictorFeedback(plant, linpred.place_gain(plant, [-1.0, -1.5, -2.0]), dt)
        engine = problem_module._Engine(controller, samples)
        np.testing.assert_allclose(engine.loop(perturbed).M, linpred.lifted_loop(direct, controller).M,
                                   rtol=0, atol=1e-15)
    assert samples.plant(errors, 0.13) is samples.plant(errors, 0.13)  # built once
    assert samples.sampled(samples.plant(errors, 0.13)) is samples.sampled(errors.plant(0.13))  # by (A, B, delays)
    assert samples.sampled(samples.plant(errors, 0.13)) is not samples.sampled(samples.plant(errors, 0.14))


def test_the_oldest_plants_are_dropped_beyond_what_a_run_keeps(monkeypatch):
    monkeypatch.setattr(problem_module, "KEPT", 2)
    plant = _plant()
    samples, errors = Samples(0.05), DelayErrors.channel(plant, 0)
    first = samples.plant(errors, 0.1)
    samples.plant(errors, 0.2)
    samples.plant(errors, 0.1)  # used again: now the newest
    samples.plant(errors, 0.3)  # drops 0.2, the least recently used
    assert samples.plant(errors, 0.1) is first
    assert len(samples._plants) == 2


def test_an_evaluation_on_kept_plants_finds_the_margin_of_fresh_ones(monkeypatch):
    plant, dt = _plant(), 0.05
    K = linpred.place_gain(plant, [-3.0, -4.0, -5.0])  # margin 0.50 by mismatch_margin
    family = GainFamily(plant, dt, "discrete")

    def evaluate():
        problem = RobustProblem(family, [DelayErrors.channel(plant, None)], 1.0, ())
        first = problem.evaluate(K)
        return first, problem.evaluate(K, order=first.edges)  # the second on plants kept from the first

    kept, again = evaluate()
    monkeypatch.setattr(problem_module, "KEPT", 0)  # nothing kept: every plant sampled afresh
    fresh, _ = evaluate()
    assert 0 < fresh.margin < 1
    assert kept.margin == again.margin == fresh.margin and kept.edges == fresh.edges


def test_a_run_cut_short_says_how_far_it_is_from_converged(monkeypatch):
    import linpred.design.robust as robust

    monkeypatch.setattr(robust, "EXPLORE", 1)
    monkeypatch.setattr(robust, "BUDGET", 5)
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignAccuracyWarning)
        design = linpred.robust_gain(sys, 0.1, decay=2.0)
    assert not design.converged
    assert "evaluation budget ran out" in design.message
    gained = float(design.message.split("evaluations gained ")[1].split(" ")[0])
    assert gained >= 0  # the merit of an ascent never falls
    assert "was predicted" in design.message and "trust radius is" in design.message
    radius = float(design.message.split("trust radius is ")[1].split(" ")[0])
    assert 1e-4 <= radius <= 0.5  # above the stopping test (else it had converged), at most the largest radius
    with pytest.warns(DesignAccuracyWarning, match=r"still improved \(its last \d evaluations gained"):
        linpred.robust_gain(sys, 0.1, decay=2.0)
