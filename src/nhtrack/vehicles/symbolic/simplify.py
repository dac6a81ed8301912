"""Simplification helpers shared by the toolkit's modules (no toolkit imports: no circle).

SymPy's factorisation (reached from ``trigsimp`` and ``simplify``) draws random evaluation points from
the module-wide generator of :mod:`sympy.core.random`; an unlucky draw made ``nhtrack derive exact`` run for
minutes in about one run in ten. :func:`deterministic` seeds that generator for the length of a
derivation (and restores it after), so a derivation takes the same path, and the same time, every run.
"""
from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import sympy as sp
import sympy.core.random as sympy_random

__all__ = ["is_zero", "tidy", "deterministic", "seeded", "SEED"]

#: the seed of SymPy's generator during a derivation
SEED = 20240101
_F = TypeVar("_F", bound=Callable[..., Any])


@contextlib.contextmanager
def deterministic(seed: int = SEED) -> Iterator[None]:
    """SymPy's random generator seeded for the block (its state before restored after)."""
    state = sympy_random.rng.getstate()
    sympy_random.seed(seed)
    try:
        yield
    finally:
        sympy_random.rng.setstate(state)


def seeded(func: _F) -> _F:
    """``func`` run under :func:`deterministic` (a derivation's entry point)."""
    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with deterministic():
            return func(*args, **kwargs)
    return wrapper  # type: ignore[return-value]


def is_zero(expr: Any) -> bool:
    """True if ``expr`` (scalar or matrix) simplifies to zero everywhere.

    ``Float(0.0)`` counts as zero (SymPy >= 1.13 has ``0.0 != 0``). Undecided
    entries count as non-zero.
    """
    entries = expr if isinstance(expr, sp.MatrixBase) else [expr]
    return all(sp.simplify(sp.trigsimp(sp.sympify(e))).is_zero for e in entries)


def tidy(e):
    """Cheap canonical form: cancel the rational structure, trigsimp numerator and denominator.

    Full :func:`sympy.simplify` is ~20x slower on these expressions and gives the
    same forms. Very large numerators skip trigsimp.
    """
    n, d = sp.fraction(sp.cancel(sp.expand(sp.sympify(e))))
    if n.has(sp.sin, sp.cos) and sp.count_ops(n) < 400:
        n = sp.trigsimp(n)
    if d.has(sp.sin, sp.cos) and sp.count_ops(d) < 400:
        d = sp.trigsimp(d)
    return sp.factor_terms(n / d)
