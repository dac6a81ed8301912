"""Nonholonomic systems of form (1), written in SymPy.

``M(q) q'' = F(q, q') + A(q)^T lambda + C(q) u``,  ``0 = A(q) q'``

The paper takes ``M = I``; a constant or configuration-dependent mass matrix
is accepted too (the projections then carry M). The body-frame form (6) is
converted by :meth:`NonholonomicSystem.from_body_frame` as in (11)-(14).

Examples
--------
>>> import sympy as sp
>>> x, y, th = sp.symbols("x y theta")
>>> s = NonholonomicSystem.from_constraints(
...     [x, y, th], [sp.sin(th) * sp.Symbol("xd") - sp.cos(th) * sp.Symbol("yd")],
...     qd=sp.symbols("xd yd thetad"), C=[[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
>>> s.A
Matrix([[sin(theta), -cos(theta), 0]])
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from ...errors import ParameterError
from .simplify import is_zero, seeded, tidy

__all__ = ["NonholonomicSystem", "SystemError_"]


class SystemError_(ParameterError):
    """An invalid symbolic system (shapes, rank, linearity, non-symbolic input)."""


def _symbols(name: str, seq: Any) -> tuple[sp.Symbol, ...]:
    try:
        out = tuple(seq)
    except TypeError:
        raise SystemError_(f"{name} must be a sequence of SymPy Symbols (got {type(seq).__name__})") from None
    for s in out:
        if not isinstance(s, sp.Symbol):
            raise SystemError_(f"{name} must hold SymPy Symbols; {s!r} is a {type(s).__name__}")
    if len(set(out)) != len(out):
        raise SystemError_(f"{name} has repeated symbols")
    return out


def _matrix(name: str, obj: Any, shape: tuple[int | None, int | None]) -> sp.Matrix:
    try:
        m = sp.Matrix(obj)
    except Exception:
        raise SystemError_(f"{name} must be a SymPy matrix or nested sequence (got {type(obj).__name__})") from None
    for e in m:
        if not isinstance(e, sp.Basic):
            raise SystemError_(f"{name} has a non-symbolic entry {e!r}")
    r, c = shape
    if (r is not None and m.rows != r) or (c is not None and m.cols != c):
        want = f"{r if r is not None else 'any'}x{c if c is not None else 'any'}"
        raise SystemError_(f"{name} must be {want} (got {m.rows}x{m.cols})")
    return m


@dataclass
class NonholonomicSystem:
    """A mechanical system with linear velocity constraints, form (1).

    Parameters
    ----------
    q : sequence of Symbol
        Coordinates, n of them.
    A : p x n matrix in q
        Constraint 1-forms ``A_j(q)`` (rows), ``A(q) q' = 0``.
    C : n x m matrix in q
        Control vector fields ``C_j(q)`` (columns).
    F : n x 1 matrix in (q, q'), optional
        Drift forces (default 0).
    M : n x n matrix in q, optional
        Mass matrix (default identity, as in (1)).
    qd, u : sequence of Symbol, optional
        Velocity and input symbols (generated as ``<q>_dot`` and ``u1..um``).
    name : str
    """

    q: Sequence[sp.Symbol]
    A: Any
    C: Any
    F: Any = None
    M: Any = None
    qd: Sequence[sp.Symbol] | None = None
    u: Sequence[sp.Symbol] | None = None
    name: str = "system"
    _validated: bool = field(default=False, init=False, repr=False)

    def __post_init__(self) -> None:
        self.q = _symbols("q", self.q)
        n = len(self.q)
        if n < 2:
            raise SystemError_(f"q needs at least 2 coordinates (got {n})")
        self.qd = (_symbols("qd", self.qd) if self.qd is not None
                   else tuple(sp.Symbol(f"{s.name}_dot", real=True) for s in self.q))
        if len(self.qd) != n:
            raise SystemError_(f"qd must have {n} symbols, one per coordinate (got {len(self.qd)})")
        self.A = _matrix("A", self.A if not _is_flat(self.A) else [list(self.A)], (None, n))
        self.C = _matrix("C", self.C, (n, None))
        self.F = sp.zeros(n, 1) if self.F is None else _matrix("F", self.F, (n, 1))
        self.M = sp.eye(n) if self.M is None else _matrix("M", self.M, (n, n))
        m = self.C.cols
        self.u = (_symbols("u", self.u) if self.u is not None
                  else tuple(sp.Symbol(f"u{j + 1}", real=True) for j in range(m)))
        if len(self.u) != m:
            raise SystemError_(f"u must have {m} symbols, one per column of C (got {len(self.u)})")
        self.validate()

    # --- construction -----------------------------------------------------------------
    @classmethod
    def from_constraints(cls, q, constraints, *, qd=None, **kw) -> NonholonomicSystem:
        """Build from constraint expressions ``c_j(q, q') = 0``, which must be linear in ``q'``."""
        q = _symbols("q", q)
        qd = _symbols("qd", qd) if qd is not None else tuple(sp.Symbol(f"{s.name}_dot", real=True) for s in q)
        rows = []
        for j, c in enumerate(constraints):
            c = sp.sympify(c)
            a = [sp.diff(c, v) for v in qd]
            if any(ai.has(*qd) for ai in a) or not is_zero(c - sum(ai * v for ai, v in zip(a, qd))):
                raise SystemError_(f"constraint {j} is not linear and homogeneous in qd: {c}")
            rows.append(a)
        return cls(q, sp.Matrix(rows), qd=qd, **kw)

    @classmethod
    @seeded
    def from_body_frame(cls, q, R, f, A, B, *, eta=None, **kw) -> NonholonomicSystem:
        """Convert the body-frame form (6) to form (1), as in (11)-(14).

        ``q' = R eta``, ``eta' = f(q, eta) + lambda R^T A^T + B u``; ``f`` may be
        written in ``eta`` (pass its symbols), which are replaced by ``R^T q'``.
        Then ``F = R' eta + R f`` (= ``R w^ R^T q' + R f``, (14)) and ``C = R B``.
        """
        q = _symbols("q", q)
        n = len(q)
        qd = tuple(kw.pop("qd", None) or (sp.Symbol(f"{s.name}_dot", real=True) for s in q))
        R = _matrix("R", R, (n, n))
        if not is_zero(R.T * R - sp.eye(n)):
            raise SystemError_("R must be orthogonal (R^T R = I)")
        qdv = sp.Matrix(qd)
        eta_of_qd = R.T * qdv
        f = _matrix("f", f, (n, 1))
        if eta is not None:
            eta = _symbols("eta", eta)
            f = f.subs(dict(zip(eta, eta_of_qd)), simultaneous=True)
        Rdot = sum((R.diff(qi) * vi for qi, vi in zip(q, qd)), sp.zeros(n))
        F = Rdot * eta_of_qd + R * f                                   # (14), kept unexpanded
        C = (R * _matrix("B", B, (n, None))).applyfunc(tidy)
        return cls(q, A, C, F=F, qd=qd, **kw)

    # --- checks -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def p(self) -> int:
        return self.A.rows

    @property
    def m(self) -> int:
        return self.C.cols

    @seeded
    def validate(self) -> NonholonomicSystem:
        """Check dimensions, that A and C depend on q only, and that the A_j are independent.

        Independence is the generic rank of A (over the field of functions of q).
        """
        n, p = self.n, self.p
        if not 1 <= p < n:
            raise SystemError_(f"A must have between 1 and n-1 = {n - 1} rows (got {p})")
        for name, mat in (("A", self.A), ("C", self.C), ("M", self.M)):
            if mat.has(*self.qd):
                raise SystemError_(f"{name} must depend on q only, not on qd "
                                   "(the constraint must be linear in q')")
        allowed = set(self.q) | set(self.qd)
        extra_u = self.F.free_symbols & set(self.u)
        if extra_u:
            raise SystemError_(f"F must not depend on the inputs u (found {sorted(map(str, extra_u))})")
        r = self.A.rank(simplify=True)
        if r < p:
            raise SystemError_(f"A is rank-deficient (rank {r} < {p} rows): the constraint forms "
                               "must be independent; drop the dependent rows")
        if is_zero(self.M.det()):
            raise SystemError_("M is singular; a mass matrix must be invertible")
        self._validated = True
        self.parameters = tuple(sorted(
            (self.F.free_symbols | self.A.free_symbols | self.C.free_symbols | self.M.free_symbols) - allowed,
            key=lambda s: s.name))
        return self

    def __repr__(self) -> str:  # short: the matrices print via .pretty()
        return f"NonholonomicSystem({self.name!r}, n={self.n}, p={self.p}, m={self.m})"


def _is_flat(obj: Any) -> bool:
    """A single row given as a flat sequence of expressions."""
    if isinstance(obj, sp.MatrixBase):
        return False
    try:
        return all(not isinstance(e, (list, tuple, sp.MatrixBase)) for e in obj)
    except TypeError:
        return False
