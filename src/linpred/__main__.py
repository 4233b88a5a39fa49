"""Command line: ``linpred demo`` and ``linpred unicycle`` (or ``python -m linpred ...``)."""

import argparse
import math
import pathlib
import sys
import time

import numpy as np


def demo(args):
    """A double integrator with two inputs delayed by 0.4 s and 0.9 s: predictor vs uncompensated."""
    import linpred

    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], np.eye(2), [0.4, 0.9])
    K = linpred.place_gain(plant, [-2.5, -3.0])
    x0 = [1.0, 1.0]  # excites the mode that the uncompensated loop leaves unstable
    runs = {
        "predictor": linpred.simulate(plant, linpred.PredictorFeedback(plant, K, args.dt), x0, args.T, args.dt),
        "uncompensated": linpred.simulate(plant, linpred.NominalFeedback(K), x0, args.T, args.dt),
    }
    print(f"double integrator, delays {plant.delays.tolist()} s, eig(A + B K) = {np.linalg.eigvals(plant.A + plant.B @ K).real.tolist()}")
    times = [t for t in (0.0, 2.0, 5.0, 10.0, args.T) if t <= args.T]
    print(f"{'t [s]':>7}  " + "  ".join(f"{name + ' |x|':>18}" for name in runs))
    for t in times:
        k = int(round(t / args.dt))
        print(f"{t:7.1f}  " + "  ".join(f"{np.linalg.norm(run.x[:, k]):18.3e}" for run in runs.values()))
    return 0


def unicycle(args):
    """The paper's unicycle: predictor feedback vs the uncompensated laws, three figures and a table."""
    from linpred import nonlinear as nl
    from linpred import plot
    from linpred.examples import unicycle as example

    case = example()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    predictor = nl.simulate(case.plant, nl.PredictorFeedback(case.plant, case.kappas, args.dt), case.x0, args.T, args.dt)
    nominal = nl.simulate(case.plant, nl.NominalFeedback(case.kappas), case.x0, args.T, args.dt)
    elapsed = time.perf_counter() - start
    D1, D2 = case.delays
    print(f"unicycle, D1 = {D1:g} s (turning rate), D2 = {D2:g} s (speed), X(0) = {case.x0.tolist()}, "
          f"dt = {args.dt:g} s; both loops simulated in {elapsed:.2f} s")
    print(f"{'t [s]':>7}  {'predictor |X|':>14}  {'uncompensated |X|':>18}")
    for t in sorted({0.0, D2, 2.0, 5.0, 10.0, 15.0, 20.0, 40.0, args.T}):
        if t > args.T:
            continue
        k = int(round(t / args.dt))
        row = [f"{math.hypot(*run.x[:, k]):.3e}" if k < run.t.size else run.status for run in (predictor, nominal)]
        print(f"{t:7.2f}  {row[0]:>14}  {row[1]:>18}")
    for run, name in ((predictor, "predictor"), (nominal, "uncompensated")):
        if not run.success:
            print(f"{name}: {run.message}")

    figures = {
        "unicycle_states_predictor.png": plot.plot_states(
            predictor, labels=case.state_labels,
            title=f"Unicycle under predictor feedback (D1 = {D1:g} s, D2 = {D2:g} s)").figure,
        "unicycle_states_uncompensated.png": plot.plot_states(
            nominal, labels=case.state_labels, ylim=(-4, 4),
            title="Unicycle under the uncompensated laws (clipped at |X_i| = 4)").figure,
    }
    figures["unicycle_inputs_predictor.png"] = plot.plot_input_panels(
        predictor, labels=case.input_labels, title="Control efforts of the predictor feedback")
    for name, fig in figures.items():
        fig.savefig(out / name, dpi=120)
        print(f"wrote {out / name}")
    return 0


def main(argv=None):
    """Entry point of the ``linpred`` console script (and of ``python -m linpred``).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments without the program name; default
        ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status, 0 on success.

    Examples
    --------
    >>> from linpred.__main__ import main
    >>> main(["demo", "--T", "2"])  # doctest: +ELLIPSIS
    double integrator, delays [0.4, 0.9] s, ...
    0
    """
    parser = argparse.ArgumentParser(prog="linpred", description="Predictor feedback for multi-delay systems.")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("demo", help="predictor vs uncompensated loop on a small plant")
    run.add_argument("--T", type=float, default=20.0, help="final time [s] (default 20)")
    run.add_argument("--dt", type=float, default=0.01, help="sample period [s] (default 0.01)")
    run.set_defaults(func=demo)
    run = commands.add_parser("unicycle", help="reproduce the paper's unicycle figures (predictor vs uncompensated)")
    run.add_argument("--out", default=".", help="directory for the PNG files (default: current directory)")
    run.add_argument("--T", type=float, default=20.0, help="final time [s] (default 20)")
    run.add_argument("--dt", type=float, default=0.01, help="sample period [s] (default 0.01)")
    run.set_defaults(func=unicycle)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
