"""Exported C code: the compiled step against ``controller.step`` in Python, and the C state against ``8 (n + L m)``.

The C step is timed inside a C loop over many states (one ctypes call for
all of them), so the call overhead is not what is measured. Two sizes of the
plant of bench_linear (n = 4, m = 3, delays 0.3/0.7/1.2): dt = 0.05 (a
kernel of 76 columns, typical of a microcontroller) and dt = 1e-3 (3604
columns, where both sides are dominated by the same multiply-adds). The
observer-based controller of bench_observer (n = 4, m = 3, p = 2, sensor
delays 0.05/0.1) at the same two dt: the compiled ``NAME_step(s, y, u)`` against its Python
``step``, and the C state (estimate and rings) against ``8 (n + L m)``.
Without a C compiler the rows are left out.
"""

import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
from bench_linear import case
from bench_observer import case as observer_case
from run import Row, median_time
from threadpoolctl import threadpool_limits

import linpred
from linpred.export import _build


def _rows_for(dt, quick, build):
    plant, K, x0 = case()
    ctrl = linpred.PredictorFeedback(plant, K, dt)
    analysed = ctrl.history_length < 100  # beyond, the loop's spectrum takes minutes; not what is timed here
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exports = {dtype: linpred.export_c(ctrl, build / f"{dtype}_{dt:g}", name="ctl", dtype=dtype,
                                           stability=analysed) for dtype in ("double", "float")}
    history = ctrl.new_history()
    x = x0.copy()
    number = 2000 if quick else 20000
    python = median_time(lambda: ctrl.step(0.0, x, history), repeat=5, number=number)
    steps = 10_000 if quick else 100_000
    xs = np.random.default_rng(18).standard_normal((steps, plant.n)) * 1e-3
    label = f"n=4 m=3 L={ctrl.history_length} ({exports['double'].nonzeros} weights)"
    sizes = {}
    for dtype, out in exports.items():
        code = _build.Compiled(out, out.header.parent)
        state = code.new_state()
        compiled = median_time(lambda code=code, state=state: code.run(state, xs), repeat=3 if quick else 5) / steps
        sizes[dtype] = code.state_size  # sizeof(NAME_state) as the compiler lays it out
        yield Row(f"C step ({dtype}), {label}", compiled, python, "s", "<= 0.01 (100x)", "controller.step")
    for dtype, size in sizes.items():
        yield Row(f"C state ({dtype}), {label}", size, 8 * (plant.n + ctrl.history_length * plant.m), "B", "< 1",
                  "8 (n + L m)")


def _observer_rows(dt, quick, build):
    plant, _, ctrl, x0 = observer_case(dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = linpred.export_c(ctrl, build / f"observer_{dt:g}", name="obs", stability=False)
    history = ctrl.new_history()
    y = plant.C @ x0
    python = median_time(lambda: ctrl.step(0.0, y, history), repeat=5, number=2000 if quick else 20000)
    steps = 10_000 if quick else 100_000
    ys = np.random.default_rng(16).standard_normal((steps, plant.p)) * 1e-3
    code = _build.CompiledObserver(out, out.header.parent)  # a library path of its own: dlopen caches by path
    state = code.new_state()
    compiled = median_time(lambda: code.run_observer(state, ys), repeat=3 if quick else 5) / steps
    label = f"observer n=4 m=3 p=2 L={ctrl.history_length} ({out.nonzeros} weights)"
    yield Row(f"C step (double), {label}", compiled, python, "s", "<= 0.01 (100x)", "controller.step")
    yield Row(f"C state (double), {label}", code.state_size, 8 * (plant.n + ctrl.history_length * plant.m), "B",
              "< 1", "8 (n + L m)")


def _float_analysis_rows(quick, build):
    """export_c with the loop's stability: float (the rounded kernel's loop too) against double, long histories."""
    model = linpred.DelaySystem([[0, 1], [2, 0.5]], np.eye(2), [0.4, 0.9])  # the README's
    gain = linpred.place_gain(model, [-2.5, -3.0])
    plant = model.with_delays(model.delays * 1.25)
    for dt in (0.002,) if quick else (0.002, 1e-3):
        ctrl = linpred.PredictorFeedback(model, gain, dt)
        with warnings.catch_warnings(), threadpool_limits(1, user_api="blas"):
            warnings.simplefilter("ignore")
            times = {dtype: median_time(lambda dtype=dtype, ctrl=ctrl, dt=dt: linpred.export_c(
                ctrl, build / f"analysed_{dtype}_{dt:g}", name="ctl", dtype=dtype, plant=plant), repeat=1 if quick
                else 3) for dtype in ("double", "float")}
            out = linpred.export_c(ctrl, build / f"analysed_{dt:g}", name="ctl", dtype="float", plant=plant)
        yield Row(f"export_c with stability, float vs double, README model +25 % delays, dt={dt:g} (order "
                  f"{out.stability.order}; {out.stability.method})", times["float"], times["double"], "s", "<= 2",
                  "export_c(dtype='double') with stability")


def rows(quick):
    with tempfile.TemporaryDirectory() as tmp:
        yield from _float_analysis_rows(quick, Path(tmp))
    if _build.find_compiler() is None:
        print("bench_export: no C compiler (cc or gcc): rows left out", file=sys.stderr)
        return
    with tempfile.TemporaryDirectory() as tmp:
        for dt in (0.05, 1e-3):
            yield from _rows_for(dt, quick, Path(tmp))
            yield from _observer_rows(dt, quick, Path(tmp))
