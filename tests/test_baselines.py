"""The baseline laws: each one's known property, fitted; engine = SciPy; every AUV plant; bad input.

Measured when written (reduced plant, circle, start x0 = (5.3, 0.2, pi/2 + 0.05, 5, 1), SciPy rtol 1e-12):
DFL's fitted error poles -1.0000, -3.0000, -5.0000 (chosen 1, 3, 5); the slowest poles of the whole
loop linearised on the circle at -1.0001 for Kanayama, Samson and backstepping (their tuning); fitted
decay rate of |e1|: Kanayama 0.998/s, Samson 0.990/s, backstepping 0.998/s, DFL 1.000/s;
backstepping's V(t) - V(0) + int W dt within 1e-6 V(0) on the circle and the lemniscate; engine vs SciPy on the circle from
rest 8e-14 .. 1.4e-11 (rtol 1e-12 on both).
"""
import numpy as np
import pytest

from nhtrack import (CircleReference, ConstrainedPlant, DAEPlant, EngineOptions, GeometricController,
                     LemniscateReference, ParameterError, PlantOptions, PointReference, ReducedPlant, ScipyIntegrator,
                     SquareReference, TerminalHold, UnconstrainedPlant, compose, simulate, simulate_batch,
                     simulate_fast)
from nhtrack.control.baselines import (BacksteppingController, DFLController, KanayamaController, SamsonController,
                                       reference_motion)
from nhtrack.registry import CONTROLLERS
from nhtrack.metrics import fit_exponential_rate

from tests.support import one_line, slow

TIGHT = ScipyIntegrator(rtol=1e-12, atol=1e-14)
FINE = EngineOptions(rtol=1e-12, atol=1e-13)       # dp5, as simulate_fast: the compiled kernels are shared
BASELINES = (KanayamaController, SamsonController, BacksteppingController, DFLController)
NEAR = [5.3, 0.2, np.pi / 2 + 0.05, 5.0, 1.0]          # near the circle's start, moving along it


def _poles(e: np.ndarray, dt: float, order: int = 3) -> np.ndarray:
    """Prony's method: the poles of the linear recurrence both error components obey."""
    rows, rhs = [], []
    for d in range(e.shape[1]):
        for k in range(e.shape[0] - order):
            rows.append(e[k:k + order, d][::-1])
            rhs.append(-e[k + order, d])
    coef = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    return np.sort(np.log(np.roots([1.0, *coef]).astype(complex)).real / dt)


def _fd(f, t, h=1e-5):
    return (np.asarray(f(t + h)) - np.asarray(f(t - h))) / (2 * h)


@pytest.mark.parametrize("ref", [LemniscateReference(), SquareReference(), CircleReference(radius=3.0, omega=-0.7)],
                         ids=lambda r: r.name)
def test_reference_motion_is_the_derivative_of_the_reference_heading_and_speed(ref):
    motion = lambda t: np.array(reference_motion(*ref.evaluate(t)[2:]))      # noqa: E731
    for t in (0.3, 1.7, 4.2):
        c, s, v, w, vd, wd = motion(t)
        d = ref.evaluate(t)
        assert abs(v - np.hypot(d[2], d[3])) < 1e-14 * v and abs(np.hypot(c, s) - 1) < 1e-14
        heading = lambda u: np.unwrap([np.arctan2(ref.evaluate(u)[3], ref.evaluate(u)[2])] * 1)[0]   # noqa: E731
        assert abs(w - _fd(heading, t)) < 1e-8 * max(1.0, abs(w))              # omega_r = theta_r'
        assert abs(vd - _fd(lambda u: motion(u)[2], t)) < 1e-7 * max(1.0, abs(vd))
        assert abs(wd - _fd(lambda u: motion(u)[3], t)) < 1e-7 * max(1.0, abs(wd))


def test_the_square_reference_derivatives_and_documented_shape():
    ref = SquareReference()
    for t in (0.0, 0.9, 2.5, 7.0):
        r = np.array(ref.evaluate(t))
        assert np.abs(_fd(lambda u: ref.evaluate(u)[:6], t) - r[2:]).max() < 1e-8
    ts = np.linspace(0, 4 * np.pi, 4001)
    Y = np.array([ref.evaluate(t) for t in ts])
    speed = np.hypot(Y[:, 2], Y[:, 3])
    assert round(speed.min(), 2) == 2.07 and round(speed.max(), 2) == 3.61
    assert abs(Y[0, 0] / ref.h + 0.95) < 0.005 and Y[0, 0] == Y[0, 1]           # the corner point, 0.95 h


def _slowest_pole(ctrl, vr=5.0, wr=1.0) -> complex:
    """The slowest eigenvalue of the whole loop (kinematics and speed loops) linearised on the circle, in the
    posture-error coordinates (e_x, e_y, e_theta, v1, v2), where the circle's error dynamics are autonomous."""
    def f(z):
        ex, ey, eth, v1, v2 = z
        c, s = np.cos(-eth), np.sin(-eth)
        m = (-(c * ex - s * ey), -(s * ex + c * ey), -eth, v1, v2)
        o = ctrl.law(m, (0.0, 0.0, vr, 0.0, 0.0, vr * wr, -vr * wr * wr, 0.0), ctrl.hot_gains())
        return np.array([v2 * ey - v1 + vr * np.cos(eth), -v2 * ex + vr * np.sin(eth), wr - v2, o[0], o[1]])
    z0, h = np.array([0, 0, 0, vr, wr], float), 1e-6
    assert np.abs(f(z0)).max() < 1e-12                                         # the circle is a solution
    J = np.column_stack([(f(z0 + h * e) - f(z0 - h * e)) / (2 * h) for e in np.eye(5)])
    ev = np.linalg.eigvals(J)
    return ev[np.argmax(ev.real)]


@pytest.mark.parametrize("cls", [KanayamaController, SamsonController, BacksteppingController], ids=lambda c: c.name)
def test_the_tuning_puts_the_slowest_pole_of_the_whole_loop_at_minus_one(cls):
    assert abs(_slowest_pole(cls()).real + 1.0) < 1e-3


def test_reference_motion_on_the_circle_and_at_rest():
    c, s, v, w, vd, wd = reference_motion(*CircleReference().evaluate(0.3)[2:])
    assert (round(c, 12), round(s, 12)) == (round(-np.sin(0.3), 12), round(np.cos(0.3), 12))
    assert abs(v - 5.0) < 1e-14 and abs(w - 1.0) < 1e-14 and abs(vd) < 1e-14 and abs(wd) < 1e-14
    assert reference_motion(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_dfl_error_poles_are_the_chosen_ones():
    for poles in ((1.0, 3.0, 5.0), (0.5, 2.0, 4.0)):
        ctrl = DFLController(*poles)
        res = simulate(ReducedPlant(), ctrl, CircleReference(), NEAR, 8.0, dt_out=0.05, integrator=TIGHT)
        assert res.ok and res.low_speed.max() == 0.0          # |v1| >= v_min throughout: the linear regime
        fitted = _poles(res.e1, 0.05)
        assert np.allclose(fitted, -np.array(sorted(poles, reverse=True)), rtol=1e-4, atol=0), fitted


def test_dfl_from_rest_regularises_the_singularity_and_converges():
    res = simulate(ReducedPlant(), DFLController(), CircleReference(), [0, 0, 0, 0, 0], 30.0, dt_out=0.05)
    assert res.ok and res.low_speed[0] == 1.0 and res.low_speed[-100:].max() == 0.0
    assert res.e1_norm[-1] < 1e-8 and np.all(np.isfinite(res.ubar))


@pytest.mark.parametrize("cls", [KanayamaController, SamsonController, BacksteppingController], ids=lambda c: c.name)
def test_kanayama_samson_and_backstepping_converge_on_the_circle_at_the_tuned_rate(cls):
    res = simulate(ReducedPlant(), cls(), CircleReference(), NEAR, 25.0, dt_out=0.05, integrator=TIGHT)
    fit = fit_exponential_rate(res.t, res.e1_norm, lo=1e-8, hi=1e-2)
    assert res.ok and res.e1_norm[-1] < 1e-10
    assert abs(fit.rate - 1.0) < 0.02 and fit.r2 > 0.99, fit                   # the slowest pole, -1


@pytest.mark.parametrize("ref", [CircleReference(), LemniscateReference()], ids=lambda r: r.name)
def test_backstepping_lyapunov_function_decreases_at_the_rate_of_its_proof(ref):
    from scipy.integrate import cumulative_simpson
    res = simulate(ReducedPlant(), BacksteppingController(), ref, [0.5, -0.5, 0.2, 0, 0], 20.0,
                   dt_out=0.002, integrator=TIGHT)
    V, W = res.V, res.W
    assert res.ok and V[0] > 10 and V[-1] < 1e-12 * V[0]
    assert np.all(np.diff(V) <= 1e-12 * V[0])                    # monotone
    lost = cumulative_simpson(W, x=res.t, initial=0.0)          # V(t) = V(0) - int_0^t W along the model
    assert np.max(np.abs(V - V[0] + lost)) <= 1e-6 * V[0]


# each law compiles a loop (15-20 s cold): Kanayama by default, the others with -m slow
@pytest.mark.parametrize("cls", [c if c is KanayamaController else slow(c) for c in BASELINES],
                         ids=lambda c: c.name)
def test_every_baseline_on_the_engine_matches_scipy(cls):
    # each composition compiles once (6-9 s on a fresh machine): the lemniscate for the richest law only
    refs = (CircleReference(), LemniscateReference()) if cls is BacksteppingController else (CircleReference(),)
    for ref in refs:
        a = simulate(ReducedPlant(), cls(), ref, [0, 0, 0, 0, 0], 15.0, dt_out=0.05, integrator=TIGHT)
        b = simulate(ReducedPlant(), cls(), ref, [0, 0, 0, 0, 0], 15.0, dt_out=0.05, integrator=FINE)
        assert a.ok and b.ok and b.meta["engine"].startswith("numba")
        assert np.abs(a.x - b.x).max() <= 1e-8
        assert np.abs(a.ubar - b.ubar).max() <= 1e-6 * max(1.0, np.abs(a.ubar).max())


@pytest.mark.parametrize("cls, plant", [(BASELINES[0], ConstrainedPlant()), slow(BASELINES[0], UnconstrainedPlant()),
                                        *(slow(c, ConstrainedPlant()) for c in BASELINES[1:])],
                         ids=lambda v: getattr(v, "name", None))
def test_every_baseline_drives_the_auv_plants_with_plant_options(cls, plant):
    # one composition compiles per law and plant (15-30 s cold): Kanayama on the constrained plant here, the
    # unconstrained plant and the other laws with -m slow
    opts = PlantOptions(u_max=150.0, delta_max=1.5, current=(0.05, 0.0))
    res = simulate_fast(plant, cls(), CircleReference(), [0, 0, 0, 0, 0], 25.0, dt_out=0.05, plant_options=opts)
    applied = np.hypot(*res.ubar_applied.T)
    assert res.ok and np.all(applied <= 150.0 * (1 + 1e-12)) and res.u1.max() > 150.0


def test_a_baseline_on_the_constrained_plant_with_a_current_engine_matches_scipy():
    ref = simulate(ConstrainedPlant(), KanayamaController(), CircleReference(), [0, 0, 0, 0, 0], 25.0, dt_out=0.05,
                   integrator=TIGHT, plant_options=PlantOptions(current=(0.05, 0.0)))
    eng = simulate(ConstrainedPlant(), KanayamaController(), CircleReference(), [0, 0, 0, 0, 0], 25.0, dt_out=0.05,
                   integrator=FINE, plant_options=PlantOptions(current=(0.05, 0.0)))
    assert ref.ok and np.abs(ref.x - eng.x).max() <= 1e-8


@pytest.mark.parametrize("cls", BASELINES, ids=lambda c: c.name)
def test_every_baseline_on_the_dae_plant_from_rest_matches_the_constrained_ode(cls):
    dae = simulate(DAEPlant(), cls(), CircleReference(), [0, 0, 0, 0, 0], 10.0, dt_out=0.1)
    ode = simulate(ConstrainedPlant(), cls(), CircleReference(), [0, 0, 0, 0, 0], 10.0, dt_out=0.1,
                   integrator=TIGHT)
    assert dae.ok and ode.ok and np.abs(dae.q - ode.q).max() <= 1e-5


def test_a_baseline_batch_is_bitwise_its_single_runs():
    loop = compose(ReducedPlant(), DFLController(), CircleReference())
    x0 = np.array([[0, 0, 0, 0, 0], [1.0, -1.0, 0.5, 0.0, 0.0], NEAR], dtype=float)
    rows = [loop.args_for(controller=DFLController(p1=p)) for p in (1.0, 0.8, 1.2)]
    batch = simulate_batch(loop, x0, 10.0, args=rows, dt_out=0.05)
    for i, p in enumerate((1.0, 0.8, 1.2)):
        single = simulate_fast(ReducedPlant(), DFLController(p1=p), CircleReference(), x0[i], 10.0, dt_out=0.05)
        assert np.array_equal(batch.run(i).x, single.x)


@pytest.mark.slow        # a generated plant's loops of its own (20-25 s cold): with -m slow; a law of our own on a
                         # generated unicycle runs on the engine by default (tests/test_composition.py)
def test_baselines_on_a_generated_unicycle(compiled):
    from nhtrack.vehicles.symbolic.plants import SymbolicPlant
    plant, model = SymbolicPlant(compiled["unicycle"], ()), compiled["unicycle"].bind(())
    for cls in BASELINES:                     # SciPy path; DFL (the law with a state) also on the engine
        res = simulate(plant, cls(model=model), CircleReference(), [0, 0, 0, 0, 0], 25.0, dt_out=0.05)
        assert res.ok and res.e1_norm[-1] < 1e-6, (cls.name, res.e1_norm[-1])
    eng = simulate_fast(plant, DFLController(model=model), CircleReference(), [0, 0, 0, 0, 0], 25.0, dt_out=0.05)
    assert eng.ok and eng.e1_norm[-1] < 1e-6


def test_what_each_baseline_does_at_a_point():
    """Kanayama and backstepping drive along their heading to the foot of the perpendicular (5 m off), Samson's
    gains vanish (it never moves, 7.07 m off), DFL converges (docs/compare.md)."""
    final = {}
    for cls in BASELINES:
        res = simulate(ReducedPlant(), cls(), PointReference(), [0, 0, 0, 0, 0], 20.0, dt_out=0.05)
        assert res.ok and np.all(np.isfinite(res.x)), cls.name
        final[cls.name] = (res.e1_norm[-1], np.abs(res.q).max())
    assert abs(final["kanayama"][0] - 5.0) < 1e-6 and abs(final["backstepping"][0] - 5.0) < 1e-6
    assert final["samson"] == (np.hypot(5.0, 5.0), 0.0)
    assert final["dfl"][0] < 1e-6


def test_a_baseline_with_a_state_through_python_control_reproduces_simulate():
    control = pytest.importorskip("control")
    from nhtrack.interop import to_nlsys
    loop = control.interconnect([to_nlsys(ReducedPlant()), to_nlsys(DFLController(), CircleReference())],
                                inplist=[], outlist=["q1", "q2"], outputs=["q1", "q2"])
    t = np.linspace(0, 10, 201)
    resp = control.input_output_response(loop, t, X0=[0, 0, 0, 0, 0, 0],
                                         solve_ivp_kwargs=dict(method="DOP853", rtol=1e-11, atol=1e-13))
    res = simulate(ReducedPlant(), DFLController(), CircleReference(), [0, 0, 0, 0, 0], 10.0, dt_out=0.05,
                   integrator=TIGHT)
    assert np.abs(resp.outputs.T - res.q[:, :2]).max() <= 1e-6


@pytest.mark.parametrize("make, text", [
    (lambda: KanayamaController(kx=0.0), "KanayamaController.kx must be > 0"),
    (lambda: SamsonController(zeta=float("nan")), "SamsonController.zeta"),
    (lambda: BacksteppingController(gamma=-1), "BacksteppingController.gamma must be > 0"),
    (lambda: DFLController(v_min=0), "DFLController.v_min must be > 0"),
    (lambda: DFLController(p1="1"), "DFLController.p1"),
    (lambda: KanayamaController(model="auv"), "KanayamaController.model must be"),
    (lambda: KanayamaController(terminal=TerminalHold()), "has no terminal policy"),
    (lambda: CONTROLLERS.create("samson", gains=GeometricController().gains.__class__(k2=3.0)), "--gains"),
    (lambda: CONTROLLERS.create("dfl", terminal=TerminalHold()), "drop --terminal"),
])
def test_bad_baseline_input_is_one_clear_line(make, text):
    with pytest.raises(ParameterError) as e:
        make()
    assert text in one_line(e)


def test_the_registry_still_refuses_a_misspelt_keyword():
    from nhtrack.registry import REFERENCES
    with pytest.raises(ParameterError, match="takes no 'radiuss'; it takes center, radius, omega, phase"):
        REFERENCES.create("circle", radiuss=3.0)
    with pytest.raises(ParameterError, match="controller 'geometric' takes no 'kx_typo'"):
        CONTROLLERS.create("geometric", kx_typo=1.0)


def test_registry_builds_each_baseline_by_name():
    for name, cls in (("kanayama", KanayamaController), ("samson", SamsonController), ("dfl", DFLController),
                      ("backstepping", BacksteppingController)):
        assert type(CONTROLLERS.create(name)) is cls
