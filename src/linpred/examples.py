"""Worked examples from the literature, ready to simulate.

Each function returns an :class:`Example`: the plant, its nominal laws, the
initial state, and what the source reports about it.
"""

from dataclasses import dataclass
from math import cos, sin
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .nonlinear.system import Law, NonlinearDelaySystem

__all__ = ["Example", "unicycle"]


@dataclass(frozen=True)
class Example:
    """A plant with its nominal laws and initial condition.

    Attributes
    ----------
    name : str
        Short name, such as ``"unicycle"``.
    plant : linpred.nonlinear.NonlinearDelaySystem
        The delayed plant.
    kappas : tuple of callable
        Nominal laws ``kappa_i(t, x)``, in the plant's channel order.
    x0 : numpy.ndarray, shape (n,)
        Initial state (input histories are zero).
    state_labels, input_labels : tuple of str
        Names with units, for plots and tables.
    description : str
        One sentence: the system and its source.
    delays : numpy.ndarray, shape (m,)
        The plant's input delays.

    Examples
    --------
    >>> from linpred.examples import unicycle
    >>> case = unicycle()
    >>> case.name, case.plant.n, len(case.kappas)
    ('unicycle', 3, 2)
    >>> case.input_labels[1]
    '$U_2$ speed [m/s]'
    """

    name: str
    plant: NonlinearDelaySystem
    kappas: tuple[Law, ...]
    x0: NDArray[np.float64]
    state_labels: tuple[str, ...]
    input_labels: tuple[str, ...]
    description: str = ""

    @property
    def delays(self) -> NDArray[np.float64]:
        """The plant's input delays, shape (m,)."""
        return self.plant.delays


def _unicycle_f(t: float, x: Any, u: Any) -> list[Any]:
    """Unicycle kinematics: ``u[0]`` turning rate, ``u[1]`` speed; lists of floats, or arrays with a batch axis."""
    if x.__class__ is list:
        return [u[1] * cos(x[2]), u[1] * sin(x[2]), u[0]]
    return [u[1] * np.cos(x[2]), u[1] * np.sin(x[2]), u[0]]


def turning_rate(t: float, x: Any) -> Any:
    """``kappa_1(t, X) = -M^2 cos t - M Q (1 + cos^2 t) - X_3`` (Pomet's time-varying law).

    `x` is a list of floats (:mod:`math`) or an array of shape (3, B) (NumPy, a batch). The frame
    ``M, Q`` is computed inline in both laws: they run at every RK4 stage of every prediction, where
    one more Python call per law costs a fifth of the prediction's time.
    """
    c3, s3 = (cos(x[2]), sin(x[2])) if x.__class__ is list else (np.cos(x[2]), np.sin(x[2]))
    ct = cos(t)
    M = x[0] * c3 + x[1] * s3
    Q = x[0] * s3 - x[1] * c3
    return -M * M * ct - M * Q * (1.0 + ct * ct) - x[2]


def speed(t: float, x: Any) -> Any:
    """``kappa_2(t, X) = -M + Q (sin t - cos t) + Q kappa_1(t, X)``; `x` as for :func:`turning_rate`."""
    c3, s3 = (cos(x[2]), sin(x[2])) if x.__class__ is list else (np.cos(x[2]), np.sin(x[2]))
    ct = cos(t)
    M = x[0] * c3 + x[1] * s3
    Q = x[0] * s3 - x[1] * c3
    return -M + Q * (sin(t) - ct) + Q * (-M * M * ct - M * Q * (1.0 + ct * ct) - x[2])


def unicycle(delays: ArrayLike = (0.5, 1.0)) -> Example:
    """The nonholonomic unicycle of Bekiaris-Liberis and Krstic, Section "Simulations".

    ``X1' = U_2(t - D_2) cos X3``, ``X2' = U_2(t - D_2) sin X3``,
    ``X3' = U_1(t - D_1)``: position ``(X1, X2)``, heading ``X3``, turning rate
    ``U_1`` (delay ``D_1 = 0.5``) and speed ``U_2`` (delay ``D_2 = 1``). The
    time-varying laws (Pomet) with ``M = X1 cos X3 + X2 sin X3`` and
    ``Q = X1 sin X3 - X2 cos X3``,

        kappa_1(t, X) = -M^2 cos t - M Q (1 + cos^2 t) - X3
        kappa_2(t, X) = -M + Q (sin t - cos t) + Q kappa_1(t, X),

    stabilize the delay-free unicycle (slowly). ``X(0) = (0.5, 0.5, 0.5)``
    with zero input histories. The paper reports that predictor feedback
    converges and that the laws applied without prediction do not.

    The vector field and the laws take one state (lists of floats, with
    :mod:`math`) or a batch (``x`` of shape (3, B), ``u`` of shape (2, B),
    with NumPy), so ``simulate`` runs an ``(3, B)`` array of initial states
    at once.

    Parameters
    ----------
    delays : pair of float, optional
        ``(D_1, D_2)``, the delays of the turning rate and of the speed.

    Returns
    -------
    Example

    Examples
    --------
    >>> from linpred.examples import unicycle
    >>> case = unicycle()
    >>> case.delays, case.x0
    (array([0.5, 1. ]), array([0.5, 0.5, 0.5]))
    >>> round(case.kappas[0](0.0, [0.5, 0.5, 0.5]), 6)
    -0.690217
    >>> case.kappas[0](0.0, np.full((3, 2), 0.5)).round(6)   # a batch of two states
    array([-0.690217, -0.690217])
    """
    return Example(
        name="unicycle",
        plant=NonlinearDelaySystem(_unicycle_f, 3, delays),
        kappas=(turning_rate, speed),
        x0=np.array([0.5, 0.5, 0.5]),
        state_labels=("$X_1$ [m]", "$X_2$ [m]", "$X_3$ [rad]"),
        input_labels=("$U_1$ turning rate [rad/s]", "$U_2$ speed [m/s]"),
        description="Nonholonomic unicycle with delayed turning rate and speed (Bekiaris-Liberis & Krstic).",
    )
