"""Exact stability of the sampled loop: the spectrum of the lifted matrix, and a count by the argument principle.

Dense eigenvalues of the minimal lifted matrix are exact (as ``dt -> 0`` the
eigenvalues that matter crowd near ``z = 1``, where Krylov methods stall or
return wrong radii). Whether any eigenvalue lies outside a circle needs far
less: the nonzero spectrum is that of the ``(n + m) x (n + m)`` characteristic
matrix ``T(z)`` of :meth:`~linpred.analysis.loop.LiftedLoop.characteristic_coefficients`,
and the argument principle counts it with one FFT (a discrete Nyquist criterion).
"""

from dataclasses import dataclass

import numpy as np

from .._validation import positive_integer
from .loop import lifted_loop

__all__ = ["LoopStability", "loop_stability", "spectrum", "outside_count", "refine_mode"]


@dataclass(frozen=True, repr=False)
class LoopStability:
    """Exact stability of a sampled loop: the spectrum of its lifted matrix.

    Attributes
    ----------
    spectral_radius : float
        ``rho(M)``; the loop is stable iff ``rho < 1``.
    rate : float
        ``ln(rho) / dt``: the continuous-equivalent growth rate of ``|x|``
        (negative: decay).
    stable : bool
    modes : numpy.ndarray of complex
        The eigenvalues of ``M`` of largest modulus, largest first
        (conjugate pairs together, positive imaginary part first).
    dt : float
    order : int
        Size of the lifted state.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> result = linpred.loop_stability(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> result.stable, result.order, round(float(result), 6)
    (True, 4, 0.894829)
    """

    spectral_radius: float
    rate: float
    stable: bool
    modes: np.ndarray
    dt: float
    order: int

    def __float__(self):
        return self.spectral_radius

    @property
    def summary(self):
        """The verdict in words."""
        verdict = "stable" if self.stable else "UNSTABLE"
        speed = (f"|x| decays like exp({self.rate:.4g} t)" if self.rate < 0
                 else f"|x| grows like exp({self.rate:.4g} t)")
        return (f"Sampled loop {verdict}: spectral radius {self.spectral_radius:.10g} of the lifted matrix "
                f"(order {self.order}, dt={self.dt:g}); {speed}. Dominant mode z = {self.modes[0]:.6g} "
                f"(s = ln(z)/dt = {np.log(self.modes[0]) / self.dt:.4g}).")

    def __repr__(self):
        return (f"LoopStability(spectral_radius={self.spectral_radius:.10g}, rate={self.rate:.6g}, "
                f"stable={self.stable}, order={self.order})")


def _sorted_modes(eigenvalues):
    """Eigenvalues by decreasing modulus, each conjugate pair with the positive imaginary part first."""
    return eigenvalues[np.lexsort((-eigenvalues.imag, -np.round(np.abs(eigenvalues), 13)))]


def loop_stability(plant, controller, dt=None, *, count=10):
    """Exact stability of the sampled loop of `controller` on `plant`, for any mismatch.

    The loop is ``z_{k+1} = M z_k`` on the minimal lifted state of
    :func:`lifted_loop`; it is stable iff the spectral radius of ``M`` is
    below 1. Every eigenvalue is computed (LAPACK, dense): as ``dt -> 0``
    the eigenvalues that matter crowd near ``z = 1``, where Krylov methods
    stall or return wrong radii. The structure is used to keep the matrix
    small: channel ``i`` holds only the ``max(ceil(D_i / dt), L_i)`` inputs
    it needs instead of the controller's ``L`` for every channel, so the
    order is ``n + sum_i N_i`` (about ``n + sum_i D_i / dt``) and the cost
    grows as ``(sum_i D_i / dt)^3``. To decide stability alone, for long
    delays, :func:`outside_count` needs ``O(max_i D_i / dt)`` work instead.

    Parameters
    ----------
    plant : DelaySystem
        The plant, possibly different from the controller's model.
    controller : PredictorFeedback or NominalFeedback
        Linear sampled controller.
    dt : float, optional
        Sample period; default the controller's (required for a
        :class:`~linpred.NominalFeedback`).
    count : int, optional
        Number of dominant modes kept in the result.

    Returns
    -------
    LoopStability

    Examples
    --------
    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> result = linpred.loop_stability(sys, ctrl)
    >>> bool(np.isclose(result.spectral_radius, np.exp(0.1) - 2 * np.expm1(0.1)))  # matched: F + G K
    True
    >>> linpred.loop_stability(sys.with_delays([1.0]), ctrl).stable  # the plant is 0.7 s slower
    False
    """
    count = positive_integer(count, "count")
    return spectrum(lifted_loop(plant, controller, dt), count)


def spectrum(loop, count=10):
    """:class:`LoopStability` of a :class:`LiftedLoop` (see :func:`loop_stability`)."""
    modes = _sorted_modes(np.linalg.eigvals(loop.M))
    radius = float(np.abs(modes[0]))
    rate = float(np.log(radius) / loop.dt) if radius > 0 else -np.inf
    return LoopStability(radius, rate, radius < 1, modes[:count], loop.dt, loop.M.shape[0])


def outside_count(loop, radius=1.0, *, max_points=None):
    """Number of eigenvalues of ``M`` with ``|z| > radius``, by the argument principle; None if unresolved.

    ``det(z I - M) = z^S det T(z)`` (:meth:`LiftedLoop.characteristic_coefficients`),
    so the count outside the circle is ``n`` minus the winding number of
    ``det T`` along it: a discrete Nyquist criterion. ``T`` on ``Q`` points of
    the circle is one FFT of its coefficients; ``Q`` doubles until every
    phase step is below ``pi / 4``. Cost ``O(Q (n + m)^3)`` with ``Q`` of
    order ``max(lags)``, against ``O(N^3)`` for all eigenvalues.

    Parameters
    ----------
    loop : LiftedLoop
    radius : float, optional
        Radius of the circle (> 0).
    max_points : int, optional
        Largest ``Q`` tried; default ``64 (max(lags) + 1)``, beyond which the
        dense spectrum is the cheaper answer. An eigenvalue within about
        ``radius / Q`` of the circle leaves the count unresolved (None).

    Returns
    -------
    int or None

    Examples
    --------
    >>> import linpred
    >>> from linpred.analysis.stability import outside_count
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> outside_count(linpred.lifted_loop(sys, ctrl)), outside_count(linpred.lifted_loop(sys, ctrl), 0.85)
    (0, 1)
    """
    T = loop.characteristic_coefficients()
    n = loop.n
    scaled = T * radius ** -np.arange(T.shape[0])[:, None, None]
    max_points = 64 * T.shape[0] if max_points is None else max_points
    points = 64
    while points < 8 * T.shape[0]:
        points *= 2
    while points <= max_points:
        z = radius * np.exp(2j * np.pi * np.arange(points) / points)
        values = np.fft.fft(scaled, n=points, axis=0)
        values[:, np.arange(n), np.arange(n)] += z[:, None]
        sign, logdet = np.linalg.slogdet(values)
        steps = np.angle(np.roll(sign, -1) / sign)
        if np.abs(steps).max() < np.pi / 4 and np.all(np.isfinite(logdet)):
            return n - int(round(steps.sum() / (2 * np.pi)))
        points *= 2
    return None


def refine_mode(loop, z, *, rtol=1e-14, max_iterations=50):
    """An eigenvalue of ``M`` near `z`, by Newton's method on ``det T(z)``; None if it does not converge.

    The step is ``-1 / trace(T(z)^{-1} T'(z))``, on the ``(n + m)``
    characteristic matrix of :meth:`LiftedLoop.characteristic_coefficients`:
    ``O(max(lags) (n + m)^2)`` per step, against ``O(N^3)`` for all eigenvalues.

    Parameters
    ----------
    loop : LiftedLoop
    z : complex
        Starting point (nonzero).
    rtol : float, optional
        Stop when the step is below ``rtol |z|``.
    max_iterations : int, optional

    Returns
    -------
    complex or None

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.analysis.stability import refine_mode
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> loop = linpred.lifted_loop(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> bool(np.isclose(refine_mode(loop, 0.8), np.exp(0.1) - 2 * np.expm1(0.1), rtol=1e-13))
    True
    """
    T = loop.characteristic_coefficients()
    lags = np.arange(T.shape[0])
    eye = np.eye(loop.n)
    z = complex(z)
    for _ in range(max_iterations):
        if z == 0 or not np.isfinite(z):
            return None
        Tz = np.tensordot(z ** -lags, T, axes=1)
        Tz[:loop.n, :loop.n] += z * eye
        dT = np.tensordot(-lags * z ** (-lags - 1.0), T, axes=1)
        dT[:loop.n, :loop.n] += eye
        try:
            step = 1 / np.trace(np.linalg.solve(Tz, dT))
        except np.linalg.LinAlgError:  # z is an eigenvalue to working precision
            return z
        z -= step
        if abs(step) <= rtol * abs(z):
            return z
    return None
