"""No third-party exception escapes the analyses, on random stable and unstable state- and output-feedback designs.

Every exception an analysis raises must be linpred's own (its error classes),
or a ``ValueError`` / ``TypeError`` raised from linpred's code (the last frame
of the traceback is in the package): a SciPy ``ValueError: f(a) and f(b) must
have different signs`` or a ``LinAlgError`` escaping from a fast path fails.
"""

import pathlib
import traceback
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import linpred

PACKAGE = pathlib.Path(linpred.__file__).resolve().parent


def linpreds_own(error):
    """Whether `error` is one linpred may raise: its own class, or a ValueError/TypeError raised in its code."""
    if type(error).__module__.split(".")[0] == "linpred":
        return True
    if isinstance(error, (ValueError, TypeError)):
        origin = pathlib.Path(traceback.extract_tb(error.__traceback__)[-1].filename).resolve()
        return PACKAGE in origin.parents
    return False


def design(seed, n, delays, dt, method, flip, stretch, kind, noise_on=None):
    """A random plant, a gain (LQR, possibly sign-flipped: unstable), a controller and a mismatched plant.

    `kind` is the controller: ``"predictor"``, ``"nominal"`` (no compensation) or ``"observer"`` (output feedback
    from random outputs with random sensor delays, its observer placed or Kalman, the Kalman process noise on the
    inputs or the state, as `noise_on` says, with a W of either shape).
    """
    rng = np.random.default_rng(seed)
    m = len(delays)
    p = int(rng.integers(1, n + 1))
    model = linpred.DelaySystem(rng.standard_normal((n, n)) * 0.8, rng.standard_normal((n, m)), delays,
                                C=rng.standard_normal((p, n)), output_delays=rng.choice([0.0, 0.05, 0.2], p))
    K = linpred.lqr_gain(model, np.eye(n), np.eye(m)) * flip
    if kind == "nominal":
        ctrl = linpred.NominalFeedback(K, dt=dt)
    elif kind == "observer":
        W = np.eye(m) if rng.random() < 0.5 else np.eye(n)  # per input channel or on the state, as noise_on says
        observer = ({"noise": (W, np.eye(p)), "noise_on": noise_on} if rng.random() < 0.5
                    else {"observer_poles": -1.0 - rng.random(n) * 4})
        ctrl = linpred.ObserverPredictorFeedback(model, K, dt, method=method, **observer)
    else:
        ctrl = linpred.PredictorFeedback(model, K, dt, method=method)
    plant = linpred.DelaySystem(model.A * (1 + 0.05 * rng.standard_normal()), model.B, model.delays * stretch,
                                C=model.C, output_delays=model.output_delays * stretch)
    return model, plant, K, ctrl


def analyses(model, plant, K, ctrl, outputs="x", rtol=1e-4):
    """Each analysis as a thunk, named (the exact-loop ones, then the uncompensated loop's and the verdict).

    `outputs` and `rtol` are drawn for the norms: names, indices, repeats, values out of range or of other types.
    """
    return {
        "lifted_loop": lambda: linpred.lifted_loop(plant, ctrl),
        "closed_loop": lambda: linpred.closed_loop(plant, ctrl),
        "controller_statespace": lambda: linpred.exact.controller_statespace(ctrl),
        "loop_stability": lambda: linpred.loop_stability(plant, ctrl, count=3),
        "worst_case_decay": lambda: linpred.worst_case_decay(plant, ctrl, 0.5),
        "mismatch_margin": lambda: linpred.mismatch_margin(model, ctrl, step=0.25, limit=0.5, xtol=1e-6),
        "mismatch_margin[0]": lambda: linpred.mismatch_margin(plant, ctrl, channel=0, step=0.3, limit=0.6),
        "stability_map": lambda: linpred.stability_map(plant, ctrl, ("delay", [-0.3, 0.3]), ("A", [0.0, 0.2])),
        "uncompensated_roots": lambda: linpred.uncompensated_roots(plant, K, count=3),
        "delay_margin": lambda: linpred.delay_margin(plant, K),
        "verify_decay": lambda: linpred.verify_decay(linpred.simulate(plant, ctrl, np.ones(plant.n), 2.0)),
        "h2_norm": lambda: linpred.h2_norm(plant, ctrl, outputs=outputs),
        "hinf_norm": lambda: linpred.hinf_norm(plant, ctrl, outputs=outputs, rtol=rtol),
    } | ({"mismatch_margin[output]": lambda: linpred.mismatch_margin(plant, ctrl, delays="output", step=0.3,
                                                                      limit=0.6)}
         if getattr(ctrl, "measures", "state") == "output" else {})


#: The norms' `outputs`: the named sets, names (also of the plant's own outputs, which the loop does not have),
#: indices (also out of range, negative, NumPy's), repeats, and things that are no selection at all.
OUTPUTS = st.one_of(
    st.sampled_from(["x", "u", "xu", "y", "x[0]", "u[1]", "", 1.5, None, True, np.int64(1), np.float64(0.0)]),
    st.lists(st.one_of(st.sampled_from(["x[0]", "x[1]", "u[0]", "u[1]", "y[0]", "x"]), st.integers(-2, 8),
                       st.sampled_from([1.5, None, np.int64(0)])), max_size=4),
    st.tuples(st.integers(0, 3), st.integers(0, 3)))
#: `rtol` of hinf_norm: ordinary, at and beyond the bounds floating point supports, and not a number.
RTOLS = st.sampled_from([1e-4, 1e-10, 0.5, 1e-300, 1e-11, 0.6, 0.0, -1e-3, float("nan"), float("inf"), "1e-4"])


@settings(suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(1, 3),
       delays=st.lists(st.sampled_from([0.0, 0.1, 0.15, 0.3, 0.45, 1.2]), min_size=1, max_size=2),
       dt=st.sampled_from([0.05, 0.1, 0.01]), method=st.sampled_from(["discrete", "continuous"]),
       flip=st.sampled_from([1.0, 1.0, -0.5, 4.0]), stretch=st.sampled_from([1.0, 0.6, 1.3, 1.9]),
       kind=st.sampled_from(["predictor", "nominal", "observer"]), outputs=OUTPUTS, rtol=RTOLS,
       noise_on=st.sampled_from([None, "input", "state", "sensor"]))
def test_analyses_raise_only_linpreds_errors(seed, n, delays, dt, method, flip, stretch, kind, outputs, rtol,
                                              noise_on):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unstable designs warn, as they should; only exceptions matter here
        try:
            model, plant, K, ctrl = design(seed, n, delays, dt, method, flip, stretch, kind, noise_on)
        except Exception as error:  # noqa: BLE001 - e.g. a discrete law on delays not multiples of dt: linpred says so
            assert linpreds_own(error), f"building the design raised {error!r}"
            return
        for name, call in analyses(model, plant, K, ctrl, outputs, rtol).items():
            try:
                call()
            except Exception as error:  # noqa: BLE001 - every exception is checked: linpred's own, or a failure
                assert linpreds_own(error), f"{name} raised a third-party {type(error).__name__}: {error}"


def test_the_check_tells_linpreds_errors_from_others():
    try:
        linpred.loop_stability(linpred.DelaySystem([[1.0]], [[1.0]], [0.1]), linpred.NominalFeedback([[1.0]]))
    except ValueError as error:
        assert linpreds_own(error)
    try:
        from scipy.optimize import brentq
        brentq(lambda x: 1.0, 0.0, 1.0)
    except ValueError as error:
        assert not linpreds_own(error)  # SciPy's "f(a) and f(b) must have different signs"
