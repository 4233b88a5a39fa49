"""Print linpred's speed and memory figures, each against a baseline measured in the same run.

Usage: ``python benchmarks/run.py [--quick]``. Every row is ``(case, linpred,
baseline, linpred/baseline, target)``: absolute timings on a shared machine are
noisy, so the ratio to a baseline measured in the same process is the figure
to compare (below 1: linpred is faster or smaller).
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


def median_time(func, repeat=7, number=1):
    """Median wall time of `func()` over `repeat` rounds of `number` calls, per call (s)."""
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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(HERE))
    rows = []
    for path in sorted(HERE.glob("bench_*.py")):
        rows.extend(importlib.import_module(path.stem).rows(args.quick))
    header = ("case", "linpred", "baseline", "linpred/baseline", "target", "baseline is")
    table = [header] + [(r.case, _format(r.value, r.unit), _format(r.baseline, r.unit), f"{r.ratio:.3g}",
                         r.target, r.baseline_name) for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for j, row in enumerate(table):
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        if j == 0:
            print("  ".join("-" * w for w in widths))


if __name__ == "__main__":
    main()
