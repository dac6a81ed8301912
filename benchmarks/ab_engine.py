"""Two versions of the stepper (``nhtrack/solvers/engine.py``) side by side in one process.

The kernel alone on the circle (dp5, dop853, rk4) and the point with the terminal hold (events), each
version bound to the same loop and compiled, checked bitwise equal (states and counters), then timed
interleaved: 15 repeats of 20 runs each, the ratio per repeat, its median and range.

    git show HEAD~1:src/nhtrack/solvers/engine.py > /tmp/engine_old.py
    python benchmarks/ab_engine.py /tmp/engine_old.py src/nhtrack/solvers/engine.py
"""
from __future__ import annotations

import importlib.util
import statistics
import sys
import time

import numpy as np

from nhtrack import CircleReference, GeometricController, PointReference, ReducedPlant, TerminalHold, compose
from nhtrack.backend import bind_used, jit
from nhtrack.solvers.grid import output_grid
from nhtrack.solvers.tableaux import TABLEAUX

REPEATS, RUNS = 15, 20


def load(path: str, name: str):
    """The engine module at ``path``, imported as ``nhtrack.solvers.<name>``."""
    spec = importlib.util.spec_from_file_location(f"nhtrack.solvers.{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def cases():
    circle = compose(ReducedPlant(), GeometricController(), CircleReference())
    point = compose(ReducedPlant(), GeometricController(terminal=TerminalHold(0.05)), PointReference((5.0, -5.0)))
    return (("circle dp5", circle, "dp5"), ("circle dop853", circle, "dop853"), ("circle vern7", circle, "vern7"),
            ("circle tsit5", circle, "tsit5"), ("circle rk4 h=0.01", circle, "rk4"),
            ("point with the hold, dp5", point, "dp5"))


def run(kernel, loop, method):
    """One run of 20 s (201 samples) at rtol 1e-6, atol 1e-8: the states and the counters."""
    y0, grid = loop.initial_state([0] * 5), output_grid(20.0, 0.1)
    X, CS, info = np.empty((grid.size, y0.size)), np.zeros((grid.size, 2)), np.zeros(6)
    h = 0.01 if method == "rk4" else np.inf
    kernel(y0, loop.records()[0], grid, 1e-6, 1e-8, h, 10**6, 1e6, X, CS, info)
    return X, info


def main() -> None:
    versions = [load(sys.argv[1], "engine_a"), load(sys.argv[2], "engine_b")]
    print("| case | A [us] | B [us] | median B/A | range |")
    print("|---|---|---|---|---|")
    for label, loop, method in cases():
        names = dict(loop.kernel_names(), **TABLEAUX[method].constants(),
                     RESOLVES=loop.resolves and TABLEAUX[method].adaptive)
        ks = [jit(bind_used(v.integrate, names)) for v in versions]
        (xa, ia), (xb, ib) = (run(k, loop, method) for k in ks)
        assert np.array_equal(xa, xb) and np.array_equal(ia, ib), f"{label}: the versions differ"
        times: list[list[float]] = [[], []]
        for _ in range(REPEATS):
            for j, k in enumerate(ks):
                t0 = time.perf_counter()
                for _ in range(RUNS):
                    run(k, loop, method)
                times[j].append((time.perf_counter() - t0) / RUNS)
        ratios = [b / a for a, b in zip(*times)]
        print(f"| {label} | {statistics.median(times[0]) * 1e6:.1f} | {statistics.median(times[1]) * 1e6:.1f} | "
              f"{statistics.median(ratios):.3f} | {min(ratios):.2f}-{max(ratios):.2f} |")
    print("\nstates and counters bitwise equal in every case")


if __name__ == "__main__":
    main()
