"""The exact sampled loop: the lifted loop of any linear form, the period map of a loop with delay schedules,
its certified spectrum, sensitivities and edges.

Public here: :class:`LiftedLoop`, what :func:`linpred.lifted_loop` returns
(the loop's matrices, its state and its split), and
:func:`controller_statespace`, the controller alone as a discrete-time
system (the loop as one is :func:`linpred.closed_loop`).
"""

from .loop import LiftedLoop, controller_statespace

__all__ = ["LiftedLoop", "controller_statespace"]
