"""A guaranteed decay estimate for the predictor loop, from a Lyapunov-Krasovskii LMI.

What is certified. For the continuous-time loop with the exact predictor
(``U_i = k_i^T P_i``, ``P_i(t) = X(t + D_i)``), for all initial data
``X(0)`` and input histories in ``L^2``,

    Gamma_2(t) <= mu Gamma_2(0) e^{-rate t},
    Gamma_2(t) = |X(t)|^2 + sum_i integral_{t - D_i}^t U_i(theta)^2 dtheta.

The homogeneous (quadratic) norm is the one a constant ``mu`` can hold for:
the paper's ``Gamma`` uses ``|X|`` and is not homogeneous (see
:ref:`theory-gamma` and :mod:`linpred.analysis.runs.decay`). Sampled
implementations approach this loop as ``dt -> 0``. The argument is laid out
in :ref:`theory-certificate`.

Proof, in three steps.

1. Backstepping. With the actuator states ``u_i(y) = U_i(t + y - D_i)``,
   ``y in [0, D_i]``, and the chain prediction ``g(y)`` of the state ``y``
   ahead (flow ``A_l`` on each segment between consecutive delays, inputs
   still in the pipe), ``w_i(y) = u_i(y) - k_i^T g(y)`` obeys the target
   system ``X' = (A + B K) X + sum_i b_i w_i(0)``, ``w_t = w_y``,
   ``w_i(D_i) = 0`` (the paper's backstepping transformation and target
   system, in linear form). Its inverse is
   ``u_i(y) = w_i(y) + k_i^T h(y)`` with
   ``h(y) = e^{A_cl y} X + integral_0^y e^{A_cl (y - s)} sum_{D_j > s} b_j w_j(s) ds``.
2. Lyapunov-Krasovskii. ``V = X^T P X + sum_i a_i integral_0^{D_i} e^{c y} w_i(y)^2 dy``
   has, using ``w_i(D_i) = 0``,
   ``V' = X^T (A_cl^T P + P A_cl) X + 2 X^T P B w(0) - sum_i a_i w_i(0)^2 - c sum_i a_i integral e^{c y} w_i^2``.
   With ``c = rate`` and the LMI
   ``[[A_cl^T P + P A_cl + rate P, P B_d], [B_d^T P, -diag(a)]] <= 0``
   (``B_d``: the delayed channels), ``V' <= -rate V``. With ``P >= I``,
   ``a >= 1`` and ``P <= t I``, ``a_i e^{rate D_i} <= t``, the SDP minimizes
   ``t``; then ``v_lo Xi <= V <= v_hi Xi`` for ``Xi = |X|^2 + ||w||^2``, with
   ``v_lo = min(eig P, a)``, ``v_hi = max(eig P, a_i e^{rate D_i})`` computed
   from the solution, and the LMI is checked on the numbers.
3. Norms of the transformations. Writing ``w = u - G_X X - G_u u`` and
   ``u = w + H_X X + H_w w``, ``Xi <= beta_f Gamma_2`` and
   ``Gamma_2 <= beta_i Xi`` with
   ``beta = lambda_max([[1 + g_X^2, g_X (1 + g_u)], [g_X (1 + g_u), (1 + g_u)^2]])``
   for operator-norm bounds ``g_X >= ||G_X||``, ``g_u >= ||G_u||``. The
   bounds are exact: ``||G_X||^2`` is the largest eigenvalue of the Gramian
   ``sum_i integral_0^{D_i} Phi(y, 0)^T k_i k_i^T Phi(y, 0) dy``, and
   ``||G_u||`` is at most the Hilbert-Schmidt norm of the Volterra kernel
   ``k_i^T Phi(y, s) b_j``; both are sums of integrals of matrix
   exponentials, segment by segment, evaluated in closed form by
   block-triangular exponentials (Van Loan 1978). The squares are inflated
   by ``1e-8`` (relative) against rounding.

So ``Gamma_2(t) <= beta_i Xi(t) <= beta_i V(t) / v_lo <= beta_i V(0) e^{-rate t} / v_lo
<= mu Gamma_2(0) e^{-rate t}`` with ``mu = beta_f beta_i v_hi / v_lo``.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ..._cvx import solve_lmi, symmetric
from ..._result import Result
from ..._validation import positive_scalar, read_only, sign_hint
from ...errors import DesignInfeasibleError
from ...loop.result import SimulationResult
from ...linear.controllers import PredictorFeedback
from ...linear.system import DelaySystem
from .._gain import GainOrController, read_gain
from .decay import NORMS, linear_run

__all__ = ["DecayCertificate", "decay_certificate"]

#: Relative inflation of the computed squared operator norms, against rounding in the matrix exponentials.
ROUNDING = 1e-8
#: Strictness of the LMI in the solver, relative to the functional's weights ``(P, a)`` (the result is checked
#: without it).
STRICT = 1e-7
#: Largest ``rate * max D`` certified: the functional's weight ``e^{rate y}`` spans ``e^{rate D}`` over the
#: longest delay, so ``mu >= e^{rate D}``, and beyond this the solver no longer resolves the LMI.
MAX_EXPONENT = 20.0


@dataclass(frozen=True, eq=False, repr=False)
class DecayCertificate(Result):
    """A proven bound ``Gamma_2(t) <= mu Gamma_2(0) e^{-rate t}`` for the predictor loop.

    Attributes
    ----------
    mu, rate : float
        The constants of the bound.
    norm : str
        The norm bounded: ``Gamma_2(t) = |X(t)|^2 + sum_i int_{t-D_i}^t U_i^2``
        (measure it with ``verify_decay(run, norm="quadratic")``).
    P : numpy.ndarray, shape (n, n)
        Lyapunov matrix of the state.
    weights : numpy.ndarray, shape (m,)
        ``a_i`` of the actuator states, user's channel order (0 for
        channels without delay, which have no actuator state).
    condition : float
        ``v_hi / v_lo``: how far ``V`` is from the norm ``|X|^2 + ||w||^2``.
    forward, inverse : float
        ``beta_f`` and ``beta_i``, the squared norm bounds of the
        backstepping transformation and of its inverse.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> cert = linpred.decay_certificate(plant, [[-2.0]])  # A + B K = -1
    >>> cert.rate
    1.0
    >>> bool(cert.bound(2.0, 1.0) == cert.mu * 1.0 * np.exp(-2.0))
    True
    """

    mu: float
    rate: float
    norm: str
    P: np.ndarray
    weights: np.ndarray
    condition: float
    forward: float
    inverse: float

    _repr_fields = ("mu", "rate", "condition", "forward", "inverse")

    def bound(self, t: ArrayLike, gamma0: float) -> float | NDArray[np.float64]:
        """``mu * gamma0 * exp(-rate t)``: the certified bound on ``Gamma_2(t)``.

        Parameters
        ----------
        t : float or array_like
            Times.
        gamma0 : float
            ``Gamma_2(0)`` of the initial data.

        Returns
        -------
        float or numpy.ndarray
            The bound at each time.
        """
        return self.mu * gamma0 * np.exp(-self.rate * np.asarray(t, dtype=np.float64))

    @property
    def summary(self) -> str:
        """The certified statement, in words."""
        return (f"For the continuous-time predictor loop and all initial data, {self.norm} satisfies "
                f"Gamma_2(t) <= {self.mu:.4g} Gamma_2(0) exp(-{self.rate:.4g} t) "
                f"(mu = Lyapunov condition {self.condition:.3g} x transformation {self.forward:.3g} x "
                f"inverse {self.inverse:.3g}).")


#: One segment between consecutive distinct delays: ``(M, L, Q, R)`` (see :func:`_segment_norms`).
Segment = tuple[NDArray[np.float64], float, NDArray[np.float64], NDArray[np.float64]]


def _observability_gramian(M: NDArray[np.float64], Q: NDArray[np.float64], L: float) -> NDArray[np.float64]:
    """``integral_0^L e^{M^T s} Q e^{M s} ds`` (Van Loan)."""
    n = M.shape[0]
    E = expm(np.block([[-M.T, Q], [np.zeros((n, n)), M]]) * L)
    G = E[n:, n:].T @ E[:n, n:]
    return (G + G.T) / 2


def _weighted_gramian(M: NDArray[np.float64], R: NDArray[np.float64], L: float) -> NDArray[np.float64]:
    """``integral_0^L (L - s) e^{M s} R e^{M^T s} ds``, from one exponential of a vectorized block."""
    n = M.shape[0]
    N = n * n
    block = np.zeros((N + 2, N + 2))
    block[:N, :N] = np.kron(M, np.eye(n)) + np.kron(np.eye(n), M)
    block[:N, N] = R.ravel()
    block[N, N + 1] = 1.0
    J = expm(block * L)[:N, N + 1].reshape(n, n)
    return (J + J.T) / 2


def _segment_norms(segments: Sequence[Segment]) -> tuple[float, float]:
    """``(g_X, g_u)``: ``||G_X||`` exactly and the Hilbert-Schmidt bound of ``G_u`` (module docstring, step 3).

    ``segments`` lists ``(M, L, Q, R)`` per segment between consecutive distinct
    delays: the flow matrix, the length, ``sum k_i k_i^T`` and
    ``sum b_j b_j^T`` over the channels whose interval covers the segment.
    """
    n = segments[0][0].shape[0]
    transition = np.eye(n)        # Phi(d_l, 0)
    pipe = np.zeros((n, n))       # sum over earlier segments of S H S^T, carried to d_l
    gram = np.zeros((n, n))
    hilbert_schmidt = 0.0
    for M, L, Q, R in segments:
        G = _observability_gramian(M, Q, L)
        gram += transition.T @ G @ transition
        hilbert_schmidt += np.sum(G * pipe) + np.sum(Q * _weighted_gramian(M, R, L))
        step = expm(M * L)
        pipe = step @ pipe @ step.T + _observability_gramian(M.T, R, L)
        transition = step @ transition
    g_X = np.sqrt(max(np.linalg.eigvalsh(gram).max(), 0.0) * (1 + ROUNDING))
    g_u = np.sqrt(max(hilbert_schmidt, 0.0) * (1 + ROUNDING))
    return g_X, g_u


def _squared_bound(g_X: float, g_u: float) -> float:
    """``lambda_max`` of ``[[1 + g_X^2, g_X (1 + g_u)], [g_X (1 + g_u), (1 + g_u)^2]]``."""
    c = 1 + g_u
    return float(np.linalg.eigvalsh(np.array([[1 + g_X ** 2, g_X * c], [g_X * c, c ** 2]])).max())


def _segments(sys: DelaySystem, K: NDArray[np.float64], forward: bool) -> list[Segment]:
    """Segments of ``[0, max D]`` between distinct delays, for the transformation (forward) or its inverse."""
    A, B, D = sys.A, sys.B, sys.delays
    stops = np.unique(D[D > 0])
    segments: list[Segment] = []
    start = 0.0
    for stop in stops:
        alive = D >= stop
        arrived = D <= start
        M = A + B[:, arrived] @ K[arrived] if forward else A + B @ K
        segments.append((M, stop - start, K[alive].T @ K[alive], B[:, alive] @ B[:, alive].T))
        start = stop
    return segments


def _plant_and_gain(run_or_plant: SimulationResult | DelaySystem,
                    gain_or_controller: GainOrController | None) -> tuple[DelaySystem, NDArray[np.float64]]:
    if isinstance(run_or_plant, SimulationResult):
        if gain_or_controller is not None:
            raise TypeError("decay_certificate: pass `gain_or_controller` only with a DelaySystem; a run carries its "
                            "own gain (run.controller.gain). Call decay_certificate(run) or "
                            "decay_certificate(plant, K).")
        plant, gain = linear_run(run_or_plant, "decay_certificate")
        controller = run_or_plant.controller
        if not isinstance(controller, PredictorFeedback) or controller.model != plant:
            what = (f"{type(controller).__name__} on its own model" if not isinstance(controller, PredictorFeedback)
                    else "PredictorFeedback built on a model other than the run's plant")
            raise ValueError(f"decay_certificate: the certificate bounds the predictor loop of a plant and its gain; "
                             f"this run is {what}, a loop the certificate does not describe. For the bound the "
                             "predictor would give, call decay_certificate(run.system, run.controller.gain); to "
                             "measure this run's decay, call verify_decay(run).")
        return plant, gain
    if not isinstance(run_or_plant, DelaySystem):
        raise TypeError(f"decay_certificate: `run_or_plant` must be a linpred.results.SimulationResult or a "
                        f"linpred.DelaySystem; found {type(run_or_plant).__name__}. Call decay_certificate(run) or "
                        "decay_certificate(plant, K).")
    if gain_or_controller is None:
        raise TypeError("decay_certificate: with a DelaySystem, pass the gain too: decay_certificate(plant, K) or "
                        "decay_certificate(plant, controller).")
    return read_gain(run_or_plant, gain_or_controller, "decay_certificate")


def decay_certificate(run_or_plant: SimulationResult | DelaySystem, gain_or_controller: GainOrController | None = None,
                      *, rate: float | None = None) -> DecayCertificate:
    """Guaranteed ``(mu, rate)`` with ``Gamma_2(t) <= mu Gamma_2(0) e^{-rate t}`` for the predictor loop.

    Solves a Lyapunov-Krasovskii LMI on the target system of the
    backstepping transformation and bounds the transformation's norms in
    closed form; see :ref:`theory-certificate` for the statement and the
    proof. The certificate concerns the continuous-time loop with the exact
    predictor, for every initial state and input history.

    Parameters
    ----------
    run_or_plant : SimulationResult or DelaySystem
        A run of a :class:`~linpred.PredictorFeedback` on the plant it was
        built for (its plant and gain are used), or a plant.
    gain_or_controller : array_like, shape (m, n), or controller, optional
        With a plant (not with a run): the nominal gain ``K`` (``u = K x``),
        or a linear controller whose ``gain`` is read; ``A + B K`` must be
        Hurwitz.
    rate : float, optional
        Decay rate to certify for ``Gamma_2``, below ``2 alpha`` where
        ``alpha = -max Re eig(A + B K)`` (``Gamma_2`` is quadratic, so it
        decays at ``2 alpha``). Default ``alpha``: a larger rate costs a
        larger ``mu``.

    Returns
    -------
    DecayCertificate

    Raises
    ------
    TypeError
        If `run_or_plant` is neither a linear run nor a DelaySystem, or the
        gain is missing with a plant, given with a run, or a controller
        without one (a nonlinear controller).
    ValueError
        If the gain does not have the plant's shape ``(m, n)``.
    DesignInfeasibleError
        If ``A + B K`` is not Hurwitz, `rate` is not below ``2 alpha``,
        ``rate * max D_i`` exceeds ``MAX_EXPONENT`` (20), or the LMI cannot be
        solved to a verified solution (ask for a smaller rate).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[0, 1], [0, 0]], np.eye(2), [0.2, 0.5])
    >>> K = linpred.place_gain(plant, [-1, -2])
    >>> cert = linpred.decay_certificate(plant, K)
    >>> cert.rate, bool(cert.mu > 1)
    (1.0, True)
    >>> run = linpred.simulate(plant, linpred.PredictorFeedback(plant, K, 0.01, method="continuous"), [1, 0], 10.0)
    >>> gamma = linpred.verify_decay(run, norm="quadratic").gamma
    >>> bool(np.all(gamma <= cert.bound(run.t, gamma[0])))
    True
    >>> linpred.decay_certificate(run).mu == cert.mu     # the same plant and gain, read from the run
    True
    """
    import cvxpy as cp

    sys, K = _plant_and_gain(run_or_plant, gain_or_controller)
    closed = sys.A + sys.B @ K
    alpha = -float(np.linalg.eigvals(closed).real.max())
    if alpha <= 0:
        raise DesignInfeasibleError(f"decay_certificate: A + B K is not Hurwitz (spectral abscissa {-alpha:.4g}); "
                                    "no decay to certify. Choose a stabilizing gain." + sign_hint(sys.A, sys.B, K))
    rate = alpha if rate is None else positive_scalar(rate, "rate")
    if rate >= 2 * alpha:
        raise DesignInfeasibleError(f"decay_certificate: Gamma_2 decays at most at 2 alpha = {2 * alpha:.6g} "
                                    f"(alpha = -max Re eig(A + B K)); found rate={rate:g}. Ask for a smaller rate.")
    n, delays = sys.n, sys.delays
    if rate * delays.max() > MAX_EXPONENT:
        raise DesignInfeasibleError(
            f"decay_certificate: rate x longest delay = {rate:g} x {delays.max():g} = {rate * delays.max():.4g}: the "
            f"functional's weight e^(rate y) spans e^{rate * delays.max():.4g} over the delay window, so its mu "
            f"would exceed that, beyond what the solver resolves (limit rate x D <= {MAX_EXPONENT:g}). Ask for "
            f"rate <= {MAX_EXPONENT / delays.max():.4g}.")
    delayed = np.flatnonzero(delays > 0)
    Bd = sys.B[:, delayed]
    P = cp.Variable((n, n), symmetric=True)
    a = cp.Variable(delayed.size) if delayed.size else None
    t = cp.Variable()
    lyapunov = closed.T @ P + P @ closed + rate * P
    if a is not None:
        lmi = cp.bmat([[lyapunov, P @ Bd], [Bd.T @ P, -cp.diag(a)]])
        extra = [a >= 1, cp.multiply(np.exp(rate * delays[delayed]), a) <= t]
    else:
        lmi, extra = lyapunov, []
    # Strictness relative to V's own weights (P, a), not to t ~ e^{rate D}: homogeneous, so long delays keep it.
    weights = cp.bmat([[P, np.zeros((n, delayed.size))], [np.zeros((delayed.size, n)), cp.diag(a)]]) \
        if a is not None else P
    constraints = [P >> np.eye(n), P << t * np.eye(n), symmetric(lmi) + STRICT * symmetric(weights) << 0] + extra
    solve_lmi(cp.Problem(cp.Minimize(t), constraints), f"a decay certificate at rate {rate:g}",
              f"Ask for a smaller rate (below 2 alpha = {2 * alpha:.6g}).")
    failed = (f"decay_certificate: the solver's answer fails the LMI check at rate {rate:g}. "
              f"Ask for a smaller rate (below 2 alpha = {2 * alpha:.6g}).")
    if P.value is None or (a is not None and a.value is None):  # a solved problem has values: a failed check
        raise DesignInfeasibleError(failed)
    Pv = (P.value + P.value.T) / 2
    av = np.asarray(a.value, dtype=float) if a is not None else np.zeros(0)
    check = closed.T @ Pv + Pv @ closed + rate * Pv
    if delayed.size:
        check = np.block([[check, Pv @ Bd], [Bd.T @ Pv, -np.diag(av)]])
    eig_P = np.linalg.eigvalsh(Pv)
    if np.linalg.eigvalsh((check + check.T) / 2).max() > 0 or eig_P.min() <= 0 or np.any(av <= 0):
        raise DesignInfeasibleError(failed)
    low = min(eig_P.min(), av.min(initial=np.inf))
    high = max(eig_P.max(), (av * np.exp(rate * delays[delayed])).max(initial=0.0))
    if delayed.size:
        forward = _squared_bound(*_segment_norms(_segments(sys, K, forward=True)))
        inverse = _squared_bound(*_segment_norms(_segments(sys, K, forward=False)))
    else:
        forward = inverse = 1.0
    weights = np.zeros(sys.m)
    weights[delayed] = av
    condition = high / low
    return DecayCertificate(float(forward * inverse * condition), float(rate), NORMS["quadratic"], read_only(Pv),
                            read_only(weights), float(condition), forward, inverse)
