"""The nonlinear plant over one sample period: RK4 on the pieces where no delayed input switches.

What :meth:`NonlinearDelaySystem.sampled <linpred.nonlinear.NonlinearDelaySystem.sampled>`
gives :func:`~linpred.simulate`: ``advance`` (one step from arrays, for any
controller), ``runner`` (the list-based loop of linpred's own nonlinear
controllers) and ``finish`` (the warning when the step-doubling estimate of
the integration error is too large).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..loop.schedule import Schedule
from . import _loop, _rk4

if TYPE_CHECKING:  # system.py builds this module's class: the plant is read through its protocol
    from ._model import NonlinearModel

#: The pieces of one step: ``(t, h, held inputs)`` with the inputs constant on ``[t, t + h]``.
Step = list[tuple[float, float, list[float]]]

__all__ = ["SampledNonlinearPlant"]


class SampledNonlinearPlant:
    """One RK4 step of ``X' = f(t, X, U(t - D) + d)`` over ``[t_k, t_{k+1}]`` with held inputs.

    Made for one simulation: it accumulates the integration-error estimate
    of the steps it takes (:class:`~linpred.nonlinear._rk4.ErrorEstimate`).

    Parameters
    ----------
    plant : NonlinearDelaySystem
    dt : float
        Sample period.
    substeps : int
        RK4 steps per piece.

    Attributes
    ----------
    n, m, history_length : int
        States, channels, and the oldest held input a step reads.
    pieces : list of (float, float, tuple of int)
        Offset and length (seconds) of each piece of the step and the
        entries of ``[u_k; u_{k-1}; ...]`` it reads (one per channel).
    schedule : Schedule

    Examples
    --------
    >>> import numpy as np
    >>> from linpred.nonlinear import NonlinearDelaySystem
    >>> plant = NonlinearDelaySystem(lambda t, x, u: [u[0]], 1, [0.1]).sampled(0.1)    # x' = u(t - 0.1)
    >>> plant.advance(0.0, np.array([1.0]), np.array([5.0, 2.0]))                    # u_k = 5, u_{k-1} = 2
    array([1.2])
    """

    #: The generic loop runs batches trace by trace (linpred's nonlinear controllers batch on their own path).
    batched = False

    def __init__(self, plant: NonlinearModel, dt: float, substeps: int) -> None:
        self.plant, self.dt, self.substeps = plant, float(dt), substeps
        self.schedule = Schedule(plant.delays, dt)
        self.pieces = self.schedule.step_pieces()
        self.n, self.m, self.history_length = plant.n, plant.m, self.schedule.history_length
        self.estimate = _rk4.ErrorEstimate()
        self._taken = 0

    def advance(self, t: float, x: NDArray[np.float64], held: NDArray[np.float64],
                d: ArrayLike | None = None) -> NDArray[np.float64]:
        """The state at ``t_{k+1}`` from the state `x` at ``t_k`` and the held inputs ``[u_k; u_{k-1}; ...]``.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : numpy.ndarray, shape (n,)
        held : numpy.ndarray
            Entry ``l m + j`` is ``u_{k-l}[j]``.
        d : numpy.ndarray, shape (m,), optional
            Load disturbance held over the step.

        Returns
        -------
        numpy.ndarray, shape (n,)

        Raises
        ------
        ArithmeticError
            If the solution leaves the floating-point range inside the step.
        """
        state, held = x.tolist(), held.tolist()
        load = [0.0] * self.m if d is None else np.asarray(d, dtype=float).tolist()
        step = [(t + offset, h, [held[index] + load[j] for j, index in enumerate(take)])
                for offset, h, take in self.pieces]
        if self._taken == 0:
            self.plant.rhs(t, state, step[0][2])  # the first call in full: clear errors for a wrong f
        new = _rk4.advance(_rk4.held, self.plant.f, step, state, self.substeps)
        self.check(new, t + self.dt)
        if self._taken % _rk4.STRIDE == 0:
            self.estimate.add(state, new, self.replay(step, state, 2 * self.substeps),
                              functools.partial(self.replay, step, state))
        self._taken += 1
        return np.array(new)

    def replay(self, step: Step, x: list[float], substeps: int) -> list[float]:
        """The plant step again with other substeps (the error estimate); a blow-up reads as an infinite state."""
        try:
            return _rk4.advance(_rk4.held, self.plant.f, step, x, substeps)
        except _rk4.Diverged:
            return [math.inf] * len(x)

    @staticmethod
    def check(state: list[float], t: float) -> None:
        """Raise a clear error if a later call of ``f`` produced a state that is not real numbers."""
        try:
            all(map(math.isfinite, state))
        except TypeError:  # a later call of f returned something that is not a real number
            raise TypeError(f"`f` must return real numbers at every call; the state it gave for t = {t:g} "
                            f"is {state!r:.120}. Check f for complex or None entries past its first call.") from None

    def finish(self, last: int | NDArray[np.int_], controller: object) -> None:
        """Warn (:class:`~linpred.errors.IntegrationAccuracyWarning`) when the estimated error is too large."""
        _loop.check_accuracy(self.estimate, last, self.dt, self.substeps, controller)

    def runner(self, controller: Any) -> Callable[..., Any] | None:
        """The list-based loop of a linpred nonlinear controller (one with ``evaluate`` and ``check``), or None.

        Parameters
        ----------
        controller : Controller

        Returns
        -------
        callable or None
            ``run(x0, past, d, steps)``.
        """
        if not (callable(getattr(controller, "evaluate", None)) and callable(getattr(controller, "check", None))):
            return None
        return functools.partial(_loop.run, self, controller)

    def __repr__(self) -> str:
        return f"SampledNonlinearPlant(n={self.n}, m={self.m}, dt={self.dt:g}, substeps={self.substeps})"
