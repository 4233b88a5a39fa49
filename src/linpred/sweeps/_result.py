"""The results of :func:`linpred.sweep`: the whole sweep and one failed point (the error is in linpred.errors)."""

import reprlib
from collections.abc import Sequence
from typing import Any
from concurrent.futures import BrokenExecutor
from dataclasses import dataclass

from .._result import Result

__all__ = ["SweepResult", "SweepFailure"]

_LISTED = 10  # failures spelled out in a summary; the rest are counted


@dataclass(frozen=True, eq=False, repr=False)
class SweepFailure(Result):
    """One grid point whose call raised, or was lost with a worker process that died.

    Attributes
    ----------
    index : int
        Position of the point in the grid.
    point : object
        The point, as given in the grid.
    exception : BaseException
        The exception the call raised (re-raised here from the worker); for
        a call lost when the executor broke, the executor's exception
        (e.g. :class:`~concurrent.futures.process.BrokenProcessPool`).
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
    >>> print(failure)
    grid[1] = 0: ZeroDivisionError: division by zero
    >>> "1 / v" in failure.traceback
    True
    """

    index: int
    point: object
    exception: BaseException
    traceback: str

    _repr_fields = ("index",)

    @property
    def lost(self) -> bool:
        """True when the call was lost with a broken executor (its point may never have run)."""
        return isinstance(self.exception, BrokenExecutor)

    @property
    def summary(self) -> str:
        """One line: the point and the exception."""
        head = f"grid[{self.index}] = {reprlib.repr(self.point)}: {type(self.exception).__name__}"
        return f"{head}: lost when the executor broke" if self.lost else f"{head}: {self.exception}"

    def _value(self, name: str) -> Any:
        value = getattr(self, name)
        return _comparable(value) if name == "exception" else value


@dataclass(frozen=True, eq=False, repr=False)
class SweepResult(Result, Sequence[Any]):
    """The outcome of a :func:`~linpred.sweep`: one result per grid point, in grid order.

    A sequence of the results (``len``, indexing, iteration), with the
    points, the failures and the points that never ran beside them. The
    points and the results are the caller's and `fn`'s own objects, kept
    as they are (arrays among them are not made read-only).

    Attributes
    ----------
    points : tuple
        The grid, in order.
    results : tuple
        ``results[i]`` is ``fn`` at ``points[i]``; for a failed point, the
        exception it raised; None for a point that never ran.
    failures : tuple of SweepFailure
        The failed points, in grid order (empty when every call returned).
    not_run : tuple of int
        Indices of the points that never ran because the sweep stopped
        early (`stopped` says why); run the sweep again with a working
        executor (and the same `store`) to compute them.
    stopped : str
        Why the sweep stopped before every point ran; ``""`` when it did not.
    stored : tuple of int
        Indices of the points whose results were read from the store
        rather than computed by this call.

    Examples
    --------
    >>> import linpred
    >>> run = linpred.sweep(pow, [(2, 3)], errors="return")  # a tuple is passed whole: pow((2, 3)) fails
    >>> run.success, len(run.failures)
    (False, 1)
    >>> run = linpred.sweep(pow, linpred.grid(base=[2, 3], exp=[1, 2]))
    >>> list(run)
    [2, 4, 3, 9]
    >>> print(run)
    4 points, all succeeded.
    """

    points: tuple[Any, ...]
    results: tuple[Any, ...]
    failures: tuple[SweepFailure, ...]
    not_run: tuple[int, ...] = ()
    stopped: str = ""
    stored: tuple[int, ...] = ()

    @property
    def success(self) -> bool:
        """True when every point ran and none failed."""
        return not self.failures and not self.not_run

    @property
    def summary(self) -> str:
        """A few lines in words: how many points ran, which failed, which never ran."""
        reused = f" ({len(self.stored)} read from the store)" if self.stored else ""
        if self.success:
            return f"{len(self)} points, all succeeded{reused}."
        lost = sum(failure.lost for failure in self.failures)
        counts = [f"{len(self.failures)} failed" + (f" ({lost} lost with the executor)" if lost else "")
                  ] if self.failures else []
        counts += [f"{len(self.not_run)} never ran"] if self.not_run else []
        lines = [f"{len(self)} points{reused}, " + ", ".join(counts) + ":"]
        lines += [f"  {failure}" for failure in self.failures[:_LISTED]]
        if len(self.failures) > _LISTED:
            lines.append(f"  ... and {len(self.failures) - _LISTED} more (see .failures)")
        if self.not_run:
            lines.append(f"  never ran: {_indices(self.not_run)} (see .not_run)")
        if self.stopped:
            lines.append(f"  The sweep stopped early: {self.stopped}.")
        return "\n".join(lines)

    def __post_init__(self) -> None:
        pass  # unlike other results, nothing to freeze: the points and results belong to the caller and `fn`

    def _value(self, name: str) -> Any:
        value = getattr(self, name)
        return tuple(map(_comparable, value)) if name == "results" else value

    def __len__(self) -> int:
        return len(self.results)

    def __getitem__(self, index: Any) -> Any:
        return self.results[index]

    def __repr__(self) -> str:
        never = f", {len(self.not_run)} not run" if self.not_run else ""
        return f"SweepResult({len(self)} points, {len(self.failures)} failed{never})"


def _comparable(value: object) -> object:
    """`value`, or for an exception (which compares by identity) its type and arguments."""
    return (type(value).__qualname__, value.args) if isinstance(value, BaseException) else value


def _indices(indices: Sequence[int]) -> str:
    """``grid[3], grid[4], ...`` for the first few indices of a list."""
    shown = ", ".join(f"grid[{i}]" for i in indices[:_LISTED])
    return shown + (f" and {len(indices) - _LISTED} more" if len(indices) > _LISTED else "")
