"""benchmarks/bench_engine.py's single-run table: the ratio column names the peer it divides by.

(The benchmark scripts have no test file of their own; their tables are report output, kept here.)
"""
import ast
import types
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_engine.py"


@pytest.fixture(scope="module")
def bench():
    """``single_run_table`` as bench_engine.py defines it, compiled on its own.

    The table is pure formatting (it reads no global of the script), so the test needs neither the
    script's imports (the benchmarked libraries, the engine's entry points) nor its side effects.
    """
    tree = ast.parse(BENCH.read_text(encoding="utf-8"), filename=str(BENCH))
    defs = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "single_run_table"]
    assert len(defs) == 1, "bench_engine.py defines single_run_table once"
    ns: dict = {}
    exec(compile(ast.Module(body=defs, type_ignores=[]), str(BENCH), "exec"), ns)
    return types.SimpleNamespace(single_run_table=ns["single_run_table"])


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
