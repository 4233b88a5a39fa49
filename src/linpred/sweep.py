"""Many runs in one call: map a function over a grid of points, serially or on any executor.

:func:`sweep` calls ``fn`` once per point of a grid and returns the results
in grid order. Without an executor the points run one after the other in
this process; with a :class:`concurrent.futures.Executor` they run wherever
the executor sends them: threads, local processes
(:class:`~concurrent.futures.ProcessPoolExecutor`) or a Dask cluster
(``distributed.Client(...).get_executor()``), with the same code.

One rule decides how a point reaches ``fn``: a mapping (a ``dict``, as
:func:`grid` builds) is unpacked as keyword arguments, ``fn(**point)``; any
other point is passed whole, ``fn(point)`` (tuples are not unpacked).

A point whose call raises does not stop the sweep: every point runs, then
the failures are raised together as one :class:`SweepError` (the default,
``errors="raise"``) or handed back in the :class:`SweepResult`
(``errors="return"``), each with its index, point and traceback.

On an executor at most ``max_in_flight`` calls are submitted at any time,
and each result is collected as soon as it completes, so a long grid does
not queue all its pickled points at once.
"""

import pickle
import reprlib
import sys
import traceback
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, wait
from dataclasses import dataclass
from itertools import islice, product

from ._validation import positive_integer

__all__ = ["sweep", "grid", "SweepResult", "SweepFailure", "SweepError"]

_ERRORS = ("raise", "return")
_LISTED = 10  # failures spelled out in a SweepError message; the rest are counted


@dataclass(frozen=True)
class SweepFailure:
    """One grid point whose call raised.

    Attributes
    ----------
    index : int
        Position of the point in the grid.
    point : object
        The point, as given in the grid.
    exception : BaseException
        The exception the call raised (re-raised here from the worker).
    traceback : str
        The formatted traceback; for a process pool it includes the
        worker's traceback.

    Examples
    --------
    >>> import linpred
    >>> run = linpred.sweep(lambda v: 1 / v, [2, 0], errors="return")
    >>> failure = run.failures[0]
    >>> failure.index, failure.point, type(failure.exception).__name__
    (1, 0, 'ZeroDivisionError')
    >>> "1 / v" in failure.traceback
    True
    """

    index: int
    point: object
    exception: BaseException
    traceback: str

    def __str__(self):
        return f"grid[{self.index}] = {reprlib.repr(self.point)}: {type(self.exception).__name__}: {self.exception}"


@dataclass(frozen=True, repr=False)
class SweepResult(Sequence):
    """The outcome of a :func:`sweep`: one result per grid point, in grid order.

    A sequence of the results (``len``, indexing, iteration), with the
    points and the failures beside them.

    Attributes
    ----------
    points : tuple
        The grid, in order.
    results : tuple
        ``results[i]`` is ``fn`` at ``points[i]``; for a failed point, the
        exception it raised.
    failures : tuple of SweepFailure
        The failed points, in grid order (empty when every call returned).

    Examples
    --------
    >>> import linpred
    >>> run = linpred.sweep(pow, [(2, 3)], errors="return")  # a tuple is passed whole: pow((2, 3)) fails
    >>> run.success, len(run.failures)
    (False, 1)
    >>> run = linpred.sweep(pow, linpred.grid(base=[2, 3], exp=[1, 2]))
    >>> list(run)
    [2, 4, 3, 9]
    >>> print(run.summary)
    4 points, all succeeded.
    """

    points: tuple
    results: tuple
    failures: tuple

    @property
    def success(self):
        """True when no point failed."""
        return not self.failures

    @property
    def summary(self):
        """A few lines in words: how many points ran, and which failed."""
        if self.success:
            return f"{len(self)} points, all succeeded."
        lines = [f"{len(self)} points, {len(self.failures)} failed:"]
        lines += [f"  {failure}" for failure in self.failures[:_LISTED]]
        if len(self.failures) > _LISTED:
            lines.append(f"  ... and {len(self.failures) - _LISTED} more (see .failures)")
        return "\n".join(lines)

    def __len__(self):
        return len(self.results)

    def __getitem__(self, index):
        return self.results[index]

    def __repr__(self):
        return f"SweepResult({len(self)} points, {len(self.failures)} failed)"


class SweepError(RuntimeError):
    """Some points of a :func:`sweep` raised; every other point still ran.

    Parameters
    ----------
    result : SweepResult
        The finished sweep with its failures (kept as ``result``).

    Attributes
    ----------
    result : SweepResult
        The whole sweep: ``result.results`` holds the results of the points
        that succeeded and the exceptions in place of the others.
    failures : tuple of SweepFailure
        The failed points with their exceptions and tracebacks (also
        ``result.failures``).

    Examples
    --------
    >>> import linpred
    >>> try:
    ...     linpred.sweep(int, ["1", "two", "3"])
    ... except linpred.SweepError as error:
    ...     print(error.result.results[::2], [failure.index for failure in error.failures])
    (1, 3) [1]
    """

    def __init__(self, result):
        hint = ""
        if all(_is_pickling_error(f.exception) for f in result.failures):
            hint = ("\nEvery failure is a pickling error: on a process pool or a cluster, `fn`, its arguments "
                    "and its results must pickle; define `fn` at module level in an importable module "
                    "(not a lambda or a local function).")
        super().__init__(f"{result.summary}{hint}\nThe other results are in the `result` attribute of this "
                         "error; pass errors='return' to get them without raising.")
        self.result = result
        self.failures = result.failures


def _is_pickling_error(exc):
    # What pickle raises for lambdas, local functions and locks, by Python version.
    return isinstance(exc, pickle.PicklingError) or (isinstance(exc, (AttributeError, TypeError))
                                                     and "pickle" in str(exc))


def grid(**parameters):
    """The Cartesian product of named parameter lists, as a list of dicts.

    The order is that of nested ``for`` loops over the parameters in the
    order they are given: the last parameter varies fastest (as in
    :func:`itertools.product`). Each dict is one point; :func:`sweep` passes
    it as keyword arguments.

    Parameters
    ----------
    **parameters : iterable
        One list of values per parameter name (a string or a scalar is
        refused: wrap a single value in a list).

    Returns
    -------
    list of dict
        ``prod(len(values))`` points.

    Examples
    --------
    >>> import linpred
    >>> linpred.grid(scale=[0.5, 1.0], x0=[0, 1, 2])  # doctest: +NORMALIZE_WHITESPACE
    [{'scale': 0.5, 'x0': 0}, {'scale': 0.5, 'x0': 1}, {'scale': 0.5, 'x0': 2},
     {'scale': 1.0, 'x0': 0}, {'scale': 1.0, 'x0': 1}, {'scale': 1.0, 'x0': 2}]
    """
    if not parameters:
        raise ValueError("`grid` needs at least one named parameter list, e.g. grid(scale=[0.5, 1.0]).")
    values = {}
    for name, options in parameters.items():
        if isinstance(options, (str, bytes, Mapping)) or not isinstance(options, Iterable):
            raise TypeError(f"`{name}` must be a list of values; found {type(options).__name__} "
                            f"{reprlib.repr(options)}. Wrap a single value in a list: {name}=[value].")
        values[name] = list(options)
        if not values[name]:
            raise ValueError(f"`{name}` has no values, so the grid would be empty; give at least one value.")
    return [dict(zip(values, combination)) for combination in product(*values.values())]


def _call(fn, point):
    """``fn(**point)`` for a mapping, else ``fn(point)``: the one rule, applied in the worker."""
    return fn(**point) if isinstance(point, Mapping) else fn(point)


def _check_grid(grid_):
    if isinstance(grid_, (str, bytes)) or not isinstance(grid_, Iterable):
        raise TypeError(f"`grid` must be a sequence of points; found {type(grid_).__name__}.")
    if isinstance(grid_, Mapping):
        raise TypeError("`grid` must be a sequence of points; found a mapping. For the product of named "
                        "parameter lists use `linpred.grid(**lists)`; for one point use `[point]`.")
    points = tuple(grid_)
    if not points:
        raise ValueError("`grid` is empty: give at least one point (linpred.grid builds a product of lists).")
    for index, point in enumerate(points):
        if isinstance(point, Mapping) and not all(isinstance(key, str) for key in point):
            raise TypeError(f"`grid[{index}]` is a mapping, so it is passed as keyword arguments, and its keys "
                            f"must be strings; found keys {reprlib.repr(list(point))}.")
    return points


def _check_executor(executor):
    if executor is None or isinstance(executor, Executor):
        return
    fix = (" A Dask Client is not an Executor: pass `client.get_executor()`." if hasattr(executor, "get_executor")
           else " Pass None to run serially, or e.g. concurrent.futures.ProcessPoolExecutor().")
    raise TypeError(f"`executor` must be a concurrent.futures.Executor or None; found {type(executor).__name__}."
                    + fix)


def _check_choice(value, name, choices):
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be one of {choices}; found {type(value).__name__} {value!r}.")
    if value not in choices:
        raise ValueError(f"`{name}` must be one of {choices}; found {value!r}.")


def _show_progress(progress):
    if progress is None:  # auto: a bar on a terminal, none in CI logs or files
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not isinstance(progress, bool):
        raise TypeError(f"`progress` must be True, False or None (auto); found {type(progress).__name__}.")
    return progress


class _Collector:
    """Results by grid index, the failures, and the progress bar they advance."""

    def __init__(self, points, show):
        self.points, self.results, self.failures = points, [None] * len(points), []
        self.bar = None
        if show:
            from tqdm import tqdm  # only when a bar is drawn
            self.bar = tqdm(total=len(points), desc="sweep", unit="point", file=sys.stderr)

    def record(self, index, value, exception=None):
        self.results[index] = exception if exception is not None else value
        if exception is not None:
            text = "".join(traceback.format_exception(type(exception), exception, exception.__traceback__))
            self.failures.append(SweepFailure(index, self.points[index], exception, text))
        if self.bar is not None:
            self.bar.update(1)
            if exception is not None:
                self.bar.set_postfix(failed=len(self.failures), refresh=False)

    def close(self):
        if self.bar is not None:
            self.bar.close()
        failures = tuple(sorted(self.failures, key=lambda failure: failure.index))
        return SweepResult(self.points, tuple(self.results), failures)


def _run_serial(fn, collector):
    for index, point in enumerate(collector.points):
        try:
            value = _call(fn, point)
        except Exception as exc:  # noqa: BLE001 - the point is reported, the sweep goes on
            collector.record(index, None, exc)
        else:
            collector.record(index, value)


def _run_on(executor, fn, collector, max_in_flight):
    # A sliding window of futures: `as_completed` takes a fixed set, so `wait(FIRST_COMPLETED)` refills it.
    queue = enumerate(collector.points)
    pending = {executor.submit(_call, fn, point): index for index, point in islice(queue, max_in_flight)}
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                index = pending.pop(future)
                exception = future.exception()
                collector.record(index, None if exception is not None else future.result(), exception)
            for index, point in islice(queue, len(done)):
                pending[executor.submit(_call, fn, point)] = index
    finally:  # on an interrupt, do not leave queued work behind
        for future in pending:
            future.cancel()


def sweep(fn, grid, *, executor=None, progress=None, errors="raise", max_in_flight=1024):
    """Call `fn` at every point of `grid`, serially or on an executor; results in grid order.

    A mapping point is passed as keyword arguments, ``fn(**point)``; any
    other point is passed whole, ``fn(point)``. Every point runs even when
    some raise; the failures are then raised together or returned.

    Parameters
    ----------
    fn : callable
        The function to sweep. On a process pool or a cluster, `fn`, the
        points and the results must pickle: define `fn` at module level in
        an importable module, or use :func:`functools.partial` of one.
    grid : sequence
        The points, in order; :func:`grid` builds the product of named
        parameter lists.
    executor : concurrent.futures.Executor, optional
        Where to run the calls: None (default) runs them in this process,
        one after the other. Any executor works: ``ThreadPoolExecutor``,
        ``ProcessPoolExecutor``, or a Dask cluster through
        ``distributed.Client(...).get_executor()``.
    progress : bool, optional
        Draw a progress bar (tqdm) on standard error. None (default): only
        when standard error is a terminal, so CI logs and files stay clean.
    errors : {"raise", "return"}, optional
        What to do when some points raise, once every point has run:
        ``"raise"`` (default) raises one :class:`SweepError` listing the
        failed points, with the partial results; ``"return"`` returns them
        in the :class:`SweepResult`, each exception in place of its result.
    max_in_flight : int, optional
        Most calls submitted to `executor` and not yet collected (default
        1024): keeps memory flat on long grids while keeping a large pool
        busy. Unused when running serially.

    Returns
    -------
    SweepResult
        A sequence of the results in grid order, with ``points`` and
        ``failures``.

    Raises
    ------
    SweepError
        With ``errors="raise"``, when at least one point raised.

    Examples
    --------
    >>> import linpred
    >>> def settle(gain, x0):
    ...     return round(x0 * (1 - gain) ** 10, 6)
    >>> points = linpred.grid(gain=[0.5, 0.9], x0=[1.0, -2.0])
    >>> list(linpred.sweep(settle, points))
    [0.000977, -0.001953, 0.0, -0.0]
    >>> linpred.sweep(abs, [-1, 2, -3]).results  # a point that is not a mapping is passed whole
    (1, 2, 3)

    Failures are collected, then raised together with the partial results:

    >>> try:
    ...     linpred.sweep(lambda v: 1 / v, [1, 0, 4])
    ... except linpred.SweepError as error:
    ...     print(error.result.results[0], error.failures[0])
    1.0 grid[1] = 0: ZeroDivisionError: division by zero

    The same sweep on a pool of processes (`settle` must then live in an
    importable module):

    >>> from concurrent.futures import ProcessPoolExecutor
    >>> with ProcessPoolExecutor(2) as pool:                   # doctest: +SKIP
    ...     run = linpred.sweep(settle, points, executor=pool)
    """
    if not callable(fn):
        raise TypeError(f"`fn` must be callable; found {type(fn).__name__} {reprlib.repr(fn)}.")
    points = _check_grid(grid)
    _check_executor(executor)
    show = _show_progress(progress)
    _check_choice(errors, "errors", _ERRORS)
    max_in_flight = positive_integer(max_in_flight, "max_in_flight")
    collector = _Collector(points, show)
    try:
        if executor is None:
            _run_serial(fn, collector)
        else:
            _run_on(executor, fn, collector, max_in_flight)
    finally:
        result = collector.close()
    if errors == "raise" and not result.success:
        raise SweepError(result) from result.failures[0].exception
    return result
