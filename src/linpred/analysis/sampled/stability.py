"""Exact stability of the sampled loop: the spectrum of the lifted matrix, or its dominant modes, proved.

Dense eigenvalues of the minimal lifted matrix are exact (as ``dt -> 0`` the
eigenvalues that matter crowd near ``z = 1``, where Krylov methods stall or
return wrong radii), at ``O(N^3)``. Whether any eigenvalue lies outside a
circle needs far less: the nonzero spectrum is that of the ``(n + m) x (n + m)``
characteristic matrix ``T(z)`` of
:meth:`~linpred.exact.lifted.LiftedLoop.characteristic_coefficients`, and
the argument principle counts it without aliasing (:mod:`._winding`). For long
delays :func:`loop_stability` uses both: Newton on ``det T`` from the spectrum
of a coarser loop, then a count that proves no eigenvalue was missed, within a
budget of work below that of the dense solve it replaces.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...blas import limited
from ..._validation import positive_integer
from ...errors import UnstableGainWarning
from ...loop.form import LinearForm, linear_form_of
from ...linear.controllers import NominalFeedback, PredictorFeedback
from ...linear.observer import ObserverPredictorFeedback
from ...exact._spectrum import LoopStability, _result, _sorted_modes, spectrum
from ...exact._winding import Characteristic
from ...exact.loop import AnalyzedLaw, AnalyzedLoop, _check, checked_form, make_loop
from ...exact.period import PeriodicLoop, is_periodic, periodic_forms

if TYPE_CHECKING:
    from ...linear.system import DelaySystem

__all__ = ["Engine", "LoopStability", "PeriodicEngine", "engine_for", "loop_stability", "outside_count",
           "periodic_engine", "refine_mode", "spectrum"]

_DENSE_ORDER = 96  # below this the dense spectrum is as cheap as the certificate
_COARSE_LAGS = 32  # deepest lag of the coarse loop whose spectrum seeds Newton
_MARGINAL = 1e-9  # |rho - 1| below this: the verdict is left to the dense spectrum
_DENSE_NS = 2.5  # np.linalg.eigvals of a lifted matrix, nanoseconds of one core per N^3 (measured: 1.5 to 4.5)
_SHARE = 0.4  # the certified attempt may spend this share of the dense solve's work (then dense: <= 1.4x)
_GRIDS = 4  # a certified attempt costs about this many first grids of the count (measured: 3 to 10)
_ABOVE = 1e-10  # the circle that proves the spectral radius lies this far (relative) above the largest mode


def dense_work(order: int) -> float:
    """Modelled work of all eigenvalues of an ``order x order`` lifted matrix (ns of one core, as in ``_winding``)."""
    return _DENSE_NS * float(order) ** 3


def loop_stability(plant: DelaySystem, controller: AnalyzedLaw, *, count: int = 10) -> LoopStability:
    """Exact stability of the sampled loop of `controller` on `plant`, for any mismatch.

    The loop and why no Krylov method is used: :ref:`theory-lifted-loop`, :ref:`theory-pitfalls`.

    Delay schedules (:class:`~linpred.PeriodicDelay`, on the plant or the
    controller's model): the exact spectral radius per sample of the period
    map, ``rho(M_{N-1} ... M_0)^(1/N)``, ``method = "periodic"`` (see
    ``linpred.analysis.sampled.periodic.periodic_stability``).

    The loop is ``z_{k+1} = M z_k`` on the minimal lifted state of
    :func:`lifted_loop` (order ``N = n + sum_i N_i``, ``N_i`` about
    ``D_i / dt``, ``dt`` the controller's); it is stable iff the spectral
    radius of ``M`` is below 1. No Krylov method: as ``dt -> 0`` the
    eigenvalues that matter crowd near ``z = 1``, where they stall or return
    wrong radii.

    For long delays the dominant modes are found and proved, at a cost that
    grows about linearly with ``max_i D_i / dt``: the spectrum of the same
    loop sampled about ``max_i D_i / (32 dt)`` times more coarsely seeds
    Newton's method on ``det T(z)`` (``refine_mode``); the argument
    principle (``outside_count``, which cannot alias) must find no
    eigenvalue outside a circle just above the largest mode found, which
    proves the spectral radius, and then, if the budget allows, exactly the
    modes found outside a circle in a gap of their moduli, conjugates
    included (``method = "certified"``). Whenever a step fails or cannot
    decide (a mode missed, Newton not converging, an eigenvalue too close to
    a circle, a mode within 1e-9 of the unit circle), or the work would
    exceed 0.4 times the modelled cost of the dense solve (the attempt is
    not even started when its estimate does), every eigenvalue of ``M`` is
    computed instead (``method = "dense"``, LAPACK, cost ``O(N^3)``): the
    certified attempt never costs much more than the answer it tries to
    avoid. It pays from orders of a few hundred on.

    Parameters
    ----------
    plant : DelaySystem
        The plant, possibly different from the controller's model.
    controller : PredictorFeedback or NominalFeedback
        Linear sampled controller (a nominal law needs a sample period:
        ``NominalFeedback(K, dt=...)``).
    count : int, optional
        Number of dominant modes kept in the result. A certified result may
        keep fewer (those outside its `certified_radius`, at least one) or
        one more (not to split a conjugate pair).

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
    >>> fine = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.002)  # order 226: certified, not dense
    >>> result = linpred.loop_stability(sys.with_delays([0.45]), fine)
    >>> result.method, result.stable
    ('certified', True)
    >>> dense = np.abs(np.linalg.eigvals(linpred.lifted_loop(sys.with_delays([0.45]), fine).M)).max()
    >>> bool(abs(result.spectral_radius - dense) <= 1e-10 * dense)
    True
    """
    count = positive_integer(count, "count")
    return pair_stability(plant, controller, count)


def pair_stability(plant: DelaySystem, controller: AnalyzedLaw, count: int = 10,
                   loop: AnalyzedLoop | None = None, seeds: ArrayLike | None = None) -> LoopStability:
    """:func:`loop_stability` of a pair, on its lifted `loop` when the caller has built it already.

    `seeds`: where the dominant eigenvalues are expected (the modes of a nearby loop, such as the same loop
    with its kernel rounded), the starts of Newton's method in place of a coarser loop's spectrum; the
    result is proved as with those, or dense.
    """
    with limited():
        if loop is not None and not is_periodic(plant, controller):
            engine = Engine(controller)  # the caller built the loop, which checked the pair
        else:
            engine = engine_for(plant, controller)
        return engine.stability(engine.loop(plant) if loop is None else loop, plant, count, seeds)


class Engine:
    """The exact analysis of one controller on many plants, with what does not change between them kept.

    Parameters
    ----------
    controller : linear sampled controller
        Checked by the caller.
    """

    def __init__(self, controller: AnalyzedLaw | LinearForm) -> None:
        self.controller: Any = controller
        self.form = linear_form_of(controller)
        self.dt = self.form.dt
        # q -> the coarse controller (its construction is the expensive part of seeding)
        self._coarse: dict[int, AnalyzedLaw | None] = {}

    def loop(self, plant: DelaySystem) -> AnalyzedLoop:
        """The lifted loop of the controller on `plant` (:func:`~linpred.lifted_loop`'s)."""
        return make_loop(plant, self.form)

    def _coarse_controller(self, deepest: int) -> tuple[int, AnalyzedLaw | None]:
        """``(q, controller sampled every q dt)`` whose loop seeds Newton, or ``(0, None)``."""
        controller = self.controller
        if isinstance(controller, PredictorFeedback):
            samples = np.round(controller.model.delays / self.dt).astype(int)
            divisors = [q for q in range(2, deepest // _COARSE_LAGS + 1) if not np.any(samples % q)]
            q = divisors[-1] if divisors else deepest // _COARSE_LAGS
        elif isinstance(controller, (NominalFeedback, ObserverPredictorFeedback)):
            q = deepest // _COARSE_LAGS
        else:
            q = 0  # a controller linpred cannot resample: no seeds
        if q < 2:
            return 0, None
        if q not in self._coarse:
            if isinstance(controller, NominalFeedback):
                self._coarse[q] = NominalFeedback(controller.gain, dt=q * self.dt)
            elif isinstance(controller, ObserverPredictorFeedback):
                self._coarse[q] = _coarse_observer(controller, q)
            elif isinstance(controller, PredictorFeedback):
                model = controller.model
                with warnings.catch_warnings():  # the controller's own construction has warned already
                    warnings.simplefilter("ignore", UnstableGainWarning)
                    self._coarse[q] = PredictorFeedback(
                        model.with_delays(np.round(samples / q) * q * self.dt), controller.gain, q * self.dt)
        return (q, self._coarse[q]) if self._coarse[q] is not None else (0, None)

    def seeds(self, loop: AnalyzedLoop, plant: DelaySystem, char: Characteristic) -> NDArray[np.complex128]:
        """Starts for Newton: the nonzero spectrum of the loop sampled ``q`` times more coarsely, mapped by ``z^(1/q)``.

        The coarse predictor is the discrete law on the model with its delays on
        the coarse grid (exactly when a divisor ``q`` of every model delay in
        samples is available, else rounded): only seeds, proved or rejected later.
        An observer-based controller adds the matched loop's modes (separation:
        ``eig(F + G K)`` of its model and ``eig(F - L C_eff)``).
        """
        extra = np.zeros(0, complex)
        if isinstance(self.controller, ObserverPredictorFeedback):
            sampled = self.controller.model.sampled(self.dt)
            extra = np.concatenate([np.linalg.eigvals(sampled.F + sampled.G @ self.controller.gain),
                                    np.linalg.eigvals(self.controller.error_dynamics)])
            extra = extra[np.abs(extra) > 1e-8]
        q, coarse = self._coarse_controller(int(loop.lags.max(initial=0)))
        if coarse is None:
            return extra
        coarse_loop = make_loop(plant, coarse)
        char.work += dense_work(coarse_loop.order)
        z = np.linalg.eigvals(coarse_loop.M)
        z = z[np.abs(z) > 1e-8]
        return np.concatenate([np.exp(np.log(z.astype(complex)) / q), extra])  # the same s = ln(z) / dt

    def stability(self, loop: AnalyzedLoop, plant: DelaySystem, count: int,
                  seeds: ArrayLike | None = None) -> LoopStability:
        """:class:`LoopStability` of `loop`: certified when that is cheaper and decides, else dense.

        `seeds`: starts for Newton's method (default :meth:`seeds`, the spectrum of a coarser loop).
        """
        result = None
        if loop.order >= _DENSE_ORDER:
            try:
                result = self._certified(loop, plant, count, seeds)
            except Exception:  # noqa: BLE001 - any failure of the fast path, whatever its type: the dense spectrum
                result = None
        return result if result is not None else spectrum(loop, count)

    def unstable(self, loop: AnalyzedLoop) -> bool:
        """Whether `loop` has an eigenvalue on or outside the unit circle: counted, or from the dense spectrum."""
        if loop.order >= _DENSE_ORDER:
            try:
                found = Characteristic(loop.characteristic_coefficients(), loop.dynamic).outside_count(
                    1.0, _SHARE * dense_work(loop.order))
            except Exception:  # noqa: BLE001 - the count failed (whatever the type): the dense spectrum decides
                found = None
            if found is not None:
                return found > 0
        return spectrum(loop, 1).spectral_radius >= 1

    def dominant(self, loop: AnalyzedLoop, plant: DelaySystem) -> NDArray[np.complex128]:
        """Every eigenvalue with ``|z| >= 1``, one per conjugate pair, by decreasing modulus; at least the largest."""
        found = self.stability(loop, plant, 8)
        if found.certified_radius >= 1:  # more modes outside than were kept: take them all
            found = spectrum(loop, loop.order)
        modes = found.modes[found.modes.imag >= 0]
        return modes[:max(1, int(np.count_nonzero(np.abs(modes) >= 1)))]

    def refine(self, loop: AnalyzedLoop, z: complex) -> complex | None:
        """:func:`refine_mode`: the eigenvalue of `loop` near `z`, by Newton's method; None if it does not converge."""
        return refine_mode(loop, z)

    def _certified(self, loop: AnalyzedLoop, plant: DelaySystem, count: int,
                   given: ArrayLike | None = None) -> LoopStability | None:
        """The certified :class:`LoopStability` (see :func:`loop_stability`), or None to compute all eigenvalues;
        Newton starts from the `given` seeds, else from :meth:`seeds`."""
        budget = _SHARE * dense_work(loop.order)
        char = Characteristic(loop.characteristic_coefficients(), loop.dynamic)
        coarse = loop.n + loop.m * _COARSE_LAGS  # about the coarse loop's order
        seeding = dense_work(coarse) if given is None else 0.0
        if seeding + _GRIDS * char.grid_work(char.first_grid()) > budget:
            return None  # seeding and the counts would cost more than allowed: do not start
        seeds = self.seeds(loop, plant, char) if given is None else np.asarray(given, complex).ravel()
        seeds = seeds[np.argsort(-np.abs(seeds))][:2 * count + 2 * loop.n]
        if seeds.size == 0 or char.work > budget:
            return None
        found = char.newton(seeds[seeds.imag >= 0])
        found = found[np.isfinite(found) & (np.abs(found) > 0)]
        if found.size == 0 or char.work > budget:
            return None
        found = np.concatenate([found, np.conj(found[np.abs(found.imag) > 1e-12 * np.abs(found)])])
        modes = _sorted_modes(found)
        distinct = np.ones(modes.size, bool)  # seeds that converged to the same mode: one copy
        for i in range(1, modes.size):
            distinct[i] = np.abs(modes[:i][distinct[:i]] - modes[i]).min() > 1e-9 * abs(modes[i])
        modes = modes[distinct]
        moduli = np.abs(modes)
        if abs(moduli[0] - 1) <= _MARGINAL:
            return None
        # The spectral radius first: no eigenvalue outside a circle just above the largest mode found.
        top = float(moduli[0] * (1 + _ABOVE))
        if char.outside_count(top, budget - char.work) != 0:
            return None  # a larger mode was missed, or the count cannot decide within the budget
        # Then, if the budget allows, the modes kept (at most `count`, or one more to keep a conjugate pair
        # whole): a circle in a wide gap of the moduli found, as deep as one is, must count exactly them.
        lower = np.append(moduli[1:], moduli[-1] / 4)
        gaps = np.log(moduli / lower)
        keep = min(count, modes.size)
        if keep < modes.size and gaps[keep - 1] <= 1e-9:
            keep += 1
        gaps = gaps[:keep]
        cut = int(np.flatnonzero(gaps >= 0.3 * gaps.max())[-1])
        if gaps[cut] > 1e-9:
            radius = float(np.sqrt(moduli[cut] * lower[cut]))
            if char.outside_count(radius, budget - char.work) == cut + 1:
                return _result(modes[:cut + 1], loop, "certified", radius, char)
        dominant = modes[moduli >= moduli[0] * (1 - 1e-12)]  # the largest modulus (a conjugate pair): proved
        return _result(dominant, loop, "certified", top, char)


class PeriodicEngine(Engine):
    """The exact analysis of one controller on plants with delay schedules: the period map's dense spectrum.

    The certified path of :class:`~.stability.Engine` (Newton's method and
    the count on the characteristic matrix ``T(z)``) has no counterpart for
    a period map: every loop is decided by all eigenvalues of ``Pi``, and
    :meth:`refine` finds no mode (a crossing is refined by bisection on the
    stability test).

    Parameters
    ----------
    controller : PeriodicLaw or linear state-feedback controller
        Checked by the caller.
    """

    def __init__(self, controller: Any) -> None:
        forms = periodic_forms(controller)
        super().__init__(forms[0])
        self.controller, self.forms = controller, forms

    def loop(self, plant: DelaySystem) -> PeriodicLoop:  # type: ignore[override]
        """The loop of the controller on `plant` over one period."""
        return PeriodicLoop(plant, self.forms)

    def stability(self, loop: Any, plant: DelaySystem, count: int,
                  seeds: ArrayLike | None = None) -> LoopStability:
        """:class:`LoopStability` of the period map (method ``"periodic"``; no Newton, so no `seeds`)."""
        return spectrum(loop, count)

    def unstable(self, loop: Any) -> bool:
        """Whether the period map has an eigenvalue on or outside the unit circle."""
        return spectrum(loop, 1).spectral_radius >= 1

    def refine(self, loop: Any, z: complex) -> complex | None:
        """None: there is no Newton's method on a characteristic matrix of the period map."""
        return None


def engine_for(plant: object, controller: Any) -> Engine:
    """The engine of the loop of `controller` on `plant`, the pair checked: periodic with delay schedules.

    Parameters
    ----------
    plant : DelaySystem
    controller : linear sampled controller
        Or a :class:`~linpred.exact.period.PeriodicLaw`.

    Returns
    -------
    Engine
        A :class:`PeriodicEngine` when the plant or the controller's model has delay schedules.
    """
    if not is_periodic(plant, controller):
        _check(plant, controller)
        return Engine(controller)
    return periodic_engine(plant, controller)


def periodic_engine(plant: object, controller: Any) -> PeriodicEngine:
    """The :class:`PeriodicEngine` of `controller`, checked with `plant` (any loop, with or without schedules)."""
    engine = PeriodicEngine(controller)
    checked_form(plant, engine.form)
    return engine


def _coarse_observer(controller: ObserverPredictorFeedback, q: int) -> ObserverPredictorFeedback | None:
    """The observer-based controller sampled every ``q dt`` on the model's delays rounded to that grid, its
    observer poles the continuous images ``ln(z) / dt`` of the fine one's; None if it cannot be built (seeds only)."""
    dt = controller.dt * q
    model = controller.model
    z = np.linalg.eigvals(controller.error_dynamics).astype(complex)
    z = np.where(np.abs(z) > 1e-12, z, 1e-12)  # a deadbeat mode: very fast
    s = np.log(z) / controller.dt
    s = np.where(np.abs(z.imag) <= 1e-12 * np.abs(z), np.log(np.abs(z)) / controller.dt, s)  # real stays real
    try:
        with warnings.catch_warnings():  # the controller's own construction has warned already
            warnings.simplefilter("ignore")
            return ObserverPredictorFeedback(model.with_delays(np.round(model.delays / dt) * dt)
                                             .with_output_delays(np.round(model.output_delays / dt) * dt),
                                             controller.gain, dt, observer_poles=s)
    except (ValueError, ArithmeticError):  # no observer on the coarse grid (placement, LinAlgError: a ValueError):
        return None  # only seeds, the matched modes still seed Newton; anything else: Engine.stability falls back


def outside_count(loop: AnalyzedLoop, radius: float = 1.0, *, max_points: int | None = None) -> int | None:
    """Number of eigenvalues of ``M`` with ``|z| > radius``, by the argument principle; None if unresolved.

    ``det(z I - M) = z^S det T(z)`` (:meth:`LiftedLoop.characteristic_coefficients`),
    so the count outside the circle is ``n`` minus the winding number of
    ``det T`` along it: a discrete Nyquist criterion. ``T`` on ``Q`` points of
    the circle is one FFT of its coefficients (``Q`` about ``4 max(lags)``
    or more); then every arc on which a bound of the variation of ``T``
    (Taylor's remainder) does not prove that the phase of ``det T`` turns by
    less than ``pi / 2`` is halved, all of them at once, until the bound holds
    everywhere: no turn can hide between two points, even near a double
    eigenvalue. The points go where an eigenvalue is close to the circle.
    Cost ``O(Q (n + m)^3)`` plus the refinement, against ``O(N^3)`` for all
    eigenvalues.

    Parameters
    ----------
    loop : LiftedLoop
    radius : float, optional
        Radius of the circle (> 0).
    max_points : int, optional
        Most points on the circle; default: as many as cost less than the
        dense spectrum. An eigenvalue too close to the circle leaves the
        count unresolved (None).

    Returns
    -------
    int or None

    Examples
    --------
    >>> import linpred
    >>> from linpred.analysis.sampled.stability import outside_count
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> outside_count(linpred.lifted_loop(sys, ctrl)), outside_count(linpred.lifted_loop(sys, ctrl), 0.85)
    (0, 1)
    """
    char = Characteristic(loop.characteristic_coefficients(), loop.dynamic)
    with limited():
        return char.outside_count(float(radius), max(dense_work(loop.order), 1e8), max_points)


def refine_mode(loop: AnalyzedLoop, z: complex, *, rtol: float = 1e-14, max_iterations: int = 50) -> complex | None:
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
    >>> from linpred.analysis.sampled.stability import refine_mode
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> loop = linpred.lifted_loop(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> bool(np.isclose(refine_mode(loop, 0.8), np.exp(0.1) - 2 * np.expm1(0.1), rtol=1e-13))
    True
    """
    char = Characteristic(loop.characteristic_coefficients(), loop.dynamic)
    found = char.newton([z], rtol, max_iterations)[0]
    return None if np.isnan(found) else complex(found)
