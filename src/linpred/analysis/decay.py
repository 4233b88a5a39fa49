"""Measured exponential decay of a simulated loop: the paper's estimate ``Gamma(t) <= mu Gamma(0) e^{-lambda t}``.

Two norms of the loop's state ``(X(t), U_i on [t - D_i, t))``:

- ``"paper"``: ``Gamma(t) = |X(t)| + sum_i integral_{t - D_i}^t U_i(theta)^2 dtheta``, as in the
  paper's Theorem for linear systems (DESIGN.md);
- ``"quadratic"``: ``Gamma_2(t) = |X(t)|^2 + sum_i integral_{t - D_i}^t U_i(theta)^2 dtheta``.

The paper's norm mixes a linear and a quadratic term, so no constant ``mu``
can serve every initial condition: scaling ``X(0)`` by ``s`` scales
``Gamma(0)`` like ``s`` and the later input energy like ``s^2``. For one run
``mu`` is still well defined, and that is what :func:`verify_decay`
measures. The quadratic norm is homogeneous (scaling the data by ``s``
scales it by ``s^2``); it is the norm :func:`~linpred.decay_certificate`
certifies, so compare a certificate with ``verify_decay(..., norm="quadratic")``.

Inputs are held between samples, so the integrals are exact sums of held
values, including the fraction of a sample cut by a delay that is not a
whole number of samples, and including the input history before ``t = 0``.
"""

from dataclasses import dataclass

import numpy as np

from .._validation import check_gain, positive_scalar, read_only
from ..sampled._sampling import SNAP, history_lags
from ..sampled.schedule import Schedule
from ..sampled.result import SimulationResult
from ..system import DelaySystem

__all__ = ["DecayReport", "verify_decay", "NORMS"]

#: Names of the norms of :func:`verify_decay`, with the formula each one means.
NORMS = {
    "paper": "Gamma(t) = |X(t)| + sum_i int_{t-D_i}^t U_i^2",
    "quadratic": "Gamma_2(t) = |X(t)|^2 + sum_i int_{t-D_i}^t U_i^2",
}


@dataclass(frozen=True, eq=False)
class DecayReport:
    """What a run shows about ``Gamma(t) <= mu Gamma(0) e^{-rate t}``.

    Attributes
    ----------
    rate : float
        Decay rate fitted on the tail of the run: least squares on the
        logarithm of the upper envelope of ``Gamma`` (its running maximum,
        which follows the peaks when ``Gamma`` oscillates). Negative when
        ``Gamma`` grows.
    mu : float
        Smallest constant with ``Gamma(t_k) <= mu Gamma(0) e^{-rate t_k}``
        at every sample of the run.
    expected_rate : float
        The rate the delay-free design promises: with
        ``alpha = -max Re eig(A + B K)``, ``alpha`` for the paper's norm
        (``2 alpha`` when ``alpha < 0``, as the input energy then grows
        fastest) and ``2 alpha`` for the quadratic norm.
    holds : bool
        Whether ``Gamma`` decays at the expected rate: ``expected_rate > 0``,
        ``rate > 0`` and ``|rate - expected_rate| <= rtol * expected_rate``.
    norm : str
        ``"paper"`` or ``"quadratic"`` (module documentation).
    rtol : float
        Relative tolerance used for `holds`.
    t, gamma : numpy.ndarray
        Sample times and ``Gamma`` at them.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.5]], [[1.0]], [0.5])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-1.5]], dt=0.01)
    >>> report = linpred.verify_decay(linpred.simulate(sys, ctrl, [1.0], 8.0, 0.01), sys, [[-1.5]])
    >>> report.holds, round(report.expected_rate, 6)
    (True, 1.0)
    """

    rate: float
    mu: float
    expected_rate: float
    holds: bool
    norm: str
    rtol: float
    t: np.ndarray
    gamma: np.ndarray

    @property
    def summary(self):
        """One paragraph, in words, of what the run shows."""
        name = NORMS[self.norm]
        T = self.t[-1]
        bound = f"Gamma(t) <= {self.mu:.3g} Gamma(0) exp({-self.rate:+.4g} t) for t in [0, {T:g}]"
        if self.rate <= 0:
            growth = f"multiplies by e every {1 / -self.rate:.3g} time units" if self.rate < 0 else "does not decay"
            return (f"{name} grows: fitted rate {self.rate:.4g} (Gamma {growth}) while A + B K promises decay at "
                    f"rate {self.expected_rate:.4g}; the loop is unstable. {bound}.")
        if self.holds:
            return (f"{name} decays at rate {self.rate:.4g}, as A + B K promises ({self.expected_rate:.4g}, "
                    f"rtol={self.rtol:g}): {bound}.")
        return (f"{name} decays at rate {self.rate:.4g}, but A + B K promises {self.expected_rate:.4g} "
                f"(off by {abs(self.rate / self.expected_rate - 1):.0%} with rtol={self.rtol:g}"
                f"{'' if self.expected_rate > 0 else '; A + B K is not Hurwitz'}): {bound}.")

    def __str__(self):
        return self.summary

    def __repr__(self):
        return (f"DecayReport(rate={self.rate:.6g}, mu={self.mu:.6g}, expected_rate={self.expected_rate:.6g}, "
                f"holds={self.holds}, norm={self.norm!r})")


def _check_run(result, sys):
    if not isinstance(result, SimulationResult):
        raise TypeError(f"`result` must be a linpred.SimulationResult (from linpred.simulate); "
                        f"found {type(result).__name__}.")
    if not isinstance(sys, DelaySystem):
        raise TypeError(f"`sys` must be a linpred.DelaySystem; found {type(sys).__name__}.")
    fix = "Pass the plant the run was simulated with."
    if result.x.shape[0] != sys.n:
        raise ValueError(f"`result` has {result.x.shape[0]} states (x of shape {result.x.shape}) but `sys` has "
                         f"n={sys.n}. {fix}")
    if result.u.shape[0] != sys.m:
        raise ValueError(f"`result` has {result.u.shape[0]} inputs (u of shape {result.u.shape}) but `sys` has "
                         f"m={sys.m}. {fix}")
    if not np.allclose(result.delays, sys.delays, rtol=1e-12, atol=0):
        raise ValueError(f"`result` was simulated with delays {result.delays.tolist()} but `sys` has delays "
                         f"{sys.delays.tolist()}. {fix}")
    needed = int(history_lags(sys.delays, result.dt).max())
    if result.u_past.ndim != 2 or result.u_past.shape[0] != sys.m or result.u_past.shape[1] < needed:
        raise ValueError(f"`result.u_past` must hold at least {needed} past samples per channel to cover the longest "
                         f"delay; found shape {result.u_past.shape}.")


def input_energy(result, delays):
    """``sum_i integral_{t_k - D_i}^{t_k} U_i^2`` at every sample, exactly for held inputs.

    The window ``y in [0, tau_i]`` of channel ``i`` is covered by the cells of
    its held samples (:meth:`Schedule.cells <linpred.sampled.schedule.Schedule.cells>`):
    whole cells of ``u_{k-1}, ..., u_{k-d_i}`` and, for a fractional delay, the
    part ``r_i`` of the cell of ``u_{k-d_i-1}``. Each window is summed
    directly (no difference of running sums), so the energy keeps its
    relative accuracy however far it decays.
    """
    dt, past = result.dt, result.u_past.shape[1]
    schedule = Schedule(delays, dt)
    with np.errstate(over="ignore"):
        # Time order, the one conversion from lag order: cell c is held on [(c - past) dt, ...).
        cells = np.hstack([result.u_past[:, ::-1], result.u]) ** 2 * dt
    now = np.arange(result.t.size) + past  # cell of u_k
    energy = np.zeros(result.t.size)
    for i in range(len(delays)):
        lags, lo, hi = schedule.cells(i, 0.0, schedule.tau[i])
        full = np.abs(hi - lo - 1) <= SNAP
        if full.any():  # consecutive lags: one reduceat over [k - last, k - first]
            first, last = lags[full].min(), lags[full].max()
            bounds = np.column_stack([now - last, now - first + 1]).ravel()
            energy += np.add.reduceat(np.append(cells[i], 0.0), bounds)[::2]
        for lag, weight in zip(lags[~full], (hi - lo)[~full]):
            energy += weight * cells[i, now - lag]
    return energy


def decay_norm(result, sys, norm):
    """``Gamma`` (``norm="paper"``) or ``Gamma_2`` (``"quadratic"``) at every sample of `result`."""
    if norm not in NORMS:
        raise ValueError(f"`norm` must be one of {tuple(NORMS)}; found {norm!r}. {NORMS}")
    state = np.linalg.norm(result.x, axis=0)
    with np.errstate(over="ignore"):
        return (state if norm == "paper" else state ** 2) + input_energy(result, sys.delays)


def _fitted_rate(t, gamma):
    """Decay rate of the upper envelope of `gamma`, by least squares on its logarithm.

    The envelope is the running maximum toward the end for a decaying
    `gamma` (whose later half peaks lower than its earlier half) and from
    the start otherwise; it follows the peaks of an oscillating `gamma`
    (whose state part touches zero in a scalar loop with complex roots).
    """
    half = t.size // 2
    if gamma[half:].max() < gamma[:half].max():
        envelope = np.maximum.accumulate(gamma[::-1])[::-1]
    else:
        envelope = np.maximum.accumulate(gamma)
    return -float(np.polyfit(t, np.log(envelope), 1)[0])


def verify_decay(result, sys, K, *, norm="paper", tail=0.5, rtol=0.05):
    """Measure the exponential decay of a simulated loop and compare it with the design.

    Computes ``Gamma`` at every sample (module documentation; the input
    history before ``t = 0`` counts), fits its decay rate on the tail of the
    run, finds the smallest ``mu`` with ``Gamma(t) <= mu Gamma(0) e^{-rate t}``
    over the whole run, and compares the rate with the one ``A + B K``
    promises. For the predictor loop the state obeys ``X' = (A + B K) X``
    after the longest delay, so the two agree up to the sampling error
    ``O(dt)``; for a loop that grows, the report says so.

    Parameters
    ----------
    result : SimulationResult
        A run of :func:`linpred.simulate` on `sys`.
    sys : DelaySystem
        The simulated plant (its delays set the integration windows).
    K : array_like, shape (m, n)
        The nominal gain, ``u = K x``, that sets the expected rate.
    norm : {"paper", "quadratic"}, optional
        ``|X|`` (default, the paper's Theorem) or ``|X|^2`` as the state term.
    tail : float, optional
        Fraction of the run, at its end, on which the rate is fitted
        (default 0.5). Make it start after the longest delay.
    rtol : float, optional
        Relative tolerance on the rate for `holds` (default 0.05).

    Returns
    -------
    DecayReport

    Raises
    ------
    ValueError
        If `result` does not match `sys` (states, inputs, delays, history),
        `K` has the wrong shape, the run starts from zero data, or the tail
        holds fewer than 3 samples with ``Gamma > 0``.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> K = [[-2.0]]                      # A + B K = -1
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt=0.01), [1.0], T=10.0, dt=0.01)
    >>> report = linpred.verify_decay(run, sys, K)
    >>> report.holds, round(report.rate, 2), report.expected_rate
    (True, 1.01, 1.0)

    Without prediction the same gain fails once the delay is 1:

    >>> slow = sys.with_delays([1.0])
    >>> nominal = linpred.simulate(slow, linpred.NominalFeedback(K), [1.0], T=10.0, dt=0.01)
    >>> print(linpred.verify_decay(nominal, slow, K).summary[:60])
    Gamma(t) = |X(t)| + sum_i int_{t-D_i}^t U_i^2 grows: fitted
    """
    _check_run(result, sys)
    K = check_gain(K, sys.n, sys.m)
    tail = positive_scalar(tail, "tail")
    rtol = positive_scalar(rtol, "rtol")
    if tail > 1:
        raise ValueError(f"`tail` must be a fraction of the run in (0, 1]; found {tail}.")
    gamma = decay_norm(result, sys, norm)
    t = result.t
    finite = np.isfinite(gamma)
    if not finite.all():  # the input energy overflowed at the end of a diverging run
        last = int(np.argmin(finite))
        t, gamma = t[:last], gamma[:last]
    if gamma.size == 0 or gamma[0] <= 0:
        raise ValueError("`result` starts from zero state and zero input history (Gamma(0) = 0): there is no decay "
                         "to measure. Simulate from a nonzero x0 or u_history.")
    on_tail = (t >= t[-1] * (1 - tail)) & (gamma > 0)
    if on_tail.sum() < 3:
        raise ValueError(f"the tail of the run (last {tail:.0%}, {int(on_tail.sum())} samples with Gamma > 0) is too "
                         "short to fit a rate; simulate longer or pass a larger `tail`.")
    rate = _fitted_rate(t[on_tail], gamma[on_tail])
    positive = gamma > 0
    mu = float(np.exp(np.max(np.log(gamma[positive]) + rate * t[positive]) - np.log(gamma[0])))
    alpha = -float(np.linalg.eigvals(sys.A + sys.B @ K).real.max())
    expected = 2 * alpha if norm == "quadratic" or alpha < 0 else alpha
    holds = bool(expected > 0 and rate > 0 and abs(rate - expected) <= rtol * expected)
    return DecayReport(rate, mu, expected, holds, norm, rtol, read_only(t.copy()), read_only(gamma))
