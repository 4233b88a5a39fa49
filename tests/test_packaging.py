"""The files a package has: the license its metadata declares, a citation, a changelog, typing, a clean root."""

import re
import subprocess
from pathlib import Path

import pytest

import linpred

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
#: What the repository's root may hold. A new entry here is a decision: does a package need it?
ROOT_ENTRIES = {".ci", ".gitignore", "CHANGELOG.md", "CITATION.cff", "LICENSE", "README.md", "benchmarks", "docs",
                "notebooks", "pyproject.toml", "src", "tests"}


def test_license_is_the_bsd_3_clause_text_the_metadata_declares():
    project = PYPROJECT["project"]
    assert project["license"] == "BSD-3-Clause" and project["license-files"] == ["LICENSE"]
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("BSD 3-Clause License\n\nCopyright (c) 2026, linpred developers\n")
    assert "3. Neither the name of the copyright holder nor the names of its" in text
    assert "License :: OSI Approved :: BSD License" in project["classifiers"]


def test_citation_names_the_package_and_the_paper():
    yaml = pytest.importorskip("yaml")
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert citation["cff-version"] == "1.2.0" and citation["type"] == "software"
    assert citation["license"] == PYPROJECT["project"]["license"]
    assert linpred.__version__.startswith(f"{citation['version']}.")  # the version cited is the one installed
    paper = citation["preferred-citation"]
    assert paper["journal"] == "IEEE Transactions on Automatic Control"
    assert [author["family-names"] for author in paper["authors"]] == ["Bekiaris-Liberis", "Krstic"]
    assert paper["doi"] == "10.1109/TAC.2016.2558293"
    assert f"https://doi.org/{paper['doi']}" in PYPROJECT["project"]["urls"].values()


def test_changelog_has_every_version_and_an_unreleased_section():
    headings = re.findall(r"^## (.+)$", (ROOT / "CHANGELOG.md").read_text(encoding="utf-8"), flags=re.M)
    assert headings[0] == "Unreleased"
    assert [heading.split()[0] for heading in headings[1:]] == ["0.3", "0.2", "0.1"]
    assert linpred.__version__.startswith(headings[1].split()[0] + ".")  # the newest entry is this version's


def test_the_package_is_typed():
    """PEP 561: ``py.typed`` ships beside the code (in CI, the installed wheel's)."""
    assert (Path(linpred.__file__).parent / "py.typed").is_file()
    assert "Typing :: Typed" in PYPROJECT["project"]["classifiers"]


def test_the_root_holds_only_what_a_package_needs():
    try:
        tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    entries = {path.split("/", 1)[0] for path in tracked.splitlines()}
    assert entries <= ROOT_ENTRIES, f"unexpected files at the root: {sorted(entries - ROOT_ENTRIES)}"


def _requirements(names):
    """``{name: specifier}`` of the requirement strings `names` (``"numpy>=1.24.4"`` -> ``{"numpy": ">=1.24.4"}``)."""
    found = {}
    for requirement in names:
        match = re.fullmatch(r"([A-Za-z0-9_.\-]+)(\[[^\]]*\])?\s*(.*)", requirement.split(";")[0].strip())
        assert match, requirement
        found[match.group(1).lower()] = match.group(3).replace(" ", "")
    return found


def test_ci_tests_the_floors_the_package_claims():
    """.ci/minimum.txt pins each runtime dependency at the floor pyproject.toml claims, and nothing else."""
    floors = _requirements(PYPROJECT["project"]["dependencies"])
    lines = (ROOT / ".ci" / "minimum.txt").read_text(encoding="utf-8").splitlines()
    pins = dict(line.split("#")[0].strip().split("==") for line in lines if line.split("#")[0].strip())
    assert {name: f">={version}" for name, version in pins.items()} == floors


def test_lint_and_type_tools_are_pinned_exactly_and_tests_use_ranges():
    test = _requirements(PYPROJECT["project"]["optional-dependencies"]["test"])
    assert test["ruff"].startswith("==") and test["mypy"].startswith("==")
    loose = {name: spec for name, spec in test.items() if name not in ("ruff", "mypy")}
    assert all(spec.startswith(">=") for spec in loose.values()), loose


def test_the_python_versions_claimed_are_the_ones_ci_runs():
    claimed = sorted(re.findall(r"Programming Language :: Python :: (3\.\d+)$",
                                "\n".join(PYPROJECT["project"]["classifiers"]), flags=re.M))
    script = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert claimed == ["3.10", "3.11"] and "python3.10" in script  # 3.11: the machine's python3
    assert PYPROJECT["project"]["requires-python"] == f">={claimed[0]}"
