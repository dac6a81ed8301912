"""The methods as data: their tableaux satisfy the order conditions, and the one stepper shows each order."""
import numpy as np
import pytest

from nhtrack import CircleReference, EngineOptions, GeometricController, ReducedPlant, ScipyIntegrator, simulate
from nhtrack.solvers.tableaux import TABLEAUX

REF = ScipyIntegrator(rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("name", sorted(TABLEAUX))
def test_order_conditions(name):
    tab = TABLEAUX[name]
    A, b, c = np.zeros((tab.stages, tab.stages)), tab.B, tab.C
    A[:, :tab.A.shape[1]] = tab.A
    assert np.allclose(A.sum(axis=1), c, atol=1e-14)                 # row sums = nodes
    conds = [(b.sum(), 1.0), (b @ c, 1 / 2), (b @ c**2, 1 / 3), (b @ (A @ c), 1 / 6), (b @ c**3, 1 / 4),
             (b @ (c * (A @ c)), 1 / 8), (b @ (A @ c**2), 1 / 12), (b @ (A @ (A @ c)), 1 / 24)]
    for got, want in conds[:8 if tab.order >= 4 else 4]:
        assert got == pytest.approx(want, abs=1e-13)


@pytest.mark.parametrize("name", sorted(TABLEAUX))
def test_dense_output_ends_at_the_step_and_starts_with_f0(name):
    """y(t + h) from the dense polynomial is y_new; its slope at x = 0 is f(t, y)."""
    k = TABLEAUX[name].constants()
    P, B = k["TAB_P"], np.r_[k["TAB_B"], np.zeros(k["NK"] - k["STAGES"])]
    assert np.abs(P.sum(axis=1) - B).max() < 1e-12
    assert P[0, 0] == pytest.approx(1.0, abs=1e-12) and np.abs(P[1:, 0]).max() < 1e-12


def _errors(method, settings):
    ref = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                   integrator=REF)
    out = []
    for s in settings:
        opt = EngineOptions(method="rk4", h=s) if method == "rk4" else EngineOptions(method, rtol=s, atol=s * 1e-2)
        r = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                     integrator=opt)
        assert r.ok
        out.append((np.abs(r.q - ref.q).max(), r.n_rhs))
    return np.array(out)


def test_rk4_convergence_order_is_4():
    hs = np.array([0.02, 0.01, 0.005, 0.0025])
    slope = np.polyfit(np.log(hs), np.log(_errors("rk4", hs)[:, 0]), 1)[0]
    assert 3.8 < slope < 4.2, slope


@pytest.mark.parametrize("method, order, tolerances", [("dp5", 5, [1e-5, 1e-6, 1e-7, 1e-8, 1e-9]),
                                                       ("dop853", 8, [1e-6, 1e-7, 1e-8, 1e-9, 1e-10])])
def test_adaptive_methods_show_their_order(method, order, tolerances):
    """Error against work: a p-th order method has err ~ n_rhs^-p."""
    e = _errors(method, tolerances)
    slope = np.polyfit(np.log(e[:, 1]), np.log(e[:, 0]), 1)[0]
    assert -(order + 0.8) < slope < -(order - 0.7), (slope, e)


@pytest.mark.parametrize("method, scipy_name", [("dp5", "RK45"), ("dop853", "DOP853")])
def test_the_adaptive_methods_are_scipys(method, scipy_name):
    """Same tableau, same error norm, same step-size rule: the engine takes SciPy's steps."""
    args = (ReducedPlant(), GeometricController(), CircleReference(), [0.3, -0.2, 0.1, 0, 0], 10.0)
    a = simulate(*args, dt_out=0.1, integrator=EngineOptions(method, rtol=1e-8, atol=1e-10))
    b = simulate(*args, dt_out=0.1, integrator=ScipyIntegrator(scipy_name, rtol=1e-8, atol=1e-10))
    assert abs(a.n_steps - b.n_steps) <= 2, (a.n_steps, b.n_steps)
    assert np.abs(a.q - b.q).max() < 1e-9
