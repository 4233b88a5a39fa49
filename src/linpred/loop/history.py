"""The layout of the sampled data and the ring buffer of held inputs that holds it.

Every sampled computation in linpred reads one vector,

    [x_k; u_{k-1}; u_{k-2}; ...; u_{k-L}]        (lag-major, newest first),

whose entry ``n + (l - 1) m + j`` is ``u_{k-l}[j]``: the linear kernels, the
sampled plant, the replay of predictions, the nonlinear predictor's held
inputs. :class:`Layout` owns that indexing. Arrays of held inputs are in
**lag order** everywhere, shape ``(m, L)`` with column ``l - 1`` holding
``u_{k-l}`` (channels first, as time series are ``(signal, time)``):
:meth:`InputHistory.window`, :meth:`InputHistory.fill`,
``SimulationResult.u_past`` and an array ``u_history`` given to
:func:`~linpred.simulate`.
"""

import numbers
from collections.abc import Callable
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_integer, real_array, shown

__all__ = ["Layout", "InputHistory", "initial_history"]


class Layout:
    """Positions in the data vector ``[x_k; u_{k-1}; ...; u_{k-L}]``.

    Parameters
    ----------
    n : int
        Length of the state slot in front (0 for none).
    m : int
        Number of input channels.
    length : int
        Number of lags ``L``.

    Attributes
    ----------
    n, m, length : int
    width : int
        ``n + L m``, the length of the data vector.

    Examples
    --------
    >>> from linpred.loop.history import Layout
    >>> layout = Layout(n=2, m=3, length=4)
    >>> layout.width, layout.column(1, 0), layout.column(2, 1)
    (14, 2, 6)
    """

    def __init__(self, n: int, m: int, length: int) -> None:
        self.n, self.m, self.length = int(n), int(m), int(length)
        self.width = self.n + self.length * self.m

    @classmethod
    def held_inputs(cls, m: int, length: int) -> "Layout":
        """The layout of ``[u_k; u_{k-1}; ...; u_{k-L}]``: the slot in front holds ``u_k``, so lag 0 is valid.

        The nonlinear integrator and the switching schedule address held
        samples in this list: entry ``l m + j`` is ``u_{k-l}[j]``.

        Parameters
        ----------
        m : int
            Number of input channels.
        length : int
            Number of lags ``L`` behind ``u_k``.

        Returns
        -------
        Layout

        Examples
        --------
        >>> from linpred.loop.history import Layout
        >>> Layout.held_inputs(m=2, length=3).column(0, 1), Layout.held_inputs(2, 3).column(2, 0)
        (1, 4)
        """
        return cls(m, m, length)

    @overload
    def column(self, lag: int, channel: int) -> int: ...

    @overload
    def column(self, lag: ArrayLike, channel: ArrayLike) -> NDArray[np.int_]: ...

    def column(self, lag: Any, channel: Any) -> Any:
        """Entry of ``u_{k-lag}[channel]`` (``1 <= lag <= L``); works elementwise on integer arrays."""
        return self.n + (lag - 1) * self.m + channel

    @overload
    def lag_channel(self, column: int) -> tuple[int, int]: ...

    @overload
    def lag_channel(self, column: ArrayLike) -> tuple[NDArray[np.int_], NDArray[np.int_]]: ...

    def lag_channel(self, column: Any) -> Any:
        """``(lag, channel)`` of a history entry: the inverse of :meth:`column`."""
        lag, channel = divmod(column - self.n, self.m)
        return lag + 1, channel

    def history_block(self, matrix: ArrayLike) -> NDArray[Any]:
        """The history columns of `matrix` (..., width) as a view of shape (..., m, L) in lag order."""
        matrix = np.asarray(matrix)
        block = matrix[..., self.n:self.width].reshape(matrix.shape[:-1] + (self.length, self.m))
        return np.swapaxes(block, -1, -2)

    def __repr__(self) -> str:
        return f"Layout(n={self.n}, m={self.m}, length={self.length})"


class InputHistory:
    """The last `length` held inputs ``u_{k-1}, ..., u_{k-length}``, laid out as in :ref:`theory-conventions`.

    Each stored vector is an input computed at a sample and held for one
    sample period (zero-order hold), in the user's channel order. Storage is
    doubled (every sample is written twice, ``length`` entries apart), so
    that the window is always one contiguous block: a push writes two rows
    and moves no data, and the memory is the data itself,
    ``8 (state_size + 2 length m)`` bytes.

    The buffer keeps room for a state vector just before the window, so that
    a linear controller evaluates ``kernel @ [x_k; u_{k-1}; ...; u_{k-L}]`` as
    one matrix-vector product on :meth:`stacked` without copying the history.

    Parameters
    ----------
    m : int
        Number of input channels.
    length : int
        Number of past samples kept.
    state_size : int, optional
        Length of the state slot used by :meth:`stacked` (0: no slot).
    traces : int, optional
        Number of trajectories held side by side (a trailing batch axis):
        inputs are then ``(m, traces)``, states ``(n, traces)`` and windows
        ``(m, traces, length)``. Default: one, without the axis.

    Examples
    --------
    >>> from linpred.loop import InputHistory
    >>> h = InputHistory(m=2, length=3)
    >>> h.push([1.0, 10.0]); h.push([2.0, 20.0])
    >>> h.window()                       # column l - 1 holds u_{k-l}
    array([[ 2.,  1.,  0.],
           [20., 10.,  0.]])
    >>> h.lag(2)
    array([ 1., 10.])
    """

    def __init__(self, m: int, length: int, *, state_size: int = 0, traces: int | None = None) -> None:
        m, length = positive_integer(m, "m"), positive_integer(length, "length", allow_zero=True)
        state_size = positive_integer(state_size, "state_size", allow_zero=True)
        traces = None if traces is None else positive_integer(traces, "traces")
        self.layout = Layout(state_size, m, length)
        self.m, self.length, self.state_size = self.layout.m, self.layout.length, self.layout.n
        self.traces: int | None = traces
        m, L, s = self.m, self.length, self.state_size
        batch: tuple[int, ...] = () if traces is None else (traces,)
        self._flat = np.zeros((s + 2 * L * m,) + batch)
        self._rows = self._flat[s:].reshape((2, L, m) + batch)  # row p and its mirror p + L
        self._position = 0
        self._shape = (m,) + batch

    def push(self, u: ArrayLike) -> None:
        """Append the newest input ``u_k``; the oldest one drops out.

        Parameters
        ----------
        u : array_like, shape (m,) or (m, traces)
            The input just computed.
        """
        if getattr(u, "shape", None) != self._shape and np.shape(u) != self._shape:  # arrays: no conversion
            raise ValueError(f"`u` must have shape {self._shape} (one entry per channel"
                             + ("" if self.traces is None else ", per trace") + f"); found {np.shape(u)}.")
        if self.length:
            p = self._position - 1 if self._position else self.length - 1
            self._position = p
            self._rows[:, p] = u

    def window(self) -> NDArray[np.float64]:
        """The stored inputs in lag order: ``[..., l - 1]`` is ``u_{k-l}``.

        Returns
        -------
        numpy.ndarray, shape (m, length) or (m, traces, length)
            A view of the buffer (valid until the next push).
        """
        return np.moveaxis(self.vector().reshape((self.length, self.m) + self._flat.shape[1:]), 0, -1)

    def vector(self) -> NDArray[np.float64]:
        """The stored inputs as one vector in the layout order ``[u_{k-1}; u_{k-2}; ...]``.

        Returns
        -------
        numpy.ndarray, shape (length m,) or (length m, traces)
            A view of the buffer (valid until the next push).
        """
        start = self.state_size + self._position * self.m
        return self._flat[start:start + self.length * self.m]

    def lag(self, lag: int) -> NDArray[np.float64]:
        """The input held ``lag`` samples ago, ``u_{k-lag}``.

        Parameters
        ----------
        lag : int
            ``1 <= lag <= length``.

        Returns
        -------
        numpy.ndarray, shape (m,) or (m, traces)
            A copy.
        """
        if isinstance(lag, (bool, np.bool_)) or not isinstance(lag, numbers.Integral):
            raise TypeError(f"`lag` must be an integer in [1, {self.length}]; found {shown(lag)} of type "
                            f"{type(lag).__name__}.")
        if not 1 <= lag <= self.length:
            raise IndexError(f"`lag` must be in [1, {self.length}]; found {lag}.")
        return self.window()[..., lag - 1].copy()

    def stacked(self, x: ArrayLike) -> NDArray[np.float64]:
        """The vector ``[x; u_{k-1}; ...; u_{k-L}]``: `x` is written into the state slot, the history is not copied.

        Parameters
        ----------
        x : array_like, shape (state_size,) or (state_size, traces)
            The state.

        Returns
        -------
        numpy.ndarray, shape (state_size + length m,) or (..., traces)
            A view of the buffer, valid until the next push.
        """
        start = self._position * self.m
        view = self._flat[start:start + self.layout.width]
        view[:self.state_size] = x
        return view

    def fill(self, past: ArrayLike) -> None:
        """Load held inputs from before the first sample.

        Parameters
        ----------
        past : array_like, shape (m, length) or (m, traces, length)
            Lag order: ``[..., l - 1]`` is ``u_{-l}``, held on ``[-l dt, -(l - 1) dt)``.
            With traces, an ``(m, length)`` array is shared by all of them.
        """
        past = _samples(past)
        shapes = [(self.m, self.length)] + ([] if self.traces is None else [(self.m, self.traces, self.length)])
        if past.shape not in shapes:
            raise ValueError(f"`past` must have shape {' or '.join(map(str, shapes))}; found {past.shape}.")
        self._position = 0
        if past.ndim == 3:
            self._rows[:] = np.moveaxis(past, -1, 0)
        else:
            self._rows[:] = past.T[(...,) + (None,) * (self._flat.ndim - 1)]

    @classmethod
    def from_samples(cls, past: ArrayLike, *, state_size: int = 0, traces: int | None = None) -> "InputHistory":
        """A buffer holding the samples `past` in lag order (see :meth:`fill`).

        Parameters
        ----------
        past : array_like, shape (m, length) or (m, traces, length)
            ``[..., l - 1]`` is ``u_{-l}``.
        state_size : int, optional
            Length of the state slot (see the class documentation).
        traces : int, optional
            Number of trajectories; default: that of `past` (none for 2-D).

        Returns
        -------
        InputHistory

        Examples
        --------
        >>> from linpred.loop import InputHistory
        >>> InputHistory.from_samples([[3.0, 2.0, 1.0]]).lag(1)
        array([3.])
        """
        past = _samples(past)
        if traces is None and past.ndim == 3:
            traces = past.shape[1]
        history = cls(past.shape[0], past.shape[-1], state_size=state_size, traces=traces)
        history.fill(past)
        return history

    def __repr__(self):
        traces = "" if self.traces is None else f", traces={self.traces}"
        return f"InputHistory(m={self.m}, length={self.length}{traces})"


def _samples(past: ArrayLike) -> NDArray[np.float64]:
    """`past` as a finite float array of 2 or 3 dimensions, or a clear error (ragged, complex, NaN, 1-D)."""
    try:
        ndim = np.ndim(past)
    except ValueError:  # ragged nesting: reported by the array check
        ndim = 2
    return real_array(past, "past", (None,) * ndim if ndim in (2, 3) else (None, None),
                      fix="Give held inputs as an (m, length) array in lag order, or (m, traces, length).")


def initial_history(u_history: Any, m: int, dt: float, length: int, traces: int | None = None) -> NDArray[np.float64]:
    """Held input samples before ``t = 0``, shape ``(m, length)`` in lag order.

    Parameters
    ----------
    u_history : None, array_like of shape (m, L) or (m, B, L), or sequence of length m
        An array: the held samples, ``[..., l - 1]`` is ``u_{-l}`` (a 3-D
        array holds one history per trace); lags beyond ``L`` (up to
        `length`) are zero. A sequence: per channel a
        constant, or a callable ``theta -> U_i(theta)``, sampled at
        ``theta = -l dt`` (``l = 1..length``) and held for one sample, as the
        controller would have produced it. None means zero history.
    m : int
        Number of channels.
    dt : float
        Sample period.
    length : int
        Number of past samples.
    traces : int, optional
        The batch size ``B`` of a batch run: a 3-D `u_history` must have it.
        Without it, a 3-D array is refused.

    Returns
    -------
    numpy.ndarray, shape (m, length) or (m, B, length)
        ``[..., l - 1]`` is ``u_{-l}``, held on ``[-l dt, -(l - 1) dt)``.
    """
    past = np.zeros((m, length))
    if u_history is None:
        return past
    if _is_array(u_history):
        return _history_array(u_history, m, past, traces)
    if callable(u_history) or np.ndim(u_history) != 1 or len(u_history) != m:
        found = "a callable" if callable(u_history) else f"shape {np.shape(u_history)}"
        raise ValueError(f"`u_history` must hold one entry per input channel, {m} in all; found {found}. "
                         "Give a list with a constant or a callable theta -> U_i(theta) per channel, "
                         f"or an ({m}, L) array of held samples in lag order.")
    lags = np.arange(1, length + 1)
    for i, entry in enumerate(u_history):
        if callable(entry):
            for column, lag in enumerate(lags):
                past[i, column] = _sample(entry, -lag * dt, i)
        else:
            past[i] = _number(entry, f"u_history[{i}]", f"a number or a callable theta -> U_{i}(theta)")
    if not np.all(np.isfinite(past)):
        i, column = np.argwhere(~np.isfinite(past))[0]
        raise ValueError(f"`u_history[{i}]` must be finite; found {past[i, column]} at theta={-lags[column] * dt:g}.")
    return past


def _is_array(u_history: Any) -> bool:
    """Whether `u_history` is a 2-D array of samples rather than a list of per-channel entries."""
    if callable(u_history) or any(callable(entry) for entry in np.atleast_1d(np.asarray(u_history, dtype=object))):
        return False
    try:
        return np.ndim(u_history) in (2, 3)
    except ValueError:  # ragged nesting: reported by the array check
        return True


def _history_array(u_history: ArrayLike, m: int, past: NDArray[np.float64],
                   traces: int | None) -> NDArray[np.float64]:
    if traces is None:
        samples = real_array(u_history, "u_history", (m, None),
                             fix=f"An array history has one row per channel ({m}) and one column per lag; one "
                                 "history per trace (m, B, L) needs x0 of shape (n, B).")
    else:
        samples = real_array(u_history, "u_history", (m, traces, None) if np.ndim(u_history) == 3 else (m, None),
                             fix=f"A history per trace is an (m, B, L) array: {m} channels, B = {traces} traces as "
                                 "in x0, one column per lag; or (m, L) for one history for all.")
    lags, length = samples.shape[-1], past.shape[1]
    if lags > length:
        raise ValueError(f"`u_history` holds {lags} lags; the loop reads at most {length}. Drop the older columns.")
    past = np.zeros(samples.shape[:-1] + (length,))
    past[..., :lags] = samples
    return past


def _sample(entry: Callable[[float], Any], theta: float, i: int) -> float:
    value = entry(theta)
    array = np.asarray(value)
    expected = f"`u_history[{i}]` must return one real number U_{i}(theta); at theta={theta:g} it returned"
    if array.dtype.kind not in "biufc" or array.dtype == bool:
        raise TypeError(f"{expected} {type(value).__name__} {value!r:.40}.")
    if array.size != 1 or array.dtype.kind == "c":
        raise ValueError(f"{expected} " + (f"shape {array.shape}." if array.size != 1 else
                                           f"the complex {shown(value)}."))
    return float(array.item())


def _number(entry: Any, name: str, expected: str) -> float:
    if isinstance(entry, (bool, np.bool_, str, bytes)) or np.ndim(entry) != 0:
        raise TypeError(f"`{name}` must be {expected}; found {type(entry).__name__}.")
    try:
        value = complex(entry)
    except (TypeError, ValueError):
        raise TypeError(f"`{name}` must be {expected}; found {type(entry).__name__}.") from None
    if value.imag != 0:
        raise ValueError(f"`{name}` must be real; found {shown(entry)}.")
    return value.real
