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
* ``tsit5``: Tsitouras 5(4), FSAL, with its own 4th-order dense output;
* ``vern7``: Verner's 7(6) "most efficient" pair, with its 7th-order interpolant from five extra stages.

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

__all__ = ["Tableau", "TABLEAUX", "DP5", "DOP853_TABLEAU", "RK4", "TSIT5", "VERN7", "rooted_trees", "order_residual", "method_tableau",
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


def _whole(n: object) -> bool:
    """A whole number (an int or a NumPy integer, not a bool)."""
    return isinstance(n, (int, np.integer)) and not isinstance(n, (bool, np.bool_))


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
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"Tableau name must be a non-empty string (got {self.name!r})")
        for f in ("C", "A", "B", "P", "E", "E3", "A_X", "C_X"):
            v = getattr(self, f)
            if v is not None:
                try:
                    a = np.array(v, dtype=float)
                except (TypeError, ValueError):
                    raise ParameterError(f"Tableau {self.name!r}: {f} must be an array of numbers, rows of one "
                                         f"length (got {type(v).__name__})") from None
                a.flags.writeable = False                # (checked once, compiled in: not edited after)
                object.__setattr__(self, f, a)
        problem = self._problem()
        if problem:
            raise ParameterError(f"Tableau {self.name!r}: {problem}")

    def _problem(self) -> str:
        """The first condition the numbers break, or "" (shapes, nodes, order, error weights, dense output)."""
        S, A, tol = self.B.size, self.A, CHECK_TOL
        if self.B.ndim != 1 or self.C.shape != (S,) or A.ndim != 2 or A.shape[0] != S or A.shape[1] < S - 1:
            return f"C ({self.C.shape}), A ({A.shape}) and B ({self.B.shape}) must be S, S x (S-1 or more), S"
        if not all(np.all(np.isfinite(v)) for f in ("C", "A", "B", "P", "E", "E3", "A_X", "C_X")
                   if (v := getattr(self, f)) is not None):
            return "its numbers must be finite"
        Asq = np.zeros((S, S))
        Asq[:, :min(S, A.shape[1])] = A[:, :S]
        if np.any(np.triu(Asq) != 0) or np.any(A[:, S:] != 0):
            return "A must be strictly lower triangular (an explicit method)"
        if np.abs(Asq.sum(axis=1) - self.C).max() > tol:
            return f"the rows of A must sum to C (off by {np.abs(Asq.sum(axis=1) - self.C).max():.2g})"
        if not _whole(self.order) or not 1 <= self.order <= 8:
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
        if (self.E.ndim != 1 or not S <= self.E.size <= S + 1 or not _whole(self.error_order)
                or not 1 <= self.error_order < self.order):
            return f"E must weigh the {S} stages (and K_S), with a whole error_order, 1 <= error_order < order"
        if self.E3 is not None and self.E3.shape != self.E.shape:
            return f"E3 must weigh what E weighs ({self.E.size} numbers, got {self.E3.shape})"
        if abs(self.E.sum()) > CHECK_TOL:
            return f"the error weights E must sum to 0 (a difference of two consistent methods; got {self.E.sum():.2g})"
        return ""

    @functools.cached_property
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

#: ``vern7``: Verner's "most efficient" 7(6) pair (J. H. Verner, Numerical Algorithms 53 (2010) 383-396, RKV76.IIa):
#: ten stages (the tenth only for the error estimate), the derivative at the step's end, and five extra stages
#: for its 7th-order interpolant. Coefficients from Verner's exact rationals and 40-digit values; the
#: interpolant, given at seven nodes, written in this module's monomial form (solved in 50-digit arithmetic).
#: Order conditions to 7, the embedded method's to 6 and the interpolant's to 7 at every point hold to 1e-13
#: (tests/test_tableaux.py)
#:
#: :meta hide-value:
VERN7 = Tableau(
    "vern7", 7, np.array([0.0, 0.005, 0.10888888888888888, 0.16333333333333333, 0.4555, 0.6095094489978381, 0.884, 0.925, 1.0, 1.0]),
    np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [0.005, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [-1.07679012345679, 1.185679012345679, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [0.04083333333333333, 0.0, 0.1225, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [0.6389139236255726, 0.0, -2.455672638223657, 2.272258714598084, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [-2.6615773750187572, 0.0, 10.804513886456137, -8.3539146573962, 0.820487594956657, 0.0, 0.0, 0.0, 0.0, 0.0],
              [6.067741434696771, 0.0, -24.711273635911084, 20.427517930788895, -1.9061579788166472, 1.006172249242068, 0.0, 0.0, 0.0, 0.0],
              [12.054670076253203, 0.0, -49.75478495046899, 41.142888638604674, -4.461760149974004, 2.042334822239175, -0.09834843665406108, 0.0, 0.0, 0.0],
              [10.138146522881808, 0.0, -42.6411360317175, 35.76384003992257, -4.3480228403929075, 2.0098622683770357, 0.3487490460338272, -0.27143900510483127, 0.0, 0.0],
              [-45.030072034298676, 0.0, 187.3272437654589, -154.02882369350186, 18.56465306347536, -7.141809679295079, 1.3088085781613785, 0.0, 0.0, 0.0]]),
    np.array([0.04715561848627222, 0.0, 0.0, 0.25750564298434153, 0.2621665397741262, 0.15216092656738558, 0.49399691700324844, -0.29430311714032503, 0.0813174723249511, 0.0]),
    np.array([[1.0, -8.366136708817907, 33.45564674491339, -70.50417466572665, 80.67397907967836, -47.49724826833688, 11.28508943677596],
              [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [8.152354267097243e-37, 13.822881552117133, -112.04150066933103, 378.80182330392614, -626.3590532637976, 497.1667710334457, -151.13341631337596],
              [-2.3374745899884743e-36, 14.07307810511366, -114.06947125956815, 385.6582019903894, -637.6962607392367, 506.1655757984283, -153.86895735535242],
              [2.0196117142230587e-36, 8.16798591450387, -66.20568915797485, 223.8352361965341, -370.11761297318577, 293.7774709021209, -89.3052299554309],
              [1.1370425682828737e-37, 26.517713521571906, -214.93958449070786, 726.6906103441299, -1201.602565533699, 953.7610488090023, -289.9332257332943],
              [-2.108066522150536e-36, -15.798166912004106, 128.05219533798348, -432.93248289538707, 715.865561966764, -568.2117438592624, 172.7303332447658],
              [-3.1217864955912553e-37, 4.36511516811192, -35.38148338938862, 119.62148256700969, -197.79735460926827, 156.99984154077703, -47.72628380491679],
              [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
              [-3.6041830384428676e-37, -3.274137494621028, 27.15609115402443, -93.85378772108284, 158.59209585933854, -128.87650569842114, 40.25624390076204],
              [-1.594508935527879e-36, 5.921404526401594, -27.552998537066152, 37.272033018740885, 3.387133200887934, -37.98539394174189, 18.957821732777628],
              [-1.2030595457e-36, 8.487477767791544, -39.493242097657294, 53.42407366300933, 4.8549660153948455, -54.44657346814621, 27.17329811960779],
              [-3.118854717994979e-36, -19.186819751360847, 167.14983136102234, -537.8357359160404, 827.7451797910091, -614.6483785211819, 176.77592303655177],
              [1.4353597236384002e-36, -15.883752349342663, 109.64035230222805, -328.15049709039147, 514.4013813786597, -403.4939189483438, 123.4864347071902],
              [-4.7981148570441864e-36, -18.84664333946508, 144.22985270152228, -462.026782795111, 728.0525498274546, -552.71094537834, 161.3019689839392]]),
    E=np.array([0.0025470118799310456, 0.0, 0.0, -0.00965839487279575, 0.0420647097563969, -0.0666822437469301, 0.26500974646212816, -0.29430311714032503, 0.0813174723249511, -0.020295184663356284, 0.0]),
    error_order=6,
    A_X=np.array([[0.04608828480030098, 0.0, 0.0, 0.26095211559122217, 0.2593539886572149, 0.10712848532313586, -0.07335737007803501, 0.09516817597231149, -0.05557470923733998, 0.0, 0.03190366547506434, 0.0, 0.0, 0.0, 0.0],
              [0.05837333975598387, 0.0, 0.0, 0.08577524236694001, -0.03429204581002123, -0.02818259731103036, -0.02078116148802372, -0.0036707401444410195, 0.011406452584364688, 0.0, -0.002750153913374408, 0.05912166395960217, 0.0, 0.0, 0.0],
              [0.037816201678944845, 0.0, 0.0, 0.031346785326310744, 0.02225110077526238, 0.009958131955421001, 0.015223096043899926, -0.007547047454118317, 0.0013158882065466297, 0.0, -0.002347519033359897, -0.024269839327928092, 0.16625320182902079, 0.0, 0.0],
              [0.05345075085525607, 0.0, 0.0, 0.34301733821384506, 0.20767427262033986, 0.07722675619395836, 0.00013272687985611353, 0.022219958202462402, -0.017410228868402326, 0.0, 0.0071975937699150306, -0.08645504868462665, -0.07705411918260392, 0.0, 0.0],
              [0.05681087911635884, 0.0, 0.0, 0.36852219016184323, 0.22940605301030753, 0.08854425014313802, 0.02937879283098644, 0.005463456745004648, -0.01311750049635595, 0.0, 0.005109093689745297, 0.12419640895877533, -0.1043136241598034, 0.0, 0.0]]),
    C_X=np.array([0.6716626365038747, 0.125, 0.25, 0.53, 0.79]))

#: the methods by name (EngineOptions.method)
#:
#: :meta hide-value:
TABLEAUX: dict[str, Tableau] = {t.name: t for t in (DP5, DOP853_TABLEAU, RK4, TSIT5, VERN7)}


def method_tableau(method: str | Tableau, owner: str = "EngineOptions.method") -> Tableau:
    """A method given as a name of :data:`TABLEAUX` or as a :class:`Tableau` ("a name or an object")."""
    if isinstance(method, Tableau):
        return method
    if isinstance(method, str) and method in TABLEAUX:
        return TABLEAUX[method]
    raise ParameterError(f"{owner} must be one of {sorted(TABLEAUX)} or a Tableau (got {method!r})")
