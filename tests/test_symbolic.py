"""The symbolic toolkit (Sections 2-4 for any system) and its generated code."""
import math
import os

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings, strategies as st

from nhtrack import (AUVParams, CircleReference, GeometricController, ParameterError, ReducedPlant, ScipyIntegrator,
                     compose, simulate)
from nhtrack.app.cli import main
from nhtrack.vehicles.auv import model as hand
from nhtrack.vehicles.symbolic.codegen import compile_model
from nhtrack.vehicles.symbolic.examples import (AUV_PARAM_SYMBOLS, auv_system, exact_form, knife_edge, rolling_disc,
                                                unicycle, x_dy)
from nhtrack.vehicles.symbolic.integrability import (integrability, involutivity_test, jacobian_symmetry_test,
                                                     lie_bracket, wedge_test)
from nhtrack.vehicles.symbolic.plants import SymbolicPlant
from nhtrack.vehicles.symbolic.reduction import reduce
from nhtrack.vehicles.symbolic.simplify import is_zero
from nhtrack.vehicles.symbolic.system import NonholonomicSystem, SystemError_


@pytest.fixture(scope="module")
def auv_red():
    return reduce(auv_system())


def test_auv_reproduces_15_16_17_21_23(auv_red):
    q1, q2, q3 = auv_red.system.q
    objs = auv_red.objects()
    assert is_zero(objs["dA/dq (15)"] - sp.Matrix([[0, 0, -sp.cos(q3)], [0, 0, -sp.sin(q3)], [0, 0, 0]]))
    assert is_zero(auv_red.G - sp.Matrix([[sp.cos(q3), 0], [sp.sin(q3), 0], [0, 1]]))       # (16) exactly
    assert auv_red.orthonormal
    assert is_zero(objs["A G (17)"])
    a1, a3 = AUV_PARAM_SYMBOLS[3], AUV_PARAM_SYMBOLS[5]
    assert is_zero(auv_red.GtC - sp.diag(a1, a3))                                           # (21)
    assert auv_red.assumption3
    assert auv_red.vdot_closed_loop_is_uhat()                                               # (23)
    v1, v2 = auv_red.v
    assert is_zero(auv_red.kinematics - sp.Matrix([v1 * sp.cos(q3), v1 * sp.sin(q3), v2]))  # (24)-(25)


def test_auv_reaction_force_matches_notes_12(auv_red):
    s = auv_red.system
    m11, m22, m33, a1, a2, a3, du, dv, dr, csw = AUV_PARAM_SYMBOLS
    q3 = s.q[2]
    qd = sp.Matrix(s.qd)
    eta = sp.Matrix([[sp.cos(q3), sp.sin(q3), 0], [-sp.sin(q3), sp.cos(q3), 0], [0, 0, 1]]) * qd
    f2 = (csw * m11 * eta[0] * eta[2] - dv * eta[1]) / m22
    assert is_zero(auv_red.lam[0] + (f2 + a2 * s.u[1]))          # lambda = -(f2 + alpha2 ubar2)


def test_auv_integrability_witness():
    s = auv_system()
    rep = integrability(s.A, s.q)
    assert not rep.holonomic and rep.method == "A^dA" and rep.witness == -1
    assert rep.closure_rank == 3                                  # completely nonholonomic
    assert not jacobian_symmetry_test(s.A, s.q)


@pytest.mark.parametrize("factory", [unicycle, knife_edge, rolling_disc])
def test_classic_systems_are_nonholonomic(factory):
    s = factory()
    rep = integrability(s.A, s.q)
    assert not rep.holonomic and rep.witness is not None
    assert rep.closure_rank == s.n


def test_x_dy_not_exact_but_integrable():
    s = x_dy()
    assert not jacobian_symmetry_test(s.A, s.q)    # the paper's simplified test: "nonholonomic"
    rep = integrability(s.A, s.q)
    assert rep.holonomic and rep.witness is None    # A ^ dA = 0: integrable (y = const)
    assert involutivity_test(s.A, s.q).holonomic


def test_exact_form_is_holonomic():
    s = exact_form()
    assert jacobian_symmetry_test(s.A, s.q)
    assert integrability(s.A, s.q).holonomic


def test_wedge_component_and_bracket():
    x, y, z = sp.symbols("x y z")
    rep = wedge_test([1, 0, y], [x, y, z])       # A = dx + y dz: A ^ dA = dx^dy^dz, not zero
    assert not rep.holonomic and "A^dA" in rep.detail
    br = lie_bracket([1, 0, 0], [0, 1, x], [x, y, z])
    assert list(br) == [0, 0, 1]


def test_rolling_disc_mass_matrix_reduction():
    red = reduce(rolling_disc())
    assert red.vdot_closed_loop_is_uhat()
    s = red.system
    # lambda keeps the differentiated constraint: A q'' + A' q' = 0 with M q'' = F + A^T lam + C u
    qdd = s.M.inv() * (s.F + s.A.T * red.lam + s.C * sp.Matrix(s.u))
    Adot = sum((s.A.diff(qi) * qdi for qi, qdi in zip(s.q, s.qd)), sp.zeros(2, 4))
    assert is_zero(s.A * qdd + Adot * sp.Matrix(s.qd))


def test_general_G_with_inverse_gram(auv_red):
    s = auv_system()
    q3 = s.q[2]
    c, sn = sp.cos(q3), sp.sin(q3)
    scaled = sp.Matrix([[(2 + c) * c, 0], [(2 + c) * sn, 0], [0, 1]])      # q-dependent Gram matrix
    red = reduce(s, G=scaled, check_integrability=False)
    assert not red.orthonormal
    assert red.vdot_closed_loop_is_uhat()
    const = reduce(s, G=sp.Matrix([[2 * c, c], [2 * sn, sn], [0, 1]]), check_integrability=False)  # constant Gram
    assert const.orthonormal and is_zero(const.G.T * const.G - sp.eye(2))
    with pytest.raises(SystemError_, match="A G != 0"):
        reduce(s, G=sp.Matrix([[1, 0], [0, 0], [0, 1]]))


@pytest.mark.parametrize("build, needle", [
    (lambda x, y, z: NonholonomicSystem([x, y, z], [[1, 0, 0], [2, 0, 0]], [[1], [0], [0]]), "rank-deficient"),
    (lambda x, y, z: NonholonomicSystem([x, y, z], [[1, 0]], [[1], [0], [0]]), "A must be anyx3"),
    (lambda x, y, z: NonholonomicSystem([x, y, z], [[1, 0, 0]], [[1], [0]]), "C must be 3xany"),
    (lambda x, y, z: NonholonomicSystem(["x", "y", "z"], [[1, 0, 0]], [[1], [0], [0]]), "SymPy Symbols"),
    (lambda x, y, z: NonholonomicSystem([x, y, z], [[1, 0, 0]], [[object()], [0], [0]]), "C"),
    (lambda x, y, z: NonholonomicSystem([x, y, z], [[0, 0, 0]], [[1], [0], [0]]), "rank-deficient"),
    (lambda x, y, z: NonholonomicSystem([x, y, z], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [[1], [0], [0]]), "n-1"),
    (lambda x, y, z: NonholonomicSystem.from_constraints(
        [x, y, z], [sp.Symbol("x_dot") ** 2 - sp.Symbol("y_dot")], C=[[1], [0], [0]]), "not linear"),
    (lambda x, y, z: NonholonomicSystem([x, y, z], [[sp.Symbol("x_dot", real=True), 1, 0]], [[1], [0], [0]]),
     "depend on q only"),
])
def test_invalid_systems(build, needle):
    x, y, z = sp.symbols("x y z", real=True)
    with pytest.raises(SystemError_, match=needle) as ei:
        build(x, y, z)
    assert isinstance(ei.value, ValueError)


finite = st.floats(-5, 5, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=9, max_size=9), st.sampled_from(["physical", "printed"]),
       st.sampled_from(["printed", "standard"]))
def test_generated_auv_equals_hand_written(compiled, x, drag, csw):
    m = compiled["auv"]
    p = AUVParams(drag_sign=drag, sway_coriolis=csw).hot()              # the generated AUV reads it by name
    q3, v1, v2, u1, u2, uh1, uh2, qd1, qd2 = x
    q = (0.3, -0.2, q3)
    gen = m.vdot(q, (v1, v2), (u1, u2), p)
    ref = hand.reduced_rhs(q3, v1, v2, u1, u2, p)[3:]
    np.testing.assert_allclose(gen, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(m.feedback(q, (v1, v2), (uh1, uh2), p),
                               hand.feedback_linearization(v1, 0.0, v2, uh1, uh2, p), rtol=1e-12, atol=1e-12)
    qd = (qd1, qd2, v2)
    c, s = math.cos(q3), math.sin(q3)
    eta = (c * qd1 + s * qd2, -s * qd1 + c * qd2, v2)                  # eta = R^T q'
    np.testing.assert_allclose(m.lam(q, qd, (u1, u2), p)[0], hand.reaction_force(*eta, u2, p),
                               rtol=1e-12, atol=1e-11)


def test_generated_auv_closed_loop_equals_hand_written(compiled):
    m = compiled["auv"]
    p = AUVParams().hot()                     # the symbolic AUV reads its ten by name (no reciprocals)
    integ = ScipyIntegrator(rtol=1e-11, atol=1e-12)
    a = simulate(SymbolicPlant(m, p), GeometricController(model=m.bind(p)), CircleReference(), [0] * 5, 20.0,
                 integrator=integ)
    b = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 20.0, integrator=integ)
    print(f"generated vs hand-written AUV: |dq| {np.abs(a.q - b.q).max():.2e} |dlam| {np.abs(a.lam - b.lam).max():.2e}")
    assert np.abs(a.q - b.q).max() < 1e-10 and np.abs(a.lam - b.lam).max() < 1e-9


@pytest.mark.parametrize("name, params", [("unicycle", ()), ("knife_edge", {"g": 9.81, "alpha": 0.3})])
def test_same_controller_drives_other_systems(compiled, name, params):
    m = compiled[name]
    assert m.fits_unicycle
    res = simulate(SymbolicPlant(m, params), GeometricController(model=m.bind(params)), CircleReference(),
                   [0] * 5, 20.0)
    assert res.ok and res.e1_norm[-1] < 1e-6
    if name == "knife_edge":    # gravity pulls along x: the feedback must cancel it
        assert np.abs(res.ubar[:, 0]).max() > 1.0


def test_controller_rejects_systems_that_do_not_fit():
    red = reduce(rolling_disc())
    m = compile_model(red)
    assert not m.fits_unicycle
    params = {"r": 0.3, "m": 1, "I": 0.1, "J": 0.1}
    # 0.2: the law is refused where the components meet, when its loop is composed (before any run)
    with pytest.raises(ParameterError, match="not") as ei:
        compose(SymbolicPlant(m, params), GeometricController(model=m.bind(params)), CircleReference())
    assert "unicycle" in str(ei.value)
    with pytest.raises(ParameterError, match="not"):
        simulate(SymbolicPlant(m, params), GeometricController(model=m.bind(params)), CircleReference(), [0] * 6, 1.0)


def test_codegen_cache_reuses_the_file(compiled):
    red = reduce(unicycle())
    m1 = compile_model(red)
    mtime = os.stat(m1.path).st_mtime_ns
    m2 = compile_model(red)
    assert m1.path == m2.path and os.stat(m2.path).st_mtime_ns == mtime
    assert m1.path.parent == m2.path.parent == compiled["auv"].path.parent


def test_cli_derive(capsys):
    assert main(["derive", "auv", "--latex"]) == 0
    out = capsys.readouterr().out
    for key in ("% dA/dq (15)", "% G (16)", "% G^T C (21)", "% v' (20)", "% lambda", "% u (22)", "nonholonomic"):
        assert key in out
    assert "\\begin{matrix}" in out and "\\alpha_{3}" in out


def test_pretty_printing(auv_red):
    out = auv_red.pretty()
    assert "G (16):" in out and "α₁" in out and "λ =" in out


def test_derivations_are_seeded_and_leave_sympys_generator_as_it_was():
    """SymPy's factoring draws from sympy.core.random: a derivation runs under a fixed seed (the same path,
    and time, every run: `derive exact` hung in 3 of 27 runs before) and restores the generator after."""
    import sympy.core.random as sr
    from nhtrack.vehicles.symbolic.examples import EXAMPLES
    from nhtrack.vehicles.symbolic.reduction import reduce
    from nhtrack.vehicles.symbolic.simplify import deterministic
    sr.seed(123)
    state = sr.rng.getstate()
    first = reduce(EXAMPLES["unicycle"]()).pretty()
    assert sr.rng.getstate() == state                       # the caller's generator, untouched
    sr.seed(999)                                            # whatever the caller's state, the same result
    assert reduce(EXAMPLES["unicycle"]()).pretty() == first
    with deterministic():
        a = [sr.randint(0, 10**9) for _ in range(3)]
    with deterministic():
        assert [sr.randint(0, 10**9) for _ in range(3)] == a
