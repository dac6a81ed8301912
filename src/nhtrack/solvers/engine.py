"""The compiled closed-loop engine: numba kernels for single runs and batches.

The kernels below are plain Python. :func:`nhtrack.backend.jit` compiles them
together with the hot math they call (:mod:`nhtrack.model.auv`,
:mod:`nhtrack.control.geometric`, :mod:`nhtrack.control.references`,
:func:`nhtrack.control.terminal.hold_guard`), so the engine and the SciPy
path share one source. Compiled code is cached on disk (numba ``cache=True``).

Plants (``pk``): 0 reduced ``(q, v)``, 1 constrained and 2 unconstrained
``(q, eta)``. Every plant runs behind the packed plant options ``po``
(:class:`nhtrack.params.PlantOptions`): the law sees the state plus seeded
noise (:mod:`nhtrack.sim.noise`), its ubar is limited and lagged (two more
states), and a current moves the inertial position. The state is an 8-tuple
whatever the plant; the error norm runs over the run's own states only, so a
plant without lag integrates exactly as it would with 5 or 6 states.

Integrators, run per trajectory with output on the user's grid:

* ``dp5``: Dormand-Prince 5(4) with SciPy's ``RK45`` error control, step-size
  rule, initial step and 4th-order dense output;
* ``rk4``: classical fixed-step RK4, sub-stepped so that every output time is
  hit exactly.

Both locate terminal-hold events (bisection to 1e-13 s on the dense output,
or on re-taken RK4 steps) and report a status per run: ``OK``, ``DIVERGED``
(state beyond the bound, or non-finite), ``SINGULAR`` (the law gave a
non-finite value: ``|w| = 0``), ``MAX_STEPS``, ``FAILED`` (step underflow).

Runs never share state: a batch (``prange`` over runs) is bitwise the same
whatever the thread count, and each run is bitwise a single run.
"""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..control.geometric import geometric_law
from ..control.references import ref_circle, ref_lemniscate, ref_point, ref_spline
from ..control.terminal import hold_guard
from ..model.auv import (constrained_rhs, feedback_linearization, reaction_force, reduced_rhs,
                         saturate_thrust, unconstrained_rhs)
from ..params import O_CX, O_CY, O_DMAX, O_NDT, O_NQ, O_NR, O_NTH, O_NV, O_SEED, O_TAU, O_UMAX
from .noise import noise6

__all__ = ["REF_KINDS", "PLANT_KINDS", "METHODS", "INFO_FIELDS"]

#: small helpers that nhtrack.backend.jit inlines (numba IR) into their callers
INLINE = ("ref_eval", "guard", "held_heading", "all_finite", "too_big", "rms_scaled", "dense_eval", "dense_q", "t15", "t7",
          "_f", "t11", "measure", "limit", "law_outputs", "applied", "base_states", "lc1", "lc2", "lc3", "lc4", "lc5", "lc6", "tuple_add", "store")

REF_KINDS = {"point": 0, "circle": 1, "lemniscate": 2, "spline": 3}
PLANT_KINDS = {"reduced": 0, "constrained": 1, "unconstrained": 2}
METHODS = {"dp5": 0, "rk4": 1}
#: columns of the per-run info array
INFO_FIELDS = ("status", "t_stop", "n_steps", "n_rhs", "n_events", "t_event")
I_STATUS, I_TSTOP, I_NSTEPS, I_NRHS, I_NEV, I_TEV = range(6)
ST_OK, ST_DIVERGED, ST_SINGULAR, ST_MAXSTEPS, ST_FAILED = 0, 1, 2, 3, 4

# Dormand-Prince 5(4) tableau, as in scipy.integrate.RK45
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4, E5, E6, E7 = (-71.0 / 57600.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0,
                          -22.0 / 525.0, 1.0 / 40.0)
DENSE_P = np.array([
    [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0, -12715105075.0 / 11282082432.0],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0, 87487479700.0 / 32700410799.0],
    [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0, -10690763975.0 / 1880347072.0],
    [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0, 701980252875.0 / 199316789632.0],
    [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0, -1453857185.0 / 822651844.0],
    [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0]])


def ref_eval(rk, rp, t):
    """Reference family ``rk`` (see :data:`REF_KINDS`) with parameters ``rp`` at t."""
    if rk == 0:
        return ref_point(rp, t)
    if rk == 1:
        return ref_circle(rp, t)
    if rk == 2:
        return ref_lemniscate(rp, t)
    return ref_spline(rp, t)


def measure(t, q1, q2, q3, v1, e2, v2, pk, po):
    """What the controller sees: the state plus the seeded noise of :class:`~nhtrack.params.PlantOptions`."""
    if po[O_NQ] + po[O_NTH] + po[O_NV] + po[O_NR] > 0.0:
        n = noise6(po[O_SEED], t, po[O_NDT])
        e2m = e2 + po[O_NV] * n[4] if pk != 0 else 0.0     # the reduced plant has no sway to measure
        return (q1 + po[O_NQ] * n[0], q2 + po[O_NQ] * n[1], q3 + po[O_NTH] * n[2], v1 + po[O_NV] * n[3],
                e2m, v2 + po[O_NR] * n[5])
    return q1, q2, q3, v1, e2, v2


def limit(ub1, ub2, po):
    """Thrust and deflection limits on the commanded ubar (8); untouched when there are none."""
    if po[O_UMAX] < math.inf or po[O_DMAX] < math.pi:
        return saturate_thrust(ub1, ub2, po[O_UMAX], po[O_DMAX])
    return ub1, ub2


def law_outputs(t, x, pk, pc, g, rk, rp, mode, q3h, po):
    """Reference, law (27)-(36) and feedback (22) on the *measured* state: ``(r, o, u)``."""
    r = ref_eval(rk, rp, t)
    if pk == 0:
        v2, e2 = x[4], 0.0
    else:
        v2, e2 = x[5], x[4]
    m = measure(t, x[0], x[1], x[2], x[3], e2, v2, pk, po)
    o = geometric_law(m[0], m[1], m[2], m[3], m[5], r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], g,
                      mode, q3h)
    u = feedback_linearization(m[3], m[4], m[5], o[0], o[1], pc)
    return r, o, u


def applied(x, pk, u, po):
    """The ubar the vehicle gets: limited, then lagged (lag states follow the plant's)."""
    s = limit(u[0], u[1], po)
    if po[O_TAU] > 0.0:
        if pk == 0:
            return x[5], x[6], s[0], s[1]
        return x[6], x[7], s[0], s[1]
    return s[0], s[1], s[0], s[1]


def loop_rhs(t, x, pk, pp, pc, g, rk, rp, mode, q3h, po):
    """Closed loop: reference -> law on measurements -> feedback (22) with model pc -> limits -> lag
    -> plant pk with pp, in a current.

    Scalars in tuples, an 8-tuple out: ``pk = 0`` reduced ``(q, v, lag, 0)``,
    ``1`` constrained and ``2`` unconstrained ``(q, eta, lag)``. pp, pc, g, po
    are tuples, so nothing is reference-counted per call.
    """
    _r, o, u = law_outputs(t, x, pk, pc, g, rk, rp, mode, q3h, po)
    a1, a2, s1, s2 = applied(x, pk, u, po)
    tau = po[O_TAU]
    da1 = (s1 - a1) / tau if tau > 0.0 else 0.0
    da2 = (s2 - a2) / tau if tau > 0.0 else 0.0
    cx, cy = po[O_CX], po[O_CY]
    if pk == 0:
        d5 = reduced_rhs(x[2], x[3], x[4], a1, a2, pp)
        return d5[0] + cx, d5[1] + cy, d5[2], d5[3], d5[4], da1, da2, 0.0
    if pk == 1:
        d = constrained_rhs(x[2], x[3], x[4], x[5], a1, a2, pp, 0.0)
        return d[0] + cx, d[1] + cy, d[2], d[3], d[4], d[5], da1, da2
    d = unconstrained_rhs(x[2], x[3], x[4], x[5], a1, a2, pp, cx, cy)
    return d[0], d[1], d[2], d[3], d[4], d[5], da1, da2


def t15(a):
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13],
            a[14])


def t7(a):
    return a[0], a[1], a[2], a[3], a[4], a[5], a[6]


def guard(t, x, rk, rp, mode, q3h, tol, rel, pk, po):
    """Terminal guard on the *measured* position; ``tol <= 0`` means no terminal policy (never fires)."""
    if tol <= 0.0:
        return 1.0
    r = ref_eval(rk, rp, t)
    m = measure(t, x[0], x[1], x[2], x[3], 0.0, 0.0, pk, po)
    return hold_guard(m[0] - r[0], m[1] - r[1], mode, q3h, tol, rel)


def held_heading(t, x, pk, po):
    """The heading the hold freezes: the measured one."""
    return measure(t, x[0], x[1], x[2], x[3], 0.0, 0.0, pk, po)[2]


def t11(a):
    return a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10]


def _f(t, y, pk, pp, pc, g, rk, rp, mode, q3h, po):
    return loop_rhs(t, y, pk, pp, pc, g, rk, rp, mode, q3h, po)


def lc1(y, h, a1, k1):
    return (y[0] + h * (a1 * k1[0]), y[1] + h * (a1 * k1[1]), y[2] + h * (a1 * k1[2]), y[3] + h * (a1 * k1[3]), y[4] + h * (a1 * k1[4]), y[5] + h * (a1 * k1[5]), y[6] + h * (a1 * k1[6]), y[7] + h * (a1 * k1[7]))


def lc2(y, h, a1, k1, a2, k2):
    return tuple_add(y, h, (a1 * k1[0] + a2 * k2[0],
                      a1 * k1[1] + a2 * k2[1],
                      a1 * k1[2] + a2 * k2[2],
                      a1 * k1[3] + a2 * k2[3],
                      a1 * k1[4] + a2 * k2[4],
                      a1 * k1[5] + a2 * k2[5],
                      a1 * k1[6] + a2 * k2[6],
                      a1 * k1[7] + a2 * k2[7]))


def lc3(y, h, a1, k1, a2, k2, a3, k3):
    return tuple_add(y, h, (a1 * k1[0] + a2 * k2[0] + a3 * k3[0],
                      a1 * k1[1] + a2 * k2[1] + a3 * k3[1],
                      a1 * k1[2] + a2 * k2[2] + a3 * k3[2],
                      a1 * k1[3] + a2 * k2[3] + a3 * k3[3],
                      a1 * k1[4] + a2 * k2[4] + a3 * k3[4],
                      a1 * k1[5] + a2 * k2[5] + a3 * k3[5],
                      a1 * k1[6] + a2 * k2[6] + a3 * k3[6],
                      a1 * k1[7] + a2 * k2[7] + a3 * k3[7]))


def lc4(y, h, a1, k1, a2, k2, a3, k3, a4, k4):
    return tuple_add(y, h, (a1 * k1[0] + a2 * k2[0] + a3 * k3[0] + a4 * k4[0],
                      a1 * k1[1] + a2 * k2[1] + a3 * k3[1] + a4 * k4[1],
                      a1 * k1[2] + a2 * k2[2] + a3 * k3[2] + a4 * k4[2],
                      a1 * k1[3] + a2 * k2[3] + a3 * k3[3] + a4 * k4[3],
                      a1 * k1[4] + a2 * k2[4] + a3 * k3[4] + a4 * k4[4],
                      a1 * k1[5] + a2 * k2[5] + a3 * k3[5] + a4 * k4[5],
                      a1 * k1[6] + a2 * k2[6] + a3 * k3[6] + a4 * k4[6],
                      a1 * k1[7] + a2 * k2[7] + a3 * k3[7] + a4 * k4[7]))


def lc5(y, h, a1, k1, a2, k2, a3, k3, a4, k4, a5, k5):
    return tuple_add(y, h, (a1 * k1[0] + a2 * k2[0] + a3 * k3[0] + a4 * k4[0] + a5 * k5[0],
                      a1 * k1[1] + a2 * k2[1] + a3 * k3[1] + a4 * k4[1] + a5 * k5[1],
                      a1 * k1[2] + a2 * k2[2] + a3 * k3[2] + a4 * k4[2] + a5 * k5[2],
                      a1 * k1[3] + a2 * k2[3] + a3 * k3[3] + a4 * k4[3] + a5 * k5[3],
                      a1 * k1[4] + a2 * k2[4] + a3 * k3[4] + a4 * k4[4] + a5 * k5[4],
                      a1 * k1[5] + a2 * k2[5] + a3 * k3[5] + a4 * k4[5] + a5 * k5[5],
                      a1 * k1[6] + a2 * k2[6] + a3 * k3[6] + a4 * k4[6] + a5 * k5[6],
                      a1 * k1[7] + a2 * k2[7] + a3 * k3[7] + a4 * k4[7] + a5 * k5[7]))


def lc6(a1, k1, a2, k2, a3, k3, a4, k4, a5, k5, a6, k6):
    """``sum_j a_j k_j`` of six 8-vectors."""
    return (a1 * k1[0] + a2 * k2[0] + a3 * k3[0] + a4 * k4[0] + a5 * k5[0] + a6 * k6[0],
            a1 * k1[1] + a2 * k2[1] + a3 * k3[1] + a4 * k4[1] + a5 * k5[1] + a6 * k6[1],
            a1 * k1[2] + a2 * k2[2] + a3 * k3[2] + a4 * k4[2] + a5 * k5[2] + a6 * k6[2],
            a1 * k1[3] + a2 * k2[3] + a3 * k3[3] + a4 * k4[3] + a5 * k5[3] + a6 * k6[3],
            a1 * k1[4] + a2 * k2[4] + a3 * k3[4] + a4 * k4[4] + a5 * k5[4] + a6 * k6[4],
            a1 * k1[5] + a2 * k2[5] + a3 * k3[5] + a4 * k4[5] + a5 * k5[5] + a6 * k6[5],
            a1 * k1[6] + a2 * k2[6] + a3 * k3[6] + a4 * k4[6] + a5 * k5[6] + a6 * k6[6],
            a1 * k1[7] + a2 * k2[7] + a3 * k3[7] + a4 * k4[7] + a5 * k5[7] + a6 * k6[7])


def tuple_add(y, h, d):
    return (y[0] + h * d[0], y[1] + h * d[1], y[2] + h * d[2], y[3] + h * d[3], y[4] + h * d[4], y[5] + h * d[5], y[6] + h * d[6], y[7] + h * d[7])


def all_finite(x):
    return (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2]) and math.isfinite(x[3]) and math.isfinite(x[4]) and math.isfinite(x[5]) and math.isfinite(x[6]) and math.isfinite(x[7]))


def too_big(x, bound):
    return (abs(x[0]) > bound or abs(x[1]) > bound or abs(x[2]) > bound or abs(x[3]) > bound or abs(x[4]) > bound or abs(x[5]) > bound or abs(x[6]) > bound or abs(x[7]) > bound)


def dense_eval(y, h, q1, q2, q3, q4, th):
    """DP5 dense output at ``t_old + th h`` (as scipy's RkDenseOutput)."""
    p2 = th * th
    p3 = p2 * th
    p4 = p3 * th
    return (y[0] + h * (q1[0] * th + q2[0] * p2 + q3[0] * p3 + q4[0] * p4),
            y[1] + h * (q1[1] * th + q2[1] * p2 + q3[1] * p3 + q4[1] * p4),
            y[2] + h * (q1[2] * th + q2[2] * p2 + q3[2] * p3 + q4[2] * p4),
            y[3] + h * (q1[3] * th + q2[3] * p2 + q3[3] * p3 + q4[3] * p4),
            y[4] + h * (q1[4] * th + q2[4] * p2 + q3[4] * p3 + q4[4] * p4),
            y[5] + h * (q1[5] * th + q2[5] * p2 + q3[5] * p3 + q4[5] * p4),
            y[6] + h * (q1[6] * th + q2[6] * p2 + q3[6] * p3 + q4[6] * p4),
            y[7] + h * (q1[7] * th + q2[7] * p2 + q3[7] * p3 + q4[7] * p4))


def rms_scaled(e, y0, y1, rtol, atol, n):
    s = 0.0
    for i in range(n):
        r = e[i] / (atol + rtol * max(abs(y0[i]), abs(y1[i])))
        s += r * r
    return math.sqrt(s / n)


def dense_q(k1, k3, k4, k5, k6, k7, j):
    return lc6(DENSE_P[0, j], k1, DENSE_P[2, j], k3, DENSE_P[3, j], k4, DENSE_P[4, j], k5,
               DENSE_P[5, j], k6, DENSE_P[6, j], k7)


def store(X, k, y, n):
    for i in range(X.shape[1]):
        X[k, i] = y[i]


def initial_step(t0, y0, f0, tb, rtol, atol, n, pk, pp, pc, g, rk, rp, mode, q3h, po):
    """scipy.integrate._ivp.common.select_initial_step for an order-4 error estimator."""
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d0 += (y0[i] / sc) ** 2
        d1 += (f0[i] / sc) ** 2
    d0 = math.sqrt(d0 / n)
    d1 = math.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, tb - t0)
    f1 = _f(t0 + h0, lc1(y0, h0, 1.0, f0), pk, pp, pc, g, rk, rp, mode, q3h, po)
    d2 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    return min(100.0 * h0, h1, tb - t0)


def run_dp5(y, n, pk, pp, pc, g, rk, rp, po, tol, rel, grid, rtol, atol, max_steps, bound, X, MODE, Q3H, info):
    """One closed-loop run by adaptive DP5, dense output on ``grid``; the state is an 8-tuple, the
    error norm is over its first ``n`` entries."""
    M = grid.size
    t = grid[0]
    tb = grid[M - 1]
    mode = 0
    q3h = 0.0
    n_rhs = 0
    n_ev = 0
    n_steps = 0
    status = ST_OK
    t_stop = tb
    if guard(t, y, rk, rp, mode, q3h, tol, rel, pk, po) <= 0.0:
        mode, q3h, n_ev = 1, held_heading(t, y, pk, po), 1
        info[I_TEV] = t
    store(X, 0, y, n)
    MODE[0], Q3H[0] = mode, q3h
    k = 1
    k1 = _f(t, y, pk, pp, pc, g, rk, rp, mode, q3h, po)
    n_rhs += 1
    if not all_finite(k1):
        status, t_stop, M = ST_SINGULAR, t, 1
    h = 0.0
    if M > 1:
        h = initial_step(t, y, k1, tb, rtol, atol, n, pk, pp, pc, g, rk, rp, mode, q3h, po)
        n_rhs += 1
    g_old = guard(t, y, rk, rp, mode, q3h, tol, rel, pk, po)
    while k < M:
        if n_steps >= max_steps:
            status, t_stop = ST_MAXSTEPS, t
            break
        h_min = 10.0 * abs(np.nextafter(t, np.inf) - t)
        accepted = False
        rejected = False
        bad = 0
        factor = 1.0
        ynew = y
        k3 = k4 = k5 = k6 = k7 = k1
        while not accepted:
            if h < h_min:
                status, t_stop = ST_FAILED, t
                break
            if t + h > tb:
                h = tb - t
            k2 = _f(t + C2 * h, lc1(y, h, A21, k1), pk, pp, pc, g, rk, rp, mode, q3h, po)
            k3 = _f(t + C3 * h, lc2(y, h, A31, k1, A32, k2), pk, pp, pc, g, rk, rp, mode, q3h, po)
            k4 = _f(t + C4 * h, lc3(y, h, A41, k1, A42, k2, A43, k3), pk, pp, pc, g, rk, rp, mode, q3h, po)
            k5 = _f(t + C5 * h, lc4(y, h, A51, k1, A52, k2, A53, k3, A54, k4), pk, pp, pc, g, rk, rp,
                    mode, q3h, po)
            k6 = _f(t + h, lc5(y, h, A61, k1, A62, k2, A63, k3, A64, k4, A65, k5), pk, pp, pc, g, rk, rp,
                    mode, q3h, po)
            ynew = lc5(y, h, B1, k1, B3, k3, B4, k4, B5, k5, B6, k6)
            k7 = _f(t + h, ynew, pk, pp, pc, g, rk, rp, mode, q3h, po)
            n_rhs += 6
            if not (all_finite(ynew) and all_finite(k7)):
                bad += 1
                if bad > 30:
                    status, t_stop = ST_SINGULAR, t
                    break
                h *= 0.25
                rejected = True
                continue
            err = lc6(E1, k1, E3, k3, E4, k4, E5, k5, E6, k6, E7, k7)
            en = h * rms_scaled(err, y, ynew, rtol, atol, n)
            if en < 1.0:
                accepted = True
                factor = 10.0 if en == 0.0 else min(10.0, 0.9 * en ** -0.2)
                if rejected:
                    factor = min(1.0, factor)
            else:
                h *= max(0.2, 0.9 * en ** -0.2)
                rejected = True
        if not accepted:
            break
        n_steps += 1
        t_new = t + h
        if too_big(ynew, bound):
            status, t_stop = ST_DIVERGED, t_new
            break
        g_new = guard(t_new, ynew, rk, rp, mode, q3h, tol, rel, pk, po)
        event = g_old > 0.0 and g_new <= 0.0
        if event or grid[k] <= t_new:
            q1 = dense_q(k1, k3, k4, k5, k6, k7, 0)
            q2 = dense_q(k1, k3, k4, k5, k6, k7, 1)
            q3 = dense_q(k1, k3, k4, k5, k6, k7, 2)
            q4 = dense_q(k1, k3, k4, k5, k6, k7, 3)
            if event:                                    # terminal event in (t, t_new]
                a, b = 0.0, 1.0
                for _ in range(200):
                    if (b - a) * h < 1e-13:
                        break
                    mid = 0.5 * (a + b)
                    if guard(t + mid * h, dense_eval(y, h, q1, q2, q3, q4, mid), rk, rp, mode, q3h,
                             tol, rel, pk, po) > 0.0:
                        a = mid
                    else:
                        b = mid
                te = t + b * h
                while k < M and grid[k] <= te:
                    store(X, k, dense_eval(y, h, q1, q2, q3, q4, (grid[k] - t) / h), n)
                    MODE[k], Q3H[k] = mode, q3h
                    k += 1
                y = dense_eval(y, h, q1, q2, q3, q4, b)
                if mode == 1:
                    mode, q3h = 0, 0.0
                else:
                    mode, q3h = 1, held_heading(t + b * h, y, pk, po)
                n_ev += 1
                info[I_TEV] = te
                t = te
                k1 = _f(t, y, pk, pp, pc, g, rk, rp, mode, q3h, po)
                n_rhs += 1
                if t < tb:
                    h = initial_step(t, y, k1, tb, rtol, atol, n, pk, pp, pc, g, rk, rp, mode, q3h, po)
                    n_rhs += 1
                g_old = guard(t, y, rk, rp, mode, q3h, tol, rel, pk, po)
                continue
            while k < M and grid[k] <= t_new:
                if grid[k] == t_new:
                    store(X, k, ynew, n)
                else:
                    store(X, k, dense_eval(y, h, q1, q2, q3, q4, (grid[k] - t) / h), n)
                MODE[k], Q3H[k] = mode, q3h
                k += 1
        g_old = g_new
        t = t_new
        y = ynew
        k1 = k7                                          # FSAL
        h *= factor
    info[I_STATUS] = status
    info[I_TSTOP] = t_stop
    info[I_NSTEPS] = n_steps
    info[I_NRHS] = n_rhs
    info[I_NEV] = n_ev
    return k


def rk4_step(t, y, h, pk, pp, pc, g, rk, rp, mode, q3h, po):
    """One classical RK4 step; returns (y_new, k1)."""
    k1 = _f(t, y, pk, pp, pc, g, rk, rp, mode, q3h, po)
    k2 = _f(t + 0.5 * h, lc1(y, h, 0.5, k1), pk, pp, pc, g, rk, rp, mode, q3h, po)
    k3 = _f(t + 0.5 * h, lc1(y, h, 0.5, k2), pk, pp, pc, g, rk, rp, mode, q3h, po)
    k4 = _f(t + h, lc1(y, h, 1.0, k3), pk, pp, pc, g, rk, rp, mode, q3h, po)
    return lc4(y, h, 1.0 / 6.0, k1, 2.0 / 6.0, k2, 2.0 / 6.0, k3, 1.0 / 6.0, k4), k1


def run_rk4(y, n, pk, pp, pc, g, rk, rp, po, tol, rel, grid, h_max, max_steps, bound, X, MODE, Q3H, info):
    """One closed-loop run by fixed-step RK4, at most ``h_max``, landing on every grid time."""
    M = grid.size
    mode = 0
    q3h = 0.0
    n_ev = 0
    status = ST_OK
    t_stop = grid[M - 1]
    if guard(grid[0], y, rk, rp, mode, q3h, tol, rel, pk, po) <= 0.0:
        mode, q3h, n_ev = 1, held_heading(grid[0], y, pk, po), 1
        info[I_TEV] = grid[0]
    store(X, 0, y, n)
    MODE[0], Q3H[0] = mode, q3h
    n_steps = 0
    k = 1
    g_old = guard(grid[0], y, rk, rp, mode, q3h, tol, rel, pk, po)
    while k < M and status == ST_OK:
        t0 = grid[k - 1]
        span = grid[k] - t0
        m = max(1, int(math.ceil(span / h_max - 1e-9)))
        hh = span / m
        j = 0
        t = t0
        while j < m:
            t_end = t0 + (j + 1) * hh if j < m - 1 else grid[k]
            h = t_end - t
            ynew, k1 = rk4_step(t, y, h, pk, pp, pc, g, rk, rp, mode, q3h, po)
            n_steps += 1
            if not all_finite(ynew):
                status, t_stop = (ST_SINGULAR if not all_finite(k1) else ST_DIVERGED), t
                break
            if too_big(ynew, bound):
                status, t_stop = ST_DIVERGED, t + h
                break
            if n_steps >= max_steps:
                status, t_stop = ST_MAXSTEPS, t + h
                break
            g_new = guard(t + h, ynew, rk, rp, mode, q3h, tol, rel, pk, po)
            if g_old > 0.0 and g_new <= 0.0:
                a, b = 0.0, h                            # bisection on re-taken steps
                for _ in range(200):
                    if b - a < 1e-13:
                        break
                    mid = 0.5 * (a + b)
                    ym = rk4_step(t, y, mid, pk, pp, pc, g, rk, rp, mode, q3h, po)[0]
                    if guard(t + mid, ym, rk, rp, mode, q3h, tol, rel, pk, po) > 0.0:
                        a = mid
                    else:
                        b = mid
                y = rk4_step(t, y, b, pk, pp, pc, g, rk, rp, mode, q3h, po)[0]
                t = t + b
                if mode == 1:
                    mode, q3h = 0, 0.0
                else:
                    mode, q3h = 1, held_heading(t, y, pk, po)
                n_ev += 1
                info[I_TEV] = t
                g_old = guard(t, y, rk, rp, mode, q3h, tol, rel, pk, po)
                continue                                 # finish this sub-step from the event
            g_old = g_new
            y = ynew
            t = t_end
            j += 1
        if status != ST_OK:
            break
        store(X, k, y, n)
        MODE[k], Q3H[k] = mode, q3h
        k += 1
    info[I_STATUS] = status
    info[I_TSTOP] = t_stop
    info[I_NSTEPS] = n_steps
    info[I_NRHS] = 4 * n_steps
    info[I_NEV] = n_ev
    return k


def base_states(pk):
    """Number of plant states: 5 for the reduced plant, 6 for the (q, eta) plants."""
    return 5 if pk == 0 else 6


def run_one(method, x0, pk, pp, pc, g, rk, rp, po, tol, rel, grid, rtol, atol, h_max, max_steps, bound,
            X, MODE, Q3H, info):
    """One run; ``pp``, ``pc`` (15), ``g`` (7) and ``po`` (11) arrays become tuples, the state an 8-tuple.

    ``x0`` holds the plant states, then the lag states when ``po[O_TAU] > 0``.
    """
    pp, pc, g, po = t15(pp), t15(pc), t7(g), t11(po)
    rp = rp.copy()        # a private buffer: its reference count is not shared between threads
    n = base_states(pk) + (2 if po[O_TAU] > 0.0 else 0)
    m = x0.size
    y = (x0[0], x0[1], x0[2], x0[3], x0[4], x0[5] if m > 5 else 0.0, x0[6] if m > 6 else 0.0,
         x0[7] if m > 7 else 0.0)
    if method == 0:
        return run_dp5(y, n, pk, pp, pc, g, rk, rp, po, tol, rel, grid, rtol, atol, max_steps, bound,
                       X, MODE, Q3H, info)
    return run_rk4(y, n, pk, pp, pc, g, rk, rp, po, tol, rel, grid, h_max, max_steps, bound, X, MODE, Q3H,
                   info)


def run_batch(method, X0, pk, PP, PC, GG, rk, RP, PO, TOL, REL, grid, rtol, atol, h_max, max_steps, bound,
              X, MODE, Q3H, INFO, NDONE):
    """All runs, in parallel over runs (``prange``); each run is independent."""
    for i in prange(X0.shape[0]):
        NDONE[i] = run_one(method, X0[i], pk, PP[i], PC[i], GG[i], rk, RP[i], PO[i], TOL[i], REL[i], grid,
                           rtol, atol, h_max, max_steps, bound, X[i], MODE[i], Q3H[i], INFO[i])


def sample_outputs(t, x, pk, pp, pc, g, rk, rp, mode, q3h, po):
    """Law, feedback and actuator at one stored sample: ``(o, u, a, e11, e12, lam)``.

    ``o`` is the law on the measurement, ``u`` the commanded ubar (22), ``a``
    the applied ubar, ``e1`` the true position error and ``lam`` the reaction
    force with the applied ubar (0 for the unconstrained plant).
    """
    xs = (x[0], x[1], x[2], x[3], x[4], x[5] if x.size > 5 else 0.0, x[6] if x.size > 6 else 0.0,
          x[7] if x.size > 7 else 0.0)
    r, o, u = law_outputs(t, xs, pk, pc, g, rk, rp, mode, q3h, po)
    a = applied(xs, pk, u, po)
    if pk == 0:
        lam = reaction_force(xs[3], 0.0, xs[4], a[1], pp)             # what the constraint would need
    elif pk == 1:
        lam = reaction_force(xs[3], xs[4], xs[5], a[1], pp)           # NOTES 12
    else:
        lam = 0.0
    return o, u, a, xs[0] - r[0], xs[1] - r[1], lam


def diagnostics(X, grid, MODE, Q3H, pk, pp, pc, g, rk, rp, po, D):
    """Controller series on stored states: columns of :data:`DIAG_COLUMNS`."""
    pp, pc, g, po = t15(pp), t15(pc), t7(g), t11(po)
    for k in range(grid.size):
        o, u, a, e11, e12, lam = sample_outputs(grid[k], X[k], pk, pp, pc, g, rk, rp, MODE[k], Q3H[k], po)
        D[k, 0], D[k, 1] = o[0], o[1]           # uhat
        D[k, 2], D[k, 3] = u[0], u[1]           # ubar commanded
        D[k, 4], D[k, 5] = e11, e12             # e1 (true)
        D[k, 6] = o[4]                          # v1r
        D[k, 7], D[k, 8] = o[5], o[6]           # cos q3r, sin q3r
        D[k, 9], D[k, 10] = o[7], o[8]          # sin theta, cos theta
        D[k, 11] = o[9]                         # theta'
        D[k, 12] = o[10]                        # |w|
        D[k, 13] = lam
        D[k, 14], D[k, 15] = a[0], a[1]         # ubar applied


#: columns of :func:`batch_metrics`
METRIC_COLUMNS = ("final_e1", "rms_e1", "max_e1", "max_u1", "max_u1_cmd", "sat_fraction", "visited_pi",
                  "settling_time", "converged")


def batch_metrics(X, NDONE, STATUS, grid, MODE, Q3H, pk, PP, PC, GG, rk, RP, PO, t_transient, tol, OUT):
    """Per-run metrics from stored samples (in parallel over runs), columns :data:`METRIC_COLUMNS`.

    ``final_e1``: true |e1| at the last sample; ``rms_e1``: RMS |e1| over
    samples with ``t >= t_transient``; ``max_e1``: largest |e1| after the
    transient; ``max_u1``: largest applied thrust u1 (8); ``max_u1_cmd``:
    largest commanded thrust; ``sat_fraction``: share of samples where the
    command exceeds the thrust limit; ``visited_pi``: 1 if ``|theta| > pi - 0.1``
    at some sample; ``settling_time``: first time after which |e1| stays below
    ``tol`` (nan if it never does); ``converged``: status OK, the run reached
    the horizon and settled.
    """
    for i in prange(X.shape[0]):
        run_metrics(X[i], NDONE[i], STATUS[i], grid, MODE[i], Q3H[i], pk, PP[i], PC[i], GG[i], rk, RP[i], PO[i],
                    t_transient, tol, OUT[i])


def run_metrics(X, n, status, grid, MODE, Q3H, pk, pp, pc, g, rk, rp, po, t_transient, tol, out):
    """Metrics of one run (see :func:`batch_metrics`) into ``out``."""
    pp, pc, g, po = t15(pp), t15(pc), t7(g), t11(po)
    rp = rp.copy()
    ss = 0.0
    cnt = 0
    emax = 0.0
    umax = 0.0
    ucmd = 0.0
    nsat = 0
    vis = 0.0
    last_above = -1
    e = np.nan
    for k in range(n):
        o, u, a, e11, e12, lam = sample_outputs(grid[k], X[k], pk, pp, pc, g, rk, rp, MODE[k], Q3H[k], po)
        e = math.sqrt(e11 * e11 + e12 * e12)
        if grid[k] >= t_transient:
            ss += e * e
            cnt += 1
            emax = max(emax, e)
        uc = math.sqrt(u[0] * u[0] + u[1] * u[1])
        ucmd = max(ucmd, uc)
        umax = max(umax, math.sqrt(a[0] * a[0] + a[1] * a[1]))
        if uc > po[O_UMAX]:
            nsat += 1
        if o[8] < -0.9950041652780258:        # cos(pi - 0.1)
            vis = 1.0
        if not e < tol:
            last_above = k
    out[0] = e
    out[1] = math.sqrt(ss / cnt) if cnt > 0 else np.nan
    out[2] = emax if cnt > 0 else np.nan
    out[3] = umax
    out[4] = ucmd
    out[5] = nsat / n if n > 0 else 0.0
    out[6] = vis
    settled = n > 0 and last_above < n - 1
    out[7] = grid[last_above + 1] if settled else np.nan
    out[8] = 1.0 if (settled and status == ST_OK and n == grid.size) else 0.0


DIAG_COLUMNS = ("uhat1", "uhat2", "ubar1", "ubar2", "e1x", "e1y", "v1r", "c3r", "s3r", "sin_th", "cos_th",
                "theta_dot", "w_norm", "lam", "ubar_a1", "ubar_a2")
