"""``nhtrack compare``: every controller on every scenario, on the same plant, with the same metrics.

For each controller and scenario (docs/compare.md):

* the nominal run on the chosen plant (SciPy path), with the per-run metrics
  of :meth:`nhtrack.results.SimResult.metrics` (IAE, ISE, ITAE, control
  energy, total variation of the command, peak thrust, settling time, ...);
* a Monte-Carlo over the vehicle's parameters, each scaled by an independent
  uniform factor in ``[1 - spread, 1 + spread]`` while the controller keeps the
  nominal model: the same draws for every controller, on the batch engine
  (NMPC, whose solver is Python, runs a few of them on the SciPy path);
* the unconstrained plant with ``sway_factor`` times the paper's sway damping
  (the constraint becomes physical damping);
* a constant cross current of ``current`` m/s (along y).

The runs are independent tasks on a process pool; the table and the figures
are written when all are done (each file atomically).
"""
from __future__ import annotations

import csv
import io
import math
import os
import time
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..control.nmpc import NMPCController
from ..control.terminal import NoTerminal, TerminalHold
from .. import markdown
from ..errors import ParameterError
from ..protocols import reference_values
from ..fileio import OutputSet, check_output_dir
from ..loop.compose import compose
from ..loop.currents import ExpressionCurrent
from ..loop.options import PlantOptions
from ..registry import CONTROLLERS, PLANTS, create_controller
from ..solvers.compiled import EngineOptions, simulate_batch
from ..solvers.scipy_ivp import ScipyIntegrator
from ..solvers.simulate import simulate
from ..status import SUCCESS, Status
from ..validate import integer_in
from ..vehicles.auv.params import AUVParams
from ..workers import quiet_spawn, worker_pool
from ..figures import legend_outside
from .scenarios import get_scenario, scenario_names

__all__ = ["CompareSettings", "compare", "CompareReport", "DEFAULT_CONTROLLERS", "DEFAULT_SCENARIOS",
           "PERTURBED_FIELDS", "CSV_COLUMNS"]

DEFAULT_CONTROLLERS = ("geometric", "robust", "eso", "kanayama", "samson", "dfl", "backstepping", "nmpc")
DEFAULT_SCENARIOS = ("circle", "point", "lemniscate", "square")
#: the vehicle parameters the Monte-Carlo scales
PERTURBED_FIELDS = ("m", "l", "Izz", "X_udot", "Y_vdot", "N_rdot", "D_u", "D_v", "D_r")
#: the nominal run's metrics in the table, in this order (names of SimResult.metrics)
NOMINAL_METRICS = ("final_e1", "rms_e1", "max_e1", "iae", "ise", "itae", "control_energy", "tv_u", "max_u1",
                   "settling_time")
CSV_COLUMNS = (("controller", "scenario", "plant", "status", "converged") + NOMINAL_METRICS
               + ("mc_runs", "mc_failed", "mc_median_rms_e1", "mc_p90_rms_e1", "sway_status", "sway_rms_e1",
                  "current_status", "current_rms_e1", "solve_ms_mean", "real_time_factor", "failed_solves",
                  "verdict"))
INTEGRATOR = ScipyIntegrator("DOP853", rtol=1e-9, atol=1e-12, max_steps=150_000)
#: the Monte-Carlo's step budget per simulated second: a nominal circle takes ~45 steps/s, so a run that
#: needs 1,000 is failing (an oscillation that grows until the step size collapses); it stops as MAX_STEPS
MC_STEPS_PER_SECOND = 1_000
#: sizes refused before any work: Monte-Carlo vehicles per law, worker processes, output samples per run
MAX_MC_RUNS = 100_000
MAX_WORKERS = 64
MAX_SAMPLES_PER_RUN = 200_000


@dataclass(frozen=True)
class CompareSettings:
    """What ``nhtrack compare`` runs (validated; a bad field is one line naming it)."""

    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    plant: str = "reduced"
    params: AUVParams = field(default_factory=AUVParams)
    mc_runs: int = 1000
    mc_spread: float = 0.3
    mc_scenarios: tuple[str, ...] = ("circle",)
    nmpc_mc_runs: int = 4
    sway_factor: float = 100.0
    current: float = 0.2
    current_expr: str | None = None
    current_params: tuple[tuple[str, float], ...] = ()
    dt_out: float = 0.05
    t_transient: float = 10.0
    tol: float = 1e-2
    seed: int = 0
    workers: int = 2
    t_final: float | None = None

    @property
    def variant_current(self) -> Any:
        """The current variant's current: the formula ``current_expr``, or ``current`` m/s along y."""
        if self.current_expr is None:
            return (0.0, self.current)
        return ExpressionCurrent.parse(self.current_expr, dict(self.current_params))

    def horizon(self, scenario) -> float:
        """The runs' horizon: ``t_final``, or the scenario's own."""
        return scenario.t_final if self.t_final is None else self.t_final

    def __post_init__(self) -> None:
        for name, known, registry in (("controllers", CONTROLLERS, "nhtrack list"),
                                      ("scenarios", scenario_names(), "nhtrack list"),
                                      ("mc_scenarios", scenario_names(), "nhtrack list")):
            given = getattr(self, name)
            if isinstance(given, str) or not isinstance(given, (tuple, list)) or not all(
                    isinstance(v, str) for v in given):
                raise ParameterError(f"compare {name} must be a tuple of names such as ('circle',) (got {given!r})")
            values = tuple(given)
            bad = [v for v in values if v not in known]
            if bad or (not values and name != "mc_scenarios") or len(set(values)) != len(values):
                raise ParameterError(f"compare {name}: {', '.join(map(repr, bad)) or 'none or repeated'} "
                                     f"(choose from {', '.join(sorted(known))}; see {registry})")
            object.__setattr__(self, name, values)
        if not isinstance(self.plant, str) or self.plant not in PLANTS or self.plant == "dae":
            raise ParameterError(f"compare plant: {self.plant!r}; choose one of "
                                 f"{', '.join(sorted(p for p in PLANTS if p != 'dae'))} (ODE plants)")
        if not isinstance(self.params, AUVParams):
            raise ParameterError("compare params must be an AUVParams (--params FILE)")
        if self.current_params and self.current_expr is None:
            raise ParameterError("compare current_params are the parameters of current_expr (--current-param "
                                 "names one of --current-expr): give --current-expr too")
        if self.current_expr is not None:
            ExpressionCurrent.parse(self.current_expr, dict(self.current_params))   # refused here, not in a worker
        for name, lo, hi in (("mc_runs", 0, MAX_MC_RUNS), ("nmpc_mc_runs", 0, MAX_MC_RUNS),
                             ("workers", 1, MAX_WORKERS), ("seed", 0, 2 ** 63 - 1)):
            integer_in(f"compare {name}", getattr(self, name), lo, hi)
        for name, ok, rule in (("mc_spread", lambda v: 0 <= v < 1, "in [0, 1)"),
                               ("sway_factor", lambda v: 0 < v <= 1e4, "in (0, 1e4]"),
                               ("current", lambda v: abs(v) <= 5.0, "in [-5, 5] m/s (the vehicle moves at 5 m/s)"),
                               ("dt_out", lambda v: v > 0, "> 0"), ("t_transient", lambda v: v >= 0, ">= 0"),
                               ("tol", lambda v: v > 0, "> 0"),
                               ("t_final", lambda v: v > 0, "> 0 [s], or None for the scenarios' own")):
            if name == "t_final" and self.t_final is None:
                continue
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ParameterError(f"compare {name} must be a number (got {type(v).__name__} {v!r})")
            if not math.isfinite(v) or not ok(v):
                raise ParameterError(f"compare {name} must be {rule} (got {v!r})")
            object.__setattr__(self, name, float(v))
        self._check_horizons()

    def _check_horizons(self) -> None:
        """Every scenario's runs have samples after ``t_transient``, and not too many; the Monte-Carlo runs on
        scenarios that are compared."""
        stray = [sc for sc in self.mc_scenarios if sc not in self.scenarios]
        if stray and self.mc_runs:
            raise ParameterError(f"compare mc_scenarios {stray} are not among the scenarios {list(self.scenarios)}; "
                                 "add them to --scenarios, or leave them out of --mc-scenarios")
        shortest = min(self.horizon(get_scenario(sc)) for sc in self.scenarios)
        if self.t_transient >= shortest:
            raise ParameterError(f"compare t_transient ({self.t_transient:g} s) must be below the shortest horizon "
                                 f"({shortest:g} s): RMS errors are taken over t >= t_transient; lower "
                                 "--t-transient or raise --t-final")
        longest = max(self.horizon(get_scenario(sc)) for sc in self.scenarios)
        if longest / self.dt_out > MAX_SAMPLES_PER_RUN:
            raise ParameterError(f"compare t_final: {longest:g} s at dt_out {self.dt_out:g} s is "
                                 f"{longest / self.dt_out:.3g} samples per run, above {MAX_SAMPLES_PER_RUN:,}; "
                                 "lower --t-final")


@dataclass(frozen=True)
class Case:
    """One single run: a controller on a scenario, in one of the variants nominal, sway, current or mc, of the
    vehicle ``params`` (the settings' own, or a Monte-Carlo draw) on the settings' plant."""

    controller: str
    scenario: str
    variant: str
    params: AUVParams
    settings: CompareSettings
    index: int = 0


#: the terminal policy a law runs with at a constant reference (the others have none): the geometric law as
#: printed is undefined at its target (docs/paper-notes.md §16); the current-aware laws hold only when slow through
#: the water, so that in the current variant they keep station (docs/robust.md §7)
POINT_TERMINAL = {"geometric": TerminalHold, "robust": lambda: TerminalHold(speed_tol=0.05),
                  "eso": lambda: TerminalHold(speed_tol=0.05)}


def _controller(name: str, reference, settings: CompareSettings):
    """The registered law with the nominal model (the plant's vehicle model), and its terminal policy at a
    point."""
    terminal = POINT_TERMINAL.get(name, NoTerminal)() if reference.is_constant else NoTerminal()
    return create_controller(name, settings.plant, settings.params, terminal=terminal, reference=reference)


def _variant(case: Case):
    """The plant, its parameters and the loop options of a case's variant."""
    s = case.settings
    if case.variant == "sway":
        params = case.params.replace(D_v=case.params.D_v * s.sway_factor)
        return PLANTS.create("unconstrained", params=params), None
    if case.variant == "current":
        return PLANTS.create(s.plant, params=case.params), PlantOptions(current=s.variant_current)
    return PLANTS.create(s.plant, params=case.params), None


def run_case(case: Case) -> dict[str, Any]:
    """One run on the SciPy path: its status, metrics and (for the nominal variant) the series to plot."""
    sc = get_scenario(case.scenario)
    ctrl = _controller(case.controller, sc.reference, case.settings)
    plant, options = _variant(case)
    start = time.perf_counter()
    res = simulate(plant, ctrl, sc.reference, sc.start(len(plant.q_names) + len(plant.v_names)), case.settings.horizon(sc),
                   dt_out=case.settings.dt_out, integrator=INTEGRATOR, plant_options=options)
    out: dict[str, Any] = {"case": case, "status": res.status.name, "message": res.message,
                           "seconds": time.perf_counter() - start, "t_stop": res.t_stop}
    out["metrics"] = (res.metrics(case.settings.t_transient, case.settings.tol) if res.t.size
                      else dict.fromkeys(NOMINAL_METRICS + ("converged",), float("nan")))
    if isinstance(ctrl, NMPCController) and res.t.size:
        out["timing"] = ctrl.timing(res)
    if case.variant == "nominal":
        out["series"] = {"t": res.t, "q1": res.q[:, 0], "q2": res.q[:, 1], "e1": res.e1_norm,
                         "u1": res.u1}
    return out


def _draws(settings: CompareSettings, n: int) -> list[AUVParams]:
    """The Monte-Carlo's vehicles: the same for every controller (common random numbers)."""
    p = settings.params
    rng = np.random.default_rng(settings.seed)
    factors = rng.uniform(-settings.mc_spread, settings.mc_spread, size=(n, len(PERTURBED_FIELDS)))
    return [p.perturbed(dict(zip(PERTURBED_FIELDS, row))) for row in factors]


def run_mc_batch(controller: str, scenario: str, settings: CompareSettings) -> dict[str, Any]:
    """The Monte-Carlo of one compilable controller on one scenario: one batch on the compiled engine."""
    sc = get_scenario(scenario)
    ctrl = _controller(controller, sc.reference, settings)
    start = time.perf_counter()
    plant = PLANTS.create(settings.plant, params=settings.params)
    loop = compose(plant, ctrl, sc.reference)
    rows = [loop.args_for(plant=PLANTS.create(settings.plant, params=p)) for p in _draws(settings, settings.mc_runs)]
    x0 = np.tile(sc.start(len(plant.q_names) + len(plant.v_names)), (len(rows), 1))
    horizon = settings.horizon(sc)
    engine = EngineOptions(max_steps=int(MC_STEPS_PER_SECOND * max(horizon, 1.0)))
    batch = simulate_batch(loop, x0, horizon, args=rows, dt_out=settings.dt_out, options=engine)
    rms = batch.metrics(settings.t_transient, settings.tol)["rms_e1"]
    return {"controller": controller, "scenario": scenario, "rms": np.where(batch.ok, rms, np.inf),
            "seconds": time.perf_counter() - start}


@dataclass
class CompareReport:
    """What :func:`compare` wrote and measured."""

    table: Path
    csv: Path
    figures: list[Path]
    rows: list[dict[str, Any]]
    seconds: float
    task_seconds: dict[str, float]


def _tasks(settings: CompareSettings) -> tuple[list[Case], list[tuple[str, str]]]:
    """The single runs and the Monte-Carlo batches, the long ones first (the pool balances better)."""
    # every law built once, on the first scenario: a missing extra fails here, and a law that is not compiled
    # (a Python solver) runs a few Monte-Carlo vehicles on the SciPy path instead of a batch
    first = get_scenario(settings.scenarios[0]).reference
    compiled = {c: _controller(c, first, settings).compilable for c in settings.controllers}
    singles, batches = [], []
    for ctrl in settings.controllers:
        for sc in settings.scenarios:
            for variant in ("nominal", "sway", "current"):
                singles.append(Case(ctrl, sc, variant, settings.params, settings))
            if sc in settings.mc_scenarios and settings.mc_runs:
                if compiled[ctrl]:
                    batches.append((ctrl, sc))
                else:
                    singles += [Case(ctrl, sc, "mc", p, settings, i)
                                for i, p in enumerate(_draws(settings, min(settings.nmpc_mc_runs, settings.mc_runs)))]
    singles.sort(key=lambda c: compiled[c.controller])
    return singles, batches


def compare(out: str | Path, settings: CompareSettings | None = None, *, progress: bool = False) -> CompareReport:
    """Run the comparison and write ``out/compare.md``, ``out/compare.csv`` and three figures."""
    from tqdm.auto import tqdm
    settings = CompareSettings() if settings is None else settings
    if not isinstance(settings, CompareSettings):
        raise ParameterError(f"compare settings must be a CompareSettings (got {type(settings).__name__})")
    start = time.perf_counter()
    singles, batches = _tasks(settings)        # builds every law once: a missing extra (CasADi) fails here
    out = check_output_dir(out, "--out")
    results, mc = [], []
    workers = min(settings.workers, len(singles) + len(batches))
    with worker_pool(workers) as pool, \
            tqdm(total=len(singles) + len(batches), desc="compare", unit="run", disable=not progress) as bar:
        with quiet_spawn():                    # the workers start as tasks are submitted
            futures = {pool.submit(run_mc_batch, c, s, settings): mc for c, s in batches}
            futures.update({pool.submit(run_case, case): results for case in singles})
        for fut in as_completed(futures):
            futures[fut].append(fut.result())
            bar.update()
    results.sort(key=lambda r: (r["case"].controller, r["case"].scenario, r["case"].variant, r["case"].index))
    rows = _rows(settings, results, mc)
    task_seconds = _task_seconds(results, mc)
    # everything is rendered before the first file is written, so a failure leaves no partial set
    files = {"compare.csv": _csv_text(rows).encode(), **_figures(settings, results)}
    seconds = time.perf_counter() - start
    files["compare.md"] = _markdown(settings, rows, seconds, task_seconds, workers).encode()
    with OutputSet() as staged:                 # one set: all old or all new after any failure or kill
        for name, data in files.items():
            staged.write(out / name, data, "--out")
        staged.commit()
    figures = [out / n for n in files if n.endswith(".png")]
    return CompareReport(out / "compare.md", out / "compare.csv", figures, rows, seconds, task_seconds)


def _task_seconds(results, mc) -> dict[str, float]:
    """Wall seconds of the tasks, summed per controller (what dominates a comparison)."""
    sums: dict[str, float] = {}
    for r in results:
        sums[r["case"].controller] = sums.get(r["case"].controller, 0.0) + r["seconds"]
    for m in mc:
        sums[m["controller"]] = sums.get(m["controller"], 0.0) + m["seconds"]
    return sums


def _percentiles(rms: np.ndarray) -> tuple[float, float]:
    """Median and p90 of the RMS errors; a failed run counts as infinitely bad."""
    if rms.size == 0:
        return float("nan"), float("nan")
    return float(np.percentile(rms, 50, method="lower")), float(np.percentile(rms, 90, method="higher"))


def _rows(settings: CompareSettings, results: list[dict], mc: list[dict]) -> list[dict[str, Any]]:
    by = {(r["case"].controller, r["case"].scenario, r["case"].variant): r for r in results if r["case"].variant != "mc"}
    mc_by = {(m["controller"], m["scenario"]): m["rms"] for m in mc}
    for r in results:
        if r["case"].variant == "mc":
            key = (r["case"].controller, r["case"].scenario)
            value = r["metrics"]["rms_e1"] if _succeeded(r["status"]) else np.inf
            mc_by[key] = np.append(mc_by.get(key, np.zeros(0)), value)
    rows = []
    for ctrl in settings.controllers:
        for sc in settings.scenarios:
            nominal, sway, current = (by[(ctrl, sc, v)] for v in ("nominal", "sway", "current"))
            m = nominal["metrics"]
            rms = mc_by.get((ctrl, sc), np.zeros(0))
            med, p90 = _percentiles(np.where(np.isnan(rms), np.inf, rms))
            timing = nominal.get("timing", {})
            row = {"controller": ctrl, "scenario": sc, "plant": settings.plant, "status": nominal["status"],
                   "converged": bool(m.get("converged") == 1.0), **{k: m.get(k, float("nan")) for k in NOMINAL_METRICS},
                   "mc_runs": int(rms.size), "mc_failed": int(np.count_nonzero(~np.isfinite(rms))),
                   "mc_median_rms_e1": med, "mc_p90_rms_e1": p90,
                   "sway_status": sway["status"], "sway_rms_e1": sway["metrics"]["rms_e1"],
                   "current_status": current["status"], "current_rms_e1": current["metrics"]["rms_e1"],
                   "solve_ms_mean": timing.get("mean_ms", float("nan")),
                   "real_time_factor": timing.get("real_time_factor", float("nan")),
                   "failed_solves": int(timing.get("failed", 0))}
            row["verdict"] = _verdict(nominal, settings)
            rows.append(row)
    return rows


def _verdict(nominal: dict, settings: CompareSettings) -> str:
    """What the nominal run did, in words: tracks (and when it settles), or how it fails."""
    m = nominal["metrics"]
    failed = int(nominal.get("timing", {}).get("failed", 0))
    note = f" ({failed} solves unfinished)" if failed else ""
    if not _succeeded(nominal["status"]):
        return f"{nominal['status']} at t = {nominal['t_stop']:.3g} s: {nominal['message']}{note}"
    if m.get("converged") == 1.0:
        return f"tracks: |e1| < {settings.tol:g} m from t = {m['settling_time']:.3g} s{note}"
    return f"does not converge: final |e1| = {m['final_e1']:.3g} m{note}"


def _succeeded(status: str) -> bool:
    """A status by name that ends a run as it should (``OK``, ``REACHED``)."""
    return Status[status] in SUCCESS


def _csv_text(rows: list[dict[str, Any]]) -> str:
    """The table as CSV: one row per controller and scenario; a value that does not apply is an empty cell."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(row[k]) for k in CSV_COLUMNS})
    return buf.getvalue()


def _csv_value(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(v) else repr(float(v))
    return v


def _fmt(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return "—" if math.isnan(v) else "inf"
        return f"{v:.3g}"
    return str(v)


_MD_COLUMNS = (("controller", "law"), ("converged", "conv."), ("final_e1", "final |e1| [m]"),
               ("rms_e1", "RMS |e1| t≥T [m]"), ("iae", "IAE [m s]"), ("ise", "ISE [m² s]"), ("itae", "ITAE [m s²]"),
               ("control_energy", "∫|ū|² [N² s]"), ("tv_u", "TV(ū) [N]"), ("max_u1", "peak u1 [N]"),
               ("settling_time", "settles [s]"), ("mc_median_rms_e1", "MC median RMS [m]"),
               ("mc_p90_rms_e1", "MC p90 RMS [m]"), ("mc_failed", "MC failed"), ("sway_rms_e1", "sway×k RMS [m]"),
               ("current_rms_e1", "current RMS [m]"), ("verdict", "what it does"))
_MC_COLUMNS = ("mc_median_rms_e1", "mc_p90_rms_e1", "mc_failed")


def _markdown(settings: CompareSettings, rows: list[dict[str, Any]], seconds: float,
              task_seconds: dict[str, float], workers: int) -> str:
    s = settings
    lines = ["# nhtrack compare", "",
             f"Plant `{s.plant}`; metrics of the nominal run (RMS over t ≥ {s.t_transient:g} s, settling to "
             f"{s.tol:g} m); Monte-Carlo: {s.mc_runs} vehicles with every parameter scaled by U[1 ± {s.mc_spread:g}] "
             f"(NMPC: the first {min(s.nmpc_mc_runs, s.mc_runs)}), on {', '.join(s.mc_scenarios) or 'no scenario'}; "
             f"sway×k: the unconstrained plant at {s.sway_factor:g}× the sway damping; current: "
             + (f"{s.current:g} m/s along y" if s.current_expr is None else f"`{s.current_expr}` m/s")
             + f". Wall time {seconds:.1f} s on {workers} worker(s); task seconds by controller: "
             + ", ".join(f"{k} {v:.1f}" for k, v in sorted(task_seconds.items(), key=lambda kv: -kv[1])) + ".", ""]
    for sc in s.scenarios:
        body = []
        for row in (r for r in rows if r["scenario"] == sc):
            cells = [_fmt(row[k]) for k, _ in _MD_COLUMNS]
            cells[[k for k, _ in _MD_COLUMNS].index("mc_failed")] = f"{row['mc_failed']} of {row['mc_runs']}"
            if row["scenario"] not in s.mc_scenarios:
                cells = [("not run" if k in _MC_COLUMNS else c) for (k, _), c in zip(_MD_COLUMNS, cells)]
            body.append(cells)
        lines += [f"## {sc}", "", *markdown.table([h for _, h in _MD_COLUMNS], body), ""]
    sampled = [r for r in rows if math.isfinite(r["solve_ms_mean"])]
    if sampled:
        lines += ["Solve time per sample (mean), real-time factor and unfinished solves: "
                  + "; ".join(f"{r['controller']} on {r['scenario']} {_fmt(r['solve_ms_mean'])} ms, "
                              f"×{_fmt(r['real_time_factor'])}, {r['failed_solves']} unfinished" for r in sampled), ""]
    return "\n".join(lines)


def _figures(settings: CompareSettings, results: list[dict]) -> dict[str, bytes]:
    """Paths overlaid, |e1|(t) on a log axis and the thrust u1(t): one panel per scenario, as PNG bytes."""
    from matplotlib.figure import Figure
    nominal = {(r["case"].controller, r["case"].scenario): r for r in results if r["case"].variant == "nominal"}
    n = len(settings.scenarios)
    out = {}
    for name, draw in (("compare_paths.png", _draw_path), ("compare_error.png", _draw_error),
                       ("compare_thrust.png", _draw_thrust)):
        fig = Figure(figsize=(4.2 * n, 4.2), layout="constrained")
        axes = fig.subplots(1, n, squeeze=False)[0]
        for ax, sc in zip(axes, settings.scenarios):
            series = [(ctrl, nominal[(ctrl, sc)].get("series")) for ctrl in settings.controllers]
            series = [(c, s) for c, s in series if s is not None and s["t"].size]
            for ctrl, s in series:
                draw(ax, s, ctrl)
            if name == "compare_paths.png":
                _draw_reference(ax, settings, get_scenario(sc))
            if name == "compare_thrust.png":
                _clip_thrust(ax, series)
            ax.set_title(sc)
            legend_outside(ax, "below", fontsize=6)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        out[name] = buf.getvalue()
    return out


def _draw_reference(ax, settings: CompareSettings, scenario) -> None:
    ref = scenario.reference
    t = np.linspace(0, settings.horizon(scenario), 2000)
    y = np.array([reference_values(ref, ti)[:2] for ti in t])
    if ref.is_constant:
        ax.plot(y[0, 0], y[0, 1], "k*", ms=12, label="target")
    else:
        ax.plot(y[:, 0], y[:, 1], "k--", lw=1, label="reference")
    start = scenario.start(2)
    ax.plot(start[0], start[1], "ko", ms=5, mfc="none", label="start")
    ax.set_aspect("equal", adjustable="datalim")


def _clip_thrust(ax, series) -> None:
    """The steady thrust readable: the axis ends above the largest thrust after 2 s (the start peaks are in
    the table)."""
    late = [float(np.max(s["u1"][s["t"] >= 2.0])) for _, s in series if np.any(s["t"] >= 2.0)]
    if late:
        ax.set_ylim(0.0, 1.3 * max(late) + 1e-9)
        ax.text(0.98, 0.98, "start peaks clipped", transform=ax.transAxes, ha="right", va="top", fontsize=7)


def _draw_path(ax, s, label):
    ax.plot(s["q1"], s["q2"], lw=1, label=label)
    ax.set_xlabel("q1 [m]")
    ax.set_ylabel("q2 [m]")


def _draw_error(ax, s, label):
    e = np.asarray(s["e1"], dtype=float)
    ax.semilogy(s["t"], np.where(e > 0, e, np.nan), lw=1, label=label)     # |e1| = 0 has no place on a log axis
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|e1| [m]")


def _draw_thrust(ax, s, label):
    ax.plot(s["t"], s["u1"], lw=1, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u1 [N]")


def default_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))
