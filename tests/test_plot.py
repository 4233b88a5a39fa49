"""Every plotting function renders to a PNG file and draws the data it is given."""

import inspect
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from scipy.special import lambertw

import linpred
import linpred.nonlinear as nl
from linpred import plot
from linpred.examples import unicycle

PNG = b"\x89PNG\r\n\x1a\n"
LABELS = ["$p$ [m]", "$v$ [m/s]"]


def render(drawn, path):
    """Save the figure of an Axes or Figure as a PNG and check that a real image was written."""
    drawn.figure.savefig(path, dpi=60)
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 2000, f"{path.name}: {len(data)} bytes"


@pytest.fixture(scope="module")
def plant():
    """A double integrator with force and velocity inputs delayed by 0.2 s and 0.5 s, and its placed gain."""
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], np.eye(2), [0.2, 0.5])
    return sys, linpred.place_gain(sys, [-1.0, -2.0])


@pytest.fixture(scope="module")
def comparison(plant):
    sys, K = plant
    slower = sys.with_delays([0.4, 0.9])
    controller = linpred.PredictorFeedback(slower, linpred.place_gain(sys, [-2.5, -3.0]), dt=0.05)
    return linpred.compare(slower, controller, [1.0, 1.0], T=6.0, count=4)


@pytest.fixture(scope="module")
def run(plant):
    sys, K = plant
    return linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.05), [1.0, -0.5], T=6.0, dt=0.05)


def test_subplots_shapes():
    fig, axes = plot.subplots(3)
    assert axes.shape == (3,) and len(fig.axes) == 3
    fig, axes = plot.subplots(2, 3, sharey="row")
    assert axes.shape == (2, 3) and fig.get_size_inches()[0] == pytest.approx(12.6)
    axes[0, 0].set_ylim(-1, 2)
    assert axes[0, 2].get_ylim() == (-1, 2) and axes[1, 0].get_ylim() != (-1, 2)


def test_states_draw_the_selected_states(run, tmp_path):
    ax = plot.plot_states(run, states=[1], labels=LABELS[1:], title="velocity")
    render(ax, tmp_path / "states.png")
    (line,) = ax.get_lines()
    np.testing.assert_array_equal(line.get_xdata(), run.t)
    np.testing.assert_array_equal(line.get_ydata(), run.x[1])
    assert ax.get_xlabel() == "time t [s]" and ax.get_title() == "velocity"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["$v$ [m/s]"]
    with pytest.raises(ValueError, match=r"`labels` must hold one name per plotted signal, 2 in all; found 1"):
        plot.plot_states(run, labels=["x"])
    with pytest.raises(ValueError, match=r"`states` must index the 2 signals of the result \(0 to 1\); found \[2\]"):
        plot.plot_states(run, states=[2])
    with pytest.raises(TypeError, match=r"`result` must be a SimulationResult; found ndarray"):
        plot.plot_states(run.x)


def _stopped(x, status="diverged"):
    """A hand-made run of the scalar plant x' = 10 x, sampled every 0.1 s (a batch when `x` is (B, N + 1))."""
    x = np.asarray(x, dtype=float)
    t = np.arange(x.shape[-1]) * 0.1
    sys = linpred.DelaySystem([[10.0]], [[1.0]], [0.1])
    return linpred.results.SimulationResult(t, x[None], -x[None], [[0.0]], dt=0.1, system=sys,
                                    controller=linpred.NominalFeedback([[0.0]]), status=status,
                                    message="" if status == "success" else "|x| overflowed")


def _legend(ax):
    return [text.get_text() for text in ax.get_legend().get_texts()]


def test_a_run_that_stopped_early_says_so_in_the_legend(tmp_path):
    """The note is a legend entry (never behind the legend); the curve ends are crossed and the time is dotted."""
    stopped = _stopped(np.exp(10 * np.arange(4) * 0.1))
    ax = plot.plot_states(stopped, yscale="symlog", ylim=(-5, 5))
    render(ax, tmp_path / "diverged.png")
    assert _legend(ax) == [stopped.state_labels[0], "diverged after t = 0.3 s"]
    assert ax.get_yscale() == "symlog" and ax.get_ylim() == (-5, 5)
    curve, crosses, dotted = ax.get_lines()
    assert crosses.get_marker() == "x"
    assert (crosses.get_xdata()[0], crosses.get_ydata()[0]) == (stopped.t[-1], stopped.x[0, -1])
    assert list(dotted.get_xdata()) == [stopped.t[-1]] * 2  # axvline: in view when the cross is clipped (here at 5)
    assert not ax.texts  # no free-floating note that the legend could cover
    inputs = plot.plot_inputs(stopped)
    assert _legend(inputs)[-1] == "diverged after t = 0.3 s"
    assert inputs.get_lines()[1].get_ydata()[0] == stopped.u[0, -1]
    assert "diverged after t = 0.3 s" in _legend(stopped.plot()[1])
    finished = plot.plot_states(_stopped([1.0, 2.0, 3.0], status="success"))
    assert len(finished.get_lines()) == 1 and len(_legend(finished)) == 1


def test_a_batch_marks_each_diverged_trace_at_its_last_finite_sample(tmp_path):
    nan = np.nan
    batch = _stopped([[1.0, 2.0, 3.0, 4.0], [1.0, 5.0, nan, nan], [1.0, 6.0, 9.0, nan]])
    assert batch.traces == 3
    ax = plot.plot_states(batch)
    render(ax, tmp_path / "batch_diverged.png")
    *traces, crosses = ax.get_lines()
    assert len(traces) == 3 and len({line.get_color() for line in traces}) == 1
    np.testing.assert_array_equal(crosses.get_xdata(), batch.t[[1, 2]])
    np.testing.assert_array_equal(crosses.get_ydata(), [5.0, 9.0])
    assert _legend(ax)[-1] == "2 of 3 traces diverged (the first after t = 0.1 s)"


def test_inputs_are_held_steps(run, tmp_path):
    ax = plot.plot_inputs(run, labels=["$U_1$ [N]", "$U_2$ [m/s]"])
    render(ax, tmp_path / "inputs.png")
    lines = ax.get_lines()
    assert [line.get_drawstyle() for line in lines] == ["steps-post"] * 2
    for line, u in zip(lines, run.u):
        np.testing.assert_array_equal(line.get_ydata(), u)


def test_input_panels_one_axes_per_channel(run, tmp_path):
    axes = plot.plot_input_panels(run, labels=["$U_1$ [N]", "$U_2$ [m/s]"], title="efforts")
    render(axes[0], tmp_path / "panels.png")
    top, bottom = axes
    assert axes.shape == (2,) and top.figure is bottom.figure and top.figure.axes == list(axes)
    assert [ax.get_ylabel() for ax in axes] == ["$U_1$ [N]", "$U_2$ [m/s]"]
    assert top.get_title() == "efforts" and top.get_xlabel() == "" and bottom.get_xlabel() == "time t [s]"
    np.testing.assert_array_equal(bottom.get_lines()[0].get_ydata(), run.u[1])


@pytest.mark.parametrize("channel, lag", [(0, 4), (1, 10)])
def test_discrete_predictions_lie_on_the_realized_state(run, channel, lag, tmp_path):
    """P_i(t_k), drawn at t_k + D_i, is x(t_k + D_i) at every sample (the discrete predictor is exact)."""
    ax = plot.plot_predictions(run, channel=channel, labels=LABELS)
    render(ax, tmp_path / f"predictions{channel}.png")
    lines = ax.get_lines()
    assert len(lines) == 4
    for j in range(2):
        state, predicted = lines[2 * j], lines[2 * j + 1]
        np.testing.assert_array_equal(state.get_ydata(), run.x[j])
        np.testing.assert_allclose(predicted.get_xdata(), run.t[:-lag] + run.delays[channel], rtol=0, atol=1e-12)
        np.testing.assert_allclose(predicted.get_ydata(), run.x[j, lag:], rtol=0, atol=1e-12)
        assert predicted.get_label() == f"{LABELS[j]} predicted {run.delays[channel]:g} s earlier ($P_{channel + 1}$)"
        assert predicted.get_color() == state.get_color() and predicted.get_marker() == "o"
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend == LABELS + [f"predicted {run.delays[channel]:g} s earlier ($P_{channel + 1}$)"]
    assert f"$D_{channel + 1}$ = {run.delays[channel]:g} s" in ax.get_title()


def test_predictions_with_other_delays_and_bad_arguments(run, plant):
    sys, K = plant
    ax = plot.plot_predictions(run, channel=1, delays=[0.2, 1.0], states=[0])
    np.testing.assert_allclose(ax.get_lines()[1].get_xdata(), run.t[:-20] + 1.0, atol=1e-12)
    nominal = linpred.simulate(sys, linpred.NominalFeedback(K), [1.0, 0.0], T=1.0, dt=0.05)
    with pytest.raises(ValueError, match=r"`result` holds no predictions: .*\(NominalFeedback\)\. Simulate with a "
                                         r"PredictorFeedback"):
        plot.plot_predictions(nominal)
    with pytest.raises(ValueError, match=r"`channel` must index the 2 signals of the result \(0 to 1\); found \[2\]"):
        plot.plot_predictions(run, channel=2)
    with pytest.raises(TypeError, match=r"`channel` must be one channel index, an int from 0 to 1; found \[0, 1\]"):
        plot.plot_predictions(run, channel=[0, 1])
    with pytest.raises(ValueError, match=r"`delays` must hold one delay per input channel, 2 in all"):
        plot.plot_predictions(run, delays=[0.2])


def test_nonlinear_first_prediction_lies_on_the_state(tmp_path):
    case = unicycle()
    run = linpred.simulate(case.plant, nl.PredictorFeedback(case.plant, case.kappas, 0.05), case.x0, T=3.0, dt=0.05)
    ax = plot.plot_predictions(run, channel=0, labels=case.state_labels)
    render(ax, tmp_path / "unicycle_predictions.png")
    for j in range(3):
        np.testing.assert_allclose(ax.get_lines()[2 * j + 1].get_ydata(), run.x[j, 10:], rtol=0, atol=1e-9)


def test_comparison_side_by_side(comparison, tmp_path):
    axes = plot.plot_comparison(comparison, labels=LABELS, input_labels=["$U_1$ [N]", "$U_2$ [m/s]"], ylim=(-5, 5))
    render(axes[0, 0], tmp_path / "comparison.png")
    assert axes.shape == (2, 2) and axes[0, 0].figure.axes == list(axes.ravel())
    (states_p, states_u), (inputs_p, inputs_u) = axes
    for ax, run in ((states_p, comparison.predictor), (states_u, comparison.uncompensated)):
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), run.x[0])
        assert ax.get_ylim() == (-5, 5)
    for ax, run in ((inputs_p, comparison.predictor), (inputs_u, comparison.uncompensated)):
        np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), run.u[1])
    assert f"delay margin {comparison.delay_margin:.3g}" in states_u.get_title()
    assert states_p.get_title().startswith("with predictor") and inputs_u.get_xlabel() == "time t [s]"
    with pytest.raises(TypeError, match=r"`comparison` must be a Comparison; found SimulationResult"):
        plot.plot_comparison(comparison.predictor)


def test_root_markers_are_the_roots(comparison, tmp_path):
    for drawn in (plot.plot_roots(comparison),
                  plot.plot_roots(comparison.roots, comparison.closed_loop_eigenvalues, title="roots")):
        render(drawn, tmp_path / "roots.png")
        crosses, circles = (c.get_offsets() for c in drawn.collections[:2])
        np.testing.assert_allclose(crosses[:, 0] + 1j * crosses[:, 1], comparison.roots.roots, rtol=0, atol=1e-12)
        np.testing.assert_allclose(circles[:, 0] + 1j * circles[:, 1], comparison.closed_loop_eigenvalues, atol=1e-12)
        axis = [line for line in drawn.get_lines() if line.get_label() == "imaginary axis"]
        assert len(axis) == 1 and np.all(np.asarray(axis[0].get_xdata()) == 0)
        assert (drawn.get_xlabel(), drawn.get_ylabel()) == ("Re s [1/s]", "Im s [rad/s]")
        assert drawn.get_xlim()[0] < comparison.roots.roots.real.min() and drawn.get_xlim()[1] > 0
    with pytest.raises(ValueError, match=r"`eigenvalues` must be None when `roots` is a Comparison"):
        plot.plot_roots(comparison, [-1.0])
    with pytest.raises(TypeError, match=r"`roots` must be a CharacteristicRoots or Comparison; found ndarray"):
        plot.plot_roots(comparison.roots.roots)
    with pytest.raises(TypeError, match=r"`eigenvalues` must be numbers, e.g. np.linalg.eigvals\(A \+ B @ K\); "
                                        r"found str"):
        plot.plot_roots(comparison.roots, "eig")


def test_decay_bounds_are_the_reported_constants(plant, tmp_path):
    sys, K = plant
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.01, method="continuous"), [1.0, 0.0], 8.0, 0.01)
    report = linpred.verify_decay(run, norm="quadratic")
    certificate = linpred.decay_certificate(sys, K)
    ax = plot.plot_decay(report, certificate)
    render(ax, tmp_path / "decay.png")
    gamma, measured, certified = ax.get_lines()
    np.testing.assert_array_equal(gamma.get_ydata(), report.gamma)
    np.testing.assert_allclose(measured.get_ydata(), report.mu * report.gamma[0] * np.exp(-report.rate * run.t),
                               rtol=1e-12)
    np.testing.assert_allclose(certified.get_ydata(), certificate.mu * report.gamma[0] * np.exp(-certificate.rate
                                                                                               * run.t), rtol=1e-12)
    assert np.all(gamma.get_ydata() <= certified.get_ydata())  # the certificate holds on this run
    assert ax.get_yscale() == "log" and ax.get_xlabel() == "time t [s]" and r"\Gamma_2" in ax.get_ylabel()

    paper = linpred.verify_decay(run)
    ax = plot.plot_decay(paper)
    render(ax, tmp_path / "decay_paper.png")
    assert len(ax.get_lines()) == 2 and r"|X(t)| +" in ax.get_title()
    with pytest.raises(ValueError, match=r"`certificate` bounds the quadratic norm .* but `report` measured "
                                         r"norm='paper' .*verify_decay\(run, norm='quadratic'\)"):
        plot.plot_decay(paper, certificate)
    with pytest.raises(TypeError, match=r"`certificate` must be a DecayCertificate; found float"):
        plot.plot_decay(report, 1.0)


def test_margin_sweep_draws_the_abscissa_and_the_margin(tmp_path):
    """x' = -k x(t - c): margin pi / (2 k); the rightmost root W_0(-k c) / c; two gains share the reference lines."""
    sys = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    scales = np.linspace(0.05, 2.0, 9)
    closed_form = {k: (lambertw(-k * scales, 0) / scales).real for k in (1.0, 2.0)}
    ax = plot.plot_margin_sweep(scales, closed_form[1.0], margin=linpred.delay_margin(sys, [[-1.0]]), label="k = 1")
    plot.plot_margin_sweep(scales, closed_form[2.0], ax, margin=np.pi / 4, label="k = 2")
    render(ax, tmp_path / "sweep.png")
    lines = {line.get_label(): line for line in ax.get_lines()}
    curve = lines["k = 1, delay margin c = 1.57"]
    np.testing.assert_array_equal(curve.get_xdata(), scales)
    np.testing.assert_array_equal(curve.get_ydata(), closed_form[1.0])
    assert "k = 2, delay margin c = 0.785" in lines
    margins = [line for line in ax.get_lines() if line.get_gid() == "linpred-margin"]
    np.testing.assert_allclose([line.get_xdata()[0] for line in margins], [np.pi / 2, np.pi / 4], rtol=1e-12)
    assert margins[0].get_color() == curve.get_color()
    assert sum(line.get_gid() == "linpred-reference" for line in ax.get_lines()) == 2
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend == ["k = 1, delay margin c = 1.57", "stability boundary", "nominal delays (c = 1)",
                      "k = 2, delay margin c = 0.785"]
    assert ax.get_xlabel().endswith("[-]") and ax.get_ylabel() == "spectral abscissa [1/s]"


def test_margin_sweep_only_draws_and_checks_its_data():
    sys = linpred.DelaySystem([[-2.0]], [[1.0]], [1.0])
    with pytest.raises(ValueError, match=r"`scales` must be >= 0"):
        plot.plot_margin_sweep([-1.0, 0.0], [-1.0, -1.0])
    with pytest.raises(ValueError, match=r"`abscissae` must have shape \(2,\); found \(3,\)"):
        plot.plot_margin_sweep([0.0, 1.0], [-1.0, -1.0, -1.0])
    with pytest.raises(TypeError, match=r"`margin` must be a DelayMargin or int or float; found str"):
        plot.plot_margin_sweep([0.0, 1.0], [-1.0, -1.0], margin="1.5")
    margin = linpred.delay_margin(sys, [[-1.0]])
    ax = plot.plot_margin_sweep([0.0, 2.0], [-3.0, -1.5], margin=margin)
    assert not any(line.get_gid() == "linpred-margin" for line in ax.get_lines())
    assert ax.get_lines()[0].get_label() == "spectral abscissa, delay margin c = inf"


@pytest.mark.parametrize("name", plot.__all__)
def test_plot_functions_are_documented_and_take_an_axes(name):
    function = getattr(plot, name)
    doc = inspect.getdoc(function)
    for section in ("Parameters\n----------", "Returns\n-------", "Examples\n--------"):
        assert section in doc, f"{name} lacks {section.splitlines()[0]}"
    parameters = inspect.signature(function).parameters
    assert not [p for p in parameters if p not in doc], name
    draws_many = name in ("subplots", "plot_comparison", "plot_input_panels")
    assert ("ax" in parameters) != draws_many, name


@pytest.mark.slow
def test_plots_are_headless_and_import_matplotlib_lazily(tmp_path):
    """A fresh interpreter without DISPLAY (nor MPLBACKEND) draws and saves: pyplot falls back to Agg."""
    code = """
import sys
import numpy as np
import linpred
assert "matplotlib" not in sys.modules, "import linpred must not import matplotlib"
from linpred import plot
assert "matplotlib" not in sys.modules, "import linpred.plot must not import matplotlib"
sys_ = linpred.DelaySystem([[0.0]], [[1.0]], [0.5])
both = linpred.compare(sys_, linpred.PredictorFeedback(sys_, [[-1.0]], dt=0.1), [1.0], T=2.0, count=2)
plot.plot_comparison(both)[0, 0].figure.savefig(sys.argv[1])
plot.plot_roots(both).figure.savefig(sys.argv[1])
both.predictor.plot()[0].figure.savefig(sys.argv[1])
import matplotlib.pyplot as plt
assert len(plt.get_fignums()) == 3, plt.get_fignums()
"""
    env = {key: value for key, value in os.environ.items() if key not in ("DISPLAY", "MPLBACKEND")}
    env["PYTHONPATH"] = str(pathlib.Path(linpred.__file__).parents[1])
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "fig.png")], env=env, capture_output=True,
                          text=True, timeout=600)  # a hang guard, far above the seconds it takes
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "fig.png").read_bytes()[:8] == PNG


def _every_plot(run, comparison):
    """One call of every plot function (and of SimulationResult.plot) that makes its own figure: name -> drawn."""
    sys, K = linpred.DelaySystem([[1.0]], [[1.0]], [0.3]), [[-2.0]]
    ctrl = linpred.PredictorFeedback(sys, K, 0.05)
    margin = linpred.mismatch_margin(sys, ctrl, limit=0.5)
    report = linpred.verify_decay(linpred.simulate(sys, ctrl, [1.0], 2.0))
    return {
        "plot_states": lambda: plot.plot_states(run), "plot_inputs": lambda: plot.plot_inputs(run),
        "plot_input_panels": lambda: plot.plot_input_panels(run),
        "plot_predictions": lambda: plot.plot_predictions(run),
        "plot_comparison": lambda: plot.plot_comparison(comparison), "plot_roots": lambda: plot.plot_roots(comparison),
        "plot_decay": lambda: plot.plot_decay(report),
        "plot_margin_sweep": lambda: plot.plot_margin_sweep([0.0, 1.0], [-1.0, -0.5]),
        "plot_stability_map": lambda: plot.plot_stability_map(
            linpred.stability_map(sys, ctrl, ("delay", [0.0, 0.1]), ("A", [0.0]))),
        "plot_mismatch_margin": lambda: plot.plot_mismatch_margin(margin),
        "plot_controller_poles": lambda: plot.plot_controller_poles(ctrl),
        "plot_tradeoff": lambda: plot.plot_tradeoff(
            linpred.robust_tradeoff(linpred.DelaySystem([[0.0]], [[1.0]], [0.1]), 0.1, [0.5])),
        "subplots": lambda: plot.subplots(2)[1], "SimulationResult.plot": run.plot,
    }


def test_every_plot_makes_one_pyplot_figure_or_draws_on_the_axes_given(run, comparison):
    import matplotlib.pyplot as plt

    calls = _every_plot(run, comparison)
    assert set(calls) == set(plot.__all__) | {"SimulationResult.plot"}
    for name, call in calls.items():
        plt.close("all")
        drawn = call()
        first = np.ravel(drawn)[0]
        assert plt.get_fignums() == [first.figure.number], name  # registered with pyplot: shown inline, plt.show()
        assert all(ax.figure is first.figure for ax in np.ravel(drawn)), name
    plt.close("all")
    fig, (left, right) = plt.subplots(1, 2)
    assert plot.plot_states(run, left) is left and plot.plot_inputs(run, ax=right) is right
    assert list(run.plot([left, right])) == [left, right]
    assert plt.get_fignums() == [fig.number]  # nothing new when the axes are given


def test_a_notebook_cell_ending_with_a_plot_shows_it_once(tmp_path, monkeypatch):
    """In Jupyter (inline backend), the cell's value and pyplot's own display must not both show the figure."""
    import nbformat
    from nbclient import NotebookClient

    setup = ("%matplotlib inline\nimport linpred, numpy as np\nfrom linpred import plot\n"
             "sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])\n"
             "run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-2.0]], 0.1), [1.0], T=2.0)")
    cells = [setup, "plot.plot_states(run)", "run.plot()", "plot.plot_input_panels(run)"]
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source) for source in cells])
    monkeypatch.setenv("PYTHONPATH", str(pathlib.Path(linpred.__file__).parents[1]))  # the kernel's linpred
    NotebookClient(notebook, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    images = [sum("image/png" in output.get("data", {}) for output in cell.outputs) for cell in notebook.cells]
    assert images == [0, 1, 1, 1]


def test_simulation_result_plot_draws_states_and_inputs_of_runs_and_batches(run, plant, tmp_path):
    states, inputs = drawn = run.plot(title="one run")
    render(states, tmp_path / "run.png")
    assert drawn.shape == (2,) and states.figure is inputs.figure and states.get_title() == "one run"
    for line, x in zip(states.get_lines(), run.x):
        np.testing.assert_array_equal(line.get_xdata(), run.t)
        np.testing.assert_array_equal(line.get_ydata(), x)
    for line, u in zip(inputs.get_lines(), run.u):
        assert line.get_drawstyle() == "steps-post"
        np.testing.assert_array_equal(line.get_ydata(), u)
    assert states.get_xlabel() == "" and inputs.get_xlabel() == "time t [s]"
    assert _legend(states) == list(run.state_labels) and _legend(inputs) == list(run.input_labels)
    sys, K = plant
    batch = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.05), [[1.0, 0.5, -1.0], [0.0, 0.0, 0.0]], 1.0,
                             label="three traces")
    states, inputs = batch.plot()
    assert len(states.get_lines()) == 2 * 3 and len(inputs.get_lines()) == 2 * 3
    assert states.get_title() == "three traces" and batch.plot(title="")[0].get_title() == ""
    np.testing.assert_array_equal(np.array([line.get_ydata() for line in inputs.get_lines()[3:]]), batch.u[1])


@pytest.mark.parametrize("axes, match", [
    ("ab", r"`axes` must be two matplotlib Axes \(states, inputs\); found 2 objects of type \['str'\]"),
    ([None], r"`axes` must be two matplotlib Axes \(states, inputs\); found 1 objects"),
])
def test_simulation_result_plot_refuses_other_axes(run, axes, match):
    with pytest.raises(ValueError, match=match + r".*Leave it None for a new figure"):
        run.plot(list(axes) if isinstance(axes, str) else axes)


def test_decay_shows_the_run_the_exact_worst_case_and_the_certificate(plant, tmp_path):
    """One run lies under the exact worst case for its Gamma_2(0), which lies under the certified bound."""
    sys, K = plant
    ctrl = linpred.PredictorFeedback(sys, K, 0.02, method="continuous")
    run = linpred.simulate(sys, ctrl, [1.0, 0.0], 6.0, 0.02)
    report = linpred.verify_decay(run, norm="quadratic")
    worst = linpred.worst_case_decay(sys, ctrl, 6.0)
    certificate = linpred.decay_certificate(sys, K)
    ax = plot.plot_decay(report, certificate, worst=worst)
    render(ax, tmp_path / "decay_all.png")
    gamma, measured, exact, certified = ax.get_lines()
    np.testing.assert_array_equal(exact.get_xdata(), worst.t)
    np.testing.assert_allclose(exact.get_ydata(), worst.ratio * report.gamma[0], rtol=1e-14)
    assert exact.get_label().startswith("exact worst case")
    assert np.all(gamma.get_ydata() <= exact.get_ydata() * (1 + 1e-9))  # no run beats the supremum
    assert np.any(gamma.get_ydata()[1:] < 0.9 * exact.get_ydata()[1:])  # and this run is not the worst one
    assert np.all(exact.get_ydata() <= certified.get_ydata())  # the proof bounds the truth
    assert len(plot.plot_decay(report, worst=worst).get_lines()) == 3

    with pytest.raises(ValueError, match=r"`worst` is the worst case of the quadratic norm .* but `report` measured "
                                         r"norm='paper'"):
        plot.plot_decay(linpred.verify_decay(run), worst=worst)
    coarse = linpred.worst_case_decay(sys, linpred.PredictorFeedback(sys, K, 0.05, method="continuous"), 1.0)
    with pytest.raises(ValueError, match=r"`worst` samples the loop every 0.05 s but the run every 0.02 s"):
        plot.plot_decay(report, worst=coarse)
    with pytest.raises(TypeError, match=r"`worst` must be a WorstCaseDecay; found DecayCertificate"):
        plot.plot_decay(report, worst=certificate)


@pytest.fixture(scope="module")
def decoupled():
    """Two unstable scalar channels, fast gains: each channel's delay error has its own margin (about +-35 %)."""
    sys = linpred.DelaySystem(np.diag([1.0, 0.5]), np.eye(2), [0.4, 0.6])
    K = np.diag([-5.0, -4.0])
    margins = [linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, 0.05), channel=i) for i in range(2)]
    return sys, K, margins


@pytest.mark.slow
def test_stability_map_draws_the_radius_the_nominal_point_and_the_edges(decoupled, tmp_path):
    sys, K, margins = decoupled
    errors = 0.15 * np.arange(-6, 7)  # holds 0.0 exactly
    grid = linpred.stability_map(sys, linpred.PredictorFeedback(sys, K, 0.05), ("delay[0]", errors),
                                 ("delay[1]", errors[:-2]))
    ax = plot.plot_stability_map(grid, margin=margins)
    render(ax, tmp_path / "map.png")
    mesh = ax.collections[0]
    np.testing.assert_array_equal(np.ravel(mesh.get_array()), grid.radius.ravel())  # flat before matplotlib 3.8
    centers = mesh.get_coordinates().mean(axis=(0, 1))  # shading="nearest" centres the cells on the grid
    assert np.isclose(centers[0], errors.mean()) and np.isclose(centers[1], errors[:-2].mean())
    assert mesh.norm(1.0) == pytest.approx(0.5)  # white at rho = 1, blue below, red above
    (star,) = [line for line in ax.get_lines() if line.get_label() == "nominal model (no error)"]
    assert (star.get_xdata()[0], star.get_ydata()[0]) == (0.0, 0.0)
    edges = [line for line in ax.get_lines() if line.get_gid() == "linpred-margin"]
    vertical = [line.get_xdata()[0] for line in edges if line.get_xdata()[0] == line.get_xdata()[1]]
    horizontal = [line.get_ydata()[0] for line in edges if line.get_ydata()[0] == line.get_ydata()[1]]
    assert vertical == [margins[0].lower, margins[0].upper] and horizontal == [margins[1].lower, margins[1].upper]
    # The channels are decoupled: a cell is stable iff both channels are, each inside its margin is, and the
    # grid points just past each edge are not (further out the loop may recover: the margin is the first edge).
    row, column = grid.stable[errors[:-2] == 0.0][0], grid.stable[:, errors == 0.0][:, 0]
    np.testing.assert_array_equal(grid.stable, np.outer(column, row))
    for stable, values, margin in ((row, errors, margins[0]), (column, errors[:-2], margins[1])):
        inside = (margin.lower < values) & (values < margin.upper)
        assert np.all(stable[inside]) and not stable[np.argmax(inside) - 1] and not stable[inside.size
                                                                                        - np.argmax(inside[::-1])]
    assert "$D_1$" in ax.get_xlabel() and "$D_2$" in ax.get_ylabel() and len(ax.figure.axes) == 2  # + colorbar

    common = linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, 0.05))
    with pytest.raises(ValueError, match=r"`margin` concerns the error of 'delay' but the map's axes are 'delay\[0\]' "
                                         r"and 'delay\[1\]'"):
        plot.plot_stability_map(grid, margin=common)
    with pytest.raises(ValueError, match=r"`margin` was computed at dt=0.1 but the map at dt=0.05"):
        plot.plot_stability_map(grid, margin=linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, 0.1),
                                                                     channel=0))
    with pytest.raises(TypeError, match=r"`margin` must be a MismatchMargin; found float"):
        plot.plot_stability_map(grid, margin=[margins[0], 0.3])
    with pytest.raises(TypeError, match=r"`map_result` must be a StabilityMap; found ndarray"):
        plot.plot_stability_map(grid.radius)
    one_row = linpred.stability_map(sys, linpred.PredictorFeedback(sys, K, 0.05), ("delay", errors), ("A", [0.0]))
    ax = plot.plot_stability_map(one_row, margin=common, colorbar=False)
    np.testing.assert_array_equal(np.ravel(ax.collections[0].get_array()), one_row.radius.ravel())
    assert len(ax.figure.axes) == 1


def test_stability_map_of_a_delay_schedule_labels_every_axis_it_takes(tmp_path):
    """Each axis stability_map accepts for a scheduled plant gets its label (the amplitude axes were missed)."""
    delay = linpred.PeriodicDelay(lambda t: 0.3 + 0.05 * np.sin(2 * np.pi * t), 0.5)
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [delay])
    ctrl = linpred.PredictorFeedback(plant.with_delays([0.3]), [[-2.0]], dt=0.1)
    labels = {}
    for parameter in ("amplitude", "amplitude[0]", "delay", "delay[0]", "A"):
        grid = linpred.stability_map(plant, ctrl, (parameter, [-0.5, 0.0]), ("A", [0.0, 0.1]))
        ax = plot.plot_stability_map(grid, colorbar=False)
        render(ax, tmp_path / "map.png")
        np.testing.assert_array_equal(np.ravel(ax.collections[0].get_array()), grid.radius.ravel())
        labels[parameter] = ax.get_xlabel()
    assert "variation" in labels["amplitude"] and "channel 0" in labels["amplitude[0]"]
    assert r"\bar D_i" in labels["delay"] and len(set(labels.values())) == 5


def test_mismatch_margin_draws_the_interval_the_edges_and_the_curve(decoupled, tmp_path):
    sys, K, margins = decoupled
    margin = margins[0]
    ctrl = linpred.PredictorFeedback(sys, K, 0.05)
    errors = np.linspace(-0.6, 0.6, 9)
    rho = [linpred.loop_stability(sys.with_delays(sys.delays * [1 + e, 1.0]), ctrl) for e in errors]
    ax = plot.plot_mismatch_margin(margin, errors, rho, label="channel 0")
    render(ax, tmp_path / "margin.png")
    curve = ax.get_lines()[0]
    np.testing.assert_array_equal(curve.get_xdata(), errors)
    np.testing.assert_array_equal(curve.get_ydata(), [r.spectral_radius for r in rho])
    edges = [line.get_xdata()[0] for line in ax.get_lines() if line.get_gid() == "linpred-margin"]
    assert edges == [margin.lower, margin.upper]
    (span,) = [patch for patch in ax.patches if patch.get_gid() == "linpred-stable-interval"]
    # axvspan draws a Rectangle (matplotlib >= 3.9) or a Polygon: its corners in data coordinates either way
    corners = span.get_patch_transform().transform(span.get_path().vertices)[:, 0]
    assert corners.min() == margin.lower and corners.max() == pytest.approx(margin.upper, abs=1e-15)
    # The curve crosses rho = 1 between the grid points that bracket each edge.
    radius = np.array(curve.get_ydata())
    assert np.all((radius < 1) == ((margin.lower < errors) & (errors < margin.upper)))
    assert "channel 0" in ax.get_xlabel() and ax.get_ylabel().startswith("spectral radius")

    alone = plot.plot_mismatch_margin(linpred.mismatch_margin(sys, linpred.PredictorFeedback(sys, K, 0.05), channel=0,
                                                              limit=0.2))
    assert [line.get_xdata()[0] for line in alone.get_lines() if line.get_gid() == "linpred-margin"] == [margin.lower]
    with pytest.raises(ValueError, match=r"`errors` and `radius` go together"):
        plot.plot_mismatch_margin(margin, errors)
    with pytest.raises(ValueError, match=r"`radius` must have shape \(9,\); found \(2,\)"):
        plot.plot_mismatch_margin(margin, errors, [0.9, 1.1])
    with pytest.raises(TypeError, match=r"`radius` must hold numbers or results that convert with float\(\)"):
        plot.plot_mismatch_margin(margin, errors, ["a"] * 9)
    with pytest.raises(TypeError, match=r"`margin` must be a MismatchMargin; found float"):
        plot.plot_mismatch_margin(0.3)


def test_controller_poles_are_the_eigenvalues_of_the_realization(tmp_path):
    """The pitfalls' scalar example (docs/theory.md; a = b = D = 1, K = -2): internal poles just outside the circle."""
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], 0.05)
    inner = ctrl.to_statespace()
    poles = np.linalg.eigvals(inner.A)
    for drawn in (plot.plot_controller_poles(inner), plot.plot_controller_poles(ctrl)):
        render(drawn, tmp_path / "poles.png")
        crosses = drawn.collections[0].get_offsets()
        np.testing.assert_allclose(np.sort_complex(crosses[:, 0] + 1j * crosses[:, 1]), np.sort_complex(poles),
                                   rtol=0, atol=1e-14)
        outside = int(np.sum(np.abs(poles) > 1))
        assert outside >= 2  # the pair near exp((0.0751 +- 4.927i) dt)
        assert drawn.collections[0].get_label() == f"{poles.size} controller poles, {outside} outside the unit circle"
        circle = [line for line in drawn.get_lines() if line.get_label() == "unit circle"][0]
        np.testing.assert_allclose(np.hypot(circle.get_xdata(), circle.get_ydata()), 1.0, rtol=1e-14)
        assert "dt = 0.05 s" in drawn.get_title()
    static = linpred.exact.controller_statespace(linpred.NominalFeedback([[-2.0]], dt=0.05))  # no history, no poles
    assert plot.plot_controller_poles(static).collections[0].get_offsets().shape[0] == 0
    import control
    with pytest.raises(ValueError, match=r"`realization` must be discrete-time \(a sampled controller\); found dt=0"):
        plot.plot_controller_poles(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(TypeError, match=r"`realization` must be a StateSpace; found str\. Pass a PredictorFeedback or "
                                        r"its to_statespace\(\); a NominalFeedback has no internal dynamics"):
        plot.plot_controller_poles("ctrl")


def test_states_and_inputs_default_to_the_signal_names_and_draw_every_trace(tmp_path):
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.2], states=["p", "v"], inputs=["F"])
    ctrl = linpred.PredictorFeedback(sys, [[-1.0, -1.5]], 0.05)
    run = linpred.simulate(sys, ctrl, [1.0, 0.0], 2.0)
    ax = plot.plot_states(run)
    assert [line.get_label() for line in ax.get_lines()] == ["p", "v"]
    assert plot.plot_inputs(run).get_legend().get_texts()[0].get_text() == "F"
    batch = linpred.simulate(sys, ctrl, [[1.0, 0.5, -1.0], [0.0, 0.0, 0.0]], 2.0)
    ax = plot.plot_states(batch, states=[0])
    render(ax, tmp_path / "batch.png")
    lines = ax.get_lines()
    assert len(lines) == 3 and len({line.get_color() for line in lines}) == 1
    np.testing.assert_array_equal(np.array([line.get_ydata() for line in lines]), batch.x[0])
    assert [text.get_text() for text in ax.get_legend().get_texts()] == ["p"]


def test_plot_predictions_of_a_batch_says_which_trace():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    runs = linpred.simulate(sys, ctrl, [[1.0, 2.0, -1.0]], 1.0)
    with pytest.raises(ValueError, match=r"batch of 3 traces.*result.trace\(b\)"):
        linpred.plot.plot_predictions(runs)
