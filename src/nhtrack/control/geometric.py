"""The hierarchical geometric controller of Section 5, Eqs. (27)-(37).

:func:`geometric_law` is the hot function: plain floats in, a tuple out, with
the same rules as :mod:`nhtrack.model.auv` (numba-compilable, rebindable to
SymPy/CasADi). :class:`GeometricController` bundles it with gains, the
controller's own model of the vehicle and a terminal policy.

The heading reference ``q3r`` is kept as a unit vector on S^1 (the paper's
``angle``, Eq. (30)): ``(cos q3r, sin q3r) = w / |w|``, with
``w = y_r' - K1 e1``. Then ``sin theta`` and ``cos theta`` of
``theta = q3 - q3r`` come from products, without atan2 or wrapping.

Derivatives of the references (NOTES 4)::

    e1'  = v1 (cos q3, sin q3) - y_r'
    w'   = y_r''  - K1 e1'
    w''  = y_r''' - K1 (y'' - y_r''),  y'' = uhat1 (c, s) + v1 v2 (-s, c)
    v1r' = w.w' / |w|
    q3r' = (w x w') / |w|^2
    q3r''= (w x w'') / |w|^2 - 2 (w x w')(w.w') / |w|^4

There is no algebraic loop: uhat1 (34) does not depend on uhat2.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import atan2, cos, sin, sqrt  # noqa: F401  (rebound by the symbolic backends)
from typing import Any, NamedTuple

import numpy as np

from ..errors import ParameterError
from ..model.auv import feedback_linearization, thrust_allocation
from ..params import (DEFAULT_GAINS, G_K2, G_K3, G_K4, G_K11, G_K12, G_K21, G_K22, AUVParams,
                      Gains)
from .terminal import NoTerminal, TerminalPolicy

__all__ = ["geometric_law", "lyapunov_V", "lyapunov_W", "GeometricController", "ControlOutput",
           "ControllerState", "MODE_TRACK", "MODE_HOLD"]

MODE_TRACK = 0
MODE_HOLD = 1

# indices into the tuple returned by geometric_law
(L_UH1, L_UH2, L_E11, L_E12, L_V1R, L_C3R, L_S3R, L_SINTH, L_COSTH, L_THD, L_WN) = range(11)


def geometric_law(q1, q2, q3, v1, v2, yr1, yr2, yd1, yd2, ydd1, ydd2, yddd1, yddd2, g, mode, q3h):
    """Hierarchical law (27)-(36): returns uhat and the loop diagnostics.

    Parameters
    ----------
    q1, q2, q3, v1, v2 : float
        Reduced state of (24)-(25).
    yr*, yd*, ydd*, yddd* : float
        Reference y_r and its first three time derivatives.
    g : sequence of float
        Packed gains ``[K11, K12, K21, K22, k2, k3, k4]``.
    mode : int
        ``MODE_TRACK`` (the law as printed) or ``MODE_HOLD`` (terminal hold:
        heading reference frozen at ``q3h``, signed speed, see
        :class:`nhtrack.control.terminal.TerminalHold`).
    q3h : float
        Held heading, used in ``MODE_HOLD`` only.

    Returns
    -------
    tuple
        ``(uhat1, uhat2, e11, e12, v1r, cos q3r, sin q3r, sin theta, cos theta,
        theta', |w|)``.
    """
    K11, K12, K21, K22 = g[G_K11], g[G_K12], g[G_K21], g[G_K22]
    k2, k3, k4 = g[G_K2], g[G_K3], g[G_K4]
    c, s = cos(q3), sin(q3)
    e11, e12 = q1 - yr1, q2 - yr2                              # (27)
    w1 = yd1 - (K11 * e11 + K12 * e12)                         # (29)
    w2 = yd2 - (K21 * e11 + K22 * e12)
    ed1, ed2 = v1 * c - yd1, v1 * s - yd2                      # e1' by (24)
    wd1 = ydd1 - (K11 * ed1 + K12 * ed2)
    wd2 = ydd2 - (K21 * ed1 + K22 * ed2)
    wn2 = w1 * w1 + w2 * w2
    wn = sqrt(wn2)
    if mode == MODE_HOLD:
        c3r, s3r = cos(q3h), sin(q3h)
        v1r = c3r * w1 + s3r * w2                              # signed projection of w
        v1rd = c3r * wd1 + s3r * wd2
        uh1 = -k2 * (v1 - v1r) + v1rd                          # (34)
        q3rd = 0.0 * v1
        q3rdd = 0.0 * v1
    else:
        iw = 1.0 / wn                                          # one division, reused
        iw2 = iw * iw
        c3r, s3r = w1 * iw, w2 * iw                            # q3r = angle(w), (30)
        v1r = wn                                               # (30)
        dot = w1 * wd1 + w2 * wd2
        crs = w1 * wd2 - w2 * wd1
        v1rd = dot * iw
        q3rd = crs * iw2
        uh1 = -k2 * (v1 - v1r) + v1rd                          # (34)
        edd1 = uh1 * c - v1 * v2 * s - ydd1                    # y'' - y_r'' (NOTES 4)
        edd2 = uh1 * s + v1 * v2 * c - ydd2
        wdd1 = yddd1 - (K11 * edd1 + K12 * edd2)
        wdd2 = yddd2 - (K21 * edd1 + K22 * edd2)
        q3rdd = ((w1 * wdd2 - w2 * wdd1) - 2.0 * crs * dot * iw2) * iw2
    sin_th = s * c3r - c * s3r                                 # sin(q3 - q3r)
    cos_th = c * c3r + s * s3r                                 # cos(q3 - q3r)
    thd = v2 - q3rd
    uh2 = q3rdd - thd * cos_th - k4 * (thd + sin_th) - k3 * sin_th   # (36), x5r'' = q3r''
    return uh1, uh2, e11, e12, v1r, c3r, s3r, sin_th, cos_th, thd, wn


def lyapunov_V(sin_th, cos_th, thd, k3):
    """Morse-Lyapunov function (35): ``k3 (1 - cos th) + (th' + sin th)^2 / 2``."""
    r = thd + sin_th
    return k3 * (1.0 - cos_th) + 0.5 * r * r


def lyapunov_W(sin_th, thd, k3, k4):
    """``W = k3 sin^2 th + k4 (th' + sin th)^2`` with ``V' = -W``, Eq. (37)."""
    r = thd + sin_th
    return k3 * sin_th * sin_th + k4 * r * r


def _auv_feedback_args(q, v, eta2, uh1, uh2, p):
    return v[0], eta2, v[1], uh1, uh2, p


def _generated_feedback_args(q, v, eta2, uh1, uh2, p):
    return q, v, (uh1, uh2), p


class ControllerState(NamedTuple):
    """Discrete controller state, passed explicitly (hybrid terminal logic)."""

    mode: int = MODE_TRACK
    q3_hold: float = 0.0


class ControlOutput(NamedTuple):
    """Everything the controller computes at one instant."""

    uhat: tuple[float, float]
    ubar: tuple[float, float]
    u: tuple[float, float]
    e1: tuple[float, float]
    v1r: float
    q3r: float
    theta: float
    theta_dot: float
    V: float
    W: float
    w_norm: float


@dataclass(frozen=True)
class GeometricController:
    """Hierarchical geometric position-tracking controller (Section 5).

    Parameters
    ----------
    gains : Gains
        k1 (scalar or 2x2), k2, k3, k4.
    model : AUVParams or BoundModel
        The controller's model of the vehicle, used by the feedback (22). It may
        differ from the plant's parameters (robustness studies). A generated
        model (:meth:`nhtrack.model.codegen.CompiledModel.bind`) of a system whose
        reduced kinematics are the unicycle's works too; its ``u`` is then the
        system's own input, with no thrust allocation (8).
    terminal : TerminalPolicy
        What to do at a constant reference: :class:`NoTerminal` (the law as
        printed) or :class:`TerminalHold`.

    Examples
    --------
    >>> ctrl = GeometricController()
    >>> out = ctrl.evaluate(0.0, (0, 0, 0), (0, 0), 0.0,
    ...                     (5, -5, 0, 0, 0, 0, 0, 0), ControllerState())
    >>> [round(x, 3) for x in out.e1], round(out.v1r, 4), round(out.q3r, 4)
    ([-5, 5], 7.0711, -0.7854)
    """

    gains: Gains = DEFAULT_GAINS
    model: Any = field(default_factory=AUVParams)
    terminal: TerminalPolicy = field(default_factory=NoTerminal)

    def __post_init__(self) -> None:
        if not isinstance(self.gains, Gains):
            raise ParameterError("GeometricController.gains must be a Gains; build one with Gains(k1, k2, k3, k4)")
        # tuples of Python floats: fast indexing, and 1/0 raises instead of giving nan
        object.__setattr__(self, "_g", tuple(self.gains.to_array().tolist()))
        if isinstance(self.model, AUVParams):
            p = tuple(self.model.to_array().tolist())
            object.__setattr__(self, "_p", p)
            object.__setattr__(self, "_fl_pure", (feedback_linearization, _auv_feedback_args))
            object.__setattr__(self, "_phys", thrust_allocation)
        elif hasattr(self.model, "feedback_ubar"):
            if not self.model.model.fits_unicycle:
                raise ParameterError(f"model {self.model.model.name!r}: its reduced kinematics are not "
                                     "(v1 cos q3, v1 sin q3, v2), so the geometric controller does not apply")
            object.__setattr__(self, "_p", self.model.p)
            object.__setattr__(self, "_fl_pure", (self.model.model.feedback, _generated_feedback_args))
            object.__setattr__(self, "_phys", lambda a, b: (a, b))
        else:
            raise ParameterError("GeometricController.model must be an AUVParams or a bound generated model")
        fn, args = self._fl_pure  # type: ignore[attr-defined]
        p = self._p  # type: ignore[attr-defined]
        object.__setattr__(self, "_fl", lambda q, v, e2, a, b: fn(*args(q, v, e2, a, b, p)))

    def ubar_symbolic(self, q, v, eta2, ref, mode: int, q3h, backend: str = "casadi"):
        """The law and the feedback (22) evaluated on symbols of ``backend``.

        The same source as the numeric path, rebound by :func:`nhtrack.backend.rebind`.
        """
        from ..backend import rebind
        r = rebind(geometric_law, backend)(q[0], q[1], q[2], v[0], v[1], *ref, self._g, mode, q3h)  # type: ignore[attr-defined]
        fn, args = self._fl_pure  # type: ignore[attr-defined]
        return rebind(fn, backend)(*args(q, v, eta2, r[L_UH1], r[L_UH2], self._p))  # type: ignore[attr-defined]

    @property
    def packed_gains(self) -> np.ndarray:
        """Gains packed for the hot math (layout ``G_*``); a cached array, do not modify."""
        if "_ga" not in self.__dict__:
            object.__setattr__(self, "_ga", np.array(self._g))  # type: ignore[attr-defined]
        return self.__dict__["_ga"]

    @property
    def packed_model(self) -> np.ndarray:
        """Controller model packed for the hot math (layout ``P_*``); a cached array, do not modify."""
        if "_pa" not in self.__dict__:
            object.__setattr__(self, "_pa", np.array(self._p))  # type: ignore[attr-defined]
        return self.__dict__["_pa"]

    def initial_state(self) -> ControllerState:
        return ControllerState()

    def law(self, q, v, ref, state: ControllerState) -> tuple:
        """Raw output of :func:`geometric_law` for state ``(q, v)`` and reference values."""
        return geometric_law(q[0], q[1], q[2], v[0], v[1], *ref, self._g,  # type: ignore[attr-defined]
                             state.mode, state.q3_hold)

    def ubar(self, q, v, eta2, ref, state: ControllerState) -> tuple[float, float]:
        """Allocation (22): the physical control ``ubar`` (hot path of simulate)."""
        r = self.law(q, v, ref, state)
        return self._fl(q, v, eta2, r[L_UH1], r[L_UH2])  # type: ignore[attr-defined]

    def evaluate(self, t, q, v, eta2, ref, state: ControllerState) -> ControlOutput:
        """Full output with diagnostics (e1, v1r, q3r, theta, V, W, thrust (8))."""
        r = self.law(q, v, ref, state)
        ub = self._fl(q, v, eta2, r[L_UH1], r[L_UH2])  # type: ignore[attr-defined]
        k3, k4 = self.gains.k3, self.gains.k4
        return ControlOutput(
            uhat=(r[L_UH1], r[L_UH2]), ubar=ub, u=self._phys(*ub),  # type: ignore[attr-defined]
            e1=(r[L_E11], r[L_E12]), v1r=r[L_V1R], q3r=atan2(r[L_S3R], r[L_C3R]),
            theta=atan2(r[L_SINTH], r[L_COSTH]), theta_dot=r[L_THD],
            V=lyapunov_V(r[L_SINTH], r[L_COSTH], r[L_THD], k3),
            W=lyapunov_W(r[L_SINTH], r[L_THD], k3, k4), w_norm=r[L_WN])
