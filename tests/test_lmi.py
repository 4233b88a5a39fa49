"""LMI gain design and the Lyapunov-Krasovskii decay certificate."""

import control
import numpy as np
import pytest
from scipy.linalg import expm

import linpred
from linpred.analysis.runs.certificate import _segment_norms, _segments, _squared_bound
from linpred.errors import DesignInfeasibleError
from _reference import random_plant


def abscissa(M):
    return np.linalg.eigvals(M).real.max()


@pytest.mark.parametrize("n, m", [(2, 1), (3, 2), (5, 2)])
@pytest.mark.parametrize("decay", [0.0, 0.5, 2.0])
def test_lmi_gain_achieves_the_decay(n, m, decay, rng):
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    K = linpred.lmi_gain((A, B), decay=decay)
    assert K.shape == (m, n)
    assert abscissa(A + B @ K) <= -decay
    assert abscissa(A + B @ K) < 0


def test_scalar_lmi_gain_is_the_smallest_gain():
    """x' = a x + b u: the LMI's minimum-norm gain is exactly -(a + decay) / b (up to its safety margin)."""
    a, b, decay = 0.7, 2.0, 1.5
    K = linpred.lmi_gain(([[a]], [[b]]), decay=decay)
    assert K[0, 0] == pytest.approx(-(a + decay) / b, rel=1e-5)
    assert a + b * K[0, 0] <= -decay


def test_lmi_gain_respects_the_norm_bound(rng):
    A = rng.standard_normal((4, 4))
    B = rng.standard_normal((4, 2))
    free = linpred.lmi_gain((A, B), decay=1.0)
    bound = 1.05 * np.linalg.norm(free, 2)
    K = linpred.lmi_gain((A, B), decay=1.0, max_gain=bound)
    assert np.linalg.norm(K, 2) <= bound and abscissa(A + B @ K) <= -1.0
    with pytest.raises(DesignInfeasibleError, match=r"above max_gain=0.1; the LMI is sufficient, not "
                                                            r"necessary.*Use a smaller `decay` or a larger `max_gain`"):
        linpred.lmi_gain((A, B), decay=1.0, max_gain=0.1)


def test_lmi_gain_accepts_systems(rng):
    sys, _ = random_plant(rng, 3, [0.2, 0.4])
    K = linpred.lmi_gain(sys, decay=1.0)
    np.testing.assert_allclose(linpred.lmi_gain((sys.A, sys.B), decay=1.0), K, rtol=1e-8, atol=1e-10)
    plant = control.ss(sys.A, sys.B, np.eye(3), 0)
    np.testing.assert_allclose(linpred.lmi_gain(plant, decay=1.0), K, rtol=1e-8, atol=1e-10)


def test_unmovable_modes_make_the_lmi_infeasible():
    A = np.diag([1.0, -0.5])
    B = np.array([[1.0], [0.0]])
    with pytest.raises(DesignInfeasibleError, match=r"cannot be moved by any input.*Use decay < 0\.5"):
        linpred.lmi_gain((A, B), decay=1.0)
    K = linpred.lmi_gain((A, B), decay=0.3)
    assert abscissa(A + B @ K) <= -0.3
    with pytest.raises(DesignInfeasibleError, match=r"real part above -decay = -0"):
        linpred.lmi_gain((np.diag([1.0, 2.0]), B), decay=0.0)  # not stabilizable


def test_a_decay_beyond_floating_point_is_named():
    """Reachable in exact arithmetic, but 1e8 times the plant's time scale: say so (was a Riccati message about Q)."""
    double = ([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    assert abscissa(np.array(double[0]) + np.array(double[1]) @ linpred.lmi_gain(double, decay=1e5)) <= -1e5
    with pytest.raises(DesignInfeasibleError, match=r"no gain reaches `decay` = 1e\+08 to working precision: "
                                                            r"the plant's own time scale is \|\|A\|\|_2 = 1"):
        linpred.lmi_gain(double, decay=1e8)


def test_lmi_gain_bad_input():
    with pytest.raises(ValueError, match=r"`decay` must be a rate >= 0; found -1\. It is the decay itself, not a pole: "
                                         r"decay=1 asks for max Re eig\(A \+ B K\) <= -1"):
        linpred.lmi_gain(([[1.0]], [[1.0]]), decay=-1.0)
    with pytest.raises(ValueError, match=r"`decay` must be finite and >= 0; found inf"):
        linpred.lmi_gain(([[1.0]], [[1.0]]), decay=np.inf)
    with pytest.raises(TypeError, match=r"`decay` must be a real number; found True"):
        linpred.lmi_gain(([[1.0]], [[1.0]]), decay=True)
    with pytest.raises(ValueError, match=r"`max_gain` must be finite and > 0; found 0.0"):
        linpred.lmi_gain(([[1.0]], [[1.0]]), decay=1.0, max_gain=0.0)
    with pytest.raises(ValueError, match=r"`B` must have shape \(1, any\)"):
        linpred.lmi_gain(([[1.0]], [[1.0], [2.0]]), decay=1.0)


# --- the decay certificate -------------------------------------------------------------------------------------

def discretized_norm(sys, K, h, inverse=False):
    """||(X, u) -> (X, w)||^2 (or of the inverse map) on piecewise-constant data, w sampled at cell midpoints.

    g(y) is flowed cell by cell with exact half-cell steps; w_i = u_i - k_i^T g (forward) or
    u_i = w_i + k_i^T h (inverse, flow A + B K). A lower estimate of the operator norm that converges as h -> 0.
    """
    A, B, D = sys.A, sys.B, sys.delays
    n = sys.n
    cells = np.round(D / h).astype(int)
    offsets = np.r_[0, np.cumsum(cells)]
    dim = n + offsets[-1]
    g = np.hstack([np.eye(n), np.zeros((n, dim - n))])
    rows = [g.copy()]
    for c in range(cells.max()):
        arrived, alive = D <= c * h + 1e-12, D > c * h + 1e-12
        M = A + B @ K if inverse else A + B[:, arrived] @ K[arrived]
        block = np.zeros((n + alive.sum(),) * 2)
        block[:n, :n], block[:n, n:] = M, B[:, alive]
        E = expm(block * h / 2)
        drive = np.zeros((alive.sum(), dim))
        drive[np.arange(alive.sum()), n + offsets[:-1][alive] + c] = 1.0
        middle = E[:n, :n] @ g + E[:n, n:] @ drive
        for r, i in enumerate(np.flatnonzero(alive)):
            rows.append((drive[r] + (1 if inverse else -1) * K[i] @ middle)[None, :])
        g = E[:n, :n] @ middle + E[:n, n:] @ drive
    T = np.vstack(rows)
    scale_in = np.r_[np.ones(n), np.full(dim - n, np.sqrt(h))]
    scale_out = np.r_[np.ones(n), np.full(T.shape[0] - n, np.sqrt(h))]
    return np.linalg.norm(scale_out[:, None] * T / scale_in[None, :], 2) ** 2


@pytest.mark.parametrize("delays", [[0.2, 0.5], [0.5, 0.0], [0.3, 0.3, 0.6]], ids=["m2", "zero", "equal"])
def test_transformation_bounds_dominate_the_operator_norms(delays, rng):
    sys, K = random_plant(rng, 3, delays)
    for inverse in (False, True):
        bound = _squared_bound(*_segment_norms(_segments(sys, K, forward=not inverse)))
        estimate = discretized_norm(sys, K, 0.01, inverse)
        assert estimate <= bound
        assert bound < 10 * estimate  # conservative, not vacuous


CERTIFICATE_CASES = [(3, [0.2, 0.5], "continuous"), (3, [0.4, 0.1, 0.3], "discrete"), (2, [0.3, 0.0], "continuous"),
                     (4, [0.25, 0.25], "discrete")]


@pytest.mark.parametrize("n, delays, method", CERTIFICATE_CASES)
def test_certificate_bounds_simulations(n, delays, method, rng):
    """Gamma_2(t) <= mu Gamma_2(0) e^{-rate t} along predictor runs from random states and histories."""
    sys, K = random_plant(rng, n, delays)
    alpha = -abscissa(sys.A + sys.B @ K)
    dt = 0.002 if method == "continuous" else 0.005
    for rate in (None, 1.5 * alpha):
        cert = linpred.decay_certificate(sys, K, rate=rate)
        assert cert.rate == pytest.approx(alpha if rate is None else rate)
        for _ in range(2):
            history = [(lambda w, p: lambda th: np.sin(w * th + p))(*rng.uniform(0, 6, 2)) for _ in range(sys.m)]
            run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, dt, method=method),
                                   rng.standard_normal(n), 15.0, dt, u_history=history)
            measured = linpred.verify_decay(run, norm="quadratic")
            assert np.all(measured.gamma <= cert.bound(run.t, measured.gamma[0]))
            assert cert.rate <= measured.rate


def test_certificate_without_delay_is_a_lyapunov_bound(rng):
    sys, K = random_plant(rng, 3, [0.0, 0.0])
    cert = linpred.decay_certificate(sys, K, rate=1.5 * -abscissa(sys.A + sys.B @ K))
    assert cert.forward == cert.inverse == 1.0 and cert.mu == pytest.approx(cert.condition)
    x0 = rng.standard_normal(3)
    t = np.linspace(0, 5, 101)
    gamma = np.array([np.sum((expm((sys.A + sys.B @ K) * s) @ x0) ** 2) for s in t])
    assert np.all(gamma <= cert.bound(t, gamma[0]))


def test_certificate_refuses_what_cannot_hold():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
    with pytest.raises(DesignInfeasibleError, match=r"A \+ B K is not Hurwitz"):
        linpred.decay_certificate(sys, [[-0.5]])
    with pytest.raises(DesignInfeasibleError, match=r"decays at most at 2 alpha = 2 .*; found rate=2"):
        linpred.decay_certificate(sys, [[-2.0]], rate=2.0)
    with pytest.raises(ValueError, match=r"`gain_or_controller` must have shape \(1, 1\)"):
        linpred.decay_certificate(sys, [[-2.0, 1.0]])
    with pytest.raises(ValueError, match=r"`rate` must be finite and > 0"):
        linpred.decay_certificate(sys, [[-2.0]], rate=-1.0)


@pytest.mark.parametrize("case", ["A*1e4", "B*1e-6", "units", "chain12", "chain4-fast", "m>n"])
def test_lmi_gain_survives_hostile_scaling(case, rng):
    """Feasible problems the unscaled LMI called infeasible: the decay must be met, whatever the scaling."""
    A, B, decay = rng.standard_normal((3, 3)), rng.standard_normal((3, 1)), 1.0
    T = np.diag([1.0, 1e5, 1e-5])
    A, B, decay = {"A*1e4": (A * 1e4, B, 1e4), "B*1e-6": (A, B * 1e-6, 1.0),
                   "units": (T @ A @ np.linalg.inv(T), T @ B, 1.0),
                   "chain12": (np.diag(np.ones(11), 1), np.eye(12)[:, -1:], 1.0),
                   "chain4-fast": (np.diag(np.ones(3), 1), np.eye(4)[:, -1:], 10.0),
                   "m>n": (np.array([[1.0]]), np.array([[1.0, 2.0, 3.0]]), 1.0)}[case]
    K = linpred.lmi_gain((A, B), decay=decay)
    assert abscissa(A + B @ K) <= -decay


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_scalar_lmi_gain_is_scale_covariant(scale):
    """x' = a x + b u in any time unit: K = -(a + decay) / b exactly (within the safety margin)."""
    a, b, decay = 0.7 * scale, 2.0, 1.5 * scale
    K = linpred.lmi_gain(([[a]], [[b]]), decay=decay)
    assert K[0, 0] == pytest.approx(-(a + decay) / b, rel=1e-4)


def test_certificate_reads_plant_and_gain_from_a_run(rng):
    sys, K = random_plant(rng, 2, [0.2, 0.4])
    run = linpred.simulate(sys, linpred.PredictorFeedback(sys, K, 0.01), rng.standard_normal(2), 1.0, 0.01)
    assert linpred.decay_certificate(run).mu == pytest.approx(linpred.decay_certificate(sys, K).mu, rel=1e-9)
    with pytest.raises(TypeError, match=r"pass `gain_or_controller` only with a DelaySystem"):
        linpred.decay_certificate(run, K)
    with pytest.raises(TypeError, match=r"with a DelaySystem, pass the gain too"):
        linpred.decay_certificate(sys)


def test_a_certificate_is_refused_for_a_run_it_does_not_describe(rng):
    """An uncompensated run (here unstable), a predictor on another plant, an observer: not the certified loop."""
    sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [1.5], C=[[1.0, 0.0]], output_delays=[0.1])
    K = linpred.place_gain(sys, [-1.0, -2.0])
    runs = {"NominalFeedback on its own model": linpred.NominalFeedback(K, dt=0.01),
            "PredictorFeedback built on a model other": linpred.PredictorFeedback(sys.with_delays([1.2]), K, 0.01),
            "ObserverPredictorFeedback on its own model": linpred.ObserverPredictorFeedback(
                sys, K, 0.01, observer_poles=[-3.0, -4.0])}
    for what, ctrl in runs.items():
        run = linpred.simulate(sys, ctrl, [1.0, 0.0], 1.0, on_divergence="ignore")
        with pytest.raises(ValueError, match=rf"this run is {what}.* decay_certificate\(run.system, "
                                             r"run.controller.gain\); to measure this run's decay, call verify_decay"):
            linpred.decay_certificate(run)
    with pytest.raises(TypeError, match=r"`run_or_plant` must be a linpred.results.SimulationResult or a "
                                        r"linpred.DelaySystem"):
        linpred.decay_certificate((sys.A, sys.B), K)


def test_certificate_reads_a_controllers_gain(rng):
    sys, K = random_plant(rng, 2, [0.2, 0.4])
    expected = linpred.decay_certificate(sys, K)
    assert linpred.decay_certificate(sys, linpred.PredictorFeedback(sys, K, 0.01)) == expected
    assert linpred.decay_certificate(sys, linpred.NominalFeedback(K)).mu == expected.mu


def test_long_delays_are_certified_or_refused_by_name():
    """x' = u(t - D), K = -1: the certificate's weight e^{rate y} makes mu >= e^{rate D}. D = 15 used to be called
    infeasible (the solver's strictness was relative to t ~ e^15); rate D above 20 is refused before the solver."""
    cert = linpred.decay_certificate(linpred.DelaySystem([[0.0]], [[1.0]], [15.0]), [[-1.0]])
    assert cert.rate == 1.0 and np.exp(15.0) <= cert.mu < 1e4 * np.exp(15.0)
    with pytest.raises(DesignInfeasibleError, match=r"rate x longest delay = 1 x 1e\+06 = 1e\+06.*Ask for "
                                                           r"rate <= 2e-05"):
        linpred.decay_certificate(linpred.DelaySystem([[0.0]], [[1.0]], [1e6]), [[-1.0]])
    with pytest.raises(DesignInfeasibleError, match=r"rate x longest delay = 1e\+08 x 1"):
        linpred.decay_certificate(linpred.DelaySystem([[0.0]], [[1.0]], [1.0]), [[-1e8]])
