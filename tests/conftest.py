"""Shared fixtures: seeded random plants with stabilizing gains, the notebooks executed once; hypothesis profiles.

Helpers that test modules import live in ``_reference.py``, not here.
"""

import os
import sys

os.environ.setdefault("MPLBACKEND", "Agg")  # headless plots everywhere in the suite

import pathlib
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import settings

from _reference import DELAY_CASES, random_plant

if os.environ.get("PYTEST_XDIST_WORKER"):
    # One BLAS thread per worker: with a worker per core, BLAS threads of two workers spin against each other on
    # the small matrices the suite is made of (a dense scan took three times as long).
    from threadpoolctl import threadpool_limits

    BLAS_LIMIT = threadpool_limits(limits=1)

# Property tests (tests/test_properties.py): bounded for CI; HYPOTHESIS_PROFILE=dev for a longer search.
settings.register_profile("ci", max_examples=20, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=300, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
#: Seconds one notebook cell may take before its kernel is stopped: a hang guard, not a budget (cells take seconds).
CELL_TIMEOUT = 900


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)


@pytest.fixture(params=list(DELAY_CASES), ids=list(DELAY_CASES))
def plant(request, rng):
    return random_plant(rng, 3, DELAY_CASES[request.param])


class ExecutedNotebooks:
    """Each notebook of ``notebooks/`` executed at most once per session, on the linpred under test.

    ``run(name)`` returns ``(notebook, error, imported)``: the executed
    notebook (outputs up to the failing cell if one failed), the
    ``CellExecutionError`` or ``None``, and the path of the linpred the
    kernel imported. The executed copy is also written to ``directory``, so
    that the documentation is built from these very outputs
    (``LINPRED_EXECUTED_NOTEBOOKS``): one execution serves
    ``test_notebooks.py`` and ``test_docs_build.py``.
    """

    def __init__(self, directory):
        self.directory = directory
        self._results = {}
        self._locks = {path.stem: threading.Lock() for path in NOTEBOOKS}

    def run(self, name):
        with self._locks[name]:
            if name not in self._results:
                self._results[name] = self._execute(ROOT / "notebooks" / f"{name}.ipynb")
            return self._results[name]

    def run_all(self):
        """Every notebook, two kernels at a time (the CI machine has two cores)."""
        with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
            return dict(zip([path.stem for path in NOTEBOOKS], pool.map(self.run, [p.stem for p in NOTEBOOKS])))

    def _execute(self, path):
        import nbformat
        from nbclient import NotebookClient
        from nbclient.exceptions import CellExecutionError

        import linpred

        package = pathlib.Path(linpred.__file__).resolve()
        notebook = nbformat.read(path, as_version=4)
        check = nbformat.v4.new_code_cell("import linpred, pathlib\nprint(pathlib.Path(linpred.__file__).resolve())")
        notebook.cells.append(check)
        workdir = self.directory / f"{path.stem}.cwd"
        workdir.mkdir()
        # The kernel is another process: it must import this tree's linpred. It draws with IPython's inline
        # backend (headless), as in Jupyter: the suite's MPLBACKEND=Agg would keep its figures off the page.
        env = {key: value for key, value in os.environ.items() if key != "MPLBACKEND"}
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(package.parents[1]), os.environ.get("PYTHONPATH")]))
        client = NotebookClient(notebook, timeout=CELL_TIMEOUT, kernel_name="python3",
                                resources={"metadata": {"path": str(workdir)}})
        error = None
        try:
            client.execute(env=env)
        except CellExecutionError as failure:  # reported by that notebook's test, with the cell and traceback
            error = failure
        imported = None
        if error is None and check.outputs:
            imported = check.outputs[0].get("text", "").strip()
        notebook.cells.remove(check)
        nbformat.write(notebook, self.directory / path.name)
        return notebook, error, imported


@pytest.fixture(scope="session")
def executed_notebooks(tmp_path_factory):
    return ExecutedNotebooks(tmp_path_factory.mktemp("executed-notebooks"))


@pytest.fixture(scope="session")
def compiler():
    """The C compiler the export tests build with; the test is skipped (with the reason) where there is none."""
    from linpred.export import _build

    found = _build.find_compiler()
    if found is None:
        pytest.skip("no C compiler (cc or gcc) found: the generated code cannot be compiled here (CI has gcc)")
    return found


@pytest.fixture(autouse=True)
def _close_figures():
    """Plots create pyplot figures: close them after each test (matplotlib warns past 20 open figures)."""
    yield
    if "matplotlib.pyplot" in sys.modules:  # never import pyplot for a test that drew nothing
        sys.modules["matplotlib.pyplot"].close("all")
