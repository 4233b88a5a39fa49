"""The spectrum of a lifted loop as a result: :class:`LoopStability`, the dense path and the modes' condition numbers.

:func:`spectrum` takes all eigenvalues of the lifted matrix (LAPACK);
:func:`~linpred.analysis.sampled.stability.loop_stability` proves the dominant ones
when that is cheaper. Either way each mode kept gets its eigenvalue condition
number, from the null vectors of the ``(n + m)`` characteristic matrix at an
``O(N (n + m))`` cost: a matched loop's delay lines make the zero eigenvalue a
large Jordan block, which rounding spreads into a ring of meaningless modes,
and the result says so.
"""

from dataclasses import dataclass

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._result import Result
from ..blas import limited
from ._winding import Characteristic
from .loop import AnalyzedLoop
from .period import PeriodicLoop

__all__ = ["LoopStability", "spectrum"]

_ILL = 1e8  # eigenvalue condition number beyond which a mode is not meaningful on its own


@dataclass(frozen=True, eq=False, repr=False)
class LoopStability(Result):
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
    method : str
        ``"certified"``: the modes were found by Newton on ``det T(z)`` and a
        count by the argument principle proved that no eigenvalue of modulus
        above ``certified_radius`` was missed; ``"dense"``: all eigenvalues
        of the lifted matrix (LAPACK); ``"periodic"``: all eigenvalues of the
        period map of a loop with delay schedules, as factors per sample
        (``mu^(1/N)``, ``N`` samples a period).
    certified_radius : float
        Every eigenvalue of modulus above it is in `modes`. For
        ``"certified"``: the circle of the count, below the modes kept, or,
        when only the spectral radius could be proved within the budget, just
        above the largest mode (``1e-10`` relative: nothing lies outside it,
        and `modes` holds the dominant mode or pair). For ``"dense"`` and
        ``"periodic"``: the largest modulus of the eigenvalues left out, 0 if
        none was.
    condition : numpy.ndarray of float or None
        Eigenvalue condition number of each mode (``||w|| ||v|| / |w^H v|``
        with its left and right eigenvectors; ``inf`` for a defective one;
        None for ``"periodic"``). A
        rounding-level change of the loop (``eps ||M||``) can move a mode by
        about ``condition * eps ||M||``: modes with a condition above ``1e8``
        are numerically meaningless one by one. They are the clusters that
        rounding spreads from a defective eigenvalue, such as the zero
        eigenvalue of the delay lines of a matched loop (the summary says so).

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
    method: str = "dense"
    certified_radius: float = 0.0
    condition: np.ndarray | None = None

    _repr_fields = ("spectral_radius", "rate", "stable", "order", "method")

    def __float__(self) -> float:
        return self.spectral_radius

    @property
    def summary(self) -> str:
        """The verdict in words."""
        verdict = "stable" if self.stable else "UNSTABLE"
        speed = (f"|x| decays like exp({self.rate:.4g} t)" if self.rate < 0
                 else f"|x| grows like exp({self.rate:.4g} t)")
        matrix = "per sample of the period map" if self.method == "periodic" else "of the lifted matrix"
        text = (f"Sampled loop {verdict}: spectral radius {self.spectral_radius:.10g} {matrix} "
                f"(order {self.order}, dt={self.dt:g}, {self.method}); {speed}. Dominant mode z = {self.modes[0]:.6g} "
                f"(s = ln(z)/dt = {np.log(complex(self.modes[0])) / self.dt:.4g}).")
        if self.condition is not None:
            ill = np.flatnonzero(~(self.condition <= _ILL))
            if ill.size and ill[0] == 0:
                text += (f" The dominant mode is ill-conditioned (condition {self.condition[0]:.2g}): rounding of the "
                         "loop matrix may move it noticeably.")
            elif ill.size:
                text += (f" modes[{ill[0]}:] are ill-conditioned (condition up to {self.condition[ill].max():.2g}), "
                         f"a cluster that rounding spreads from a defective eigenvalue (the delay lines' zeros of a "
                         f"matched loop): not meaningful one by one.")
        return text


def _sorted_modes(eigenvalues: NDArray[Any]) -> NDArray[Any]:
    """Eigenvalues by decreasing modulus, each conjugate pair with the positive imaginary part first."""
    return eigenvalues[np.lexsort((-eigenvalues.imag, -np.round(np.abs(eigenvalues), 13)))]


def spectrum(loop: AnalyzedLoop | PeriodicLoop, count: int = 10) -> LoopStability:
    """:class:`LoopStability` of a loop from all eigenvalues of ``M`` (see :func:`loop_stability`).

    A :class:`~linpred.exact.period.PeriodicLoop` of ``N`` phases gives the
    eigenvalues ``mu`` of its period map as factors per sample,
    ``mu^(1/N)`` (principal root), ``method = "periodic"``, without
    condition numbers (they come from the characteristic matrix ``T(z)`` of
    a constant loop, which the period map has not).

    Parameters
    ----------
    loop : LiftedLoop or PeriodicLoop
    count : int, optional
        Number of dominant modes kept.

    Returns
    -------
    LoopStability

    Examples
    --------
    >>> import linpred
    >>> from linpred.analysis.sampled.stability import spectrum
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> spectrum(linpred.lifted_loop(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)), 2).method
    'dense'
    """
    with limited("dense" if loop.order >= 1000 else "loop"):
        eigenvalues = np.linalg.eigvals(loop.M).astype(complex)
    periodic = isinstance(loop, PeriodicLoop)
    if isinstance(loop, PeriodicLoop):
        eigenvalues = eigenvalues ** (1.0 / loop.phases)
    eigenvalues = _sorted_modes(eigenvalues)
    rest = np.abs(eigenvalues[count:])
    return _result(eigenvalues[:count], loop, "periodic" if periodic else "dense", float(rest.max(initial=0.0)))


def _result(modes: NDArray[np.complex128], loop: AnalyzedLoop | PeriodicLoop, method: str, certified_radius: float,
            char: Characteristic | None = None) -> LoopStability:
    radius = float(np.abs(modes[0]))
    rate = float(np.log(radius) / loop.dt) if radius > 0 else -np.inf
    condition = None
    if not isinstance(loop, PeriodicLoop):
        char = Characteristic(loop.characteristic_coefficients(), loop.dynamic) if char is None else char
        condition = _conditions(loop, char, modes)
    return LoopStability(radius, rate, radius < 1, modes, loop.dt, loop.order, method, float(certified_radius),
                         condition)


def _conditions(loop: AnalyzedLoop, char: Characteristic, modes: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Eigenvalue condition numbers of `modes`, from the null vectors of ``T`` (``O(N (n + m))`` each, all at once).

    With ``T(z) [x; u] = 0`` the right eigenvector of ``M`` is ``x`` then
    ``u_{k-l}[j] = z^-l u[j]``; with ``[a; g]^H T(z) = 0`` the left one is
    ``a`` then ``b_l = (h_l + b_{l+1}) / z`` per channel, ``h = a^H P + g^H c``
    (``P`` the plant's rows, ``c`` the controller's), from the deepest lag up.
    The same holds for every register of a loop (``loop.rows``: its dynamic
    rows then the rows of the current values its registers store; the
    measurements in flight of an observer-based loop included). A mode so
    close to 0 that ``T`` is not finite there (``z^-l`` overflows) is left
    at ``inf``, as is the nilpotent part (``|z| < 1e-8``: defective).
    """
    n, N = loop.dynamic, loop.order
    result = np.full(modes.size, np.inf)
    live = np.flatnonzero(np.abs(modes) >= 1e-8)  # the nilpotent part: defective, its powers leave the float range
    with np.errstate(all="ignore"):
        values, _ = char.values(modes[live])
        finite = np.isfinite(values).all(axis=(1, 2))
        live, values = live[finite], values[finite]
        if live.size == 0:
            return result
        z = modes[live]
        U, _, Vh = np.linalg.svd(values)
        x, y = Vh[:, -1].conj(), U[:, :, -1]
        right, left = np.zeros((z.size, N), complex), np.zeros((z.size, N), complex)
        right[:, :n], left[:, :n] = x[:, :n], y[:, :n].conj()
        h = y.conj() @ loop.rows
        for j, (start, lags) in enumerate(zip(loop.offsets, loop.lags)):
            right[:, start:start + lags] = _geometric(1 / z, lags) * (x[:, n + j] / z)[:, None]
            left[:, start:start + lags] = _backward(h[:, start:start + lags], z)
        value = (np.linalg.norm(left, axis=1) * np.linalg.norm(right, axis=1)
                 / np.abs(np.sum(left * right, axis=1)))
    result[live] = np.where(np.isfinite(value), value, np.inf)
    return result


def _geometric(ratio: complex | NDArray[np.complex128], count: int) -> NDArray[np.complex128]:
    """``ratio^l`` for ``l = 0 .. count - 1`` by a running product (no overflow before the values do); one row per
    entry of an array `ratio`."""
    ratios = np.asarray(ratio, complex)
    powers: NDArray[np.complex128] = np.empty(ratios.shape + (count,), complex)
    powers[...] = ratios[..., None]
    if count:
        powers[..., 0] = 1
    return np.asarray(np.cumprod(powers, axis=-1), complex)


def _backward(h: NDArray[np.complex128], z: complex | NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Per row ``i`` of `h` (shape (k, count), or (count,) with one `z`), ``b_l = (h_l + b_{l+1}) / z_i`` from the
    last ``l`` down (``b`` past the end is 0), in blocks that keep every ``|z_i|^-B`` finite: on block ``[s, e)``,
    ``b_l = z^(l-s-1) (sum_{l <= l' < e} h_l' z^-(l'-s) + z^-(e-s-1) b_e)``."""
    shape, z = np.shape(h), np.asarray(z, complex).reshape(-1)
    h = np.reshape(h, (z.size, -1))
    count = h.shape[1]
    block = max(1, int(200 / max(float(np.max(-np.log(np.abs(z)), initial=0.0)), 1e-3)))
    b, carry = np.zeros(h.shape, complex), np.zeros(z.size, complex)
    for end in range(count, 0, -block):
        start = max(0, end - block)
        down = _geometric(1 / z, end - start)  # z^-(l' - s)
        tail = np.cumsum((h[:, start:end] * down)[:, ::-1], axis=1)[:, ::-1]
        b[:, start:end] = _geometric(z, end - start) / z[:, None] * (tail + (carry * down[:, -1])[:, None])
        carry = b[:, start]
    return b.reshape(shape)
