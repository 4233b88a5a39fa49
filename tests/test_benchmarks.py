"""The benchmark modules import against this tree and each offers its rows (running them is benchmarks/run.py's job)."""

import importlib
import pathlib
import sys

import pytest

BENCHMARKS = pathlib.Path(__file__).resolve().parents[1] / "benchmarks"
MODULES = sorted(path.stem for path in BENCHMARKS.glob("bench_*.py"))


@pytest.fixture(autouse=True)
def _benchmarks_importable(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))


def test_there_are_benchmarks():
    assert "bench_linear" in MODULES and len(MODULES) >= 5


@pytest.mark.parametrize("name", MODULES)
def test_benchmark_module_imports_and_has_rows(name):
    module = importlib.import_module(name)
    assert callable(getattr(module, "rows", None)), f"benchmarks/{name}.py has no rows(quick) generator"
    sys.modules.pop(name, None)
