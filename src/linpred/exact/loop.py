"""The exact sampled loop of a linear controller on a linear plant: :func:`lifted_loop` and its realizations.

Every linear sampled controller is read through its
:class:`~linpred.loop.form.LinearForm` (:func:`~linpred.loop.form.linear_form_of`),
and its loop is the one :class:`~linpred.exact.lifted.LiftedLoop`: the state
feedback laws (``u_k = kernel @ [x_k; u_{k-1}; ...]``, no controller state),
an observer-based controller (its estimate and the measurements in flight
added), a controller from python-control. The lifted state, channel-major
after ``x_k`` and the controller's state, holds per channel in the user's
order its held inputs newest first (:ref:`theory-lifted-loop`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from ..loop.form import LinearController, LinearForm, linear_form_of
from .lifted import MAX_ORDER, LiftedLoop
from ..linear.system import DelaySystem

if TYPE_CHECKING:
    import control

__all__ = ["AnalyzedLaw", "AnalyzedLoop", "LiftedLoop", "LinearLaw", "MAX_ORDER", "closed_loop",
           "controller_statespace", "lifted_loop"]


class LinearLaw(Protocol):
    """A linear state-feedback law by its kernel: ``u_k = kernel @ [x_k; u_{k-1}; ...]``.

    Read when a controller has no ``linear_form()`` (see
    :func:`~linpred.loop.form.linear_form_of`); :class:`~linpred.PredictorFeedback`
    and :class:`~linpred.NominalFeedback` have both.
    """

    @property
    def kernel(self) -> NDArray[np.float64]: ...  # pragma: no cover
    @property
    def dt(self) -> float | None: ...  # pragma: no cover
    @property
    def n(self) -> int: ...  # pragma: no cover
    @property
    def m(self) -> int: ...  # pragma: no cover
    @property
    def history_length(self) -> int: ...  # pragma: no cover


#: What the exact analyses take: a controller with ``linear_form()``, or a kernel law.
AnalyzedLaw = LinearController | LinearLaw

#: The exact loop of an analysed law (:func:`~linpred.lifted_loop`'s).
AnalyzedLoop = LiftedLoop


def check_pair(plant: DelaySystem, form: LinearForm) -> None:
    """Raise unless the controller of `form` has the plant's inputs and reads what the plant measures."""
    if form.measures == "state" and (form.p_w, form.m) != (plant.n, plant.m):
        raise ValueError(f"`controller` was built for n={form.p_w} states and m={form.m} inputs; `plant` has "
                         f"n={plant.n}, m={plant.m}. Build the controller for a model of this plant.")
    if form.m != plant.m:
        raise ValueError(f"`controller` drives m={form.m} inputs; `plant` has m={plant.m}. Build the controller for "
                         "a model of this plant.")
    if form.measures == "output" and form.p_w != plant.p:
        raise ValueError(f"`controller` reads p={form.p_w} measured outputs; `plant` has p={plant.p} (rows of "
                         "C). Build the controller on a model with the plant's outputs.")


def checked_form(plant: object, controller: AnalyzedLaw | LinearForm) -> LinearForm:
    """The form of `controller`, checked with `plant` (a linear plant with its inputs and outputs)."""
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem; found {type(plant).__name__}. The exact loop "
                        "analysis is for linear plants X' = A X + sum_i b_i U_i(t - D_i).")
    if callable(getattr(controller, "linear_form_at", None)):  # a law that changes with the sample (period.py)
        raise TypeError(f"`controller` ({type(controller).__name__}) is built on a model with delay schedules: its "
                        "law changes from sample to sample, and this analysis needs a constant-delay controller. "
                        "linpred.loop_stability, linpred.mismatch_margin and linpred.stability_map take it (periodic "
                        "schedules); for the others, build the controller on a model with constant delays.")
    form = linear_form_of(controller)
    check_pair(plant, form)
    return form


def _check(plant: object, controller: AnalyzedLaw) -> float:
    """Validated ``(plant, controller)``; the controller's sample period."""
    return checked_form(plant, controller).dt


def reads_outputs(controller: AnalyzedLaw) -> bool:
    """Whether the (checked) controller measures the plant's outputs rather than its state."""
    return linear_form_of(controller).measures == "output"


def make_loop(plant: DelaySystem, controller: AnalyzedLaw | LinearForm) -> LiftedLoop:
    """The lifted loop of a checked pair."""
    return LiftedLoop(plant, controller)


def lifted_loop(plant: DelaySystem, controller: AnalyzedLaw) -> LiftedLoop:
    """The sampled loop of `controller` on `plant` as matrices on the minimal lifted state.

    The lifted state and what the loop matrix says: :ref:`theory-lifted-loop`.

    Parameters
    ----------
    plant : DelaySystem
        The plant, which may differ from the controller's model (matrices
        and delays, fractional in samples included; for an output-feedback
        controller also ``C`` and the sensor delays).
    controller : linear sampled controller
        Anything with ``linear_form()`` (:class:`~linpred.PredictorFeedback`,
        :class:`~linpred.NominalFeedback`, :class:`~linpred.ObserverPredictorFeedback`,
        :func:`~linpred.from_control`'s) with the plant's dimensions; its sample
        period is the loop's (a :class:`~linpred.NominalFeedback` needs one:
        ``NominalFeedback(K, dt=...)``).

    Returns
    -------
    LiftedLoop
        For an output-feedback controller its state adds the controller's
        (an observer's estimate) and the measurements in flight.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> loop = linpred.lifted_loop(sys, ctrl)
    >>> loop.M.shape, loop.lags
    ((4, 4), array([3]))
    """
    return make_loop(plant, checked_form(plant, controller))


def _signals(system: object, n: int, m: int) -> tuple[list[str], list[str]]:
    states = list(getattr(system, "state_labels", None) or [f"x[{i}]" for i in range(n)])
    inputs = list(getattr(system, "input_labels", None) or [f"u[{i}]" for i in range(m)])
    return states, inputs


def closed_loop(plant: DelaySystem, controller: AnalyzedLaw) -> control.StateSpace:
    """The sampled loop as a discrete-time :class:`control.StateSpace`, exact under any mismatch.

    ``z_{k+1} = M z_k + E d_k``, outputs ``[x_k; u_k]``. The state is the
    minimal lifted state of :class:`~linpred.exact.LiftedLoop`: ``x_k`` first, then per
    channel (user's order) its held inputs ``u_{k-1}, ..., u_{k-N_i}``. The
    input ``d_k`` is a load disturbance at the plant input after the delay
    line, ``X' = A X + sum_i b_i (U_i(t - D_i) + d_i(t))``, held over each
    step; the controller does not see it.

    A controller with a state of its own adds it after ``x`` (an observer's
    estimate ``x_hat[i]``, else ``xi[i]``), and an output-feedback one, after
    the held inputs, the measurements in flight of each output
    (``y[j](k-l)``: see :class:`~linpred.exact.LiftedLoop`).

    Parameters
    ----------
    plant : DelaySystem
        The plant (may differ from the model the controller was built on).
    controller : linear sampled controller
        Anything with ``linear_form()`` (for a nominal law:
        ``NominalFeedback(K, dt=...)``, with its period).

    Returns
    -------
    control.StateSpace
        Discrete time (the controller's ``dt``), inputs ``d[i]``, outputs the states then the
        inputs ``u[i]``, states ``x[i]``, the controller's (``xi[i]``, an
        observer's ``x[i]_hat``), ``u[i](k-l)``, then the measurements in flight.

    Examples
    --------
    >>> import numpy as np, control, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> loop = linpred.closed_loop(sys, ctrl)
    >>> loop.nstates, loop.ninputs, loop.noutputs, loop.dt
    (4, 1, 2, 0.1)
    >>> F, G = np.exp(0.1), np.expm1(0.1)
    >>> bool(np.isclose(np.abs(control.poles(loop)).max(), F - 2 * G))  # matched: eig(F + G K)
    True
    """
    import control

    loop = lifted_loop(plant, controller)
    states, inputs = _signals(plant, loop.n, loop.m)
    held = [f"{inputs[j]}(k-{l})" for j in range(loop.m) for l in range(1, loop.lags[j] + 1)]
    flight = [f"{label}(k-{l})" for j, label in enumerate(plant.output_labels[:loop.p])
              for l in range(1, loop.lags[loop.m + j] + 1)]
    names = states + list(loop.form.labels) + held + flight
    return control.ss(loop.M, loop.E, loop.C, np.zeros((loop.n + loop.m, loop.m)), loop.dt,
                      inputs=[f"d[{j}]" for j in range(loop.m)], outputs=states + inputs, states=names)


def controller_statespace(controller: AnalyzedLaw) -> control.StateSpace:
    """The controller alone, ``x_k -> u_k``, as a discrete-time :class:`control.StateSpace`.

    Its state is the input history ``[u_{k-1}; ...; u_{k-L}]`` (lag-major, as
    in the kernel). Its poles are the controller's internal dynamics, the
    recursion ``u_k = Kx x_k + sum_l Kz_l u_{k-l}`` seen from ``x_k``. In the
    loop of :func:`~linpred.closed_loop` they cancel, because the stored history is
    exactly the input the plant receives: matched with the discrete law the
    loop's spectrum is ``eig(F + G K)`` plus zeros whatever these poles are.
    They show up in an implementation whose stored history drifts from the
    applied input (saturation, a loop opened or a sensor frozen, a
    quadrature in place of the exact cell integrals: see
    :ref:`theory-pitfalls`), and poles outside the unit circle then grow. For
    the scalar example there (``a = b = D = 1``, ``K = -2``) they approach
    ``e^{s dt}`` with ``s = 0.0751 +- 4.927i``, just outside the unit
    circle: the law has these internal modes however exactly it is computed.

    An output-feedback controller goes from its measurements ``y_k`` to
    ``u_k``, its state the estimate then the held inputs
    (:meth:`ObserverPredictorFeedback.to_statespace
    <linpred.ObserverPredictorFeedback.to_statespace>`).

    Parameters
    ----------
    controller : linear sampled controller
        Anything with ``linear_form()``; without a realization of its own
        (``to_statespace``) it is realized from its form, state ``[xi_k;
        u_{k-1}; ...]``.

    Returns
    -------
    control.StateSpace
        ``L m`` states, ``n`` inputs ``x[i]``, ``m`` outputs ``u[i]`` (for an
        observer: ``n + L m`` states, ``p`` inputs).

    Examples
    --------
    >>> import numpy as np, control, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> inner = linpred.exact.controller_statespace(ctrl)
    >>> inner.nstates, inner.ninputs, inner.noutputs
    (3, 1, 1)
    """
    form = linear_form_of(controller)
    own = getattr(controller, "to_statespace", None)  # linpred's controllers name their signals
    return own() if callable(own) else form.statespace()
