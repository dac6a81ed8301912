"""``nhtrack reproduce``: the paper's Figs. 1-6 and a summary with measured numbers."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .analysis.metrics import fit_exponential_rate
from .control.geometric import GeometricController
from .control.terminal import NoTerminal, TerminalHold
from .params import DEFAULT_GAINS, AUVParams, Gains
from .plots import fig_configuration, fig_control, fig_output_error
from .scenarios import get_scenario
from .sim.plants import ReducedPlant
from .sim.result import SimResult
from .sim.simulate import ScipyIntegrator, simulate

__all__ = ["reproduce", "ReproduceReport", "REPRO_INTEGRATOR"]

#: Integrator of the reproduction: DOP853 at rtol 1e-10. atol 1e-9 keeps the
#: point run affordable where |w| -> 0 makes the right-hand side noisy.
REPRO_INTEGRATOR = ScipyIntegrator("DOP853", rtol=1e-10, atol=1e-9)


@dataclass
class ReproduceReport:
    out_dir: Path
    figures: list[Path]
    summary: Path
    runs: dict[str, SimResult]
    wall: dict[str, float]


def _run(name: str, ctrl: GeometricController, t_final: float | None = None,
         x0=None, integrator: ScipyIntegrator = REPRO_INTEGRATOR) -> tuple[SimResult, float]:
    sc = get_scenario(name)
    t0 = time.perf_counter()
    res = simulate(ReducedPlant(ctrl.model), ctrl, sc.reference,
                   sc.x0 if x0 is None else x0, t_final or sc.t_final, dt_out=0.01,
                   integrator=integrator)
    return res, time.perf_counter() - t0


def reproduce(out_dir: str | Path = "figures", gains: Gains = DEFAULT_GAINS,
              params: AUVParams | None = None, hold_tol: float = 1e-3) -> ReproduceReport:
    """Run both scenarios of Section 6 and write Figs. 1-6 and ``summary.md``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = params or AUVParams()
    printed = GeometricController(gains, params, NoTerminal())
    hold = GeometricController(gains, params, TerminalHold(tol=hold_tol))
    runs, wall = {}, {}
    runs["point"], wall["point"] = _run("point", printed)
    runs["point_hold"], wall["point_hold"] = _run("point", hold)
    runs["point_hold_60"], wall["point_hold_60"] = _run("point", hold, t_final=60.0)
    runs["circle"], wall["circle"] = _run("circle", printed)
    # fast arrival: start 0.1 m short of the target, heading at it, at 1 m/s
    fast_x0 = (5 - 0.1 / np.sqrt(2), -5 + 0.1 / np.sqrt(2), -np.pi / 4, 1.0, 0.0)
    # the printed law meets |w| = 0 there; a step budget bounds the integrator's struggle
    budget = ScipyIntegrator("DOP853", rtol=1e-10, atol=1e-9, max_steps=5000)
    runs["point_fast"], wall["point_fast"] = _run("point", printed, x0=fast_x0, integrator=budget)
    runs["point_fast_hold"], wall["point_fast_hold"] = _run("point", hold, x0=fast_x0)
    runs["point"].meta["label"] = "(law as printed)"
    runs["circle"].meta["label"] = ""

    circle_ref = get_scenario("circle").reference.sample(runs["circle"].t)[:, 0, :]
    pt = np.array(get_scenario("point").reference.point)[None, :]
    figs = [
        (fig_configuration(runs["point"], "Fig. 1: configuration, stabilization", pt), "fig1_point_configuration.png"),
        (fig_output_error(runs["point"], "Fig. 2: output error, stabilization",
                          {"terminal hold": runs["point_hold"]}), "fig2_point_output_error.png"),
        (fig_control(runs["point"], r"Fig. 3: control $\hat u$, stabilization"), "fig3_point_control.png"),
        (fig_configuration(runs["circle"], "Fig. 4: configuration, tracking", circle_ref), "fig4_circle_configuration.png"),
        (fig_output_error(runs["circle"], "Fig. 5: output error, tracking"), "fig5_circle_output_error.png"),
        (fig_control(runs["circle"], r"Fig. 6: control $\hat u$, tracking"), "fig6_circle_control.png"),
    ]
    paths = []
    for fig, fname in figs:
        p = out / fname
        fig.savefig(p, dpi=110)
        paths.append(p)
    summary = out / "summary.md"
    summary.write_text(_summary_text(runs, wall, gains, params, hold_tol))
    return ReproduceReport(out, paths, summary, runs, wall)


def _row(name: str, r: SimResult, wall: float) -> str:
    fit = fit_exponential_rate(r.t, r.e1_norm)
    e = r.e1_norm
    return (f"| {name} | {r.status.name} | {r.t[-1]:.0f} | {e[-1]:.3e} | {e.min():.3e} | "
            f"{fit.rate:.4f} | {fit.r2:.5f} | [{fit.t_start:.2f}, {fit.t_end:.2f}] | "
            f"{np.abs(r.u[:, 0]).max():.4g} | {np.abs(r.theta).max():.3f} | {r.n_steps} | {wall:.2f} |")


def _summary_text(runs, wall, gains: Gains, params: AUVParams, hold_tol: float) -> str:
    lines = [
        "# nhtrack reproduce: summary",
        "",
        f"Gains (k1, k2, k3, k4) = ({gains.k1}, {gains.k2}, {gains.k3}, {gains.k4}); "
        f"slowest inner rate {gains.inner_rate():.3f}/s, outer rate {gains.outer_rate():.3f}/s.",
        f"Model: m={params.m}, l={params.l}, Izz={params.Izz:.5f}, drag_sign={params.drag_sign}; "
        f"plant = controller model (reduced plant, Eqs. (18), (20)).",
        f"Integrator: {REPRO_INTEGRATOR.method}, rtol={REPRO_INTEGRATOR.rtol:g}, atol={REPRO_INTEGRATOR.atol:g}.",
        "",
        "The rate is the slope of log|e1| fitted where 1e-7 <= |e1| <= 1e-1 (first stretch).",
        "",
        "| run | status | T [s] | final abs(e1) [m] | min abs(e1) [m] | fitted rate [1/s] | R^2 | fit window [s] | max u1 [N] | max abs(theta) [rad] | steps | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        _row("point, law as printed (Figs. 1-3)", runs["point"], wall["point"]),
        _row(f"point, terminal hold tol={hold_tol:g}", runs["point_hold"], wall["point_hold"]),
        _row(f"point, terminal hold tol={hold_tol:g}, 60 s", runs["point_hold_60"], wall["point_hold_60"]),
        _row("circle (Figs. 4-6)", runs["circle"], wall["circle"]),
        _row("fast arrival (0.1 m, 1 m/s), law as printed", runs["point_fast"], wall["point_fast"]),
        _row("fast arrival, terminal hold", runs["point_fast_hold"], wall["point_fast_hold"]),
        "",
        "Fast arrival: the vehicle starts 0.1 m short of the point, heading at it at 1 m/s. "
        "The law as printed must overshoot, and at the target |w| = 0, where q3r = angle(w) is undefined "
        "and q3r' = (w x w')/|w|^2 blows up: the adaptive integrator cannot step across and the run "
        "stops with a status (it never returns NaNs). The terminal hold reverses along the held axis instead.",
        "",
        "The paper's own point case cannot overshoot in exact arithmetic: v(0) = 0 gives "
        "e2(t) = e2(0) exp(-k2 t) <= 0, so v1 <= v1r = k1 |e1|; V(0) = 7.57 < 2 k3 keeps cos(theta) >= 0.70; "
        "hence d|e1|/dt = -v1 cos(theta) >= -k1 |e1| and |e1(t)| >= |e1(t0)| exp(-k1 (t - t0)) > 0.",
        "",
    ]
    return "\n".join(lines)
