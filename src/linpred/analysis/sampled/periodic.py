"""Exact stability of a sampled loop with periodic delay schedules: the spectrum of the period map.

With every schedule periodic and a joint period of ``N`` whole samples (the
plant's and the controller's phases together), the sampled loop is
``z_{k+1} = M_k z_k`` with ``N``-periodic one-step maps on the lifted state
``z_k = [x_k; u_{k-1}; ...; u_{k-L}]``. Over one period ``z_{k+N} = Pi z_k``,
``Pi = M_{N-1} ... M_0``; the loop is stable iff ``rho(Pi) < 1``, and its
rate per sample is ``rho(Pi)^(1/N)`` (the starting phase does not matter:
the products that start at other phases are cyclic permutations of the
same factors, with the same nonzero spectrum).

The one-step maps are assembled here from the sampled plant's step
(:class:`~linpred.linear.varying.VaryingSampledPlant`, or the constant-delay
:class:`~linpred.linear.plant.SampledPlant`) and the controller's kernel at
each sample, on a lifted state of its own (:func:`period_map`), separate from
the constant-delay lifted loop of :mod:`.loop`.
"""

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...blas import limited
from ...linear.controllers import LinearFeedback
from ...linear.plant import SampledPlant
from ...linear.system import DelaySystem
from ...linear.varying import VaryingPredictorFeedback, VaryingSampledPlant
from ...exact._spectrum import LoopStability

__all__ = ["PeriodMap", "period_map", "periodic_stability"]


@dataclass(frozen=True)
class PeriodMap:
    """The one-step maps of a periodic sampled loop and their product over one period.

    Attributes
    ----------
    steps : tuple of numpy.ndarray
        ``M_0, ..., M_{N-1}``, each ``(order, order)``: ``z_{k+1} = M_{k mod N} z_k``.
    product : numpy.ndarray
        ``Pi = M_{N-1} ... M_0``.
    phases : int
        ``N``, samples per period.
    dt : float
    order : int
        Size of the lifted state ``[x_k; u_{k-1}; ...; u_{k-L}]``, ``n + L m``.
    """

    steps: tuple[NDArray[np.float64], ...]
    product: NDArray[np.float64]
    phases: int
    dt: float
    order: int


def _controller_phases(controller: Any) -> tuple[int, int, Any]:
    """``(phases, history length, k -> kernel)`` of a linear sampled controller, or a clear error."""
    if isinstance(controller, VaryingPredictorFeedback):
        if controller.phases is None:
            raise ValueError("`controller` is built on aperiodic delay schedules: its loop has no period map. "
                             "Use linpred.PeriodicDelay schedules whose periods are whole numbers of samples, or "
                             "simulate the loop.")
        return controller.phases, controller.history_length, controller.kernel_at
    if isinstance(controller, LinearFeedback) and type(controller).__name__ in ("PredictorFeedback", "NominalFeedback"):
        if controller.dt is None:
            raise ValueError("`controller` has no sample period: build the nominal law with dt=... to analyse its "
                             "sampled loop.")
        kernel = controller.kernel
        return 1, controller.history_length, lambda k: kernel
    raise TypeError(f"`controller` must be a linpred.PredictorFeedback or linpred.NominalFeedback for a loop with "
                    f"delay schedules; found {type(controller).__name__}.")


def period_map(plant: DelaySystem, controller: Any) -> PeriodMap:
    """The period map of the sampled loop of `controller` on `plant` (periodic delay schedules on either side).

    Parameters
    ----------
    plant : DelaySystem
        Constant delays, or periodic delay schedules (:class:`~linpred.PeriodicDelay`).
    controller : PredictorFeedback or NominalFeedback
        On a model with constant delays or periodic schedules.

    Returns
    -------
    PeriodMap
    """
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem; found {type(plant).__name__}.")
    phases_c, length_c, kernel_at = _controller_phases(controller)
    if controller.n != plant.n or controller.m != plant.m:
        raise ValueError(f"`controller` is built for n={controller.n}, m={controller.m}; `plant` has n={plant.n}, "
                         f"m={plant.m}.")
    dt = float(controller.dt)
    sampled: Any = VaryingSampledPlant(plant, dt) if plant.time_varying else SampledPlant(plant, dt)
    if plant.time_varying and sampled.phases is None:
        raise ValueError("`plant` has aperiodic delay schedules (or periods that are not whole numbers of samples of "
                         f"dt={dt:g}): its loop has no period map. Use linpred.PeriodicDelay with such a period, or "
                         "simulate the loop.")
    phases_p = sampled.phases if plant.time_varying else 1
    phases = math.lcm(phases_p, phases_c)
    n, m = plant.n, plant.m
    length = max(length_c, sampled.max_lag)
    order = n + length * m
    steps = []
    for k in range(phases):
        matrix = sampled.input_matrix(k) if plant.time_varying else sampled.input_matrix
        plant_inputs = np.zeros((n, (length + 1) * m))
        plant_inputs[:, :matrix.shape[1]] = matrix
        law = np.zeros((m, order))
        kernel = kernel_at(k)
        law[:, :kernel.shape[1]] = kernel
        M = np.zeros((order, order))
        M[:n, :n] = sampled.F
        M[:n] += plant_inputs[:, :m] @ law
        M[:n, n:] += plant_inputs[:, m:]
        if length:
            M[n:n + m] = law
            M[n + m:, n:order - m] = np.eye((length - 1) * m)
        steps.append(M)
    product = np.eye(order)
    for M in steps:
        product = M @ product
    return PeriodMap(tuple(steps), product, phases, dt, order)


def periodic_stability(plant: DelaySystem, controller: Any, count: int = 10) -> LoopStability:
    """Exact stability of a loop with periodic delay schedules: ``rho(Pi)^(1/N)`` of its period map.

    What :func:`~linpred.loop_stability` returns for such a loop. `modes`
    are the eigenvalues of the period map of largest modulus, as per-sample
    factors ``mu^(1/N)`` (principal root), `method` is ``"periodic"``.

    Parameters
    ----------
    plant : DelaySystem
    controller : PredictorFeedback or NominalFeedback
    count : int, optional
        Number of dominant modes kept.

    Returns
    -------
    LoopStability

    Examples
    --------
    >>> import numpy as np, linpred
    >>> D = linpred.PeriodicDelay(lambda t: 0.3 + 0.1 * np.sin(2 * np.pi * t), 1.0)
    >>> plant = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    >>> result = linpred.loop_stability(plant, linpred.PredictorFeedback(plant, [[-2.0]], dt=0.05))
    >>> result.method, result.stable
    ('periodic', True)
    """
    with limited():
        loop = period_map(plant, controller)
        with np.errstate(all="ignore"):
            values = np.linalg.eigvals(loop.product)
    if not np.all(np.isfinite(values)):
        raise ValueError("The period map of the loop overflows floating point (the loop grows too fast over one "
                         "period); its spectral radius is beyond the float range. Use a shorter period or gain.")
    values = values[np.argsort(-np.abs(values), kind="stable")]
    radius = float(np.abs(values[0])) ** (1.0 / loop.phases)
    modes = values[:count].astype(complex) ** (1.0 / loop.phases)
    rate = float(np.log(radius) / loop.dt) if radius > 0 else -np.inf
    left = float(np.abs(values[count])) ** (1.0 / loop.phases) if values.size > count else 0.0
    return LoopStability(radius, rate, radius < 1, modes, loop.dt, loop.order, "periodic", left, None)
