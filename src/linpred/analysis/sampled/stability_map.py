"""Stability over a grid of two model errors: the exact sampled loop at every point, the controller as built.

The plant differs from the nominal one by relative errors of its input
delays (all, or one channel's), of its sensor delays (all, or one
output's), of the variation of its delay schedules, or by a scale of its
state matrix; each point is decided by the engine of
:func:`~linpred.loop_stability`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..._result import Result
from ...blas import limited
from ..._validation import real_array, shown
from ...linear.system import DelaySystem
from ...exact.loop import AnalyzedLaw
from ...loop.delay_schedule import require_period, rescaled_delays
from .stability import engine_for

#: One axis of a map: a parameter name and its values.
Axis = tuple[str, NDArray[np.float64]]

__all__ = ["StabilityMap", "stability_map"]


@dataclass(frozen=True, eq=False, repr=False)
class StabilityMap(Result):
    """Spectral radius of the sampled loop over a 2-D grid of model errors.

    Attributes
    ----------
    first, second : tuple (str, numpy.ndarray)
        The two axes: parameter name and values.
    radius : numpy.ndarray, shape (len(second values), len(first values))
        ``rho(M)`` at each grid point (row: second axis).
    stable : numpy.ndarray of bool
        ``radius < 1``.
    dt : float
    methods : numpy.ndarray of str
        How each point was decided (``"certified"`` or ``"dense"``, as in
        :class:`~linpred.results.LoopStability`).

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], 0.1)
    >>> grid = linpred.stability_map(sys, ctrl, ("delay", [0.0, 3.0]), ("A", [0.0]))
    >>> grid.stable
    array([[ True, False]])
    """

    first: Axis
    second: Axis
    radius: NDArray[np.float64]
    stable: NDArray[np.bool_]
    dt: float
    methods: NDArray[np.str_] | None = None

    @property
    def summary(self) -> str:
        """The map in words."""
        return (f"Stability over {self.first[0]} x {self.second[0]} ({self.radius.size} plants, dt={self.dt:g}): "
                f"{int(self.stable.sum())} stable, {int((~self.stable).sum())} unstable; spectral radius from "
                f"{self.radius.min():.4g} to {self.radius.max():.4g}.")

    def __repr__(self) -> str:
        return f"StabilityMap({self.first[0]!r} x {self.second[0]!r}, shape={self.radius.shape}, dt={self.dt:g})"


def _axis(axis: object, plant: DelaySystem, outputs: bool, controller: object, name: str) -> Axis:
    """``(parameter, values)`` checked: "delay", "delay[i]", "A", "amplitude", "amplitude[i]", "output_delay" or
    "output_delay[j]"."""
    if not (isinstance(axis, tuple) and len(axis) == 2 and isinstance(axis[0], str)):
        raise TypeError(f"`{name}` must be a pair (parameter, values), e.g. ('delay[0]', np.linspace(-0.2, 0.2, 21)); "
                        f"found {shown(axis)}.")
    parameter, given = axis
    allowed = ["delay", "A"] + [f"delay[{i}]" for i in range(plant.m)]
    sensors = ["output_delay"] + [f"output_delay[{j}]" for j in range(plant.p)]
    amplitudes = ["amplitude"] + [f"amplitude[{i}]" for i in range(plant.m)]
    if parameter in sensors and not outputs:
        raise ValueError(f"`{name}` parameter {shown(parameter)} is a sensor-delay error, which a state-feedback "
                         f"controller ({type(controller).__name__}) does not see (it reads the state). Use an "
                         "output-feedback controller (linpred.ObserverPredictorFeedback) or an input-delay axis.")
    if parameter in amplitudes:
        varying = [i for i, s in enumerate(plant.schedules or ()) if s.minimum != s.mean]
        which = varying if parameter == "amplitude" else [i for i in varying if parameter == f"amplitude[{i}]"]
        if not which:
            raise ValueError(f"`{name}` parameter {shown(parameter)} scales the variation of a delay schedule about "
                             "its mean, and `plant` has no varying delay there (constant delays"
                             f"{'' if not varying else f'; the channels that vary: {varying}'}). Give the plant "
                             "linpred.PeriodicDelay schedules, or use a 'delay' axis.")
    elif parameter not in allowed + sensors:
        named = allowed + sensors + (amplitudes if plant.time_varying else [])
        raise ValueError(f"`{name}` parameter must be one of {named}; found {shown(parameter)}.")
    values = real_array(given, f"{name}[1]", (None,), fix="Give the values of the parameter as a 1-D sequence.")
    if values.size == 0:
        raise ValueError(f"`{name}` values must be a nonempty 1-D array of finite numbers; found none.")
    if "delay" in parameter and values.min() < -1:
        raise ValueError(f"`{name}` values are relative delay errors and must be >= -1 (a delay D (1 + delta) >= 0); "
                         f"found {values.min():g}.")
    if parameter in amplitudes and values.min() < -1:
        raise ValueError(f"`{name}` values are relative errors of the variation of a delay schedule and must be "
                         f">= -1 (a variation scaled by 1 + alpha >= 0; -1: the constant mean delay); found "
                         f"{values.min():g}.")
    return parameter, values


def stability_map(plant: DelaySystem, controller: AnalyzedLaw, first: tuple[str, ArrayLike],
                  second: tuple[str, ArrayLike]) -> StabilityMap:
    """Spectral radius of the exact sampled loop over a grid of two errors of `plant`, the controller as built.

    Each axis is ``(parameter, values)``: ``"delay"`` (relative error of every
    delay of `plant`, ``D (1 + delta)``), ``"delay[i]"`` (channel ``i`` alone),
    ``"A"`` (``A (1 + a)``), and for an output-feedback controller
    ``"output_delay"`` (every sensor delay, ``Dy (1 + delta)``) or
    ``"output_delay[j]"`` (output ``j`` alone). Errors on the same delay multiply. Every
    point is decided by the engine of :func:`~linpred.loop_stability`
    (certified dominant modes where cheaper, else the dense spectrum); what
    does not depend on the point (the controller's coarse twin that seeds
    the certified path) is built once.

    A plant with periodic delay schedules (:class:`~linpred.PeriodicDelay`):
    each schedule is ``Dbar + v(t)``, its mean over a period and its
    variation. ``"delay"`` and ``"delay[i]"`` scale the mean,
    ``Dbar (1 + delta) + v(t)`` (the schedule shifted by ``delta Dbar``, as
    in :func:`~linpred.mismatch_margin`); ``"amplitude"`` and
    ``"amplitude[i]"`` scale the variation, ``Dbar + (1 + alpha) v(t)``
    (``alpha = -1``: the constant mean delay). Every point is then the
    spectrum of the period map (``methods`` ``"periodic"``), and a point
    where a schedule stops being a delay (``D < 0``, ``D' >= 1``) is refused,
    naming it.

    Parameters
    ----------
    plant : DelaySystem
        The nominal plant (often the controller's model).
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        Linear sampled controller, left as built.
    first, second : tuple (str, array_like)
        The two axes.

    Returns
    -------
    StabilityMap

    Examples
    --------
    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[0.5, 0.0], [0.0, -0.5]], np.eye(2), [0.2, 0.4])
    >>> ctrl = linpred.PredictorFeedback(sys, -np.eye(2), 0.1)
    >>> grid = linpred.stability_map(sys, ctrl, ("delay[0]", [-0.5, 0.0, 0.5]), ("A", [0.0, 0.1]))
    >>> grid.radius.shape, bool(grid.stable[0, 1])
    ((2, 3), True)

    Sensor delays of an output-feedback loop:

    >>> sensed = linpred.DelaySystem([[1.0]], [[1.0]], [0.3], C=[[1.0]], output_delays=[0.3])
    >>> observer = linpred.ObserverPredictorFeedback(sensed, [[-4.0]], 0.05, observer_poles=[-8.0])
    >>> linpred.stability_map(sensed, observer, ("output_delay", [-0.3, 0.0, 0.3, 0.9]), ("delay", [0.0])).stable
    array([[ True,  True,  True, False]])

    A constant-delay predictor at the mean delay on a plant whose delay
    varies, over the size of the variation:

    >>> D = linpred.PeriodicDelay(lambda t: 1.0 + 0.12 * np.sin(2 * np.pi * t), 1.0)
    >>> varying = linpred.DelaySystem([[1.0]], [[1.0]], [D])
    >>> at_mean = linpred.PredictorFeedback(varying.with_delays([1.0]), [[-8.0]], 0.05)
    >>> grid = linpred.stability_map(varying, at_mean, ("amplitude", [-1.0, 0.0]), ("delay", [0.0]))
    >>> str(grid.methods[0, 1]), grid.stable
    ('periodic', array([[ True, False]]))
    """
    engine = engine_for(plant, controller)
    outputs = engine.form.measures == "output"
    require_period(plant.schedules, engine.dt, "`plant`")
    axes = [_axis(first, plant, outputs, controller, "first"), _axis(second, plant, outputs, controller, "second")]
    radius = np.empty((axes[1][1].size, axes[0][1].size))
    methods = np.empty(radius.shape, dtype=object)
    with limited():
        for row, b in enumerate(axes[1][1]):
            for column, a in enumerate(axes[0][1]):
                factor, amplitude, sensed, a_scale = np.ones(plant.m), np.ones(plant.m), np.ones(plant.p), 0.0
                for (parameter, _), value in zip(axes, (a, b)):
                    if parameter == "A":
                        a_scale += value
                    else:
                        scaled = sensed if parameter.startswith("output") else amplitude \
                            if parameter.startswith("amplitude") else factor
                        which = int(parameter.rstrip("]").split("[")[1]) if "[" in parameter else slice(None)
                        scaled[which] *= 1 + value
                try:
                    delays = rescaled_delays(plant, factor, amplitude)
                except ValueError as exc:
                    raise ValueError(f"At {axes[0][0]} = {a:g}, {axes[1][0]} = {b:g} of the map: {exc} Keep the "
                                     "axes where every schedule is a delay.") from None
                variant = DelaySystem(plant.A * (1 + a_scale), plant.B, delays, C=plant.C,
                                      output_delays=plant.output_delays * sensed, states=plant.state_labels,
                                      inputs=plant.input_labels, outputs=plant.output_labels)
                result = engine.stability(engine.loop(variant), variant, 1)
                radius[row, column], methods[row, column] = result.spectral_radius, result.method
    return StabilityMap(axes[0], axes[1], radius, radius < 1, engine.dt, methods.astype(str))
