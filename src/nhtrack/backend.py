"""Evaluate the one source of hot math on other number types.

The hot math (``nhtrack.model.auv``, ``nhtrack.control.geometric``) is written
as plain Python over floats, calling only the module-level names ``sin``,
``cos``, ``sqrt`` and ``atan2``. :func:`rebind` returns a copy of such a
function whose globals point those names at another namespace, recursively for
the nhtrack functions it calls. The same code then runs on NumPy arrays
(element-wise), SymPy symbols or CasADi expressions, and numba compiles the
original. No second copy of the model exists.

Examples
--------
>>> import sympy as sp
>>> from nhtrack.model.auv import thrust_allocation
>>> a, b = sp.symbols("a b", positive=True)
>>> rebind(thrust_allocation, "sympy")(a, b)[0]
sqrt(a**2 + b**2)
"""
from __future__ import annotations

import math
import types
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["rebind", "namespace", "MATH_NAMES", "jit"]

MATH_NAMES = ("sin", "cos", "tan", "sqrt", "atan2", "exp", "log")


def namespace(name: str) -> dict[str, Any]:
    """The math functions of backend ``name``: math, numpy, sympy or casadi."""
    if name == "math":
        mod: Any = math
    elif name == "numpy":
        import numpy as mod  # type: ignore[no-redef]
        return {"sin": mod.sin, "cos": mod.cos, "tan": mod.tan, "sqrt": mod.sqrt, "atan2": mod.arctan2,
                "exp": mod.exp, "log": mod.log}
    elif name == "sympy":
        import sympy as mod  # type: ignore[no-redef]
    elif name == "casadi":
        import casadi as mod  # type: ignore[no-redef]
    else:
        raise ValueError(f"unknown backend {name!r}; choose math, numpy, sympy or casadi")
    return {k: getattr(mod, k) for k in MATH_NAMES}


_CACHE: dict[tuple[int, str], Callable[..., Any]] = {}


def rebind(func: Callable[..., Any], backend: str | Mapping[str, Any]) -> Callable[..., Any]:
    """Return ``func`` with its math names (and its nhtrack callees) rebound."""
    key_name = backend if isinstance(backend, str) else str(id(backend))
    key = (id(func), key_name)
    if key in _CACHE:
        return _CACHE[key]
    ns = namespace(backend) if isinstance(backend, str) else dict(backend)
    new = _copy_with_globals(func, ns, lambda callee: rebind(callee, backend))
    new.__doc__ = func.__doc__
    _CACHE[key] = new
    return new


def _copy_with_globals(func: Callable[..., Any], extra: Mapping[str, Any],
                       callee: Callable[[Callable[..., Any]], Any]) -> types.FunctionType:
    """A copy of ``func`` whose globals get ``extra`` and ``callee(f)`` for each nhtrack function it calls."""
    g = dict(func.__globals__)
    g.update(extra)
    for name in func.__code__.co_names:
        obj = func.__globals__.get(name)
        if isinstance(obj, types.FunctionType) and obj.__module__.startswith("nhtrack"):
            g[name] = callee(obj)
    return types.FunctionType(func.__code__, g, func.__name__, func.__defaults__, func.__closure__)


_JIT: dict[tuple[int, bool, bool], Any] = {}
_DIGEST: list[str] = []


def source_digest() -> str:
    """Hash of nhtrack's hot-math sources.

    numba's cache tracks only the file of the function it compiles, not the
    files of its callees. Every function compiled by :func:`jit` carries this
    digest in its qualified name, so editing any hot source recompiles all.
    """
    if not _DIGEST:
        import hashlib
        from pathlib import Path
        root = Path(__file__).resolve().parent
        h = hashlib.sha1()
        for rel in ("backend.py", "model/auv.py", "control/geometric.py", "control/references.py",
                    "sim/engine.py", "sim/noise.py", "params.py"):
            f = root / rel
            if f.exists():
                h.update(f.read_bytes())
        _DIGEST.append(h.hexdigest()[:12])
    return _DIGEST[0]


#: LLVM fast-math flags of the compiled code: fused multiply-add, reciprocals and
#: reassociation, but *not* nnan/ninf, so the engines still see non-finite values.
FASTMATH = {"contract", "arcp", "reassoc", "nsz"}

_HOT_MODULES = ("nhtrack.model.auv", "nhtrack.control.geometric", "nhtrack.control.references",
                "nhtrack.control.terminal", "nhtrack.sim.noise")


def _inlinable(f: Callable[..., Any]) -> bool:
    """Hot math and the helpers a module lists in ``INLINE`` are inlined; kernels are not."""
    import sys
    mod = sys.modules.get(f.__module__)
    return f.__module__ in _HOT_MODULES or f.__name__ in getattr(mod, "INLINE", ())


def jit(func: Callable[..., Any], parallel: bool = False, inline: bool = False) -> Any:
    """numba-compile a hot function and, recursively, the nhtrack functions it calls.

    The callees are replaced in a copy of the globals by their compiled
    versions, inlined at numba-IR level (``inline="always"``: one LLVM function
    per kernel, no per-call reference counting of array views), so the source
    stays plain Python. Compiled with
    ``error_model="numpy"`` (1/0 gives inf, which the engines report as a
    status) and ``cache=True`` (a second process loads the machine code).
    """
    key = (id(func), parallel, inline)
    if key in _JIT:
        return _JIT[key]
    import numba
    new = _copy_with_globals(func, {}, lambda callee: jit(callee, inline=_inlinable(callee)))
    new.__module__ = func.__module__
    new.__qualname__ = f"{func.__qualname__}_{source_digest()}"
    out = numba.njit(cache=True, error_model="numpy", parallel=parallel, fastmath=FASTMATH,
                     inline="always" if inline else "never")(new)
    _JIT[key] = out
    return out
