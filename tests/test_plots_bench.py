"""benchmarks/bench_engine.py's single-run table: the ratio column names the peer it divides by.

(The benchmark scripts have no test file of their own; their tables are report output, kept here.)
"""
import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_engine.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_engine", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)         # defines functions only; nothing runs at import
    return mod


def test_ratio_column_names_scipy_without_python_control(bench):
    rows = [("SciPy solve_ivp, Python RHS (RK45)", "SciPy solve_ivp", 0.2, 1e-6),
            ("nhtrack engine, single run (DP5)", "nhtrack", 0.001, 1e-6)]
    header, _, scipy, engine = bench.single_run_table(rows).splitlines()
    assert header.endswith("| speed-up vs SciPy solve_ivp |") and "python-control" not in header
    assert scipy.endswith("| 1x |") and engine.endswith("| 200x |")


def test_ratio_column_names_python_control_when_it_ran(bench):
    rows = [("python-control input_output_response (RK45)", "python-control", 0.5, 1e-6),
            ("SciPy solve_ivp, Python RHS (RK45)", "SciPy solve_ivp", 0.25, 1e-6)]
    header, _, pc, scipy = bench.single_run_table(rows).splitlines()
    assert header.endswith("| speed-up vs python-control |")
    assert pc.endswith("| 1x |") and scipy.endswith("| 2x |")
