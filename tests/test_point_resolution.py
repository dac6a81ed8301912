"""The paper's first scenario at the CLI's tolerances: the law as printed has no value at its target, so a run
ends, status REACHED, where the target is reached to the solver's resolution (nhtrack.loop.hot.loop_resolved),
on every path, in seconds, instead of grinding to MAX_STEPS."""
import math
import time

import numpy as np
import pytest

from nhtrack import (CircleReference, DAEPlant, EngineOptions, GeometricController, IdasIntegrator, PointReference,
                     ReducedPlant, ScipyIntegrator, TerminalHold, compose, simulate, simulate_batch)
from nhtrack.loop.hot import EPS
from nhtrack.status import RESOLUTION, Status
from tests.support import main_capped, slow

TARGET = (5.0, -5.0)


def bound(atol, family="explicit"):
    """The resolution |e1| of the paper's point: c eps max(1, |y_r|) / atol."""
    return RESOLUTION[family] * EPS * max(1.0, *map(abs, TARGET)) / atol


# dop853 compiles a kernel of its own (20-30 s cold): with -m slow; dp5 shares the file's loop
@pytest.mark.parametrize("integrator", [ScipyIntegrator(), slow(EngineOptions(method="dop853", rtol=1e-9, atol=1e-12)),
                                        EngineOptions(method="dp5", rtol=1e-9, atol=1e-12)],
                         ids=["scipy", "engine dop853", "engine dp5"])
def test_the_point_ends_reached_at_the_resolution(integrator):
    res = simulate(ReducedPlant(), GeometricController(), PointReference(TARGET), [0] * 5, 20.0, integrator=integrator)
    assert res.status == Status.REACHED and res.ok and res.tracking().converged
    e = res.e1_norm
    # it stops at the first step below the bound: the last sample (at most one output interval before the
    # stop) is above it, and within a factor e^(k1 dt) of it, as |e1| decays at rate k1 = 1
    assert bound(1e-12) < e[-1] < bound(1e-12) * math.exp(0.011)
    assert 13.5 < res.t_stop < 15.0 and res.n_steps < 3000
    assert "--terminal hold" in res.message and "resolution" in res.message


def test_looser_tolerances_go_closer_and_the_reproduction_is_unchanged():
    """atol 1e-9 (nhtrack reproduce's) resolves 1000 times closer: the 20 s run ends at its horizon."""
    res = simulate(ReducedPlant(), GeometricController(), PointReference(TARGET), [0] * 5, 20.0,
                   integrator=ScipyIntegrator(rtol=1e-10, atol=1e-9))
    assert res.status == Status.OK and res.e1_norm[-1] > bound(1e-9)
    longer = simulate(ReducedPlant(), GeometricController(), PointReference(TARGET), [0] * 5, 40.0,
                      integrator=ScipyIntegrator(rtol=1e-10, atol=1e-9))
    assert longer.status == Status.REACHED and bound(1e-9) < longer.e1_norm[-1] < 1.02 * bound(1e-9)


def test_idas_ends_reached_at_its_own_resolution():
    res = simulate(DAEPlant(), GeometricController(), PointReference(TARGET), [0] * 5, 20.0,
                   integrator=IdasIntegrator(rtol=1e-9, atol=1e-12))
    assert res.status == Status.REACHED and res.ok
    assert 0.98 * bound(1e-12, "implicit") < res.e1_norm[-1] <= bound(1e-12, "implicit")     # the first sample below


def test_a_batch_is_the_single_runs_bitwise_and_counts_reached_as_converged():
    loop = compose(ReducedPlant(), GeometricController(), PointReference(TARGET))
    x0 = np.array([[0, 0, 0, 0, 0], [1, 1, 0.5, 0, 0], [4, -4, 0, 0, 0]], dtype=float)
    opts = EngineOptions(method="dop853", rtol=1e-9, atol=1e-12)
    batch = simulate_batch(loop, x0, 30.0, options=opts)
    assert list(batch.status) == [Status.REACHED] * 3
    for i in range(3):
        single = simulate(ReducedPlant(), GeometricController(), PointReference(TARGET), x0[i], 30.0, integrator=opts)
        run = batch.run(i)
        assert np.array_equal(run.x, single.x) and run.t_stop == single.t_stop
    assert np.all(batch.metrics(10.0, 1e-3)["converged"] == 1.0)


@pytest.mark.parametrize("case", ["hold", "circle"])
def test_no_stop_where_the_law_has_a_value(case):
    """The hold keeps the law defined at the point, and a moving reference never makes w vanish."""
    ctrl = GeometricController(terminal=TerminalHold(tol=1e-3)) if case == "hold" else GeometricController()
    ref = PointReference(TARGET) if case == "hold" else CircleReference()
    loop = compose(ReducedPlant(), ctrl, ref)
    assert not loop.resolves
    res = simulate(ReducedPlant(), ctrl, ref, [0] * 5, 30.0)
    assert res.status == Status.OK


@pytest.mark.parametrize("case", ["fast pass", "atol 1e-20", "Radau", "rk4"])
def test_no_false_arrival(case):
    """A pass through the target at 1 m/s is no arrival (the law meets w = 0 and the solver gives up); an
    absurd atol does not stop a run metres away; Radau (not measured) and a fixed step have no stop."""
    x0, integ, t = [0] * 5, None, 20.0
    if case == "fast pass":
        x0, t = (5 - 0.1 / math.sqrt(2), -5 + 0.1 / math.sqrt(2), -math.pi / 4, 1.0, 0.0), 5.0
        integ = ScipyIntegrator(max_steps=3000)
    elif case == "atol 1e-20":
        integ = ScipyIntegrator(atol=1e-20, max_steps=2000)
    elif case == "Radau":
        integ = ScipyIntegrator("Radau", max_steps=300)
    else:
        integ = EngineOptions(method="rk4", h=0.01)
    res = simulate(ReducedPlant(), GeometricController(), PointReference(TARGET), x0, t, integrator=integ)
    assert res.status != Status.REACHED, (res.status, res.t_stop, res.e1_norm[-1])


def test_a_run_reached_before_the_window_has_its_last_error_there():
    """rms_e1 and max_e1 over t >= t_transient of a run that ended REACHED before it: its last |e1| (it stays
    within the resolution), the same on the engine's kernel and in SimResult.metrics."""
    opts = EngineOptions(method="dop853", rtol=1e-9, atol=1e-12)
    res = simulate(ReducedPlant(), GeometricController(), PointReference(TARGET), [0] * 5, 30.0, integrator=opts)
    m = res.metrics(t_transient=20.0, tol=1e-3)
    assert res.t_stop < 20.0 and m["rms_e1"] == m["max_e1"] == m["final_e1"] == res.e1_norm[-1]
    batch = simulate_batch(compose(ReducedPlant(), GeometricController(), PointReference(TARGET)),
                           np.zeros((1, 5)), 30.0, options=opts)
    k = batch.metrics(20.0, 1e-3)
    assert k["rms_e1"][0] == m["rms_e1"] and k["converged"][0] == 1.0 and bool(batch.ok[0])


def test_the_cli_scenario_answers_in_seconds_and_says_why():
    t0 = time.perf_counter()
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        rc, out, err = main_capped(["simulate", "--scenario", "point", "--terminal", "none", "--t-final", "20",
                                    "--out", f"{d}/p.csv", "--no-progress"])
        sidecar = open(f"{d}/p.csv.toml").read()
    assert rc == 0 and time.perf_counter() - t0 < 30, err
    assert "REACHED" in err and "--terminal hold" in err and "tracking converged" in err
    assert 'status = "REACHED"' in sidecar
