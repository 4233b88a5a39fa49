"""Sampled controllers for nonlinear plants: predictor feedback and the uncompensated law.

Both compute, at each sample ``t_k``, one input per channel from the
measured state and the held inputs of an :class:`~linpred.loop.InputHistory` (the
buffer type the linear controllers use), in the user's channel order. The
nominal laws are given per channel (a sequence of ``kappa_i(t, x) -> float``)
or as one vector law ``kappa(t, x) -> (m,)``.

Besides the :class:`~linpred.loop.Controller` contract (``control``, checked on
every call), they offer the time loop's calls on plain lists and arrays
(``evaluate``, ``evaluate_batch``, unchecked, and ``check``, the full check
the loop makes once): :meth:`SampledNonlinearPlant.runner
<linpred.nonlinear._plant.SampledNonlinearPlant.runner>` finds them.
"""

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_integer, positive_scalar
from ..loop.history import InputHistory
from ..loop.schedule import Schedule
from . import _batch, _rk4
from ._feedback import Laws, _Feedback, check_laws, read_inputs
from ._model import Law
from .system import NonlinearDelaySystem

__all__ = ["PredictorFeedback", "NominalFeedback"]

#: A piece of the prediction horizon as the loop reads it: ``(y, h, take, ((channel, law), ...), marks)``.
Piece = tuple[float, float, Any, tuple[tuple[int, Law], ...], Any]

class PredictorFeedback(_Feedback):
    """Predictor feedback ``U_i(t_k) = kappa_i(t_k + D_i, P_i(t_k))`` for a nonlinear plant, sampled every `dt`.

    The predictor and its accuracy: :ref:`theory-nonlinear`.

    The predictions come from one integration of the predictor ODE in ``y``
    from the measured state, ``p(0) = X(t_k)``:

        dp/dy = f(t_k + y, p, v),  v_j = U_j(t_k + y - D_j) (held, from the history) while y < D_j,
                                   v_j = kappa_j(t_k + y, p) once y >= D_j,

    and ``P_i = p(D_i)``. Each prediction restarts from the measured state
    and reads only the held inputs; it never uses earlier predictions. The
    integrator is the classical RK4 on the pieces of ``[0, D_max]`` where no
    held input switches (delays need not be multiples of `dt`), `substeps`
    steps per piece, so the prediction error is ``O((dt / substeps)^4)``.
    When the model is the simulated plant, ``P_1(t_k)`` is the state the
    simulation reaches at ``t_k + D_1`` (same pieces, same inputs).

    Parameters
    ----------
    plant : NonlinearDelaySystem
        The model the predictor integrates. With delay schedules
        (``plant.time_varying``) the result is the predictor of
        ``linpred.nonlinear.varying.VaryingPredictorFeedback``.
    kappas : sequence of callable, length m, or callable
        Nominal laws, user's channel order: one ``kappa_i(t, x) -> float`` per
        channel, or one vector law ``kappa(t, x) -> (m,)`` for all of them
        (evaluated once per channel and stage: prefer per-channel laws when
        the law is costly). They may depend on time. ``x`` is passed as a
        list of floats, as to ``f``; in a batch simulation as an array
        (n, B), and a law returns (B,) (a vector law (m, B)); see
        :class:`NonlinearDelaySystem` for the fallback.
    dt : float
        Sample period; the inputs are held between samples.
    substeps : int, optional
        RK4 steps per piece of the horizon (default 1).

    Attributes
    ----------
    model : NonlinearDelaySystem
        The model the predictor integrates (the `plant` argument).
    kappas : tuple of callable or callable
        The laws as given.
    laws : tuple of callable
        One law per channel (for a vector law, ``kappa(t, x)[i]``).
    dt : float
    substeps : int
    history_length : int
        Number of held samples read, ``max_i ceil(D_i / dt)``.

    Examples
    --------
    >>> import numpy as np
    >>> from linpred.nonlinear import NonlinearDelaySystem, PredictorFeedback
    >>> plant = NonlinearDelaySystem(lambda t, x, u: [x[0] ** 2 + u[0]], 1, [0.1])  # x' = x^2 + U(t - 0.1)
    >>> ctrl = PredictorFeedback(plant, [lambda t, x: -x[0] ** 2 - x[0]], dt=0.05)
    >>> history = ctrl.new_history()           # zero inputs before t = 0
    >>> P = ctrl.predict(0.0, [0.5], history)   # the plant coasts: x(0.1) = 0.5 / (1 - 0.05)
    >>> bool(np.isclose(P[0, 0], 0.5 / 0.95))
    True
    >>> ctrl.control(0.0, [0.5], history).round(6)   # kappa(0.1, P)
    array([-0.803324])
    """

    predicts = True
    # Set once by _set in __init__ (immutable afterwards).
    model: NonlinearDelaySystem
    dt: float
    n: int
    substeps: int
    final: tuple[int, ...]
    horizon: tuple[Piece, ...]
    batch_horizon: tuple[Piece, ...]
    ahead: tuple[tuple[Law, float], ...]

    def __new__(cls, plant: Any = None, *args: Any, **kwargs: Any) -> Any:
        if isinstance(plant, NonlinearDelaySystem) and plant.time_varying:  # delay schedules: see varying.py
            from .varying import VaryingPredictorFeedback

            return VaryingPredictorFeedback(plant, *args, **kwargs)
        return super().__new__(cls)

    def __init__(self, plant: NonlinearDelaySystem, kappas: Laws, dt: float, *, substeps: int = 1) -> None:
        if not isinstance(plant, NonlinearDelaySystem):
            raise TypeError(f"`plant` must be a linpred.nonlinear.NonlinearDelaySystem; found "
                            f"{type(plant).__name__}. For a linear plant use linpred.PredictorFeedback.")
        given, laws, vector = check_laws(kappas, plant.m)
        dt = positive_scalar(dt, "dt")
        schedule = Schedule(plant.delays, dt)
        super().__init__(given, laws, vector, dt, schedule.history_length, plant.n)
        pieces, final = schedule.horizon_pieces()
        self._set(model=plant, substeps=positive_integer(substeps, "substeps"), final=tuple(final),
                  horizon=tuple((y, h, take, tuple((j, laws[j]) for j in law_channels), marks)
                                for y, h, take, law_channels, marks in pieces),
                  ahead=tuple(zip(laws, plant.delays.tolist())))
        self._set(batch_horizon=tuple((y, h, np.array(take), laws_, marks)
                                      for y, h, take, laws_, marks in self.horizon))

    def check(self, t: float, x: list[float], held: list[float]) -> None:
        """Check ``f`` and the laws in full at ``(t, x)`` with the held inputs `held`; raise naming the culprit.

        Parameters
        ----------
        t : float
        x : list of float
        held : list of float
            ``[u_k; u_{k-1}; ...]`` (entry ``l m + j`` is ``u_{k-l}[j]``; the
            ``u_k`` entries are not read).
        """
        laws = self._check_laws(t, x)
        take = self.horizon[0][2] if self.horizon else tuple(range(self.m))
        self.model.rhs(t, x, [laws[j] if index == j else held[index] for j, index in enumerate(take)])

    def evaluate(self, t: float, x: list[float], held: list[float]) -> tuple[list[float], list[list[float]]]:
        """Inputs and predictions from plain lists: the time loop's call (arguments and outputs are not checked).

        Parameters
        ----------
        t : float
        x : list of float
        held : list of float
            As in :meth:`check`.

        Returns
        -------
        u : list of float, length m
        P : list of list of float
            ``P[i]`` is the prediction of channel ``i``.
        """
        f, steps = self.model.f, self.substeps
        predictions: list[Any] = [None] * self.m  # every channel's entry is set below
        p = x
        for y, h, take, laws, marks in self.horizon:
            for j in marks:
                predictions[j] = p
            u = [held[index] for index in take]
            p = _rk4.with_laws(f, t + y, p, u, laws, h, steps) if laws else _rk4.held(f, t + y, p, u, h, steps)
        for j in self.final:
            predictions[j] = p
        return read_inputs([kappa(t + D, P) for (kappa, D), P in zip(self.ahead, predictions)],
                           [t + D for _, D in self.ahead]), predictions

    def evaluate_batch(self, t: float, x: NDArray[np.float64],
                       held: NDArray[np.float64]) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
        """:meth:`evaluate` on a batch: the batched loop's call (unchecked).

        Parameters
        ----------
        t : float
        x : numpy.ndarray, shape (n, B)
        held : numpy.ndarray, shape (entries, B)
            ``[u_k; u_{k-1}; ...]`` per trace, as in :meth:`check`.

        Returns
        -------
        u : numpy.ndarray, shape (m, B)
        P : list of numpy.ndarray
            ``P[i]`` (n, B) is the prediction of channel ``i``.
        """
        f, steps = self.model.f, self.substeps
        predictions: list[Any] = [None] * self.m  # every channel's entry is set below
        p = x
        for y, h, take, laws, marks in self.batch_horizon:
            for j in marks:
                predictions[j] = p
            u = held[take]
            p = _batch.with_laws(f, t + y, p, u, laws, h, steps) if laws else _batch.held(f, t + y, p, u, h, steps)
        for j in self.final:
            predictions[j] = p
        return np.array([kappa(t + D, P) for (kappa, D), P in zip(self.ahead, predictions)]), predictions

    def predict(self, t: float, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """Predictions ``P_i(t_k)`` of the state ``D_i`` ahead, shape (m, n), user's channel order.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : array_like, shape (n,)
            Measured state.
        history : InputHistory
            Held inputs ``u_{k-1}, u_{k-2}, ...``.

        Returns
        -------
        numpy.ndarray, shape (m, n)
        """
        return np.array(self.evaluate(*self._held(t, x, history))[1])

    def __repr__(self) -> str:
        return f"PredictorFeedback({self.model!r}, dt={self.dt:g}, substeps={self.substeps})"


class NominalFeedback(_Feedback):
    """The uncompensated law ``U_i(t_k) = kappa_i(t_k, X(t_k))``: the nominal laws applied as if there were no delay.

    Parameters
    ----------
    kappas : sequence of callable, or callable
        Nominal laws ``kappa_i(t, x) -> float``, one per input channel, or
        one vector law ``kappa(t, x) -> (m,)`` (then give `m`); in a batch
        simulation ``x`` is an array (n, B) and a law returns (B,) (a vector
        law (m, B)).
    dt : float, optional
        Sample period; :func:`~linpred.simulate` needs it when this is None.
    m : int, optional
        Number of channels of a vector law (checked against a list's length).

    Examples
    --------
    >>> from linpred.nonlinear import NominalFeedback
    >>> ctrl = NominalFeedback([lambda t, x: -x[0], lambda t, x: t * x[1]])
    >>> ctrl.control(2.0, [1.0, 3.0], ctrl.new_history())
    array([-1.,  6.])
    >>> NominalFeedback(lambda t, x: [-x[0], t * x[1]], m=2).control(2.0, [1.0, 3.0], ctrl.new_history())
    array([-1.,  6.])
    """

    def __init__(self, kappas: Laws, *, dt: float | None = None, m: int | None = None) -> None:
        given, laws, vector = check_laws(kappas, None if m is None else positive_integer(m, "m"))
        super().__init__(given, laws, vector, None if dt is None else positive_scalar(dt, "dt"), 0, None)

    def check(self, t: float, x: list[float], held: list[float]) -> None:
        """Check the laws in full at ``(t, x)``; raise naming the culprit (`held` is not read).

        Parameters
        ----------
        t : float
        x : list of float
        held : list of float
        """
        self._check_laws(t, x)

    def evaluate(self, t: float, x: list[float], held: list[float]) -> tuple[list[float], None]:
        """Inputs from plain lists (the time loop's call, unchecked); returns ``(u, None)``.

        Parameters
        ----------
        t : float
        x : list of float
        held : list of float
            Not read: the law has no memory.

        Returns
        -------
        u : list of float
        None
        """
        values = self.vector_law(t, x) if self.vector_law is not None else [kappa(t, x) for kappa in self.laws]
        return read_inputs(values, [t] * self.m), None

    def evaluate_batch(self, t: float, x: NDArray[np.float64],
                       held: NDArray[np.float64]) -> tuple[NDArray[np.float64], None]:
        """:meth:`evaluate` on a batch (unchecked).

        Parameters
        ----------
        t : float
        x : numpy.ndarray, shape (n, B)
        held : numpy.ndarray
            Not read.

        Returns
        -------
        u : numpy.ndarray, shape (m, B)
        None
        """
        if self.vector_law is not None:
            return np.asarray(self.vector_law(t, x), dtype=float), None
        return np.array([kappa(t, x) for kappa in self.laws]), None

    def __repr__(self) -> str:
        return f"NominalFeedback(m={self.m}" + ("" if self.dt is None else f", dt={self.dt:g}") + ")"
