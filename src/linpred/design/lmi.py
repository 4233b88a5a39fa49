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

Scaling. Interior-point solvers lose feasible problems that are badly
scaled (states in mixed units, ``||A||`` of ``1e4``, inputs of ``1e-6``, a
chain of integrators asked to decay fast). The LMI is therefore written in
coordinates where a known good closed loop is balanced: a reference gain
``K_0`` (LQR on ``A + (decay + delta) I``, which exists exactly when the
decay is achievable) gives the diagonal scaling ``x = D x_hat`` that
balances ``A + B K_0``; time is measured in units of
``1 / max(||A_hat||, decay)`` and inputs in units that make
``||B_hat|| = 1``. The constraint ``Q >= I`` and the norm bound are
transformed exactly (``Q_hat >= D^{-2}``, up to the homogeneous scale), so
the minimized bound is still that of ``||K||_2`` in the user's coordinates.
Every answer is checked on ``eig(A + B K)``. If the solver still fails, the
reference gain proves the decay achievable, so the function returns a gain
anyway and says what was not minimized (``DesignAccuracyWarning``)
instead of calling a feasible problem infeasible.
"""

import warnings

import numpy as np
from numpy.typing import NDArray

from .._cvx import solve_lmi, symmetric
from .._validation import positive_scalar
from ..linear.system import plant_matrices
from ..errors import DesignAccuracyWarning, DesignInfeasibleError
from ..linear._modes import balancing, unreachable as _unreachable
from .gains import PlantLike, _riccati_gain

__all__ = ["lmi_gain"]

#: Safety margins on the decay tried in turn (relative to the time unit): the solver satisfies constraints
#: only to its tolerance, so the LMI asks for a little more and the result is checked on the eigenvalues.
MARGINS = (1e-6, 1e-4)
#: Extra decay of the reference LQR gain, relative to the time unit.
SHIFT = 1e-2


def _time_unit(M: NDArray[np.float64], decay: float) -> float:
    """``max(||M||_2, decay)``, or 1 when both vanish (no time scale in the problem)."""
    return max(float(np.linalg.norm(M, 2)), decay) or 1.0


def _abscissa(M: NDArray[np.float64]) -> float:
    return float(np.linalg.eigvals(M).real.max())


def _reference_gain(A: NDArray[np.float64], B: NDArray[np.float64], decay: float) -> NDArray[np.float64]:
    """LQR gain of ``(A + (decay + delta) I, B)`` with unit weights in balanced coordinates: decay > `decay`."""
    n, m = B.shape
    d = balancing(A)
    Ab, Bb = A * d / d[:, None], B / d[:, None]
    unit = _time_unit(Ab, decay)
    shifted = Ab + (decay + SHIFT * unit) * np.eye(n)
    return _riccati_gain(shifted, Bb, np.eye(n), np.eye(m), np.zeros((n, m)), np.eye(n), "lmi_gain") / d


def _solve(A: NDArray[np.float64], B: NDArray[np.float64], decay: float, d: NDArray[np.float64],
           exact: bool) -> tuple[NDArray[np.float64], float | None] | tuple[None, None]:
    """The LMI in scaled coordinates; the gain in the user's, with its certified norm bound (None if not exact)."""
    import cvxpy as cp

    n, m = B.shape
    As, Bs = A * d / d[:, None], B / d[:, None]  # x = D x_hat
    unit = _time_unit(As, decay)
    c = np.linalg.norm(Bs, 2) / unit
    Ah, Bh = As / unit, Bs / (unit * c)  # K_hat = c K D
    floor = d ** -2.0 if exact else np.ones(n)  # Q >= I in the user's coordinates is Q_hat >= D^-2
    floor = floor / floor.max()
    for margin in MARGINS:
        Q = cp.Variable((n, n), symmetric=True)
        Y = cp.Variable((m, n))
        h = cp.Variable()
        target = decay / unit + margin
        constraints = [
            Q >> np.diag(floor),
            symmetric(Ah @ Q + Q @ Ah.T + Bh @ Y + Y.T @ Bh.T + 2 * target * Q) << 0,
            symmetric(cp.bmat([[Q, Y.T], [Y, h * np.eye(m)]])) >> 0,
        ]
        try:
            solve_lmi(cp.Problem(cp.Minimize(h), constraints), "", "")
        except DesignInfeasibleError:  # the reference gain proves feasibility: a numerical failure
            continue
        if Q.value is None or Y.value is None or h.value is None:  # no solution to read: as a failure
            continue
        K = np.linalg.solve(Q.value, Y.value.T).T / c / d  # K_hat Q_hat^{-1}, back to u = K x
        if np.all(np.isfinite(K)) and _abscissa(A + B @ K) <= -decay and _abscissa(A + B @ K) < 0:
            bound = float(np.sqrt(max(float(h.value), 0.0) * (d ** -2.0).max()) / c) if exact else None
            return K, bound
    return None, None


def lmi_gain(plant: PlantLike, *, decay: float, max_gain: float | None = None) -> NDArray[np.float64]:
    """Gain ``K`` (``u = K x``) with ``max Re eig(A + B K) <= -decay``, by an LMI.

    Solves ``Q >= I``, ``A Q + Q A^T + B Y + Y^T B^T + 2 decay Q < 0`` and
    ``[[Q, Y^T], [Y, g I]] >= 0`` for the smallest ``g``, and returns
    ``K = Y Q^{-1}``, whose 2-norm is at most ``sqrt(g)`` (module
    documentation), in scaled coordinates (module documentation). The
    eigenvalues of the result are checked, and so is
    ``||K||_2 <= max_gain``.

    Parameters
    ----------
    plant : DelaySystem, control.StateSpace or (A, B)
        The plant.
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
        ``-decay`` (then no gain exists), or if the smallest-norm gain the
        LMI certifies exceeds `max_gain` (the LMI is sufficient, not
        necessary), or if `decay` is so far beyond the plant's time scale
        that no gain reaches it in floating point; the message says what to
        relax.

    Warns
    -----
    DesignAccuracyWarning
        If the solver fails on a problem the reference gain proves
        feasible: the returned gain has the decay, but its norm was not
        minimized.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    >>> K = linpred.lmi_gain((A, B), decay=1.0)
    >>> bool(np.linalg.eigvals(A + B @ K).real.max() <= -1.0)
    True
    >>> linpred.lmi_gain((A, B), decay=1.0, max_gain=0.5)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    linpred.errors.DesignInfeasibleError: lmi_gain: ... ||K||_2 = 2.61 ... Use a smaller `decay` or a larger `max_gain`.
    """
    A, B = plant_matrices(plant)
    if isinstance(decay, (int, float, np.integer, np.floating)) and not isinstance(decay, bool) and decay < 0:
        raise ValueError(f"lmi_gain: `decay` must be a rate >= 0; found {decay:g}. It is the decay itself, not a pole: "
                         f"decay={-decay:g} asks for max Re eig(A + B K) <= {decay:g}.")
    decay = positive_scalar(decay, "decay", allow_zero=True)
    if max_gain is not None:
        max_gain = positive_scalar(max_gain, "max_gain")
    modes = _unreachable(A, B, 1e-9)
    stuck = modes[modes.real > -decay - 1e-9 * max(float(np.linalg.norm(A, 2)), decay)]
    if stuck.size:
        raise DesignInfeasibleError(
            f"lmi_gain: the eigenvalues {np.array2string(stuck, precision=6)} of A cannot be moved by any input "
            f"(PBH test) and have real part above -decay = {-decay:g}. Use decay < {-stuck.real.max():.6g}, or "
            "add an input that reaches these modes.")
    try:
        reference = _reference_gain(A, B, decay)
    except ValueError as error:  # the Riccati equation of A + decay I: no solution to working precision
        scale = float(np.linalg.norm(A, 2))
        raise DesignInfeasibleError(
            f"lmi_gain: no gain reaches `decay` = {decay:g} to working precision: the plant's own time scale is "
            f"||A||_2 = {scale:.3g}, and the Riccati equation of the reference design at that decay has no "
            "solution in floating point. Ask for a smaller decay, or rescale time in the model.") from error
    d = balancing(A + B @ reference)
    K, bound = _solve(A, B, decay, d, exact=True)
    if K is None:
        K, _ = _solve(A, B, decay, d, exact=False)
        what = "in balanced coordinates (not in yours)"
        if K is None:
            K, what = reference, "at all: this is the LQR gain of A + (decay + delta) I"
        warnings.warn(f"lmi_gain: the solver could not minimize the certified norm for decay {decay:g} (a badly "
                      f"conditioned problem); the gain returned has max Re eig(A + B K) = {_abscissa(A + B @ K):.6g} "
                      f"but its norm ||K||_2 = {np.linalg.norm(K, 2):.3g} was not minimized {what}.",
                      DesignAccuracyWarning, stacklevel=2)
    norm = np.linalg.norm(K, 2)
    if max_gain is not None and norm > max_gain:
        certified = f"certified bound {bound:.3g}" if bound is not None else "norm not minimized by the solver"
        raise DesignInfeasibleError(
            f"lmi_gain: the smallest-norm gain the LMI finds for decay {decay:g} has ||K||_2 = {norm:.3g} "
            f"({certified}), above max_gain={max_gain:g}; the LMI is sufficient, not necessary, so a smaller gain "
            "may exist. Use a smaller `decay` or a larger `max_gain`.")
    return K
