"""The price of a gain: its norm (with a gradient, for a bound in the ascent), the inputs' H2 norm, a step's peak input.

``||K||_2`` is the largest singular value ``sigma_1 = u_1^T K v_1``; where
it is simple its gradient is ``u_1 v_1^T``. The H2 norm from the load
disturbance to the inputs is :func:`~linpred.h2_norm` with ``outputs="u"``
on the nominal loop. The peak input of a unit state step is the largest
``|u_i(k dt)|`` of the nominal loop started from ``x(0) = e_j`` (every
``j``, nothing held in the delay lines), until the loop's state has decayed
below ``1e-9`` of its start.
"""

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..analysis.sampled.norms import h2_norm
from ..exact.loop import closed_loop
from ..linear.controllers import PredictorFeedback
from ..linear.system import DelaySystem

#: Samples of the step response at most (the peak comes long before).
STEPS = 20000


def gain_norm(K: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    """``||K||_2`` and its gradient ``u_1 v_1^T`` (exact where the largest singular value is simple)."""
    U, s, Vh = np.linalg.svd(K)
    return float(s[0]), np.outer(U[:, 0], Vh[0])


def peak_step_input(plant: DelaySystem, controller: PredictorFeedback) -> float:
    """The largest ``|u_i|`` of the loop from the unit initial states ``x(0) = e_j``, the delay lines empty."""
    system = closed_loop(plant, controller)
    M, C = np.asarray(system.A), np.asarray(system.C)[plant.n:plant.n + plant.m]
    Z = np.zeros((M.shape[0], plant.n))
    Z[:plant.n] = np.eye(plant.n)
    peak = 0.0
    for _ in range(STEPS):
        peak = max(peak, float(np.abs(C @ Z).max()))
        Z = M @ Z
        if np.abs(Z).max() < 1e-9:
            break
    return peak


@dataclass(frozen=True)
class Price:
    """``||K||_2``, the H2 norm from the load to the inputs, and the peak input of a unit state step."""

    gain_norm: float
    input_h2: float
    peak_input: float


def price(plant: DelaySystem, K: NDArray[np.float64], dt: float, method: str) -> Price:
    """The :class:`Price` of gain `K` on the nominal loop (the predictor built on `plant`)."""
    with warnings.catch_warnings():  # the law's construction warnings: silenced as for every gain of a design
        warnings.simplefilter("ignore")
        controller = PredictorFeedback(plant, K, dt, method=method)
    stable_h2 = h2_norm(plant, controller, outputs="u").value
    peak = peak_step_input(plant, controller) if np.isfinite(stable_h2) else np.inf
    return Price(gain_norm(K)[0], stable_h2, peak)
