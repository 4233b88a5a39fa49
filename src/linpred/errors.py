"""Exceptions and warnings raised by linpred.

Every error is a subclass of the built-in exception a caller would catch
anyway (dimension and value problems are :class:`ValueError`), so
``except ValueError`` keeps working; the subclasses let a caller tell the
reasons apart.
"""

from __future__ import annotations

import pickle
import sys
from types import FrameType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # for the annotations only: this module imports nothing at run time
    import numpy as np
    from numpy.typing import NDArray

__all__ = [
    "NotStabilizableError",
    "DesignInfeasibleError",
    "UnstableGainWarning",
    "IncompleteAnalysisWarning",
    "SimulationDivergedError",
    "DivergenceWarning",
    "DesignAccuracyWarning",
    "VectorizationWarning",
    "IntegrationAccuracyWarning",
    "ConditioningWarning",
    "SweepError",
]


class NotStabilizableError(ValueError):
    """The pair ``(A, B)`` has modes that no gain can move.

    Parameters
    ----------
    message : str
        What failed, and how to fix it.
    eigenvalues : numpy.ndarray
        The eigenvalues of ``A`` that fail the PBH rank test.

    Attributes
    ----------
    eigenvalues : numpy.ndarray
        As given.

    Examples
    --------
    The second state of this plant is unstable and no input reaches it:

    >>> import linpred
    >>> plant = linpred.DelaySystem([[-1.0, 0.0], [0.0, 1.0]], [[1.0], [0.0]], [0.5])
    >>> try:
    ...     linpred.place_gain(plant, [-1.0, -2.0])
    ... except linpred.errors.NotStabilizableError as error:
    ...     print(error.eigenvalues.real)
    [1.]
    >>> issubclass(linpred.errors.NotStabilizableError, ValueError)
    True
    """

    def __init__(self, message: str, eigenvalues: NDArray[np.complexfloating[Any]]) -> None:
        super().__init__(message)
        self.eigenvalues = eigenvalues


class DesignInfeasibleError(ValueError):
    """A convex gain-design or certificate problem has no solution.

    Examples
    --------
    A decay rate of 2 needs a gain larger than the bound allows:

    >>> import linpred
    >>> plant = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.5])
    >>> try:
    ...     linpred.lmi_gain(plant, decay=2.0, max_gain=0.1)
    ... except linpred.errors.DesignInfeasibleError:
    ...     print("infeasible")
    infeasible
    >>> issubclass(linpred.errors.DesignInfeasibleError, ValueError)
    True
    """


class UnstableGainWarning(UserWarning):
    """A gain leaves ``A + B K`` without a stability margin.

    A warning rather than an error: comparing unstable designs is a
    legitimate study.

    Examples
    --------
    A predictor built on a gain that leaves ``A + B K`` unstable warns:

    >>> import warnings, linpred
    >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     ctrl = linpred.PredictorFeedback(plant, [[1.0]], 0.1)
    >>> [w.category.__name__ for w in caught]
    ['UnstableGainWarning']
    """


class IncompleteAnalysisWarning(UserWarning):
    """An analysis could not examine everything it was asked to.

    Its result still holds within the limits the message states (for
    example, roots to the right of a given real part, or delay scales up to
    a given bound); the message says which limit to raise.

    Examples
    --------
    With incommensurate delays, :func:`~linpred.delay_margin` examines delay
    scales up to `max_scale` only, and says so:

    >>> import warnings, numpy as np, linpred
    >>> plant = linpred.DelaySystem(-2 * np.eye(2), np.eye(2), [1.0, np.sqrt(2)])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     margin = linpred.delay_margin(plant, -np.eye(2), max_scale=5.0)
    >>> [w.category.__name__ for w in caught]
    ['IncompleteAnalysisWarning']
    """


class SimulationDivergedError(ArithmeticError):
    """A simulation left the floating-point range (raised by ``simulate(..., on_divergence="raise")``).

    Parameters
    ----------
    message : str
        What diverged, and when.
    result : SimulationResult
        The run up to the last finite sample (kept as ``result``).

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[400.0]], [[1.0]], [0.1])
    >>> try:
    ...     linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], 5.0, 0.01, on_divergence="raise")
    ... except linpred.errors.SimulationDivergedError as error:
    ...     print(error.result.status, error.result.t[-1] < 5.0)
    diverged True
    """

    def __init__(self, message: str, result: Any) -> None:  # a SimulationResult, from a higher layer
        super().__init__(message)
        self.result = result


class DivergenceWarning(UserWarning):
    """A simulation left the floating-point range and stopped early (the default of ``simulate``).

    Examples
    --------
    >>> import warnings, linpred
    >>> sys = linpred.DelaySystem([[400.0]], [[1.0]], [0.1])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], 5.0, 0.01)
    >>> caught[0].category.__name__, run.status
    ('DivergenceWarning', 'diverged')
    """


class DesignAccuracyWarning(UserWarning):
    """A designed gain misses part of what was asked, by the amount the message states.

    For example, poles placed with a relative error above the tolerance
    (ill-conditioned placement), or an LMI gain whose norm could not be
    minimized; the gain is still returned, and the message says what it
    achieves and how to do better.

    Examples
    --------
    >>> import warnings, numpy as np, linpred
    >>> A, B = np.diag(np.ones(11), 1), np.eye(12)[:, -1:]          # a 12-state integrator chain
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     K = linpred.place_gain((A, B), -np.arange(1.0, 13.0))
    >>> [w.category.__name__ for w in caught]
    ['DesignAccuracyWarning']
    """


class VectorizationWarning(UserWarning):
    """A batch simulation runs its traces one by one: ``f`` or a law does not accept a trailing batch axis.

    The results are the same as for vectorized functions; only the speed
    differs. The message names the function and what it did with a batch.

    Examples
    --------
    >>> import math, warnings, numpy as np, linpred
    >>> from linpred import nonlinear as nl
    >>> plant = nl.NonlinearDelaySystem(lambda t, x, u: [math.sin(x[0]) + u[0]], 1, [0.1])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     run = linpred.simulate(plant, nl.NominalFeedback([lambda t, x: -2 * x[0]]), np.ones((1, 8)), 0.5, 0.05)
    >>> [w.category.__name__ for w in caught], run.x.shape
    (['VectorizationWarning'], (1, 8, 11))
    """


class IntegrationAccuracyWarning(UserWarning):
    """The estimated error of the fixed-step nonlinear integrator exceeds the tolerance.

    The message gives the estimated error relative to the state's size and
    the ``substeps`` that would bring it below the tolerance.

    Examples
    --------
    >>> import warnings, linpred
    >>> from linpred import nonlinear as nl
    >>> stiff = nl.NonlinearDelaySystem(lambda t, x, u: [-2000.0 * x[0] + u[0]], 1, [0.0])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     run = linpred.simulate(stiff, nl.NominalFeedback([lambda t, x: 0.0]), [1.0], 0.05, 0.01,
    ...                            on_divergence="ignore")
    >>> "IntegrationAccuracyWarning" in [w.category.__name__ for w in caught]
    True
    """


class ConditioningWarning(UserWarning):
    """Rounding in a predictor's kernel limits the accuracy of its predictions, by the bound the message gives.

    The prediction ``P_i = H_i z`` of a linear
    :class:`~linpred.PredictorFeedback` (``z = [x_k; u_{k-1}; ...]``) is
    computed with an error of at most ``rounding_bound[i] * ||z||_inf``;
    the warning is given when that bound exceeds ``1e-6``, typically because
    ``||Phi(D_i, 0)|| ~ exp(max Re eig(A) D_i)`` is large.

    Examples
    --------
    >>> import warnings, linpred
    >>> plant = linpred.DelaySystem([[1.0]], [[1.0]], [25.0])     # exp(25) = 7e10
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     ctrl = linpred.PredictorFeedback(plant, [[-2.0]], 0.5)
    >>> [w.category.__name__ for w in caught]
    ['ConditioningWarning']
    """


def outside_stacklevel() -> int:
    """The ``stacklevel`` for :func:`warnings.warn` that points at the first caller outside linpred.

    Called by the function that warns: the warning then names the user's
    line, however deep inside linpred the warning was raised (the same
    warning can come from several call paths).
    """
    frame: FrameType | None = sys._getframe(1)
    level = 1
    while frame is not None and frame.f_globals.get("__name__", "").startswith("linpred"):
        frame, level = frame.f_back, level + 1
    return level


class SweepError(RuntimeError):
    """Some points of a :func:`~linpred.sweep` failed or never ran; every other point still ran.

    Parameters
    ----------
    result : SweepResult
        The sweep (:class:`~linpred.results.SweepResult`) with its failures (kept as ``result``).

    Attributes
    ----------
    result : SweepResult
        The whole sweep: ``result.results`` holds the results of the points
        that succeeded and the exceptions in place of the others;
        ``result.not_run`` the points that never ran.
    failures : tuple of SweepFailure
        The failed points with their exceptions and tracebacks (also
        ``result.failures``).

    Examples
    --------
    >>> import linpred
    >>> try:
    ...     linpred.sweep(int, ["1", "two", "3"])
    ... except linpred.errors.SweepError as error:
    ...     print(error.result.results[::2], [failure.index for failure in error.failures])
    (1, 3) [1]
    """

    def __init__(self, result: Any) -> None:
        hint = ""
        if result.failures and all(_is_pickling_error(f.exception) for f in result.failures):
            hint = ("\nEvery failure is a pickling error: on a process pool or a cluster, `fn`, its arguments "
                    "and its results must pickle; define `fn` at module level in an importable module "
                    "(not a lambda or a local function).")
        if result.not_run or any(f.lost for f in result.failures):
            hint += ("\nTo compute the missing points, call sweep again with a new executor and store=path (the "
                     "finished points are then read back, not run again); to find a point that kills its worker, "
                     "sweep the missing points with max_in_flight=1.")
        super().__init__(f"{result.summary}{hint}\nThe other results are in the `result` attribute of this "
                         "error; pass errors='return' to get them without raising.")
        self.result = result
        self.failures = result.failures


def _is_pickling_error(exc: BaseException) -> bool:
    # What pickle raises for lambdas, local functions and locks, by Python version.
    return isinstance(exc, pickle.PicklingError) or (isinstance(exc, (AttributeError, TypeError))
                                                     and "pickle" in str(exc))
