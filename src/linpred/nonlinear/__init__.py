"""Predictor feedback for nonlinear plants with distinct input delays.

The plant is ``X'(t) = f(t, X(t), U_1(t - D_1), ..., U_m(t - D_m))`` and the
nominal laws ``kappa_i(t, x)`` stabilize it without delay. The predictor
feedback ``U_i(t) = kappa_i(t + D_i, P_i(t))`` integrates the predictor ODE
in ``y`` from the measured state, reading the held inputs from the same
:class:`~linpred.InputHistory` as the linear controllers, and the closed
loop is simulated with RK4 steps split where a delayed input switches. The
results are :class:`~linpred.SimulationResult` objects, as for linear plants.

Examples
--------
>>> import linpred.nonlinear as nl
>>> from linpred.examples import unicycle
>>> case = unicycle()
>>> ctrl = nl.PredictorFeedback(case.plant, case.kappas, dt=0.01)
>>> run = nl.simulate(case.plant, ctrl, case.x0, T=2.0, dt=0.01)
>>> run.status, run.predictions.shape
('success', (2, 3, 201))
"""

from .controllers import NominalFeedback, PredictorFeedback
from .simulate import simulate
from .system import NonlinearDelaySystem

__all__ = ["NonlinearDelaySystem", "PredictorFeedback", "NominalFeedback", "simulate"]
