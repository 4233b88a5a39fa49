"""Gain design by linear matrix inequalities (cvxpy with the Clarabel solver).

Decay. A gain ``K`` gives ``max Re eig(A + B K) <= -decay`` when some
``Q > 0`` satisfies the Lyapunov inequality
``(A + B K) Q + Q (A + B K)^T + 2 decay Q < 0``: for an eigenvalue
``lambda`` with left eigenvector ``w``,
``2 (Re lambda + decay) w^H Q w < 0``. With ``Y = K Q`` the inequality is
linear in ``(Q, Y)``:

    A Q + Q A^T + B Y + Y^T B^T + 2 decay Q < 0,        K = Y Q^{-1}.

Gain norm. The inequality is homogeneous in ``(Q, Y)``, so ``Q >= I`` loses
nothing. Then, by a Schur complement,

    [[Q, Y^T], [Y, g I_m]] >= 0  <=>  K Q K^T <= g I  =>  K K^T <= g I,

that is ``||K||_2 <= sqrt(g)`` (the last step uses ``Q >= I``). The design
minimizes ``g``: the returned gain has the smallest norm bound this
(sufficient) condition certifies. The condition is conservative: a gain
with a smaller norm may exist when ``Q`` would need eigenvalues below 1 in
some directions and large ones in others.
"""

import numpy as np

from .._cvx import solve_lmi, symmetric
from .._validation import plant_matrices, positive_scalar
from ..errors import DesignInfeasibleError
from .gains import uncontrollable_modes

__all__ = ["lmi_gain"]

#: Safety margins on the decay tried in turn (relative to max(1, decay)): the solver satisfies constraints
#: only to its tolerance, so the LMI asks for a little more and the result is checked on the eigenvalues.
MARGINS = (1e-6, 1e-4)


def lmi_gain(*args, decay, max_gain=None):
    """Gain ``K`` (``u = K x``) with ``max Re eig(A + B K) <= -decay``, by an LMI.

    Solves ``Q >= I``, ``A Q + Q A^T + B Y + Y^T B^T + 2 decay Q < 0`` and
    ``[[Q, Y^T], [Y, g I]] >= 0`` for the smallest ``g``, and returns
    ``K = Y Q^{-1}``, whose 2-norm is at most ``sqrt(g)`` (module
    documentation). The eigenvalues of the result are checked, and so is
    ``||K||_2 <= max_gain``.

    Parameters
    ----------
    A, B : array_like
        Plant matrices, or a single system `sys` in their place
        (a :class:`~linpred.DelaySystem` or a :class:`control.StateSpace`).
    decay : float
        Required decay rate (>= 0): every eigenvalue of ``A + B K`` gets
        real part at most ``-decay`` (strictly below 0 when ``decay = 0``).
    max_gain : float, optional
        Bound on the spectral norm ``||K||_2`` (the largest singular value:
        ``|K x| <= max_gain |x|`` for every state).

    Returns
    -------
    K : numpy.ndarray, shape (m, n)

    Raises
    ------
    DesignInfeasibleError
        If a mode of ``A`` that no input moves has real part above
        ``-decay``, if the LMI is infeasible, or if its smallest-norm gain
        exceeds `max_gain`; the message says what to relax (a smaller
        `decay`, a larger `max_gain`).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> A, B = [[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]
    >>> K = linpred.lmi_gain(A, B, decay=1.0)
    >>> bool(np.linalg.eigvals(np.array(A) + np.array(B) @ K).real.max() <= -1.0)
    True
    >>> linpred.lmi_gain(A, B, decay=1.0, max_gain=0.5)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    linpred.errors.DesignInfeasibleError: lmi_gain: ... ||K||_2 = 2.61 ... Use a smaller `decay` or a larger `max_gain`.
    """
    import cvxpy as cp

    A, B, _ = plant_matrices(args, (), "lmi_gain")
    decay = positive_scalar(decay, "decay", allow_zero=True)
    if max_gain is not None:
        max_gain = positive_scalar(max_gain, "max_gain")
    modes = uncontrollable_modes(A, B)
    stuck = modes[modes.real > -decay - 1e-9 * max(1.0, decay)]
    if stuck.size:
        raise DesignInfeasibleError(
            f"lmi_gain: the eigenvalues {np.array2string(stuck, precision=6)} of A cannot be moved by any input "
            f"(PBH test) and have real part above -decay = {-decay:g}. Use decay < {-stuck.real.max():.6g}, or "
            "add an input that reaches these modes.")
    n, m = B.shape
    for margin in MARGINS:
        Q = cp.Variable((n, n), symmetric=True)
        Y = cp.Variable((m, n))
        g = cp.Variable()
        target = decay + margin * max(1.0, decay)
        constraints = [
            Q >> np.eye(n),
            symmetric(A @ Q + Q @ A.T + B @ Y + Y.T @ B.T + 2 * target * Q) << 0,
            symmetric(cp.bmat([[Q, Y.T], [Y, g * np.eye(m)]])) >> 0,
        ]
        solve_lmi(cp.Problem(cp.Minimize(g), constraints), f"a gain with spectral abscissa <= {-decay:g}",
                  "Use a smaller `decay`.")
        K = np.linalg.solve(Q.value, Y.value.T).T  # Y Q^{-1}, Q symmetric
        if np.linalg.eigvals(A + B @ K).real.max() <= -decay:
            break
    else:
        raise DesignInfeasibleError(
            f"lmi_gain: the solver's answer misses the decay {decay:g} by more than its safety margin; the problem "
            "is badly scaled or at the edge of feasibility. Use a smaller `decay` or rescale the states.")
    norm = np.linalg.norm(K, 2)
    if max_gain is not None and norm > max_gain:
        raise DesignInfeasibleError(
            f"lmi_gain: the smallest-norm gain the LMI finds for decay {decay:g} has ||K||_2 = {norm:.3g} "
            f"(certified bound {np.sqrt(max(g.value, 0.0)):.3g}), above max_gain={max_gain:g}. Use a smaller "
            "`decay` or a larger `max_gain`.")
    return K
