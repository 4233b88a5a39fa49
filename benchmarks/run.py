"""Print linpred's speed and memory figures, each against a baseline measured in the same run.

Usage: ``python benchmarks/run.py [--quick] [--only analysis,design]``
(``--quick``: fewer repetitions and not the slowest cases, under 2 minutes;
``--only``: these ``bench_*.py`` modules). Every row is ``(case, linpred, baseline, linpred/baseline,
target)``, printed as soon as it is measured: absolute timings on a shared
machine are noisy, so the ratio to a baseline measured in the same process is
the figure to compare (below 1: linpred is faster or smaller).
Each ``bench_*.py`` module beside this file contributes rows through a
``rows(quick)`` generator of :class:`Row`.
"""

import argparse
import importlib
import pathlib
import sys
import time
from dataclasses import dataclass

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent


@dataclass
class Row:
    case: str
    value: float
    baseline: float
    unit: str
    target: str = ""
    baseline_name: str = ""

    @property
    def ratio(self):
        return self.value / self.baseline if self.baseline else float("inf")


#: Whether median_time calls its function once before timing it (not in --quick: a smoke run).
WARM_UP = True


def median_time(func, repeat=7, number=1):
    """Median wall time of `func()` over `repeat` rounds of `number` calls, per call (s)."""
    if WARM_UP:
        func()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            func()
        times.append((time.perf_counter() - start) / number)
    return float(np.median(times))


def _format(value, unit):
    scales = {"s": [(1.0, "s", 1), (1e-3, "ms", 1e3), (0, "us", 1e6)],
              "B": [(2 ** 20, "MiB", 2 ** -20), (2 ** 10, "KiB", 2 ** -10), (-np.inf, "B", 1)]}
    for floor, name, factor in scales.get(unit, [(-np.inf, unit, 1)]):
        if value >= floor:
            return f"{value * factor:.3g} {name}"
    return f"{value:.3g} {unit}"


#: Column widths of the table (a longer cell widens its row only): rows are printed as they finish.
WIDTHS = (72, 10, 10, 16, 9)


def _line(cells):
    padded = [cell.ljust(width) for cell, width in zip(cells, WIDTHS)] + list(cells[len(WIDTHS):])
    return "  ".join(padded).rstrip()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run of under 2 minutes)")
    parser.add_argument("--only", default="", help="comma-separated modules to run, e.g. 'analysis,design' for "
                        "bench_analysis.py and bench_design.py (default: all)")
    args = parser.parse_args(argv)
    chosen = [f"bench_{name.strip()}" for name in args.only.split(",") if name.strip()]
    sys.path.insert(0, str(HERE))
    importlib.import_module("run").WARM_UP = not args.quick  # the module the benchmarks import
    print(_line(("case", "linpred", "baseline", "linpred/baseline", "target", "baseline is")), flush=True)
    print(_line(tuple("-" * width for width in WIDTHS) + ("-" * 11,)), flush=True)
    began = time.perf_counter()
    paths = [path for path in sorted(HERE.glob("bench_*.py")) if not chosen or path.stem in chosen]
    if chosen and len(paths) < len(chosen):
        known = ", ".join(path.stem[len("bench_"):] for path in sorted(HERE.glob("bench_*.py")))
        parser.error(f"--only names a module that does not exist; the modules are {known}")
    for path in paths:
        start = time.perf_counter()
        for r in importlib.import_module(path.stem).rows(args.quick):
            print(_line((r.case, _format(r.value, r.unit), _format(r.baseline, r.unit), f"{r.ratio:.3g}", r.target,
                         r.baseline_name)), flush=True)
        print(f"  ({path.name}: {time.perf_counter() - start:.0f} s)", flush=True)
    print(f"({time.perf_counter() - began:.0f} s in all)", flush=True)


if __name__ == "__main__":
    main()
