"""References written as formulas: ``X(t); Y(t)``, parsed safely, differentiated exactly, generated as hot code.

A formula reference runs on every path. Its two expressions are parsed into
SymPy without ``eval`` (:func:`parse_formula` walks Python's syntax tree and
admits only numbers, ``t``, the named parameters, ``+ - * / **`` and the
functions of :data:`FUNCTIONS`). They are differentiated three times exactly,
and the toolkit's code generator
(:func:`nhtrack.vehicles.symbolic.codegen.function_source`) writes the eight
values as one hot function ``reference_expr(t, p)``, cached by content hash.
That one source then runs on the SciPy path as it stands, is compiled by numba
for the engine (single runs and batches, the parameters per run), and is
rebound to CasADi symbols for the DAE path (:func:`nhtrack.backend.rebind`).

A Python callable that gives only ``y(t)`` becomes such a reference through
:func:`differentiate`, which traces it on a SymPy symbol.

Examples
--------
>>> ref = ExpressionReference("a*sin(t/2)", "3*sin(t)", params={"a": 4.0})
>>> [round(v, 12) for v in ref.evaluate(0.0)]
[0.0, 0.0, 2.0, 3.0, -0.0, -0.0, -0.5, -3.0]
>>> ExpressionReference.parse("4*cos(t); 4*sin(t)").derivatives[1]
(-4*sin(t), 4*cos(t))
>>> ExpressionReference("t", "exp(t) + b")
Traceback (most recent call last):
...
nhtrack.errors.ParameterError: reference expression Y(t) = 'exp(t) + b': unknown name 'b'; it knows t, pi, e, E and the functions sin, cos, tan, asin, acos, atan, atan2, sinh, cosh, tanh, exp, log, sqrt; give a parameter b with --reference-param b=VALUE (params={'b': ...})
"""
from __future__ import annotations

import ast
import copy
import hashlib
import keyword
import math
import types
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..structs import struct
from ..validate import finite
from .families import Reference

__all__ = ["ExpressionReference", "differentiate", "parse_formula", "FUNCTIONS", "CONSTANTS", "MAX_LENGTH",
           "MAX_NESTING"]

#: the functions a formula may call, with their number of arguments (the SymPy function of the same name)
FUNCTIONS = {"sin": 1, "cos": 1, "tan": 1, "asin": 1, "acos": 1, "atan": 1, "atan2": 2, "sinh": 1, "cosh": 1,
             "tanh": 1, "exp": 1, "log": 1, "sqrt": 1}
#: the constants a formula may name (``E`` is how SymPy prints e)
CONSTANTS = ("pi", "e", "E")
#: the longest formula accepted [characters]
MAX_LENGTH = 2000
#: the deepest nesting of function calls and powers accepted: the third derivative of 20 nested functions
#: takes SymPy about 2 s, of 20 nested roots about 4 s, of 60 nested functions two minutes
MAX_NESTING = 20
_AXES = ("X(t)", "Y(t)")


def brief(text: str, n: int = 60) -> str:
    """``repr(text)``, cut to about ``n`` characters for a message."""
    return repr(text) if len(text) <= n else repr(text[:n]) + f" (... {len(text)} characters)"


def _known(params) -> str:
    names = ", ".join(("t", *sorted(params), *CONSTANTS))
    return f"it knows {names} and the functions {', '.join(FUNCTIONS)}"


#: what a refused piece of syntax is, in words (the message names it)
_KINDS = {ast.Attribute: "an attribute", ast.Subscript: "a subscript", ast.ListComp: "a comprehension",
          ast.SetComp: "a comprehension", ast.DictComp: "a comprehension", ast.GeneratorExp: "a comprehension",
          ast.JoinedStr: "an f-string", ast.Compare: "a comparison", ast.BoolOp: "and / or",
          ast.IfExp: "an if-expression", ast.Lambda: "a lambda", ast.NamedExpr: "an assignment :=",
          ast.Set: "a set", ast.List: "a list", ast.Tuple: "a tuple", ast.Dict: "a dict", ast.Starred: "a star",
          ast.Await: "await", ast.Yield: "yield", ast.YieldFrom: "yield"}


def _what(node: ast.AST) -> str:
    """A refused node in words: ``an attribute``, ``a string``, or the operator's name."""
    if isinstance(node, ast.Constant):
        return f"a {type(node.value).__name__.replace('str', 'string')} constant"
    if isinstance(node, (ast.BinOp, ast.UnaryOp)):
        return f"the operator {type(node.op).__name__}"
    return _KINDS.get(type(node), type(node).__name__)


class _Formula:
    """SymPy from a Python syntax tree, node by node; anything not listed is refused."""

    def __init__(self, where: str, symbols: Mapping[str, Any], kind: str = "reference",
                 flag: str = "--reference-param") -> None:
        import sympy as sp
        self.sp, self.where, self.symbols, self.kind, self.flag = sp, where, symbols, kind, flag
        self.nesting = 0
        self.binary = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
                       ast.Div: lambda a, b: a / b}

    def fail(self, what: str) -> ParameterError:
        return ParameterError(f"{self.kind} expression {self.where}: {what}")

    def __call__(self, node: ast.AST) -> Any:
        sp = self.sp
        if isinstance(node, ast.Expression):
            return self(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            try:
                finite_value = math.isfinite(float(node.value))
            except OverflowError:
                finite_value = False
            if not finite_value:
                raise self.fail(f"the number {brief(str(node.value), 20)} is not finite as a double")
            return sp.Integer(node.value) if type(node.value) is int else sp.Float(node.value, 17)
        if isinstance(node, ast.Name):
            return self.name(node.id)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = self(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            return self.nested(node, lambda: self._power(self(node.left), self(node.right)))
        if isinstance(node, ast.BinOp) and type(node.op) in self.binary:
            return self.binary[type(node.op)](self(node.left), self(node.right))
        if isinstance(node, ast.Call):
            return self.nested(node, lambda: self.call(node))
        raise self.fail(f"{ast.unparse(node)!r} ({_what(node)}) is not allowed; a formula has numbers, t, "
                        f"parameters, + - * / ** (or ^) and calls of {', '.join(FUNCTIONS)}")

    def name(self, ident: str) -> Any:
        sp = self.sp
        if ident in self.symbols:
            return self.symbols[ident]
        if ident == "pi":
            return sp.pi
        if ident in ("e", "E"):
            return sp.E
        if ident in FUNCTIONS:
            raise self.fail(f"{ident} is a function: call it, {ident}(...)")
        params = [k for k in self.symbols if k != "t"]
        raise self.fail(f"unknown name {ident!r}; {_known(params)}; give a parameter {ident} with "
                        f"{self.flag} {ident}=VALUE (params={{{ident!r}: ...}})")

    def call(self, node: ast.Call) -> Any:
        fname = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
        if fname not in FUNCTIONS:
            raise self.fail(f"unknown function {fname!r}; the functions are {', '.join(FUNCTIONS)}")
        if node.keywords:
            raise self.fail(f"{fname} takes no keyword argument (got {ast.unparse(node)!r}); write {fname}(...)")
        if len(node.args) != FUNCTIONS[fname] or any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail(f"{fname} takes {FUNCTIONS[fname]} argument(s) (got {ast.unparse(node)!r})")
        return getattr(self.sp, fname)(*(self(a) for a in node.args))

    def nested(self, node: ast.AST, build) -> Any:
        """``build()`` one level deeper: calls and powers nest at most :data:`MAX_NESTING` deep."""
        self.nesting += 1
        if self.nesting > MAX_NESTING:
            raise self.fail(f"nests function calls and powers more than {MAX_NESTING} deep; simplify it")
        out = build()
        self.nesting -= 1
        return out

    def _power(self, base: Any, exponent: Any) -> Any:
        if base.is_Number and exponent.is_Number:       # never an exact 9**9**9: a float, checked
            try:
                value = float(base) ** float(exponent)
            except (OverflowError, ZeroDivisionError):
                value = math.inf
            if isinstance(value, complex) or not math.isfinite(value):
                raise self.fail(f"{base}**{exponent} is not a finite real number")
            return self.sp.Float(value, 17)
        return base ** exponent


def parse_formula(text: str, params: Mapping[str, Any] | tuple[str, ...] = (), where: str = "", *,
                  kind: str = "reference", flag: str = "--reference-param") -> Any:
    """The SymPy expression of ``text``, a formula in ``t`` and the names ``params``, without ``eval``.

    ``^`` is read as a power, like ``**``. Anything else than numbers, ``t``,
    the parameters, :data:`CONSTANTS`, ``+ - * / **`` and calls of
    :data:`FUNCTIONS` is refused with a one-line :class:`~nhtrack.errors.ParameterError`, which names the
    formula's ``kind`` (a reference's, a current's) and the option ``flag`` that gives a parameter.

    >>> parse_formula("a*t^2 + sin(pi*t)", ["a"])
    a*t**2 + sin(pi*t)
    >>> parse_formula("__import__('os')")
    Traceback (most recent call last):
    ...
    nhtrack.errors.ParameterError: reference expression "__import__('os')": unknown function '__import__'; the functions are sin, cos, tan, asin, acos, atan, atan2, sinh, cosh, tanh, exp, log, sqrt
    """
    import sympy as sp
    where = where or (brief(text) if isinstance(text, str) else "")
    if not isinstance(text, str):
        raise ParameterError(f"{kind} expression {where}: must be a string (got {type(text).__name__})")
    if not text.strip():
        raise ParameterError(f"{kind} expression {where}: is empty; write a formula in t such as '4*sin(t/2)'")
    if len(text) > MAX_LENGTH:
        raise ParameterError(f"{kind} expression {where}: is {len(text)} characters long, more than "
                             f"{MAX_LENGTH}")
    try:
        tree = ast.parse(text.strip().replace("^", "**"), mode="eval")      # ^ is a power, as in SymPy
    except SyntaxError as exc:
        raise ParameterError(f"{kind} expression {where}: does not parse ({exc.msg} at column "
                             f"{exc.offset}); write a formula such as '4*sin(t/2)'") from None
    symbols = {"t": sp.Symbol("t", real=True), **{k: sp.Symbol(k, real=True) for k in params}}
    try:
        out = _Formula(where, symbols, kind, flag)(tree)
    except RecursionError:
        raise ParameterError(f"{kind} expression {where}: is nested too deeply") from None
    if out.has(sp.zoo, sp.oo, -sp.oo, sp.nan, sp.I) or any(not math.isfinite(float(f)) for f in out.atoms(sp.Float)):
        raise ParameterError(f"{kind} expression {where}: is not a finite real formula ({out})")
    return out


def check_parameter_names(params: Mapping[str, Any], kind: str = "reference",
                          owner: str = "ExpressionReference") -> dict[str, float]:
    """A formula's parameters, checked (names free of t, the functions and constants; finite values), sorted."""
    out = {}
    for k, v in params.items():
        if not (isinstance(k, str) and k.isidentifier() and not keyword.iskeyword(k) and not k.startswith("_")):
            raise ParameterError(f"{kind} parameter {k!r} must be a name such as 'a' or 'omega'")
        if k == "t" or k in FUNCTIONS or k in CONSTANTS:
            raise ParameterError(f"{kind} parameter {k!r} is taken (t, a function or a constant); rename it")
        out[k] = finite(f"{owner}.params", k, v)
    return dict(sorted(out.items()))


class ExpressionReference(Reference):
    """A reference ``y(t) = (X(t), Y(t))`` given as two formulas, differentiated exactly (every path).

    Parameters
    ----------
    x, y : str
        Formulas in ``t`` (:func:`parse_formula`), e.g. ``"4*sin(t/2)"``.
    params : mapping of str to float
        Values of the names the formulas use besides ``t``; each may vary per
        run in a batch (the field ``p.NAME`` of :meth:`hot_params`).
    name : str

    A formula that does not depend on ``t`` makes a constant reference (a
    point, for the terminal hold). The values and three derivatives must be
    finite at ``t = 0``.
    """

    name: ClassVar[str] = "expr"

    def __init__(self, x: str, y: str, params: Mapping[str, float] | None = None, *, name: str | None = None) -> None:
        import sympy as sp
        if params is not None and not isinstance(params, Mapping):
            raise ParameterError(f"reference params must be a mapping of names to numbers (got {type(params).__name__})")
        values = check_parameter_names(dict(params or {}))
        exprs = tuple(parse_formula(text, values, f"{axis} = {brief(text)}" if isinstance(text, str) else axis)
                      for axis, text in zip(_AXES, (x, y)))
        t = sp.Symbol("t", real=True)
        for axis, text, e in zip(_AXES, (x, y), exprs):
            rough = sorted({type(f).__name__ for f in e.atoms(sp.Abs, sp.sign, sp.Heaviside, sp.DiracDelta)})
            if rough:
                raise ParameterError(f"reference expression {axis} = {brief(text)}: SymPy reads it as {brief(str(e))}, "
                                     f"which uses {', '.join(rough)}: not three times differentiable; write a "
                                     "smooth formula (sqrt(t**2) is |t|)")
        unused = sorted(set(values) - {s.name for e in exprs for s in e.free_symbols})
        if unused:
            raise ParameterError(f"reference parameter(s) {', '.join(unused)} not used by X(t) = {x!r}, Y(t) = {y!r}; "
                                 "drop them or fix the formula")
        self.x, self.y, self.params = x.strip(), y.strip(), values
        both = f"{x.strip()}; {y.strip()}"
        self.name = name or (both if len(both) <= 60 else "expr")                 # type: ignore[misc]
        self.is_constant = not any(e.has(t) for e in exprs)                         # type: ignore[misc]
        try:
            self.derivatives = tuple(zip(*(_three_derivatives(e, t) for e in exprs)))
            self.source = _module_source(self.derivatives, t, tuple(sp.Symbol(k, real=True) for k in values))
            self._func = _load(self.source)
        except (RecursionError, NotImplementedError, MemoryError) as exc:
            raise ParameterError(f"reference expression X(t) = {brief(x)}, Y(t) = {brief(y)}: its derivatives "
                                 f"cannot be generated as code ({type(exc).__name__}); simplify it") from None
        key = hashlib.sha256(self.source.encode()).hexdigest()[:12]
        Params = struct(f"expr_{key}_params", tuple(values) or ("unused",))
        self._hot = Params(*(values.values() or (0.0,)))
        self._check_at_zero(t)

    @classmethod
    def parse(cls, text: str, params: Mapping[str, float] | None = None, *, name: str | None = None
              ) -> ExpressionReference:
        """From ``"X(t); Y(t)"``, the two formulas separated by ``;``."""
        if not isinstance(text, str):
            raise ParameterError(f"a reference expression must be a string 'X(t); Y(t)' (got {type(text).__name__})")
        parts = text.split(";")
        if len(parts) != 2 or not all(p.strip() for p in parts):
            raise ParameterError(f"a reference expression is two formulas separated by ';', 'X(t); Y(t)' such as "
                                 f"'4*sin(t/2); 3*sin(t)' (got {text!r})")
        return cls(parts[0].strip(), parts[1].strip(), params, name=name)

    @property
    def expressions(self) -> tuple[Any, Any]:
        """``(X(t), Y(t))`` as SymPy expressions."""
        return self.derivatives[0]

    def hot_params(self):
        return self._hot

    @property
    def hot_eval(self):
        return self._func

    def _check_at_zero(self, t) -> None:
        """Every value finite at t = 0, evaluated in doubles; a failure names the formula and its derivative."""
        try:
            out = self.evaluate(0.0)
            if all(math.isfinite(v) for v in out):
                return
        except (ValueError, ZeroDivisionError, OverflowError):
            pass
        import sympy as sp
        symbols = [t, *(sp.Symbol(k, real=True) for k in self.params)]
        def value(e, t_value: float) -> float:
            try:
                return float(sp.lambdify(symbols, e, modules="math")(t_value, *self.params.values()))
            except (ValueError, ZeroDivisionError, OverflowError, TypeError):
                return math.nan

        for i, e in enumerate(e for order in self.derivatives for e in order):
            if not math.isfinite(value(e, 0.0)):
                axis, text = _AXES[i % 2], (self.x, self.y)[i % 2]
                order = ("value", "first derivative", "second derivative", "third derivative")[i // 2]
                where = f"{order} is not finite at t = 0 ({brief(str(e), 50)} there, in doubles)"
                if self.params and not any(math.isfinite(value(e, t1)) for t1 in (0.37, 1.0, 2.9)):
                    values = ", ".join(f"{k} = {v:g}" for k, v in self.params.items())
                    raise ParameterError(f"reference expression {axis} = {brief(text)}: its {where}, nor at t = "
                                         f"0.37, 1 or 2.9: with {values} it has no value; change the parameters "
                                         "(--reference-param) or the formula")
                raise ParameterError(f"reference expression {axis} = {brief(text)}: its {where}; shift it "
                                     "(t -> t + 1), scale it or change the formula")
        raise ParameterError(f"reference expression X(t) = {brief(self.x)}, Y(t) = {brief(self.y)} is not finite "
                             "at t = 0")

    def with_params(self, **values: float) -> ExpressionReference:
        """The same formulas with some parameter values replaced (a batch row): the derivatives and the
        generated code are shared, the new values checked at t = 0."""
        unknown = sorted(set(values) - set(self.params))
        if unknown:
            raise ParameterError(f"reference {self.name!r} has no parameter(s) {', '.join(unknown)}; it has "
                                 f"{', '.join(self.params) or 'none'}")
        import sympy as sp
        out = copy.copy(self)
        out.params = check_parameter_names({**self.params, **values})
        out._hot = type(self._hot)(**out.params) if out.params else self._hot
        out._check_at_zero(sp.Symbol("t", real=True))
        return out

    def fields(self) -> dict[str, Any]:
        """The registry's fields of this reference: ``{"expr": [X, Y], "params": {...}}`` (a study table)."""
        return {"expr": [self.x, self.y], "params": dict(self.params)}

    def _key(self) -> tuple:
        return (self.x, self.y, tuple(self.params.items()), self.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ExpressionReference) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        extra = f", params={self.params}" if self.params else ""
        return f"ExpressionReference({self.x!r}, {self.y!r}{extra})"


def _three_derivatives(expr, t) -> tuple:
    import sympy as sp
    out = [expr]
    for _ in range(3):
        out.append(sp.diff(out[-1], t))
    return tuple(out)


_HEADER = ("# generated by nhtrack.references.expression; do not edit\n"
           f"from math import {', '.join(FUNCTIONS)}, pi, e  # noqa: F401\n\n\n")


def _module_source(derivatives, t, param_symbols) -> str:
    from ..vehicles.symbolic.codegen import function_source
    flat = [e for order in derivatives for e in order]
    body = function_source("reference_expr", [("t", ()), ("p", param_symbols)], flat,
                           "(y1, y2, y1', y2', y1'', y2'', y1''', y2''') of the formula reference")
    return _HEADER + body + "\n"


def _load(source: str):
    from ..cachedir import load_generated
    return load_generated(source, "reference_expr").reference_expr


def _sympy_twins() -> dict[int, Any]:
    """SymPy's twin of each NumPy or math object a position function may use, by the object's identity: the
    functions of :data:`FUNCTIONS` as the backends name them (:func:`nhtrack.backend.namespace`), both
    modules (as a namespace of the twins under NumPy's and math's names), pi and e."""
    import sympy as sp
    from ..backend import namespace
    numpy_ns, math_ns, sympy_ns = namespace("numpy"), namespace("math"), namespace("sympy")
    extra = {"hypot": lambda a, b: sp.sqrt(a * a + b * b), "power": sp.Pow, "square": lambda a: a * a}
    by_name = {**{k: sympy_ns[k] for k in FUNCTIONS}, **{numpy_ns[k].__name__: sympy_ns[k] for k in FUNCTIONS},
               **extra, "pi": sp.pi, "e": sp.E}
    shim = types.SimpleNamespace(**by_name)
    twins: dict[int, Any] = {id(np): shim, id(math): shim}
    for k in FUNCTIONS:
        twins[id(numpy_ns[k])] = twins[id(math_ns[k])] = sympy_ns[k]
    for k, v in extra.items():
        twins[id(getattr(np, k))] = v
    twins[id(math.hypot)] = extra["hypot"]
    for constant in (math.pi, np.pi):
        twins[id(constant)] = sp.pi
    for constant in (math.e, np.e):
        twins[id(constant)] = sp.E
    return twins


def _traceable(func: types.FunctionType) -> types.FunctionType:
    """A copy of ``func`` (and of the functions it calls) whose globals and closure cells holding NumPy or
    math objects hold SymPy's twins."""
    from ..backend import bind_used
    twins = _sympy_twins()
    out = bind_used(func, {n: twins[id(v)] for n, v in func.__globals__.items() if id(v) in twins})
    if func.__closure__:
        cells = []
        for cell in func.__closure__:
            try:
                value = cell.cell_contents
            except ValueError:                       # an empty cell
                cells.append(cell)
                continue
            cells.append(types.CellType(twins.get(id(value), value)))
        out = types.FunctionType(out.__code__, out.__globals__, out.__name__, out.__defaults__, tuple(cells))
    return out


def _exact_text(expr) -> str:
    """``str(expr)`` with every float printed to 17 digits, so that it parses back to the same doubles."""
    import sympy as sp
    return str(expr.xreplace({f: sp.Float(float(f), 17) for f in expr.atoms(sp.Float)}))


def differentiate(func: Callable[[float], Any], *, name: str | None = None) -> ExpressionReference:
    """A reference from a callable ``t -> (y1, y2)`` that gives only the position: its derivatives exact.

    The callable is traced once on a SymPy symbol ``t``: the math and NumPy
    functions it names (``np.sin``, ``math.exp``, ``from math import cos``, as
    globals or from an enclosing function) are replaced by SymPy's. The result is an :class:`ExpressionReference`, so it
    runs on every path. A callable that branches on ``t`` or calls other
    library code cannot be traced; the error says what to do instead.

    >>> import numpy as np
    >>> ref = differentiate(lambda t: (4 * np.sin(t / 2), 3 * np.sin(t)))
    >>> ref.x, ref.y, ref.evaluate(0.0)[2:4]
    ('4*sin(t/2)', '3*sin(t)', (2.0, 3.0))
    """
    import sympy as sp
    label = name or getattr(func, "__name__", "callable").strip("<>")
    if not callable(func):
        raise ParameterError(f"differentiate needs a callable t -> (y1, y2) (got {type(func).__name__})")
    traced = _traceable(func) if isinstance(func, types.FunctionType) else func
    t = sp.Symbol("t", real=True)
    how = ("write it with the functions of math or numpy (np.sin, math.exp), without branches on t; or give "
           "it as formulas (ExpressionReference('4*sin(t/2)', '3*sin(t)'), --reference-expr); or return "
           "(y, y', y'', y''') yourself")
    try:
        out = traced(t)
    except Exception as exc:
        raise ParameterError(f"reference {label!r} cannot be differentiated symbolically: on a SymPy symbol t it "
                             f"raised {type(exc).__name__}: {' '.join(str(exc).split())[:200]}; {how}") from None
    try:
        y1, y2 = (sp.sympify(v) for v in out)
    except (TypeError, ValueError, sp.SympifyError):
        y1 = y2 = None
    if not all(isinstance(v, sp.Expr) for v in (y1, y2)) or {s.name for s in (y1.free_symbols | y2.free_symbols)} - {"t"}:
        given = len(out) if isinstance(out, (tuple, list)) else None
        if given == 4:
            raise ParameterError(f"reference {label!r} gives four values, as y and its three derivatives are "
                                 "given: use it as it is (CallableReference, or --reference without "
                                 "--differentiate); differentiate takes a callable t -> (y1, y2)")
        raise ParameterError(f"reference {label!r} must give two numbers y1(t), y2(t) (got {brief(str(out))}); "
                             f"{how}")
    try:
        return ExpressionReference(_exact_text(y1), _exact_text(y2), name=label)
    except ParameterError as exc:
        raise ParameterError(f"reference {label!r} traced to ({brief(str(y1), 40)}, {brief(str(y2), 40)}), which "
                             f"nhtrack cannot differentiate three times: {exc}") from None
