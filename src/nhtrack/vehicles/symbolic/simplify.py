"""Simplification helpers shared by the toolkit's modules (no toolkit imports: no circle)."""
from __future__ import annotations

from typing import Any

import sympy as sp

__all__ = ["is_zero", "tidy"]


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
