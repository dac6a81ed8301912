"""Kinematic reduction of Section 4 for any :class:`NonholonomicSystem`.

With ``q' = G(q) v`` and ``G`` a basis of ``ker A``:

* reduced dynamics (20), general G and mass matrix M::

      v' = (G^T M G)^-1 [ G^T (F + C u) - G^T M G' v ]

  (the paper's ``G^T G = I`` and ``M = I`` give (20) itself; docs/paper-notes.md §1-§2);
* reaction force, from ``A q'' + A' q' = 0``::

      lambda = -(A M^-1 A^T)^-1 [ A M^-1 (F + C u) + A' q' ]

* Assumption 3, Eq. (5): ``rank(G^T C) = rank G``;
* the feedback (22): ``u = (G^T C)^+ [ G^T M G uhat + G^T M G' v - G^T F ]``,
  which gives ``v' = uhat`` (23).

Examples
--------
>>> from nhtrack.vehicles.symbolic.examples import unicycle
>>> red = reduce(unicycle())
>>> red.vdot_closed_loop_is_uhat(), red.assumption3
(True, True)
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from .integrability import IntegrabilityReport, integrability, kernel_basis_symbolic
from .simplify import is_zero, seeded, tidy
from .system import NonholonomicSystem, SystemError_

__all__ = ["ReducedModel", "reduce", "orthonormalize"]


def orthonormalize(G: sp.Matrix, q) -> tuple[sp.Matrix, bool]:
    """Orthonormalise the columns of G when that needs no q-dependent square roots.

    If the Gram matrix ``G^T G`` is constant, ``G L^-T`` with ``L L^T = G^T G`` is
    orthonormal and spans the same distribution. Otherwise G is returned as is,
    and the reduction carries ``(G^T G)^-1``. Returns ``(G, orthonormal)``.
    """
    gram = (G.T * G).applyfunc(lambda e: sp.simplify(sp.trigsimp(e)))
    if is_zero(gram - sp.eye(G.cols)):
        return G, True
    if gram.free_symbols & set(q):
        return G, False
    L = gram.cholesky(hermitian=False)
    return (G * L.T.inv()).applyfunc(sp.simplify), True


@dataclass
class ReducedModel:
    """Everything Section 4 derives, for one system. Build with :func:`reduce`."""

    system: NonholonomicSystem
    G: sp.Matrix
    v: tuple[sp.Symbol, ...]
    uhat: tuple[sp.Symbol, ...]
    orthonormal: bool
    kinematics: sp.Matrix          # q' = G v, (18)
    vdot: sp.Matrix                # (20), in q, v, u
    lam: sp.Matrix                 # lambda(q, q', u)
    GtC: sp.Matrix                 # (21)
    assumption3: bool              # (5)
    feedback: sp.Matrix | None     # (22), u(q, v, uhat)
    report: IntegrabilityReport = field(repr=False, default=None)  # type: ignore[assignment]
    # the unreduced pieces, for the constrained ODE and the DAE on (q, q')
    lam_syms: tuple[sp.Symbol, ...] = ()
    qdd_syms: tuple[sp.Symbol, ...] = ()
    accel: sp.Matrix | None = None          # q'' = M^-1 (F + A^T lambda + C u), in (q, q', lambda, u)
    constraint_vel: sp.Matrix | None = None  # A q'
    constraint_acc: sp.Matrix | None = None  # A q'' + A' q'  (index-1 algebraic equation)
    v_of_qd: sp.Matrix | None = None         # (G^T G)^-1 G^T q'
    lam_stab: sp.Matrix | None = None        # (A M^-1 A^T)^-1 A q'  (Baumgarte direction)

    def vdot_closed_loop(self) -> sp.Matrix:
        """(20) under the feedback (22); equals ``uhat`` (23)."""
        if self.feedback is None:
            raise SystemError_("Assumption 3 fails (rank G^T C < rank G): no feedback (22) exists")
        sub = dict(zip(self.system.u, self.feedback))
        return self.vdot.subs(sub, simultaneous=True).applyfunc(sp.simplify)

    def vdot_closed_loop_is_uhat(self) -> bool:
        return is_zero(self.vdot_closed_loop() - sp.Matrix(self.uhat))

    def objects(self) -> OrderedDict[str, Any]:
        """The derived objects by name, in the paper's order."""
        s = self.system
        out: OrderedDict[str, Any] = OrderedDict()
        if s.p == 1:
            out["dA/dq (15)"] = s.A.T.jacobian(sp.Matrix(s.q))
        out["integrability"] = str(self.report) if self.report is not None else "not checked"
        out["G (16)"] = self.G
        out["A G (17)"] = (s.A * self.G).applyfunc(sp.simplify)
        out["q' = G v (18)"] = sp.Eq(sp.Matrix(s.qd), self.kinematics, evaluate=False)
        out["v' (20)"] = sp.Eq(sp.Matrix([sp.Symbol(f"{x.name}'") for x in self.v]), self.vdot,
                               evaluate=False)
        out["G^T C (21)"] = self.GtC
        out["lambda"] = sp.Eq(sp.Symbol("lambda"), self.lam[0] if self.lam.rows == 1 else self.lam,
                              evaluate=False)
        if self.feedback is not None:
            out["u (22)"] = sp.Eq(sp.Matrix(s.u), self.feedback, evaluate=False)
            out["v' under (22) (23)"] = self.vdot_closed_loop()
        return out

    def pretty(self) -> str:
        """Unicode rendering of :meth:`objects`."""
        return "\n\n".join(f"{k}:\n{v if isinstance(v, str) else sp.pretty(v, use_unicode=True)}"
                           for k, v in self.objects().items())

    def latex(self) -> str:
        """LaTeX rendering of :meth:`objects` (one ``% name`` line before each; a verdict in words is a
        comment too), with the time derivatives as dots: ``\\dot{q}_{1}``, ``\\ddot{\\theta}``."""
        def render(v: Any) -> str:
            if isinstance(v, str):
                return "% " + v
            return sp.latex(v, symbol_names={x: _latex_name(x.name) for x in v.free_symbols
                                             if isinstance(x, sp.Symbol)})
        return "\n".join(f"% {k}\n{render(v)}" for k, v in self.objects().items())


_DERIVATIVES = (("_ddot", r"\ddot"), ("_dot", r"\dot"), ("''", r"\ddot"), ("'", r"\dot"))


def _latex_name(name: str) -> str:
    """A symbol's LaTeX, a derivative (``x_dot``, ``q1_ddot``, ``v1'``) with its dots over the base:
    ``\\dot{x}``, ``\\ddot{q}_{1}``, ``\\dot{v}_{1}``."""
    for suffix, accent in _DERIVATIVES:
        if name.endswith(suffix) and len(name) > len(suffix):
            base = name[: -len(suffix)]
            stem = base.rstrip("0123456789")
            digits = base[len(stem):]
            head = f"{accent}{{{sp.latex(sp.Symbol(stem or base))}}}"
            return f"{head}_{{{digits}}}" if digits and stem else head
    return sp.latex(sp.Symbol(name))


@seeded
def reduce(system: NonholonomicSystem, G: Any = None, *, orthonormal: bool = True,
           check_integrability: bool = True) -> ReducedModel:
    """Derive the reduced model of ``system`` (Section 4, general G).

    Parameters
    ----------
    system : NonholonomicSystem
    G : n x (n-p) matrix, optional
        A basis of ``ker A`` to use (checked); by default one is computed.
    orthonormal : bool
        Orthonormalise G when possible (:func:`orthonormalize`).
    """
    s = system
    n, p, k = s.n, s.p, s.n - s.p
    if G is None:
        G = sp.Matrix.hstack(*kernel_basis_symbolic(s.A))
    G = sp.Matrix(G)
    if G.shape != (n, k):
        raise SystemError_(f"G must be {n}x{k} (got {G.rows}x{G.cols})")
    if not is_zero(s.A * G):
        raise SystemError_("G does not span ker A: A G != 0")
    if G.rank(simplify=True) != k:
        raise SystemError_(f"G must have rank {k} (its columns must be independent)")
    is_on = False
    if orthonormal:
        G, is_on = orthonormalize(G, s.q)
    v = tuple(sp.Symbol(f"v{j + 1}", real=True) for j in range(k))
    uhat = tuple(sp.Symbol(f"uhat{j + 1}", real=True) for j in range(k))
    vv = sp.Matrix(v)
    qd_of_v = G * vv
    sub_qd = dict(zip(s.qd, qd_of_v))
    Gdot = sum((G.diff(qi) * qdi for qi, qdi in zip(s.q, qd_of_v)), sp.zeros(n, k))
    F_v = s.F.subs(sub_qd, simultaneous=True)
    u = sp.Matrix(s.u)
    M = s.M
    GtMG = (G.T * M * G).applyfunc(sp.simplify)
    GtMG_inv = sp.eye(k) if is_zero(GtMG - sp.eye(k)) else GtMG.inv()
    simp = tidy
    vdot = (GtMG_inv * (G.T * (F_v + s.C * u) - G.T * M * Gdot * vv)).applyfunc(simp)   # (20)
    Minv = M.inv() if not is_zero(M - sp.eye(n)) else sp.eye(n)
    qdv = sp.Matrix(s.qd)
    Adot = sum((s.A.diff(qi) * qdi for qi, qdi in zip(s.q, s.qd)), sp.zeros(p, n))
    lam = (-(s.A * Minv * s.A.T).inv() * (s.A * Minv * (s.F + s.C * u) + Adot * qdv)).applyfunc(simp)
    GtC = (G.T * s.C).applyfunc(simp)                                                     # (21)
    assumption3 = GtC.rank(simplify=True) == G.rank(simplify=True)                        # (5)
    feedback = None
    if assumption3:
        pinv = GtC.inv() if GtC.rows == GtC.cols else GtC.T * (GtC * GtC.T).inv()
        rhs = GtMG * sp.Matrix(uhat) + G.T * M * Gdot * vv - G.T * F_v
        feedback = (pinv * rhs).applyfunc(simp)                                           # (22)
    report = integrability(s.A, s.q, G) if check_integrability else None
    lam_syms = tuple(sp.Symbol(f"lambda{j + 1}", real=True) for j in range(p))
    qdd_syms = tuple(sp.Symbol(f"{x.name}_ddot", real=True) for x in s.q)
    accel = (Minv * (s.F + s.A.T * sp.Matrix(lam_syms) + s.C * u)).applyfunc(simp)
    cvel = (s.A * qdv).applyfunc(simp)
    cacc = (s.A * sp.Matrix(qdd_syms) + Adot * qdv).applyfunc(simp)
    GtG = (G.T * G).applyfunc(simp)
    v_of_qd = ((sp.eye(k) if is_zero(GtG - sp.eye(k)) else GtG.inv()) * G.T * qdv).applyfunc(simp)
    lam_stab = ((s.A * Minv * s.A.T).inv() * s.A * qdv).applyfunc(simp)
    return ReducedModel(s, G, v, uhat, is_on, qd_of_v.applyfunc(simp), vdot, lam, GtC, assumption3,
                        feedback, report, lam_syms, qdd_syms, accel, cvel, cacc, v_of_qd, lam_stab)
