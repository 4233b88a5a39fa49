"""A linear sampled controller run from its :class:`~linpred.loop.form.LinearForm`, its state in the history.

Per sample, one product gives the input and the next controller state
before the input's own weight:

    [u_k; xi_{k+1} - G_0 u_k] = [[C_xi, D_w, D_r, H_1..], [A_xi, B_w, B_r, G_1..]] @ [xi_k; w_k; r_k; u_{k-1}; ...]

and pushing ``u_k`` into the history adds ``G_0 u_k`` and moves the state
on (:class:`StateHistory`), so the controller itself stays immutable, as
every controller of the :class:`~linpred.loop.Controller` contract.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import real_array
from .form import LinearForm
from .history import InputHistory
from .protocol import SampledController

__all__ = ["FormFeedback", "StateHistory", "as_controller"]


class StateHistory(InputHistory):
    """The held inputs and a controller's state ``xi_k``, advanced by `push`.

    The controller's ``control`` leaves the next state without the weight of
    the input it returns (:meth:`prepare`); :meth:`push` adds ``feed @ u_k``,
    moves the state on and stores the input.

    Parameters
    ----------
    past : array_like, shape (m, L) or (m, traces, L)
        Held inputs before ``t = 0`` in lag order.
    size : int
        Dimension ``q`` of the state.
    feed : numpy.ndarray, shape (q, m), or None
        ``G_0``, the weight of the input just computed (None: zero).
    traces : int, optional
        Number of trajectories (default: from `past`).
    state : array_like, shape (q,) or (q, traces), optional
        ``xi_0`` (default zeros).
    name : str, optional
        What the state is, for the messages.

    Attributes
    ----------
    state : numpy.ndarray, shape (q,) or (q, traces)
        ``xi_k``.
    """

    #: What a push does, for the message of a push without a control first.
    steps = "moves the controller's state with the data of this sample, which control(t, w, history) reads"

    def __init__(self, past: ArrayLike, size: int, feed: NDArray[np.float64] | None, traces: int | None = None,
                 state: ArrayLike | None = None, name: str = "state") -> None:
        past = np.asarray(past, dtype=float)
        if traces is None and past.ndim == 3:
            traces = past.shape[1]
        super().__init__(past.shape[0], past.shape[-1], state_size=size, traces=traces)
        self.fill(past)
        shape = (size,) if traces is None else (size, traces)
        self.state = np.zeros(shape) if state is None else np.broadcast_to(
            real_array(state, name, (size, None) if np.ndim(state) == 2 else (size,),
                       fix=f"One value per entry of the controller's {name} ({size})."), shape).copy()
        self._feed = feed
        self._next: NDArray[np.float64] | None = None

    def prepare(self, upcoming: NDArray[np.float64]) -> None:
        """Leave the next state without the weight of the input being computed (``control`` calls it)."""
        self._next = upcoming

    @property
    def upcoming(self) -> NDArray[np.float64]:
        """The next state as :meth:`prepare` left it, before the weight of the input (a law that clips reads it)."""
        if self._next is None:
            raise ValueError("upcoming is the state control(t, w, history) prepares: call control first.")
        return self._next

    def push(self, u: ArrayLike) -> None:
        """Store ``u_k`` and move the state to the next sample.

        Parameters
        ----------
        u : array_like, shape (m,) or (m, traces)
            The input applied at ``t_k``.
        """
        if self._next is None:
            raise ValueError(f"push() {self.steps}: call control (or step) before each push.")
        upcoming, self._next = self._next, None
        if self._feed is not None:
            upcoming = upcoming + self._feed @ np.asarray(u, dtype=float)
        super().push(u)
        self.state = upcoming

    def __repr__(self) -> str:
        traces = "" if self.traces is None else f", traces={self.traces}"
        return f"{type(self).__name__}(m={self.m}, length={self.length}{traces})"


class FormFeedback(SampledController):
    """A linear sampled controller given by its :class:`~linpred.loop.form.LinearForm`, ready for ``simulate``.

    ``u_k = C_xi xi_k + D_w w_k + D_r r_k + sum_l H_l u_{k-l}`` and
    ``xi_{k+1} = A_xi xi_k + B_w w_k + B_r r_k + sum_l G_l u_{k-l}``, with
    ``w_k`` the state (``measures = "state"``) or the measured outputs
    (``measures = "output"``). Its state ``xi_k`` lives in the history
    (a ``StateHistory``, zero at the start); :func:`~linpred.simulate`
    runs any object with only ``linear_form()`` as this class.
    :func:`~linpred.from_control` builds one from a python-control system.

    Parameters
    ----------
    form : LinearForm
        The controller.

    Attributes
    ----------
    form : LinearForm
    dt : float
    m, history_length : int
    measures : {"state", "output"}
    n or p : int
        ``p_w``: the states it reads, or the outputs.
    p_r : int
        Reference signals it reads (0: none).

    Examples
    --------
    An integrator on the error, ``u_k = xi_k``, ``xi_{k+1} = xi_k + 0.1 (r_k - x_k)``:

    >>> import linpred
    >>> form = linpred.LinearForm.build(0.1, A_xi=[[1.0]], B_w=[[-0.1]], C_xi=[[1.0]], D_w=[[0.0]])
    >>> ctrl = linpred.loop.FormFeedback(form)
    >>> history = ctrl.new_history()
    >>> ctrl.step(0.0, [2.0], history), ctrl.step(0.1, [2.0], history)
    (array([0.]), array([-0.2]))
    """

    #: It takes a batch: ``w`` of shape (p_w, B) and a history with B traces.
    batched = True

    form: LinearForm
    dt: float
    m: int
    history_length: int
    measures: str
    p_r: int
    _maps: NDArray[np.float64]

    def __init__(self, form: LinearForm) -> None:
        if not isinstance(form, LinearForm):
            raise TypeError(f"`form` must be a linpred.LinearForm (LinearForm.build(dt, D_w=..., ...)); found "
                            f"{type(form).__name__}.")
        history = list(form.H[1:]), list(form.G[1:])
        maps = np.vstack([np.hstack([form.C_xi, form.D_w, form.D_r, *history[0]]),
                          np.hstack([form.A_xi, form.B_w, form.B_r, *history[1]])])
        self._set(form=form, dt=form.dt, m=form.m, history_length=form.history_length, measures=form.measures,
                  p_r=form.p_r, _maps=maps)
        self._set(**{"n" if form.measures == "state" else "p": form.p_w})
        maps.flags.writeable = False

    def _configuration(self) -> tuple[Any, ...]:
        """What the controller is made of: its form's matrices (equality and hashing compare it)."""
        form = self.form
        return (form.dt, form.measures, form.labels) + tuple(
            (matrix.shape, matrix.tobytes()) for matrix in (form.A_xi, form.B_w, form.B_r, form.G, form.C_xi,
                                                            form.D_w, form.D_r, form.H))

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, FormFeedback) and type(other) is type(self)
                and self._configuration() == other._configuration())

    def __hash__(self) -> int:
        return hash((type(self).__name__,) + self._configuration())

    def linear_form(self) -> LinearForm:
        """The controller's form: what every exact analysis reads.

        Returns
        -------
        LinearForm
        """
        return self.form

    def load_history(self, past: NDArray[np.float64], *, traces: int | None = None,
                     estimate: ArrayLike | None = None) -> StateHistory:
        """The memory the loop keeps: held inputs `past` (lag order) and the controller's state.

        Parameters
        ----------
        past : numpy.ndarray, shape (m, L') or (m, B, L'), ``L' >= history_length``
            Held inputs before ``t = 0``, ``[..., l - 1]`` is ``u_{-l}``.
        traces : int, optional
            ``B`` for a batch.
        estimate : array_like, shape (q,) or (q, B), optional
            The initial state ``xi_0`` (default zeros).

        Returns
        -------
        StateHistory
        """
        form = self.form
        past = checked_past(past, form.m, form.history_length, traces)
        if estimate is not None:
            estimate = real_array(estimate, "estimate", (form.q, None) if np.ndim(estimate) == 2 else (form.q,),
                                  fix=f"One value per entry of the controller's state xi ({form.q}).")
        return StateHistory(past, form.q, form.G[0] if np.any(form.G[0]) else None, traces, estimate)

    def control(self, t: float, w: ArrayLike, history: StateHistory, r: ArrayLike | None = None) -> NDArray[np.float64]:
        """The input ``u_k``; the next state waits in `history` for the push of ``u_k``.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (the law is time-invariant).
        w : array_like, shape (p_w,) or (p_w, B)
            What it measures: the state ``x_k`` or the outputs ``y_k``.
        history : StateHistory
            From :meth:`new_history` (``simulate`` makes it).
        r : array_like, shape (p_r,) or (p_r, B), optional
            The reference ``r_k`` (default zero).

        Returns
        -------
        numpy.ndarray, shape (m,) or (m, B)
        """
        out = self._maps @ self._data(w, history, r)
        history.prepare(out[self.m:])
        return out[:self.m]

    def _data(self, w: ArrayLike, history: StateHistory, r: ArrayLike | None) -> NDArray[np.float64]:
        """``[xi_k; w_k; r_k; u_{k-1}; ...; u_{k-L}]``, checked: what the form's maps multiply."""
        form = self.form
        if not isinstance(history, StateHistory):
            raise ValueError(f"`history` must be the StateHistory of this controller; found {history!r}. Create it "
                             "with new_history() (simulate does so itself).")
        batch = () if history.traces is None else (history.traces,)
        w = _numbers(w, "w")
        if w.shape != (form.p_w,) + batch:
            what = "state x_k" if form.measures == "state" else "measured outputs y_k"
            raise ValueError(f"`w` must be the {what}, shape {(form.p_w,) + batch}; found shape {w.shape}.")
        if r is None:
            reference = np.zeros((form.p_r,) + batch)
        else:
            reference = _numbers(r, "r")
            if batch and reference.shape == (form.p_r,):  # one reference for every trace
                reference = reference[:, None]
            if reference.shape not in ((), (form.p_r,) + batch, (form.p_r, 1)[:1 + len(batch)]):
                every = f" (or {(form.p_r,)}, one for every trace)" if batch else ""
                raise ValueError(f"`r` must be the reference r_k, shape {(form.p_r,) + batch}{every}; found shape "
                                 f"{reference.shape}.")
            reference = np.broadcast_to(reference, (form.p_r,) + batch)
        return np.concatenate([history.state, w, reference, history.vector()[:form.history_length * form.m]])

    def __repr__(self) -> str:
        return (f"FormFeedback(q={self.form.q}, m={self.m}, measures={self.measures!r}, dt={self.dt:g}, "
                f"history_length={self.history_length})")


def checked_past(past: ArrayLike, m: int, length: int, traces: int | None) -> NDArray[np.float64]:
    """`past` of a controller's ``load_history``: finite, ``(m, L')`` or ``(m, traces, L')``, ``L' >= length``.

    Parameters
    ----------
    past : array_like
        Held inputs in lag order, as the user gave them.
    m, length : int
        The controller's channels and the lags it reads.
    traces : int or None
        ``B`` for a batch.

    Returns
    -------
    numpy.ndarray
    """
    shape = (m, None) if np.ndim(past) != 3 else (m, traces, None)
    past = real_array(past, "past", shape, fix=f"Held inputs in lag order: one row per input channel ({m})"
                      f"{'' if traces is None else f', {traces} traces'}, at least {length} lags.")
    if past.shape[-1] < length:
        raise ValueError(f"`past` must hold at least the {length} lags the controller reads; found {past.shape[-1]}. "
                         f"Give u_(-1), ..., u_(-{length}) per channel.")
    return past


def _numbers(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """`value` as a float array, or a ValueError naming `name` (not NumPy's "could not convert string to float")."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be real numbers; found {type(value).__name__} {value!r:.60}.") from None


def as_controller(controller: Any) -> Any:
    """`controller`, or for an object with only ``linear_form()`` (no ``control``) its :class:`FormFeedback`."""
    if not callable(getattr(controller, "control", None)) and callable(getattr(controller, "linear_form", None)):
        return FormFeedback(controller.linear_form())
    return controller
