"""How many BLAS threads linpred's heavy linear algebra runs with, and how a user changes it.

The exact-loop analyses make many small and medium products and
factorizations in a loop (one per sample, per grid point, per arc of a
contour). There a second BLAS thread buys nothing and, on a machine whose
cores are shared, it fights the other processes and the other thread for
them: ``worst_case_decay`` at ``dt = 0.005`` ran twice as long with two
threads as with one on two cores. So linpred runs these loops with one BLAS
thread, through :mod:`threadpoolctl`, and leaves the library default to a
single large dense eigenvalue solve (where threads pay).

Override: ``linpred.blas.set_blas_threads(k)`` (or the environment variable
``LINPRED_BLAS_THREADS`` read at each call) uses ``k`` threads for both;
``set_blas_threads(None)`` restores the choice above.
"""

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any
from ._validation import shown

__all__ = ["blas_threads", "set_blas_threads"]

_ENVIRONMENT = "LINPRED_BLAS_THREADS"
#: The user's choice, the threadpoolctl controller (found once), the counts saved by the nested `limited` calls.
_state: dict[str, Any] = {"choice": None, "controller": None}


def set_blas_threads(threads: int | None) -> None:
    """Set the number of BLAS threads of linpred's analyses (None: linpred's own choice).

    linpred's choice is one thread inside its loops of small and medium
    linear algebra (per sample, per grid point) and the BLAS library's
    default for one large dense eigenvalue problem. A number set here (or in
    the environment variable ``LINPRED_BLAS_THREADS``; this call takes
    precedence) is used for both. Only linpred's own calls are affected.

    Parameters
    ----------
    threads : int or None
        Number of threads (>= 1), or None to restore linpred's choice.

    Examples
    --------
    >>> import linpred
    >>> linpred.blas.set_blas_threads(2)
    >>> linpred.blas.blas_threads()
    2
    >>> linpred.blas.set_blas_threads(None)
    >>> linpred.blas.blas_threads() is None  # linpred chooses (1 inside loops) unless LINPRED_BLAS_THREADS is set
    True
    """
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, int) and not hasattr(threads, "__index__"):
            raise TypeError(f"`threads` must be a positive integer or None; found {shown(threads)}.")
        threads = int(threads)
        if threads < 1:
            raise ValueError(f"`threads` must be >= 1 (or None for linpred's choice); found {threads}.")
    _state["choice"] = threads


def blas_threads() -> int | None:
    """The BLAS threads the user asked for (:func:`~linpred.blas.set_blas_threads`, then the environment), or None.

    Returns
    -------
    int or None

    Examples
    --------
    >>> import linpred
    >>> linpred.blas.set_blas_threads(1)
    >>> linpred.blas.blas_threads()
    1
    >>> linpred.blas.set_blas_threads(None)
    """
    if _state["choice"] is not None:
        return _state["choice"]
    value = os.environ.get(_ENVIRONMENT, "").strip()
    if value:
        try:
            threads = int(value)
        except ValueError:
            threads = 0
        if threads < 1:
            raise ValueError(f"The environment variable {_ENVIRONMENT} must be a positive integer; found "
                             f"{shown(value)}. Unset it for linpred's choice.")
        return threads
    return None


def _controller() -> Any:
    if _state["controller"] is None:
        from threadpoolctl import (
            ThreadpoolController,  # found once: inspecting the loaded libraries is slow
        )

        _state["controller"] = ThreadpoolController()
    return _state["controller"]


@contextmanager
def limited(kind: str = "loop") -> Iterator[None]:
    """Run the body with linpred's BLAS thread count for `kind`.

    ``"loop"``: the user's count, else one thread. ``"dense"`` (one large
    dense solve): the user's count, else the count in force when the
    outermost linpred call began (the library default, unless the caller
    limited it).
    """
    threads = blas_threads()
    saved = _state.setdefault("saved", [])
    if threads is None:
        if kind == "loop":
            threads = 1
        elif saved:
            threads = saved[0]
        else:
            yield
            return
    controller = _controller()
    if not saved:
        saved.append(max((lib.num_threads for lib in controller.lib_controllers if lib.user_api == "blas"),
                         default=1))
    else:
        saved.append(saved[0])
    try:
        with controller.limit(limits=threads, user_api="blas"):
            yield
    finally:
        saved.pop()
