"""Several linear sampled controllers on one plant: one table of exact analyses and runs, one figure.

:func:`~linpred.compare` with a dict of named controllers (predictor
feedback, a Smith predictor, a PI from python-control, ...) returns a
:class:`Scorecard`. Each figure in it comes from the exact lifted loop of
the controller on the plant (:func:`~linpred.lifted_loop`) or from a run of
:func:`~linpred.simulate`, never from an approximation, and
``SOURCES`` says which:

- spectral radius ``rho`` of the lifted loop and its decay rate ``-ln(rho) / dt`` (:func:`~linpred.loop_stability`);
- the load-step response from rest (a constant load ``d`` at the plant input
  from ``t = 0``, the plant's outputs ``y = C x``): IAE, peak ``|y|``,
  settling time, peak ``|u|``;
- the setpoint response (a unit step of every reference signal, for a
  controller that reads one, ``p_r > 0``): IAE of ``r - y`` and settling time;
- the H-infinity norm from the load to the state (:func:`~linpred.hinf_norm`);
- the mismatch margin (:func:`~linpred.mismatch_margin`);
- the noise gain: the H2 norm from measurement noise ``v_k`` on what the
  controller measures (``w_k + v_k``) to the input ``u_k``, from the lifted
  loop's noise input ``V`` and a discrete Lyapunov equation.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_discrete_lyapunov

from .._result import Result
from .._validation import positive_scalar, real_array
from ..loop.form import linear_form_of
from ..linear.system import DelaySystem
from ..loop.result import SimulationResult
from ..loop.simulate import simulate
from ..exact.loop import checked_form, make_loop
from .sampled.norms import hinf_norm
from .sampled.robustness import mismatch_margin
from .sampled.stability import loop_stability

__all__ = ["Scorecard", "SOURCES", "COLUMNS", "scorecard", "noise_gain", "settling_time"]

#: The columns of the table, in order, with their unit.
COLUMNS = {"spectral radius": "", "decay rate": "1/s", "load IAE": "", "load peak |y|": "",
           "load settling time": "s", "load peak |u|": "", "setpoint IAE": "", "setpoint settling time": "s",
           "Hinf load->x": "", "mismatch margin": "", "noise gain H2 v->u": ""}
#: Where each column comes from. A loop that is not asymptotically stable has infinite IAEs and settling times
#: (over an unbounded horizon they diverge, and its run is driven by rounding where the input does not excite it).
SOURCES = {
    "spectral radius": "exact: largest |eigenvalue| of the lifted loop (loop_stability)",
    "decay rate": "exact: -ln(spectral radius) / dt",
    "load IAE": "run: trapezoid of sum_j |y_j| on the samples of the load-step run",
    "load peak |y|": "run: max over the samples of max_j |y_j|",
    "load settling time": ("run: first sample after which |y - y(T)| stays within 2 % of its largest value "
                           "(inf for a loop that is not asymptotically stable)"),
    "load peak |u|": "run: max over the samples of max_j |u_j|",
    "setpoint IAE": "run: trapezoid of sum_j |r_j - y_j| on the samples of the setpoint run",
    "setpoint settling time": "run: as the load's, on y of the setpoint run",
    "Hinf load->x": "exact: certified level-set H-infinity norm of the lifted loop (hinf_norm)",
    "mismatch margin": "exact: relative delay error the lifted loop tolerates (mismatch_margin; 0 when unstable)",
    "noise gain H2 v->u": "exact: H2 norm of the lifted loop from measurement noise to u (discrete Lyapunov)",
}
#: Band of the settling time, relative to the largest deviation from the final value.
SETTLE_BAND = 0.02


def settling_time(t: NDArray[np.float64], y: NDArray[np.float64], band: float = SETTLE_BAND) -> float:
    """The first sample time after which ``max_j |y_j - y_j(T)|`` stays within `band` of its largest value.

    Parameters
    ----------
    t : numpy.ndarray, shape (N + 1,)
    y : numpy.ndarray, shape (p, N + 1)
    band : float, optional
        Relative band (default 2 %).

    Returns
    -------
    float
        ``t[0]`` for a signal that never leaves the band; ``inf`` for one not finite.

    Examples
    --------
    >>> import numpy as np
    >>> from linpred.analysis.scorecard import settling_time
    >>> t = np.arange(6.0)
    >>> settling_time(t, np.array([[1.0, 0.5, 0.1, 0.01, 0.0, 0.0]]))
    3.0
    """
    if not np.all(np.isfinite(y)):
        return math.inf
    deviation = np.abs(y - y[:, -1:]).max(axis=0)
    outside = np.flatnonzero(deviation > band * deviation.max())
    return float(t[0]) if outside.size == 0 else float(t[min(outside[-1] + 1, t.size - 1)])


def _iae(t: NDArray[np.float64], error: NDArray[np.float64]) -> float:
    """``int sum_j |e_j| dt`` by the trapezoid rule on the samples (``inf`` when not finite)."""
    if not np.all(np.isfinite(error)):
        return math.inf
    total = np.abs(error).sum(axis=0)
    return float(np.sum((total[1:] + total[:-1]) * np.diff(t)) / 2)


def noise_gain(plant: DelaySystem, controller: Any) -> float:
    """H2 norm of the exact sampled loop from measurement noise to the input, ``inf`` for an unstable loop.

    The noise ``v_k`` is added to what the controller measures (the state
    ``x_k``, or the delayed outputs ``y_k``): ``z_{k+1} = M z_k + V v_k``,
    ``u_k = C_u z_k + D_w v_k`` (:attr:`~linpred.exact.lifted.LiftedLoop.V`),
    and ``||.||_2^2 = trace(C_u P C_u^T + D_w D_w^T)`` with ``P = M P M^T +
    V V^T``: the root-mean-square input per unit white noise on every
    measured signal.

    Parameters
    ----------
    plant : DelaySystem
    controller : linear sampled controller
        With ``linear_form()`` (or a kernel law).

    Returns
    -------
    float

    Examples
    --------
    A static gain on the state of a plant without delay: the noise reaches ``u`` through the loop.

    >>> import numpy as np, linpred
    >>> from linpred.analysis.scorecard import noise_gain
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.0])
    >>> F, G = 1.0, 0.1
    >>> a = F - 2 * G                          # x_{k+1} = a x_k - 2 G v_k, u_k = -2 (x_k + v_k)
    >>> expected = np.sqrt(4 + 4 * (2 * G) ** 2 / (1 - a ** 2))
    >>> bool(np.isclose(noise_gain(sys, linpred.NominalFeedback([[-2.0]], dt=0.1)), expected))
    True
    """
    form = checked_form(plant, controller)
    if not loop_stability(plant, controller).stable:
        return math.inf
    loop = make_loop(plant, form)
    V, C_u = loop.V, loop.C[plant.n:]
    P = solve_discrete_lyapunov(loop.M, V @ V.T)
    return float(np.sqrt(max(np.trace(C_u @ P @ C_u.T) + np.sum(form.D_w ** 2), 0.0)))


def _row(plant: DelaySystem, controller: Any, T: float, load: NDArray[np.float64],
         margin: bool) -> tuple[dict[str, float], SimulationResult, SimulationResult | None]:
    """The table's row for one controller, its load-step run and its setpoint run (None without a reference)."""
    form = checked_form(plant, controller)
    stability = loop_stability(plant, controller)
    steps = int(round(T / form.dt))
    rest = np.zeros(plant.n)
    run = simulate(plant, controller, rest, T, disturbance=np.repeat(load[:, None], steps + 1, axis=1))
    y = plant.C @ run.x
    stable = stability.stable
    row = {"spectral radius": float(stability.spectral_radius), "decay rate": 0.0 - float(stability.rate),
           "load IAE": _iae(run.t, y) if stable else math.inf,
           "load peak |y|": float(np.abs(y).max()) if np.all(np.isfinite(y)) else math.inf,
           "load settling time": settling_time(run.t, y) if stable else math.inf,
           "load peak |u|": float(np.abs(run.u).max()) if np.all(np.isfinite(run.u)) else math.inf,
           "setpoint IAE": math.nan, "setpoint settling time": math.nan,
           "Hinf load->x": float(hinf_norm(plant, controller).value) if stable else math.inf,
           "mismatch margin": (float(mismatch_margin(plant, controller)) if stable else 0.0) if margin else math.nan,
           "noise gain H2 v->u": noise_gain(plant, controller)}
    tracked = None
    if form.p_r:
        tracked = simulate(plant, controller, rest, T, reference=1.0)
        read = plant.C if form.measures == "output" else np.eye(plant.n)
        signal = read @ tracked.x
        row["setpoint IAE"] = _iae(tracked.t, 1.0 - signal) if stable else math.inf
        row["setpoint settling time"] = settling_time(tracked.t, signal) if stable else math.inf
    return row, run, tracked


@dataclass(frozen=True, eq=False, repr=False)
class Scorecard(Result):
    """Named controllers on one plant: exact analyses and runs in one table.

    Attributes
    ----------
    names : tuple of str
        The controllers' names, in the order given.
    values : numpy.ndarray, shape (controllers, columns)
        The table: one row per controller, the columns of ``COLUMNS``
        in order (``nan``: not applicable, a setpoint figure for a
        controller without a reference; ``inf``: an unstable loop's norm
        or IAE).
    table : dict of str to dict of str to float
        The same as ``table[name][column]``.
    runs : tuple of SimulationResult
        The load-step runs from rest, in the order of `names`.
    setpoint_runs : tuple of SimulationResult or None
        The unit setpoint runs (None for a controller without a reference).
    load_runs : dict of str to SimulationResult
        `runs` by name.
    sources : dict of str to str
        Where each column comes from (``SOURCES``).
    load : numpy.ndarray, shape (m,)
        The load step on each input channel.
    T : float
        Length of the runs.

    Examples
    --------
    >>> import control, linpred
    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [1.0], C=[[1.0]])
    >>> card = linpred.compare(plant, {"predictor": linpred.PredictorFeedback(plant, [[-1.0]], 0.1),
    ...                                "PI": linpred.from_control(linpred.simc_pi(1.0, 1.0, 1.0, 0.1))}, T=20.0)
    >>> card.names, card.table["PI"]["spectral radius"] < 1
    (('predictor', 'PI'), True)
    """

    names: tuple[str, ...]
    values: NDArray[np.float64]
    runs: tuple[SimulationResult, ...]
    setpoint_runs: tuple[SimulationResult | None, ...]
    sources: dict[str, str]
    load: NDArray[np.float64]
    T: float

    _repr_fields = ("names", "T")

    @property
    def table(self) -> dict[str, dict[str, float]]:
        """``table[name][column]``: the rows of `values` by controller and column name."""
        return {name: {column: float(value) for column, value in zip(COLUMNS, row)}
                for name, row in zip(self.names, self.values)}

    @property
    def load_runs(self) -> dict[str, SimulationResult]:
        """The load-step runs by controller name."""
        return dict(zip(self.names, self.runs))

    def best(self, column: str) -> str:
        """The name of the best controller by `column` (largest margin, decay rate; smallest for the rest).

        Parameters
        ----------
        column : str
            One of ``COLUMNS``.

        Returns
        -------
        str
        """
        if column not in COLUMNS:
            raise ValueError(f"`column` must be one of {list(COLUMNS)}; found {column!r}.")
        table = self.table
        values = {name: table[name][column] for name in self.names if not math.isnan(table[name][column])}
        if not values:
            raise ValueError(f"No controller has a value in column {column!r} (none reads a reference?).")
        larger = column in ("decay rate", "mismatch margin")
        return max(values, key=values.__getitem__) if larger else min(values, key=values.__getitem__)

    def to_pandas(self) -> Any:
        """The table as a ``pandas.DataFrame``, one row per controller (pandas must be installed).

        Returns
        -------
        pandas.DataFrame
        """
        try:
            import pandas  # type: ignore[import-untyped]
        except ImportError:
            raise ImportError("Scorecard.to_pandas needs pandas (pip install pandas); without it, read "
                              "`scorecard.table` (a dict of rows) or `print(scorecard)`.") from None
        return pandas.DataFrame(self.values, index=list(self.names), columns=list(COLUMNS))

    @property
    def summary(self) -> str:
        """The table as text, then where each column comes from."""
        width = max(len(name) for name in self.names) + 2
        columns, table = list(COLUMNS), self.table
        lines = [f"{len(self.names)} controllers, load step {np.array2string(self.load, precision=3)} from rest, "
                 f"runs of {self.T:g} s"]
        for column in columns:
            unit = f" [{COLUMNS[column]}]" if COLUMNS[column] else ""
            cells = "".join(f"{table[name][column]:>{width}.4g}" for name in self.names)
            lines.append(f"{column + unit:<28}{cells}")
        header = "".join(f"{name:>{width}}" for name in self.names)
        lines.insert(1, f"{'':<28}{header}")
        lines += ["", "Sources:"] + [f"  {column}: {source}" for column, source in self.sources.items()]
        return "\n".join(lines)


def scorecard(plant: DelaySystem, controllers: Mapping[str, Any], T: float, *, load: ArrayLike = 1.0,
              margin: bool = True) -> Scorecard:
    """The :class:`Scorecard` of named controllers on `plant` (what :func:`~linpred.compare` returns for a dict).

    Parameters
    ----------
    plant : DelaySystem
    controllers : dict of str to linear sampled controller
        Each with ``linear_form()`` (or a kernel law) and its own ``dt``.
    T : float
        Length of every run.
    load : float or array_like, shape (m,), optional
        The load step on each input channel (default 1).
    margin : bool, optional
        Whether to compute the mismatch margin (the slowest column); ``nan`` when not.

    Returns
    -------
    Scorecard
    """
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem; found {type(plant).__name__}.")
    if not isinstance(controllers, Mapping) or not controllers:
        raise ValueError("`controllers` must be a non-empty dict of names to controllers, e.g. "
                         "{'predictor': c1, 'filtered Smith': c2}.")
    for name, controller in controllers.items():
        if not isinstance(name, str):
            raise TypeError(f"The names of `controllers` must be strings; found {name!r}.")
        linear_form_of(controller)
    T = positive_scalar(T, "T")
    shape = () if np.ndim(load) == 0 else (plant.m,)
    loads = np.broadcast_to(real_array(load, "load", shape, fix=f"One load per input channel ({plant.m})."),
                            (plant.m,)).astype(float)
    rows = [_row(plant, controller, T, loads, margin) for controller in controllers.values()]
    values = np.array([[row[column] for column in COLUMNS] for row, _, _ in rows])
    return Scorecard(tuple(controllers), values, tuple(run for _, run, _ in rows),
                     tuple(tracked for _, _, tracked in rows), dict(SOURCES), loads, T)
