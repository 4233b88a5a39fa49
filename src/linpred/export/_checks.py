"""The arguments of :func:`~linpred.export_c`, checked before any work: each failure says what and how to fix it."""

import os
import pathlib
import re

from typing import Any

import numpy as np

from ..loop.form import LinearForm, linear_form_of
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


def check_controller(controller: Any) -> LinearForm:
    """The linear form of a linear sampled controller that exports, or a clear error."""
    if getattr(controller, "dt", 0.0) is None:
        raise ValueError(f"`controller` {controller!r} has no sample period, and the exported code runs at one: "
                         "build it as NominalFeedback(K, dt=...).")
    if callable(getattr(controller, "linear_form_at", None)):  # a predictor on a model with delay schedules
        raise TypeError(f"`controller` ({type(controller).__name__}) is a predictor on a model with delay schedules: "
                        "its law changes from sample to sample (one linear form per sample or phase), and export_c "
                        "writes one fixed law. Export the predictor of the model with constant delays (e.g. "
                        "model.with_delays(mean delays)), or run the scheduled predictor in Python.")
    try:
        form = linear_form_of(controller)
    except TypeError:
        raise TypeError(
            f"`controller` must be a linear sampled law: one with a linear form (linpred.PredictorFeedback, "
            f"NominalFeedback, ObserverPredictorFeedback, TrackingFeedback, SmithPredictor, FilteredSmithPredictor, "
            f"a controller of from_control or a FormFeedback); found {type(controller).__module__}."
            f"{type(controller).__name__}. Only linear sampled laws export to C: a nonlinear law's input is not a "
            "fixed linear map of the sampled data, so there are no matrices to write.") from None
    limits = getattr(controller, "saturation", None)
    if limits is not None:
        windup = getattr(controller, "anti_windup", None)
        raise ValueError(
            f"`controller` ({type(controller).__name__}) clips its input to actuator limits (saturation="
            f"{tuple(np.asarray(v).tolist() for v in limits)}"
            f"{'' if windup is None else f', anti_windup={windup!r}'}): the saturated loop is not linear, and "
            "export_c writes a controller's linear form, which is the unsaturated law (its history would hold the "
            "inputs it computes, not the clipped ones the actuators apply). Build it without saturation= to export "
            "the linear law, or run the saturated loop in Python.")
    return form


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


def check_plant(plant: object, m: int, n: int | None = None, p: int | None = None) -> DelaySystem | None:
    """`plant` (None allowed) if it is a DelaySystem with `m` inputs (and `n` states, `p` outputs if given)."""
    if plant is None:
        return None
    if not isinstance(plant, DelaySystem):
        raise TypeError(f"`plant` must be a linpred.DelaySystem (the loop whose stability is reported); found "
                        f"{type(plant).__name__}.")
    found = {"n": (plant.n, n), "m": (plant.m, m), "p": (plant.p, p)}
    if any(want is not None and have != want for have, want in found.values()):
        shown_dims = [key for key, (_, want) in found.items() if want is not None]
        raise ValueError(f"`plant` has {', '.join(f'{key}={found[key][0]}' for key in shown_dims)}; the controller "
                         f"was built for {', '.join(f'{key}={found[key][1]}' for key in shown_dims)}. Give the plant "
                         "this controller drives.")
    return plant
