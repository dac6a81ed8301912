"""Symbolic identities of Sections 3-4, checked on the very functions the simulator runs."""
import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings, strategies as st

from nhtrack import AUVParams
from nhtrack.backend import rebind
from nhtrack.vehicles.auv import model as auv
from tests import auv_frames as se2
from nhtrack.vehicles.auv.params import AUVHot

q1, q2, q3 = sp.symbols("q1 q2 q3", real=True)
e1, e2, e3, ub1, ub2 = sp.symbols("eta1 eta2 eta3 ubar1 ubar2", real=True)
P10 = sp.symbols("m11 m22 m33 a1 a2 a3 du dv dr csw", real=True)
P = AUVHot(*P10, 1 / P10[0], 1 / P10[1], 1 / P10[2], 1 / P10[3], 1 / P10[5])   # the named struct, symbolic


def zero(expr) -> bool:
    """True when expr simplifies to exactly zero (Float 0.0 counts: SymPy >= 1.13 has 0.0 != 0)."""
    m = sp.Matrix([expr]) if not isinstance(expr, sp.MatrixBase) else expr
    return all(sp.simplify(x).is_zero for x in m)


def M(f, *args):
    return sp.Matrix(rebind(f, "sympy")(*args))


def test_eq15_jacobian_of_A_is_not_symmetric():
    A = M(se2.constraint_form, q3).T
    J = A.jacobian(sp.Matrix([q1, q2, q3]))
    assert zero(J - sp.Matrix([[0, 0, -sp.cos(q3)], [0, 0, -sp.sin(q3)], [0, 0, 0]]))
    assert not zero(J - J.T)


def test_eq17_G_spans_ker_A_and_is_orthonormal():
    A = M(se2.constraint_form, q3).T
    G = M(se2.kernel_basis, q3)
    assert zero(A * G)                      # (17)
    assert zero(G.T * G - sp.eye(2))                          # NOTES 2
    Gdot = G.diff(q3) * sp.Symbol("q3dot")
    assert zero(G.T * Gdot)                     # NOTES 1


def test_eq21_GtC_is_diag_alpha1_alpha3():
    G = M(se2.kernel_basis, q3)
    C = M(se2.control_matrix, q3, P)
    assert zero(G.T * C - sp.diag(P.alpha1, P.alpha3))


def _F(q3s, eta):
    """F(q, q') of (14) built from R (7), its derivative (12) and f (42)."""
    R = M(se2.rotation, q3s)
    qd = R * sp.Matrix(eta)
    what = sp.Matrix([[0, -qd[2], 0], [qd[2], 0, 0], [0, 0, 0]])
    f = M(auv.body_force, *eta, P)
    return R * what * R.T * qd + R * f, qd


def test_projected_drift_equals_GtF_for_any_eta():
    F, _ = _F(q3, (e1, e2, e3))
    G = M(se2.kernel_basis, q3)
    assert zero(G.T * F - M(auv.projected_drift, e1, e2, e3, P))


def test_reaction_force_keeps_constraint_and_differentiated_constraint():
    rhs = M(auv.constrained_rhs, q3, e1, e2, e3, ub1, ub2, P)
    assert zero(rhs[4])                                      # eta2' = 0
    # on the constraint, A q'' + A' q' = 0 with q'' from (13) and lambda of NOTES 12
    lam = rebind(auv.reaction_force, "sympy")(e1, 0, e3, ub2, P)
    F, qd = _F(q3, (e1, 0, e3))
    A = M(se2.constraint_form, q3).T
    C = M(se2.control_matrix, q3, P)
    qdd = F + lam * A.T + C * sp.Matrix([ub1, ub2])                     # (13)
    Adot = A.diff(q3) * qd[2]
    assert zero((A * qdd + Adot * qd)[0])


def test_feedback_22_linearizes_to_23():
    u1, u2 = sp.symbols("uhat1 uhat2", real=True)
    ub = rebind(auv.feedback_linearization, "sympy")(e1, 0, e3, u1, u2, P)
    rhs = M(auv.reduced_rhs, q3, e1, e3, *ub, P)
    assert zero(rhs[3] - u1) and zero(rhs[4] - u2)    # (23)
    assert zero(rhs[0] - e1 * sp.cos(q3))                          # (24)


def test_drag_opposes_motion_only_in_physical_reading():
    phys = AUVParams().hot()
    printed = AUVParams(drag_sign="printed").hot()
    assert auv.body_force(1.0, 0.0, 0.0, phys)[0] < 0
    assert auv.body_force(1.0, 0.0, 0.0, printed)[0] > 0     # (42) taken literally
    assert auv.body_force(0.0, 0.0, 1.0, printed)[2] > 0


def test_sway_coriolis_sign_changes_only_lambda():
    a, b = AUVParams().hot(), AUVParams(sway_coriolis="standard").hot()
    ra = auv.constrained_rhs(0.3, 1.2, 0.0, 0.4, 2.0, 1.0, a)
    rb = auv.constrained_rhs(0.3, 1.2, 0.0, 0.4, 2.0, 1.0, b)
    assert ra == rb
    assert auv.reaction_force(1.2, 0, 0.4, 1.0, a) != pytest.approx(auv.reaction_force(1.2, 0, 0.4, 1.0, b))


finite = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(finite, finite, finite, finite, finite)
def test_numeric_feedback_roundtrip(q3v, v1, v2, u1, u2):
    p = AUVParams().hot()
    ub = auv.feedback_linearization(v1, 0.0, v2, u1, u2, p)
    d = auv.reduced_rhs(q3v, v1, v2, *ub, p)
    assert d[3] == pytest.approx(u1, abs=1e-12 * (1 + abs(u1) + abs(v1)))
    assert d[4] == pytest.approx(u2, abs=1e-12 * (1 + abs(u2) + abs(v2)))
    u = auv.thrust_allocation(*ub)
    assert u[0] >= 0
    np.testing.assert_allclose([u[0] * np.cos(u[1]), u[0] * np.sin(u[1])], ub, atol=1e-9, rtol=1e-12)  # (8)


@pytest.mark.parametrize("scale", [1e-200, 1.0, 1e200])
def test_compiled_thrust_allocation_neither_overflows_nor_underflows(scale):
    """u1 = |ubar| by hypot on every path: no inf above 1e154 (squares overflow) nor 0 below 1e-154."""
    from nhtrack.backend import jit
    u1, u2 = jit(auv.thrust_allocation)(3.0 * scale, 4.0 * scale)
    assert u1 == pytest.approx(5.0 * scale, rel=1e-15)
    assert u2 == pytest.approx(np.arctan2(4.0, 3.0), rel=1e-15)
    s1, _ = rebind(auv.thrust_allocation, "sympy")(3 * sp.Symbol("s", positive=True), 4 * sp.Symbol("s", positive=True))
    assert sp.simplify(s1 - 5 * sp.Symbol("s", positive=True)) == 0
