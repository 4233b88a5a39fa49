"""The plant: ``X'(t) = A X(t) + sum_i b_i U_i(t - D_i)``, measured as ``y_j(t) = c_j^T X(t - Dy_j)``."""

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import check_delays, check_gain, check_plant_matrices, read_only, real_array, shown, signal_names
from ..loop.plant import DelayedInputs
from .plant import SampledPlant
from .varying import VaryingSampledPlant

if TYPE_CHECKING:
    import control

__all__ = ["DelaySystem", "loop_terms", "plant_matrices"]

#: Signal names: None, a prefix, or one name per signal.
Labels = str | Sequence[str] | None


class DelaySystem(DelayedInputs):
    """A linear plant whose input channels arrive after distinct delays, and whose outputs are measured late.

    Conventions (gains ``u = K x``, channel order, array shapes): :ref:`theory-conventions`.

    ``X'(t) = A X(t) + sum_i b_i U_i(t - D_i)``, where ``b_i`` is column ``i``
    of ``B`` and ``D_i = delays[i]``; the measured outputs are
    ``y_j(t) = c_j^T X(t - Dy_j)``, ``c_j^T`` row ``j`` of ``C`` and ``Dy_j =
    output_delays[j]`` (a sensor, a network, a camera pipeline). By default
    the whole state is measured without delay (``C = I``): what the state
    feedback laws read. Instances are immutable; the matrices are read-only
    copies.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix, one column per channel.
    delays : sequence of float or DelaySchedule, length m
        Delay of each channel, in the order of the columns of `B`. Zero is
        allowed (an undelayed input), as are equal delays. A channel's delay
        may vary on a known schedule (:class:`~linpred.DelaySchedule`,
        :class:`~linpred.PeriodicDelay`): then ``time_varying`` is True,
        ``schedules`` holds them, and the analyses that need constant delays
        (and ``delays``, ``order``) refuse the plant; :func:`~linpred.simulate`,
        :class:`~linpred.PredictorFeedback`, and :func:`~linpred.loop_stability`,
        :func:`~linpred.mismatch_margin` and :func:`~linpred.stability_map`
        (periodic schedules) take it (:ref:`theory-time-varying`).
    C : array_like, shape (p, n), optional
        Output matrix, one row per measured output (strictly proper: no
        feedthrough). Default: the identity, every state measured.
    output_delays : sequence of float, length p, optional
        Sensor delay of each output, in the order of the rows of `C`
        (default: zeros). An output-feedback controller
        (:class:`~linpred.ObserverPredictorFeedback`) reads these
        measurements; the state feedback laws read the state.
    states, inputs, outputs : str or sequence of str, optional
        Signal names, as in python-control: a list of names, or a prefix
        (default ``"x"``, ``"u"`` and ``"y"``, giving ``x[0], x[1], ...``).
        Results, plots and summaries use them.

    Attributes
    ----------
    A, B, C : numpy.ndarray
    delays : numpy.ndarray, shape (m,)
        In the user's channel order.
    output_delays : numpy.ndarray, shape (p,)
        In the order of the rows of ``C``.
    order : numpy.ndarray of int, shape (m,)
        Stable permutation that sorts the channels by ascending delay:
        ``delays[order]`` is nondecreasing and equal delays keep their order.
    n, m, p : int
        Numbers of states, inputs and measured outputs.
    state_labels, input_labels, output_labels : tuple of str
        Signal names.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0, 1], [0, 0]], [[0, 1], [1, 0]], [0.7, 0.2])
    >>> sys.n, sys.m, sys.p
    (2, 2, 2)
    >>> sys.order
    array([1, 0])

    A position measured 0.1 s late:

    >>> late = linpred.DelaySystem([[0, 1], [0, 0]], [[0], [1]], [0.2], C=[[1, 0]], output_delays=[0.1])
    >>> late.p, late.output_delays
    (1, array([0.1]))
    """

    __slots__ = ("_A", "_B", "_C", "_output_delays", "_outputs")

    def __init__(self, A: ArrayLike, B: ArrayLike, delays: ArrayLike, *, C: ArrayLike | None = None,
                 output_delays: ArrayLike | None = None, states: Labels = None, inputs: Labels = None,
                 outputs: Labels = None) -> None:
        # Converted first so that a ragged or non-numeric A is named before its shape is read.
        state = real_array(A, "A", (None, None), fix="The state matrix must be square, n x n.")
        if state.shape[0] == 0:
            raise ValueError(f"`A` must have at least one state; found shape {state.shape}. A plant without states "
                             "has nothing to predict: give its state-space matrices.")
        state, inputs_matrix = check_plant_matrices(state, B)
        self._A = read_only(state)
        self._B = read_only(inputs_matrix)
        n, m = state.shape[0], inputs_matrix.shape[1]
        self._set_inputs(delays, m, n, states, inputs)
        if C is None:
            output = np.eye(n)
        else:
            rows = np.shape(C)[0] if np.ndim(C) == 2 else None
            output = real_array(C, "C", (rows, n), fix=f"C needs one column per state ({n}) and one row per measured "
                                                       "output; for a single output use C.reshape(1, -1).")
            if output.shape[0] == 0:
                raise ValueError(f"`C` must have at least one row (one measured output); found shape {output.shape}. "
                                 "Leave C out to measure the whole state.")
        self._C = read_only(output)
        p = output.shape[0]
        self._output_delays = (read_only(np.zeros(p)) if output_delays is None
                               else check_delays(output_delays, p, "output_delays", outputs=True))
        self._outputs = signal_names(outputs, p, "y", "outputs")

    @classmethod
    def from_statespace(cls, sys: "control.StateSpace", delays: ArrayLike,
                        output_delays: ArrayLike | None = None) -> "DelaySystem":
        """Build from a continuous-time :class:`control.StateSpace`, keeping ``C`` and the signal names.

        The plant must be strictly proper (``D = 0``): a measurement
        ``y_j(t) = c_j^T X(t - Dy_j)`` has no direct term in the input.

        Parameters
        ----------
        sys : control.StateSpace
            Continuous-time system (``sys.dt`` equal to 0 or None) with ``D = 0``.
        delays : sequence of float
            One delay per input of `sys`.
        output_delays : sequence of float, optional
            One sensor delay per output of `sys` (default: zeros).

        Returns
        -------
        DelaySystem

        Examples
        --------
        >>> import control, linpred
        >>> plant = control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]], states=["p", "v"], inputs=["F"],
        ...                    outputs=["position"])
        >>> delayed = linpred.DelaySystem.from_statespace(plant, [0.5], output_delays=[0.1])
        >>> delayed.delays, delayed.state_labels, delayed.input_labels
        (array([0.5]), ('p', 'v'), ('F',))
        >>> delayed.C, delayed.output_delays, delayed.output_labels
        (array([[1., 0.]]), array([0.1]), ('position',))
        """
        import control

        if not isinstance(sys, control.StateSpace):
            raise TypeError(f"`sys` must be a control.StateSpace; found {type(sys).__name__}. "
                            "Convert with control.ss(sys) or pass A and B to DelaySystem.")
        if sys.dt is True or sys.dt not in (0, None):
            found = "unspecified sampling period (dt=True)" if sys.dt is True else f"dt={sys.dt}"
            raise ValueError(f"`sys` must be continuous-time; found a discrete-time system with {found}. "
                             "linpred samples the continuous plant itself: pass the continuous model "
                             "(for a discretized one, control.d2c may recover it).")
        plant = cls(sys.A, sys.B, delays, C=sys.C if sys.C.size else None, output_delays=output_delays,
                    states=list(sys.state_labels), inputs=list(sys.input_labels),
                    outputs=list(sys.output_labels) if sys.C.size else None)
        D = np.asarray(sys.D, dtype=float)
        if D.size and np.any(D != 0):
            i, j = np.argwhere(D != 0)[0]
            raise ValueError(f"`sys` must be strictly proper (D = 0); found a feedthrough D[{i}, {j}] = {D[i, j]:g} "
                             f"(largest |D| = {np.abs(D).max():g}). linpred's outputs are y_j(t) = c_j^T X(t - Dy_j), "
                             "with no direct term in the input. Pass control.ss(sys.A, sys.B, sys.C, 0) if the "
                             "feedthrough is negligible, or model it as a state.")
        return plant

    @property
    def A(self) -> NDArray[np.float64]:
        """State matrix, shape (n, n)."""
        return self._A

    @property
    def B(self) -> NDArray[np.float64]:
        """Input matrix, shape (n, m)."""
        return self._B

    @property
    def C(self) -> NDArray[np.float64]:
        """Output matrix, shape (p, n)."""
        return self._C

    @property
    def output_delays(self) -> NDArray[np.float64]:
        """Sensor delays, one per row of C, shape (p,)."""
        return self._output_delays

    @property
    def n(self) -> int:
        """Number of states."""
        return self._A.shape[0]

    @property
    def p(self) -> int:
        """Number of measured outputs."""
        return self._C.shape[0]

    @property
    def output_labels(self) -> tuple[str, ...]:
        """Names of the measured outputs."""
        return self._outputs

    def _rebuilt(self, delays: ArrayLike, output_delays: ArrayLike) -> "DelaySystem":
        return DelaySystem(self._A, self._B, delays, C=self._C, output_delays=output_delays, states=self._states,
                           inputs=self._inputs, outputs=self._outputs)

    def with_delays(self, delays: ArrayLike) -> "DelaySystem":
        """Return the same plant with other delays.

        Parameters
        ----------
        delays : sequence of float, length m
            The new delays, user's channel order.

        Returns
        -------
        DelaySystem
            Same matrices, sensor delays and signal names.

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [1.0])
        >>> sys.with_delays([2.0]).delays
        array([2.])
        """
        return self._rebuilt(delays, self._output_delays)

    def with_output_delays(self, output_delays: ArrayLike) -> "DelaySystem":
        """Return the same plant with other sensor delays.

        Parameters
        ----------
        output_delays : sequence of float, length p
            The new sensor delays, in the order of the rows of ``C``.

        Returns
        -------
        DelaySystem
            Same matrices, input delays and signal names.

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [1.0], C=[[1.0]], output_delays=[0.1])
        >>> sys.with_output_delays([0.3]).output_delays
        array([0.3])
        """
        return self._rebuilt(self._delay_values(), output_delays)

    def sampled(self, dt: float, *, substeps: int = 1) -> "SampledPlant | VaryingSampledPlant":
        """The plant over one sample period, exactly: what :func:`~linpred.simulate` advances.

        Parameters
        ----------
        dt : float
            Sample period.
        substeps : int, optional
            Must be 1: a linear plant is integrated exactly, not by steps.

        Returns
        -------
        SampledPlant or VaryingSampledPlant
            With ``advance(t, x, held, d)`` (see ``linpred.linear.plant.SampledPlant``;
            ``linpred.linear.varying.VaryingSampledPlant`` for delay schedules).

        Examples
        --------
        >>> import linpred
        >>> linpred.DelaySystem([[0.0]], [[1.0]], [0.15]).sampled(0.1).max_lag   # 1.5 samples: u_{k-1}, u_{k-2}
        2
        """
        if substeps != 1:
            raise ValueError(f"`substeps` applies to nonlinear plants only (RK4 steps); found "
                             f"substeps={shown(substeps)} for a linear plant, which is integrated exactly. "
                             "Leave it at 1.")
        if self.time_varying:
            return VaryingSampledPlant(self, dt)
        return SampledPlant(self, dt)

    def _key(self) -> tuple[Any, ...]:
        return (self._A.shape, self._A.tobytes(), self._B.tobytes(), self._delay_key(), self._states,
                self._inputs, self._C.shape, self._C.tobytes(), self._output_delays.tobytes(), self._outputs)

    def __eq__(self, other: object) -> bool:
        """Equal plants have the same matrices, input and sensor delays, and signal names."""
        return isinstance(other, DelaySystem) and type(other) is type(self) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def _measures_state(self) -> bool:
        """Whether the outputs are the whole state, undelayed (the default)."""
        return self._C.shape == (self.n, self.n) and np.array_equal(self._C, np.eye(self.n)) and \
            not np.any(self._output_delays)

    def __repr__(self) -> str:
        outputs = "" if self._measures_state() else f", p={self.p}, output_delays={self._output_delays.tolist()}"
        return f"DelaySystem(n={self.n}, m={self.m}, delays=[{', '.join(self._delay_text())}]{outputs})"

    def __str__(self) -> str:
        def block(name: str, matrix: NDArray[np.float64]) -> str:
            rows = np.array2string(matrix, precision=6, suppress_small=True, max_line_width=100).splitlines()
            return "\n".join([f"{name} = {rows[0]}"] + [" " * (len(name) + 3) + row for row in rows[1:]])

        delays = ", ".join(f"{label}: {delay}" for label, delay in zip(self._inputs, self._delay_text()))
        sensed = ", ".join(f"{label}: {delay:g}" for label, delay in zip(self._outputs, self._output_delays))
        return "\n".join(["<DelaySystem>: X'(t) = A X(t) + sum_i b_i U_i(t - D_i)",
                          f"Inputs ({self.m}): {list(self._inputs)}", f"States ({self.n}): {list(self._states)}",
                          f"Delays: {delays}",
                          f"Outputs ({self.p}): {list(self._outputs)}, y_j(t) = c_j^T X(t - Dy_j)",
                          f"Output delays: {sensed}", "", block("A", self._A), "", block("B", self._B), "",
                          block("C", self._C)])


def loop_terms(sys: DelaySystem, K: ArrayLike) -> tuple[NDArray[np.float64], list[tuple[NDArray[np.float64], float]]]:
    """``(A, [(b_i k_i^T, D_i), ...])`` of the uncompensated loop ``U_i(t) = k_i^T X(t)``."""
    if not isinstance(sys, DelaySystem):
        raise TypeError(f"`sys` must be a linpred.DelaySystem; found {type(sys).__name__}. "
                        "Build one with DelaySystem(A, B, delays).")
    K = check_gain(K, sys.n, sys.m)
    return sys.A, [(np.outer(sys.B[:, i], K[i]), sys.delays[i]) for i in range(sys.m)]


def plant_matrices(plant: Any, name: str = "plant") -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the checked ``A`` (n, n) and ``B`` (n, m) of a plant given in any of the accepted forms.

    Parameters
    ----------
    plant : DelaySystem, control.StateSpace or (A, B)
        A :class:`~linpred.DelaySystem`, a continuous-time
        :class:`control.StateSpace`, or a tuple or list of two arrays.
    name : str, optional
        Argument name used in the messages.

    Returns
    -------
    A, B : numpy.ndarray
    """
    import control

    if isinstance(plant, DelaySystem):
        return plant.A, plant.B
    if isinstance(plant, control.StateSpace):
        if plant.dt not in (0, None):
            raise ValueError(f"`{name}` must be continuous-time; found a discrete-time StateSpace with "
                             f"dt={plant.dt}. Pass the continuous model.")
        return check_plant_matrices(plant.A, plant.B)
    if isinstance(plant, (tuple, list)) and len(plant) == 2:
        return check_plant_matrices(*plant)
    found = f"a {type(plant).__name__} of length {len(plant)}" if isinstance(plant, (tuple, list)) else \
        type(plant).__name__
    raise TypeError(f"`{name}` must be a linpred.DelaySystem, a control.StateSpace or a pair (A, B); found "
                    f"{found}. For matrices, pass them as one argument: f((A, B), ...).")
