"""Nanoseconds per step of every exported law: the C library against the Python and numba laws, and CasADi's C.

For each law, the measurements and references of a 60 s sampled run on the paper's circle (100 Hz,
the constrained plant, from rest) are replayed, in the same process, through

* ``C step``: the exported library's ``nhtrack_NAME_step`` (guard, law, the states' RK4), timed in C
  (``clock_gettime``) over the 6,001 samples;
* ``C law``: its ``nhtrack_NAME_law`` alone at the same inputs;
* ``CasADi law``: the same hot law rebound to CasADi (``SX``), ``Function.generate`` C, compiled with the
  same ``-O2`` and called through its C API at the same inputs (the strongest peer that generates C
  from a symbolic law; the discrete state is fixed at the track mode, as CasADi cannot branch on it);
* ``numba law``: ``nhtrack.backend.jit`` of the hot law, called in a compiled loop;
* ``Python step``: :class:`nhtrack.solvers.sampled.SampledLaw`, the library's Python twin.

Every figure is the median of ``--repeat`` passes (each pass takes the mean over the samples); the
ratios are to ``C step`` and to ``C law``. The machine is noisy: compare ratios from one run.

    pip install -e ".[bench]"
    python benchmarks/bench_export.py [--repeat 7] [--laws geometric,eso]
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from nhtrack import CircleReference, ConstrainedPlant, simulate
from nhtrack.backend import jit, rebind
from nhtrack.export.binding import compiler
from nhtrack.export.library import CLaw
from nhtrack.export.templates import CFLAGS
from nhtrack.export.write import write_library
from nhtrack.solvers.sampled import SampledLaw
from nhtrack.registry import CONTROLLERS, create_controller
from nhtrack.solvers.sampled import SampledIntegrator
from nhtrack.vehicles.auv.params import AUVParams

DT, T = 0.01, 60.0
REF = CircleReference()
LAWS = ("geometric", "kanayama", "samson", "dfl", "backstepping", "robust", "eso", "sideslip", "sideslip_eso")

_HARNESS = r"""
#include "@P@.h"
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }

int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "r");
    int repeat = atoi(argv[2]), n, i, j, rep;
    double *M, *R, *XC, *CS;
    @P@_params p; @P@_state s; @P@_measurement m; @P@_output out;
    double u[8], dxc[64], diag[64], sink = 0.0;
    if (fscanf(f, "%d", &n) != 1) return 2;
    M = malloc(sizeof(double) * n * @NM@); R = malloc(sizeof(double) * n * 8);
    XC = malloc(sizeof(double) * n * (@NC@ + 1)); CS = malloc(sizeof(double) * n * (@NCS@ + 1));
    for (i = 0; i < n; ++i) {
        for (j = 0; j < @NM@; ++j) if (fscanf(f, "%lf", &M[i * @NM@ + j]) != 1) return 2;
        for (j = 0; j < 8; ++j) if (fscanf(f, "%lf", &R[i * 8 + j]) != 1) return 2;
        for (j = 0; j < @NC@; ++j) if (fscanf(f, "%lf", &XC[i * (@NC@ + 1) + j]) != 1) return 2;
        for (j = 0; j < @NCS@; ++j) if (fscanf(f, "%lf", &CS[i * (@NCS@ + 1) + j]) != 1) return 2;
    }
    @P@_default_params(&p);
    for (rep = 0; rep < repeat; ++rep) {
        double t0, t1;
        @P@_init(&s, &p, 0, 0.0);
        t0 = now();
        for (i = 0; i < n; ++i) {
            double *mi = &M[i * @NM@];
@FILL@
            if (@P@_step(&s, &p, &m, 0, &out) != NHTRACK_OK) { fprintf(stderr, "step failed at %d\n", i); return 3; }
            sink += out.@U0@;
        }
        t1 = now();
        printf("step %.1f\n", 1e9 * (t1 - t0) / n);
        t0 = now();
        for (i = 0; i < n; ++i) {
            @P@_law(0.0, &M[i * @NM@], &R[i * 8], &XC[i * (@NC@ + 1)], &CS[i * (@NCS@ + 1)], &p, u, dxc, diag);
            sink += u[0];
        }
        t1 = now();
        printf("law %.1f\n", 1e9 * (t1 - t0) / n);
    }
    fprintf(stderr, "%g\n", sink);
    return 0;
}
"""

_CASADI_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "peer.h"

static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }

int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "r");
    int repeat = atoi(argv[2]), n, i, rep, ni = @NI@;
    double *IN, out[256], sink = 0.0, w[100000];
    const double *arg[1];
    double *res[1];
    casadi_int iw[1000];
    if (fscanf(f, "%d", &n) != 1) return 2;
    IN = malloc(sizeof(double) * n * ni);
    for (i = 0; i < n * ni; ++i) if (fscanf(f, "%lf", &IN[i]) != 1) return 2;
    res[0] = out;
    for (rep = 0; rep < repeat; ++rep) {
        double t0 = now(), t1;
        for (i = 0; i < n; ++i) {
            arg[0] = &IN[i * ni];
            peer(arg, res, iw, w, 0);
            sink += out[0];
        }
        t1 = now();
        printf("casadi %.1f\n", 1e9 * (t1 - t0) / n);
    }
    fprintf(stderr, "%g\n", sink);
    return 0;
}
"""


def replay(name: str) -> tuple:
    """The law and the inputs of its 60 s sampled circle run: rows (m, r, xc, cs) at every sample."""
    ctrl = create_controller(name, "constrained", AUVParams(), reference=REF)
    law = SampledLaw(ctrl, REF, DT)
    res = simulate(ConstrainedPlant(), ctrl, REF, [0.0] * 5, T, integrator=SampledIntegrator(DT, law=law))
    m = np.column_stack([res.q, res.v, res.eta2])[:, :len(ctrl.requires)]
    r = np.array([np.r_[REF.hot_eval(t, REF.hot_params())] for t in res.t])
    nc = int(ctrl.n_state)
    xc = res.x[:, res.x.shape[1] - nc:] if nc else np.zeros((res.t.size, 0))
    cs = np.zeros((res.t.size, int(ctrl.n_discrete)))
    return ctrl, m, r, xc, cs


def c_times(ctrl, rows, folder: Path, repeat: int) -> dict:
    lib = CLaw(ctrl, REF, DT)
    out = folder / lib.name
    write_library(lib, out)
    m, r, xc, cs = rows
    nm, nc, ncs = m.shape[1], xc.shape[1], cs.shape[1]
    fill = "\n".join(f"            m.{f.name} = mi[{i}];" for i, f in enumerate(lib.measurement_field().children))
    text = (_HARNESS.replace("@P@", lib.prefix).replace("@NM@", str(nm)).replace("@NC@", str(nc))
            .replace("@NCS@", str(ncs)).replace("@FILL@", fill).replace("@U0@", lib.output_field().children[0].name))
    (out / "bench.c").write_text(text)
    data = out / "inputs.txt"
    with data.open("w") as fh:
        fh.write(f"{m.shape[0]}\n")
        for row in zip(m, r, xc, cs):
            fh.write(" ".join(f"{v:.17g}" for part in row for v in part) + "\n")
    exe = out / "bench"
    subprocess.run([*compiler().split(), "-std=c99", "-O2", "-D_POSIX_C_SOURCE=199309L", "-o", str(exe),
                    str(out / "bench.c"), str(out / f"{lib.prefix}.c"), "-lm"], check=True)
    lines = subprocess.run([str(exe), str(data), str(repeat)], capture_output=True, text=True, check=True).stdout
    got: dict = {"step": [], "law": []}
    for key, value in (ln.split() for ln in lines.strip().splitlines()):
        got[key].append(float(value))
    return {k: statistics.median(v) for k, v in got.items()}


def casadi_time(ctrl, rows, folder: Path, repeat: int) -> float | None:
    """CasADi's generated C of the same hot law (track mode), ns per call; None without CasADi."""
    try:
        import casadi as ca
    except ImportError:
        return None
    m, r, xc, cs = rows
    nm, nc = m.shape[1], xc.shape[1]
    x = ca.SX.sym("x", nm + 8 + nc)
    law = rebind(ctrl.hot_law, "casadi")
    ms = tuple(x[i] for i in range(nm))
    rs = tuple(x[nm + i] for i in range(8))
    xs = tuple(x[nm + 8 + i] for i in range(nc))
    u, dxc, diag = law(0.0, ms, rs, xs, tuple(float(v) for v in cs[0]), ctrl.hot_params())
    f = ca.Function("peer", [x], [ca.vertcat(*u, *dxc, *diag)])
    out = folder / f"casadi_{ctrl.name}"
    out.mkdir(exist_ok=True)
    f.generate("peer.c", {"with_header": True})
    Path("peer.c").replace(out / "peer.c")
    Path("peer.h").replace(out / "peer.h")
    (out / "bench.c").write_text(_CASADI_HARNESS.replace("@NI@", str(nm + 8 + nc)))
    data = out / "inputs.txt"
    with data.open("w") as fh:
        fh.write(f"{m.shape[0]}\n")
        for row in zip(m, r, xc):
            fh.write(" ".join(f"{v:.17g}" for part in row for v in part) + "\n")
    exe = out / "bench"
    subprocess.run([*compiler().split(), "-std=c99", "-O2", "-D_POSIX_C_SOURCE=199309L", "-o", str(exe),
                    str(out / "bench.c"), str(out / "peer.c"), "-lm"], check=True, cwd=out)
    lines = subprocess.run([str(exe), str(data), str(repeat)], capture_output=True, text=True, check=True).stdout
    return statistics.median(float(ln.split()[1]) for ln in lines.strip().splitlines())


def numba_time(ctrl, rows, repeat: int) -> float:
    import numba
    law = jit(ctrl.hot_law)
    p = ctrl.hot_params()
    m, r, xc, cs = rows

    @numba.njit
    def loop(M, R, XC, CS, p):
        total = 0.0
        for i in range(M.shape[0]):
            mi = (M[i, 0], M[i, 1], M[i, 2], M[i, 3], M[i, 4], M[i, 5])
            ri = (R[i, 0], R[i, 1], R[i, 2], R[i, 3], R[i, 4], R[i, 5], R[i, 6], R[i, 7])
            u, _d, _g = law(0.0, mi, ri, tuple_of(XC[i]), (CS[i, 0], CS[i, -1]), p)
            total += u[0]
        return total

    tuple_of = _tuple_maker(xc.shape[1])
    args = (np.ascontiguousarray(m), np.ascontiguousarray(r), np.ascontiguousarray(xc) if xc.shape[1] else
            np.zeros((m.shape[0], 1)), np.ascontiguousarray(cs), p)
    loop(*args)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        loop(*args)
        ts.append((time.perf_counter() - t0) / m.shape[0] * 1e9)
    return statistics.median(ts)


def _tuple_maker(n: int):
    """A compiled ``row -> tuple`` of ``n`` floats (the law's states as the hot law takes them)."""
    import numba
    src = f"def make(a):\n    return ({''.join(f'a[{i}], ' for i in range(n))})\n"
    ns: dict = {}
    exec(src, ns)                                         # noqa: S102 (a fixed tuple constructor)
    return numba.njit(ns["make"])


def python_time(ctrl, rows, repeat: int, n: int = 1000) -> float:
    m = rows[0][:n]
    ts = []
    for _ in range(repeat):
        law = SampledLaw(ctrl, REF, DT)
        law.start(0.0, m[0])
        t0 = time.perf_counter()
        for mi in m:
            law.step(mi)
        ts.append((time.perf_counter() - t0) / len(m) * 1e9)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--laws", default=",".join(LAWS))
    args = ap.parse_args()
    laws = [n for n in args.laws.split(",") if n]
    unknown = sorted(set(laws) - set(CONTROLLERS))
    if unknown:
        ap.error(f"unknown laws {unknown}")
    print(f"{T:g} s of the circle at {DT * 1e3:g} ms (constrained plant, from rest), replayed; medians of "
          f"{args.repeat}; gcc {CFLAGS.split()[1]}")
    print(f"{'law':13s} {'C step':>8s} {'C law':>8s} {'CasADi':>8s} {'numba':>8s} {'Python':>9s}  [ns]   "
          f"{'CasADi/C':>8s} {'numba/C':>8s} {'Py/C step':>9s}  {'.c [kB]':>7s} {'.o text [B]':>11s}")
    with tempfile.TemporaryDirectory(prefix="nhtrack-bench-") as tmp:
        folder = Path(tmp)
        for name in laws:
            ctrl, *rows = replay(name)
            c = c_times(ctrl, rows, folder, args.repeat)
            peer = casadi_time(ctrl, rows, folder, args.repeat)
            nb = numba_time(ctrl, rows, args.repeat)
            py = python_time(ctrl, rows, args.repeat)
            src = folder / name / f"nhtrack_{name}.c"
            obj = folder / name / "size.o"
            subprocess.run([*compiler().split(), *CFLAGS.split(), "-c", str(src), "-o", str(obj)], check=True)
            text = subprocess.run(["size", str(obj)], capture_output=True, text=True).stdout.split()[6]
            ratio = f"{peer / c['law']:8.2f}" if peer else f"{'-':>8s}"
            print(f"{name:13s} {c['step']:8.0f} {c['law']:8.0f} {peer or float('nan'):8.0f} {nb:8.0f} {py:9.0f}"
                  f"         {ratio} {nb / c['law']:8.2f} {py / c['step']:9.0f}  {src.stat().st_size / 1e3:7.1f} "
                  f"{text:>11s}")


if __name__ == "__main__":
    main()
