"""compare(plant, {name: controller}): every figure of the table against an independent computation.

The three plants and four controllers are those of notebooks/10_against_smith.ipynb. The runs are
recomputed by iterating the lifted loop z_{k+1} = M z_k + E d + R r (not simulate), the radius by a
dense eigenvalue solve, the H-infinity norm by a dense frequency grid (a lower bound), the noise gain by
the impulse response of simulate's measurement noise (output feedback) or the sum of C M^k V (state).
"""

import math
import sys

import control
import numpy as np
import pytest

import linpred
from linpred.analysis.scorecard import COLUMNS, settling_time

DT = 0.1
TC = 0.5  # the delay-free closed-loop time constant every model-based design aims at
T = 30.0


def notebook_plants():
    """The notebook's plants, each with predictor feedback, the filtered and classic Smith predictors and a PI."""
    stable = linpred.DelaySystem([[-1.0]], [[1.0]], [1.0], C=[[1.0]])
    integrating = linpred.DelaySystem([[0.0]], [[1.0]], [1.0], C=[[1.0]])
    unstable = linpred.DelaySystem([[1.0]], [[1.0]], [0.5], C=[[1.0]])
    primaries = {"stable": linpred.simc_pi(1.0, 1.0, 0.0, DT, tau_c=TC),
                 "integrating": linpred.simc_pi(1.0, math.inf, 0.0, DT, tau_c=TC),
                 "unstable": control.tf([4.0, 4.0 * (DT - 1)], [1.0, -1.0], DT)}
    pis = {"stable": linpred.simc_pi(1.0, 1.0, 1.0, DT), "integrating": linpred.simc_pi(1.0, math.inf, 1.0, DT),
           "unstable": control.tf([1.5, 1.5 * (DT / 8.0 - 1)], [1.0, -1.0], DT)}
    out = {}
    for name, plant in (("stable", stable), ("integrating", integrating), ("unstable", unstable)):
        K = [[-1 / TC - plant.A[0, 0]]]
        out[name] = plant, {"predictor": linpred.PredictorFeedback(plant, K, DT),
                            "filtered Smith": linpred.FilteredSmithPredictor(plant, primaries[name], DT),
                            "Smith": linpred.SmithPredictor(plant, primaries[name], DT),
                            "PI": linpred.from_control(pis[name])}
    return out


def lifted_run(loop, d=None, r=None, steps=int(T / DT)):
    """``x_k`` and ``u_k`` of the lifted loop from rest with a constant load `d` and reference `r`."""
    z = np.zeros(loop.order)
    xs, us = [], []
    for _ in range(steps + 1):
        xs.append(loop.C[:loop.n] @ z)
        u = loop.C[loop.n:] @ z + (loop.form.D_r @ r if r is not None else 0.0)
        us.append(u)
        z = loop.M @ z + (loop.E @ d if d is not None else 0.0) + (loop.R @ r if r is not None else 0.0)
    return np.array(xs).T, np.array(us).T


def trapezoid(t, e):
    total = np.abs(e).sum(axis=0)
    return float(np.sum(np.diff(t) * (total[1:] + total[:-1]) / 2))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["stable", "integrating", "unstable"])
def test_the_table_of_each_notebook_plant_is_reproduced(name):
    plant, controllers = notebook_plants()[name]
    card = linpred.compare(plant, controllers, T=T)
    assert card.names == tuple(controllers) and set(card.sources) == set(COLUMNS)
    t = np.arange(int(T / DT) + 1) * DT
    for label, controller in controllers.items():
        row = card.table[label]
        loop = linpred.lifted_loop(plant, controller)
        radius = np.abs(np.linalg.eigvals(loop.M)).max()
        assert row["spectral radius"] == pytest.approx(radius, rel=1e-9), label
        assert row["decay rate"] == pytest.approx(-math.log(radius) / DT, rel=1e-6, abs=1e-9), label
        x, u = lifted_run(loop, d=np.ones(1))
        y = plant.C @ x
        stable = radius < 1
        assert row["load IAE"] == pytest.approx(trapezoid(t, y) if stable else math.inf, rel=1e-8), label
        assert row["load peak |y|"] == pytest.approx(np.abs(y).max(), rel=1e-8), label
        assert row["load peak |u|"] == pytest.approx(np.abs(u).max(), rel=1e-8), label
        expected = settling_time(t, y) if stable else math.inf
        assert row["load settling time"] == pytest.approx(expected), label
        if controller.linear_form().p_r:
            x, _ = lifted_run(loop, r=np.ones(1))
            expected = trapezoid(t, 1 - plant.C @ x) if stable else math.inf
            assert row["setpoint IAE"] == pytest.approx(expected, rel=1e-8), label
        else:
            assert math.isnan(row["setpoint IAE"]) and card.setpoint_runs[card.names.index(label)] is None
        if not stable:
            assert row["Hinf load->x"] == math.inf and row["noise gain H2 v->u"] == math.inf
            continue
        # H-infinity: a dense grid of the unit circle is a lower bound within a little of the certified value.
        M, E, C = loop.M, loop.E, loop.C[:plant.n]
        grid = max(np.linalg.norm(C @ np.linalg.solve(np.exp(1j * w) * np.eye(loop.order) - M, E), 2)
                   for w in np.linspace(0, np.pi, 3000))
        assert grid <= row["Hinf load->x"] * (1 + 1e-6) and grid >= row["Hinf load->x"] * (1 - 1e-3), label
        # Noise gain: the impulse response of the noise to u, by simulate's measurement noise or by C M^k V.
        steps = 1500
        if controller.linear_form().measures == "output":
            impulse = np.zeros((1, steps + 1))
            impulse[0, 0] = 1.0
            run = linpred.simulate(plant, controller, [0.0], T=steps * DT, measurement_noise=impulse)
            energy = float(np.sum(run.u ** 2))
        else:
            z, energy = loop.V[:, 0].copy(), float(np.sum(loop.form.D_w ** 2))
            for _ in range(steps):
                energy += float(np.sum((loop.C[plant.n:] @ z) ** 2))
                z = M @ z
        assert row["noise gain H2 v->u"] == pytest.approx(math.sqrt(energy), rel=1e-8), label
        # Mismatch margin: stable just inside it on both sides.
        margin = row["mismatch margin"]
        for scale in (1 - 0.98 * margin, 1 + 0.98 * margin):
            shifted = linpred.DelaySystem(plant.A, plant.B, plant.delays * scale, C=plant.C)
            assert linpred.loop_stability(shifted, controller).stable, (label, scale)


def test_where_each_wins_on_the_notebook_plants():
    # What the notebook states, checked: the classic Smith predictor is not asymptotically stable on the
    # integrating and unstable plants, the filtered one is; predictor feedback decays fastest and has the smallest
    # H-infinity norm everywhere but, having no integral action, leaves the largest load IAE of the stable loops.
    cards = {name: linpred.compare(plant, controllers, T=T, margin=False)
             for name, (plant, controllers) in notebook_plants().items()}
    for name, card in cards.items():
        assert card.best("decay rate") == "predictor", name
        assert card.best("load IAE") != "predictor", name
        finite = [row["load IAE"] for row in card.table.values() if math.isfinite(row["load IAE"])]
        assert card.table["predictor"]["load IAE"] == max(finite), name  # no integral action: an offset
        assert card.table["filtered Smith"]["spectral radius"] < 1, name
        assert card.best("Hinf load->x") == "predictor", name
    assert cards["integrating"].table["Smith"]["spectral radius"] == pytest.approx(1.0, abs=1e-9)
    assert cards["unstable"].table["Smith"]["spectral radius"] >= math.exp(DT) * (1 - 1e-12)
    assert cards["stable"].best("setpoint IAE") in ("Smith", "filtered Smith")
    stable = cards["stable"].table
    assert cards["stable"].best("load IAE") == "Smith"
    assert cards["stable"].best("noise gain H2 v->u") == "filtered Smith"
    assert max(stable, key=lambda name: stable[name]["noise gain H2 v->u"]) == "Smith"
    assert cards["stable"].best("decay rate") == "predictor" and min(
        stable, key=lambda name: stable[name]["decay rate"]) == "PI"
    assert cards["integrating"].best("load IAE") == "filtered Smith" == cards["unstable"].best("load IAE")


def test_settling_time_of_an_exponential():
    t = np.arange(0, 10.0001, 0.01)
    # |e^-t| <= 0.02 from t = ln 50 on: the first sample after the last one outside the band.
    assert settling_time(t, np.exp(-t)[None, :] - np.exp(-10.0)) == pytest.approx(
        t[np.flatnonzero(np.exp(-t) - np.exp(-10.0) > 0.02 * (1 - np.exp(-10.0)))[-1] + 1])
    assert 3.90 < settling_time(t, np.exp(-t)[None, :]) < 3.93
    assert settling_time(t, np.full((1, t.size), np.nan)) == math.inf


def test_scorecard_errors_table_export_and_figure(monkeypatch):
    plant, controllers = notebook_plants()["stable"]
    two = {"predictor": controllers["predictor"], "PI": controllers["PI"]}
    with pytest.raises(ValueError, match="needs `T`"):
        linpred.compare(plant, two)
    with pytest.raises(ValueError, match=r"runs each from rest .*\['x0'\]"):
        linpred.compare(plant, two, [1.0], 5.0)
    with pytest.raises(ValueError, match="non-empty dict"):
        linpred.compare(plant, {}, T=5.0)
    with pytest.raises(TypeError, match="must be a linear sampled controller"):
        linpred.compare(plant, {"bad": object()}, T=5.0)
    with pytest.raises(ValueError, match=r"`load` must have shape \(1,\)"):
        linpred.compare(plant, two, T=5.0, load=[1.0, 2.0])
    card = linpred.compare(plant, two, T=5.0, margin=False)
    assert math.isnan(card.table["PI"]["mismatch margin"])
    assert "predictor" in card.summary and "Sources:" in card.summary
    with pytest.raises(ValueError, match="`column` must be one of"):
        card.best("speed")
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match="needs pandas"):
        card.to_pandas()
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    axes = linpred.plot.plot_comparison(card)
    assert axes.shape == (2, 4) and axes[1, 0].get_title() == "spectral radius (exact)"
    assert len(axes[0, 0].get_lines()) == 2 and len(axes[0, 1].get_lines()) == 1  # the predictor reads no reference
    plt.close(axes[0, 0].figure)


def test_to_pandas_has_one_row_per_controller():
    pandas = pytest.importorskip("pandas")
    plant, controllers = notebook_plants()["stable"]
    frame = linpred.compare(plant, {"PI": controllers["PI"]}, T=5.0, margin=False).to_pandas()
    assert isinstance(frame, pandas.DataFrame) and list(frame.index) == ["PI"] and list(frame.columns) == list(COLUMNS)
