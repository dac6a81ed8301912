"""One-file runs: every option of ``nhtrack simulate`` in a TOML file, and the effective one written back.

``nhtrack simulate --config RUN.toml`` reads the options from ``RUN.toml``;
options given on the command line override the file's. A key is an option's
long name without its dashes (``t_final`` or ``t-final``), and its value is
what the option takes, typed as TOML::

    # RUN.toml
    plugins = ["mylaws"]                           # modules that register components (--plugin)
    reference_expr = ["a*sin(t/2)", "3*sin(t)"]   # or scenario = "circle", or reference = "mod:func"
    reference_param = { a = 4.0 }
    controller = "geometric"
    gains = [1.0, 5.0, 25.0, 10.0]
    x0 = [0.0, 0.0, 0.0, 0.0, 0.0]
    t_final = 30.0
    plant = "constrained"
    integrator = "engine"
    u_max = 40.0
    current_expr = ["0.1*sin(w*t)", "0.05"]         # or current = [0.2, 0.0]
    current_param = { w = 0.1 }
    out = "run.csv"
    [params]                 # the AUV parameters inline (fields of AUVParams, and a [params.controller]
    D_r = -1.8               # table), or params = "auv.toml"

Relative paths are relative to the file's folder. A command-line source of the
reference (``--scenario``, ``--reference``, ``--reference-expr``) replaces the
file's, with its companions (``reference_param``, ``differentiate``); a
``--reference-param`` alone replaces that parameter of the file's and keeps the others.
The current works the same way: ``--current`` or ``--current-expr`` replaces the
file's current (``current``, or ``current_expr`` with its ``current_param``), and a
``--current-param`` alone replaces that parameter.

``--save-config FILE`` writes the effective configuration of a run: every
option with the value the run used (the scenario's start and horizon, the
parameters inline), so ``--config FILE`` repeats the run bit for bit. The same
file, less the animation options (:data:`ANIMATION`: a rerun does not redraw
the GIF), is written beside every CSV as its sidecar ``RUN.csv.toml``, with a
``[provenance]`` table (nhtrack and library versions, time, command, status),
which a config ignores when read.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import ConfigError
from ..fileio import read_toml
from ..validate import parse_floats

__all__ = ["CONFIG_FREE", "SOURCES", "ANIMATION", "given_options", "apply_config", "effective_config",
           "config_text", "sidecar_path", "provenance"]

#: options of ``simulate`` that are not keys of a config file
CONFIG_FREE = ("help", "config", "save_config", "no_progress")
#: the mutually exclusive sources of the reference, each with the options that belong to it
SOURCES = {"scenario": (), "reference": ("differentiate",), "reference_expr": ("reference_param",)}
#: the mutually exclusive forms of the current, each with the options that belong to it
CURRENTS = {"current": (), "current_expr": ("current_param",)}
#: the options given as comma-separated numbers on the command line, and lists in a file
_LISTS = {"gains": 4, "x0": 5, "current": 2, "noise": 4}
#: the options that are files, relative to the config file's folder
_PATHS = ("params", "plant_params", "out", "animate")
#: options whose value may be a table in a file: the parameters inline
_TABLES = ("params", "plant_params")


def _actions(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {a.dest: a for a in parser._actions if a.dest not in CONFIG_FREE}   # noqa: SLF001 (argparse has no API)


def given_options(parser: argparse.ArgumentParser, argv: Sequence[str]) -> set[str]:
    """The options (dests) that ``argv``, the arguments of the command ``parser``, give explicitly."""
    saved = {a: a.default for a in parser._actions}                             # noqa: SLF001
    try:
        for a in saved:
            a.default = argparse.SUPPRESS
        ns, _ = parser.parse_known_args(list(argv))
    finally:
        for a, d in saved.items():
            a.default = d
    return set(vars(ns))


def read_config(path: Path) -> dict[str, Any]:
    """The table of a config file, or a one-line :class:`~nhtrack.errors.ConfigError`."""
    data = read_toml(path, "--config")
    data.pop("provenance", None)                         # what made a saved config: informative only
    return data


def _convert(action: argparse.Action, text: str, where: str) -> Any:
    if action.type is not None:
        try:
            value = action.type(text)
        except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
            raise ConfigError(f"{where}: {exc}") from None
    else:
        value = text
    if action.choices is not None and value not in action.choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(str, action.choices))} (got {value!r})")
    return value


def _text(value: Any, where: str) -> str:
    """A TOML value as the command line would give it: a string, a number, or numbers joined by commas."""
    if isinstance(value, str):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return repr(value)
    if isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return ",".join(repr(v) for v in value)
    raise ConfigError(f"{where}: must be a string, a number or a list of numbers (got {value!r})")


def _value(action: argparse.Action, key: str, value: Any, source: str, base: Path) -> Any:
    """One key of a config file as the option's value, checked as the command line checks it."""
    where = f"{source}: {key}"
    if action.dest in _TABLES and isinstance(value, Mapping):
        return dict(value)
    if action.nargs == 0:                                              # a flag
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false (got {value!r})")
        return value
    if action.dest in ("reference_param", "current_param"):
        if isinstance(value, Mapping):
            value = [f"{k}={_text(v, f'{where}.{k}')}" for k, v in value.items()]
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise ConfigError(f"{where}: must be a table {{ a = 1.5 }} (got {value!r})")
        return [_convert(action, v, where) for v in value]
    if action.dest == "plugins":
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise ConfigError(f'{where}: must be a list of module names such as ["mylaws"] (got {value!r})')
        return list(value)
    if action.dest in ("reference_expr", "current_expr") and isinstance(value, list):
        if not (len(value) == 2 and all(isinstance(v, str) for v in value)):
            axes = '"X(t)", "Y(t)"' if action.dest == "reference_expr" else '"CX(t)", "CY(t)"'
            raise ConfigError(f'{where}: must be two formulas [{axes}] (got {value!r})')
        value = "; ".join(value)
    if action.dest in _PATHS and not isinstance(value, str):
        tables = " or a table of its fields" if action.dest in _TABLES else ""
        raise ConfigError(f"{where}: must be a file name{tables} (got {value!r})")
    out = _convert(action, _text(value, where), where)
    if action.dest in _LISTS:
        parse_floats(out, _LISTS[action.dest], where)
    if action.dest in _PATHS:
        out = Path(out) if Path(out).is_absolute() else base / out
    return out


def apply_config(parser: argparse.ArgumentParser, a: argparse.Namespace, path: Path, given: set[str]) -> None:
    """Fill ``a`` with the options of the config file ``path`` that the command line did not give."""
    actions = _actions(parser)
    data = read_config(path)
    source, base = str(path), Path(path).parent
    values = {}
    for key, value in data.items():
        dest = key.replace("-", "_")
        if dest not in actions:
            hint = " (a command-line option)" if dest in CONFIG_FREE else ""
            raise ConfigError(f"{source}: unknown key {key!r}{hint}; the keys are the options of nhtrack simulate: "
                              f"{', '.join(d for d in actions if d != 'command')}")
        if dest in values:
            raise ConfigError(f"{source}: {key!r} is given twice (as {key} and {key.replace('_', '-')})")
        values[dest] = _value(actions[dest], key, value, source, base)
    for group, what, param in ((SOURCES, "source of the reference", "reference_param"),
                               (CURRENTS, "form of the current", "current_param")):
        in_file = [s for s in group if s in values]
        if len(in_file) > 1:
            raise ConfigError(f"{source}: {' and '.join(in_file)} are both given; give one {what}")
        if given & set(group):                                         # the command line's wins
            for s in in_file:
                for dest in (s, *group[s]):
                    values.pop(dest, None)
        elif param in given and param in values:                       # the file's parameters, some replaced
            mine = {k for k, _ in getattr(a, param)}
            setattr(a, param, [(k, v) for k, v in values.pop(param) if k not in mine] + getattr(a, param))
    if "plugins" in given and "plugins" in values:                  # the file's plugins, and the command line's
        a.plugins = list(dict.fromkeys(values.pop("plugins") + a.plugins))
    for dest, value in values.items():
        if dest not in given:
            setattr(a, dest, value)


def _file_value(value: Any, base: Path) -> Any:
    """A value as a config file holds it: a path relative to the file's folder ``base``, a list for a tuple."""
    if isinstance(value, Path):
        try:
            return os.path.relpath(value.resolve(), base.resolve())
        except ValueError:                                 # another drive (Windows): keep it absolute
            return str(value.resolve())
    if isinstance(value, tuple):
        return list(value)
    return value


#: the options that draw a run rather than make it: not in a CSV's sidecar
ANIMATION = ("animate", "fps", "speed", "every", "dpi")


def effective_config(parser: argparse.ArgumentParser, a: argparse.Namespace, resolved: Mapping[str, Any],
                     base: Path, leave_out: Sequence[str] = ()) -> dict[str, Any]:
    """The configuration a run used, in the order of ``simulate``'s options: ``a``'s values with ``resolved``
    (the start, horizon, integrator and parameters the run chose) in place; paths relative to ``base``;
    without the options ``leave_out``."""
    out: dict[str, Any] = {}
    for dest in _actions(parser):
        if dest in leave_out:
            continue
        value = resolved[dest] if dest in resolved else getattr(a, dest, None)
        if value is None or value is False:
            continue
        if dest in _LISTS and isinstance(value, str):
            value = list(parse_floats(value, _LISTS[dest], f"--{dest.replace('_', '-')}"))
        if dest in ("reference_param", "current_param"):
            value = dict(value)
        out[dest] = _file_value(value, base)
    return out


def provenance(status: str | None = None, rows: int | None = None, t_stop: float | None = None,
               argv: Sequence[str] | None = None, csv_sha256: str | None = None) -> dict:
    """What made a result file: versions, time, the command, and the run's status, rows and ``t_stop`` (an
    interrupted or failed run's CSV ends there, though its configuration runs to ``t_final``)."""
    import numba
    import numpy
    import scipy
    import sympy
    out: dict[str, Any] = {"nhtrack": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
                           "scipy": scipy.__version__, "sympy": sympy.__version__, "numba": numba.__version__,
                           "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    if status is not None:
        out["status"] = status
    if rows is not None:
        out["rows"] = int(rows)
    if t_stop is not None:
        out["t_stop"] = float(t_stop)
    if argv is not None:
        out["command"] = shlex.join(["nhtrack", *argv])
    if csv_sha256 is not None:
        out["csv_sha256"] = csv_sha256
    return out


def config_text(config: Mapping[str, Any], prov: Mapping[str, Any] | None = None, name: str = "FILE.toml") -> str:
    """``config`` (and a ``[provenance]`` table) as the TOML text of the file ``name`` (a sidecar, a
    ``--save-config`` file)."""
    import tomli_w
    head = (f"# nhtrack simulate configuration, written by nhtrack {__version__}\n"
            f"# run it again: nhtrack simulate --config {name}\n")
    body = dict(config)
    if prov:
        body["provenance"] = dict(prov)
    return head + tomli_w.dumps(body)


def sidecar_path(csv_path: Path) -> Path:
    """The sidecar of a results CSV: ``RUN.csv.toml`` beside ``RUN.csv``."""
    return Path(csv_path).with_name(Path(csv_path).name + ".toml")
