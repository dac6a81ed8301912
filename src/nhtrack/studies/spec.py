"""Study files: a validated specification and its deterministic design.

A study is a TOML file (or a mapping of the same shape)::

    [study]
    name = "basin_circle"
    design = "grid"            # "grid": Cartesian product; "random": n seeded samples
    # n = 10000                # random designs only
    seed = 1                   # design sampling and per-run noise seeds
    chunk = 1000               # runs per chunk (one part file, one Dask task)
    # max_runs = 20000000      # raise the size limit MAX_RUNS (10 million runs) for this study
    t_final = 30.0
    dt_out = 0.05
    t_transient = 20.0         # RMS / max |e1| from here on
    tol = 0.01                 # settling tolerance on |e1| [m]

    [scenario]
    reference = "circle"       # "point", "circle", "lemniscate", "square" (+ their fields), or formulas:
    # reference = { expr = ["a*sin(t/2)", "3*sin(t)"], params = { a = 4.0 } }   (ExpressionReference)
    plant = "constrained"      # "reduced", "constrained", "unconstrained"
    controller = "geometric"   # any registered controller (nhtrack list)
    # terminal_tol = 1e-3      # a point only: the terminal hold at |e1| <= terminal_tol [m] (0: none),
    # release = 10.0           #   back to tracking past release * terminal_tol across the held axis,
    # terminal_speed = 0.05    #   and switching only while slower through the water than this [m/s]

    [engine]                   # EngineOptions
    rtol = 1e-7

    [controller]               # the controller's own options (as in a params file; docs/robust.md)
    adaptation = { gamma_r2 = 100.0 }

    [model]                    # the controller's model (AUVParams fields)

    [base]                     # fixed values of what is not varied
    x0 = [0, 0, 0, 0, 0]
    gains = [1, 5, 25, 10]
    plant = { D_u = 0.1 }      # relative errors of the plant against the model
    plant_scale = { D_r = 2.0 }       # factors on the model's values
    plant_value = { D_v = -1990.0 }   # absolute plant values
    options = { u_max = 20.0 } # PlantOptions fields (current as [cx, cy], or a formula current:
                               # current = { expr = ["0.1*sin(w*t)", "0"], params = { w = 0.1 } })

    [vary]                     # one key per dimension
    "x0.q3" = { range = [-3.141592653589793, 3.141592653589793], n = 101 }
    "plant.m" = { range = [-0.3, 0.3] }          # random: uniform
    "options.u_max" = { values = [10.0, 20.0, inf] }

    [[plot]]                   # figures of ``nhtrack study --plot``
    type = "heatmap"; x = "x0.q3"; y = "x0.q1"; metric = "settling_time"; agg = "max"
    # also: "histogram", "line", "scatter"; log, by, where = { key = value }, and for line and
    # scatter xlog = true with x_offset = X to plot |x - X| on a log axis
    # metric: a column of nhtrack.solvers.engine.METRIC_COLUMNS (rms_e1, settling_time, iae,
    # itae, control_energy, tv_u, ...), t_stop or failed

Dimension keys name what they vary, in the loop's own names:

* ``x0.<name>``: the start, by the plant's configuration and speed names
  (the AUV's ``q1, q2, q3, v1, v2``; a diff-drive robot's ``x, y, theta, ...``);
  ``x0.theta0``, for a law that declares a heading reference
  (``Controller.heading_reference``, the geometric law's q3r of (30)) on a
  unicycle-type plant, is the initial heading error ``theta(0) = q3 - q3r(0)``
  of (31): q3 is set from the law's own heading at the start;
* ``plant.<name>`` (relative error: the model's value times ``1 + x``),
  ``plant_scale.<name>`` (a factor) and ``plant_value.<name>`` (an absolute
  value), for every named parameter of the plant
  (:func:`nhtrack.protocols.plant_parameters`: the AUV's :class:`AUVParams`
  fields, a generated model's ``param_names``);
* ``gains.{k1,k2,k3,k4}``, for a law that takes ``Gains`` (each run's
  controller is built with its gains by its registered factory);
* ``controller.<path>``: any scalar field of the controller's own struct
  (``hot_params()``), by its dotted path, such as ``controller.gains.k2`` or
  ``controller.adapt.gamma_r2``, written into each run's record as given;
* ``options.<PlantOptions field>`` (``current_x``, ``current_y`` for a
  constant current, which adds to a formula current), for a formula
  reference ``reference.<its parameter>`` and for a formula current
  ``current.<its parameter>``.

A dimension is ``values = [...]``, ``range = [lo, hi]``
with ``n`` (grid) or alone (random, uniform), or ``normal = [mean, std]``
(random); ``log = true`` spaces a range geometrically.

Every error names the offending key, in one line. A value is checked when the
study is read: every base value, and every ``[vary]`` dimension on its own
(each listed value, both ends of a range, the mean of a normal law) with the
other inputs at their base values. Combinations of dimensions are checked when
a chunk's runs are built; a chunk that fails stops the study with the keys and
the runs, and keeps the chunks already written.

Size limit: a study has at most :data:`MAX_RUNS` runs (10 million) unless
``[study] max_runs = N`` raises the limit for that study. The merged table
holds about 25 columns per run (about 250 bytes in memory once loaded, 100-200
on disk), so 10 million runs are 2-3 GB to load and, at 200-2000 runs/s on two
cores, hours to a day to run. Sizes are computed exactly (Python integers), so a
huge grid is refused by its sizes instead of overflowing.

Designs: a grid's values are computed per run from its index, exactly
``np.linspace(lo, hi, n)`` (or ``np.geomspace``) at that index. A random design
draws, for dimension ``j`` and each block ``b`` of :data:`BLOCK` runs, from its
own stream ``SeedSequence(seed, spawn_key=(2, j, b))``, so a chunk's values cost
O(chunk size), do not depend on ``chunk``, and are fixed by the seed (per-run
noise seeds use ``spawn_key=(1, run)``). Results of random studies carry
:data:`DESIGN_VERSION` in their digest, so results drawn by an older design
are never mixed with new ones.

Examples
--------
>>> spec = StudySpec.from_mapping({"study": {"name": "demo", "design": "grid", "t_final": 5.0},
...                                "vary": {"x0.q3": {"range": [-1.0, 1.0], "n": 3}}})
>>> spec.n_runs, design(spec)["x0.q3"].tolist()
(3, [-1.0, 0.0, 1.0])
>>> StudySpec.from_mapping({"study": {"name": "x", "t_final": 5.0}, "vary": {"x0.q7": {"values": [1]}}})
Traceback (most recent call last):
...
nhtrack.errors.ConfigError: study: [vary] key 'x0.q7': unknown field 'q7'; choose one of q1, q2, q3, v1, v2, theta0
>>> StudySpec.from_mapping({"study": {"name": "big", "t_final": 5.0},
...                         "vary": {f"x0.q{i}": {"range": [0, 1], "n": 3_000_000} for i in (1, 2, 3)}})
... # doctest: +ELLIPSIS
Traceback (most recent call last):
...
nhtrack.errors.ConfigError: study: [study]: the grid x0.q1 (3,000,000) x ... has 27,000,000,000,000,000,000 runs, ...
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import plugins
from ..errors import ConfigError, NhtrackError
from ..fileio import MAX_TOML_BYTES, parse_toml, read_limited
from ..loop.options import PlantOptions
from ..protocols import plant_parameters, plant_params_with
from ..structs import from_tuple, records
from ..references.expression import ExpressionReference
from ..references.families import Reference
from ..registry import CONTROLLERS, PLANTS, REFERENCES, controller_factory, create_controller
from ..vehicles.auv.params import AUVParams

__all__ = ["StudySpec", "Dimension", "design", "run_inputs", "load_spec", "MAX_RUNS", "BLOCK", "DESIGN_VERSION"]

#: most runs a study may have unless its ``[study] max_runs`` says otherwise (see the module docstring)
MAX_RUNS = 10_000_000
#: runs per block of a random design; each (dimension, block) draws from its own seeded stream
BLOCK = 2**16
#: version of the random design, part of the digest of random studies (1: one stream per dimension over all n)
DESIGN_VERSION = 2
_DESIGN_TAG = 2                      # first spawn-key word of design streams; 1 is the per-run noise seeds
_INDEX_LIMIT = 2**63 - 1             # run indices are int64

#: ``x0.theta0`` sets the initial heading error theta(0) = q3 - q3r(0) instead of q3
THETA0 = "theta0"
_HEADING = 2                          # a unicycle-type plant's heading: its third coordinate (Plant rule 3)
GAIN_FIELDS = ("k1", "k2", "k3", "k4")
_DEFAULT_GAINS = (1.0, 5.0, 25.0, 10.0)
#: the options a study may vary: fields of the loop's options struct (nhtrack.loop.options.OptionsHot)
OPTION_COLUMNS = ("u_max", "delta_max", "tau", "current_x", "current_y", "noise_q", "noise_theta", "noise_v",
                  "noise_r", "noise_dt")
#: how a value of each plant group makes the plant's parameter from the model's (nominal) value
_PLANT_GROUPS = ("plant", "plant_scale", "plant_value")
_INFINITE_OK = ("options.u_max",)    # no thrust limit

_SECTIONS = ("plugins", "study", "scenario", "controller", "engine", "model", "base", "vary", "plot")
_STUDY_KEYS = {"name": str, "description": str, "design": str, "n": int, "seed": int, "chunk": int,
               "t_final": float, "dt_out": float, "t_transient": float, "tol": float, "max_runs": int}
_NOT_IN_DIGEST = ("description", "max_runs")     # they do not change any run
_ENGINE_KEYS = ("method", "rtol", "atol", "h", "max_steps", "bound")
_PLOT_TYPES = ("heatmap", "histogram", "line", "scatter")
_AGGS = ("median", "mean", "max", "min", "fraction")


def _err(source: str, where: str, what: str) -> ConfigError:
    return ConfigError(f"{source}: {where}: {what}")


def _number(source: str, where: str, v: Any, kind: type = float, *, finite: bool = True) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(source, where, f"must be a number (got {v!r})")
    if kind is int:
        if not math.isfinite(v) or float(v) != int(v):
            raise _err(source, where, f"must be an integer (got {v!r})")
        return int(v)
    v = float(v)
    if finite and not math.isfinite(v):
        raise _err(source, where, f"must be a finite number (got {v})")
    return v


def _blame(e: Exception, cls_name: str, fields) -> str | None:
    """The field that a ``Class.field ...`` error message of ``cls_name`` is about, if it names one of ``fields``."""
    m = re.search(rf"\b{cls_name}\.(\w+)", str(e))
    return m.group(1) if m and m.group(1) in fields else None


def _table(source: str, data: Mapping[str, Any], key: str) -> dict[str, Any]:
    t = data.get(key, {})
    if not isinstance(t, Mapping):
        raise _err(source, f"[{key}]", f"must be a table (got {type(t).__name__})")
    return dict(t)


def _unknown(source: str, where: str, given, allowed) -> None:
    for k in given:
        if k not in allowed:
            raise _err(source, where, f"unknown key {k!r}; valid keys are {', '.join(allowed)}")


def _load_plugins(source: str, names: Any) -> None:
    """``plugins = ["mylaws"]``: import them (in the current folder, the study file's, or on the path)."""
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        raise _err(source, "plugins", f'must be a list of module names such as ["mylaws"] (got {names!r})')
    folders = [Path(source).parent] if Path(source).is_file() else []
    for name in names:
        try:
            plugins.load(name, folders, where=f"{source}: plugins")
        except plugins.PluginError as e:
            raise ConfigError(str(e)) from None


def _plant_name(source: str, plant: Any) -> str:
    """A registered plant that is an ODE (a study runs on the batch engine)."""
    if not isinstance(plant, str) or plant not in PLANTS:
        raise _err(source, "[scenario] plant", f"must be a registered plant, one of {', '.join(sorted(PLANTS))} "
                   f"(nhtrack list) (got {plant!r})")
    if getattr(PLANTS.create(plant), "is_dae", False):
        raise _err(source, "[scenario] plant", f"{plant!r} is a DAE, which runs on IDAS; a study runs on the batch "
                   "engine: choose an ODE plant (constrained is the same model with lambda eliminated)")
    return plant


def _formula_reference(source: str, table: Mapping[str, Any]):
    """``reference = { expr = ["X(t)", "Y(t)"], params = { a = 1.5 } }``: a factory of the formula reference."""
    where = "[scenario] reference"
    _unknown(source, where, table, ("expr", "params"))
    if "expr" not in table:
        raise _err(source, where, 'a table of formulas needs expr = ["X(t)", "Y(t)"]')
    params = table.get("params", {})
    if not isinstance(params, Mapping):
        raise _err(source, f"{where} params", f"must be a table of numbers such as {{ a = 1.5 }} (got {params!r})")
    try:
        ref = REFERENCES.create("expr", expr=table["expr"], params=dict(params))
    except ValueError as e:
        raise _err(source, where, str(e)) from None
    return lambda: ref


def _linspace_at(lo: float, hi: float, n: int, idx: np.ndarray) -> np.ndarray:
    """``np.linspace(lo, hi, n)[idx]``, bit for bit (the same operations), in O(len(idx))."""
    i = np.asarray(idx, dtype=float)
    if n > 1:
        div = n - 1
        delta = float(np.subtract(hi, lo, dtype=float))
        step = delta / div
        y = (i / div) * delta if step == 0 else i * step
    else:
        y = i * float(np.subtract(hi, lo, dtype=float))
    y = y + lo
    if n > 1:
        y[np.asarray(idx) == n - 1] = hi
    return y


@dataclass(frozen=True)
class Dimension:
    """One varied input: its key and either values, a range (with n on a grid) or a normal law."""

    key: str
    values: tuple[float, ...] | None = None
    range: tuple[float, float] | None = None
    n: int | None = None
    normal: tuple[float, float] | None = None
    log: bool = False

    @property
    def group(self) -> str:
        return self.key.split(".", 1)[0]

    @property
    def field(self) -> str:
        return self.key.split(".", 1)[1]

    @property
    def size(self) -> int:
        """Number of grid points (a Python int)."""
        return len(self.values) if self.values is not None else int(self.n or 0)

    def grid_values(self) -> np.ndarray:
        return self.grid_at(np.arange(self.size))

    def grid_at(self, idx: np.ndarray) -> np.ndarray:
        """Grid values at point indices ``idx``: ``np.linspace`` (``np.geomspace``) ``(lo, hi, n)[idx]`` exactly."""
        idx = np.asarray(idx, dtype=np.int64)
        if self.values is not None:
            return np.asarray(self.values, dtype=float)[idx]
        lo, hi = self.range  # type: ignore[misc]
        n = int(self.n)  # type: ignore[arg-type]
        if not self.log:
            return _linspace_at(lo, hi, n, idx)
        # np.geomspace: 10 ** linspace(log10 lo, log10 hi, n), with both ends set exactly
        y = np.power(10.0, _linspace_at(float(np.log10(np.float64(lo))), float(np.log10(np.float64(hi))), n, idx))
        y[idx == 0] = lo
        if n > 1:
            y[idx == n - 1] = hi
        return y

    def probe_values(self) -> np.ndarray:
        """The values checked when the study is read: every listed value, both ends of a range, a normal's mean."""
        if self.values is not None:
            return np.asarray(self.values, dtype=float)
        if self.normal is not None:
            return np.array([self.normal[0]])
        return np.asarray(self.range, dtype=float)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.values is not None:
            return rng.choice(np.asarray(self.values, dtype=float), size=n)
        if self.normal is not None:
            return rng.normal(self.normal[0], self.normal[1], size=n)
        lo, hi = self.range  # type: ignore[misc]
        if self.log:
            return np.exp(rng.uniform(math.log(lo), math.log(hi), size=n))
        return rng.uniform(lo, hi, size=n)


def _dimension(source: str, key: str, d: Any, design_kind: str, groups: Mapping[str, tuple[str, ...]]
               ) -> Dimension:
    where = f"[vary] key {key!r}"
    if "." not in key:
        raise _err(source, where, f"must be GROUP.FIELD with GROUP one of {', '.join(groups)}")
    group, fld = key.split(".", 1)
    if group == "reference" and group not in groups:
        raise _err(source, where, "this reference has no parameters to vary; a formula reference's have "
                                  "(reference = { expr = [...], params = { a = 1.0 } }, then \"reference.a\")")
    if group == "current" and group not in groups:
        raise _err(source, where, "the study has no formula current with parameters; give one in [base] options "
                                  "(current = { expr = [\"CX(t)\", \"CY(t)\"], params = { w = 0.1 } }, then "
                                  "\"current.w\")")
    if group not in groups:
        raise _err(source, where, f"unknown group {group!r}; choose one of {', '.join(groups)}")
    if fld not in groups[group]:
        raise _err(source, where, f"unknown field {fld!r}; choose one of {', '.join(groups[group])}")
    if not isinstance(d, Mapping):
        raise _err(source, where, "must be a table such as { values = [...] } or { range = [lo, hi], n = 11 }")
    _unknown(source, where, d, ("values", "range", "n", "normal", "log"))
    kinds = [k for k in ("values", "range", "normal") if k in d]
    if len(kinds) != 1:
        raise _err(source, where, "give exactly one of values, range, normal")
    log = d.get("log", False)
    if not isinstance(log, bool):
        raise _err(source, f"{where}.log", "must be true or false")
    if "values" in d:
        vals = d["values"]
        if not isinstance(vals, list) or not vals:
            raise _err(source, f"{where}.values", "must be a non-empty list of numbers")
        vv = tuple(_number(source, f"{where}.values", v, finite=False) for v in vals)
        if any(math.isnan(v) for v in vv):
            raise _err(source, f"{where}.values", "must not contain nan")
        if key not in _INFINITE_OK and not all(map(math.isfinite, vv)):
            inf = next(v for v in vv if math.isinf(v))
            raise _err(source, f"{where}.values", f"must be finite numbers (got {inf}); "
                       f"only {', '.join(_INFINITE_OK)} takes inf")
        return Dimension(key, values=vv, log=log)
    if "normal" in d:
        if design_kind != "random":
            raise _err(source, f"{where}.normal", "needs design = \"random\"; give values or range with n")
        nv = d["normal"]
        if not (isinstance(nv, list) and len(nv) == 2):
            raise _err(source, f"{where}.normal", "must be [mean, std]")
        mu, sd = (_number(source, f"{where}.normal", v, finite=False) for v in nv)
        if not (math.isfinite(mu) and math.isfinite(sd) and sd >= 0):
            raise _err(source, f"{where}.normal", "needs a finite mean and std >= 0")
        return Dimension(key, normal=(mu, sd))
    rv = d["range"]
    if not (isinstance(rv, list) and len(rv) == 2):
        raise _err(source, f"{where}.range", "must be [lo, hi]")
    lo, hi = (_number(source, f"{where}.range", v, finite=False) for v in rv)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise _err(source, f"{where}.range", f"needs finite lo <= hi (got [{lo}, {hi}])")
    if log and lo <= 0:
        raise _err(source, f"{where}.range", "log = true needs lo > 0")
    n = None
    if design_kind == "grid":
        if "n" not in d:
            raise _err(source, where, "a range on a grid needs n (the number of points)")
        n = _number(source, f"{where}.n", d["n"], int)
        if n < 1:
            raise _err(source, f"{where}.n", "must be >= 1")
    elif "n" in d:
        raise _err(source, f"{where}.n", "is for grid designs; a random design draws [study] n samples")
    return Dimension(key, range=(lo, hi), n=n, log=log)


#: the formats a study figure may be written in (matplotlib's, by the file's suffix)
_PLOT_SUFFIXES = (".png", ".svg", ".pdf")


def _plot_file(source: str, where: str, name: Any) -> None:
    """A figure's ``file``: a plain name (it goes into --plot-dir) with a figure's suffix."""
    if not isinstance(name, str) or not name or "/" in name or "\\" in name or name in (".", "..") \
            or name.startswith("."):
        raise _err(source, f"{where} file", f"must be a plain file name such as 'rms.png' (got {name!r}); the "
                                             "figures go into --plot-dir")
    if Path(name).suffix.lower() not in _PLOT_SUFFIXES:
        raise _err(source, f"{where} file", f"must end in {', '.join(_PLOT_SUFFIXES)} (got {name!r})")


def _study_section(source: str, st: dict[str, Any]) -> dict[str, Any]:
    """The ``[study]`` table, checked, with its defaults filled in."""
    _unknown(source, "[study]", st, tuple(_STUDY_KEYS))
    for k, typ in _STUDY_KEYS.items():
        if k in st:
            if typ is str:
                if not isinstance(st[k], str):
                    raise _err(source, f"[study] {k}", f"must be a string (got {st[k]!r})")
            else:
                st[k] = _number(source, f"[study] {k}", st[k], typ, finite=False)
    if "name" not in st or not st["name"].strip():
        raise _err(source, "[study] name", "is required (it names the results)")
    st.setdefault("design", "grid")
    if st["design"] not in ("grid", "random"):
        raise _err(source, "[study] design", f"must be \"grid\" or \"random\" (got {st['design']!r})")
    if "t_final" not in st:
        raise _err(source, "[study] t_final", "is required (the horizon of every run, in s)")
    st.setdefault("dt_out", 0.05)
    for k in ("t_final", "dt_out"):
        if not (math.isfinite(st[k]) and st[k] > 0):
            raise _err(source, f"[study] {k}", f"must be > 0 (got {st[k]})")
    st.setdefault("t_transient", 0.5 * st["t_final"])
    if not (0 <= st["t_transient"] <= st["t_final"]):
        raise _err(source, "[study] t_transient", f"must be in [0, t_final] (got {st['t_transient']})")
    st.setdefault("tol", 1e-2)
    if not (math.isfinite(st["tol"]) and st["tol"] > 0):
        raise _err(source, "[study] tol", f"must be a finite number > 0 (got {st['tol']})")
    st.setdefault("seed", 0)
    if not 0 <= st["seed"] < 2**63:
        raise _err(source, "[study] seed", "must be a non-negative integer")
    st.setdefault("chunk", 1000)
    if st["chunk"] < 1:
        raise _err(source, "[study] chunk", "must be >= 1")
    _check_sizes(source, st["t_final"], st["dt_out"], st["chunk"])
    st["limit_given"] = "max_runs" in st
    st.setdefault("max_runs", MAX_RUNS)
    if not 1 <= st["max_runs"] <= _INDEX_LIMIT:
        raise _err(source, "[study] max_runs", f"must be an integer in [1, 2**63 - 1] (got {st['max_runs']})")
    for k in ("seed", "chunk", "max_runs"):
        st[k] = int(st[k])
    return st


def _model_section(source: str, table: dict[str, Any]) -> AUVParams:
    """The ``[model]`` table: the controller's model, each bad field named."""
    try:
        return AUVParams.from_mapping(table, source=f"{source}: [model]")
    except ConfigError:
        raise
    except NhtrackError as e:
        k = _blame(e, "AUVParams", table)
        raise _err(source, f"[model] {k}" if k else "[model]", str(e)) from None


def _design_size(source: str, st: Mapping[str, Any], dims: tuple[Dimension, ...]) -> int:
    """The number of runs: ``[study] n`` of a random design, the product of the sizes of a grid (exact Python
    integers), within ``[study] max_runs``."""
    limit = st["max_runs"]
    which = " ([study] max_runs)" if st["limit_given"] else " (MAX_RUNS)"
    if st["design"] == "random":
        if "n" not in st or st["n"] < 1:
            raise _err(source, "[study] n", "a random design needs n >= 1 (the number of runs)")
        n = st["n"]
        if n > limit:
            raise _err(source, "[study] n", f"{n:,} runs is more than the limit of {limit:,}{which}; use a smaller "
                                            "n, or raise the limit with [study] max_runs = N")
        return int(n)
    if "n" in st:
        raise _err(source, "[study] n", "is for random designs; a grid has the product of its sizes")
    n = math.prod(d.size for d in dims)                    # Python ints: exact, never overflows
    if n > limit:
        sizes = " x ".join(f"{d.key} ({d.size:,})" for d in dims)
        raise _err(source, "[study]", f"the grid {sizes} has {n:,} runs, more than the limit of {limit:,}{which}; "
                                      "use fewer points, or raise the limit with [study] max_runs = N")
    return int(n)


@dataclass(frozen=True)
class StudySpec:
    """A validated study; build it with :meth:`from_toml` or :meth:`from_mapping`."""

    name: str
    raw: Mapping[str, Any] = field(repr=False)
    design: str
    n: int
    seed: int
    chunk: int
    t_final: float
    dt_out: float
    t_transient: float
    tol: float
    reference: Reference
    plant: str
    controller: str
    terminal_tol: float
    release: float
    terminal_speed: float
    engine: Any
    model: AUVParams
    x0: tuple[float, ...]
    #: what ``x0`` holds: the plant's configuration and speed names
    x0_names: tuple[str, ...]
    gains: tuple[float, ...]
    #: ``[base] plant``, ``plant_scale`` and ``plant_value``: {group: {parameter: value}}
    plant_base: Mapping[str, Mapping[str, float]]
    options: PlantOptions
    dims: tuple[Dimension, ...]
    plots: tuple[Mapping[str, Any], ...]
    description: str = ""
    max_runs: int = MAX_RUNS
    controller_options: Mapping[str, Any] = field(default_factory=dict)
    #: whether the controller takes the study's gains k1..k4 (then every run's record carries them)
    reads_gains: bool = False

    # -- construction ---------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> StudySpec:
        """Read a study file (a regular file of at most :data:`~nhtrack.fileio.MAX_TOML_BYTES`)."""
        path = Path(path)
        data = parse_toml(read_limited(path, "study file", MAX_TOML_BYTES), f"study file {str(path)!r}")
        return cls.from_mapping(data, source=str(path))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "study") -> StudySpec:
        if not isinstance(data, Mapping):
            raise _err(source, "top level", f"must be a table of sections such as [study] (got {type(data).__name__})")
        _unknown(source, "top level", data, _SECTIONS)
        _load_plugins(source, data.get("plugins", []))
        st = _study_section(source, _table(source, data, "study"))
        ref, plant, controller, (tt, rel, speed) = cls._scenario(source, _table(source, data, "scenario"))
        engine = cls._engine(source, _table(source, data, "engine"))
        model = _model_section(source, _table(source, data, "model"))
        ctl_options, takes_gains = _controller_options(source, data, controller, ref, model, plant)
        groups = _groups(PLANTS.create(plant, params=model),
                         create_controller(controller, plant, model, reference=ref, **ctl_options), ref)
        vary = _table(source, data, "vary")
        if f"x0.{THETA0}" in vary and THETA0 not in groups["x0"]:
            raise _err(source, f"[vary] key 'x0.{THETA0}'", f"controller {controller!r} on plant {plant!r} has no "
                       "heading reference (Controller.heading_reference); vary the heading itself, "
                       f"x0.{groups['x0'][_HEADING]}")
        heading = f"x0.{groups['x0'][_HEADING]}" if THETA0 in groups["x0"] else None
        if heading in vary and f"x0.{THETA0}" in vary:
            raise _err(source, f"[vary] key 'x0.{THETA0}'", f"sets {heading} from the law's heading; vary one of "
                       f"x0.{THETA0} and {heading}, not both")
        base = _table(source, data, "base")
        x0, gains, plant_base, options = cls._base(source, base, groups)
        current = getattr(options.current_field, "params", {})
        if current:                                 # a formula current's parameters: current.NAME
            groups = {**groups, "current": tuple(current)}
        dims = tuple(_dimension(source, k, v, st["design"], groups) for k, v in vary.items())
        n = _design_size(source, st, dims)
        plots = cls._plots(source, data.get("plot", []), dims)
        if tt > 0 and not ref.is_constant:
            raise _err(source, "[scenario] terminal_tol", "needs a point reference")
        if "gains" in base and not takes_gains:
            raise _err(source, "[base] gains", f"controller {controller!r} does not take the gains k1..k4; set "
                                               "its own in the [controller] table")
        if any(d.group == "gains" for d in dims) and not takes_gains:
            raise _err(source, "[vary] gains.*", f"the gains k1..k4 are the geometric law's; controller "
                                                 f"{controller!r} has its own (vary them as controller.<field>, "
                                                 "or set them in the [controller] table)")
        spec = cls(name=st["name"], raw=json.loads(json.dumps(data, default=str)), design=st["design"], n=n,
                   seed=st["seed"], chunk=st["chunk"], t_final=st["t_final"], dt_out=st["dt_out"],
                   t_transient=st["t_transient"], tol=st["tol"], reference=ref, plant=plant, controller=controller,
                   terminal_tol=tt, release=rel, terminal_speed=speed, engine=engine, model=model, x0=x0,
                   x0_names=tuple(f for f in groups["x0"] if f != THETA0), gains=gains, plant_base=plant_base,
                   options=options, dims=dims, plots=plots, description=st.get("description", ""),
                   max_runs=st["max_runs"], controller_options=ctl_options, reads_gains=takes_gains)
        spec._check_values(source)
        return spec

    def _check_values(self, source: str) -> None:
        """Build runs from the base values, then from each dimension alone: a bad value fails here, by its key."""
        try:
            _build(self, {}, 0, 1)
        except _BadRows as e:
            raise _err(source, e.keys, e.what) from None
        for d in self.dims:
            vals = d.probe_values()
            try:
                _build(self, {d.key: vals}, 0, vals.size)
                continue
            except _BadRows as e:
                first = e
            for v in vals:                                  # name the first bad value
                try:
                    _build(self, {d.key: np.array([v])}, 0, 1)
                except _BadRows as e:
                    raise _err(source, f"[vary] key {d.key!r}", f"{e.what} (at {d.key} = {v:g})") from None
            raise _err(source, f"[vary] key {d.key!r}", first.what) from None

    @staticmethod
    def _scenario(source: str, sc: dict[str, Any]):
        name = sc.pop("reference", "circle")
        if isinstance(name, Mapping):
            make, fields = _formula_reference(source, name), ()
        elif not isinstance(name, str) or name not in REFERENCES:
            raise _err(source, "[scenario] reference", f"must be a registered reference, one of "
                       f"{', '.join(sorted(REFERENCES))} (nhtrack list), or a table of formulas "
                       f"{{ expr = [\"X(t)\", \"Y(t)\"], params = {{ ... }} }} (got {name!r})")
        else:
            make, fields = (lambda **kw: REFERENCES.create(name, **kw)), REFERENCES.keywords(name)
        plant = _plant_name(source, sc.pop("plant", "reduced"))
        controller = sc.pop("controller", "geometric")
        if not isinstance(controller, str) or controller not in CONTROLLERS:
            raise _err(source, "[scenario] controller",
                       f"must be a registered controller, one of {', '.join(sorted(CONTROLLERS))} (got {controller!r})")
        tt = _number(source, "[scenario] terminal_tol", sc.pop("terminal_tol", 0.0))
        rel = _number(source, "[scenario] release", sc.pop("release", 10.0))
        speed = _number(source, "[scenario] terminal_speed", sc.pop("terminal_speed", math.inf), finite=False)
        if not speed > 0:
            raise _err(source, "[scenario] terminal_speed", f"must be > 0 m/s or inf (got {speed})")
        if tt < 0:
            raise _err(source, "[scenario] terminal_tol", f"must be >= 0 (got {tt}); 0 disables the terminal hold")
        if rel <= 1:
            raise _err(source, "[scenario] release", f"must be > 1 (got {rel})")
        if tt == 0 and (speed != math.inf or rel != 10.0):
            raise _err(source, "[scenario] terminal_speed" if speed != math.inf else "[scenario] release",
                       "sets the terminal hold: give terminal_tol > 0 too (a point only)")
        if fields is not None:
            _unknown(source, f"[scenario] ({name if isinstance(name, str) else 'expr'})", sc,
                     ("reference", "plant", "controller", "terminal_tol", "release", "terminal_speed") + fields)
        kw: dict[str, Any] = {}
        for k, v in sc.items():
            where = f"[scenario] {k}"
            if isinstance(v, list):
                if not (k not in ("center", "point") or len(v) == 2):
                    raise _err(source, where, f"must be [x, y], two finite numbers (got {v!r})")
                kw[k] = tuple(_number(source, where, x) for x in v)
            else:
                kw[k] = _number(source, where, v)
        try:
            ref = make(**kw)
        except (TypeError, ValueError) as e:
            k = next((k for k in kw if re.search(rf"\b{k}\b", str(e))), None)
            raise _err(source, f"[scenario] {k}" if k else "[scenario]", str(e)) from None
        if not create_controller(controller, plant, AUVParams(), reference=ref).compilable:
            raise _err(source, "[scenario] controller", f"{controller!r} runs on the SciPy path only (it calls a "
                       "Python solver), and a study runs on the batch engine; choose a compiled controller")
        return ref, plant, controller, (tt, rel, speed)

    @staticmethod
    def _engine(source: str, en: dict[str, Any]):
        from ..solvers.compiled import EngineOptions
        _unknown(source, "[engine]", en, _ENGINE_KEYS)
        for k, v in en.items():
            if k == "method":
                if not isinstance(v, str):
                    raise _err(source, "[engine] method", f"must be a string such as \"dp5\" (got {v!r})")
            else:
                en[k] = _number(source, f"[engine] {k}", v, int if k == "max_steps" else float)
        try:
            return EngineOptions(**en)
        except (TypeError, ValueError) as e:
            k = _blame(e, "EngineOptions", _ENGINE_KEYS)
            raise _err(source, f"[engine] {k}" if k else "[engine]", str(e)) from None

    @staticmethod
    def _base(source: str, b: dict[str, Any], groups: Mapping[str, tuple[str, ...]]):
        _unknown(source, "[base]", b, ("x0", "gains") + _PLANT_GROUPS + ("options",))
        names = tuple(f for f in groups["x0"] if f != THETA0)
        x0 = b.get("x0", [0.0] * len(names))
        if not (isinstance(x0, list) and len(x0) == len(names)):
            raise _err(source, "[base] x0", f"must be {len(names)} numbers [{', '.join(names)}]")
        x0 = tuple(_number(source, "[base] x0", v) for v in x0)
        g = b.get("gains", list(_DEFAULT_GAINS))
        if isinstance(g, Mapping):
            _unknown(source, "[base] gains", g, GAIN_FIELDS)
            g = [g.get(k, d) for k, d in zip(GAIN_FIELDS, _DEFAULT_GAINS)]
        if not (isinstance(g, list) and len(g) == 4):
            raise _err(source, "[base] gains", "must be [k1, k2, k3, k4] or a table of them")
        gains = tuple(_number(source, "[base] gains", v) for v in g)
        if not all(v > 0 for v in gains):
            raise _err(source, "[base] gains", f"must be positive (got {list(gains)})")
        plant = {}
        for key in _PLANT_GROUPS:
            t = b.get(key, {})
            if not isinstance(t, Mapping):
                raise _err(source, f"[base] {key}", "must be a table of the plant's parameters such as { m = 0.1 }")
            _unknown(source, f"[base] {key}", t, groups[key])
            plant[key] = {k: _number(source, f"[base] {key}.{k}", v) for k, v in t.items()}
        opts = b.get("options", {})
        if not isinstance(opts, Mapping):
            raise _err(source, "[base] options", f"must be a table of PlantOptions fields (got {opts!r})")
        opts = dict(opts)
        fields = tuple(f.name for f in dataclasses.fields(PlantOptions) if f.name != "seed")
        _unknown(source, "[base] options", opts, fields)
        if "current" in opts and isinstance(opts["current"], list):
            opts["current"] = tuple(opts["current"])
        elif "current" in opts and isinstance(opts["current"], Mapping):
            opts["current"] = _formula_current(source, opts["current"])
        try:
            options = PlantOptions(**opts)
        except (TypeError, ValueError) as e:
            k = _blame(e, "PlantOptions", fields)
            raise _err(source, f"[base] options.{k}" if k else "[base] options", str(e)) from None
        return x0, gains, plant, options

    @staticmethod
    def _plots(source: str, plots: Any, dims: tuple[Dimension, ...]) -> tuple[dict[str, Any], ...]:
        """The ``[[plot]]`` tables, each checked."""
        from ..solvers.engine import METRIC_COLUMNS
        if isinstance(plots, Mapping):
            plots = [plots]
        if not isinstance(plots, list):
            raise _err(source, "[[plot]]", "must be an array of tables")
        keys = {d.key for d in dims}
        metrics = set(METRIC_COLUMNS) | {"t_stop", "failed"}
        out = []
        for i, p in enumerate(plots):
            where = f"[[plot]] #{i + 1}"
            if not isinstance(p, Mapping):
                raise _err(source, where, "must be a table")
            _unknown(source, where, p, ("type", "x", "y", "metric", "agg", "log", "title", "file", "by", "where",
                                        "xlog", "x_offset"))
            if "x_offset" in p:
                _number(source, f"{where} x_offset", p["x_offset"])
            if not isinstance(p.get("xlog", False), bool):
                raise _err(source, f"{where} xlog", "must be true or false")
            sel = p.get("where", {})
            if not isinstance(sel, Mapping):
                raise _err(source, f"{where} where", "must be a table of [vary] key = value")
            for k, v in sel.items():
                if k not in keys:
                    raise _err(source, f"{where} where", f"{k!r} is not a [vary] key ({', '.join(sorted(keys))})")
                _number(source, f"{where} where.{k}", v, finite=False)
            if p.get("type") not in _PLOT_TYPES:
                raise _err(source, f"{where} type", f"must be one of {', '.join(_PLOT_TYPES)} (got {p.get('type')!r})")
            if "file" in p:
                _plot_file(source, where, p["file"])
            for k in ("x", "y", "by"):
                if k in p and p[k] not in keys and not (k == "y" and p["type"] == "scatter" and p[k] in metrics):
                    raise _err(source, f"{where} {k}", f"{p[k]!r} is not a [vary] key ({', '.join(sorted(keys))})")
            if p.get("metric", "rms_e1") not in metrics:
                raise _err(source, f"{where} metric", f"must be one of {', '.join(sorted(metrics))} "
                                                      f"(got {p.get('metric')!r})")
            if p.get("agg", "median") not in _AGGS:
                raise _err(source, f"{where} agg", f"must be one of {', '.join(_AGGS)} (got {p.get('agg')!r})")
            need = {"heatmap": ("x", "y"), "line": ("x",), "scatter": ("x",), "histogram": ()}[p["type"]]
            for k in need:
                if k not in p:
                    raise _err(source, f"{where} {k}", f"is required for a {p['type']}")
            out.append(dict(p))
        return tuple(out)

    # -- identity -------------------------------------------------------------------
    def to_json(self) -> str:
        """The study file as JSON (what workers rebuild the spec from).

        Key order is kept: the order of the ``[vary]`` keys defines the design.
        """
        return json.dumps(self.raw, default=str)

    @property
    def digest(self) -> str:
        """Hash of everything that decides the runs (figures, description, max_runs excluded): results carry it.

        A random design also hashes :data:`DESIGN_VERSION`, so that results drawn by another version of the
        design are refused instead of mixed.
        """
        d = {k: v for k, v in self.raw.items() if k != "plot"}
        if "study" in d:
            d["study"] = {k: v for k, v in d["study"].items() if k not in _NOT_IN_DIGEST}
        if self.design == "random":
            d["nhtrack.design"] = DESIGN_VERSION       # not a valid section name: cannot clash with the file
        return hashlib.sha256(json.dumps(d, default=str).encode()).hexdigest()[:16]

    @property
    def n_runs(self) -> int:
        return self.n

    @property
    def n_chunks(self) -> int:
        return -(-self.n // self.chunk)

    def chunk_range(self, i: int) -> tuple[int, int]:
        return i * self.chunk, min(self.n, (i + 1) * self.chunk)


def _check_sizes(source: str, t_final: float, dt_out: float, chunk: int) -> None:
    """A run's samples and a chunk's memory fit the engine's limits, checked when the file is read."""
    from ..errors import ParameterError
    from ..solvers.compiled import MAX_BATCH_BYTES
    from ..solvers.grid import output_grid
    try:
        m = output_grid(t_final, dt_out, fix="coarsen dt_out or shorten t_final").size
    except ParameterError as e:
        raise _err(source, "[study] t_final / dt_out", str(e)) from None
    need = int(chunk) * m * 8 * 10                # at most 8 states and 2 discrete states per sample
    if need > MAX_BATCH_BYTES:
        raise _err(source, "[study] chunk", f"{chunk} runs x {m} samples take {need / 2**30:.3g} GiB per chunk, "
                                            f"above {MAX_BATCH_BYTES / 2**30:.3g} GiB; lower chunk or coarsen dt_out")


def load_spec(path_or_mapping: Any) -> StudySpec:
    """A :class:`StudySpec` from a path, a mapping, JSON text, or a spec (returned as is)."""
    if isinstance(path_or_mapping, StudySpec):
        return path_or_mapping
    if isinstance(path_or_mapping, Mapping):
        return StudySpec.from_mapping(path_or_mapping)
    if isinstance(path_or_mapping, str) and path_or_mapping.lstrip().startswith("{"):
        try:
            data = json.loads(path_or_mapping)
        except json.JSONDecodeError as e:
            raise ConfigError(f"study given as JSON text: not valid JSON ({e})") from None
        return StudySpec.from_mapping(data)
    if isinstance(path_or_mapping, (str, os.PathLike)):
        return StudySpec.from_toml(path_or_mapping)
    raise ConfigError("a study is a StudySpec, a mapping of the study file's tables, or the path of a TOML study "
                      f"file (got {type(path_or_mapping).__name__})")


def design(spec: StudySpec, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
    """Values of every varied key for runs ``start:stop`` (deterministic in the spec and its seed).

    Costs O(stop - start), whatever the size of the study.
    """
    stop = spec.n if stop is None else stop
    if not spec.dims:
        return {}
    if spec.design == "grid":
        shape = tuple(d.size for d in spec.dims)
        idx = np.unravel_index(np.arange(start, stop, dtype=np.int64), shape)     # first key varies slowest
        return {d.key: d.grid_at(i) for d, i in zip(spec.dims, idx)}
    out = {}
    for j, d in enumerate(spec.dims):
        vals = np.empty(stop - start)
        for b in range(start // BLOCK, (stop - 1) // BLOCK + 1) if stop > start else ():
            b0 = b * BLOCK
            count = min(BLOCK, spec.n - b0)               # fixed by n and b: the same whatever the chunk
            rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(_DESIGN_TAG, j, b)))
            block = d.sample(rng, count)
            lo, hi = max(start, b0), min(stop, b0 + count)
            vals[lo - start:hi - start] = block[lo - b0:hi - b0]
        out[d.key] = vals
    return out


def noise_seeds(spec: StudySpec, start: int, stop: int) -> np.ndarray:
    """Per-run noise seeds in [0, 2**53): independent of chunking and of the other runs."""
    return np.array([int(np.random.SeedSequence(spec.seed, spawn_key=(1, i)).generate_state(1, np.uint64)[0] >> 11)
                     for i in range(start, stop)], dtype=float)


class _BadRows(Exception):
    """Inputs that cannot be run: the keys responsible and what is wrong (formatted by the caller)."""

    def __init__(self, keys: str, what: str):
        super().__init__(keys, what)
        self.keys, self.what = keys, what


def run_inputs(spec: StudySpec, start: int, stop: int) -> dict[str, Any]:
    """Keyword arguments of :func:`nhtrack.solvers.compiled.simulate_batch` for runs ``start:stop``.

    A combination of values that cannot be run raises :class:`ConfigError` naming the keys and the runs.
    """
    try:
        return _build(spec, design(spec, start, stop), start, stop)
    except _BadRows as e:
        raise _err(f"study {spec.name!r}", e.keys, f"{e.what}, in runs {start}..{stop - 1}") from None


def _controller_options(source: str, data: Mapping[str, Any], controller: str, ref: Any,
                        model: AUVParams, plant: str) -> tuple[dict[str, Any], bool]:
    """The ``[controller]`` table, checked by building the controller; and whether the controller takes the
    study's gains k1..k4: its factory accepts other :class:`Gains` and they change its struct (the geometric
    law and the laws built on it; not a law that fixes its own)."""
    from ..control.gains import Gains
    table = _table(source, data, "controller")
    make = controller_factory(controller, plant, model, reference=ref, **table)
    try:
        plain = make().hot_params()
    except NhtrackError as e:
        raise _err(source, "[controller]", str(e)) from None
    if not CONTROLLERS.takes(controller, "gains"):
        return dict(table), False
    try:
        probed = make(gains=Gains(1.5, 6.0, 26.0, 11.0)).hot_params()
    except NhtrackError:                           # a law with gains of its own refuses k1..k4
        return dict(table), False
    return dict(table), _as_values(probed) != _as_values(plain)


def _as_values(struct_value: Any) -> Any:
    return records([struct_value], type(struct_value)).tobytes()


def _scalar_paths(dtype: np.dtype, prefix: str = "") -> tuple[str, ...]:
    """Dotted paths of the scalar float fields of a (nested) struct's dtype: ``gains.k2``, ``model.m11``."""
    out: list[str] = []
    for name in dtype.names or ():
        sub = dtype.fields[name][0]
        if sub.names:
            out += _scalar_paths(sub, f"{prefix}{name}.")
        elif sub.shape == () and sub.kind == "f":
            out.append(prefix + name)
    return tuple(out)


def _formula_current(source: str, table: Mapping[str, Any]) -> Any:
    """``current = { expr = ["CX(t)", "CY(t)"], params = { w = 0.1 } }``: the formula current."""
    from ..loop.currents import ExpressionCurrent
    _unknown(source, "[base] options.current", table, ("expr", "params"))
    expr, params = table.get("expr"), table.get("params", {})
    if not (isinstance(expr, list) and len(expr) == 2 and all(isinstance(v, str) for v in expr)):
        raise _err(source, "[base] options.current.expr", f'must be two formulas ["CX(t)", "CY(t)"] (got {expr!r})')
    if not isinstance(params, Mapping):
        raise _err(source, "[base] options.current.params", f"must be a table such as {{ w = 0.1 }} (got {params!r})")
    try:
        return ExpressionCurrent(expr[0], expr[1], dict(params), flag="[base] options.current.params")
    except NhtrackError as e:
        raise _err(source, "[base] options.current", str(e)) from None


def _groups(plant: Any, controller: Any, ref: Any) -> dict[str, tuple[str, ...]]:
    """The fields of each ``[vary]`` group, from the loop's own names: the plant's states and parameters,
    the controller's struct, the reference's parameters."""
    heading = bool(getattr(controller, "heading_reference", ())) and bool(plant.unicycle)
    params = tuple(plant_parameters(plant))
    groups = {"x0": tuple(plant.q_names) + tuple(plant.v_names) + ((THETA0,) if heading else ()),
              "gains": GAIN_FIELDS, **{g: params for g in _PLANT_GROUPS}, "options": OPTION_COLUMNS,
              "controller": _scalar_paths(type(controller.hot_params()).dtype)}
    if isinstance(ref, ExpressionReference) and ref.params:
        groups["reference"] = tuple(ref.params)
    return groups


def loop_of(spec: StudySpec):
    """The study's closed loop: its plant, controller and reference, with the structure every run needs
    (lag states, noise, limits if any run has them)."""
    from ..loop.compose import compose
    plant = PLANTS.create(spec.plant, params=spec.model)
    varied = {d.field: d for d in spec.dims if d.group == "options"}

    def reaches(fld: str, test) -> bool:
        d = varied.get(fld)
        return d is not None and bool(np.any(test(d.probe_values())))
    o = spec.options
    lag = o.tau > 0 or reaches("tau", lambda v: v > 0)
    noise = o.has_noise or any(reaches(f, lambda v: v > 0) for f in ("noise_q", "noise_theta", "noise_v", "noise_r"))
    limits = (o.u_max < math.inf or o.delta_max < math.pi or reaches("u_max", lambda v: v < math.inf)
              or reaches("delta_max", lambda v: v < math.pi))
    return compose(plant, _controllers(spec)(spec.gains), spec.reference, o, lag=lag, noise=noise, limits=limits)


def _controllers(spec: StudySpec):
    """``make(gains)``: the study's controller with the gains k1..k4 (the plant's model built once)."""
    from ..control.gains import Gains
    from ..control.terminal import NoTerminal, TerminalHold
    terminal = (TerminalHold(spec.terminal_tol, spec.release, spec.terminal_speed) if spec.terminal_tol > 0
                else NoTerminal())
    make = controller_factory(spec.controller, spec.plant, spec.model, terminal=terminal, reference=spec.reference,
                              **spec.controller_options)
    return lambda gains: make(gains=Gains(*gains)) if spec.reads_gains else make()


def _build(spec: StudySpec, D: Mapping[str, np.ndarray], start: int, stop: int) -> dict[str, Any]:
    """Batch inputs of runs ``start:stop`` whose varied values are ``D``; bad values raise :class:`_BadRows`.

    The runs' parameters are the loop's records, edited field by field (struct of arrays).
    """
    N = stop - start
    loop = loop_of(spec)
    A = loop.records(n=N)
    X0 = np.tile(np.asarray(spec.x0, float), (N, 1))
    for key, vals in D.items():
        g, f = key.split(".", 1)
        if g == "x0" and f != THETA0:
            X0[:, spec.x0_names.index(f)] = vals
        elif g in ("options", "reference", "current"):
            A[g][f] = vals
    if any(k.startswith("gains.") for k in D):
        A["controller"] = _controller_rows(spec, D, N, type(loop.args.controller))
    for key in (k for k in D if k.startswith("controller.")):
        _field_at(A["controller"], key.split(".", 1)[1])[...] = D[key]
    ref_keys = [k for k in D if k.startswith("reference.")]
    if ref_keys:
        _check_reference_starts(spec.reference, A["reference"], ref_keys)
    cur_keys = [k for k in D if k.startswith("current.")]
    if cur_keys:
        _check_current_starts(spec.options.current_field, A["current"], cur_keys)
    if loop.noise:
        A["options"]["seed"] = noise_seeds(spec, start, stop)
    _check_options(A["options"], [k for k in D if k.startswith("options.")] or ["[base] options"])
    A["plant"] = _plant_rows(spec, loop, D, N)
    if f"x0.{THETA0}" in D:
        X0[:, _HEADING] = _law_headings(loop, X0, A) + D[f"x0.{THETA0}"]
    return dict(loop=loop, x0=X0, args=A, t_final=spec.t_final, dt_out=spec.dt_out, options=spec.engine)


def _field_at(rows: np.ndarray, path: str) -> np.ndarray:
    """The column of a (nested) struct array at a dotted path (a view: assigning to it edits ``rows``)."""
    for part in path.split("."):
        rows = rows[part]
    return rows


def _controller_rows(spec: StudySpec, D: Mapping[str, np.ndarray], N: int, cls: type) -> np.ndarray:
    """Each run's controller struct, built by its factory with the run's gains (the law derives what it
    needs from them); the gains checked positive and finite."""
    G = np.tile(np.asarray(spec.gains, float), (N, 1))
    for key in (k for k in D if k.startswith("gains.")):
        G[:, GAIN_FIELDS.index(key.split(".", 1)[1])] = D[key]
    if np.any(G <= 0) or not np.all(np.isfinite(G)):
        raise _BadRows(", ".join(k for k in D if k.startswith("gains.")), "gains must be positive and finite")
    built: dict[tuple[float, ...], Any] = {}
    make = _controllers(spec)
    for g in map(tuple, G.tolist()):
        if g not in built:
            built[g] = make(g).hot_params()
    return records([built[g] for g in map(tuple, G.tolist())], cls)


def _plant_rows(spec: StudySpec, loop: Any, D: Mapping[str, np.ndarray], N: int) -> np.ndarray:
    """Each run's plant struct: the plant's named parameters from the model's values, times ``1 + plant.X``,
    times ``plant_scale.X``, or set to ``plant_value.X`` (the base values, then the varied ones)."""
    keys = [k for g in _PLANT_GROUPS for k in D if k.split(".", 1)[0] == g]
    base = {g: dict(spec.plant_base.get(g, {})) for g in _PLANT_GROUPS}
    if not keys and not any(base.values()):
        return loop.records(n=N)["plant"]
    nominal = plant_parameters(loop.plant)
    cls = type(loop.args.plant)
    rows = []
    for i in range(N if keys else 1):
        groups = {g: dict(base[g]) for g in _PLANT_GROUPS}
        for k in keys:
            g, f = k.split(".", 1)
            groups[g][f] = float(D[k][i])
        values = {f: nominal[f] * (1.0 + r) for f, r in groups["plant"].items()}
        values.update({f: values.get(f, nominal[f]) * x for f, x in groups["plant_scale"].items()})
        values.update(groups["plant_value"])
        try:
            rows.append(plant_params_with(loop.plant, values))
        except NhtrackError as e:
            raise _BadRows(", ".join(keys) or "[base] plant", f"gives an invalid plant ({e})") from None
    return records(rows if keys else rows * N, cls)


def _law_headings(loop: Any, X0: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The heading the controller steers to at each run's start (its declared ``heading_reference``
    diagnostics, the law's own code at t = 0 on the run's parameters): q3r(0) of (30) for the geometric law."""
    ctl = loop.controller
    i_cos, i_sin = (ctl.diag_names.index(n) for n in ctl.heading_reference)
    parts = ("plant", "controller", "reference")
    rows = {k: A[k].tolist() for k in parts}
    n_x = len(loop.plant.state_names)
    out = np.empty(len(X0))
    for i, x0 in enumerate(X0):
        p = {k: from_tuple(type(getattr(loop.args, k)), rows[k][i]) for k in parts}
        x = loop.initial_state(x0)
        m = tuple(float(v) for v in loop.plant.hot_measure(tuple(x[:n_x]), p["plant"]))
        r = tuple(float(v) for v in loop.reference.hot_eval(0.0, p["reference"]))
        xc = tuple(x[n_x:n_x + ctl.n_state])
        diag = ctl.hot_law(0.0, m, r, xc, tuple(ctl.hot_initial(p["controller"])), p["controller"])[2]
        out[i] = math.atan2(float(diag[i_sin]), float(diag[i_cos]))
    return out


def _check_options(opts: np.ndarray, keys: list[str]) -> None:
    """The options of every run can be simulated (the checks of :class:`PlantOptions`, on the columns)."""
    checks = (
        (np.all(opts["u_max"] > 0), "u_max must be > 0"),
        (np.all((opts["delta_max"] > 0) & (opts["delta_max"] <= np.pi)), "delta_max must be in (0, pi]"),
        (all(np.all(opts[f] >= 0) for f in ("tau", "noise_q", "noise_theta", "noise_v", "noise_r")),
         "tau and the noise levels must be >= 0"),
        (np.all(opts["noise_dt"] > 0), "noise_dt must be > 0"),
    )
    for ok, what in checks:
        if not ok:
            raise _BadRows(", ".join(keys), f"plant_options: {what}")


def _check_current_starts(current: Any, records: np.ndarray, keys: list[str]) -> None:
    """Each run's current (the study's, with the run's parameters) is finite at t = 0 at the origin."""
    Params = type(current.hot_params())
    for rec in records:
        try:
            values = current.hot_eval(0.0, 0.0, 0.0, Params(*(float(rec[f]) for f in Params._fields)))
        except (ValueError, ZeroDivisionError, OverflowError):
            values = (math.nan,)
        from ..loop.currents import MAX_START_SPEED
        if not all(math.isfinite(v) for v in values):
            raise _BadRows(", ".join(keys), "makes the current not finite at t = 0")
        if math.hypot(*values) > MAX_START_SPEED:
            raise _BadRows(", ".join(keys), f"makes the current faster than {MAX_START_SPEED:g} m/s at t = 0")


def _check_reference_starts(ref: Reference, records: np.ndarray, keys: list[str]) -> None:
    """Each run's reference (the study's, with the run's parameters ``records``, varied by ``keys``) and its
    derivatives are finite at t = 0."""
    Params = type(ref.hot_params())
    for rec in records:
        try:
            values = ref.hot_eval(0.0, Params(*(float(rec[f]) for f in Params._fields)))
        except (ValueError, ZeroDivisionError, OverflowError):
            values = (math.nan,)
        if not all(math.isfinite(v) for v in values):
            raise _BadRows(", ".join(keys), "makes the reference (or a derivative) not finite at t = 0")
