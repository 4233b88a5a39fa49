"""What every plant with delayed inputs has, whatever its dynamics: the delays, their order and the signal names."""

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import check_delays, read_only, signal_names

__all__ = ["DelayedInputs"]


class DelayedInputs:
    """Base of the plant families: input delays in the user's channel order, their ascending order, signal names.

    A subclass calls :meth:`_set_inputs` from its constructor and defines ``n``.
    """

    __slots__ = ("_delays", "_order", "_states", "_inputs")

    def _set_inputs(self, delays: ArrayLike, m: int | None, n: int, states: str | Sequence[str] | None,
                    inputs: str | Sequence[str] | None) -> None:
        """Check and keep the delays (`m` of them; None: any number, at least one) and the names."""
        self._delays = check_delays(delays, m)
        self._order = read_only(np.argsort(self._delays, kind="stable"))
        self._states = signal_names(states, n, "x", "states")
        self._inputs = signal_names(inputs, self._delays.size, "u", "inputs")

    @property
    def m(self) -> int:
        """Number of input channels."""
        return int(self._delays.size)

    @property
    def delays(self) -> NDArray[np.float64]:
        """Channel delays in the user's order, shape (m,)."""
        return self._delays

    @property
    def order(self) -> NDArray[np.intp]:
        """Stable permutation sorting channels by delay."""
        return self._order

    @property
    def state_labels(self) -> tuple[str, ...]:
        """Names of the states."""
        return self._states

    @property
    def input_labels(self) -> tuple[str, ...]:
        """Names of the inputs."""
        return self._inputs
