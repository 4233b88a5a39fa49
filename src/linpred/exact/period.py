"""The sampled loop with periodic delay schedules over one period: :class:`PeriodicLoop`, the product of lifted maps.

With every delay schedule periodic and a joint period of ``N`` whole samples
(the plant's and the controller's phases together: their least common
multiple), the sampled loop is ``z_{k+1} = M_{k mod N} z_k``. Each ``M_k`` is
the matrix of the one :class:`~linpred.exact.lifted.LiftedLoop`, built from
the plant's step at sample ``k`` (a :class:`~linpred.exact.lifted.PlantStep`)
and the controller's form at ``k``, on one register layout for the whole
period (per channel as many held inputs as any phase reads). Over one period
``z_{k+N} = Pi z_k``, ``Pi = M_{N-1} ... M_0``: the loop is stable iff
``rho(Pi) < 1``, at the rate ``rho(Pi)^(1/N)`` per sample (the products that
start at other phases are cyclic permutations of the same factors, with the
same nonzero spectrum).

``Pi`` is a product, not a matrix with the delay-line structure of a
constant loop: it has no characteristic matrix ``T(z)``, so its spectrum is
the dense one (:func:`~linpred.exact._spectrum.spectrum`), and neither the
certified count nor the margin certificate of :mod:`.edges` applies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..blas import limited
from ..loop.delay_schedule import MAX_PHASES, require_period
from ..loop.form import LinearForm, linear_form_of
from .lifted import LiftedLoop, PlantStep, lagged_reach
from .loop import check_pair

__all__ = ["PeriodicLaw", "PeriodicLoop", "is_periodic", "periodic_forms"]


class PeriodicLaw(Protocol):
    """A linear state-feedback law whose form repeats every ``phases`` samples: one form per phase.

    :class:`~linpred.PredictorFeedback` on a model with delay schedules
    (``linpred.linear.varying.VaryingPredictorFeedback``) has it; ``phases``
    is None for aperiodic schedules (then ``model.schedules`` says which).
    """

    @property
    def phases(self) -> int | None: ...  # pragma: no cover
    @property
    def model(self) -> Any: ...  # pragma: no cover
    @property
    def dt(self) -> float: ...  # pragma: no cover
    def linear_form_at(self, k: int) -> LinearForm: ...  # pragma: no cover


def is_periodic(plant: Any, controller: Any) -> bool:
    """Whether the loop of `controller` on `plant` has delay schedules (on the plant, or the controller's model)."""
    return bool(getattr(plant, "time_varying", False)) or callable(getattr(controller, "linear_form_at", None))


def periodic_forms(controller: Any) -> tuple[LinearForm, ...]:
    """The controller's form at each of its phases: one for a constant law, ``phases`` for a :class:`PeriodicLaw`.

    Parameters
    ----------
    controller : PeriodicLaw or linear sampled controller

    Returns
    -------
    tuple of LinearForm
    """
    at = getattr(controller, "linear_form_at", None)
    if not callable(at):
        return (linear_form_of(controller),)
    phases = controller.phases
    if phases is None:
        require_period(controller.model.schedules, controller.dt, "`controller`'s model")
    return tuple(at(k) for k in range(int(phases)))


def _plant_steps(plant: Any, dt: float) -> list[PlantStep]:
    """The plant's step at each of its phases (one for constant delays)."""
    sampled = plant.sampled(dt)
    if not plant.time_varying:
        return [PlantStep(sampled.F, sampled.G, sampled.lag_matrices, plant.delays)]
    phases = require_period(plant.schedules, dt, "`plant`")
    bounds = np.array([s.bound for s in plant.schedules])
    return [PlantStep(sampled.F, sampled.G, sampled.lag_matrices_at(k), bounds) for k in range(phases)]


class PeriodicLoop:
    """The loop ``z_{k+1} = M_{k mod N} z_k`` of a controller and a plant with periodic delay schedules.

    Parameters
    ----------
    plant : DelaySystem
        Constant delays or periodic schedules (:class:`~linpred.PeriodicDelay`)
        whose periods are whole numbers of the controller's samples.
    controller : PeriodicLaw, linear sampled controller, or sequence of LinearForm
        A state-feedback law: a predictor on a model with periodic schedules,
        one with constant delays, or its forms by phase (:func:`periodic_forms`).

    Attributes
    ----------
    M : numpy.ndarray, shape (order, order)
        The period map ``Pi = M_{N-1} ... M_0`` (built on first use).
    phases : int
        ``N``, samples per period.
    lags, offsets : numpy.ndarray of int, shape (m,)
        The registers, as in :class:`~linpred.exact.lifted.LiftedLoop`.
    order, n, m : int
    dt : float

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.exact.period import PeriodicLoop
    >>> D = linpred.PeriodicDelay(lambda t: 0.3 + 0.1 * np.sin(2 * np.pi * t), 1.0)
    >>> plant = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    >>> loop = PeriodicLoop(plant, linpred.PredictorFeedback(plant, [[-2.0]], dt=0.05))
    >>> loop.phases, loop.order, loop.M.shape
    (20, 9, (9, 9))
    """

    def __init__(self, plant: Any, controller: Any) -> None:
        forms = tuple(controller) if isinstance(controller, Sequence) else periodic_forms(controller)
        check_pair(plant, forms[0])
        dt = forms[0].dt
        steps = _plant_steps(plant, dt)
        least = np.max([lagged_reach(weights) for weights in
                        [step.lag_matrices for step in steps] + [f.H for f in forms] + [f.G for f in forms]], axis=0)
        self._plant, self._forms, self._steps, self._least = plant, forms, steps, least
        self.phases = math.lcm(len(forms), len(steps))
        if self.phases > MAX_PHASES:
            raise ValueError(f"The loop's period is lcm({len(forms)}, {len(steps)}) = {self.phases} samples (the "
                             f"controller's phases and the plant's), above the {MAX_PHASES} the period map is built "
                             "over (a lifted map per sample, minutes and gigabytes). Give the model and the plant "
                             "commensurate periods, or simulate the loop (linpred.simulate).")
        first = self._loop(0)
        self.n, self.m, self.dt, self.order = first.n, first.m, dt, first.order
        self.lags, self.offsets = first.lags, first.offsets
        self._M: NDArray[np.float64] | None = None

    def _loop(self, k: int) -> LiftedLoop:
        return LiftedLoop(self._plant, self._forms[k % len(self._forms)], step=self._steps[k % len(self._steps)],
                          least=self._least)

    def step(self, k: int) -> NDArray[np.float64]:
        """``M_k``, the one-step map at sample `k` (the phase ``k mod phases``): ``z_{k+1} = M_k z_k``.

        Parameters
        ----------
        k : int
            Sample index; the map depends on it modulo `phases`.

        Returns
        -------
        numpy.ndarray, shape (order, order)
            Built from the plant's step and the controller's form at that phase.
        """
        return self._loop(k % self.phases).M

    @property
    def M(self) -> NDArray[np.float64]:
        """The period map ``Pi = M_{N-1} ... M_0`` (dense; built on first use, then kept)."""
        if self._M is None:
            product = np.eye(self.order)
            with limited("dense" if self.order >= 1000 else "loop"), np.errstate(all="ignore"):
                for k in range(self.phases):
                    product = self.step(k) @ product
            if not np.all(np.isfinite(product)):
                raise ValueError("The period map of the loop overflows floating point (the loop grows too fast over "
                                 f"one period of {self.phases} samples); its spectral radius is beyond the float "
                                 "range. Use a shorter period or a smaller gain.")
            self._M = product
        return self._M
