"""Measured exponential decay of a simulated loop: the paper's estimate ``Gamma(t) <= mu Gamma(0) e^{-lambda t}``.

Two norms of the loop's state ``(X(t), U_i on [t - D_i, t))``:

- ``"paper"``: ``Gamma(t) = |X(t)| + sum_i integral_{t - D_i}^t U_i(theta)^2 dtheta``, as in the
  paper's Theorem for linear systems (:ref:`theory-gamma`);
- ``"quadratic"``: ``Gamma_2(t) = |X(t)|^2 + sum_i integral_{t - D_i}^t U_i(theta)^2 dtheta``.

The paper's norm mixes a linear and a quadratic term, so no constant ``mu``
can serve every initial condition: scaling ``X(0)`` by ``s`` scales
``Gamma(0)`` like ``s`` and the later input energy like ``s^2``. For one run
``mu`` is still well defined, and that is what :func:`verify_decay`
measures. The quadratic norm is homogeneous (scaling the data by ``s``
scales it by ``s^2``); it is the norm :func:`~linpred.decay_certificate`
certifies, so compare a certificate with ``verify_decay(..., norm="quadratic")``.

The verdict accounts for the finite window. After the longest delay
``D = max D_i`` the predictor loop's state is exactly
``X(t) = e^{(A + B K)(t - t_0)} X(t_0)`` (continuous-time ideal), and after
one more delay its input windows hold only such inputs. So the estimator
(a least-squares fit of ``log Gamma`` on the tail) is applied twice on the
same window, starting at ``2 D`` or later: to the run, and to that
reference trajectory started from the run's own state at ``t_0 = D``. Close
eigenvalues, a slowly rotating pair or a short window bias both fits alike.
The promise is a lower bound on the rate: ``holds`` when the run decays at
least as fast as the smaller of that reference rate and the asymptotic rate
``-max Re eig(A + B K)`` (within ``rtol``). A run may decay faster: its
initial data may not excite the slowest mode of ``A + B K``, a coarse sample
period makes the sampled loop ``x_{k+1} = (F + G K) x_k`` faster than the
continuous ideal, and a loop without prediction has another spectrum; the
report says which (``note``). A run that ends before the window can hold a
few samples is reported as undecided rather than as unstable.

Inputs are held between samples, so the integrals are exact sums of held
values, including the fraction of a sample cut by a delay that is not a
whole number of samples, and including the input history before ``t = 0``.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from ..._result import Result
from ..._validation import positive_scalar, read_only, shown, sign_hint
from ...loop._sampling import SNAP
from ...loop.schedule import Schedule
from ...loop.result import SimulationResult
from ...linear.system import DelaySystem
from ._faster import rate_of, why_faster

__all__ = ["DecayReport", "verify_decay", "NORMS"]

#: Names of the norms of :func:`verify_decay`, with the formula each one means.
NORMS = {
    "paper": "Gamma(t) = |X(t)| + sum_i int_{t-D_i}^t U_i^2",
    "quadratic": "Gamma_2(t) = |X(t)|^2 + sum_i int_{t-D_i}^t U_i^2",
}
#: Fewest samples in the fit window for a verdict.
MIN_SAMPLES = 3


@dataclass(frozen=True, eq=False, repr=False)
class DecayReport(Result):
    """What a run shows about ``Gamma(t) <= mu Gamma(0) e^{-rate t}``.

    Attributes
    ----------
    rate : float
        Decay rate fitted on the window: least squares on the logarithm of
        the upper envelope of ``Gamma`` (its running maximum, which follows
        the peaks when ``Gamma`` oscillates). Negative when ``Gamma`` grows;
        NaN when the run is too short to decide.
    mu : float
        Smallest constant with ``Gamma(t_k) <= mu Gamma(0) e^{-rate t_k}``
        at every sample of the run (NaN when undecided).
    expected_rate : float
        The asymptotic rate the delay-free design promises: with
        ``alpha = -max Re eig(A + B K)``, ``alpha`` for the paper's norm
        (``2 alpha`` when ``alpha < 0``, as the input energy then grows
        fastest) and ``2 alpha`` for the quadratic norm.
    window_rate : float
        The same estimator on the same window applied to the ideal loop
        ``X' = (A + B K) X`` started from the run's state at the longest
        delay: what `rate` should be on this window (:ref:`theory-gamma`).
    holds : bool
        Whether ``Gamma`` decays at least as fast as promised: decided,
        ``expected_rate > 0``, ``rate > 0`` and
        ``rate >= (1 - rtol) * min(window_rate, expected_rate)``. A faster
        decay holds (`note` says why it is faster).
    decided : bool
        False when the run ends too early (before twice the longest delay
        plus a few samples) to tell; then `holds` is False and says nothing.
    window : tuple of float
        ``(start, end)`` of the fit.
    norm : str
        ``"paper"`` or ``"quadratic"`` (:ref:`theory-gamma`).
    rtol : float
        Relative tolerance used for `holds`.
    t, gamma : numpy.ndarray
        Sample times and ``Gamma`` at them.
    note : str
        Why the run decays faster than ``A + B K`` promises (a slowest mode
        not excited by the initial data, the sampled loop, no prediction),
        or why ``A + B K`` is not Hurwitz (a gain of the opposite sign
        convention); ``""`` when there is nothing to add.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.5]], [[1.0]], [0.5])
    >>> report = linpred.verify_decay(linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-1.5]], dt=0.01),
    ...                                                [1.0], 8.0, 0.01))
    >>> report.holds, round(report.expected_rate, 6)
    (True, 1.0)
    """

    rate: float
    mu: float
    expected_rate: float
    window_rate: float
    holds: bool
    decided: bool
    window: tuple[float, float]
    norm: str
    rtol: float
    t: np.ndarray
    gamma: np.ndarray
    note: str = ""

    _repr_fields = ("rate", "mu", "expected_rate", "window_rate", "holds", "decided", "norm")

    @property
    def summary(self) -> str:
        """One paragraph, in words, of what the run shows."""
        name = NORMS[self.norm]
        start, end = self.window
        if not self.decided:
            return (f"{name}: the run ends at t = {self.t[-1]:g}, too early to decide. After the longest delay the "
                    f"loop is X' = (A + B K) X and one more delay clears the input windows, so the fit needs samples "
                    f"from t = {start:g} on (A + B K promises rate {self.expected_rate:.4g}). Simulate longer."
                    + (f" {self.note}" if self.note else ""))
        bound = f"Gamma(t) <= {self.mu:.3g} Gamma(0) exp({-self.rate:+.4g} t) for t in [0, {end:g}]"
        window = (f"on [{start:g}, {end:g}] the ideal loop itself fits {self.window_rate:.4g}"
                  if abs(self.window_rate - self.expected_rate) > self.rtol * abs(self.expected_rate) else "")
        promise = f"A + B K promises {self.expected_rate:.4g}" + (f" ({window})" if window else "")
        note = f" {self.note}" if self.note else ""
        if abs(self.rate) * end < 1e-6:  # Gamma changes by less than a millionth over the run
            return (f"{name} neither decays nor grows (fitted rate {self.rate:.2g}) while {promise}; the loop is "
                    f"not exponentially stable. {bound}.{note}")
        if self.rate < 0:
            return (f"{name} grows: fitted rate {self.rate:.4g} (Gamma multiplies by e every {1 / -self.rate:.3g} "
                    f"time units) while {promise}; the loop is unstable. {bound}.{note}")
        if self.holds:
            if self.rate > (1 + self.rtol) * self.expected_rate:
                return (f"{name} decays at rate {self.rate:.4g}, faster than the {self.expected_rate:.4g} that A + B K "
                        f"promises (a lower bound: this holds): {bound}.{note}")
            return f"{name} decays at rate {self.rate:.4g}, as {promise}, rtol={self.rtol:g}: {bound}.{note}"
        if self.expected_rate <= 0:
            return (f"{name} decays at rate {self.rate:.4g}, but A + B K is not Hurwitz ({promise}): "
                    f"{bound}.{note}")
        off = 1 - self.rate / min(self.window_rate, self.expected_rate)
        return (f"{name} decays at rate {self.rate:.4g}, slower than {promise} ({off:.0%} slower, rtol={self.rtol:g}): "
                f"{bound}.{note}")


def linear_run(run: object, func: str) -> tuple[DelaySystem, NDArray[np.float64]]:
    """``(system, gain)`` of a linear run, or a TypeError that says what `run` is."""
    if not isinstance(run, SimulationResult):
        raise TypeError(f"{func}: `run` must be a linpred.results.SimulationResult (from linpred.simulate); "
                        f"found {type(run).__name__}.")
    gain = getattr(run.controller, "gain", None)  # the Controller protocol has no gain: linear laws add it
    if not isinstance(run.system, DelaySystem) or gain is None:
        raise TypeError(f"{func}: `run` must be a run of a linear plant (DelaySystem) under a linear controller "
                        f"with a gain (PredictorFeedback or NominalFeedback); found a {type(run.system).__name__} "
                        f"under {type(run.controller).__name__}. Exponential decay at the rate of A + B K is a "
                        "statement about linear loops.")
    if run.traces is not None:
        raise ValueError(f"{func}: `run` is a batch of {run.traces} traces; the analysis reads one trajectory. "
                         "Pass run.trace(b) for trace b.")
    return run.system, np.asarray(gain, dtype=np.float64)


def input_energy(u: NDArray[np.float64], u_past: NDArray[np.float64], dt: float,
                 delays: NDArray[np.float64]) -> NDArray[np.float64]:
    """``sum_i integral_{t_k - D_i}^{t_k} U_i^2`` at every sample, exactly for held inputs.

    `u` (m, N + 1) holds the inputs, `u_past` (m, L) the held inputs before
    ``t = 0`` in lag order (as ``SimulationResult.u_past``).

    The window ``y in [0, tau_i]`` of channel ``i`` is covered by the cells of
    its held samples (:meth:`Schedule.cells <linpred.loop.schedule.Schedule.cells>`):
    whole cells of ``u_{k-1}, ..., u_{k-d_i}`` and, for a fractional delay, the
    part ``r_i`` of the cell of ``u_{k-d_i-1}``. Each window is summed
    directly (no difference of running sums), so the energy keeps its
    relative accuracy however far it decays.
    """
    past, samples = u_past.shape[1], u.shape[1]
    schedule = Schedule(delays, dt)
    with np.errstate(over="ignore"):
        # Time order, the one conversion from lag order: cell c is held on [(c - past) dt, ...).
        cells = np.hstack([u_past[:, ::-1], u]) ** 2 * dt
    now = np.arange(samples) + past  # cell of u_k
    energy = np.zeros(samples)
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


def decay_norm(x: NDArray[np.float64], u: NDArray[np.float64], u_past: NDArray[np.float64], dt: float,
               delays: NDArray[np.float64], norm: str) -> NDArray[np.float64]:
    """``Gamma`` (``norm="paper"``) or ``Gamma_2`` (``"quadratic"``) at every sample of a run's data."""
    if norm not in NORMS:
        raise ValueError(f"`norm` must be one of {tuple(NORMS)}; found {shown(norm)}. {NORMS}")
    scale = np.abs(x).max(axis=0)  # |x| = scale |x / scale|: no underflow of 1e-300 ** 2, no overflow of 1e200 ** 2
    with np.errstate(over="ignore", invalid="ignore"):
        state = scale * np.linalg.norm(x / np.where(scale > 0, scale, 1.0), axis=0)
        return (state if norm == "paper" else state ** 2) + input_energy(u, u_past, dt, delays)


def _fitted_rate(t: NDArray[np.float64], gamma: NDArray[np.float64]) -> float:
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


def _reference_gamma(sys: DelaySystem, K: NDArray[np.float64], run: SimulationResult, k0: int,
                     norm: str) -> NDArray[np.float64]:
    """``Gamma`` of the ideal loop ``X' = (A + B K) X`` from ``X(t_{k0})``, inputs ``U_i = k_i^T X(t + D_i)``.

    Exact at the samples whose input windows start at or after ``t_{k0}``
    (the zero "history" before it is never read there).
    """
    closed = sys.A + sys.B @ K
    steps, power = run.t.size - k0, expm(closed * run.dt)
    x = run.x[:, k0:k0 + 1]
    with np.errstate(over="ignore", invalid="ignore"):
        while x.shape[1] < steps:  # doubling: [x_0..x_{j-1}] then step^j times it
            x = np.hstack([x, power @ x])
            power = power @ power
    x = x[:, :steps]
    ahead = np.stack([K[i] @ expm(closed * d) for i, d in enumerate(sys.delays)])  # k_i^T e^{A_cl D_i}
    lags = Schedule(sys.delays, run.dt).history_length
    return decay_norm(x, ahead @ x, np.zeros((sys.m, lags)), run.dt, sys.delays, norm)


def verify_decay(run: SimulationResult, *, norm: str = "paper", tail: float = 0.5, rtol: float = 0.05) -> DecayReport:
    """Measure the exponential decay of a simulated loop and compare it with the design.

    Computes ``Gamma`` at every sample (:ref:`theory-gamma`; the input
    history before ``t = 0`` counts), fits its decay rate on the tail of the
    run (from twice the longest delay on at the earliest), finds the
    smallest ``mu`` with ``Gamma(t) <= mu Gamma(0) e^{-rate t}`` over the
    whole run, and compares the rate with what the ideal loop
    ``X' = (A + B K) X`` gives on the same window (:ref:`theory-gamma`).
    The plant and the gain are read from the run.

    Parameters
    ----------
    run : SimulationResult
        A run of :func:`linpred.simulate` of a :class:`~linpred.DelaySystem`
        under a :class:`~linpred.PredictorFeedback` or
        :class:`~linpred.NominalFeedback`.
    norm : {"paper", "quadratic"}, optional
        ``|X|`` (default, the paper's Theorem) or ``|X|^2`` as the state term.
    tail : float, optional
        Fraction of the run, at its end, on which the rate is fitted
        (default 0.5); the window never starts before twice the longest delay.
    rtol : float, optional
        Relative tolerance on the rate for `holds` (default 0.05).

    Returns
    -------
    DecayReport

    Raises
    ------
    TypeError
        If `run` is not a linear run with a gain (a nonlinear run, say).
    ValueError
        If `norm` or `tail` is invalid, or the run starts from zero data.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    >>> K = [[-2.0]]                      # A + B K = -1
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt=0.01), [1.0], T=10.0, dt=0.01)
    >>> report = linpred.verify_decay(run)
    >>> report.holds, round(report.rate, 2), report.expected_rate
    (True, 1.01, 1.0)

    Without prediction the same gain fails once the delay is 1:

    >>> slow = sys.with_delays([1.0])
    >>> nominal = linpred.simulate(slow, linpred.NominalFeedback(K), [1.0], T=10.0, dt=0.01)
    >>> print(linpred.verify_decay(nominal).summary[:60])
    Gamma(t) = |X(t)| + sum_i int_{t-D_i}^t U_i^2 grows: fitted
    """
    sys, K = linear_run(run, "verify_decay")
    tail = positive_scalar(tail, "tail")
    rtol = positive_scalar(rtol, "rtol")
    if tail > 1:
        raise ValueError(f"`tail` must be a fraction of the run in (0, 1]; found {tail}.")
    gamma = decay_norm(run.x, run.u, run.u_past, run.dt, sys.delays, norm)
    t = run.t
    tiny = np.finfo(float).tiny  # below it (subnormal numbers) a decaying state rounds to a constant
    if not (np.isfinite(gamma[0]) and gamma[0] >= tiny):
        if np.any(run.x[:, 0]) or np.any(run.u_past):
            raise ValueError(f"verify_decay: Gamma(0) = {gamma[0]:g} is outside the floating-point range (|x0| = "
                             f"{np.abs(run.x[:, 0]).max():.3g}, largest past input "
                             f"{np.abs(run.u_past).max(initial=0):.3g}). The loop is linear: simulate from x0 and "
                             "u_history scaled into a moderate range.")
        raise ValueError("`run` starts from zero state and zero input history (Gamma(0) = 0): there is no decay "
                         "to measure. Simulate from a nonzero x0 or u_history.")
    cut = ""
    ends = np.flatnonzero(~np.isfinite(gamma) | (gamma < tiny))
    if ends.size:  # overflow at the end of a diverging run, or Gamma below the smallest normal double of a decaying one
        last = int(ends[0])
        if not np.isfinite(gamma[last]) and getattr(run, "success", False):
            raise ValueError(f"verify_decay: Gamma overflows at t = {t[last]:g} though the run stays finite (|x| up to "
                             f"{np.abs(run.x).max():.3g}): the input energy of data this large is outside the "
                             "floating-point range. The loop is linear: simulate from x0 and u_history scaled into a "
                             "moderate range.")
        cut = (f"Gamma overflowed at t = {t[last]:g}, where the run diverged" if not np.isfinite(gamma[last]) else
               f"Gamma fell below the floating-point range ({tiny:.3g}) at t = {t[last]:g}") \
            + "; the fit uses the run up to then."
        t, gamma = t[:last], gamma[:last]
    alpha = -float(np.linalg.eigvals(sys.A + sys.B @ K).real.max())
    expected = rate_of(alpha, norm)
    hint = " ".join(filter(None, [cut, sign_hint(sys.A, sys.B, K).strip() if alpha <= 0 else ""]))
    k0 = int(np.searchsorted(run.t, sys.delays.max() - 1e-9 * run.dt))  # first sample at or after the longest delay
    longest = sys.delays.max()
    start = max(t[-1] * (1 - tail), 2 * longest + (run.dt if longest > 0 else 0.0))
    on_tail = (t >= start - 1e-9 * run.dt) & (gamma > 0)
    if on_tail.sum() < MIN_SAMPLES or k0 >= t.size:
        nan = float("nan")
        return DecayReport(nan, nan, expected, nan, False, False, (float(start), float(t[-1])), norm, rtol,
                           read_only(t.copy()), read_only(gamma), hint)
    rate = _fitted_rate(t[on_tail], gamma[on_tail])
    positive = gamma > 0
    mu = float(np.exp(np.max(np.log(gamma[positive]) + rate * t[positive]) - np.log(gamma[0])))
    reference = _reference_gamma(sys, K, run, k0, norm)[:t.size - k0][on_tail[k0:]]
    usable = np.all(np.isfinite(reference) & (reference > 0))
    window_rate = _fitted_rate(t[on_tail], reference) if usable else expected
    # A lower bound on the rate: the smaller of what the ideal loop shows on this window and its asymptotic rate.
    promised = min(window_rate, expected)
    holds = bool(expected > 0 and rate > 0 and promised > 0 and rate >= (1 - rtol) * promised)
    note = hint
    if holds and rate > (1 + rtol) * expected:
        note = " ".join(filter(None, [cut, why_faster(sys, K, run, k0, rate, window_rate, expected, norm, rtol)]))
    return DecayReport(rate, mu, expected, window_rate, holds, True, (float(start), float(t[-1])), norm, rtol,
                       read_only(t.copy()), read_only(gamma), note)
