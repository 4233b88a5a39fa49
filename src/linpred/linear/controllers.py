"""Sampled-data controllers for linear plants: the predictor feedback and the uncompensated law.

Both are linear in the sampled data: ``u_k = kernel @ [x_k; u_{k-1}; ...;
u_{k-L}]`` with a kernel computed once at construction. A step is one
matrix-vector product on an :class:`~linpred.loop.InputHistory`; no matrix
exponential or quadrature runs in the time loop. Both implement the
:class:`~linpred.loop.Controller` protocol, like the nonlinear controllers.
"""

import functools
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import check_gain, positive_scalar, read_only, real_array, shown, warn_if_not_hurwitz
from ..errors import ConditioningWarning, outside_stacklevel
from ..loop.form import LinearForm, kernel_form
from .system import DelaySystem
from . import _loop, kernels as _kernels
from ..loop._sampling import delay_in_samples
from ._flow import flow
from ..loop.history import InputHistory, Layout
from ..loop.protocol import SampledController
from ..loop.schedule import Schedule

if TYPE_CHECKING:
    from control import StateSpace  # by name: inside the classes `control` is the method

__all__ = ["LinearFeedback", "PredictorFeedback", "NominalFeedback"]

METHODS = ("discrete", "continuous")


class LinearFeedback(SampledController):
    """What the linear controllers share: the law ``u_k = kernel @ [x_k; u_{k-1}; ...; u_{k-L}]``.

    The kernel is computed once from the configuration; the controller is
    immutable, and two controllers are equal when they have the same type and
    configuration (model, gain, sample period, method).
    """

    #: A linear law takes a batch: ``x`` of shape (n, B) and a history with B traces.
    batched = True

    # Set once in ``__init__`` (through ``_set``: the controller is immutable).
    n: int
    m: int
    history_length: int
    dt: float | None
    layout: Layout
    kernel: NDArray[np.float64]
    prediction_kernel: NDArray[np.float64] | None
    gain: NDArray[np.float64]

    def __init__(self, kernel: NDArray[np.float64], n: int, m: int, length: int, dt: float | None,
                 prediction_kernel: NDArray[np.float64] | None = None) -> None:
        self._set(n=n, m=m, history_length=length, dt=dt, layout=Layout(n, m, length), kernel=read_only(kernel),
                  prediction_kernel=None if prediction_kernel is None else read_only(prediction_kernel))

    def _configuration(self) -> tuple[Any, ...]:
        """What the controller is made of (equality and hashing compare it)."""
        return (self.dt, self.gain.shape, self.gain.tobytes())

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, LinearFeedback) and type(other) is type(self)
                and self._configuration() == other._configuration())

    def __hash__(self) -> int:
        return hash((type(self).__name__,) + self._configuration())

    @property
    def predicts(self) -> bool:
        """Whether the controller computes predictions."""
        return self.prediction_kernel is not None

    def _fused_loop(self, sampled: Any, sensing: Any = None) -> Callable[..., Any] | None:
        """The fused time loop on the linear plant `sampled` (what its ``runner`` gives), or None for other sizes."""
        if (self.n, self.m) != (sampled.n, sampled.m):
            return None
        return functools.partial(_loop.run, sampled, self)

    @property
    def state_gain(self) -> NDArray[np.float64]:
        """``Kx``, shape (m, n): the weight of the current state."""
        return self.kernel[:, :self.n]

    @property
    def history_gain(self) -> NDArray[np.float64]:
        """``Kz``, shape (m, m, L) in lag order: ``history_gain[i, j, l - 1]`` weighs ``u_{k-l, j}`` in ``u_{k, i}``."""
        return self.layout.history_block(self.kernel)

    def _data(self, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """``[x_k; u_{k-1}; ...; u_{k-L}]`` (light checks only: this runs once per sample in a real-time loop)."""
        x = np.asarray(x, dtype=float)
        traces = getattr(history, "traces", None)
        shape = (self.n,) if traces is None else (self.n, traces)
        if x.shape != shape:
            raise ValueError(f"`x` must have shape {shape}; found {x.shape}.")
        if not isinstance(history, InputHistory) or history.m != self.m or history.length < self.history_length:
            raise ValueError(f"`history` must be an InputHistory with m={self.m} and length >= {self.history_length}; "
                             f"found {history!r}. Create it with new_history().")
        width = self.layout.width
        if history.state_size == self.n:  # the buffer keeps the state slot in front: no copy
            return history.stacked(x)[:width]
        return np.concatenate([x, history.vector()[:width - self.n]])

    def control(self, t: float, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """The input ``u_k`` for the state `x` and the held inputs in `history`.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (the law is time-invariant; part of the
            :class:`~linpred.loop.Controller` contract).
        x : array_like, shape (n,) or (n, B)
            Measured state ``x_k`` (a batch: one column per trace, with a
            history of as many traces).
        history : InputHistory
            Inputs ``u_{k-1}, ...``; push ``u_k`` into it after applying it
            (or use :meth:`step`).

        Returns
        -------
        numpy.ndarray, shape (m,) or (m, B)

        Examples
        --------
        >>> import linpred
        >>> ctrl = linpred.NominalFeedback([[-1.0, -2.0]], dt=0.1)
        >>> ctrl.control(0.0, [1.0, 1.0], ctrl.new_history())
        array([-3.])
        """
        return self.kernel @ self._data(x, history)

    def load_history(self, past: NDArray[np.float64], *, traces: int | None = None,
                     estimate: ArrayLike | None = None) -> InputHistory:
        """The buffer the loop keeps for this law: held inputs `past` (lag order), the state slot in front.

        Parameters
        ----------
        past : numpy.ndarray, shape (m, L') or (m, B, L')
            Held inputs before ``t = 0``, ``[..., l - 1]`` is ``u_{-l}``.
        traces : int, optional
            ``B`` for a batch.
        estimate : None
            Not read: the law measures the state.

        Returns
        -------
        InputHistory
            With ``state_size = n``: a step reads ``[x_k; u_{k-1}; ...]`` without a copy.
        """
        return InputHistory.from_samples(past, state_size=self.n, traces=traces)

    def linear_form(self) -> LinearForm:
        """The law as the exact analyses read it: ``q = 0``, ``[D_w, H_1, ..., H_L]`` is the kernel.

        The public contract of a linear sampled controller: any object with
        this method, returning a :class:`~linpred.LinearForm`, is analyzed exactly.

        Returns
        -------
        LinearForm
            Measures the state; no internal state, no reference.

        Raises
        ------
        ValueError
            Without a sample period (a :class:`NominalFeedback` built without ``dt``).

        Examples
        --------
        >>> import linpred
        >>> form = linpred.NominalFeedback([[-1.0, -2.0]], dt=0.1).linear_form()
        >>> form.q, form.measures, form.D_w
        (0, 'state', array([[-1., -2.]]))
        """
        form = self.__dict__.get("_form")
        if form is None:  # computed once: the controller is immutable
            form = kernel_form(self)
            self._set(_form=form)
        return form

    def to_statespace(self) -> "StateSpace":
        """The controller alone as a discrete-time :class:`control.StateSpace` from ``x_k`` to ``u_k``.

        Its state is the input history ``[u_{k-1}; ...; u_{k-L}]`` (lag-major,
        as in the kernel); its poles are the controller's internal dynamics,
        the recursion ``u_k = Kx x_k + sum_l Kz_l u_{k-l}``. In the exact
        loop they cancel; they matter when the stored history drifts from the
        input the plant really received (saturation, a frozen sensor): see
        :func:`~linpred.exact.controller_statespace`.

        Returns
        -------
        control.StateSpace
            ``L m`` states, ``n`` inputs ``x[i]``, ``m`` outputs ``u[i]``.

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.3])
        >>> inner = linpred.PredictorFeedback(sys, [[-1.0]], dt=0.1).to_statespace()
        >>> inner.nstates, inner.dt
        (3, 0.1)
        """
        if self.dt is None:
            raise ValueError(f"{self!r} has no sample period: it is a static gain, control.ss(gain) without states. "
                             "Build it with dt=... for a discrete-time realization.")
        return self.linear_form().statespace()


class PredictorFeedback(LinearFeedback):
    """Predictor feedback ``U_i = k_i^T P_i`` with ``P_i(t) = X(t + D_i)``, sampled every `dt`.

    The laws, their exactness and their cost are stated in :ref:`theory-discrete-predictor`,
    :ref:`theory-continuous-predictor` and :ref:`theory-kernels`.

    Parameters
    ----------
    sys : DelaySystem
        The model the predictor is built on. With delay schedules
        (``sys.time_varying``) the result is the predictor of
        ``linpred.linear.varying.VaryingPredictorFeedback``.
    K : array_like, shape (m, n)
        Nominal gain, ``u = K x`` (row ``i`` is ``k_i^T``).
    dt : float
        Sample period; inputs are held constant between samples. A NumPy
        ``float32`` (or ``float16``) is read as the decimal it prints as
        (``np.float32(0.1)`` is 0.1, not its binary value
        0.10000000149...), so that delays that are multiples of it stay so.
    method : {"discrete", "continuous"}, optional
        ``"discrete"`` (default): the exact sampled-data predictor, chain
        ``F_l = F + sum_{j<=l} G_j k_j^T`` of the discretized plant; in closed
        loop ``P_i(t_k) = x_{k+d_i}`` exactly and after ``d_m`` samples the
        loop is ``x_{k+1} = (F + G K) x_k``. Needs delays that are whole
        multiples of `dt`. ``"continuous"``: the paper's law (chain
        ``A_l = A + sum_{j<=l} b_j k_j^T``, products ``Phi``), evaluated
        exactly on the held history; ``P_1(t_k) = X(t_k + D_1)`` exactly, and
        the loop approaches the continuous ideal as ``O(dt)``. Any delays.

    Attributes
    ----------
    model : DelaySystem
        The model the predictor is built on (the `sys` argument).
    gain : numpy.ndarray, shape (m, n)
        ``K``.
    chain : tuple of numpy.ndarray
        ``A_0, ..., A_m`` (continuous) or ``F_0, ..., F_m`` (discrete), in
        ascending-delay order (``sys.order``).
    transition : numpy.ndarray, shape (m, n, n)
        ``Phi(D_i, 0)`` per channel in the user's order: the weight of the
        current state in ``P_i``.
    kernel : numpy.ndarray, shape (m, n + L m)
        ``u_k = kernel @ [x_k; u_{k-1}; ...; u_{k-L}]``.
    prediction_kernel : numpy.ndarray, shape (m, n, n + L m)
        ``P_i(t_k) = prediction_kernel[i] @ [x_k; u_{k-1}; ...]``.
    history_length : int
        ``L``, the number of past samples read.
    rounding_bound : numpy.ndarray, shape (m,)
        ``beta_i``: the computed ``P_i(t_k)`` is within
        ``beta_i * ||[x_k; u_{k-1}; ...]||_inf`` of the exact prediction of
        the same data, ``beta_i = eps (n + L m + s_i) ||H_i||_inf`` with
        ``H_i = prediction_kernel[i]`` and ``s_i = sum_c ||A_c||_1 (D_c -
        D_{c-1})`` over the chain segments of ``[0, D_i]`` (see
        :ref:`theory-kernels`).

    Raises
    ------
    ValueError
        If a prediction's exponentials overflow floating point
        (``exp(max Re eig(A) D)`` beyond ``1.8e308``: the horizon is too long;
        a faster sample rate does not help), or method="discrete" is asked
        for delays that are not multiples of `dt`.

    Warns
    -----
    UnstableGainWarning
        If ``A + B K`` is not Hurwitz (comparing unstable designs is allowed).
    ConditioningWarning
        If ``max(rounding_bound) > 1e-6``: rounding then limits the
        accuracy of the predictions (the message gives the bound and what to
        change).

    Examples
    --------
    >>> import numpy as np, linpred
    >>> sys = linpred.DelaySystem([[0, 1], [0, 0]], np.eye(2), [0.2, 0.5])
    >>> K = linpred.place_gain(sys, [-1, -2])
    >>> ctrl = linpred.PredictorFeedback(sys, K, dt=0.1)
    >>> ctrl.history_length, len(ctrl.chain)
    (5, 3)
    >>> history = ctrl.new_history()
    >>> u = ctrl.control(0.0, [1.0, 0.0], history)
    >>> np.allclose(u, np.einsum("ij,ij->i", K, ctrl.predict(0.0, [1.0, 0.0], history)))
    True
    """

    # Set once in ``__init__``, besides those of every linear law.
    dt: float
    prediction_kernel: NDArray[np.float64]
    model: DelaySystem
    method: str
    chain: tuple[NDArray[np.float64], ...]
    transition: NDArray[np.float64]
    rounding_bound: NDArray[np.float64]

    def __new__(cls, sys: Any = None, *args: Any, **kwargs: Any) -> Any:
        if getattr(sys, "time_varying", False):  # a model with delay schedules: the predictor of varying.py
            from .varying import VaryingPredictorFeedback

            return VaryingPredictorFeedback(sys, *args, **kwargs)
        return super().__new__(cls)

    def __init__(self, sys: DelaySystem, K: ArrayLike, dt: float, *, method: str = "discrete") -> None:
        if not isinstance(sys, DelaySystem):
            raise TypeError(f"`sys` must be a linpred.DelaySystem; found {type(sys).__name__}. "
                            "Build one with DelaySystem(A, B, delays) or DelaySystem.from_statespace(sys, delays).")
        if method not in METHODS:
            raise ValueError(f"`method` must be one of {METHODS}; found {shown(method)}.")
        dt = positive_scalar(dt, "dt")
        K = check_gain(K, sys.n, sys.m)
        warn_if_not_hurwitz(sys.A, sys.B, K, stacklevel=outside_stacklevel())
        tau, whole, frac = delay_in_samples(sys.delays, dt)
        if method == "discrete" and np.any(frac > 0):
            i = int(np.flatnonzero(frac > 0)[0])
            raise ValueError(
                f"method='discrete' needs delays that are whole multiples of `dt`; delay {i} is "
                f"{sys.delays[i]:.10g} = {tau[i]:.10g} samples of dt={dt:.10g}. Use method='continuous', "
                "which handles any delay, or a dt that divides every delay.")
        total, largest, size = _kernels.horizon_sizes(sys.A, sys.B, K, sys.delays, sys.order)
        if np.any(largest > _kernels.LOG_MAX):  # certain overflow: refuse before the work
            _refuse_overflow(sys, total)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below, by channel
            if method == "discrete":
                F, G = flow(sys.A, sys.B, dt)
                kernels, chain = _kernels.discrete_kernel(F, G, K, whole, sys.order)
            else:
                kernels, chain = _kernels.continuous_kernel(sys.A, sys.B, K, Schedule(sys.delays, dt), sys.order)
            control_kernel = np.einsum("in,inw->iw", K, kernels)
        if not (np.all(np.isfinite(kernels)) and np.all(np.isfinite(control_kernel))):
            _refuse_overflow(sys, total, np.flatnonzero(~np.all(np.isfinite(kernels), axis=(1, 2))))
        length = (kernels.shape[2] - sys.n) // sys.m
        super().__init__(control_kernel, sys.n, sys.m, length, dt, kernels)
        bound, norms = _kernels.rounding_bound(kernels, size)
        self._set(model=sys, gain=read_only(K), method=method, chain=tuple(read_only(M) for M in chain),
                  transition=read_only(kernels[:, :, :sys.n].copy()), rounding_bound=read_only(bound))
        _warn_conditioning(sys, bound, norms, total, self.transition)

    def _configuration(self) -> tuple[Any, ...]:
        return super()._configuration() + (self.method, self.model)

    def predict(self, t: float, x: ArrayLike, history: InputHistory) -> NDArray[np.float64]:
        """Predictions ``P_i(t_k)`` of the state ``D_i`` ahead, shape (m, n), user's channel order.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (unused by these time-invariant laws).
        x : array_like, shape (n,)
            Measured state ``x_k``.
        history : InputHistory
            Inputs ``u_{k-1}, u_{k-2}, ...``.

        Returns
        -------
        numpy.ndarray, shape (m, n)
            Row ``i`` is ``P_i(t_k)``.
        """
        return self.prediction_kernel @ self._data(x, history)

    def __repr__(self) -> str:
        return f"PredictorFeedback({self.model!r}, dt={self.dt:g}, method={self.method!r})"


def _refuse_overflow(sys: DelaySystem, total: NDArray[np.float64],
                     channels: Sequence[int] | NDArray[np.intp] = ()) -> NoReturn:
    """Raise the ValueError of a prediction horizon too long for floating point."""
    channels = list(channels) or [int(np.argmax(total))]
    i = min(channels, key=lambda c: sys.delays[c])  # the shortest horizon that overflows
    D, exponent = float(sys.delays[i]), float(total[i])
    rate = exponent / D if D > 0 else float("nan")
    raise ValueError(
        f"PredictorFeedback: the prediction over the delay D_{i} = {D:g} of channel {i} overflows floating point: "
        f"the transition Phi(D_{i}, 0) grows like exp({rate:.4g} * {D:g}) = exp({exponent:.4g}) (growth rate "
        f"{rate:.4g}: max Re eig(A), then of the chain A + b_j k_j^T, over the delay), and a double overflows "
        f"beyond exp({_kernels.LOG_MAX:.1f}). The horizon is too long for floating point: "
        "exp(max Re eig(A) * D) overflows. Use shorter delays (or a plant with slower unstable modes); "
        "a faster sample rate does not help, the horizon is the same.")


def _warn_conditioning(sys: DelaySystem, bound: NDArray[np.float64], norms: NDArray[np.float64],
                       total: NDArray[np.float64], transition: NDArray[np.float64]) -> None:
    """Warn with ConditioningWarning when rounding in a prediction exceeds CONDITIONING_TOLERANCE."""
    worst = int(np.argmax(bound))
    if not bound[worst] > _kernels.CONDITIONING_TOLERANCE:
        return
    phi = np.abs(transition[worst]).sum(axis=1).max()
    warnings.warn(
        f"PredictorFeedback: rounding limits the prediction of channel {worst} (delay {sys.delays[worst]:g}) to a "
        f"relative error of about {bound[worst]:.2g} (bound; tolerance {_kernels.CONDITIONING_TOLERANCE:g}). Its "
        f"kernel has norm ||H||_inf = {norms[worst]:.3g} (||Phi(D, 0)||_inf = {phi:.3g}, "
        f"growth exp({total[worst]:.3g})), "
        "and the bound eps (n + L m + s) ||H||_inf is relative to the size of the data (state and held inputs): "
        "relative to the prediction itself the error is larger by ||data|| / ||prediction||, which is large when "
        "a fast gain makes the prediction much smaller than the past inputs. To improve it: shorter delays, a gain "
        "that makes A + B K less fast, or states scaled to comparable units (the bound is not scale invariant). "
        "See PredictorFeedback.rounding_bound.", ConditioningWarning, stacklevel=outside_stacklevel())


class NominalFeedback(LinearFeedback):
    """The uncompensated law ``u(t_k) = K x(t_k)``: the gain applied as if there were no delay.

    Parameters
    ----------
    K : array_like, shape (m, n)
        Gain, ``u = K x``.
    dt : float, optional
        Sample period. Optional: the law has no memory, so it runs at any
        period; :func:`~linpred.simulate` then needs its `dt`.

    Examples
    --------
    >>> import linpred
    >>> ctrl = linpred.NominalFeedback([[-1.0, -2.0]])
    >>> ctrl.control(0.0, [1.0, 1.0], ctrl.new_history())
    array([-3.])
    """

    def __init__(self, K: ArrayLike, *, dt: float | None = None) -> None:
        K = real_array(K, "K", (None, None), fix="linpred uses u = K x with K of shape (m, n).")
        if K.size == 0:
            raise ValueError(f"`K` must have at least one row and one column; found shape {K.shape}.")
        dt = None if dt is None else positive_scalar(dt, "dt")
        super().__init__(K, K.shape[1], K.shape[0], 0, dt)
        self._set(gain=self.kernel)

    def __repr__(self) -> str:
        return f"NominalFeedback(m={self.m}, n={self.n}" + ("" if self.dt is None else f", dt={self.dt:g}") + ")"
