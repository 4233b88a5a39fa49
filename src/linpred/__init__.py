"""linpred: predictor feedback for systems whose inputs arrive after distinct delays.

The plant is ``X'(t) = A X(t) + sum_i b_i U_i(t - D_i)``, one delay per input
channel. linpred builds the explicit predictor laws of Bekiaris-Liberis and
Krstic (``U_i = k_i^T P_i`` with ``P_i(t) = X(t + D_i)``), runs them exactly
in sampled data, and compares them against the same gains applied without
compensation. Errors and warnings live in :mod:`linpred.errors`, the BLAS
thread knobs in :mod:`linpred.blas`. Conventions: ``u = K x``; channels in the user's order; time
series indexed ``(signal, time)``.
"""

from ._version import __version__ as __version__
from ._result import Result
from .analysis.runs.certificate import DecayCertificate, decay_certificate
from .analysis.compare import Comparison, compare
from .analysis.scorecard import Scorecard
from .analysis.runs.decay import DecayReport, verify_decay
from .exact.loop import LiftedLoop, closed_loop, controller_statespace, lifted_loop
from .loop.form import LinearForm
from .linear.external import from_control
from .loop.form_feedback import FormFeedback
from .analysis.delay_equation.margin import DelayMargin, abscissa_sweep, delay_margin
from .analysis.sampled.norms import H2Norm, HinfNorm, h2_norm, hinf_norm
from .analysis.sampled.robustness import MismatchMargin, mismatch_margin
from .analysis.sampled.stability_map import StabilityMap, stability_map
from .analysis.delay_equation.roots import (CharacteristicRoots, characteristic_roots, spectral_abscissa,
                                            uncompensated_roots)
from .analysis.sampled.stability import LoopStability, loop_stability
from .analysis.sampled.worst_case import WorstCaseDecay, worst_case_decay
from .design.gains import is_stabilizable, lqr_gain, place_gain, uncontrollable_modes
from .design.lmi import lmi_gain
from .export import CExport, ObserverCExport, export_c, load_design, save_design
from .linear.controllers import NominalFeedback, PredictorFeedback
from .linear.observer import ObserverPredictorFeedback
from .linear.pid import simc_pi, simc_pid
from .linear.smith import FilteredSmithPredictor, SmithPredictor
from .linear.tracking import TrackingFeedback, with_integrators
from .loop.history import InputHistory
from .loop.protocol import Controller
from .loop.result import SimulationResult
from .loop.simulate import simulate
from .loop.step_info import StepInfo, step_info
from .nonlinear.linearize import linearize
from .linear.system import DelaySystem
from .loop.delay_schedule import DelaySchedule, PeriodicDelay
from .sweeps.sweep import SweepError, SweepFailure, SweepResult, grid, sweep
from .design.abscissa import AbscissaDesign, minimize_abscissa
from .design.robust import RobustDesign, robust_gain
from .design.tradeoff import RobustTradeoff, robust_tradeoff

from . import blas, errors, examples, nonlinear, plot  # plot imports matplotlib on first use

__all__ = [
    "Result",
    "DelaySystem",
    "DelaySchedule",
    "PeriodicDelay",
    "InputHistory",
    "Controller",
    "PredictorFeedback",
    "NominalFeedback",
    "ObserverPredictorFeedback",
    "SmithPredictor",
    "FilteredSmithPredictor",
    "simc_pi",
    "simc_pid",
    "TrackingFeedback",
    "with_integrators",
    "SimulationResult",
    "simulate",
    "step_info",
    "StepInfo",
    "linearize",
    "is_stabilizable",
    "uncontrollable_modes",
    "place_gain",
    "lqr_gain",
    "lmi_gain",
    "characteristic_roots",
    "uncompensated_roots",
    "spectral_abscissa",
    "CharacteristicRoots",
    "delay_margin",
    "DelayMargin",
    "abscissa_sweep",
    "verify_decay",
    "DecayReport",
    "decay_certificate",
    "DecayCertificate",
    "compare",
    "Comparison",
    "Scorecard",
    "sweep",
    "grid",
    "SweepResult",
    "SweepFailure",
    "SweepError",
    "lifted_loop",
    "LiftedLoop",
    "LinearForm",
    "FormFeedback",
    "from_control",
    "closed_loop",
    "controller_statespace",
    "loop_stability",
    "LoopStability",
    "worst_case_decay",
    "WorstCaseDecay",
    "mismatch_margin",
    "MismatchMargin",
    "stability_map",
    "StabilityMap",
    "h2_norm",
    "H2Norm",
    "hinf_norm",
    "HinfNorm",
    "robust_gain",
    "RobustDesign",
    "robust_tradeoff",
    "RobustTradeoff",
    "minimize_abscissa",
    "AbscissaDesign",
    "export_c",
    "CExport",
    "ObserverCExport",
    "save_design",
    "load_design",
    "errors",
    "blas",
    "nonlinear",
    "examples",
    "plot",
]
