"""Explicit Runge-Kutta methods as data: a Butcher tableau, an error estimate and a dense output.

One stepper (:mod:`nhtrack.solvers.engine`) runs every method here; a method
is only its :class:`Tableau`. The coefficients of the adaptive pairs are
SciPy's own (the class attributes of ``scipy.integrate.RK45`` and
``DOP853``), so the compiled engine and the SciPy reference integrate with the
same numbers:

* ``dp5``: Dormand-Prince 5(4), SciPy RK45's error control, 4th-order dense output;
* ``dop853``: Dormand-Prince 8(5,3), SciPy DOP853's combined error norm, 7th-order
  dense output from three extra stages;
* ``rk4``: classical fixed-step RK4 with a cubic Hermite dense output.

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

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as poly
from scipy.integrate import DOP853, RK45

__all__ = ["Tableau", "TABLEAUX", "DP5", "DOP853_TABLEAU", "RK4"]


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

#: the methods by name (EngineOptions.method)
#:
#: :meta hide-value:
TABLEAUX: dict[str, Tableau] = {t.name: t for t in (DP5, DOP853_TABLEAU, RK4)}
