"""Nonlinear plants with known time-varying input delays: RK4 between switch instants, and their predictor.

The plant step and the prediction horizon are cut where a delayed input
switches (:func:`~linpred.loop.delay_schedule.step_plan`,
:func:`~linpred.loop.delay_schedule.horizon_events`); on each piece every
input is constant and the classical RK4 scheme integrates it, `substeps`
steps per piece, as for constant delays.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_integer, positive_scalar
from ..loop.delay_schedule import Arrivals, DelaySchedule, horizon_events, period_samples, step_plan
from . import _rk4
from ._plant import SampledNonlinearPlant
from ._feedback import Laws, _Feedback, check_laws, read_inputs

if TYPE_CHECKING:  # system.py builds this module's plant: the plant is read through its protocol
    from ._model import NonlinearModel

__all__ = ["VaryingSampledNonlinearPlant", "VaryingPredictorFeedback"]


def _arrivals(plant: Any, dt: float) -> tuple[tuple[DelaySchedule, ...], list[Arrivals], int | None]:
    schedules = plant.schedules
    assert schedules is not None, "a plant with delay schedules"
    phases = period_samples(schedules, dt)
    return tuple(schedules), [Arrivals(s, dt) for s in schedules], phases


class VaryingSampledNonlinearPlant(SampledNonlinearPlant):
    """One RK4 step of ``X' = f(t, X, U(t - D(t)) + d)`` over ``[t_k, t_{k+1}]``, cut at every switch instant.

    What :meth:`NonlinearDelaySystem.sampled <linpred.nonlinear.NonlinearDelaySystem.sampled>`
    returns for a plant with delay schedules. The pieces of each step are
    computed once (per phase for periodic schedules), the aperiodic
    schedules checked on the step first.

    Parameters
    ----------
    plant : NonlinearDelaySystem
        With delay schedules.
    dt : float
        Sample period.
    substeps : int
        RK4 steps per piece.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.nonlinear import NonlinearDelaySystem
    >>> D = linpred.PeriodicDelay(lambda t: 0.15 + 0.05 * np.sin(2 * np.pi * t), 1.0)
    >>> plant = NonlinearDelaySystem(lambda t, x, u: [u[0]], 1, [D]).sampled(0.1)
    >>> plant.history_length
    2
    """

    def __init__(self, plant: NonlinearModel, dt: float, substeps: int) -> None:
        self.plant, self.dt, self.substeps = plant, float(dt), substeps
        self.schedules, self.arrivals, self.phases = _arrivals(plant, self.dt)
        self._plans: dict[int, list[tuple[float, float, tuple[int, ...]]]] = {}
        if self.phases is None:
            self.history_length = max(math.ceil(s.bound / self.dt) + 1 for s in self.schedules)
        else:
            for p in range(self.phases):
                self._plans[p] = step_plan(self.arrivals, p, self.dt)
            self.history_length = max(max(lags) for plan in self._plans.values() for _, _, lags in plan)
        self.n, self.m = plant.n, plant.m
        self.estimate = _rk4.ErrorEstimate()
        self._taken = 0

    def advance(self, t: float, x: NDArray[np.float64], held: NDArray[np.float64],
                d: ArrayLike | None = None) -> NDArray[np.float64]:
        k = int(round(t / self.dt))
        key = k if self.phases is None else k % self.phases
        plan = self._plans.get(key)
        if plan is None:
            for s in self.schedules:
                if s.period is None:
                    s.check(k * self.dt, (k + 1) * self.dt)
            plan = self._plans[key] = step_plan(self.arrivals, k, self.dt)
        m = self.m
        self.pieces = [(start, stop - start, tuple(lag * m + j for j, lag in enumerate(lags)))
                       for start, stop, lags in plan]
        return super().advance(t, x, held, d)

    def runner(self, controller: Any) -> None:
        """No list-based loop: :func:`~linpred.simulate` runs ``control`` and :meth:`advance` (returns None).

        Parameters
        ----------
        controller : Controller
        """
        return None

    def __repr__(self) -> str:
        return f"VaryingSampledNonlinearPlant(n={self.n}, m={self.m}, dt={self.dt:g}, substeps={self.substeps})"


class VaryingPredictorFeedback(_Feedback):
    """Predictor feedback for known time-varying delays: ``U_i(t_k) = kappa_i(phi_i(t_k), P_i(t_k))``.

    What :class:`linpred.nonlinear.PredictorFeedback` builds on a model with
    delay schedules. ``P_i(t_k)`` approximates ``X(phi_i(t_k))``, the state
    when channel ``i``'s input decided now takes effect: one integration of
    ``dp/dtheta = f(theta, p, v)`` from ``p(t_k) = X(t_k)`` up to the last
    horizon ``max_i phi_i(t_k)``, with channel ``j``'s input ``v_j`` the held
    sample acting then (``u_l``, ``l < k``, switching at ``phi_j(t_l)``) and,
    from ``phi_j(t_k)`` on, the samples its law will decide:
    ``kappa_j(phi_j(t_l), p(phi_j(t_l)))`` held from ``phi_j(t_l)`` (the
    input the sampled plant receives). RK4 on the pieces between switch
    instants, `substeps` steps per piece: the prediction error is
    ``O(h^4)``.

    Parameters
    ----------
    plant : NonlinearDelaySystem
        The model, with delay schedules.
    kappas : sequence of callable, length m, or callable
        Nominal laws ``kappa_i(t, x) -> float`` (as for constant delays).
    dt : float
        Sample period.
    substeps : int, optional
        RK4 steps per piece (default 1).

    Attributes
    ----------
    model : NonlinearDelaySystem
    dt : float
    substeps : int
    phases : int or None
        Samples per period of periodic schedules (the horizon's events are
        computed once per phase), else None (once per sample).
    history_length : int

    Examples
    --------
    >>> import numpy as np, linpred
    >>> from linpred.nonlinear import NonlinearDelaySystem, PredictorFeedback
    >>> D = linpred.PeriodicDelay(lambda t: 0.1 + 0.05 * np.sin(2 * np.pi * t), 1.0)
    >>> plant = NonlinearDelaySystem(lambda t, x, u: [x[0] ** 2 + u[0]], 1, [D])
    >>> ctrl = PredictorFeedback(plant, [lambda t, x: -x[0] ** 2 - x[0]], dt=0.05)
    >>> type(ctrl).__name__, ctrl.phases
    ('VaryingPredictorFeedback', 20)
    >>> P = ctrl.predict(0.0, [0.5], ctrl.new_history())   # x' = x^2 coasting to T = phi(0)
    >>> T = D.phi(0.0)
    >>> bool(np.isclose(P[0, 0], 0.5 / (1 - 0.5 * T), rtol=1e-6))
    True
    """

    predicts = True
    batched = False
    # Set once by _set in __init__ (immutable afterwards).
    model: NonlinearModel
    dt: float
    n: int
    substeps: int
    phases: int | None
    _arrivals: list[Arrivals]
    _plans: dict[int, list[tuple[float, int, int, int]]]

    def __init__(self, plant: NonlinearModel, kappas: Laws, dt: float, *, substeps: int = 1) -> None:
        given, laws, vector = check_laws(kappas, plant.m)
        dt = positive_scalar(dt, "dt")
        schedules, arrivals, phases = _arrivals(plant, dt)
        if phases is None:
            length = max(math.ceil(s.bound / dt) + 1 for s in schedules)
        else:
            length = max(max(k - a.acting(k * dt) for a in arrivals) for k in range(phases))
        super().__init__(given, laws, vector, dt, length, plant.n)
        self._set(model=plant, substeps=positive_integer(substeps, "substeps"), phases=phases, _arrivals=arrivals,
                  _plans={})

    def _plan(self, k: int) -> list[tuple[float, int, int, int]]:
        """The horizon's events at sample `k` as ``(offset from t_k, kind, channel, lag)`` (lag <= 0: a law)."""
        key = k if self.phases is None else k % self.phases
        plan = self._plans.get(key)
        if plan is None:
            t0 = key * self.dt
            if self.phases is None:
                for s, a in zip(self.model.schedules or (), self._arrivals):
                    if s.period is None:
                        s.check(t0, a.instant(key) + self.dt)
            plan = self._plans[key] = [(time - t0, kind, j, key - l)
                                       for time, kind, j, l in horizon_events(self._arrivals, key, self.dt)]
        return plan

    def check(self, t: float, x: list[float], held: list[float]) -> None:
        """Check ``f`` and the laws in full at ``(t, x)`` with the held inputs `held`; raise naming the culprit.

        Parameters
        ----------
        t : float
        x : list of float
        held : list of float
            ``[u_k; u_{k-1}; ...]`` (entry ``l m + j`` is ``u_{k-l}[j]``).
        """
        laws = self._check_laws(t, x)
        lags = {j: lag for offset, kind, j, lag in self._plan(int(round(t / self.dt))) if offset == 0 and not kind}
        self.model.rhs(t, x, [laws[j] if lags[j] <= 0 else held[lags[j] * self.m + j] for j in range(self.m)])

    def evaluate(self, t: float, x: list[float], held: list[float]) -> tuple[list[float], list[list[float]]]:
        """Inputs and predictions from plain lists (arguments and outputs are not checked).

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : list of float
        held : list of float
            As in :meth:`check`.

        Returns
        -------
        u : list of float, length m
        P : list of list of float
            ``P[i]`` is the prediction of channel ``i``, at ``phi_i(t_k)``.
        """
        f, steps, m = self.model.f, self.substeps, self.m
        predictions: list[Any] = [None] * m
        horizons = [0.0] * m
        v = [0.0] * m
        p, before = x, 0.0
        for offset, kind, j, lag in self._plan(int(round(t / self.dt))):
            if offset > before:
                p = _rk4.held(f, t + before, p, v, offset - before, steps)
                before = offset
            if kind:
                predictions[j], horizons[j] = p, t + offset
            else:
                v = v[:]  # f may keep the list it is given
                # a held sample, or the one this channel's law decides at its arrival instant, held from there
                v[j] = held[lag * m + j] if lag > 0 else float(self.laws[j](t + offset, p))
        return read_inputs([kappa(T, P) for kappa, T, P in zip(self.laws, horizons, predictions)],
                           horizons), predictions

    def predict(self, t: float, x: ArrayLike, history: Any) -> NDArray[np.float64]:
        """Predictions ``P_i(t_k)`` of the state at ``phi_i(t_k)``, shape (m, n), user's channel order.

        Parameters
        ----------
        t : float
            Sample time ``t_k``.
        x : array_like, shape (n,)
        history : InputHistory
            Held inputs ``u_{k-1}, u_{k-2}, ...``.

        Returns
        -------
        numpy.ndarray, shape (m, n)
        """
        return np.array(self.evaluate(*self._held(t, x, history))[1])

    def __repr__(self) -> str:
        return f"VaryingPredictorFeedback({self.model!r}, dt={self.dt:g}, substeps={self.substeps})"
