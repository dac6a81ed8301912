"""References a user writes: a compiled formula of their own, or any Python callable (SciPy path).

* :class:`NumbaReference` wraps a hot function ``f(t, p) -> 8 floats`` written
  like the built-in families (plain Python that numba can compile), with named
  parameters: it runs on every path, the compiled engine and batches included.
* :class:`CallableReference` wraps any Python callable ``t -> (y, y', y'', y''')``;
  every value is checked. It runs on the SciPy path only. A callable that
  gives only ``y`` gets its derivatives exactly from
  :func:`nhtrack.references.expression.differentiate`, and then runs on every path.

Examples
--------
>>> from math import sin, cos
>>> def wave(t, p):
...     return t, p.a * sin(t), 1.0, p.a * cos(t), 0.0, -p.a * sin(t), 0.0, -p.a * cos(t)
>>> ref = NumbaReference(wave, {"a": 2.0})
>>> ref.evaluate(0.0)[:4]
(0.0, 0.0, 1.0, 2.0)
>>> CallableReference(lambda t: ((t, 0), (1, 0), (0, 0), (0, 0))).evaluate(2.0)[:3]
(2.0, 0.0, 1.0)
"""
from __future__ import annotations

import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..backend import bind
from ..errors import InvalidReferenceError, ParameterError
from ..protocols import Reference as ReferenceProtocol, check
from ..slots import Slot
from ..structs import struct
from ..validate import finite
from .families import Reference

# -- slots (nhtrack.slots): the user's function; bound by NumbaReference --
user_reference: Any = Slot("user_reference")


__all__ = ["NumbaReference", "CallableReference", "as_reference"]

NoParams = struct("NoParams", ("unused",))


class NumbaReference(Reference):
    """A reference given as a hot function ``f(t, p)`` returning ``(y1, y2, y1', y2', y1'', y2'', y1''', y2''')``.

    Parameters
    ----------
    func : function
        Plain Python over floats (``math`` functions, ``p.NAME`` for the
        parameters), as numba compiles it; a ``numba.njit`` function is
        accepted too.
    params : mapping of str to float
        Its parameters, read as ``p.NAME``; each may vary per run in a batch.
    is_constant : bool
        True for a fixed point (the terminal hold needs one).
    name : str
    """

    def __init__(self, func: Callable[..., Any], params: Mapping[str, float] | None = None, *,
                 is_constant: bool = False, name: str | None = None) -> None:
        py = getattr(func, "py_func", func)
        if not isinstance(py, types.FunctionType):
            raise ParameterError(f"NumbaReference needs a Python function f(t, p) (got {type(func).__name__})")
        params = dict(params or {})
        for k in params:
            if not k.isidentifier():
                raise ParameterError(f"NumbaReference parameter {k!r} must be a Python identifier")
        values = tuple(finite("NumbaReference", k, v) for k, v in params.items())
        self._func = py
        self._hot = struct(f"{py.__name__}_params", tuple(params) or ("unused",))(*(values or (0.0,)))
        self.is_constant = bool(is_constant)      # type: ignore[misc]
        self.name = name or py.__name__          # type: ignore[misc]
        out = self.evaluate(0.0)
        if len(out) != 8 or not np.all(np.isfinite(out)):
            raise InvalidReferenceError(f"reference {self.name!r} must return 8 finite numbers at t=0 "
                                        f"(y1, y2 and three derivatives of each; got {out!r})")

    def hot_params(self):
        return self._hot

    @property
    def hot_eval(self):
        return self._func


def callable_eval(t, p):
    """The loop's view of a :class:`CallableReference` (Python only)."""
    return user_reference(t)


class CallableReference(Reference):
    """Wrap a user callable ``t -> (y, y', y'', y''')``, each of length 2 (SciPy path only).

    Every value is checked: a wrong shape or a non-finite entry raises
    :class:`~nhtrack.errors.InvalidReferenceError` naming t, and so does an
    exception raised by the callable (``sys.exit`` included).

    Examples
    --------
    >>> CallableReference(lambda t: ((float("nan"), 0), (1, 0), (0, 0), (0, 0))).evaluate(0.5)
    Traceback (most recent call last):
    ...
    nhtrack.errors.InvalidReferenceError: reference 'lambda' returned a non-finite value at t=0.5; it must give finite y, y', y'', y'''
    """

    compilable = False

    def __init__(self, func: Callable[[float], Sequence[Sequence[float]]], *,
                 is_constant: bool = False, name: str | None = None) -> None:
        if not callable(func):
            raise ParameterError(f"reference must be callable (got {type(func).__name__})")
        self.func = func
        self.is_constant = bool(is_constant)  # type: ignore[misc]
        self.name = name or getattr(func, "__name__", "callable").strip("<>")  # type: ignore[misc]
        self._eval = bind(callable_eval, user_reference=self.evaluate)

    def hot_params(self):
        return NoParams(0.0)

    @property
    def hot_eval(self):
        return self._eval

    def evaluate(self, t: float) -> tuple[float, ...]:
        try:
            a = np.asarray(self.func(t), dtype=float)
        except InvalidReferenceError:
            raise
        except (Exception, SystemExit) as exc:  # a user callable may raise anything, even sys.exit()
            raise InvalidReferenceError(
                f"reference {self.name!r} raised {type(exc).__name__} at t={t}: {exc}") from exc
        if a.shape == (2,):
            raise InvalidReferenceError(
                f"reference {self.name!r} gives only y (two numbers at t={t}); the laws need y', y'' and y''' "
                "too: wrap it as nhtrack.differentiate(func) (exact, symbolic; --differentiate on the command "
                "line), or return (y, y', y'', y''')")
        if a.shape != (4, 2):
            raise InvalidReferenceError(
                f"reference {self.name!r} must return four length-2 sequences y, y', y'', y''' "
                f"(got shape {a.shape} at t={t})")
        if not np.all(np.isfinite(a)):
            raise InvalidReferenceError(
                f"reference {self.name!r} returned a non-finite value at t={t}; "
                "it must give finite y, y', y'', y'''")
        return tuple(a.ravel().tolist())


def as_reference(obj: Any) -> Reference:
    """Accept a :class:`Reference` or a callable (wrapped as :class:`CallableReference`); anything else is
    refused in one line naming the members of :class:`~nhtrack.protocols.Reference` it lacks."""
    if isinstance(obj, type) or not callable(obj) or any(hasattr(obj, n) for n in ("hot_eval", "hot_params")):
        check(obj, ReferenceProtocol, "reference")
        return obj
    return CallableReference(obj)
