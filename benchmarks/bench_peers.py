"""The compiled engine against the fastest compiled peers, CyRK and numbalsoda, side by side in one process.

Case: the paper's circle (radius 5, omega 1), the reduced plant, the geometric law at gains (1, 5, 25, 10),
from rest at the origin, 20 s, 201 samples (dt_out = 0.1). The peers integrate one closed-loop
right-hand side written once as an njit function (:func:`port_rhs`, a careful hand port of the loop: the
circle, the law (27)-(36) with the heading error's cosine and sine as products, the feedback (22) and
the plant (24)-(25), cos/sin of the heading computed once), called through the C callbacks each
library asks for. A test-like check first: the port equals nhtrack's own right-hand side at random
states to 1e-12.

**The tolerance rule, the same for every runner.** The error of a run is max |q - q_ref| over the 201
samples, q_ref from SciPy DOP853 at rtol 1e-12, atol 1e-14. The ladder is rtol = 10**(-j/4),
j = 8, 9, ..., atol = rtol / 5. A runner's tolerance is the loosest rtol of the ladder whose error and
the errors of the next two tighter rungs are all <= TARGET (1e-6). In a batch the error is the largest
over a sample of its runs.

**Timing.** Every runner once per round, the rounds interleaved (--repeat rounds of --calls calls each);
the ratio of each runner to the fastest peer's time (CyRK Vern7; without CyRK nhtrack's dp5) is taken per
round and its median and range printed, with the medians of the times. Evaluations are counted by a
counting twin of each callback (not timed).
A batch of 10,000 runs (random heading, +-20 % gains, seed 1) runs in numba ``prange`` for every runner,
on 1 and on 2 threads.

    pip install -e ".[bench]"           # CyRK; numbalsoda needs gfortran (apt-get install gfortran)
    python benchmarks/bench_peers.py [--repeat 15] [--calls 20] [--batch 10000] [--quick]
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numba
import numpy as np
from numba import njit, prange

import nhtrack
from nhtrack import (
    CircleReference,
    EngineOptions,
    GeometricController,
    ReducedPlant,
    ScipyIntegrator,
    compose,
    simulate,
    simulate_batch,
    simulate_fast,
)
from nhtrack.solvers.compiled import kernels
from nhtrack.solvers.grid import output_grid
from nhtrack.solvers.tableaux import TABLEAUX

T, DT_OUT, TARGET = 20.0, 0.1, 1e-6
GRID = output_grid(T, DT_OUT)
LADDER = [10.0 ** (-j / 4) for j in range(8, 41)]            # rtol 1e-2 .. 1e-10; atol = rtol / 5
ENGINE_METHODS = [m for m in ("dp5", "tsit5", "vern7", "dop853") if m in TABLEAUX]
CYRK_METHODS = ("RK45", "DOP853", "Tsit5", "Vern7")
#: the fastest peer (measured): every ratio is to its time in the same round
PEER = "CyRK Vern7"

# -- the port: parameters in one float array --
PAR = ("k11", "k12", "k21", "k22", "k2", "k3", "k4", "d_u", "d_r", "inv_m11", "inv_m33", "alpha1", "alpha3",
       "inv_alpha1", "inv_alpha3", "cx", "cy", "r", "omega", "phase")
#: the counting twins' tally (the libraries copy ``args``): written through its address
COUNT = np.zeros(1)
COUNT_ADDRESS = COUNT.ctypes.data


def port_parameters(k11=1.0, k2=5.0, k3=25.0, k4=10.0) -> np.ndarray:
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    a = loop.args
    m, c = a.plant, a.reference
    vals = dict(k11=k11, k12=0.0, k21=0.0, k22=k11, k2=k2, k3=k3, k4=k4, d_u=m.d_u, d_r=m.d_r, inv_m11=m.inv_m11,
                inv_m33=m.inv_m33, alpha1=m.alpha1, alpha3=m.alpha3, inv_alpha1=m.inv_alpha1,
                inv_alpha3=m.inv_alpha3, cx=c.cx, cy=c.cy, r=c.r, omega=c.omega, phase=c.phase)
    return np.array([vals[k] for k in PAR])


@njit(inline="always")
def port_rhs(t, y, p, dy):
    """The closed loop's derivative, by hand: ``dy = f(t, y)`` for ``y = (q1, q2, q3, v1, v2)``."""
    k11, k12, k21, k22, k2, k3, k4 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    sa, ca = math.sin(p[18] * t + p[19]), math.cos(p[18] * t + p[19])
    ro = p[17] * p[18]
    ro2 = ro * p[18]
    ro3 = ro2 * p[18]
    yr1, yr2, yd1, yd2 = p[15] + p[17] * ca, p[16] + p[17] * sa, -ro * sa, ro * ca
    ydd1, ydd2, yddd1, yddd2 = -ro2 * ca, -ro2 * sa, ro3 * sa, -ro3 * ca
    q3, v1, v2 = y[2], y[3], y[4]
    c, s = math.cos(q3), math.sin(q3)
    e11, e12 = y[0] - yr1, y[1] - yr2
    w1, w2 = yd1 - (k11 * e11 + k12 * e12), yd2 - (k21 * e11 + k22 * e12)
    ed1, ed2 = v1 * c - yd1, v1 * s - yd2
    wd1, wd2 = ydd1 - (k11 * ed1 + k12 * ed2), ydd2 - (k21 * ed1 + k22 * ed2)
    wn = math.sqrt(w1 * w1 + w2 * w2)
    iw = 1.0 / wn
    iw2 = iw * iw
    c3r, s3r = w1 * iw, w2 * iw
    dot, crs = w1 * wd1 + w2 * wd2, w1 * wd2 - w2 * wd1
    q3rd = crs * iw2
    uh1 = -k2 * (v1 - wn) + dot * iw
    edd1, edd2 = uh1 * c - v1 * v2 * s - ydd1, uh1 * s + v1 * v2 * c - ydd2
    wdd1, wdd2 = yddd1 - (k11 * edd1 + k12 * edd2), yddd2 - (k21 * edd1 + k22 * edd2)
    q3rdd = ((w1 * wdd2 - w2 * wdd1) - 2.0 * crs * dot * iw2) * iw2
    sin_th, cos_th = s * c3r - c * s3r, c * c3r + s * s3r
    thd = v2 - q3rd
    uh2 = q3rdd - thd * cos_th - k4 * (thd + sin_th) - k3 * sin_th
    d1, d2 = -p[7] * v1 * p[9], -p[8] * v2 * p[10]               # G^T F on the constraint
    ub1, ub2 = (uh1 - d1) * p[13], (uh2 - d2) * p[14]            # the feedback (22)
    dy[0] = v1 * c
    dy[1] = v1 * s
    dy[2] = v2
    dy[3] = d1 + p[11] * ub1
    dy[4] = d2 + p[12] * ub2


cyrk_sig = numba.types.void(numba.types.CPointer(numba.types.double), numba.types.double,
                            numba.types.CPointer(numba.types.double), numba.types.CPointer(numba.types.double))
lsoda_sig = numba.types.void(numba.types.double, numba.types.CPointer(numba.types.double),
                             numba.types.CPointer(numba.types.double), numba.types.CPointer(numba.types.double))


@numba.cfunc(cyrk_sig)
def cyrk_rhs(dy, t, y, p):
    port_rhs(t, y, p, dy)


@numba.extending.intrinsic
def _pointer(typingctx, address):
    """The double pointer at an integer address."""
    sig = numba.types.CPointer(numba.types.double)(address)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return sig, codegen


@njit(inline="always")
def count_one():
    _pointer(COUNT_ADDRESS)[0] += 1.0


@numba.cfunc(cyrk_sig)
def cyrk_rhs_counting(dy, t, y, p):
    count_one()
    port_rhs(t, y, p, dy)


@numba.cfunc(lsoda_sig)
def lsoda_rhs(t, y, dy, p):
    port_rhs(t, y, p, dy)


@numba.cfunc(lsoda_sig)
def lsoda_rhs_counting(t, y, dy, p):
    count_one()
    port_rhs(t, y, p, dy)


# -- the runners: (t_eval, x0, params, rtol, atol) -> states on the grid (M, 5) --

def cyrk_runner(method: str, counting=False):
    from CyRK import nbsolve2_ivp
    addr = (cyrk_rhs_counting if counting else cyrk_rhs).address

    @njit
    def run(grid, y0, p, rtol, atol):
        sol = nbsolve2_ivp(addr, (grid[0], grid[-1]), y0, method=method, t_eval=grid, args=p, rtol=rtol, atol=atol)
        ok = sol.success
        Y = sol.y.T.copy()
        sol.free()
        if not ok:
            Y[:] = np.nan
        return Y
    return run


def lsoda_runner(counting=False):
    from numbalsoda import lsoda
    addr = (lsoda_rhs_counting if counting else lsoda_rhs).address

    @njit
    def run(grid, y0, p, rtol, atol):
        Y, ok = lsoda(addr, y0, grid, data=p, rtol=rtol, atol=atol, mxstep=1_000_000)
        if not ok:
            Y[:] = np.nan
        return Y
    return run


def peer_batch(run):
    """``run`` over N runs in numba ``prange``; run ``i`` has the parameters ``P[i]``."""
    @njit(parallel=True)
    def batch(grid, Y0, P, rtol, atol, X):
        for i in prange(Y0.shape[0]):
            X[i] = run(grid, Y0[i], P[i], rtol, atol)
    return batch


def peers(counting=False) -> dict:
    out = {f"CyRK {m}": cyrk_runner(m, counting) for m in CYRK_METHODS}
    try:
        out["numbalsoda lsoda"] = lsoda_runner(counting)
    except ImportError:
        pass
    return out


# -- the problem --

def loop():
    return compose(ReducedPlant(), GeometricController(), CircleReference())


def reference_states(x0, gains=(1.0, 5.0, 25.0, 10.0)) -> np.ndarray:
    from nhtrack import Gains
    ctrl = GeometricController(Gains(*gains))
    r = simulate(ReducedPlant(), ctrl, CircleReference(), x0, T, t_eval=GRID,
                 integrator=ScipyIntegrator(rtol=1e-12, atol=1e-14))
    return r.x


def check_port(n=1000, seed=0) -> float:
    """The largest relative difference between the port and nhtrack's own right-hand side at random states."""
    lp = loop()
    f = lp.python_functions(("rhs",)).rhs
    rng = np.random.default_rng(seed)
    p = port_parameters()
    worst = 0.0
    dy = np.empty(5)
    for _ in range(n):
        t, y = rng.uniform(0, 20), rng.uniform(-5, 5, 5)
        port_rhs(t, y, p, dy)
        ref = np.array(f(t, tuple(y), lp.initial_cs(), lp.args))
        worst = max(worst, float(np.max(np.abs(dy - ref) / np.maximum(1.0, np.abs(ref)))))
    return worst


def perturbed(N, seed=1):
    """N circles: random initial heading, +-20 % on k1 (both diagonal gains), k2, k3, k4 (bench_engine's)."""
    rng = np.random.default_rng(seed)
    x0 = np.zeros((N, 5))
    x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
    f = {k: rng.uniform(0.8, 1.2, N) for k in ("k1", "k2", "k3", "k4")}
    gains = np.column_stack([1.0 * f["k1"], 5.0 * f["k2"], 25.0 * f["k3"], 10.0 * f["k4"]])
    return x0, gains


def engine_records(lp, gains):
    A = lp.records(n=len(gains))
    g = A["controller"]["gains"]
    g["k11"], g["k22"], g["k2"], g["k3"], g["k4"] = gains[:, 0], gains[:, 0], gains[:, 1], gains[:, 2], gains[:, 3]
    return A


def port_records(gains):
    P = np.repeat(port_parameters()[None], len(gains), axis=0)
    for j, k in enumerate(("k11", "k2", "k3", "k4")):
        P[:, PAR.index(k)] = gains[:, j]
    P[:, PAR.index("k22")] = gains[:, 0]
    return P


# -- the tolerance rule --

def tune(error_of) -> tuple[float, float]:
    """(rtol, error): the loosest rung of :data:`LADDER` whose error and the next two tighter rungs' are all
    <= TARGET (``error_of(rtol)`` with atol = rtol / 5)."""
    errs = []
    for j, rtol in enumerate(LADDER):
        errs.append(error_of(rtol))
        if j >= 2 and all(e <= TARGET for e in errs[j - 2:j + 1]):
            return LADDER[j - 2], errs[j - 2]
    raise RuntimeError("no rung of the ladder reaches the target")


def max_q_error(Y, ref):
    e = np.abs(Y[..., :3] - ref[..., :3])
    return float(np.max(e)) if np.all(np.isfinite(e)) else math.inf


def single_runners():
    """name -> (run(rtol) -> states, evaluations(rtol) -> int)."""
    lp, pl, ctrl, rf = loop(), ReducedPlant(), GeometricController(), CircleReference()
    p, x0 = port_parameters(), np.zeros(5)
    out = {}
    for m in ENGINE_METHODS:
        def run(rtol, m=m):
            return simulate_fast(pl, ctrl, rf, x0, T, dt_out=DT_OUT, options=EngineOptions(m, rtol, rtol / 5))
        out[f"nhtrack simulate_fast {m}"] = (lambda rtol, run=run: run(rtol).x, lambda rtol, run=run: run(rtol).n_rhs,
                                             run)
    if hasattr(nhtrack, "Runner"):                       # 0.8: a loop composed once, run many times
        for m in ("vern7", "tsit5"):
            runner = {}

            def run(rtol, m=m, runner=runner):
                key = rtol
                if key not in runner:
                    runner[key] = nhtrack.Runner(lp, T, dt_out=DT_OUT, options=EngineOptions(m, rtol, rtol / 5))
                return runner[key](x0)
            out[f"nhtrack Runner {m}"] = (lambda rtol, run=run: run(rtol).x, lambda rtol, run=run: run(rtol).n_rhs,
                                          run)
    counting = peers(counting=True)
    for name, run in peers().items():
        def evals(rtol, c=counting[name]):
            COUNT[0] = 0.0
            c(GRID, x0, p, rtol, rtol / 5)
            return int(COUNT[0])
        out[name] = (lambda rtol, run=run: run(GRID, x0, p, rtol, rtol / 5), evals,
                     lambda rtol, run=run: run(GRID, x0, p, rtol, rtol / 5))
    return lp, out


def kernel_alone(lp, method, rtol, h=None, out=None):
    """nhtrack's kernel alone, arrays allocated once (what the result's building adds is the difference)."""
    opt = EngineOptions(method, rtol, rtol / 5, h=h)
    k = kernels(lp, method)
    y0 = lp.initial_state(np.zeros(5))
    X, CS, info = out or (np.empty((GRID.size, 5)), np.zeros((GRID.size, 2)), np.zeros(6))
    if not hasattr(k, "integrate_row"):                   # nhtrack 0.7 (the "before" of docs/engine-peers.md)
        rec = lp.records()[0]
        return lambda: k.integrate(y0, rec, GRID, opt.rtol, opt.atol, opt.h_max, opt.max_steps, opt.bound, X, CS,
                                   info)
    A = lp.record_row
    return lambda: k.integrate_row(y0, A, 0, GRID, opt.rtol, opt.atol, opt.h_max, opt.max_steps, opt.bound, X, CS,
                                   info)


def interleaved(fns: dict, repeat: int, calls: int, base: str) -> dict:
    """Median time per call of every runner, and the median over rounds of ``time / time[base]``."""
    times = {k: [] for k in fns}
    for _ in range(repeat):
        for k, f in fns.items():
            t0 = time.perf_counter()
            for _ in range(calls):
                f()
            times[k].append((time.perf_counter() - t0) / calls)
    return {k: (statistics.median(v), statistics.median(a / b for a, b in zip(v, times[base])),
                min(a / b for a, b in zip(v, times[base])), max(a / b for a, b in zip(v, times[base])))
            for k, v in times.items()}


def single_table(a) -> None:
    ref = reference_states(np.zeros(5))
    lp, runners = single_runners()
    tuned, fns = {}, {}
    for name, (states, evals, call) in runners.items():
        rtol, err = tune(lambda r, states=states: max_q_error(states(r), ref))
        tuned[name] = (rtol, err, evals(rtol))
        fns[name] = (lambda c=call, r=rtol: c(r))
    best = min((n for n in tuned if n.startswith("nhtrack")), key=lambda n: tuned[n][2])
    m = best.split()[-1]
    fns[f"nhtrack kernel alone {m}"] = kernel_alone(lp, m, tuned[best][0])
    tuned[f"nhtrack kernel alone {m}"] = tuned[best]
    base = PEER if PEER in fns else "nhtrack simulate_fast dp5"
    res = interleaved(fns, a.repeat, a.calls, base)
    print_table(f"Single run: circle, 20 s, 201 samples, error <= {TARGET:g} by the ladder rule ({a.repeat} rounds "
                f"x {a.calls} calls)", ("rtol (atol = rtol/5)", "error", "median [ms]", "RHS evaluations",
                                        "ns per evaluation"), res, base,
                lambda name, tm: (f"{tuned[name][0]:.2g}", f"{tuned[name][1]:.2g}", f"{tm * 1e3:.3f}",
                                  f"{tuned[name][2]}", f"{tm / tuned[name][2] * 1e9:.0f}"))


def print_table(heading: str, columns: tuple[str, ...], res: dict, base: str, cells) -> None:
    """A Markdown table of the runners of ``res`` (from :func:`interleaved`) by median time: ``cells(name,
    median)`` gives a row's ``columns``, then the ratio to ``base`` (median and range over the rounds)."""
    print(f"\n## {heading}\n")
    print("| runner | " + " | ".join(columns) + f" | time / {base} (median, range) |")
    print("|---" * (len(columns) + 2) + "|")
    for name in sorted(res, key=lambda n: res[n][0]):
        tm, r, lo, hi = res[name]
        print(f"| {name} | " + " | ".join(cells(name, tm)) + f" | {r:.2f} ({lo:.2f}-{hi:.2f}) |")


def batch_table(a) -> None:
    lp = loop()
    x0, gains = perturbed(a.batch)
    sample = np.linspace(0, a.batch - 1, 8 if a.quick else 16).astype(int)
    refs = np.array([reference_states(x0[i], gains[i]) for i in sample])
    A, P = engine_records(lp, gains), port_records(gains)
    fns, tuned = {}, {}
    for m in ENGINE_METHODS:
        def err(rtol, m=m):
            b = simulate_batch(lp, x0[sample], T, args=A[sample], dt_out=DT_OUT, options=EngineOptions(m, rtol, rtol / 5))
            return max_q_error(b.X, refs)
        rtol, e = tune(err)
        opt = EngineOptions(m, rtol, rtol / 5)
        b = simulate_batch(lp, x0[sample], T, args=A[sample], dt_out=DT_OUT, options=opt)
        tuned[f"nhtrack {m}"] = (rtol, e, float(np.mean(b.info[:, 3])))
        fns[f"nhtrack {m}"] = (lambda opt=opt: simulate_batch(lp, x0, T, args=A, dt_out=DT_OUT, options=opt))
    counting = peers(counting=True)
    for name, run in peers().items():
        batch = peer_batch(run)
        def err(rtol, batch=batch):
            Xs = np.empty((sample.size, GRID.size, 5))
            batch(GRID, x0[sample], P[sample], rtol, rtol / 5, Xs)
            return max_q_error(Xs, refs)
        rtol, e = tune(err)
        COUNT[0] = 0.0
        numba.set_num_threads(1)                          # (the tally is not atomic)
        peer_batch(counting[name])(GRID, x0[sample], P[sample], rtol, rtol / 5, np.empty((sample.size, GRID.size, 5)))
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        tuned[name] = (rtol, e, COUNT[0] / sample.size)
        fns[name] = (lambda batch=batch, rtol=rtol: batch(GRID, x0, P, rtol, rtol / 5,
                                                          np.empty((a.batch, GRID.size, 5))))   # a result per call
    for threads in (1, 2) if os.cpu_count() >= 2 else (1,):
        numba.set_num_threads(threads)
        base = PEER if PEER in fns else "nhtrack dp5"
        res = interleaved(fns, a.batch_repeat, 1, base)
        print_table(f"Batch: {a.batch} perturbed circles (random heading, +-20 % gains, seed 1), 20 s, 201 samples, "
                    f"{threads} thread(s), error <= {TARGET:g} on {sample.size} runs by the ladder rule",
                    ("rtol", "error", "median [s]", "per run [us]", "RHS evaluations per run (sample)"), res, base,
                    lambda name, tm: (f"{tuned[name][0]:.2g}", f"{tuned[name][1]:.2g}", f"{tm:.3f}",
                                      f"{tm / a.batch * 1e6:.1f}", f"{tuned[name][2]:.0f}"))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


@njit
def port_rk4(grid, y0, p, h_max, X):
    """The classical RK4 on :func:`port_rhs` with steps of at most ``h_max`` landing on every sample (the
    engine's fixed-step rule), states stored at the samples: the per-evaluation cost of a hand-written loop."""
    n = y0.size
    y, yt = y0.copy(), np.empty(n)
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    X[0] = y
    t = grid[0]
    for k in range(1, grid.size):
        m = max(1, int(math.ceil((grid[k] - t) / h_max - 1e-9)))
        h = (grid[k] - t) / m
        for _ in range(m):
            port_rhs(t, y, p, k1)
            for i in range(n):
                yt[i] = y[i] + 0.5 * h * k1[i]
            port_rhs(t + 0.5 * h, yt, p, k2)
            for i in range(n):
                yt[i] = y[i] + 0.5 * h * k2[i]
            port_rhs(t + 0.5 * h, yt, p, k3)
            for i in range(n):
                yt[i] = y[i] + h * k3[i]
            port_rhs(t + h, yt, p, k4)
            for i in range(n):
                y[i] = y[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0
            t = t + h
        t = grid[k]
        X[k] = y
    return X


def rk4_table(a) -> None:
    """ns per evaluation at RK4, h = 0.01 (8,000 evaluations a run): the engine's kernel against the port."""
    lp = loop()
    X, CS, info = np.empty((GRID.size, 5)), np.zeros((GRID.size, 2)), np.zeros(6)
    y0, p, Xp = lp.initial_state(np.zeros(5)), port_parameters(), np.empty((GRID.size, 5))
    fns = {"nhtrack engine kernel, rk4": kernel_alone(lp, "rk4", 0.5, h=0.01, out=(X, CS, info)),
           "njit RK4 loop on the port": lambda: port_rk4(GRID, y0, p, 0.01, Xp)}
    for f in fns.values():
        f()
    evals = int(info[3])
    base = "njit RK4 loop on the port"
    print_table(f"Per evaluation: RK4, h = 0.01, the circle's 20 s ({evals} evaluations; states equal to "
                f"{np.abs(X - Xp).max():.1e})", ("median [ms]", "ns per evaluation"),
                interleaved(fns, a.repeat, a.calls, base), base,
                lambda name, tm: (f"{tm * 1e3:.3f}", f"{tm / evals * 1e9:.1f}"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="interleaved rounds of single runs")
    ap.add_argument("--calls", type=int, default=20, help="calls per runner per round")
    ap.add_argument("--batch", type=int, default=10_000, help="runs in the batch")
    ap.add_argument("--batch-repeat", type=int, default=5, help="interleaved rounds of batches")
    ap.add_argument("--quick", action="store_true", help="3 rounds, a 1000-run batch")
    ap.add_argument("--no-batch", action="store_true", help="the single runs only")
    ap.add_argument("--no-single", action="store_true", help="the batches only")
    a = ap.parse_args()
    if a.quick:
        a.repeat, a.batch, a.batch_repeat = 3, 1000, 3
    print(f"load average before: {os.getloadavg()}; {os.cpu_count()} cores; numba {numba.__version__}")
    print(f"port vs nhtrack's right-hand side at 1000 random states: max relative difference {check_port():.1e}")
    if not a.no_single:
        single_table(a)
        rk4_table(a)
    if not a.no_batch:
        batch_table(a)
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
