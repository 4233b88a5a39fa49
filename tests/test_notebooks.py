"""Every notebook runs top to bottom on the linpred under test and shows a figure; none is committed with outputs.

The notebooks are executed once per session (the ``executed_notebooks``
fixture, tests/conftest.py); the documentation build reuses those outputs.
How long they take is measured in ``benchmarks/``, not asserted here.
"""

import pathlib

import nbformat
import pytest

import linpred

# One worker runs the notebooks and the docs build, which reuses their outputs (pyproject.toml: loadgroup).
pytestmark = pytest.mark.xdist_group("notebooks")

NOTEBOOKS = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
PATHS = sorted(NOTEBOOKS.glob("*.ipynb"))


def test_the_notebooks_are_there():
    assert [path.name for path in PATHS] == ["01_gain_design.ipynb", "02_exponential_decay.ipynb",
                                             "03_uncompensated_comparison.ipynb", "04_unicycle.ipynb",
                                             "05_robustness.ipynb", "06_many_runs.ipynb",
                                             "07_output_feedback.ipynb", "08_robust_design.ipynb",
                                             "09_tracking.ipynb", "10_against_smith.ipynb",
                                             "11_time_varying_delays.ipynb"]


@pytest.mark.parametrize("path", PATHS, ids=[path.stem for path in PATHS])
def test_notebook_is_committed_without_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    nbformat.validate(notebook)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code, f"{path.name} has no code"
    dirty = [i for i, cell in enumerate(code) if cell.outputs or cell.execution_count is not None]
    assert not dirty, f"{path.name}: code cells {dirty} carry outputs; clear them before committing"


@pytest.mark.slow
@pytest.mark.parametrize("path", PATHS, ids=[path.stem for path in PATHS])
def test_notebook_runs(path, executed_notebooks):
    """Run in a fresh kernel from an empty directory, headless; the kernel must import this linpred."""
    notebook, error, imported = executed_notebooks.run(path.stem)
    if error is not None:
        raise error  # CellExecutionError: the failing cell and its traceback
    assert imported == str(pathlib.Path(linpred.__file__).resolve()), f"the kernel imported {imported}"
    images = sum("image/png" in output.get("data", {}) for cell in notebook.cells if cell.cell_type == "code"
                 for output in cell.outputs)
    assert images >= 1, f"{path.name} showed no figure"
