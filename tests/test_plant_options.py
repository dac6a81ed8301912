"""Plant options on the compiled engine: limits, lag, current, noise, the unconstrained plant.

Each is cross-checked against an independent path: the SciPy ``simulate`` with
a plant written here in plain Python, or a second integrator, or a statistic.
"""
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from nhtrack import (AUVParams, CircleReference, ConstrainedPlant, GeometricController, ParameterError, PointReference,
                     ReducedPlant, ScipyIntegrator, Status, simulate)
from nhtrack.backend import jit
from nhtrack.model.auv import reduced_rhs, saturate_thrust
from nhtrack.params import PlantOptions
from nhtrack.sim import UnconstrainedPlant, noise
from nhtrack.sim.fast import EngineOptions, simulate_batch, simulate_fast

TIGHT = EngineOptions(rtol=1e-10, atol=1e-12)
SCIPY = ScipyIntegrator("DOP853", rtol=1e-10, atol=1e-12)
CTRL = GeometricController()


@dataclass(frozen=True)
class LaggedReducedPlant(ReducedPlant):
    """Reference implementation: reduced plant in a current, with limits and a lag, state (q, v, ubar_a)."""

    tau: float = 0.2
    current: tuple = (0.0, 0.0)
    u_max: float = np.inf
    delta_max: float = np.pi
    name: ClassVar[str] = "lagged"

    def rhs(self, t, x, ubar, p):
        s = saturate_thrust(ubar[0], ubar[1], self.u_max, self.delta_max)
        d = reduced_rhs(x[2], x[3], x[4], x[5], x[6], p)
        return np.array([d[0] + self.current[0], d[1] + self.current[1], d[2], d[3], d[4],
                         (s[0] - x[5]) / self.tau, (s[1] - x[6]) / self.tau])

    def initial_state(self, x0):
        return np.concatenate([np.asarray(x0, float), [0.0, 0.0]])


def test_unconstrained_plant_with_current_and_limits_matches_scipy():
    plant = UnconstrainedPlant(AUVParams(D_v=-19.9 * 100), current=(0.2, -0.1), u_max=20.0, delta_max=1.2)
    ref = simulate(plant, CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, integrator=SCIPY)
    fast = simulate_fast(plant, CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, options=TIGHT)
    assert ref.ok and fast.ok
    assert np.abs(fast.q - ref.q).max() < 1e-7
    assert np.abs(fast.v - ref.v).max() < 1e-7
    assert np.abs(fast.eta2 - ref.eta2).max() < 1e-7
    u1 = np.hypot(*fast.ubar_applied.T)
    assert u1.max() <= 20.0 + 1e-9 and np.hypot(*fast.ubar.T).max() > 20.0     # the limit was active


def test_lag_current_and_limits_match_a_plain_python_plant():
    kw = dict(tau=0.15, current=(0.1, 0.05), u_max=25.0, delta_max=3.0)    # both limits active at times
    po, lp = PlantOptions(**kw), LaggedReducedPlant(**kw)
    ref = simulate(lp, CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, integrator=SCIPY)
    fast = simulate_fast(ReducedPlant(), CTRL, CircleReference(), [0] * 5, 15.0, dt_out=0.05, options=TIGHT,
                         plant_options=po)
    assert ref.ok and fast.ok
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
    assert 0.9 < slope < 1.1


def test_default_options_leave_the_ideal_plant_bitwise():
    x0 = np.array([[0, 0, 0, 0, 0], [1, -1, 2, 0.3, 0]], float)
    a = simulate_batch(x0, 5.0, reference=CircleReference(), plant="constrained")
    b = simulate_batch(x0, 5.0, reference=CircleReference(), plant="constrained",
                       plant_options=[PlantOptions(), PlantOptions(tau=0.1)])
    assert b.X.shape[2] == 8
    assert np.array_equal(a.X[0], b.X[0, :, :6]) and np.all(b.X[0, :, 6:] == 0)
    assert not np.array_equal(a.X[1], b.X[1, :, :6])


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
    assert np.abs(a.q - c.q).max() < 1e-6
    assert np.abs(a.q - d.q).max() > 1e-3
    clean = simulate_fast(ConstrainedPlant(), CTRL, CircleReference(), [0] * 5, 10.0, options=TIGHT, dt_out=0.05)
    assert 1e-3 < np.abs(a.q - clean.q).max() < 0.2


def test_steady_error_grows_linearly_with_small_noise():
    sig = np.array([0.005, 0.01, 0.02])
    po = [PlantOptions(noise_q=s, noise_dt=0.05, seed=7) for s in sig]
    b = simulate_batch(np.zeros((3, 5)), 40.0, reference=CircleReference(), plant_options=po, dt_out=0.05,
                       options=EngineOptions(rtol=1e-8, atol=1e-10))
    rms = b.metrics(t_transient=10.0)["rms_e1"]
    assert np.all(b.ok)
    assert np.allclose(rms / sig, rms[0] / sig[0], rtol=0.03)                   # same seed: linear response


def test_batch_row_equals_single_run_with_options():
    po = PlantOptions(tau=0.1, u_max=30.0, noise_q=0.01, seed=5, current=(0.1, 0.0))
    single = simulate_fast(UnconstrainedPlant(AUVParams(D_v=-1990)), CTRL, CircleReference(), [0] * 5, 8.0,
                           dt_out=0.05, plant_options=po)
    b = simulate_batch(np.zeros((2, 5)), 8.0, reference=CircleReference(), plant="unconstrained",
                       plant_params=AUVParams(D_v=-1990), controller_params=AUVParams(), plant_options=po,
                       dt_out=0.05)
    assert np.array_equal(b.run(1).q, single.q) and np.array_equal(b.run(0).ubar, single.ubar)


def test_saturation_metrics():
    b = simulate_batch(np.zeros((2, 5)), 20.0, reference=CircleReference(), dt_out=0.05,
                       plant_options=[PlantOptions(), PlantOptions(u_max=15.0)])
    m = b.metrics(t_transient=10.0)
    assert m["sat_fraction"][0] == 0 and m["sat_fraction"][1] > 0
    assert m["max_u1"][1] <= 15.0 + 1e-9 < m["max_u1_cmd"][1]
    assert m["max_u1"][0] == m["max_u1_cmd"][0]


def test_paper_sway_damping_diverges_on_the_engine_with_a_status():
    r = simulate_fast(UnconstrainedPlant(), CTRL, CircleReference(), [0] * 5, 30.0, dt_out=0.05)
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
    row = PlantOptions().to_array()
    row[2] = -1
    with pytest.raises(ParameterError, match="tau"):
        simulate_batch(np.zeros((1, 5)), 1.0, reference=CircleReference(), plant_options=row)


@pytest.mark.parametrize("base", [ReducedPlant(), ConstrainedPlant(), UnconstrainedPlant(AUVParams(D_v=-1990.0))],
                         ids=["reduced", "constrained", "unconstrained"])
def test_shaped_plant_on_scipy_matches_the_engine_with_every_option(base):
    """Two wirings of the same options: SciPy DOP853 through ShapedPlant, and the numba kernels."""
    from nhtrack import ShapedPlant
    po = PlantOptions(tau=0.1, u_max=40.0, delta_max=3.0, current=(0.1, -0.05), noise_q=0.01, noise_theta=0.005,
                      noise_v=0.01, noise_r=0.01, noise_dt=0.05, seed=99)
    shaped = ShapedPlant(base, po)
    ref = simulate(shaped, CTRL, CircleReference(), [0] * 5, 10.0, dt_out=0.05,
                   integrator=ScipyIntegrator("DOP853", rtol=1e-11, atol=1e-12))
    fast = simulate_fast(shaped, CTRL, CircleReference(), [0] * 5, 10.0, dt_out=0.05, options=TIGHT)
    assert ref.ok and fast.ok
    assert np.abs(fast.q - ref.q).max() < 1e-7
    assert np.abs(fast.v - ref.v).max() < 1e-7
    assert np.abs(fast.ubar - ref.ubar).max() < 1e-5          # the law on the same noisy measurement
    assert np.abs(fast.ubar_applied - ref.ubar_applied).max() < 1e-5
    assert np.abs(fast.e1 - ref.e1).max() < 1e-7              # the true error on both paths
    assert np.abs(fast.lam - ref.lam).max() < 1e-5


def test_shaped_plant_validates():
    from nhtrack import ShapedPlant
    with pytest.raises(ParameterError, match="ShapedPlant.base"):
        ShapedPlant("reduced", PlantOptions())
    with pytest.raises(ParameterError, match="in options"):
        ShapedPlant(UnconstrainedPlant(current=(0.1, 0.0)), PlantOptions())
    with pytest.raises(ParameterError, match="not both"):
        simulate_fast(ShapedPlant(ReducedPlant(), PlantOptions()), CTRL, CircleReference(), [0] * 5, 1.0,
                      plant_options=PlantOptions())


def test_terminal_hold_switches_on_the_measurement_on_both_paths():
    """With sensor noise the hold engages when the *measured* |e1| reaches tol, on SciPy and on the engine."""
    from nhtrack import ShapedPlant, TerminalHold
    po = PlantOptions(noise_q=2e-3, noise_theta=1e-3, noise_dt=0.05, seed=4)
    ctrl = GeometricController(terminal=TerminalHold(tol=1e-2))
    shaped = ShapedPlant(ReducedPlant(), po)
    ref = simulate(shaped, ctrl, PointReference((5.0, -5.0)), [0] * 5, 15.0, dt_out=0.05,
                   integrator=ScipyIntegrator("DOP853", rtol=1e-11, atol=1e-12))
    fast = simulate_fast(shaped, ctrl, PointReference((5.0, -5.0)), [0] * 5, 15.0, dt_out=0.05, options=TIGHT)
    clean = simulate_fast(ReducedPlant(), ctrl, PointReference((5.0, -5.0)), [0] * 5, 15.0, dt_out=0.05,
                          options=TIGHT)
    assert ref.ok and fast.ok and ref.events and fast.mode[-1] == 1
    t_ref = ref.events[0][0]
    t_fast = fast.t[np.argmax(fast.mode == 1)]
    assert abs(t_fast - t_ref) <= 0.05 + 1e-9                       # same output sample
    assert np.abs(fast.q - ref.q).max() < 1e-7
    assert np.abs(fast.q - clean.q).max() > 1e-4                    # the noise did change the run
