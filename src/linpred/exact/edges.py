"""The first loss of stability along a family of plants with wrong delays: one search, and a certificate before it.

The plants are ``D (1 + delta w)``: the delays of some channels (weights
``w``, 1 or 0) wrong by the relative error ``delta``. On one side of
``delta = 0`` the search tests the loop on a grid (:func:`first_crossing`)
until it is unstable, then refines the crossing on every mode outside the
circle there (Brent's method on the modulus of each, followed by Newton's
method), the earliest one first; where a mode is lost, bisection on the
stability test. The stability test is the caller's engine, one rule for
every caller.

A grid misses a window of instability between two of its points. The
certificate closes the gaps (:func:`clearance`). The loop's nonzero
spectrum is the set of roots of ``det T(z, delta)``, ``T`` its
characteristic matrix, and ``T`` is continuous in ``delta``: the input
``u_{k-l}`` of a channel whose delay is ``(d + f) dt`` weighs
``int_0^{(1 - f) dt} e^{A s} ds b`` at lag ``d`` and the rest of the step,
``int_{(1 - f) dt}^{dt} e^{A s} ds b``, at lag ``d + 1``; when the delay
crosses a whole sample, the weight moves continuously from one lag to the
next (a new lag appears with weight 0). Its derivative in the delay is
``(z^{-(d+1)} - z^{-d}) e^{A (1 - f) dt} b`` on the plant's rows, so on the
unit circle, across the breakpoints too,

    ||T(e^{i theta}, delta) - T(e^{i theta}, a)|| <= 2 |sin(theta / 2)| c |delta - a|,
    c = sqrt(sum_i (beta_i D_i w_i)^2),  beta_i = e^{mu(A) dt} ||b_i|| >= max_{s <= dt} ||e^{A s} b_i||

(``mu`` the logarithmic norm). The controller's rows of ``T`` do not read
the plant; a controller that measures the outputs adds the sensor's rows,
``s_j(k) = c_j^T x(t_k + tau_j)`` with ``tau_j = (1 - r_j) dt`` for a sensor
delay ``(d_j + r_j) dt``: integrals of the same held inputs over
``[0, tau_j]``, moving at most ``||c_j||`` times as fast, so ``c`` gains the
factor ``sqrt(1 + ||C||_F^2)``. A wrong sensor delay moves only its row,
through ``tau_j``, at the rate ``c_j^T (A x + B u)`` of the measured state:
at most ``||c_j|| g`` per second, ``g^2 = (||A|| e^{mu dt})^2 + sum_i
||b_i||^2 (1 + ||A|| dt e^{mu dt})^2``, a rate ``constant = g sqrt(sum_j
(||c_j|| Dy_j v_j)^2)`` added to ``2 |sin(theta / 2)| c`` (it does not vanish
at ``z = 1``). Where a sensor delay crosses a whole sample its value in
flight is taken at the end of another step (``tau_j`` jumps from 0 to
``dt``) and ``T`` jumps, though ``det T`` does not (the two matrices differ
by multiples of the plant's rows added to the controller's): the bound
holds on each piece of fixed ``d_j`` (:meth:`DelayErrors.piece`), closed at
both ends by continuity, and no step crosses a piece's end. While the
movement stays below the smallest singular value of ``T(., a)`` along the
circle, no eigenvalue reaches the circle, so the number outside it does not
change (the argument principle: it is ``n + q`` minus the winding number of
``det T``, continuous across the pieces). From ``delta = 0`` (proved stable)
the certificate steps by the length this proves, until the crossing the
search found; a window the grid missed stops it, and the window is then
found beyond where it stopped. The edge reported is where the certificate
ends: every error between 0 and it is proved stable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..loop._sampling import SNAP, delay_in_samples
from ..loop.delay_schedule import rescaled_delays

__all__ = ["BoxCertificate", "DelayErrors", "Edge", "Tester", "certify_box", "channel_rates", "clearance",
           "first_crossing"]

#: Grid spacing of the outward search (mismatch_margin's default and the robust design's).
STEP = 0.02
#: Steps of one certificate at most (each one loop and one sweep of the circle); beyond, it ends there.
MAX_STEPS = 4000
_ROUNDS = 40  # refinements of the arcs that bind the step
_SPLIT = 64  # sub-arcs of a binding arc at most
_UNIFORM = 1 << 16  # most points of the uniform grid
_GOAL = 0.8  # the step sought: this share of what the smallest singular value at the grid's points allows


class Tester(Protocol):
    """What the search reads of the exact analysis: the loop of a plant, the one stability rule, the modes.

    Plants are :class:`~linpred.DelaySystem` objects, typed ``Any`` here: this layer sits below the linear
    family and reads a plant only through its members (``delays``, ``with_delays``, ``A``, ``B``, ...).

    ``dominant`` gives every eigenvalue on or outside the unit circle, one per
    conjugate pair, by decreasing modulus, and at least the largest;
    ``refine`` is Newton's method on ``det T`` from a start (None if it does
    not converge).
    """

    def loop(self, plant: Any) -> Any: ...  # pragma: no cover
    def unstable(self, loop: Any) -> bool: ...  # pragma: no cover
    def dominant(self, loop: Any, plant: Any) -> NDArray[np.complex128]: ...  # pragma: no cover
    def refine(self, loop: Any, z: complex) -> complex | None: ...  # pragma: no cover


class DelayErrors:
    """Plants whose delays are ``D (1 + delta w)``: input delays (and sensor delays) of the weighted channels wrong.

    A channel whose delay is a periodic schedule (:class:`~linpred.PeriodicDelay`)
    is shifted by ``delta w`` times its mean ``Dbar`` over a period:
    ``D(t) + delta w Dbar`` (its mean scaled by ``1 + delta w``, its
    variation kept: :meth:`~linpred.DelaySchedule.rescaled`), which is ``D
    (1 + delta w)`` for a constant delay.

    Parameters
    ----------
    plant : DelaySystem
        The nominal plant.
    inputs : array_like, shape (m,)
        Weights of the input delays (1: wrong, 0: right).
    outputs : array_like, shape (p,), optional
        Weights of the sensor delays (default: none wrong).

    Attributes
    ----------
    shortest : float
        The largest ``-delta`` the family goes to: 1 (every wrong delay zero)
        for constant delays; with schedules, where the first wrong schedule
        touches zero, ``min_i min_t D_i(t) / Dbar_i`` (less ``1e-9`` of it).
    """

    def __init__(self, plant: Any, inputs: Any, outputs: Any = None) -> None:
        self.model = plant
        self.inputs = np.asarray(inputs, dtype=float)
        self.outputs = np.zeros(plant.p) if outputs is None else np.asarray(outputs, dtype=float)
        self._floor = np.zeros(plant.m)  # the least factor of each mean delay: its delay stays >= 0
        if plant.schedules is not None:
            self._floor = np.array([1 - (1 - 1e-9) * s.minimum / s.mean if s.mean and s.minimum < s.mean else 0.0
                                    for s in plant.schedules])
        wrong = self.inputs != 0
        self.shortest = float(np.min(1 - self._floor[wrong], initial=1.0))

    @classmethod
    def channel(cls, plant: Any, channel: int | None) -> DelayErrors:
        """All input delays by one factor (`channel` None) or one channel's alone."""
        return cls(plant, np.ones(plant.m) if channel is None else np.eye(plant.m)[channel])

    def plant(self, delta: float) -> Any:
        """The plant with the relative error `delta` (``>= -shortest``: a delay never goes below zero)."""
        model = self.model
        factors = np.maximum(1 + delta * self.inputs, self._floor)
        return model.with_delays(rescaled_delays(model, factors)).with_output_delays(
            model.output_delays * np.maximum(1 + delta * self.outputs, 0.0))

    def lipschitz(self, dt: float, reach: float, *, measured: bool = False) -> tuple[float, float, float]:
        """``(c, slack, constant)``: how fast the characteristic matrix ``T`` moves with the error on the unit circle.

        ``||T(delta) - T(a)|| <= (2 |sin(theta / 2)| c + constant) |delta - a|
        + slack`` for errors `delta` and `a` in one piece (:meth:`piece`;
        every error is in one piece when no sensor delay is wrong). The input
        delays (``c``): the controller's rows of ``T`` do not read the plant,
        and the rows that do are integrals of ``e^{A s} b_i`` over parts of a
        step, the plant's and, for a controller that measures the outputs
        (`measured`), the sensor's, ``c_j^T x(t_k + (1 - r_j) dt)``. The
        sensor delays (``constant``): only the sensor's rows move, at the
        rate ``c_j^T (A x + B u)`` of the state they measure (see the module
        documentation). `slack` bounds what the sampled plant's snapping of
        delays within ``1e-9`` of a whole sample moves, for errors up to
        `reach` in modulus.

        Parameters
        ----------
        dt : float
            Sample period.
        reach : float
            Largest ``|delta|`` the bound is used for.
        measured : bool, optional
            Whether the controller measures the plant's outputs (its sensor
            rows move with the input delays too).

        Returns
        -------
        c, slack, constant : float
        """
        model = self.model
        A, B, D, C = model.A, model.B, model.delays, model.C
        # Each sensor row j weighs channel i's inputs by c_j^T times a part of the plant's weights: a column of
        # dT / ddelta grows by at most sqrt(1 + ||C||_F^2) (the sensor's part may cut one more piece).
        measured = measured or bool(np.any(self.outputs != 0))
        rows, pieces = (np.sqrt(1 + float(np.sum(C ** 2))), 6) if measured else (1.0, 4)
        beta, slack = channel_rates(model, dt, D * (1 + reach * self.inputs), pieces)
        c, slack = rows * float(np.sqrt(np.sum((beta * D * self.inputs) ** 2))), rows * slack
        if not np.any(self.outputs != 0):
            return c, slack, 0.0
        # Sensor j's row moves at ||c_j|| g per second of its delay: g bounds [A e^{A tau}, A W(tau) + b_i z^-l]
        # for tau up to a step (and the snapping's 1e-9 beyond it).
        Dy = model.output_delays
        mu, columns = _growth(A), np.linalg.norm(B, axis=0)
        ratios = Dy * (1 + reach * np.abs(self.outputs)) / dt
        span = dt * (1 + 2 * SNAP * max(1.0, float(ratios.max())))
        grow, norm = np.exp(mu * span) * (1 + 1e-12), float(np.linalg.norm(A, 2))
        g = float(np.sqrt((norm * grow) ** 2 + np.sum((columns * (1 + norm * span * grow)) ** 2)))
        sensors = np.linalg.norm(C, axis=1)
        constant = g * float(np.sqrt(np.sum((sensors * Dy * self.outputs) ** 2)))
        moved = 2 * g * float(np.sqrt(np.sum((sensors * SNAP * dt * np.maximum(1, ratios)) ** 2)))
        return c, slack + moved, constant

    def piece(self, dt: float, sign: float, distance: float) -> tuple[float, float]:
        """The distances ``|delta|`` (on the side `sign`) over which ``T`` at `distance` is continuous: one piece.

        A wrong sensor delay ``Dy_j = (d_j + r_j) dt`` keeps its values in
        flight at ``t_k + (1 - r_j) dt``; where it crosses a whole sample they
        are taken at another point of another step, and ``T`` jumps (its
        determinant does not). The piece of `distance` is where each wrong
        sensor delay stays in ``[d_j - 1e-9, d_j + 1] dt`` (``d_j`` the whole
        samples the sampled plant takes at `distance`, after snapping), within
        which :meth:`lipschitz` bounds the movement.

        Parameters
        ----------
        dt : float
            Sample period.
        sign : {1, -1}
            The side of ``delta = 0``.
        distance : float
            ``|delta|``.

        Returns
        -------
        lo, hi : float
            The piece's ends, ``lo <= distance <= hi`` (``(0, inf)`` if no sensor delay is wrong).
        """
        Dy = self.model.output_delays
        wrong = (self.outputs != 0) & (Dy > 0)
        if not wrong.any():
            return 0.0, np.inf
        whole = delay_in_samples(Dy * np.maximum(1 + sign * distance * self.outputs, 0.0), dt)[1][wrong]
        ends = (np.array([whole - SNAP * np.maximum(1, whole), whole + 1.0]) * dt / Dy[wrong] - 1) \
            / (sign * self.outputs[wrong])  # the distances at which each delay reaches its piece's two ends
        return max(float(np.max(ends.min(axis=0))), 0.0), float(np.min(ends.max(axis=0)))


def _growth(A: NDArray[np.float64]) -> float:
    """``mu = max(0, lambda_max((A + A^T) / 2))``: ``||e^{A s}|| <= e^{mu s}`` for ``s >= 0``."""
    return max(float(np.linalg.eigvalsh((A + A.T) / 2).max()), 0.0)


def channel_rates(plant: Any, dt: float, longest: NDArray[np.float64],
                  pieces: int = 4) -> tuple[NDArray[np.float64], float]:
    """``(beta, slack)``: ``||T(D') - T(D)|| <= 2 |sin(theta / 2)| ||beta (D' - D)|| + slack`` on the unit circle.

    `D`, `D'` any input delays (seconds) up to `longest`: each channel's
    delay moves only its own column of ``T``, at most ``beta_i`` per second
    (the module documentation), and `slack` bounds the snapping of delays
    within ``1e-9`` of a whole sample.
    """
    beta = np.exp(_growth(plant.A) * dt) * np.linalg.norm(plant.B, axis=0) * (1 + 1e-12)
    slack = float(np.sqrt(np.sum((beta * SNAP * dt * (pieces + 2 * np.maximum(1, np.asarray(longest) / dt))) ** 2)))
    return beta, slack


@dataclass(frozen=True)
class BoxCertificate:
    """Whether every plant with input delays in a box is proved stable (:func:`certify_box`).

    Attributes
    ----------
    certified : bool
        Every plant of the box proved stable.
    cells : int
        Sub-boxes proved (each one loop, one stability test and one sweep of the circle).
    failed : numpy.ndarray or None
        Where the proof stopped: delays of a plant found unstable, or of the
        centre of a cell no ball could cover (a mode within rounding of the
        circle, or the cell budget spent); None if certified.
    unstable : bool
        Whether the plant at `failed` is unstable (False: the budget or a near-touch stopped the proof).
    """

    certified: bool
    cells: int
    failed: NDArray[np.float64] | None
    unstable: bool = False


def certify_box(tester: Tester, plant: Any, low: NDArray[np.float64], high: NDArray[np.float64], dt: float, *,
                max_cells: int = 4000) -> BoxCertificate:
    """Prove the loop stable for every plant whose input delays lie in the box ``[low, high]`` (seconds).

    The box is split into cells; a cell is proved when the loop at its
    centre is stable and the ball of :func:`clearance` around the centre,
    in the norm ``||beta (D' - D)||`` of :func:`channel_rates`, holds the
    cell (no eigenvalue reaches the circle inside the ball, so the count
    outside it stays 0); a cell the ball does not hold is halved along its
    widest side (in that norm). The proof stops at a centre found unstable
    or at `max_cells` cells.
    """
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    beta, slack = channel_rates(plant, dt, high)
    cells, stack = 0, [(low, high)]
    while stack:
        lo, hi = stack.pop()
        center, half = (lo + hi) / 2, (hi - lo) / 2
        current = plant.with_delays(center)
        loop = tester.loop(current)
        cells += 1
        if tester.unstable(loop):
            return BoxCertificate(False, cells, center, True)
        radius = clearance(loop.characteristic_coefficients(), loop.dynamic, 1.0, slack)
        if float(np.linalg.norm(beta * half)) <= radius:
            continue
        if cells >= max_cells or float(np.max(beta * half)) <= 1e-9 * max(float(np.max(beta * high)), 1e-300):
            return BoxCertificate(False, cells, center, False)
        widest = int(np.argmax(beta * half))
        middle = hi.copy()
        middle[widest] = center[widest]
        upper = lo.copy()
        upper[widest] = center[widest]
        stack.extend([(upper, hi), (lo, middle)])
    return BoxCertificate(True, cells, None)


@dataclass(frozen=True)
class Edge:
    """The first loss of stability on one side, as far as the search went.

    Attributes
    ----------
    distance : float
        ``|delta|`` of the edge: where the certificate ends (every error
        closer to 0 proved stable), or the search's end if nothing was lost.
    mode : complex or None
        The eigenvalue on (or nearest) the unit circle there; None if nothing was lost.
    found : bool
        Whether stability is lost (False: stable up to the end searched).
    certified : bool
        Whether the interval up to `distance` is proved stable (False: only tested on the grid).
    steps : int
        Steps of the certificate (loops swept around the circle).
    """

    distance: float
    mode: complex | None
    found: bool
    certified: bool
    steps: int = 0


def first_crossing(tester: Tester, family: DelayErrors, sign: float, end: float, *, step: float = STEP,
                   xtol: float = 1e-8, certify: tuple[float, float, float] | None = None) -> Edge:
    """The first error of sign `sign` in ``(0, end]`` at which the loop loses stability.

    The loop at ``delta = 0`` must be stable (the caller has tested it).

    Parameters
    ----------
    tester : Tester
        The exact analysis of the controller (its stability rule).
    family : DelayErrors
    sign : {1, -1}
        The side searched.
    end : float
        Farthest ``|delta|`` searched.
    step : float, optional
        Spacing of the grid.
    xtol : float, optional
        Accuracy of the crossing; the certificate ends at most about this
        far before a point proved unstable.
    certify : (c, slack, constant), optional
        :meth:`DelayErrors.lipschitz` of the family: prove the interval
        before the edge stable (:func:`clearance`). Without it the
        interval is only tested on the grid.

    Returns
    -------
    Edge
    """
    grid = np.append(np.arange(step, end, step), end) if end > step else np.array([end])
    inside, crossing, mode = 0.0, float(end), None
    for distance in grid:
        if tester.unstable(tester.loop(family.plant(sign * distance))):
            crossing, mode = _crossing(tester, family, sign, inside, float(distance), xtol)
            break
        inside = float(distance)
    if certify is None:
        return Edge(crossing, mode, mode is not None, False)
    return _certified(tester, family, sign, crossing, mode, xtol, certify)


def _certified(tester: Tester, family: DelayErrors, sign: float, crossing: float, mode: complex | None,
               xtol: float, lipschitz: tuple[float, float, float]) -> Edge:
    """Prove ``[0, crossing - xtol]`` stable step by step (``crossing`` if no edge); stop at a window the grid missed.

    Each step proves the errors within the clearance of its base and in the
    base's piece (:meth:`DelayErrors.piece`): with wrong sensor delays ``T``
    jumps between pieces, and a step does not cross into the next one. The
    certificate also stops where its step falls below ``xtol / 64``: an
    eigenvalue is at (or, near a double eigenvalue, within rounding of) the
    circle there, the start of a window the grid missed or a mode that
    touches the circle; the edge is put there (conservative), its mode
    taken from the loop ``xtol`` beyond if that is unstable, else from
    where the certificate ended.
    """
    c, slack, constant = lipschitz
    target = crossing - xtol if mode is not None else crossing
    # reached: proved stable up to there. Each step proves [base - length, base + length] within the base's
    # piece, its base ahead of `reached` by what the last step suggests (length ~ distance to the crossing / C),
    # back on a miss.
    reached, ahead, steps = 0.0, 0.0, 0
    while reached < target and steps < MAX_STEPS:
        base = min(reached + ahead, target)
        loop = tester.loop(family.plant(sign * base))
        length = clearance(loop.characteristic_coefficients(), loop.dynamic, c, slack, constant)
        lo, hi = family.piece(loop.dt, sign, base)
        steps += 1
        if max(base - length, lo) > reached:  # a gap before the base (or a piece between): try again closer
            ahead = 0.9 * length if lo <= reached else 0.5 * (lo - reached)
            continue
        if length < xtol / 64:
            break
        reached = min(base + length, hi, target)
        ratio = max((crossing - base) / length, 1.0)
        ahead = 0.9 * (crossing - reached) / (ratio + 1) if mode is not None else 0.9 * length
    if reached >= target:
        return Edge(float(crossing if mode is None else reached), mode, mode is not None, True, steps)
    near = family.plant(sign * (reached + xtol))
    if not tester.unstable(tester.loop(near)):  # not lost there: the mode nearest the circle where it ended
        near = family.plant(sign * reached)
    return Edge(float(reached), complex(tester.dominant(tester.loop(near), near)[0]), True, True, steps)


def clearance(T: NDArray[np.float64], n: int, c: float, slack: float = 0.0, constant: float = 0.0) -> float:
    """How far the error may move from the loop with characteristic coefficients `T` before a mode reaches the circle.

    A lower bound of ``sigma_min(T(e^{i theta}))`` on every arc of a grid of
    the circle, divided by the bound ``2 |sin(theta / 2)| c`` of how fast
    ``T`` moves with the error there (the module documentation); the
    smallest over the arcs. At a point ``sigma_min(T_k) >= 1 / ||T_k^-1||_F``;
    along an arc of length ``h`` from it ``T(theta) = T_k (I + E)`` with
    ``||E|| <= h ||T_k^-1 T'_k|| + ||T_k^-1|| h^2 / 2 max ||T''||`` (Taylor,
    ``||T''|| <= 1 + sum_l l^2 ||T_l||``), so ``sigma_min(T(theta)) >=
    sigma_min(T_k) (1 - ||E||)``, the better of the arc's two ends. Uniform
    grids (FFT) first, then the arcs that keep the length below what the
    grid's points allow are split. The inverses are LAPACK's, exact to
    rounding (an allowance of ``64 eps p sum_l ||T_l||`` is taken off): the
    certificate's one assumption on floating point.

    Parameters
    ----------
    T : numpy.ndarray, shape (L + 1, p, p)
        ``T(z) = z E_x + sum_l T_l z^-l`` (``E_x`` the identity on the first `n` coordinates).
    n : int
    c : float
        The rate ``c`` of :meth:`DelayErrors.lipschitz`.
    slack : float, optional
        What may move besides (not proportional to the error).
    constant : float, optional
        A rate that does not vanish at ``z = 1`` (the sensor delays'), added to ``2 |sin(theta / 2)| c``.

    Returns
    -------
    float
        Length of error, on either side, over which no eigenvalue crosses the unit circle (0 if none is proved).
    """
    depth, p = T.shape[0], T.shape[1]
    lags = np.arange(depth, dtype=float)
    norms = np.linalg.norm(T, axis=(1, 2))
    curvature = float(np.sum(lags ** 2 * norms)) + 1.0  # ||T''(theta)||: the lags', and z E_x's
    rounding = 64 * np.finfo(float).eps * p * (float(norms.sum()) + 1.0)
    points = max(256, 1 << int(np.ceil(np.log2(8 * depth))))
    while True:  # uniform grids (FFT) until the Taylor bound holds on most arcs
        theta = 2 * np.pi * np.arange(points) / points
        values = np.fft.fft(T, n=points, axis=0)
        derivatives = np.fft.fft(-1j * lags[:, None, None] * T, n=points, axis=0)
        diagonal = np.arange(n)
        w = np.exp(1j * theta)
        values[:, diagonal, diagonal] += w[:, None]
        derivatives[:, diagonal, diagonal] += 1j * w[:, None]
        sigma, speed = _measures(values, derivatives)
        # The pieces the refinement would add for a Taylor bound of 1/2 on every arc: where they would cost
        # more than the next uniform grid (direct evaluation costs the depth per point), double it.
        h = 2 * np.pi / points
        bend = curvature / np.maximum(sigma, 1e-300)
        short = 2 * 0.5 / (speed + np.sqrt(speed ** 2 + bend))
        added = float(np.sum(np.minimum(np.ceil(h / short), _SPLIT) - 1))
        if added * depth <= 16 * points * np.log2(points) or points >= _UNIFORM:
            break
        points *= 2
    best = 0.0
    for _ in range(_ROUNDS):
        following = np.append(theta[1:], 2 * np.pi)
        h = following - theta
        with np.errstate(divide="ignore", invalid="ignore"):
            moved = (h * np.array([speed, np.roll(speed, -1)])
                     + h ** 2 / 2 * curvature / np.array([sigma, np.roll(sigma, -1)]))  # ||E|| from each end
            ends = np.where(moved < 1, np.array([sigma, np.roll(sigma, -1)]) * (1 - moved), 0.0)
        lower = ends.max(axis=0) - rounding - slack
        rate = constant + 2 * c * np.where((theta <= np.pi) & (following >= np.pi), 1.0,
                                           np.maximum(np.abs(np.sin(theta / 2)), np.abs(np.sin(following / 2))))
        with np.errstate(divide="ignore"):
            lengths = np.where(lower > 0, lower / rate, 0.0)  # rate 0 (no delay moves): any length
        best = float(lengths.min())
        exact = np.minimum(sigma, np.roll(sigma, -1)) - rounding - slack  # about what a finer grid reaches
        with np.errstate(divide="ignore", invalid="ignore"):
            goal = _GOAL * float(np.min(np.where(exact > 0, exact / rate, 0.0)))
        binding = np.flatnonzero(lengths < goal)  # the arcs that keep the step below what the grid points allow
        if binding.size == 0:
            break
        # Pieces short enough that the Taylor bound leaves each the goal (and at least a twentieth of sigma).
        ends_sigma = np.minimum(sigma, np.roll(sigma, -1))[binding]
        room = np.clip(1 - (goal * rate[binding] + rounding + slack) / ends_sigma, 0.05, 1.0)
        slope = np.maximum(speed, np.roll(speed, -1))[binding]
        bend = curvature / ends_sigma
        short = 2 * room / (slope + np.sqrt(slope ** 2 + 2 * room * bend))
        pieces = np.clip(np.ceil(h[binding] / np.maximum(short, 1e-300)), 2, _SPLIT).astype(int)
        owner = np.repeat(np.arange(binding.size), pieces - 1)
        index = np.arange(owner.size) - np.repeat(np.cumsum(pieces - 1) - (pieces - 1), pieces - 1) + 1
        middle = theta[binding][owner] + h[binding][owner] * index / pieces[owner]
        new_values, new_derivatives = _evaluate(T, n, middle)
        new_sigma, new_speed = _measures(new_values, new_derivatives)
        where = binding[owner] + 1
        theta = np.insert(theta, where, middle)
        sigma = np.insert(sigma, where, new_sigma)
        speed = np.insert(speed, where, new_speed)
    return max(best * (1 - 1e-9), 0.0)


def _evaluate(T: NDArray[np.float64], n: int, theta: NDArray[np.float64]) -> tuple[NDArray[np.complex128],
                                                                                     NDArray[np.complex128]]:
    """``T(e^{i theta})`` and ``dT / dtheta`` at the angles `theta`, each of shape (q, p, p)."""
    depth, p = T.shape[0], T.shape[1]
    lags = np.arange(depth)
    flat = T.reshape(depth, -1).astype(complex)
    values = np.empty((theta.size, p, p), complex)
    derivatives = np.empty((theta.size, p, p), complex)
    chunk = max(1, 2 ** 22 // depth)  # points per block of powers (64 MB)
    for start in range(0, theta.size, chunk):
        part = slice(start, start + chunk)
        powers = np.empty((theta[part].size, depth), complex)
        powers[:, 0] = 1
        powers[:, 1:] = np.exp(-1j * theta[part])[:, None]
        powers = np.cumprod(powers, axis=1)
        values[part] = (powers @ flat).reshape(-1, p, p)
        derivatives[part] = ((powers * (-1j * lags)) @ flat).reshape(-1, p, p)
    diagonal = np.arange(n)
    w = np.exp(1j * theta)
    values[:, diagonal, diagonal] += w[:, None]
    derivatives[:, diagonal, diagonal] += 1j * w[:, None]
    return values, derivatives


def _measures(values: NDArray[np.complex128], derivatives: NDArray[np.complex128]) -> tuple[NDArray[np.float64],
                                                                                             NDArray[np.float64]]:
    """At each point: ``1 / ||T^-1||_F`` (a lower bound of the smallest singular value of ``T``; 0 where
    singular) and ``||T^-1 T'||_F`` (bounds how fast ``T`` moves relative to itself; inf where singular)."""
    count, p = values.shape[0], values.shape[1]
    try:
        inverse = np.linalg.inv(values)
    except np.linalg.LinAlgError:  # exactly singular somewhere: a zero bound there
        inverse = np.full((count, p, p), np.inf + 0j)
        for k in range(count):
            try:
                inverse[k] = np.linalg.inv(values[k])
            except np.linalg.LinAlgError:
                pass
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        sigma = 1 / np.sqrt(np.sum(inverse.real ** 2 + inverse.imag ** 2, axis=(1, 2)))
        relative = inverse @ derivatives
        speed = np.sqrt(np.sum(relative.real ** 2 + relative.imag ** 2, axis=(1, 2)))
    sigma[~np.isfinite(sigma)] = 0.0
    speed[~np.isfinite(speed)] = np.inf
    return sigma, speed


def _crossing(tester: Tester, family: DelayErrors, sign: float, inside: float, outside: float,
              xtol: float) -> tuple[float, complex]:
    """The distance in ``(inside, outside)`` where the loop first loses stability, and the mode on the circle.

    Stable at `inside`, not at `outside`: every mode outside the circle at
    `outside` crossed in between; the first crossing is the earliest of
    theirs, each found by Brent's method on the modulus of that mode
    (followed by Newton's method), accepted if the loop just beyond it is
    unstable. Where a mode is lost, bisection on the stability test, with
    the dominant mode at the unstable end.
    """
    def loop(distance: float) -> Any:
        return tester.loop(family.plant(sign * distance))

    edges: list[tuple[float, complex]] = []
    far = family.plant(sign * outside)
    try:
        starts = tester.dominant(tester.loop(far), far)
        for start in starts[np.abs(starts) >= 1]:
            tracked = [complex(start)]

            def modulus(distance: float, tracked: list[complex] = tracked) -> float:
                z = tester.refine(loop(distance), tracked[0])
                if z is None or not np.isfinite(z):
                    raise ArithmeticError("Newton lost the mode")
                tracked[0] = z
                return abs(z) - 1

            if modulus(outside) < 0 or modulus(inside) >= 0:
                raise ArithmeticError("the mode does not cross in this interval")
            edge = float(brentq(modulus, inside, outside, xtol=xtol / 4))
            modulus(edge)
            edges.append((edge, tracked[0]))
        if edges:
            edge, mode = min(edges, key=lambda found: found[0])
            if tester.unstable(loop(min(edge + xtol / 2, outside))) and abs(abs(mode) - 1) <= 1e-6:
                return edge, mode
    except Exception:  # noqa: BLE001 - whatever failed in the fast path (lost mode, SciPy, LAPACK): bisection
        pass
    while outside - inside > xtol:
        middle = (inside + outside) / 2
        if tester.unstable(loop(middle)):
            outside = middle
        else:
            inside = middle
    far = family.plant(sign * outside)
    return float(outside), complex(tester.dominant(tester.loop(far), far)[0])
