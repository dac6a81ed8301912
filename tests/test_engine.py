"""The compiled engine: same answers as the SciPy path, orders, batch = single runs, statuses."""
import numba
import numpy as np
import pytest

from nhtrack import (CircleReference, ConstrainedPlant, GeometricController, Gains, LemniscateReference,
                     PointReference, ReducedPlant, ScipyIntegrator, Status, TerminalHold, simulate)
from nhtrack.control.references import SplineReference
from nhtrack.errors import ParameterError
from nhtrack.params import AUVParams
from nhtrack.sim.fast import EngineOptions, run_arrays, simulate_batch, simulate_fast, warm_up

TIGHT = ScipyIntegrator(rtol=1e-12, atol=1e-14)


@pytest.fixture(scope="module", autouse=True)
def _compiled():
    warm_up()


def _spline():
    ts = np.linspace(-1, 25, 105)
    return SplineReference(ts, np.c_[4 * np.cos(0.4 * ts) + 0.3 * ts, 3 * np.sin(0.8 * ts)])


@pytest.mark.parametrize("plant", [ReducedPlant(), ConstrainedPlant()])
@pytest.mark.parametrize("ref", [CircleReference(), LemniscateReference(), _spline()])
def test_engine_matches_scipy_path(plant, ref):
    a = simulate_fast(plant, GeometricController(), ref, [0.5, -0.2, 0.3, 0, 0], 15.0, dt_out=0.05,
                      options=EngineOptions(rtol=1e-11, atol=1e-13))
    b = simulate(plant, GeometricController(), ref, [0.5, -0.2, 0.3, 0, 0], 15.0, dt_out=0.05, integrator=TIGHT)
    assert a.ok and b.ok
    assert np.abs(a.q - b.q).max() <= 1e-8
    assert np.abs(a.v - b.v).max() <= 1e-8
    # the diagnostics come from the same hot functions
    assert np.abs(a.uhat - b.uhat).max() <= 1e-6 and np.abs(a.lam - b.lam).max() <= 1e-6
    np.testing.assert_allclose(a.V, b.V, atol=1e-6)


def test_engine_terminal_hold_matches_scipy_path():
    ctrl = GeometricController(terminal=TerminalHold(tol=1e-3))
    a = simulate_fast(ReducedPlant(), ctrl, PointReference(), [0] * 5, 40.0, options=EngineOptions(rtol=1e-11, atol=1e-13))
    b = simulate(ReducedPlant(), ctrl, PointReference(), [0] * 5, 40.0, integrator=TIGHT)
    assert a.ok and (a.mode[-1], b.mode[-1]) == (1, 1)
    assert np.abs(a.q - b.q).max() <= 1e-8
    r = simulate_fast(ReducedPlant(), ctrl, PointReference(), [0] * 5, 40.0, options=EngineOptions(method="rk4"))
    assert r.ok and r.mode[-1] == 1 and np.abs(r.q - b.q).max() <= 1e-6


def _order(method, steps):
    ref = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                   integrator=TIGHT)
    errs = []
    for h in steps:
        if method == "rk4":
            opt = EngineOptions(method="rk4", h=h)
        else:
            opt = EngineOptions(rtol=h, atol=h * 1e-2)
        r = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                          options=opt)
        errs.append((np.abs(r.q - ref.q).max(), r.n_rhs))
    return np.array(errs)


def test_rk4_convergence_order_is_4():
    hs = np.array([0.02, 0.01, 0.005, 0.0025])
    e = _order("rk4", hs)[:, 0]
    slope = np.polyfit(np.log(hs), np.log(e), 1)[0]
    assert 3.8 < slope < 4.2, slope


def test_dp5_convergence_order_is_5():
    e = _order("dp5", [1e-5, 1e-6, 1e-7, 1e-8, 1e-9])
    # error against work: a 5th-order method has err ~ n_rhs^-5
    slope = np.polyfit(np.log(e[:, 1]), np.log(e[:, 0]), 1)[0]
    assert -5.8 < slope < -4.3, slope


def test_batch_equals_single_runs_bitwise_on_1_and_2_threads():
    rng = np.random.default_rng(7)
    N = 12
    x0 = np.zeros((N, 5))
    x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
    G = np.tile(Gains().to_array(), (N, 1)) * rng.uniform(0.8, 1.2, (N, 1))
    rel = rng.uniform(-0.3, 0.3, N)
    PP = np.array([AUVParams().perturbed({"D_u": r}).to_array() for r in rel])
    outs = []
    for nt in (1, 2):
        numba.set_num_threads(nt)
        outs.append(simulate_batch(x0, 10.0, gains=G, plant_params=PP, reference=CircleReference(), dt_out=0.1))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    a, b = outs
    assert np.array_equal(a.X, b.X) and np.array_equal(a.info, b.info)
    for i in (0, 5, 11):
        ctrl = GeometricController(Gains(k1=G[i, 0], k2=G[i, 4], k3=G[i, 5], k4=G[i, 6]))
        assert np.array_equal(ctrl.packed_gains, G[i])
        t, X, *_ = run_arrays(ReducedPlant(AUVParams().perturbed({"D_u": rel[i]})), ctrl, CircleReference(),
                              x0[i], 10.0, dt_out=0.1)
        assert np.array_equal(X, a.X[i])                    # a batch row is bitwise the single run
    r = a.run(3)
    assert r.ok and r.t.size == a.t.size and np.array_equal(r.q, a.X[3, :, :3])


def test_batch_statuses_never_raise():
    x0 = np.array([[0, 0, 0, 0, 0], [5, -5, 0, 0, 0], [0, 0, 0, 0, 0]], dtype=float)
    b = simulate_batch(x0, 10.0, reference=PointReference(), dt_out=0.1,
                       options=EngineOptions(max_steps=100000, bound=1e6))
    assert list(b.status) == [Status.OK, Status.SINGULAR, Status.OK]
    assert b.n_done[1] == 1 and np.all(np.isfinite(b.X[1, :1]))
    d = simulate_batch(np.zeros((2, 5)), 20.0, reference=CircleReference(), dt_out=0.1,
                       options=EngineOptions(bound=3.0))
    assert np.all(d.status == Status.DIVERGED) and np.all((d.t_stop > 0) & (d.t_stop < 20))
    m = simulate_batch(np.zeros((1, 5)), 20.0, reference=CircleReference(), options=EngineOptions(max_steps=10))
    assert m.status[0] == Status.MAX_STEPS


def test_divergence_detected_single_run():
    r = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 20.0,
                      options=EngineOptions(bound=3.0, method="rk4"))
    assert r.status == Status.DIVERGED and "diverged" in r.message and 0 < r.t_stop < 20


def test_engine_input_validation():
    with pytest.raises(ParameterError, match="method"):
        EngineOptions(method="euler")
    with pytest.raises(ParameterError, match="gains must have 7 columns"):
        simulate_batch(np.zeros((2, 5)), 1.0, gains=np.zeros((2, 3)), reference=CircleReference())
    with pytest.raises(ParameterError, match="rows"):
        simulate_batch(np.zeros((2, 5)), 1.0, gains=np.ones((3, 7)), reference=CircleReference())
    with pytest.raises(ParameterError, match="point reference"):
        simulate_batch(np.zeros((2, 5)), 1.0, terminal_tol=1e-3, reference=CircleReference())
    from nhtrack.control.references import CallableReference
    with pytest.raises(ParameterError, match="compiled engine takes"):
        simulate_fast(ReducedPlant(), GeometricController(), CallableReference(lambda t: [[0, 0]] * 4), [0] * 5, 1.0)


def test_batch_metrics_match_the_single_run_series():
    from nhtrack.analysis.metrics import settling_time
    rng = np.random.default_rng(3)
    N = 6
    x0 = np.zeros((N, 5))
    x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
    x0[0, 2] = np.pi / 4 + np.pi - 1e-3              # starts near theta = pi
    b = simulate_batch(x0, 20.0, reference=CircleReference(), dt_out=0.05)
    m = b.metrics(t_transient=10.0, tol=1e-3)
    assert m["converged"].all() and m["visited_pi"][0]
    for i in range(N):
        r = b.run(i)
        e = r.e1_norm
        assert m["final_e1"][i] == pytest.approx(e[-1], rel=1e-12)
        assert m["rms_e1"][i] == pytest.approx(np.sqrt(np.mean(e[r.t >= 10.0] ** 2)), rel=1e-12)
        assert m["max_u1"][i] == pytest.approx(r.u[:, 0].max(), rel=1e-12)
        assert m["settling_time"][i] == pytest.approx(settling_time(r.t, e, 1e-3))
        assert m["visited_pi"][i] == bool((np.abs(r.theta) > np.pi - 0.1).any())
    bad = simulate_batch(np.zeros((1, 5)), 20.0, reference=CircleReference(), options=EngineOptions(bound=3.0))
    mb = bad.metrics()
    assert not mb["converged"][0] and mb["status"][0] == Status.DIVERGED
