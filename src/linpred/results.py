"""The results linpred's functions return: what a user reads, never constructs.

Each public function hands back one of these (``simulate`` a
:class:`SimulationResult`, ``loop_stability`` a :class:`LoopStability`, ...);
they are listed here, one import away, for ``isinstance`` checks and type
annotations (``from linpred.results import LoopStability``). Every one is a
:class:`Result`: frozen, with a one-line ``summary``, a ``to_dict()`` and,
where it has one, a ``plot()``.
"""

from ._result import Result
from .analysis.compare import Comparison
from .analysis.delay_equation.margin import DelayMargin
from .analysis.delay_equation.roots import CharacteristicRoots
from .analysis.runs.certificate import DecayCertificate
from .analysis.runs.decay import DecayReport
from .analysis.sampled.norms import H2Norm, HinfNorm
from .analysis.sampled.robustness import MismatchMargin
from .analysis.sampled.stability import LoopStability
from .analysis.sampled.stability_map import StabilityMap
from .analysis.sampled.worst_case import WorstCaseDecay
from .analysis.scorecard import Scorecard
from .design.abscissa import AbscissaDesign
from .design.ranged import RangeDesign
from .design.robust import RobustDesign
from .design.tradeoff import RobustTradeoff
from .export import CExport, FormCExport, ObserverCExport
from .loop.result import SimulationResult
from .loop.step_info import StepInfo
from .sweeps._result import SweepFailure, SweepResult

__all__ = [
    "Result",
    "SimulationResult",
    "StepInfo",
    "CharacteristicRoots",
    "DelayMargin",
    "DecayReport",
    "DecayCertificate",
    "Comparison",
    "Scorecard",
    "SweepResult",
    "SweepFailure",
    "LoopStability",
    "WorstCaseDecay",
    "MismatchMargin",
    "StabilityMap",
    "H2Norm",
    "HinfNorm",
    "RobustDesign",
    "RangeDesign",
    "RobustTradeoff",
    "AbscissaDesign",
    "CExport",
    "ObserverCExport",
    "FormCExport",
]
