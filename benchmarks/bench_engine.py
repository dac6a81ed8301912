"""The compiled engine against its peers, side by side in one process.

Case: the paper's circle, 20 s, gains (1, 5, 25, 10), output every 0.01 s.
Runners: python-control ``input_output_response`` (needs ``nhtrack[control]``),
SciPy ``solve_ivp`` with a Python right-hand side, nhtrack's single-run engine
and its batch engine. Every runner's error is max |q - q_ref| on the grid
against SciPy DOP853 at rtol 1e-12; times are medians of --repeat runs; the
ratio is the first runner's median (python-control's, or SciPy's when
python-control is not installed; the column header names it) over the runner's.

Then: batch time against N (perturbed circles: random initial heading, +-20 %
gains) and against the horizon; the 10,000-run batch's error on a sample and
its peak RSS (in a child process); the JIT compile time, cold (empty cache)
and warm (a second process loading the cache), each in a fresh process.

    pip install -e ".[bench]"
    python benchmarks/bench_engine.py [--repeat 7] [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from nhtrack import CircleReference, Gains, GeometricController, ReducedPlant, ScipyIntegrator, simulate
from nhtrack.sim.fast import EngineOptions, run_arrays, simulate_batch, warm_up
from nhtrack.sim.simulate import _Loop

T, DT = 20.0, 0.01
GRID = np.linspace(0.0, T, int(round(T / DT)) + 1)
RTOL, ATOL = 1e-6, 1e-8                     # every runner at the same tolerances
BATCH_OPT = EngineOptions(rtol=5e-7, atol=1e-7)   # chosen by measured error <= 1e-6 on random headings


def median_time(fn, repeat):
    ts = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def single_run_table(rows) -> str:
    """The single-run table; ``rows`` are ``(runner, peer name, median time, error)``, the first is the peer."""
    peer_name, peer = rows[0][1], rows[0][2]
    lines = [f"| runner | median time [ms] | max abs error in q [m] | speed-up vs {peer_name} |", "|---|---|---|---|"]
    lines += [f"| {name} | {tm * 1e3:.3f} | {e:.2e} | {peer / tm:.0f}x |" for name, _, tm, e in rows]
    return "\n".join(lines)


def perturbed(N, seed=1):
    rng = np.random.default_rng(seed)
    x0 = np.zeros((N, 5))
    x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
    G = np.tile(Gains().to_array(), (N, 1))
    G[:, [0, 4, 5, 6]] *= rng.uniform(0.8, 1.2, (N, 4))
    G[:, 3] = G[:, 0]
    return x0, G


def batch_error(b, x0, G, n_sample):
    errs = []
    for i in np.linspace(0, b.N - 1, n_sample).astype(int):
        g = Gains(k1=[[G[i, 0], 0], [0, G[i, 3]]], k2=G[i, 4], k3=G[i, 5], k4=G[i, 6])
        r = simulate(ReducedPlant(), GeometricController(g), CircleReference(), x0[i], b.t[-1],
                     t_eval=b.t, integrator=ScipyIntegrator(rtol=1e-12, atol=1e-14))
        errs.append(np.abs(b.X[i, :, :3] - r.q).max())
    return max(errs)


def child(kind: str) -> dict:
    """Run in a fresh interpreter: compile timing or the 10k batch's RSS."""
    import resource
    if kind == "compile":
        t0 = time.perf_counter()
        w = warm_up()
        return {"warm_up_s": w, "total_s": time.perf_counter() - t0}
    warm_up()
    x0, G = perturbed(10_000)
    base = _vm("VmRSS")
    t0 = time.perf_counter()
    b = simulate_batch(x0, T, gains=G, reference=CircleReference(), dt_out=0.1, options=BATCH_OPT)
    return {"batch_s": time.perf_counter() - t0, "rss_before_mib": base, "rss_after_mib": _vm("VmRSS"),
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "result_mib": (b.X.nbytes + b.mode.nbytes + b.q3h.nbytes + b.info.nbytes) / 2**20}


def _vm(key: str) -> float:
    """Resident memory figures of this process from /proc (MiB)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return float(line.split()[1]) / 1024
    return float("nan")


def run_child(kind: str, env=None) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", kind], capture_output=True, text=True,
                         env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="smaller scaling sweeps")
    ap.add_argument("--child", default=None)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child)))
        return
    ref = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, T, dt_out=DT,
                   integrator=ScipyIntegrator(rtol=1e-12, atol=1e-14))
    loop = _Loop(ReducedPlant(), GeometricController(), CircleReference())
    err = lambda q: float(np.abs(q - ref.q).max())  # noqa: E731
    rows = []
    try:
        import control as ct
        sys_ = ct.nlsys(lambda t, x, u, p: loop(t, x), None, inputs=0, states=5, name="auv")
        tm, r = median_time(lambda: ct.input_output_response(
            sys_, GRID, 0, X0=np.zeros(5), solve_ivp_method="RK45",
            solve_ivp_kwargs=dict(rtol=RTOL, atol=ATOL)), a.repeat)
        rows.append(("python-control input_output_response (RK45)", "python-control", tm, err(r.states[:3].T)))
    except ImportError:
        print("python-control not installed (pip install 'nhtrack[control]'): ratios are against SciPy")
    tm, r = median_time(lambda: solve_ivp(loop, (0, T), np.zeros(5), method="RK45", t_eval=GRID, rtol=RTOL,
                                          atol=ATOL), a.repeat)
    rows.append(("SciPy solve_ivp, Python RHS (RK45)", "SciPy solve_ivp", tm, err(r.y[:3].T)))
    warm_up()
    pl, ctrl, rf = ReducedPlant(), GeometricController(), CircleReference()
    opt = EngineOptions(rtol=RTOL, atol=ATOL)
    tm, r = median_time(lambda: run_arrays(pl, ctrl, rf, [0] * 5, T, dt_out=DT, options=opt), a.repeat * 10)
    rows.append(("nhtrack engine, single run (DP5)", "nhtrack", tm, err(r[1][:, :3])))
    tm, r = median_time(lambda: run_arrays(pl, ctrl, rf, [0] * 5, T, dt_out=DT,
                                           options=EngineOptions(method="rk4", h=0.01)), a.repeat * 10)
    rows.append(("nhtrack engine, single run (RK4, h=0.01)", "nhtrack", tm, err(r[1][:, :3])))
    tm, r = median_time(lambda: simulate_batch(np.zeros((1, 5)), T, reference=rf, dt_out=DT, options=opt),
                        a.repeat * 10)
    rows.append(("nhtrack batch engine, N=1 (DP5)", "nhtrack", tm, err(r.X[0, :, :3])))
    print("\n## Single run: circle, 20 s, rtol 1e-6, atol 1e-8\n")
    print(single_run_table(rows))

    print(f"\n## Batch: perturbed circles (random heading, +-20 % gains), T = 20 s, dt_out = 0.1, "
          f"DP5 rtol {BATCH_OPT.rtol:g}, atol {BATCH_OPT.atol:g}, 2 threads\n")
    print("| N | median time [s] | per run [us] | all OK |")
    print("|---|---|---|---|")
    Ns = (1, 10, 100, 1000) if a.quick else (1, 10, 100, 1000, 10_000)
    last = None
    for N in Ns:
        x0, G = perturbed(N)
        tm, b = median_time(lambda: simulate_batch(x0, T, gains=G, reference=rf, dt_out=0.1, options=BATCH_OPT),
                            3 if N >= 1000 else a.repeat)
        print(f"| {N} | {tm:.4f} | {tm / N * 1e6:.1f} | {bool(b.ok.all())} |")
        last = (b, x0, G)
    b, x0, G = last
    print(f"\nmax error of the N={b.N} batch on 100 sampled runs vs DOP853 rtol 1e-12: "
          f"{batch_error(b, x0, G, 100):.2e} m")
    print("\n| horizon T [s] (N = 1000) | median time [s] |")
    print("|---|---|")
    x0, G = perturbed(1000)
    for Th in (10.0, 20.0, 40.0, 80.0):
        tm, _ = median_time(lambda: simulate_batch(x0, Th, gains=G, reference=rf, dt_out=0.1,
                                                   options=BATCH_OPT), 3)
        print(f"| {Th:.0f} | {tm:.3f} |")
    if not a.quick:
        rss = run_child("rss")
        print(f"\n10,000-run batch in a fresh process: {rss['batch_s']:.3f} s; RSS {rss['rss_before_mib']:.0f} MiB "
              f"before, {rss['rss_after_mib']:.0f} MiB after (result arrays {rss['result_mib']:.0f} MiB), "
              f"process peak {rss['peak_rss_mib']:.0f} MiB")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        cold = run_child("compile", env)
        warm = run_child("compile", env)
    print(f"\nJIT: cold compile {cold['warm_up_s']:.1f} s; second process (cache warm) "
          f"{warm['warm_up_s']:.2f} s")


if __name__ == "__main__":
    main()
