"""Command-line interface: ``nhtrack simulate``, ``study``, ``reproduce``, ``derive``.

Every bad argument gives one line on stderr, ``nhtrack: error: ...``, and exit
code 2. A simulation that ends early (diverged, singular, step budget) still
writes the rows it computed, reports the status on stderr and exits with 3.
Ctrl-C exits with 130; an interrupted study keeps its finished chunks.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from .control.geometric import GeometricController
from .control.references import CallableReference
from .control.terminal import TERMINAL_POLICIES
from .errors import InvalidReferenceError, NhtrackError
from .params import AUVParams, Gains, PlantOptions, load_params_toml, parse_floats
from .scenarios import SCENARIOS, get_scenario
from .sim import PLANTS, DAEPlant, IdasIntegrator, ScipyIntegrator, ShapedPlant, simulate

__all__ = ["main", "build_parser"]

EXIT_USAGE = 2
EXIT_SIM_FAILED = 3
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str):  # type: ignore[override]
        raise _UsageError(message)


class _UsageError(Exception):
    pass


def _positive(name: str):
    def conv(text: str) -> float:
        x = parse_floats(text, 1, name)[0]
        if x <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0 (got {text})")
        return x
    return conv


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="nhtrack", description="Position tracking of nonholonomic vehicles (planar AUV).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="simulate one closed loop and write a CSV")
    src = s.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", choices=sorted(SCENARIOS), help="a built-in reference")
    src.add_argument("--reference", metavar="MODULE:CALLABLE",
                     help="a callable t -> (y, y', y'', y''') of four length-2 sequences")
    s.add_argument("--gains", default="1,5,25,10", metavar="k1,k2,k3,k4")
    s.add_argument("--x0", default=None, metavar="q1,q2,q3,v1,v2", help="default: all zero")
    s.add_argument("--t-final", type=_positive("--t-final"), default=None, metavar="T")
    s.add_argument("--dt-out", type=_positive("--dt-out"), default=0.01, metavar="DT")
    s.add_argument("--plant", choices=sorted(PLANTS), default="reduced",
                   help="reduced (24)-(25); constrained (6) as an ODE; dae: (6) by IDAS (needs nhtrack[dae])")
    s.add_argument("--params", type=Path, default=None, metavar="FILE.toml",
                   help="AUV parameters (plant and controller model)")
    s.add_argument("--terminal", choices=sorted(TERMINAL_POLICIES), default="none",
                   help="none = the law as printed; hold = nhtrack's terminal hold (points only)")
    s.add_argument("--terminal-tol", type=_positive("--terminal-tol"), default=1e-3, metavar="TOL")
    s.add_argument("--rtol", type=_positive("--rtol"), default=1e-9, metavar="R")
    s.add_argument("--atol", type=_positive("--atol"), default=1e-12, metavar="A")
    s.add_argument("--out", type=Path, required=True, metavar="FILE.csv")
    po = s.add_argument_group("plant options (real actuators and sensors; not with --plant dae)")
    po.add_argument("--u-max", type=_positive("--u-max"), default=None, metavar="N", help="thrust limit [N]")
    po.add_argument("--delta-max", type=_positive("--delta-max"), default=None, metavar="RAD",
                    help="thruster deflection limit [rad], at most pi")
    po.add_argument("--tau", type=_positive("--tau"), default=None, metavar="S", help="actuator lag [s]")
    po.add_argument("--current", default=None, metavar="cx,cy", help="ocean current [m/s]")
    po.add_argument("--noise", default=None, metavar="q,theta,v,r",
                    help="measurement-noise std of position, heading, body speeds, yaw rate")
    po.add_argument("--noise-dt", type=_positive("--noise-dt"), default=0.01, metavar="S")
    po.add_argument("--seed", type=int, default=0, help="noise seed")

    d = sub.add_parser("derive", help="derive a system's reduction symbolically and print it")
    d.add_argument("system", choices=["auv", "unicycle", "knife_edge", "rolling_disc", "x_dy", "exact"])
    d.add_argument("--latex", action="store_true", help="print LaTeX instead of Unicode")

    st = sub.add_parser("study", help="run (or resume) a robustness / Monte-Carlo study from a TOML file")
    st.add_argument("file", type=Path, metavar="FILE.toml")
    st.add_argument("--out", type=Path, default=None, metavar="FILE.parquet",
                    help="results file (default: STEM.parquet in the current directory)")
    st.add_argument("--plot", action="store_true", help="draw the study's [[plot]] figures")
    st.add_argument("--plot-dir", type=Path, default=None, metavar="DIR", help="default: beside the results")
    st.add_argument("--restart", action="store_true", help="discard results of an earlier version of the study")
    where = st.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on a Dask scheduler, e.g. tcp://host:8786 (needs nhtrack[dask])")
    where.add_argument("--local-cluster", type=int, default=None, metavar="N",
                       help="start a Dask LocalCluster of N worker processes")
    st.add_argument("--no-progress", action="store_true", help="no progress bar")

    r = sub.add_parser("reproduce", help="write the paper's Figs. 1-6 and summary.md")
    r.add_argument("--out", type=Path, default=Path("figures"), metavar="DIR")
    r.add_argument("--gains", default="1,5,25,10", metavar="k1,k2,k3,k4")
    r.add_argument("--params", type=Path, default=None, metavar="FILE.toml")
    return p


def _load_reference(spec: str) -> CallableReference:
    mod_name, sep, attr = spec.partition(":")
    if not sep or not mod_name or not attr:
        raise NhtrackError(f"--reference must look like MODULE:CALLABLE (got {spec!r})")
    if "" not in sys.path and "." not in sys.path:
        sys.path.insert(0, "")
    try:
        mod = importlib.import_module(mod_name)
    except Exception as exc:  # import errors of user code come in many kinds
        raise NhtrackError(f"--reference: cannot import module {mod_name!r}: {exc}") from None
    func = getattr(mod, attr, None)
    if not callable(func):
        raise NhtrackError(f"--reference: {mod_name!r} has no callable {attr!r}")
    ref = CallableReference(func, name=spec)
    ref.evaluate(0.0)   # fail early and clearly on a bad shape or value
    return ref


def _plant_options(a: argparse.Namespace) -> PlantOptions | None:
    kw: dict = {}
    if a.u_max is not None:
        kw["u_max"] = a.u_max
    if a.delta_max is not None:
        kw["delta_max"] = a.delta_max
    if a.tau is not None:
        kw["tau"] = a.tau
    if a.current is not None:
        kw["current"] = parse_floats(a.current, 2, "--current")
    if a.noise is not None:
        kw.update(zip(("noise_q", "noise_theta", "noise_v", "noise_r"), parse_floats(a.noise, 4, "--noise")))
        kw.update(noise_dt=a.noise_dt, seed=a.seed)
    return PlantOptions(**kw) if kw else None


def _cmd_simulate(a: argparse.Namespace) -> int:
    gains = Gains.parse(a.gains)
    params = load_params_toml(a.params) if a.params else AUVParams()
    if a.scenario:
        sc = get_scenario(a.scenario)
        ref, x0, t_final = sc.reference, sc.x0, sc.t_final
    else:
        ref, x0, t_final = _load_reference(a.reference), (0.0,) * 5, 20.0
    if a.x0 is not None:
        x0 = parse_floats(a.x0, 5, "--x0")
    t_final = a.t_final or t_final
    terminal = (TERMINAL_POLICIES[a.terminal](tol=a.terminal_tol) if a.terminal == "hold"
                else TERMINAL_POLICIES[a.terminal]())
    ctrl = GeometricController(gains, params, terminal)
    plant = PLANTS[a.plant](params)
    options = _plant_options(a)
    if options is not None:
        if PLANTS[a.plant] is DAEPlant:
            raise NhtrackError("plant options (--u-max, --tau, --noise, ...) need an ODE plant, not --plant dae")
        plant = ShapedPlant(plant, options)
    integ = (IdasIntegrator(rtol=a.rtol, atol=a.atol) if PLANTS[a.plant] is DAEPlant
             else ScipyIntegrator("DOP853", rtol=a.rtol, atol=a.atol))
    if a.out.parent and not a.out.parent.exists():
        raise NhtrackError(f"--out: directory {str(a.out.parent)!r} does not exist")
    res = simulate(plant, ctrl, ref, x0, t_final, dt_out=a.dt_out, integrator=integ)
    res.to_csv(a.out)
    if not res.ok:
        print(f"nhtrack: simulation stopped: {res.status.name}: {res.message}; wrote {res.t.size} rows "
              f"to {a.out}", file=sys.stderr)
        return EXIT_SIM_FAILED
    print(f"wrote {a.out} ({res.t.size} rows): {res.summary()}")
    return 0


def _cmd_reproduce(a: argparse.Namespace) -> int:
    from .reproduce import reproduce
    gains = Gains.parse(a.gains)
    params = load_params_toml(a.params) if a.params else None
    t0 = time.perf_counter()
    rep = reproduce(a.out, gains=gains, params=params)
    for f in rep.figures:
        print(f"wrote {f}")
    print(f"wrote {rep.summary} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_study(a: argparse.Namespace) -> int:
    from .analysis.spec import StudySpec
    from .analysis.study import run_study, save_study_figures
    spec = StudySpec.from_toml(a.file)
    out = a.out or Path(a.file.stem + ".parquet")
    if a.local_cluster is not None and a.local_cluster < 1:
        raise NhtrackError("--local-cluster must be >= 1 worker")
    scheduler = "local" if a.local_cluster else a.scheduler
    res = run_study(spec, out, restart=a.restart, progress=not a.no_progress, scheduler=scheduler,
                    n_workers=a.local_cluster)
    print(res.summary())
    if a.plot:
        for f in save_study_figures(res, a.plot_dir):
            print(f"wrote {f}")
    return 0


def _cmd_derive(a: argparse.Namespace) -> int:
    from .model.examples import EXAMPLES
    from .model.reduction import reduce
    t0 = time.perf_counter()
    red = reduce(EXAMPLES[a.system]())
    print(red.latex() if a.latex else red.pretty())
    print(f"{'% ' if a.latex else ''}derived in {time.perf_counter() - t0:.2f} s")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        a = parser.parse_args(argv)
        return {"simulate": _cmd_simulate, "reproduce": _cmd_reproduce, "derive": _cmd_derive,
                "study": _cmd_study}[a.command](a)
    except _UsageError as exc:
        print(f"nhtrack: error: {exc}", file=sys.stderr)
    except KeyboardInterrupt:
        print("nhtrack: interrupted; finished study chunks are kept, run the same command to resume",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except (NhtrackError, InvalidReferenceError, ValueError, OSError) as exc:
        print(f"nhtrack: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
