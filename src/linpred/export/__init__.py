"""Deployment: the sampled controller as C code, and designs saved for a build step.

:func:`export_c` writes a linear sampled law as ``NAME.h`` and ``NAME.c``
(C99, no dynamic memory), an observer-based controller with its estimate
(:class:`ObserverCExport`), and any other linear controller through its
linear form, its own state and its reference included (:class:`FormCExport`);
:func:`save_design` and :func:`load_design` keep a predictor design (``A``,
``B``, delays, ``K``, ``dt``, method) in an ``.npz`` file, which ``linpred
export --out DIR DESIGN.npz`` turns into code.
"""

from ._results import CExport, FormCExport, ObserverCExport
from .c import export_c
from .design import load_design, save_design

__all__ = ["CExport", "FormCExport", "ObserverCExport", "export_c", "load_design", "save_design"]
