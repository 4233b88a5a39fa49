"""Delay-free gain design in the convention ``u = K x``.

python-control's :func:`control.place` and :func:`control.lqr` return a gain
for ``u = -K x``; the wrappers here flip the sign, so that the delay-free
closed loop is always ``A + B K``. Every function takes the plant as one
argument: a :class:`~linpred.DelaySystem`, a continuous-time
:class:`control.StateSpace`, or a pair ``(A, B)``.

Each result is checked on the numbers: :func:`place_gain` compares the
achieved ``eig(A + B K)`` with the request, :func:`lqr_gain` checks that the
gain stabilizes. Rank and definiteness tests are relative to the scale of
the data (after balancing ``A``), so a plant written in other units gets the
same answer.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_scalar, real_array, shown
from ..linear._modes import place as _place
from ..linear._modes import unreachable as _unreachable
from ..linear.system import DelaySystem, plant_matrices
from ..errors import DesignAccuracyWarning, NotStabilizableError, UnstableGainWarning

__all__ = ["uncontrollable_modes", "is_stabilizable", "place_gain", "lqr_gain"]

if TYPE_CHECKING:  # python-control is imported when a gain is designed, not with linpred
    from control import StateSpace

#: What the design functions take as the plant: a DelaySystem, a continuous-time StateSpace or a pair (A, B).
PlantLike = Union[DelaySystem, "StateSpace", tuple[ArrayLike, ArrayLike]]

#: Default relative tolerance of the PBH rank tests.
PBH_TOL = 1e-9
#: Relative error of the achieved poles above which :func:`place_gain` warns (for a simple pole).
PLACE_RTOL = 1e-6
#: Weights whose eigenvalues fall below this fraction of the largest are treated as singular.
WEIGHT_RTOL = 100 * np.finfo(float).eps


def uncontrollable_modes(plant: PlantLike, *, tol: float = PBH_TOL) -> NDArray[np.complex128]:
    """Eigenvalues of ``A`` that no input can move (PBH test).

    After balancing ``A`` (a diagonal similarity, which changes no
    eigenvalue and no controllability), an eigenvalue ``lambda`` is
    uncontrollable when ``sigma_min([lambda I - A, B]) <= tol ||[A, B]||_2``.

    Parameters
    ----------
    plant : DelaySystem, control.StateSpace or (A, B)
        The plant.
    tol : float, optional
        Relative tolerance of the rank test (default 1e-9).

    Returns
    -------
    numpy.ndarray
        The uncontrollable eigenvalues (complex), possibly empty.

    Examples
    --------
    >>> import linpred
    >>> linpred.uncontrollable_modes(([[1, 0], [0, -2]], [[1], [0]]))
    array([-2.+0.j])
    """
    A, B = plant_matrices(plant)
    return _unreachable(A, B, positive_scalar(tol, "tol", allow_zero=True))


def _unstabilizable_modes(A: NDArray[np.float64], B: NDArray[np.float64], tol: float) -> NDArray[np.complex128]:
    modes = _unreachable(A, B, tol)
    return modes[modes.real >= -tol * np.linalg.norm(A, 2)]


def is_stabilizable(plant: PlantLike, *, tol: float = PBH_TOL) -> bool:
    """Whether some gain ``K`` makes ``A + B K`` Hurwitz.

    PBH test (:func:`uncontrollable_modes`) on the eigenvalues of ``A``
    with real part ``>= -tol ||A||_2``, so that a marginal mode computed as
    ``-1e-17`` counts as marginal.

    Parameters
    ----------
    plant : DelaySystem, control.StateSpace or (A, B)
        The plant.
    tol : float, optional
        Relative tolerance (default 1e-9).

    Returns
    -------
    bool

    Examples
    --------
    >>> import linpred
    >>> linpred.is_stabilizable(([[1, 0], [0, -2]], [[1], [0]]))
    True
    >>> linpred.is_stabilizable(([[1, 0], [0, 2]], [[1], [0]]))
    False
    """
    A, B = plant_matrices(plant)
    return _unstabilizable_modes(A, B, positive_scalar(tol, "tol", allow_zero=True)).size == 0


def _require_stabilizable(A: NDArray[np.float64], B: NDArray[np.float64], func: str) -> None:
    modes = _unstabilizable_modes(A, B, PBH_TOL)
    if modes.size:
        raise NotStabilizableError(
            f"{func}: the pair (A, B) is not stabilizable; no gain moves the eigenvalues "
            f"{np.array2string(modes, precision=6)} of A (PBH test). Add an input that reaches "
            "these modes, or remove them from the model if they are not part of the plant.",
            modes,
        )


def _check_poles(poles: object, n: int) -> NDArray[np.complex128]:
    array = np.atleast_1d(np.asarray(poles))
    if array.dtype.kind not in "iufc":
        raise TypeError(f"`poles` must be real or complex numbers; found {shown(poles)}.")
    if array.ndim != 1 or array.size != n:
        raise ValueError(f"`poles` must hold one eigenvalue per state, {n} in all; found shape {array.shape}.")
    array = array.astype(complex)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"`poles` must be finite; found {poles}.")
    scale = np.abs(array).max()
    if _matching_error(array, array.conj(), scale).max() > 1e-12:
        raise ValueError(f"`poles` must come in complex-conjugate pairs for a real gain; found {poles}.")
    return array


def _matching_error(achieved: NDArray[np.complex128], requested: NDArray[np.complex128],
                    floor: float) -> NDArray[np.float64]:
    """Relative error of each requested value, matched one to one with `achieved` (assignment on distances)."""
    from scipy.optimize import linear_sum_assignment

    distance = np.abs(achieved[:, None] - requested[None, :])
    rows, cols = linear_sum_assignment(distance)
    error = np.empty(requested.size)
    error[cols] = distance[rows, cols] / np.maximum(np.abs(requested[cols]), max(floor, np.finfo(float).tiny))
    return error


def place_gain(plant: PlantLike, poles: ArrayLike) -> NDArray[np.float64]:
    """Gain ``K`` (``u = K x``) that puts the eigenvalues of ``A + B K`` at `poles`.

    Calls :func:`control.place` (Tits-Yang) and flips its sign: python-control
    returns ``K_ct`` for ``u = -K_ct x``, this returns ``K = -K_ct``. A pole
    repeated more than ``rank(B)`` times, which Tits-Yang refuses, is placed
    by Ackermann's formula through one combination of the inputs. The
    achieved eigenvalues are then matched one to one with the request; a
    relative error above ``1e-6`` (above ``(1000 eps)^(1/k)`` for a pole of
    multiplicity ``k``, which no computed eigenvalue can beat) gives a
    :class:`~linpred.errors.DesignAccuracyWarning` that states the error.

    Parameters
    ----------
    plant : DelaySystem, control.StateSpace or (A, B)
        The plant.
    poles : array_like, shape (n,)
        Desired closed-loop eigenvalues; complex ones in conjugate pairs.

    Returns
    -------
    K : numpy.ndarray, shape (m, n)

    Raises
    ------
    NotStabilizableError
        If ``A`` has uncontrollable eigenvalues, which no gain moves.

    Warns
    -----
    DesignAccuracyWarning
        If the achieved eigenvalues miss the request (ill-conditioned placement).
    UnstableGainWarning
        If a requested pole has ``Re >= 0``: the poles are the eigenvalues of
        ``A + B K`` themselves (negative for a decaying loop, as with
        :func:`control.place`), not decay rates.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    >>> K = linpred.place_gain((A, B), [-1, -2])
    >>> np.sort(np.linalg.eigvals(A + B @ K).real).round(8)
    array([-2., -1.])
    >>> linpred.place_gain((A, B), [-1, -1]).round(8)  # a double pole: Ackermann
    array([[-1., -2.]])
    """
    A, B = plant_matrices(plant)
    n, m = B.shape
    poles = _check_poles(poles, n)
    modes = _unreachable(A, B, PBH_TOL)
    if modes.size:
        raise NotStabilizableError(
            f"place_gain: the eigenvalues {np.array2string(modes, precision=6)} of A are uncontrollable "
            "and cannot be moved (PBH test). If they are stable, design with lqr_gain or lmi_gain instead.",
            modes,
        )
    if np.any(poles.real >= 0):
        def listed(values: NDArray[np.complex128]) -> str:
            return "[" + ", ".join(f"{v.real:g}" if v.imag == 0 else f"{v:g}" for v in values) + "]"

        guess = f" Did you mean {listed(-poles.conj())}?" if np.all(poles.real > 0) else ""
        warnings.warn(f"place_gain: the requested poles {listed(poles)} include some with Re >= 0, so A + B K will "
                      "not be Hurwitz and no predictor will stabilize the loop. The poles are the eigenvalues of "
                      f"A + B K themselves (negative for a decaying loop, as with control.place), not decay rates."
                      f"{guess}", UnstableGainWarning, stacklevel=2)
    request = poles.real if np.all(poles.imag == 0) else poles
    scale = max(np.abs(poles).max(), np.linalg.norm(A, 2))
    multiplicity = (np.abs(poles[:, None] - poles[None, :]) <= 1e-12 * scale).sum(axis=1)
    placed = _place(A, B, request, PBH_TOL)
    if placed is None:
        raise ValueError(f"place_gain: a pole of `poles` repeats {multiplicity.max()} times, more than rank(B) = "
                         f"{np.linalg.matrix_rank(B)}, and no single input direction reaches every mode. Move the "
                         "repeated poles apart slightly (for example by 1e-3 relative).")
    K = -placed
    error = _matching_error(np.linalg.eigvals(A + B @ K).astype(complex), poles, np.finfo(float).eps * scale)
    allowed = np.maximum(PLACE_RTOL, (1e3 * np.finfo(float).eps) ** (1.0 / multiplicity))
    if np.any(error > allowed):
        j = int(np.argmax(error / allowed))
        warnings.warn(
            f"place_gain: the achieved eigenvalues of A + B K miss the requested poles by up to {error.max():.3g} "
            f"relative (pole {poles[j]:.6g}: error {error[j]:.3g}); the placement is ill-conditioned "
            f"(||K||_2 = {np.linalg.norm(K, 2):.3g}). Spread the poles less, bring them closer to the "
            "eigenvalues of A, or use lqr_gain / lmi_gain.", DesignAccuracyWarning, stacklevel=2)
    return K


def _check_weights(Q: ArrayLike, R: ArrayLike, N: ArrayLike | None, n: int,
                   m: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    Q = real_array(Q, "Q", (n, n), fix="Q weighs the states: n x n.")
    R = real_array(R, "R", (m, m), fix="R weighs the inputs: m x m.")
    N = np.zeros((n, m)) if N is None else real_array(N, "N", (n, m), fix="N weighs x'N u: n x m.")
    for name, W in (("Q", Q), ("R", R)):
        asymmetry = np.abs(W - W.T).max()
        if asymmetry > 1e-10 * np.abs(W).max():
            raise ValueError(f"`{name}` must be symmetric; found asymmetry {asymmetry:.3g} for entries up to "
                             f"{np.abs(W).max():.3g}. Pass (W + W.T) / 2 if the asymmetry is rounding.")
    eig_R = np.linalg.eigvalsh(R)
    if eig_R.min() <= WEIGHT_RTOL * max(eig_R.max(), 0.0) or eig_R.max() <= 0:
        raise ValueError(f"`R` must be positive definite; found smallest eigenvalue {eig_R.min():.3g} (largest "
                         f"{eig_R.max():.3g}). Every input needs a positive weight.")
    reduced = Q - N @ np.linalg.solve(R, N.T)  # Schur complement of R in [[Q, N], [N', R]]
    reduced = (reduced + reduced.T) / 2
    eig = np.linalg.eigvalsh(reduced)
    if eig.min() < -WEIGHT_RTOL * max(np.abs(np.linalg.eigvalsh(Q)).max(), np.abs(eig).max()):
        what = "Q - N R^-1 N'" if np.any(N) else "Q"
        raise ValueError(f"`Q` must make {what} positive semidefinite; found smallest eigenvalue {eig.min():.3g}. "
                         "The cost x'Qx + 2x'Nu + u'Ru must be nonnegative.")
    return Q, R, N, reduced


def _riccati_gain(A: NDArray[np.float64], B: NDArray[np.float64], Q: NDArray[np.float64], R: NDArray[np.float64],
                  N: NDArray[np.float64], reduced: NDArray[np.float64], func: str) -> NDArray[np.float64]:
    """The stabilizing LQR gain ``u = K x`` by scipy's Schur method, checked; clear errors otherwise."""
    from scipy.linalg import solve_continuous_are

    At = A - B @ np.linalg.solve(R, N.T)
    weight = np.linalg.norm(reduced, 2)
    # Detectability ignores Q's scale.
    C = reduced * ((np.linalg.norm(At, 2) or 1.0) / weight) if weight > 0 else reduced
    unseen = _unreachable(At.T, C.T, PBH_TOL)
    marginal = unseen[np.abs(unseen.real) <= PBH_TOL * max(np.linalg.norm(At, 2), np.abs(unseen).max(initial=0.0))]
    fix = ("Weigh these modes in Q (for example Q + 1e-6 * ||Q|| * I makes (A, Q) detectable), or design with "
           "place_gain or lmi_gain.")
    if marginal.size:
        raise ValueError(f"{func}: Q does not weigh the modes {np.array2string(marginal, precision=6)} of A on the "
                         f"imaginary axis ((A, Q) is not detectable there), so the LQR cost leaves them where they are "
                         f"and no stabilizing Riccati solution exists. {fix}")
    try:
        r = np.linalg.norm(R, 2)  # the gain is invariant under (Q, N, R) / r; scipy is accurate for ||R|| = 1
        with np.errstate(all="ignore"):
            S = solve_continuous_are(A, B, Q / r, R / r, s=N / r)
        K = -np.linalg.solve(R / r, B.T @ S + N.T / r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"{func}: the Riccati equation has no stabilizing solution to working precision ({exc}); "
                         f"modes of A that Q does not weigh: {np.array2string(unseen, precision=6)}. {fix}") from None
    abscissa = np.linalg.eigvals(A + B @ K).real.max() if np.all(np.isfinite(K)) else np.inf
    if not abscissa < 0:
        raise ValueError(f"{func}: the Riccati solution does not stabilize (max Re eig(A + B K) = {abscissa:.3g}); "
                         f"modes of A that Q does not weigh: {np.array2string(unseen, precision=6)}. {fix}")
    return K


def lqr_gain(plant: PlantLike, Q: ArrayLike, R: ArrayLike, *, N: ArrayLike | None = None) -> NDArray[np.float64]:
    """Linear-quadratic regulator gain ``K`` (``u = K x``).

    Minimizes ``integral x'Qx + 2 x'N u + u'Ru dt`` for the delay-free plant,
    as :func:`control.lqr` does, and flips its sign (python-control returns
    the gain of ``u = -K_ct x``). The Riccati equation is solved by scipy's
    balanced Schur method; the result is checked to stabilize. Definiteness
    and symmetry are tested relative to the weights' own scale, so
    ``R = 1e-14 I`` is as valid as ``R = I``.

    Parameters
    ----------
    plant : DelaySystem, control.StateSpace or (A, B)
        The plant.
    Q : array_like, shape (n, n)
        Symmetric positive semidefinite state weight.
    R : array_like, shape (m, m)
        Symmetric positive definite input weight.
    N : array_like, shape (n, m), optional
        Cross weight; ``Q - N R^-1 N'`` must be positive semidefinite.

    Returns
    -------
    K : numpy.ndarray, shape (m, n)

    Raises
    ------
    NotStabilizableError
        If ``(A, B)`` is not stabilizable.
    ValueError
        If ``Q`` leaves a mode on the imaginary axis unweighted (no
        stabilizing solution exists), or a weight has the wrong shape, is not
        symmetric or not definite.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> K = linpred.lqr_gain(([[0.0]], [[1.0]]), [[1.0]], [[1.0]])  # Riccati: S = 1, K = -R^-1 B' S
    >>> K.round(8)
    array([[-1.]])
    """
    A, B = plant_matrices(plant)
    n, m = B.shape
    Q, R, N, reduced = _check_weights(Q, R, N, n, m)
    _require_stabilizable(A, B, "lqr_gain")
    return _riccati_gain(A, B, Q, R, N, reduced, "lqr_gain")
