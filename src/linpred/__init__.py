"""linpred: predictor feedback for systems whose inputs arrive after distinct delays.

The plant is ``X'(t) = A X(t) + sum_i b_i U_i(t - D_i)``, one delay per input
channel. linpred builds the explicit predictor laws of Bekiaris-Liberis and
Krstic (``U_i = k_i^T P_i`` with ``P_i(t) = X(t + D_i)``), runs them exactly
in sampled data, and compares them against the same gains applied without
compensation.

The top level holds what a user calls: the plants and controllers they
build, the functions that design, simulate, analyze and export. What those
functions return lives in :mod:`linpred.results`; errors and warnings in
:mod:`linpred.errors`; the BLAS thread knobs in :mod:`linpred.blas`; the
controller contract and the held-input buffer, for a controller of one's
own, in :mod:`linpred.loop`. Conventions: ``u = K x``; channels in the
user's order; time series indexed ``(signal, time)``.
"""

import dis as _dis
import sys as _sys

from ._version import __version__ as __version__
from .analysis.runs.certificate import decay_certificate
from .analysis.compare import compare
from .analysis.runs.decay import verify_decay
from .exact.loop import closed_loop, lifted_loop
from .loop.form import LinearForm
from .linear.external import from_control
from .analysis.delay_equation.margin import abscissa_sweep, delay_margin
from .analysis.sampled.norms import h2_norm, hinf_norm
from .analysis.sampled.robustness import mismatch_margin
from .analysis.sampled.stability_map import stability_map
from .analysis.delay_equation.roots import characteristic_roots, spectral_abscissa, uncompensated_roots
from .analysis.sampled.stability import loop_stability
from .analysis.sampled.worst_case import worst_case_decay
from .design.gains import is_stabilizable, lqr_gain, place_gain, uncontrollable_modes
from .design.lmi import lmi_gain
from .export import export_c, load_design, save_design
from .linear.controllers import NominalFeedback, PredictorFeedback
from .linear.observer import ObserverPredictorFeedback
from .linear.pid import simc_pi, simc_pid
from .linear.smith import FilteredSmithPredictor, SmithPredictor
from .linear.tracking import TrackingFeedback, with_integrators
from .loop.simulate import simulate
from .loop.step_info import step_info
from .nonlinear.linearize import linearize
from .linear.system import DelaySystem
from .loop.delay_schedule import DelaySchedule, PeriodicDelay
from .sweeps.sweep import grid, sweep
from .design.abscissa import minimize_abscissa
from .design.robust import robust_gain
from .design.tradeoff import robust_tradeoff

from . import blas, errors, exact, examples, loop, nonlinear, plot, results  # plot imports matplotlib on first use

__all__ = [
    "DelaySystem",
    "DelaySchedule",
    "PeriodicDelay",
    "PredictorFeedback",
    "NominalFeedback",
    "ObserverPredictorFeedback",
    "SmithPredictor",
    "FilteredSmithPredictor",
    "simc_pi",
    "simc_pid",
    "TrackingFeedback",
    "with_integrators",
    "LinearForm",
    "from_control",
    "simulate",
    "step_info",
    "linearize",
    "is_stabilizable",
    "uncontrollable_modes",
    "place_gain",
    "lqr_gain",
    "lmi_gain",
    "robust_gain",
    "robust_tradeoff",
    "minimize_abscissa",
    "characteristic_roots",
    "uncompensated_roots",
    "spectral_abscissa",
    "delay_margin",
    "abscissa_sweep",
    "verify_decay",
    "decay_certificate",
    "compare",
    "sweep",
    "grid",
    "lifted_loop",
    "closed_loop",
    "loop_stability",
    "worst_case_decay",
    "mismatch_margin",
    "stability_map",
    "h2_norm",
    "hinf_norm",
    "export_c",
    "save_design",
    "load_design",
    "results",
    "errors",
    "blas",
    "loop",
    "exact",
    "nonlinear",
    "examples",
    "plot",
]

_IMPORT_FROM = _dis.opmap["IMPORT_FROM"]

#: The names that left the top level in 0.4, and their homes. ``linpred.X`` for one of them raises an
#: AttributeError that names the new spelling, and ``from linpred import X`` an ImportError that does.
MOVED = {
    **dict.fromkeys(results.__all__, "linpred.results"),
    **dict.fromkeys(loop.__all__, "linpred.loop"),
    **dict.fromkeys(exact.__all__, "linpred.exact"),
    **dict.fromkeys(errors.__all__, "linpred.errors"),  # SweepError among them
    **dict.fromkeys(blas.__all__, "linpred.blas"),
}
#: Names removed in 0.4 for another one, and what to write instead.
REPLACED = {"ObserverLoop": "linpred.exact.LiftedLoop (ObserverLoop was its alias; the one lifted loop)"}


def __getattr__(name: str) -> object:
    home = MOVED.get(name)
    if home is None and name not in REPLACED:
        raise AttributeError(f"module 'linpred' has no attribute {name!r}")
    message = (f"linpred.{name} was removed in linpred 0.4: use {REPLACED[name]}." if home is None else
               f"linpred.{name} moved to {home}.{name} in linpred 0.4: write {home}.{name}, or "
               f"`from {home} import {name}`.")
    # `from linpred import X` would replace an AttributeError by a bare "cannot import name": say it there too.
    caller = _sys._getframe(1)
    if 0 <= caller.f_lasti < len(caller.f_code.co_code) and caller.f_code.co_code[caller.f_lasti] == _IMPORT_FROM:
        raise ImportError(message, name="linpred")
    raise AttributeError(message, name=name, obj=None)
