"""Controllers designed elsewhere: a discrete-time python-control system as a linpred controller.

A system ``C(z) = (Ac, Bc, Cc, Dc)`` connected as ``u = C(z) (r - w)``
(python-control's :func:`control.feedback` sign: ``w`` is fed back
negatively) is the linear form ``A_xi = Ac``, ``B_w = -Bc``, ``B_r = Bc``,
``C_xi = Cc``, ``D_w = -Dc``, ``D_r = Dc``, with ``w`` the plant's measured
outputs or its state. The result runs in :func:`~linpred.simulate` and in
every exact analysis.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from .._validation import positive_scalar
from ..loop.form import MEASURED, LinearForm
from ..loop.form_feedback import FormFeedback

__all__ = ["from_control"]


def from_control(C: Any, *, measures: Literal["state", "output"] = "output", dt: float | None = None) -> FormFeedback:
    """A discrete-time python-control controller ``u = C(z) (r - y)`` as a linpred controller.

    Parameters
    ----------
    C : control.StateSpace or control.TransferFunction
        Discrete time (its own ``dt``; ``dt=True``, an unspecified period,
        needs `dt`), inputs the measured signals (the error ``r - w``),
        outputs the plant's input channels in the plant's order.
    measures : {"output", "state"}, optional
        What ``w`` is: the plant's measured, delayed outputs ``y`` (default)
        or its state ``x``.
    dt : float, optional
        The sample period; must equal ``C.dt`` when that is a number.

    Returns
    -------
    FormFeedback
        With ``linear_form()``; its state (``C``'s) starts at zero. The
        reference ``r`` is read by ``simulate(..., reference=...)``.

    Raises
    ------
    TypeError
        `C` is not a python-control system.
    ValueError
        `C` is continuous-time (the message shows how to discretize it), or
        its period differs from `dt`.

    Examples
    --------
    A PI controller ``kp (1 + 1 / (Ti s))`` sampled with a zero-order hold, on a plant measured late:

    >>> import control, linpred
    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
    >>> pi = control.sample_system(control.tf([0.5 * 2.0, 0.5], [2.0, 0.0]), 0.1, "zoh")
    >>> ctrl = linpred.from_control(pi)
    >>> ctrl.measures, ctrl.dt, ctrl.linear_form().q
    ('output', 0.1, 1)
    >>> linpred.loop_stability(plant, ctrl).stable
    True
    """
    import control

    if isinstance(C, control.TransferFunction):
        try:
            C = control.ss(C)
        except (NotImplementedError, ValueError) as exc:  # a MIMO one without slycot; an improper one
            raise ValueError(f"`C` cannot be realized in state space by python-control here "
                             f"({type(exc).__name__}: {exc}). Give a proper control.StateSpace (for a MIMO "
                             "controller: control.ss of each entry, combined with control.append).") from None
    if not isinstance(C, control.StateSpace):
        raise TypeError(f"`C` must be a discrete-time control.StateSpace or control.TransferFunction; found "
                        f"{type(C).__name__}.")
    if measures not in MEASURED:
        raise ValueError(f"`measures` must be one of {MEASURED} (what C reads: the measured outputs or the state); "
                         f"found {measures!r}.")
    if C.isctime(strict=True) or C.dt is None:
        raise ValueError("`C` is a continuous-time system; linpred runs sampled controllers. Discretize it with "
                         "the plant's sample period first: control.sample_system(C, dt, 'zoh') (or 'tustin').")
    period = None if C.dt is True else float(C.dt)
    if dt is not None:
        dt = positive_scalar(dt, "dt")
        if period is not None and not np.isclose(dt, period, rtol=1e-12, atol=0):
            raise ValueError(f"`dt`={dt:g} differs from the sample period of `C` ({period:g}). Sample C at the "
                             "period the loop runs at (control.sample_system of the continuous design), or leave "
                             "`dt` out.")
        period = dt
    if period is None:
        raise ValueError("`C` is discrete with an unspecified period (dt=True); give the period: "
                         "from_control(C, dt=...).")
    Ac, Bc, Cc, Dc = (np.asarray(matrix, dtype=float) for matrix in (C.A, C.B, C.C, C.D))
    for letter, matrix in zip("ABCD", (Ac, Bc, Cc, Dc)):
        if not np.all(np.isfinite(matrix)):
            raise ValueError(f"`C` must have finite matrices; its {letter} holds {matrix[~np.isfinite(matrix)][0]}. "
                             "Check how the controller was designed or sampled.")
    return FormFeedback(LinearForm.build(period, measures=measures, A_xi=Ac, B_w=-Bc, B_r=Bc, C_xi=Cc, D_w=-Dc,
                                         D_r=Dc))
