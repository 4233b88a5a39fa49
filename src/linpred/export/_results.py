"""What :func:`~linpred.export_c` returns: the files it wrote, what the code costs and what it guarantees."""

import pathlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._result import Result
from ..analysis.sampled.stability import LoopStability

__all__ = ["CExport", "FormCExport", "ObserverCExport"]


@dataclass(frozen=True, eq=False, repr=False)
class CExport(Result):
    """What :func:`~linpred.export_c` wrote, and what the code costs and guarantees.

    Attributes
    ----------
    name : str
        The C prefix: ``NAME_state``, ``NAME_init``, ``NAME_load_history``,
        ``NAME_step``; the macros are ``NAME_N`` etc. in upper case.
    dtype : str
        ``"double"`` or ``"float"``.
    header, source : pathlib.Path
        ``NAME.h`` and ``NAME.c``.
    n, m, history_length : int
        States, inputs, and ``L``, the lags per channel of ``NAME_load_history``'s array.
    depths : numpy.ndarray of int, shape (m,)
        Past inputs kept per channel (the deepest lag its kernel reads).
    nonzeros : int
        Stored kernel weights (structural zeros skipped).
    flops : int
        Floating-point operations per step (a multiply and an add per weight).
    state_bytes : int
        ``sizeof(NAME_state)`` with a 4-byte ``unsigned int``, padding included.
    kernel_bytes : int
        Size of the stored weights.
    rounding_bound : numpy.ndarray, shape (m,)
        ``beta_i``: the code's ``|u_i - u_i^exact| <= beta_i ||[x_k; u_{k-1}; ...; u_{k-L}]||_inf``,
        the error of the double-precision kernel itself (the controller's
        conditioning analysis) plus the rounding of the evaluation in `dtype`.
    kernel_norm : numpy.ndarray, shape (m,)
        ``||W_i||_1``, the kernel's own size (the largest ``|u_i|`` per unit
        ``||z||_inf``): a bound beyond it leaves no correct digit.
    stability : LoopStability or None
        The exact sampled loop of the plant with the kernel as the code
        stores it (rounded to ``float`` in single precision); None without a
        plant.
    stability_double : LoopStability or None
        The same loop with the double-precision kernel.

    Examples
    --------
    >>> import tempfile, linpred
    >>> sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = linpred.export_c(ctrl, tmp, dtype="float")
    >>> out.depths, out.nonzeros, out.state_bytes
    (array([3]), 4, 16)
    >>> round(out.spectral_radius, 6), round(out.spectral_radius_double, 6)
    (0.894829, 0.894829)
    """

    name: str
    dtype: str
    header: pathlib.Path
    source: pathlib.Path
    n: int
    m: int
    history_length: int
    depths: np.ndarray
    nonzeros: int
    flops: int
    state_bytes: int
    kernel_bytes: int
    rounding_bound: np.ndarray
    kernel_norm: np.ndarray
    stability: LoopStability | None
    stability_double: LoopStability | None

    _repr_fields = ("name", "dtype", "nonzeros", "state_bytes", "spectral_radius")

    @property
    def spectral_radius(self) -> float:
        """Spectral radius of the loop the code runs (NaN without a plant)."""
        return np.nan if self.stability is None else self.stability.spectral_radius

    @property
    def spectral_radius_double(self) -> float:
        """Spectral radius of the loop with the double-precision kernel (NaN without a plant)."""
        return np.nan if self.stability_double is None else self.stability_double.spectral_radius

    @property
    def summary(self) -> str:
        """What was written, its size, and its accuracy and stability."""
        baseline = 8 * (self.n + self.history_length * self.m)
        lines = [f"Wrote {self.header.name} and {self.source.name} ({self.dtype}) in {self.header.parent}: "
                 f"n={self.n}, m={self.m}, held inputs per channel {self.depths.tolist()}.",
                 f"State {self.state_bytes} B (8 (n + L m) = {baseline} B), kernel {self.nonzeros} weights "
                 f"({self.kernel_bytes} B), {self.flops} flops per step.",
                 f"Rounding bound |u_i - u_i^exact| <= beta_i ||[x_k; u_(k-1); ...]||_inf, beta = "
                 f"{np.array2string(self.rounding_bound, precision=3)} (kernel size ||W_i||_1 = "
                 f"{np.array2string(self.kernel_norm, precision=3)})."]
        if self.stability is None:
            lines.append("Loop stability not computed: no plant (pass plant=... for a NominalFeedback), or "
                         "stability=False.")
        else:
            verdict = "stable" if self.stability.stable else "UNSTABLE"
            stored = f"Sampled loop with the kernel as stored ({self.dtype}): {verdict}, spectral radius " \
                     f"{self.spectral_radius:.12g}"
            lines.append(f"{stored}." if self.dtype == "double" else
                         f"{stored}; with the double kernel {self.spectral_radius_double:.12g} (the rounding to "
                         f"{self.dtype} moves it by {self.spectral_radius - self.spectral_radius_double:+.3g}).")
        return "\n".join(lines)


@dataclass(frozen=True, eq=False, repr=False)
class ObserverCExport(CExport):
    """What :func:`~linpred.export_c` wrote for an :class:`~linpred.ObserverPredictorFeedback`.

    A :class:`~linpred.results.CExport` whose counts include the observer, with the
    bound of the next estimate beside that of ``u_k``.

    Attributes
    ----------
    name, dtype, header, source, n, m, history_length, depths
        As :class:`~linpred.results.CExport` (``depths``: per channel the deepest
        lag either map reads).
    nonzeros, flops, kernel_bytes : int
        Stored weights of both maps, ``L`` and ``B_0``; their flops per
        step; their size.
    state_bytes : int
        ``sizeof(NAME_state)``: the estimate, the rings and their heads.
    rounding_bound, kernel_norm : numpy.ndarray, shape (m,)
        ``beta_i`` and ``||W_u,i||_1``, of ``u_k`` (as :class:`~linpred.results.CExport`, with ``xi_k`` for ``x_k``).
    stability, stability_double : LoopStability or None
        The exact loop of the plant (sensors included) with the maps as
        stored, and with the double maps; None with ``stability=False``.
    p : int
        Measured outputs, the length of ``y`` in ``NAME_step``.
    observer_delay : float
        ``Dy``: the estimate is of ``x(t_k - Dy)``.
    estimate_bound : numpy.ndarray, shape (n,)
        ``eta_i``: the code's next estimate is within ``eta_i ||[xi_k;
        u_{k-1}; ...; u_{k-L}; y_k]||_inf`` of the exact one from the same
        data (one step; the double maps' own error included).
    estimate_norm : numpy.ndarray, shape (n,)
        The size of that map per row (``||W_xi,i||_1 + ||L_i||_1 + ||B_0,i||_1 max_j ||W_u,j||_1``).

    Examples
    --------
    >>> import tempfile, linpred
    >>> plant = linpred.DelaySystem([[0.5]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
    >>> ctrl = linpred.ObserverPredictorFeedback(plant, [[-2.0]], dt=0.1, observer_poles=[-4.0])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = linpred.export_c(ctrl, tmp, name="obs", dtype="float")
    >>> out.p, out.depths, out.state_bytes            # the estimate and 3 past inputs, one ring head
    (1, array([3]), 20)
    >>> bool(out.estimate_bound[0] < 1e-5 * out.estimate_norm[0]), out.stability.stable
    (True, True)
    """

    p: int
    observer_delay: float
    estimate_bound: NDArray[np.float64]
    estimate_norm: NDArray[np.float64]

    @property
    def summary(self) -> str:
        """What was written, its size, its accuracy (input and estimate) and the loop's stability."""
        lines = super().summary.split("\n")
        lines[0] = (f"Output feedback (observer of x(t - {self.observer_delay:g}) from p={self.p} measured "
                    f"output(s), then predictor feedback): " + lines[0])
        lines[1] = lines[1].replace("), kernel ", "), maps ")
        lines[2] = lines[2].replace("[x_k;", "[xi_k;")
        lines.insert(3, f"Next estimate: |xi_i - xi_i^exact| <= eta_i ||[xi_k; u_(k-1); ...; y_k]||_inf, eta = "
                        f"{np.array2string(self.estimate_bound, precision=3)} (map size "
                        f"{np.array2string(self.estimate_norm, precision=3)}).")
        return "\n".join(lines)


@dataclass(frozen=True, eq=False, repr=False)
class FormCExport(CExport):
    """What :func:`~linpred.export_c` wrote for a controller with a state of its own or a reference input.

    A :class:`~linpred.results.CExport` of the controller's linear form
    (``NAME_step(s, w, r, u)``, ``NAME_load_xi``, ``NAME_xi``), with the
    bound of the next state beside that of ``u_k``.

    Attributes
    ----------
    name, dtype, header, source, m, history_length, depths
        As :class:`~linpred.results.CExport` (``depths``: per channel the deepest
        lag either map reads).
    n : int
        The length of ``w_k`` (``NAME_W``): the plant's states when the
        controller measures the state, its measured outputs otherwise.
    nonzeros, flops, kernel_bytes : int
        Stored weights of both maps; their flops per step; their size.
    state_bytes : int
        ``sizeof(NAME_state)``: ``xi``, the rings and their heads.
    rounding_bound, kernel_norm : numpy.ndarray, shape (m,)
        ``beta_i`` and the size of the map of ``u_i``: the code's ``|u_i -
        u_i^exact| <= beta_i ||[xi_k; w_k; r_k; u_{k-1}; ...; u_{k-L}]||_inf``,
        the exact value computed from the form's double matrices.
    stability, stability_double : LoopStability or None
        The exact loop of the plant with the maps as stored, and with the
        double ones; None without a plant or with ``stability=False``.
    q : int
        Dimension of the controller's own state ``xi`` (``NAME_Q``).
    p_r : int
        References ``r_k`` (``NAME_R``; 0: ``r`` is not read).
    measures : {"state", "output"}
        What ``w_k`` is.
    lags : tuple of int
        The lags ``l >= 1`` whose past inputs the maps read (``H_l`` or ``G_l`` nonzero).
    state_bound : numpy.ndarray, shape (q,)
        ``eta_i``: the code's next state is within ``eta_i ||[xi_k; w_k;
        r_k; u_{k-1}; ...]||_inf`` of the exact one from the same data.
    state_norm : numpy.ndarray, shape (q,)
        The size of that map per row.

    Examples
    --------
    >>> import tempfile, linpred
    >>> plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.3], C=[[1.0]])
    >>> ctrl = linpred.TrackingFeedback(plant, [[-1.0, 2.0]], 0.1, outputs=0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = linpred.export_c(ctrl, tmp, name="pi", dtype="float")
    >>> out.q, out.p_r, out.lags, out.depths   # the integrator; u_(k-1..k-3) read
    (1, 1, (1, 2, 3), array([3]))
    >>> bool(out.state_bound[0] < 1e-5 * out.state_norm[0]), out.stability.stable
    (True, True)
    """

    q: int
    p_r: int
    measures: str
    lags: tuple[int, ...]
    state_bound: NDArray[np.float64]
    state_norm: NDArray[np.float64]

    @property
    def summary(self) -> str:
        """What was written, its size, its accuracy (input and next state) and the loop's stability."""
        lines = super().summary.split("\n")
        what = "the state" if self.measures == "state" else "the measured outputs"
        lines[0] = (f"A controller with a state of its own (q={self.q}, p_r={self.p_r} reference(s), reading {what}): "
                    + lines[0].replace(f"n={self.n}, ", f"w of length {self.n}, "))
        lines[1] = (f"State {self.state_bytes} B (8 (q + L m) = {8 * (self.q + self.history_length * self.m)} B), "
                    f"maps {self.nonzeros} weights ({self.kernel_bytes} B), {self.flops} flops per step.")
        lines[2] = lines[2].replace("[x_k;", "[xi_k; w_k; r_k;")
        if self.q:
            lines.insert(3, f"Next state: |xi_i - xi_i^exact| <= eta_i ||[xi_k; w_k; r_k; u_(k-1); ...]||_inf, eta = "
                            f"{np.array2string(self.state_bound, precision=3)} (map size "
                            f"{np.array2string(self.state_norm, precision=3)}).")
        return "\n".join(lines)
