"""Exact stability of a sampled loop with periodic delay schedules: the spectrum of the period map.

The loop over one period is the product of the one-step lifted maps of the
exact engine (:class:`~linpred.exact.period.PeriodicLoop`); its dense
spectrum, as factors per sample, is what :func:`~linpred.loop_stability`
returns for such a loop (``method = "periodic"``), by the engine's rule for
these loops (``linpred.analysis.sampled.stability.PeriodicEngine``), which
:func:`~linpred.mismatch_margin` and :func:`~linpred.stability_map` use too.
"""

from __future__ import annotations

from typing import Any

from ...blas import limited
from ...exact._spectrum import LoopStability, spectrum
from ...exact.period import PeriodicLoop
from ...linear.system import DelaySystem
from .stability import periodic_engine

__all__ = ["period_map", "periodic_stability"]


def period_map(plant: DelaySystem, controller: Any) -> PeriodicLoop:
    """The loop of `controller` on `plant` over one period (periodic delay schedules on either side), checked.

    Parameters
    ----------
    plant : DelaySystem
        Constant delays, or periodic delay schedules (:class:`~linpred.PeriodicDelay`).
    controller : PredictorFeedback or NominalFeedback
        A state-feedback law on a model with constant delays or periodic schedules.

    Returns
    -------
    PeriodicLoop
        Its ``M`` is the period map; constant delays on both sides: one phase, the lifted matrix.
    """
    return periodic_engine(plant, controller).loop(plant)


def periodic_stability(plant: DelaySystem, controller: Any, count: int = 10) -> LoopStability:
    """Exact stability of a loop with periodic delay schedules: ``rho(Pi)^(1/N)`` of its period map.

    What :func:`~linpred.loop_stability` returns for such a loop. `modes`
    are the eigenvalues of the period map of largest modulus, as per-sample
    factors ``mu^(1/N)`` (principal root), `method` is ``"periodic"``.
    Eigenvalues of ``Pi`` at the rounding level (``eps ||Pi||``, the delay
    lines' nilpotent part) show as factors of about ``eps^(1/N)`` per sample:
    a loop that decays faster than that is reported at that rate (still
    stable).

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
        return spectrum(period_map(plant, controller), count)

