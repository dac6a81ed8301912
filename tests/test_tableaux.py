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
                                                       ("dop853", 8, [1e-6, 1e-7, 1e-8, 1e-9, 1e-10]),
                                                       # tsit5 runs steeper than 5 at loose tolerances (6.1 over
                                                       # 1e-5..1e-9, 4.6 over 1e-7..1e-11): fit the whole range
                                                       ("tsit5", 5, [1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10]),
                                                       # vern7 too: 8.0-8.5 over 1e-8..1e-11 (9.6 at 1e-5..1e-7)
                                                       ("vern7", 7, [1e-8, 1e-9, 1e-10, 1e-11])])
def test_adaptive_methods_show_their_order(method, order, tolerances):
    """Error against work: a p-th order method has err ~ n_rhs^-p (within -0.8 and +0.7; vern7 +1.6)."""
    e = _errors(method, tolerances)
    slope = np.polyfit(np.log(e[:, 1]), np.log(e[:, 0]), 1)[0]
    steeper = 1.6 if method == "vern7" else 0.8
    assert -(order + steeper) < slope < -(order - 0.7), (slope, e)


@pytest.mark.parametrize("method, scipy_name", [("dp5", "RK45"), ("dop853", "DOP853")])
def test_the_adaptive_methods_are_scipys(method, scipy_name):
    """Same tableau, same error norm, same step-size rule: the engine takes SciPy's steps."""
    args = (ReducedPlant(), GeometricController(), CircleReference(), [0.3, -0.2, 0.1, 0, 0], 10.0)
    a = simulate(*args, dt_out=0.1, integrator=EngineOptions(method, rtol=1e-8, atol=1e-10))
    b = simulate(*args, dt_out=0.1, integrator=ScipyIntegrator(scipy_name, rtol=1e-8, atol=1e-10))
    assert abs(a.n_steps - b.n_steps) <= 2, (a.n_steps, b.n_steps)
    assert np.abs(a.q - b.q).max() < 1e-9


# -- a tableau checks itself ----------------------------------------------------------------------------
from nhtrack.errors import ParameterError                                          # noqa: E402
from nhtrack.solvers.tableaux import (CHECK_TOL, Tableau, _hermite_dense, order_residual,  # noqa: E402
                                      rooted_trees)

KUTTA3_B = np.array([1 / 6, 2 / 3, 1 / 6])


def kutta3(**change):
    """Kutta's third-order method, fixed step, with the cubic Hermite dense output."""
    kw = dict(name="kutta3", order=3, C=np.array([0.0, 0.5, 1.0]),
              A=np.array([[0.0, 0, 0], [0.5, 0, 0], [-1.0, 2.0, 0]]), B=KUTTA3_B, P=_hermite_dense(KUTTA3_B))
    kw.update(change)
    return Tableau(**kw)


def test_the_rooted_trees_are_butchers():
    assert [len(rooted_trees(n)) for n in range(1, 9)] == [1, 1, 2, 4, 9, 20, 48, 115]


@pytest.mark.parametrize("name", sorted(TABLEAUX))
def test_each_shipped_tableau_meets_its_order_and_misses_the_next(name):
    tab = TABLEAUX[name]
    A = np.zeros((tab.stages, tab.stages))
    A[:, :min(tab.stages, tab.A.shape[1])] = tab.A[:, :tab.stages]
    assert max(order_residual(A, tab.B, n) for n in range(1, tab.order + 1)) < 1e-13
    assert order_residual(A, tab.B, tab.order + 1) > 1e-3


@pytest.mark.parametrize("change, says", [
    (dict(B=np.array([1 / 6, 2 / 3, 1 / 5])), "order condition of order 1"),
    (dict(B=np.array([1 / 4, 1 / 2, 1 / 4])), "order condition of order 3"),
    (dict(C=np.array([0.0, 0.5, 0.9])), "the rows of A must sum to C"),
    (dict(A=np.array([[0.0, 0, 1.0], [0.5, 0, 0], [-1.0, 2.0, 0]]), C=np.array([1.0, 0.5, 1.0])),
     "strictly lower triangular"),
    (dict(order=4), "order condition of order 4"),
    (dict(P=_hermite_dense(KUTTA3_B)[:, ::-1]), "dense output"),
    (dict(E=np.array([0.1, 0.0, 0.0, 0.0]), error_order=2), "must sum to 0"),
    (dict(B=np.array([1 / 6, np.nan, 1 / 6])), "finite"),
])
def test_a_tableau_refuses_inconsistent_numbers_in_one_line(change, says):
    with pytest.raises(ParameterError) as e:
        kutta3(**change)
    assert says in str(e.value) and "\n" not in str(e.value) and "kutta3" in str(e.value)
    assert CHECK_TOL == 1e-12


def test_a_users_tableau_runs_on_the_engine_at_its_order():
    """EngineOptions(method=Tableau): Kutta's third order, fixed step; the error falls 8x per halving (8.5
    measured)."""
    tab = kutta3()
    with pytest.raises(ParameterError, match="a Tableau"):
        EngineOptions(method="kutta3")
    ref = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                   integrator=REF)
    errs = []
    for h in (0.01, 0.005):                        # asymptotic there: 8.5 (13.9 and 11.6 at 0.04 and 0.02)
        r = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                     integrator=EngineOptions(method=tab, h=h))
        assert r.ok and r.meta["engine"] == "numba kutta3"
        errs.append(np.abs(r.q - ref.q).max())
    assert 6.5 < errs[0] / errs[1] < 9.5, errs


def _all_stages(tab):
    """The tableau's stages, K_S = f(t + h, y_new) (the weights B) and the extra stages, as one A."""
    S, X = tab.stages, tab.n_extra
    A = np.zeros((S + 1 + X, S + 1 + X))
    A[:S, :S] = tab.A[:, :S]
    A[S, :S] = tab.B
    if X:
        A[S + 1:, :tab.A_X.shape[1]] = tab.A_X
    return A


@pytest.mark.parametrize("name, embedded, dense", [("tsit5", 4, 4), ("vern7", 6, 7)])
def test_embedded_method_and_dense_output_have_their_orders(name, embedded, dense):
    """The embedded weights b - E are of their order and not the next; the dense output b(theta) meets the
    conditions theta^|t| / gamma(t) of its order at every theta (over every stage, K_S and the extra ones)."""
    from nhtrack.solvers.tableaux import _density, _weights
    tab = TABLEAUX[name]
    A = _all_stages(tab)
    nk = A.shape[0]
    bhat = np.r_[tab.B, np.zeros(nk - tab.stages)] - np.r_[tab.E, np.zeros(nk - tab.E.size)]
    assert max(order_residual(A, bhat, n) for n in range(1, embedded + 1)) < 1e-13
    assert order_residual(A, bhat, embedded + 1) > 1e-3
    worst = 0.0
    for th in np.linspace(0.05, 1.0, 20):
        bt = tab.P @ th ** np.arange(1, tab.P.shape[1] + 1)
        for n in range(1, dense + 1):
            for t in rooted_trees(n):
                worst = max(worst, abs(bt @ _weights(t, A) - th ** n / _density(t)) * _density(t))
    assert worst < 2e-12                         # (vern7: 8.4e-13, gamma up to 5040 scales it)



@pytest.mark.parametrize("change, says", [
    (dict(name=3), "name must be a non-empty string"),
    (dict(order=True), "order must be a whole number"),
    (dict(E=np.array([np.nan] * 4), error_order=2), "finite"),
    (dict(E=np.array([0.1, -0.1, 0.0, 0.0]), E3=np.array([1.0, 2.0]), error_order=2), "E3 must weigh what E weighs"),
    (dict(E=np.array([0.1, -0.1, 0.0, 0.0]), error_order=1.0), "whole error_order"),
    (dict(A=[[0.0, "a"], [1.0]]), "A must be an array of numbers"),
])
def test_a_tableau_refuses_bad_fields_in_one_line(change, says):
    with pytest.raises(ParameterError) as e:
        kutta3(**change)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_a_tableaus_numbers_are_read_only_once_checked():
    with pytest.raises(ValueError):
        TABLEAUX["vern7"].B[0] = 1.0
