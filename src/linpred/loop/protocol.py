"""The contract between :func:`~linpred.simulate` and a controller, and what linpred's own controllers share.

The least a controller is: an object with ``dt``, ``m``, ``history_length``
and ``control(t, x, history) -> u``. :func:`~linpred.simulate` calls
``control`` at every sample, holds its output for one period and pushes it
into the history, whatever the controller's class; linpred's controllers
implement the same contract and add optional members that the loop finds by
name (never by type): ``n``, ``predicts`` and ``predict``, ``p_r`` (a
reference), ``load_history``, ``evaluate`` (a nonlinear law on plain lists).

A controller that tracks a reference declares ``p_r``, the number of
reference signals it reads: :func:`~linpred.simulate` then calls
``control(t, x, history, r)`` with ``r_k`` (shape (p_r,)) when it is given a
``reference`` (and ``predict(t, x, history, r)`` when it predicts); a
controller without ``p_r`` (or with ``p_r = 0``) is always called with three
arguments, as before. A linear controller may also give
its :class:`~linpred.loop.form.LinearForm` (``linear_form()``): every
exact analysis reads it, and ``simulate`` runs an object that has only that
method as a :class:`~linpred.loop.FormFeedback`.

An output-feedback controller declares ``measures = "output"`` and ``p``,
the number of outputs it reads: the loop then hands it the plant's measured
outputs ``y_k`` in place of the state. Whatever it must remember besides its
past inputs (an observer's estimate) lives in the history object, not in
the controller (which stays immutable): the loop asks the controller for
that object with ``load_history(past, traces=None, estimate=None)`` when it
has one, pushes each input into it, and reads ``estimate(t, y, history)``
(the controller's estimate of ``x(t_k)``) when present.
"""

import numbers
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_scalar, shown
from .history import InputHistory, initial_history

__all__ = ["Controller", "SampledController", "check_controller", "measures_outputs", "sample_period", "history_for"]

#: What a controller reads: ``measures = "state"`` (the default) or ``"output"``.
MEASURES = ("state", "output")

#: The members every controller must have, and what each is.
REQUIRED = {
    "dt": "the sample period (a float > 0, or None for a memoryless law that runs at any period)",
    "m": "the number of input channels it drives (an int >= 1)",
    "history_length": "the number of past held inputs it reads (an int >= 0)",
    "control": "a method control(t, x, history) -> u of shape (m,)",
}


@runtime_checkable
class Controller(Protocol):
    """A sampled controller: at each sample ``t_k`` it maps the measured state and its held inputs to ``u_k``.

    Any object with these four members is a controller, with no base class
    to inherit: :func:`~linpred.simulate` runs it on linear and nonlinear
    plants, one trajectory or a batch (traces one by one unless it declares
    ``batched = True``). ``history.lag(l)`` is ``u_{k-l}``, the input it
    returned ``l`` samples ago (before ``t = 0``: the ``u_history`` of the
    simulation)::

        class Damping:                      # u_k = -2 x_k, every 0.01 s
            dt, m, history_length = 0.01, 1, 0

            def control(self, t, x, history):
                return -2.0 * x

    linpred's controllers (:class:`~linpred.PredictorFeedback`,
    :class:`~linpred.NominalFeedback` and their :mod:`linpred.nonlinear`
    versions) implement the same contract, and add optional members the loop
    uses when present: ``n`` (the number of states it reads, checked against
    the plant), ``predicts`` with ``predict(t, x, history) -> (m, n)``
    (recorded as ``run.predictions``; ``(m, len(prediction_labels))`` when
    it names what it predicts, as :class:`~linpred.TrackingFeedback` the
    state and its integrators), ``linear_form()`` (the
    :class:`~linpred.loop.form.LinearForm` every exact analysis reads),
    ``step(t, x, history)`` and ``new_history()`` for a loop of your own.

    A controller that tracks a reference declares ``p_r`` (the number of
    reference signals): with ``simulate(..., reference=r)`` its
    ``control(t, x, history, r)`` receives ``r_k`` of shape (p_r,), and so
    does its ``predict(t, x, history, r)``.

    A controller that reads the measured outputs instead of the state says
    so with ``measures = "output"`` and ``p`` (the number of outputs): its
    ``control(t, y, history)`` then receives ``y_k`` of shape (p,), computed
    by the plant from its ``C`` and sensor delays (plus the simulation's
    ``measurement_noise``). Its memory beyond the past inputs (an
    observer's estimate) belongs in the history object it creates with
    ``load_history(past, traces=None, estimate=None)`` (an
    :class:`~linpred.loop.InputHistory`, or a subclass that also advances that
    memory when an input is pushed); ``estimate(t, y, history)`` is
    recorded as ``run.estimates``. See
    :class:`~linpred.ObserverPredictorFeedback`.

    Attributes
    ----------
    dt : float or None
        Sample period; None for a memoryless law that runs at any period
        (then :func:`~linpred.simulate` needs ``dt=``).
    m : int
        Number of input channels it drives.
    history_length : int
        Number of past held inputs it reads, ``L`` (``history.lag(l)`` for
        ``1 <= l <= L``).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> class Damping:
    ...     dt, m, history_length = 0.1, 1, 0
    ...     def control(self, t, x, history):
    ...         return -2.0 * np.asarray(x)
    >>> isinstance(Damping(), linpred.loop.Controller)
    True
    >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    >>> run = linpred.simulate(plant, Damping(), [1.0], T=1.0)
    >>> bool(np.allclose(run.u, -2 * run.x))
    True
    """

    dt: float | None
    m: int
    history_length: int

    def control(self, t: float, x: NDArray[np.float64], history: InputHistory) -> ArrayLike:  # pragma: no cover
        """The input ``u_k`` at time `t` for the measured state `x` and the held inputs in `history`.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : numpy.ndarray, shape (n,)
            Measured state (a copy: the controller may keep it).
        history : InputHistory
            Held inputs; ``history.lag(l)`` is ``u_{k-l}``.

        Returns
        -------
        array_like, shape (m,)
            A number for ``m = 1`` is accepted too.
        """


def check_controller(controller: Any, name: str = "controller") -> None:
    """Raise a clear error unless `controller` has the members of the :class:`Controller` contract.

    Parameters
    ----------
    controller : object
        The object to check.
    name : str, optional
        Argument name used in the messages.

    Raises
    ------
    TypeError
        A member is missing, or is of the wrong kind.
    ValueError
        ``m`` is below 1, ``history_length`` below 0, or ``dt`` not a positive number.
    """
    missing = [member for member in REQUIRED if not hasattr(controller, member)]
    if missing:
        found = ", ".join(f"`{member}`" for member in missing)
        detail = f" ({REQUIRED[missing[0]]})" if len(missing) == 1 else ""
        raise TypeError(f"`{name}` must be a controller: an object with `dt`, `m`, `history_length` and a method "
                        "`control(t, x, history) -> u` (see linpred.loop.Controller); found "
                        f"{type(controller).__name__}, "
                        f"which has no {found}{detail}.")
    if not callable(controller.control):
        raise TypeError(f"`{name}.control` must be a method control(t, x, history) -> u; found "
                        f"{type(controller.control).__name__}.")
    for member, least in (("m", 1), ("history_length", 0)):
        value = getattr(controller, member)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
            raise TypeError(f"`{name}.{member}` must be {REQUIRED[member]}; found {shown(value)} of type "
                            f"{type(value).__name__}.")
        if value < least:
            raise ValueError(f"`{name}.{member}` must be {REQUIRED[member]}; found {value}.")
    if controller.dt is not None:
        positive_scalar(controller.dt, f"{name}.dt")
    measures = getattr(controller, "measures", "state")
    if not isinstance(measures, str) or measures not in MEASURES:
        raise ValueError(f"`{name}.measures` must be one of {MEASURES} (what its control(t, ., history) reads); "
                         f"found {shown(measures)}.")
    p_r = getattr(controller, "p_r", 0)
    if isinstance(p_r, (bool, np.bool_)) or not isinstance(p_r, numbers.Integral) or p_r < 0:
        raise TypeError(f"`{name}.p_r` must be the number of reference signals it reads (an int >= 0); found "
                        f"{shown(p_r)}.")
    if measures == "output":
        p = getattr(controller, "p", None)
        if isinstance(p, (bool, np.bool_)) or not isinstance(p, numbers.Integral) or p < 1:
            raise TypeError(f"`{name}` reads measured outputs (measures = 'output'), so it needs `p`, the number of "
                            f"outputs it reads (an int >= 1); found {shown(p)}.")


def measures_outputs(controller: Any) -> bool:
    """Whether `controller` reads the measured outputs (``measures = "output"``) rather than the state."""
    return getattr(controller, "measures", "state") == "output"


def sample_period(dt: float | None, controller: Any) -> float:
    """`dt` checked against the controller's own sample period; the controller's when `dt` is None.

    Parameters
    ----------
    dt : float or None
        The sample period asked for.
    controller : Controller
        The controller.

    Returns
    -------
    float
    """
    if dt is None:
        if controller.dt is None:
            raise ValueError(f"`dt` is needed: the controller {controller!r} has no sample period of its own. "
                             "Pass dt=..., or build the controller with one.")
        return positive_scalar(controller.dt, "controller.dt")
    dt = positive_scalar(dt, "dt")
    if controller.dt is not None and not np.isclose(controller.dt, dt, rtol=1e-12, atol=0):
        raise ValueError(f"`controller` samples every dt={controller.dt:g} but `dt`={dt:g}. "
                         "Use the controller's own sample period (leave `dt` out).")
    return dt


def history_for(controller: Any, past: NDArray[np.float64], traces: int | None = None,
                estimate: NDArray[np.float64] | None = None) -> InputHistory:
    """The buffer the loop keeps for `controller`, loaded with the held inputs `past` (lag order).

    A controller with ``load_history`` creates it (an output-feedback
    controller keeps its estimate there; a linear law that reads
    ``[x_k; u_{k-1}; ...]`` as one vector keeps the state slot in front of
    the window, :meth:`InputHistory.stacked`, so that a step copies nothing).

    Parameters
    ----------
    controller : Controller
    past : numpy.ndarray, shape (m, L) or (m, B, L)
    traces : int, optional
        ``B`` for a batch run at once (a 2-D `past` is then shared by the traces).
    estimate : numpy.ndarray, optional
        The initial estimate of the plant's state, for a controller that
        estimates it (passed on to ``load_history``).

    Returns
    -------
    InputHistory
    """
    load = getattr(controller, "load_history", None)
    if load is not None:
        return load(past, traces=traces, estimate=estimate)
    return InputHistory.from_samples(past, traces=traces)


class SampledController:
    """What linpred's own controllers share: they are immutable, and have ``new_history`` and ``step``.

    A subclass sets its attributes in ``__init__`` with :meth:`_set`; after
    that every assignment raises, so that a built controller is fixed
    configuration plus the kernels precomputed from it (a kernel that no
    longer matches its gain cannot arise). Equality and hashing are by
    identity.
    """

    # Declared for the methods below; every subclass sets the first three in __init__ and defines `control`
    # (its own signature: an output-feedback law reads y and its own history type).
    dt: float | None
    m: int
    history_length: int
    control: Callable[..., NDArray[np.float64]]

    def _set(self, **values: Any) -> None:
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable: `{name}` cannot be set on a built controller "
                             "(its kernels were computed from its configuration). Build a new one instead.")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable: `{name}` cannot be deleted.")

    def new_history(self, u_history: Any = None) -> InputHistory:
        """An :class:`~linpred.loop.InputHistory` sized for this controller, loaded with `u_history`.

        Parameters
        ----------
        u_history : None, array_like or sequence, optional
            Inputs before ``t = 0``: an ``(m, L)`` array in lag order, or per
            channel a constant or a callable ``theta -> U_i(theta)`` (see
            :func:`~linpred.simulate`). Default: zeros.

        Returns
        -------
        InputHistory
            ``history_length`` past samples.

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.3])
        >>> ctrl = linpred.PredictorFeedback(sys, [[-1.0]], dt=0.1)
        >>> ctrl.new_history([2.0]).window()
        array([[2., 2., 2.]])
        """
        dt = getattr(self, "dt", None)
        return history_for(self, initial_history(u_history, self.m, dt if dt is not None else 1.0,
                                                 self.history_length))

    def step(self, t: float, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """One sample of a loop of your own: compute ``u_k`` with ``control``, push it into `history`, return it.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : array_like, shape (n,)
            Measured state ``x_k``.
        history : InputHistory
            Held inputs ``u_{k-1}, ...`` (see :meth:`new_history`); updated in place.

        Returns
        -------
        numpy.ndarray, shape (m,)

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
        >>> ctrl = linpred.PredictorFeedback(sys, [[-1.0]], dt=0.1)
        >>> history = ctrl.new_history()
        >>> ctrl.step(0.0, [1.0], history)
        array([-1.])
        >>> history.lag(1)
        array([-1.])
        """
        u = self.control(t, x, history)
        history.push(u)
        return u
