"""Command-line interface: ``nhtrack simulate``, ``study``, ``reproduce``, ``compare``, ``animate``, ``derive``, ``list``.

Exit codes (also in ``nhtrack --help``):

* 0: done (for ``simulate``, the integration reached the horizon; whether
  the vehicle tracked is reported on stderr);
* 2: bad input (one line on stderr, ``nhtrack: error: ...``); nothing is
  written, and no existing file is touched;
* 3: a simulation stopped early (diverged, law undefined, step budget, a
  reference that failed): the rows computed are written, and stderr says why;
* 130: interrupted (Ctrl-C); ``simulate`` writes the rows computed so far, an
  interrupted study keeps its finished chunks.

Every output file is checked before any work and written atomically. Beside
every CSV, ``simulate`` writes its sidecar ``RUN.csv.toml``: the run's effective
configuration and provenance (:mod:`nhtrack.app.runconfig`).
"""
from __future__ import annotations

import argparse
import atexit
import contextlib
import dataclasses
import importlib
import os
import math
import re
import shutil
import signal
import sys
import tempfile
import threading
import textwrap
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .. import __version__, plugins
from ..control.gains import Gains
from ..control.terminal import TERMINAL_POLICIES
from ..export.binding import CompiledLaw
from ..export.fmu import FMULaw, write_fmu
from ..export.layout import c_name
from ..export.library import CLaw
from ..export.write import check_target, write_library
from ..errors import ConfigError, InvalidReferenceError, NhtrackError, OutputError, ParameterError
from ..fileio import OutputSet, check_output_path, output_dir
from ..loop.currents import ExpressionCurrent
from ..loop.options import PlantOptions
from ..protocols import plant_parameters
from ..references.expression import ExpressionReference, differentiate
from ..references.user import CallableReference
from ..registry import CONTROLLERS, PLANTS, REFERENCES, create_controller
from ..results import DEFAULT_TRACKING_TOL, SimResult
from ..solvers.compiled import EngineOptions
from ..solvers.dae import IdasIntegrator
from ..solvers.grid import MAX_SAMPLES, output_grid
from ..solvers.sampled import SampledIntegrator, check_work, sample_indices
from ..solvers.scipy_ivp import DEFAULT_MAX_STEPS, ScipyIntegrator, SimulationInterrupted
from ..solvers.simulate import simulate
from ..status import Status
from ..validate import parse_floats
from ..vehicles.auv.params import AUVParams, params_from_table, params_table, read_params_file
from .runconfig import (ANIMATION, apply_config, config_text, effective_config, given_options, provenance,
                        sidecar_path)
from .scenarios import get_scenario, scenario_names

__all__ = ["main", "program", "build_parser", "EXIT_OK", "EXIT_USAGE", "EXIT_SIM_FAILED", "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_SIM_FAILED = 3
EXIT_INTERRUPTED = 130

EXIT_CODES = f"""exit codes:
  {EXIT_OK}    done (simulate: integration reached the horizon, or a point's target to the solver's
       resolution, status REACHED; the tracking verdict is on stderr)
  {EXIT_USAGE}    bad input: one line on stderr, nothing written
  {EXIT_SIM_FAILED}    simulation stopped early: its rows are written, stderr says why
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C): simulate writes its rows so far; a study keeps its chunks"""

STUDY_FORMAT = """study file format (TOML; full reference: the docstring of nhtrack.studies.spec,
examples in the project's studies/ folder):
  [study]
  name = "mc"             # names the results
  design = "random"       # or "grid" (each range then needs its n, and [study] has no n)
  n = 1000                # the runs of a random design
  t_final = 30.0
  [scenario]
  reference = "circle"    # point, circle, lemniscate, square, or formulas:
  # reference = { expr = ["4*sin(t/2)", "3*sin(t)"], params = {} }
  plant = "constrained"   # reduced, constrained, unconstrained
  [vary]
  "plant.D_r" = { range = [-0.3, 0.3] }    # relative error of the plant's yaw drag
  "x0.q3" = { normal = [0.0, 0.5] }         # initial heading [rad]"""

# A value that starts like a negative number ("-1,0,0,0,0", "-.5", "-inf") is a value, not an option.
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


class _Help(argparse.RawDescriptionHelpFormatter):
    """Show each option's default (where it has a value), keep the epilogs' line breaks."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "%(default)" in text or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and negative numbers accepted as values."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str):  # type: ignore[override]
        raise _UsageError(message)


class _UsageError(Exception):
    pass


def _wrap(text: str) -> str:
    return textwrap.fill(text, 79)


def _number(name: str, *, positive: bool = True, integer: bool = False):
    """An argparse type: a finite number (positive, integer), with a message that names the option."""
    def conv(text: str):
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"must be finite (got {text})")
        if integer and x != int(x):
            raise argparse.ArgumentTypeError(f"must be an integer (got {text})")
        if positive and x <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0 (got {text})")
        return int(x) if integer else x
    conv.__name__ = name            # argparse names the type in its fallback message
    return conv


def _path(option: str, folder: bool = False):
    """An argparse type: a path, not empty; a file's, not ending in a slash (``x.csv/`` would silently name
    ``x.csv``)."""
    def conv(text: str) -> Path:
        if not text.strip():
            raise argparse.ArgumentTypeError("is empty; give a path")
        if not folder and text.endswith(("/", os.sep)):
            raise argparse.ArgumentTypeError(f"{text!r} ends in '/', which names a folder; give a file path")
        return Path(text)
    conv.__name__ = option
    return conv


def _assignment(text: str) -> tuple[str, float]:
    """An argparse type: ``NAME=VALUE`` with a finite number."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"must be NAME=VALUE such as a=1.5 (got {text!r})")
    try:
        x = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name.strip()}: {value.strip()!r} is not a number") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"{name.strip()}: must be finite (got {value.strip()})")
    return name.strip(), x


_assignment.__name__ = "NAME=VALUE"


def _speed(text: str) -> float:
    """An argparse type: a speed > 0 [m/s], or inf."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not x > 0:
        raise argparse.ArgumentTypeError(f"must be a speed > 0 in m/s, or inf for any speed (got {text})")
    return x


_speed.__name__ = "--terminal-speed"

#: the paper's gains as ``--gains`` writes them (what a sidecar records when the option is not given)
DEFAULT_GAINS_TEXT = "1,5,25,10"
#: the choices of ``simulate --integrator``
INTEGRATORS = ("scipy", "engine", "idas")
#: what --sil runs in the loop
SIL_KINDS = ("c", "fmu")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="nhtrack", description="Position tracking of nonholonomic vehicles (planar AUV).",
                epilog=EXIT_CODES)
    p.add_argument("--version", action="version", version=f"nhtrack {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    _add_simulate(sub)
    _add_study(sub)
    _add_reproduce(sub)
    _add_compare(sub)
    _add_animate(sub)
    _add_derive(sub)
    _add_export(sub)
    _add_list(sub)
    for command in sub.choices.values():
        command.add_argument("--plugin", dest="plugins", action="append", default=None, metavar="MODULE",
                             help="import MODULE (in the current folder or on the path; MODULE:CALLABLE calls "
                                  "CALLABLE too), which registers controllers, plants or references (repeat for "
                                  f"more; also {plugins.ENV} and the entry points {plugins.GROUP!r})")
    return p


def _early_plugins(args: Sequence[str]) -> None:
    """Load the installed plugins (one warning line for each that fails) and those of ``--plugin`` before the
    parser is built, so that its help and checks know their names."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", plugins.PluginWarning)
        plugins.discover()
    for w in caught:
        if issubclass(w.category, plugins.PluginWarning):
            print(f"nhtrack: warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if args and (args[0] == "--plugin" or args[0].startswith("--plugin=")):
        raise _UsageError("--plugin goes after the command: nhtrack COMMAND --plugin MODULE ... "
                          "(as in nhtrack list --plugin mylaws)")
    for i, arg in enumerate(args):
        if arg == "--":
            break
        if arg == "--plugin" and i + 1 < len(args):
            plugins.load(args[i + 1], where="--plugin")
        elif arg.startswith("--plugin="):
            plugins.load(arg.partition("=")[2], where="--plugin")


def _add_simulate(sub) -> None:
    s = sub.add_parser("simulate", help="simulate one closed loop and write a CSV", epilog=EXIT_CODES,
                       description=_wrap("Simulate one closed loop (SciPy, the compiled engine, or IDAS for "
                                         "--plant dae) and write its series to a CSV, with a sidecar "
                                         "FILE.csv.toml that says how it was made."))
    s.set_defaults(simulate_parser=s)
    s.add_argument("--config", type=_path("--config"), default=None, metavar="RUN.toml",
                   help="read the options from a TOML file (keys: the options' names, e.g. t_final = 30.0); "
                        "options on the command line override it")
    s.add_argument("--save-config", type=_path("--save-config"), default=None, metavar="FILE.toml",
                   help="write the run's effective configuration (every option, the parameters inline): "
                        "--config FILE.toml repeats the run; the CSV's sidecar FILE.csv.toml holds the same")
    src = s.add_mutually_exclusive_group()
    src.add_argument("--scenario", metavar="NAME",
                     help=f"a registered reference that builds by name ({', '.join(scenario_names())}; nhtrack "
                          "list): point (5, -5), circle (5 cos t, 5 sin t), ...")
    src.add_argument("--reference", metavar="MODULE:CALLABLE",
                     help="a callable t -> (y, y', y'', y''') of four length-2 sequences (SciPy path only), or "
                          "t -> (y1, y2) with --differentiate")
    src.add_argument("--reference-expr", metavar="'X(t); Y(t)'",
                     help="two formulas in t separated by ';', e.g. '4*sin(t/2); 3*sin(t)': numbers, t, + - * / "
                          "** (or ^), pi, e, sin cos tan asin acos atan atan2 sinh cosh tanh exp log sqrt and "
                          "the --reference-param names; differentiated exactly, runs on every path")
    s.add_argument("--reference-param", action="append", type=_assignment, default=None, metavar="NAME=VALUE",
                   help="a parameter of --reference-expr, e.g. a=1.5 (repeat for more)")
    s.add_argument("--differentiate", action="store_true",
                   help="the --reference callable gives only y = (y1, y2): differentiate it symbolically (SymPy), "
                        "so it runs on every path")
    s.add_argument("--controller", default="geometric", metavar="NAME",
                   help=f"a registered controller ({', '.join(sorted(CONTROLLERS))}; nhtrack list)")
    s.add_argument("--gains", default=None, metavar="k1,k2,k3,k4",
                   help="outer-loop k1, speed k2 and heading k3, k4 gains of (28), (33), (36) (default 1,5,25,10; "
                        "laws that take them: geometric, robust)")
    s.add_argument("--x0", default=None, metavar="q1,q2,q3,v1,v2",
                   help="initial state, one number per state of the plant (the AUV: position [m], heading "
                        "[rad], surge speed [m/s], yaw rate [rad/s]); default: at rest (all zero)")
    s.add_argument("--t-final", type=_number("--t-final"), default=None, metavar="T",
                   help="horizon [s]; default: 20 for point, circle, --reference and --reference-expr, 40 for "
                        "lemniscate and square")
    s.add_argument("--dt-out", type=_number("--dt-out"), default=0.01, metavar="DT",
                   help="output spacing [s] (rows of the CSV)")
    s.add_argument("--max-samples", type=_number("--max-samples", integer=True), default=MAX_SAMPLES,
                   metavar="N", help="refuse a run of more than N output rows (T / DT)")
    s.add_argument("--plant", default="reduced", metavar="NAME",
                   help="reduced: (18), (20); constrained: (6) as an ODE, lambda eliminated; unconstrained: "
                        "sway only damped (no constraint); dae: (6) by IDAS (needs nhtrack[dae]); nhtrack list")
    s.add_argument("--params", type=_path("--params"), default=None, metavar="FILE.toml",
                   help="AUV parameters of the controller's model (and of the plant, unless --plant-params), "
                        "fields of AUVParams at top level or under [auv]; a [controller] table gives the "
                        "controller's own options (docs/robust.md)")
    s.add_argument("--plant-params", type=_path("--plant-params"), default=None, metavar="FILE.toml",
                   help="the true vehicle's parameters (the plant), when they differ from the model's: a "
                        "model-error run")
    s.add_argument("--terminal", choices=sorted(TERMINAL_POLICIES), default="none",
                   help="none = the law as printed; hold = nhtrack's terminal hold (points only)")
    s.add_argument("--terminal-tol", type=_number("--terminal-tol"), default=None, metavar="TOL",
                   help="|e1| [m] at which --terminal hold switches to hold; default 1e-3")
    s.add_argument("--terminal-speed", type=_speed, default=None, metavar="V",
                   help="--terminal hold switches only while the forward speed through the water is at most V "
                        "[m/s] (in a current the vehicle on station swims at the current's speed: 0.05 keeps "
                        "eso and robust tracking there); default: any speed")
    s.add_argument("--integrator", choices=INTEGRATORS, default=None,
                   help="scipy: SciPy's DOP853; engine: the compiled engine's DOP853 (numba; compiles once, "
                        "then cached); idas: IDAS, for --plant dae (default: idas for --plant dae, else scipy)")
    s.add_argument("--rtol", type=_number("--rtol"), default=1e-9, metavar="R",
                   help="relative tolerance of the integrator (DOP853, or IDAS for --plant dae)")
    s.add_argument("--atol", type=_number("--atol"), default=1e-12, metavar="A",
                   help="absolute tolerance of the integrator")
    s.add_argument("--sample-time", type=_number("--sample-time"), default=None, metavar="DT",
                   help="run the law sampled every DT seconds with a zero-order hold (its states by RK4 at DT), "
                        "the plant by RK4 substeps between samples; --dt-out a multiple of DT")
    s.add_argument("--substeps", type=_number("--substeps", integer=True), default=None, metavar="N",
                   help="RK4 steps of the plant per sample (with --sample-time); default 4")
    s.add_argument("--sil", choices=SIL_KINDS, default=None,
                   help="software in the loop (with --sample-time): c = the law exported as C, compiled and "
                        "called through ctypes; fmu = its FMU, driven through fmpy (nhtrack[fmu])")
    s.add_argument("--max-steps", type=_number("--max-steps", integer=True), default=DEFAULT_MAX_STEPS,
                   metavar="N", help="step budget: a run that needs more stops with status MAX_STEPS "
                                     "(the default ends a hopeless run in about a minute)")
    s.add_argument("--tracking-tol", type=_number("--tracking-tol"), default=DEFAULT_TRACKING_TOL, metavar="M",
                   help="the run counts as tracking when its final |e1| [m] is below this")
    s.add_argument("--no-progress", action="store_true", help="no progress bar (it shows after 2 s)")
    s.add_argument("--out", type=_path("--out"), default=None, metavar="FILE.csv",
                   help="the CSV to write (replaced atomically; required, here or in --config), with its "
                        "sidecar FILE.csv.toml: the configuration that made it and the nhtrack version")
    s.add_argument("--animate", type=_path("--animate"), default=None, metavar="FILE.gif",
                   help="also draw the run as an animation (.gif; .mp4 with nhtrack[video])")
    an = s.add_argument_group("animation (with --animate; also nhtrack animate)")
    _add_animation_options(an, defaults=False)
    po = s.add_argument_group("plant options (real actuators and sensors; --plant dae takes a current only)")
    po.add_argument("--u-max", type=_number("--u-max"), default=None, metavar="N", help="thrust limit [N]")
    po.add_argument("--delta-max", type=_number("--delta-max"), default=None, metavar="RAD",
                    help="thruster deflection limit [rad], at most pi")
    po.add_argument("--tau", type=_number("--tau"), default=None, metavar="S", help="actuator lag [s]")
    po.add_argument("--current", default=None, metavar="cx,cy", help="constant ocean current [m/s]")
    po.add_argument("--current-expr", default=None, metavar="'CX(t); CY(t)'",
                    help="an ocean current that varies in time [m/s]: two formulas in t and the --current-param "
                         "names, with the parser of --reference-expr; every path, --plant dae too")
    po.add_argument("--current-param", action="append", type=_assignment, default=None, metavar="NAME=VALUE",
                    help="a parameter of --current-expr, e.g. w=0.1 (repeat for more)")
    po.add_argument("--noise", default=None, metavar="q,theta,v,r",
                    help="measurement-noise std of position [m], heading [rad], body speeds [m/s], yaw rate "
                         "[rad/s]")
    po.add_argument("--noise-dt", type=_number("--noise-dt"), default=None, metavar="S",
                    help="noise knot spacing [s] (with --noise); default 0.01")
    po.add_argument("--seed", type=_number("--seed", positive=False, integer=True), default=None, metavar="K",
                    help="noise seed, an integer in [0, 2**53) (with --noise); default 0")


#: the animation's defaults (those of :func:`nhtrack.app.animate.animate`, which tests/test_animate.py checks)
ANIMATION_DEFAULTS = {"fps": 20.0, "speed": 1.0, "every": 1, "dpi": 80}


def _add_animation_options(group, *, defaults: bool) -> None:
    """``--fps``, ``--speed``, ``--every``, ``--dpi`` (with their defaults for ``animate``; unset elsewhere, so
    that giving one without ``--animate`` is refused)."""
    helps = {"fps": "frames per second of the animation",
             "speed": "playback factor: 2 plays the run twice as fast as real time",
             "every": "keep every N-th frame (a lighter file, the same duration)",
             "dpi": "pixels per inch of the 5.5 x 5 in frame, 20 to 400: 80 gives 440 x 400 pixels"}
    for (name, default), metavar in zip(ANIMATION_DEFAULTS.items(), ("F", "X", "N", "D")):
        group.add_argument(f"--{name}", type=_number(f"--{name}", integer=isinstance(default, int)),
                           default=default if defaults else None, metavar=metavar,
                           help=helps[name] + ("" if defaults else f" (default: {default:g})"))


def _add_animate(sub) -> None:
    an = sub.add_parser("animate", help="draw a run's CSV as an animation (GIF, or MP4 with nhtrack[video])",
                        epilog=EXIT_CODES,
                        description=_wrap("Draw the vehicle of a CSV written by nhtrack simulate as an oriented "
                                          "hull with its thrust (the force ubar = (ubar1, ubar2) of the vectored "
                                          "thruster, at the stern), the reference point and its trail, the "
                                          "vehicle's trail and the time."))
    an.add_argument("csv", type=_path("csv"), metavar="RUN.csv", help="a CSV of nhtrack simulate")
    an.add_argument("--out", type=_path("--out"), required=True, metavar="FILE.gif",
                    help="the animation to write: .gif, or .mp4 (needs imageio-ffmpeg: pip install 'nhtrack[video]')")
    _add_animation_options(an, defaults=True)
    an.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_study(sub) -> None:
    st = sub.add_parser("study", help="run (or resume) a robustness / Monte-Carlo study from a TOML file",
                        epilog=f"{STUDY_FORMAT}\n\n{EXIT_CODES}",
                        description=_wrap("Run a study on the batch engine, chunk by chunk; a killed study "
                                          "resumes where it stopped when run again."))
    st.add_argument("file", type=_path("file"), metavar="FILE.toml", help="the study file (format below)")
    st.add_argument("--out", type=_path("--out"), default=None, metavar="FILE.parquet",
                    help="results file (default: STEM.parquet in the current directory)")
    st.add_argument("--plot", action="store_true", help="draw the study's [[plot]] figures")
    st.add_argument("--plot-dir", type=_path("--plot-dir", folder=True), default=None, metavar="DIR",
                    help="where the figures go (default: beside the results)")
    st.add_argument("--restart", action="store_true",
                    help="discard the results of an earlier version of the study at --out")
    where = st.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on a Dask scheduler, e.g. tcp://host:8786 (needs nhtrack[dask])")
    where.add_argument("--local-cluster", type=_number("--local-cluster", integer=True), default=None,
                       metavar="N", help="start a Dask LocalCluster of N worker processes")
    st.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_reproduce(sub) -> None:
    r = sub.add_parser("reproduce", help="write the paper's Figs. 1-6, Fig. 5b (model mismatch) and summary.md",
                       epilog=EXIT_CODES,
                       description=_wrap("Run the paper's two scenarios of Section 6 (the point (5, -5) and the "
                                         "circle), with the terminal hold and a model mismatch beside them, and "
                                         "write Figs. 1-6, Fig. 5b and summary.md to DIR (about a minute from a "
                                         "cold cache, seconds from a warm one)."))
    r.add_argument("--out", type=_path("--out", folder=True), default=Path("figures"), metavar="DIR",
                   help="directory of the figures (created if missing)")
    r.add_argument("--gains", default=None, metavar="k1,k2,k3,k4", help="controller gains (default 1,5,25,10)")
    r.add_argument("--params", type=_path("--params"), default=None, metavar="FILE.toml", help="AUV parameters")
    r.add_argument("--animate", action="store_true",
                   help="also draw the point and circle runs as DIR/point.gif and DIR/circle.gif")
    _add_animation_options(r.add_argument_group("animation (with --animate)"), defaults=False)


def _names(option: str):
    """An argparse type: comma-separated names (checked against the registries by CompareSettings)."""
    def conv(text: str) -> tuple[str, ...]:
        names = tuple(n.strip() for n in text.split(",") if n.strip())
        if not names:
            raise argparse.ArgumentTypeError("give at least one name, comma-separated")
        return names
    conv.__name__ = option
    return conv


def _add_compare(sub) -> None:
    from .compare import DEFAULT_CONTROLLERS, DEFAULT_SCENARIOS
    c = sub.add_parser("compare", help="compare the controllers on the scenarios: compare.md, compare.csv, figures",
                       epilog=EXIT_CODES,
                       description=_wrap("Run every controller on every scenario on the same plant: the nominal "
                                         "run's metrics, a parameter Monte-Carlo on the batch engine, the "
                                         "unconstrained plant with stronger sway damping and a cross current. "
                                         "Writes DIR/compare.md, DIR/compare.csv and three figures."))
    c.add_argument("--controllers", type=_names("--controllers"), default=",".join(DEFAULT_CONTROLLERS), metavar="A,B,..",
                   help="registered controllers, comma-separated")
    c.add_argument("--scenarios", type=_names("--scenarios"), default=",".join(DEFAULT_SCENARIOS), metavar="A,B,..",
                   help="scenarios, comma-separated")
    c.add_argument("--plant", default="reduced", metavar="NAME",
                   help="the plant of every run: reduced, constrained or unconstrained")
    c.add_argument("--params", type=_path("--params"), default=None, metavar="FILE.toml",
                   help="AUV parameters (plant and every controller's model)")
    c.add_argument("--mc-runs", type=_number("--mc-runs", positive=False, integer=True), default=1000,
                   metavar="N", help="Monte-Carlo vehicles per controller (0: none)")
    c.add_argument("--mc-spread", type=_number("--mc-spread", positive=False), default=0.3, metavar="S",
                   help="each parameter scaled by a uniform factor in [1 - S, 1 + S]")
    c.add_argument("--mc-scenarios", type=_names("--mc-scenarios"), default="circle", metavar="A,B,..",
                   help="the scenarios the Monte-Carlo runs on (among --scenarios)")
    c.add_argument("--nmpc-mc-runs", type=_number("--nmpc-mc-runs", positive=False, integer=True), default=4,
                   metavar="N", help="of these, the ones NMPC runs (SciPy path, seconds each)")
    c.add_argument("--sway-factor", type=_number("--sway-factor"), default=100.0, metavar="K",
                   help="the unconstrained plant's sway damping, times the paper's")
    c.add_argument("--current", type=_number("--current", positive=False), default=None, metavar="C",
                   help="cross current along y [m/s]; default 0.2")
    c.add_argument("--current-expr", default=None, metavar="'CX(t); CY(t)'",
                   help="the current variant's current as two formulas in t [m/s], instead of --current")
    c.add_argument("--current-param", action="append", type=_assignment, default=None, metavar="NAME=VALUE",
                   help="a parameter of --current-expr, e.g. w=0.1 (repeat for more)")
    c.add_argument("--seed", type=_number("--seed", positive=False, integer=True), default=0, metavar="K",
                   help="seed of the Monte-Carlo draws (default: 0)")
    c.add_argument("--t-transient", type=_number("--t-transient", positive=False), default=10.0, metavar="T",
                   help="RMS errors are taken over t >= T [s]")
    c.add_argument("--t-final", type=_number("--t-final"), default=None, metavar="T",
                   help="horizon of every run [s]; default: the scenario's (20 s; 40 s for lemniscate, square)")
    c.add_argument("--workers", type=_number("--workers", integer=True), default=None, metavar="N",
                   help="worker processes (default: the cores, at most 4)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--out", type=_path("--out", folder=True), required=True, metavar="DIR",
                   help="directory of compare.md, compare.csv and the figures (created if missing)")


def _add_derive(sub) -> None:
    from ..vehicles.symbolic.examples import EXAMPLES
    d = sub.add_parser("derive", help="derive a system's reduction symbolically and print it",
                       description=_wrap("Print the integrability test and the reduction (15)-(23) of a "
                                         "built-in system. For a system of your own, write it with "
                                         "nhtrack.vehicles.symbolic.system.NonholonomicSystem and call "
                                         "nhtrack.vehicles.symbolic.reduction.reduce (see the README)."))
    d.add_argument("system", choices=sorted(EXAMPLES), metavar="SYSTEM",
                   help=f"one of: {', '.join(sorted(EXAMPLES))}")
    d.add_argument("--latex", action="store_true", help="print LaTeX instead of Unicode")


def _add_export(sub) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.set_defaults(reference=None, differentiate=False, config=None)
    common.add_argument("--controller", default="geometric", metavar="NAME",
                        help=f"a registered controller ({', '.join(sorted(CONTROLLERS))}; nmpc cannot be exported)")
    common.add_argument("--plant", default="constrained", metavar="NAME",
                        help="the plant whose vehicle model the law's feedback uses (nhtrack list)")
    common.add_argument("--params", type=_path("--params"), default=None, metavar="FILE.toml",
                        help="the AUV parameters of the law's model, and a [controller] table of its own options")
    common.add_argument("--gains", default=None, metavar="k1,k2,k3,k4", help="as for simulate (default 1,5,25,10)")
    common.add_argument("--terminal", choices=sorted(TERMINAL_POLICIES), default="none",
                        help="none = the law as printed; hold = the terminal hold (a point reference)")
    common.add_argument("--terminal-tol", type=_number("--terminal-tol"), default=None, metavar="TOL",
                        help="|e1| [m] of the hold's switch; default 1e-3")
    common.add_argument("--terminal-speed", type=_speed, default=None, metavar="V",
                        help="the hold switches only below this forward speed [m/s]; default any")
    src = common.add_mutually_exclusive_group()
    src.add_argument("--scenario", metavar="NAME",
                     help=f"build this reference into the library ({', '.join(scenario_names())}); without a "
                          "reference the caller passes one to every step")
    src.add_argument("--reference-expr", metavar="'X(t); Y(t)'",
                     help="build these formulas into the library, with their three derivatives")
    common.add_argument("--reference-param", action="append", type=_assignment, default=None, metavar="NAME=VALUE",
                        help="a parameter of --reference-expr (repeat for more); a parameter of the C library")
    common.add_argument("--sample-time", type=_number("--sample-time"), default=0.01, metavar="DT",
                        help="the law's default sample time [s] (params.sample_time in C)")
    common.add_argument("--name", default=None, metavar="NAME",
                        help="the C name: files and functions nhtrack_NAME_* (default: the controller's)")
    e = sub.add_parser("export-c", parents=[common], epilog=EXIT_CODES,
                       help="write a law (and its reference) as a C99 library: header, source, Makefile",
                       description=_wrap("Write DIR/nhtrack_NAME.h and .c (no heap, no mutable static data, "
                                         "<math.h> only), a Makefile, a README and a golden-vector check, "
                                         "generated from the law's hot functions; compiled with -Werror in "
                                         "double and float before DIR is written."))
    e.add_argument("--golden", type=_number("--golden", integer=True), default=None, metavar="N",
                   help="also write DIR/golden.txt, N random states with the Python law's outputs, and run the "
                        "check on them (make check)")
    e.add_argument("--seed", type=_number("--seed", positive=False, integer=True), default=0, metavar="K",
                   help="seed of the golden draws")
    e.add_argument("--no-build", action="store_true",
                   help="write the sources without compiling them (a machine without a C compiler)")
    e.add_argument("--out", type=_path("--out", folder=True), required=True, metavar="DIR",
                   help="the library's folder: new, empty, or one nhtrack export-c wrote (replaced whole)")
    f = sub.add_parser("export-fmu", parents=[common], epilog=EXIT_CODES,
                       help="build a law as an FMI 2.0 co-simulation FMU from its C (needs nhtrack[fmu])",
                       description=_wrap("Build LAW.fmu: the law's C library with an FMI 2.0 co-simulation "
                                         "wrapper, compiled with the machine's C compiler, its sources inside. "
                                         "Inputs: the measurement (and the reference, with the parameter "
                                         "use_reference_input); outputs: the commanded inputs and the "
                                         "diagnostics; parameters: the gains, the model, the sample time."))
    f.add_argument("--out", type=_path("--out"), required=True, metavar="LAW.fmu", help="the FMU to write")


def _add_list(sub) -> None:
    sub.add_parser("list", help="print the registered controllers, references and plants, one line each",
                   description=_wrap("Print the names that --controller, --plant, --scenario and study files "
                                     "take, with a line on each and, for a plugin's, where it comes from. User "
                                     "code adds to them with nhtrack.register_controller (and register_plant, "
                                     "register_reference), in a plugin (--plugin MODULE, NHTRACK_PLUGINS, or the "
                                     f"entry points {plugins.GROUP!r})."))


def _reference_params(items: list[tuple[str, float]] | None, option: str = "--reference-param") -> dict[str, float]:
    out: dict[str, float] = {}
    for name, value in items or ():
        if name in out:
            raise NhtrackError(f"{option} {name} is given twice; give each parameter once")
        out[name] = value
    return out


def _current(a: argparse.Namespace) -> "tuple[float, float] | ExpressionCurrent | None":
    """``--current cx,cy`` (a pair), ``--current-expr`` with its ``--current-param`` (an ExpressionCurrent), or None."""
    if a.current_param and a.current_expr is None:
        raise NhtrackError("--current-param names a parameter of --current-expr: give --current-expr too")
    if a.current is not None and a.current_expr is not None:
        raise NhtrackError("--current and --current-expr both give the current: give one (a constant cx,cy or "
                           "two formulas)")
    if a.current_expr is not None:
        try:
            return ExpressionCurrent.parse(a.current_expr, _reference_params(a.current_param, "--current-param"))
        except ParameterError as exc:
            raise ParameterError(f"--current-expr: {exc}") from None
    return None if a.current is None else parse_floats(a.current, 2, "--current")


def _horizon(a: argparse.Namespace) -> float:
    """``--t-final``, else the scenario's horizon, else 20 s (formulas and callables)."""
    return a.t_final or (_scenario(a).t_final if a.scenario is not None else 20.0)


def _scenario(a: argparse.Namespace):
    try:
        return get_scenario(a.scenario)
    except ParameterError as exc:
        raise NhtrackError(f"--scenario: {exc}") from None


def _reference(a: argparse.Namespace):
    """The run's reference and default start: a scenario, formulas or a callable."""
    if a.reference_param and a.reference_expr is None:
        raise NhtrackError("--reference-param names a parameter of --reference-expr: give --reference-expr too")
    if a.differentiate and a.reference is None:
        raise NhtrackError("--differentiate differentiates a --reference callable: give --reference MODULE:CALLABLE")
    if a.scenario:
        sc = _scenario(a)
        return sc.reference, sc.x0
    if a.reference_expr is not None:
        return ExpressionReference.parse(a.reference_expr, _reference_params(a.reference_param)), (0.0,) * 5
    beside = [a.config.parent] if a.config is not None else []       # a config's module sits beside it
    return _load_reference(a.reference, a.differentiate, beside), (0.0,) * 5


def _integrator_name(a: argparse.Namespace, is_dae: bool) -> str:
    """``--integrator``, checked against the plant (default: idas for the DAE plant, else scipy)."""
    name = a.integrator or ("idas" if is_dae else "scipy")
    if is_dae != (name == "idas"):
        raise NhtrackError("--integrator idas integrates the DAE plant: give --plant dae" if not is_dae else
                           f"--plant dae runs on IDAS, not --integrator {name}: drop --integrator or give idas")
    return name


def _integrator(a: argparse.Namespace, name: str):
    """The path of ``simulate``: SciPy, the compiled engine or IDAS, with the tolerances (a bad one named by
    its option)."""
    kinds = {"idas": (IdasIntegrator, {"max_num_steps": a.max_steps}),
             "engine": (EngineOptions, {"method": "dop853", "max_steps": a.max_steps}),
             "scipy": (ScipyIntegrator, {"method": "DOP853", "max_steps": a.max_steps})}
    cls, kw = kinds[name]
    with _named_option(_INTEGRATOR_OPTIONS, cls.__name__):
        return cls(rtol=a.rtol, atol=a.atol, **kw)


def _sampled(a: argparse.Namespace, plant, ctrl, ref):
    """``--sample-time`` (with ``--substeps`` and ``--sil``): the sampled loop, or None for the continuous one."""
    if a.sample_time is None:
        for given, option in ((a.substeps, "--substeps"), (a.sil, "--sil")):
            if given is not None:
                raise NhtrackError(f"{option} belongs to the sampled law: give --sample-time DT too")
        return None
    if plant.is_dae or a.integrator in ("engine", "idas"):
        raise NhtrackError("--sample-time runs the sampled loop on its own fixed steps: drop --integrator "
                           f"{a.integrator or 'idas'} (and use an ODE plant, not --plant dae)")
    for option, value, default in (("--rtol", a.rtol, 1e-9), ("--atol", a.atol, 1e-12),
                                   ("--max-steps", a.max_steps, DEFAULT_MAX_STEPS)):
        if value != default:
            raise NhtrackError(f"{option} sets the adaptive integrator; the sampled loop runs fixed steps "
                               "(--substeps per sample): drop it")
    with _named_option({"substeps": "--substeps", "sample_time": "--sample-time"}, "SampledIntegrator"):
        path = SampledIntegrator(a.sample_time, 4 if a.substeps is None else a.substeps)
    try:
        sample_indices(output_grid(_horizon(a), a.dt_out, max_samples=a.max_samples), a.sample_time)
        check_work(_horizon(a) / a.sample_time, path.substeps)
    except ParameterError as exc:
        raise NhtrackError(f"--sample-time {a.sample_time:g}: {exc}") from None
    return dataclasses.replace(path, law=_sil_law(a.sil, ctrl, ref, a.sample_time)) if a.sil else path


def _sil_law(kind: str, ctrl, ref, dt: float):
    """The exported law of ``--sil``: its C through ctypes, or its FMU through fmpy (built in a temporary
    folder)."""
    lib = CLaw(ctrl, ref if getattr(ref, "compilable", True) else None, dt)
    if kind == "c":
        return CompiledLaw(lib)
    folder = tempfile.mkdtemp(prefix="nhtrack-sil-")
    atexit.register(shutil.rmtree, folder, True)
    return FMULaw(write_fmu(lib, Path(folder) / f"{lib.prefix}.fmu"), lib)


def _load_reference(spec: str, differentiate_it: bool = False, folders: Sequence[Path] = ()):
    mod_name, sep, attr = spec.partition(":")
    if not sep or not mod_name or not attr:
        raise NhtrackError(f"--reference must look like MODULE:CALLABLE (got {spec!r})")
    if "" not in sys.path and "." not in sys.path:
        sys.path.insert(0, "")
    for folder in folders:
        if str(folder) not in sys.path:
            sys.path.append(str(folder))
    try:
        mod = importlib.import_module(mod_name)
    except (Exception, SystemExit) as exc:  # user code may raise anything while importing, even exit
        raise NhtrackError(f"--reference: cannot import module {mod_name!r}: "
                           f"{type(exc).__name__}: {exc}") from None
    func = getattr(mod, attr, None)
    if not callable(func):
        raise NhtrackError(f"--reference: {mod_name!r} has no callable {attr!r}")
    if differentiate_it:
        return differentiate(func, name=spec)
    ref = CallableReference(func, name=spec)
    try:
        ref.evaluate(0.0)   # fail early and clearly on a bad shape or value
    except InvalidReferenceError as exc:
        raise NhtrackError(f"--{exc}") from None
    return ref


def _plant_options(a: argparse.Namespace) -> PlantOptions | None:
    if a.noise is None and (a.noise_dt is not None or a.seed is not None):
        raise NhtrackError("--noise-dt and --seed set the measurement noise: give --noise too")
    kw: dict = {}
    if a.u_max is not None:
        kw["u_max"] = a.u_max
    if a.delta_max is not None:
        kw["delta_max"] = a.delta_max
    if a.tau is not None:
        kw["tau"] = a.tau
    current = _current(a)
    if current is not None:
        kw["current"] = current
    if a.noise is not None:
        kw.update(zip(("noise_q", "noise_theta", "noise_v", "noise_r"), parse_floats(a.noise, 4, "--noise")))
        kw.update(noise_dt=0.01 if a.noise_dt is None else a.noise_dt, seed=0 if a.seed is None else a.seed)
    with _named_option({f: opt for opt, fields in _PLANT_OPTION_FIELDS.items() for f in fields}, "PlantOptions"):
        return PlantOptions(**kw) if kw else None


#: the CLI option of each PlantOptions field, for messages
_PLANT_OPTION_FIELDS = {"--u-max": ("u_max",), "--delta-max": ("delta_max",), "--tau": ("tau",),
                        "--current": ("current",), "--noise": ("noise_q", "noise_theta", "noise_v", "noise_r"),
                        "--noise-dt": ("noise_dt",), "--seed": ("seed",)}
#: the CLI option of each integrator field
_INTEGRATOR_OPTIONS = {"rtol": "--rtol", "atol": "--atol", "max_steps": "--max-steps", "max_num_steps": "--max-steps"}


@contextlib.contextmanager
def _named_option(options: dict[str, str], owner: str):
    """A :class:`ParameterError` about ``owner.FIELD`` led by the CLI option of that field: ``--delta-max:
    PlantOptions.delta_max must be ...``."""
    try:
        yield
    except ParameterError as exc:
        text = str(exc)
        field = next((f for f in options if text.startswith(f"{owner}.{f} ") or f"{owner}.{f} " in text[:60]),
                     None)
        if field is None:
            raise
        raise ParameterError(f"{options[field]}: {text}") from None


def _terminal(a: argparse.Namespace):
    if a.terminal == "hold":
        speed = {} if a.terminal_speed is None else {"speed_tol": a.terminal_speed}
        return TERMINAL_POLICIES["hold"](tol=1e-3 if a.terminal_tol is None else a.terminal_tol, **speed)
    for given, option in ((a.terminal_tol, "--terminal-tol"), (a.terminal_speed, "--terminal-speed")):
        if given is not None:
            raise NhtrackError(f"{option} sets the switch of the terminal hold: give --terminal hold too")
    return TERMINAL_POLICIES[a.terminal]()


def _gains(a: argparse.Namespace) -> Gains:
    if a.gains is None:
        return Gains()
    with _named_option({k: "--gains" for k in ("k1", "k2", "k3", "k4")}, "Gains"):
        return Gains.parse(a.gains)


def _law_options(a: argparse.Namespace) -> dict:
    """The geometric family's options for the controller: the gains (default the paper's) and the terminal
    policy, to a law whose factory takes them; given to one that does not, a one-line refusal."""
    out = {}
    for keyword, option, given in (("gains", "--gains", a.gains is not None),
                                   ("terminal", "--terminal hold", a.terminal != "none")):
        if CONTROLLERS.takes(a.controller, keyword):
            out[keyword] = _gains(a) if keyword == "gains" else _terminal(a)
        elif given:
            raise NhtrackError(f"{option.split()[0]}: the controller {a.controller!r} takes no {keyword}; drop "
                               f"{option} (its own options go in the [controller] table of --params)")
    if "terminal" not in out:
        _terminal(a)                                 # --terminal-tol alone is still refused
    return out


def _registered(a: argparse.Namespace) -> None:
    """``--controller`` and ``--plant`` name registered components (one line listing them, not a traceback)."""
    for option, registry, name in (("--controller", CONTROLLERS, a.controller), ("--plant", PLANTS, a.plant)):
        if name not in registry:
            raise NhtrackError(f"{option}: unknown {registry.kind} {name!r}; choose from "
                               f"{', '.join(map(repr, sorted(registry)))} (nhtrack list; a plugin adds more: "
                               "--plugin MODULE)")


def _load_plugins(a: argparse.Namespace, folders: Sequence[Path] = ()) -> None:
    """The plugins of ``--plugin`` (and of a config's ``plugins``), looked for in the current folder and
    ``folders``."""
    for spec in a.plugins or ():
        plugins.load(spec, folders, where="--plugin")


_DEFAULT_OPTIONS = ("nhtrack {command} runs each law with its default options; a [controller] table is for "
                    "nhtrack simulate")


def _uses_params(a: argparse.Namespace, plant: object, params: AUVParams) -> None:
    """``--plant-params`` (the true vehicle's AUV parameters) given for a plant that is not built from them
    (a plugin's robot) is refused, not dropped silently."""
    if a.plant_params is None or getattr(plant, "params", None) is params:
        return
    names = ", ".join(plant_parameters(plant)) or "none"
    raise NhtrackError(f"--plant-params: plant {a.plant!r} is not built from AUV parameters (its own: {names}); "
                       "leave the option out (a study varies them by name: plant_value.NAME)")


def _params_without_table(value: Path | dict | None, option: str, why: str,
                          config: Path | None = None) -> AUVParams | None:
    """The AUVParams of a file (or a table of ``config``) that must not carry a [controller] table (``why`` says
    where it belongs)."""
    if value is None:
        return None
    params, table = _read_params(value, option, config)
    if table:
        where = value if isinstance(value, Path) else f"(the [{option[2:].replace('-', '_')}] table of {config})"
        raise NhtrackError(f"{option} {where}: {why}")
    return params


def _read_params(value: Path | dict | None, option: str, config: Path | None):
    """``--params`` / ``--plant-params``: a file, or a table inline in ``--config``; (AUVParams, [controller])."""
    if value is None:
        return AUVParams(), {}
    if isinstance(value, dict):
        where = f"{config} [{option[2:].replace('-', '_')}]"
        try:
            return params_from_table(value, where)
        except ConfigError:
            raise
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return read_params_file(value, f"{option} file")


@dataclass(frozen=True)
class _Outputs:
    """The files of a run, checked before any work."""

    csv: Path
    sidecar: Path
    config: Path | None
    animation: Path | None


def _animation_options(a: argparse.Namespace) -> dict:
    """``--fps``, ``--speed``, ``--every``, ``--dpi`` as :func:`nhtrack.app.animate.animate` takes them."""
    return {k: default if getattr(a, k) is None else getattr(a, k) for k, default in ANIMATION_DEFAULTS.items()}


def _outputs(a: argparse.Namespace, t_final: float) -> _Outputs:
    """The run's files, each checked (the animation's options and frames too, for a run of ``t_final`` s),
    and distinct."""
    if a.out is None:
        raise NhtrackError('--out: give the CSV to write (--out FILE.csv, or out = "FILE.csv" in --config)')
    csv = check_output_path(a.out, "--out")
    animation = None
    if a.animate is not None:
        from .animate import check_animation_path
        animation = check_animation_path(a.animate, "--animate", duration=t_final, **_animation_options(a))
    elif any(v is not None for v in (a.fps, a.speed, a.every, a.dpi)):
        raise NhtrackError("--fps, --speed, --every and --dpi set the animation: give --animate FILE.gif too")
    outs = _Outputs(csv, check_output_path(sidecar_path(csv), "the CSV's sidecar"),
                    check_output_path(a.save_config, "--save-config") if a.save_config else None, animation)
    named = [(n, Path(os.path.realpath(f))) for n, f in (("--out", outs.csv), ("the CSV's sidecar", outs.sidecar),
                                                         ("--save-config", outs.config), ("--animate", animation))
             if f is not None]
    for i, (name, path) in enumerate(named):
        for other, path2 in named[:i]:
            if path == path2:
                raise NhtrackError(f"{other} and {name} name the same file {str(path)!r}; give each its own")
    return outs


def _cmd_simulate(a: argparse.Namespace) -> int:
    if a.config is not None:
        apply_config(a.simulate_parser, a, a.config, given_options(a.simulate_parser, a.command_args))
    if a.scenario is None and a.reference is None and a.reference_expr is None:
        raise NhtrackError("give the reference: --scenario, --reference or --reference-expr (or scenario = ... "
                           "in --config)")
    _load_plugins(a, [a.config.parent] if a.config is not None else [])
    _registered(a)
    t_final = _horizon(a)
    outs = _outputs(a, t_final)
    params, options_table = _read_params(a.params, "--params", a.config)
    plant_params = _params_without_table(a.plant_params, "--plant-params", "a [controller] table belongs in "
                                         "--params (the controller's file), not in the true vehicle's",
                                         a.config) or params
    ref, x0 = _reference(a)
    plant = PLANTS.create(a.plant, params=plant_params)
    _uses_params(a, plant, plant_params)
    n = len(plant.q_names) + len(plant.v_names)              # a start is (q, v), whatever the plant integrates
    x0 = parse_floats(a.x0, n, "--x0") if a.x0 is not None else tuple(float(v) for v in (x0 or (0.0,) * n))
    given = _law_options(a)
    ctrl = create_controller(a.controller, a.plant, params, reference=ref, **given, **options_table)
    options = _plant_options(a)
    if options is not None and plant.is_dae and options.replace(current=(0.0, 0.0)) != PlantOptions():
        raise NhtrackError("plant options (--u-max, --tau, --noise, ...) need an ODE plant, not --plant dae (a "
                           "current it takes)")
    integrator = _integrator_name(a, plant.is_dae)
    path = _sampled(a, plant, ctrl, ref) or _integrator(a, integrator)
    resolved = {"x0": list(x0), "t_final": t_final, "integrator": integrator,
                "gains": (a.gains or DEFAULT_GAINS_TEXT) if "gains" in given else None,
                "plugins": list(a.plugins) if a.plugins else None,
                "params": params_table(params, options_table),
                "plant_params": params_table(plant_params) if a.plant_params is not None else None}
    try:
        res = simulate(plant, ctrl, ref, x0, t_final, dt_out=a.dt_out, integrator=path,
                       plant_options=options, max_samples=a.max_samples,
                       progress=not a.no_progress and sys.stderr.isatty())
    except SimulationInterrupted as stop:
        rows = stop.result.t.size
        if rows:
            _write_run(stop.result, outs, a, resolved, "INTERRUPTED", draw=False)
        wrote = f"wrote {rows} rows to {outs.csv}" if rows else f"no rows to write; {outs.csv} untouched"
        print(f"nhtrack: interrupted at t={stop.result.t_stop:.6g}; {wrote}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if res.t.size == 0:
        raise NhtrackError(f"the run stopped before its first sample ({res.status.name}): {res.message}; "
                           f"nothing written")
    if _write_run(res, outs, a, resolved, res.status.name, draw=res.t.size > 1):
        print(f"nhtrack: interrupted while drawing the animation; wrote {res.t.size} rows to {outs.csv}, without "
              f"{outs.animation}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if res.ok:
        print(f"wrote {outs.csv} ({res.t.size} rows): {res.summary()}")
    if res.status == Status.REACHED:               # a success that ends before the horizon: say why, and where
        print(f"nhtrack: the run ends at t={res.t_stop:.6g} ({res.status.name}): {res.message}", file=sys.stderr)
    if not res.ok:
        print(f"nhtrack: simulation stopped: {res.status.name}: {res.message}; wrote {res.t.size} rows "
              f"to {outs.csv}", file=sys.stderr)
        return EXIT_SIM_FAILED
    print(f"nhtrack: tracking {res.tracking(a.tracking_tol)}", file=sys.stderr)
    return EXIT_OK


def _write_run(res: SimResult, outs: _Outputs, a: argparse.Namespace, resolved: dict, status: str,
               draw: bool) -> bool:
    """The run's files as one set (:class:`~nhtrack.fileio.OutputSet`): the CSV, its sidecar (the
    configuration that made it, with the versions, the status and t_stop), --save-config and, when ``draw``,
    the --animate movie (else an old movie of that name goes: it showed another run). A failure or kill at any
    point leaves every file as it was, or every file new. A Ctrl-C while the movie is drawn writes the run
    without it (and removes the old movie); returns whether that happened."""
    interrupted, seconds = False, 0.0
    with OutputSet() as files:
        with files.open(outs.csv, "w", "--out", newline="") as fh:
            res.write_csv(fh)
        prov = provenance(status=status, rows=res.t.size, t_stop=res.t_stop, argv=a.argv,
                          csv_sha256=_sha256(fh.name))
        files.write(outs.sidecar, config_text(effective_config(a.simulate_parser, a, resolved, outs.sidecar.parent,
                                                               ANIMATION), prov, outs.sidecar.name),
                    "the CSV's sidecar")
        if outs.config is not None:
            files.write(outs.config, config_text(effective_config(a.simulate_parser, a, resolved, outs.config.parent),
                                                 prov, outs.config.name), "--save-config")
        if outs.animation is not None and draw:
            try:
                seconds = _draw_into(files, res, outs.animation, a, progress=not a.no_progress and sys.stderr.isatty())
            except KeyboardInterrupt:
                files.unstage(outs.animation)
                interrupted = True
        if outs.animation is not None and (interrupted or not draw):
            files.remove(outs.animation)
        files.commit()
    if outs.animation is not None and draw and not interrupted:
        print(f"wrote {outs.animation} in {seconds:.1f} s")
    return interrupted


def _sha256(path: str) -> str:
    """The SHA-256 of a file (the CSV a sidecar describes)."""
    import hashlib
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _draw_into(files: OutputSet, res: SimResult, target: Path, a: argparse.Namespace, progress: bool = False) -> float:
    """``--animate``: the run drawn at ``a``'s --fps, --speed, --every (20 fps, real time, every frame) into
    ``target``'s temporary in ``files``; the seconds it took. A failure names ``target``, not the temporary."""
    from .animate import animate
    t0 = time.perf_counter()
    try:
        animate(res, files.stage(target, "--animate", keep_suffix=True), progress=progress, in_place=True,
                **_animation_options(a))
    except OSError as exc:
        if exc.filename == str(target):
            raise
        raise OutputError(exc.errno or 0, exc.strerror or str(exc), str(target)) from None
    return time.perf_counter() - t0


def _cmd_reproduce(a: argparse.Namespace) -> int:
    from .animate import check_animation_path
    from .reproduce import reproduce
    gains = _gains(a)
    params = _params_without_table(a.params, "--params", _DEFAULT_OPTIONS.format(command="reproduce"))
    if not a.animate and any(v is not None for v in (a.fps, a.speed, a.every, a.dpi)):
        raise NhtrackError("--fps, --speed, --every and --dpi set the animations: give --animate too")
    t0 = time.perf_counter()
    names = ("point", "circle") if a.animate else ()
    with output_dir(a.out, "--out"), OutputSet() as files:
        for name in names:
            check_animation_path(a.out / f"{name}.gif", "--animate", duration=get_scenario(name).t_final,
                                 **_animation_options(a))
        rep = reproduce(a.out, gains=gains, params=params, files=files)
        seconds = {name: _draw_into(files, rep.runs[name], a.out / f"{name}.gif", a) for name in names}
        files.commit()
    for f in rep.figures:
        print(f"wrote {f}")
    print(f"wrote {rep.summary} in {time.perf_counter() - t0:.1f} s")
    for name in names:
        print(f"wrote {a.out / f'{name}.gif'} in {seconds[name]:.1f} s")
    return EXIT_OK


def _cmd_animate(a: argparse.Namespace) -> int:
    from .animate import animate, check_animation_path, read_run_csv
    out = check_animation_path(a.out, "--out", **_animation_options(a))
    track = read_run_csv(a.csv)
    t0 = time.perf_counter()
    animate(track, out, progress=not a.no_progress and sys.stderr.isatty(), **_animation_options(a))
    print(f"wrote {out} in {time.perf_counter() - t0:.1f} s")
    return EXIT_OK


def _compare_current(a: argparse.Namespace) -> dict:
    """The current variant's settings: ``--current C`` (default 0.2 m/s along y) or ``--current-expr`` with its
    ``--current-param`` values, not both."""
    if a.current is not None and a.current_expr is not None:
        raise NhtrackError("--current and --current-expr both give the current variant's current: give one")
    params = tuple(_reference_params(a.current_param, "--current-param").items())
    return dict(current=0.2 if a.current is None else a.current, current_expr=a.current_expr, current_params=params)


def _cmd_compare(a: argparse.Namespace) -> int:
    from .compare import CompareSettings, compare, default_workers
    params = _params_without_table(a.params, "--params", _DEFAULT_OPTIONS.format(command="compare")) or AUVParams()
    settings = CompareSettings(controllers=a.controllers, scenarios=a.scenarios, plant=a.plant, params=params,
                               mc_runs=a.mc_runs, mc_spread=a.mc_spread, mc_scenarios=a.mc_scenarios,
                               nmpc_mc_runs=a.nmpc_mc_runs, sway_factor=a.sway_factor,
                               **_compare_current(a), seed=a.seed, workers=a.workers or default_workers(), t_final=a.t_final,
                               t_transient=a.t_transient)
    with output_dir(a.out, "--out"):
        rep = compare(a.out, settings, progress=not a.no_progress and sys.stderr.isatty())
    for f in (rep.table, rep.csv, *rep.figures):
        print(f"wrote {f}")
    print(f"compared {len(settings.controllers)} controllers on {len(settings.scenarios)} scenarios in "
          f"{rep.seconds:.1f} s")
    return EXIT_OK


def _cmd_study(a: argparse.Namespace) -> int:
    from ..studies.runner import run_study
    from ..studies.spec import StudySpec
    spec = StudySpec.from_toml(a.file)
    out = a.out or Path(a.file.stem + ".parquet")
    if a.plot_dir is not None and not a.plot:
        raise NhtrackError("--plot-dir is where --plot draws the figures: give --plot too")
    plot_dir = (a.plot_dir if a.plot_dir is not None else (out.parent if str(out.parent) else Path("."))) \
        if a.plot else None
    scheduler = "local" if a.local_cluster else a.scheduler
    res = run_study(spec, out, restart=a.restart, progress=not a.no_progress, scheduler=scheduler,
                    n_workers=a.local_cluster, plot_dir=plot_dir)
    print(res.summary())
    for f in res.figures:
        print(f"wrote {f}")
    return EXIT_OK


def _cmd_derive(a: argparse.Namespace) -> int:
    from ..vehicles.symbolic.examples import EXAMPLES
    from ..vehicles.symbolic.reduction import reduce
    t0 = time.perf_counter()
    red = reduce(EXAMPLES[a.system]())
    print(red.latex() if a.latex else red.pretty())
    print(f"{'% ' if a.latex else ''}derived in {time.perf_counter() - t0:.2f} s")
    return EXIT_OK


def _export_law(a: argparse.Namespace) -> CLaw:
    """The law of ``export-c`` / ``export-fmu``, with the reference it builds in (or none)."""
    _load_plugins(a)
    _registered(a)
    params, options_table = _read_params(a.params, "--params", None)
    ref = _reference(a)[0] if (a.scenario or a.reference_expr is not None) else None
    if a.reference_param and a.reference_expr is None:
        raise NhtrackError("--reference-param names a parameter of --reference-expr: give --reference-expr too")
    if not getattr(CONTROLLERS.entry(a.controller).factory, "compilable", True):
        raise NhtrackError(f"--controller {a.controller}: the law cannot be exported as C: it calls Python objects "
                           "at each step (NMPC solves an optimisation with IPOPT)")
    given = _law_options(a)
    ctrl = create_controller(a.controller, a.plant, params, reference=ref, **given, **options_table)
    with _named_option({"sample_time": "--sample-time"}, "CLaw"):
        return CLaw(ctrl, ref, a.sample_time, c_name(a.name, "--name", strict=True) if a.name is not None else "")


def _cmd_export_c(a: argparse.Namespace) -> int:
    check_target(a.out)
    if a.golden is not None and a.no_build:
        raise NhtrackError("--golden runs the check, which compiles: drop --no-build")
    lib = _export_law(a)
    checks = write_library(lib, a.out, golden=a.golden or 0, build=not a.no_build, seed=a.seed)
    print(f"wrote {a.out}: {lib.prefix}.h, {lib.prefix}.c, Makefile, README.md, test_golden.c"
          + (", golden.txt" if a.golden else ""))
    for line in checks:
        print(f"  {line}")
    return EXIT_OK


def _cmd_export_fmu(a: argparse.Namespace) -> int:
    check_output_path(a.out, "--out")
    lib = _export_law(a)
    write_fmu(lib, a.out)
    print(f"wrote {a.out}: FMI 2.0 co-simulation, {lib.sizes['NM']} measurement inputs, {lib.sizes['NU']} "
          f"commanded outputs, sample time {lib.sample_time:g} s")
    return EXIT_OK


def _cmd_list(a: argparse.Namespace) -> int:
    for title, reg in (("controllers", CONTROLLERS), ("references", REFERENCES), ("plants", PLANTS)):
        print(f"{title}:")
        for name in sorted(reg):
            entry = reg[name]
            origin = "" if entry.origin == "nhtrack" else f"  [from {entry.origin}]"
            print(f"  {name:14s} {entry.summary}{origin}")
    print("scenarios (--scenario): " + ", ".join(scenario_names()))
    return EXIT_OK


_COMMANDS = {"simulate": _cmd_simulate, "reproduce": _cmd_reproduce, "compare": _cmd_compare, "derive": _cmd_derive,
             "study": _cmd_study, "list": _cmd_list, "animate": _cmd_animate, "export-c": _cmd_export_c,
             "export-fmu": _cmd_export_fmu}
_INTERRUPTED = {"study": "interrupted; finished study chunks are kept, run the same command to resume"}


def _quiet_teardown() -> None:
    """The outcome is decided: a Ctrl-C while Python shuts down (Dask's clusters, threads) changes nothing."""
    if _PROGRAM["ours"] and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _on_sigint(signum, frame) -> None:
    """Ctrl-C: ``KeyboardInterrupt``, and a note that it came, for when a library swallows the exception
    (one raised in a garbage-collector callback or a ``__del__`` is only printed)."""
    _PROGRAM["interrupted"] = True
    raise KeyboardInterrupt


def _watch_interrupts() -> None:
    if _PROGRAM["ours"] and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_sigint)


#: whether :func:`main` runs as the program (the console script, not a call from Python code), and whether a
#: Ctrl-C came
_PROGRAM = {"ours": False, "interrupted": False}


def program() -> int:
    """The ``nhtrack`` console script and ``python -m nhtrack``: :func:`main` as the process itself, which may
    take over Ctrl-C (a note of one that a library swallows, none during the teardown)."""
    return main(program=True)


def main(argv: Sequence[str] | None = None, *, program: bool = False) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); the exit code. Called from Python
    (``program=False``), it leaves the caller's signal handlers as they are."""
    command = None
    _PROGRAM.update(ours=program, interrupted=False)
    try:
        args = list(sys.argv[1:] if argv is None else argv)
        _early_plugins(args)
        parser = build_parser()                  # (it imports the commands' modules: a Ctrl-C may come here)
        a = parser.parse_args(args)
        command = a.command
        a.argv = args
        a.command_args = args[args.index(command) + 1:] if command in args else []
        if command is None:                      # a bare `nhtrack`: the usage, with the commands
            parser.print_help()
            return EXIT_OK
        _watch_interrupts()
        code = _COMMANDS[command](a)
        _quiet_teardown()
        if _PROGRAM["interrupted"] and code != EXIT_INTERRUPTED:   # a Ctrl-C a library swallowed: still ends it
            raise KeyboardInterrupt
        return code
    except _UsageError as exc:
        print(f"nhtrack: error: {exc}", file=sys.stderr)
    except KeyboardInterrupt:
        _quiet_teardown()
        print(f"nhtrack: {_INTERRUPTED.get(command, 'interrupted')}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:                      # the reader went away (`nhtrack derive auv | head`)
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:                       # a file system error: the file and the reason, no errno code
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"nhtrack: error: {where}{exc.strerror or exc}", file=sys.stderr)
    except (NhtrackError, ValueError) as exc:
        print(f"nhtrack: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(program())
