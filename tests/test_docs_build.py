"""The documentation builds nitpicky and warning-free: ``python -m sphinx -n -W -b html docs <dir>``.

The build runs once for the module, from the notebooks as the suite executed
them (``executed_notebooks``, tests/conftest.py: one execution serves this
file and test_notebooks.py). The tests then check that every public name has
its entry in the API reference, that the README (Getting started), every
guide page of ``docs/guide/`` and the theory became pages, that the guide's
code names link to the API, and that every notebook page shows its figures
and printed results. Skipped
only when the ``[docs]`` extra is not installed.
"""

import html
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

# One worker runs the notebooks and the docs build, which reuses their outputs (pyproject.toml: loadgroup).
pytestmark = pytest.mark.xdist_group("notebooks")

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MISSING = [name for name in ("sphinx", "numpydoc", "myst_parser", "myst_nb") if importlib.util.find_spec(name) is None]

sys.path.insert(0, str(DOCS / "_ext"))
import linpred_guide  # noqa: E402  (the guide's code names as links)
import linpred_pages  # noqa: E402  (the generator of the API pages)

needs_sphinx = pytest.mark.skipif(bool(MISSING), reason=f"the docs extra is not installed (missing {MISSING}): "
                                                        "pip install '.[docs]'")


@pytest.fixture(scope="module")
def notebooks(executed_notebooks):
    """Every notebook executed (once per session), by name."""
    return executed_notebooks.run_all()


@pytest.fixture(scope="module")
def site(tmp_path_factory, executed_notebooks, notebooks):
    out = tmp_path_factory.mktemp("html")
    env = dict(os.environ, LINPRED_EXECUTED_NOTEBOOKS=str(executed_notebooks.directory))
    build = subprocess.run([sys.executable, "-m", "sphinx", "-n", "-W", "--keep-going", "-b", "html", str(DOCS),
                            str(out)], cwd=ROOT, capture_output=True, text=True, env=env)
    assert build.returncode == 0, f"sphinx -n -W failed:\n{build.stderr[-6000:]}"
    return out


@needs_sphinx
@pytest.mark.slow
def test_every_public_name_is_in_the_api_reference(site):
    pages = "".join(page.read_text(encoding="utf-8") for page in (site / "api" / "generated").glob("*.html"))
    missing = [path for path, _ in linpred_pages.public_objects() if f'id="{path}"' not in pages]
    assert not missing, f"public names without an entry in the API reference: {missing}"


@needs_sphinx
@pytest.mark.slow
def test_readme_guide_theory_and_notebooks_are_pages(site):
    start = _text((site / "start.html").read_text(encoding="utf-8"))
    assert "Quickstart" in start and "linpred.PredictorFeedback(plant, K, dt=0.01)" in start, \
        "the README is not on the Getting started page"
    pages = sorted(path.stem for path in (DOCS / "guide").glob("*.md"))
    guide = sorted(path.stem for path in (site / "guide").glob("*.html"))
    assert pages and guide == pages, f"guide pages {pages} but HTML pages {guide}"
    analysis = (site / "guide" / "analysis.html").read_text(encoding="utf-8")
    assert re.search(r'href="\.\./api/generated/[^"#]+\.html#linpred\.characteristic_roots"', analysis), \
        "the guide's code names are not linked to the API pages"
    theory = (site / "theory.html").read_text(encoding="utf-8")
    for label in ("theory-conventions", "theory-chain", "theory-lifted-loop", "theory-gamma", "theory-pitfalls",
                  "theory-norms", "theory-sensitivity", "theory-robust-gain", "theory-abscissa"):
        assert f'id="{label}"' in theory, f"the theory page lost its section {label}"
    notebooks = sorted(path.stem for path in (ROOT / "notebooks").glob("*.ipynb"))
    assert notebooks, "no notebooks found"
    for name in notebooks:
        assert (site / "notebooks" / f"{name}.html").exists(), f"notebook {name} was not rendered"


def _text(page):
    return html.unescape(re.sub(r"<[^>]+>", "", page))


@needs_sphinx
@pytest.mark.slow
def test_every_notebook_page_shows_its_figures_and_printed_results(site, notebooks):
    for name, (notebook, error, _) in notebooks.items():
        assert error is None, f"notebook {name} failed to run (see test_notebooks.py)"
        page = (site / "notebooks" / f"{name}.html").read_text(encoding="utf-8")
        outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs]
        figures = sum("image/png" in output.get("data", {}) for output in outputs)
        shown = len(re.findall(r"<img [^>]*src=\"[^\"]*\.png\"", page))
        assert figures >= 1 and shown >= figures, f"{name}: {figures} figures executed, {shown} shown"
        printed = [line.strip() for output in outputs if output.get("output_type") == "stream"
                   for line in output.get("text", "").splitlines() if line.strip()]
        text = _text(page)
        missing = [line for line in printed if " ".join(line.split()) not in " ".join(text.split())]
        assert not missing, f"{name}: printed lines missing from the page: {missing[:3]}"


@needs_sphinx
@pytest.mark.slow
def test_site_carries_the_package_version(site):
    import linpred

    assert f"linpred {linpred.__version__}" in (site / "index.html").read_text(encoding="utf-8")


def test_guide_links_code_names_to_the_api_and_leaves_the_rest():
    targets = linpred_guide.code_targets()
    text = ("Use `place_gain(plant, poles)`, `nl.PredictorFeedback`, `DelaySystem.from_statespace(sys, d)`,\n"
            "`control.StateSpace`, `linpred.nonlinear`, but not `run.trace(b)`, `x0` or `a | b`.\n"
            "```python\nx = `place_gain`\n```\n## `simulate` in a heading\n")
    linked = linpred_guide.link_code(text, targets)
    assert "{py:obj}`place_gain(plant, poles) <linpred.place_gain>`" in linked
    assert "{py:obj}`nl.PredictorFeedback <linpred.nonlinear.PredictorFeedback>`" in linked
    assert "{py:obj}`DelaySystem.from_statespace(sys, d) <linpred.DelaySystem.from_statespace>`" in linked
    assert "{py:obj}`control.StateSpace <control.StateSpace>`" in linked
    assert "{py:obj}`linpred.nonlinear <linpred.nonlinear>`" in linked
    for plain in ("`run.trace(b)`", "`x0`", "`a | b`", "x = `place_gain`", "## `simulate` in a heading"):
        assert plain in linked
