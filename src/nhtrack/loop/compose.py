"""One composition object: any plant x controller x reference, with the loop options, on every path.

:func:`compose` (or :class:`ClosedLoop` directly) checks that the components fit
(the controller's inputs are the plant's, its model reads the plant's
measurement, options apply to this plant), and binds the closed loop written
once in :mod:`nhtrack.loop.hot` to their hot functions. The result exposes

* ``rhs``, ``guard``, ``jump``, ``outputs``: the hot functions of the loop
  (plain Python, the SciPy path's right-hand side);
* ``args``: the parameters of every component, one nested named struct
  (``args.plant.d_r``, ``args.controller.gains.k3``), and ``records`` for the
  compiled engine, one record per run;
* ``kernel_names()``: what the engine's kernels read that the loop binds
  (:func:`nhtrack.solvers.compiled.kernels` compiles them per method, cached on
  disk under the loop's digest);
* ``result(...)``: a :class:`~nhtrack.results.SimResult` with named series.

Nothing in the engine names a vehicle, a law or a reference: a new component
implementing the protocols of :mod:`nhtrack.protocols` runs on every path
without an edit.

Examples
--------
>>> from nhtrack import CircleReference, GeometricController, ReducedPlant
>>> loop = compose(ReducedPlant(), GeometricController(), CircleReference())
>>> loop.state_names, loop.output_names[:4]
(('q1', 'q2', 'q3', 'v1', 'v2'), ('e1x', 'e1y', 'ubar1_cmd', 'ubar2_cmd'))
>>> round(loop.args.controller.gains.k3, 1), round(loop.args.plant.d_r, 2)
(25.0, 1.8)
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..backend import bind, bind_used, digest, jit, rebind
from ..errors import ParameterError
from ..protocols import Controller, DAEPlant, Plant, Reference, StartsFromMeasurement, TerminalPolicy, check
from ..results import Series, SimResult
from ..status import RESOLUTION
from ..structs import compound, records
from . import actuators, hot
from .options import PlantOptions

__all__ = ["ClosedLoop", "compose"]


#: the loop's hot functions (nhtrack.loop.hot), bound per composition
_LOOP_FUNCTIONS = ("loop_rhs", "loop_guard", "loop_jump", "loop_outputs", "loop_initial_cs", "loop_error_states",
                   "loop_thrust_limit", "loop_resolved")
_UNICYCLE5 = 5


def _sense(plant, noise: bool):
    """The sensor model: the measurement as it is, or with the options' seeded noise (unicycle-type plants)."""
    if not noise:
        return actuators.sense_none
    m = plant.measurement_names
    if not plant.unicycle:
        raise ParameterError(f"measurement noise needs a unicycle-type plant (q1, q2, heading, v1, v2); "
                             f"plant {plant.name!r} measures {m}")
    if len(m) == _UNICYCLE5:
        return actuators.sense5
    return actuators.sense6_sway if plant.measures_sway else actuators.sense6_no_sway


def _actuate(plant, lag: bool, limits: bool):
    """The actuators: the command as it is, limited by the plant's declared limit (the AUV's (8)), or limited
    and lagged."""
    if not (limits or lag):
        return actuators.actuate_none
    hot_limit = getattr(plant, "hot_limit", None)
    if hot_limit is None or len(plant.input_names) != 2:
        raise ParameterError(f"actuator limits and lag act on a plant's two inputs through its declared limit "
                             f"hot_limit(u1, u2, u_max, delta_max) (nhtrack.protocols.Plant, rule 6); plant "
                             f"{plant.name!r} declares none")
    return bind(actuators.actuate_thrust_lag if lag else actuators.actuate_thrust, plant_limit=hot_limit)


def _brief(obj: Any, width: int = 60) -> str:
    text = repr(obj)
    return text if len(text) <= width else text[:width - 3] + "..."


def _has_limits(options: PlantOptions) -> bool:
    return options.u_max < np.inf or options.delta_max < np.pi


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """``plant`` driven by ``controller`` to follow ``reference``, with the loop ``options``.

    Parameters
    ----------
    plant, controller, reference
        Objects implementing :class:`nhtrack.protocols.Plant`, ``Controller``
        and ``Reference``.
    options : PlantOptions
        Actuator limits and lag, measurement noise, current.
    lag, noise, limits : bool or None
        The loop's structure: carry the two lag states, the sensors' noise,
        the thrust limits (default: as ``options`` has them). A batch whose
        runs differ needs the union; a run without them then integrates as it
        would alone (unlagged runs ignore the lag states, zero noise adds
        nothing). A loop without them compiles without their code.
    """

    plant: Any
    controller: Any
    reference: Any
    options: PlantOptions = field(default_factory=PlantOptions)
    lag: bool | None = None
    noise: bool | None = None
    limits: bool | None = None

    def __post_init__(self) -> None:
        p, c, r = self.plant, self.controller, self.reference
        check(p, DAEPlant if getattr(p, "is_dae", False) else Plant, "plant")
        check(c, Controller, "controller")
        check(r, Reference, "reference")
        check(c.terminal, TerminalPolicy, "terminal policy")
        if not isinstance(self.options, PlantOptions):
            raise ParameterError(f"options must be a PlantOptions (got {type(self.options).__name__})")
        if tuple(c.input_names) != tuple(p.input_names):
            raise ParameterError(f"controller {c.name!r} commands {tuple(c.input_names)} but plant {p.name!r} "
                                 f"takes {tuple(p.input_names)}")
        req = tuple(c.requires)
        if tuple(p.measurement_names[:len(req)]) != req:
            raise ParameterError(f"controller {c.name!r} reads the measurement {req} but plant {p.name!r} "
                                 f"gives {tuple(p.measurement_names)}")
        if c.requires_unicycle and not p.unicycle:
            raise ParameterError(f"controller {c.name!r} needs unicycle kinematics (v1 cos q3, v1 sin q3, v2); "
                                 f"plant {p.name!r} does not have them")
        if c.preview is not None and c.preview != r:
            raise ParameterError(f"controller {c.name!r} plans against another reference than the loop's "
                                 f"({_brief(c.preview)} vs {_brief(r)}): build it with the very reference the loop "
                                 "runs")
        terminal = c.terminal
        if terminal.requires_constant_reference and not r.is_constant:
            raise ParameterError(f"terminal policy {type(terminal).__name__} needs a constant reference (a point); "
                                 "use NoTerminal for moving references")
        own = tuple(c.diag_names) + tuple(c.signal_names) + tuple(c.series)
        clash = sorted(set(own) & (self.RESERVED | set(p.output_names))) or sorted(
            {n for n in own if own.count(n) > 1})
        if clash:
            raise ParameterError(f"controller {c.name!r} names series {clash} that the loop or the plant already "
                                 "gives (or twice); rename its diag_names / signal_names / series")
        missing = sorted({n for parts in c.series.values() for n in parts} - set(tuple(c.diag_names) + tuple(c.signal_names)))
        if missing:
            raise ParameterError(f"controller {c.name!r}: series are made of its diag_names and signal_names; "
                                 f"{missing} are neither")
        lag = self.options.tau > 0 if self.lag is None else bool(self.lag)
        noise = self.options.has_noise if self.noise is None else bool(self.noise)
        limits = _has_limits(self.options) if self.limits is None else bool(self.limits)
        for name, value in (("lag", lag), ("noise", noise), ("limits", limits)):
            object.__setattr__(self, name, value)
        sizes = {"NP": len(p.state_names), "NC": int(c.n_state), "NA": 2 if lag else 0,
                 "NU": len(p.input_names), "NPO": len(p.output_names), "ND": len(c.diag_names),
                 "NS": len(c.signal_names), "NM": len(p.measurement_names)}
        names = dict(sizes, plant_rhs=p.hot_rhs, plant_measure=p.hot_measure, plant_outputs=p.hot_outputs,
                     reference_eval=r.hot_eval, controller_law=c.hot_law, controller_initial=c.hot_initial,
                     controller_signals=c.hot_signals,
                     terminal_guard=terminal.hot_guard, terminal_jump=terminal.hot_jump,
                     sense=_sense(p, noise), actuate=_actuate(p, lag, limits),
                     current_eval=self.options.current_field.hot_eval,
                     RESOLVES=bool(getattr(c, "singular_at_target", False) and r.is_constant
                                   and not getattr(terminal, "holds_target", False)))
        object.__setattr__(self, "_names", names)
        for fn in _LOOP_FUNCTIONS:
            object.__setattr__(self, "_" + fn, bind_used(getattr(hot, fn), names))
        args = self.args_for()
        object.__setattr__(self, "args", args)
        object.__setattr__(self, "Args", type(args))

    # -- sizes and names --------------------------------------------------------------------------
    @functools.cached_property
    def sizes(self) -> dict[str, int]:
        return {k: v for k, v in self._names.items() if k.isupper() and not isinstance(v, bool)}

    @functools.cached_property
    def n_state(self) -> int:
        s = self.sizes
        return s["NP"] + s["NC"] + s["NA"]

    @property
    def resolves(self) -> bool:
        """Whether runs end, status ``REACHED``, at the target reached to the solver's resolution: the law
        has no value at the target of this constant reference (:func:`nhtrack.loop.hot.loop_resolved`)."""
        return self._names["RESOLVES"]

    @property
    def resolved(self):
        """``resolved(t, y, cs, a, resolution, atol) -> bool`` (:func:`nhtrack.loop.hot.loop_resolved`)."""
        return self._loop_resolved

    @property
    def n_discrete(self) -> int:
        return int(self.controller.n_discrete)

    @functools.cached_property
    def state_names(self) -> tuple[str, ...]:
        ctrl = tuple(f"xc{i + 1}" for i in range(self.sizes["NC"]))
        lag = tuple(f"{n}_applied" for n in self.plant.input_names) if self.lag else ()
        return tuple(self.plant.state_names) + ctrl + lag

    @functools.cached_property
    def output_names(self) -> tuple[str, ...]:
        """The columns of an output row (:meth:`outputs`); the measurement's are ``m:NAME``."""
        u = tuple(self.plant.input_names)
        return (("e1x", "e1y") + tuple(f"{n}_cmd" for n in u) + u + tuple(self.plant.output_names)
                + tuple(self.controller.diag_names) + tuple(self.controller.signal_names)
                + tuple(f"m:{n}" for n in self.plant.measurement_names))

    # -- the hot functions --------------------------------------------------------------------------
    @property
    def rhs(self):
        """``rhs(t, y, cs, a) -> tuple``: the closed loop's derivative."""
        return self._loop_rhs

    @property
    def guard(self):
        return self._loop_guard

    @property
    def jump(self):
        return self._loop_jump

    @property
    def outputs(self):
        """``outputs(t, y, cs, a, row)``: one row of :attr:`output_names`."""
        return self._loop_outputs

    def python_functions(self, kinds: tuple[str, ...] = ("rhs", "guard", "jump", "outputs")) -> SimpleNamespace:
        """The bound loop functions ``loop_KIND`` for the Python paths: by default ``rhs``, ``guard``, ``jump``,
        ``outputs`` (the SciPy path); a sampled law (:mod:`nhtrack.solvers.sampled`) asks for ``sample``,
        ``held_rhs``, ``sampled_row``. The sensor's noise generator is compiled when noise is on (its 64-bit
        hashing is slow in Python)."""
        names = self._names
        if self.noise:
            names = dict(names, sense=jit(names["sense"]))
        return SimpleNamespace(**{k: bind_used(getattr(hot, f"loop_{k}"), names) for k in kinds})

    def initial_cs(self, a=None) -> tuple[float, ...]:
        return tuple(float(v) for v in self._loop_initial_cs(self.args if a is None else a))

    def rebound(self, backend: str) -> dict[str, Any]:
        """The components' hot functions rebound to ``backend`` (the DAE path builds CasADi expressions)."""
        keys = ("plant_measure", "reference_eval", "controller_law", "controller_initial")
        out = {k: rebind(self._names[k], backend) for k in keys}
        out["loop_current"] = rebind(bind_used(hot.loop_current, self._names), backend)
        return out

    @property
    def digest(self) -> str:
        """Hash of everything the engine compiles for this loop (each kernel's on-disk cache key derives from it)."""
        import hashlib
        parts = [digest(getattr(self, "_" + fn)) for fn in _LOOP_FUNCTIONS] + [digest(self.Args.unpack)]
        return hashlib.sha1("".join(parts).encode()).hexdigest()[:16]

    # -- parameters -------------------------------------------------------------------------------
    def args_for(self, plant=None, controller=None, reference=None, options=None):
        """The loop's arguments with some components replaced (a batch row), checked to fit this loop."""
        for name, obj in (("plant", plant), ("controller", controller), ("reference", reference)):
            base = getattr(self, name)
            if obj is not None and type(obj) is not type(base):
                raise ParameterError(f"a batch row's {name} must be a {type(base).__name__} like the loop's "
                                     f"(got {type(obj).__name__})")
        if options is not None and not isinstance(options, PlantOptions):
            raise ParameterError(f"options must be a PlantOptions (got {type(options).__name__})")
        parts = {"plant": (plant or self.plant).hot_params(),
                 "controller": (controller or self.controller).hot_params(),
                 "reference": (reference or self.reference).hot_params(),
                 "options": (options or self.options).hot(),
                 "current": (options or self.options).current_field.hot_params()}
        Args = compound("LoopArgs", {k: type(v) for k, v in parts.items()})
        if "args" in self.__dict__ and Args is not self.Args:
            raise ParameterError("a batch row must have the same kind of plant, controller, reference and current "
                                 "as the loop (only their parameters may change)")
        if options is not None:
            for flag, on, built in (("lag", options.tau > 0, self.lag), ("noise", options.has_noise, self.noise),
                                    ("limits", _has_limits(options), self.limits)):
                if on and not built:
                    raise ParameterError(f"a run with {flag} needs a loop built with it: "
                                         f"compose(..., {flag}=True) (the loop has none)")
        return Args(**parts)

    def records(self, rows: list[Any] | None = None, n: int = 1) -> np.ndarray:
        """Structured records of the arguments: ``rows`` (from :meth:`args_for`), or ``n`` copies of :attr:`args`."""
        if rows is not None:
            return records(rows, self.Args)
        return np.repeat(self.record, n)

    @functools.cached_property
    def record(self) -> np.ndarray:
        """The default arguments as one structured record (read-only: :meth:`records` gives copies)."""
        rec = records([self.args], self.Args)
        rec.flags.writeable = False
        return rec

    @functools.cached_property
    def record_row(self) -> np.ndarray:
        """:attr:`record` as the writable one-row array the single-run kernels take (copying a nested record
        costs 16 us; the kernels never write it: do not either)."""
        return self.records(n=1)

    def initial_state(self, x0) -> np.ndarray:
        """The loop's state: the plant's start, the controller's (from the first measurement for a
        :class:`~nhtrack.protocols.StartsFromMeasurement`), then zero actuator states."""
        x = self.plant.initial_state(x0)
        if not self.sizes["NC"]:
            xc = np.zeros(0)
        elif isinstance(self.controller, StartsFromMeasurement):
            m0 = tuple(float(v) for v in self.plant.hot_measure(tuple(x), self.plant.hot_params()))
            xc = np.asarray(self.controller.initial_state_from(m0), dtype=float)
        else:
            xc = np.asarray(self.controller.initial_state(), dtype=float)
        return np.concatenate([x, xc, np.zeros(self.sizes["NA"])])

    def initial_states(self, X0: np.ndarray) -> np.ndarray:
        """:meth:`initial_state` of every row of ``X0`` (N, n): at once where the plant has ``initial_states``
        (Plant rule 8) and the controller starts from fixed states, row by row otherwise."""
        plant_rows = getattr(self.plant, "initial_states", None)
        if plant_rows is None or isinstance(self.controller, StartsFromMeasurement):
            return np.array([self.initial_state(r) for r in X0])
        X = plant_rows(X0)
        parts = [X]
        if self.sizes["NC"]:
            xc = np.asarray(self.controller.initial_state(), dtype=float)
            parts.append(np.broadcast_to(xc, (X.shape[0], xc.size)))
        if self.sizes["NA"]:
            parts.append(np.zeros((X.shape[0], self.sizes["NA"])))
        return np.concatenate(parts, axis=1) if len(parts) > 1 else X

    # -- the compiled engine ----------------------------------------------------------------------
    def kernel_names(self) -> dict[str, Any]:
        """The names the engine's kernels read that this loop binds (:mod:`nhtrack.slots`): its sizes and its
        hot functions; :func:`nhtrack.solvers.compiled.kernels` adds the method's."""
        if self.plant.is_dae:
            raise ParameterError(f"the compiled engine integrates ODEs; plant {self.plant.name!r} is a DAE: run it "
                                 "with simulate(..., integrator=IdasIntegrator()), or use ConstrainedPlant (the "
                                 "same model (6) with lambda eliminated) on the engine")
        if not self.controller.compilable:
            raise ParameterError(f"the compiled engine cannot run controller {self.controller.name!r}: it calls "
                                 "Python objects (a solver); use the SciPy path (simulate without integrator)")
        if not self.reference.compilable:
            raise ParameterError(f"the compiled engine cannot run reference {self.reference.name!r}: a Python "
                                 "callable cannot be compiled; give a closed-form family, formulas (ExpressionReference, "
                                 "--reference-expr; or nhtrack.differentiate(func), --differentiate, for a callable "
                                 "that gives y), a SplineReference or a NumbaReference, or use the SciPy path")
        current = self.options.current_field
        if not getattr(current, "compilable", True):
            raise ParameterError(f"the compiled engine cannot run current {current.name!r}: it calls Python code "
                                 "numba cannot compile; give it as formulas (ExpressionCurrent, --current-expr) or a "
                                 "FunctionCurrent of plain math, or use the SciPy path")
        return dict(NY=self.n_state, NCS=self.n_discrete, NOUT=len(self.output_names), NU=self.sizes["NU"],
                    COS_THETA=self._cos_theta(), loop_unpack=self.Args.unpack, loop_rhs=self._loop_rhs,
                    loop_guard=self._loop_guard, loop_jump=self._loop_jump, loop_outputs=self._loop_outputs,
                    loop_initial_cs=self._loop_initial_cs, loop_error_states=self._loop_error_states,
                    loop_thrust_limit=self._loop_thrust_limit, loop_resolved=self._loop_resolved,
                    RESOLUTION=RESOLUTION["explicit"])

    def _cos_theta(self) -> int:
        """The output column of the controller's declared heading cosine (``Controller.heading_cosine``), or -1."""
        name = getattr(self.controller, "heading_cosine", "")
        return self.output_names.index(name) if name and name in self.output_names else -1

    # -- results ----------------------------------------------------------------------------------
    def result(self, t, X, CS, OUT, fill=None, **run) -> Any:
        """A :class:`~nhtrack.results.SimResult` from stored states, discrete states and output rows.

        Every series is a view of ``X`` or ``OUT`` (the controller's signals are
        output columns, computed by the compiled outputs kernel or its Python
        twin), so the finiteness scan runs over these two arrays alone.

        ``OUT`` may be ``None`` with ``fill()`` computing it: the result's outputs are then lazy
        (:meth:`~nhtrack.results.SimResult.with_lazy_outputs`).
        """
        run["meta"] = {**self._result_meta, **(run.get("meta") or {})}
        sources = {"x": X} if OUT is None else {"x": X, "out": OUT}
        res = SimResult.finite(t=t, x=X, signals=self.signals(X, CS, OUT, fill), state_names=self.state_names,
                               sources=sources, source_columns={"out": self.output_names}, **run)
        if OUT is None:
            res.with_lazy_outputs(self.output_names)
        return res

    #: series names the loop gives; a controller's diagnostics and signals may not take them
    RESERVED = frozenset({"q", "v", "e1", "ubar", "ubar_applied", "mode", "eta2", "lam", "constraint_error"})

    @functools.cached_property
    def _result_meta(self) -> dict[str, Any]:
        """What a result's ``meta`` says of the loop: the thrust limit ``sat_fraction`` counts above, the
        heading cosine ``visited_pi`` reads."""
        return {"u_max": float(self.options.u_max), "heading_cosine": getattr(self.controller, "heading_cosine", "")}

    @functools.cached_property
    def _series_layout(self) -> dict[str, Any]:
        """Each series' columns of an output row: a slice (a view), an index, or a list of indices."""
        names = self.output_names
        col = {n: j for j, n in enumerate(names)}
        s = self.sizes
        nu, m0 = s["NU"], len(names) - s["NM"]               # the true measurement closes the row
        nq, nv = len(self.plant.q_names), len(self.plant.v_names)
        lay: dict[str, Any] = {"q": slice(m0, m0 + nq), "v": slice(m0 + nq, m0 + nq + nv), "e1": slice(0, 2),
                               "ubar": slice(2, 2 + nu)}
        if self.lag or self.limits:
            lay["ubar_applied"] = slice(2 + nu, 2 + 2 * nu)
        own = tuple(self.plant.output_names) + tuple(self.controller.diag_names) + tuple(self.controller.signal_names)
        lay.update({n: col[n] for n in own})
        if "lambda" in col:
            lay["lam"] = col["lambda"]
        if self.plant.constraint_output:
            lay["constraint_error"] = col[self.plant.constraint_output]
        for name, parts in self.controller.series.items():
            j = [col[c] for c in parts]
            lay[name] = slice(j[0], j[-1] + 1) if j == list(range(j[0], j[-1] + 1)) else j
        lay.update({f"out:{n}": col[n] for n in names if not n.startswith("m:")})
        return lay

    def signals(self, X: np.ndarray, CS: np.ndarray, OUT: np.ndarray | None, fill=None) -> Any:
        """The named series of a run: states seen as (q, v), outputs, the controller's diagnostics and signals
        (``OUT`` computed by ``fill()`` when first read, if it is ``None``)."""
        layout = self._series_layout
        zero = np.zeros(X.shape[0])
        own = {k: zero for k in ("eta2", "lam", "constraint_error") if k not in layout}
        own["mode"] = (CS[:, 0] if CS.shape[1] else zero).astype(np.int64)
        return Series(OUT, layout, own, fill)

    def replace(self, **changes: Any) -> ClosedLoop:
        return dataclasses.replace(self, **changes)


def compose(plant, controller, reference, options: PlantOptions | None = None, *, lag: bool | None = None,
            noise: bool | None = None, limits: bool | None = None) -> ClosedLoop:
    """The closed loop of ``plant``, ``controller`` and ``reference`` (see :class:`ClosedLoop`).

    Components are immutable, so the loop of equal components is built once per
    process and reused (with its compiled kernels).
    """
    key = (plant, controller, reference, options if options is not None else _NO_OPTIONS, lag, noise, limits)
    try:
        return _composed(*key)
    except TypeError:                           # a component that cannot be hashed: build it afresh
        return ClosedLoop(*key)


_NO_OPTIONS = PlantOptions()


@functools.lru_cache(maxsize=128)
def _composed(plant, controller, reference, options: PlantOptions, lag, noise, limits) -> ClosedLoop:
    return ClosedLoop(plant, controller, reference, options, lag, noise, limits)

