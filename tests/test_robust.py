"""The robust law and the sideslip law (docs/robust.md): what they claim, measured on short runs.

Tolerances: the SciPy path at its defaults (DOP853, rtol 1e-9, atol 1e-12) unless a test says so;
errors are in metres.
"""
import numpy as np
import pytest

from nhtrack import (AUVParams, CircleReference, ConstrainedPlant, GeometricController, NhtrackError, PlantOptions,
                     ReducedPlant, ScipyIntegrator, TerminalHold, UnconstrainedPlant, compose, simulate,
                     simulate_batch, simulate_fast)
from nhtrack.control.current import CurrentObserver, projected_rate
from nhtrack.control.robust import Adaptation, RobustController
from nhtrack.control.sideslip import SideslipController
from nhtrack.registry import CONTROLLERS
from nhtrack.solvers.compiled import EngineOptions
from nhtrack.studies.spec import StudySpec, loop_of
from tests.support import slow

MODEL = AUVParams()
#: the true vehicle of the model-error tests: more yaw drag, less mass, more inertia, less surge drag
TRUE = MODEL.perturbed({"D_r": 0.3, "m": -0.2, "Izz": 0.25, "D_u": -0.3})
CURRENT = (0.3, -0.2)


def _steady(res, t0):
    """The largest |e1| from ``t0`` on."""
    return float(res.e1_norm[res.t >= t0].max())


def test_nominal_model_loses_no_accuracy():
    """The issue's bound: final |e1| <= 1e-6 on the circle at 20 s with the model exact (measured 3.9e-7)."""
    res = simulate(ReducedPlant(), RobustController(), CircleReference(), [0] * 5, 20.0)
    assert res.ok and res.e1_norm[-1] <= 1e-6


@pytest.mark.parametrize("plant, current", [(ConstrainedPlant(TRUE), (0.0, 0.0)), (ConstrainedPlant(), CURRENT)],
                         ids=["model error", "current"])
def test_model_error_or_current_leave_no_steady_error(plant, current):
    """A constant parameter error, or a constant current: the paper's law keeps 0.85 m (0.37 m), the robust
    law falls below 1e-3 m by 20 s (measured 7e-8 m and 8e-8 m), and its estimates reach the ideal ones
    (docs/robust.md §2)."""
    opts = PlantOptions(current=current)
    paper = simulate(plant, GeometricController(), CircleReference(), [0] * 5, 25.0, plant_options=opts)
    robust = simulate(plant, RobustController(), CircleReference(), [0] * 5, 25.0, plant_options=opts)
    assert _steady(paper, 20.0) > 0.3
    assert robust.ok and _steady(robust, 20.0) < 1e-3
    m, t = MODEL.hot(), plant.params.hot()
    rho2 = (t.d_r - m.d_r) / m.m33                       # the ideal yaw-drag estimate (docs/robust.md §2)
    assert abs(robust.rho2[-1] - rho2) < 1e-3 * max(abs(rho2), 1.0)
    assert np.allclose([robust.c1_hat[-1], robust.c2_hat[-1]], current, atol=1e-6)


def test_model_error_and_current_together_leave_millimetres():
    """Both at once: in the water frame the circle then asks for a periodic acceleration, and the mass
    error (kappa is not adapted by default) leaves 6.8 mm, against 0.85 m for the paper's law."""
    res = simulate(ConstrainedPlant(TRUE), RobustController(), CircleReference(), [0] * 5, 25.0,
                   plant_options=PlantOptions(current=CURRENT))
    assert res.ok and 1e-3 < _steady(res, 20.0) < 1e-2


def test_projection_keeps_an_estimate_in_its_box():
    lo, hi, layer = -1.0, 1.0, 0.1
    assert projected_rate(0.0, 5.0, lo, hi, layer) == 5.0                      # inside: the gradient
    assert projected_rate(hi, 5.0, lo, hi, layer) == 0.0                       # at the bound, outward: 0
    assert projected_rate(hi, -5.0, lo, hi, layer) == -5.0                     # inward: kept
    assert projected_rate(hi - 0.05, 4.0, lo, hi, layer) == pytest.approx(2.0)  # half-way in the layer
    assert projected_rate(lo, -3.0, lo, hi, layer) == 0.0


def test_the_current_estimate_is_bounded_by_c_max():
    """A current larger than c_max: the estimate stops at c_max (anti-windup), the run stays finite."""
    ctrl = RobustController(observer=CurrentObserver(c_max=0.2))
    res = simulate(ConstrainedPlant(), ctrl, CircleReference(), [0] * 5, 15.0, plant_options=PlantOptions(
        current=(0.5, 0.0)))
    assert res.ok and 0.19 < res.c1_hat.max() <= 0.2 + 1e-12


def test_sideslip_law_holds_the_circle_where_the_paper_law_diverges():
    """The unconstrained plant with the paper's D_v: the paper's law diverges (docs/studies.md (c)); the
    sideslip law tracks with RMS |e1| over [30, 40] s of 3.3 cm (eps = 0.03 m), crabbing at beta = 1.16 rad."""
    paper = simulate(UnconstrainedPlant(), GeometricController(), CircleReference(), [0] * 5, 15.0)
    assert not paper.ok
    res = simulate(UnconstrainedPlant(), SideslipController(), CircleReference(), [0] * 5, 40.0, dt_out=0.05)
    e = res.e1_norm[res.t >= 30.0]
    assert res.ok and np.sqrt(np.mean(e ** 2)) <= 0.05
    assert abs(res.beta[-1] - 1.16) < 0.02


def test_sideslip_hand_point_is_exact_on_its_own_model():
    """With the model exact the hand point's error obeys e'' + kd e' + kp e = 0: it is below 1e-6 m by 20 s
    from 5 m (poles 1 and 2 /s: e^-20 * 5 * 2 = 2e-8)."""
    res = simulate(UnconstrainedPlant(), SideslipController(), CircleReference(), [0] * 5, 20.0)
    assert res.ok and np.hypot(res.ep1[-1], res.ep2[-1]) < 1e-6


@pytest.mark.parametrize("speed", [2.0, 5.0])
def test_sideslip_internal_dynamics_on_a_straight_run(speed):
    """docs/robust.md §4: on a straight run the internal dynamics keep beta = 0 below the critical speed
    U_c = d_v l / (2 (m22 - m11)) = 2.33 m/s, and settle at cos beta = U_c / U above it (1.085 rad at 5 m/s)."""
    from nhtrack.references.user import CallableReference
    line = CallableReference(lambda t: ((speed * t, 0.0), (speed, 0.0), (0.0, 0.0), (0.0, 0.0)))
    res = simulate(UnconstrainedPlant(), SideslipController(), line, (0, 0, 0.05, speed, 0), 40.0, dt_out=0.1)
    p = MODEL.hot()
    u_c = p.d_v * MODEL.l / (2.0 * (p.m22 - p.m11))
    assert u_c == pytest.approx(2.334, abs=1e-3)
    expected = 0.0 if speed < u_c else np.arccos(u_c / speed)
    assert res.ok and abs(abs(res.beta[-1]) - expected) < 2e-3


@pytest.mark.parametrize("ctrl, plant", [slow(RobustController(), ConstrainedPlant(TRUE)),   # 50-60 s to compile
                                         (SideslipController(), UnconstrainedPlant())], ids=["robust", "sideslip"])
def test_engine_matches_scipy(ctrl, plant):
    """The compiled engine and SciPy on one run of 2 s (the transient, where the estimates move most), both at
    rtol = atol = 1e-12: states within 1e-8."""
    opts = PlantOptions(current=(0.2, -0.1))
    a = simulate_fast(plant, ctrl, CircleReference(), (1, -1, 0.3, 0, 0), 2.0, dt_out=0.1,
                      options=EngineOptions(rtol=1e-12, atol=1e-12), plant_options=opts)
    b = simulate(plant, ctrl, CircleReference(), (1, -1, 0.3, 0, 0), 2.0, dt_out=0.1, plant_options=opts,
                 integrator=ScipyIntegrator("DOP853", rtol=1e-12, atol=1e-12))
    assert a.ok and b.ok and np.abs(a.x - b.x).max() < 1e-8


@pytest.mark.slow                           # a noisy robust loop compiles for 60-95 s cold
def test_estimates_stay_bounded_under_noise():
    """Measurement noise as in the plant options (position 1 cm, heading 5 mrad), 6 seeds, 60 s, on the
    engine: the yaw-drag estimate does not drift (its means over [20, 40] and [40, 60] s agree within 0.1/s,
    its ideal value is 7.46/s) and the current estimate stays within 2 cm/s of 0."""
    loop = compose(ConstrainedPlant(TRUE), RobustController(), CircleReference(),
                   PlantOptions(noise_q=0.01, noise_theta=0.005))
    args = loop.records(n=6)
    args["options"]["seed"] = np.arange(6)
    res = simulate_batch(loop, np.zeros((6, 5)), 60.0, args=args, dt_out=0.1)
    assert res.ok.all()
    m, t = MODEL.hot(), TRUE.hot()
    ideal = (t.d_r - m.d_r) / m.m33
    for i in range(6):
        run = res.run(i)
        rho2, tt = run.rho2, run.t
        early, late = rho2[(tt >= 20) & (tt < 40)].mean(), rho2[tt >= 40].mean()
        assert abs(early - late) < 0.1 and abs(late - ideal) < 0.5
        assert np.abs(run.c1_hat[tt >= 20]).max() < 0.02 and np.abs(run.c2_hat[tt >= 20]).max() < 0.02


@pytest.mark.parametrize("call, needle", [
    (lambda: Adaptation(gamma_r2=-1.0), "Adaptation.gamma_r2"),
    (lambda: Adaptation(kappa_min=1.5), "kappa_min < 1 < kappa_max"),
    (lambda: Adaptation(layer=1.0), "Adaptation.layer"),
    (lambda: Adaptation(rho_max=0.0), "Adaptation.rho_max"),
    (lambda: CurrentObserver(omega=0.0), "CurrentObserver.omega"),
    (lambda: CurrentObserver(layer=2.0), "CurrentObserver.layer"),
    (lambda: RobustController(c0=(3.0, 0.0)), "RobustController.c0"),
    (lambda: RobustController(c0="ab"), "RobustController.c0"),
    (lambda: RobustController(adaptation={"gamma_r2": 1.0}), "RobustController.adaptation"),
    (lambda: RobustController(observer=2.0), "RobustController.observer"),
    (lambda: SideslipController(eps=-0.1), "SideslipController.eps"),
    (lambda: SideslipController(p1=0.0), "SideslipController.p1"),
    (lambda: SideslipController(terminal=TerminalHold(1e-3)), "no terminal policy"),
    (lambda: CONTROLLERS.create("robust", observer={"rate": 1.0}), "[controller.observer] has no 'rate'"),
    (lambda: CONTROLLERS.create("robust", adaptation=[1, 2]), "must be a table"),
    (lambda: CONTROLLERS.create("sideslip", epsilon=0.1), "takes no 'epsilon'"),
    (lambda: CONTROLLERS.create("kanayama", kz=1.0), "takes no 'kz'"),
])
def test_bad_options_are_refused_in_one_line(call, needle):
    with pytest.raises(NhtrackError) as info:
        call()
    assert isinstance(info.value, ValueError) and needle in str(info.value) and "\n" not in str(info.value)


def test_sideslip_refuses_a_generated_model():
    from nhtrack.vehicles.symbolic.codegen import compile_model
    from nhtrack.vehicles.symbolic.examples import unicycle
    from nhtrack.vehicles.symbolic.reduction import reduce
    model = compile_model(reduce(unicycle()))
    with pytest.raises(NhtrackError, match="must be an AUVParams"):
        SideslipController(model=model.bind({n: 1.0 for n in model.param_names}))


STUDY = {"study": {"name": "r", "t_final": 2.0, "design": "grid"},
         "scenario": {"reference": "circle", "plant": "constrained", "controller": "robust"},
         "controller": {"adaptation": {"gamma_r2": 50.0}},
         "vary": {"gains.k1": {"values": [1.0, 2.0]}}}


def test_a_study_runs_the_robust_law_with_its_table_and_per_run_gains():
    spec = StudySpec.from_mapping(STUDY)
    loop = loop_of(spec)
    assert loop.controller.adaptation.gamma_r2 == 50.0
    from nhtrack.studies.spec import run_inputs
    inputs = run_inputs(spec, 0, 2)
    assert inputs["args"]["controller"]["gains"]["k11"].tolist() == [1.0, 2.0]


@pytest.mark.parametrize("change, needle", [
    ({"controller": {"adaptation": {"gamma": 1.0}}}, "[controller]"),
    ({"scenario": {"reference": "circle", "plant": "unconstrained", "controller": "sideslip"},
      "controller": {}}, "gains k1..k4 are the geometric law's"),
])
def test_a_study_refuses_bad_controller_options(change, needle):
    with pytest.raises(NhtrackError) as info:
        StudySpec.from_mapping({**STUDY, **change})
    assert needle in str(info.value)
