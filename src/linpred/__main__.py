"""Command line: ``linpred demo`` (or ``python -m linpred demo``)."""

import argparse
import sys

import numpy as np


def demo(args):
    """A double integrator with two inputs delayed by 0.4 s and 0.9 s: predictor vs uncompensated."""
    import linpred

    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], np.eye(2), [0.4, 0.9])
    K = linpred.place_gain(plant, [-2.5, -3.0])
    x0 = [1.0, 0.0]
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


def main(argv=None):
    """Entry point of the ``linpred`` console script."""
    parser = argparse.ArgumentParser(prog="linpred", description="Predictor feedback for multi-delay systems.")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("demo", help="predictor vs uncompensated loop on a small plant")
    run.add_argument("--T", type=float, default=20.0, help="final time [s] (default 20)")
    run.add_argument("--dt", type=float, default=0.01, help="sample period [s] (default 0.01)")
    run.set_defaults(func=demo)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
