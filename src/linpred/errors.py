"""Exceptions and warnings raised by linpred.

Every error is a subclass of the built-in exception a caller would catch
anyway (dimension and value problems are :class:`ValueError`), so
``except ValueError`` keeps working; the subclasses let a caller tell the
reasons apart.
"""

__all__ = [
    "NotStabilizableError",
    "DesignInfeasibleError",
    "UnstableGainWarning",
    "IncompleteAnalysisWarning",
    "SimulationDivergedError",
    "DivergenceWarning",
    "VectorizationWarning",
    "IntegrationAccuracyWarning",
]


class NotStabilizableError(ValueError):
    """The pair ``(A, B)`` has modes that no gain can move.

    Attributes
    ----------
    eigenvalues : numpy.ndarray
        The eigenvalues of ``A`` that fail the PBH rank test.
    """

    def __init__(self, message, eigenvalues):
        super().__init__(message)
        self.eigenvalues = eigenvalues


class DesignInfeasibleError(ValueError):
    """A convex gain-design or certificate problem has no solution."""


class UnstableGainWarning(UserWarning):
    """A gain leaves ``A + B K`` without a stability margin.

    A warning rather than an error: comparing unstable designs is a
    legitimate study.
    """


class IncompleteAnalysisWarning(UserWarning):
    """An analysis could not examine everything it was asked to.

    Its result still holds within the limits the message states (for
    example, roots to the right of a given real part, or delay scales up to
    a given bound); the message says which limit to raise.
    """


class SimulationDivergedError(ArithmeticError):
    """A simulation left the floating-point range (raised by ``simulate(..., on_divergence="raise")``).

    Attributes
    ----------
    result : SimulationResult
        The run up to the last finite sample.
    """

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


class DivergenceWarning(UserWarning):
    """A simulation left the floating-point range and stopped early (the default of ``simulate``)."""


class VectorizationWarning(UserWarning):
    """A batch simulation runs its traces one by one: ``f`` or a law does not accept a trailing batch axis.

    The results are the same as for vectorized functions; only the speed
    differs. The message names the function and what it did with a batch.
    """


class IntegrationAccuracyWarning(UserWarning):
    """The estimated error of the fixed-step nonlinear integrator exceeds the tolerance.

    The message gives the estimated error relative to the state's size and
    the ``substeps`` that would bring it below the tolerance.
    """
