"""Ocean currents that vary in time and space: a loop component, on every path.

A current ``c(t, x, y)`` is irrotational in the sense the plants assume: it
moves the inertial position, ``q' = R(q3) eta + c``, and the plant's velocity
states stay relative to the water (:func:`nhtrack.loop.hot.loop_current`). It
is one of

* a constant, ``PlantOptions(current=(cx, cy))`` (the loop options' own
  ``current_x``, ``current_y``; no component);
* :class:`ExpressionCurrent`: two formulas in ``t`` with named parameters,
  ``--current-expr 'CX(t); CY(t)'`` (the parser of ``--reference-expr``), as
  generated hot code;
* :class:`FunctionCurrent`: a hot function ``f(t, x, y, p) -> (cx, cy)`` of
  the user's (plain Python over floats, as numba compiles it), through the
  Python API; on the SciPy path and the engine (the DAE path refuses it).

``PlantOptions(current=ExpressionCurrent(...))`` puts one in the loop; the
options' constant ``current_x, current_y`` are then 0 and a study may still
add to them. Every form runs on the SciPy path and the compiled engine (single
runs and batches, the parameters per run); constants and formulas on the DAE
path too (rebound to CasADi). The contract is :class:`nhtrack.protocols.Current`.

Examples
--------
>>> cur = ExpressionCurrent.parse("0.1*sin(w*t); 0.05", {"w": 0.1})
>>> cur.evaluate(0.0, 0.0, 0.0), cur.max_rate
((0.0, 0.05), 0.01)
>>> ExpressionCurrent.parse("abs(t); 0")
Traceback (most recent call last):
...
nhtrack.errors.ParameterError: current expression CX(t) = 'abs(t)': unknown function 'abs'; the functions are sin, cos, tan, asin, acos, atan, atan2, sinh, cosh, tanh, exp, log, sqrt
"""
from __future__ import annotations

import copy
import hashlib
import math
import types
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..references.expression import brief
from ..structs import struct

__all__ = ["ExpressionCurrent", "FunctionCurrent", "StillWater", "NO_CURRENT", "still_water"]

_AXES = ("CX(t)", "CY(t)")
#: the fastest current a current object may give at the start [m/s] (ocean currents stay below 3 m/s): a
#: parameter that makes it 1e300 m/s is a mistake, refused before a run spends its step budget on it
MAX_START_SPEED = 100.0
#: ... and the fastest change of a formula current at the start [m/s^2]
MAX_START_RATE = 100.0
#: how far in t the rate bound is sampled [s], and on how many points (``max_rate``, a documentation aid)
_RATE_SPAN, _RATE_POINTS = 120.0, 2401

NoCurrentParams = struct("NoCurrentParams", ("unused",))



def still_water(t, x, y, p):
    """The varying part of the current when there is none (the options' constant is added by the loop)."""
    return 0.0 * t, 0.0 * t


class _CurrentBase:
    """What the current classes share: evaluation, the rate bound, equality by content."""

    name: str
    compilable: ClassVar[bool] = True

    def hot_params(self) -> Any:
        return self._hot

    @property
    def hot_eval(self) -> Callable[..., tuple]:
        return self._func

    def evaluate(self, t: float, x: float = 0.0, y: float = 0.0) -> tuple[float, float]:
        """``(cx, cy)`` [m/s] at time ``t`` and position ``(x, y)``."""
        cx, cy = self._func(float(t), float(x), float(y), self._hot)
        return float(cx), float(cy)

    @property
    def max_rate(self) -> float:
        """The largest ``|dc/dt|`` [m/s^2] at the origin over t in [0, 120] s, by central differences on a
        0.05 s grid (what the docs' "varying at up to ... m/s^2" quote; rounded to 9 digits)."""
        ts = np.linspace(0.0, _RATE_SPAN, _RATE_POINTS)
        h = 1e-4
        rate = 0.0
        for t in ts.tolist():
            a, b = self.evaluate(t + h), self.evaluate(max(t - h, 0.0))
            dt = t + h - max(t - h, 0.0)
            rate = max(rate, math.hypot(a[0] - b[0], a[1] - b[1]) / float(dt))
        return round(rate, 9)

    def _check_start(self) -> None:
        where = "at t = 0 at the origin (x, y) = (0, 0)"
        try:
            out = self.evaluate(0.0)
        except (ValueError, ZeroDivisionError, OverflowError, TypeError) as exc:
            raise ParameterError(f"current {brief(self.name)} has no finite value {where} ({exc}); shift it "
                                 "(t -> t + 1) or change the formula or its parameters") from None
        if not all(math.isfinite(v) for v in out):
            raise ParameterError(f"current {brief(self.name)} is not finite {where} (got {out}); change the "
                                 "formula or its parameters")
        if math.hypot(*out) > MAX_START_SPEED:
            raise ParameterError(f"current {brief(self.name)} is {math.hypot(*out):.3g} m/s {where}, more than "
                                 f"{MAX_START_SPEED:g} m/s (ocean currents stay below 3 m/s); check its parameters")


class ExpressionCurrent(_CurrentBase):
    """A current ``(CX(t), CY(t))`` [m/s] given as two formulas in ``t`` (every path).

    Parameters
    ----------
    cx, cy : str
        Formulas in ``t`` and the names of ``params``
        (:func:`nhtrack.references.expression.parse_formula`: numbers, ``t``,
        ``+ - * / **`` and smooth functions), e.g. ``"0.1*sin(0.1*t)"``.
    params : mapping of str to float
        Values of the other names; each may vary per run (``current.NAME`` in a study).
    name : str

    The formulas must be smooth (no ``Abs``, ``sign`` or steps, which the
    adaptive steppers would meet as a kink) and finite, with their first
    derivative, at ``t = 0``.
    """

    def __init__(self, cx: str, cy: str, params: Mapping[str, float] | None = None, *,
                 name: str | None = None, flag: str = "--current-param") -> None:
        import sympy as sp
        from ..references.expression import check_parameter_names, parse_formula
        if params is not None and not isinstance(params, Mapping):
            raise ParameterError(f"current params must be a mapping of names to numbers (got {type(params).__name__})")
        values = check_parameter_names(dict(params or {}), "current", "ExpressionCurrent")
        texts = (cx, cy)
        exprs = tuple(parse_formula(text, values, f"{axis} = {brief(text)}" if isinstance(text, str) else axis,
                                    kind="current", flag=flag)
                      for axis, text in zip(_AXES, texts))
        t = sp.Symbol("t", real=True)
        for axis, text, e in zip(_AXES, texts, exprs):
            rough = sorted({type(f).__name__ for f in e.atoms(sp.Abs, sp.sign, sp.Heaviside, sp.DiracDelta)})
            if rough:
                raise ParameterError(f"current expression {axis} = {brief(text)}: SymPy reads it as "
                                     f"{brief(str(e))}, which uses {', '.join(rough)}: not smooth; write a smooth "
                                     "formula (sqrt(t**2) is |t|)")
        unused = sorted(set(values) - {s.name for e in exprs for s in e.free_symbols})
        if unused:
            raise ParameterError(f"current parameter(s) {', '.join(unused)} not used by CX(t) = {brief(cx)}, "
                                 f"CY(t) = {brief(cy)}; drop them or fix the formula")
        self.cx, self.cy, self.params = cx.strip(), cy.strip(), values
        both = f"{self.cx}; {self.cy}"
        self.name = name or (both if len(both) <= 60 else "current_expr")
        self.expressions = exprs
        self.source = _source(exprs, t, tuple(sp.Symbol(k, real=True) for k in values))
        from ..cachedir import load_generated
        self._func = load_generated(self.source, "current_expr").current_expr
        key = hashlib.sha256(self.source.encode()).hexdigest()[:12]
        self._hot = struct(f"current_{key}_params", tuple(values) or ("unused",))(*(values.values() or (0.0,)))
        self._check_start()
        self._check_rate(t)

    @classmethod
    def parse(cls, text: str, params: Mapping[str, float] | None = None, *, name: str | None = None,
              flag: str = "--current-param") -> ExpressionCurrent:
        """From ``"CX(t); CY(t)"``, the two formulas separated by ``;``."""
        parts = text.split(";") if isinstance(text, str) else ()
        if len(parts) != 2 or not all(p.strip() for p in parts):
            got = brief(text) if isinstance(text, str) else repr(text)
            raise ParameterError(f"a current expression is two formulas separated by ';', 'CX(t); CY(t)' such as "
                                 f"'0.1*sin(0.1*t); 0.05' (got {got})")
        return cls(parts[0].strip(), parts[1].strip(), params, name=name, flag=flag)

    def _check_rate(self, t) -> None:
        """The first derivative is finite at t = 0 too (the current's rate enters the observers)."""
        import sympy as sp
        symbols = [t, *(sp.Symbol(k, real=True) for k in self.params)]
        for axis, text, e in zip(_AXES, (self.cx, self.cy), self.expressions):
            try:
                value = float(sp.lambdify(symbols, sp.diff(e, t), modules="math")(0.0, *self.params.values()))
            except (ValueError, ZeroDivisionError, OverflowError, TypeError):
                value = math.nan
            if not math.isfinite(value):
                raise ParameterError(f"current expression {axis} = {brief(text)}: its rate is not finite at t = 0; "
                                     "shift it (t -> t + 1) or change the formula")
            if abs(value) > MAX_START_RATE:
                raise ParameterError(f"current expression {axis} = {brief(text)}: its rate is {value:.3g} m/s^2 at "
                                     f"t = 0, more than {MAX_START_RATE:g} m/s^2 (a current changes over minutes); "
                                     "check its parameters")

    def with_params(self, **values: float) -> ExpressionCurrent:
        """The same formulas with some parameter values replaced (a study's run); the code is shared."""
        from ..references.expression import check_parameter_names
        unknown = sorted(set(values) - set(self.params))
        if unknown:
            raise ParameterError(f"current {self.name!r} has no parameter(s) {', '.join(unknown)}; it has "
                                 f"{', '.join(self.params) or 'none'}")
        out = copy.copy(self)
        out.params = check_parameter_names({**self.params, **values}, "current", "ExpressionCurrent")
        out._hot = type(self._hot)(**out.params) if out.params else self._hot
        out._check_start()
        import sympy as sp
        out._check_rate(sp.Symbol("t", real=True))
        return out

    def _key(self) -> tuple:
        return (self.cx, self.cy, tuple(self.params.items()), self.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ExpressionCurrent) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        extra = f", params={self.params}" if self.params else ""
        return f"ExpressionCurrent({self.cx!r}, {self.cy!r}{extra})"


def _source(exprs, t, param_symbols) -> str:
    from ..vehicles.symbolic.codegen import function_source
    from ..references.expression import FUNCTIONS
    body = function_source("current_expr", [("t", ()), ("x", ()), ("y", ()), ("p", param_symbols)], list(exprs),
                           "(cx, cy) of the formula current [m/s]")
    header = ("# generated by nhtrack.loop.currents; do not edit\n"
              f"from math import {', '.join(FUNCTIONS)}, pi, e  # noqa: F401\n\n\n")
    return header + body + "\n"


class FunctionCurrent(_CurrentBase):
    """A current given as a hot function ``f(t, x, y, p) -> (cx, cy)`` [m/s] of time and position.

    Parameters
    ----------
    func : function
        Plain Python over floats (``math`` functions, ``p.NAME`` for the
        parameters), as numba compiles it; a ``numba.njit`` function is
        accepted too. It must be smooth in ``t``, ``x`` and ``y``.
    params : mapping of str to float
        Its parameters, read as ``p.NAME``; each may vary per run.
    name : str

    Examples
    --------
    >>> from math import exp
    >>> def jet(t, x, y, p):                      # a cross jet, strongest on the line y = 0
    ...     return 0.0, p.c * exp(-(y / p.w) ** 2)
    >>> FunctionCurrent(jet, {"c": 0.3, "w": 4.0}).evaluate(0.0, 1.0, 0.0)
    (0.0, 0.3)
    """

    #: the DAE path rebinds a current's math to CasADi symbols; a user's function may branch or call what
    #: CasADi cannot trace, so it runs on the SciPy path and the engine only
    rebinds: ClassVar[bool] = False

    def __init__(self, func: Callable[..., Any], params: Mapping[str, float] | None = None, *,
                 name: str | None = None) -> None:
        py = getattr(func, "py_func", func)
        if not isinstance(py, types.FunctionType):
            raise ParameterError(f"FunctionCurrent needs a Python function f(t, x, y, p) (got {type(func).__name__})")
        if py.__code__.co_argcount != 4:
            raise ParameterError(f"FunctionCurrent's function {py.__name__} must take (t, x, y, p) (it takes "
                                 f"{py.__code__.co_argcount} arguments)")
        from ..references.expression import check_parameter_names
        if params is not None and not isinstance(params, Mapping):
            raise ParameterError(f"FunctionCurrent params must be a mapping of names to numbers such as "
                                 f"{{'c': 0.3}} (got {type(params).__name__})")
        if name is not None and not isinstance(name, str):
            raise ParameterError(f"FunctionCurrent name must be a string (got {type(name).__name__})")
        self.params = check_parameter_names(dict(params or {}), "current", "FunctionCurrent")
        self._func = py
        tag = "".join(ch if ch.isalnum() else "_" for ch in py.__name__)          # a lambda's name is '<lambda>'
        self._hot = struct(f"{tag}_current_params", tuple(self.params) or ("unused",))(
            *(self.params.values() or (0.0,)))
        self.name = name or py.__name__
        how = "it returns (cx, cy) and reads its parameters as p.NAME"
        try:
            out = py(0.0, 0.0, 0.0, self._hot)
        except Exception as exc:                 # a user's function may raise anything: one line, not a traceback
            raise ParameterError(f"current {self.name!r} fails at t = 0 at (x, y) = (0, 0): {type(exc).__name__}: "
                                 f"{exc}; {how}") from None
        if not (isinstance(out, (tuple, list)) and len(out) == 2):
            raise ParameterError(f"current {self.name!r} must return two numbers (cx, cy) (got {out!r}); {how}")
        self._check_start()

    def with_params(self, **values: float) -> FunctionCurrent:
        unknown = sorted(set(values) - set(self.params))
        if unknown:
            raise ParameterError(f"current {self.name!r} has no parameter(s) {', '.join(unknown)}; it has "
                                 f"{', '.join(self.params) or 'none'}")
        return FunctionCurrent(self._func, {**self.params, **values}, name=self.name)

    def _key(self) -> tuple:
        return (self._func, tuple(self.params.items()), self.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FunctionCurrent) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        return f"FunctionCurrent({self._func.__name__}, {self.params})"


class StillWater(_CurrentBase):
    """No varying current: the loop's component when the options give a constant one (or none)."""

    name = "still"
    params: dict[str, float] = {}
    _func = staticmethod(still_water)
    _hot = NoCurrentParams(0.0)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, StillWater)

    def __hash__(self) -> int:
        return hash(StillWater)

    def __repr__(self) -> str:
        return "StillWater()"


#: the loop's varying current when the options give a constant one (or none)
NO_CURRENT = StillWater()
