"""The linear form of a sampled controller: the one description the exact loop analysis reads.

Every linear sampled controller, whatever its structure (a predictor, an
observer, a PI from python-control, a Smith predictor, an integral
predictor), is at each sample ``t_k``

    u_k      = C_xi xi_k + D_w w_k + D_r r_k + sum_{l=1}^{L} H_l u_{k-l}
    xi_{k+1} = A_xi xi_k + B_w w_k + B_r r_k + sum_{l=0}^{L} G_l u_{k-l}

with ``xi_k`` its internal state (dimension ``q >= 0``), ``w_k`` what it
measures (the plant's state ``x_k``, or its delayed outputs ``y_k``),
``r_k`` the reference (``p_r >= 0`` signals) and ``u_{k-l}`` its own past
inputs, as held by the actuators. The state update may read the input
``u_k`` it has just computed (``G_0``); the input itself never reads
``u_k`` (``H`` starts at lag 1).
"""

from __future__ import annotations

from dataclasses import InitVar, dataclass, fields, replace
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

from .._validation import positive_scalar, read_only, real_array, shown

__all__ = ["LinearController", "LinearForm", "MEASURED", "kernel_form", "linear_form_of"]

#: What a controller's ``w_k`` is: the plant's state or its (delayed) outputs.
MEASURED = ("state", "output")


def _labels(labels: Any, q: int) -> tuple[str, ...]:
    """`labels` as a tuple of `q` strings (``xi[i]`` when none are given), or the error."""
    if not labels:
        return tuple(f"xi[{i}]" for i in range(q))
    if isinstance(labels, str) or not isinstance(labels, (tuple, list)) or not all(isinstance(x, str) for x in labels):
        raise TypeError(f"`labels` must be a tuple of strings, one per entry of xi; found {shown(labels)}.")
    if len(labels) != q:
        raise ValueError(f"`labels` must name each of the q={q} entries of xi; found {len(labels)} names.")
    return tuple(labels)


def _part(value: Any, name: str, shape: tuple[int | None, ...], fix: str) -> NDArray[np.float64]:
    """`value` as a read-only finite float array of `shape` (a read-only float64 array that is one: itself)."""
    if (isinstance(value, np.ndarray) and value.dtype == np.float64 and not value.flags.writeable
            and value.ndim == len(shape) and all(s is None or s == f for s, f in zip(shape, value.shape))
            and (value.size == 0 or bool(np.isfinite(value).all()))):
        return value  # what `build` and `rounded` pass: checked already, nobody can change it
    return read_only(real_array(value, name, shape, fix=fix))


@dataclass(frozen=True, eq=False)
class LinearForm:
    """A linear sampled controller as matrices: its internal state, what it measures, its past inputs.

    ``u_k = C_xi xi_k + D_w w_k + D_r r_k + sum_{l>=1} H[l] u_{k-l}`` and
    ``xi_{k+1} = A_xi xi_k + B_w w_k + B_r r_k + sum_{l>=0} G[l] u_{k-l}``,
    with ``w_k`` the state ``x_k`` (``measures="state"``) or the measured
    outputs ``y_k`` (``measures="output"``). Build one with
    :meth:`LinearForm.build`, which checks every shape and fills what is
    not given with zeros.

    Attributes
    ----------
    dt : float
        Sample period.
    measures : {"state", "output"}
        What ``w_k`` is.
    A_xi : numpy.ndarray, shape (q, q)
    B_w : numpy.ndarray, shape (q, p_w)
    B_r : numpy.ndarray, shape (q, p_r)
    G : numpy.ndarray, shape (L + 1, q, m)
        ``G[l]`` multiplies ``u_{k-l}``; ``G[0]`` the input just computed.
    C_xi : numpy.ndarray, shape (m, q)
    D_w : numpy.ndarray, shape (m, p_w)
    D_r : numpy.ndarray, shape (m, p_r)
    H : numpy.ndarray, shape (L + 1, m, m)
        ``H[l]`` multiplies ``u_{k-l}``; ``H[0]`` is zero.
    labels : tuple of str
        Names of the entries of ``xi`` (``xi[i]`` unless given), used to
        name the lifted state.

    Examples
    --------
    A PI controller ``u_k = xi_k + 2 (r_k - x_k)``, ``xi_{k+1} = xi_k + 0.1 (r_k - x_k)``:

    >>> from linpred.loop.form import LinearForm
    >>> form = LinearForm.build(0.1, A_xi=[[1.0]], B_w=[[-0.1]], B_r=[[0.1]], C_xi=[[1.0]],
    ...                         D_w=[[-2.0]], D_r=[[2.0]])
    >>> form.q, form.m, form.p_w, form.p_r, form.history_length
    (1, 1, 1, 1, 0)
    """

    dt: float
    measures: Literal["state", "output"]
    A_xi: NDArray[np.float64]
    B_w: NDArray[np.float64]
    B_r: NDArray[np.float64]
    G: NDArray[np.float64]
    C_xi: NDArray[np.float64]
    D_w: NDArray[np.float64]
    D_r: NDArray[np.float64]
    H: NDArray[np.float64]
    labels: tuple[str, ...] = ()
    _trusted: InitVar[bool] = False  # `build`'s own call: every part checked there (`replace` resets it)

    def __post_init__(self, _trusted: bool) -> None:
        if _trusted:
            return
        # A form built directly (not by `build`), e.g. by a user's linear_form(), is checked here: garbage shapes or
        # NaN would otherwise surface as a NumPy error deep in an analysis, or as a silently wrong answer.
        object.__setattr__(self, "dt", positive_scalar(self.dt, "dt"))
        if not isinstance(self.measures, str) or self.measures not in MEASURED:
            raise ValueError(f"`measures` of a LinearForm must be one of {MEASURED}; found {shown(self.measures)}.")
        fix = "Build the form with LinearForm.build(dt, D_w=..., ...), which fills the parts not given with zeros."
        D_w = _part(self.D_w, "D_w", (None, None), f"D_w is (m, p_w): one row per input channel. {fix}")
        m, p_w = D_w.shape
        A_xi = _part(self.A_xi, "A_xi", (None, None), f"A_xi is (q, q). {fix}")
        q = A_xi.shape[0]
        if A_xi.shape != (q, q):
            raise ValueError(f"`A_xi` must be square, (q, q); found {A_xi.shape}. {fix}")
        H = _part(self.H, "H", (None, m, m), f"H is (L + 1, m, m) with m = {m} (the rows of D_w). {fix}")
        if H.shape[0] == 0 or H[0].any():
            raise ValueError("`H[0]` must exist and be zero: the input u_k cannot depend on itself; put the lags from "
                             f"1 on in H[1], H[2], ... {fix}")
        p_r = np.shape(self.D_r)[-1] if np.ndim(self.D_r) == 2 else None
        shapes = {"B_w": (q, p_w), "D_r": (m, p_r), "G": (H.shape[0], q, m), "C_xi": (m, q)}
        sizes = f"q = {q} (A_xi), m = {m} and p_w = {p_w} (D_w), L = {H.shape[0] - 1} (H)"
        checked = {name: _part(getattr(self, name), name, shape, f"Here {sizes}. {fix}")
                   for name, shape in shapes.items()}
        checked["B_r"] = _part(self.B_r, "B_r", (q, checked["D_r"].shape[1]), fix)
        for name, value in {"D_w": D_w, "A_xi": A_xi, "H": H, **checked}.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "labels", _labels(self.labels, q))

    @property
    def q(self) -> int:
        """Dimension of the internal state ``xi``."""
        return int(self.A_xi.shape[0])

    @property
    def m(self) -> int:
        """Number of input channels."""
        return int(self.D_w.shape[0])

    @property
    def p_w(self) -> int:
        """Number of measured signals (``n`` for the state, ``p`` for outputs)."""
        return int(self.D_w.shape[1])

    @property
    def p_r(self) -> int:
        """Number of reference signals."""
        return int(self.D_r.shape[1])

    @property
    def history_length(self) -> int:
        """Deepest past input read, ``L``."""
        return int(self.H.shape[0]) - 1

    @property
    def kernel(self) -> NDArray[np.float64]:
        """``[D_w, H_1, ..., H_L]``, shape (m, p_w + L m): the law ``u_k = kernel @ [w_k; u_{k-1}; ...; u_{k-L}]``.

        The whole controller when it has no internal state (``q = 0``).
        """
        return np.hstack([self.D_w, *self.H[1:]])

    def statespace(self, inputs: list[str] | None = None, outputs: list[str] | None = None) -> Any:
        """The controller alone, ``w_k -> u_k``, as a discrete-time :class:`control.StateSpace`.

        Its state is ``[xi_k; u_{k-1}; ...; u_{k-L}]`` (lag-major); the reference is left out.

        Parameters
        ----------
        inputs, outputs : list of str, optional
            Signal names; default ``x[i]`` (or ``y[i]`` for outputs) and ``u[j]``.

        Returns
        -------
        control.StateSpace
            ``q + L m`` states, ``p_w`` inputs, ``m`` outputs.

        Examples
        --------
        >>> from linpred.loop.form import LinearForm
        >>> pi = LinearForm.build(0.1, A_xi=[[1.0]], B_w=[[-0.1]], C_xi=[[1.0]], D_w=[[-2.0]])
        >>> pi.statespace().nstates, pi.statespace().dt
        (1, 0.1)
        """
        import control

        q, m, L = self.q, self.m, self.history_length
        width = q + L * m
        out = np.hstack([self.C_xi, *self.H[1:]])  # u_k = out @ state + D_w w_k
        A, B = np.zeros((width, width)), np.zeros((width, self.p_w))
        A[:q] = np.hstack([self.A_xi, *self.G[1:]]) + self.G[0] @ out
        B[:q] = self.B_w + self.G[0] @ self.D_w
        if L:
            A[q:q + m], B[q:q + m] = out, self.D_w
            A[q + m:, q:width - m] = np.eye((L - 1) * m)
        symbol = "x" if self.measures == "state" else "y"
        return control.ss(A, B, out, self.D_w, self.dt,
                          inputs=inputs or [f"{symbol}[{i}]" for i in range(self.p_w)],
                          outputs=outputs or [f"u[{j}]" for j in range(m)])

    def rounded(self, dtype: DTypeLike) -> LinearForm:
        """The same controller with every matrix rounded to `dtype` (as code storing them in that type runs it).

        Parameters
        ----------
        dtype : data-type
            For instance ``numpy.float32``.

        Returns
        -------
        LinearForm
        """
        with np.errstate(over="ignore"):
            stored = {field.name: getattr(self, field.name).astype(dtype).astype(float)
                      for field in fields(self) if isinstance(getattr(self, field.name), np.ndarray)}
        for name, value in stored.items():
            if not np.all(np.isfinite(value)):
                raise ValueError(f"`dtype` {np.dtype(dtype).name} cannot hold the form's `{name}`: its entries reach "
                                 f"{np.abs(getattr(self, name)).max():.3g}, infinite in that type. Use float64.")
        return replace(self, **stored)

    @classmethod
    def from_kernel(cls, kernel: ArrayLike, m: int, history_length: int, dt: float) -> LinearForm:
        """The form of ``u_k = kernel @ [x_k; u_{k-1}; ...; u_{k-L}]`` (``q = 0``, measures the state).

        Parameters
        ----------
        kernel : array_like, shape (m, n + L m)
            Lag-major history columns, as :class:`~linpred.PredictorFeedback` has them.
        m, history_length : int
            Channels and ``L``.
        dt : float
            Sample period.

        Returns
        -------
        LinearForm

        Examples
        --------
        >>> from linpred.loop.form import LinearForm
        >>> form = LinearForm.from_kernel([[-1.0, 0.5]], m=1, history_length=1, dt=0.1)
        >>> form.D_w, form.H[1], form.kernel
        (array([[-1.]]), array([[0.5]]), array([[-1. ,  0.5]]))
        """
        kernel = np.asarray(kernel, dtype=float)
        n = kernel.shape[1] - history_length * m
        history = kernel[:, n:].reshape(m, history_length, m).transpose(1, 0, 2)
        return cls.build(dt, D_w=kernel[:, :n], H=np.concatenate([np.zeros((1, m, m)), history]))

    @classmethod
    def build(cls, dt: float, *, D_w: ArrayLike, measures: Literal["state", "output"] = "state",
              A_xi: ArrayLike | None = None, B_w: ArrayLike | None = None, B_r: ArrayLike | None = None,
              G: ArrayLike | None = None, C_xi: ArrayLike | None = None, D_r: ArrayLike | None = None,
              H: ArrayLike | None = None, labels: tuple[str, ...] = ()) -> LinearForm:
        """A checked form; the parts not given are zero (``q = 0``, no reference, no past inputs read).

        Parameters
        ----------
        dt : float
            Sample period, > 0.
        D_w : array_like, shape (m, p_w)
            The direct term from the measurement; fixes ``m`` and ``p_w``.
        measures : {"state", "output"}
        A_xi, B_w, B_r, G, C_xi, D_r, H : array_like, optional
            As in the class; ``G`` and ``H`` of shape ``(L + 1, ., m)``.
        labels : tuple of str, optional
            Names of the entries of ``xi``.

        Returns
        -------
        LinearForm
        """
        dt = positive_scalar(dt, "dt")
        if measures not in MEASURED:
            raise ValueError(f"`measures` must be one of {MEASURED}; found {shown(measures)}.")
        D_w = real_array(D_w, "D_w", (None, None), fix="D_w is (m, p_w): one row per input channel.")
        m, p_w = D_w.shape
        q = 0 if A_xi is None else np.shape(A_xi)[0]
        given_r = D_r if D_r is not None else B_r
        p_r = 0 if given_r is None else int(np.shape(given_r)[-1])
        L = max(0 if H is None else np.shape(H)[0] - 1, 0 if G is None else np.shape(G)[0] - 1)

        def part(value: ArrayLike | None, name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
            if value is None:
                return read_only(np.zeros(shape))
            return read_only(real_array(value, name, shape).copy())

        def lagged(value: ArrayLike | None, name: str, rows: int) -> NDArray[np.float64]:
            array = np.zeros((L + 1, rows, m))
            if value is not None:
                given = real_array(value, name, (None, rows, m), fix=f"{name}[l] multiplies u_(k-l).")
                array[:given.shape[0]] = given
            return read_only(array)

        H_full = lagged(H, "H", m)
        if np.any(H_full[0] != 0):
            raise ValueError("`H[0]` must be zero: the input u_k cannot depend on itself; put the lags from 1 on "
                             "in H[1], H[2], ...")
        labels = _labels(labels, q)
        return cls(dt, measures, part(A_xi, "A_xi", (q, q)), part(B_w, "B_w", (q, p_w)),
                   part(B_r, "B_r", (q, p_r)), lagged(G, "G", q), part(C_xi, "C_xi", (m, q)),
                   read_only(D_w.copy()), part(D_r, "D_r", (m, p_r)), H_full, labels, True)


class LinearController(Protocol):
    """The contract of a linear sampled controller for every exact analysis: one method, ``linear_form()``.

    Any object whose ``linear_form()`` returns a :class:`LinearForm` is
    analyzed exactly (:func:`~linpred.loop_stability`,
    :func:`~linpred.mismatch_margin`, :func:`~linpred.h2_norm`, ...), and
    :func:`~linpred.simulate` runs it (an object with only this method is
    run by its form). linpred's :class:`~linpred.PredictorFeedback`,
    :class:`~linpred.NominalFeedback` (with a ``dt``),
    :class:`~linpred.ObserverPredictorFeedback` and the controllers of
    :func:`~linpred.from_control` have it.
    """

    def linear_form(self) -> LinearForm: ...  # pragma: no cover


#: The members of the older kernel contract, read when a controller has no ``linear_form``.
KERNEL_MEMBERS = ("kernel", "n", "m", "history_length", "dt")


def kernel_form(controller: Any) -> LinearForm:
    """The form of a law with the kernel members ``u_k = kernel @ [x_k; u_{k-1}; ...; u_{k-L}]``, checked.

    Parameters
    ----------
    controller : object
        With ``kernel`` (m, n + L m), ``n``, ``m``, ``history_length`` and ``dt``.

    Returns
    -------
    LinearForm
    """
    if controller.dt is None:
        raise ValueError(f"`controller` {controller!r} has no sample period (dt=None), and the sampled loop needs "
                         "one: build it with its period, e.g. linpred.NominalFeedback(K, dt=0.01).")
    n, m, L = controller.n, controller.m, controller.history_length
    kernel = real_array(controller.kernel, "controller.kernel", (m, n + L * m),
                        fix=f"The kernel of a law on n = {n} states, m = {m} inputs and L = {L} lags is (m, n + L m).")
    return LinearForm.from_kernel(kernel, m, L, controller.dt)


def linear_form_of(controller: Any) -> LinearForm:
    """The :class:`LinearForm` of a linear sampled controller, or one clear error saying what to provide.

    The controller's ``linear_form()`` (the :class:`LinearController`
    contract); for an object without it, the members of a kernel law
    (``kernel``, ``n``, ``m``, ``history_length``, ``dt``). A form is its own.

    Parameters
    ----------
    controller : object

    Returns
    -------
    LinearForm

    Raises
    ------
    TypeError
        Neither ``linear_form()`` nor a kernel, or a ``linear_form()`` that returns something else.
    ValueError
        A kernel law without a sample period, or a kernel of the wrong shape.

    Examples
    --------
    >>> import linpred
    >>> from linpred.loop.form import linear_form_of
    >>> linear_form_of(linpred.NominalFeedback([[-2.0]], dt=0.1)).D_w
    array([[-2.]])
    """
    if isinstance(controller, LinearForm):
        return controller
    method = getattr(controller, "linear_form", None)
    if callable(method):
        form = method()
        if not isinstance(form, LinearForm):
            raise TypeError(f"`controller.linear_form()` must return a linpred.loop.form.LinearForm (build it with "
                            f"LinearForm.build(dt, D_w=..., ...)); {type(controller).__name__}'s returned "
                            f"{type(form).__name__}.")
        return form
    if getattr(controller, "kernel", None) is not None and all(hasattr(controller, name) for name in KERNEL_MEMBERS):
        return kernel_form(controller)
    raise TypeError(f"`controller` must be a linear sampled controller: an object with a method `linear_form()` that "
                    f"returns a linpred.loop.form.LinearForm (linpred.PredictorFeedback, linpred.NominalFeedback, "
                    f"linpred.ObserverPredictorFeedback and linpred.from_control(...) have one), or a kernel law with "
                    f"`kernel`, `n`, `m`, `history_length` and `dt`; found {type(controller).__name__}. The exact loop "
                    "analysis is for linear plants and linear controllers; study a nonlinear loop by simulation.")
