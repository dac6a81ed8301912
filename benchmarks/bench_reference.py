"""A formula reference against the hand-written family it equals: what the generated code costs.

``ExpressionReference("5*cos(t)", "5*sin(t)")`` is the paper's circle, as is ``CircleReference()``. Both
run the same closed loop (the reduced AUV under the geometric law, 20 s) on the compiled engine, one
run at a time and as a batch, and on the SciPy path; the table gives the medians and the ratio
formula / hand-written. It also times building the formula reference (parse, three derivatives,
code generation, from a warm SymPy) and plain ``scipy.integrate.solve_ivp`` of the same loop's
right-hand side as the outside peer of the SciPy path.

Usage::

    python benchmarks/bench_reference.py [--repeat 7] [--batch 1000]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _median_time(fn, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--batch", type=int, default=1000)
    args = ap.parse_args()
    from scipy.integrate import solve_ivp

    from nhtrack import (CircleReference, EngineOptions, ExpressionReference, GeometricController, ReducedPlant,
                         compose, simulate, simulate_batch)
    ExpressionReference("2*cos(t)", "sin(t)")                        # SymPy warm
    fresh = iter(range(1, 10**6))                                    # a new formula each time: a new module
    build = _median_time(lambda: ExpressionReference(f"5*cos(t) + t/{next(fresh)}", "5*sin(t)"), args.repeat)
    refs = {"hand": CircleReference(), "formula": ExpressionReference("5*cos(t)", "5*sin(t)")}
    x0 = [0.0] * 5
    rows = {}
    for name, ref in refs.items():
        loop = compose(ReducedPlant(), GeometricController(), ref)
        eng = EngineOptions()
        simulate(ReducedPlant(), GeometricController(), ref, x0, 20.0, integrator=eng)    # compile
        single = _median_time(lambda: simulate(ReducedPlant(), GeometricController(), ref, x0, 20.0,
                                               integrator=eng), args.repeat)
        X0 = np.zeros((args.batch, 5))
        X0[:, 0] = np.linspace(-1, 1, args.batch)
        simulate_batch(loop, X0[:2], 20.0)
        batch = _median_time(lambda: simulate_batch(loop, X0, 20.0), max(3, args.repeat // 2))
        scipy_path = _median_time(lambda: simulate(ReducedPlant(), GeometricController(), ref, x0, 20.0),
                                  max(3, args.repeat // 2))
        f = loop.python_functions().rhs
        cs, a = loop.initial_cs(), loop.args
        y0 = loop.initial_state(x0)
        plain = _median_time(lambda: solve_ivp(lambda t, y: f(t, y, cs, a), (0.0, 20.0), y0, method="DOP853",
                                               rtol=1e-9, atol=1e-12), max(3, args.repeat // 2))
        rows[name] = (single, batch, scipy_path, plain)
    print(f"building ExpressionReference('5*cos(t) + t/k', '5*sin(t)'), a new k each time (parse, derivatives, "
          f"code written and imported): median {build * 1e3:.1f} ms")
    print(f"{'':12s} {'engine, 1 run':>14s} {f'batch of {args.batch}':>14s} {'SciPy path':>12s} "
          f"{'solve_ivp':>12s}")
    for name, (s, b, sp, pl) in rows.items():
        print(f"{name:12s} {s * 1e3:11.2f} ms {b:12.3f} s {sp:10.3f} s {pl:10.3f} s")
    h, fo = rows["hand"], rows["formula"]
    print(f"{'formula/hand':12s} {fo[0] / h[0]:13.2f}x {fo[1] / h[1]:13.2f}x {fo[2] / h[2]:11.2f}x "
          f"{fo[3] / h[3]:11.2f}x")


if __name__ == "__main__":
    main()
