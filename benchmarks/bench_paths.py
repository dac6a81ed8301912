"""Compare the three integration paths of the AUV: DAE (IDAS), constrained ODE, reduced ODE.

Cases: the paper's point (law as printed) and circle scenarios over 20 s, and a
100 s circle. All paths at rtol 1e-8, atol 1e-10. Differences are taken
against the reduced ODE on the common horizon; drift is max |A(q) q'|; wall
times are medians of --repeat runs in this process.

    python benchmarks/bench_paths.py [--repeat 5]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from nhtrack import CircleReference, ConstrainedPlant, GeometricController, PointReference, ReducedPlant, simulate
from nhtrack.sim import DAEPlant, IdasIntegrator, ScipyIntegrator

CASES = [("point, 20 s", PointReference(), 20.0), ("circle, 20 s", CircleReference(), 20.0),
         ("circle, 100 s", CircleReference(), 100.0)]
PATHS = [("DAE (IDAS)", DAEPlant, IdasIntegrator(rtol=1e-8, atol=1e-10)),
         ("constrained ODE (DOP853)", ConstrainedPlant, ScipyIntegrator(rtol=1e-8, atol=1e-10)),
         ("reduced ODE (DOP853)", ReducedPlant, ScipyIntegrator(rtol=1e-8, atol=1e-10))]


def run(plant_cls, integ, ref, T, repeat):
    walls, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(plant_cls(), GeometricController(), ref, [0] * 5, T, dt_out=0.01, integrator=integ)
        walls.append(time.perf_counter() - t0)
    return res, statistics.median(walls)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    print("| case | path | status | horizon [s] | max abs(dq) vs reduced | max abs(dlambda) vs reduced "
          "| drift max abs(A q') | wall (median) [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for cname, ref, T in CASES:
        runs = {name: run(cls, integ, ref, T, a.repeat) for name, cls, integ in PATHS}
        base = runs["reduced ODE (DOP853)"][0]
        for name, (r, wall) in runs.items():
            n = min(r.t.size, base.t.size)
            dq = np.abs(r.q[:n] - base.q[:n]).max()
            dl = np.abs(r.lam[:n] - base.lam[:n]).max()
            print(f"| {cname} | {name} | {r.status.name} | {r.t[-1]:.1f} | {dq:.2e} | {dl:.2e} | "
                  f"{r.drift:.2e} | {wall:.3f} |")


if __name__ == "__main__":
    main()
