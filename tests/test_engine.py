"""The compiled engine: same answers as the SciPy path, orders, batch = single runs, statuses."""
import numba
import numpy as np
import pytest

from nhtrack import (AUVParams, CallableReference, CircleReference, ConstrainedPlant, EngineOptions, Gains,
                     GeometricController, LemniscateReference, PointReference, ReducedPlant, ScipyIntegrator,
                     SplineReference, Status, TerminalHold, compose, simulate, simulate_batch, simulate_fast)
from nhtrack.errors import ParameterError
from nhtrack.solvers.compiled import run_compiled
from nhtrack.solvers.grid import output_grid
from tests.support import slow

TIGHT = ScipyIntegrator(rtol=1e-12, atol=1e-14)


def _spline():
    ts = np.linspace(-1, 25, 105)
    return SplineReference(ts, np.c_[4 * np.cos(0.4 * ts) + 0.3 * ts, 3 * np.sin(0.8 * ts)])


#: each pair compiles one loop (12-17 s cold): every plant and every reference kind once by default
PAIRS = [(ReducedPlant(), CircleReference()), (ConstrainedPlant(), LemniscateReference()), (ReducedPlant(), _spline()),
         slow(ConstrainedPlant(), CircleReference()), slow(ReducedPlant(), LemniscateReference()),
         slow(ConstrainedPlant(), _spline())]


@pytest.mark.parametrize("plant, ref", PAIRS, ids=lambda x: x.name)
def test_engine_matches_scipy_path(plant, ref):
    a = simulate_fast(plant, GeometricController(), ref, [0.5, -0.2, 0.3, 0, 0], 15.0, dt_out=0.05,
                      options=EngineOptions(rtol=1e-11, atol=1e-13))
    b = simulate(plant, GeometricController(), ref, [0.5, -0.2, 0.3, 0, 0], 15.0, dt_out=0.05, integrator=TIGHT)
    assert a.ok and b.ok
    print(f"{plant.name}/{ref.name}: |dq| {np.abs(a.q - b.q).max():.2e} |dv| {np.abs(a.v - b.v).max():.2e} "
          f"|duhat| {np.abs(a.uhat - b.uhat).max():.2e} |dlam| {np.abs(a.lam - b.lam).max():.2e}")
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
    print(f"dp5 vs SciPy: |dq| {np.abs(a.q - b.q).max():.2e}")
    assert np.abs(a.q - b.q).max() <= 1e-8
    # RK4 locates the event on its cubic Hermite dense output
    r = simulate_fast(ReducedPlant(), ctrl, PointReference(), [0] * 5, 40.0, options=EngineOptions(method="rk4"))
    print(f"rk4 vs SciPy: |dq| {np.abs(r.q - b.q).max():.2e}")
    assert r.ok and r.mode[-1] == 1 and np.abs(r.q - b.q).max() <= 1e-6


def _order(method, steps):
    ref = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                   integrator=TIGHT)
    errs = []
    for h in steps:
        if method == "rk4":
            opt = EngineOptions(method="rk4", h=h)
        else:
            opt = EngineOptions(method, rtol=h, atol=h * 1e-2)
        r = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 4.0, dt_out=0.5,
                          options=opt)
        errs.append((np.abs(r.q - ref.q).max(), r.n_rhs))
    return np.array(errs)


def test_rk4_convergence_order_is_4():
    hs = np.array([0.02, 0.01, 0.005, 0.0025])
    e = _order("rk4", hs)[:, 0]
    slope = np.polyfit(np.log(hs), np.log(e), 1)[0]
    print(f"rk4 errors {e}, slope {slope:.3f}")
    assert 3.8 < slope < 4.2, slope


def test_dp5_convergence_order_is_5():
    e = _order("dp5", [1e-5, 1e-6, 1e-7, 1e-8, 1e-9])
    # error against work: a 5th-order method has err ~ n_rhs^-5
    slope = np.polyfit(np.log(e[:, 1]), np.log(e[:, 0]), 1)[0]
    print(f"dp5 errors {e[:, 0]}, n_rhs {e[:, 1]}, slope {slope:.3f}")
    assert -5.8 < slope < -4.3, slope


def test_batch_equals_single_runs_bitwise_on_1_and_2_threads():
    rng = np.random.default_rng(7)
    N = 12
    x0 = np.zeros((N, 5))
    x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
    scale = rng.uniform(0.8, 1.2, N)                  # every gain of run i scaled by scale[i]
    gains = [Gains(k1=1.0 * s, k2=5.0 * s, k3=25.0 * s, k4=10.0 * s) for s in scale]
    rel = rng.uniform(-0.3, 0.3, N)
    plants = [ReducedPlant(AUVParams().perturbed({"D_u": r})) for r in rel]
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    rows = [loop.args_for(plant=p, controller=GeometricController(g)) for p, g in zip(plants, gains)]
    A = loop.records(rows)
    outs = []
    for nt in (1, 2):
        numba.set_num_threads(nt)
        outs.append(simulate_batch(loop, x0, 10.0, args=A, dt_out=0.1))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    a, b = outs
    assert np.array_equal(a.X, b.X) and np.array_equal(a.info, b.info)
    grid = output_grid(10.0, 0.1)
    for i in (0, 5, 11):
        ctrl = GeometricController(gains[i])
        assert tuple(A["controller"]["gains"][i].tolist()) == ctrl.hot_params().gains     # the run's gains
        assert A["plant"]["d_u"][i] == plants[i].hot_params().d_u
        single = run_compiled(loop, x0[i], grid, EngineOptions(), a=rows[i])
        assert np.array_equal(single.x, a.X[i])             # a batch row is bitwise the single run
        own = simulate_fast(plants[i], ctrl, CircleReference(), x0[i], 10.0, dt_out=0.1)
        assert np.array_equal(own.x, a.X[i])                # ... and the run of its own components
    r = a.run(3)
    assert r.ok and r.t.size == a.t.size and np.array_equal(r.q, a.X[3, :, :3])
    # batches of SERIAL_RUNS (4) or fewer run one by one on the single-run kernel: bitwise the parallel batch
    parts = [simulate_batch(loop, x0[j:j + 4], 10.0, args=A[j:j + 4], dt_out=0.1) for j in range(0, N, 4)]
    assert np.array_equal(np.concatenate([p.X for p in parts]), a.X)
    assert np.array_equal(np.concatenate([p.info for p in parts]), a.info)
    whole, pieces = a.metrics(), [p.metrics() for p in parts]
    for key, col in whole.items():
        assert np.array_equal(np.concatenate([m[key] for m in pieces]), col, equal_nan=col.dtype.kind == "f"), key


def test_batch_statuses_never_raise():
    x0 = np.array([[0, 0, 0, 0, 0], [5, -5, 0, 0, 0], [0, 0, 0, 0, 0]], dtype=float)
    point = compose(ReducedPlant(), GeometricController(), PointReference())
    b = simulate_batch(point, x0, 10.0, dt_out=0.1, options=EngineOptions(max_steps=100000, bound=1e6))
    assert list(b.status) == [Status.OK, Status.SINGULAR, Status.OK]
    assert b.n_done[1] == 1 and np.all(np.isfinite(b.X[1, :1]))
    circle = compose(ReducedPlant(), GeometricController(), CircleReference())
    d = simulate_batch(circle, np.zeros((2, 5)), 20.0, dt_out=0.1, options=EngineOptions(bound=3.0))
    assert np.all(d.status == Status.DIVERGED) and np.all((d.t_stop > 0) & (d.t_stop < 20))
    m = simulate_batch(circle, np.zeros((1, 5)), 20.0, options=EngineOptions(max_steps=10))
    assert m.status[0] == Status.MAX_STEPS


def test_divergence_detected_single_run():
    r = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 20.0,
                      options=EngineOptions(bound=3.0, method="rk4"))
    assert r.status == Status.DIVERGED and "diverged" in r.message and 0 < r.t_stop < 20


def test_engine_input_validation():
    with pytest.raises(ParameterError, match="method"):
        EngineOptions(method="euler")
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    # per-run parameters that are not the loop's records (the old packed gains of the wrong width)
    with pytest.raises(ParameterError, match="args must be loop.records"):
        simulate_batch(loop, np.zeros((2, 5)), 1.0, args=np.zeros((2, 3)))
    with pytest.raises(ParameterError, match="must be a ReducedPlant"):
        loop.args_for(plant=ConstrainedPlant())
    with pytest.raises(ParameterError, match="rows"):
        simulate_batch(loop, np.zeros((2, 5)), 1.0, args=loop.records(n=3))
    with pytest.raises(ParameterError, match="constant reference"):
        compose(ReducedPlant(), GeometricController(terminal=TerminalHold(tol=1e-3)), CircleReference())
    with pytest.raises(ParameterError, match="compiled engine cannot run"):
        simulate_fast(ReducedPlant(), GeometricController(), CallableReference(lambda t: [[0, 0]] * 4), [0] * 5, 1.0)


def test_batch_metrics_match_the_single_run_series():
    from nhtrack.metrics import settling_time
    rng = np.random.default_rng(3)
    N = 6
    x0 = np.zeros((N, 5))
    x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
    x0[0, 2] = np.pi / 4 + np.pi - 1e-3              # starts near theta = pi
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    b = simulate_batch(loop, x0, 20.0, dt_out=0.05)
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
    bad = simulate_batch(loop, np.zeros((1, 5)), 20.0, options=EngineOptions(bound=3.0))
    mb = bad.metrics()
    assert not mb["converged"][0] and mb["status"][0] == Status.DIVERGED
