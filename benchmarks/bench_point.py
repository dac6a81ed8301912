"""Where the point under the law as printed stops being resolvable, and what the resolution stop costs.

The constants of :data:`nhtrack.status.RESOLUTION` come from this script. Part 1 runs the paper's
point, without the resolution stop (a step budget instead), and prints the |e1| the budget reaches,
as ``|e1| atol / (eps |y_r|)``: constant over the tolerances, so the stall is at a fixed multiple of
``eps |y_r| / atol``. Part 2 runs it with the stop at the CLI's defaults on every path and prints the stop
time, |e1|, steps and wall time.

    python benchmarks/bench_point.py            # about a minute
"""
from __future__ import annotations

import time

import numpy as np

from nhtrack import (DAEPlant, EngineOptions, Gains, GeometricController, IdasIntegrator, PointReference, ReducedPlant,
                     ScipyIntegrator, simulate)
from nhtrack.loop.hot import EPS

BUDGET = {"engine dop853": 3000, "idas": 5000}


class NoStop(GeometricController):
    """The geometric law, declared defined at the target: runs of it have no resolution stop."""

    singular_at_target = False


def stall(target, gains, rtol, atol) -> tuple[float, float]:
    """|e1| where the step budget runs out, without the stop, on the engine (DOP853) and IDAS: in units of
    eps max(1, |y_r|) / atol."""
    unit = EPS * max(1.0, *map(abs, target)) / atol
    out = []
    for name, integ, plant in (("engine dop853", EngineOptions(method="dop853", rtol=rtol, atol=atol,
                                                               max_steps=BUDGET["engine dop853"]), ReducedPlant()),
                               ("idas", IdasIntegrator(rtol=rtol, atol=atol, max_num_steps=BUDGET["idas"]),
                                DAEPlant())):
        if name == "idas" and atol > 1e-9:         # IDAS at loose tolerances is slow here and not the question
            out.append(float("nan"))
            continue
        ctrl = NoStop(Gains(*gains))
        res = simulate(plant, ctrl, PointReference(target), [0] * 5, 200.0, dt_out=0.1, integrator=integ)
        out.append(float(res.e1_norm[-1]) / unit)
    return tuple(out)


def main() -> None:
    print("part 1: |e1| at the step budget (3,000 engine steps; 5,000 IDAS steps per chunk), "
          "in units of eps max(1,|y_r|)/atol")
    print(f"{'target':>12} {'gains':>16} {'rtol':>7} {'atol':>7} {'engine':>9} {'idas':>9}")
    for target in ((5.0, -5.0), (50.0, 20.0)):
        for gains in ((1, 5, 25, 10), (2, 8, 40, 14)):
            for rtol in (1e-6, 1e-9):
                for atol in (1e-6, 1e-9, 1e-12):
                    e, i = stall(target, gains, rtol, atol)
                    print(f"{str(target):>12} {str(gains):>16} {rtol:7.0e} {atol:7.0e} {e:9.3g} {i:9.3g}")
    print("\npart 2: the stop at the CLI's defaults (rtol 1e-9, atol 1e-12), the paper's point, 20 s")
    for name, integ, plant in (("scipy DOP853", ScipyIntegrator(), ReducedPlant()),
                               ("engine dop853", EngineOptions(method="dop853", rtol=1e-9, atol=1e-12), ReducedPlant()),
                               ("idas", IdasIntegrator(rtol=1e-9, atol=1e-12), DAEPlant())):
        simulate(plant, GeometricController(), PointReference((5.0, -5.0)), [0] * 5, 20.0, integrator=integ)
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            res = simulate(plant, GeometricController(), PointReference((5.0, -5.0)), [0] * 5, 20.0,
                           integrator=integ)
            walls.append(time.perf_counter() - t0)
        print(f"  {name:14s} {res.status.name} at t = {res.t_stop:.3f} s, |e1| = {res.e1_norm[-1]:.3g} m, "
              f"{res.n_steps} steps, median wall {np.median(walls):.3f} s")


if __name__ == "__main__":
    main()
