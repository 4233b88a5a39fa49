"""Command line: ``linpred demo``, ``unicycle``, ``export`` and ``--version`` (or ``python -m linpred ...``).

Each subcommand is one function ``name(args)`` and one parser block in
:func:`main`. Arguments are checked before any work: a bad one prints the
usage of the subcommand that was called and one line
``linpred: error: ...``, and the exit status is 2. Warnings of the runs are
told in one line each, without a source line.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import pathlib
import sys
import time
import warnings
from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from ._version import __version__

if TYPE_CHECKING:  # imported by the subcommands when they run, not with the command line
    from .loop.result import SimulationResult

#: Most samples a command line run (or a delay) may span (about a minute of the nonlinear simulator).
MAX_SAMPLES = 10**7
#: Most multiply-adds a command line run may take (about two minutes at 1e9 per second): each sample of a
#: predictor reads every held input of the longest delay, ``m (n + m L)`` of them, ``L = max(D) / dt``.
MAX_WORK = 1e11
#: Most memory a command line run may take (its predictor's kernels, ``m (n + 1)`` rows of ``n + m L``).
MAX_BYTES = 2e9
#: Relative gap between a run and the run with twice the RK4 substeps beyond which the run is not resolved
#: (the tolerance of simulate's IntegrationAccuracyWarning).
RESOLVED = 1e-6


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are the usage of the (sub)command called and ``linpred: error: ...``."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(2, f"linpred: error: {message}\n")


@contextlib.contextmanager
def _told(name: str) -> Iterator[None]:
    """Run a block, then tell each warning it raised in one line ``name: message`` (no source line)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for warning in caught:
        print(f"{name}: {warning.category.__name__}: {warning.message}", file=sys.stderr)


def _duration(seconds: float) -> str:
    """A duration in the unit that reads best: ``40 s``, ``12 min``, ``3 h``, ``4 days``."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.2g} {unit}"
    return f"{seconds:.2g} s"


def _check_samples(args: argparse.Namespace, delay: float, n: int, m: int) -> None:
    """`--T` and `--dt` within :data:`MAX_SAMPLES` samples, for the run and for the longest `delay`, and the run's
    estimated work and memory within :data:`MAX_WORK` and :data:`MAX_BYTES` (`n` states, `m` inputs)."""
    if args.T < args.dt:
        args.parser.error(f"--T {args.T:g} is shorter than --dt {args.dt:g}: the run would hold the initial sample "
                          "only; give a --T of at least one --dt")
    if args.T / args.dt > MAX_SAMPLES:
        args.parser.error(f"--T {args.T:g} / --dt {args.dt:g} asks for {args.T / args.dt:.3g} samples; at most "
                          f"{MAX_SAMPLES:.0e}: raise --dt or lower --T")
    if delay / args.dt > MAX_SAMPLES:
        args.parser.error(f"--dt {args.dt:g} makes the {delay:g} s delay span {delay / args.dt:.3g} samples; at "
                          f"most {MAX_SAMPLES:.0e}: raise --dt")
    samples, lags = args.T / args.dt, delay / args.dt
    width = n + m * lags  # the kernel's columns: the state and the held inputs
    work, memory = samples * m * width, 8.0 * 4 * m * (n + 1) * width  # the kernels and their construction
    if work > MAX_WORK or memory > MAX_BYTES:
        args.parser.error(f"--T {args.T:g} with --dt {args.dt:g} is {samples:.3g} samples of a predictor that reads "
                          f"{lags:.3g} held inputs per channel at each: about {work:.2g} multiply-adds ("
                          f"{_duration(work / 1e9)} at 1e9 per second) and {memory / 1e9:.2g} GB of memory, beyond "
                          f"the {MAX_WORK:.0e} multiply-adds (about two minutes) and {MAX_BYTES / 1e9:g} GB a command "
                          "line run takes: raise --dt or lower --T")


def table_samples(times: Iterable[float], T: float, dt: float) -> list[int]:
    """Sample indices nearest to `times` that the run over ``[0, T]`` reaches, without repeats.

    A time between samples (``--T 0.035`` with ``--dt 0.01``) is shown at the
    last sample at or before it, so the table never reads past the run.
    """
    last = int(math.floor(T / dt * (1 + 1e-12)))
    return sorted({min(int(round(t / dt)), last) for t in times if t <= T})


def demo(args: argparse.Namespace) -> int:
    """A double integrator with two inputs delayed by 0.4 s and 0.9 s: predictor vs uncompensated."""
    import linpred

    plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], np.eye(2), [0.4, 0.9])
    _check_samples(args, plant.delays.max(), plant.n, plant.m)
    K = linpred.place_gain(plant, [-2.5, -3.0])
    try:
        predictor = linpred.PredictorFeedback(plant, K, args.dt, method=args.method)
    except ValueError:  # --dt and --method are checked above but for this one: whole samples per delay
        args.parser.error(f"argument --dt: {args.dt:g} s does not divide the delays 0.4 s and 0.9 s, which "
                          "--method discrete (the exact sampled predictor) needs; give a --dt that divides both "
                          "(0.1, 0.05, 0.01, ...) or --method continuous")
    x0 = [1.0, 1.0]  # excites the mode that the uncompensated loop leaves unstable
    runs = {}
    for name, law in (("predictor", predictor), ("uncompensated", linpred.NominalFeedback(K))):
        with _told(name):
            runs[name] = linpred.simulate(plant, law, x0, args.T, args.dt, on_divergence="ignore")
    print(f"double integrator, delays {plant.delays.tolist()} s, eig(A + B K) = "
          f"{np.linalg.eigvals(plant.A + plant.B @ K).real.tolist()}, {args.method} predictor, dt = {args.dt:g} s")
    print(f"{'t [s]':>7}  " + "  ".join(f"{name + ' |x|':>18}" for name in runs))
    for k in table_samples((0.0, 2.0, 5.0, 10.0, args.T), args.T, args.dt):
        row = [f"{np.linalg.norm(run.x[:, k]):.3e}" if k < run.t.size else run.status for run in runs.values()]
        print(f"{k * args.dt:7.2f}  " + "  ".join(f"{cell:>18}" for cell in row))
    for name, run in runs.items():
        if not run.success:
            print(f"{name}: {run.message}")
    return 0


def _resolved(run: SimulationResult, finer: SimulationResult, x0: ArrayLike) -> int:
    """Index of the last sample up to which `run` and `finer` (twice the RK4 substeps) agree to :data:`RESOLVED`."""
    k = min(run.t.size, finer.t.size)
    gap = np.linalg.norm(run.x[:, :k] - finer.x[:, :k], axis=0)
    apart = np.flatnonzero(~(gap <= RESOLVED * np.maximum(np.linalg.norm(finer.x[:, :k], axis=0), np.linalg.norm(x0))))
    return k - 1 if apart.size == 0 else int(apart[0]) - 1


def unicycle(args: argparse.Namespace) -> int:
    """The paper's unicycle: predictor feedback vs the uncompensated laws, three figures and a table."""
    from linpred.examples import unicycle as example

    case = example()
    _check_samples(args, max(case.delays), len(case.x0), len(case.delays))
    out = pathlib.Path(args.out)
    if out.exists() and not out.is_dir():
        args.parser.error(f"--out {out}: is a file, not a directory; give a directory for the PNG files")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        args.parser.error(f"--out {out}: cannot create the directory ({exc.strerror or exc})")
    if not os.access(out, os.W_OK | os.X_OK):
        args.parser.error(f"--out {out}: the directory is not writable; give another --out")
    import matplotlib.pyplot as plt

    import linpred
    from linpred import _figures, plot
    from linpred import nonlinear as nl

    start = time.perf_counter()
    with _told("predictor"):
        predictor = linpred.simulate(case.plant, nl.PredictorFeedback(case.plant, case.kappas, args.dt), case.x0,
                                     args.T, args.dt, on_divergence="ignore")
    elapsed = time.perf_counter() - start
    # The uncompensated loop blows up until RK4 no longer resolves it: find where against twice the substeps,
    # and show it only up to there (its accuracy warning is this finding, told below in words).
    with _told("uncompensated"), warnings.catch_warnings():
        warnings.simplefilter("ignore", linpred.errors.IntegrationAccuracyWarning)
        nominal = [linpred.simulate(case.plant, nl.NominalFeedback(case.kappas), case.x0, args.T, args.dt,
                                    substeps=substeps, on_divergence="ignore") for substeps in (1, 2)]
        last = _resolved(nominal[0], nominal[1], case.x0)
        shown = nominal[0] if last == nominal[0].t.size - 1 else linpred.simulate(
            case.plant, nl.NominalFeedback(case.kappas), case.x0, last * args.dt, args.dt, on_divergence="ignore")
    D1, D2 = case.delays
    print(f"unicycle, D1 = {D1:g} s (turning rate), D2 = {D2:g} s (speed), X(0) = {case.x0.tolist()}, "
          f"dt = {args.dt:g} s; predictor loop simulated in {elapsed:.2f} s")
    print(f"{'t [s]':>7}  {'predictor |X|':>14}  {'uncompensated |X|':>18}")
    for k in table_samples((0.0, D2, 2.0, 5.0, 10.0, 15.0, 20.0, 40.0, args.T), args.T, args.dt):
        row = [f"{math.hypot(*run.x[:, k]):.3e}" if k < run.t.size else
               ("not resolved" if run is shown and k > last else run.status) for run in (predictor, shown)]
        print(f"{k * args.dt:7.2f}  {row[0]:>14}  {row[1]:>18}")
    if not predictor.success:
        print(f"predictor: {predictor.message}")
    stop = None
    if shown is not nominal[0]:
        stop = f"RK4 no longer resolves the loop after t = {shown.t[-1]:g} s"
        size = (math.hypot(*case.x0), math.hypot(*shown.x[:, -1]))
        what = (f"|X| grows from {size[0]:.3g} to {size[1]:.3g} by t = {shown.t[-1]:g} s, where RK4 at dt = "
                f"{args.dt:g} stops resolving the loop" if size[1] > size[0] else
                f"RK4 at dt = {args.dt:g} stops resolving the loop after t = {shown.t[-1]:g} s")
        print(f"uncompensated: {what} (a run with twice the substeps departs by more than {RESOLVED:g} of |X| "
              "after it); the table and the figure stop there")
    elif not shown.success:
        print(f"uncompensated: {shown.message}")

    states = plot.plot_states(predictor, labels=case.state_labels,
                              title=f"Unicycle under predictor feedback (D1 = {D1:g} s, D2 = {D2:g} s)")
    uncompensated = plot.plot_states(shown, labels=case.state_labels, ylim=(-4, 4),
                                     title="Unicycle under the uncompensated laws (clipped at |X_i| = 4)")
    if stop:
        _figures.mark_stops(uncompensated, np.full(shown.x.shape[0], shown.t[-1]), shown.x[:, -1], stop)
        _figures.add_legend(uncompensated)
        uncompensated.set_xlim(0.0, args.T)  # the empty rest says the run stopped there
    panels = plot.plot_input_panels(predictor, labels=case.input_labels,
                                    title="Control efforts of the predictor feedback")
    figures = {"unicycle_states_predictor.png": states.figure,
               "unicycle_states_uncompensated.png": uncompensated.figure,
               "unicycle_inputs_predictor.png": panels[0].figure}
    for name, fig in figures.items():
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
        print(f"wrote {out / name}")
    return 0


def export(args: argparse.Namespace) -> int:
    """Write the C code of a saved design (``linpred export --out DIR DESIGN.npz``); a bad input is one line."""
    import linpred

    try:
        out = linpred.export_c(linpred.load_design(args.design), args.out, name=args.name, dtype=args.dtype,
                               stability=args.stability)
    except (TypeError, ValueError, OSError) as error:  # a design file or an option that does not fit
        args.parser.error(str(error))
    print(out.summary)
    return 0


def _time(text: str) -> float:
    """An argparse type: a finite number > 0 (a time in seconds)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a time in seconds, found {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite time > 0, found {text}")
    return value


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``linpred`` console script (and of ``python -m linpred``).

    Arguments are checked before any work: a bad value prints the usage of
    the subcommand called and one line (``linpred: error: ...``), and exits
    with status 2.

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
    parser = _Parser(prog="linpred", description="Predictor feedback for multi-delay systems.")
    parser.add_argument("--version", action="version", version=f"linpred {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("demo", help="predictor vs uncompensated loop on a small plant")
    run.add_argument("--T", type=_time, default=20.0, help="final time [s] (default 20)")
    run.add_argument("--dt", type=_time, default=0.01, help="sample period [s] (default 0.01)")
    run.add_argument("--method", choices=("discrete", "continuous"), default="discrete",
                     help="the predictor: exact sampled (delays whole multiples of --dt) or continuous (any --dt)")
    run.set_defaults(func=demo, parser=run)

    run = commands.add_parser("unicycle", help="reproduce the paper's unicycle figures (predictor vs uncompensated)")
    run.add_argument("--out", default=".", help="directory for the PNG files (default: current directory)")
    run.add_argument("--T", type=_time, default=20.0, help="final time [s] (default 20)")
    run.add_argument("--dt", type=_time, default=0.01, help="sample period [s] (default 0.01)")
    run.set_defaults(func=unicycle, parser=run)

    run = commands.add_parser("export", help="write the C code of a design saved by linpred.save_design")
    run.add_argument("design", help="the .npz design file (A, B, delays, K, dt, method)")
    run.add_argument("--out", required=True, help="directory for NAME.h and NAME.c (created if missing)")
    run.add_argument("--name", default="linpred_ctrl", help="prefix of the C names (default linpred_ctrl)")
    run.add_argument("--dtype", choices=("double", "float"), default="double", help="C type (default double)")
    run.add_argument("--no-stability", dest="stability", action="store_false",
                     help="skip the loop's stability (for long delays at fine sampling it takes minutes)")
    run.set_defaults(func=export, parser=run)

    args, extra = parser.parse_known_args(argv)
    if extra:  # reported by the subcommand called, with its usage
        args.parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
