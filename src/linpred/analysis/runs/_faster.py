"""Why a run decays faster than ``A + B K`` promises, in words, for :func:`~linpred.verify_decay`.

The design promises a lower bound on the rate. A run beats it when its
initial data does not excite the slowest mode of ``A + B K`` (read from
the modal coordinates of the state after the longest delay), when the
sample period is coarse (after the longest delay the discrete predictor's
loop is ``x_{k+1} = (F + G K) x_k``, whose rate differs from that of
``A + B K`` by ``O(dt)``), when the loop has no predictor (its spectrum is
that of the delay equation), or when the controller was built on another
model.
"""

import numpy as np
from numpy.typing import NDArray

from ...linear._flow import flow
from ...linear.system import DelaySystem
from ...loop.result import SimulationResult

__all__ = ["rate_of", "why_faster"]

#: Relative share of the state below which a mode of A + B K counts as not excited.
UNEXCITED = 1e-6
#: Condition number of the eigenvectors of A + B K above which no mode is said not to be excited.
MODAL_CONDITION = 1e8


def rate_of(alpha: float, norm: str) -> float:
    """The rate of ``Gamma`` for a state decaying at ``alpha``: ``alpha`` (paper, decaying) or ``2 alpha``."""
    return 2 * alpha if norm == "quadratic" or alpha < 0 else alpha


def _unexcited(closed: NDArray[np.float64], x: NDArray[np.float64]) -> tuple[NDArray[np.complex128], float] | None:
    """``(slow, excited)``: eigenvalues of the slowest modes that `x` does not excite, and the abscissa of those
    it does; None when that cannot be told (defective modes, nothing excited)."""
    values, vectors = np.linalg.eig(closed)
    if np.linalg.cond(vectors) > MODAL_CONDITION:
        return None
    share = np.abs(np.linalg.solve(vectors, x.astype(complex))) * np.linalg.norm(vectors, axis=0)
    excited = share > UNEXCITED * max(np.linalg.norm(x), np.finfo(float).tiny)
    if not excited.any() or excited.all():
        return None
    top = values.real.max()
    slow = values[~excited & (values.real > values.real[excited].max())]
    if slow.size == 0 or slow.real.max() < top:
        return None
    return slow[np.argsort(-slow.imag)], float(values.real[excited].max())


def why_faster(sys: DelaySystem, K: NDArray[np.float64], run: SimulationResult, k0: int, rate: float,
               window_rate: float, expected: float, norm: str, rtol: float) -> str:
    """Why a run decays faster than ``A + B K`` promises, in one or two sentences (module documentation)."""
    reasons = []
    closed = sys.A + sys.B @ K
    modes = _unexcited(closed, run.x[:, k0])
    if modes is not None:
        slow, excited = modes
        listed = ", ".join(f"{z:.4g}" for z in slow[:4] if z.imag >= 0)
        reasons.append(f"The slowest mode of A + B K (eigenvalue {listed}) is not excited by this initial data: its "
                       f"share of X(t) after the longest delay is below {UNEXCITED:g}; the slowest excited mode has "
                       f"real part {excited:.4g}, a rate {rate_of(-excited, norm):.4g} for Gamma.")
    elif window_rate > (1 + rtol) * expected:
        reasons.append(f"On this window the ideal loop X' = (A + B K) X from the run's own state decays at "
                       f"{window_rate:.4g}, faster than its asymptotic rate: the slowest modes are weakly excited by "
                       "this initial data, or the window is too short for them to dominate.")
    if rate > (1 + rtol) * max(window_rate, expected):
        controller = run.controller
        model = getattr(controller, "model", None)
        predicts = getattr(controller, "predicts", None)
        if predicts is False:
            reasons.append("Without prediction the loop is X' = A X + sum_i b_i k_i^T X(t - D_i), whose spectrum is "
                           "not that of A + B K (a delay can speed a loop up before it destabilizes it); "
                           "linpred.uncompensated_roots(run.system, run.controller) gives it.")
        elif isinstance(model, DelaySystem) and not (np.array_equal(model.A, sys.A) and np.array_equal(model.B, sys.B)
                                                     and np.array_equal(model.delays, sys.delays)):
            reasons.append("The controller was built on another model than the plant, so the loop is not A + B K.")
        elif predicts is None:  # a user's controller that does not say what it does
            reasons.append("The run decays faster than the ideal loop X' = (A + B K) X from the same state: the "
                           "controller's loop is not that ideal loop.")
        else:
            F, G = flow(sys.A, sys.B, run.dt)
            sampled = -np.log(np.abs(np.linalg.eigvals(F + G @ K)).max()) / run.dt
            reasons.append(f"The sampled loop (dt = {run.dt:g}) is not the continuous ideal: after the longest delay "
                           f"it is x_(k+1) = (F + G K) x_k, whose rate {rate_of(sampled, norm):.4g} for Gamma exceeds "
                           "that of A + B K by O(dt).")
    return " ".join(reasons)
