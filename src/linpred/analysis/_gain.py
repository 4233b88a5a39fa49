"""The gain of a loop, given as a matrix or read from a controller, checked against the plant.

The analyses of the loop closed without prediction (roots, delay margin,
abscissa sweep, certificate) need only ``K`` (``u = K x``); they take it
as a matrix or as a linear controller, whose ``gain`` they read. One
reader, so that every function refuses a nonlinear controller, a
controller without a gain or a gain of the wrong shape with the same
message.
"""

import numbers
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import check_gain, real_array
from ..linear.system import DelaySystem

__all__ = ["check_plant", "read_controller", "read_gain", "GainOrController", "WithGain"]


class WithGain(Protocol):
    """A linear controller as these analyses read it: an object with a gain ``K`` (``u = K x``)."""

    @property
    def gain(self) -> ArrayLike: ...  # pragma: no cover


#: What the analyses of the loop closed without prediction take: ``K`` itself, or a controller with a gain.
GainOrController = ArrayLike | WithGain


def check_plant(plant: object, func: str) -> DelaySystem:
    """`plant` if it is a :class:`~linpred.DelaySystem`, else a TypeError that names `func`."""
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"{func}: `plant` must be a linpred.DelaySystem; found {type(plant).__name__}. "
                        "Build one with linpred.DelaySystem(A, B, delays).")
    return plant


def _is_controller(value: object) -> bool:
    """Whether `value` is meant as a controller rather than as a matrix (it has a controller's attributes)."""
    if isinstance(value, (np.ndarray, list, tuple, numbers.Number, str, bytes)):
        return False
    return any(hasattr(value, name) for name in ("gain", "control", "step", "kernel", "history_length"))


def read_gain(plant: object, gain_or_controller: object, func: str,
              name: str = "gain_or_controller") -> tuple[DelaySystem, NDArray[np.float64]]:
    """``(plant, K)``: the checked plant and the ``(m, n)`` gain, from a matrix or from ``controller.gain``.

    Parameters
    ----------
    plant : DelaySystem
        The plant; `K` must have its shape ``(m, n)``.
    gain_or_controller : array_like or controller
        ``K`` itself, or a linear controller with a ``gain`` attribute
        (:class:`~linpred.PredictorFeedback`, :class:`~linpred.NominalFeedback`).
    func : str
        Name of the public function, for the messages.
    name : str, optional
        Name of the argument, for the messages.

    Returns
    -------
    DelaySystem, numpy.ndarray
    """
    plant = check_plant(plant, func)
    source = gain_or_controller
    if not _is_controller(source):
        return plant, check_gain(source, plant.n, plant.m, name=name)
    kind = type(source).__name__
    what = ("a linear controller with a `gain`" if name == "controller" else
            f"a gain K of shape ({plant.m}, {plant.n}) or a linear controller with a `gain`")
    gain = getattr(source, "gain", None)
    if gain is None:
        model = getattr(source, "model", None)
        if model is not None and not isinstance(model, DelaySystem):
            raise TypeError(f"{func}: `{name}` must be {what}; found a {type(source).__module__}.{kind} built on a "
                            f"{type(model).__name__}, whose nonlinear laws have no gain. Pass the gain K of a linear "
                            "design on its linearization (linpred.linearize(plant, x_eq, u_eq)).")
        raise TypeError(f"{func}: `{name}` must be {what} attribute (u = K x); found a {kind} without one. "
                        "Pass its gain matrix K, or give the controller a `gain`.")
    K = real_array(gain, f"{name}.gain", (None, None), fix="A controller's gain is an (m, n) matrix.")
    if K.shape != (plant.m, plant.n):
        raise ValueError(f"{func}: `{name}` is a {kind} with a gain of shape {K.shape} (built for "
                         f"m={K.shape[0]} inputs and n={K.shape[1]} states); `plant` has m={plant.m}, n={plant.n}. "
                         "Build the controller for a model of this plant.")
    return plant, K


def read_controller(plant: object, controller: object, func: str) -> tuple[DelaySystem, NDArray[np.float64]]:
    """``(plant, K)`` for a linear predictor controller with a gain and a sample period, checked against `plant`."""
    if not _is_controller(controller):
        raise TypeError(f"{func}: `controller` must be a controller (a linpred.PredictorFeedback); found a "
                        f"{type(controller).__name__}. Build it with linpred.PredictorFeedback(plant, K, dt).")
    plant, K = read_gain(plant, controller, func, "controller")
    if getattr(controller, "dt", None) is None:
        raise ValueError(f"{func}: `controller` has no sample period (dt=None); the runs need one. Build it with "
                         "one, e.g. linpred.PredictorFeedback(plant, K, dt=0.01).")
    if getattr(controller, "predicts", True) is False:
        raise ValueError(f"{func}: `controller` must be the predictor loop's controller; found a "
                         f"{type(controller).__name__}, which does not predict. {func} builds the uncompensated "
                         "twin NominalFeedback(controller.gain, dt=controller.dt) itself: pass the "
                         "PredictorFeedback (and `uncompensated_gain=` for another gain without prediction).")
    return plant, K
