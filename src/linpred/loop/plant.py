"""What every plant with delayed inputs has, whatever its dynamics: the delays, their order and the signal names."""

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import read_only, signal_names
from .delay_schedule import Constant, DelaySchedule, read_delays, require_constant

__all__ = ["DelayedInputs"]


class DelayedInputs:
    """Base of the plant families: input delays in the user's channel order, their ascending order, signal names.

    A subclass calls :meth:`_set_inputs` from its constructor and defines ``n``.
    """

    __slots__ = ("_delays", "_order", "_states", "_inputs", "_schedules")

    def _set_inputs(self, delays: ArrayLike, m: int | None, n: int, states: str | Sequence[str] | None,
                    inputs: str | Sequence[str] | None) -> None:
        """Check and keep the delays (`m` of them; None: any number, at least one) and the names.

        A channel's delay is a number or a :class:`~linpred.DelaySchedule`.
        """
        self._delays, self._schedules = read_delays(delays, m)
        self._order = read_only(np.argsort(self._delays, kind="stable"))
        self._states = signal_names(states, n, "x", "states")
        self._inputs = signal_names(inputs, self._delays.size, "u", "inputs")

    @property
    def m(self) -> int:
        """Number of input channels."""
        return int(self._delays.size)

    @property
    def delays(self) -> NDArray[np.float64]:
        """Channel delays in the user's order, shape (m,) (a plant with delay schedules has none: TypeError)."""
        require_constant(self, self._schedules)
        return self._delays

    @property
    def order(self) -> NDArray[np.intp]:
        """Stable permutation sorting channels by delay (constant delays only)."""
        require_constant(self, self._schedules)
        return self._order

    @property
    def time_varying(self) -> bool:
        """Whether some channel's delay is a schedule ``D_i(t)`` (:class:`~linpred.DelaySchedule`)."""
        return self._schedules is not None

    @property
    def schedules(self) -> tuple[DelaySchedule, ...] | None:
        """Each channel's delay schedule, user's order (a constant channel as a constant one); None if none varies."""
        return self._schedules

    @property
    def state_labels(self) -> tuple[str, ...]:
        """Names of the states."""
        return self._states

    @property
    def input_labels(self) -> tuple[str, ...]:
        """Names of the inputs."""
        return self._inputs

    def _delay_values(self) -> list[Any]:
        """Per channel the delay as given (a number, or its schedule): what rebuilding the plant passes on."""
        if self._schedules is None:
            return list(self._delays)
        return [s.value if isinstance(s, Constant) else s for s in self._schedules]

    def _delay_key(self) -> tuple[Any, ...]:
        """What equality compares of the delays (a schedule by identity)."""
        return (self._delays.tobytes(),) + tuple(id(s) for s in self._schedules or () if not isinstance(s, Constant))

    def _delay_text(self) -> list[str]:
        """Each channel's delay as printed (a schedule by its repr)."""
        return [f"{d:g}" if not isinstance(d, DelaySchedule) else repr(d) for d in self._delay_values()]
