"""Sphinx configuration: ``python -m sphinx -n -W -b html docs <outdir>``.

The user guide is written in ``guide/`` (its code names are linked to the API
pages as it is read) and "Getting started" includes README.md; the API pages are
generated from ``__all__`` (``_ext/linpred_pages.py``). The notebooks are executed during the
build, each result cached by jupyter-cache beside the output directory
(``<outdir>/../.jupyter_cache``: outside the source tree), so a rebuild runs
only the notebooks whose code changed; delete that cache to rerun them all
after a change to linpred itself. The test suite executes every notebook once
and builds the site from those outputs: it names their directory in
``LINPRED_EXECUTED_NOTEBOOKS``, and they are then shown as they are.

Links to Python, NumPy, SciPy, matplotlib and python-control resolve offline,
from the inventories committed in ``_intersphinx/`` (see its README).
"""

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
# Document this tree's package, not whichever linpred happens to be installed; the notebook kernels are
# other processes and inherit the same path.
sys.path.insert(0, str(SRC))
sys.path.insert(0, str(HERE / "_ext"))
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(SRC), os.environ.get("PYTHONPATH")]))

import linpred  # noqa: E402  (after the path is set)
from linpred_aliases import XREF_ALIASES  # noqa: E402

project = "linpred"
author = "linpred developers"
copyright = "2026, linpred developers"
release = linpred.__version__  # the one version string, src/linpred/_version.py
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",  # Markdown (myst-parser) and notebooks
    "linpred_pages",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**/.ipynb_checkpoints", "_intersphinx"]
templates_path = []
nitpicky = True  # every cross-reference must resolve: -n is the default here, and the suite builds with -W

# Notebooks: executed at build time with a cache, or shown as the test suite executed them.
linpred_notebooks = os.environ.get("LINPRED_EXECUTED_NOTEBOOKS") or str(HERE.parent / "notebooks")
nb_execution_mode = "off" if os.environ.get("LINPRED_EXECUTED_NOTEBOOKS") else "cache"
nb_execution_timeout = 600  # seconds per cell: generous for a loaded machine (a cell takes a few seconds)
nb_execution_raise_on_error = True
nb_execution_in_temp = True  # the kernels write nothing into the source tree
nb_execution_show_tb = True

# MyST: ``(label)=`` targets and heading anchors (``theory.md#the-chain``) for links from other pages.
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath", "amsmath"]

# Other projects' objects, from inventories committed in _intersphinx/ (CI has no access to the sites).
INVENTORIES = HERE / "_intersphinx"
intersphinx_mapping = {
    "python": ("https://docs.python.org/3.11/", str(INVENTORIES / "python.inv")),
    "numpy": ("https://numpy.org/doc/stable/", str(INVENTORIES / "numpy.inv")),
    "scipy": ("https://docs.scipy.org/doc/scipy-1.10.1/", str(INVENTORIES / "scipy.inv")),
    "matplotlib": ("https://matplotlib.org/stable/", str(INVENTORIES / "matplotlib.inv")),
    "control": ("https://python-control.readthedocs.io/en/0.10.2/", str(INVENTORIES / "control.inv")),
}

# autodoc + numpydoc: members of classes come from autodoc, not from numpydoc's tables (which would
# need stub pages for every method); signatures in the order written.
autosummary_generate = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# Parameter types link to their API pages through the aliases (linpred's and other projects' names);
# any other word in a type ("optional", "(m, n)", "or") stays plain text.
numpydoc_xref_param_type = True
numpydoc_xref_aliases = XREF_ALIASES
numpydoc_xref_ignore = "all"

html_theme = "alabaster"
html_title = f"linpred {release}"
html_static_path = []
