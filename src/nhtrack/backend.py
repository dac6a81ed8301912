"""One source of hot math, evaluated on floats, NumPy, SymPy, CasADi, or compiled by numba.

The hot functions of nhtrack (the vehicles' models, the laws, the references,
the closed loop, the stepper) are plain Python over floats that call only the
module-level names ``sin``, ``cos``, ``sqrt``, ``atan2`` (...) and other hot
functions. Three operations make copies of such a function, never a second
source:

* :func:`bind` fills the names a generic function leaves open (``plant_rhs``,
  ``controller_law``, ...) with a composition's components;
* :func:`rebind` points the math names at NumPy, SymPy or CasADi, recursively
  through the callees, so the same code runs on arrays or symbols;
* :func:`jit` compiles with numba, recursively: every callee is compiled and
  inlined at the numba-IR level (one LLVM function per kernel).

The compiled code is cached on disk by numba under a name that carries
:func:`digest`, a hash of everything that is compiled: the code of the
function and of every function it reaches, and every constant it reads. An
edit to any of them gives a new name, so stale machine code is never run.

Examples
--------
>>> import sympy as sp
>>> from nhtrack.vehicles.auv.model import thrust_allocation
>>> a, b = sp.symbols("a b", positive=True)
>>> rebind(thrust_allocation, "sympy")(a, b)[0]
sqrt(a**2 + b**2)
>>> def twice(x):
...     return 2.0 * inner(x)
>>> bind(twice, inner=abs)(-3.0)
6.0
"""
from __future__ import annotations

import hashlib
import math
import os
import types
import weakref
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .errors import ParameterError

__all__ = ["bind", "bind_used", "rebind", "namespace", "BACKENDS", "MATH_NAMES", "jit", "digest", "FASTMATH", "fmax",
           "sinc", "dsinc"]

MATH_NAMES = ("sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "sqrt", "hypot", "atan2", "exp",
              "log", "floor", "isfinite", "fabs", "copysign", "fmax", "sinc", "dsinc")

#: modules whose functions are library code, never copied or compiled as hot math
_LIBRARY = ("numpy", "scipy", "numba", "math", "builtins", "sympy", "casadi", "typing", "functools")


def fmax(a, b):
    """The larger of two floats (hot math: a branch on floats, ``fmax`` on the symbolic backends)."""
    return a if a > b else b


def sinc(x):
    """``sin(x) / x``, 1 at 0 (hot math; the symbolic backends give their own)."""
    if fabs(x) < 1e-8:
        return 1.0 - x * x / 6.0
    return sin(x) / x


def dsinc(x):
    """The derivative of :func:`sinc`, ``(x cos x - sin x) / x^2``; its Taylor series below 0.01, where the
    difference cancels (relative error below 1e-11 either side)."""
    if fabs(x) < 1e-2:
        x2 = x * x
        return x * (-1.0 / 3.0 + x2 * (1.0 / 30.0 - x2 / 840.0))
    return (x * cos(x) - sin(x)) / (x * x)


fabs, sin, cos = math.fabs, math.sin, math.cos


def _math() -> dict[str, Any]:
    own = {"fmax": fmax, "sinc": sinc, "dsinc": dsinc}
    return {k: own[k] if k in own else getattr(math, k) for k in MATH_NAMES}


def _numpy() -> dict[str, Any]:
    return {"sin": np.sin, "cos": np.cos, "tan": np.tan, "asin": np.arcsin, "acos": np.arccos, "atan": np.arctan,
            "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh, "sqrt": np.sqrt, "hypot": np.hypot, "atan2": np.arctan2,
            "exp": np.exp, "log": np.log, "floor": np.floor, "isfinite": np.isfinite, "fabs": np.abs,
            "copysign": np.copysign, "fmax": np.maximum, "sinc": lambda x: np.sinc(np.asarray(x) / np.pi),
            "dsinc": np.vectorize(dsinc)}


def _symbolic(mod: Any, **own: Any) -> dict[str, Any]:
    """sympy and casadi: the same names; a symbol is always finite, hypot is the plain root."""
    return {"sin": mod.sin, "cos": mod.cos, "tan": mod.tan, "asin": mod.asin, "acos": mod.acos, "atan": mod.atan,
            "sinh": mod.sinh, "cosh": mod.cosh, "tanh": mod.tanh, "sqrt": mod.sqrt,
            "hypot": lambda a, b: mod.sqrt(a * a + b * b), "atan2": mod.atan2,
            "exp": mod.exp, "log": mod.log, "floor": mod.floor, "isfinite": lambda x: True, **own}


def _sympy() -> dict[str, Any]:
    import sympy
    x = sympy.Symbol("x")
    return _symbolic(sympy, fabs=sympy.Abs, copysign=lambda a, b: sympy.Abs(a) * sympy.sign(b), fmax=sympy.Max,
                     sinc=sympy.sinc, dsinc=sympy.Lambda(x, sympy.diff(sympy.sinc(x), x)))


def _casadi() -> dict[str, Any]:
    import casadi
    return _symbolic(casadi, fabs=casadi.fabs, copysign=casadi.copysign, fmax=casadi.fmax,
                     sinc=lambda x: casadi.if_else(casadi.fabs(x) < 1e-8, 1 - x * x / 6, casadi.sin(x) / x),
                     dsinc=lambda x: casadi.if_else(casadi.fabs(x) < 1e-2,
                                                    x * (-1.0 / 3 + x * x * (1.0 / 30 - x * x / 840)),
                                                    (x * casadi.cos(x) - casadi.sin(x)) / (x * x)))


#: the backends :func:`rebind` knows, by name
BACKENDS: dict[str, Callable[[], dict[str, Any]]] = {"math": _math, "numpy": _numpy, "sympy": _sympy,
                                                     "casadi": _casadi}


def namespace(name: str) -> dict[str, Any]:
    """The math functions of backend ``name``: math, numpy, sympy or casadi."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; choose {', '.join(BACKENDS)}")
    return BACKENDS[name]()


def _is_hot(obj: Any) -> bool:
    """A plain Python function of nhtrack or of a user (not library code): it is copied with its caller."""
    if not isinstance(obj, types.FunctionType):
        return False
    mod = obj.__module__ or ""
    return mod.split(".", 1)[0] not in _LIBRARY


def _copy(func: types.FunctionType, extra: Mapping[str, Any], callee: Callable[[Any], Any]) -> types.FunctionType:
    """A copy of ``func`` whose globals get ``extra`` and ``callee(f)`` for each hot function it names."""
    g = dict(func.__globals__)
    g.update(extra)
    for name in _names(func.__code__):
        obj = g.get(name)
        if _is_hot(obj):
            g[name] = callee(obj)
        elif hasattr(obj, "py_func") and _is_hot(getattr(obj, "py_func")):   # a user's numba dispatcher
            g[name] = callee(obj.py_func)
    new = types.FunctionType(func.__code__, g, func.__name__, func.__defaults__, func.__closure__)
    new.__qualname__, new.__doc__, new.__module__ = func.__qualname__, func.__doc__, func.__module__
    new.__dict__.update(func.__dict__)
    return new


def _names(code: types.CodeType) -> set[str]:
    """Global names used by a code object and the code objects nested in it (comprehensions)."""
    out = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out |= _names(c)
    return out


def _uses(func: types.FunctionType, names: frozenset, memo: dict[int, set]) -> set:
    """The ``names`` that ``func`` or any hot function it reaches reads as globals."""
    if id(func) in memo:
        return memo[id(func)]
    memo[id(func)] = set()
    code_names = _names(func.__code__)
    out = code_names & names
    for n in code_names - names:
        obj = func.__globals__.get(n)
        if _is_hot(obj):
            out |= _uses(obj, names, memo)
    memo[id(func)] = out
    return out


def bind(func: Callable[..., Any], **names: Any) -> types.FunctionType:
    """A copy of ``func`` whose global ``names`` are the given objects (a composition's components).

    Binding is deep: every hot function ``func`` reaches that reads one of the
    names is copied with it bound too, so a generic kernel and its helpers are
    bound at once. The copy is plain Python: it runs as it is (the SciPy path),
    and :func:`rebind` and :func:`jit` follow it into the bound functions.
    Names nothing reads are an error.
    """
    if not isinstance(func, types.FunctionType):
        raise TypeError(f"bind needs a plain Python function (got {type(func).__name__})")
    keys = frozenset(names)
    uses: dict[int, set] = {}
    missing = keys - _uses(func, keys, uses)
    if missing:
        raise ValueError(f"{func.__qualname__} does not use the name(s) {sorted(missing)}")
    copies: dict[int, types.FunctionType] = {}

    def rec(f: types.FunctionType) -> types.FunctionType:
        if id(f) in copies:
            return copies[id(f)]
        used = _uses(f, keys, uses)
        if not used:
            return f
        direct = _names(f.__code__)
        new = _copy(f, {k: names[k] for k in direct & keys}, lambda callee: callee)
        copies[id(f)] = new
        for n in direct - keys:
            obj = new.__globals__.get(n)
            if _is_hot(obj):
                new.__globals__[n] = rec(obj)
        return new

    out = rec(func)
    out.__nhtrack_bound__ = dict(names)  # type: ignore[attr-defined]
    return out


def bind_used(func: Callable[..., Any], names: Mapping[str, Any]) -> types.FunctionType:
    """:func:`bind` with those of ``names`` that ``func`` (or what it reaches) reads; the others are ignored."""
    keys = frozenset(names)
    used = _uses(func, keys, {})
    return bind(func, **{k: names[k] for k in used}) if used else func


_REBOUND: dict[tuple[str, str], Any] = {}


def rebind(func: Callable[..., Any], backend: str | Mapping[str, Any]) -> Callable[..., Any]:
    """Return ``func`` with its math names (and those of every hot callee) pointed at ``backend``."""
    ns = namespace(backend) if isinstance(backend, str) else dict(backend)
    key = (digest(func), backend if isinstance(backend, str) else str(sorted(ns)))
    if key in _REBOUND:
        return _REBOUND[key]
    new = _copy(func, ns, lambda callee: rebind(callee, backend))
    _REBOUND[key] = new
    return new


# -- the digest of what is compiled ----------------------------------------------------------------------
_DIGESTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _value_token(obj: Any, seen: dict[int, str]) -> str:
    """A stable token for a global a hot function reads (a constant is compiled in, so it is hashed)."""
    if _is_hot(obj):
        return _digest(obj, seen)
    if hasattr(obj, "py_func") and _is_hot(obj.py_func):
        return "dispatcher:" + _digest(obj.py_func, seen)
    if isinstance(obj, np.ndarray):
        return f"array:{obj.dtype.str}:{obj.shape}:{hashlib.sha1(np.ascontiguousarray(obj).tobytes()).hexdigest()}"
    if isinstance(obj, (bool, int, float, complex, str, bytes, type(None))):
        return f"{type(obj).__name__}:{obj!r}"
    if isinstance(obj, tuple):
        return "(" + ",".join(_value_token(v, seen) for v in obj) + ")"
    if isinstance(obj, types.ModuleType):
        return f"module:{obj.__name__}"
    if isinstance(obj, type):
        fields = getattr(obj, "_fields", ())
        dt = getattr(obj, "dtype", None)
        return f"type:{obj.__module__}.{obj.__qualname__}:{fields}:{dt}"
    if callable(obj):                                     # builtins, ufuncs, library functions
        return f"callable:{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', repr(obj))}"
    return f"object:{type(obj).__qualname__}"


def _code_token(code: types.CodeType, seen: dict[int, str]) -> str:
    consts = []
    for c in code.co_consts:
        consts.append(_code_token(c, seen) if isinstance(c, types.CodeType) else repr(c))
    return f"{code.co_code.hex()}|{code.co_names}|{code.co_varnames}|{code.co_argcount}|{consts}"


def _digest(func: types.FunctionType, seen: dict[int, str]) -> str:
    if id(func) in seen:
        return seen[id(func)] or f"recursive:{func.__qualname__}"
    cached = _DIGESTS.get(func)
    if cached is not None:
        return cached
    seen[id(func)] = ""
    h = hashlib.sha1(_code_token(func.__code__, seen).encode())
    h.update(f"{func.__module__}.{func.__qualname__}{func.__defaults__!r}".encode())
    for name in sorted(_names(func.__code__)):
        if name in func.__globals__:
            h.update(f"{name}={_value_token(func.__globals__[name], seen)};".encode())
    out = h.hexdigest()[:16]
    seen[id(func)] = out
    _DIGESTS[func] = out
    return out


def digest(func: Callable[..., Any]) -> str:
    """Hash of everything compiling ``func`` compiles: its code, its callees' code, the constants read."""
    if hasattr(func, "py_func"):
        func = func.py_func
    return _digest(func, {})


# -- numba ----------------------------------------------------------------------------------------
#: LLVM fast-math flags of the compiled code: none, IEEE arithmetic. Fast-math
#: took 7-9 % off the kernel (contract + arcp + nsz: 139 -> 127 us on the default
#: circle) but cost determinism: with "contract" and "nsz" together (and with
#: the four flags 0.1 used), a batch *loaded from numba's cache* was not bitwise
#: its single run, nor the batch compiled fresh (tests/test_cache.py checks it
#: across processes), and a loop with inactive lag/noise/limits code differed
#: from the ideal loop by ~3e-14. IEEE gives the same bits on every path.
FASTMATH: set[str] = set()

_JIT: dict[tuple[str, bool, bool], Any] = {}


def jit(func: Callable[..., Any], parallel: bool = False, inline: bool = False) -> Any:
    """numba-compile a hot function and, recursively, every hot function it calls.

    Callees are inlined at the numba-IR level, except those marked
    ``f.inline = False`` (the closed loop's functions, called from many places
    in the stepper: compiled once, called).

    Compiled with ``error_model="numpy"`` (1/0 gives inf, which the engine
    reports as a status) and ``cache=True`` under a name carrying
    :func:`digest`, so a second process loads the machine code and an edited
    source is recompiled.
    """
    d = digest(func)
    key = (d, parallel, inline)
    if key in _JIT:
        return _JIT[key]
    import numba
    new = _copy(func, {}, lambda callee: jit(callee, inline=getattr(callee, "inline", True)))
    flags = "".join(sorted(FASTMATH)) or "ieee"
    new.__qualname__ = f"{func.__qualname__}_{d}_{flags}"
    # a function typed at a prompt or given to `python -c` has no file to cache beside: compile it afresh
    cache = os.path.isfile(func.__code__.co_filename)
    out = numba.njit(cache=cache, error_model="numpy", parallel=parallel, fastmath=set(FASTMATH) or False,
                     inline="always" if inline else "never")(new)
    _JIT[key] = out
    return out


def require_casadi(what: str = "the DAE path"):
    """Import CasADi or fail with the install hint, naming ``what`` needs it."""
    try:
        import casadi
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise ParameterError(f"{what} needs CasADi: pip install 'nhtrack[dae]'") from None
    return casadi
