"""The text of the exported library's files around the generated functions (:class:`~nhtrack.export.library.CLaw`).

The step written here is the C twin of :class:`nhtrack.solvers.sampled.SampledLaw`
(its docstring gives the rules both follow); the fixed-step method of the
law's states is printed from the tableau's numbers
(:func:`nhtrack.solvers.sampled.law_tableau`).
"""
from __future__ import annotations

import textwrap
from typing import Any

from ..solvers.sampled import STATUS_CODES, law_tableau
from .ccode import literal, math_shims
from .layout import typedefs

__all__ = ["header", "source", "makefile", "readme", "test_golden", "CFLAGS"]

CFLAGS = "-std=c99 -O2 -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Werror"


def _macros(lib: Any) -> dict[str, str]:
    up = lib.prefix.upper()
    s = lib.sizes
    return {"UP": up, "P": lib.prefix, "NM": str(s["NM"]), "NU": str(s["NU"]), "NC": str(s["NC"]),
            "NCS": str(s["NCS"]), "ND": str(s["ND"]), "NC1": str(max(s["NC"], 1)),
            "NCS1": str(max(s["NCS"], 1)), "ND1": str(max(s["ND"], 1))}


def _fill(text: str, values: dict[str, str]) -> str:
    for k, v in sorted(values.items(), key=lambda kv: -len(kv[0])):
        text = text.replace(f"@{k}@", v)
    return text


def _status_lines() -> str:
    return "\n".join(f"#define NHTRACK_{n} {v}    /* {why} */" for n, v, why in STATUS_CODES)


_HEADER = """/* @P@.h: the @NAME@ law of nhtrack as C99.
 * @PROVENANCE@
 * Generated from the law's hot functions; do not edit (export it again).
 *
 * No heap, no static mutable data, no recursion: the state is the caller's.
 * nhtrack_real is NHTRACK_REAL: double by default, -DNHTRACK_REAL=float for single precision.
 */
#ifndef @UP@_H
#define @UP@_H

#ifdef __cplusplus
extern "C" {
#endif

#ifndef NHTRACK_REAL
#define NHTRACK_REAL double
#endif
#ifndef NHTRACK_REAL_DEFINED
#define NHTRACK_REAL_DEFINED
typedef NHTRACK_REAL nhtrack_real;
#endif

#ifndef NHTRACK_STATUS_DEFINED
#define NHTRACK_STATUS_DEFINED
@STATUS@
#endif

#define @UP@_N_MEASUREMENT @NM@    /* @MEAS@ */
#define @UP@_N_INPUT @NU@          /* @INPUTS@ */
#define @UP@_N_STATE @NC@          /* the law's continuous states (observers, adaptation) */
#define @UP@_N_DISCRETE @NCS@      /* its discrete state (the terminal mode) */
#define @UP@_N_DIAG @ND@
#define @UP@_HAS_REFERENCE @HASREF@   /* 1: step evaluates its own reference when given NULL */
#define @UP@_SAMPLE_TIME @DT@         /* the default sample time [s] (params.sample_time) */

@TYPEDEFS@

/* The reference values y, y', y'', y''' (inertial frame) [m, m/s, m/s^2, m/s^3]. */
@REFTYPE@

/* The law's state, owned by the caller (set by init and reset, advanced by step). */
typedef struct {
    nhtrack_real t0;              /* the time of the first sample [s] */
    unsigned long k;              /* the samples taken: the next is at t0 + k sample_time */
    nhtrack_real xc[@NC1@];         /* continuous states */
    nhtrack_real cs[@NCS1@];        /* discrete state */
    nhtrack_real guard;           /* the terminal guard at the last sample */
    int ready;                    /* 1 after a successful init */
} @P@_state;

/* The parameters nhtrack exported (gains, model, terminal policy, reference, sample time). */
void @P@_default_params(@P@_params *p);
/* Check the parameters and start the law at t0 from the measurement m0 (the observers start there; NULL:
 * at the law's fixed start); NHTRACK_ERR_PARAMS for a NaN or a sample time <= 0, NHTRACK_ERR_INPUT for a
 * non-finite m0. */
int @P@_init(@P@_state *s, const @P@_params *p, const @P@_measurement *m0, nhtrack_real t0);
/* Start again at t0 from m0 (after a fault, a new mission), with the parameters init checked. */
int @P@_reset(@P@_state *s, const @P@_params *p, const @P@_measurement *m0, nhtrack_real t0);
/* One sample at t0 + k sample_time: the measurement m, the reference r (NULL: the built-in one),
 * the commanded inputs and the diagnostics in out. The inputs are held until the next step. */
int @P@_step(@P@_state *s, const @P@_params *p, const @P@_measurement *m,
                 const @P@_reference *r, @P@_output *out);

/* The law at one instant, on arrays: u[N_INPUT], dxc[N_STATE] (the states' rates), diag[N_DIAG]. */
int @P@_law(nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *xc,
                const nhtrack_real *cs, const @P@_params *p, nhtrack_real *u, nhtrack_real *dxc,
                nhtrack_real *diag);
/* The terminal guard (an event where it crosses zero from above) and the discrete state after it. */
nhtrack_real @P@_guard(nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *cs,
                           const @P@_params *p);
void @P@_jump(nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *cs,
                  const @P@_params *p, nhtrack_real *cs_out);
/* The built-in reference at t into r[8]; NHTRACK_ERR_NULL if the library has none. */
int @P@_reference_values(nhtrack_real t, const @P@_params *p, nhtrack_real *r);

#ifdef __cplusplus
}
#endif

#endif /* @UP@_H */
"""


def header(lib: Any) -> str:
    c = lib.controller
    provenance = "\n * ".join(textwrap.wrap(lib.provenance(), 100, break_on_hyphens=False))
    values = dict(_macros(lib), NAME=lib.name, PROVENANCE=provenance, STATUS=_status_lines(),
                  MEAS=", ".join(c.requires), INPUTS=", ".join(c.input_names),
                  HASREF="1" if lib.reference is not None else "0", DT=repr(lib.sample_time),
                  TYPEDEFS="\n\n".join([typedefs(lib.params_field(), lib.prefix),
                                        typedefs(lib.measurement_field(), lib.prefix),
                                        typedefs(lib.output_field(), lib.prefix)]),
                  REFTYPE=typedefs(lib.reference_field(), lib.prefix))
    return _fill(_HEADER, values)


_SOURCE = """/* @P@.c: the @NAME@ law of nhtrack as C99 (generated; do not edit). */
#include "@P@.h"

#include <math.h>

#define NH_R(x) ((nhtrack_real)(x))

@SHIMS@

static int nh_all_finite(const nhtrack_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

/* ---- generated from the hot functions ---- */

@FUNCTIONS@

/* ---- the public functions ---- */

void @P@_default_params(@P@_params *p)
{
    if (!p) {
        return;
    }
@DEFAULTS@
}

static int nh_params_ok(const @P@_params *p)
{
@PCHECKS@
    return isfinite(p->sample_time) && p->sample_time > NH_R(0.0);
}

int @P@_reset(@P@_state *s, const @P@_params *p, const @P@_measurement *m0, nhtrack_real t0)
{
    nhtrack_real m[@NM@];
    int j;
    if (!s || !p) {
        return NHTRACK_ERR_NULL;
    }
    if (!s->ready) {
        return NHTRACK_ERR_NOT_READY;
    }
    if (!isfinite(t0)) {
        return NHTRACK_ERR_PARAMS;
    }
    if (m0) {
@READ_M0@
        if (!nh_all_finite(m, @NM@)) {
            return NHTRACK_ERR_INPUT;
        }
    }
    s->t0 = t0;
    s->k = 0UL;
    for (j = 0; j < @NC1@; ++j) {
        s->xc[j] = NH_R(0.0);
    }
    s->cs[0] = NH_R(0.0);
    nh_initial_xc(m0 ? m : 0, s->xc);
    nh_initial_cs(p, s->cs);
    s->guard = NH_R(1.0);         /* a start inside the terminal set fires at the first sample */
    return NHTRACK_OK;
}

int @P@_init(@P@_state *s, const @P@_params *p, const @P@_measurement *m0, nhtrack_real t0)
{
    if (!s || !p) {
        return NHTRACK_ERR_NULL;
    }
    s->ready = 0;
    if (!nh_params_ok(p)) {
        return NHTRACK_ERR_PARAMS;
    }
    s->ready = 1;
    return @P@_reset(s, p, m0, t0);
}

int @P@_law(nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *xc,
                const nhtrack_real *cs, const @P@_params *p, nhtrack_real *u, nhtrack_real *dxc,
                nhtrack_real *diag)
{
    nhtrack_real dummy[1] = {NH_R(0.0)};
    (void)dummy;
    (void)xc;
    (void)cs;
    (void)dxc;
    (void)diag;
    if (@NULLS@) {
        return NHTRACK_ERR_NULL;
    }
    nh_law(t, m, r, @LAWARGS@);
    return NHTRACK_OK;
}

nhtrack_real @P@_guard(nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *cs,
                           const @P@_params *p)
{
    return nh_guard(t, m, r, cs, p);
}

void @P@_jump(nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *cs,
                  const @P@_params *p, nhtrack_real *cs_out)
{
    nh_jump(t, m, r, cs, p, cs_out);
}

int @P@_reference_values(nhtrack_real t, const @P@_params *p, nhtrack_real *r)
{
@REFVALUES@
}

int @P@_step(@P@_state *s, const @P@_params *p, const @P@_measurement *meas,
                 const @P@_reference *ref, @P@_output *out)
{
    nhtrack_real m[@NM@], r[8], xc[@NC1@], xn[@NC1@], cs[@NCS1@], cj[@NCS1@], u[@NU@], dxc[@NC1@], diag[@ND1@];
    nhtrack_real t, dt, g;
    int j;
    if (!s || !p || !meas || !out) {
        return NHTRACK_ERR_NULL;
    }
    if (!s->ready) {
        return NHTRACK_ERR_NOT_READY;
    }
    dt = p->sample_time;
    if (!(isfinite(dt) && dt > NH_R(0.0))) {
        return NHTRACK_ERR_PARAMS;
    }
    t = s->t0 + (nhtrack_real)s->k * dt;
@READ_M@
    if (ref) {
@READ_R@
    } else if (@P@_reference_values(t, p, r) != NHTRACK_OK) {
        return NHTRACK_ERR_NULL;
    }
    if (!nh_all_finite(m, @NM@) || !nh_all_finite(r, 8)) {
        return NHTRACK_ERR_INPUT;
    }
    for (j = 0; j < @NC1@; ++j) {
        xc[j] = s->xc[j];
        xn[j] = s->xc[j];
    }
    for (j = 0; j < @NCS1@; ++j) {
        cs[j] = s->cs[j];
        cj[j] = s->cs[j];
    }
    g = nh_guard(t, m, r, cs, p);
    if (s->guard > NH_R(0.0) && g <= NH_R(0.0)) {       /* the terminal event: a crossing from above */
        nh_jump(t, m, r, cs, p, cj);
        for (j = 0; j < @NCS1@; ++j) {
            cs[j] = cj[j];
        }
        g = nh_guard(t, m, r, cs, p);
    }
    nh_law(t, m, r, xc, cs, p, u, dxc, diag);
@RK@
    if (!nh_all_finite(u, @NU@) || !nh_all_finite(diag, @ND@) || !nh_all_finite(xn, @NC@) || !isfinite(g)) {
        return NHTRACK_ERR_NONFINITE;
    }
    for (j = 0; j < @NC1@; ++j) {
        s->xc[j] = xn[j];
    }
    for (j = 0; j < @NCS1@; ++j) {
        s->cs[j] = cs[j];
    }
    s->guard = g;
    s->k += 1UL;
@WRITE_OUT@
    return NHTRACK_OK;
}
"""


def _rk_lines(lib: Any) -> str:
    """The law's states advanced over one sample by the tableau's stages, ``m``, ``r`` and ``cs`` held."""
    nc = lib.sizes["NC"]
    if nc == 0:
        return "    (void)xn;"
    tb = law_tableau()
    S = tb.stages
    lines = ["    {", f"        nhtrack_real k[{S}][{nc}], xs[{nc}], uj[{lib.sizes['NU']}], dj[{max(lib.sizes['ND'], 1)}];",
             f"        for (j = 0; j < {nc}; ++j) {{", "            k[0][j] = dxc[j];", "        }"]
    for i in range(1, S):
        terms = " + ".join(f"{literal(tb.A[i, l])}*k[{l}][j]" for l in range(i) if tb.A[i, l] != 0)
        lines += [f"        for (j = 0; j < {nc}; ++j) {{", f"            xs[j] = xc[j] + dt*({terms});", "        }",
                  f"        nh_law(t + {literal(tb.C[i])}*dt, m, r, xs, cs, p, uj, k[{i}], dj);"]
    terms = " + ".join(f"{literal(tb.B[l])}*k[{l}][j]" for l in range(S) if tb.B[l] != 0)
    lines += [f"        for (j = 0; j < {nc}; ++j) {{", f"            xn[j] = xc[j] + dt*({terms});", "        }", "    }"]
    return "\n".join(lines)


def source(lib: Any) -> str:
    meas = [f.name for f in lib.measurement_field().children]
    outs = [f.name for f in lib.output_field().children]
    nu = lib.sizes["NU"]
    leaves = list(lib.params_field().leaves())
    defaults = "\n".join(f"    p->{path} = {literal(v)};" for path, v in leaves)
    checks = "\n".join(f"    if (isnan(p->{path})) {{\n        return 0;\n    }}" for path, _ in leaves)
    if lib.reference is not None:
        refvalues = "    if (!p || !r) {\n        return NHTRACK_ERR_NULL;\n    }\n    nh_reference(t, p, r);\n" \
                    "    return NHTRACK_OK;"
    else:
        refvalues = "    (void)t;\n    (void)p;\n    (void)r;\n    return NHTRACK_ERR_NULL;"
    functions = lib.functions()
    sizes = lib.sizes
    needed = (["!m", "!r", "!p", "!u"] + (["!xc", "!dxc"] if sizes["NC"] else []) + (["!cs"] if sizes["NCS"] else [])
              + (["!diag"] if sizes["ND"] else []))
    values = dict(_macros(lib), NAME=lib.name, SHIMS=math_shims(functions + _SOURCE), FUNCTIONS=functions,
                  NULLS=" || ".join(needed), DEFAULTS=defaults,
                  LAWARGS=", ".join(["xc" if sizes["NC"] else "dummy", "cs" if sizes["NCS"] else "dummy", "p", "u",
                                     "dxc" if sizes["NC"] else "dummy", "diag" if sizes["ND"] else "dummy"]),
                  PCHECKS=checks, REFVALUES=refvalues, RK=_rk_lines(lib),
                  READ_M="\n".join(f"    m[{i}] = meas->{n};" for i, n in enumerate(meas)),
                  READ_M0="\n".join(f"        m[{i}] = m0->{n};" for i, n in enumerate(meas)),
                  READ_R="\n".join(f"        r[{i}] = ref->{n};" for i, n in enumerate(
                      f.name for f in lib.reference_field().children)),
                  WRITE_OUT="\n".join([f"    out->{n} = u[{i}];" for i, n in enumerate(outs[:nu])]
                                      + [f"    out->{n} = diag[{i}];" for i, n in enumerate(outs[nu:])]))
    return _fill(_SOURCE, values)


_MAKEFILE = """# Makefile of @P@ (generated by nhtrack): make, make check, make REAL=float
CFLAGS ?= @CFLAGS@
REAL ?= double

all: lib@P@.a lib@P@.so test_golden

# the scalar type of the last build: another REAL rebuilds everything
.real-$(REAL):
\trm -f .real-*
\ttouch $@

@P@.o: @P@.c @P@.h .real-$(REAL)
\t$(CC) $(CFLAGS) -DNHTRACK_REAL=$(REAL) -fPIC -c @P@.c -o $@

lib@P@.a: @P@.o
\t$(AR) rcs $@ @P@.o

lib@P@.so: @P@.o
\t$(CC) -shared -o $@ @P@.o -lm

test_golden: test_golden.c @P@.o .real-$(REAL)
\t$(CC) $(CFLAGS) -DNHTRACK_REAL=$(REAL) -o $@ test_golden.c @P@.o -lm

# the golden vectors: nhtrack export-c ... --golden N writes golden.txt
check: test_golden
\t./test_golden golden.txt

clean:
\trm -f @P@.o lib@P@.a lib@P@.so test_golden .real-*

.PHONY: all check clean
"""


def makefile(lib: Any) -> str:
    return _fill(_MAKEFILE, dict(_macros(lib), CFLAGS=CFLAGS)).replace("$@", "$@")


_README = """# @P@: the `@NAME@` law of nhtrack in C99

@PROVENANCE@.

Files: `@P@.h` (the API), `@P@.c` (the law, its terminal policy and its reference,
generated from the same hot functions nhtrack runs in Python), `Makefile`, `test_golden.c`
(the golden-vector check). The code uses no heap, no static mutable data and no recursion, and
includes only `<math.h>`. `make` builds `lib@P@.a`, `lib@P@.so` and `test_golden` with
`@CFLAGS@`; `make REAL=float` builds it in single precision.

## A 100 Hz control task

```c
#include <stddef.h>
#include "@P@.h"

static @P@_params params;   /* the task's own memory */
static @P@_state state;

void control_start(double t0)
{
    @P@_default_params(&params);    /* the exported gains, model and reference */
    params.sample_time = 0.01;          /* the task's period [s] */
    if (@P@_init(&state, &params, NULL, t0) != NHTRACK_OK) {   /* or &m0, the first measurement */
        /* a bad parameter: do not run the law */
    }
}

void control_task(void)                 /* every 10 ms */
{
    @P@_measurement m;
    @P@_output out;
    int status;
@FILL@
    status = @P@_step(&state, &params, &m, NULL, &out);   /* NULL: the built-in reference */
    if (status != NHTRACK_OK) {
        /* NHTRACK_ERR_INPUT: a non-finite measurement; NHTRACK_ERR_NONFINITE: the law has no value
           here. The state is unchanged: hold the last command or stop. */
        return;
    }
    /* apply out.@U0@ ... until the next step */
}
```

Each `step` samples the law at `t0 + k sample_time`: the terminal policy's event (a guard
crossing zero from above) first, then the law; its @NC@ continuous state(s) advance over the
sample by the classical RK4 with the measurement and the reference held. Pass a reference
(`@P@_reference`, y and three derivatives) to follow another trajectory than the built-in
one (`@UP@_HAS_REFERENCE` says whether there is one).

## The golden check

`nhtrack export-c ... --golden N` writes `golden.txt`: N random states and references with the
Python law's outputs. `make check` runs `test_golden`, which prints the largest relative difference
`|c - py| / max(1, |py|)` of the law, the guard, the jump and the reference, and fails above 1e-12
(`./test_golden golden.txt TOL` for another tolerance, e.g. 1e-3 with `REAL=float`).
"""


def readme(lib: Any) -> str:
    c = lib.controller
    fill = "\n".join(f"    m.{f.name} = 0.0;    /* {n}: from the navigation filter */"
                     for f, n in zip(lib.measurement_field().children, c.requires))
    return _fill(_README, dict(_macros(lib), NAME=lib.name, PROVENANCE=lib.provenance(), CFLAGS=CFLAGS,
                               FILL=fill, U0=lib.output_field().children[0].name))


_GOLDEN = """/* test_golden.c: the C law against the vectors nhtrack wrote (generated; do not edit).
 * usage: test_golden golden.txt [TOL]   exit 0 if every relative difference is <= TOL (1e-12) */
#include "@P@.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

static double rel(double c, double py)
{
    double scale = fabs(py) > 1.0 ? fabs(py) : 1.0;
    return fabs(c - py) / scale;
}

static int read_values(FILE *f, double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (fscanf(f, "%lf", &v[i]) != 1) {
            return 0;
        }
    }
    return 1;
}

int main(int argc, char **argv)
{
    enum { NM = @NM@, NC = @NC@, NCS = @NCS@, NU = @NU@, ND = @ND@, NR = 8 * @HASREF@ };
    enum { NIN = 1 + NM + 8 + NC + NCS, NOUT = NU + NC + ND + 1 + NCS + NR };
    double in[NIN], want[NOUT], worst[4] = {0.0, 0.0, 0.0, 0.0};
    nhtrack_real t, m[NM], r[8], xc[NC + 1], cs[NCS + 1], u[NU], dxc[NC + 1], diag[ND + 1], cj[NCS + 1], g, rr[8];
    double tol = argc > 2 ? atof(argv[2]) : 1e-12;
    long rows = 0, n = 0;
    int i, version = 0, dims[6];
    @P@_params p;
    FILE *f;
    if (argc < 2 || !(f = fopen(argv[1], "r"))) {
        fprintf(stderr, "usage: %s golden.txt [TOL]\\n", argv[0]);
        return 2;
    }
    if (fscanf(f, " nhtrack-golden %d %d %d %d %d %d %d %ld", &version, &dims[0], &dims[1], &dims[2], &dims[3],
               &dims[4], &dims[5], &rows) != 8 || version != 1 || dims[0] != NM || dims[1] != NC
        || dims[2] != NCS || dims[3] != NU || dims[4] != ND || dims[5] != NR / 8) {
        fprintf(stderr, "%s: not golden vectors of this law (export it again with --golden N)\\n", argv[1]);
        return 2;
    }
    @P@_default_params(&p);
    for (n = 0; n < rows; ++n) {
        int o = 0;
        if (!read_values(f, in, NIN) || !read_values(f, want, NOUT)) {
            fprintf(stderr, "%s: row %ld is short\\n", argv[1], n + 1);
            return 2;
        }
        t = (nhtrack_real)in[0];
        for (i = 0; i < NM; ++i) m[i] = (nhtrack_real)in[1 + i];
        for (i = 0; i < 8; ++i) r[i] = (nhtrack_real)in[1 + NM + i];
        for (i = 0; i < NC; ++i) xc[i] = (nhtrack_real)in[9 + NM + i];
        for (i = 0; i < NCS; ++i) cs[i] = (nhtrack_real)in[9 + NM + NC + i];
        @P@_law(t, m, r, xc, cs, &p, u, dxc, diag);
        g = @P@_guard(t, m, r, cs, &p);
        @P@_jump(t, m, r, cs, &p, cj);
        for (i = 0; i < NU; ++i, ++o) worst[0] = fmax(worst[0], rel((double)u[i], want[o]));
        for (i = 0; i < NC; ++i, ++o) worst[0] = fmax(worst[0], rel((double)dxc[i], want[o]));
        for (i = 0; i < ND; ++i, ++o) worst[0] = fmax(worst[0], rel((double)diag[i], want[o]));
        worst[1] = fmax(worst[1], rel((double)g, want[o++]));
        for (i = 0; i < NCS; ++i, ++o) worst[2] = fmax(worst[2], rel((double)cj[i], want[o]));
        if (NR && @P@_reference_values(t, &p, rr) == NHTRACK_OK) {
            for (i = 0; i < NR; ++i, ++o) worst[3] = fmax(worst[3], rel((double)rr[i], want[o]));
        }
    }
    fclose(f);
    if (rows < 1) {
        printf("0 rows: nothing was checked\\nFAILED\\n");
        return 1;
    }
    printf("%ld rows; largest relative difference |c - py| / max(1, |py|): law %.3g, guard %.3g, jump %.3g, "
           "reference %.3g (tolerance %.3g)\\n", rows, worst[0], worst[1], worst[2], worst[3], tol);
    for (i = 0; i < 4; ++i) {
        if (!(worst[i] <= tol)) {
            printf("FAILED\\n");
            return 1;
        }
    }
    printf("OK\\n");
    return 0;
}
"""


def test_golden(lib: Any) -> str:
    return _fill(_GOLDEN, dict(_macros(lib), HASREF="1" if lib.reference is not None else "0"))
