"""Code generation: a reduced model becomes a cached module of plain-math functions.

The generated functions follow the rules of the hand-written hot math (floats
and sequences in, tuples of floats out, only ``math`` functions, parameters
read by name ``p.NAME``), so they run on every path: the SciPy path as they
stand, the DAE path rebound to CasADi, and the compiled engine. Modules are
written once per content hash to the cache (:func:`nhtrack.cachedir.cache_dir`)
and imported from there; a second process reuses the file.

Signatures (``p`` is the model's parameter struct, fields ``CompiledModel.param_names``)::

    G(q, p)                    -> n*k entries, row-major
    kinematics(q, v, p)        -> q' = G v, (18)
    vdot(q, v, u, p)           -> (20)
    rhs(q, v, u, p)            -> (q', v')
    lam(q, qd, u, p)           -> reaction forces lambda
    feedback(q, v, uhat, p)    -> u of (22)

and the plants' hot interface (:mod:`nhtrack.loop.hot`) on a state ``x``::

    reduced_rhs(t, x, u, p), reduced_measure(x, p), reduced_outputs(x, u, p)         x = (q, v)
    constrained_rhs(t, x, u, p), constrained_measure(x, p), constrained_outputs(x, u, p)   x = (q, q')
    measure_feedback(m, uh1, uh2, p)   (22) on a measurement (q, v), for the laws of Section 5
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ...cachedir import cache_dir, load_generated
from ...errors import ParameterError
from ...protocols import VehicleModel
from ...structs import struct
from ...validate import finite
from .reduction import ReducedModel, reduce
from .simplify import is_zero

__all__ = ["CompiledModel", "compile_model", "compiled_example", "BoundModel", "cache_dir", "function_source"]


def function_source(name: str, groups: list[tuple[str, tuple]], exprs: list[sp.Expr], doc: str) -> str:
    """Source of one hot function ``name(ARGS)`` returning ``exprs`` as a tuple of floats.

    ``groups`` are the arguments in order, each ``(NAME, symbols)``: the group ``p`` is read by field
    name (``p.a``), any other by index (``x[0]``); a ``None`` symbol is skipped, and an argument with
    no symbols (``("t", ())``) is used by its own name. Common subexpressions are shared (CSE); the
    code calls the math functions by their bare names (``sin``, ``atan2``), so the module that holds it
    imports them, and :func:`nhtrack.backend.rebind` can point them at NumPy, SymPy or CasADi.
    """
    args = ", ".join(g for g, _ in groups)
    lines = [f"def {name}({args}):", f'    """{doc}"""']
    subs = {}
    for gname, syms in groups:
        for i, s in enumerate(syms):
            if s is None:
                continue
            local = f"_{gname}{i}"
            subs[s] = sp.Symbol(local, real=True)
            lines.append(f"    {local} = {gname}.{s.name}" if gname == "p" else f"    {local} = {gname}[{i}]")
    exprs = [sp.sympify(e).xreplace(subs) for e in exprs]
    pr = PythonCodePrinter({"fully_qualified_modules": False})
    reps, red = sp.cse(exprs, symbols=sp.numbered_symbols("_x"))
    for sym, e in reps:
        lines.append(f"    {sym} = {pr.doprint(e)}")
    body = ", ".join(repr(float(e)) if e.is_Number else pr.doprint(e) for e in red)   # floats, never ints
    lines.append(f"    return ({body}{',' if len(red) == 1 else ''})")
    return "\n".join(lines)


def _source(red: ReducedModel, params: tuple[sp.Symbol, ...], gamma: sp.Symbol) -> str:
    s = red.system
    k = len(red.v)
    P = ("p", params)
    X_qv = ("x", tuple(s.q) + tuple(red.v))
    X_qqd = ("x", tuple(s.q) + tuple(s.qd))
    qd_of_v = dict(zip(s.qd, red.kinematics))
    funcs = [
        function_source("G", [("q", s.q), P], list(red.G), "basis of ker A, row-major"),
        function_source("kinematics", [("q", s.q), ("v", red.v), P], list(red.kinematics), "q' = G(q) v (18)"),
        function_source("vdot", [("q", s.q), ("v", red.v), ("u", s.u), P], list(red.vdot), "reduced dynamics (20)"),
        function_source("rhs", [("q", s.q), ("v", red.v), ("u", s.u), P],
                  list(red.kinematics) + list(red.vdot), "(q', v') of the reduced model"),
        function_source("lam", [("q", s.q), ("qd", s.qd), ("u", s.u), P], list(red.lam), "reaction forces"),
        function_source("reduced_rhs", [("t", ()), X_qv, ("u", s.u), P], list(red.kinematics) + list(red.vdot),
                  "the reduced plant: (q', v') on x = (q, v)"),
        function_source("reduced_measure", [X_qv, P], list(s.q) + list(red.v), "the measurement (q, v)"),
        function_source("reduced_outputs", [X_qv, ("u", s.u), P], [e.subs(qd_of_v) for e in red.lam],
                  "the reaction forces the constrained system would need here"),
    ]
    if red.accel is not None:
        L = ("lam", red.lam_syms)
        lam_b = [a - gamma * b for a, b in zip(red.lam, red.lam_stab)]          # Baumgarte
        accel = [e.subs(dict(zip(red.lam_syms, lam_b)), simultaneous=True) for e in red.accel]
        funcs += [
            function_source("accel", [("q", s.q), ("qd", s.qd), L, ("u", s.u), P], list(red.accel),
                      "q'' = M^-1 (F + A^T lambda + C u), form (1)"),
            function_source("constraint", [("q", s.q), ("qd", s.qd), P], list(red.constraint_vel), "A(q) q'"),
            function_source("constraint_acc", [("q", s.q), ("qd", s.qd), ("qdd", red.qdd_syms), P],
                      list(red.constraint_acc), "A q'' + A' q' (index-1 algebraic equation)"),
            function_source("v_of_qd", [("q", s.q), ("qd", s.qd), P], list(red.v_of_qd), "v = (G^T G)^-1 G^T q'"),
            function_source("lam_stab", [("q", s.q), ("qd", s.qd), P], list(red.lam_stab),
                      "(A M^-1 A^T)^-1 A q': Baumgarte direction"),
            function_source("constrained_rhs", [("t", ()), X_qqd, ("u", s.u), ("p", params + (gamma,))], list(s.qd) + accel,
                      "the constrained plant (1), lambda eliminated (with Baumgarte gamma), on x = (q, q')"),
            function_source("constrained_measure", [X_qqd, P], list(s.q) + list(red.v_of_qd), "the measurement (q, v)"),
            function_source("constrained_outputs", [X_qqd, ("u", s.u), ("p", params + (gamma,))],
                      [sp.sqrt(sum(c ** 2 for c in red.constraint_vel))] + lam_b,
                      "|A q'| and the reaction forces"),
        ]
    if red.feedback is not None:
        funcs.append(function_source("feedback", [("q", s.q), ("v", red.v), ("uhat", red.uhat), P],
                               list(red.feedback), "feedback (22): v' = uhat"))
        if k == 2:
            uh = sp.symbols("uh1 uh2", real=True)                 # the arguments' own names
            fb = [e.subs(dict(zip(red.uhat, uh)), simultaneous=True) for e in red.feedback]
            funcs.append(function_source("measure_feedback", [("m", tuple(s.q) + tuple(red.v)), ("uh1", (None,)),
                                                        ("uh2", (None,)), P], fb, "(22) on a measurement (q, v)"))
    head = (f"# generated by nhtrack.vehicles.symbolic.codegen from system {s.name!r}; do not edit\n"
            f"# params: {', '.join(p.name for p in params)}\n"
            "from math import sin, cos, tan, sqrt, atan2, exp, log, pi  # noqa: F401\n\n")
    return head + "\n\n\n".join(funcs) + "\n"


@dataclass(frozen=True)
class CompiledModel:
    """Numeric functions of a reduced model (see the module docstring)."""

    name: str
    n: int
    k: int
    m: int
    param_names: tuple[str, ...]
    module: ModuleType
    path: Path
    fits_unicycle: bool
    q_names: tuple[str, ...] = ()
    v_names: tuple[str, ...] = ()
    u_names: tuple[str, ...] = ()
    n_alg: int = 0
    #: the parameters whose symbols are declared ``positive=True`` (a mass, an inertia): values must be > 0
    positive: tuple[str, ...] = ()

    def __getattr__(self, item: str) -> Any:   # G, kinematics, vdot, rhs, lam, feedback, ...
        mod = object.__getattribute__(self, "module")
        try:
            return getattr(mod, item)
        except AttributeError:
            raise AttributeError(f"compiled model {self.name!r} has no function {item!r}") from None

    @property
    def Params(self) -> type:
        """The parameters' struct (fields :attr:`param_names`)."""
        return struct(f"{self.name}_params", self.param_names or ("unused",))

    def bind(self, params: Any) -> BoundModel:
        """Attach parameter values (a sequence in ``param_names`` order, or a mapping)."""
        return BoundModel(self, self.Params(*_param_vector(self, params)))


def _param_vector(model: CompiledModel, params: Any) -> tuple[float, ...]:
    if params is None:
        params = {}
    if hasattr(params, "_fields") and set(model.param_names) <= set(params._fields):   # a struct (AUVHot)
        params = {f: getattr(params, f) for f in model.param_names}
    if hasattr(params, "keys"):
        missing = [n for n in model.param_names if n not in params]
        if missing:
            raise ParameterError(f"model {model.name!r} needs parameter(s) {missing}")
        vals = [params[n] for n in model.param_names]
    else:
        vals = list(params)
        if len(vals) != len(model.param_names):
            raise ParameterError(f"model {model.name!r} needs {len(model.param_names)} parameters "
                                 f"{list(model.param_names)} (got {len(vals)})")
    out = tuple(finite(model.name, n, v) for n, v in zip(model.param_names, vals))
    for name, v in zip(model.param_names, out):
        if name in model.positive and not v > 0:
            raise ParameterError(f"{model.name}.{name} must be > 0, its symbol is declared positive (got {v})")
    return out or (0.0,)


@dataclass(frozen=True)
class BoundModel(VehicleModel):
    """A compiled model with parameter values: a vehicle model for the controllers of Section 5.

    It is the :class:`nhtrack.protocols.VehicleModel` of a generated system:
    the feedback (22) on a measurement ``(q, v)``, the system's own inputs.
    """

    model: CompiledModel
    p: Any

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.model.u_names

    @property
    def requires(self) -> tuple[str, ...]:
        return self.model.q_names + self.model.v_names

    @property
    def hot_feedback(self):
        if not hasattr(self.model.module, "measure_feedback"):
            raise ParameterError(f"model {self.model.name!r} has no feedback (22) on two speeds "
                                 "(Assumption 3 fails, or k != 2)")
        return self.model.module.measure_feedback

    def hot_params(self):
        return self.p


def compile_model(red: ReducedModel, params: tuple[sp.Symbol, ...] | None = None) -> CompiledModel:
    """Generate (or reuse from the cache) the numeric module of ``red``."""
    s = red.system
    params = tuple(params) if params is not None else tuple(s.parameters)
    missing = set(s.parameters) - set(params)
    if missing:
        raise ParameterError(f"params must include every free parameter; missing {sorted(map(str, missing))}")
    bad = [p.name for p in params if not p.name.isidentifier() or p.name == "baumgarte"]
    if bad:
        raise ParameterError(f"parameter names must be Python identifiers other than 'baumgarte' (got {bad})")
    gamma = sp.Symbol("baumgarte", real=True)
    mod = load_generated(_source(red, params, gamma), s.name)
    return CompiledModel(s.name, s.n, s.n - s.p, s.m, tuple(p.name for p in params), mod, Path(mod.__file__),
                         _fits_unicycle(red), tuple(q.name for q in s.q), tuple(v.name for v in red.v),
                         tuple(u.name for u in s.u), s.p, tuple(p.name for p in params if p.is_positive))


def _fits_unicycle(red: ReducedModel) -> bool:
    """True if q' = G v is exactly (v1 cos q3, v1 sin q3, v2): the controllers of Section 5 apply."""
    s = red.system
    if s.n != 3 or red.G.cols != 2:
        return False
    q3 = s.q[2]
    v1, v2 = red.v
    want = sp.Matrix([v1 * sp.cos(q3), v1 * sp.sin(q3), v2])
    return is_zero(red.kinematics - want)


_EXAMPLE_MEMO: dict[str, tuple[CompiledModel, float]] = {}


def compiled_example(name: str) -> tuple[CompiledModel, float]:
    """Derive and compile one of :data:`nhtrack.vehicles.symbolic.examples.EXAMPLES`; returns (model, seconds).

    The AUV's parameters are named as the fields of ``AUVParams().hot()``.
    """
    from .examples import AUV_PARAM_SYMBOLS, EXAMPLES
    if name in _EXAMPLE_MEMO:
        return _EXAMPLE_MEMO[name]
    if name not in EXAMPLES:
        raise ParameterError(f"unknown example {name!r}; choose one of {', '.join(EXAMPLES)}")
    t0 = time.perf_counter()
    red = reduce(EXAMPLES[name]())
    model = compile_model(red, AUV_PARAM_SYMBOLS if name == "auv" else None)
    out = (model, time.perf_counter() - t0)
    _EXAMPLE_MEMO[name] = out
    return out
