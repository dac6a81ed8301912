"""The DAE path (IDAS via CasADi) against the eliminated ODE and the reduced ODE."""
import math

import numpy as np
import pytest

pytest.importorskip("casadi", reason="the DAE path needs the optional extra nhtrack[dae] (CasADi)")

from nhtrack import (CallableReference, CircleReference, ConstrainedPlant, GeometricController,  # noqa: E402
                     ParameterError, PointReference, ReducedPlant, ScipyIntegrator, Status, TerminalHold,
                     simulate)
from nhtrack import DAEPlant, IdasIntegrator  # noqa: E402
from nhtrack.vehicles.symbolic.plants import SymbolicConstrainedPlant, SymbolicDAEPlant, SymbolicPlant  # noqa: E402

IDAS = IdasIntegrator(rtol=1e-8, atol=1e-10)
ODE = ScipyIntegrator(rtol=1e-8, atol=1e-10)


@pytest.fixture(scope="module")
def circle100():
    ctrl = GeometricController()
    return {name: simulate(pl, ctrl, CircleReference(), [0] * 5, 100.0, dt_out=0.05, integrator=integ)
            for name, pl, integ in (("dae", DAEPlant(), IDAS), ("ode", ConstrainedPlant(), ODE),
                                    ("reduced", ReducedPlant(), ODE))}


@pytest.mark.parametrize("other", ["ode", "reduced"])
def test_dae_agrees_with_odes_on_100s_circle(circle100, other):
    d, o = circle100["dae"], circle100[other]
    assert d.ok and o.ok and d.t.size == o.t.size
    print(f"dae vs {other}: |dq| {np.abs(d.q - o.q).max():.2e} |dlam| {np.abs(d.lam - o.lam).max():.2e}")
    assert np.abs(d.q - o.q).max() <= 1e-6
    assert np.abs(d.lam - o.lam).max() <= 1e-6
    assert np.abs(d.lam).max() > 1.0               # lambda is a real, non-trivial force


def test_constraint_drift(circle100):
    assert circle100["dae"].drift <= 1e-9
    assert circle100["ode"].drift <= 1e-9


def test_dae_lambda_is_the_algebraic_variable(circle100):
    d = circle100["dae"]
    assert "lam_all" in d.meta and d.meta["lam_all"].shape == (d.t.size, 1)
    np.testing.assert_array_equal(d.lam, d.meta["lam_all"][:, 0])


def test_baumgarte_pulls_back_an_inconsistent_start():
    x0 = [0, 0, 0, 0.0, 0.01, 0.0]            # eta2(0) = 0.01 violates A q' = 0
    free = simulate(ConstrainedPlant(), GeometricController(), CircleReference(), x0, 10.0, integrator=ODE)
    stab = simulate(ConstrainedPlant(baumgarte=5.0), GeometricController(), CircleReference(), x0, 10.0,
                    integrator=ODE)
    dae = simulate(DAEPlant(baumgarte=5.0), GeometricController(), CircleReference(), x0, 10.0, integrator=IDAS)
    assert free.eta2[-1] == pytest.approx(0.01, abs=1e-12)          # eta2' = 0: the error stays
    assert abs(stab.eta2[-1]) < 1e-12 and abs(stab.eta2[100]) == pytest.approx(0.01 * math.exp(-5.0), rel=1e-5)
    assert abs(dae.eta2[-1]) < 1e-12
    assert ConstrainedPlant().baumgarte == 0.0
    with pytest.raises(ParameterError, match="baumgarte"):
        ConstrainedPlant(baumgarte=-1.0)


def test_dae_terminal_event_matches_ode():
    ctrl = GeometricController(terminal=TerminalHold(tol=1e-3))
    d = simulate(DAEPlant(), ctrl, PointReference(), [0] * 5, 30.0, integrator=IDAS)
    o = simulate(ConstrainedPlant(), ctrl, PointReference(), [0] * 5, 30.0, integrator=ScipyIntegrator(rtol=1e-10))
    assert d.ok and len(d.events) == 1
    assert d.events[0][0] == pytest.approx(o.events[0][0], abs=1e-6)
    assert np.abs(d.q - o.q).max() < 1e-6 and d.e1_norm[-1] < 1e-9


def test_dae_failure_has_status_and_time():
    """A fast arrival that passes 1 mm beside the point under the law as printed: angle(w) turns at
    unbounded speed there and IDAS gives up, with its own flag, the time, and finite rows up to it."""
    x0 = (5 - 0.1 / math.sqrt(2), -5 + 0.1 / math.sqrt(2) + 0.001, -math.pi / 4, 1.0, 0.0)
    d = simulate(DAEPlant(), GeometricController(), PointReference(), x0, 5.0,
                 integrator=IdasIntegrator(max_num_steps=2000))
    assert d.status == Status.MAX_STEPS and "IDA_TOO_MUCH_WORK" in d.message
    assert 0 < d.t_stop < 20 and np.all(np.isfinite(d.q)) and d.t[-1] <= d.t_stop


def test_a_failed_chunk_keeps_the_samples_before_the_failure(capfd):
    """A reference that blows up at t = 1 inside the first 2 s chunk: the rows up to it are kept, t_stop is
    the last sample IDAS reached, and SUNDIALS' own text goes into the message, not to the terminal."""
    from nhtrack import ExpressionReference
    capfd.readouterr()
    d = simulate(DAEPlant(), GeometricController(), ExpressionReference("1/(t - 1)", "t"), [0] * 5, 2.0,
                 dt_out=0.01)
    cap = capfd.readouterr()                          # the process's file descriptors, not only sys.stdout
    assert not d.ok and 0.95 <= d.t_stop < 1.0 and d.t[-1] == d.t_stop and d.t.size >= 96
    assert cap.out == "" and cap.err == "" and "IDAS failed" in d.message


def test_dae_needs_closed_form_reference_and_idas():
    ref = CallableReference(lambda t: ((t, 0), (1, 0), (0, 0), (0, 0)))
    with pytest.raises(ParameterError, match="closed-form reference"):
        simulate(DAEPlant(), GeometricController(), ref, [0] * 5, 1.0)
    with pytest.raises(ParameterError, match="IdasIntegrator"):
        simulate(DAEPlant(), GeometricController(), CircleReference(), [0] * 5, 1.0, integrator=ODE)


@pytest.mark.parametrize("name, params", [("unicycle", ()), ("knife_edge", {"g": 9.81, "alpha": 0.3})])
def test_symbolic_systems_three_paths(compiled, name, params):
    m = compiled[name]
    ctrl = GeometricController(model=m.bind(params))
    red = simulate(SymbolicPlant(m, params), ctrl, CircleReference(), [0] * 5, 20.0,
                   integrator=ScipyIntegrator(rtol=1e-10, atol=1e-12))
    ode = simulate(SymbolicConstrainedPlant(m, params), ctrl, CircleReference(), [0] * 5, 20.0,
                   integrator=ScipyIntegrator(rtol=1e-10, atol=1e-12))
    dae = simulate(SymbolicDAEPlant(m, params, baumgarte=10.0), ctrl, CircleReference(), [0] * 5, 20.0,
                   integrator=IdasIntegrator(rtol=1e-9, atol=1e-11))
    for r in (ode, dae):
        assert r.ok
        print(f"{name} {r.meta['plant']} vs reduced: |dq| {np.abs(r.q - red.q).max():.2e} "
              f"|dlam| {np.abs(r.lam - red.lam).max():.2e} drift {r.drift:.2e}")
        assert np.abs(r.q - red.q).max() < 1e-6
        assert np.abs(r.lam - red.lam).max() < 1e-6
    assert ode.drift < 1e-9 and dae.drift < 5e-8     # (q, qdot) DAE: drift at the tolerance level
