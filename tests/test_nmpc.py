"""NMPC (CasADi Opti + IPOPT): limits at every sample, its prediction, determinism, the paths that refuse it.

Measured when written: circle from rest, 20 s, 200 solves of 2.5-12 ms (mean), real-time factor 8-40;
final |e1| 7.5e-8 m on the circle and 9.8e-4 m at the point (5, -5) after 20 s (it converges slowly there).
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nhtrack import (CircleReference, DAEPlant, EngineOptions, LemniscateReference, ParameterError, PointReference,
                     ReducedPlant, simulate)
from nhtrack.control.nmpc import NMPCController
from nhtrack.vehicles.auv.plants import AUVModel
from nhtrack.registry import CONTROLLERS

from tests.support import one_line

casadi = pytest.importorskip("casadi")
CIRCLE = CircleReference()


def test_nmpc_respects_its_limits_at_every_sample():
    ctrl = NMPCController(CIRCLE, u_max=25.0, delta_max=np.pi / 2)
    res = simulate(ReducedPlant(), ctrl, CIRCLE, [0, 0, 0, 0, 0], 12.0, dt_out=0.02)
    assert res.ok and res.nmpc_ok.min() == 1.0
    assert np.all(res.u1 <= 25.0 * (1 + 1e-12)) and np.all(np.abs(res.u2) <= np.pi / 2 + 1e-12)
    assert res.u1.max() > 24.9                              # the limit is active
    assert res.e1_norm[-1] < 0.05 * res.e1_norm[0]


def test_nmpc_tracks_the_circle_and_the_point_and_reports_its_solves():
    for ref, tol in ((CIRCLE, 1e-5), (PointReference(), 2e-3)):
        ctrl = NMPCController(ref)
        res = simulate(ReducedPlant(), ctrl, ref, [0, 0, 0, 0, 0], 20.0, dt_out=0.05)
        timing = ctrl.timing(res)
        assert res.ok and res.e1_norm[-1] < tol, (ref.name, res.e1_norm[-1])
        assert timing["solves"] == 200 and timing["mean_ms"] > 0 and timing["real_time_factor"] > 0
        assert len(res.events) == 200                            # one sampling event per 0.1 s


def test_the_prediction_is_the_plant_under_the_held_input():
    ctrl = NMPCController(CIRCLE)
    step = ctrl._rk4(casadi, ctrl._dynamics(casadi))
    plant, p = ReducedPlant(), ReducedPlant().hot_params()
    x0, u = np.array([1.0, 0.5, 0.3, 2.0, 0.2]), (10.0, 3.0)
    exact = solve_ivp(lambda t, x: plant.hot_rhs(t, list(x), u, p), (0, 0.1), x0, rtol=1e-12, atol=1e-12).y[:, -1]
    assert np.abs(np.array(step(x0, u)).ravel() - exact).max() < 1e-4       # measured 3.5e-5 (RK4, h = 0.02 s)


def test_a_run_is_repeatable_the_warm_start_restarts_with_each_run():
    ctrl = NMPCController(LemniscateReference())
    a = simulate(ReducedPlant(), ctrl, LemniscateReference(), [0, 0, 0, 0, 0], 2.0, dt_out=0.05)
    b = simulate(ReducedPlant(), ctrl, LemniscateReference(), [0, 0, 0, 0, 0], 2.0, dt_out=0.05)
    assert np.array_equal(a.x, b.x)


@pytest.mark.parametrize("make, text", [
    (lambda: NMPCController(), "needs the reference it tracks"),
    (lambda: NMPCController(CIRCLE, horizon=0), "NMPCController.horizon must be an integer in [1, 500]"),
    (lambda: NMPCController(CIRCLE, horizon=2.5), "NMPCController.horizon"),
    (lambda: NMPCController(CIRCLE, sample_time=-0.1), "NMPCController.sample_time must be > 0"),
    (lambda: NMPCController(CIRCLE, u_max=0.0), "NMPCController.u_max must be > 0"),
    (lambda: NMPCController(CIRCLE, delta_max=2.0), "NMPCController.delta_max must be in (0, pi/2]"),
    (lambda: NMPCController(CIRCLE, w_u=float("nan")), "NMPCController.w_u"),
    (lambda: NMPCController(CIRCLE, model=3), "NMPCController.model must be"),
    (lambda: simulate(ReducedPlant(), NMPCController(CIRCLE), PointReference(), [0] * 5, 1.0),
     "plans against another reference than the loop's (CircleReference("),
    (lambda: simulate(ReducedPlant(), NMPCController(CIRCLE), CIRCLE, [0] * 5, 1.0, integrator=EngineOptions()),
     "cannot run controller 'nmpc'"),
    (lambda: simulate(DAEPlant(), NMPCController(CIRCLE), CIRCLE, [0] * 5, 1.0), "cannot run controller 'nmpc'"),
    (lambda: CONTROLLERS.create("nmpc"), "pass reference="),
    (lambda: NMPCController(CIRCLE, sample_time=1e-9), "NMPCController.sample_time must be in [0.001, 10] s"),
    (lambda: NMPCController(CIRCLE, horizon=10 ** 6), "NMPCController.horizon must be an integer in [1, 500]"),
    (lambda: NMPCController(CIRCLE).timing("x"), "NMPCController.timing needs the result of a run"),
])
def test_bad_nmpc_input_is_one_clear_line(make, text):
    with pytest.raises(ParameterError) as e:
        make()
    assert text in one_line(e)


def test_registry_builds_nmpc_with_the_reference():
    ctrl = CONTROLLERS.create("nmpc", reference=CIRCLE)
    assert isinstance(ctrl, NMPCController) and ctrl.preview == CIRCLE


def test_limits_need_a_model_that_declares_them():
    """u_max and delta_max reach the plan through the model's declared limit (VehicleModel rule 5): the AUV
    model declares the thrust limit (8); a generated unicycle declares none, so the limits are refused."""
    from nhtrack.vehicles.symbolic.codegen import compiled_example
    unicycle = compiled_example("unicycle")[0].bind(())
    with pytest.raises(ParameterError, match=r"model 'unicycle' declares no limit \(VehicleModel rule 5, hot_limit\)"):
        NMPCController(CircleReference(), model=unicycle, u_max=10.0)
    assert NMPCController(CircleReference(), model=AUVModel(), u_max=10.0)._project(30.0, 0.0) == (10.0, 0.0)
