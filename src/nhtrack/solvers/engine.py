"""The compiled engine: one explicit Runge-Kutta stepper, one event loop, for any closed loop.

The functions below are written once. They leave open the names of the
closed loop they integrate and of the method they use; a composition binds
them (:func:`nhtrack.backend.bind`) and :func:`nhtrack.backend.jit` compiles
the result, with every component inlined:

* the loop (:mod:`nhtrack.loop.hot`): ``loop_unpack(record)`` (the run's
  parameters as a named tuple, :mod:`nhtrack.structs`), ``loop_rhs(t, y, cs, a)`` (a tuple),
  ``loop_guard(t, y, cs, a)``, ``loop_jump(t, y, cs, a)``,
  ``loop_initial_cs(a)``, ``loop_error_states(a)``, ``loop_outputs(t, y, cs, a, row)``,
  ``loop_resolved(t, y, cs, a, resolution, atol)`` with ``RESOLVES`` and ``RESOLUTION`` (a run of a law that
  has no value at its target ends, ``REACHED``, at the first step where the target is reached to the
  solver's resolution), and its sizes ``NY`` (states), ``NCS`` (discrete controller state), ``NOUT``;
* the method (:meth:`nhtrack.solvers.tableaux.Tableau.constants`):
  ``TAB_A``, ``TAB_B``, ``TAB_C``, ``TAB_E`` ... as compile-time constants.

``y`` is the loop's state (plant, controller, actuator states), ``cs`` the
controller's discrete state (a tuple, for the terminal hold), ``a`` the run's
parameters, a record of the loop's arguments (:mod:`nhtrack.structs`).

The adaptive methods follow SciPy's ``OdeSolver`` step by step (initial step,
error norm, step-size factor), so ``dp5`` and ``dop853`` are RK45 and DOP853.
A fixed-step method takes steps of at most ``h_max`` that land on every
output time. Both store the output grid from the dense output and locate
terminal events by bisection on it (to 1e-13 s). A run never raises: it ends
with a status (:class:`nhtrack.status.Status`) and ``t_stop``.

Runs share nothing: a batch (``prange`` over runs) is bitwise the same on any
number of threads, and each run is bitwise the single run.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import prange
from numba.np.unsafe.ndarray import to_fixed_tuple

from ..metrics import COS_NEAR_PI, METRIC_COLUMNS
from ..slots import Slot
from ..status import DIVERGED, FAILED, MAX_STEPS, OK, REACHED, SINGULAR

# -- slots (nhtrack.slots): the loop's sizes, the method's tableau, the loop's hot functions;
#    ClosedLoop.kernels binds them --
ADAPTIVE: Any = Slot("ADAPTIVE")
COS_THETA: Any = Slot("COS_THETA")
ERR_EXP: Any = Slot("ERR_EXP")
ERR_ORDER: Any = Slot("ERR_ORDER")
NCS: Any = Slot("NCS")
NK: Any = Slot("NK")
NOUT: Any = Slot("NOUT")
NU: Any = Slot("NU")
NY: Any = Slot("NY")
N_DENSE: Any = Slot("N_DENSE")
N_EXTRA: Any = Slot("N_EXTRA")
RESOLUTION: Any = Slot("RESOLUTION")
RESOLVES: Any = Slot("RESOLVES")
STAGES: Any = Slot("STAGES")
TAB_A: Any = Slot("TAB_A")
TAB_AX: Any = Slot("TAB_AX")
TAB_B: Any = Slot("TAB_B")
TAB_C: Any = Slot("TAB_C")
TAB_CX: Any = Slot("TAB_CX")
TAB_E: Any = Slot("TAB_E")
TAB_E3: Any = Slot("TAB_E3")
TAB_P: Any = Slot("TAB_P")
USE_E3: Any = Slot("USE_E3")
loop_error_states: Any = Slot("loop_error_states")
loop_guard: Any = Slot("loop_guard")
loop_initial_cs: Any = Slot("loop_initial_cs")
loop_jump: Any = Slot("loop_jump")
loop_outputs: Any = Slot("loop_outputs")
loop_resolved: Any = Slot("loop_resolved")
loop_rhs: Any = Slot("loop_rhs")
loop_thrust_limit: Any = Slot("loop_thrust_limit")
loop_unpack: Any = Slot("loop_unpack")


__all__ = ["integrate", "integrate_row", "integrate_batch", "outputs", "outputs_row", "INFO_FIELDS", "METRIC_COLUMNS", "COS_NEAR_PI",
           "metrics_batch"]

#: columns of a run's info array
INFO_FIELDS = ("status", "t_stop", "n_steps", "n_rhs", "n_events", "t_event")
I_STATUS, I_TSTOP, I_NSTEPS, I_NRHS, I_NEV, I_TEV = range(6)

SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0       # scipy.integrate._ivp.rk


def all_finite(v, n):
    for i in range(n):
        if not math.isfinite(v[i]):
            return False
    return True


def discrete_state(CS, k):
    """The stored discrete state of sample k, as the tuple the controller reads."""
    if NCS > 0:
        return to_fixed_tuple(CS[k], NCS)
    return ()


def ulp(t):
    """``|nextafter(t, inf) - t|``, the spacing of doubles at t (SciPy's smallest step is 10 of them)."""
    m, e = math.frexp(t)
    return math.ldexp(1.0, e - 53) if t != 0.0 else 5e-324


def row_finite(K, row):
    for i in range(NY):
        if not math.isfinite(K[row, i]):
            return False
    return True


def evaluate(t, y, cs, a, K, row):
    """``K[row] = f(t, y)``: the loop's derivative (a tuple, so no array view is made per call)."""
    d = loop_rhs(t, y, cs, a)
    for i in range(NY):
        K[row, i] = d[i]


def rms_norm(v, scale, n):
    s = 0.0
    for i in range(n):
        r = v[i] / scale[i]
        s += r * r
    return math.sqrt(s / n)


def dense_eval(y, h, Q, x, out):
    """``out = y(t + x h) = y + h sum_p Q[p] x^(p+1)``."""
    for i in range(NY):
        acc = 0.0
        for p in range(N_DENSE - 1, -1, -1):
            acc = (acc + Q[p, i]) * x
        out[i] = y[i] + h * acc


def store(X, CS, k, y, cs):
    for i in range(NY):
        X[k, i] = y[i]
    store_cs(CS, k, cs)


def store_cs(CS, k, cs):
    if NCS > 0:                     # (an empty discrete state has nothing to index)
        for j in range(NCS):
            CS[k, j] = cs[j]


def initial_step(t, y, K, tb, h_max, rtol, atol, n, cs, a, yt, sc, ev):
    """scipy.integrate._ivp.common.select_initial_step for the method's error order (``f0 = K[0]``)."""
    for i in range(n):
        sc[i] = atol + abs(y[i]) * rtol
        ev[i] = K[0, i]
    d0 = rms_norm(y, sc, n)
    d1 = rms_norm(ev, sc, n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, tb - t)
    for i in range(NY):
        yt[i] = y[i] + h0 * K[0, i]
    f1 = loop_rhs(t + h0, yt, cs, a)
    d2 = 0.0
    for i in range(n):
        d2 += ((f1[i] - K[0, i]) / sc[i]) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (ERR_ORDER + 1))
    return min(100.0 * h0, h1, tb - t, h_max)


def fixed_step(t, t_next, h_max):
    """The fixed method's step from t: the output interval to ``t_next`` cut into equal steps <= h_max."""
    span = t_next - t
    m = max(1, int(math.ceil(span / h_max - 1e-9)))
    return span / m


def locate_event(t, y, h, cs, a, Q, ym):
    """Bisection of the terminal guard on the dense output over (t, t + h]: the fraction where it fires."""
    lo, hi = 0.0, 1.0
    for _ in range(200):
        if (hi - lo) * h < 1e-13:
            break
        mid = 0.5 * (lo + hi)
        dense_eval(y, h, Q, mid, ym)
        if loop_guard(t + mid * h, ym, cs, a) > 0.0:
            lo = mid
        else:
            hi = mid
    return hi


def stages(t, h, y, cs, a, K, yt, yn):
    """The stages ``K_1 .. K_{S-1}``, then ``y_new`` and ``K_S = f(t + h, y_new)`` (FSAL): one evaluation site."""
    for s in range(1, STAGES + 1):
        if s < STAGES:
            for i in range(NY):
                acc = 0.0
                for j in range(s):
                    acc += TAB_A[s, j] * K[j, i]
                yt[i] = y[i] + h * acc
            ts = t + TAB_C[s] * h
            ys = yt
        else:
            for i in range(NY):
                acc = 0.0
                for j in range(STAGES):
                    acc += TAB_B[j] * K[j, i]
                yn[i] = y[i] + h * acc
            ts = t + h
            ys = yn
        d = loop_rhs(ts, ys, cs, a)
        for i in range(NY):
            K[s, i] = d[i]


def step_health(K, yn, bound):
    """``(finite, beyond)``: the step's end and its derivative are finite; a state is beyond ``bound``."""
    finite = True
    big = False
    for i in range(NY):
        finite = finite and math.isfinite(K[STAGES, i]) and math.isfinite(yn[i])
        big = big or abs(yn[i]) > bound
    return finite, big


def error_norm(h, y, yn, K, n, rtol, atol):
    """SciPy's error norm over the first ``n`` states: RK45's ``||h K^T E / scale||``, or DOP853's
    combined 5th/3rd-order norm (``USE_E3``)."""
    if USE_E3:
        e5 = 0.0
        e3 = 0.0
        for i in range(n):
            a5 = 0.0
            a3 = 0.0
            for j in range(STAGES + 1):
                a5 += TAB_E[j] * K[j, i]
                a3 += TAB_E3[j] * K[j, i]
            scale = atol + max(abs(y[i]), abs(yn[i])) * rtol
            e5 += (a5 / scale) ** 2
            e3 += (a3 / scale) ** 2
        return 0.0 if (e5 == 0.0 and e3 == 0.0) else abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
    ss = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(STAGES + 1):
            acc += TAB_E[j] * K[j, i]
        r = h * acc / (atol + max(abs(y[i]), abs(yn[i])) * rtol)
        ss += r * r
    return math.sqrt(ss / n)


def step_control(en, rejected):
    """SciPy's step control on the error norm ``en``: ``(accepted, factor)``, the factor on the step size
    (the next step's if accepted, this step's retry if not); no growth right after a rejection."""
    if en < 1.0:
        factor = MAX_FACTOR if en == 0.0 else min(MAX_FACTOR, SAFETY * en ** ERR_EXP)
        return True, (min(1.0, factor) if rejected else factor)
    return False, max(MIN_FACTOR, SAFETY * en ** ERR_EXP)


def attempt(t, h, tb, h_max, y, cs, a, K, yt, yn, n, rtol, atol, bound):
    """One step from ``t``, starting at ``h``: an adaptive method retries smaller until the error norm
    accepts it (a non-finite stage quarters it, at most 30 times). Returns ``(status, h, factor, beyond,
    evaluations)``, ``status`` OK or why the run ends at ``t``."""
    factor = 1.0
    rejected = False
    bad = 0
    used = 0
    h_min = 10.0 * ulp(t)
    while True:
        if ADAPTIVE:
            h = min(h, h_max)
            if h < h_min:
                return FAILED, h, factor, False, used
            if t + h > tb:
                h = tb - t
        stages(t, h, y, cs, a, K, yt, yn)
        used += STAGES
        finite, big = step_health(K, yn, bound)
        if not ADAPTIVE:
            if not finite:
                return (SINGULAR if all_finite(yn, NY) else DIVERGED), h, factor, big, used
            return OK, h, factor, big, used
        if not finite:
            bad += 1
            if bad > 30:
                return SINGULAR, h, factor, big, used
            h *= 0.25
            rejected = True
            continue
        accepted, factor = step_control(error_norm(h, y, yn, K, n, rtol, atol), rejected)
        if accepted:
            return OK, h, factor, big, used
        h *= factor
        rejected = True


def dense_coefficients(t, h, y, cs, a, K, yt, Q):
    """The dense output over the step: the extra stages (DOP853's), then ``Q[p] = sum_k P[k, p] K_k``.
    Returns the evaluations made."""
    if N_EXTRA > 0:
        for x in range(N_EXTRA):
            row = STAGES + 1 + x
            for i in range(NY):
                acc = 0.0
                for j in range(row):
                    acc += TAB_AX[x, j] * K[j, i]
                yt[i] = y[i] + h * acc
            evaluate(t + TAB_CX[x] * h, yt, cs, a, K, row)
    for p in range(N_DENSE):
        for i in range(NY):
            acc = 0.0
            for j in range(NK):
                acc += TAB_P[j, p] * K[j, i]
            Q[p, i] = acc
    return N_EXTRA


def store_samples(X, CS, k, grid, t, t_new, h, y, yn, Q, cs):
    """The output samples in ``(t, t_new]``, from the dense output (``y_new`` itself at ``t_new``); returns
    the next sample's index."""
    M = grid.size
    while k < M and grid[k] <= t_new:
        if grid[k] == t_new:
            for i in range(NY):
                X[k, i] = yn[i]
        else:
            x = (grid[k] - t) / h
            for i in range(NY):
                acc = 0.0
                for p in range(N_DENSE - 1, -1, -1):
                    acc = (acc + Q[p, i]) * x
                X[k, i] = y[i] + h * acc
        store_cs(CS, k, cs)
        k += 1
    return k


def event_step(X, CS, k, grid, t, h, y, cs, a, Q, yt, ev):
    """A terminal event in ``(t, t + h]``: located on the dense output, the samples before it stored, and
    ``y`` set to the state at it. Returns ``(next sample, event time)``."""
    b = locate_event(t, y, h, cs, a, Q, yt)
    te = t + b * h
    while k < grid.size and grid[k] <= te:
        dense_eval(y, h, Q, (grid[k] - t) / h, ev)
        store(X, CS, k, ev, cs)
        k += 1
    dense_eval(y, h, Q, b, yt)
    for i in range(NY):
        y[i] = yt[i]
    return k, te


def advance(y, yn, K):
    """``y = y_new``, and FSAL: ``f(t_new, y_new)`` starts the next step."""
    for i in range(NY):
        y[i] = yn[i]
        K[0, i] = K[STAGES, i]


def start_status(y, K, bound):
    """Why a run ends at its start: a state beyond the bound (DIVERGED), else a non-finite derivative
    (SINGULAR)."""
    for i in range(NY):
        if not abs(y[i]) <= bound:
            return DIVERGED
    return OK if row_finite(K, 0) else SINGULAR


def integrate(y0, rec, grid, rtol, atol, h_max, max_steps, bound, X, CS, info):
    """One run on the output ``grid`` with the parameters of record ``rec``: stores states and discrete
    states, returns the samples written.

    A step is :func:`attempt` (:func:`stages`, :func:`error_norm`, :func:`step_control`), then, where an
    output sample or an event falls in it, :func:`dense_coefficients` and :func:`store_samples` or
    :func:`event_step`.
    """
    a = loop_unpack(rec)              # the parameters in registers, not loads from the batch's memory
    M = grid.size
    t = grid[0]
    tb = grid[M - 1]
    n = loop_error_states(a)
    y = y0.copy()
    K = np.zeros((NK, NY))
    yn = np.empty(NY)
    yt = np.empty(NY)
    sc = np.empty(NY)
    ev = np.empty(NY)
    Q = np.zeros((N_DENSE, NY))
    cs = loop_initial_cs(a)
    n_ev = 0
    n_steps = 0
    t_stop = tb
    if loop_guard(t, y, cs, a) <= 0.0:                       # starts inside the terminal set
        cs = loop_jump(t, y, cs, a)
        n_ev = 1
        info[I_TEV] = t
    store(X, CS, 0, y, cs)
    k = 1
    evaluate(t, y, cs, a, K, 0)
    n_rhs = 1
    status = start_status(y, K, bound)
    if status != OK:
        t_stop, M = t, 1
    h = h_max
    if ADAPTIVE and M > 1:
        h = initial_step(t, y, K, tb, h_max, rtol, atol, n, cs, a, yt, sc, ev)
        n_rhs += 1
    g_old = loop_guard(t, y, cs, a)
    while k < M:
        if n_steps >= max_steps:
            status, t_stop = MAX_STEPS, t
            break
        if not ADAPTIVE:
            h = fixed_step(t, grid[k], h_max)
        status, h, factor, big, used = attempt(t, h, tb, h_max, y, cs, a, K, yt, yn, n, rtol, atol, bound)
        n_rhs += used
        if status != OK:
            t_stop = t
            break
        n_steps += 1
        t_new = grid[k] if (not ADAPTIVE and abs(t + h - grid[k]) <= 1e-12 * max(1.0, abs(grid[k]))) else t + h
        if big:
            status, t_stop = DIVERGED, t_new
            break
        g_new = loop_guard(t_new, yn, cs, a)
        event = g_old > 0.0 and g_new <= 0.0
        if event or grid[k] <= t_new:
            n_rhs += dense_coefficients(t, h, y, cs, a, K, yt, Q)
        if event:                                           # terminal event in (t, t_new]
            k, t = event_step(X, CS, k, grid, t, h, y, cs, a, Q, yt, ev)
            cs = loop_jump(t, y, cs, a)
            n_ev += 1
            info[I_TEV] = t
            evaluate(t, y, cs, a, K, 0)
            n_rhs += 1
            if ADAPTIVE and t < tb:
                h = initial_step(t, y, K, tb, h_max, rtol, atol, n, cs, a, yt, sc, ev)
                n_rhs += 1
            g_old = loop_guard(t, y, cs, a)
            continue
        k = store_samples(X, CS, k, grid, t, t_new, h, y, yn, Q, cs)
        if RESOLVES and loop_resolved(t_new, yn, cs, a, RESOLUTION, atol):    # a point reached to the resolution
            status, t_stop = REACHED, t_new
            break
        g_old = g_new
        t = t_new
        advance(y, yn, K)
        h *= factor
    info[I_STATUS] = status
    info[I_TSTOP] = t_stop
    info[I_NSTEPS] = n_steps
    info[I_NRHS] = n_rhs
    info[I_NEV] = n_ev
    return k


def integrate_row(y0, A, i, grid, rtol, atol, h_max, max_steps, bound, X, CS, info):
    """:func:`integrate` with the record ``A[i]`` (from Python a record array is passed ten times faster
    than a record: 0.3 against 3.7 us)."""
    return integrate(y0, A[i], grid, rtol, atol, h_max, max_steps, bound, X, CS, info)


def integrate_batch(Y0, A, grid, rtol, atol, h_max, max_steps, bound, X, CS, INFO, NDONE):
    """Every run, in parallel over runs; run ``i`` reads the record ``A[i]``."""
    for i in prange(Y0.shape[0]):
        NDONE[i] = integrate(Y0[i], A[i], grid, rtol, atol, h_max, max_steps, bound, X[i], CS[i], INFO[i])


def outputs_row(X, CS, grid, n, A, i, OUT):
    """:func:`outputs` with the record ``A[i]`` (as :func:`integrate_row`)."""
    outputs(X, CS, grid, n, A[i], OUT)


def outputs(X, CS, grid, n, rec, OUT):
    """The loop's output rows at the stored samples ``0 .. n-1`` (columns: the loop's output names)."""
    a = loop_unpack(rec)
    row = np.empty(NOUT)
    for k in range(n):
        loop_outputs(grid[k], X[k], discrete_state(CS, k), a, row)
        for j in range(NOUT):
            OUT[k, j] = row[j]




def trapezoid_step(dt, f0, f1):
    """The trapezoid rule over one interval of length ``dt`` with end values ``f0``, ``f1``."""
    return 0.5 * dt * (f0 + f1)


def run_metrics(X, CS, n, status, grid, rec, t_transient, tol, out):
    """Metrics of one run from its output rows (see :func:`metrics_batch`)."""
    a = loop_unpack(rec)
    row = np.empty(NOUT)
    u_prev = np.zeros(NU)
    ss = 0.0
    cnt = 0
    emax = 0.0
    umax = 0.0
    ucmd = 0.0
    nsat = 0
    vis = 0.0
    last_above = -1
    e = np.nan
    e_prev = 0.0
    uc_prev = 0.0
    iae = 0.0
    ise = 0.0
    itae = 0.0
    energy = 0.0
    tv = 0.0
    for k in range(n):
        loop_outputs(grid[k], X[k], discrete_state(CS, k), a, row)
        e = math.hypot(row[0], row[1])
        if grid[k] >= t_transient:
            ss += e * e
            cnt += 1
            emax = max(emax, e)
        uc = 0.0
        ua = 0.0
        du = 0.0
        for j in range(NU):
            uc += row[2 + j] * row[2 + j]
            ua += row[2 + NU + j] * row[2 + NU + j]
            d = row[2 + j] - u_prev[j]
            du += d * d
            u_prev[j] = row[2 + j]
        if k > 0:                                   # the integrals over [t_{k-1}, t_k], from t = 0
            dt = grid[k] - grid[k - 1]
            iae += trapezoid_step(dt, e_prev, e)
            ise += trapezoid_step(dt, e_prev * e_prev, e * e)
            itae += trapezoid_step(dt, grid[k - 1] * e_prev, grid[k] * e)
            energy += trapezoid_step(dt, uc_prev, uc)
            tv += math.sqrt(du)
        e_prev = e
        uc_prev = uc
        uc = math.sqrt(uc)
        ucmd = max(ucmd, uc)
        umax = max(umax, math.sqrt(ua))
        if uc > loop_thrust_limit(a):
            nsat += 1
        if COS_THETA >= 0 and row[COS_THETA] < COS_NEAR_PI:
            vis = 1.0
        if not e < tol:
            last_above = k
    out[0] = e
    # a run that ended REACHED before the window stays within the resolution: its last |e1| is the window's
    held = status == REACHED and n > 0
    out[1] = math.sqrt(ss / cnt) if cnt > 0 else (e if held else np.nan)
    out[2] = emax if cnt > 0 else (e if held else np.nan)
    out[3] = umax
    out[4] = ucmd
    out[5] = nsat / n if n > 0 else 0.0
    out[6] = vis
    settled = n > 0 and last_above < n - 1
    out[7] = grid[last_above + 1] if settled else np.nan
    out[8] = 1.0 if (settled and ((status == OK and n == grid.size) or status == REACHED)) else 0.0
    out[9] = iae
    out[10] = ise
    out[11] = itae
    out[12] = energy
    out[13] = tv


def metrics_batch(X, CS, NDONE, STATUS, grid, A, t_transient, tol, OUT):
    """Per-run metrics (columns :data:`METRIC_COLUMNS`), in parallel over runs.

    ``final_e1``: true |e1| at the last sample; ``rms_e1``/``max_e1``: over the
    samples with ``t >= t_transient`` (nan for a run that stopped before it); ``max_u1``/``max_u1_cmd``: largest
    applied and commanded input magnitude; ``sat_fraction``: share of samples
    whose command exceeds the thrust limit; ``visited_pi``: the heading error
    came within 0.1 rad of pi (controllers that report ``cos_th``);
    ``settling_time``: first time after which |e1| stays below ``tol``;
    ``converged``: status OK, the horizon reached, and settled.
    Integrals by the trapezoid rule over the stored samples, from t = 0:
    ``iae`` = int |e1| dt [m s], ``ise`` = int |e1|^2 dt [m^2 s], ``itae`` =
    int t |e1| dt [m s^2], ``control_energy`` = int |ubar|^2 dt of the commanded
    input [u^2 s]; ``tv_u``: total variation of the command, the sum of
    |ubar(t_k+1) - ubar(t_k)| over the stored samples [u] (u: the input's unit, N for the AUV).
    """
    for i in prange(X.shape[0]):
        run_metrics(X[i], CS[i], NDONE[i], STATUS[i], grid, A[i], t_transient, tol, OUT[i])


# The stepper's helpers take the work arrays: compiled as functions of their own and called (numba's
# IR inlining would wrap every inlined call in reference-count updates of those arrays).
for _f in (dense_eval, store, initial_step, evaluate, all_finite, row_finite, rms_norm, locate_event):
    _f.inline = False
# A batch calls the very machine code of a single run: each run is bitwise the single run (and a small batch,
# which calls them one after the other, the parallel batch).
integrate.inline = False
outputs.inline = False
run_metrics.inline = False
