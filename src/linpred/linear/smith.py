"""Smith predictors, classic and filtered, as sampled controllers given by their linear form.

Both compensate the dead time with a model of the plant sampled exactly at
``dt`` (the sampled plant of ``linpred.linear.plant``: fractional delays split
the step), and feed a primary controller ``C(z)`` connected as
``u_k = C(z) (r_k - yhat_k)`` (python-control's ``feedback`` sign). What is
fed back, ``yhat_k``, is the prediction of the delay-free output:

- classic (:class:`~linpred.SmithPredictor`): ``yhat_k = y_k + C xh_k - yt_k``, with
  the delay-free model ``xh_{k+1} = F xh_k + G u_k`` and the delayed model
  ``xt`` (the plant with its input and sensor delays) whose measurement
  ``yt_k`` models ``y_k``;
- filtered (:class:`~linpred.FilteredSmithPredictor`, Normey-Rico and Camacho):
  ``yhat_k = F_r(z) y_k + S(z) u_k`` with ``S(z) = G0(z) - F_r(z) G(z)`` (per
  measured signal ``j``, ``G0`` the delay-free model's row and ``G`` the
  delayed one; for whole-sample delays ``S = G0 (1 - z^-d F_r)``), realized
  with no unstable mode.

Both are a :class:`~linpred.loop.FormFeedback`: the structure is written once, as a
:class:`~linpred.LinearForm`, and that form is what runs in
:func:`~linpred.simulate` (the reference ``r_k`` from its ``reference=``,
one value per fed-back signal) and what every exact analysis reads.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .._validation import positive_scalar, read_only, real_array
from ..loop.form import LinearForm
from ..loop._sampling import delay_in_samples
from ..loop.form_feedback import FormFeedback, StateHistory
from . import kernels as _kernels
from .plant import SampledPlant
from .system import DelaySystem

if TYPE_CHECKING:
    import control

__all__ = ["SmithPredictor", "FilteredSmithPredictor"]

#: A mode ``z`` of the sampled model with ``|z| >= 1 - UNSTABLE_TOL`` counts as unstable or integrating.
UNSTABLE_TOL = 1e-8
#: Relative size of the unstable part of ``S(z)`` (its Markov parameters) below which it counts as zero.
CANCELLATION_TOL = 1e-8
#: Distance of ``F_r(1)`` from 1 allowed.
DC_TOL = 1e-9
#: Unstable eigenvalues of ``F`` closer than this (relative) are one pole of that multiplicity.
CLUSTER_TOL = 1e-6

Realization = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


class _Model(NamedTuple):
    """The model over one sample: delay-free ``(F, G, C)`` and delayed ``xt_{k+1} = F xt_k + sum_l lags[l] u_{k-l}``,
    measured as ``yt_k = Ct xt_k + sum_{l>=1} W[l] u_{k-l}``."""

    F: NDArray[np.float64]
    G: NDArray[np.float64]
    C: NDArray[np.float64]
    lags: NDArray[np.float64]
    Ct: NDArray[np.float64]
    W: NDArray[np.float64]

    @property
    def length(self) -> int:
        return int(self.lags.shape[0]) - 1


def _model(model: Any, dt: float, measures: str) -> _Model:
    """The sampled parts of `model` for a predictor that reads `measures`."""
    if not isinstance(model, DelaySystem):
        raise TypeError(f"`model` must be a linpred.DelaySystem (the plant's A, B, delays and, for output feedback, "
                        f"C and output_delays); found {type(model).__name__}. Build one with "
                        "DelaySystem(A, B, delays, C=...).")
    if measures not in ("state", "output"):
        raise ValueError(f"`measures` must be 'output' (the predictor reads y_k) or 'state' (it reads x_k); found "
                         f"{measures!r}.")
    n, m = model.n, model.m
    if measures == "state":
        C, sensor_lag, rows = np.eye(n), 0.0, np.zeros(n)
    else:
        C = model.C
        sensor_lag = float(model.output_delays.max())
        rows = sensor_lag - model.output_delays
    # xt models x(t_k - sensor_lag): the plant with every input delay lengthened by the largest sensor delay.
    delayed = DelaySystem(model.A, model.B, model.delays + sensor_lag)
    sampled = SampledPlant(delayed, dt)
    L = sampled.max_lag
    measured = np.vstack([C[j] @ _kernels.held_flow(model.A, model.B, sampled.schedule, rows[j] / dt, L)
                          for j in range(C.shape[0])])
    W = np.zeros((L + 1, C.shape[0], m))
    for lag in range(1, L + 1):
        W[lag] = measured[:, n + (lag - 1) * m:n + lag * m]
    return _Model(sampled.F, sampled.G, C, sampled.lag_matrices, measured[:, :n], W)


def _realize(system: Any, dt: float, name: str, symbol: str, inputs: int, outputs: int, fix: str) -> Realization:
    """``(A, B, C, D)`` of a python-control system `system`, checked: discrete at `dt`, of the given size."""
    import control

    if not isinstance(system, (control.StateSpace, control.TransferFunction)):
        raise TypeError(f"`{name}` must be a discrete control.StateSpace or control.TransferFunction (or a number or "
                        f"matrix: a static one); found {type(system).__name__}.")
    if system.isctime(strict=True):
        raise ValueError(f"`{name}` is a continuous-time system (dt = 0); the predictor runs every dt = {dt:g}. "
                         f"Sample it first: control.sample_system({symbol}, {dt:g}, 'zoh') (or method='tustin').")
    if system.dt is not True and not np.isclose(float(system.dt), dt, rtol=1e-12, atol=0):
        raise ValueError(f"`{name}` samples every dt = {system.dt:g} but the predictor every dt = {dt:g}. "
                         f"Design or resample it at {dt:g}.")
    if (system.ninputs, system.noutputs) != (inputs, outputs):
        raise ValueError(f"`{name}` must have {inputs} input(s) and {outputs} output(s); found {system.ninputs} and "
                         f"{system.noutputs}. {fix}")
    try:
        realized = control.ss(system)
    except (ValueError, TypeError, ArithmeticError) as exc:  # an improper transfer function has no realization
        raise ValueError(f"`{name}` has no state-space realization ({type(exc).__name__}: {exc}); a causal system "
                         "needs a proper transfer function (numerator degree <= denominator's).") from None
    return tuple(np.asarray(part, dtype=float)  # type: ignore[return-value]
                 for part in (realized.A, realized.B, realized.C, realized.D))


def _primary(primary: Any, dt: float, inputs: int, outputs: int, what: str) -> Realization:
    """``(Ac, Bc, Cc, Dc)`` of the primary controller: a discrete python-control system or a static gain."""
    import control

    fix = (f"The primary controller reads the {inputs} fed-back signal(s) ({what}) and drives the {outputs} input "
           "channel(s).")
    if isinstance(primary, control.LTI):
        return _realize(primary, dt, "primary", "C", inputs, outputs, fix)
    if isinstance(primary, (str, bytes)) or callable(primary):
        raise TypeError(f"`primary` must be a discrete control.StateSpace or control.TransferFunction, or a static "
                        f"gain matrix of shape ({outputs}, {inputs}); found {type(primary).__name__}.")
    shape = () if np.ndim(primary) == 0 and inputs == outputs == 1 else (outputs, inputs)
    gain = real_array(primary, "primary", shape, fix=fix + " A static gain Kp acts as u = Kp (r - yhat).")
    return np.zeros((0, 0)), np.zeros((0, inputs)), np.zeros((outputs, 0)), gain.reshape(outputs, inputs)


def _signals(model: DelaySystem, measures: str) -> tuple[int, str]:
    """How many signals are fed back, and what they are (for messages)."""
    return (model.n, "the state") if measures == "state" else (model.p, "the measured outputs")


class _Predictor(FormFeedback):
    """What both Smith predictors share: a :class:`~linpred.loop.FormFeedback` whose state (models, filters, the
    primary's state) starts at zero, tracking its reference on the signals it feeds back."""

    tracked_outputs: NDArray[np.float64]
    output_names: tuple[str, ...]

    def _track(self, model: DelaySystem, measures: str) -> None:
        """The tracked outputs: ``r`` is compared with ``y = C x`` (measured outputs) or with the state."""
        if measures == "state":
            self._set(tracked_outputs=read_only(np.eye(model.n)), output_names=tuple(model.state_labels))
        else:
            self._set(tracked_outputs=read_only(model.C), output_names=tuple(model.output_labels))

    def load_history(self, past: NDArray[np.float64], *, traces: int | None = None,
                     estimate: Any = None) -> StateHistory:
        """The held inputs `past` (lag order) and the predictor's state, zero at the start.

        Parameters
        ----------
        past : numpy.ndarray, shape (m, L') or (m, B, L'), ``L' >= history_length``
            Held inputs before ``t = 0``, ``[..., l - 1]`` is ``u_{-l}``.
        traces : int, optional
            ``B`` for a batch.
        estimate : None
            Not taken: the internal state (models, filters, the primary) starts at zero.

        Returns
        -------
        StateHistory
        """
        if estimate is not None:
            raise ValueError(f"`initial_estimate` is not taken by {type(self).__name__}: its internal state (models, "
                             "filters, the primary controller) starts at zero. Leave it out.")
        return super().load_history(past, traces=traces)


class SmithPredictor(_Predictor):
    """The classic Smith predictor, sampled: a primary controller on the prediction of the delay-free output.

    With the model sampled exactly at `dt` (delay-free ``xh_{k+1} = F xh_k +
    G u_k``; delayed ``xt``: the model with each input delay ``D_i`` and the
    sensor delays, fractional ones included) the fed-back signal is

    ``yhat_k = y_k + C xh_k - yt_k``,   ``u_k = C(z) (r_k - yhat_k)``,

    ``yt_k`` the delayed model's value of the measurement ``y_k``. With a
    matched model ``yhat_k = C xh_k``: the primary controls the delay-free
    model, and the setpoint response is the delay-free loop's, delayed. The
    plant's own modes are not controlled: the difference between the plant
    and the delayed model moves with ``F`` whatever ``C(z)``, so an unstable
    or integrating plant gives an unstable (or not asymptotically stable)
    loop; use :class:`~linpred.FilteredSmithPredictor` there. See
    :ref:`theory-smith`.

    Parameters
    ----------
    model : DelaySystem
        The plant's model: ``A``, ``B``, one delay per input channel, and
        (``measures="output"``) ``C`` with its ``output_delays``.
    primary : control.StateSpace, control.TransferFunction or array_like
        The primary controller ``C(z)``, discrete with the same `dt` (a
        continuous one must be sampled first), from the fed-back signals to
        the inputs; or a static gain ``Kp`` of shape (m, p) (``u = Kp (r -
        yhat)``: a state gain ``K`` of linpred's ``u = K x`` is
        ``primary=-K`` with ``measures="state"``).
    dt : float
        Sample period.
    measures : {"output", "state"}, optional
        What the predictor reads: the measured outputs ``y_k`` (default) or
        the state ``x_k`` (then ``C = I`` and no sensor delay).

    Attributes
    ----------
    model : DelaySystem
    primary : control.StateSpace
        ``C(z)`` as a discrete state space.
    dt : float
    m : int
        Number of input channels.
    p or n : int
        Number of fed-back signals (``p`` for outputs, ``n`` for the state).
    measures : str
    history_length : int
        Past inputs the delayed model reads.
    p_r : int
        Reference signals: one per fed-back signal, given to
        :func:`~linpred.simulate` as ``reference=`` (default zero).
    tracked_outputs : numpy.ndarray, shape (p_r, n)
        ``C_r``: the model's ``C`` (measured outputs) or the identity (the
        state); ``run.tracking_error`` is ``r - C_r x`` and
        :func:`~linpred.step_info` and the norms read it.
    output_names : tuple of str

    Raises
    ------
    TypeError
        `model` not a DelaySystem, `primary` not a system or a gain.
    ValueError
        `primary` continuous, sampled at another `dt`, or of the wrong size.

    Examples
    --------
    A first-order plant with one second of dead time, a SIMC PI as primary:

    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [1.0], C=[[1.0]])
    >>> pi = linpred.simc_pi(1.0, 1.0, 0.5, 0.1)
    >>> smith = linpred.SmithPredictor(plant, pi, 0.1)
    >>> form = smith.linear_form()
    >>> form.q, form.history_length      # [xh; xt; the PI's state]; the delayed model reads 10 past inputs
    (3, 10)
    >>> run = linpred.simulate(plant, smith, [0.0], T=20.0, reference=1.0)
    >>> bool(abs(run.x[0, -1] - 1.0) < 1e-6)
    True
    """

    model: DelaySystem
    primary: control.StateSpace

    def __init__(self, model: DelaySystem, primary: Any, dt: float, *, measures: str = "output") -> None:
        dt = positive_scalar(dt, "dt")
        parts = _model(model, dt, measures)
        p_w, what = _signals(model, measures)
        Ac, Bc, Cc, Dc = _primary(primary, dt, p_w, model.m, what)
        form = _smith_form(parts, (Ac, Bc, Cc, Dc), dt, measures)
        import control

        super().__init__(form)
        self._set(model=model, primary=control.ss(Ac, Bc, Cc, Dc, dt))
        self._track(model, measures)

    def __repr__(self) -> str:
        return f"SmithPredictor({self.model!r}, dt={self.dt:g}, measures={self.measures!r})"


def _smith_form(parts: _Model, primary: Realization, dt: float, measures: str) -> LinearForm:
    """The classic Smith predictor's form: ``xi = [xh; xt; xc]``."""
    F, G, C, lags, Ct, W = parts
    Ac, Bc, Cc, Dc = primary
    n, m, qc, L = F.shape[0], G.shape[1], Ac.shape[0], parts.length
    q = 2 * n + qc
    A_xi = np.zeros((q, q))
    A_xi[:n, :n] = F
    A_xi[n:2 * n, n:2 * n] = F
    A_xi[2 * n:, :n] = -Bc @ C
    A_xi[2 * n:, n:2 * n] = Bc @ Ct
    A_xi[2 * n:, 2 * n:] = Ac
    G_lag = np.zeros((L + 1, q, m))
    G_lag[0, :n] = G
    G_lag[:, n:2 * n] = lags
    G_lag[:, 2 * n:] = Bc @ W  # W[0] = 0: the measurement reads past inputs only
    zeros = np.zeros((2 * n, Bc.shape[1]))
    return LinearForm.build(dt, measures=measures, A_xi=A_xi, B_w=np.vstack([zeros, -Bc]),  # type: ignore[arg-type]
                            B_r=np.vstack([zeros, Bc]), G=G_lag, C_xi=np.hstack([-Dc @ C, Dc @ Ct, Cc]),
                            D_w=-Dc, D_r=Dc, H=Dc @ W)


class FilteredSmithPredictor(_Predictor):
    """The filtered Smith predictor (Normey-Rico and Camacho): dead-time compensation for unstable plants too.

    The fed-back signal is the prediction ``yhat_k = F_r(z) y_k + S(z) u_k``,
    ``u_k = C(z) (r_k - yhat_k)``, with one predictor filter ``F_r`` per
    fed-back signal ``j`` and ``S_j(z) = G0_j(z) - F_r(z) G_j(z)`` (``G0_j``:
    the delay-free model's row ``C_j (zI - F)^-1 G``; ``G_j``: the delayed
    model's, with the input and sensor delays). For a dead time of ``d``
    whole samples on that row ``S = G0 (1 - z^-d F_r)``. Matched,
    ``yhat = G0 u`` as in the classic predictor; the filter decides how the
    plant's own modes and a load are seen. Conditions (checked):

    - ``F_r`` is stable and ``F_r(1) = 1`` (no offset);
    - ``S`` is stable: ``1 - z^-d F_r(z)`` vanishes at every unstable or
      integrating pole of ``G0`` with its multiplicity. ``S`` is then
      realized without those poles (they cancel): the controller has no
      unstable mode.

    Default filter (``filter=None``), per fed-back signal:
    ``F_r(z) = (a_0 + a_1 z^-1 + ... + a_(N-1) z^-(N-1)) / (1 - beta z^-1)^N``,
    ``beta = exp(-dt / filter_time)``, with ``N`` the number of conditions:
    one per unstable eigenvalue of ``F`` (with its multiplicity, conjugates
    counted), and at ``z = 1`` one more than the number of integrators: for
    a plant without integrator that is ``F_r(1) = 1``; for an integrating
    one the extra zero of ``1 - z^-d F_r`` at ``z = 1`` is what rejects a
    constant load without offset (with a primary that integrates). The
    ``a_i`` solve these conditions (Hermite interpolation of
    ``z^d (1 - beta z^-1)^N`` at those poles). For a stable plant it is the
    low-pass ``(1 - beta) / (1 - beta z^-1)``. Input channels of distinct
    delays on one output each add their conditions, which one ``F_r`` meets
    only at a simple integrator: there the extra zero at ``z = 1`` is
    dropped (a constant load then leaves an offset), and an unstable pole
    reached through distinct delays is refused.

    Parameters
    ----------
    model : DelaySystem
        The plant's model (see :class:`~linpred.SmithPredictor`).
    primary : control.StateSpace, control.TransferFunction or array_like
        The primary controller ``C(z)``, discrete at `dt`, or a static gain
        (see :class:`~linpred.SmithPredictor`).
    dt : float
        Sample period.
    filter : control.TransferFunction, control.StateSpace, number or sequence, optional
        ``F_r``: one discrete single-input single-output system (or a
        number, a static filter) for every fed-back signal, or a sequence of
        one per signal. Default: the design above (whole-sample delays).
    filter_time : float, optional
        Time constant of the default filter's poles (seconds); default the
        largest dead time of the model (input plus sensor delay), at least
        `dt`.
    measures : {"output", "state"}, optional
        What the predictor reads (see :class:`~linpred.SmithPredictor`).

    Attributes
    ----------
    model : DelaySystem
    primary : control.StateSpace
    filters : tuple of control.TransferFunction
        ``F_r`` of each fed-back signal.
    prediction : control.StateSpace
        ``S(z)``, from ``u_k`` to its part of ``yhat_k``, as realized (stable).
    dt, m, measures, history_length, tracked_outputs, output_names
        As in :class:`~linpred.SmithPredictor`; ``p`` or ``n`` the fed-back signals.

    Raises
    ------
    TypeError
        `model`, `primary` or `filter` of the wrong kind.
    ValueError
        `primary` or `filter` continuous or at another `dt`, of the wrong
        size; a filter unstable, with ``F_r(1) != 1``, or that leaves ``S``
        unstable (the pole-cancellation condition); the default filter on
        fractional delays.

    Examples
    --------
    The unstable plant ``x' = x + u(t - 1)``, where the classic Smith predictor cannot work:

    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[1.0]], [[1.0]], [1.0], C=[[1.0]])
    >>> fsp = linpred.FilteredSmithPredictor(plant, [[2.0]], 0.1)     # u = 2 (r - yhat)
    >>> round(float(fsp.filters[0].dcgain()), 12)
    1.0
    >>> bool(np.abs(np.linalg.eigvals(fsp.prediction.A)).max() < 1)    # S(z) realized without the pole e^0.1
    True
    >>> run = linpred.simulate(plant, fsp, [1.0], T=30.0)
    >>> bool(abs(run.x[0, -1]) < 1e-3)
    True
    """

    model: DelaySystem
    primary: control.StateSpace
    filters: tuple[control.TransferFunction, ...]
    prediction: control.StateSpace

    def __init__(self, model: DelaySystem, primary: Any, dt: float, *, filter: Any = None,
                 filter_time: float | None = None, measures: str = "output") -> None:
        import control

        dt = positive_scalar(dt, "dt")
        parts = _model(model, dt, measures)
        p_w, what = _signals(model, measures)
        Ac, Bc, Cc, Dc = _primary(primary, dt, p_w, model.m, what)
        if filter is None:
            filters = _default_filters(model, parts, dt, measures, filter_time)
        else:
            if filter_time is not None:
                raise ValueError("`filter_time` sets the default filter's poles; it is not used with your own "
                                 "`filter`. Leave one of them out.")
            filters = _given_filters(filter, dt, p_w)
        for j, realization in enumerate(filters):
            _check_filter(realization, j)
        S, residual = _prediction(parts, filters)
        bad = np.flatnonzero(residual > CANCELLATION_TOL)
        if bad.size:
            raise ValueError(_cancellation_message(parts, model, dt, measures, int(bad[0]), float(residual[bad[0]]),
                                                   filter is None))
        super().__init__(_filtered_form(S, filters, (Ac, Bc, Cc, Dc), dt, measures))
        self._set(model=model, primary=control.ss(Ac, Bc, Cc, Dc, dt),
                  filters=tuple(control.tf(control.ss(*f, dt)) for f in filters),
                  prediction=control.ss(*S, dt))
        self._track(model, measures)

    def __repr__(self) -> str:
        return f"FilteredSmithPredictor({self.model!r}, dt={self.dt:g}, measures={self.measures!r})"


def _siso(value: Any, dt: float, name: str) -> Realization:
    """A single-input single-output discrete filter (system or number) as ``(Af, Bf, Cf, Df)``."""
    import control

    if isinstance(value, control.LTI):
        return _realize(value, dt, name, "F_r", 1, 1, "One filter per fed-back signal.")
    if isinstance(value, (str, bytes)) or np.ndim(value) != 0:
        raise TypeError(f"`{name}` must be a discrete single-input single-output control.TransferFunction or "
                        f"StateSpace, or a number; found {type(value).__name__}.")
    gain = real_array(value, name, ())
    return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), gain.reshape(1, 1)


def _given_filters(value: Any, dt: float, count: int) -> list[Realization]:
    """The user's `filter`: one for every signal, or a sequence of `count`."""
    import control

    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        if len(value) != count:
            raise ValueError(f"`filter` must be one filter for every fed-back signal, or a sequence of {count} (one "
                             f"per signal); found a sequence of {len(value)}.")
        return [_siso(entry, dt, f"filter[{j}]") for j, entry in enumerate(value)]
    if not isinstance(value, control.LTI) and np.ndim(value) != 0:
        raise TypeError(f"`filter` must be a discrete control.TransferFunction or StateSpace, a number, or a sequence "
                        f"of {count} of them; found {type(value).__name__}.")
    return [_siso(value, dt, "filter")] * count


def _check_filter(realization: Realization, j: int) -> None:
    """Raise unless the filter of signal `j` is stable with ``F_r(1) = 1``."""
    Af, Bf, Cf, Df = realization
    if Af.size:
        radius = float(np.abs(np.linalg.eigvals(Af)).max())
        if radius >= 1 - UNSTABLE_TOL:
            raise ValueError(f"`filter` of signal {j} must be stable: its poles reach |z| = {radius:.6g} >= 1 (an "
                             "unstable or integrating predictor filter makes the prediction drift). Place its poles "
                             "inside the unit circle.")
    gain = float((Df + Cf @ np.linalg.solve(np.eye(Af.shape[0]) - Af, Bf)).item()) if Af.size else float(Df.item())
    if abs(gain - 1) > DC_TOL:
        raise ValueError(f"`filter` of signal {j} must satisfy F_r(1) = 1 (unit static gain, so that a constant "
                         f"reference or load leaves no offset); found F_r(1) = {gain:.10g}. Scale it by "
                         f"1/{gain:.10g}.")


def _unstable_poles(F: NDArray[np.float64]) -> list[tuple[complex, int]]:
    """The unstable or integrating eigenvalues of `F`, with multiplicities (one of each conjugate pair: Im >= 0)."""
    values = np.linalg.eigvals(F)
    values = values[(np.abs(values) >= 1 - UNSTABLE_TOL) & (values.imag >= -CLUSTER_TOL)]
    clusters: list[tuple[complex, int]] = []
    for value in values:
        for index, (centre, count) in enumerate(clusters):
            if abs(value - centre) <= CLUSTER_TOL * max(1.0, abs(centre)):
                clusters[index] = ((centre * count + value) / (count + 1), count + 1)
                break
        else:
            clusters.append((complex(value), 1))
    return [(complex(z.real, 0.0) if abs(z.imag) <= CLUSTER_TOL else z, count) for z, count in clusters]


def _default_filters(model: DelaySystem, parts: _Model, dt: float, measures: str,
                     filter_time: float | None) -> list[Realization]:
    """The documented default ``F_r`` for every fed-back signal (whole-sample delays)."""
    import control

    _, whole, frac = delay_in_samples(model.delays, dt)
    sensor = np.zeros(parts.C.shape[0]) if measures == "state" else model.output_delays
    _, sensor_whole, sensor_frac = delay_in_samples(sensor, dt, "sensor delay")
    if np.any(frac > 0) or np.any(sensor_frac > 0):
        raise ValueError(f"The default `filter` of FilteredSmithPredictor needs every input and sensor delay to be a "
                         f"whole number of samples of dt = {dt:g} (found delays {model.delays.tolist()} and sensor "
                         f"delays {np.asarray(sensor).tolist()}): its conditions use the dead time z^-d. Give your "
                         "own `filter=`, or a dt that divides the delays.")
    if filter_time is None:
        filter_time = max(float(model.delays.max()) + float(np.max(sensor, initial=0.0)), dt)
    beta = float(np.exp(-dt / positive_scalar(filter_time, "filter_time")))
    unstable = _unstable_poles(parts.F)
    integrators = sum(count for z, count in unstable if abs(z - 1) <= CLUSTER_TOL)
    others = [(z, count) for z, count in unstable if abs(z - 1) > CLUSTER_TOL]
    filters = []
    for j in range(parts.C.shape[0]):
        delays = sorted(set((whole + sensor_whole[j]).tolist()))
        # The extra zero at z = 1 (load rejection) is dropped when distinct delays on an integrator cannot all have it.
        for extra in (1, 0) if integrators else (1,):
            poles = others + [(1.0 + 0j, integrators + extra)]
            order = sum(count * (1 if z.imag == 0 else 2) for z, count in poles)
            rows: list[NDArray[np.float64]] = []
            values: list[float] = []
            for d in delays:
                for z, count in poles:
                    for row, value in _conditions(1 / z, count, d, order, beta):
                        rows += [row.real] if z.imag == 0 else [row.real, row.imag]
                        values += [value.real] if z.imag == 0 else [value.real, value.imag]
            system, target = np.array(rows), np.array(values)
            a = np.linalg.lstsq(system, target, rcond=None)[0]
            if np.abs(system @ a - target).max() <= CANCELLATION_TOL * max(np.abs(target).max(), 1e-300):
                break
        realized = control.ss(control.tf(np.append(a, 0.0), np.poly([beta] * order), dt))
        filters.append(tuple(np.asarray(part, dtype=float) for part in (realized.A, realized.B, realized.C,
                                                                         realized.D)))
    return filters  # type: ignore[return-value]


def _conditions(w0: complex, count: int, d: int, order: int,
                beta: float) -> Iterator[tuple[NDArray[np.complex128], complex]]:
    """Rows of ``g^(k)(w0) = 0``, ``k < count``, for ``g(w) = w^d N(w) - (1 - beta w)^order``, ``N = sum_i a_i w^i``.

    Each yields ``(row, value)``: ``row @ a = value``, complex.
    """
    from math import perm

    for k in range(count):
        row = np.array([perm(d + i, k) * w0 ** (d + i - k) if d + i >= k else 0.0 for i in range(order)],
                       dtype=complex)
        value = perm(order, k) * (-beta) ** k * (1 - beta * w0) ** (order - k) if order >= k else 0.0
        yield row, complex(value)


def _diagonal(filters: list[Realization]) -> Realization:
    """The filters of all fed-back signals as one diagonal system ``(Af, Bf, Cf, Df)``."""
    p = len(filters)
    Af = scipy.linalg.block_diag(*[f[0] for f in filters])
    if not Af.size:
        return np.zeros((0, 0)), np.zeros((0, p)), np.zeros((p, 0)), np.diag([float(f[3].item()) for f in filters])
    return (Af, scipy.linalg.block_diag(*[f[1] for f in filters]), scipy.linalg.block_diag(*[f[2] for f in filters]),
            np.diag([float(f[3].item()) for f in filters]))


def _prediction(parts: _Model, filters: list[Realization]) -> tuple[Realization, NDArray[np.float64]]:
    """``S(z)`` realized without its unstable part, and the relative size of that part per signal (0: it cancels).

    The first realization has the state ``[xh; xt; u_{k-1}; ...; u_{k-L}; filter states on yt]``;
    the unstable modes are split off by an ordered Schur form and a Sylvester
    equation (block diagonalization), and the unstable part's Markov
    parameters measure what would be lost.
    """
    F, G, C, lags, Ct, W = parts
    n, m, p, L = F.shape[0], G.shape[1], C.shape[0], parts.length
    Af, Bf, Cf, Df = _diagonal(filters)
    qf = Af.shape[0]
    size = 2 * n + L * m + qf
    A = np.zeros((size, size))
    B = np.zeros((size, m))
    A[:n, :n] = F
    B[:n] = G
    A[n:2 * n, n:2 * n] = F
    B[n:2 * n] = lags[0]
    z = 2 * n  # the register of past inputs: u_{k-l} at z + (l - 1) m
    for lag in range(1, L + 1):
        A[n:2 * n, z + (lag - 1) * m:z + lag * m] = lags[lag]
    if L:
        B[z:z + m] = np.eye(m)
        A[z + m:z + L * m, z:z + (L - 1) * m] = np.eye((L - 1) * m)
    measure = np.zeros((p, size))  # yt_k
    measure[:, n:2 * n] = Ct
    for lag in range(1, L + 1):
        measure[:, z + (lag - 1) * m:z + lag * m] = W[lag]
    f = z + L * m
    A[f:, :] += Bf @ measure
    A[f:, f:] += Af
    out = -Df @ measure
    out[:, :n] += C
    out[:, f:] -= Cf
    return _stable_part(A, B, out)


def _stable_part(A: NDArray[np.float64], B: NDArray[np.float64],
                 C: NDArray[np.float64]) -> tuple[Realization, NDArray[np.float64]]:
    """``(A_s, B_s, C_s)`` of the stable modes, and per output the relative size of the unstable part's response."""
    size = A.shape[0]
    T, Q, unstable = scipy.linalg.schur(A, output="real",
                                        sort=lambda re, im: re * re + im * im >= (1 - UNSTABLE_TOL) ** 2)
    if unstable == 0:
        return (A, B, C, np.zeros((C.shape[0], B.shape[1]))), np.zeros(C.shape[0])
    T11, T12, T22 = T[:unstable, :unstable], T[:unstable, unstable:], T[unstable:, unstable:]
    X = scipy.linalg.solve_sylvester(T11, -T22, -T12) if size > unstable else np.zeros((unstable, 0))
    QB, CQ = Q.T @ B, C @ Q
    B_u = QB[:unstable] - X @ QB[unstable:]
    C_u = CQ[:, :unstable]
    power = np.eye(unstable)
    residual = np.zeros(C.shape[0])
    for _ in range(unstable):
        markov = C_u @ power @ B_u
        scale = (max(np.linalg.norm(C_u), np.linalg.norm(C)) * np.linalg.norm(power)
                 * max(np.linalg.norm(B_u), np.linalg.norm(B)))
        residual = np.maximum(residual, np.linalg.norm(markov, axis=1) / max(scale, np.finfo(float).tiny))
        power = T11 @ power
    stable = (T22, QB[unstable:], CQ[:, :unstable] @ X + CQ[:, unstable:], np.zeros((C.shape[0], B.shape[1])))
    return stable, residual


def _cancellation_message(parts: _Model, model: DelaySystem, dt: float, measures: str, j: int, residual: float,
                          default: bool) -> str:
    poles = ", ".join(f"z = {complex(z):.6g} (s = {np.log(complex(z)) / dt:.6g}" + (f", multiplicity {count})"
                                                                                 if count > 1 else ")")
                      for z, count in _unstable_poles(parts.F))
    signal = f"output {model.output_labels[j]!r}" if measures == "output" else f"state {model.state_labels[j]!r}"
    text = (f"FilteredSmithPredictor: on {signal}, S(z) = G(z) (1 - z^-d F_r(z)) is not stable (its unstable part "
            f"has relative size {residual:.3g}): 1 - z^-d F_r(z) must vanish, with the multiplicity of the pole, at "
            f"every unstable or integrating pole of the model, here {poles}. ")
    if default and np.unique(model.delays).size > 1:
        return text + ("One filter per signal cannot satisfy this on every channel: the input channels reaching "
                       f"these poles have distinct delays ({model.delays.tolist()}). Give those channels one delay "
                       "in the model, or use linpred.PredictorFeedback.")
    if default:
        return text + "The default filter did not meet it to rounding: set `filter_time`, or give your own `filter`."
    return text + "Leave `filter` out for the default design, which satisfies it."


def _filtered_form(S: Realization, filters: list[Realization], primary: Realization, dt: float,
                   measures: str) -> LinearForm:
    """The filtered Smith predictor's form: ``xi = [S's state; the filters' states on y; xc]``."""
    A_S, B_S, C_S, _ = S
    Ac, Bc, Cc, Dc = primary
    p = C_S.shape[0]
    Af, Bf, Cf, Df = _diagonal(filters)
    qs, qf, qc, m = A_S.shape[0], Af.shape[0], Ac.shape[0], B_S.shape[1]
    q = qs + qf + qc
    A_xi = np.zeros((q, q))
    A_xi[:qs, :qs] = A_S
    A_xi[qs:qs + qf, qs:qs + qf] = Af
    A_xi[qs + qf:, :qs] = -Bc @ C_S
    A_xi[qs + qf:, qs:qs + qf] = -Bc @ Cf
    A_xi[qs + qf:, qs + qf:] = Ac
    B_w = np.vstack([np.zeros((qs, p)), Bf, -Bc @ Df])
    B_r = np.vstack([np.zeros((qs + qf, p)), Bc])
    G = np.zeros((1, q, m))
    G[0, :qs] = B_S
    return LinearForm.build(dt, measures=measures, A_xi=A_xi, B_w=B_w, B_r=B_r, G=G,  # type: ignore[arg-type]
                            C_xi=np.hstack([-Dc @ C_S, -Dc @ Cf, Cc]), D_w=-Dc @ Df, D_r=Dc)
