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

Nothing is lost:

- A point whose call raises (``SystemExit`` included) does not stop the
  sweep: every point runs, then the failures are raised together as one
  :class:`~linpred.errors.SweepError` (the default, ``errors="raise"``) or handed back in the
  :class:`~linpred.results.SweepResult` (``errors="return"``), each with its index, point and
  traceback. The same holds serially and on every executor.
- An executor that breaks (a worker process dies: a crash, an
  out-of-memory kill, ``os._exit`` in ``fn``) ends the sweep early, never
  with a raw ``BrokenProcessPool``: the finished results are kept, the calls
  lost with the worker are failures, and the points never submitted are
  listed in ``not_run``.
- With ``store=path`` every finished result is written to an SQLite file as
  it arrives; calling :func:`sweep` again with the same store and grid runs
  only the points without a result and returns the whole sweep.
- ``KeyboardInterrupt`` (Ctrl-C) stops the sweep at once, serially or not:
  queued calls are cancelled, and the results finished so far are in the
  store.

On an executor at most ``max_in_flight`` calls are submitted at any time,
and each result is collected as soon as it completes, so a long grid does
not queue all its pickled points at once.
"""

import reprlib
import sys
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, CancelledError, Executor, Future, wait
from itertools import islice, product
from os import PathLike
from typing import Any

from ..errors import SweepError
from ._result import SweepFailure, SweepResult
from ._store import Store, name_of
from .._validation import positive_integer, show_progress, shown

__all__ = ["sweep", "grid"]

_ERRORS = ("raise", "return")
#: What a broken executor usually means, said once in the summary.
_BROKEN = ("the executor broke ({}), most likely because a worker process died (a crash, an out-of-memory kill, "
           "os._exit or a signal); the calls in flight were lost with it")


def grid(**parameters: Iterable[Any]) -> list[dict[str, Any]]:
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
    values: dict[str, list[Any]] = {}
    for name, options in parameters.items():
        if isinstance(options, (str, bytes, Mapping)) or not isinstance(options, Iterable):
            raise TypeError(f"`{name}` must be a list of values; found {type(options).__name__} "
                            f"{reprlib.repr(options)}. Wrap a single value in a list: {name}=[value].")
        values[name] = list(options)
        if not values[name]:
            raise ValueError(f"`{name}` has no values, so the grid would be empty; give at least one value.")
    return [dict(zip(values, combination)) for combination in product(*values.values())]


def _call(fn: Callable[..., Any], point: Any) -> Any:
    """``fn(**point)`` for a mapping, else ``fn(point)``: the one rule, applied in the worker."""
    return fn(**point) if isinstance(point, Mapping) else fn(point)


def _check_grid(grid_: object) -> tuple[Any, ...]:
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


def _check_executor(executor: object) -> None:
    if executor is None or isinstance(executor, Executor):
        return
    fix = (" A Dask Client is not an Executor: pass `client.get_executor()`." if hasattr(executor, "get_executor")
           else " Pass None to run serially, or e.g. concurrent.futures.ProcessPoolExecutor().")
    raise TypeError(f"`executor` must be a concurrent.futures.Executor or None; found {type(executor).__name__}."
                    + fix)


def _check_choice(value: object, name: str, choices: tuple[str, ...]) -> None:
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be one of {choices}; found {type(value).__name__} {shown(value)}.")
    if value not in choices:
        raise ValueError(f"`{name}` must be one of {choices}; found {shown(value)}.")


class _Collector:
    """Results by grid index, the failures, the points never run, the store and the progress bar they advance."""

    def __init__(self, points: tuple[Any, ...], show: bool, store: Store | None) -> None:
        self.points = points
        self.results: list[Any] = [None] * len(points)
        self.failures: list[SweepFailure] = []
        self.store, self.stopped = store, ""
        self.not_run: list[int] = []
        done = store.finished() if store is not None else {}
        for index, value in done.items():
            self.results[index] = value
        self.stored = tuple(sorted(done))
        self.todo = [(index, point) for index, point in enumerate(points) if index not in done]
        self.bar: Any = None  # a tqdm bar when shown
        if show:
            from tqdm import tqdm  # only when a bar is drawn
            self.bar = tqdm(total=len(points), initial=len(done), desc="sweep", unit="point", file=sys.stderr)

    def record(self, index: int, value: object, exception: BaseException | None = None) -> None:
        if exception is None and self.store is not None:
            try:
                self.store.put(index, value)
            except (TypeError, OSError) as exc:  # the result does not pickle, or the file cannot be written
                value, exception = None, exc
        self.results[index] = exception if exception is not None else value
        if exception is not None:
            text = "".join(traceback.format_exception(type(exception), exception, exception.__traceback__))
            self.failures.append(SweepFailure(index, self.points[index], exception, text))
        if self.bar is not None:
            self.bar.update(1)
            if exception is not None:
                self.bar.set_postfix(failed=len(self.failures), refresh=False)

    def stop(self, why: str, left: Iterable[tuple[int, Any]]) -> None:
        """The sweep stops early for the reason `why`; the points `left` ((index, point) pairs) never ran."""
        self.stopped = self.stopped or why
        self.not_run += [index for index, _ in left]

    def close(self) -> SweepResult:
        if self.bar is not None:
            self.bar.close()
        if self.store is not None:
            self.store.close()
        failures = tuple(sorted(self.failures, key=lambda failure: failure.index))
        return SweepResult(self.points, tuple(self.results), failures, tuple(sorted(self.not_run)), self.stopped,
                           self.stored)


def _run_serial(fn: Callable[..., Any], collector: _Collector) -> None:
    for index, point in collector.todo:
        try:
            value = _call(fn, point)
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - as on every executor: the point fails, the sweep goes on
            collector.record(index, None, exc)
        else:
            collector.record(index, value)


def _run_on(executor: Executor, fn: Callable[..., Any], collector: _Collector, max_in_flight: int) -> None:
    # A sliding window of futures: `as_completed` takes a fixed set, so `wait(FIRST_COMPLETED)` refills it.
    queue: Iterator[tuple[int, Any]] = iter(collector.todo)
    pending: dict[Future[Any], int] = {}

    def submit(count: int) -> None:
        for index, point in islice(queue, count):
            try:
                pending[executor.submit(_call, fn, point)] = index
            except BrokenExecutor as exc:
                return collector.stop(_BROKEN.format(f"{type(exc).__name__}: {exc}"), [(index, point), *queue])
            except Exception as exc:  # noqa: BLE001 - this point could not be submitted (e.g. it does not pickle)
                collector.record(index, None, exc)

    submit(max_in_flight)
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                index = pending.pop(future)
                try:
                    exception = future.exception()
                except CancelledError as exc:  # cancelled by someone else: a failure of this point, not a crash
                    exception = exc
                if isinstance(exception, KeyboardInterrupt):  # Ctrl-C reached a worker too: stop, as serially
                    raise exception
                if isinstance(exception, BrokenExecutor):
                    collector.stop(_BROKEN.format(f"{type(exception).__name__}: {exception}"), list(queue))
                collector.record(index, None if exception is not None else future.result(), exception)
            submit(len(done))
    finally:  # on an interrupt, do not leave queued work behind
        for future in pending:
            future.cancel()


def sweep(fn: Callable[..., Any], grid: Iterable[Any], *, executor: Executor | None = None,
          progress: bool | None = None, errors: str = "raise", max_in_flight: int = 1024,
          store: str | PathLike[str] | None = None) -> SweepResult:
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
        What to do when some points failed or never ran, once the sweep is
        over: ``"raise"`` (default) raises one :class:`~linpred.errors.SweepError` listing
        them, with the partial results; ``"return"`` returns them in the
        :class:`~linpred.results.SweepResult`, each exception in place of its result.
    max_in_flight : int, optional
        Most calls submitted to `executor` and not yet collected (default
        1024): keeps memory flat on long grids while keeping a large pool
        busy. Unused when running serially.
    store : str or os.PathLike, optional
        An SQLite file that keeps the sweep: created with the grid on the
        first call, each result written (pickled, in its own transaction)
        as soon as it arrives. A later call with the same store and grid
        reads the stored results back and runs only the other points (those
        that failed, were lost or never ran), so a sweep that was
        interrupted, or whose pool broke, resumes where it stopped. A grid
        or a function (by name) other than the stored one is refused.
        Results must pickle; open only stores you trust.

    Returns
    -------
    SweepResult
        A sequence of the results in grid order, with ``points``,
        ``failures``, ``not_run`` and ``stored``.

    Raises
    ------
    SweepError
        With ``errors="raise"``, when at least one point failed or never ran.
    ValueError
        If `store` holds another grid (the message names the first
        difference) or a sweep of another function.
    KeyboardInterrupt
        Passed on at once (queued calls are cancelled; finished results are
        in the store).

    Notes
    -----
    A ``SystemExit`` raised by `fn` is a failure of its point, serially as
    on every executor (thread and process pools catch it in their workers):
    a call of ``sys.exit`` inside a swept function is a problem at that
    point, not a request to stop the sweep. Stop a sweep with Ctrl-C.

    When a worker process dies, a process pool breaks: every call still in
    flight fails with ``BrokenProcessPool`` (one of them, or something
    outside, killed the worker; the pool cannot say which), the sweep
    submits nothing more, and the points not submitted yet are listed in
    ``not_run``. Nothing is raised from the pool itself.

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
    ... except linpred.errors.SweepError as error:
    ...     print(error.result.results[0], error.failures[0])
    1.0 grid[1] = 0: ZeroDivisionError: division by zero

    A store keeps every finished result; a second call runs only what is
    missing:

    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "settle.sqlite")
    >>> first = linpred.sweep(settle, points[:2] + [{"gain": 0.5}] + points[3:], store=path, errors="return")
    >>> len(first.failures)  # settle() missing x0: the point is not stored
    1
    >>> again = linpred.sweep(settle, points[:2] + [{"gain": 0.5}] + points[3:], store=path, errors="return")
    >>> again.stored, [f.index for f in again.failures]
    ((0, 1, 3), [2])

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
    show = show_progress(progress)
    _check_choice(errors, "errors", _ERRORS)
    max_in_flight = positive_integer(max_in_flight, "max_in_flight")
    opened = None if store is None else Store(store, points, name_of(fn))
    collector = _Collector(points, show, opened)
    try:
        if executor is None:
            _run_serial(fn, collector)
        else:
            _run_on(executor, fn, collector, max_in_flight)
    finally:
        result = collector.close()
    if errors == "raise" and not result.success:
        cause = result.failures[0].exception if result.failures else None
        raise SweepError(result) from cause
    return result
