"""The store of a :func:`linpred.sweep`: one SQLite file holding the grid and every finished result.

Layout (``sqlite3`` from the standard library, one file, readable by any
SQLite tool):

- ``meta(key TEXT PRIMARY KEY, value TEXT)``: ``format`` (the layout's
  version), ``fn`` (the swept function's name) and ``size`` (grid points);
- ``points(idx INTEGER PRIMARY KEY, point BLOB NOT NULL, result BLOB)``: the
  pickled grid point, and its pickled result once it has finished (NULL
  until then).

The grid is written in one transaction when the store is created, and each
result in its own transaction as it arrives, in SQLite's write-ahead log
(WAL) without a sync per result (about 0.05 ms a result, where a sync costs
milliseconds): a sweep killed at any instant (a crash, an out-of-memory kill,
a cancelled job) leaves a store that holds every result committed before,
and nothing half written; a power cut may lose the last results, never the
file. The connection holds the file's lock from open to close (exclusive
locking mode, which also keeps the write-ahead log working on network file
systems), so a second sweep on the same store is refused at once. Only
results are stored; failed points stay NULL and run again on the next call.
A store is read with :mod:`pickle`: open only stores you trust, as with any
pickle.
"""

import os
import pickle
import reprlib
import sqlite3
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["Store"]

FORMAT = "1"
_PROTOCOL = pickle.HIGHEST_PROTOCOL
#: Seconds to wait for another process that holds the store's lock.
_TIMEOUT = 2.0


def name_of(fn: Callable[..., Any]) -> str:
    """``module.qualname`` of `fn` (of the function inside a :func:`functools.partial`)."""
    while hasattr(fn, "func") and hasattr(fn, "args"):  # functools.partial and its look-alikes
        fn = fn.func
    module = getattr(fn, "__module__", None) or type(fn).__module__
    return f"{module}.{getattr(fn, '__qualname__', type(fn).__qualname__)}"


def _same(a: Any, b: Any) -> bool:
    """Whether two grid points are equal by value (arrays by shape and entries); never raises."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype.kind == b.dtype.kind and bool(np.array_equal(a, b))
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(_same(a[key], b[key]) for key in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    try:
        return type(a) is type(b) and bool(a == b)
    except Exception:  # noqa: BLE001 - an object whose == raises or is ambiguous: not the same point
        return False


def _pickled(value: object, what: str) -> bytes:
    try:
        return pickle.dumps(value, protocol=_PROTOCOL)
    except Exception as exc:  # pickling raises many types, by object and Python version: re-raised as one
        raise TypeError(f"`store` keeps every point and result pickled, but {what} does not pickle "
                        f"({type(exc).__name__}: {exc}). Return (and sweep over) data that pickles, or leave "
                        "store=None.") from exc


class Store:
    """An open sweep store at `path` for `points` swept with the function named `fn_name`.

    Creates the file with the grid, or opens it and checks that it holds
    the same grid and function; raises ValueError naming the first
    difference otherwise.
    """

    def __init__(self, path: str | os.PathLike[str], points: Sequence[Any], fn_name: str) -> None:
        try:
            self.path = os.fspath(path)
        except TypeError:
            raise TypeError(f"`store` must be a file path (str or os.PathLike); found {type(path).__name__}.") from None
        folder = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"`store` {self.path!r}: the directory {folder!r} does not exist; create it "
                                    "first or give a path in an existing directory.")
        if os.path.isdir(self.path):
            raise IsADirectoryError(f"`store` {self.path!r} is a directory; give the path of a file (e.g. "
                                    "'sweep.sqlite' inside it).")
        blobs = [_pickled(point, f"grid[{i}]") for i, point in enumerate(points)]
        try:
            # Autocommit (each statement its own transaction), and one explicit transaction that creates the
            # store whole or not at all, holding the write lock from the look at the tables to the commit.
            self.db = sqlite3.connect(self.path, timeout=_TIMEOUT, isolation_level=None)
            for pragma in ("locking_mode = EXCLUSIVE", "journal_mode = WAL", "synchronous = NORMAL"):
                self.db.execute(f"PRAGMA {pragma}")
            self.db.execute("BEGIN IMMEDIATE")
            try:
                tables = {row[0] for row in self.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
                if not tables:
                    self._create(blobs, fn_name)
                elif tables != {"meta", "points"}:
                    raise ValueError(f"`store` {self.path!r} is an SQLite file but not a linpred sweep store "
                                     f"(its tables are {sorted(tables)}); give another path.")
            except BaseException:
                self.db.execute("ROLLBACK")
                raise
            self.db.execute("COMMIT")
            self._check(points, blobs, fn_name)
        except sqlite3.OperationalError as exc:
            self.close()
            if "locked" not in str(exc):
                raise ValueError(f"`store` {self.path!r} cannot be used as a sweep store ({exc}); give the path of "
                                 "a new file or of a store a sweep wrote.") from None
            raise ValueError(f"`store` {self.path!r} is in use by another process (a sweep running on it?): "
                             "wait for it to finish, or give another path.") from None
        except sqlite3.DatabaseError as exc:
            self.close()
            raise ValueError(f"`store` {self.path!r} cannot be used as a sweep store ({exc}); give the path of a "
                             "new file or of a store a sweep wrote.") from None
        except BaseException:
            self.close()
            raise

    def _create(self, blobs: Sequence[bytes], fn_name: str) -> None:
        self.db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
        self.db.execute("CREATE TABLE points (idx INTEGER PRIMARY KEY, point BLOB NOT NULL, result BLOB)")
        self.db.executemany("INSERT INTO meta VALUES (?, ?)",
                            [("format", FORMAT), ("fn", fn_name), ("size", str(len(blobs)))])
        self.db.executemany("INSERT INTO points (idx, point) VALUES (?, ?)", enumerate(blobs))

    def _check(self, points: Sequence[Any], blobs: Sequence[bytes], fn_name: str) -> None:
        meta = dict(self.db.execute("SELECT key, value FROM meta"))
        if meta.get("format") != FORMAT:
            raise ValueError(f"`store` {self.path!r} has layout {meta.get('format')!r}, this linpred reads layout "
                             f"{FORMAT!r}; give a new path.")
        if meta.get("fn") != fn_name:
            raise ValueError(f"`store` {self.path!r} holds a sweep of {meta.get('fn')}, but `fn` is {fn_name}; "
                             "give another path for another function (or delete the file to start over).")
        stored = self.db.execute("SELECT idx, point FROM points ORDER BY idx").fetchall()
        for i, blob in enumerate(blobs):
            if i >= len(stored):
                break
            if stored[i][1] != blob and not _same(pickle.loads(stored[i][1]), points[i]):
                raise ValueError(f"`store` {self.path!r} holds another grid: grid[{i}] is "
                                 f"{reprlib.repr(points[i])} here but {reprlib.repr(pickle.loads(stored[i][1]))} in "
                                 "the store. Sweep the stored grid, give another path for this one, or delete the "
                                 "file to start over.")
        if len(stored) != len(blobs):
            i = min(len(stored), len(blobs))
            raise ValueError(f"`store` {self.path!r} holds another grid: it has {len(stored)} points and this grid "
                             f"{len(blobs)}, equal up to grid[{i - 1}]; grid[{i}] is only in "
                             f"{'the store' if len(stored) > len(blobs) else 'this grid'}. Sweep the stored grid, "
                             "give another path for this one, or delete the file to start over.")

    def finished(self) -> dict[int, Any]:
        """``{index: result}`` of every point whose result is stored."""
        rows = self.db.execute("SELECT idx, result FROM points WHERE result IS NOT NULL ORDER BY idx")
        return {index: pickle.loads(blob) for index, blob in rows}

    def put(self, index: int, value: object) -> None:
        """Store the result of point `index` in its own transaction.

        Raises TypeError if it does not pickle, OSError if the file cannot be
        written (a full disk, a lost network file system).
        """
        blob = _pickled(value, f"the result of grid[{index}]")
        try:  # one statement in autocommit mode: one atomic transaction
            self.db.execute("UPDATE points SET result = ? WHERE idx = ?", (blob, index))
        except sqlite3.Error as exc:
            raise OSError(f"`store` {self.path!r}: the result of grid[{index}] could not be written ({exc}); it "
                          "will run again on the next call with this store.") from exc

    def close(self) -> None:
        db = getattr(self, "db", None)
        if db is not None:
            db.close()
            del self.db  # closed: a second close finds no connection
