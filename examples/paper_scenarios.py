"""Run the paper's two scenarios on the constrained plant and print what a reader checks.

    python examples/paper_scenarios.py
"""
from nhtrack import (CircleReference, ConstrainedPlant, GeometricController, PointReference, ScipyIntegrator,
                     TerminalHold, simulate)
from nhtrack.metrics import fit_exponential_rate

integ = ScipyIntegrator("DOP853", rtol=1e-10, atol=1e-9)
for name, ref, ctrl, T in [("circle", CircleReference(), GeometricController(), 20.0),
                           ("point, law as printed", PointReference((5, -5)), GeometricController(), 20.0),
                           ("point, terminal hold", PointReference((5, -5)),
                            GeometricController(terminal=TerminalHold(tol=1e-3)), 60.0)]:
    res = simulate(ConstrainedPlant(), ctrl, ref, [0, 0, 0, 0, 0], T, integrator=integ)
    fit = fit_exponential_rate(res.t, res.e1_norm)
    print(f"{name:24s} {res.status.name:3s} |e1|(T)={res.e1_norm[-1]:.2e} m  rate={fit.rate:.4f}/s  "
          f"max|lambda|={abs(res.lam).max():.2f}  drift={res.drift:.1e}  events={res.events}")
