"""Integrability of the constraint distribution: holonomic or nonholonomic?

* One form (p = 1): Frobenius says ``A`` is integrable iff ``A ^ dA = 0``.
* In general: ``ker A`` is integrable iff it is involutive, i.e. every Lie
  bracket of a basis stays in the span (a rank test).

The paper's test after (15), symmetry of the Jacobian of A, is kept as
:func:`jacobian_symmetry_test`; it detects only that A is not *exact*
(``A != d phi``), and a non-exact form can still be integrable (``x dy``;
docs/paper-notes.md §14).

Examples
--------
>>> import sympy as sp
>>> x, y, z = sp.symbols("x y z")
>>> jacobian_symmetry_test([0, x, 0], [x, y, z])     # paper's test: says nonholonomic
False
>>> integrability([[0, x, 0]], [x, y, z]).holonomic   # A ^ dA = 0: integrable
True
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Any

import sympy as sp

from .simplify import is_zero, seeded

__all__ = ["IntegrabilityReport", "lie_bracket", "wedge_test", "involutivity_test", "integrability",
           "jacobian_symmetry_test", "kernel_basis_symbolic", "involutive_closure_rank"]


@dataclass(frozen=True)
class IntegrabilityReport:
    """Verdict of an integrability test, with its witness.

    ``witness`` is a non-zero component of ``A ^ dA`` or a Lie bracket that
    leaves ``ker A``; ``None`` when the constraints are integrable.
    """

    holonomic: bool
    method: str
    witness: Any = None
    detail: str = ""
    closure_rank: int | None = None

    @property
    def verdict(self) -> str:
        return "holonomic" if self.holonomic else "nonholonomic"

    def __str__(self) -> str:
        s = f"{self.verdict} ({self.method})"
        if self.detail:
            s += f": {self.detail}"
        if self.closure_rank is not None:
            s += f"; involutive closure has rank {self.closure_rank}"
        return s


def lie_bracket(X, Y, q) -> sp.Matrix:
    """``[X, Y] = (dY/dq) X - (dX/dq) Y`` of vector fields on coordinates q."""
    X, Y, qv = sp.Matrix(X), sp.Matrix(Y), sp.Matrix(q)
    return (Y.jacobian(qv) * X - X.jacobian(qv) * Y).applyfunc(sp.simplify)


@seeded
def wedge_test(A, q) -> IntegrabilityReport:
    """Frobenius for one 1-form: integrable iff every component of ``A ^ dA`` vanishes.

    ``(A ^ dA)_{ijk} = A_i (d_j A_k - d_k A_j) + A_j (d_k A_i - d_i A_k) + A_k (d_i A_j - d_j A_i)``.
    """
    a = list(sp.Matrix(A))
    q = list(q)
    if len(a) != len(q):
        raise ValueError(f"A has {len(a)} entries but q has {len(q)} coordinates")
    d = lambda i, j: sp.diff(a[j], q[i])  # noqa: E731  d_i A_j
    for i, j, k in combinations(range(len(q)), 3):
        comp = a[i] * (d(j, k) - d(k, j)) + a[j] * (d(k, i) - d(i, k)) + a[k] * (d(i, j) - d(j, i))
        comp = sp.simplify(comp)
        if not is_zero(comp):
            return IntegrabilityReport(False, "A^dA", comp,
                                       f"(A^dA)[{q[i]},{q[j]},{q[k]}] = {comp}")
    return IntegrabilityReport(True, "A^dA", None, "A^dA = 0")


@seeded
def kernel_basis_symbolic(A) -> list[sp.Matrix]:
    """A basis of ker A(q) with denominators cleared, so its entries stay bounded.

    SymPy's nullspace divides by pivots (``cos q3 / sin q3`` for the AUV);
    multiplying each vector by the product of its denominators gives a basis
    valid wherever the result has full rank (``(cos q3, sin q3, 0)``).
    """
    A = sp.Matrix(A)
    out = []
    for vec in A.nullspace(simplify=True):
        vec = vec.applyfunc(lambda e: sp.together(_sincos(e)))
        den = sp.Integer(1)
        for e in vec:
            den = sp.lcm(den, sp.fraction(e)[1])
        out.append((vec * den).applyfunc(lambda e: _sincos(sp.simplify(e))))
    return out


def _sincos(e):
    """Write tan, cot, sec, csc through sin and cos (keeps denominators visible)."""
    e = sp.sympify(e)
    return e.replace(sp.tan, lambda a: sp.sin(a) / sp.cos(a)).replace(
        sp.cot, lambda a: sp.cos(a) / sp.sin(a)).replace(
        sp.sec, lambda a: 1 / sp.cos(a)).replace(sp.csc, lambda a: 1 / sp.sin(a))


def _in_span(basis: sp.Matrix, vec: sp.Matrix) -> bool:
    return basis.row_join(vec).rank(simplify=True) == basis.rank(simplify=True)


@seeded
def involutivity_test(A, q, G=None) -> IntegrabilityReport:
    """Frobenius in general: ``ker A`` is integrable iff it is involutive.

    Brackets of the basis G (default :func:`kernel_basis_symbolic`) must stay in
    ``span G``: ``rank [G, [G_i, G_j]] = rank G`` for all pairs.
    """
    A = sp.Matrix(A)
    if A.cols != len(q) and A.rows == len(q) and A.cols == 1:
        A = A.T
    Gm = sp.Matrix.hstack(*kernel_basis_symbolic(A)) if G is None else sp.Matrix(G)
    cols = [Gm[:, j] for j in range(Gm.cols)]
    rank = involutive_closure_rank(cols, q)
    for i, j in combinations(range(len(cols)), 2):
        br = lie_bracket(cols[i], cols[j], q)
        if not _in_span(Gm, br):
            return IntegrabilityReport(False, "involutivity", br,
                                       f"[G{i + 1}, G{j + 1}] = {list(br)} is not in span G "
                                       f"(A [G{i + 1}, G{j + 1}] = {list((A * br).applyfunc(sp.simplify))})",
                                       closure_rank=rank)
    return IntegrabilityReport(True, "involutivity", None, "all brackets stay in span G",
                               closure_rank=rank)


def involutive_closure_rank(fields, q, max_depth: int = 4) -> int:
    """Generic rank of the smallest involutive distribution containing ``fields``.

    ``n`` means the constraints are *completely* nonholonomic (every
    configuration is reachable, Chow); ``len(fields)`` means integrable.
    """
    current = [sp.Matrix(f) for f in fields]
    n = len(q)
    basis = sp.Matrix.hstack(*current)
    r = basis.rank(simplify=True)
    frontier = list(current)
    for _ in range(max_depth):
        if r == n or not frontier:
            break
        new = []
        for X in frontier:
            for Y in current:
                br = lie_bracket(X, Y, q)
                if is_zero(br):
                    continue
                cand = basis.row_join(br)
                rc = cand.rank(simplify=True)
                if rc > r:
                    basis, r = cand, rc
                    new.append(br)
        current = current + new
        frontier = new
    return r


@seeded
def integrability(A, q, G=None) -> IntegrabilityReport:
    """The proper test: ``A ^ dA`` for one form, involutivity of ``ker A`` otherwise.

    For one form both tests are run and must agree (an internal cross-check).
    """
    A = sp.Matrix(A)
    if A.rows == 1:
        w = wedge_test(A, q)
        inv = involutivity_test(A, q, G)
        if w.holonomic != inv.holonomic:  # pragma: no cover - would be a SymPy simplification failure
            raise RuntimeError(f"A^dA and involutivity disagree: {w} vs {inv}")
        return IntegrabilityReport(w.holonomic, w.method, w.witness, w.detail, inv.closure_rank)
    return involutivity_test(A, q, G)


def jacobian_symmetry_test(A, q) -> bool:
    """The paper's simplified test after (15): is ``dA/dq`` symmetric?

    For one form, True means ``A`` is closed (locally exact, ``A = d phi``);
    False means only that A is not exact. It does **not** prove the constraint
    nonholonomic: ``x dy`` is not exact but integrable (docs/paper-notes.md §14). Use
    :func:`integrability` for the verdict.
    """
    a = sp.Matrix(A)
    a = a.T if a.rows == 1 else a
    J = a.jacobian(sp.Matrix(q))
    return is_zero(J - J.T)
