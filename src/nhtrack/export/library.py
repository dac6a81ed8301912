"""A law, its terminal policy and its reference as a C99 library: the header, the source, a Makefile.

:class:`CLaw` traces the controller's hot functions (``hot_law``,
``hot_initial``, the terminal policy's ``hot_guard`` and ``hot_jump``) and the
reference's ``hot_eval`` through the SymPy backend (:mod:`nhtrack.export.trace`)
and prints them (:mod:`nhtrack.export.ccode`); the step around them (sample,
terminal event, the law, the observers' fixed step) is the C twin of
:class:`nhtrack.solvers.sampled.SampledLaw`, whose rules it follows.

The generated code uses no heap, no static or global mutable data, and no
recursion: every state lives in the caller's ``nhtrack_NAME_state``. Its only
header is ``<math.h>``; ``nhtrack_real`` is ``NHTRACK_REAL`` (``double`` by
default, ``-DNHTRACK_REAL=float`` for single precision).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from .. import __version__
from ..errors import ParameterError
from ..protocols import Controller, Reference, StartsFromMeasurement, check
from ..validate import positive
from .ccode import Names, literal, tree_lines
from .layout import Field, c_name, describe, flat, symbols
from .templates import header, makefile, readme, source, test_golden
from .trace import Input, Leaf, Tree, trace

__all__ = ["CLaw", "REFERENCE_NAMES"]

#: the sample times a library takes [s]: a microsecond to an hour
MIN_SAMPLE_TIME, MAX_SAMPLE_TIME = 1e-6, 3600.0
#: the eight reference values, as the C struct names them
REFERENCE_NAMES = ("y1", "y2", "y1_d", "y2_d", "y1_dd", "y2_dd", "y1_ddd", "y2_ddd")


@dataclass(frozen=True)
class CLaw:
    """The C library of ``controller`` (and ``reference``: its built-in reference, or None), sampled at
    ``sample_time`` by default, named ``nhtrack_NAME``.

    Examples
    --------
    >>> from nhtrack import GeometricController, CircleReference
    >>> lib = CLaw(GeometricController(), CircleReference())
    >>> sorted(lib.files())
    ['Makefile', 'README.md', 'nhtrack_geometric.c', 'nhtrack_geometric.h', 'test_golden.c']
    """

    controller: Any
    reference: Any = None
    sample_time: float = 0.01
    name: str = ""

    def __post_init__(self) -> None:
        check(self.controller, Controller, "controller")
        if not getattr(self.controller, "compilable", True):
            raise ParameterError(f"the controller {self.controller.name!r} cannot be exported as C: it calls "
                                 "Python objects at each step (NMPC solves an optimisation with IPOPT)")
        if self.reference is not None:
            check(self.reference, Reference, "reference")
            if not getattr(self.reference, "compilable", True):
                raise ParameterError(f"the reference {self.reference.name!r} cannot be exported as C: it is a "
                                     "Python callable; give formulas (--reference-expr) or a family")
        object.__setattr__(self, "sample_time", positive("CLaw", "sample_time", self.sample_time,
                                                         "the law's period in seconds"))
        if not MIN_SAMPLE_TIME <= self.sample_time <= MAX_SAMPLE_TIME:
            raise ParameterError(f"the sample time must be between {MIN_SAMPLE_TIME:g} s and {MAX_SAMPLE_TIME:g} s "
                                 f"(got {self.sample_time:g}; in float a period beyond that is lost)")
        terminal = self.controller.terminal
        if getattr(terminal, "requires_constant_reference", False) and self.reference is not None \
                and not self.reference.is_constant:
            raise ParameterError(f"terminal policy {type(terminal).__name__} needs a constant reference (a point); "
                                 "use NoTerminal (--terminal none) for moving references")
        object.__setattr__(self, "name", c_name(self.name or self.controller.name, "the law's name"))

    # -- what the library is made of ----------------------------------------------------------------
    @property
    def prefix(self) -> str:
        return f"nhtrack_{self.name}"

    @property
    def sizes(self) -> dict[str, int]:
        c = self.controller
        return {"NM": len(c.requires), "NU": len(c.input_names), "NC": int(c.n_state),
                "NCS": int(c.n_discrete), "ND": len(c.diag_names)}

    def params_field(self) -> Field:
        """The parameters: the law's struct, the reference's, the sample time."""
        kids = [describe(self.controller.hot_params(), "law")]
        if self.reference is not None:
            kids.append(describe(self.reference.hot_params(), "reference"))
        kids.append(Field("sample_time", self.sample_time))
        return Field("params", None, 0, tuple(kids))

    def measurement_field(self) -> Field:
        return flat("measurement", self.controller.requires)

    def output_field(self) -> Field:
        return flat("output", tuple(self.controller.input_names) + tuple(self.controller.diag_names))

    def reference_field(self) -> Field:
        return flat("reference", REFERENCE_NAMES)

    def initial_map(self) -> tuple[np.ndarray, np.ndarray]:
        """``xc0 = c + J m0``: the law's continuous states at the start from the first measurement, an affine
        map measured on the Python law (and checked at random points to 1e-12)."""
        c, nm, nc = self.controller, self.sizes["NM"], self.sizes["NC"]
        if not isinstance(c, StartsFromMeasurement):
            x = np.asarray(c.initial_state(), dtype=float).reshape(nc)
            return x, np.zeros((nc, nm))
        f = lambda m: np.asarray(c.initial_state_from(tuple(float(v) for v in m)), dtype=float).reshape(nc)  # noqa: E731
        x0 = f(np.zeros(nm))
        J = np.column_stack([f(np.eye(nm)[i]) - x0 for i in range(nm)]) if nm else np.zeros((nc, 0))
        rng = np.random.default_rng(0)
        for _ in range(3):
            m = rng.uniform(-3, 3, nm)
            if not np.allclose(f(m), x0 + J @ m, rtol=1e-12, atol=1e-12):
                raise ParameterError(f"the controller {c.name!r} cannot be exported as C: its initial_state_from "
                                     "is not an affine map of the measurement")
        return x0, J

    # -- tracing --------------------------------------------------------------------------------------
    def _inputs(self) -> dict[str, Any]:
        s = self.sizes
        arr = lambda name, n: tuple(Input(f"{name}_{i}", real=True) for i in range(n))  # noqa: E731
        law, law_names = symbols(self.controller.hot_params(), self.params_field().children[0], "p->law")
        ins = {"t": Input("t", real=True), "m": arr("m", s["NM"]), "r": arr("r", 8), "xc": arr("xc", s["NC"]),
               "cs": arr("cs", s["NCS"]), "law": law}
        names = {ins["t"]: "t", **law_names}
        for key in ("m", "r", "xc", "cs"):
            names.update({v: f"{key}[{i}]" for i, v in enumerate(ins[key])})
        if self.reference is not None:
            ref, ref_names = symbols(self.reference.hot_params(), self.params_field().children[1], "p->reference")
            ins["ref"] = ref
            names.update(ref_names)
        ins["names"] = names
        return ins

    def functions(self) -> str:
        """The generated static functions: the law, its initial discrete state, the guard and the jump, the
        initial continuous states and the reference."""
        ins = self._inputs()
        c, s, names = self.controller, self.sizes, ins["names"]
        t, m, r, xc, cs, law = ins["t"], ins["m"], ins["r"], ins["xc"], ins["cs"], ins["law"]
        term = law.terminal
        out = []
        tree = trace(c.hot_law, (t, m, r, xc, cs, law), f"the law of {c.name!r}")
        targets = ([f"u[{i}]" for i in range(s["NU"])] + [f"dxc[{i}]" for i in range(s["NC"])]
                   + [f"diag[{i}]" for i in range(s["ND"])])
        out.append(_function("void", "nh_law", _LAW_ARGS, tree, targets, names))
        tree = trace(c.hot_initial, (law,), f"the initial discrete state of {c.name!r}")
        out.append(_function("void", "nh_initial_cs", _PARAMS_ARG + ", nhtrack_real *cs_out", tree,
                             [f"cs_out[{i}]" for i in range(s["NCS"])], names))
        tree = trace(c.terminal.hot_guard, (t, m, r, cs, term), f"the terminal guard of {c.name!r}")
        out.append(_function("nhtrack_real", "nh_guard", _GUARD_ARGS, tree, ["g"], names))
        tree = trace(c.terminal.hot_jump, (t, m, r, cs, term), f"the terminal jump of {c.name!r}")
        out.append(_function("void", "nh_jump", _GUARD_ARGS + ", nhtrack_real *cs_out", tree,
                             [f"cs_out[{i}]" for i in range(s["NCS"])], names))
        out.append(self._initial_xc())
        if self.reference is not None:
            tree = trace(self.reference.hot_eval, (t, ins["ref"]), f"the reference {self.reference.name!r}")
            out.append(_function("void", "nh_reference", "nhtrack_real t, " + _PARAMS_ARG + ", nhtrack_real *r",
                                 tree, [f"r[{i}]" for i in range(8)], names))
        return "\n\n".join(f.replace("PARAMS_T", f"{self.prefix}_params") for f in out)

    def _initial_xc(self) -> str:
        x0, J = self.initial_map()
        lines = ["/* the continuous states at the start: from the first measurement m, or (m NULL) fixed */",
                 "static void nh_initial_xc(const nhtrack_real *m, nhtrack_real *xc)", "{", "    (void)m;",
                 "    (void)xc;"]
        for j in range(x0.size):
            terms = [f"{literal(J[j, i])}*m[{i}]" for i in range(J.shape[1]) if J[j, i] != 0]
            fixed = literal(x0[j])
            value = f"m ? {' + '.join(([fixed] if x0[j] else []) + terms)} : {fixed}" if terms else fixed
            lines.append(f"    xc[{j}] = {value};")
        return "\n".join(lines + ["}"])

    # -- the files ------------------------------------------------------------------------------------
    def files(self) -> dict[str, str]:
        """The library's files by name."""
        return {f"{self.prefix}.h": header(self), f"{self.prefix}.c": source(self), "Makefile": makefile(self),
                "README.md": readme(self), "test_golden.c": test_golden(self)}

    def provenance(self) -> str:
        ref = "none (the caller gives it)" if self.reference is None else repr(self.reference)
        return (f"generated by nhtrack {__version__} (nhtrack export-c) from {self.controller!r}; reference: "
                f"{ref}; sample time {self.sample_time!r} s")


_PARAMS_ARG = "const PARAMS_T *p"
_LAW_ARGS = ("nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *xc, "
             "const nhtrack_real *cs, " + _PARAMS_ARG + ", nhtrack_real *u, nhtrack_real *dxc, nhtrack_real *diag")
_GUARD_ARGS = "nhtrack_real t, const nhtrack_real *m, const nhtrack_real *r, const nhtrack_real *cs, " + _PARAMS_ARG


def _function(ret: str, name: str, args: str, tree: Any, targets: list[str], names: dict) -> str:
    """A static C function whose body assigns the traced ``tree`` to ``targets``."""
    params = [a.strip().split()[-1].lstrip("*") for a in args.split(",")]
    body = [f"    (void){p};" for p in params]
    if ret != "void":
        body.append(f"    {ret} {targets[0]} = NH_R(0.0);")
    body += tree_lines(_integral_floats(tree), targets, names, Names(f"{name[3]}"), "    ")
    if ret != "void":
        body.append(f"    return {targets[0]};")
    return "\n".join([f"static {ret} {name}({args})", "{", *body, "}"])


def _integral_floats(tree: Any) -> Any:
    """``tree`` with every whole-number Float an Integer (``1.0*x`` prints as ``x``; the value is the same)."""
    def fix(e: Any) -> Any:
        floats = {f: sp.Integer(int(f)) for f in e.atoms(sp.Float) if float(f).is_integer() and abs(f) < 2**53}
        return e.xreplace(floats) if floats else e

    if isinstance(tree, Leaf):
        return Leaf(tuple(fix(e) for e in tree.outputs))
    return Tree(fix(tree.condition), _integral_floats(tree.true), _integral_floats(tree.false))
