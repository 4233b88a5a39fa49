"""The arguments of :func:`~linpred.export_c`, checked before any work: each failure says what and how to fix it."""

import os
import pathlib
import re

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..loop.form import linear_form_of
from ..linear.system import DelaySystem
from .._validation import shown

#: Keywords of C99 and C11: not usable as a name.
C_KEYWORDS = frozenset((
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "enum",
    "extern", "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict", "return",
    "short", "signed", "sizeof", "static", "struct", "switch", "typedef", "union", "unsigned", "void",
    "volatile", "while", "_Bool", "_Complex", "_Imaginary", "_Alignas", "_Alignof", "_Atomic", "_Generic",
    "_Noreturn", "_Static_assert", "_Thread_local",
))
IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
def check_name(name: object) -> None:
    if not isinstance(name, str):
        raise TypeError(f"`name` must be a string, a C identifier; found {type(name).__name__}.")
    if not IDENTIFIER.match(name):
        raise ValueError(f"`name` must be a C identifier (letters, digits and underscores, not starting with a "
                         f"digit); found {shown(name)}. It prefixes every C name written: {name}_step, {name}_state. "
                         "Use for instance 'pitch_ctrl'.")
    if name in C_KEYWORDS:
        raise ValueError(f"`name` must not be a C keyword; found {shown(name)}. Use for instance '{name}_ctrl'.")
    if name.startswith("_"):
        raise ValueError(f"`name` must not start with an underscore; found {shown(name)}: such names are reserved "
                         f"for the C implementation. Use for instance '{name.lstrip('_') or 'ctrl'}'.")


def check_controller(controller: Any) -> NDArray[np.float64]:
    """The kernel of a linear sampled law (its linear form without a state of its own), or a clear error."""
    if getattr(controller, "dt", 0.0) is None:
        raise ValueError(f"`controller` {controller!r} has no sample period, and the exported code runs at one: "
                         "build it as NominalFeedback(K, dt=...).")
    try:
        form = linear_form_of(controller)
    except TypeError:
        form = None
    if form is not None and form.p_r:
        raise TypeError(f"`controller` ({type(controller).__name__}) reads a reference r_k (p_r={form.p_r}) "
                        f"{'and has a state of its own (q=' + str(form.q) + ')' if form.q else ''}: export_c writes "
                        "the laws u_k = kernel @ [x_k; u_(k-1); ...] and the observer-predictor, not yet a "
                        "controller with a reference input (a tracking controller's NAME_step(s, x, r, u) with its "
                        "integrators in the state). Run it in Python, or export the regulator part "
                        "(linpred.PredictorFeedback(model, K_x, dt)) and add the reference in your own code.")
    if form is None or form.q or form.measures != "state":
        raise TypeError(
            f"`controller` must be a linear sampled law u_k = kernel @ [x_k; u_(k-1); ...; u_(k-L)] "
            f"(linpred.PredictorFeedback or linpred.NominalFeedback; linpred.ObserverPredictorFeedback for output "
            f"feedback); found {type(controller).__module__}."
            f"{type(controller).__name__}. Only linear sampled laws export to C: a nonlinear law's input is not a "
            "fixed linear map of the sampled data (and a law with a state of its own is not such a kernel), so "
            "there is no kernel to write.")
    return form.kernel


def check_directory(directory: Any, name: str) -> pathlib.Path:
    try:
        path = pathlib.Path(directory)
    except TypeError:
        raise TypeError(f"`directory` must be a path (str or os.PathLike); found {type(directory).__name__}.") \
            from None
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"`directory` must be a directory for {name}.h and {name}.c; found the file "
                                 f"{path}. Give a directory (it is created if missing).")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise type(error)(f"`directory` {path} cannot be created ({error.strerror or error}). "
                          "Give a directory you can write to.") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise PermissionError(f"`directory` {path} is not writable. Give a directory you can write to.")
    return path


def check_plant(plant: object, controller: Any) -> DelaySystem | None:
    """`plant` (None allowed) if it is a DelaySystem of the controller's dimensions, or a clear error."""
    if plant is None:
        return None
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem (the loop whose stability is reported); found "
                        f"{type(plant).__name__}.")
    if (plant.n, plant.m) != (controller.n, controller.m):
        raise ValueError(f"`plant` has n={plant.n}, m={plant.m}; the controller was built for n={controller.n}, "
                         f"m={controller.m}. Give the plant this controller drives.")
    return plant
