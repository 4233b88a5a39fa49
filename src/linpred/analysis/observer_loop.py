"""``ObserverLoop``, the former name of the lifted loop of an observer-based controller.

There is one lifted loop for every linear controller now,
:class:`~linpred.exact.lifted.LiftedLoop`; ``ObserverLoop`` is that class.
"""

from ..exact.lifted import LiftedLoop as ObserverLoop

__all__ = ["ObserverLoop"]
