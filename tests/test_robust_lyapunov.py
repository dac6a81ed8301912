"""The robust law's Lyapunov claims (src/nhtrack/control/robust.py, current.py), checked on the code that runs.

The hot functions are rebound to SymPy (:func:`nhtrack.backend.rebind`), so the expressions below are the
law's own arithmetic on symbols, not a transcription of it.

Inner loops (robust.py's docstring). With the observer exact (``q_hat = q``, ``c_hat = c`` constant, so
``c_hat' = c_hat'' = 0``) the plant, in the law's coordinates, is

    q' = v1 (cos q3, sin q3) + c,  q3' = v2,  v_i' = b_i u_i + d_i v_i,

with ``(u1, u2)`` the law's adapted inputs and the estimates' rates its third output. With
``kt_i = kappa_i - 1 / b_i`` and ``rt_i = rho_i + d_i / b_i``,

    V_i = V (35) + z1^2 / 2 + sum_i b_i (kt_i^2 / g_ki + rt_i^2 / g_ri) / 2

must have ``V_i' = -W (37) - k2 z1^2`` exactly while the projection is inactive, and
``V_i' <= -W - k2 z1^2`` while it is active, if the ideal values lie in the inner box.

``V_i'`` is the chain rule on the symbolic ``V_i(x, t)``: ``sum_j dV_i/dx_j x_j' + dV_i/dt`` (the circle
reference carries t, with its radius, rate, phase and centre symbolic too). The full identity is too big
to simplify, so the residual ``V_i' + W + k2 z1^2`` is evaluated at seeded random points (state, t, gains,
b_i, d_i, adaptation gains, reference, current) with mpmath at 30 significant digits. The projection's
``Max`` terms (``fmax`` on SymPy) take the estimates' numbers there, so each point is either the interior
case (the estimates inside the box less the layer: ``Max`` gives 0 and the rate is the gradient's) or the
layer case, as sampled.

Tolerances: each residual is divided by the scale ``sum |terms|`` (every chain-rule term, W and
``k2 z1^2``; hundreds to thousands here). Exact arithmetic at 30 digits leaves ~1e-31 relative; the test
asks < 1e-20 (10 orders of margin). The negative controls (the same pipeline with a rate written wrong)
must give > 1e-8 relative at every point (12 orders above EXACT; measured >= 4e-6, typically 1e-2) and
> 1e-2 at one, so the check can fail.

Outer loop (current.py's docstring): on the inner loops' manifold (``v1 = |w|``, ``q3 = angle(w)``), with a
constant current, ``V = l_c |q~|^2 / 2 + |c~|^2 / 2`` has ``V' = -l_c l_q |q~|^2`` (checked exactly by
SymPy at interior estimates, and at random points) and ``e1' = -K1 e1 - c~`` (robust.py's docstring).
"""
import random

import mpmath
import pytest
import sympy as sp

from nhtrack.backend import rebind
from nhtrack.control.current import ObserverHot, current_observer
from nhtrack.control.gains import GainsHot
from nhtrack.control.geometric import lyapunov_V, lyapunov_W
from nhtrack.control.robust import ROBUST_DIAG_NAMES, AdaptationHot, robust_law
from nhtrack.control.terminal import MODE_HOLD, MODE_TRACK
from nhtrack.references.families import CircleHot, ref_circle

DPS = 30            # mpmath digits of every evaluation
EXACT = 1e-20       # |residual| / scale of an identity that holds (measured: ~1e-31)
BROKEN = 1e-8       # |residual| / scale every point of a negative control must exceed (measured: >= 4e-6)
N_POINTS = 8

# the adaptation's boxes (Adaptation() defaults: kappa in [0.2, 5], |rho| <= 50, layer 10 % of the half-width)
KMIN, KMAX, RMAX = 0.2, 5.0, 50.0
LAYER_K, LAYER_R = 0.1 * 0.5 * (KMAX - KMIN), 0.1 * RMAX
# the observer's box (CurrentObserver() defaults: |c_hat_i| <= 2, layer 0.2)
CMAX, LAYER_C = 2.0, 0.2

t = sp.Symbol("t", real=True)
STATE = sp.symbols("q1 q2 q3 v1 v2 kappa1 rho1 kappa2 rho2", real=True)
PARAMS = sp.symbols("K11 K12 K21 K22 k2 k3 k4 b1 b2 d1 d2 g_k1 g_r1 g_k2 g_r2 R om ph cx cy c1 c2 q3h", real=True)
I_Z1 = ROBUST_DIAG_NAMES.index("z1")                     # z1 in the diagnostics (4th output)


def _inner(mode):
    """The chain-rule pieces of V_i' for the rebound robust law, lambdified for mpmath.

    Returns ``f(t, *STATE, *PARAMS) -> (grad, rates, dV/dt, W, k2 z1^2, uhat1, z1)``: ``grad[j] = dV_i/dx_j``
    and ``rates[j] = x_j'`` (the plant's kinematics and channels, then the law's four estimate rates).
    """
    q1, q2, q3, v1, v2, k1h, r1h, k2h, r2h = STATE
    K11, K12, K21, K22, k2, k3, k4, b1, b2, d1, d2, gk1, gr1, gk2, gr2, R, om, ph, cx, cy, c1, c2, q3h = PARAMS
    ref = rebind(ref_circle, "sympy")(t, CircleHot(cx, cy, R, om, ph))
    g = GainsHot(K11, K12, K21, K22, k2, k3, k4)
    obs = ObserverHot(4.0, 4.0, CMAX, LAYER_C)            # q~ = 0: the observer's gains play no role
    a = AdaptationHot(gk1, gr1, gk2, gr2, KMIN, KMAX, RMAX, LAYER_K, LAYER_R)
    # the observer exact: q_hat = q, c_hat = c (then c_hat' = projected_rate(c, 0) = 0, c_hat'' = 0)
    xc = (q1, q2, c1, c2, k1h, r1h, k2h, r2h)
    u1, u2, dxc, diag = rebind(robust_law, "sympy")((q1, q2, q3, v1, v2, 0), ref, xc,
                                                    (mode, q3h if mode == MODE_HOLD else 0.0), g, obs, a)
    assert [sp.simplify(e) for e in dxc[2:4]] == [0, 0]          # c_hat' = 0 at q~ = 0
    sin_th, cos_th, thd, z1 = diag[7], diag[8], diag[9], diag[I_Z1]
    V = (lyapunov_V(sin_th, cos_th, thd, k3) + z1 ** 2 / 2
         + b1 * ((k1h - 1 / b1) ** 2 / gk1 + (r1h + d1 / b1) ** 2 / gr1) / 2
         + b2 * ((k2h - 1 / b2) ** 2 / gk2 + (r2h + d2 / b2) ** 2 / gr2) / 2)
    rates = [v1 * sp.cos(q3) + c1, v1 * sp.sin(q3) + c2, v2, b1 * u1 + d1 * v1, b2 * u2 + d2 * v2, *dxc[4:]]
    grad = [sp.diff(V, x) for x in STATE]
    pieces = [grad, rates, sp.diff(V, t), lyapunov_W(sin_th, thd, k3, k4), k2 * z1 ** 2, diag[0], z1]
    return sp.lambdify((t, *STATE, *PARAMS), pieces, modules="mpmath", cse=True)


@pytest.fixture(scope="module")
def inner_track():
    return _inner(MODE_TRACK)


@pytest.fixture(scope="module")
def inner_hold():
    return _inner(MODE_HOLD)


def _point(rng, layer=False):
    """A random point: (t, state, params) as mpf. ``layer``: the estimates in the projection's boundary layer
    (random side), the ideal values 1/b_i, -d_i/b_i inside the inner box; else the estimates inside the box
    less the layer (the projection inactive)."""
    u = rng.uniform
    if layer:
        est = [rng.choice([u(lo, lo + w), u(hi - w, hi)])
               for lo, hi, w in ((KMIN, KMAX, LAYER_K), (-RMAX, RMAX, LAYER_R)) * 2]
    else:
        est = [u(KMIN + LAYER_K, KMAX - LAYER_K), u(-RMAX + LAYER_R, RMAX - LAYER_R),
               u(KMIN + LAYER_K, KMAX - LAYER_K), u(-RMAX + LAYER_R, RMAX - LAYER_R)]
    b1, b2 = u(0.3, 2.0), u(0.3, 2.0)                    # 1/b in [0.5, 3.3], inside [0.44, 4.76]
    d1, d2 = u(-5.0, 5.0), u(-5.0, 5.0)                  # |d/b| < 17 < 45
    state = [u(-4, 4), u(-4, 4), u(-3.2, 3.2), u(-2, 6), u(-2, 2)] + est
    k = [u(0.5, 2.0), u(-0.5, 0.5), u(-0.5, 0.5), u(0.5, 2.0), u(1, 8), u(5, 30), u(2, 12)]
    params = k + [b1, b2, d1, d2] + [u(0.05, 3.0) for _ in range(4)] + [u(2, 8), u(0.3, 1.5), u(-3, 3),
                                                                       u(-1, 1), u(-1, 1), u(-1, 1), u(-1, 1),
                                                                       u(-3, 3)]
    return [mpmath.mpf(x) for x in [u(0, 20)] + state + params]


def _residuals(fn, rate_fix=None, layer=False, seed=1):
    """``(V_i' + W + k2 z1^2) / scale`` at N_POINTS seeded points; ``rate_fix(rates, p, uhat1, z1)`` may
    replace rates (a negative control)."""
    rng = random.Random(seed)
    out = []
    with mpmath.workdps(DPS):
        for _ in range(N_POINTS):
            p = _point(rng, layer)
            grad, rates, dvdt, W, kz2, uh1, z1 = fn(*p)
            if rate_fix is not None:
                rates = rate_fix(list(rates), p, uh1, z1)
            terms = [gj * fj for gj, fj in zip(grad, rates)] + [dvdt, W, kz2]
            scale = sum(abs(x) for x in terms)
            assert scale > 1.0                          # tested where the terms are not small
            out.append(sum(terms) / scale)
    return out


@pytest.mark.parametrize("mode", ["track", "hold"])
def test_inner_lyapunov_identity(mode, request):
    """V_i' = -W (37) - k2 z1^2 exactly, projection inactive, S^1 reference (track) and held heading (hold)."""
    res = _residuals(request.getfixturevalue(f"inner_{mode}"))
    assert max(abs(r) for r in res) < EXACT, [mpmath.nstr(r, 3) for r in res]


def test_projection_only_adds_a_nonpositive_term(inner_track):
    """Estimates in the boundary layer, ideal values inside the inner box: V_i' + W + k2 z1^2 <= 0."""
    res = _residuals(inner_track, layer=True, seed=2)
    assert all(r < EXACT for r in res), [mpmath.nstr(r, 3) for r in res]
    assert min(res) < -1e-2                             # the projection did act at some point


# negative controls: the same pipeline, one rate written wrong; the residual must not vanish
def _flip_rho2(rates, p, uh1, z1):
    rates[8] = -rates[8]                                # rho2' with the wrong sign
    return rates


def _surge_without_hs(rates, p, uh1, z1):
    v1, gk1, gr1 = p[4], p[1 + len(STATE) + 11], p[1 + len(STATE) + 12]
    rates[5] = -gk1 * uh1 * z1                          # kappa1' = -g_k1 uhat1 z1   (no h s)
    rates[6] = -gr1 * v1 * z1                           # rho1'   = -g_r1 v1 z1
    return rates


@pytest.mark.parametrize("fix", [_flip_rho2, _surge_without_hs], ids=["flip_rho2", "surge_without_hs"])
def test_negative_control_fails(fix, inner_track):
    """The check can fail: with a wrong rate the residual is far from 0 at every point."""
    res = _residuals(inner_track, rate_fix=fix)
    assert min(abs(r) for r in res) > BROKEN, [mpmath.nstr(r, 3) for r in res]
    assert max(abs(r) for r in res) > 1e-2


# -- outer loop: the current observer ------------------------------------------------------------------
def test_outer_observer_lyapunov_and_e1_on_the_manifold():
    """On v1 = |w|, q3 = angle(w), with a constant current c: V = l_c|q~|^2/2 + |c~|^2/2 has
    V' = -l_c l_q |q~|^2, and e1' = -K1 e1 - c~ (w from the rebound robust law, rates from the rebound
    observer)."""
    q1, q2, qh1, qh2, ch1, ch2 = X = sp.symbols("q1 q2 qh1 qh2 ch1 ch2", real=True)
    P = sp.symbols("K11 K12 K21 K22 l_q l_c c1 c2 R om ph cx cy v2", real=True)
    K11, K12, K21, K22, lq, lc, c1, c2, R, om, ph, cx, cy, v2 = P
    ref = rebind(ref_circle, "sympy")(t, CircleHot(cx, cy, R, om, ph))
    obs = ObserverHot(lq, lc, CMAX, LAYER_C)
    g = GainsHot(K11, K12, K21, K22, 5.0, 25.0, 10.0)
    a = AdaptationHot(0.0, 0.25, 0.0, 100.0, KMIN, KMAX, RMAX, LAYER_K, LAYER_R)
    # w = y_r' - c_hat - K1 e1 does not depend on q3 or v1: read (cos, sin) q3r and |w| off the law
    q3s, v1s = sp.symbols("q3s v1s", real=True)
    diag = rebind(robust_law, "sympy")((q1, q2, q3s, v1s, v2, 0), ref, (qh1, qh2, ch1, ch2, 1.0, 0.0, 1.0, 0.0),
                                       (MODE_TRACK, 0.0), g, obs, a)[3]
    e11, e12, v1r, c3r, s3r = diag[2], diag[3], diag[4], diag[5], diag[6]
    assert not ({q3s, v1s} & (v1r.free_symbols | c3r.free_symbols | s3r.free_symbols))
    m = (q1, q2, sp.atan2(s3r, c3r), v1r, v2, 0)              # the inner loops' manifold
    qhd1, qhd2, cd1, cd2, _, _ = rebind(current_observer, "sympy")(m, qh1, qh2, ch1, ch2, obs)
    rates = [m[3] * sp.cos(m[2]) + c1, m[3] * sp.sin(m[2]) + c2, qhd1, qhd2, cd1, cd2]   # q' = R(q3) eta + c
    qt1, qt2, ct1, ct2 = q1 - qh1, q2 - qh2, ch1 - c1, ch2 - c2
    V = lc * (qt1 ** 2 + qt2 ** 2) / 2 + (ct1 ** 2 + ct2 ** 2) / 2
    target = -lc * lq * (qt1 ** 2 + qt2 ** 2)
    Vdot = sum(sp.diff(V, x) * f for x, f in zip(X, rates))
    wrong = sum(sp.diff(V.subs(lc, lq), x) * f for x, f in zip(X, rates)) - target.subs(lc, lq)  # weight l_q
    e1dot = [sp.diff(e, t) + sum(sp.diff(e, x) * f for x, f in zip(X, rates)) for e in (e11, e12)]
    e1res = [e1dot[0] + K11 * e11 + K12 * e12 + ct1, e1dot[1] + K21 * e11 + K22 * e12 + ct2]

    # exactly, at interior estimates (|c_hat_i| < c_max - layer: the Max terms give 0)
    interior = {ch1: sp.Rational(3, 10), ch2: sp.Rational(-7, 5)}
    assert sp.expand((Vdot - target).subs(interior)) == 0

    # at random points (estimates interior), 30 digits
    fn = sp.lambdify((t, *X, *P), [Vdot - target, abs(Vdot) + abs(target), wrong, *e1res,
                                   abs(e1dot[0]) + abs(e1dot[1])], modules="mpmath")
    rng = random.Random(3)
    u = rng.uniform
    with mpmath.workdps(DPS):
        for _ in range(N_POINTS):
            p = [u(0, 20), u(-4, 4), u(-4, 4), u(-4, 4), u(-4, 4), u(-1.7, 1.7), u(-1.7, 1.7),
                 u(0.5, 2), u(-0.5, 0.5), u(-0.5, 0.5), u(0.5, 2), u(0.5, 6), u(0.5, 6), u(-1, 1), u(-1, 1),
                 u(2, 8), u(0.3, 1.5), u(-3, 3), u(-1, 1), u(-1, 1), u(-2, 2)]
            r, scale, bad, r1, r2, escale = fn(*[mpmath.mpf(x) for x in p])
            assert scale > 1e-2 and escale > 1e-2
            assert abs(r) / scale < EXACT                       # V' = -l_c l_q |q~|^2
            assert abs(bad) / scale > BROKEN                    # negative control: weight l_q, not l_c
            assert max(abs(r1), abs(r2)) / escale < EXACT       # e1' = -K1 e1 - c~
