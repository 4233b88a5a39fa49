"""The predictor loop and the loop closed without prediction, side by side; or several named controllers.

With a dict of named controllers, :func:`compare` gives their
:class:`~linpred.analysis.scorecard.Scorecard` (exact analyses and runs in
one table). With one predictor controller it builds its uncompensated
twin itself, ``NominalFeedback(K, dt=controller.dt)``: ``u(t_k) = K x(t_k)``
applied through the delays as if there were none. ``K`` is the predictor's
own gain, or another one (``uncompensated_gain=``), for instance a gain
tuned for the delayed loop without prediction, so that the best each loop
can do is put side by side.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._result import Result
from .._validation import check_gain, read_only
from ..linear.controllers import NominalFeedback, PredictorFeedback
from ..loop.result import SimulationResult
from ..loop.simulate import simulate
from ..linear.system import DelaySystem
from ._gain import read_controller
from .delay_equation.margin import DelayMargin, delay_margin
from .delay_equation.roots import CharacteristicRoots, uncompensated_roots
from .scorecard import Scorecard, scorecard

__all__ = ["Comparison", "compare"]


def _matrix(K: NDArray[np.float64]) -> str:
    """A gain as it reads in a summary line: its entries when small, else its norm."""
    if K.size <= 6:
        return "[" + ", ".join("[" + ", ".join(f"{v:.4g}" if v else "0" for v in row) + "]" for row in K) + "]"
    return f"of norm {np.linalg.norm(K, 2):.4g}"


def _same_model(model: object, plant: DelaySystem) -> bool:
    """Whether `model` has the matrices and delays of `plant` (a controller built on the plant itself)."""
    return isinstance(model, DelaySystem) and all(
        np.array_equal(a, b) for a, b in ((model.A, plant.A), (model.B, plant.B), (model.delays, plant.delays)))


@dataclass(frozen=True, eq=False, repr=False)
class Comparison(Result):
    """The predictor loop and the loop without prediction, simulated and analyzed side by side.

    Attributes
    ----------
    predictor, uncompensated : SimulationResult
        The run with the predictor controller and the run with its
        uncompensated twin :class:`~linpred.NominalFeedback` (``u = K x``
        applied as if there were no delay), same initial data and sample period.
    roots : CharacteristicRoots
        Rightmost roots of the uncompensated loop
        ``X' = A X + sum_i b_i k_i^T X(t - D_i)`` (with `uncompensated_gain`).
    delay_margin : DelayMargin
        Common delay scale at which the uncompensated loop loses stability
        (:func:`~linpred.delay_margin`; above 1 means stable as is; ``float()``
        gives the number), with its critical delays in seconds.
    closed_loop_eigenvalues : numpy.ndarray
        ``eig(A + B K)`` for the predictor's gain, decreasing real part: the
        spectrum of the predictor loop after the longest delay.
    gain : numpy.ndarray, shape (m, n)
        The predictor's gain ``K``.
    uncompensated_gain : numpy.ndarray, shape (m, n)
        The gain of the loop without prediction (`gain` unless another one
        was given).
    note : str
        What else the reader must know (a controller built on another model
        than the plant), or ``""``.

    Examples
    --------
    >>> import linpred
    >>> plant = linpred.DelaySystem([[0.0]], [[1.0]], [1.0])
    >>> both = linpred.compare(plant, linpred.PredictorFeedback(plant, [[-2.0]], dt=0.01), [1.0], T=5.0, count=2)
    >>> round(float(both.delay_margin), 4)  # x' = -2 x(t - c): stable while c < pi / 4
    0.7854
    >>> both.predictor.success and both.uncompensated.success
    True
    """

    predictor: SimulationResult
    uncompensated: SimulationResult
    roots: CharacteristicRoots
    delay_margin: DelayMargin
    closed_loop_eigenvalues: NDArray[np.complex128]
    gain: NDArray[np.float64]
    uncompensated_gain: NDArray[np.float64]
    note: str = ""

    @property
    def same_gain(self) -> bool:
        """Whether both loops use the same gain."""
        return bool(np.array_equal(self.gain, self.uncompensated_gain))

    @property
    def summary(self) -> str:
        """A few lines comparing the two loops, and which gain each one uses."""
        compensated = self.closed_loop_eigenvalues[0].real
        uncompensated = self.roots.abscissa

        def verdict(abscissa: float) -> str:
            return "stable" if abscissa < 0 else "unstable"

        def final(run: SimulationResult) -> str:
            return f"|x| = {np.linalg.norm(run.x[:, -1]):.3g} at t = {run.t[-1]:g}" + (
                "" if run.success else f" ({run.status})")

        margin = self.delay_margin
        critical = (f" (critical delays {', '.join(f'{d:.4g}' for d in margin.critical_delays)} s)"
                    if 0 < margin.margin < np.inf else "")
        other = ("the same K" if self.same_gain else
                 f"its own gain K_u = {_matrix(self.uncompensated_gain)}, "
                 f"max Re eig(A + B K_u) = {self._delay_free_abscissa():.4g}")
        scan = "" if margin.complete else " (incomplete scan)"
        return "\n".join([
            (f"predictor (K = {_matrix(self.gain)}): spectral abscissa {compensated:.4g} of A + B K "
             f"({verdict(compensated)}); {final(self.predictor)}"),
            (f"uncompensated ({other}): rightmost root {self.roots.roots[0]:.4g} ({verdict(uncompensated)}), "
             f"delay margin {margin:.4g}{critical}{scan}; {final(self.uncompensated)}"),
        ] + ([self.note] if self.note else []))

    def _delay_free_abscissa(self) -> float:
        plant = self.uncompensated.system
        assert isinstance(plant, DelaySystem), "compare runs both loops on its DelaySystem `plant`"
        return float(np.linalg.eigvals(plant.A + plant.B @ self.uncompensated_gain).real.max())

    def __repr__(self) -> str:
        return (f"Comparison(predictor_abscissa={self.closed_loop_eigenvalues[0].real:.4g}, "
                f"uncompensated_abscissa={self.roots.abscissa:.4g}, delay_margin={self.delay_margin:.4g}, "
                f"same_gain={self.same_gain})")


@overload
def compare(plant: DelaySystem, controller: Mapping[str, Any], x0: None = None, T: float | None = None, *,
            load: ArrayLike = 1.0, margin: bool = True) -> Scorecard: ...  # pragma: no cover


@overload
def compare(plant: DelaySystem, controller: PredictorFeedback, x0: ArrayLike, T: float, *,
            u_history: ArrayLike | None = None, count: int = 10, N: int | None = None,
            max_scale: float | None = None,
            uncompensated_gain: ArrayLike | None = None) -> Comparison: ...  # pragma: no cover


def compare(plant: DelaySystem, controller: Any, x0: ArrayLike | None = None, T: float | None = None, *,
            u_history: ArrayLike | None = None, count: int = 10,
            N: int | None = None, max_scale: float | None = None,
            uncompensated_gain: ArrayLike | None = None, load: ArrayLike = 1.0,
            margin: bool = True) -> Comparison | Scorecard:
    """Simulate and analyze the predictor loop beside the same gain (or another) applied without prediction.

    With a dict of named controllers instead,
    ``compare(plant, {"predictor": c1, "filtered Smith": c2, "PI": c3}, T=30.0)``
    returns their :class:`~linpred.analysis.scorecard.Scorecard`: for each,
    the spectral radius and decay rate of the exact loop, the load-step
    response from rest (IAE, peak, settling time, peak input), the unit
    setpoint response (for a controller that reads a reference), the
    H-infinity norm from the load to the state, the mismatch margin and the
    H2 gain from measurement noise to the input, each from the exact lifted
    loop or a run (``scorecard.sources`` says which). ``x0`` is not taken
    there (the runs start at rest); `load` and `margin` are its options.

    The uncompensated twin is ``NominalFeedback(K, dt=controller.dt)`` with
    ``K = controller.gain``, or ``K = uncompensated_gain`` when given. Both
    loops run from the same initial data at the controller's sample period.

    Parameters
    ----------
    plant : DelaySystem
        The plant.
    controller : PredictorFeedback
        The predictor controller (any linear controller with ``gain``,
        ``dt`` and a kernel that predicts).
    x0 : array_like, shape (n,)
        Initial state of both runs.
    T : float
        Final time of both runs (see :func:`~linpred.simulate`).
    u_history : sequence of length m, optional
        Inputs before ``t = 0``, for both runs (see :func:`~linpred.simulate`).
    count, N : int, optional
        Number of uncompensated roots and collocation size
        (see :func:`~linpred.uncompensated_roots`).
    max_scale : float, optional
        See :func:`~linpred.delay_margin`.
    uncompensated_gain : array_like, shape (m, n), optional
        Gain of the loop without prediction, when it is not the predictor's:
        for instance one tuned for the delayed loop (``u = K x``).
    load : float or array_like, shape (m,), optional
        With a dict: the load step on each input channel (default 1).
    margin : bool, optional
        With a dict: whether to compute the mismatch margins (default True).

    Returns
    -------
    Comparison or Scorecard
        A :class:`~linpred.results.Comparison` for one controller, a
        :class:`~linpred.analysis.scorecard.Scorecard` for a dict.

    Raises
    ------
    TypeError
        If `plant` is not a DelaySystem or `controller` is not a linear
        controller with a gain (a nonlinear one, a bare matrix).
    ValueError
        If `controller` has no sample period, does not predict (a
        NominalFeedback: compare builds that one itself), or a gain has the
        wrong shape.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> plant = linpred.DelaySystem([[0, 1], [0, 0]], np.eye(2), [0.4, 0.9])
    >>> K = np.array([[-2.5, 0.0], [0.0, -3.0]])  # eig(A + B K) = -2.5, -3
    >>> controller = linpred.PredictorFeedback(plant, K, dt=0.01)
    >>> both = linpred.compare(plant, controller, [1.0, 1.0], T=10.0, count=4)
    >>> print(both.summary)
    predictor (K = [[-2.5, 0], [0, -3]]): spectral abscissa -2.5 of A + B K (stable); |x| = 2.6e-10 at t = 10
    uncompensated (the same K): rightmost root 0.4334+1.984j (unstable), delay margin 0.5818
    (critical delays 0.2327, 0.5236 s); |x| = 76.9 at t = 10

    ``x_2' = -3 x_2(t - 0.9 c)`` fails at ``c = pi / (2 * 3 * 0.9)``. A quarter of the gain, applied without
    prediction, keeps that loop stable:

    >>> print(linpred.compare(plant, controller, [1.0, 1.0], T=10.0, count=4, uncompensated_gain=K / 4).summary)
    predictor (K = [[-2.5, 0], [0, -3]]): ...
    uncompensated (its own gain K_u = [[-0.625, 0], [0, -0.75]], max Re eig(A + B K_u) = -0.625):
    rightmost root -0.6553+1.183j (stable), delay margin 2.327 (critical delays 0.9308, 2.094 s);
    |x| = 0.0029 at t = 10
    """
    if isinstance(controller, Mapping):
        given = {"x0": x0 is not None, "u_history": u_history is not None, "count": count != 10, "N": N is not None,
                 "max_scale": max_scale is not None, "uncompensated_gain": uncompensated_gain is not None}
        if any(given.values()):
            raise ValueError(f"compare with a dict of controllers runs each from rest and takes `T`, `load` and "
                             f"`margin`; found {[name for name, value in given.items() if value]}. Leave them out.")
        if T is None:
            raise ValueError("compare with a dict of controllers needs `T`, the length of the runs: "
                             "compare(plant, {...}, T=30.0).")
        return scorecard(plant, controller, T, load=load, margin=margin)
    if x0 is None or T is None:
        raise ValueError("compare(plant, controller, x0, T) needs the initial state `x0` and the final time `T`.")
    plant, K = read_controller(plant, controller, "compare")
    Ku = K if uncompensated_gain is None else check_gain(uncompensated_gain, plant.n, plant.m,
                                                           name="uncompensated_gain")
    predictor = simulate(plant, controller, x0, T, u_history=u_history)
    uncompensated = simulate(plant, NominalFeedback(Ku, dt=controller.dt), x0, T, u_history=u_history)
    eigenvalues = np.linalg.eigvals(plant.A + plant.B @ K).astype(complex)
    eigenvalues = eigenvalues[np.lexsort((-eigenvalues.imag, -eigenvalues.real))]
    model = getattr(controller, "model", None)
    note = "" if model is None or _same_model(model, plant) else (
        "The controller was built on another model than `plant`: its loop is not exactly A + B K after the longest "
        "delay; linpred.loop_stability(plant, controller) gives the exact spectrum of the sampled loop.")
    if getattr(controller, "measures", "state") == "output":
        note = " ".join(filter(None, [note, (
            "The controller estimates the state from delayed outputs: its loop also has the observer's error "
            "dynamics, beside A + B K; linpred.loop_stability(plant, controller) gives the exact spectrum.")]))
    return Comparison(predictor, uncompensated, uncompensated_roots(plant, Ku, count=count, N=N),
                      delay_margin(plant, Ku, max_scale=max_scale), read_only(eigenvalues),
                      read_only(K.copy()), read_only(np.array(Ku, dtype=float)), note)
