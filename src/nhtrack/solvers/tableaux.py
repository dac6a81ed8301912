"""Explicit Runge-Kutta methods as data: a Butcher tableau, an error estimate and a dense output.

One stepper (:mod:`nhtrack.solvers.engine`) runs every method here; a method
is only its :class:`Tableau`. The coefficients of the adaptive pairs are
SciPy's own (the class attributes of ``scipy.integrate.RK45`` and
``DOP853``), so the compiled engine and the SciPy reference integrate with the
same numbers:

* ``dp5``: Dormand-Prince 5(4), SciPy RK45's error control, 4th-order dense output;
* ``dop853``: Dormand-Prince 8(5,3), SciPy DOP853's combined error norm, 7th-order
  dense output from three extra stages;
* ``rk4``: classical fixed-step RK4 with a cubic Hermite dense output;
* ``tsit5``: Tsitouras 5(4), FSAL, with its own 4th-order dense output.

Each :class:`Tableau` checks itself when built: its nodes, its order
conditions (by rooted trees) up to its order, its error weights and its
dense output; a user's tableau runs on the engine as ``EngineOptions(method=Tableau(...))``.

Every dense output is stored in one form, ``y(t + x h) = y + h sum_p x^(p+1) sum_k P[k, p] K_k``
over the stages ``K_0 .. K_S`` (``K_S = f(t + h, y_new)``) and the extra stages.

Examples
--------
>>> TABLEAUX["dp5"].order, TABLEAUX["dop853"].order, TABLEAUX["rk4"].adaptive
(5, 8, False)
>>> float(abs(TABLEAUX["dop853"].B.sum() - 1.0)) < 1e-14
True
"""
from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as poly
from scipy.integrate import DOP853, RK45

from ..errors import ParameterError

__all__ = ["Tableau", "TABLEAUX", "DP5", "DOP853_TABLEAU", "RK4", "TSIT5", "rooted_trees", "order_residual", "method_tableau",
           "CHECK_TOL"]

#: how far a tableau's numbers may miss a condition: ``|b . g(t) - 1/gamma(t)| gamma(t)`` for the order
#: conditions, the same scale for the others (the shipped tableaux miss by 3e-14 at most, DOP853's order 8)
CHECK_TOL = 1e-12


@functools.lru_cache(maxsize=None)
def rooted_trees(n: int) -> tuple:
    """The rooted trees of ``n`` nodes, each a sorted tuple of its subtrees (``()`` is the single node):
    1, 1, 2, 4, 9, 20, 48, 115 of them for n = 1..8, one order condition each (Butcher)."""
    if n == 1:
        return ((),)
    found: set = set()

    def grow(left: int, floor: tuple, children: list) -> None:
        if left == 0:
            found.add(tuple(sorted(children)))
            return
        for size in range(1, left + 1):
            for sub in rooted_trees(size):
                if (size, sub) >= floor:                  # children in order: each multiset once
                    grow(left - size, (size, sub), children + [sub])

    grow(n - 1, (0, ()), [])
    return tuple(sorted(found))


def _nodes(t: tuple) -> int:
    return 1 + sum(_nodes(c) for c in t)


def _density(t: tuple) -> float:
    """gamma(t): the tree's order times its subtrees' densities."""
    return float(_nodes(t) * np.prod([_density(c) for c in t])) if t else 1.0


def _weights(t: tuple, A: np.ndarray) -> np.ndarray:
    """The stage vector of tree ``t``: 1 for the node, the product of ``A g(child)`` over the children."""
    out = np.ones(A.shape[0])
    for c in t:
        out = out * (A @ _weights(c, A))
    return out


def order_residual(A: np.ndarray, b: np.ndarray, n: int) -> float:
    """The largest ``|b . g(t) - 1/gamma(t)| gamma(t)`` over the trees of ``n`` nodes: how far the weights
    ``b`` miss the order conditions of order ``n``."""
    return max(abs(float(b @ _weights(t, A)) - 1.0 / _density(t)) * _density(t) for t in rooted_trees(n))


@dataclass(frozen=True, eq=False)
class Tableau:
    """An explicit RK method: ``S`` stages, then ``K_S = f(t + h, y_new)`` (reused as the next ``K_0``).

    ``E`` (and ``E3`` for the DOP853 norm) weigh ``K_0 .. K_S`` into the error
    estimate; ``A_X``, ``C_X`` are extra stages for the dense output; ``P``
    maps all stages to the dense polynomial's coefficients.
    """

    name: str
    order: int
    C: np.ndarray
    A: np.ndarray
    B: np.ndarray
    P: np.ndarray
    E: np.ndarray | None = None
    E3: np.ndarray | None = None
    error_order: int = 0
    A_X: np.ndarray | None = None
    C_X: np.ndarray | None = None

    def __post_init__(self) -> None:
        for f in ("C", "A", "B", "P", "E", "E3", "A_X", "C_X"):
            v = getattr(self, f)
            if v is not None:
                object.__setattr__(self, f, np.array(v, dtype=float))
        problem = self._problem()
        if problem:
            raise ParameterError(f"Tableau {self.name!r}: {problem}")

    def _problem(self) -> str:
        """The first condition the numbers break, or "" (shapes, nodes, order, error weights, dense output)."""
        S, A, tol = self.B.size, self.A, CHECK_TOL
        if self.B.ndim != 1 or self.C.shape != (S,) or A.ndim != 2 or A.shape[0] != S or A.shape[1] < S - 1:
            return f"C ({self.C.shape}), A ({A.shape}) and B ({self.B.shape}) must be S, S x (S-1 or more), S"
        if not all(np.all(np.isfinite(getattr(self, f))) for f in ("C", "A", "B", "P")):
            return "its numbers must be finite"
        Asq = np.zeros((S, S))
        Asq[:, :min(S, A.shape[1])] = A[:, :S]
        if np.any(np.triu(Asq) != 0) or np.any(A[:, S:] != 0):
            return "A must be strictly lower triangular (an explicit method)"
        if np.abs(Asq.sum(axis=1) - self.C).max() > tol:
            return f"the rows of A must sum to C (off by {np.abs(Asq.sum(axis=1) - self.C).max():.2g})"
        if not isinstance(self.order, int) or not 1 <= self.order <= 8:
            return f"order must be a whole number from 1 to 8 (got {self.order!r})"
        for n in range(1, self.order + 1):
            worst = order_residual(Asq, self.B, n)
            if worst > tol:
                return f"B misses an order condition of order {n} by {worst:.2g}: it is not of order {self.order}"
        return self._dense_problem(S) or self._error_problem(S)

    def _dense_problem(self, S: int) -> str:
        P = self.P
        if P.ndim != 2 or P.shape[0] < S + 1 or P.shape[0] != S + 1 + self.n_extra:
            return f"P must have a row per stage, K_S and the extra stages ({S + 1 + self.n_extra}), got {P.shape}"
        b = np.r_[self.B, np.zeros(P.shape[0] - S)]
        if np.abs(P.sum(axis=1) - b).max() > CHECK_TOL:
            return "the dense output at the step's end must be B's (the rows of P must sum to B)"
        if abs(P[0, 0] - 1.0) > CHECK_TOL or np.abs(P[1:, 0]).max() > CHECK_TOL:
            return "the dense output's slope at the step's start must be f(t, y) (P's first column must be e_0)"
        if self.C_X is not None and (self.A_X is None or self.A_X.shape[0] != self.C_X.size
                                     or np.abs(self.A_X.sum(axis=1) - self.C_X).max() > CHECK_TOL):
            return "the extra stages' rows of A_X must sum to C_X"
        return ""

    def _error_problem(self, S: int) -> str:
        if self.E is None:
            return ""
        if self.E.ndim != 1 or not S <= self.E.size <= S + 1 or not 1 <= self.error_order < self.order:
            return f"E must weigh the {S} stages (and K_S), with 1 <= error_order < order"
        if abs(self.E.sum()) > CHECK_TOL:
            return f"the error weights E must sum to 0 (a difference of two consistent methods; got {self.E.sum():.2g})"
        return ""

    @property
    def fingerprint(self) -> str:
        """A hash of the numbers (kernels of equal tableaux are shared)."""
        h = hashlib.sha1(self.name.encode())
        for f in ("C", "A", "B", "P", "E", "E3", "A_X", "C_X"):
            v = getattr(self, f)
            h.update(b"-" if v is None else np.ascontiguousarray(v, dtype=float).tobytes())
        h.update(f"{self.order},{self.error_order}".encode())
        return h.hexdigest()[:16]

    @property
    def stages(self) -> int:
        return self.B.size

    @property
    def adaptive(self) -> bool:
        return self.E is not None

    @property
    def n_extra(self) -> int:
        return 0 if self.C_X is None else self.C_X.size

    def constants(self) -> dict[str, object]:
        """The names the stepper reads, bound as compile-time constants (:func:`nhtrack.backend.bind`)."""
        S, X = self.stages, self.n_extra
        nk = S + 1 + X
        A = np.zeros((S, nk))
        A[:, :self.A.shape[1]] = self.A
        AX = np.zeros((max(X, 1), nk))
        if X:
            AX[:, :self.A_X.shape[1]] = self.A_X
        return {
            "STAGES": S, "N_EXTRA": X, "NK": nk, "N_DENSE": self.P.shape[1], "ADAPTIVE": self.adaptive,
            "TAB_C": self.C.astype(float), "TAB_A": A, "TAB_B": self.B.astype(float),
            "TAB_E": np.zeros(nk) if self.E is None else np.r_[self.E, np.zeros(nk - self.E.size)],
            "TAB_E3": np.zeros(nk) if self.E3 is None else np.r_[self.E3, np.zeros(nk - self.E3.size)],
            "USE_E3": self.E3 is not None, "ERR_EXP": -1.0 / (self.error_order + 1) if self.adaptive else 0.0,
            "ERR_ORDER": self.error_order, "TAB_CX": np.zeros(max(X, 1)) if not X else self.C_X.astype(float),
            "TAB_AX": AX, "TAB_P": np.r_[self.P, np.zeros((nk - self.P.shape[0], self.P.shape[1]))],
        }


def _dop853_dense() -> np.ndarray:
    """SciPy's DOP853 interpolant ``y_old + x(F0 + (1-x)(F1 + x(F2 + ...)))`` in monomials of x.

    ``F0 = dy``, ``F1 = h f_old - dy``, ``F2 = 2 dy - h (f_new + f_old)``, ``F3.. = h D K`` with
    ``dy = h sum B K``: each ``F_j = h sum_k W[j, k] K_k``.
    """
    S = DOP853.n_stages
    nk = DOP853.D.shape[1]
    B = np.r_[DOP853.B, np.zeros(nk - S)]
    e0, es = np.eye(nk)[0], np.eye(nk)[S]
    W = np.vstack([B, e0 - B, 2 * B - es - e0, DOP853.D])
    x, one_minus_x = np.array([0.0, 1.0]), np.array([1.0, -1.0])
    basis, phi = [], np.array([1.0])
    for j in range(W.shape[0]):                      # phi_j = x^ceil((j+1)/2) (1-x)^floor((j+1)/2)
        phi = poly.polymul(phi, x if j % 2 == 0 else one_minus_x)
        basis.append(np.r_[phi, np.zeros(W.shape[0] + 1 - phi.size)][1:])
    return W.T @ np.array(basis)


def _hermite_dense(B: np.ndarray) -> np.ndarray:
    """Cubic Hermite ``y0 + (x^3 - 2x^2 + x) h f0 + (3x^2 - 2x^3) dy + (x^3 - x^2) h f1`` over ``K_0..K_S``."""
    S = B.size
    P = np.zeros((S + 1, 3))
    P[:S, 1], P[:S, 2] = 3 * B, -2 * B
    P[0] += (1.0, -2.0, 1.0)
    P[S] += (0.0, -1.0, 1.0)
    return P


#: ``dp5``: Dormand-Prince 5(4) on SciPy RK45's coefficients, with a 4th-order dense output
#:
#: :meta hide-value:
DP5 = Tableau("dp5", RK45.order, RK45.C, RK45.A, RK45.B, RK45.P, E=RK45.E,
              error_order=RK45.error_estimator_order)
#: ``dop853``: Dormand-Prince 8(5,3) on SciPy DOP853's coefficients, with a 7th-order dense output
#:
#: :meta hide-value:
DOP853_TABLEAU = Tableau("dop853", DOP853.order, DOP853.C, DOP853.A, DOP853.B, _dop853_dense(), E=DOP853.E5,
                         E3=DOP853.E3, error_order=DOP853.error_estimator_order, A_X=DOP853.A_EXTRA,
                         C_X=DOP853.C_EXTRA)
_RK4_B = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0
#: ``rk4``: the classical fixed-step RK4, with a cubic Hermite dense output
#:
#: :meta hide-value:
RK4 = Tableau("rk4", 4, np.array([0.0, 0.5, 0.5, 1.0]),
              np.array([[0.0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]), _RK4_B,
              _hermite_dense(_RK4_B))

#: ``tsit5``: Tsitouras 5(4) (2011), FSAL, its 4th-order continuous extension as the dense output; the
#: order conditions of the weights (5), of the embedded method (4) and of the extension at every point (4)
#: hold to 1e-13 (tests/test_tableaux.py)
#:
#: :meta hide-value:
TSIT5 = Tableau(
    "tsit5", 5, np.array([0.0, 0.161, 0.327, 0.9, 0.9800255409045097, 1.0]),
    np.array([[0.0, 0, 0, 0, 0, 0],
              [0.161, 0, 0, 0, 0, 0],
              [-0.008480655492356989, 0.335480655492357, 0, 0, 0, 0],
              [2.897153057105493, -6.359448489975075, 4.3622954328695815, 0, 0, 0],
              [5.325864828439257, -11.748883564062828, 7.4955393428898365, -0.09249506636175525, 0, 0],
              [5.86145544294642, -12.92096931784711, 8.159367898576159, -0.071584973281401, -0.028269050394068383,
               0]]),
    np.array([0.09646076681806523, 0.01, 0.4798896504144996, 1.379008574103742, -3.290069515436081,
              2.324710524099774]),
    np.array([[1.0, -2.763706197274826, 2.9132554618219126, -1.0530884977290216],
              [0.0, 0.13169999999999998, -0.2234, 0.1017],
              [0.0, 3.9302962368947516, -5.941033872131505, 2.490627285651253],
              [0.0, -12.411077166933676, 30.33818863028232, -16.548102889244902],
              [0.0, 37.50931341651104, -88.1789048947664, 47.37952196281928],
              [0.0, -27.896526289197286, 65.09189467479366, -34.87065786149661],
              [0.0, 1.5, -4.0, 2.5]]),
    E=np.array([-0.00178001105222577714, -0.0008164344596567469, 0.007880878010261995, -0.1447110071732629,
                0.5823571654525552, -0.45808210592918697, 0.015151515151515152]),
    error_order=4)

#: the methods by name (EngineOptions.method)
#:
#: :meta hide-value:
TABLEAUX: dict[str, Tableau] = {t.name: t for t in (DP5, DOP853_TABLEAU, RK4, TSIT5)}


def method_tableau(method: str | Tableau, owner: str = "EngineOptions.method") -> Tableau:
    """A method given as a name of :data:`TABLEAUX` or as a :class:`Tableau` ("a name or an object")."""
    if isinstance(method, Tableau):
        return method
    if isinstance(method, str) and method in TABLEAUX:
        return TABLEAUX[method]
    raise ParameterError(f"{owner} must be one of {sorted(TABLEAUX)} or a Tableau (got {method!r})")
