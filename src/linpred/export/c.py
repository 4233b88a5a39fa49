"""The sampled controller as C code: ``NAME.h`` and ``NAME.c``, with what its precision costs.

A linear sampled law ``u_k = W [x_k; u_{k-1}; ...; u_{k-L}]`` is one
matrix-vector product over the state and a ring buffer of past inputs, which
is what embedded code wants: :func:`export_c` writes it as C99 without
dynamic memory (the structure is in :mod:`linpred.export._plan`, the text in
:mod:`linpred.export._templates`). Single precision stores the kernel rounded
to ``float``; the loop that code runs is the plant with the rounded kernel,
whose exact stability is computed beside the double kernel's.
"""

import os
import pathlib
import textwrap
import warnings
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._version import __version__
from ..analysis.sampled.stability import LoopStability, loop_stability
from ..errors import ConditioningWarning
from ..linear.controllers import LinearFeedback
from ..linear.observer import ObserverPredictorFeedback
from ..linear.system import DelaySystem
from . import _checks, _plan, _templates
from ._results import CExport
from .._validation import shown

__all__ = ["export_c"]

DTYPES = tuple(_plan.PRECISIONS)


def _stability(plant: DelaySystem, controller: Any, stored: Any, dtype: str) -> tuple[LoopStability, LoopStability]:
    """The loop with the maps as stored (`stored`: a law the analysis reads), and with the double ones.

    In double both are the same object.
    """
    double = loop_stability(plant, controller)
    if dtype == "double":
        return double, double
    rounded = loop_stability(plant, stored)
    if double.stable and not rounded.stable:
        warnings.warn(f"export_c: the loop with the kernel rounded to {dtype} is unstable (spectral radius "
                      f"{rounded.spectral_radius:.10g}) while the double kernel's is stable "
                      f"({double.spectral_radius:.10g}). Use dtype='double'.", ConditioningWarning, stacklevel=3)
    return rounded, double


def _construction(controller: Any) -> NDArray[np.float64]:
    """Per output, the error of the double-precision kernel itself: ``||k_i||_1 beta_i`` of the predictions.

    ``u_i = k_i^T P_i`` and the conditioning analysis bounds each computed
    ``P_i`` by ``beta_i ||z||_inf`` (``rounding_bound``); its dot-product part
    covers the contraction with ``k_i``, which replaces evaluating ``H_i z``.
    A law without ``rounding_bound`` (:class:`~linpred.NominalFeedback`:
    the kernel is the gain) adds nothing.
    """
    bound = getattr(controller, "rounding_bound", None)
    gain = getattr(controller, "gain", None)
    if bound is None or gain is None:
        return np.zeros(controller.m)
    return np.abs(np.asarray(gain, dtype=float)).sum(axis=1) * np.asarray(bound, dtype=float)


def _refuse_float(bound: NDArray[np.float64], norms: NDArray[np.float64], kernel: NDArray[np.float64],
                  construction: NDArray[np.float64]) -> NoReturn:
    """Raise the ValueError of a kernel that single precision cannot carry, saying why."""
    worst = int(np.argmax(bound / np.where(norms > 0, norms, np.inf)))
    with np.errstate(over="ignore"):
        biggest = float(np.abs(kernel[worst]).max())
        overflow = np.isinf(np.float32(biggest))
    if overflow:
        reason = (f"its weights reach {biggest:.3g}, beyond the largest float {float(np.finfo(np.float32).max):.3g}: "
                  "in single precision they are infinite")
    elif construction[worst] >= norms[worst]:
        reason = (f"the double-precision kernel itself is that inaccurate ({construction[worst]:.3g} = ||k_i||_1 "
                  "times the controller's rounding_bound: the prediction horizon is too long for floating point), "
                  "and single precision cannot restore it")
    else:
        reason = "its sum has too many terms for single precision"
    raise ValueError(
        f"dtype='float' refused: the rounding bound of output {worst} in single precision, {bound[worst]:.3g} per "
        f"unit of the data, exceeds the kernel's own size ||W_{worst}||_1 = {norms[worst]:.3g}, so the float code "
        f"would have no correct digit: {reason}. Use dtype='double'.")


def _matrix(a: ArrayLike, indent: int) -> str:
    """`a` as nested lists of round-trip decimals, continued lines indented to `indent` columns."""
    text = np.array2string(np.asarray(a, dtype=float), separator=", ", max_line_width=100 - indent,
                           formatter={"float_kind": lambda v: repr(float(v))})
    return text.replace("\n", "\n" + " " * indent)


def _up(values: ArrayLike) -> NDArray[np.float64]:
    """`values` rounded up to four significant digits: a bound shown shorter, still a bound."""
    values = np.asarray(values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = 10.0 ** (np.floor(np.log10(np.abs(values))) - 3)
        shown = np.ceil(values / scale) * scale
    return np.where(np.isfinite(shown) & (values > 0), shown, values)


def _comment(name: str, controller: Any, plant: DelaySystem | None, plan: _plan.Plan, dtype: str, real_size: int,
             bound: NDArray[np.float64], norms: NDArray[np.float64], stability: LoopStability | None,
             stability_double: LoopStability | None) -> str:
    """The header comment: the law, the plant, the sizes, the accuracy, the stability."""
    gain = getattr(controller, "gain", controller.kernel[:, :controller.n])
    method = getattr(controller, "method", None)
    law = (f"predictor feedback (method {method!r})" if method is not None else
           "the uncompensated law u_k = K x_k" if controller.history_length == 0 else type(controller).__name__)
    model = getattr(controller, "model", None)
    shown = model if model is not None else plant
    paragraphs = [f"{name}.h: {law}, u_k = W [x_k; u_(k-1); ...; u_(k-L)] in {dtype}, generated by linpred "
                  f"{__version__}."]
    if shown is not None:
        paragraphs.append(("Model" if model is not None else "Plant") + " X'(t) = A X(t) + sum_i b_i U_i(t - D_i):\n"
                          f"  A = {_matrix(shown.A, 6)}\n  B = {_matrix(shown.B, 6)}\n"
                          f"  delays D = {_matrix(shown.delays, 13)} s\n"
                          f"  states x = ({', '.join(shown.state_labels)}), "
                          f"inputs u = ({', '.join(shown.input_labels)})")
    paragraphs += [
        f"Sample period dt = {float(controller.dt)!r} s; n = {plan.n} states, m = {plan.m} inputs, "
        f"L = {plan.length} lags.\n"
        f"Gain u = K x: K = {_matrix(gain, 18)}",
        f"Memory: state {plan.state_bytes(real_size)} B: {plan.held} past inputs (per channel "
        f"{plan.depths.tolist()}) and {len(plan.rings)} ring head(s); a full L x m history with the state takes "
        f"8 (n + L m) = {8 * (plan.n + plan.length * plan.m)} B. Kernel: {plan.weights.size} weights of the "
        f"{plan.m} x {plan.n + plan.length * plan.m} matrix W, structural zeros skipped "
        f"({plan.weights.size * real_size} B); {plan.flops} flops per step.",
        "Rounding: |u_i - u_i^exact| <= beta_i ||[x_k; u_(k-1); ...; u_(k-L)]||_inf with\n"
        f"  beta = [{', '.join(f'{v:.4g}' for v in _up(bound))}] (rounded up)\n"
        f"  (kernel size ||W_i||_1 = {np.array2string(norms, precision=4, separator=', ')})"]
    paragraphs.append(_stability_paragraph("Exact sampled loop with this kernel", "the double kernel", stability,
                                           stability_double))
    return _comment_block(paragraphs)


def _stability_paragraph(loop: str, double: str, stability: LoopStability | None,
                         stability_double: LoopStability | None) -> str:
    """The header's stability paragraph: the loop with the maps as stored, beside `double`."""
    if stability is None or stability_double is None:  # both, or neither, are computed
        return "Loop stability: not computed."
    return (f"{loop}: spectral radius {stability.spectral_radius:.12g} "
            f"({'stable' if stability.stable else 'UNSTABLE'}); with {double} "
            f"{stability_double.spectral_radius:.12g}.")


def _comment_block(paragraphs: list[str]) -> str:
    """`paragraphs` as one C comment, lines wrapped at 96 columns, a blank comment line between paragraphs."""
    lines: list[str] = []
    for paragraph in paragraphs:
        for line in paragraph.split("\n"):
            lines += textwrap.wrap(line, 96, subsequent_indent="  ", break_long_words=False) if len(line) > 96 \
                else [line]
        lines.append("")
    return "/* " + "\n * ".join(lines[:-1]).replace(" * \n", " *\n") + "\n */"


def export_c(controller: Any, directory: str | os.PathLike[str], *, name: str = "linpred_ctrl",
             dtype: str = "double", plant: DelaySystem | None = None, stability: bool = True) -> CExport:
    """Write a linear sampled controller as C99: ``NAME.h`` and ``NAME.c`` in `directory`.

    The code keeps, per channel, exactly the past inputs its kernel reads, in
    a ring buffer inside ``NAME_state`` (no dynamic memory, no
    variable-length array, no recursion, no header beyond its own), and
    evaluates ``u_k = W [x_k; u_{k-1}; ...; u_{k-L}]`` over the kernel's
    nonzero bands only:

    * ``void NAME_init(NAME_state *s)``: zero history;
    * ``void NAME_load_history(NAME_state *s, const REAL *u_past)``: the
      ``(m, L)`` lag-order array of :meth:`InputHistory.window`, row-major;
    * ``void NAME_step(NAME_state *s, const REAL *x, REAL *u)``: computes
      ``u_k`` from ``x_k`` and pushes it, as ``controller.step`` does;
    * macros ``NAME_N``, ``NAME_M``, ``NAME_HISTORY`` (``L``), ``NAME_HELD``,
      ``NAME_DT`` (``NAME`` in upper case) and ``typedef REAL NAME_real``.

    The header comment states the plant, delays, ``dt``, gain, the linpred
    version, the memory and flop counts, the rounding bound and the loop's
    spectral radius.

    An :class:`~linpred.ObserverPredictorFeedback` (output feedback with
    sensor delays) exports with its estimate: ``NAME_state`` holds
    ``xi_k`` (the estimate of ``x(t_k - Dy)``) and the past inputs both its
    maps read; ``void NAME_step(NAME_state *s, const REAL *y, REAL *u)``
    takes the measurements ``y_k`` (``NAME_P`` values) and does what
    ``controller.step`` does: ``u_k`` from the estimate, then the corrected
    estimate ``xi_{k+1}`` and the push. ``NAME_load_estimate`` sets
    ``xi_0`` and ``NAME_estimate`` reads ``xi_k``. The header adds the
    outputs, the sensor delays and the observer design; the result is an
    :class:`~linpred.ObserverCExport`, whose ``estimate_bound`` bounds the
    rounding of the next estimate.

    Parameters
    ----------
    controller : PredictorFeedback, NominalFeedback or ObserverPredictorFeedback
        A linear sampled law (any object with ``kernel``, ``dt``, ``n``,
        ``m``, ``history_length``), or an observer-based controller. A
        :class:`~linpred.NominalFeedback` needs its ``dt``.
    directory : str or os.PathLike
        Where to write; created if missing.
    name : str, optional
        Prefix of every C name, a C identifier that is not a keyword.
    dtype : {"double", "float"}, optional
        The C type of the data and the weights. ``"float"`` stores the kernel
        rounded to single precision and is refused when its rounding bound
        exceeds the kernel's own size.
    plant : DelaySystem, optional
        The plant of the loop whose stability is reported (for output
        feedback, with the outputs the controller reads); default the
        controller's ``model`` (a :class:`~linpred.NominalFeedback` has none:
        without `plant` the stability is not computed).
    stability : bool, optional
        Whether to compute the loop's stability (default True). It costs a
        :func:`~linpred.loop_stability` per kernel, and for the float kernel
        all eigenvalues of the lifted loop, ``O(N^3)`` in its order ``N``
        (about ``n + sum_i D_i / dt``): seconds at ``N = 1000``, minutes at a
        few thousand. False leaves ``stability`` None.

    Returns
    -------
    CExport or ObserverCExport
        The files, sizes, ``rounding_bound`` (in `dtype`), and
        ``stability`` (the plant with the kernel as stored) beside
        ``stability_double``; an :class:`~linpred.ObserverCExport` for an
        observer-based controller.

    Raises
    ------
    TypeError
        A nonlinear controller (only linear sampled laws export).
    ValueError
        A `name` that is not a C identifier or is a keyword; an unknown
        `dtype`; ``dtype="float"`` for a kernel (or an observer map) whose
        single-precision rounding bound exceeds its size; a `plant` with
        other dimensions (``n``, ``m``, and for output feedback ``p``).
    NotADirectoryError, PermissionError
        A `directory` that is a file, or not writable.

    Warns
    -----
    ConditioningWarning
        If the loop with the single-precision kernel is unstable while the
        double one is stable.

    Examples
    --------
    >>> import tempfile, numpy as np, linpred
    >>> plant = linpred.DelaySystem([[0, 1], [0, 0]], np.eye(2), [0.0, 0.3])
    >>> ctrl = linpred.PredictorFeedback(plant, linpred.place_gain(plant, [-1, -2]), dt=0.1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = linpred.export_c(ctrl, tmp, name="cart")
    ...     header = out.header.read_text()
    >>> out.header.name, out.source.name, out.depths  # channel 0 has no delay: nothing held
    ('cart.h', 'cart.c', array([0, 3]))
    >>> "void cart_step(cart_state *s, const double *x, double *u);" in header
    True
    >>> out.stability.stable
    True

    Output feedback: the position measured 0.1 s late, the estimate in the state.

    >>> sensed = linpred.DelaySystem([[0, 1], [0, 0]], [[0], [1]], [0.3], C=[[1, 0]], output_delays=[0.1])
    >>> observer = linpred.ObserverPredictorFeedback(sensed, [[-2.0, -3.0]], dt=0.1, observer_poles=[-4, -5])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = linpred.export_c(observer, tmp, name="cam")
    ...     header = out.header.read_text()
    >>> "void cam_step(cam_state *s, const double *y, double *u);" in header, "#define CAM_P 1" in header
    (True, True)
    >>> out.p, out.depths, out.stability.stable
    (1, array([4]), True)
    """
    _checks.check_name(name)
    if dtype not in DTYPES:
        raise ValueError(f"`dtype` must be one of {DTYPES}; found {shown(dtype)}.")
    if not isinstance(stability, (bool, np.bool_)):
        raise TypeError(f"`stability` must be True or False; found {shown(stability)}.")
    if isinstance(controller, ObserverPredictorFeedback):  # the one dispatch on the kind of law
        from ._observer import export_observer  # it builds on this module's pieces: imported when used

        return export_observer(controller, directory, name, dtype, plant, stability)
    kernel = _checks.check_controller(controller)
    plant = _checks.check_plant(getattr(controller, "model", None) if plant is None else plant, controller)
    layout_plan = _plan.plan(kernel, controller.n, controller.m, controller.history_length)
    construction = _construction(controller)
    bound, norms = _plan.rounding_bound(kernel, layout_plan, construction, dtype)
    if dtype == "float" and np.any(bound >= np.where(norms > 0, norms, np.inf)):
        _refuse_float(bound, norms, kernel, construction)
    path = _checks.check_directory(directory, name)

    real, real_size = dtype, np.dtype(_plan.PRECISIONS[dtype][0]).itemsize  # the C type is named as the dtype
    stored = kernel.astype(_plan.PRECISIONS[dtype][0]).astype(float)
    loop = loop_double = None
    if stability and plant is not None:
        law = LinearFeedback(stored, controller.n, controller.m, controller.history_length, controller.dt)
        loop, loop_double = _stability(plant, controller, law, dtype)
    guard = name.upper()
    comment = _comment(name, controller, plant, layout_plan, dtype, real_size, bound, norms, loop, loop_double)
    files = {path / f"{name}.h": _templates.header_text(name, guard, layout_plan, real, controller.dt, comment),
             path / f"{name}.c": _templates.source_text(name, guard, layout_plan, real, dtype, __version__)}
    _write(files, path)
    header, source = files
    return CExport(name, dtype, header, source, controller.n, controller.m, controller.history_length,
                   layout_plan.depths.copy(), int(layout_plan.weights.size), layout_plan.flops,
                   layout_plan.state_bytes(real_size), int(layout_plan.weights.size) * real_size, bound, norms,
                   loop, loop_double)


def _write(files: dict[pathlib.Path, str], path: pathlib.Path) -> None:
    """Write each file's text (ASCII); a failure names `directory` and says what to do."""
    for file, text in files.items():
        try:
            file.write_text(text, encoding="ascii")
        except OSError as error:
            raise type(error)(f"`directory` {path}: cannot write {file.name} ({error.strerror or error}). "
                              "Give a directory you can write to.") from None
