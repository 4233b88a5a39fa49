"""A predictor design on disk: ``A``, ``B``, ``delays``, ``K``, ``dt`` and ``method`` in an ``.npz`` file.

What a build step needs to regenerate the controller (``linpred export --out
DIR DESIGN.npz``): the file holds plain arrays (no pickled objects), so it
can also be written by hand, with NumPy or another tool. An observer-based
design adds its observer gain ``L`` (with the plant's ``C`` and
``output_delays``): the gain itself, whichever design produced it, so the
controller is rebuilt to the same maps.
"""

import os
import pathlib
import zipfile
from typing import Any

import numpy as np

from ..linear.controllers import METHODS, NominalFeedback, PredictorFeedback
from ..linear.observer import ObserverPredictorFeedback
from ..linear.system import DelaySystem
from .._validation import shown

__all__ = ["load_design", "save_design"]

#: The arrays a design file must hold; ``method`` is optional (default "discrete").
KEYS = ("A", "B", "delays", "K", "dt")


def save_design(file: str | os.PathLike[str],
                controller: PredictorFeedback | ObserverPredictorFeedback) -> pathlib.Path:
    """Save the design of a predictor feedback: ``A``, ``B``, ``delays``, ``K``, ``dt``, ``method``.

    Parameters
    ----------
    file : str or os.PathLike
        The ``.npz`` file to write (the suffix is added if missing, as
        :func:`numpy.savez` does); its directory must exist.
    controller : PredictorFeedback or ObserverPredictorFeedback
        The design: its model, gain, sample period and method; for output
        feedback also the observer gain ``L`` (saved as the gain, whether it
        was placed, given or the Kalman gain). The model's outputs (``C``,
        ``output_delays``) and signal names are kept too. Other controllers
        (a tracking controller, a Smith predictor, one of
        :func:`~linpred.from_control`) have no design file: export them
        with :func:`~linpred.export_c` directly.

    Returns
    -------
    pathlib.Path
        The file written.

    Examples
    --------
    >>> import os, tempfile, linpred
    >>> sys = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.3])
    >>> ctrl = linpred.PredictorFeedback(sys, linpred.place_gain(sys, [-1, -2]), dt=0.1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = linpred.save_design(os.path.join(tmp, "pitch"), ctrl)
    ...     again = linpred.load_design(path)
    >>> path.name, again.method, bool((again.kernel == ctrl.kernel).all())
    ('pitch.npz', 'discrete', True)
    """
    if not isinstance(controller, (PredictorFeedback, ObserverPredictorFeedback)):
        if callable(getattr(controller, "linear_form", None)) and not isinstance(controller, NominalFeedback):
            raise TypeError(f"`controller` must be a linpred.PredictorFeedback or linpred.ObserverPredictorFeedback "
                            f"(a design file holds a predictor design: A, B, delays, K, dt, method and an observer "
                            f"gain); found {type(controller).__name__}, a controller with a state of its own or a "
                            "reference input, which a design file does not describe. Export it directly with "
                            "linpred.export_c(controller, directory), and keep the script that builds it.")
        raise TypeError(f"`controller` must be a linpred.PredictorFeedback or linpred.ObserverPredictorFeedback (a "
                        f"design: model, gain, dt, method); found {type(controller).__name__}. An uncompensated law "
                        "is its gain: save it with numpy.save; export it with linpred.export_c.")
    path = pathlib.Path(file)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    model = controller.model
    observer: dict[str, Any] = {}
    if isinstance(controller, ObserverPredictorFeedback):
        observer["L"] = controller.observer_gain
    np.savez(path, A=model.A, B=model.B, delays=model.delays, K=controller.gain, dt=np.float64(controller.dt),
             method=np.str_(controller.method), states=np.array(model.state_labels),
             inputs=np.array(model.input_labels), C=model.C, output_delays=model.output_delays,
             outputs=np.array(model.output_labels), **observer)
    return path


def load_design(file: str | os.PathLike[str]) -> PredictorFeedback | ObserverPredictorFeedback:
    """The controller of a design file written by :func:`save_design` (or by hand).

    Parameters
    ----------
    file : str or os.PathLike
        An ``.npz`` file with the arrays ``A`` (n, n), ``B`` (n, m),
        ``delays`` (m,), ``K`` (m, n) and ``dt`` (a scalar); optionally
        ``method`` ("discrete", the default, or "continuous"), the plant's
        outputs ``C`` and ``output_delays``, the signal names ``states``,
        ``inputs`` and ``outputs``, and the observer gain ``L`` (n, p) of an
        output-feedback design.

    Returns
    -------
    PredictorFeedback or ObserverPredictorFeedback
        Built anew from the arrays: the same kernel (and, with ``L``, the
        same observer) as the saved controller's.

    Examples
    --------
    >>> import os, tempfile, numpy as np, linpred
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "by_hand.npz")
    ...     np.savez(path, A=[[1.0]], B=[[1.0]], delays=[0.25], K=[[-2.0]], dt=0.1, method="continuous")
    ...     ctrl = linpred.load_design(path)
    >>> ctrl.method, ctrl.history_length
    ('continuous', 3)
    """
    path = pathlib.Path(file)
    if path.is_file() and not zipfile.is_zipfile(path):  # np.load reads any other file as a pickle, and says so
        raise ValueError(f"`file` {path} is not a design file saved by linpred.save_design: such a file is an .npz "
                         "archive (a zip of arrays), and this one is not. Write one with linpred.save_design.")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise FileNotFoundError(f"`file` {path}: no such design file. Write one with linpred.save_design.") from None
    except ValueError:  # an array of Python objects: never written by save_design
        raise ValueError(f"`file` {path} is not a design file saved by linpred.save_design: it holds an array of "
                         "Python objects, where a design file holds numbers and one string. Write one with "
                         "linpred.save_design.") from None
    except (OSError, zipfile.BadZipFile) as error:
        raise ValueError(f"`file` {path} is not a design file saved by linpred.save_design: NumPy cannot read it "
                         f"as an .npz of plain arrays ({error}). Write one with linpred.save_design.") from None
    missing = [key for key in KEYS if key not in arrays]
    if missing:
        raise ValueError(f"`file` {path} lacks the array(s) {', '.join(missing)}; a design file holds "
                         f"{', '.join(KEYS)} (and optionally method). Found: {', '.join(sorted(arrays)) or 'none'}.")
    method = str(arrays["method"]) if "method" in arrays else "discrete"
    if method not in METHODS:
        raise ValueError(f"`file` {path}: `method` must be one of {METHODS}; found {shown(method)}.")
    if np.ndim(arrays["dt"]) != 0:
        raise ValueError(f"`file` {path}: `dt` must be a scalar; found shape {np.shape(arrays['dt'])}.")
    names = {key: [str(s) for s in arrays[key]] for key in ("states", "inputs", "outputs") if key in arrays}
    sensors = {key: arrays[key] for key in ("C", "output_delays") if key in arrays}
    model = DelaySystem(arrays["A"], arrays["B"], arrays["delays"], **sensors, **names)
    if "L" not in arrays:
        return PredictorFeedback(model, arrays["K"], arrays["dt"][()], method=method)
    try:
        return ObserverPredictorFeedback(model, arrays["K"], arrays["dt"][()], L=arrays["L"], method=method)
    except ValueError as error:  # the observer's own message, said of the file
        raise ValueError(f"`file` {path}: {error}") from None
