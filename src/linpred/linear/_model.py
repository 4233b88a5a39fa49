"""What the sampled forms of a linear plant read of it, a floor below the plant and its sampled forms.

:meth:`DelaySystem.sampled <linpred.DelaySystem.sampled>` builds the sampled
plants (``plant.py``, and ``varying.py`` for delay schedules), so they cannot
import ``system.py``: they read the plant through :class:`LinearModel`, which
:class:`~linpred.DelaySystem` satisfies.
"""

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..loop.delay_schedule import DelaySchedule

__all__ = ["LinearModel"]


class LinearModel(Protocol):
    """The matrices, delays and sizes of a :class:`~linpred.DelaySystem`, as its sampled forms read them."""

    @property
    def A(self) -> NDArray[np.float64]: ...

    @property
    def B(self) -> NDArray[np.float64]: ...

    @property
    def C(self) -> NDArray[np.float64]: ...

    @property
    def delays(self) -> NDArray[np.float64]: ...

    @property
    def output_delays(self) -> NDArray[np.float64]: ...

    @property
    def schedules(self) -> tuple[DelaySchedule, ...] | None: ...

    @property
    def time_varying(self) -> bool: ...

    @property
    def n(self) -> int: ...

    @property
    def m(self) -> int: ...

    @property
    def p(self) -> int: ...
