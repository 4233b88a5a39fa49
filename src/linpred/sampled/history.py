"""Ring buffer of held inputs, shared by the linear and nonlinear predictors."""

import numpy as np

__all__ = ["InputHistory", "initial_history"]


class InputHistory:
    """The last `length` inputs ``u_{k-1}, ..., u_{k-length}``, newest first.

    Each stored vector is an input computed at a sample and held for one
    sample period (zero-order hold), in the user's channel order. Storage is
    doubled, so that the window is always one contiguous block and a push
    writes two rows and moves no data; memory is fixed, ``O(length m)``.

    The buffer keeps room for a state vector just before the window, so that
    a linear controller evaluates ``K [x_k; u_{k-1}; ...; u_{k-L}]`` as one
    matrix-vector product on :meth:`stacked` without copying the history.
    Every view slices the first axis of one flat array, so a trailing batch
    axis (many initial conditions at once) fits the same layout.

    Parameters
    ----------
    m : int
        Number of input channels.
    length : int
        Number of past samples kept.
    state_size : int, optional
        Length of the state slot used by :meth:`stacked` (0: no slot).

    Examples
    --------
    >>> from linpred import InputHistory
    >>> h = InputHistory(m=2, length=3)
    >>> h.push([1.0, 10.0]); h.push([2.0, 20.0])
    >>> h.window()
    array([[ 2., 20.],
           [ 1., 10.],
           [ 0.,  0.]])
    >>> h.lag(2)
    array([ 1., 10.])
    """

    def __init__(self, m, length, *, state_size=0):
        self.m, self.length, self.state_size = int(m), int(length), int(state_size)
        m, L, s = self.m, self.length, self.state_size
        self._flat = np.zeros(s + 2 * L * m)
        self._position = 0
        # Views made once: the hot loop only indexes lists.
        self._stacked = [self._flat[p * m:s + (p + L) * m] for p in range(max(L, 1))]
        # Row p and its mirror p + L as one (2, m) view: a push is one assignment.
        self._pairs = [np.lib.stride_tricks.as_strided(self._flat[s + p * m:], shape=(2, m),
                                                       strides=(L * m * self._flat.itemsize, self._flat.itemsize))
                       for p in range(L)]

    def push(self, u):
        """Append the newest input ``u_k``; the oldest one drops out."""
        if self.length:
            p = self._position - 1 if self._position else self.length - 1
            self._position = p
            self._pairs[p][:] = u

    def window(self):
        """The stored inputs, shape ``(length, m)``, row ``l - 1`` holding ``u_{k-l}`` (a view)."""
        s, p, L, m = self.state_size, self._position, self.length, self.m
        return self._flat[s + p * m:s + (p + L) * m].reshape(L, m)

    def lag(self, lag):
        """The input held ``lag`` samples ago, ``u_{k-lag}`` (``1 <= lag <= length``)."""
        if not 1 <= lag <= self.length:
            raise IndexError(f"`lag` must be in [1, {self.length}]; found {lag}.")
        return self.window()[lag - 1].copy()

    def stacked(self, x):
        """The vector ``[x; u_{k-1}; ...; u_{k-L}]`` (a view, valid until the next push).

        `x` is written into the state slot; the history is not copied.
        """
        view = self._stacked[self._position if self.length else 0]
        view[:self.state_size] = x
        return view

    def fill(self, past):
        """Load held inputs from before the first sample.

        Parameters
        ----------
        past : array_like, shape (m, length)
            Chronological: column ``-1`` is ``u_{-1}`` (held on ``[-dt, 0)``),
            column 0 is ``u_{-length}``.
        """
        past = np.asarray(past, dtype=float)
        if past.shape != (self.m, self.length):
            raise ValueError(f"`past` must have shape ({self.m}, {self.length}); found {past.shape}.")
        self._position = 0
        for u in past.T:
            self.push(u)

    @classmethod
    def from_samples(cls, past, *, state_size=0):
        """A buffer holding the chronological samples `past`, shape ``(m, length)`` (see :meth:`fill`).

        Examples
        --------
        >>> from linpred import InputHistory
        >>> InputHistory.from_samples([[1.0, 2.0, 3.0]]).window()[:, 0]
        array([3., 2., 1.])
        """
        past = np.asarray(past, dtype=float)
        history = cls(past.shape[0], past.shape[1], state_size=state_size)
        history.fill(past)
        return history

    def __repr__(self):
        return f"InputHistory(m={self.m}, length={self.length})"


def initial_history(u_history, m, dt, length):
    """Held input samples before ``t = 0``, shape ``(m, length)``, chronological.

    Parameters
    ----------
    u_history : None or sequence of length m
        Per channel a constant, or a callable ``theta -> U_i(theta)``. A
        callable is sampled at ``theta = -l dt`` (``l = 1..length``) and held
        for one sample, as the controller would have produced it. None means
        zero history.
    m : int
        Number of channels.
    dt : float
        Sample period.
    length : int
        Number of past samples.

    Returns
    -------
    numpy.ndarray, shape (m, length)
        Column ``-1`` is ``u_{-1}``, held on ``[-dt, 0)``.
    """
    past = np.zeros((m, length))
    if u_history is None:
        return past
    if callable(u_history) or np.ndim(u_history) != 1 or len(u_history) != m:
        found = "a callable" if callable(u_history) else f"shape {np.shape(u_history)}"
        raise ValueError(f"`u_history` must hold one entry per input channel, {m} in all; found {found}. "
                         "Give a list with a constant or a callable theta -> U_i(theta) per channel.")
    thetas = -dt * np.arange(length, 0, -1)
    for i, entry in enumerate(u_history):
        if callable(entry):
            for column, theta in enumerate(thetas):
                value = np.asarray(entry(theta), dtype=float)
                if value.size != 1:
                    raise ValueError(f"`u_history[{i}]` must return one number U_{i}(theta); at theta={theta:g} "
                                     f"it returned shape {value.shape}.")
                past[i, column] = value.item()
        else:
            try:
                past[i] = float(entry)
            except (TypeError, ValueError):
                raise TypeError(f"`u_history[{i}]` must be a number or a callable theta -> U_{i}(theta); "
                                f"found {type(entry).__name__}.") from None
    if not np.all(np.isfinite(past)):
        i, column = np.argwhere(~np.isfinite(past))[0]
        raise ValueError(f"`u_history[{i}]` must be finite; found {past[i, column]} at theta={thetas[column]:g}.")
    return past
