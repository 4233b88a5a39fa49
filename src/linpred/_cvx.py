"""cvxpy helpers shared by the LMI gain design and the decay certificate (Clarabel solver)."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

from .errors import DesignInfeasibleError

if TYPE_CHECKING:  # cvxpy is imported when a problem is solved, not with linpred
    import cvxpy as cp


def symmetric(expression: cp.Expression) -> cp.Expression:
    """The symmetric part of a cvxpy matrix expression, for ``>>`` constraints."""
    return (expression + expression.T) / 2


def solve_lmi(problem: cp.Problem, what: str, relax: str) -> None:
    """Solve a cvxpy problem with Clarabel; raise :class:`DesignInfeasibleError` unless it is solved.

    An ``optimal_inaccurate`` status is accepted: callers check what they
    need (eigenvalues, inequalities) on the numbers.

    Parameters
    ----------
    problem : cvxpy.Problem
    what : str
        What was asked, for the message ("a gain with spectral abscissa <= -2").
    relax : str
        What to relax, for the message.
    """
    import cvxpy as cp

    try:
        with warnings.catch_warnings():  # an inaccurate solution is reported by its status, and checked by the caller
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise DesignInfeasibleError(f"The LMI for {what} could not be solved ({exc}). {relax}") from None
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise DesignInfeasibleError(f"The LMI for {what} is infeasible. {relax}")
    if problem.status in (cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE):
        raise DesignInfeasibleError(f"The LMI for {what} is unbounded. {relax}")
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise DesignInfeasibleError(f"The LMI for {what} ended with status {problem.status!r}. {relax}")
