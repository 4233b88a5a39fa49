"""linpred.sweep: grid order, the mapping rule, failures, executors (threads, processes, Dask), progress, bad input."""

import functools
import io
import logging
import multiprocessing
import operator
import os
import pathlib
import subprocess
import sys
import threading
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import linpred
import linpred.nonlinear as nl
from linpred.examples import unicycle

DT = 0.01
SRC = str(pathlib.Path(linpred.__file__).parents[1])  # the linpred under test, for the subprocess


def unicycle_sweep():
    """A picklable swept function (a partial of library functions) and headings of the initial state."""
    case = unicycle()
    run = functools.partial(linpred.simulate, case.plant, nl.PredictorFeedback(case.plant, case.kappas, DT), T=0.5,
                            dt=DT)
    points = linpred.grid(x0=[[0.5, 0.5, heading] for heading in np.linspace(-1.0, 1.0, 6)])
    return run, points


def assert_same_runs(runs, reference):
    assert len(runs) == len(reference)
    for run, expected in zip(runs, reference):
        np.testing.assert_array_equal(run.x, expected.x)
        np.testing.assert_array_equal(run.u, expected.u)


class LastInFirstOut(Executor):
    """Runs the newest submitted call first, on one background thread, once a window of calls is pending.

    The worker waits until `window` calls are pending (or every one of the
    `total` calls has been submitted), then runs the newest. So calls
    complete in the reverse of their submission order within each window,
    whatever the machine's load (no timing is involved); records the
    completion order and the largest number of calls pending at once.
    """

    def __init__(self, window, total):
        self.window, self.total, self.submitted = window, total, 0
        self.pending, self.completed, self.most_pending = [], [], 0
        self.ready, self.stop = threading.Condition(), False
        self.worker = threading.Thread(target=self._work, daemon=True)
        self.worker.start()

    def submit(self, fn, *args, **kwargs):
        future = Future()
        with self.ready:
            self.pending.append((future, fn, args, kwargs))
            self.submitted += 1
            self.most_pending = max(self.most_pending, len(self.pending))
            self.ready.notify()
        return future

    def _work(self):
        while True:
            with self.ready:
                self.ready.wait_for(lambda: self.stop or len(self.pending) >= self.window
                                    or (self.pending and self.submitted == self.total))
                if self.stop:
                    return
                future, fn, args, kwargs = self.pending.pop()
            point = args[1]
            try:
                future.set_result(fn(*args, **kwargs))
            except Exception as exc:  # noqa: BLE001 - as an executor does: the call's exception goes to its future
                future.set_exception(exc)
            self.completed.append(point)

    def shutdown(self, wait=True, *, cancel_futures=False):
        with self.ready:
            self.stop = True
            self.ready.notify()
        self.worker.join()


def test_grid_is_the_product_in_nested_loop_order():
    points = linpred.grid(a=[1, 2], b=["x", "y", "z"], c=np.array([0.5, 1.5]))
    expected = [{"a": a, "b": b, "c": c} for a in [1, 2] for b in ["x", "y", "z"] for c in [0.5, 1.5]]
    assert points == expected


@settings(max_examples=30, deadline=None)
@given(st.dictionaries(st.sampled_from("abcd"), st.lists(st.integers(), min_size=1, max_size=3), min_size=1))
def test_grid_size_and_last_parameter_fastest(lists):
    points = linpred.grid(**lists)
    assert len(points) == int(np.prod([len(v) for v in lists.values()]))
    last = list(lists)[-1]
    assert [p[last] for p in points[: len(lists[last])]] == lists[last]
    assert all(list(p) == list(lists) for p in points)  # keys in the order given


def test_mapping_points_are_keywords_and_other_points_are_passed_whole():
    def difference(a, b):
        return a - b

    result = linpred.sweep(difference, [{"a": 5, "b": 2}, {"b": 5, "a": 2}], errors="return")
    assert isinstance(result, linpred.results.SweepResult) and result.success
    assert list(result) == [3, -3] and result.points[1] == {"b": 5, "a": 2}
    assert linpred.sweep(len, [(1, 2, 3), "ab"]).results == (3, 2)  # a tuple is not unpacked


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(-1000, 1000), min_size=1, max_size=40), st.integers(1, 8))
def test_thread_pool_equals_the_serial_map(values, window):
    with ThreadPoolExecutor(3) as pool:
        run = linpred.sweep(functools.partial(operator.mul, 3), values, executor=pool, max_in_flight=window)
    assert run.results == tuple(3 * v for v in values)


def test_out_of_order_completion_keeps_grid_order_and_bounds_the_futures_in_flight():
    values = list(range(20))
    executor = LastInFirstOut(window=4, total=len(values))
    try:
        run = linpred.sweep(functools.partial(pow, 2), values, executor=executor, max_in_flight=4)
    finally:
        executor.shutdown()
    assert executor.completed != values and sorted(executor.completed) == values  # really out of order
    assert run.results == tuple(2 ** v for v in values)
    assert executor.most_pending == 4


def test_errors_raise_collects_every_failure_with_its_point():
    values = [4, 0, 2, 0, 1]
    with pytest.raises(linpred.errors.SweepError,
                       match=r"5 points, 2 failed:\n  grid\[1\] = 0: ZeroDivisionError") as info:
        linpred.sweep(functools.partial(operator.truediv, 8), values)
    error = info.value
    assert "grid[3] = 0" in str(error) and "errors='return'" in str(error)
    assert [f.index for f in error.failures] == [1, 3] and [f.point for f in error.failures] == [0, 0]
    assert error.result.results[::2] == (2.0, 4.0, 8.0)  # the other points still ran
    assert isinstance(error.__cause__, ZeroDivisionError)
    assert "ZeroDivisionError" in error.failures[0].traceback


def test_errors_return_puts_the_exceptions_in_place():
    run = linpred.sweep(functools.partial(operator.truediv, 8), [4, 0, 2], errors="return")
    assert not run.success and len(run) == 3
    assert run[0] == 2.0 and run[2] == 4.0 and isinstance(run[1], ZeroDivisionError)
    assert run.failures[0].exception is run[1]
    assert "3 points, 1 failed" in run.summary and repr(run) == "SweepResult(3 points, 1 failed)"


def test_long_failure_lists_are_truncated_in_the_message():
    run = linpred.sweep(functools.partial(operator.truediv, 1), [0] * 13, errors="return")
    assert run.summary.count("ZeroDivisionError") == 10 and "... and 3 more (see .failures)" in run.summary


@pytest.fixture(scope="module")
def process_pool():
    # spawn: the workers import everything they run, as on macOS, Windows and Python >= 3.14
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield pool


@pytest.mark.slow
def test_process_pool_equals_serial(process_pool):
    run, points = unicycle_sweep()
    serial = linpred.sweep(run, points)
    assert_same_runs(linpred.sweep(run, points, executor=process_pool), serial)


def test_process_pool_reports_a_failed_point_with_the_worker_traceback(process_pool):
    run, points = unicycle_sweep()
    points = points[:2] + [{"x0": [0.5, 0.5]}] + points[2:4]
    result = linpred.sweep(run, points, executor=process_pool, errors="return")
    assert [f.index for f in result.failures] == [2]
    failure = result.failures[0]
    assert isinstance(failure.exception, ValueError) and "`x0` must have shape (3,)" in str(failure.exception)
    assert "real_array" in failure.traceback  # the frame inside the worker
    assert_same_runs([result[i] for i in (0, 1, 3, 4)], linpred.sweep(run, points[:2] + points[3:]))


def test_process_pool_unpicklable_function_says_how_to_fix(process_pool):
    with pytest.raises(linpred.errors.SweepError, match=r"pickling error.*module level"):
        linpred.sweep(lambda v: v, [1, 2], executor=process_pool)


@pytest.mark.slow
def test_dask_cluster_equals_serial():
    import distributed  # in the [test] extra; imported here so that the rest runs without it
    run, points = unicycle_sweep()
    serial = linpred.sweep(run, points)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster, distributed.Client(cluster) as client:
        runs = linpred.sweep(run, points, executor=client.get_executor())
    assert_same_runs(runs, serial)


def test_progress_bar_on_request_and_none_by_default_off_a_terminal(capsys):
    linpred.sweep(abs, [-1, 2, -3], progress=True)
    assert "3/3" in capsys.readouterr().err
    linpred.sweep(abs, [-1, 2, -3])  # captured stderr is not a terminal
    linpred.sweep(abs, [-1, 2, -3], progress=False)
    assert capsys.readouterr().err == ""


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_by_default_on_a_terminal(monkeypatch):
    monkeypatch.setattr(sys, "stderr", Terminal())
    linpred.sweep(abs, [-1, 2, -3])
    assert "3/3" in sys.stderr.getvalue()


class FakeClient:
    def get_executor(self):
        return ThreadPoolExecutor(1)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"fn": 3}, TypeError, r"`fn` must be callable; found int"),
    ({"grid": []}, ValueError, r"`grid` is empty"),
    ({"grid": iter(())}, ValueError, r"`grid` is empty"),
    ({"grid": "abc"}, TypeError, r"`grid` must be a sequence of points; found str"),
    ({"grid": 5}, TypeError, r"`grid` must be a sequence of points; found int"),
    ({"grid": {"a": [1, 2]}}, TypeError, r"found a mapping.*linpred.grid"),
    ({"grid": [{1: 2}]}, TypeError, r"`grid\[0\]` is a mapping.*keys must be strings"),
    ({"executor": "processes"}, TypeError, r"`executor` must be a concurrent.futures.Executor or None; found str"),
    ({"executor": FakeClient()}, TypeError, r"Dask Client is not an Executor: pass `client.get_executor\(\)`"),
    ({"progress": "yes"}, TypeError, r"`progress` must be True, False or None"),
    ({"errors": "ignore"}, ValueError, r"`errors` must be one of \('raise', 'return'\); found 'ignore'"),
    ({"errors": True}, TypeError, r"`errors` must be one of .*found bool"),
    ({"max_in_flight": 0}, ValueError, r"`max_in_flight` must be a positive integer; found 0"),
    ({"max_in_flight": 2.5}, TypeError, r"`max_in_flight` must be a positive integer"),
])
def test_sweep_bad_input(kwargs, error, match):
    arguments = {"fn": abs, "grid": [1, -2]} | kwargs
    with pytest.raises(error, match=match):
        linpred.sweep(arguments.pop("fn"), arguments.pop("grid"), **arguments)


@pytest.mark.parametrize("kwargs, error, match", [
    ({}, ValueError, r"`grid` needs at least one named parameter list"),
    ({"scale": 0.5}, TypeError, r"`scale` must be a list of values; found float .*scale=\[value\]"),
    ({"name": "abc"}, TypeError, r"`name` must be a list of values; found str"),
    ({"scale": [1], "x0": []}, ValueError, r"`x0` has no values"),
])
def test_grid_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        linpred.grid(**kwargs)


def test_linpred_imports_and_sweeps_without_dask_or_tqdm():
    code = ("import sys; sys.modules.update(dask=None, distributed=None, tqdm=None); import linpred; "
            "assert linpred.sweep(abs, [-1, 2]).results == (1, 2)")
    subprocess.run([sys.executable, "-c", code], check=True, env=os.environ | {"PYTHONPATH": SRC})


def test_the_pickling_hint_is_only_for_pickling_errors():
    with pytest.raises(linpred.errors.SweepError) as info:
        linpred.sweep(functools.partial(operator.truediv, 1), [0])
    assert "pickling" not in str(info.value)


# --- Nothing is lost: dead workers, interrupts, SystemExit, and the store. ---

def die_at(value, deadly=-1):
    """Twice `value`; the process running it dies without a word (no exception, no cleanup) at `deadly`."""
    if value == deadly:
        os._exit(3)
    return 2 * value


DEADLY = [0, 1, 2, -1, 4, 5, 6, 7]


def _spawned(workers=1):
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))


def _assert_every_point_accounted_for(result, finished):
    """The finished points keep their results; the others are lost with the worker or never ran, each once."""
    assert result.results[:len(finished)] == tuple(finished)
    lost = [f.index for f in result.failures]
    assert lost and lost[0] == len(finished) and all(f.lost for f in result.failures)
    assert sorted(lost + list(result.not_run)) == list(range(len(finished), len(result)))
    assert all(result[i] is None for i in result.not_run)
    assert not result.success and "the executor broke (BrokenProcessPool" in result.summary


def test_a_worker_that_dies_breaks_the_pool_but_no_finished_result_is_lost(tmp_path):
    store = tmp_path / "deadly.sqlite"
    with _spawned() as pool:
        result = linpred.sweep(die_at, DEADLY, executor=pool, max_in_flight=2, errors="return", store=store)
    _assert_every_point_accounted_for(result, [0, 2, 4])
    assert "never ran" in result.summary or not result.not_run
    broken = r"(?s)8 points, \d failed.*BrokenProcessPool.*call sweep again with a new executor"
    with _spawned() as pool, pytest.raises(linpred.errors.SweepError, match=broken) as info:
        linpred.sweep(die_at, DEADLY, executor=pool, max_in_flight=2)
    _assert_every_point_accounted_for(info.value.result, [0, 2, 4])
    # A new pool and the same store: the stored points are read back, only the others run.
    with _spawned(2) as pool:
        resumed = linpred.sweep(functools.partial(die_at, deadly=None), DEADLY, executor=pool, store=store)
    assert resumed.results == tuple(2 * v for v in DEADLY) and resumed.stored == (0, 1, 2)
    assert resumed.success and "8 points, all succeeded (3 read from the store)." == resumed.summary


def test_a_pool_that_is_already_broken_runs_nothing_and_says_so():
    pool = _spawned()
    with pytest.raises(BaseException):  # noqa: B017 - break the pool, whatever the worker's death raises here
        pool.submit(die_at, -1).result()
    result = linpred.sweep(die_at, [1, 2, 3], executor=pool, errors="return")
    pool.shutdown()
    assert result.not_run == (0, 1, 2) and result.failures == () and result.results == (None, None, None)
    assert "3 points, 3 never ran:\n  never ran: grid[0], grid[1], grid[2]" in result.summary
    assert repr(result) == "SweepResult(3 points, 0 failed, 3 not run)"


def test_a_resumed_serial_sweep_runs_only_the_missing_points(tmp_path):
    calls = []

    def square(v, stop_at=None):
        calls.append(v)
        if v == stop_at:
            raise KeyboardInterrupt  # Ctrl-C during the call of point 5
        return v * v

    store = tmp_path / "squares.sqlite"
    with pytest.raises(KeyboardInterrupt):
        linpred.sweep(functools.partial(square, stop_at=5), range(10), store=store)
    assert calls == [0, 1, 2, 3, 4, 5]
    calls.clear()
    resumed = linpred.sweep(square, range(10), store=store)
    assert calls == [5, 6, 7, 8, 9]  # the five stored points did not run again
    assert resumed.results == tuple(v * v for v in range(10)) and resumed.stored == (0, 1, 2, 3, 4)
    calls.clear()
    assert linpred.sweep(square, range(10), store=store).stored == tuple(range(10)) and calls == []


def test_a_store_is_one_sqlite_file_with_the_grid_and_the_pickled_results(tmp_path):
    import pickle
    import sqlite3

    store = tmp_path / "s.sqlite"
    result = linpred.sweep(functools.partial(operator.truediv, 1), [1, 0, 4], store=store, errors="return")
    assert [f.index for f in result.failures] == [1]
    with sqlite3.connect(store) as db:
        meta = dict(db.execute("SELECT key, value FROM meta"))
        rows = db.execute("SELECT idx, point, result FROM points ORDER BY idx").fetchall()
    assert meta == {"format": "1", "fn": "_operator.truediv", "size": "3"}
    assert [(i, pickle.loads(p)) for i, p, _ in rows] == [(0, 1), (1, 0), (2, 4)]
    assert [None if r is None else pickle.loads(r) for _, _, r in rows] == [1.0, None, 0.25]  # failures not stored


def test_every_finished_point_is_committed_before_the_next_runs(tmp_path):
    """The sweeping process itself dies mid-sweep (serially, at point 3): points 0-2 are in the store, intact."""
    store = tmp_path / "dying.sqlite"
    code = ("import sys, functools, linpred; sys.path.insert(0, sys.argv[2]); from test_sweep import die_at; "
            "linpred.sweep(die_at, [0, 1, 2, -1, 4], store=sys.argv[1])")
    done = subprocess.run([sys.executable, "-c", code, str(store), str(pathlib.Path(__file__).parent)],
                          env=os.environ | {"PYTHONPATH": SRC}, capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stderr
    resumed = linpred.sweep(functools.partial(die_at, deadly=None), [0, 1, 2, -1, 4], store=store)
    assert resumed.stored == (0, 1, 2) and resumed.results == (0, 2, 4, -2, 8)


@pytest.mark.parametrize("other, match", [
    ([0, 1, 5, 3], r"holds another grid: grid\[2\] is 5 here but 2 in the store"),
    ([0, 1, 2], r"holds another grid: it has 4 points and this grid 3, equal up to grid\[2\]; "
                r"grid\[3\] is only in the store"),
    ([0, 1, 2, 3, 4], r"holds another grid: it has 4 points and this grid 5, equal up to grid\[3\]; "
                      r"grid\[4\] is only in this grid"),
    ([0.0, 1, 2, 3], r"holds another grid: grid\[0\] is 0\.0 here but 0 in the store"),
])
def test_a_store_refuses_another_grid_naming_the_first_difference(tmp_path, other, match):
    store = tmp_path / "grid.sqlite"
    linpred.sweep(abs, [0, 1, 2, 3], store=store)
    with pytest.raises(ValueError, match=r"`store` .*grid\.sqlite' " + match + r".*give another path"):
        linpred.sweep(abs, other, store=store)


def test_a_store_compares_points_by_value(tmp_path):
    store = tmp_path / "arrays.sqlite"
    points = linpred.grid(x0=[np.array([[1.0, 2.0], [3.0, 4.0]]), np.zeros(2)])
    linpred.sweep(lambda x0: float(x0.sum()), points, store=store)
    same = [{"x0": np.asfortranarray(points[0]["x0"])}, {"x0": np.zeros(2)}]  # other bytes, same values
    assert linpred.sweep(lambda x0: float(x0.sum()), same, store=store).stored == (0, 1)
    with pytest.raises(ValueError, match=r"grid\[1\] is .* here but .* in the store"):
        linpred.sweep(lambda x0: float(x0.sum()), [same[0], {"x0": np.ones(2)}], store=store)


def test_store_bad_input(tmp_path):
    linpred.sweep(abs, [1], store=tmp_path / "abs.sqlite")
    with pytest.raises(ValueError, match=r"holds a sweep of builtins\.abs, but `fn` is builtins\.len; give another "
                                         r"path for another function"):
        linpred.sweep(len, [1], store=tmp_path / "abs.sqlite")
    (tmp_path / "notes.txt").write_text("not a database, but long enough to be read as one " * 40)
    with pytest.raises(ValueError, match=r"`store` .*notes\.txt' cannot be used as a sweep store \(file is not a "
                                         r"database\)"):
        linpred.sweep(abs, [1], store=tmp_path / "notes.txt")
    import sqlite3
    with sqlite3.connect(tmp_path / "other.sqlite") as db:
        db.execute("CREATE TABLE things (a)")
    with pytest.raises(ValueError,
                       match=r"an SQLite file but not a linpred sweep store \(its tables are \['things'\]\)"):
        linpred.sweep(abs, [1], store=tmp_path / "other.sqlite")
    with pytest.raises(FileNotFoundError, match=r"the directory .*missing' does not exist; create it first"):
        linpred.sweep(abs, [1], store=tmp_path / "missing" / "s.sqlite")
    with pytest.raises(IsADirectoryError, match=r"is a directory; give the path of a file"):
        linpred.sweep(abs, [1], store=tmp_path)
    with pytest.raises(TypeError, match=r"`store` must be a file path \(str or os\.PathLike\); found int"):
        linpred.sweep(abs, [1], store=3)
    with pytest.raises(TypeError, match=r"`store` keeps every point and result pickled, but grid\[1\] does not pickle"):
        linpred.sweep(lambda f: 1, [1, lambda: 0], store=tmp_path / "lambda.sqlite")
    run = linpred.sweep(lambda v: (lambda: v), [1], store=tmp_path / "results.sqlite", errors="return")
    assert "TypeError: `store` keeps every point and result pickled, but the result of grid[0] does not" in run.summary


def exit_at(value):
    if value == 2:
        sys.exit("no point 2")
    return -value


@pytest.mark.parametrize("executor", [None, "threads", "processes"])
def test_system_exit_in_fn_is_a_failure_of_its_point_serially_and_on_every_executor(executor, process_pool):
    pool = {None: None, "threads": ThreadPoolExecutor(2), "processes": process_pool}[executor]
    result = linpred.sweep(exit_at, [0, 1, 2, 3], executor=pool, errors="return")
    assert [f.index for f in result.failures] == [2] and isinstance(result.failures[0].exception, SystemExit)
    assert result[3] == -3 and "grid[2] = 2: SystemExit: no point 2" in result.summary


def test_keyboard_interrupt_in_a_thread_worker_stops_the_sweep_and_keeps_the_store(tmp_path):
    def negate(v, stop_at=None):
        if v == stop_at:
            raise KeyboardInterrupt
        return -v

    store = tmp_path / "threads.sqlite"
    with ThreadPoolExecutor(1) as pool, pytest.raises(KeyboardInterrupt):
        linpred.sweep(functools.partial(negate, stop_at=3), range(6), executor=pool, max_in_flight=1, store=store)
    resumed = linpred.sweep(negate, range(6), store=store)
    assert resumed.stored == (0, 1, 2) and resumed.results == (0, -1, -2, -3, -4, -5)


def test_a_store_in_use_by_another_sweep_is_refused_at_once(tmp_path):
    import sqlite3

    store = tmp_path / "busy.sqlite"
    linpred.sweep(abs, [1, 2], store=store)
    other = sqlite3.connect(store, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")  # another process writing to it
    try:
        with pytest.raises(ValueError, match=r"`store` .*busy\.sqlite' is in use by another process \(a sweep running "
                                             r"on it\?\): wait for it to finish, or give another path"):
            linpred.sweep(abs, [1, 2], store=store)
    finally:
        other.close()
    assert linpred.sweep(abs, [1, 2], store=store).stored == (0, 1)


def test_a_sweep_leaves_the_callers_arrays_writeable():
    points = [np.zeros(2), np.ones(2)]
    result = linpred.sweep(lambda v: v, points)
    assert result[0] is points[0] and points[0].flags.writeable and result[1].flags.writeable


class Cancelling(ThreadPoolExecutor):
    """One thread; the call of point 2 is cancelled while it waits behind the first call, as another part of a
    program might do; the worker then skips it (and notifies its waiters, as every real executor does)."""

    def __init__(self):
        super().__init__(1)
        self.hold = threading.Event()
        super().submit(self.hold.wait)  # keeps the thread busy until every point is queued

    def submit(self, fn, *args, **kwargs):
        future = super().submit(fn, *args, **kwargs)
        if args[1] == 2:
            future.cancel()
        if args[1] == 3:
            self.hold.set()
        return future


def test_calls_cancelled_outside_the_sweep_and_a_closed_executor_are_failures_not_crashes():
    with Cancelling() as pool:
        result = linpred.sweep(abs, [0, 1, 2, 3], executor=pool, errors="return")
    assert result.results[:2] == (0, 1) and result[3] == 3 and [f.index for f in result.failures] == [2]
    assert "grid[2] = 2: CancelledError" in result.summary
    closed = ThreadPoolExecutor(1)
    closed.shutdown()
    with pytest.raises(linpred.errors.SweepError, match=r"2 points, 2 failed:\n  grid\[0\] = 1: RuntimeError: cannot "
                                                 r"schedule new futures after shutdown"):
        linpred.sweep(abs, [1, 2], executor=closed)
