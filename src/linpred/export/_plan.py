"""What the generated C reads and stores: the kernel's nonzero pattern, the ring buffers, the rounding bound.

A linear sampled law is ``u_k = W [x_k; u_{k-1}; ...; u_{k-L}]`` (the
:class:`~linpred.loop.history.Layout` order). Row ``i`` of ``W`` reads the
state and, per channel ``j``, a band of lags: a predictor's channel ``i``
reads channel ``j``'s inputs still in the pipe over ``[0, D_i]``, the lags
``d_j - min(d_i, d_j) + 1 .. d_j`` in the discrete law. The code stores one
*segment* per (row, source): the weights from the first to the last nonzero
entry, so the structural zeros outside the band are neither stored nor
multiplied. Channel ``j`` keeps exactly its deepest lag read, ``N_j``, in a
ring buffer; a channel with zero delay, or one that no row reads, keeps
nothing.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

from ..loop.history import Layout

#: Per precision: the NumPy type and the unit roundoff ``u = eps / 2``.
PRECISIONS: dict[str, tuple[DTypeLike, float]] = {
    "double": (np.float64, np.finfo(np.float64).eps / 2),
    "float": (np.float32, np.finfo(np.float32).eps / 2),
}


@dataclass(frozen=True)
class Segment:
    """Weights ``count`` entries long for output `row`, read from `source` starting at `first`.

    `source` is None for the state (then `first` indexes the state's `part`:
    ``x``, or one of the arrays a controller with a state of its own reads)
    or a channel (then `first` is the lag of the first weight,
    ``u_{k-first}``); `offset` is the position of the first weight in the
    stored weight array.
    """

    row: int
    source: int | None
    first: int
    count: int
    offset: int
    part: int = 0


@dataclass(frozen=True)
class Plan:
    """The structure of the generated code (see the module documentation)."""

    n: int
    m: int
    length: int
    segments: tuple[Segment, ...]
    weights: NDArray[np.float64]
    depths: NDArray[np.int_]
    offsets: NDArray[np.int_]
    rows: int  # outputs of the kernel: m for a law; more when several maps share the rings (an observer)

    @property
    def held(self) -> int:
        """Past inputs kept, all channels."""
        return int(self.depths.sum())

    @property
    def rings(self) -> tuple[int, ...]:
        """Channels that keep a ring buffer, in the user's order."""
        return tuple(int(j) for j in np.flatnonzero(self.depths))

    @property
    def terms(self) -> NDArray[np.int_]:
        """Number of products in each output's sum, shape (rows,)."""
        terms = np.zeros(self.rows, dtype=int)
        for segment in self.segments:
            terms[segment.row] += segment.count
        return terms

    @property
    def flops(self) -> int:
        """Floating-point operations per step: one multiply and one add per stored weight."""
        return 2 * int(self.weights.size)

    def state_bytes(self, real_size: int, leading: int = 0) -> int:
        """``sizeof`` of the generated state struct on an ABI with a 4-byte ``unsigned int`` (padding included).

        `leading` reals come before the rings (a controller's own state ``xi``).
        """
        if not self.held + leading:
            return 1  # a struct holding one unsigned char: C has no empty struct
        size = real_size * (leading + self.held) + 4 * len(self.rings)
        align = max(real_size, 4) if self.rings else real_size
        return -(-size // align) * align


def _band(values: NDArray[np.float64]) -> tuple[int, int] | None:
    """``(first, count)`` of the entries from the first to the last nonzero of `values`; None if all are zero."""
    nonzero = np.flatnonzero(values)
    if nonzero.size == 0:
        return None
    return int(nonzero[0]), int(nonzero[-1] - nonzero[0] + 1)


def plan(kernel: NDArray[np.float64], n: int, m: int, length: int, parts: tuple[int, ...] | None = None) -> Plan:
    """The :class:`Plan` of the kernel ``W`` of shape (rows, n + L m): a law's (rows = m), or maps stacked.

    `parts` splits the ``n`` state columns into arrays read apart (their
    widths, summing to ``n``; default one array): a zero block of one part
    is then skipped like a zero lag.
    """
    widths = (n,) if parts is None else parts
    assert sum(widths) == n, "the parts cover the state columns"
    starts = np.concatenate([[0], np.cumsum(widths)]).astype(int)
    layout = Layout(n, m, length)
    history = layout.history_block(kernel)  # [row, channel, lag - 1]
    read = np.any(history != 0, axis=0)
    depths = np.array([np.flatnonzero(read[j]).max() + 1 if read[j].any() else 0 for j in range(m)], dtype=int)
    offsets = np.concatenate([[0], np.cumsum(depths)[:-1]]).astype(int)
    segments: list[Segment] = []
    weights: list[float] = []
    for i in range(kernel.shape[0]):
        sources: list[tuple[int | None, int, NDArray[np.float64]]] = [
            (None, part, kernel[i, starts[part]:starts[part + 1]]) for part in range(len(widths))]
        sources += [(j, 0, history[i, j, :depths[j]]) for j in range(m)]
        for source, part, values in sources:
            band = _band(values)
            if band is None:
                continue
            first, count = band
            segments.append(Segment(i, source, first if source is None else first + 1, count, len(weights), part))
            weights.extend(values[first:first + count])
    return Plan(n, m, length, tuple(segments), np.array(weights, dtype=float), depths, offsets, kernel.shape[0])


def gamma(count: int, unit: float) -> float:
    """Higham's ``gamma_k = k u / (1 - k u)``: the relative error of a sum of `count` rounded products.

    Infinite when ``k u >= 1``.
    """
    product = count * unit
    return product / (1 - product) if product < 1 else np.inf


def rounding_bound(kernel: NDArray[np.float64], layout_plan: Plan, construction: ArrayLike,
                   dtype: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per output, ``beta_i``: the code's ``|u_i - u_i^exact| <= beta_i ||[x_k; u_{k-1}; ...]||_inf``.

    ``beta_i = c_i + gamma_{w_i + r}(u) ||W_i||_1``: `construction` ``c_i``
    is the error of the double-precision kernel itself (from the conditioning
    analysis of the controller), and the rest is the evaluation in the
    chosen precision (unit roundoff ``u``) of ``w_i`` products, with ``r = 2``
    further roundings in single precision (each weight stored as a float, each
    state entry given as one) and ``r = 0`` in double. A kernel entry beyond
    the precision's range makes the bound infinite. Underflow is not counted
    (at most ``1.4e-45`` per product in single precision).

    Returns
    -------
    bound : numpy.ndarray, shape (m,)
    norms : numpy.ndarray, shape (m,)
        ``||W_i||_1``, the kernel's own size: the largest ``|u_i|`` per unit ``||z||_inf``.
    """
    real, unit = PRECISIONS[dtype]
    extra = 2 if dtype == "float" else 0
    norms = np.abs(kernel).sum(axis=1)
    evaluation = np.array([gamma(w + extra, unit) for w in layout_plan.terms]) * norms
    bound = np.asarray(construction, dtype=float) + evaluation
    with np.errstate(over="ignore"):  # an entry beyond the range rounds to infinity: that is the finding
        overflow = np.any(np.isinf(kernel.astype(real)), axis=1)
    return np.where(overflow, np.inf, bound), norms


def next_state_bound(terms: NDArray[np.int_], size: NDArray[np.float64], feed: NDArray[np.float64],
                     beta: NDArray[np.float64], norm_u: NDArray[np.float64], construction: ArrayLike,
                     dtype: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per entry of a controller's next state, ``eta_i``: its rounding per unit of the data, and the map's size.

    The next state is a sum of `terms` products over the data (of size
    `size`, ``||.||_1`` of its row) plus ``F u_k``, the input just computed
    (``||F_i||_1`` = `feed`), which is itself within ``beta ||z||_inf`` of
    the exact one and at most ``(max ||W_u,j||_1 + max beta) ||z||_inf``::

        eta_i = c_i + gamma_{t_i + r}(u) (size_i + feed_i reach) + feed_i max_j beta_j

    (`construction` ``c_i`` and ``r`` as in :func:`rounding_bound`).

    Returns
    -------
    bound : numpy.ndarray
    norms : numpy.ndarray
        ``size_i + feed_i max_j ||W_u,j||_1``.
    """
    _, unit = PRECISIONS[dtype]
    extra = 2 if dtype == "float" else 0
    reach = norm_u.max() + beta.max()  # |u_k| as computed, per unit ||z_k||_inf
    eta = np.asarray(construction, dtype=float) + np.array(
        [gamma(t + extra, unit) for t in terms]) * (size + feed * reach) + feed * beta.max()
    return eta, size + feed * norm_u.max()
