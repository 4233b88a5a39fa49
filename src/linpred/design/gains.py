"""Delay-free gain design in the convention ``u = K x``.

python-control's :func:`control.place` and :func:`control.lqr` return a gain
for ``u = -K x``; the wrappers here flip the sign, so that the delay-free
closed loop is always ``A + B K``. Every function takes either the matrices
``(A, B, ...)`` or a system ``(sys, ...)`` (a :class:`~linpred.DelaySystem`
or a continuous-time :class:`control.StateSpace`).
"""

import numpy as np

from .._validation import plant_matrices, real_array
from ..errors import NotStabilizableError

__all__ = ["uncontrollable_modes", "is_stabilizable", "place_gain", "lqr_gain"]

#: Default relative tolerance of the PBH rank test.
PBH_TOL = 1e-9


def _pbh_defect(A, B, eigenvalues):
    """Smallest singular value of ``[lambda I - A, B]`` for each eigenvalue, relative to ``|[A, B]|``."""
    n = A.shape[0]
    scale = max(1.0, np.linalg.norm(np.hstack([A, B]), 2))
    return np.array([
        np.linalg.svd(np.hstack([lam * np.eye(n) - A, B]), compute_uv=False)[-1] / scale
        for lam in eigenvalues
    ])


def uncontrollable_modes(*args, tol=PBH_TOL):
    """Eigenvalues of ``A`` that no input can move (PBH test).

    An eigenvalue ``lambda`` of ``A`` is uncontrollable when
    ``sigma_min([lambda I - A, B]) <= tol * max(1, ||[A, B]||_2)``.

    Parameters
    ----------
    A, B : array_like
        Plant matrices, or a single system `sys` in their place.
    tol : float, optional
        Relative tolerance of the rank test (default 1e-9).

    Returns
    -------
    numpy.ndarray
        The uncontrollable eigenvalues (complex), possibly empty.

    Examples
    --------
    >>> import linpred
    >>> linpred.uncontrollable_modes([[1, 0], [0, -2]], [[1], [0]])
    array([-2.+0.j])
    """
    A, B, _ = plant_matrices(args, (), "uncontrollable_modes")
    eigenvalues = np.linalg.eigvals(A).astype(complex)
    return eigenvalues[_pbh_defect(A, B, eigenvalues) <= tol]


def is_stabilizable(*args, tol=PBH_TOL):
    """Whether some gain ``K`` makes ``A + B K`` Hurwitz.

    PBH test on the eigenvalues of ``A`` with nonnegative real part (real
    part ``>= -tol * max(1, ||A||_2)``, so that a marginal mode computed as
    ``-1e-17`` counts as marginal); see :func:`uncontrollable_modes` for the
    rank tolerance.

    Parameters
    ----------
    A, B : array_like
        Plant matrices, or a single system `sys` in their place.
    tol : float, optional
        Relative tolerance (default 1e-9).

    Returns
    -------
    bool

    Examples
    --------
    >>> import linpred
    >>> linpred.is_stabilizable([[1, 0], [0, -2]], [[1], [0]])
    True
    >>> linpred.is_stabilizable([[1, 0], [0, 2]], [[1], [0]])
    False
    """
    A, B, _ = plant_matrices(args, (), "is_stabilizable")
    return _unstabilizable_modes(A, B, tol).size == 0


def _unstabilizable_modes(A, B, tol):
    modes = uncontrollable_modes(A, B, tol=tol)
    return modes[modes.real >= -tol * max(1.0, np.linalg.norm(A, 2))]


def _require_stabilizable(A, B, func):
    modes = _unstabilizable_modes(A, B, PBH_TOL)
    if modes.size:
        raise NotStabilizableError(
            f"{func}: the pair (A, B) is not stabilizable; no gain moves the eigenvalues "
            f"{np.array2string(modes, precision=6)} of A (PBH test). Add an input that reaches "
            "these modes, or remove them from the model if they are not part of the plant.",
            modes,
        )


def place_gain(*args):
    """Gain ``K`` (``u = K x``) that puts the eigenvalues of ``A + B K`` at `poles`.

    Calls :func:`control.place` (Tits-Yang) and flips its sign: python-control
    returns ``K_ct`` for ``u = -K_ct x``, this returns ``K = -K_ct``.

    Parameters
    ----------
    A, B : array_like
        Plant matrices, or a single system `sys` in their place.
    poles : array_like, shape (n,)
        Desired closed-loop eigenvalues; complex ones in conjugate pairs.

    Returns
    -------
    K : numpy.ndarray, shape (m, n)

    Raises
    ------
    NotStabilizableError
        If ``A`` has uncontrollable eigenvalues, which no gain moves.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> A, B = [[0, 1], [0, 0]], [[0], [1]]
    >>> K = linpred.place_gain(A, B, [-1, -2])
    >>> np.sort(np.linalg.eigvals(np.array(A) + np.array(B) @ K).real).round(8)
    array([-2., -1.])
    """
    import control

    A, B, (poles,) = plant_matrices(args, ("poles",), "place_gain")
    n = A.shape[0]
    poles = np.atleast_1d(np.asarray(poles))
    if poles.ndim != 1 or poles.size != n:
        raise ValueError(f"`poles` must hold one eigenvalue per state, {n} in all; found shape {poles.shape}.")
    if not np.all(np.isfinite(poles)):
        raise ValueError(f"`poles` must be finite; found {poles}.")
    if np.iscomplexobj(poles) and not np.allclose(np.sort_complex(poles), np.sort_complex(poles.conj())):
        raise ValueError(f"`poles` must come in complex-conjugate pairs for a real gain; found {poles}.")
    modes = uncontrollable_modes(A, B)
    if modes.size:
        raise NotStabilizableError(
            f"place_gain: the eigenvalues {np.array2string(modes, precision=6)} of A are uncontrollable "
            "and cannot be moved (PBH test). If they are stable, design with lqr_gain or lmi_gain instead.",
            modes,
        )
    try:
        return -control.place(A, B, poles)
    except ValueError as exc:
        raise ValueError(f"place_gain: python-control could not place {poles}: {exc}. Poles may repeat "
                         f"at most rank(B) = {np.linalg.matrix_rank(B)} times; move them apart slightly.") from exc


def lqr_gain(*args):
    """Linear-quadratic regulator gain ``K`` (``u = K x``).

    Minimizes ``integral x'Qx + u'Ru dt`` for the delay-free plant through
    :func:`control.lqr` and flips its sign (python-control returns the gain
    of ``u = -K_ct x``).

    Parameters
    ----------
    A, B : array_like
        Plant matrices, or a single system `sys` in their place.
    Q : array_like, shape (n, n)
        Symmetric positive semidefinite state weight.
    R : array_like, shape (m, m)
        Symmetric positive definite input weight.

    Returns
    -------
    K : numpy.ndarray, shape (m, n)

    Raises
    ------
    NotStabilizableError
        If ``(A, B)`` is not stabilizable.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> K = linpred.lqr_gain([[0.0]], [[1.0]], [[1.0]], [[1.0]])  # Riccati: S = 1, K = -R^-1 B' S
    >>> K.round(8)
    array([[-1.]])
    """
    import control

    A, B, (Q, R) = plant_matrices(args, ("Q", "R"), "lqr_gain")
    n, m = B.shape
    Q = real_array(Q, "Q", (n, n), fix="Q weighs the states: n x n.")
    R = real_array(R, "R", (m, m), fix="R weighs the inputs: m x m.")
    for name, W, lowest in (("Q", Q, 0.0), ("R", R, None)):
        if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(W).max())):
            raise ValueError(f"`{name}` must be symmetric; found asymmetry {np.abs(W - W.T).max():.3g}.")
        smallest = np.linalg.eigvalsh(W).min()
        scale = 1e-12 * max(1.0, np.abs(W).max())
        if (lowest is None and smallest <= scale) or (lowest is not None and smallest < -scale):
            kind = "positive definite" if lowest is None else "positive semidefinite"
            raise ValueError(f"`{name}` must be {kind}; found smallest eigenvalue {smallest:.3g}.")
    _require_stabilizable(A, B, "lqr_gain")
    K, _, _ = control.lqr(A, B, Q, R)
    return -np.asarray(K)
