"""The study runner against its peers, side by side in one process.

Case: the Monte-Carlo study (b), shrunk or not: the constrained plant on the circle, 40 s, eight
parameters with +-30 % uniform errors (``studies/monte_carlo.toml``).

Rows (medians of --repeat runs; the ratio is the plain-SciPy per-run time over the row's):

* plain SciPy: ``nhtrack.simulate`` (DOP853 at the study's tolerances, Python right-hand side)
  over a sample of the study's runs, one after the other;
* the bare batch engine: ``simulate_batch`` + ``metrics`` on all runs, no storage;
* ``run_study`` in process: the same plus the chunked Parquet parts, the merge and the design;
* ``run_study`` on a Dask ``LocalCluster`` of 2 single-threaded worker processes (needs
  ``nhtrack[dask]``); the cluster is started once, outside the timing.

    python benchmarks/bench_study.py [--n 10000] [--repeat 3] [--scipy-sample 20]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from nhtrack import ScipyIntegrator, simulate, simulate_batch
from nhtrack.registry import PLANTS
from nhtrack.studies import StudySpec, run_study
from nhtrack.studies.spec import design, run_inputs

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def spec_for(n: int) -> StudySpec:
    with open(ROOT / "studies" / "monte_carlo.toml", "rb") as fh:
        data = tomllib.load(fh)
    data["study"]["n"] = n
    data["study"]["chunk"] = max(1, min(1000, n // 4))
    data.pop("plot", None)
    return StudySpec.from_mapping(data, source="bench")


def scipy_runs(spec: StudySpec, idx: np.ndarray) -> float:
    """Runs ``idx`` of the study one after another on the SciPy path: each run's plant built from its
    relative errors (``plant.*``), the study's controller and reference."""
    loop = run_inputs(spec, 0, 1)["loop"]
    worst = 0.0
    for i in idx:
        rel = {k.split(".", 1)[1]: float(v[0]) for k, v in design(spec, int(i), int(i) + 1).items()
               if k.startswith("plant.")}
        plant = PLANTS.create(spec.plant, params=spec.model.perturbed(rel))
        r = simulate(plant, loop.controller, loop.reference, spec.x0, spec.t_final, dt_out=spec.dt_out,
                     integrator=ScipyIntegrator("DOP853", rtol=spec.engine.rtol, atol=spec.engine.atol))
        worst = max(worst, float(np.hypot(*r.e1[-1])))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scipy-sample", type=int, default=20)
    a = ap.parse_args()
    spec = spec_for(a.n)
    run_study(spec_for(8), Path(tempfile.mkdtemp()) / "warm.parquet")     # compile outside the timing
    idx = np.linspace(0, spec.n - 1, a.scipy_sample).astype(int)
    t_scipy = median_time(lambda: scipy_runs(spec, idx), a.repeat) / idx.size

    def bare():
        b = simulate_batch(**run_inputs(spec, 0, spec.n))
        return b.metrics(spec.t_transient, spec.tol)

    t_bare = median_time(bare, a.repeat) / spec.n
    tmp = Path(tempfile.mkdtemp())
    count = iter(range(10**6))
    t_study = median_time(lambda: run_study(spec, tmp / f"s{next(count)}.parquet"), a.repeat) / spec.n
    rows = [("plain SciPy, nhtrack.simulate (DOP853), one run after another", t_scipy),
            ("bare batch engine: simulate_batch + metrics", t_bare),
            ("run_study in process (Parquet parts, merge)", t_study)]
    try:
        from dask.distributed import Client, LocalCluster
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            run_study(spec_for(8), tmp / "warm.parquet", scheduler=client)          # workers load the kernels
            t_dask = median_time(lambda: run_study(spec, tmp / f"d{next(count)}.parquet", scheduler=client),
                                 a.repeat) / spec.n
        rows.append(("run_study on a Dask LocalCluster, 2 workers x 1 thread", t_dask))
    except ImportError:
        print("(dask not installed: pip install 'nhtrack[dask]' for the distributed row)")
    print(f"\n## Study runner: Monte-Carlo (b), {spec.n} runs of {spec.t_final:g} s, chunks of {spec.chunk}, "
          f"medians of {a.repeat}\n")
    print("| runner | per run [ms] | whole study [s] | speed-up vs plain SciPy |")
    print("|---|---|---|---|")
    for name, t in rows:
        total = t * spec.n
        print(f"| {name} | {1e3 * t:.3f} | {total:.2f}{' (extrapolated)' if 'SciPy' in name else ''} | "
              f"{t_scipy / t:.0f}x |")
    print(f"\nrunner overhead over the bare engine: {100 * (t_study / t_bare - 1):+.1f} %")


if __name__ == "__main__":
    main()
