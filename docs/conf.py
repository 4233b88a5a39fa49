"""Sphinx configuration: ``python -m sphinx -W -b html docs <outdir>``.

The user guide and the API pages are generated from README.md and from
``__all__`` (``_ext/linpred_pages.py``); the notebooks are read from
``notebooks/`` through the ``docs/notebooks`` symlink, as committed, and never
executed here.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# Document this tree's package, not whichever linpred happens to be installed.
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE / "_ext"))

import linpred  # noqa: E402

project = "linpred"
author = "linpred developers"
copyright = "linpred developers"
release = linpred.__version__  # the one version string, src/linpred/_version.py
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",  # Markdown (myst-parser) and notebooks
    "linpred_pages",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
templates_path = []

# Notebooks are shown as committed: no kernel runs during the build.
nb_execution_mode = "off"

# autodoc + numpydoc: members of classes come from autodoc, not from numpydoc's tables (which would
# need stub pages for every method); signatures in the order written.
autosummary_generate = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_title = f"linpred {release}"
html_static_path = []
