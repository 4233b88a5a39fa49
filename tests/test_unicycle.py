"""The paper's unicycle: predictor feedback against the delay-free loop, the uncompensated loop, the CLI."""

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import linpred
import linpred.nonlinear as nl
from linpred.__main__ import main
from linpred.examples import unicycle

CASE = unicycle()


def swapped_unicycle(delays):
    """The same unicycle with the channels listed speed first: checks that the user's order is kept."""
    case = unicycle(delays=delays[::-1])
    f = case.plant.f
    plant = nl.NonlinearDelaySystem(lambda t, x, u: f(t, x, [u[1], u[0]]), 3, delays)
    return plant, case.kappas[::-1]


def delay_free(t0, x0, t):
    """The nominal closed loop X' = f(t, X, kappa(t, X)) without delay, integrated to near machine precision."""
    f, (k1, k2) = CASE.plant.f, CASE.kappas

    def rhs(s, x):
        x = x.tolist()
        return f(s, x, [k1(s, x), k2(s, x)])

    return solve_ivp(rhs, (t0, t[-1]), x0, t_eval=t, method="DOP853", rtol=1e-12, atol=1e-13).y


def test_example_object():
    assert CASE.plant.n == 3 and CASE.plant.m == 2 and len(CASE.kappas) == 2
    np.testing.assert_array_equal(CASE.delays, [0.5, 1.0])
    np.testing.assert_array_equal(CASE.x0, [0.5, 0.5, 0.5])
    np.testing.assert_allclose(CASE.plant.rhs(0.0, [1.0, 2.0, math.pi / 2], [0.3, 2.0]), [0.0, 2.0, 0.3], atol=1e-15)
    # A hand-checked point: X3 = 0 gives M = X1 = 0.2, Q = -X2 = 0.4.
    x, t = [0.2, -0.4, 0.0], 0.7
    k1 = -0.04 * math.cos(t) - 0.08 * (1 + math.cos(t) ** 2)
    assert CASE.kappas[0](t, x) == pytest.approx(k1, rel=1e-14)
    assert CASE.kappas[1](t, x) == pytest.approx(-0.2 + 0.4 * (math.sin(t) - math.cos(t)) + 0.4 * k1, rel=1e-14)


@pytest.mark.parametrize("order", ["paper", "speed-first"])
def test_first_prediction_is_the_state_D1_later(order):
    """P_1(t_k) = X(t_k + D_1): same integrator and held inputs; D_2 = 0.737 splits every step."""
    dt, delays = 0.01, [0.3, 0.737]
    if order == "paper":
        case = unicycle(delays=delays)
        plant, kappas, first = case.plant, case.kappas, 0
    else:
        plant, kappas = swapped_unicycle(delays[::-1])
        first = 1
    history = [lambda theta: 0.3 * math.sin(4 * theta), lambda theta: 0.2 + 0.1 * theta]
    run = linpred.simulate(plant, nl.PredictorFeedback(plant, kappas, dt), CASE.x0, 3.0, dt,
                      u_history=history if order == "paper" else history[::-1])
    assert run.success
    lag = 30
    np.testing.assert_allclose(run.predictions[first][:, :-lag], run.x[:, lag:], rtol=0, atol=1e-9)


def test_speed_first_order_gives_the_same_loop():
    delays = [0.5, 1.0]
    plant, kappas = swapped_unicycle(delays[::-1])
    swapped = linpred.simulate(plant, nl.PredictorFeedback(plant, kappas, 0.02), CASE.x0, 3.0, 0.02)
    paper = linpred.simulate(CASE.plant, nl.PredictorFeedback(CASE.plant, CASE.kappas, 0.02), CASE.x0, 3.0, 0.02)
    np.testing.assert_allclose(swapped.x, paper.x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(swapped.u[::-1], paper.u, rtol=0, atol=1e-14)


def test_zero_histories_freeze_the_delayed_states():
    """Nothing arrives before D_1; the speed arrives at D_2, so the position stays put until then."""
    run = linpred.simulate(CASE.plant, nl.PredictorFeedback(CASE.plant, CASE.kappas, 0.01), CASE.x0, 1.5, 0.01)
    np.testing.assert_array_equal(run.x[:, run.t <= 0.5], np.repeat(CASE.x0[:, None], 51, axis=1))
    np.testing.assert_array_equal(run.x[:2, run.t <= 1.0], np.repeat(CASE.x0[:2, None], 101, axis=1))
    assert abs(run.x[2, 100] - CASE.x0[2]) > 0.1  # the turning rate did act


@pytest.mark.slow
def test_after_D2_the_loop_is_the_delay_free_one_to_order_dt():
    """From t = D_2 on, X is the delay-free nominal trajectory from X(D_2); the sampled law adds O(dt)."""
    steps = np.array([0.02, 0.01, 0.005])
    errors = []
    for dt in steps:
        run = linpred.simulate(CASE.plant, nl.PredictorFeedback(CASE.plant, CASE.kappas, dt), CASE.x0, 6.0, dt)
        start = int(round(1.0 / dt))
        reference = delay_free(1.0, run.x[:, start], run.t[start:])
        errors.append(np.abs(run.x[:, start:] - reference).max())
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 0.9 < order < 1.1, (order, errors)
    assert errors[-1] < 1e-3, errors


@pytest.mark.slow
def test_uncompensated_laws_do_not_stabilize():
    """What happens (checked at dt = 0.02, 0.01, 0.005): |X| grows past 5 near t = 13 s and the
    loop leaves the floating-point range a few seconds later; the predictor loop decays meanwhile."""
    dt = 0.01
    with pytest.warns(linpred.errors.DivergenceWarning), pytest.warns(linpred.errors.IntegrationAccuracyWarning):
        nominal = linpred.simulate(CASE.plant, nl.NominalFeedback(CASE.kappas), CASE.x0, 25.0, dt)
    predictor = linpred.simulate(CASE.plant, nl.PredictorFeedback(CASE.plant, CASE.kappas, dt), CASE.x0, 14.0, dt)
    assert np.abs(nominal.x[:, nominal.t <= 14.0]).max() > 5.0
    assert nominal.status == "diverged" and nominal.t[-1] < 25.0, nominal.message
    assert np.linalg.norm(predictor.x, axis=0)[predictor.t >= 5].max() < 0.6 * np.linalg.norm(CASE.x0)


@pytest.mark.slow
def test_cli_writes_three_figures_and_a_table(tmp_path, capsys):
    assert main(["unicycle", "--out", str(tmp_path), "--T", "3"]) == 0
    out = capsys.readouterr().out
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["unicycle_inputs_predictor.png", "unicycle_states_predictor.png",
                     "unicycle_states_uncompensated.png"]
    for name in names:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "predictor |X|" in out and "uncompensated |X|" in out
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert [row[0] for row in rows] == ["0.00", "1.00", "2.00", "3.00"]
    assert float(rows[0][1]) == pytest.approx(np.linalg.norm(CASE.x0), rel=1e-3)


@pytest.mark.filterwarnings("ignore::linpred.errors.IntegrationAccuracyWarning")  # of the independent check's runs
def test_cli_stops_the_uncompensated_loop_where_rk4_no_longer_resolves_it(tmp_path, capsys, monkeypatch):
    """At dt = 0.05 the uncompensated run parts from its twin with twice the RK4 substeps near t = 11.8 s
    (|X| about 4): the table, the figure and one line stop there; no raw warning is printed."""
    import matplotlib.pyplot as plt

    kept = []
    monkeypatch.setattr(plt, "close", kept.append)  # keep the figures open to look at them
    assert main(["unicycle", "--out", str(tmp_path), "--dt", "0.05", "--T", "14"]) == 0
    out, err = capsys.readouterr()
    assert "Warning" not in err and "Warning" not in out and "nominal = " not in err  # no raw warning, no source
    told = [line for line in out.splitlines() if line.startswith("uncompensated:")]
    assert len(told) == 1
    found = re.fullmatch(r"uncompensated: \|X\| grows from 0\.866 to ([\d.]+) by t = ([\d.]+) s, where RK4 at "
                         r"dt = 0\.05 stops resolving the loop \(a run with twice the substeps departs by more than "
                         r"1e-06 of \|X\| after it\); the table and the figure stop there", told[0])
    assert found, told[0]
    size, stop = float(found[1]), float(found[2])
    # The claim, checked independently: substeps 1 and 2 agree to 1e-6 up to `stop`, and part right after it.
    runs = [linpred.simulate(CASE.plant, nl.NominalFeedback(CASE.kappas), CASE.x0, 14.0, 0.05, substeps=s,
                             on_divergence="ignore") for s in (1, 2)]
    gap = np.linalg.norm(runs[0].x - runs[1].x, axis=0) / np.maximum(np.linalg.norm(runs[1].x, axis=0), 0.866)
    k = int(round(stop / 0.05))
    assert gap[:k + 1].max() <= 1e-6 < gap[k + 1] and size == pytest.approx(np.linalg.norm(runs[0].x[:, k]), rel=1e-3)
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line.strip()[:1].isdigit()}
    assert rows["10.00"][1] != "not" and rows["14.00"][1:] == ["not", "resolved"]
    (figure,) = [fig for fig in kept if "uncompensated" in fig.axes[0].get_title()]
    ax = figure.axes[0]
    assert max(line.get_xdata()[-1] for line in ax.get_lines()[:3]) == pytest.approx(stop)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"RK4 no longer resolves the loop after t = {stop:g} s" in legend
    assert ax.get_xlim() == (0.0, 14.0) and sorted(p.name for p in tmp_path.glob("*.png")) == [
        "unicycle_inputs_predictor.png", "unicycle_states_predictor.png", "unicycle_states_uncompensated.png"]
