"""Traced hot functions (:mod:`nhtrack.export.trace`) printed as C99, with common-subexpression elimination.

The printer writes every number as ``NH_R(...)`` and every math function as
``nh_NAME``, both defined by the generated library (:func:`math_shims`), so
the same source compiles warning-free with ``nhtrack_real`` a ``double`` or
a ``float`` (``-Wconversion``): the shims (:func:`math_shims`) call the double functions of
``<math.h>`` and cast back. Integer powers become products, half-integer
powers products and one ``sqrt``, as Python computes them.

Examples
--------
>>> import sympy as sp
>>> from nhtrack.export.trace import trace
>>> x, hi = sp.symbols("x hi")
>>> print("\\n".join(tree_lines(trace(lambda x, hi: (hi if x > hi else x) ** 2, (x, hi)), ["y"],
...                            {x: "in[0]", hi: "in[1]"}, Names("a"))))
if (in[0] > in[1]) {
    y = (in[1]*in[1]);
} else {
    y = (in[0]*in[0]);
}
"""
from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import sympy as sp
from sympy.printing.c import C99CodePrinter

from .trace import Leaf

__all__ = ["Printer", "Names", "tree_lines", "math_shims", "literal"]

#: the functions hot math may call, each with its C definition (double math, cast back to nhtrack_real)
_UNARY = ("sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "sqrt", "exp", "log", "floor",
          "fabs")
_SHIMS = {f"nh_{f}": f"static inline nhtrack_real nh_{f}(nhtrack_real x) {{ return (nhtrack_real){f}((double)x); }}"
          for f in _UNARY}
_SHIMS.update({
    "nh_atan2": "static inline nhtrack_real nh_atan2(nhtrack_real y, nhtrack_real x) "
                "{ return (nhtrack_real)atan2((double)y, (double)x); }",
    "nh_pow": "static inline nhtrack_real nh_pow(nhtrack_real x, nhtrack_real y) "
              "{ return (nhtrack_real)pow((double)x, (double)y); }",
    "nh_copysign": "static inline nhtrack_real nh_copysign(nhtrack_real x, nhtrack_real y) "
                   "{ return (nhtrack_real)copysign((double)x, (double)y); }",
    "nh_fmax": "/* nhtrack.backend.fmax */\n"
               "static inline nhtrack_real nh_fmax(nhtrack_real a, nhtrack_real b) { return a > b ? a : b; }",
    "nh_sinc": "/* nhtrack.backend.sinc */\nstatic inline nhtrack_real nh_sinc(nhtrack_real x)\n{\n"
               "    if (nh_fabs(x) < NH_R(1e-8)) {\n        return NH_R(1.0) - x * x / NH_R(6.0);\n    }\n"
               "    return nh_sin(x) / x;\n}",
    "nh_dsinc": "/* nhtrack.backend.dsinc */\nstatic inline nhtrack_real nh_dsinc(nhtrack_real x)\n{\n"
                "    if (nh_fabs(x) < NH_R(1e-2)) {\n        const nhtrack_real x2 = x * x;\n"
                "        return x * (NH_R(-1.0) / NH_R(3.0) + x2 * (NH_R(1.0) / NH_R(30.0) - x2 / NH_R(840.0)));\n"
                "    }\n    return (x * nh_cos(x) - nh_sin(x)) / (x * x);\n}",
})


def math_shims(code: str) -> str:
    """The shims ``code`` calls (and those they call), in dependency order: double math, cast back to
    nhtrack_real, and nhtrack's own ``fmax``, ``sinc``, ``dsinc`` as Python defines them."""
    used: set[str] = set()
    todo = set(re.findall(r"\bnh_\w+", code)) & set(_SHIMS)
    while todo:
        name = todo.pop()
        used.add(name)
        todo |= (set(re.findall(r"\bnh_\w+", _SHIMS[name])) & set(_SHIMS)) - used
    return "\n".join(text for name, text in _SHIMS.items() if name in used)


#: the SymPy function names and their shims
_FUNCTIONS = {**{f: f"nh_{f}" for f in _UNARY if f != "fabs"}, "Abs": "nh_fabs", "atan2": "nh_atan2",
              "nh_sinc": "nh_sinc", "nh_dsinc": "nh_dsinc", "nh_fmax": "nh_fmax", "nh_copysign": "nh_copysign"}


def literal(value: float) -> str:
    """A double as C: the shortest text that reads back as the same double, in ``NH_R``."""
    v = float(value)
    if math.isnan(v):
        return "NH_R(NAN)"
    if math.isinf(v):
        return "NH_R(HUGE_VAL)" if v > 0 else "NH_R(-HUGE_VAL)"
    return f"NH_R({v!r})"


class Printer(C99CodePrinter):
    """C99 of nhtrack's hot math: symbols by their C names, numbers in ``NH_R``, functions as shims."""

    def __init__(self, names: Mapping[Any, str]) -> None:
        super().__init__({"user_functions": _FUNCTIONS, "strict": True})
        self.names = dict(names)

    def _print_Symbol(self, expr: Any) -> str:
        return self.names.get(expr, expr.name)

    def _print_Float(self, expr: Any) -> str:
        return literal(float(expr))

    def _print_Integer(self, expr: Any) -> str:
        return literal(float(expr))

    def _print_Rational(self, expr: Any) -> str:
        return f"({literal(expr.p)}/{literal(expr.q)})"

    def _print_Infinity(self, expr: Any) -> str:
        return literal(math.inf)

    def _print_NegativeInfinity(self, expr: Any) -> str:
        return literal(-math.inf)

    def _print_NaN(self, expr: Any) -> str:
        return literal(math.nan)

    def _print_Pi(self, expr: Any) -> str:
        return literal(math.pi)

    def _print_Exp1(self, expr: Any) -> str:
        return literal(math.e)

    def _print_Pow(self, expr: Any) -> str:
        base, e = expr.base, expr.exp
        b = self.parenthesize(base, 50)                   # tighter than a product
        if e.is_Integer and 1 <= abs(int(e)) <= 8:
            factors = [b] * abs(int(e))
        elif e.is_Rational and e.q == 2 and abs(e.p) <= 9:
            factors = [b] * (abs(int(e.p)) // 2) + [f"nh_sqrt({self._print(base)})"]
        else:
            return f"nh_pow({self._print(base)}, {self._print(e)})"
        prod = factors[0] if len(factors) == 1 else f"({'*'.join(factors)})"     # a product is one operand
        return prod if e > 0 else f"({literal(1.0)}/{prod})"

    def _print_Equality(self, expr: Any) -> str:
        return f"{self.parenthesize(expr.lhs, 40)} == {self.parenthesize(expr.rhs, 40)}"

    def _print_Unequality(self, expr: Any) -> str:
        return f"{self.parenthesize(expr.lhs, 40)} != {self.parenthesize(expr.rhs, 40)}"


class Names:
    """Fresh names for the temporaries of one C function (unique across its blocks: no shadowing)."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.count = itertools.count()

    def block(self) -> Any:
        n = next(self.count)
        return sp.numbered_symbols(f"{self.prefix}{n}_", real=True)


def _cse_lines(exprs: Sequence[Any], printer: Printer, names: Names, indent: str) -> tuple[list[str], list[Any]]:
    """The temporaries of ``exprs`` as ``const`` declarations, and the reduced expressions."""
    subs, reduced = sp.cse(list(exprs), symbols=names.block(), order="none")
    lines = []
    for sym, value in subs:
        printer.names[sym] = sym.name
        lines.append(f"{indent}const nhtrack_real {sym.name} = {printer.doprint(value)};")
    return lines, reduced


def tree_lines(tree: Any, targets: Sequence[str], names_of: Mapping[Any, str], names: Names,
               indent: str = "") -> list[str]:
    """C statements that assign each leaf's outputs to ``targets`` (lvalues), branching as ``tree``."""
    printer = Printer(names_of)
    return _lines(tree, targets, printer, names, indent)


def _lines(tree: Any, targets: Sequence[str], printer: Printer, names: Names, indent: str) -> list[str]:
    if isinstance(tree, Leaf):
        if len(tree.outputs) != len(targets):
            raise ValueError(f"a path gives {len(tree.outputs)} values for {len(targets)} outputs")
        lines, reduced = _cse_lines(tree.outputs, printer, names, indent)
        return lines + [f"{indent}{t} = {printer.doprint(e)};" for t, e in zip(targets, reduced)]
    pre, (cond,) = _cse_lines([tree.condition], printer, names, indent)
    inner = indent + "    "
    body = [f"{indent}if ({printer.doprint(cond)}) {{", *_lines(tree.true, targets, printer, names, inner),
            f"{indent}}} else {{", *_lines(tree.false, targets, printer, names, inner), f"{indent}}}"]
    if not pre:
        return body
    return [f"{indent}{{", *(f"    {line}" for line in pre + body), f"{indent}}}"]
