"""Analysis: rightmost roots, delay margin and decay check of the 4-state, 3-delay loop of bench_linear."""

import numpy as np

import linpred
from bench_linear import DT, T, case
from linpred.blas import limited
from run import Row, median_time

#: Collocation size of the baseline: a generous fixed size, without the root-bound rule.
DENSE_N = 200


def sweep_margin(sys, K, scales):
    """Baseline: the first sign change of the spectral abscissa over a grid of scales, then bisection."""
    def abscissa(c):
        return linpred.uncompensated_roots(sys.with_delays(sys.delays * c), K, count=1).abscissa

    previous = scales[0]
    for c in scales[1:]:
        if abscissa(c) >= 0:
            lo, hi = previous, c
            for _ in range(30):
                mid = (lo + hi) / 2
                lo, hi = (lo, mid) if abscissa(mid) >= 0 else (mid, hi)
            return hi
        previous = c
    return np.inf


def root_bound_size(sys, K, edge):
    """``ceil(tau R(edge)) + 11``: the size the root bound asks for right of the certified edge (the former rule).

    ``R(x) = ||A|| + sum_i ||b_i k_i^T|| e^{-x D_i}`` bounds ``|s|`` for every root with ``Re s >= x``; the
    delays are distinct here, tau is the longest.
    """
    bound = np.linalg.norm(sys.A, 2) + sum(np.linalg.norm(np.outer(sys.B[:, i], K[i]), 2) * np.exp(-edge * d)
                                           for i, d in enumerate(sys.delays))
    return int(np.ceil(sys.delays.max() * bound)) + 11


def size_rows(sys, K, repeat):
    """The automatic collocation size against the root bound's, on the same certified roots."""
    for count, gain in ((2, K), (3, 3 * K), (10, K)):
        found = linpred.uncompensated_roots(sys, gain, count=count)
        N = root_bound_size(sys, gain, found.complete_right_of)
        bound = linpred.uncompensated_roots(sys, gain, count=count, N=N)
        assert np.allclose(found.roots, bound.roots, rtol=1e-10, atol=1e-10)
        assert np.isfinite(found.complete_right_of) and np.isfinite(bound.complete_right_of)
        with limited("loop"):
            fast = median_time(lambda gain=gain, count=count: linpred.uncompensated_roots(sys, gain, count=count),
                               repeat=repeat)
            slow = median_time(lambda gain=gain, count=count, N=N: linpred.uncompensated_roots(sys, gain, count=count,
                                                                                               N=N), repeat=repeat)
        yield Row(f"uncompensated_roots, count={count}, {'3 x ' if gain is not K else ''}LQR gain "
                  f"(N={found.discretization} vs {N})", fast, slow, "s", "<= 0.5",
                  "one pass at N = ceil(R) + 11, the root bound's size (the former rule's last pass)")


def rows(quick):
    sys, K, x0 = case()
    yield from size_rows(sys, K, 5 if quick else 15)
    found = linpred.uncompensated_roots(sys, K, count=10)
    dense = linpred.uncompensated_roots(sys, K, count=10, N=DENSE_N)
    assert np.allclose(found.roots, dense.roots, rtol=1e-10, atol=1e-10)
    repeat = 5 if quick else 20
    fast = median_time(lambda: linpred.uncompensated_roots(sys, K, count=10), repeat=repeat)
    slow = median_time(lambda: linpred.uncompensated_roots(sys, K, count=10, N=DENSE_N), repeat=1 if quick else 5)
    yield Row(f"10 rightmost roots, n=4, 3 delays (N={found.discretization})", fast, slow, "s", "<= 0.1 s",
              f"fixed N={DENSE_N}, same Newton")
    yield Row("  max residual (relative backward error)", found.residuals.max(), dense.residuals.max(), "",
              "<= 1e-10", f"fixed N={DENSE_N}")

    margin = float(linpred.delay_margin(sys, K))
    scales = np.linspace(0.0, 2.0, 41)[1:]
    assert abs(sweep_margin(sys, K, scales) - margin) < 1e-6 * margin
    yield Row("delay margin (phase scan)", median_time(lambda: linpred.delay_margin(sys, K), repeat=repeat // 2 + 1),
              median_time(lambda: sweep_margin(sys, K, scales), repeat=1 if quick else 3), "s", "",
              "abscissa sweep (40 scales) + bisection")

    ctrl = linpred.PredictorFeedback(sys, K, DT)
    run = linpred.simulate(sys, ctrl, x0, T, DT)
    yield Row("verify_decay, 20 s run (20,000 samples)", median_time(lambda: linpred.verify_decay(run),
                                                                     repeat=3 if quick else 7),
              median_time(lambda: linpred.simulate(sys, ctrl, x0, T, DT), repeat=3 if quick else 7), "s", "",
              "the simulation itself")
    yield Row("decay_certificate", median_time(lambda: linpred.decay_certificate(sys, K), repeat=1 if quick else 3),
              median_time(lambda: linpred.lmi_gain(sys, decay=1.0), repeat=1 if quick else 3), "s", "",
              "lmi_gain on the same plant")
