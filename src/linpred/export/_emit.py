"""What the two C exports share: the stability check of the stored kernel, the float refusal, the comment's
matrices and paragraphs, and the writing of the files.

:mod:`linpred.export.c` (the predictor and nominal laws) and :mod:`linpred.export._observer` (the observer
law) both build on these; neither imports the other's helpers.
"""

import pathlib
import textwrap
import warnings
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..analysis.sampled.stability import LoopStability, loop_stability, pair_stability
from ..errors import ConditioningWarning
from ..linear.system import DelaySystem


def _stability(plant: DelaySystem, controller: Any, stored: Any, dtype: str) -> tuple[LoopStability, LoopStability]:
    """The loop with the maps as stored (`stored`: a law the analysis reads), and with the double ones.

    In double both are the same object.
    """
    double = loop_stability(plant, controller)
    if dtype == "double":
        return double, double
    rounded = pair_stability(plant, stored, seeds=double.modes)  # Newton from the double loop's modes, proved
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


def _model_paragraph(system: DelaySystem, title: str, outputs: bool = False) -> str:
    """The comment's paragraph on the plant or model: its matrices, delays and signals (`outputs`: its sensors)."""
    text = f"{title} X'(t) = A X(t) + sum_i b_i U_i(t - D_i)" + (
        ", measured y_j(t) = c_j^T X(t - Dy_j)" if outputs else "") + ":\n"
    text += f"  A = {_matrix(system.A, 6)}\n  B = {_matrix(system.B, 6)}\n"
    if outputs:
        text += f"  C = {_matrix(system.C, 6)}\n"
    text += f"  delays D = {_matrix(system.delays, 13)} s\n"
    if outputs:
        text += f"  sensor delays Dy = {_matrix(system.output_delays, 20)} s\n"
    text += f"  states x = ({', '.join(system.state_labels)}), inputs u = ({', '.join(system.input_labels)})"
    return text + (f", outputs y = ({', '.join(system.output_labels)})" if outputs else "")


def _up(values: ArrayLike) -> NDArray[np.float64]:
    """`values` rounded up to four significant digits: a bound shown shorter, still a bound."""
    values = np.asarray(values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = 10.0 ** (np.floor(np.log10(np.abs(values))) - 3)
        shown = np.ceil(values / scale) * scale
    return np.where(np.isfinite(shown) & (values > 0), shown, values)


def _stability_paragraph(loop: str, double: str, stability: LoopStability | None,
                         stability_double: LoopStability | None) -> str:
    """The header's stability paragraph: the loop with the maps as stored, beside `double`."""
    if stability is None or stability_double is None:  # both, or neither, are computed
        return "Loop stability: not computed."
    return (f"{loop}: spectral radius {stability.spectral_radius:.12g} "
            f"({'stable' if stability.stable else 'UNSTABLE'}); with {double} "
            f"{stability_double.spectral_radius:.12g}.")


def comment_text(text: str) -> str:
    """`text` safe inside a C block comment: ASCII only (others as ``\\u00e9``), no ``*/``, ``/*`` or ``??``.

    Labels are the user's strings; ``*/`` in one would end the comment and
    make the rest code, ``/*`` inside a comment fails ``-Wall -Werror``, a
    C99 trigraph (``??/`` is a backslash) can splice lines, and a non-ASCII
    letter would not fit the ASCII file.
    """
    text = text.encode("ascii", "backslashreplace").decode("ascii")
    while "*/" in text or "/*" in text or "??" in text:
        text = text.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")
    return text


def _comment_block(paragraphs: list[str]) -> str:
    """`paragraphs` as one C comment, lines wrapped at 96 columns, a blank comment line between paragraphs.

    The text is made safe for a comment first (:func:`comment_text`).
    """
    lines: list[str] = []
    for paragraph in map(comment_text, paragraphs):
        for line in paragraph.split("\n"):
            lines += textwrap.wrap(line, 96, subsequent_indent="  ", break_long_words=False) if len(line) > 96 \
                else [line]
        lines.append("")
    return "/* " + "\n * ".join(lines[:-1]).replace(" * \n", " *\n") + "\n */"


def _write(files: dict[pathlib.Path, str], path: pathlib.Path) -> None:
    """Write each file's text (ASCII); a failure names `directory` and says what to do."""
    for file, text in files.items():
        try:
            file.write_text(text, encoding="ascii")
        except OSError as error:
            raise type(error)(f"`directory` {path}: cannot write {file.name} ({error.strerror or error}). "
                              "Give a directory you can write to.") from None
