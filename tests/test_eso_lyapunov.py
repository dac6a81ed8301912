"""The eso law's claims (src/nhtrack/control/eso.py, current.py), checked on the code that runs.

The hot functions are rebound to SymPy (:func:`nhtrack.backend.rebind`): the expressions are the law's own
arithmetic on symbols.

1. **Inner loops.** With the current observer exact (``q_hat = q``, ``c_hat = c``, ``r_hat = 0``; the current
   constant) and each channel ``v_i' = u_i + sigma_i`` for *any* ``sigma_i`` (the plant, whatever it is, in
   the law's coordinates), ``V_i = V (35) + z1^2 / 2`` has

       V_i' = -W (37) - k2 z1^2 + (z1 + h s) E1 + s E2,   E_i = sigma_i - sigma_hat_i,

   ``h = (w x K1 (cos q3, sin q3)) / |w|^2`` written here from its definition (0 in hold). Checked at seeded
   random points at 30 digits, residual over the sum of |terms| < 1e-20 (measured ~1e-31); the negative
   controls (``h`` dropped; the disturbance estimate added instead of subtracted) must exceed 1e-8 at every
   point. By Young's inequality this gives the ISS bound
   ``V_i' <= -k3 sin^2 th - k4 s^2 / 2 - k2 z1^2 / 2 + (1/(2 k2) + h^2/k4) E1^2 + E2^2/k4``, checked at the same
   points.
2. **Channel observers.** With ``v' = u + sigma``, the errors ``(v~, E, E')`` of the code's rates obey the
   linear system ``v~' = E - k1 v~``, ``E' = E_d - k2 v~``, ``E_d' = sigma'' - k3 v~`` exactly (SymPy), whose
   polynomial is ``(s + omega)^3`` for :class:`ChannelObservers`; with the true input gain ``b`` times the
   model's (``sigma = (b - 1) u + g``) every eigenvalue has a negative real part for b in [0.02, 50].
3. **Current observer.** ``q~' = -l1 q~ - c~``, ``c~' = l2 q~ + r~``, ``r~' = l3 q~ - c''`` exactly for any
   current ``c(t)`` (SymPy), polynomial ``(s + omega)^3``; and ``e1' = -K1 e1 - c~`` on the inner loops'
   manifold for the eso law.
"""
import random

import mpmath
import numpy as np
import pytest
import sympy as sp

from nhtrack.backend import rebind
from nhtrack.control.current import CurrentRateObserver, RateObserverHot, rate_observer
from nhtrack.control.eso import ESO_DIAG_NAMES, ChannelHot, ChannelObservers, channel_eso, eso_law
from nhtrack.control.gains import GainsHot
from nhtrack.control.geometric import lyapunov_V, lyapunov_W
from nhtrack.control.terminal import MODE_HOLD, MODE_TRACK
from nhtrack.references.families import CircleHot, ref_circle

DPS = 30            # mpmath digits of every evaluation
EXACT = 1e-20       # |residual| / scale of an identity that holds (measured: ~1e-31)
BROKEN = 1e-8       # |residual| / scale every point of a negative control must exceed
N_POINTS = 8

t = sp.Symbol("t", real=True)
STATE = sp.symbols("q1 q2 q3 v1 v2", real=True)
ESO = sp.symbols("vh1 sh1 dh1 vh2 sh2 dh2", real=True)
PARAMS = sp.symbols("K11 K12 K21 K22 k2 k3 k4 R om ph cx cy c1 c2 q3h sig1 sig2", real=True)
I_Z1 = ESO_DIAG_NAMES.index("z1")


def _inner(mode, flip_estimate=False):
    """The chain-rule pieces of V_i' for the rebound eso law, lambdified for mpmath:
    ``f(t, *STATE, *ESO, *PARAMS) -> (grad, rates, dV/dt, W, k2 z1^2, E1, E2, h s, s, sin th, z1)``."""
    q1, q2, q3, v1, v2 = STATE
    K11, K12, K21, K22, k2, k3, k4, R, om, ph, cx, cy, c1, c2, q3h, sig1, sig2 = PARAMS
    ref = rebind(ref_circle, "sympy")(t, CircleHot(cx, cy, R, om, ph))
    g = GainsHot(K11, K12, K21, K22, k2, k3, k4)
    obs = RateObserverHot(6.0, 12.0, 8.0)                  # q~ = 0: the observer's gains play no role
    ch = ChannelHot(*ChannelObservers().hot())
    xc = (q1, q2, c1, c2, 0, 0, *ESO)                       # the current observer exact, the current constant
    u1, u2, _dxc, diag = rebind(eso_law, "sympy")((q1, q2, q3, v1, v2, 0), ref, xc,
                                                  (mode, q3h if mode == MODE_HOLD else 0.0), g, obs, ch)
    sin_th, cos_th, thd, z1 = diag[7], diag[8], diag[9], diag[I_Z1]
    c3r, s3r, wn = diag[5], diag[6], diag[10]
    sig_hat1, sig_hat2 = (-ESO[1], -ESO[4]) if flip_estimate else (ESO[1], ESO[4])
    E1, E2 = sig1 - sig_hat1, sig2 - sig_hat2
    s = thd + sin_th
    if mode == MODE_HOLD:
        h = 0
    else:                                                   # (w x K1 (cos q3, sin q3)) / |w|^2, w = |w| (c3r, s3r)
        k1c = (K11 * sp.cos(q3) + K12 * sp.sin(q3), K21 * sp.cos(q3) + K22 * sp.sin(q3))
        h = (c3r * k1c[1] - s3r * k1c[0]) / wn
    V = lyapunov_V(sin_th, cos_th, thd, k3) + z1 ** 2 / 2
    rates = [v1 * sp.cos(q3) + c1, v1 * sp.sin(q3) + c2, v2, u1 + sig1, u2 + sig2]
    grad = [sp.diff(V, x) for x in STATE]
    pieces = [grad, rates, sp.diff(V, t), lyapunov_W(sin_th, thd, k3, k4), k2 * z1 ** 2, E1, E2, h * s, s,
              sin_th, z1, h]
    return sp.lambdify((t, *STATE, *ESO, *PARAMS), pieces, modules="mpmath", cse=True)


@pytest.fixture(scope="module")
def inner_track():
    return _inner(MODE_TRACK)


def _point(rng):
    u = rng.uniform
    state = [u(-4, 4), u(-4, 4), u(-3.2, 3.2), u(-2, 6), u(-2, 2)]
    eso = [u(-3, 3) for _ in ESO]
    k = [u(0.5, 2.0), u(-0.5, 0.5), u(-0.5, 0.5), u(0.5, 2.0), u(1, 8), u(5, 30), u(2, 12)]
    params = k + [u(2, 8), u(0.3, 1.5), u(-3, 3), u(-1, 1), u(-1, 1), u(-1, 1), u(-1, 1), u(-3, 3), u(-5, 5),
                  u(-5, 5)]
    return [mpmath.mpf(x) for x in [u(0, 20)] + state + eso + params]


def _residuals(fn, with_h=True, seed=1):
    """``(V_i' + W + k2 z1^2 - (z1 + h s) E1 - s E2) / scale`` at N_POINTS seeded points, with the Young bound's
    slack ``bound - V_i'`` (>= 0 where the bound holds)."""
    rng = random.Random(seed)
    out, slack = [], []
    with mpmath.workdps(DPS):
        for _ in range(N_POINTS):
            p = _point(rng)
            grad, rates, dvdt, W, kz2, E1, E2, hs, s, sin_th, z1, h = fn(*p)
            k2, k3, k4 = p[1 + len(STATE) + len(ESO) + 4: 1 + len(STATE) + len(ESO) + 7]
            chain = [gj * fj for gj, fj in zip(grad, rates)] + [dvdt]
            cross = [(z1 + (hs if with_h else 0)) * E1, s * E2]
            terms = chain + [W, kz2] + cross
            scale = sum(abs(x) for x in terms)
            assert scale > 1.0
            out.append((sum(chain) + W + kz2 - sum(cross)) / scale)
            bound = (-k3 * sin_th ** 2 - k4 * s ** 2 / 2 - k2 * z1 ** 2 / 2
                     + (1 / (2 * k2) + h ** 2 / k4) * E1 ** 2 + E2 ** 2 / k4)
            slack.append((bound - sum(chain)) / scale)
    return out, slack


@pytest.mark.parametrize("mode", [MODE_TRACK, MODE_HOLD], ids=["track", "hold"])
def test_inner_identity_and_iss_bound(mode, inner_track):
    fn = inner_track if mode == MODE_TRACK else _inner(MODE_HOLD)
    res, slack = _residuals(fn)
    assert max(abs(r) for r in res) < EXACT, [mpmath.nstr(r, 3) for r in res]
    assert min(slack) > -EXACT, [mpmath.nstr(r, 3) for r in slack]


@pytest.mark.parametrize("control", ["without_h", "estimate_added"])
def test_negative_controls_fail(control, inner_track):
    """The check can fail: without the h s term, or with the law adding its estimate, the identity breaks."""
    res, _ = _residuals(inner_track, with_h=False) if control == "without_h" else _residuals(
        _inner(MODE_TRACK, flip_estimate=True))
    assert min(abs(r) for r in res) > BROKEN, [mpmath.nstr(r, 3) for r in res]


def test_channel_observer_error_is_linear_and_hurwitz_for_every_input_gain():
    v, vh, sh, dh, u, sig, dsig, ddsig = sp.symbols("v vh sh dh u sig dsig ddsig", real=True)
    k1, k2, k3 = sp.symbols("k1 k2 k3", positive=True)
    dvh, dsh, ddh = rebind(channel_eso, "sympy")(v, (vh, sh, dh), u, k1, k2, k3)
    vt, E, Ed = v - vh, sig - sh, dsig - dh                  # the errors; v' = u + sig, sig' = dsig, dsig' = ddsig
    assert sp.simplify((u + sig - dvh) - (E - k1 * vt)) == 0
    assert sp.simplify((dsig - dsh) - (Ed - k2 * vt)) == 0
    assert sp.simplify((ddsig - ddh) - (ddsig - k3 * vt)) == 0
    s, w = sp.symbols("s w", positive=True)
    A = sp.Matrix([[-k1, 1, 0], [-k2, 0, 1], [-k3, 0, 0]])
    o = ChannelObservers(omega_surge=7.0)
    kk = o.hot()[:3]
    poly = sp.expand((s * sp.eye(3) - A).det().subs({k1: kk[0], k2: kk[1], k3: kk[2]}))
    assert sp.expand(poly - (s + 7) ** 3) == 0
    # the true input gain b times the model's: v' = b (uhat - sh) + g, the state (v, vh, sh, dh)
    for b in (0.02, 0.1, 0.33, 1.0, 3.0, 10.0, 50.0):
        x = sp.symbols("x0:4", real=True)
        uu = -x[2]                                           # uhat = 0: the homogeneous part
        rates = [b * uu, *rebind(channel_eso, "sympy")(x[0], x[1:], uu, *kk)]
        J = np.array(sp.Matrix(rates).jacobian(x), dtype=float)
        eig = np.linalg.eigvals(J)
        # one eigenvalue is the plant's own v' (0 here: no drag); the observer's three are stable
        assert np.sum(eig.real < -1e-9) == 3 and np.max(eig.real) < 1e-9, (b, eig)


def test_current_observer_error_and_outer_loop():
    q1, q2, q3, v1, eta2 = sp.symbols("q1 q2 q3 v1 eta2", real=True)
    X = sp.symbols("qh1 qh2 ch1 ch2 rh1 rh2", real=True)
    omega = 1.5
    o = CurrentRateObserver(omega).hot()
    cf = [sp.Function("cx")(t), sp.Function("cy")(t)]        # any current c(t)
    rates, _ = rebind(rate_observer, "sympy")((q1, q2, q3, v1, 0, eta2), X, o)
    qdot = [v1 * sp.cos(q3) - eta2 * sp.sin(q3) + cf[0], v1 * sp.sin(q3) + eta2 * sp.cos(q3) + cf[1]]
    for i in range(2):
        qt, ct, rt = (q1, q2)[i] - X[i], X[2 + i] - cf[i], X[4 + i] - sp.diff(cf[i], t)
        assert sp.simplify(qdot[i] - rates[i] - (-o.l1 * qt - ct)) == 0
        assert sp.simplify(rates[2 + i] - sp.diff(cf[i], t) - (o.l2 * qt + rt)) == 0
        assert sp.simplify(rates[4 + i] - sp.diff(cf[i], t, 2) - (o.l3 * qt - sp.diff(cf[i], t, 2))) == 0
    s = sp.Symbol("s")
    assert sp.expand(s ** 3 + o.l1 * s ** 2 + o.l2 * s + o.l3 - (s + omega) ** 3) == 0
    # under a steady c'' the errors settle at q~ = c''/l3: the law's c_hat'' is then c'' exactly (the
    # certainty-equivalent (l3 - l1 l2) q~ would give -8 c'')
    cdd = 1e-3
    _, (_, _, c2dot, _) = rate_observer((cdd / o.l3, 0.0, 0.3, 5.0, 1.0, 0.0), (0.0,) * 6, o)
    assert c2dot == pytest.approx(cdd, rel=1e-14)


def test_outer_loop_on_the_manifold():
    """On v1 = |w|, q3 = angle(w): e1' = -K1 e1 - c~ for the eso law, with a constant current."""
    q1, q2, qh1, qh2, ch1, ch2 = X = sp.symbols("q1 q2 qh1 qh2 ch1 ch2", real=True)
    P = sp.symbols("K11 K12 K21 K22 c1 c2 R om ph cx cy v2", real=True)
    K11, K12, K21, K22, c1, c2, R, om, ph, cx, cy, v2 = P
    ref = rebind(ref_circle, "sympy")(t, CircleHot(cx, cy, R, om, ph))
    obs = CurrentRateObserver(2.0).hot()
    g = GainsHot(K11, K12, K21, K22, 5.0, 25.0, 10.0)
    q3s, v1s = sp.symbols("q3s v1s", real=True)
    xc = (qh1, qh2, ch1, ch2, 0, 0, 0, 0, 0, 0, 0, 0)
    law = rebind(eso_law, "sympy")
    diag = law((q1, q2, q3s, v1s, v2, 0), ref, xc, (MODE_TRACK, 0.0), g, obs, ChannelObservers().hot())[3]
    e11, e12, v1r, c3r, s3r = diag[2], diag[3], diag[4], diag[5], diag[6]
    assert not ({q3s, v1s} & (v1r.free_symbols | c3r.free_symbols | s3r.free_symbols))
    m = (q1, q2, sp.atan2(s3r, c3r), v1r, v2, 0)
    dxo, _ = rebind(rate_observer, "sympy")(m, xc, obs)
    rates = [m[3] * sp.cos(m[2]) + c1, m[3] * sp.sin(m[2]) + c2, *dxo[:4]]
    e1dot = [sp.diff(e, t) + sum(sp.diff(e, x) * f for x, f in zip(X, rates)) for e in (e11, e12)]
    res = [e1dot[0] + K11 * e11 + K12 * e12 + ch1 - c1, e1dot[1] + K21 * e11 + K22 * e12 + ch2 - c2]
    fn = sp.lambdify((t, *X, *P), [*res, abs(e1dot[0]) + abs(e1dot[1])], modules="mpmath")
    rng = random.Random(4)
    u = rng.uniform
    with mpmath.workdps(DPS):
        for _ in range(N_POINTS):
            p = [u(0, 20)] + [u(-4, 4) for _ in range(4)] + [u(-1.7, 1.7), u(-1.7, 1.7), u(0.5, 2), u(-0.5, 0.5),
                                                              u(-0.5, 0.5), u(0.5, 2), u(-1, 1), u(-1, 1), u(2, 8),
                                                              u(0.3, 1.5), u(-3, 3), u(-1, 1), u(-1, 1), u(-2, 2)]
            r1, r2, scale = fn(*[mpmath.mpf(x) for x in p])
            assert scale > 1e-2 and max(abs(r1), abs(r2)) / scale < EXACT
