"""Plant options on the compiled engine: limits, lag, current, noise, the unconstrained plant.

Each is cross-checked against an independent path: the SciPy ``simulate`` with
a plant written here in plain Python, or a second integrator, or a statistic.
"""
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from nhtrack import (AUVParams, CircleReference, ConstrainedPlant, EngineOptions, GeometricController,
                     ParameterError, PlantOptions, PointReference, ReducedPlant, ScipyIntegrator, Status,
                     TerminalHold, UnconstrainedPlant, compose, simulate, simulate_batch, simulate_fast)
from nhtrack.backend import jit
from nhtrack.loop import noise
from nhtrack.structs import struct
from nhtrack.vehicles.auv.model import reduced_rhs, saturate_thrust, unconstrained_rhs
from nhtrack.vehicles.auv.params import AUVHot
from tests.support import slow

TIGHT = EngineOptions(rtol=1e-10, atol=1e-12)
SCIPY = ScipyIntegrator("DOP853", rtol=1e-10, atol=1e-12)
CTRL = GeometricController()

#: the plain-Python plants' parameters: the AUV's, then their own current, limits and lag
OwnHot = struct("OwnHot", AUVHot._fields + ("tau", "cx", "cy", "u_max", "delta_max"))


def lagged_rhs(t, x, ubar, p):
    """Reduced plant in a current, behind limits and a first-order lag: x = (q, v, ubar_a)."""
    s = saturate_thrust(ubar[0], ubar[1], p.u_max, p.delta_max)
    d = reduced_rhs(x[2], x[3], x[4], x[5], x[6], p)
    return (d[0] + p.cx, d[1] + p.cy, d[2], d[3], d[4], (s[0] - x[5]) / p.tau, (s[1] - x[6]) / p.tau)


def current_unconstrained_rhs(t, x, ubar, p):
    """Unconstrained plant in a current, behind limits: x = (q, eta_r)."""
    s = saturate_thrust(ubar[0], ubar[1], p.u_max, p.delta_max)
    d = unconstrained_rhs(x[2], x[3], x[4], x[5], s[0], s[1], p)
    return (d[0] + p.cx, d[1] + p.cy, d[2], d[3], d[4], d[5])


@dataclass(frozen=True)
class LaggedReducedPlant(ReducedPlant):
    """Reference implementation: reduced plant in a current, with limits and a lag, state (q, v, ubar_a)."""

    tau: float = 0.2
    current: tuple = (0.0, 0.0)
    u_max: float = np.inf
    delta_max: float = np.pi
    name: ClassVar[str] = "lagged"
    state_names: ClassVar[tuple] = ("q1", "q2", "q3", "v1", "v2", "ubar1_a", "ubar2_a")
    hot_rhs = staticmethod(lagged_rhs)

    def hot_params(self):
        return OwnHot(*self.params.hot(), self.tau, *self.current, self.u_max, self.delta_max)

    def initial_state(self, x0):
        return np.concatenate([np.asarray(x0, float), [0.0, 0.0]])


@dataclass(frozen=True)
class CurrentUnconstrainedPlant(UnconstrainedPlant):
    """Reference implementation: the unconstrained plant with its own current and thrust limits."""

    current: tuple = (0.0, 0.0)
    u_max: float = np.inf
    delta_max: float = np.pi
    name: ClassVar[str] = "current-unconstrained"
    hot_rhs = staticmethod(current_unconstrained_rhs)

    def hot_params(self):
        return OwnHot(*self.params.hot(), 0.0, *self.current, self.u_max, self.delta_max)


@pytest.mark.slow                           # compiles a loop of its own (20-50 s cold): with -m slow
def test_unconstrained_plant_with_current_and_limits_matches_scipy():
    plant = UnconstrainedPlant(AUVParams(D_v=-19.9 * 100))
    po = PlantOptions(current=(0.2, -0.1), u_max=20.0, delta_max=1.2)
    ref = simulate(plant, CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, integrator=SCIPY, plant_options=po)
    fast = simulate_fast(plant, CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, options=TIGHT,
                         plant_options=po)
    own = simulate(CurrentUnconstrainedPlant(AUVParams(D_v=-19.9 * 100), current=(0.2, -0.1), u_max=20.0,
                                             delta_max=1.2),
                   CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, integrator=SCIPY)
    assert ref.ok and fast.ok and own.ok
    for other in (ref, own):
        print(f"engine vs {other.meta['plant']}: |dq| {np.abs(fast.q - other.q).max():.2e} "
              f"|dv| {np.abs(fast.v - other.v).max():.2e} |deta2| {np.abs(fast.eta2 - other.eta2).max():.2e}")
        assert np.abs(fast.q - other.q).max() < 1e-7
        assert np.abs(fast.v - other.v).max() < 1e-7
        assert np.abs(fast.eta2 - other.eta2).max() < 1e-7
    u1 = np.hypot(*fast.ubar_applied.T)
    assert u1.max() <= 20.0 + 1e-9 and np.hypot(*fast.ubar.T).max() > 20.0     # the limit was active


def test_lag_current_and_limits_match_a_plain_python_plant():
    kw = dict(tau=0.15, current=(0.1, 0.05), u_max=25.0, delta_max=3.0)    # both limits active at times
    po, lp = PlantOptions(**kw), LaggedReducedPlant(**kw)
    ref = simulate(lp, CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, integrator=SCIPY)
    fast = simulate_fast(ReducedPlant(), CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, options=TIGHT,
                         plant_options=po)
    assert ref.ok and fast.ok
    print(f"engine vs plain plant: |dq| {np.abs(fast.q - ref.q).max():.2e} |dv| {np.abs(fast.v - ref.v).max():.2e}")
    assert np.abs(fast.q - ref.q).max() < 1e-7            # measured 1.3e-8
    assert np.abs(fast.v - ref.v).max() < 1e-7
    assert np.abs(np.arctan2(fast.ubar[:, 1], fast.ubar[:, 0])).max() > 3.0
    assert np.hypot(*fast.ubar.T).max() > 25.0


def test_lag_error_is_first_order_in_tau():
    base = simulate_fast(ReducedPlant(), CTRL, CircleReference(), [0] * 5, 10.0, dt_out=0.05, options=TIGHT)
    errs = []
    for tau in (0.02, 0.01, 0.005):
        r = simulate_fast(ReducedPlant(), CTRL, CircleReference(), [0] * 5, 10.0, dt_out=0.05, options=TIGHT,
                          plant_options=PlantOptions(tau=tau))
        errs.append(np.abs(r.q - base.q).max())
    slope = np.polyfit(np.log([0.02, 0.01, 0.005]), np.log(errs), 1)[0]
    print(f"lag errors {errs}, slope {slope:.3f}")
    assert 0.9 < slope < 1.1


# every test of this file on the reduced plant with lag, noise and limits shares one compiled loop (a loop of
# its own costs 20-50 s cold); the other plants' with -m slow
@pytest.mark.parametrize("plant", [ReducedPlant(), slow(ConstrainedPlant())], ids=lambda p: p.name)
def test_default_options_leave_the_ideal_plant_bitwise(plant):
    x0 = np.array([[0, 0, 0, 0, 0], [1, -1, 2, 0.3, 0]], float)
    n = len(plant.state_names)
    ideal = compose(plant, CTRL, CircleReference())
    a = simulate_batch(ideal, x0, 5.0)
    shaped = compose(plant, CTRL, CircleReference(), lag=True, noise=True, limits=True)
    b = simulate_batch(shaped, x0, 5.0, args=[shaped.args_for(options=PlantOptions()),
                                              shaped.args_for(options=PlantOptions(tau=0.1))])
    assert b.X.shape[2] == n + 2
    assert np.all(b.X[0, :, n:] == 0)
    assert not np.array_equal(a.X[1], b.X[1, :, :n])
    # the row with default options in the loop with every option's structure is the ideal plant's run
    # (within one compiled loop, the other row's lag states and options leave it alone, bitwise)
    c = simulate_batch(shaped, x0, 5.0, args=[shaped.args_for(options=PlantOptions())] * 2)
    assert np.array_equal(c.X[0], b.X[0])
    # and, compiled in IEEE arithmetic (backend.FASTMATH), the ideal loop's run bit for bit
    assert np.array_equal(a.X[0], b.X[0, :, :n]), np.abs(a.X[0] - b.X[0, :, :n]).max()


@pytest.mark.slow                           # compiles a loop of its own (20-50 s cold): with -m slow
def test_current_on_the_constrained_plant_is_a_drift_of_the_inertial_position():
    """A vehicle at rest with zero thrust in a current drifts with it (lambda holds sway relative to the water)."""
    plant = ConstrainedPlant()
    r = simulate_fast(plant, CTRL, PointReference((10.0, 10.0)), [0, 0, 0.3, 0, 0], 4.0, dt_out=0.5,
                      options=TIGHT, plant_options=PlantOptions(current=(0.3, -0.2), u_max=1e-12))
    assert r.ok
    assert np.allclose(r.q[-1, :2], [1.2, -0.8], atol=1e-9)


def test_noise_knots_are_standard_gaussian_and_independent():
    g = jit(noise.knot_gaussians)
    x = np.array([g(123, j, p) for j in range(40000) for p in range(3)])      # (120000, 2)
    n = x.size
    assert abs(x.mean()) < 4 / np.sqrt(n)
    assert abs(x.var() - 1) < 4 * np.sqrt(2 / n)
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 4 / np.sqrt(x.shape[0])
    assert abs(np.corrcoef(x[:-1, 0], x[1:, 0])[0, 1]) < 4 / np.sqrt(x.shape[0])
    assert abs(np.mean(x ** 4) - 3) < 0.1                                       # Gaussian kurtosis
    y = np.array([g(124, j, 0) for j in range(1000)])
    assert abs(np.corrcoef(x[:3000:3, 0], y[:, 0])[0, 1]) < 0.15


def test_noise6_interpolates_linearly_between_knots():
    f = jit(noise.noise6)
    a, b = np.array(f(9, 0.3, 0.1)), np.array(f(9, 0.4, 0.1))
    mid = np.array(f(9, 0.35, 0.1))
    assert np.allclose(mid, 0.5 * (a + b), atol=1e-12)


@pytest.mark.slow                           # compiles a loop of its own (20-50 s cold): with -m slow
def test_noisy_runs_are_reproducible_and_integrator_independent():
    po = PlantOptions(noise_q=0.02, noise_theta=0.01, noise_v=0.02, noise_r=0.02, noise_dt=0.05, seed=42)
    kw = dict(dt_out=0.05, plant_options=po)
    a = simulate_fast(ConstrainedPlant(), CTRL, CircleReference(), [0] * 5, 10.0, options=TIGHT, **kw)
    b = simulate_fast(ConstrainedPlant(), CTRL, CircleReference(), [0] * 5, 10.0, options=TIGHT, **kw)
    c = simulate_fast(ConstrainedPlant(), CTRL, CircleReference(), [0] * 5, 10.0,
                      options=EngineOptions(method="rk4", h=0.005), **kw)
    d = simulate_fast(ConstrainedPlant(), CTRL, CircleReference(), [0] * 5, 10.0, options=TIGHT,
                      dt_out=0.05, plant_options=po.replace(seed=43))
    assert a.ok and c.ok
    assert np.array_equal(a.q, b.q)
    print(f"dp5 vs rk4 with noise: |dq| {np.abs(a.q - c.q).max():.2e}; seed 42 vs 43: {np.abs(a.q - d.q).max():.2e}")
    assert np.abs(a.q - c.q).max() < 1e-6
    assert np.abs(a.q - d.q).max() > 1e-3
    clean = simulate_fast(ConstrainedPlant(), CTRL, CircleReference(), [0] * 5, 10.0, options=TIGHT, dt_out=0.05)
    assert 1e-3 < np.abs(a.q - clean.q).max() < 0.2


@pytest.mark.slow                           # a 40 s noisy batch: its compile dominates (35 s cold)
def test_steady_error_grows_linearly_with_small_noise():
    sig = np.array([0.005, 0.01, 0.02])
    loop = compose(ReducedPlant(), CTRL, CircleReference(), noise=True)
    A = loop.records([loop.args_for(options=PlantOptions(noise_q=s, noise_dt=0.05, seed=7)) for s in sig])
    b = simulate_batch(loop, np.zeros((3, 5)), 40.0, args=A, dt_out=0.05, options=EngineOptions(rtol=1e-8, atol=1e-10))
    rms = b.metrics(t_transient=10.0)["rms_e1"]
    assert np.all(b.ok)
    print(f"rms |e1| / sigma: {rms / sig}")
    assert np.allclose(rms / sig, rms[0] / sig[0], rtol=0.03)                   # same seed: linear response


@pytest.mark.parametrize("plant", [ReducedPlant, slow(UnconstrainedPlant)], ids=lambda p: p.name)
def test_batch_row_equals_single_run_with_options(plant):
    po = PlantOptions(tau=0.1, u_max=30.0, noise_q=0.01, seed=5, current=(0.1, 0.0))
    params = AUVParams(D_v=-1990, D_u=0.2)
    single = simulate_fast(plant(params), CTRL, CircleReference(), [0] * 5, 8.0, dt_out=0.05, plant_options=po)
    # the batch's loop has the paper's plant and no options; each row brings its plant, controller and options
    loop = compose(plant(), CTRL, CircleReference(), lag=True, noise=True, limits=True)
    row = loop.args_for(plant=plant(params), controller=GeometricController(), options=po)
    b = simulate_batch(loop, np.zeros((2, 5)), 8.0, args=[row, row], dt_out=0.05)
    assert np.array_equal(b.run(1).q, single.q) and np.array_equal(b.run(0).ubar, single.ubar)


@pytest.mark.slow                           # compiles a loop of its own (20-50 s cold): with -m slow
def test_saturation_metrics():
    loop = compose(ReducedPlant(), CTRL, CircleReference(), limits=True)
    b = simulate_batch(loop, np.zeros((2, 5)), 20.0, dt_out=0.05,
                       args=[loop.args_for(options=PlantOptions()), loop.args_for(options=PlantOptions(u_max=15.0))])
    m = b.metrics(t_transient=10.0)
    assert m["sat_fraction"][0] == 0 and m["sat_fraction"][1] > 0
    assert m["max_u1"][1] <= 15.0 + 1e-9 < m["max_u1_cmd"][1]
    assert m["max_u1"][0] == m["max_u1_cmd"][0]


def test_paper_sway_damping_diverges_on_the_engine_with_a_status():
    r = simulate_fast(UnconstrainedPlant(), CTRL, CircleReference(), [0] * 5, 30.0, dt_out=0.05)
    print(f"paper's sway damping: {r.status.name} at t = {r.t_stop:.3f}")
    assert r.status in (Status.DIVERGED, Status.SINGULAR, Status.FAILED) and 5.0 < r.t_stop < 15.0
    assert np.all(np.isfinite(r.q))


@pytest.mark.parametrize("kw, field", [
    (dict(u_max=0), "u_max"), (dict(delta_max=4), "delta_max"), (dict(tau=-0.1), "tau"),
    (dict(noise_q=-1), "noise_q"), (dict(noise_dt=0), "noise_dt"), (dict(seed=-1), "seed"),
    (dict(seed=2**60), "seed"), (dict(current=(1,)), "current"), (dict(seed=1.5), "seed"),
])
def test_bad_plant_options_name_the_field(kw, field):
    with pytest.raises(ParameterError, match=f"PlantOptions.{field}"):
        PlantOptions(**kw)


def test_bad_option_rows_are_rejected():
    loop = compose(ReducedPlant(), CTRL, CircleReference(), lag=True)
    A = loop.records(n=1)
    A["options"]["tau"] = -1                      # a row edited as struct-of-arrays, bypassing PlantOptions
    with pytest.raises(ParameterError, match="tau"):
        simulate_batch(loop, np.zeros((1, 5)), 1.0, args=A)


@pytest.mark.parametrize("field, value, flag", [("tau", 0.1, "lag"), ("noise_v", 0.01, "noise"),
                                                ("u_max", 10.0, "limits"), ("delta_max", 1.0, "limits")])
def test_record_options_the_loop_is_not_built_for_are_refused(field, value, flag):
    """An edited record asking for lag, noise or limits the loop lacks would be silently ignored: refused."""
    loop = compose(ReducedPlant(), CTRL, CircleReference())
    A = loop.records(n=3)
    A["options"][field][2] = value
    with pytest.raises(ParameterError, match=rf"run 2 asks for {flag}.*compose\(\.\.\., {flag}=True\)"):
        simulate_batch(loop, np.zeros((3, 5)), 1.0, args=A)


@pytest.mark.parametrize("base", [ReducedPlant(), slow(ConstrainedPlant()), slow(UnconstrainedPlant(AUVParams(D_v=-1990.0)))],
                         ids=["reduced", "constrained", "unconstrained"])
def test_scipy_path_with_plant_options_matches_the_engine_with_every_option(base):
    """Two paths for the same options: SciPy DOP853 on the loop's Python functions, and the numba kernels."""
    po = PlantOptions(tau=0.1, u_max=40.0, delta_max=3.0, current=(0.1, -0.05), noise_q=0.01, noise_theta=0.005,
                      noise_v=0.01, noise_r=0.01, noise_dt=0.05, seed=99)
    ref = simulate(base, CTRL, CircleReference(), [0] * 5, 10.0, dt_out=0.05, plant_options=po,
                   integrator=ScipyIntegrator("DOP853", rtol=1e-11, atol=1e-12))
    fast = simulate_fast(base, CTRL, CircleReference(), [0] * 5, 10.0, dt_out=0.05, options=TIGHT, plant_options=po)
    assert ref.ok and fast.ok
    print(f"{base.name}: |dq| {np.abs(fast.q - ref.q).max():.2e} |dv| {np.abs(fast.v - ref.v).max():.2e} "
          f"|dubar| {np.abs(fast.ubar - ref.ubar).max():.2e} "
          f"|dubar_applied| {np.abs(fast.ubar_applied - ref.ubar_applied).max():.2e} "
          f"|de1| {np.abs(fast.e1 - ref.e1).max():.2e} |dlam| {np.abs(fast.lam - ref.lam).max():.2e}")
    assert np.abs(fast.q - ref.q).max() < 1e-7
    assert np.abs(fast.v - ref.v).max() < 1e-7
    assert np.abs(fast.ubar - ref.ubar).max() < 1e-5          # the law on the same noisy measurement
    assert np.abs(fast.ubar_applied - ref.ubar_applied).max() < 1e-5
    assert np.abs(fast.e1 - ref.e1).max() < 1e-7              # the true error on both paths
    assert np.abs(fast.lam - ref.lam).max() < 1e-5


def test_plant_options_validate():
    """What ShapedPlant refused: a base that is not a plant, options that are not PlantOptions, and options
    a plant cannot take (the current and limits are options, not UnconstrainedPlant arguments)."""
    with pytest.raises(ParameterError, match="plant protocol"):
        compose("reduced", CTRL, CircleReference(), PlantOptions())
    with pytest.raises(ParameterError, match="PlantOptions"):
        compose(ReducedPlant(), CTRL, CircleReference(), {"tau": 0.1})
    with pytest.raises(TypeError):
        UnconstrainedPlant(current=(0.1, 0.0))
    with pytest.raises(ParameterError, match="needs a loop built with it"):
        compose(ReducedPlant(), CTRL, CircleReference()).args_for(options=PlantOptions(tau=0.1))


@pytest.mark.slow                           # compiles a loop of its own (20-50 s cold): with -m slow
def test_terminal_hold_switches_on_the_measurement_on_both_paths():
    """With sensor noise the hold engages when the *measured* |e1| reaches tol, on SciPy and on the engine."""
    po = PlantOptions(noise_q=2e-3, noise_theta=1e-3, noise_dt=0.05, seed=4)
    ctrl = GeometricController(terminal=TerminalHold(tol=1e-2))
    ref = simulate(ReducedPlant(), ctrl, PointReference((5.0, -5.0)), [0] * 5, 15.0, dt_out=0.05, plant_options=po,
                   integrator=ScipyIntegrator("DOP853", rtol=1e-11, atol=1e-12))
    fast = simulate_fast(ReducedPlant(), ctrl, PointReference((5.0, -5.0)), [0] * 5, 15.0, dt_out=0.05,
                         options=TIGHT, plant_options=po)
    clean = simulate_fast(ReducedPlant(), ctrl, PointReference((5.0, -5.0)), [0] * 5, 15.0, dt_out=0.05,
                          options=TIGHT)
    assert ref.ok and fast.ok and ref.events and fast.mode[-1] == 1
    t_ref = ref.events[0][0]
    t_fast = fast.t[np.argmax(fast.mode == 1)]
    print(f"hold engaged: SciPy t = {t_ref:.6f}, engine's first hold sample t = {t_fast:.2f}; "
          f"|dq| {np.abs(fast.q - ref.q).max():.2e}")
    assert abs(t_fast - t_ref) <= 0.05 + 1e-9                       # same output sample
    assert np.abs(fast.q - ref.q).max() < 1e-7
    assert np.abs(fast.q - clean.q).max() > 1e-4                    # the noise did change the run
