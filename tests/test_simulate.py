"""Closed-loop runs: cross-path agreement, rates, limits, failure statuses."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nhtrack import (CircleReference, GeometricController, NoTerminal, PointReference,
                     ReducedPlant, ScipyIntegrator, SimulationError, Status, TerminalHold, simulate)
from nhtrack.errors import ParameterError
from nhtrack.results import CSV_COLUMNS
from nhtrack.metrics import fit_exponential_rate
from tests.auv_frames import constraint_form, rotation
from tests.conftest import TIGHT


def se2_act(g, y):
    """Apply ``g = (x, y, phi)`` in SE(2) to points ``y`` of shape (..., 2): rotate by phi, then translate."""
    x0, y0, phi = g
    c, s = np.cos(phi), np.sin(phi)
    y = np.asarray(y, dtype=float)
    return np.stack([x0 + c * y[..., 0] - s * y[..., 1], y0 + s * y[..., 0] + c * y[..., 1]], axis=-1)


def test_constraint_holds_along_constrained_plant(circle_runs):
    r = circle_runs["constrained"]
    # A(q) q' = A R eta = eta2, evaluated from the stored state
    Aqd = []
    for q, v, e2 in zip(r.q, r.v, r.eta2):
        A = np.array(constraint_form(q[2]))
        qd = np.array(rotation(q[2])) @ np.array([v[0], e2, v[1]])
        Aqd.append(A @ qd)
    assert np.abs(Aqd).max() <= 1e-10
    assert np.abs(r.lam).max() > 1.0         # the reaction force does real work


def test_reduced_and_constrained_agree_on_circle(circle_runs):
    a, b = circle_runs["reduced"], circle_runs["constrained"]
    assert np.abs(a.q - b.q).max() <= 1e-8
    assert np.abs(a.v - b.v).max() <= 1e-8
    assert np.abs(a.lam - b.lam).max() <= 1e-8


def test_circle_error_rate_matches_slowest_loop(circle_runs):
    r = circle_runs["reduced"]
    fit = fit_exponential_rate(r.t, r.e1_norm, lo=1e-7, hi=1e-1)
    # slowest loop: outer, rate k1 = 1; inner loops at 5 and 5.5
    assert fit.rate == pytest.approx(1.0, rel=0.02)
    assert fit.r2 > 0.999
    assert r.e1_norm[-1] < 1e-7


def test_start_near_unstable_equilibrium_still_converges():
    ref = CircleReference()
    ctrl = GeometricController()
    out = ctrl.evaluate((0, 0, 0, 0, 0, 0), ref.evaluate(0.0), ctrl.hot_initial(ctrl.hot_params()))
    q3_0 = out["q3r"] + math.pi - 1e-6                # theta(0) = pi - 1e-6
    res = simulate(ReducedPlant(), ctrl, ref, [0, 0, q3_0, 0, 0], 40.0, dt_out=0.05, integrator=TIGHT)
    assert res.theta[0] == pytest.approx(math.pi - 1e-6, abs=1e-9)
    assert res.ok and res.e1_norm[-1] < 1e-6
    assert np.abs(res.theta[-50:]).max() < 1e-6


def test_terminal_hold_holds_the_point_for_60s():
    tol = 1e-3
    res = simulate(ReducedPlant(), GeometricController(terminal=TerminalHold(tol=tol)), PointReference(),
                   [0, 0, 0, 0, 0], 70.0, dt_out=0.05, integrator=ScipyIntegrator(rtol=1e-10, atol=1e-9))
    assert res.ok and len(res.events) == 1
    t_sw = res.events[0][0]
    after = res.t >= t_sw
    assert res.t[-1] - t_sw >= 60.0
    assert res.e1_norm[after].max() <= tol * (1 + 1e-9)          # never drives away
    assert np.all(np.diff(res.e1_norm[after]) <= 1e-9)          # monotone in hold, to atol
    assert np.all(np.isfinite(res.u)) and res.u[after, 0].max() < 1.0


def test_terminal_hold_fast_arrival_reverses_instead_of_turning():
    x0 = (5 - 0.1 / math.sqrt(2), -5 + 0.1 / math.sqrt(2), -math.pi / 4, 1.0, 0.0)
    res = simulate(ReducedPlant(), GeometricController(terminal=TerminalHold()), PointReference(), x0, 20.0)
    assert res.ok and res.e1_norm[-1] < 1e-8
    assert res.v[:, 0].min() < 0                                 # it reversed
    assert np.abs(res.theta).max() < 1e-6                        # never turned


def test_law_as_printed_at_exact_target_reports_singular():
    """No sample can be evaluated: the result is empty (never NaN) and says why, with the fix."""
    res = simulate(ReducedPlant(), GeometricController(), PointReference(), [5, -5, 0, 0, 0], 5.0)
    assert res.status == Status.SINGULAR and res.t.size == 0 and res.t_stop == 0.0
    assert res.q.shape == (0, 3) and res.uhat.shape == (0, 2)
    assert "starts on the target" in res.message and "TerminalHold" in res.message
    with pytest.raises(SimulationError, match="SINGULAR"):
        simulate(ReducedPlant(), GeometricController(), PointReference(), [5, -5, 0, 0, 0], 5.0,
                 raise_on_failure=True)


def test_law_as_printed_overshoot_stops_with_status_and_time():
    x0 = (5 - 0.1 / math.sqrt(2), -5 + 0.1 / math.sqrt(2), -math.pi / 4, 1.0, 0.0)
    res = simulate(ReducedPlant(), GeometricController(terminal=NoTerminal()), PointReference(), x0, 5.0,
                   integrator=ScipyIntegrator(max_steps=3000))
    assert res.status in (Status.MAX_STEPS, Status.FAILED, Status.SINGULAR)      # a pass is not an arrival
    assert 0.1 < res.t_stop < 0.2 and np.all(np.isfinite(res.q))


def test_divergence_detected_with_time():
    res = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0, 0, 0, 0, 0], 20.0,
                   divergence_bound=3.0)
    assert res.status == Status.DIVERGED
    assert 0 < res.t_stop < 20 and "diverged at t=" in res.message
    assert np.abs(res.q).max() <= 3.0 + 1e-9 or res.t[-1] <= res.t_stop


def test_hold_needs_constant_reference():
    with pytest.raises(ParameterError, match="constant"):
        simulate(ReducedPlant(), GeometricController(terminal=TerminalHold()), CircleReference(),
                 [0, 0, 0, 0, 0], 1.0)


def test_bad_x0_and_grid():
    with pytest.raises(ParameterError, match="needs 5 numbers"):
        simulate(ReducedPlant(), GeometricController(), CircleReference(), [0, 0, 0], 1.0)
    with pytest.raises(ParameterError, match="t_final"):
        simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, -1.0)
    with pytest.raises(ParameterError, match="method"):
        ScipyIntegrator(method="Euler")


def test_result_exports(tmp_path, circle_runs):
    r = circle_runs["constrained"]
    f = r.to_csv(tmp_path / "out.csv")
    lines = f.read_text().splitlines()
    assert lines[0] == ",".join(CSV_COLUMNS)
    assert lines[0] == "t,q1,q2,q3,v1,v2,eta2,e1x,e1y,uhat1,uhat2,ubar1,ubar2,u1,u2,lambda,theta,V"
    data = np.loadtxt(f, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 1:4], r.q)              # repr() round-trips exactly
    df = r.to_pandas()
    assert df.attrs["status"] == "OK" and len(df) == r.t.size and "W" in df


@settings(max_examples=8, deadline=None)
@given(st.floats(-10, 10), st.floats(-10, 10), st.floats(-math.pi, math.pi))
def test_se2_equivariance(dx, dy, phi):
    """Moving reference and start by g in SE(2) moves the whole closed loop by g."""
    g = (dx, dy, phi)
    ref = CircleReference(center=(0.5, -0.3), radius=4.0, omega=0.8, phase=0.1)
    ref_g = CircleReference(center=tuple(se2_act(g, [0.5, -0.3])), radius=4.0, omega=0.8, phase=0.1 + phi)
    x0 = np.array([0.2, 0.1, 0.3, 0.5, 0.0])
    x0g = np.r_[se2_act(g, x0[:2]), x0[2] + phi, x0[3:]]
    a = simulate(ReducedPlant(), GeometricController(), ref, x0, 6.0, dt_out=0.1, integrator=TIGHT)
    b = simulate(ReducedPlant(), GeometricController(), ref_g, x0g, 6.0, dt_out=0.1, integrator=TIGHT)
    np.testing.assert_allclose(se2_act(g, a.q[:, :2]), b.q[:, :2], atol=1e-7)
    np.testing.assert_allclose(a.q[:, 2] + phi, b.q[:, 2], atol=1e-7)
    np.testing.assert_allclose(a.uhat, b.uhat, atol=1e-6)        # the law is invariant


def test_a_non_finite_output_ends_the_result_at_that_sample():
    """SimResult.finite, which every path builds its result with: the first sample where a series is not
    finite ends the result, with SINGULAR, the series named and t_stop there; no NaN or inf is kept."""
    from nhtrack.results import SimResult
    t = np.linspace(0.0, 1.0, 6)
    u = np.ones((6, 2))
    u[3, 1] = np.inf
    res = SimResult.finite(t=t, x=np.zeros((6, 5)), signals={"u": u, "e1": np.zeros((6, 2))})
    assert res.status == Status.SINGULAR and res.t_stop == t[3] and res.t.size == 3
    assert "non-finite u" in res.message and np.all(np.isfinite(res.u))
