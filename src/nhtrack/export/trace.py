"""Hot functions traced through the SymPy backend, every branch followed: the input of the C printer.

:func:`trace` runs a hot function (:mod:`nhtrack.backend`) on SymPy symbols,
rebound to :data:`EXPORT_MATH` (the SymPy backend, with nhtrack's own ``sinc``,
``dsinc``, ``fmax`` and ``copysign`` kept as named functions, so that the C
code runs the same regularisations as Python). A Python ``if`` on a symbolic
comparison has no truth value; here it is a *decision*: the tracer answers it,
records it, and runs the function again for the other answer, until every
path has been run. The result is a :class:`Tree` whose nodes are the
comparisons and whose leaves are the outputs on each path; the C printer
writes it as nested ``if``/``else``.

Rules for a hot function that is exported (beside those of :mod:`nhtrack.backend`):

1. Branch on comparisons ``<``, ``<=``, ``>``, ``>=`` of values (``max``,
   ``min`` and ``abs`` are fine), or on ``==`` / ``!=`` of an input (a
   discrete state, as ``mode == MODE_HOLD``) with a number.
2. Loops run a number of times fixed by constants (a sum over harmonics),
   not by the inputs.
3. A path is run once per combination of the branches it meets (at most
   :data:`MAX_PATHS`): a comparison met again with the same operands takes
   the answer it had.

Examples
--------
>>> import sympy as sp
>>> def clip(x, hi):
...     return hi if x > hi else x
>>> x, hi = sp.symbols("x hi")
>>> tree = trace(clip, (x, hi))
>>> tree.condition, tree.true.outputs, tree.false.outputs
(x > hi, (hi,), (x,))
"""
from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp
from sympy.core.relational import Relational

from ..backend import namespace, rebind
from ..errors import ParameterError

__all__ = ["trace", "Tree", "Leaf", "Input", "EXPORT_MATH", "symbols_like", "MAX_PATHS"]

_SYMPY_DIR = os.path.dirname(sp.__file__)
#: a function with more paths than this is refused (its C would be that many copies)
MAX_PATHS = 256

#: nhtrack's own hot math kept as named functions: the C library gives each its Python definition
OWN_FUNCTIONS = {name: sp.Function(f"nh_{name}") for name in ("sinc", "dsinc", "fmax", "copysign")}
#: the names the exported hot functions are rebound to
EXPORT_MATH = dict(namespace("sympy"), **OWN_FUNCTIONS)


class Input(sp.Symbol):
    """An input of a traced function. ``x == 1.0`` in hot code is a decision (rule 1); inside SymPy,
    equality stays structural."""

    def __eq__(self, other: Any) -> Any:
        if _EXPLORER is not None and isinstance(other, (int, float, sp.Number)) and _from_hot_code():
            return _EXPLORER.decide(sp.Eq(self, other, evaluate=False))
        return super().__eq__(other)

    def __ne__(self, other: Any) -> Any:
        if _EXPLORER is not None and isinstance(other, (int, float, sp.Number)) and _from_hot_code():
            return not _EXPLORER.decide(sp.Eq(self, other, evaluate=False))
        return super().__ne__(other)

    def __bool__(self) -> bool:
        if _EXPLORER is not None and _from_hot_code():
            raise TypeError(f"the truth value of the input {self.name} is not known (compare it: x > 0)")
        return True

    __hash__ = sp.Symbol.__hash__


def _from_hot_code() -> bool:
    """Whether the comparison was written in hot code (the caller's caller is neither SymPy's nor this
    module's)."""
    where = sys._getframe(2).f_code.co_filename                # noqa: SLF001 (the only way to ask)
    return not (where.startswith(_SYMPY_DIR) or where == __file__)


@dataclass(frozen=True)
class Leaf:
    """One path's outputs."""

    outputs: tuple


@dataclass(frozen=True)
class Tree:
    """A decision: ``condition`` is a SymPy relational; ``true`` and ``false`` the subtrees."""

    condition: Any
    true: Any
    false: Any


class _Explorer:
    """Answers the decisions of one run: those of ``prefix`` as given, new ones ``True``."""

    def __init__(self, prefix: Sequence[bool]) -> None:
        self.prefix = list(prefix)
        self.taken: list[tuple[Any, bool]] = []

    def decide(self, cond: Any) -> bool:
        for seen, value in self.taken:                     # rule 3: the same comparison, the same answer
            if seen == cond:
                return value
        i = len(self.taken)
        value = self.prefix[i] if i < len(self.prefix) else True
        self.taken.append((cond, value))
        return value


_EXPLORER: _Explorer | None = None


def _relational_bool(self: Relational) -> bool:
    if _EXPLORER is None or not _from_hot_code():
        raise TypeError("cannot determine truth value of Relational")
    return _EXPLORER.decide(self)


def _run(func: Callable[..., Any], args: tuple, prefix: Sequence[bool]) -> tuple[tuple, list]:
    global _EXPLORER
    explorer = _Explorer(prefix)
    saved = Relational.__bool__
    _EXPLORER, Relational.__bool__ = explorer, _relational_bool
    try:
        out = func(*args)
    finally:
        _EXPLORER, Relational.__bool__ = None, saved
    return _flatten(out), explorer.taken


def _flatten(value: Any) -> tuple:
    if isinstance(value, (tuple, list)):
        return tuple(x for v in value for x in _flatten(v))
    return (sp.sympify(value),)


def trace(func: Callable[..., Any], args: tuple, what: str = "") -> Any:
    """The decision tree of ``func`` (rebound to :data:`EXPORT_MATH`) on the symbolic ``args``; its leaves
    hold the outputs flattened (nested tuples in order)."""
    hot = rebind(func, EXPORT_MATH)
    paths: list[tuple[list, tuple]] = []
    pending: list[list[bool]] = [[]]
    while pending:
        prefix = pending.pop()
        try:
            outputs, taken = _run(hot, args, prefix)
        except TypeError as exc:
            raise ParameterError(f"{what or func.__qualname__} cannot be exported: {exc} (a branch on something "
                                 "other than a comparison, or a table indexed by an input; see nhtrack.export.trace)") from None
        paths.append((taken, outputs))
        if len(paths) > MAX_PATHS:
            raise ParameterError(f"{what or func.__qualname__} has more than {MAX_PATHS} paths; it cannot be "
                                 "exported as C")
        for j in range(len(prefix), len(taken)):
            pending.append([v for _, v in taken[:j]] + [False])
    return _tree(paths, 0)


def _tree(paths: list[tuple[list, tuple]], depth: int) -> Any:
    taken, outputs = paths[0]
    if len(taken) <= depth:
        return Leaf(outputs)
    cond = taken[depth][0]
    true = [p for p in paths if p[0][depth][1]]
    false = [p for p in paths if not p[0][depth][1]]
    return Tree(cond, _tree(true, depth + 1), _tree(false, depth + 1))


def symbols_like(value: Any, prefix: str) -> Any:
    """``value`` (a number, a tuple, a NamedTuple of them, nested) with every number an :class:`Input`
    named by its path: ``p.gains.k11`` becomes ``p_gains_k11``."""
    if hasattr(value, "_fields"):
        return type(value)(*(symbols_like(v, f"{prefix}_{f}") for f, v in zip(value._fields, value)))
    if isinstance(value, tuple):
        return tuple(symbols_like(v, f"{prefix}_{i}") for i, v in enumerate(value))
    return Input(prefix, real=True)
