"""The linear form runner: a controller that runs its ``LinearForm`` (``linpred.loop.form``) in a loop.

A controller given as a linear form,

    u_k      = C_xi xi_k + D_w w_k + D_r r_k + sum_{l>=1} H_l u_{k-l}
    xi_{k+1} = A_xi xi_k + B_w w_k + B_r r_k + sum_{l>=0} G_l u_{k-l},

runs in :func:`~linpred.simulate` through ``FormController``: its
``control`` evaluates the first line and the input-free part of the second
as one matrix-vector product on ``[xi_k; u_{k-1}; ...; u_{k-L}]`` (plus the
measurement and the reference), and leaves the next state in the history
object (``FormHistory``), which adds ``G_0 u_k`` when the input actually
applied is pushed. The step is read from the form's matrices and from
nowhere else, so that a simulation and an analysis of the form cannot drift
apart. The reference ``r_k`` comes from the controller's ``setpoint``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import real_array, read_only
from ..loop.form import LinearForm
from ..loop.history import InputHistory, initial_history
from ..loop.protocol import SampledController

__all__ = ["FormController", "FormHistory", "setpoint_function"]

Setpoint = Callable[[float], NDArray[np.float64]]


def setpoint_function(setpoint: Any, size: int, name: str = "setpoint") -> Setpoint:
    """`setpoint` (None, a constant, or a callable ``t -> r(t)``) as a checked function ``t -> r_k`` of shape (size,).

    Parameters
    ----------
    setpoint : None, array_like of shape (size,), or callable
        None means zero; a number is accepted for ``size = 1``.
    size : int
        Number of reference signals.
    name : str, optional
        Argument name used in the messages.

    Returns
    -------
    callable
        ``t -> r(t)``, a float array of shape (size,).
    """
    fix = f"Give one reference value per fed-back signal ({size}), or a callable t -> r(t) returning them."
    if setpoint is None:
        zero = read_only(np.zeros(size))
        return lambda t: zero
    if not callable(setpoint):
        value = real_array(setpoint, name, () if np.ndim(setpoint) == 0 and size == 1 else (size,), fix=fix)
        constant = read_only(value.reshape(size))
        return lambda t: constant

    def reference(t: float) -> NDArray[np.float64]:
        value = setpoint(t)
        shape = () if np.ndim(value) == 0 and size == 1 else (size,)
        return real_array(value, f"{name}({t:g})", shape, fix=fix).reshape(size)

    return reference


class FormController(SampledController):
    """A sampled controller that is its linear form: ``control`` and the history's ``push`` run the form's matrices.

    A subclass builds its ``LinearForm`` (``linpred.loop.form``) and calls
    ``_run_form`` in its ``__init__``; this class then supplies the
    :class:`~linpred.Controller` contract (``control``, ``load_history``,
    ``new_history``, ``step``) and ``linear_form``. It takes a batch
    (``w`` of shape (p_w, B)).
    """

    #: It takes a batch: ``w`` (p_w, B) and a history with B traces.
    batched = True

    # Set once by _run_form (the controller is immutable): declared for the type checker.
    dt: float
    m: int
    history_length: int
    measures: str
    _form: LinearForm
    _reference: Setpoint
    _stacked: NDArray[np.float64]
    _from_w: NDArray[np.float64]
    _from_r: NDArray[np.float64]

    def _run_form(self, form: LinearForm, setpoint: Any) -> None:
        """Keep `form` and precompute the step's matrices from it; `setpoint` gives ``r_k``."""
        m, L = form.m, form.history_length
        stacked = np.vstack([np.hstack([form.C_xi] + [form.H[lag] for lag in range(1, L + 1)]),
                             np.hstack([form.A_xi] + [form.G[lag] for lag in range(1, L + 1)])])
        measured = {"p": form.p_w} if form.measures == "output" else {"n": form.p_w}
        self._set(dt=form.dt, m=m, history_length=L, measures=form.measures, _form=form, **measured,
                  _reference=setpoint_function(setpoint, form.p_r),
                  _stacked=read_only(stacked), _from_w=read_only(np.vstack([form.D_w, form.B_w])),
                  _from_r=read_only(np.vstack([form.D_r, form.B_r])))

    def linear_form(self) -> LinearForm:
        """The controller as a ``LinearForm`` (``linpred.loop.form``): what it runs, step by step.

        Returns
        -------
        LinearForm
        """
        return self._form

    def load_history(self, past: NDArray[np.float64], *, traces: int | None = None,
                     estimate: ArrayLike | None = None) -> FormHistory:
        """The memory the loop keeps for this controller: held inputs `past` (lag order) and its state ``xi``.

        Parameters
        ----------
        past : numpy.ndarray, shape (m, L') or (m, B, L'), ``L' >= history_length``
            Held inputs before ``t = 0``, ``[..., l - 1]`` is ``u_{-l}``.
        traces : int, optional
            ``B`` for a batch.
        estimate : None
            Not taken: the controller's state starts at zero.

        Returns
        -------
        FormHistory
        """
        if estimate is not None:
            raise ValueError(f"`initial_estimate` is not taken by {type(self).__name__}: its internal state (models, "
                             "filters, the primary controller) starts at zero. Leave it out.")
        return FormHistory(self, past, traces)

    def new_history(self, u_history: Any = None) -> FormHistory:
        """A ``FormHistory`` for a loop of your own, loaded with `u_history`; the state ``xi`` starts at zero.

        Parameters
        ----------
        u_history : None, array_like or sequence, optional
            Inputs before ``t = 0`` (see :func:`~linpred.simulate`). Default: zeros.

        Returns
        -------
        FormHistory
        """
        return self.load_history(initial_history(u_history, self.m, self.dt, self.history_length))

    def control(self, t: float, w: ArrayLike, history: FormHistory) -> NDArray[np.float64]:
        """The input ``u_k`` for the measurement `w` at `t`; the next internal state waits in `history` for the push.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (the reference is read there).
        w : array_like, shape (p_w,) or (p_w, B)
            What the controller measures: the outputs ``y_k`` or the state ``x_k``.
        history : FormHistory
            Inputs ``u_{k-1}, ...`` and the state ``xi_k``; push ``u_k`` into it next.

        Returns
        -------
        numpy.ndarray, shape (m,) or (m, B)
        """
        if not isinstance(history, FormHistory) or history.controller is not self:
            raise ValueError(f"`history` must be the FormHistory of this controller; found {history!r}. Create it "
                             "with new_history() (simulate does so itself).")
        form = self._form
        w = np.asarray(w, dtype=float)
        shape = (form.p_w,) if history.traces is None else (form.p_w, history.traces)
        if w.shape != shape:
            what = "outputs y_k" if form.measures == "output" else "state x_k"
            raise ValueError(f"`w` must be the measured {what}, shape {shape}; found shape {w.shape}.")
        r = self._reference(t)
        data = history.stacked(history.xi)[:form.q + form.history_length * form.m]
        out = self._stacked @ data + self._from_w @ w
        out += (self._from_r @ r) if history.traces is None else (self._from_r @ r)[:, None]
        history._prepare(out[form.m:])
        return out[:form.m]


class FormHistory(InputHistory):
    """The held inputs and the internal state ``xi_k`` of a ``FormController``, advanced by `push`.

    Attributes
    ----------
    controller : FormController
    xi : numpy.ndarray, shape (q,) or (q, B)
        The controller's state ``xi_k``.
    """

    def __init__(self, controller: FormController, past: ArrayLike, traces: int | None = None) -> None:
        past = np.asarray(past, dtype=float)
        if traces is None and past.ndim == 3:
            traces = past.shape[1]
        q = controller.linear_form().q
        super().__init__(controller.m, past.shape[-1], state_size=q, traces=traces)
        self.fill(past)
        self.controller = controller
        self.xi = np.zeros((q,) if traces is None else (q, traces))
        self._next: NDArray[np.float64] | None = None

    def _prepare(self, upcoming: NDArray[np.float64]) -> None:
        self._next = upcoming

    def push(self, u: ArrayLike) -> None:
        """Store ``u_k`` and move the state on: ``xi_{k+1} = (what control prepared) + G_0 u_k``.

        Parameters
        ----------
        u : array_like, shape (m,) or (m, traces)
            The input applied at ``t_k``.
        """
        if self._next is None:
            raise ValueError("push() moves the controller's state with the measurement of this sample, which "
                             "control(t, w, history) receives: call control (or step) before each push.")
        upcoming, self._next = self._next, None
        super().push(u)
        self.xi = upcoming + self.controller.linear_form().G[0] @ np.asarray(u, dtype=float)

    def __repr__(self) -> str:
        traces = "" if self.traces is None else f", traces={self.traces}"
        return f"FormHistory(m={self.m}, length={self.length}{traces})"
