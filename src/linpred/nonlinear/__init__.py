"""Predictor feedback for nonlinear plants with distinct input delays.

The plant is ``X'(t) = f(t, X(t), U_1(t - D_1), ..., U_m(t - D_m))`` and the
nominal laws ``kappa_i(t, x)`` stabilize it without delay. The predictor
feedback ``U_i(t) = kappa_i(t + D_i, P_i(t))`` integrates the predictor ODE
in ``y`` from the measured state, reading the held inputs from the same
:class:`~linpred.loop.InputHistory` as the linear controllers, and the closed
loop is simulated by :func:`linpred.simulate` (RK4 steps split where a
delayed input switches), as for linear plants.

:class:`PredictorFeedback` and :class:`NominalFeedback` here are this
module's own, for nonlinear plants: namesakes of the linear
:class:`linpred.PredictorFeedback` and :class:`linpred.NominalFeedback`,
never imported into the top level. Spell them ``linpred.nonlinear.X`` (or
``nl.X`` after ``import linpred.nonlinear as nl``). The bridge to the linear
family, :func:`linpred.linearize`, lives at the top level.

Examples
--------
>>> import linpred
>>> import linpred.nonlinear as nl
>>> from linpred.examples import unicycle
>>> case = unicycle()
>>> ctrl = nl.PredictorFeedback(case.plant, case.kappas, dt=0.01)
>>> run = linpred.simulate(case.plant, ctrl, case.x0, T=2.0)
>>> run.status, run.predictions.shape
('success', (2, 3, 201))
"""

from .controllers import NominalFeedback, PredictorFeedback
from .linearize import Jacobians, jacobians
from .system import NonlinearDelaySystem

__all__ = ["NonlinearDelaySystem", "PredictorFeedback", "NominalFeedback", "jacobians", "Jacobians"]
