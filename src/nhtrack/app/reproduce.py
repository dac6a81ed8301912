"""``nhtrack reproduce``: the paper's Figs. 1-6, a model-mismatch Fig. 5b and a summary with measured numbers."""
from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .. import markdown
from ..control.gains import DEFAULT_GAINS, Gains
from ..control.geometric import GeometricController
from ..control.terminal import NoTerminal, TerminalHold
from ..errors import SimulationError
from ..fileio import OutputSet, check_output_dir
from ..results import SimResult
from ..solvers.scipy_ivp import ScipyIntegrator
from ..solvers.simulate import simulate
from ..metrics import fit_exponential_rate
from ..vehicles.auv.params import AUVParams
from ..vehicles.auv.plants import ReducedPlant
from ..figures import U2_MASK_BELOW, fig_configuration, fig_control, fig_output_error, png_bytes
from .scenarios import get_scenario

__all__ = ["reproduce", "paper_figures", "ReproduceReport", "REPRO_INTEGRATOR", "MISMATCH",
           "STEADY_WINDOW", "MIN_FIT_SECONDS", "MIN_FIT_SAMPLES"]

#: Integrator of the reproduction: DOP853 at rtol 1e-10. atol 1e-9 keeps the
#: point run affordable where |w| -> 0 makes the right-hand side noisy.
REPRO_INTEGRATOR = ScipyIntegrator("DOP853", rtol=1e-10, atol=1e-9)

#: The mismatch run (Fig. 5b): the plant's parameters are the controller's scaled by ``1 + rel``.
MISMATCH = {"D_r": 0.1}

#: Steady error: RMS and max of |e1| over the last this many seconds of a run.
STEADY_WINDOW = 10.0

#: A fitted rate (and its R^2) is printed only for a fit window of at least this long and this many samples.
MIN_FIT_SECONDS, MIN_FIT_SAMPLES = 1.0, 10

DASH = "\u2013"  # en dash: no value


@dataclass
class ReproduceReport:
    out_dir: Path
    figures: list[Path]
    summary: Path
    runs: dict[str, SimResult]
    wall: dict[str, float]


def _run(name: str, ctrl: GeometricController, t_final: float | None = None,
         x0=None, integrator: ScipyIntegrator = REPRO_INTEGRATOR,
         plant_params: AUVParams | None = None) -> tuple[SimResult, float]:
    """One scenario; the plant has the controller's model unless ``plant_params`` is given."""
    sc = get_scenario(name)
    t0 = time.perf_counter()
    plant = ReducedPlant(plant_params or ctrl.model.params)
    res = simulate(plant, ctrl, sc.reference, sc.start(len(plant.q_names) + len(plant.v_names)) if x0 is None else x0,
                   t_final or sc.t_final, dt_out=0.01,
                   integrator=integrator)
    return res, time.perf_counter() - t0


def _mismatch_label(rel: dict[str, float] = MISMATCH) -> str:
    return ", ".join(f"{k} {v:+.0%}" for k, v in rel.items()).replace("%", " %")


def paper_figures(runs: dict[str, SimResult], hold_tol: float = 1e-3) -> list[tuple[Figure, str]]:
    """Figs. 1-6 and Fig. 5b, with their file names, from the runs of :func:`reproduce`.

    Needs ``point``, ``point_hold_60`` (its tolerance ``hold_tol``), ``circle`` and
    ``circle_mismatch``; sets their legend labels (``meta["label"]``).
    """
    runs["point"].meta["label"] = "(law as printed)"
    runs["circle"].meta["label"] = ""
    runs["circle_mismatch"].meta["label"] = f"(plant {_mismatch_label()})"
    runs["point_hold_60"].meta.update(label="terminal hold", hold_tol=hold_tol)
    circle_ref = get_scenario("circle").reference.sample(runs["circle"].t)[:, 0, :]
    pt = np.array(get_scenario("point").reference.point)[None, :]
    mis = _mismatch_label()
    return [
        (fig_configuration(runs["point"], "Fig. 1: configuration, stabilization", pt),
         "fig1_point_configuration.png"),
        (fig_output_error(runs["point"], "Fig. 2: output error, stabilization", hold=runs["point_hold_60"]),
         "fig2_point_output_error.png"),
        (fig_control(runs["point"], r"Fig. 3: control $\hat u$, stabilization"), "fig3_point_control.png"),
        (fig_configuration(runs["circle"], "Fig. 4: configuration, tracking", circle_ref),
         "fig4_circle_configuration.png"),
        (fig_output_error(runs["circle"], "Fig. 5: output error, tracking"), "fig5_circle_output_error.png"),
        (fig_output_error(runs["circle_mismatch"],
                          f"Fig. 5b: output error, tracking, plant {mis} against the controller's model",
                          {"exact model (Fig. 5)": runs["circle"]}),
         "fig5b_circle_mismatch_output_error.png"),
        (fig_control(runs["circle"], r"Fig. 6: control $\hat u$, tracking"), "fig6_circle_control.png"),
    ]


def reproduce(out_dir: str | Path = "figures", gains: Gains = DEFAULT_GAINS,
              params: AUVParams | None = None, hold_tol: float = 1e-3, files: OutputSet | None = None) -> ReproduceReport:
    """Run both scenarios of Section 6 and write Figs. 1-6, Fig. 5b (model mismatch) and ``summary.md``.

    The files are one :class:`~nhtrack.fileio.OutputSet`: all old or all new after any failure or kill.
    Given ``files``, they are staged there and the caller commits (with its own files, the animations);
    else they are committed here.
    """
    out = check_output_dir(out_dir, "reproduce out_dir")      # a file in the way: one line, before any run
    params = params or AUVParams()
    printed = GeometricController(gains, params, NoTerminal())
    hold = GeometricController(gains, params, TerminalHold(tol=hold_tol))
    runs, wall = {}, {}
    runs["point"], wall["point"] = _run("point", printed)
    runs["point_hold"], wall["point_hold"] = _run("point", hold)
    runs["point_hold_60"], wall["point_hold_60"] = _run("point", hold, t_final=60.0)
    runs["circle"], wall["circle"] = _run("circle", printed)
    # the paper's "slight steady state error, due to modelling inaccuracies": the plant differs from the model
    runs["circle_mismatch"], wall["circle_mismatch"] = _run("circle", printed,
                                                            plant_params=params.perturbed(MISMATCH))
    # fast arrival: start 0.1 m short of the target, heading at it, at 1 m/s
    fast_x0 = (5 - 0.1 / np.sqrt(2), -5 + 0.1 / np.sqrt(2), -np.pi / 4, 1.0, 0.0)
    # the printed law meets |w| = 0 there; a step budget bounds the integrator's struggle
    budget = ScipyIntegrator("DOP853", rtol=1e-10, atol=1e-9, max_steps=5000)
    runs["point_fast"], wall["point_fast"] = _run("point", printed, x0=fast_x0, integrator=budget)
    runs["point_fast_hold"], wall["point_fast_hold"] = _run("point", hold, x0=fast_x0)
    for name in ("point", "point_hold", "point_hold_60", "circle", "circle_mismatch", "point_fast_hold"):
        r = runs[name]
        if r.t.size < 2 or not r.ok:
            raise SimulationError(f"the paper's run {name!r} cannot be simulated with these parameters and gains "
                                  f"({r.status.name}: {r.message}); check their magnitudes")
    rendered = [(out / fname, png_bytes(fig, dpi=110)) for fig, fname in paper_figures(runs, hold_tol)]
    summary = out / "summary.md"
    with contextlib.ExitStack() as stack:
        staged = files if files is not None else stack.enter_context(OutputSet())
        for path, data in rendered:
            staged.write(path, data, "a figure")
        staged.write(summary, _summary_text(runs, wall, gains, params, hold_tol), "summary.md")
        if files is None:
            staged.commit()
    return ReproduceReport(out, [path for path, _ in rendered], summary, runs, wall)


def steady_error(r: SimResult, window: float = STEADY_WINDOW) -> tuple[float, float]:
    """RMS and max of |e1| over the last ``window`` seconds; nan when the run is shorter than the window."""
    if r.t.size == 0 or r.t[-1] - r.t[0] < window:
        return float("nan"), float("nan")
    e = r.e1_norm[r.t >= r.t[-1] - window]
    return float(np.sqrt(np.mean(e**2))), float(e.max())


def _num(x: float, fmt: str) -> str:
    return format(x, fmt) if math.isfinite(x) else DASH


def _row(name: str, r: SimResult, wall: float) -> str:
    fit = fit_exponential_rate(r.t, r.e1_norm)
    short = not (fit.n >= MIN_FIT_SAMPLES and fit.t_end - fit.t_start >= MIN_FIT_SECONDS)
    rate = DASH if short else _num(fit.rate, ".4f")
    r2 = DASH if short else _num(fit.r2, ".5f")
    window = f"[{fit.t_start:.2f}, {fit.t_end:.2f}]" if math.isfinite(fit.t_start) else DASH
    rms, emax = steady_error(r)
    e = r.e1_norm
    return [name, r.status.name, f"{r.t_stop:.4g}", f"{e[-1]:.3e}", f"{e.min():.3e}", _num(rms, '.4g'),
            _num(emax, '.4g'), rate, r2, window, f"{np.abs(r.u[:, 0]).max():.4g}", f"{np.abs(r.theta).max():.3f}",
            str(r.n_steps), f"{wall:.2f}"]


def _no_overshoot_text(point: SimResult, gains: Gains) -> str:
    """Why the paper's point case cannot overshoot, with V(0) of this run and these gains (35)."""
    v0, k3 = float(point.V[0]), gains.k3
    if not v0 < 2.0 * k3:
        return (f"Here V(0) = {v0:.3g} >= 2 k3 = {2 * k3:g}: the Lyapunov bound does not keep theta away from pi, "
                "so nothing rules out an overshoot of the point in this run.")
    return ("The paper's own point case cannot overshoot in exact arithmetic: v(0) = 0 gives "
            "e2(t) = e2(0) exp(-k2 t) <= 0, so v1 <= v1r = k1 |e1|; "
            f"V(0) = {v0:.3g} < 2 k3 = {2 * k3:g} keeps cos(theta) >= 1 - V(0)/k3 = {1 - v0 / k3:.2f}; "
            "hence d|e1|/dt = -v1 cos(theta) >= -k1 |e1| and |e1(t)| >= |e1(t0)| exp(-k1 (t - t0)) > 0.")


def _summary_text(runs, wall, gains: Gains, params: AUVParams, hold_tol: float) -> str:
    mis = _mismatch_label()
    rms, emax = steady_error(runs["circle_mismatch"])
    fit0 = fit_exponential_rate(runs["circle"].t, runs["circle"].e1_norm)
    r = runs["circle_mismatch"]
    th = np.abs(r.theta[r.t >= r.t[-1] - STEADY_WINDOW])
    lines = [
        "# nhtrack reproduce: summary",
        "",
        f"Gains (k1, k2, k3, k4) = ({gains.k1}, {gains.k2}, {gains.k3}, {gains.k4}); "
        f"slowest inner rate {gains.inner_rate():.3f}/s, outer rate {gains.outer_rate():.3f}/s.",
        f"Model: m={params.m}, l={params.l}, Izz={params.Izz:.5f}, drag_sign={params.drag_sign}; "
        f"plant = controller model (reduced plant, Eqs. (18), (20)), except in the mismatch row "
        f"(plant {mis}, controller nominal).",
        f"Integrator: {REPRO_INTEGRATOR.method}, rtol={REPRO_INTEGRATOR.rtol:g}, atol={REPRO_INTEGRATOR.atol:g}.",
        "",
        f"T is where the run ended. The last-{STEADY_WINDOW:g}-s columns are the RMS and the max of |e1| over "
        f"the last {STEADY_WINDOW:g} s ({DASH} for a run shorter than that): a steady error where |e1| has "
        "settled, the tail of the transient where it still decays. "
        "The rate is the slope of log|e1| fitted where 1e-7 <= |e1| <= 1e-1 (first stretch); "
        f"rate and R^2 are {DASH} when that window is shorter than {MIN_FIT_SECONDS:g} s or "
        f"{MIN_FIT_SAMPLES} samples (or empty: the error never fell below 1e-1).",
        "",
        *markdown.table(
            ["run", "status", "T [s]", "final |e1| [m]", "min |e1| [m]", f"RMS |e1|, last {STEADY_WINDOW:g} s [m]",
             f"max |e1|, last {STEADY_WINDOW:g} s [m]", "fitted rate [1/s]", "R^2", "fit window [s]", "max u1 [N]",
             "max |theta| [rad]", "steps", "wall [s]"],
            [_row("point, law as printed (Figs. 1-3)", runs["point"], wall["point"]),
             _row(f"point, terminal hold tol={hold_tol:g}", runs["point_hold"], wall["point_hold"]),
             _row(f"point, terminal hold tol={hold_tol:g}, 60 s (Fig. 2, right)", runs["point_hold_60"],
                  wall["point_hold_60"]),
             _row("circle (Figs. 4-6)", runs["circle"], wall["circle"]),
             _row(f"circle, plant {mis} (Fig. 5b)", runs["circle_mismatch"], wall["circle_mismatch"]),
             _row("fast arrival (0.1 m, 1 m/s), law as printed", runs["point_fast"], wall["point_fast"]),
             _row("fast arrival, terminal hold", runs["point_fast_hold"], wall["point_fast_hold"])]),
        "",
        "Steady error. The paper reports \"a slight steady state error, due to modelling inaccuracies\" in "
        "Figs. 4-6. With the exact model there is none to see: the feedback (22) with the exact model cancels "
        "f exactly, leaving v' = u_hat, so the closed loop is (24)-(25) under u_hat and e1 decays "
        f"exponentially (above: on the circle |e1| falls at {_num(fit0.rate, '.4f')}/s to "
        f"{runs['circle'].e1_norm[-1]:.2e} m at t = {runs['circle'].t[-1]:g} s, with no floor). An error needs a plant that differs from the model. In the mismatch row the plant's "
        f"yaw drag is {mis} off the controller's (the controller keeps the nominal model): the uncancelled "
        "drag acts on the yaw acceleration as a constant disturbance on the circle (yaw rate 1 rad/s), the "
        f"heading loop settles at a constant error abs(theta) = {np.median(th):.4f} rad, and the vehicle "
        f"follows the circle with a constant steady error of RMS {_num(rms, '.4g')} m, max "
        f"{_num(emax, '.4g')} m over the last {STEADY_WINDOW:g} s (Fig. 5b).",
        "",
        f"Figures: Fig. 2's right panel is the terminal hold over 60 s (identical to the law as printed "
        f"before the switch); in Figs. 3 and 6 u2 is not drawn where u1 < {U2_MASK_BELOW:g} N, where "
        "atan2(ubar2, ubar1) is the angle of rounding noise.",
        "",
        "Fast arrival: the vehicle starts 0.1 m short of the point, heading at it at 1 m/s. "
        "The law as printed must overshoot, and at the target |w| = 0, where q3r = angle(w) is undefined "
        "and q3r' = (w x w')/|w|^2 blows up: the adaptive integrator cannot step across and the run "
        "stops with a status (it never returns NaNs; a pass at speed is no arrival, so not REACHED). The "
        "terminal hold reverses along the held axis instead.",
        "",
        _no_overshoot_text(runs["point"], gains),
        "",
    ]
    return "\n".join(lines)
