"""The sampled predictor loop as one finite-dimensional linear system, exact under any mismatch.

A linear controller ``u_k = kernel @ [x_k; u_{k-1}; ...; u_{k-L}]`` built on
a model drives a plant integrated exactly over each step,
``x_{k+1} = F x_k + sum_l lag_matrices[l] u_{k-l} + G d_k`` (fractional plant
delays split over two lags, ``d_k`` a load disturbance held per sample).
Both are linear, so with the lifted state

    z_k = [x_k; u_{k-1}[0], ..., u_{k-N_0}[0]; u_{k-1}[1], ..., u_{k-N_1}[1]; ...]

(channel-major: first ``x_k``, then for each channel in the user's order its
held inputs, newest first) the loop is ``z_{k+1} = M z_k + E d_k``. Channel
``i`` keeps ``N_i = max(ceil(D_i / dt), L_i)`` past inputs, ``D_i`` the
plant's delay and ``L_i`` the deepest lag the controller reads for that
channel: exactly the cells of its delay window plus what the controller
needs, and no more (:ref:`theory-lifted-loop`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, Union, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..linear.controllers import kernel_statespace
from ..linear.plant import SampledPlant
from ..loop.history import Layout
from ..loop.schedule import Schedule
from ..linear.system import DelaySystem
from .observer_loop import ObserverLoop

if TYPE_CHECKING:
    import control
    from typing_extensions import TypeIs

    from ..linear.observer import ObserverPredictorFeedback

__all__ = ["AnalyzedLaw", "AnalyzedLoop", "LiftedLoop", "LinearLaw", "closed_loop", "controller_statespace",
           "lifted_loop"]


class LinearLaw(Protocol):
    """A linear sampled controller as the exact loop analysis reads it: ``u_k = kernel @ [x_k; u_{k-1}; ...]``.

    linpred's :class:`~linpred.PredictorFeedback` and
    :class:`~linpred.NominalFeedback` (with a ``dt``) are ones; so is any
    object with these members (the analysis calls no method).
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


#: What the exact analyses take: a linear state-feedback law, or an observer-based controller.
AnalyzedLaw = Union[LinearLaw, "ObserverPredictorFeedback"]

#: The exact loop of an analysed law (:func:`~linpred.lifted_loop`'s): the lifted state, the observer's added.
AnalyzedLoop = Union["LiftedLoop", ObserverLoop]

#: Largest lifted order: ``M`` is dense (200 MB here) and its spectrum costs ``O(N^3)`` (about a minute).
MAX_ORDER = 5000


def _is_linear(controller: object) -> bool:
    """A controller of the form ``u_k = kernel @ [x_k; u_{k-1}; ...]`` (the protocol's linear ones)."""
    return (getattr(controller, "kernel", None) is not None and hasattr(controller, "history_length")
            and hasattr(controller, "n") and hasattr(controller, "m"))


#: What the exact loop reads of an observer-based controller (as :class:`~linpred.ObserverPredictorFeedback` has).
OBSERVER_PARTS = ("control_kernel", "observer_kernel", "observer_gain", "observer_input", "p")


def is_observer(controller: object) -> TypeIs[ObserverPredictorFeedback]:
    """An output-feedback controller whose observer and law are linear maps the loop can read.

    Every :class:`~linpred.ObserverPredictorFeedback` is one; an object with its
    parts (``OBSERVER_PARTS``) is read as one.
    """
    return getattr(controller, "measures", "state") == "output" and all(
        getattr(controller, name, None) is not None for name in OBSERVER_PARTS + ("n", "m", "history_length"))


def linear_controller(controller: Any) -> float:
    """`controller` checked as a linear sampled controller; its sample period."""
    if is_observer(controller):
        n, m, p, L = controller.n, controller.m, controller.p, controller.history_length
        width = n + L * m
        for name, shape in (("control_kernel", (m, width)), ("observer_kernel", (n, width)),
                            ("observer_gain", (n, p)), ("observer_input", (n, m))):
            if np.shape(getattr(controller, name)) != shape:
                raise ValueError(f"`controller.{name}` must have shape {shape} for n={n}, m={m}, p={p}, "
                                 f"history_length={L}; found {np.shape(getattr(controller, name))}.")
        return float(controller.dt)
    if not _is_linear(controller):
        raise TypeError(f"`controller` must be a linear sampled controller (linpred.PredictorFeedback, "
                        f"linpred.NominalFeedback, linpred.ObserverPredictorFeedback, or one with `kernel`, `n`, `m`, "
                        f"`history_length` and `dt`); found {type(controller).__name__}. The exact loop analysis is "
                        "for linear plants and linear controllers; study a nonlinear loop by simulation.")
    dt = getattr(controller, "dt", None)
    if dt is None:
        raise ValueError(f"`controller` {controller!r} has no sample period (dt=None), and the sampled loop needs "
                         "one: build it with its period, e.g. linpred.NominalFeedback(K, dt=0.01).")
    n, m, L = controller.n, controller.m, controller.history_length
    if np.shape(controller.kernel) != (m, n + L * m):
        raise ValueError(f"`controller.kernel` must have shape (m, n + history_length m) = ({m}, {n + L * m}) for "
                         f"n={n}, m={m}, history_length={L}; found {np.shape(controller.kernel)}.")
    return float(dt)


def _check(plant: object, controller: Any) -> float:
    """Validated ``(plant, controller)``; the controller's sample period."""
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem; found {type(plant).__name__}. The exact loop "
                        "analysis is for linear plants X' = A X + sum_i b_i U_i(t - D_i).")
    dt = linear_controller(controller)
    if (controller.n, controller.m) != (plant.n, plant.m):
        raise ValueError(f"`controller` was built for n={controller.n} states and m={controller.m} inputs; "
                         f"`plant` has n={plant.n}, m={plant.m}. Build the controller for a model of this plant.")
    if is_observer(controller) and controller.p != plant.p:
        raise ValueError(f"`controller` reads p={controller.p} measured outputs; `plant` has p={plant.p} (rows of "
                         "C). Build the controller on a model with the plant's outputs.")
    return dt


@overload
def make_loop(plant: DelaySystem, controller: LinearLaw) -> LiftedLoop: ...
@overload
def make_loop(plant: DelaySystem, controller: ObserverPredictorFeedback) -> ObserverLoop: ...
def make_loop(plant: DelaySystem, controller: AnalyzedLaw) -> AnalyzedLoop:
    """The lifted loop of a checked pair: :class:`LiftedLoop`, or :class:`~.observer_loop.ObserverLoop`."""
    if is_observer(controller):
        return ObserverLoop(plant, controller)
    return LiftedLoop(plant, controller)


class LiftedLoop:
    """The sampled loop ``z_{k+1} = M z_k + E d_k``, ``[x_k; u_k] = C z_k``, on the minimal lifted state.

    Build it with :func:`lifted_loop`, which checks the arguments.

    Parameters
    ----------
    plant : DelaySystem
        The plant.
    controller : PredictorFeedback or NominalFeedback
        Linear sampled controller with the plant's dimensions and a sample period.

    Attributes
    ----------
    M : numpy.ndarray, shape (N, N)
        Lifted loop matrix, ``N = n + sum(lags)`` (built on first use).
    C : numpy.ndarray, shape (n + m, N)
        Outputs ``x_k`` then ``u_k`` (the controller's row is ``C[n:]``).
    lags : numpy.ndarray of int, shape (m,)
        ``N_i``, the held inputs kept per channel.
    offsets : numpy.ndarray of int, shape (m,)
        Index in ``z`` of ``u_{k-1}[i]``; ``u_{k-l}[i]`` sits at ``offsets[i] + l - 1``.
    memory : numpy.ndarray, shape (m,)
        The loop's memory per channel, in seconds: the plant's delay ``D_i``
        or, if the controller reads inputs older than every cell of the
        plant's delay window (a model delay longer than the plant's), the
        age ``L_i dt`` of the oldest it reads.
    window : numpy.ndarray, shape (N,)
        Weight of each entry of ``z`` in ``Gamma_2 = |x|^2 + sum_i
        int_{t - memory_i}^t U_i^2``: 1 on ``x``; ``dt`` on the inputs fully
        inside channel ``i``'s memory window, ``r_i dt`` on the one it holds
        a fraction ``r_i`` of. With the plant's delays at least the
        controller's reach, ``memory = D`` and this is the usual ``Gamma_2``.
    dt : float
    n, m : int

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.25])
    >>> loop = linpred.lifted_loop(sys, linpred.PredictorFeedback(sys, [[-1.0]], 0.1, method="continuous"))
    >>> loop.lags, loop.window  # 2.5 cells: two full, half of a third
    (array([3]), array([1.  , 0.1 , 0.1 , 0.05]))
    """

    def __init__(self, plant: DelaySystem, controller: LinearLaw) -> None:
        assert controller.dt is not None, "lifted_loop checks the controller (it has a sample period)"
        n, m, dt = plant.n, plant.m, float(controller.dt)
        sampled = SampledPlant(plant, dt)
        schedule = Schedule(plant.delays, dt)
        windows = [schedule.cells(j, 0.0, schedule.tau[j]) for j in range(m)]  # the cells of the plant's windows
        cells = np.array([lags_j.size for lags_j, _, _ in windows], dtype=int)
        read = Layout(n, m, controller.history_length).history_block(controller.kernel)  # [out, channel, lag - 1]
        used = np.any(read != 0, axis=0)
        deepest = np.array([np.flatnonzero(used[j]).max() + 1 if used[j].any() else 0 for j in range(m)], dtype=int)
        lags = np.maximum(cells, deepest)
        offsets = n + np.concatenate([[0], np.cumsum(lags)[:-1]]).astype(int)
        size = n + int(lags.sum())
        if size > MAX_ORDER:
            raise ValueError(f"The lifted loop at `dt` = {dt:g} would have order {size} (n = {n} states plus "
                             f"{int(lags.sum())} held inputs for the delays {plant.delays.tolist()} and the "
                             f"controller's history), more than {MAX_ORDER}: its dense matrix would not fit in memory "
                             "or take minutes to analyse. Use a controller with a larger `dt` (the order is about "
                             "n + sum_i D_i / dt).")
        c = np.zeros((m, size))
        c[:, :n] = controller.kernel[:, :n]
        plant_rows = np.zeros((n, size))
        plant_rows[:, :n] = sampled.F
        window = np.zeros(size)
        window[:n] = 1.0
        memory = np.array(plant.delays, dtype=float)
        for j in range(m):
            c[:, offsets[j]:offsets[j] + deepest[j]] = read[:, j, :deepest[j]]
            reach = min(sampled.max_lag, lags[j])
            plant_rows[:, offsets[j]:offsets[j] + reach] = sampled.lag_matrices[1:reach + 1, :, j].T
            held, lo, hi = windows[j]
            if deepest[j] > cells[j]:  # the controller reads inputs older than the plant's window
                memory[j] = deepest[j] * dt
                window[offsets[j]:offsets[j] + lags[j]] = dt
            else:
                window[offsets[j] + held - 1] = (hi - lo) * dt
        self.C = np.vstack([np.eye(n, size), c])
        self._plant_rows, self._lag0, self._G = plant_rows, sampled.lag_matrices[0], sampled.G
        self.lags, self.offsets, self.window, self.memory = lags, offsets, window, memory
        self.dt, self.n, self.m, self.order = dt, n, m, size
        self.dynamic = n  # the coordinates on which T has its z term (see characteristic_coefficients)
        self._M: NDArray[np.float64] | None = None

    @property
    def rows(self) -> NDArray[np.float64]:
        """``[P; c]``, shape (n + m, N): the plant's rows without the input computed this sample, the controller's."""
        return np.vstack([self._plant_rows, self.C[self.n:]])

    @property
    def M(self) -> NDArray[np.float64]:
        """The lifted loop matrix, shape (N, N) (dense; built on first use, then kept)."""
        if self._M is None:
            n, m = self.n, self.m
            c = self.C[n:]
            M = np.zeros((self.order, self.order))
            M[:n] = self._plant_rows + self._lag0 @ c  # lag 0: the input computed this sample
            for j in range(m):
                if self.lags[j]:
                    M[self.offsets[j]] = c[j]
                    rows = np.arange(self.offsets[j] + 1, self.offsets[j] + self.lags[j])
                    M[rows, rows - 1] = 1.0  # the register shifts by one sample
            self._M = M
        return self._M

    @property
    def E(self) -> NDArray[np.float64]:
        """Disturbance input, shape (N, m): ``G = integral_0^dt e^{A s} ds B`` on the ``x`` rows, 0 below."""
        E = np.zeros((self.order, self.m))
        E[:self.n] = self._G
        return E

    def characteristic_coefficients(self) -> NDArray[np.float64]:
        """``T(z) = z E_x + sum_l T_l z^{-l}``, (n + m) x (n + m): the loop's spectrum without the registers.

        With ``u = c z`` the current input, an eigenvector of ``M`` holds
        ``u_{k-l}[j] = z^{-l} u[j]``, so the nonzero eigenvalues of ``M`` are
        the ``z`` with ``det T(z) = 0`` and ``det(z I - M) = z^S det T(z)``,
        ``S = sum(lags)``.

        Returns
        -------
        numpy.ndarray, shape (max(lags) + 1, n + m, n + m)
            ``T_0, T_1, ...``; ``E_x`` is the identity on the first ``n`` coordinates.
        """
        n, m = self.n, self.m
        c = self.C[n:]
        T = np.zeros((int(self.lags.max(initial=0)) + 1, n + m, n + m))
        T[0, :n, :n] = -self._plant_rows[:, :n]
        T[0, :n, n:] = -self._lag0
        T[0, n:, :n] = -c[:, :n]
        T[0, n:, n:] = np.eye(m)
        for j in range(m):
            cells = slice(self.offsets[j], self.offsets[j] + self.lags[j])
            T[1:self.lags[j] + 1, :n, n + j] = -self._plant_rows[:, cells].T
            T[1:self.lags[j] + 1, n:, n + j] = -c[:, cells].T
        return T

    def state(self, x0: ArrayLike, u_history: ArrayLike | None = None) -> NDArray[np.float64]:
        """The lifted state ``z_0`` for the state `x0` and the inputs held before ``t = 0``.

        Parameters
        ----------
        x0 : array_like, shape (n,)
        u_history : array_like, shape (m, L), optional
            Lag order: ``u_history[:, l - 1] = u_{-l}``; lags beyond
            ``lags[i]`` are not read by the loop. Default: zeros.

        Returns
        -------
        numpy.ndarray, shape (N,)
        """
        z = np.zeros(self.order)
        z[:self.n] = x0
        if u_history is not None:
            u_history = np.asarray(u_history, dtype=float)
            for j in range(self.m):
                keep = min(self.lags[j], u_history.shape[1])
                z[self.offsets[j]:self.offsets[j] + keep] = u_history[j, :keep]
        return z

    def split(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The initial data ``(x0, u_history)`` that a lifted state stands for.

        Parameters
        ----------
        z : numpy.ndarray, shape (order,)
            A lifted state.

        Returns
        -------
        x0 : numpy.ndarray, shape (n,)
        u_history : numpy.ndarray, shape (m, max(lags))
            Held inputs in lag order, ready for ``simulate(..., u_history=...)``.
        """
        history = np.zeros((self.m, int(self.lags.max(initial=0))))
        for j in range(self.m):
            history[j, :self.lags[j]] = z[self.offsets[j]:self.offsets[j] + self.lags[j]]
        return z[:self.n].copy(), history


@overload
def lifted_loop(plant: DelaySystem, controller: LinearLaw) -> LiftedLoop: ...
@overload
def lifted_loop(plant: DelaySystem, controller: ObserverPredictorFeedback) -> ObserverLoop: ...
def lifted_loop(plant: DelaySystem, controller: AnalyzedLaw) -> AnalyzedLoop:
    """The sampled loop of `controller` on `plant` as matrices on the minimal lifted state.

    The lifted state and what the loop matrix says: :ref:`theory-lifted-loop`.

    Parameters
    ----------
    plant : DelaySystem
        The plant, which may differ from the controller's model (matrices
        and delays, fractional in samples included; for an output-feedback
        controller also ``C`` and the sensor delays).
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        A linear sampled controller with the plant's dimensions; its sample
        period is the loop's (a :class:`~linpred.NominalFeedback` needs one:
        ``NominalFeedback(K, dt=...)``).

    Returns
    -------
    LiftedLoop or ObserverLoop
        :class:`~linpred.ObserverLoop` for an
        observer-based controller (its state adds the estimate and the
        measurements in flight).

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> loop = linpred.lifted_loop(sys, ctrl)
    >>> loop.M.shape, loop.lags
    ((4, 4), array([3]))
    """
    _check(plant, controller)
    return make_loop(plant, controller)


def _signals(system: object, n: int, m: int) -> tuple[list[str], list[str]]:
    states = list(getattr(system, "state_labels", None) or [f"x[{i}]" for i in range(n)])
    inputs = list(getattr(system, "input_labels", None) or [f"u[{i}]" for i in range(m)])
    return states, inputs


def closed_loop(plant: DelaySystem, controller: AnalyzedLaw) -> control.StateSpace:
    """The sampled loop as a discrete-time :class:`control.StateSpace`, exact under any mismatch.

    ``z_{k+1} = M z_k + E d_k``, outputs ``[x_k; u_k]``. The state is the
    minimal lifted state of :class:`LiftedLoop`: ``x_k`` first, then per
    channel (user's order) its held inputs ``u_{k-1}, ..., u_{k-N_i}``. The
    input ``d_k`` is a load disturbance at the plant input after the delay
    line, ``X' = A X + sum_i b_i (U_i(t - D_i) + d_i(t))``, held over each
    step; the controller does not see it.

    For an output-feedback controller the state also holds its estimate
    (``x_hat[i]``, after ``x``) and, after the held inputs, the measurements
    in flight of each output (``y[j](k-l)``: see
    :class:`~linpred.ObserverLoop`).

    Parameters
    ----------
    plant : DelaySystem
        The plant (may differ from the model the controller was built on).
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        Linear sampled controller with a sample period (for a nominal law:
        ``NominalFeedback(K, dt=...)``).

    Returns
    -------
    control.StateSpace
        Discrete time (the controller's ``dt``), inputs ``d[i]``, outputs the states then the
        inputs ``u[i]``, states ``x[i]`` then ``u[i](k-l)``.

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
    names = states + held
    if isinstance(loop, ObserverLoop):
        flight = [f"{label}(k-{l})" for j, label in enumerate(plant.output_labels)
                  for l in range(1, loop.lags[loop.m + j] + 1)]
        names = states + [f"{label}_hat" for label in states] + held + flight
    return control.ss(loop.M, loop.E, loop.C, np.zeros((loop.n + loop.m, loop.m)), loop.dt,
                      inputs=[f"d[{j}]" for j in range(loop.m)], outputs=states + inputs, states=names)


def controller_statespace(controller: AnalyzedLaw) -> control.StateSpace:
    """The controller alone, ``x_k -> u_k``, as a discrete-time :class:`control.StateSpace`.

    Its state is the input history ``[u_{k-1}; ...; u_{k-L}]`` (lag-major, as
    in the kernel). Its poles are the controller's internal dynamics, the
    recursion ``u_k = Kx x_k + sum_l Kz_l u_{k-l}`` seen from ``x_k``. In the
    loop of :func:`closed_loop` they cancel, because the stored history is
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
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        A linear controller with a sample period.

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
    >>> inner = linpred.controller_statespace(ctrl)
    >>> inner.nstates, inner.ninputs, inner.noutputs
    (3, 1, 1)
    """
    dt = linear_controller(controller)
    if is_observer(controller):
        return controller.to_statespace()
    return kernel_statespace(np.asarray(controller.kernel), controller.n, controller.m, controller.history_length, dt)
