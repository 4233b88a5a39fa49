"""Norms of the exact sampled loop from the load or the reference to the states, inputs or tracking errors.

The loop of :func:`~linpred.lifted_loop` is ``z_{k+1} = M z_k + E d_k + R
r_k``, exact for any mismatch, with ``d_k`` a load disturbance at the plant
input (after the delay line) held over each sample and ``r_k`` the
reference of a controller that reads one. The outputs are ``x_k``, ``u_k =
C_u z_k + D_r r_k`` and the tracking errors ``e_k = r_k - C_r x_k``. From
``d`` to any of them, and from ``r`` to ``x``, the loop is ``(M, B, C)``
without a direct term (``B`` the chosen input's matrix); from ``r`` to ``u``
and ``e`` it has one, ``D = D_r`` and ``I``, and the norms below are taken of
``z^-1 G(z)``, the realization ``w_{k+1} = [[M, B], [0, 0]] w_k + [0; I]
r_k``, ``[C, D] w_k``: the same impulse response one sample later, the same
gain at every frequency, and no direct term.

- H2: ``||G||_2^2 = sum_k ||C M^(k-1) E||_F^2 = trace(C P C^T)``,
  ``P = M P M^T + E E^T`` (a discrete Lyapunov equation). ``E`` is about
  ``B dt``, so the sum is about ``dt`` times the continuous integral: the
  value divided by ``sqrt(dt)`` compares across sample periods.
- H-infinity: ``max_theta sigma_max(C (e^{i theta} I - M)^{-1} E)``. A
  ``gamma`` is a singular value of ``G(e^{i theta})`` exactly when
  ``e^{i theta}`` is an eigenvalue of the symplectic pencil
  ``[[M, E E^T / gamma^2], [0, I]] - z [[I, 0], [C^T C, M^T]]``, so the
  level set ``{theta : sigma_max = gamma}`` is computed, not sampled.
  Bruinsma and Steinbuch (Systems & Control Letters 14, 1990): evaluate
  ``sigma_max`` at the midpoints of the level set, raise ``gamma`` to the
  largest value seen, and repeat until the pencil at ``(1 + 2 rtol)`` times
  it has no eigenvalue on the unit circle. The result is a lower bound
  attained at a reported frequency and an upper bound within `rtol` of it.
"""

import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eigvals, solve_discrete_lyapunov

from ..._result import Result
from ..._validation import positive_scalar, shown
from ...linear.system import DelaySystem
from ...blas import limited
from ...exact.loop import AnalyzedLaw, checked_form, make_loop
from ...loop.step_info import declared_tracking, tracked_outputs
from .stability import LoopStability, pair_stability

__all__ = ["H2Norm", "HinfNorm", "h2_norm", "hinf_norm"]

#: The inputs a norm is measured from: the load disturbance ``d`` (``E``) or the reference ``r`` (``R``).
INPUTS = ("load", "reference")
#: How the summaries name them.
SOURCES = {"load": "the load disturbance", "reference": "the reference"}
#: Largest lifted order of the H-infinity computation (a generalized eigenproblem of twice that order per step).
MAX_ORDER = 1500
#: Distance to the unit circle below which an eigenvalue of the pencil is on it.
CIRCLE_TOL = 1e-7
#: Narrowest bracket `hinf_norm` certifies: above the rounding of ``sigma_max`` and of the pencil's eigenvalues
#: (about 1e-13 relative, double precision times the conditioning of the lifted loop), with margin.
MIN_RTOL = 1e-10


@dataclass(frozen=True, eq=False, repr=False)
class H2Norm(Result):
    """The H2 norm of the sampled loop from the load disturbance or the reference to the chosen outputs.

    Attributes
    ----------
    value : float
        ``sqrt(sum_k ||h_k||_F^2)`` over the impulse response (``h_k = C
        M^(k-1) E`` from the load; ``inf`` for an unstable loop);
        ``float(result)`` gives it.
    per_sqrt_dt : float
        ``value / sqrt(dt)``: about the continuous loop's H2 norm, comparable
        across sample periods. From the load only (``E`` is about ``B dt``);
        NaN from the reference, a sampled signal whose pulse is not scaled by
        ``dt``.
    outputs : tuple of str
        The outputs measured.
    dt : float
    order : int
        Lifted order.
    method : str
        ``"lyapunov"`` (the discrete Lyapunov equation on the lifted loop,
        solved by :func:`scipy.linalg.solve_discrete_lyapunov`: the equation
        and the solver of ``control.norm(closed_loop(...), method="scipy")``,
        without its dense pole check) or ``"unstable"``.
    inputs : {"load", "reference"}
        What the norm is measured from.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> norm = linpred.h2_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> round(norm.value, 6), norm.method
    (0.377103, 'lyapunov')
    """

    value: float
    per_sqrt_dt: float
    outputs: tuple
    dt: float
    order: int
    method: str
    inputs: str = "load"

    _repr_fields = ("value", "per_sqrt_dt", "dt")

    def __float__(self) -> float:
        return float(self.value)

    @property
    def summary(self) -> str:
        """The norm in words."""
        source = SOURCES[self.inputs]
        if not np.isfinite(self.value):
            return (f"H2 norm from {source} to {', '.join(self.outputs)}: infinite, the sampled loop "
                    f"(dt={self.dt:g}) is UNSTABLE.")
        scaled = f"{self.per_sqrt_dt:.6g} per sqrt(dt), " if self.inputs == "load" else ""
        return (f"H2 norm from {source} to {', '.join(self.outputs)}: {self.value:.6g} "
                f"({scaled}dt={self.dt:g}; lifted order {self.order}, {self.method}).")


@dataclass(frozen=True, eq=False, repr=False)
class HinfNorm(Result):
    """The H-infinity norm of the sampled loop from the load or the reference to the chosen outputs, with its bounds.

    Attributes
    ----------
    value : float
        ``sigma_max(G(e^{i theta}))`` at `frequency`: a lower bound of the
        norm, attained (``inf`` for an unstable loop); ``float(result)`` gives it.
    upper : float
        An upper bound: the pencil at this level has no eigenvalue on the
        unit circle, so ``value <= norm <= upper``, ``upper = (1 + 2 rtol) value``.
    frequency : float
        Where the peak is, in rad/s (``theta / dt``, at most the Nyquist frequency ``pi / dt``).
    outputs : tuple of str
    dt : float
    order : int
    iterations : int
        Level-set steps.
    inputs : {"load", "reference"}
        What the norm is measured from.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> norm = linpred.hinf_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> round(norm.value, 5), norm.frequency, bool(norm.value <= norm.upper <= norm.value * (1 + 1e-5))
    (1.69972, 0.0, True)
    """

    value: float
    upper: float
    frequency: float
    outputs: tuple
    dt: float
    order: int
    iterations: int
    inputs: str = "load"

    _repr_fields = ("value", "upper", "frequency", "dt")

    def __float__(self) -> float:
        return float(self.value)

    @property
    def summary(self) -> str:
        """The norm, its bounds and where the peak is, in words."""
        source = SOURCES[self.inputs]
        if not np.isfinite(self.value):
            return (f"H-infinity norm from {source} to {', '.join(self.outputs)}: infinite, the sampled "
                    f"loop (dt={self.dt:g}) is UNSTABLE.")
        return (f"H-infinity norm from {source} to {', '.join(self.outputs)}: {self.value:.6g}, attained "
                f"at {self.frequency:.6g} rad/s; certified below {self.upper:.6g} (level sets of the symplectic "
                f"pencil, {self.iterations} steps; dt={self.dt:g}, lifted order {self.order}).")


def _outputs(outputs: str | Sequence[str | int], names: Sequence[str], n: int, m: int,
             errors: str) -> tuple[list[int], tuple[str, ...]]:
    """Indices and names of the chosen outputs: "x", "u", "xu", "tracking_error", or names or indices (repeats allowed).

    `names` are the states', the inputs' and then the tracking errors'; `errors` says why a loop has none
    (empty when it has them).
    """
    groups = {"x": range(n), "u": range(n, n + m), "xu": range(n + m), "tracking_error": range(n + m, len(names))}
    if isinstance(outputs, str) and outputs in groups:
        if outputs == "tracking_error" and errors:
            raise ValueError(f"`outputs`='tracking_error' needs the tracking errors r - C_r x, but {errors}")
        chosen = list(groups[outputs])
        return chosen, tuple(names[i] for i in chosen)
    expected = (f"`outputs` must be 'x' (the states), 'u' (the inputs), 'xu' (both), 'tracking_error' (r - C_r x), "
                f"or names or indices of the loop's outputs {list(names)}")
    if isinstance(outputs, (str, numbers.Integral)):
        items: list[object] = [outputs]
    elif isinstance(outputs, Sequence) or (isinstance(outputs, np.ndarray) and outputs.ndim == 1):
        items = list(outputs)
    else:
        raise TypeError(f"{expected}; found {type(outputs).__name__} {shown(outputs)}.")
    index: list[int] = []
    for item in items:
        if isinstance(item, str) and names.count(item) > 1:  # e.g. a state labelled "e_y" and the error of y
            where = [i for i, name in enumerate(names) if name == item]
            raise ValueError(f"`outputs` names {item!r}, which is the name of several of the loop's outputs (indices "
                             f"{where} of {list(names)}: states, then inputs, then tracking errors). Give the index, "
                             "or relabel the plant's states, inputs or outputs apart.")
        if isinstance(item, str) and item in names:
            index.append(names.index(item))
        elif isinstance(item, numbers.Integral) and not isinstance(item, bool) and 0 <= int(item) < len(names):
            index.append(int(item))
        else:
            raise ValueError(f"{expected}; found {shown(item)}.")
    if not index:
        raise ValueError("`outputs` must name at least one output; found an empty sequence.")
    return index, tuple(names[i] for i in index)


def _errors(plant: DelaySystem, controller: AnalyzedLaw, p_r: int,
            tracked: Any) -> tuple[NDArray[np.float64] | None, tuple[str, ...], str]:
    """``(C_r, names of the errors, "")``, or ``(None, (), why there are none)``.

    The tracked outputs are `tracked` (rows of the plant's ``C`` or ``C_r``), else the controller's own
    ``tracked_outputs`` (:class:`~linpred.TrackingFeedback`, the Smith predictors).
    """
    name = type(controller).__name__
    if p_r == 0:
        why = (f"{name} reads no reference (p_r = 0): its loop has no reference input and no tracking error. Use a "
               "controller that tracks a setpoint (linpred.TrackingFeedback, a Smith predictor, "
               "linpred.from_control's u = C(z) (r - y)).")
        if tracked is not None:
            raise ValueError(f"`tracked` names the outputs a reference is tracked on, but {why}")
        return None, (), why
    if tracked is None:
        declared = declared_tracking(controller)
        if declared is None:
            return None, (), (f"the outputs {name} tracks are not known (it has no `tracked_outputs`): name them with "
                              f"tracked=..., rows of the plant's C by label or index (its outputs are "
                              f"{list(plant.output_labels)}) or a matrix C_r, one row per reference signal ({p_r}).")
        C_r, labels = declared
    else:
        C_r, labels, _ = tracked_outputs(plant, tracked, "tracked")
    if C_r.shape != (p_r, plant.n):
        source = "`tracked`" if tracked is not None else f"{name}.tracked_outputs"
        raise ValueError(f"{source} gives {C_r.shape[0]} tracked output(s) on {C_r.shape[1]} states, but the "
                         f"controller reads {p_r} reference signal(s) and the plant has n = {plant.n} states: name one "
                         "tracked output per reference signal, in the reference's order.")
    return C_r, tuple(f"e_{label}" for label in labels), ""


def _selected(plant: DelaySystem, controller: AnalyzedLaw, outputs: str | Sequence[str | int], inputs: str,
              tracked: Any, max_order: int | None = None
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, tuple[str, ...],
                         LoopStability, int]:
    """``(M, B, C)`` of the loop from the chosen input to the chosen outputs, ``dt``, their names, stability, order.

    Rows of the matrices, not ``StateSpace[rows, :]``: python-control refuses repeated output labels, and its
    0.10.1 does not index a system with a list. A direct term (from the reference to ``u`` or ``e``) is moved
    one sample later (the module documentation), so the triple never has one. A loop of more than `max_order`
    states with that register is refused before its stability is computed (minutes at that size).
    """
    if not isinstance(inputs, str) or inputs not in INPUTS:
        raise ValueError(f"`inputs` must be one of {INPUTS} (the load disturbance d at the plant input, or the "
                         f"reference r the controller reads); found {shown(inputs)}.")
    loop = make_loop(plant, checked_form(plant, controller))
    n, m, p_r = loop.n, loop.m, loop.form.p_r
    C_r, errors, why = _errors(plant, controller, p_r, tracked)
    if inputs == "reference" and p_r == 0:
        raise ValueError(f"`inputs`='reference' needs a loop with a reference input, but {why}")
    names = list(plant.state_labels) + list(plant.input_labels) + list(errors)
    rows, labels = _outputs(outputs, names, n, m, why)
    C, D = loop.C, np.zeros((n + m, m if inputs == "load" else p_r))
    if inputs == "reference":
        D[n:] = loop.form.D_r
    if C_r is not None:  # e_k = r_k - C_r x_k
        C = np.vstack([C, -C_r @ C[:n]])
        D = np.vstack([D, np.eye(p_r) if inputs == "reference" else np.zeros((p_r, m))])
    M, B, C, D = loop.M, (loop.E if inputs == "load" else loop.R), C[rows], D[rows]
    order = loop.order + (B.shape[1] if np.any(D != 0) else 0)
    if max_order is not None and order > max_order:
        raise ValueError(f"hinf_norm: the lifted loop has order {order}, above {max_order}: each step of the "
                         f"certified computation is a generalized eigenproblem of order {2 * order}. Use a larger "
                         "`dt` for the controller (the order is about n + sum_i D_i / dt).")
    if np.any(D != 0):
        width = B.shape[1]
        M = np.block([[M, B], [np.zeros((width, M.shape[0] + width))]])
        B = np.vstack([np.zeros((loop.order, width)), np.eye(width)])
        C = np.hstack([C, D])
    return M, B, C, float(loop.dt), labels, pair_stability(plant, controller, loop=loop), loop.order


def h2_norm(plant: DelaySystem, controller: AnalyzedLaw, *, outputs: str | Sequence[str | int] = "x",
            inputs: str = "load", tracked: Any = None) -> H2Norm:
    """H2 norm of the exact sampled loop from the load ``d`` or the reference ``r`` to the chosen outputs.

    ``sqrt(sum_k ||h_k||_F^2)`` over the loop's impulse response (from the
    load ``h_k = C M^(k-1) E``, :func:`~linpred.closed_loop`): the root-mean-square
    response to unit white noise on every input channel, per sample. From
    the reference to ``u`` or to the tracking error ``e = r - C_r x`` the
    response has a direct term, ``h_0 = D_r`` or ``I`` (the pulse itself is
    an error), and counts it. Computed
    from the discrete Lyapunov equation ``P = M P M^T + E E^T`` on the lifted
    loop (the equation and the scipy solver of ``control.norm`` on
    :func:`~linpred.closed_loop`, without its dense pole check, which answers
    ``inf`` for a pole within 1e-5 of the unit circle). Stability is decided first
    by :func:`~linpred.loop_stability`; an unstable loop has an infinite norm.
    See :ref:`theory-norms`.

    Parameters
    ----------
    plant : DelaySystem
        The plant (may differ from the controller's model).
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        Linear sampled controller (its own ``dt``).
    outputs : str or sequence, optional
        ``"x"`` (the states, default), ``"u"`` (the inputs), ``"xu"`` (both),
        ``"tracking_error"`` (``e_k = r_k - C_r x_k``, for a controller that
        reads a reference), or output names (``"x[0]"``, ``"u[1]"``, the
        plant's labels; ``"e_<output>"`` for a tracking error) or indices
        (the states, the inputs, then the errors).
    inputs : {"load", "reference"}, optional
        From the load disturbance ``d`` at the plant input (default), or from
        the reference ``r`` the controller reads (``p_r > 0``:
        :class:`~linpred.TrackingFeedback`, the Smith predictors,
        :func:`~linpred.from_control`'s ``u = C(z) (r - y)``).
    tracked : str, int, sequence of them, or array_like of shape (p_r, n), optional
        The outputs the reference is tracked on, for the tracking errors:
        rows of the plant's ``C`` by label or index, or ``C_r``, one per
        reference signal in its order. Default: the controller's
        ``tracked_outputs`` (:class:`~linpred.TrackingFeedback` and the
        Smith predictors declare theirs); a python-control controller needs
        it (``u = C(z) (r - y)`` tracks the fed-back outputs:
        ``tracked=[0, 1, ...]``).

    Returns
    -------
    H2Norm

    Raises
    ------
    ValueError
        `inputs` not one of the two; ``"reference"`` or ``"tracking_error"``
        for a controller that reads no reference; ``"tracking_error"`` when
        the tracked outputs are not known (give `tracked`), or `tracked` not
        one row per reference signal.

    Examples
    --------
    Without delay the scalar loop is ``x_{k+1} = (F + G K) x_k + G d_k``:
    its H2 norm is ``G / sqrt(1 - (F + G K)^2)``.

    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.0])
    >>> norm = linpred.h2_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> F, G = np.exp(0.1), np.expm1(0.1)
    >>> bool(np.isclose(norm.value, G / np.sqrt(1 - (F - 2 * G) ** 2)))
    True

    From the reference of an integral controller to its tracking error: the
    pulse ``e_0 = r_0 = 1`` and the loop's answer to it.

    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2])
    >>> K = linpred.place_gain(linpred.with_integrators(plant, 0), [-2.0, -3.0])
    >>> ctrl = linpred.TrackingFeedback(plant, K, 0.05, outputs=0)
    >>> norm = linpred.h2_norm(plant, ctrl, inputs="reference", outputs="tracking_error")
    >>> norm.outputs, bool(1.0 < norm.value < 1.1)
    (('e_y[0]',), True)
    """
    M, E, C, dt, names, stability, order = _selected(plant, controller, outputs, inputs, tracked)
    scale = 1 / np.sqrt(dt) if inputs == "load" else np.nan
    if not stability.stable:
        return H2Norm(np.inf, np.inf, names, dt, order, "unstable", inputs)
    # python-control's checks are left out: the loop is proved stable, and it answers inf when a pole's modulus is
    # within 1e-5 of 1 or when rounding leaves the Gramian of a non-minimal loop (the lifted loop's unreachable
    # registers) an eigenvalue of -1e-18.
    with limited("dense" if M.shape[0] >= 1000 else "loop"):
        P = solve_discrete_lyapunov(M, E @ E.T)
    value = float(np.sqrt(max(np.trace(C @ P @ C.T), 0.0)))
    return H2Norm(value, value * scale, names, dt, order, "lyapunov", inputs)


def _gain(M: NDArray[np.float64], E: NDArray[np.float64], C: NDArray[np.float64], theta: float) -> float:
    """``sigma_max(C (e^{i theta} I - M)^{-1} E)``."""
    z = np.exp(1j * theta)
    return float(np.linalg.svd(C @ np.linalg.solve(z * np.eye(M.shape[0]) - M, E), compute_uv=False)[0])


def _level_set(M: NDArray[np.float64], E: NDArray[np.float64], C: NDArray[np.float64],
               gamma: float) -> NDArray[np.float64]:
    """The angles in ``[0, pi]`` where ``sigma_max(G(e^{i theta})) = gamma``: the pencil's eigenvalues on the circle."""
    N = M.shape[0]
    S = np.block([[M, E @ E.T / gamma ** 2], [np.zeros((N, N)), np.eye(N)]])
    T = np.block([[np.eye(N), np.zeros((N, N))], [C.T @ C, M.T]])
    with np.errstate(all="ignore"):
        z = eigvals(S, T)
    z = z[np.isfinite(z)]
    on = z[np.abs(np.abs(z) - 1) <= CIRCLE_TOL]
    return np.unique(np.round(np.abs(np.angle(on)), 12))


def hinf_norm(plant: DelaySystem, controller: AnalyzedLaw, *, outputs: str | Sequence[str | int] = "x",
              inputs: str = "load", tracked: Any = None, rtol: float = 1e-6) -> HinfNorm:
    """H-infinity norm of the exact sampled loop from the load ``d`` or the reference ``r`` to the outputs, certified.

    ``max_theta sigma_max(G(e^{i theta}))`` with ``G(z) = C (z I - M)^{-1} E``
    the loop of :func:`~linpred.closed_loop` (from the load; from the
    reference ``R`` in place of ``E``, plus the direct term to ``u`` and to
    the tracking error): the worst gain from a held disturbance or reference
    to the outputs over all frequencies. Computed by the level-set
    method of Bruinsma and Steinbuch on the symplectic pencil of the lifted
    loop (see the module documentation), which brackets the norm: ``value``
    is attained at ``frequency``, and no frequency exceeds ``upper =
    (1 + 2 rtol) value``. python-control's own H-infinity norm needs Slycot
    for a discrete loop with poles at 0 (the lifted loop's registers have
    them), so this does not go through it. See :ref:`theory-norms`.

    Parameters
    ----------
    plant : DelaySystem
        The plant (may differ from the controller's model).
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        Linear sampled controller.
    outputs : str or sequence, optional
        As for :func:`h2_norm` (``"tracking_error"`` included).
    inputs : {"load", "reference"}, optional
        As for :func:`h2_norm`.
    tracked : optional
        The tracked outputs, as for :func:`h2_norm`.
    rtol : float, optional
        Relative width of the bracket (default 1e-6), from 1e-10 (below, the
        bracket would be narrower than the rounding of the values it
        compares) to 0.5.

    Returns
    -------
    HinfNorm

    Raises
    ------
    ValueError
        If `rtol` is outside ``[1e-10, 0.5]``, or if the lifted loop is larger than order 1500 (each step is a
        generalized eigenproblem of twice that order): use a larger ``dt``; `inputs`, `outputs` or `tracked`
        as for :func:`h2_norm`.

    Examples
    --------
    Without delay the scalar loop peaks at 0 rad/s, at ``G / (1 - (F + G K))``:

    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.0])
    >>> norm = linpred.hinf_norm(sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1))
    >>> F, G = np.exp(0.1), np.expm1(0.1)
    >>> bool(norm.value <= G / (1 - (F - 2 * G)) <= norm.upper), norm.frequency
    (True, 0.0)

    An integral controller has no error at 0 rad/s: the reference's worst
    frequency is elsewhere.

    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2])
    >>> K = linpred.place_gain(linpred.with_integrators(plant, 0), [-2.0, -3.0])
    >>> ctrl = linpred.TrackingFeedback(plant, K, 0.05, outputs=0)
    >>> norm = linpred.hinf_norm(plant, ctrl, inputs="reference", outputs="tracking_error")
    >>> bool(norm.frequency > 0), bool(norm.value > 1)
    (True, True)
    """
    rtol = positive_scalar(rtol, "rtol")
    if not MIN_RTOL <= rtol <= 0.5:
        raise ValueError(f"`rtol` must be between {MIN_RTOL:g} and 0.5; found {rtol:g}. Below {MIN_RTOL:g} the "
                         "bracket is narrower than the rounding of sigma_max and of the pencil's eigenvalues in double "
                         "precision, so it would certify nothing; above 0.5 it brackets nothing useful.")
    M, E, C, dt, names, stability, order = _selected(plant, controller, outputs, inputs, tracked, MAX_ORDER)
    if not stability.stable:
        return HinfNorm(np.inf, np.inf, np.nan, names, dt, order, 0, inputs)
    with limited("dense" if M.shape[0] >= 1000 else "loop"):
        return _bracket(M, E, C, stability, rtol, names, inputs)


def _bracket(M: NDArray[np.float64], E: NDArray[np.float64], C: NDArray[np.float64], stability: LoopStability,
             rtol: float, names: tuple[str, ...], inputs: str) -> HinfNorm:
    """The level-set iteration of :func:`hinf_norm` on a stable loop."""
    dt, order = stability.dt, stability.order
    # The most resonant pole, the largest |z| / (1 - |z|) of a stable loop: its dominant mode (a direct term's
    # extra register adds only poles at 0).
    candidates = [0.0, np.pi, abs(float(np.angle(stability.modes[0])))]
    values = [_gain(M, E, C, theta) for theta in candidates]
    best = int(np.argmax(values))
    value, theta = values[best], candidates[best]
    for iteration in range(1, 51):
        level = _level_set(M, E, C, (1 + 2 * rtol) * value)
        if level.size == 0:
            return HinfNorm(value, (1 + 2 * rtol) * value, theta / dt, names, dt, order, iteration, inputs)
        edges = np.concatenate([[0.0], level, [np.pi]])
        middles = (edges[:-1] + edges[1:]) / 2
        gains = [_gain(M, E, C, m) for m in middles]
        if max(gains) > value:
            k = int(np.argmax(gains))
            value, theta = gains[k], float(middles[k])
        else:  # the level set is rounding only: the bound holds to the circle tolerance
            return HinfNorm(value, (1 + 2 * rtol) * value, theta / dt, names, dt, order, iteration, inputs)
    return HinfNorm(value, (1 + 2 * rtol) * value, theta / dt, names, dt, order, 50, inputs)
