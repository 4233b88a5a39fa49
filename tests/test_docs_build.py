"""The documentation builds warning-free: ``python -m sphinx -W -b html docs <dir>``.

The build (about 10 s) runs once for the module; the tests then check that
every public name has its entry in the API reference and that the README
and the notebooks became pages. Skipped only when the ``[docs]`` extra is not
installed.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MISSING = [name for name in ("sphinx", "numpydoc", "myst_parser", "myst_nb") if importlib.util.find_spec(name) is None]

sys.path.insert(0, str(DOCS / "_ext"))
import linpred_pages  # noqa: E402  (the generator of the guide and API pages)

needs_sphinx = pytest.mark.skipif(bool(MISSING), reason=f"the docs extra is not installed (missing {MISSING}): "
                                                        "pip install '.[docs]'")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("html")
    build = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-b", "html", str(DOCS), str(out)],
                           cwd=ROOT, capture_output=True, text=True)
    assert build.returncode == 0, f"sphinx -W failed:\n{build.stderr[-6000:]}"
    return out


@needs_sphinx
def test_every_public_name_is_in_the_api_reference(site):
    pages = "".join(page.read_text(encoding="utf-8") for page in (site / "api" / "generated").glob("*.html"))
    missing = [path for path, _ in linpred_pages.public_objects() if f'id="{path}"' not in pages]
    assert not missing, f"public names without an entry in the API reference: {missing}"


@needs_sphinx
def test_readme_sections_and_notebooks_are_pages(site):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    titles = [title for title, _ in linpred_pages.readme_sections(readme)]
    guide = sorted(path.name for path in (site / "guide").glob("*.html"))
    assert len(guide) == len(titles), f"README sections {titles} but guide pages {guide}"
    notebooks = sorted(path.stem for path in (ROOT / "notebooks").glob("*.ipynb"))
    assert notebooks, "no notebooks found"
    for name in notebooks:
        assert (site / "notebooks" / f"{name}.html").exists(), f"notebook {name} was not rendered"


@needs_sphinx
def test_site_carries_the_package_version(site):
    import linpred

    assert f"linpred {linpred.__version__}" in (site / "index.html").read_text(encoding="utf-8")


def test_readme_sections_split_at_level_two_outside_code():
    text = ("# Title\n\nIntro.\n\n## First\n\nA.\n\n### Sub\n\n```python\n## not a heading\n```\n\n"
            "## Second\n\nB.\n")
    sections = linpred_pages.readme_sections(text)
    assert [title for title, _ in sections] == ["Overview", "First", "Second"]
    assert sections[0][1] == "# Overview\n\nIntro.\n"
    assert sections[1][1] == "# First\n\nA.\n\n## Sub\n\n```python\n## not a heading\n```\n"
