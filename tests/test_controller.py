"""The law (27)-(37): analytic derivatives, Lyapunov identity, limits."""
import math

import numpy as np
import pytest
import sympy as sp

from nhtrack import (AUVParams, CircleReference, GeometricController, Gains, LemniscateReference,
                     ReducedPlant, simulate)
from nhtrack.backend import rebind
from nhtrack.control.gains import GainsHot
from nhtrack.control.geometric import geometric_law, lyapunov_V, lyapunov_W
from nhtrack.references.families import CircleHot, LemniscateHot, ref_circle, ref_lemniscate
from tests.conftest import TIGHT


def test_V_dot_equals_minus_W_symbolically():
    th, thd, k3, k4 = sp.symbols("theta thetadot k3 k4", real=True)
    V = lyapunov_V(sp.sin(th), sp.cos(th), thd, k3)
    thdd = -thd * sp.cos(th) - k4 * (thd + sp.sin(th)) - k3 * sp.sin(th)        # (40)
    Vdot = sp.diff(V, th) * thd + sp.diff(V, thd) * thdd
    assert sp.simplify(Vdot + lyapunov_W(sp.sin(th), thd, k3, k4)) == 0         # (37)


def test_V_dot_equals_minus_W_along_a_run():
    """V differentiated numerically from the trajectory matches -W (37).

    The residual of the 2nd-order finite difference must be small and shrink by
    4 when the output step halves: what is left is the FD error, not a model error.
    """
    errs = []
    for dt in (1e-3, 5e-4):
        r = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0, 0, 0, 0, 0], 4.0,
                     dt_out=dt, integrator=TIGHT)
        dV = np.gradient(r.V, r.t, edge_order=2)
        scale = np.abs(r.W).max()
        errs.append(np.abs(dV + r.W)[2:-2].max() / scale)
    assert scale > 10.0                         # tested where W is not small
    assert errs[1] < 5e-5
    assert 3.0 < errs[0] / errs[1] < 5.0        # second-order convergence of the residual


def test_reference_derivatives_match_the_closed_loop(circle_runs):
    """q3r' and v1r' from the analytic formulas equal finite differences of q3r and v1r."""
    r = circle_runs["reduced"]
    q3r = np.unwrap(r.q3r)
    dq3r = np.gradient(q3r, r.t, edge_order=2)
    dv1r = np.gradient(r.v1r, r.t, edge_order=2)
    # analytic: q3r' = v2 - theta', and v1r' via uhat1 = -k2 (v1 - v1r) + v1r'  (34)
    an_q3r = r.v[:, 1] - r.theta_dot
    an_v1r = r.uhat[:, 0] + 5.0 * (r.v[:, 0] - r.v1r)
    sl = slice(5, -5)
    assert np.abs(dq3r[sl] - an_q3r[sl]).max() < 1e-3 * np.abs(an_q3r[sl]).max()
    assert np.abs(dv1r[sl] - an_v1r[sl]).max() < 1e-3 * np.abs(an_v1r[sl]).max()


def test_q3r_second_derivative_symbolically():
    """q3r'' of the law equals d/dt of (w x w')/|w|^2 along (24)-(25)."""
    t = sp.Symbol("t")
    x = [sp.Function(n)(t) for n in ("q1", "q2", "q3", "v1", "v2")]
    prm = CircleHot(cx=0.3, cy=-0.2, r=5.0, omega=1.0, phase=0.4)
    ref = rebind(ref_circle, "sympy")(t, prm)
    g = GainsHot(k11=1.3, k12=0.2, k21=-0.1, k22=0.9, k2=5.0, k3=25.0, k4=10.0)
    out = rebind(geometric_law, "sympy")(*x, *ref, g, 0, 0.0)
    uh1, uh2, thd = out[0], out[1], out[9]
    q3r_dot = x[4] - thd
    subs = {sp.Derivative(x[0], t): x[3] * sp.cos(x[2]), sp.Derivative(x[1], t): x[3] * sp.sin(x[2]),
            sp.Derivative(x[2], t): x[4], sp.Derivative(x[3], t): uh1, sp.Derivative(x[4], t): uh2}
    q3r_ddot = sp.diff(q3r_dot, t).subs(subs)
    # theta'' = u2 - q3r'' must match the closed loop (40): check at a numeric point
    sin_th, cos_th = out[7], out[8]
    thdd_law = -thd * cos_th - 10.0 * (thd + sin_th) - 25.0 * sin_th
    point = dict(zip(x, (0.7, -0.4, 0.9, 1.1, -0.3)))
    val = (uh2 - q3r_ddot - thdd_law).subs(point).subs(t, 0.37)
    assert abs(float(val)) < 1e-10


def test_K1_matrix_and_lemniscate_converge():
    g = Gains(k1=[[1.5, 0.3], [0.1, 1.0]])
    res = simulate(ReducedPlant(), GeometricController(g), LemniscateReference(), [0, 0, 0, 0, 0], 30.0,
                   dt_out=0.05)
    assert res.ok and res.e1_norm[-1] < 1e-8


def test_controller_model_mismatch_changes_the_loop():
    plant = ReducedPlant(AUVParams().perturbed({"D_u": 1.0, "D_r": 1.0}))
    res = simulate(plant, GeometricController(), CircleReference(), [0, 0, 0, 0, 0], 30.0, dt_out=0.05)
    exact = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0, 0, 0, 0, 0], 30.0,
                     dt_out=0.05)
    assert res.ok
    # a drag error leaves a steady-state error on the circle, the exact model does not
    assert res.e1_norm[-100:].mean() > 1e-3 > 1e6 * exact.e1_norm[-100:].mean()


def test_mass_error_alone_leaves_no_steady_state_error():
    """With linear drag, a mass error only rescales the speed loop's gain: no bias."""
    res = simulate(ReducedPlant(AUVParams(m=3.04 * 1.3)), GeometricController(), CircleReference(),
                   [0, 0, 0, 0, 0], 30.0, dt_out=0.05)
    assert res.ok and res.e1_norm[-1] < 1e-8


def test_law_outputs_at_start():
    ctrl = GeometricController()
    # m = (q1, q2, q3, v1, v2, eta2); the discrete state (mode, q3h) starts as the controller's hot_initial
    cs = ctrl.hot_initial(ctrl.hot_params())
    assert cs == (0.0, 0.0)
    out = ctrl.evaluate((0, 0, 0, 0, 0, 0), ref_circle(0.0, CircleHot(0, 0, 5, 1, 0)), cs)
    assert out["e1"] == (-5.0, 0.0)
    assert out["v1r"] == pytest.approx(math.hypot(5, 5))          # |y_r' - K1 e1| (30)
    assert out["q3r"] == pytest.approx(math.pi / 4)
    assert out["theta"] == pytest.approx(-math.pi / 4)


def test_lemniscate_reference_never_stops():
    s = np.linspace(0, 2 * np.pi, 10001)
    speeds = [math.hypot(*ref_lemniscate(float(t), LemniscateHot(0, 0, 5, 0.5, 0))[2:4]) for t in s / 0.5]
    assert min(speeds) > 0.1
