"""The result of a closed-loop simulation: one immutable, self-describing type for every plant and controller."""

from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._result import Result
from .._validation import read_only, shown
from .protocol import Controller
from .step_info import declared_tracking

if TYPE_CHECKING:  # python-control is imported by to_timeresponse, not with linpred
    from .step_info import StepInfo
    import control

__all__ = ["SimulationResult", "diverged_traces", "mark_diverged", "OVERFLOW"]

STATUSES = ("success", "diverged")
#: Diverged traces named one by one in a batch's message.
LISTED = 5


#: Why a loop stops early when nothing more specific is known.
OVERFLOW = "the state or an input left the floating-point range"


def mark_diverged(x: NDArray[np.float64], u: NDArray[np.float64], reason: str = OVERFLOW,
                  more: tuple[NDArray[np.float64] | None, ...] = ()) -> dict[int, str]:
    """NaN from each diverged trace's first non-finite sample on (in place); the reasons, trace -> text.

    `x` (n, B, N + 1) and `u` (m, B, N + 1): a batch whose traces run to the end. The arrays in `more`
    (signal, B, N + 1), or None (the measurements and estimates of an output-feedback run), get the same NaN.
    """
    finite: NDArray[np.bool_] = np.all(np.isfinite(x), axis=0) & np.all(np.isfinite(u), axis=0)  # (B, N + 1)
    why: dict[int, str] = {}
    for b in np.flatnonzero(~finite.all(axis=1)):
        first = int(np.argmin(finite[b]))
        for record in (x, u) + tuple(more):
            if record is not None:
                record[:, b, first:] = np.nan
        why[int(b)] = f"{reason} after t_{first - 1}"
    return why


def diverged_traces(why: dict[int, str], size: int) -> str:
    """The message of a batch whose traces in `why` (trace -> reason) diverged; "" when none did."""
    if not why:
        return ""
    listed = "; ".join(f"trace {b}: {reason}" for b, reason in sorted(why.items())[:LISTED])
    more = f"; and {len(why) - LISTED} more" if len(why) > LISTED else ""
    return (f"{len(why)} of {size} traces diverged ({listed}{more}). Their states, inputs and predictions are NaN "
            f"from that sample on; the other traces ran to the end. Diverged traces: {sorted(why)}.")


class SimulatedPlant(Protocol):
    """What a result reads from the plant it ran (:class:`~linpred.DelaySystem` and the nonlinear one have it)."""

    @property
    def delays(self) -> NDArray[np.float64]: ...  # pragma: no cover

    @property
    def state_labels(self) -> tuple[str, ...]: ...  # pragma: no cover

    @property
    def input_labels(self) -> tuple[str, ...]: ...  # pragma: no cover


class SimulationResult(Result):
    """One closed-loop run; every array is read-only and indexed ``(signal, time)``.

    Built by :func:`~linpred.simulate`. The result knows what produced it
    (`system`, `controller`), so analyses take the run alone
    (``linpred.verify_decay(run)``). It unpacks like python-control's
    responses: ``t, x, u = run``.

    Parameters
    ----------
    t : numpy.ndarray, shape (N + 1,)
        Sample times ``t_k = k dt``.
    x : numpy.ndarray, shape (n, N + 1) or (n, B, N + 1)
        State at the samples (a batch of ``B`` traces: traces in the middle,
        as python-control's responses).
    u : numpy.ndarray, shape (m, N + 1) or (m, B, N + 1)
        ``u[:, k]`` is computed at ``t_k`` and held on ``[t_k, t_k + dt)``; it
        reaches the plant through channel ``i`` at ``t_k + D_i``.
    u_past : numpy.ndarray, shape (m, L) or (m, B, L)
        Held inputs before ``t = 0`` in lag order: ``[..., l - 1]`` is
        ``u_{-l}``, held on ``[-l dt, -(l - 1) dt)``. Enough lags for the
        plant's longest delay and the controller's history; 3-D when a batch
        had one history per trace.
    dt : float
        Sample period.
    system : DelaySystem or NonlinearDelaySystem
        The simulated plant (its delays are the run's delays).
    controller : Controller
        The controller that closed the loop.
    predictions : numpy.ndarray of shape (m, n, N + 1) or (m, n, B, N + 1), callable or None, optional
        ``predictions[i, :, k] = P_i(t_k)`` when the controller predicts, else
        None. A controller that names what it predicts has
        ``len(controller.prediction_labels)`` rows in place of ``n``
        (:class:`~linpred.TrackingFeedback`: the states, then the
        integrators). A callable is evaluated on first access: the linear simulator
        recomputes the predictions from the recorded data with the same
        linear map the controller applied, so a run costs nothing extra
        unless they are read.
    disturbance : numpy.ndarray of shape (m, N + 1) or (m, B, N + 1), optional
        The load disturbance held over each step (None: no disturbance).
    y : numpy.ndarray of shape (p, N + 1) or (p, B, N + 1), optional
        The measurements an output-feedback controller received,
        ``y_j(t_k) = c_j^T x(t_k - Dy_j)`` plus the measurement noise
        (None for a state-feedback controller).
    estimates : numpy.ndarray of shape (n, N + 1) or (n, B, N + 1), optional
        The controller's estimate of ``x(t_k)`` at each sample (None when it
        does not estimate).
    r : numpy.ndarray of shape (p_r, N + 1) or (p_r, B, N + 1), optional
        The reference the controller received at each sample (None: no reference).
    status : {"success", "diverged"}, optional
        ``"diverged"`` when the run stopped early because the state or an
        input left the floating-point range; the arrays then end at the last
        finite sample.
    message : str, optional
        Human-readable account of `status`.
    label : str, optional
        A name for the run (plots and summaries use it).

    Attributes
    ----------
    delays : numpy.ndarray, shape (m,)
        Delays of the simulated plant.
    state_labels, input_labels, output_labels : tuple of str
        Signal names, from the plant (``states=``, ``inputs=``, ``outputs=``).
    success : bool
        Whether the run reached the final time (every trace of a batch).
    traces : int or None
        ``B`` for a batch, None for one trajectory.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2], states=["position"])
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-1.0]], 0.1), [1.0], T=0.3)
    >>> t, x, u = run
    >>> t
    array([0. , 0.1, 0.2, 0.3])
    >>> bool(run.predictions[0, 0, 0] == x[0, 2])  # P(0) = x(D)
    True
    >>> run.status, run.state_labels
    ('success', ('position',))
    """

    __slots__ = ("t", "x", "u", "u_past", "dt", "system", "controller", "disturbance", "status", "message",
                 "label", "_predictions", "y", "estimates", "r")

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    u_past: NDArray[np.float64]
    dt: float
    system: SimulatedPlant
    controller: Controller
    disturbance: NDArray[np.float64] | None
    status: str
    message: str
    label: str | None
    #: The predictions, or the function that computes them on first access (see `predictions`).
    _predictions: NDArray[np.float64] | Callable[[], NDArray[np.float64]] | None
    y: NDArray[np.float64] | None
    estimates: NDArray[np.float64] | None
    r: NDArray[np.float64] | None

    def __init__(self, t: ArrayLike, x: ArrayLike, u: ArrayLike, u_past: ArrayLike, *, dt: float,
                 system: SimulatedPlant, controller: Controller,
                 predictions: NDArray[np.float64] | Callable[[], NDArray[np.float64]] | None = None,
                 disturbance: ArrayLike | None = None, status: str = "success", message: str = "",
                 label: str | None = None, y: ArrayLike | None = None, estimates: ArrayLike | None = None,
                 r: ArrayLike | None = None) -> None:
        if status not in STATUSES:
            raise ValueError(f"`status` must be one of {STATUSES}; found {shown(status)}.")
        arrays = (read_only(np.asarray(a, dtype=float)) for a in (t, x, u, u_past))
        for name, array in zip(("t", "x", "u", "u_past"), arrays):
            object.__setattr__(self, name, array)
        optional = (None if a is None else read_only(np.asarray(a, dtype=float))
                    for a in (disturbance, y, estimates, r))
        if isinstance(predictions, np.ndarray):  # the generic loop's (a fast path's are computed on first access)
            predictions = read_only(predictions)
        for name, value in (("dt", float(dt)), ("system", system), ("controller", controller),
                            ("status", status), ("message", message), ("label", label),
                            ("_predictions", predictions), *zip(("disturbance", "y", "estimates", "r"), optional)):
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"SimulationResult is immutable; `{name}` cannot be set. Simulate again instead.")

    def _value(self, name: str) -> Any:
        return self.predictions if name == "_predictions" else getattr(self, name)

    @property
    def predictions(self) -> NDArray[np.float64] | None:
        """``predictions[i, :, k] = P_i(t_k)``, shape (m, n, N + 1), or None for a controller that does not predict.

        For a :class:`~linpred.TrackingFeedback` with integral action, shape
        (m, n + p_r, N + 1): the prediction of the augmented state ``[x;
        zeta]`` (``controller.prediction_labels``), the integrators last.
        """
        predictions = self._predictions
        if callable(predictions):
            predictions = read_only(predictions())
            object.__setattr__(self, "_predictions", predictions)
        return predictions

    @property
    def tracking_error(self) -> NDArray[np.float64] | None:
        """``r_k - C_r x_k``, shape (p_r, N + 1) (a batch: (p_r, B, N + 1)), or None.

        For a controller that names its tracked outputs (``tracked_outputs``,
        the matrix ``C_r``, as :class:`~linpred.TrackingFeedback`) in a run
        with a reference. The tracked outputs are those of the plant now,
        ``C_r x(t_k)``, also when the controller measures them late.

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.1])
        >>> ctrl = linpred.TrackingFeedback(plant, [[-1.0, 2.0]], 0.1, outputs=0)
        >>> run = linpred.simulate(plant, ctrl, [0.0], T=1.0, reference=1.0)
        >>> run.tracking_error[:, 0]
        array([1.])
        """
        declared = declared_tracking(self.controller)
        if declared is None or self.r is None:
            return None
        return read_only(self.r - np.einsum("pn,n...->p...", declared[0], self.x))

    @property
    def delays(self) -> NDArray[np.float64]:
        """Delays of the simulated plant, shape (m,)."""
        return self.system.delays

    @property
    def state_labels(self) -> tuple[str, ...]:
        """Names of the states, from the plant."""
        return self.system.state_labels

    @property
    def input_labels(self) -> tuple[str, ...]:
        """Names of the inputs, from the plant."""
        return self.system.input_labels

    @property
    def output_labels(self) -> tuple[str, ...]:
        """Names of the measured outputs, from the plant (empty for a plant without outputs)."""
        return tuple(getattr(self.system, "output_labels", ()))

    @property
    def success(self) -> bool:
        """Whether the run reached the final time."""
        return self.status == "success"

    @property
    def traces(self) -> int | None:
        """Number of trajectories of a batch, None for a single run."""
        return self.x.shape[1] if self.x.ndim == 3 else None

    def trace(self, b: int) -> "SimulationResult":
        """Trace `b` of a batch as a single-run result (its arrays are views).

        Parameters
        ----------
        b : int
            Index of the trace, ``0 <= b < traces``.

        Returns
        -------
        SimulationResult
            A single run; a trace that diverged keeps its NaN samples.

        Examples
        --------
        >>> import numpy as np, linpred
        >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
        >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
        >>> runs = linpred.simulate(sys, ctrl, [[1.0, 2.0, -1.0]], T=2.0)
        >>> runs.traces, runs.x.shape
        (3, (1, 3, 21))
        >>> bool(np.allclose(runs.trace(1).x, linpred.simulate(sys, ctrl, [2.0], T=2.0).x, rtol=1e-12))
        True
        """
        if self.traces is None:
            raise ValueError("`trace` applies to a batch run (x0 of shape (n, B)); this run has one trajectory.")
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)):
            raise TypeError(f"`b` must be an integer trace index in [0, {self.traces}); found {shown(b)} of type "
                            f"{type(b).__name__}.")
        if not -self.traces <= b < self.traces:
            raise IndexError(f"`b` must be an integer trace index in [0, {self.traces}); found {shown(b)}.")
        past = self.u_past[:, b] if self.u_past.ndim == 3 else self.u_past
        d = None if self.disturbance is None else (self.disturbance[:, b] if self.disturbance.ndim == 3
                                                   else self.disturbance)
        predictions = None if self.predictions is None else self.predictions[:, :, b]
        y, estimates = (None if a is None else a[:, b] for a in (self.y, self.estimates))
        r = None if self.r is None else (self.r[:, b] if self.r.ndim == 3 else self.r)
        status = "success" if np.all(np.isfinite(self.x[:, b])) else "diverged"
        return SimulationResult(self.t, self.x[:, b], self.u[:, b], past, dt=self.dt, system=self.system,
                                controller=self.controller, predictions=predictions, disturbance=d, status=status,
                                message="" if status == "success" else self.message, label=self.label, y=y,
                                estimates=estimates, r=r)

    def __iter__(self) -> Iterator[NDArray[np.float64]]:
        return iter((self.t, self.x, self.u))

    def __getitem__(self, index: Any) -> Any:  # an int gives one array, a slice a tuple of them
        return (self.t, self.x, self.u)[index]

    def __len__(self) -> int:
        return 3

    @property
    def summary(self) -> str:
        """A few lines on what was run and how it went.

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5])
        >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-2.0]], 0.05), [1.0], T=5.0)
        >>> print(run.summary)  # doctest: +ELLIPSIS
        PredictorFeedback(...) on DelaySystem(n=1, m=1, delays=[0.5]): 101 samples, t in [0, 5], dt = 0.05; success
          |x| 1 at t = 0, 0.0145 at t = 5 (largest 1.65)
          |u_i| largest: u[0] 3.3
        """
        name = f"{self.label}: " if self.label else ""
        batch = "" if self.traces is None else f"{self.traces} traces, "
        with np.errstate(invalid="ignore"):
            state = np.linalg.norm(self.x, axis=0)  # (B, N + 1) for a batch: the worst trace is reported
            state = np.nanmax(state, axis=0) if self.traces else state
            peaks = np.nanmax(np.abs(self.u).reshape(self.u.shape[0], -1), axis=1)
        worst = "" if self.traces is None else "largest over the traces: "
        lines = [f"{name}{self.controller!r} on {self.system!r}: {batch}{self.t.size} samples, t in "
                 f"[0, {self.t[-1]:g}], dt = {self.dt:g}; {self.status}",
                 f"  {worst}|x| {state[0]:.3g} at t = 0, {state[-1]:.3g} at t = {self.t[-1]:g} "
                 f"(largest {np.nanmax(state):.3g})",
                 "  |u_i| largest: " + ", ".join(f"{label} {peak:.3g}"
                                                 for label, peak in zip(self.input_labels, peaks))]
        if self.estimates is not None:
            with np.errstate(invalid="ignore"):
                error = np.linalg.norm(self.estimates - self.x, axis=0)
                error = np.nanmax(error, axis=0) if self.traces else error
            lines.append(f"  {worst}estimate error |x - x_hat| {error[0]:.3g} at t = 0, {error[-1]:.3g} at "
                         f"t = {self.t[-1]:g}")
        if self.message:
            lines.append(f"  {self.message}")
        return "\n".join(lines)

    def to_timeresponse(self) -> "control.TimeResponseData":
        """The run as a :class:`control.TimeResponseData`: states ``x``, inputs ``u``, outputs ``y`` (or ``x``).

        The outputs are the measurements of an output-feedback run, else the
        states.

        A batch becomes a multi-trace response (``(signal, trace, time)``
        arrays, as python-control's).

        Returns
        -------
        control.TimeResponseData

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[-1.0]], [[1.0]], [0.5], inputs=["force"])
        >>> run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], T=1.0, dt=0.5)
        >>> response = run.to_timeresponse()
        >>> response.states.shape, response.input_labels
        ((1, 3), ['force'])
        """
        import control

        measured = self.y is not None
        return control.TimeResponseData(
            self.t, self.y if measured else self.x, states=self.x, inputs=self.u, issiso=False,
            output_labels=list(self.output_labels if measured else self.state_labels),
            state_labels=list(self.state_labels),
            input_labels=list(self.input_labels), title=self.label or "linpred closed loop",
            success=self.success, message=self.message or None, multi_trace=self.traces is not None,
        )

    def __repr__(self) -> str:
        traces = "" if self.traces is None else f", traces={self.traces}"
        return (f"SimulationResult(n={self.x.shape[0]}, m={self.u.shape[0]}, steps={self.t.size - 1}{traces}, "
                f"dt={self.dt:g}, status={self.status!r})")

    def step_info(self, outputs: Any = None, *, settling_threshold: float = 0.02,
                  rise_limits: tuple[float, float] = (0.1, 0.9)) -> "StepInfo":
        """Step-response figures of the tracked outputs: :func:`linpred.step_info` of this run.

        Parameters
        ----------
        outputs : str, int, sequence of them, or array_like, optional
            Rows of the plant's ``C`` or ``C_r`` (default: the controller's tracked outputs).
        settling_threshold : float, optional
            Settling band relative to the step (default 0.02).
        rise_limits : tuple of float, optional
            Fractions of the step between which the rise time is measured.

        Returns
        -------
        StepInfo

        Examples
        --------
        >>> import linpred
        >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2])
        >>> K = linpred.place_gain(linpred.with_integrators(plant, 0), [-2.0, -3.0])
        >>> run = linpred.simulate(plant, linpred.TrackingFeedback(plant, K, 0.05, outputs=0), [0.0], T=8.0,
        ...                        reference=1.0)
        >>> bool(run.step_info().settling_time[0] < 4.0)
        True
        """
        from .step_info import step_info

        return step_info(self, outputs, settling_threshold=settling_threshold, rise_limits=rise_limits)

    def plot(self, axes: "list | tuple | np.ndarray | None" = None, *, title: "str | None" = None) -> np.ndarray:
        """Draw the run: the states on top, the held inputs below, sharing the time axis.

        The same drawing as :func:`linpred.plot.plot_states` and
        :func:`linpred.plot.plot_inputs`: a batch draws every trace (one
        colour per signal), and a run that stopped early is marked where it
        stopped, with the note in the legend. The figure is a pyplot figure,
        so a notebook cell that ends with ``run.plot()`` shows it.

        Parameters
        ----------
        axes : sequence of two matplotlib.axes.Axes, optional
            Where to draw the states and the inputs (default: a new pyplot
            figure with two stacked panels).
        title : str, optional
            Title of the top panel (default: the run's `label`, if any;
            ``""`` for none).

        Returns
        -------
        numpy.ndarray of matplotlib.axes.Axes, shape (2,)
            The states' and the inputs' panels; ``axes[0].figure`` is the
            figure (save it with ``savefig``, release it with
            ``plt.close``).

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.5], states=["x"], inputs=["U"])
        >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-2.0]], 0.1), [[1.0, -0.5]], T=2.0)
        >>> states, inputs = run.plot(title="two traces")
        >>> len(states.get_lines()), states.get_title(), inputs.get_ylabel()
        (2, 'two traces', 'input')
        >>> import matplotlib.pyplot as plt; plt.close(states.figure)
        """
        from .._figures import draw_run  # matplotlib is imported on first use only

        return draw_run(self, axes, title=title)
