"""Step-response figures of a run: rise and settling time, overshoot, steady-state error, IAE and ITAE.

The tracked outputs ``y = C_r x`` are read from the run (the controller's
``tracked_outputs``, or the rows named here); each output's step goes from its
value at ``t = 0`` to the reference's last value (to its own last value in a
run without a reference). Rise time, settling time, overshoot and peak come
from python-control's :func:`control.step_info` on that step; the error
integrals are the trapezoid rule on the samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import trapezoid

from .._result import Result
from .._validation import _has_bool, positive_scalar, real_array, shown

__all__ = ["StepInfo", "step_info"]


@dataclass(frozen=True, eq=False, repr=False)
class StepInfo(Result):
    """Step-response figures of a run, one entry per tracked output.

    Attributes
    ----------
    outputs : tuple of str
        Names of the tracked outputs.
    initial, target : numpy.ndarray, shape (p_r,)
        The output at ``t = 0`` and the value it steps to.
    rise_time : numpy.ndarray, shape (p_r,)
        From 10% to 90% of the step (python-control's ``RiseTime``); NaN for
        an output that never reaches 90% of it (a steady-state error).
    settling_time : numpy.ndarray, shape (p_r,)
        After it, the output stays within 2% of the step of the target
        (``inf`` where it never rises to 90% of the step).
    overshoot : numpy.ndarray, shape (p_r,)
        Peak beyond the target, in percent of the step.
    peak, peak_time : numpy.ndarray, shape (p_r,)
        Largest excursion and when it happens.
    steady_state_error : numpy.ndarray, shape (p_r,)
        ``target - y`` at the last sample.
    iae, itae : numpy.ndarray, shape (p_r,)
        ``int |e| dt`` and ``int t |e| dt`` of ``e = target - y`` (trapezoid rule).

    Examples
    --------
    >>> import linpred
    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2])
    >>> K = linpred.place_gain(linpred.with_integrators(plant, 0), [-2.0, -3.0])
    >>> run = linpred.simulate(plant, linpred.TrackingFeedback(plant, K, 0.05, outputs=0), [0.0], T=8.0,
    ...                        reference=1.0)
    >>> info = run.step_info()
    >>> bool(info.overshoot[0] < 1.0), bool(abs(info.steady_state_error[0]) < 1e-6), info.outputs
    (True, True, ('y[0]',))
    """

    outputs: tuple[str, ...]
    initial: NDArray[np.float64]
    target: NDArray[np.float64]
    rise_time: NDArray[np.float64]
    settling_time: NDArray[np.float64]
    overshoot: NDArray[np.float64]
    peak: NDArray[np.float64]
    peak_time: NDArray[np.float64]
    steady_state_error: NDArray[np.float64]
    iae: NDArray[np.float64]
    itae: NDArray[np.float64]

    _repr_fields = ("outputs", "rise_time", "settling_time", "overshoot")

    @property
    def summary(self) -> str:
        """One line per tracked output."""
        return "\n".join(
            f"{name}: {self.initial[j]:.4g} -> {self.target[j]:.4g}, rise {self.rise_time[j]:.3g} s, settling "
            f"{self.settling_time[j]:.3g} s, overshoot {self.overshoot[j]:.3g}%, steady-state error "
            f"{self.steady_state_error[j]:.3g}, IAE {self.iae[j]:.4g}, ITAE {self.itae[j]:.4g}"
            for j, name in enumerate(self.outputs))

    def as_dict(self) -> dict[str, list[Any]]:
        """The figures as columns (one list per figure, one entry per output), e.g. for a table.

        Returns
        -------
        dict of str to list

        Examples
        --------
        >>> import numpy as np
        >>> from linpred.loop.step_info import StepInfo
        >>> one = np.array([1.0])
        >>> StepInfo(("y",), 0 * one, one, one, one, one, one, one, 0 * one, one, one).as_dict()["overshoot"]
        [1.0]
        """
        names = ("rise_time", "settling_time", "overshoot", "steady_state_error", "iae", "itae")
        return {"output": list(self.outputs), **{name: getattr(self, name).tolist() for name in names}}


def declared_tracking(controller: Any) -> tuple[NDArray[np.float64], tuple[str, ...]] | None:
    """``(C_r, names)`` of the outputs `controller` says it tracks (its ``tracked_outputs``), or None.

    Controllers that track a setpoint on outputs they know (:class:`~linpred.TrackingFeedback`, the Smith
    predictors) declare them as ``tracked_outputs`` (``C_r``, shape (p_r, n)) and ``output_names``.
    """
    C_r = getattr(controller, "tracked_outputs", None)
    if C_r is None:
        return None
    kind = type(controller).__name__
    C_r = real_array(C_r, f"{kind}.tracked_outputs", (None, None),
                     fix="It is C_r, one row per reference signal and one column per state of the plant.")
    names = getattr(controller, "output_names", None)
    if names is None:
        return C_r, tuple(f"C_r x[{i}]" for i in range(C_r.shape[0]))
    if isinstance(names, str) or not all(isinstance(name, str) for name in names) or len(names) != C_r.shape[0]:
        raise ValueError(f"`{kind}.output_names` must name each of the {C_r.shape[0]} tracked output(s) (rows of its "
                         f"tracked_outputs) with a string; found {shown(names)}.")
    return C_r, tuple(names)


def tracked_outputs(model: Any, outputs: Any, name: str = "outputs"
                    ) -> tuple[NDArray[np.float64], tuple[str, ...], list[int] | None]:
    """``(C_r, labels, rows)``: the tracked outputs named by label or index (rows of ``C``), or given as ``C_r``.

    Parameters
    ----------
    model : DelaySystem
        A linear plant or model (read through ``C``, ``n``, ``p`` and ``output_labels``).
    outputs : str, int, sequence of str or int, or array_like of shape (p_r, n)
        Rows of ``model.C`` by label or index, or the matrix ``C_r`` itself.
    name : str, optional
        The argument's name in the messages.

    Returns
    -------
    C_r : numpy.ndarray, shape (p_r, n)
    labels : tuple of str
        Names of the tracked outputs.
    rows : list of int or None
        The rows of ``C`` (None for a matrix).
    """
    if _has_bool(outputs):  # True is not the index 1
        raise TypeError(f"`{name}` must name outputs by label or index, or give C_r; found a boolean in "
                        f"{shown(outputs)}. Write the index itself (1 rather than True).")
    if isinstance(outputs, (str, int, np.integer)):
        outputs = [outputs]
    if isinstance(outputs, Sequence) and outputs and all(isinstance(o, (str, int, np.integer)) for o in outputs):
        rows = []
        for item in outputs:
            if isinstance(item, str):
                if item not in model.output_labels:
                    raise ValueError(f"`{name}` names {item!r}, which is not an output of the model; its outputs "
                                     f"are {list(model.output_labels)} (rows of C).")
                rows.append(model.output_labels.index(item))
            else:
                if not 0 <= int(item) < model.p:
                    raise ValueError(f"`{name}` holds the index {int(item)}, but the model has p={model.p} outputs "
                                     f"(rows of C): indices 0 to {model.p - 1}.")
                rows.append(int(item))
        if len(set(rows)) != len(rows):
            raise ValueError(f"`{name}` names the same output twice ({list(outputs)}): track each output once.")
        return model.C[rows].copy(), tuple(model.output_labels[r] for r in rows), rows
    C_r = real_array(outputs, name, (None, model.n),
                     fix=f"Name rows of C by label or index, or give C_r with one column per state ({model.n}).")
    if C_r.shape[0] == 0:
        raise ValueError(f"`{name}` names no output to track: give at least one row of C, or a C_r with one row.")
    return C_r, tuple(f"C_r x[{i}]" for i in range(C_r.shape[0])), None



def step_info(run: Any, outputs: Any = None, *, settling_threshold: float = 0.02,
              rise_limits: tuple[float, float] = (0.1, 0.9)) -> StepInfo:
    """Step-response figures of a run's tracked outputs (rise, settling, overshoot, error, IAE, ITAE).

    Parameters
    ----------
    run : SimulationResult
        One trace (for a batch, ``run.trace(b)``).
    outputs : str, int, sequence of them, or array_like of shape (p_r, n), optional
        The outputs: rows of the plant's ``C`` by label or index, or ``C_r``.
        Default: the controller's ``tracked_outputs``
        (:class:`~linpred.TrackingFeedback`).
    settling_threshold : float, optional
        Settling band, relative to the step (default 2%).
    rise_limits : tuple of float, optional
        Rise time between these fractions of the step (default 10% to 90%).

    Returns
    -------
    StepInfo

    Raises
    ------
    ValueError
        A batch, no outputs to read, a reference of another size, a step of zero size, or `rise_limits` and
        `settling_threshold` that are not fractions of the step (``0 <= low < high <= 1``, ``0 < threshold < 1``).

    Examples
    --------
    >>> import linpred
    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2])
    >>> run = linpred.simulate(plant, linpred.PredictorFeedback(plant, [[-1.0]], 0.05), [1.0], T=8.0)
    >>> info = linpred.step_info(run, 0)  # the decay from 1 to (about) 0 is a step too: to its last value
    >>> bool(abs(info.target[0]) < 1e-6), bool(info.rise_time[0] > 0), info.overshoot
    (True, True, array([0.]))
    """
    import control

    settling_threshold = positive_scalar(settling_threshold, "settling_threshold")
    limits = real_array(rise_limits, "rise_limits", (2,), fix="Give the fractions of the step the rise time runs "
                        "between, e.g. (0.1, 0.9).")
    if not (0 <= limits[0] < limits[1] <= 1 and settling_threshold < 1):
        raise ValueError(f"`rise_limits` must be two fractions 0 <= low < high <= 1 of the step and "
                         f"`settling_threshold` a fraction below 1; found rise_limits={shown(rise_limits)}, "
                         f"settling_threshold={settling_threshold:g}. The defaults are (0.1, 0.9) and 0.02.")
    rise_limits = (float(limits[0]), float(limits[1]))
    if run.traces is not None:
        raise ValueError(f"`run` is a batch of {run.traces} traces; step figures are for one run: pass "
                         "run.trace(b).")
    if outputs is None:
        declared = declared_tracking(run.controller)
        if declared is None:
            raise ValueError(f"`outputs` is needed: the controller {run.controller!r:.60} names no tracked outputs. "
                             "Name rows of the plant's C (by label or index) or give C_r.")
        C_r, names = declared
    elif hasattr(run.system, "output_labels"):  # a linear plant: outputs by name or row of C
        C_r, names, _ = tracked_outputs(run.system, outputs)
    else:
        C_r = np.asarray(outputs, dtype=float)
        if C_r.ndim != 2 or C_r.shape[1] != run.x.shape[0]:
            raise ValueError(f"`outputs` must be C_r of shape (p_r, {run.x.shape[0]}) for this plant; found shape "
                             f"{C_r.shape}.")
        names = tuple(f"C_r x[{i}]" for i in range(C_r.shape[0]))
    y = np.asarray(C_r, dtype=float) @ run.x
    if run.r is not None and run.r.shape[0] != y.shape[0]:
        raise ValueError(f"The run's reference has {run.r.shape[0]} signals but {y.shape[0]} outputs are read: name "
                         "the tracked outputs in the reference's order.")
    target = y[:, -1].copy() if run.r is None else np.asarray(run.r[:, -1], dtype=float)
    initial = y[:, 0].copy()
    figures: dict[str, list[float]] = {key: [] for key in ("RiseTime", "SettlingTime", "Overshoot", "Peak",
                                                            "PeakTime")}
    for j in range(y.shape[0]):
        if target[j] == initial[j]:
            raise ValueError(f"Output {names[j]} starts at its target {target[j]:g}: there is no step to measure. "
                             "Simulate a reference step or an initial condition away from the target.")
        step = y[j] - initial[j]
        if not np.any(step / (target[j] - initial[j]) >= rise_limits[1]):  # python-control: an IndexError
            peak = int(np.argmax(np.abs(step)))  # never reaches the target, so no overshoot
            info = {"RiseTime": np.nan, "SettlingTime": np.inf, "Overshoot": 0.0, "Peak": abs(step[peak]),
                    "PeakTime": run.t[peak]}
        else:
            info = control.step_info(step, run.t, yfinal=target[j] - initial[j],
                                     SettlingTimeThreshold=settling_threshold, RiseTimeLimits=rise_limits)
        for key in figures:
            figures[key].append(float(info[key]))
    error = target[:, None] - y
    sign = np.sign(target - initial)
    return StepInfo(names, initial, target, rise_time=np.array(figures["RiseTime"]),
                    settling_time=np.array(figures["SettlingTime"]), overshoot=np.array(figures["Overshoot"]),
                    peak=initial + sign * np.array(figures["Peak"]), peak_time=np.array(figures["PeakTime"]),
                    steady_state_error=error[:, -1].copy(), iae=trapezoid(np.abs(error), run.t, axis=1),
                    itae=trapezoid(run.t * np.abs(error), run.t, axis=1))
