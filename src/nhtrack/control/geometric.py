"""The hierarchical geometric controller of Section 5, Eqs. (27)-(37).

:func:`geometric_law` is the hot function: plain floats in, a tuple out, with
the same rules as :mod:`nhtrack.vehicles.auv.model` (numba-compilable,
rebindable to SymPy/CasADi). :class:`GeometricController` bundles it with the
gains, the controller's own model of the vehicle (the feedback (22)) and a
terminal policy, behind the :class:`nhtrack.protocols.Controller` interface.

The heading reference ``q3r`` is kept as a unit vector on S^1 (the paper's
``angle``, Eq. (30)): ``(cos q3r, sin q3r) = w / |w|``, with
``w = y_r' - K1 e1``. Then ``sin theta`` and ``cos theta`` of
``theta = q3 - q3r`` come from products, without atan2 or wrapping.

Derivatives of the references (docs/paper-notes.md §4)::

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
from typing import Any, ClassVar

import numpy as np

from ..backend import bind
from ..errors import ParameterError
from ..protocols import TerminalPolicy
from ..slots import Slot
from ..structs import compound
from ..vehicles.auv.params import AUVParams
from .gains import DEFAULT_GAINS, Gains, GainsHot
from .modelled import ModelledController
from .terminal import MODE_HOLD, NoTerminal, TerminalHot

# -- slots (nhtrack.slots): the vehicle model's feedback and actuation; bound in
#    GeometricController.__post_init__ --
model_feedback: Any = Slot("model_feedback")
model_physical: Any = Slot("model_physical")


__all__ = ["geometric_law", "geometric_signals", "lyapunov_V", "lyapunov_W", "GeometricController", "DIAG_NAMES",
           "SIGNAL_NAMES"]

#: the law's diagnostics, in the order :func:`geometric_law` returns them
DIAG_NAMES = ("uhat1", "uhat2", "e11", "e12", "v1r", "c3r", "s3r", "sin_th", "cos_th", "theta_dot", "w_norm")
#: the series :func:`geometric_signals` computes on the stored samples
SIGNAL_NAMES = ("q3r", "theta", "V", "W", "u1", "u2")


def geometric_law(q1, q2, q3, v1, v2, yr1, yr2, yd1, yd2, ydd1, ydd2, yddd1, yddd2, g, mode, q3h):
    """Hierarchical law (27)-(36): returns uhat and the loop diagnostics.

    Parameters
    ----------
    q1, q2, q3, v1, v2 : float
        Reduced state of (24)-(25).
    yr*, yd*, ydd*, yddd* : float
        Reference y_r and its first three time derivatives.
    g : GainsHot
        The gains, read by name (``g.k11`` .. ``g.k4``).
    mode : float
        ``MODE_TRACK`` (0, the law as printed) or ``MODE_HOLD`` (1, terminal
        hold: heading reference frozen at ``q3h``, signed speed, see
        :class:`nhtrack.control.terminal.TerminalHold`).
    q3h : float
        Held heading, used in ``MODE_HOLD`` only.

    Returns
    -------
    tuple
        ``(uhat1, uhat2, e11, e12, v1r, cos q3r, sin q3r, sin theta, cos theta,
        theta', |w|)``.
    """
    K11, K12, K21, K22 = g.k11, g.k12, g.k21, g.k22
    k2, k3, k4 = g.k2, g.k3, g.k4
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
        edd1 = uh1 * c - v1 * v2 * s - ydd1                    # y'' - y_r'' (docs/paper-notes.md §4)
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


def geometric_signals(diag, u, p):
    """The result's series from the diagnostics: q3r, theta (wrapped), V (35), W (37) and the physical u (8)."""
    sin_th, cos_th, thd = diag[7], diag[8], diag[9]
    u1, u2 = model_physical(u)
    return (atan2(diag[6], diag[5]), atan2(sin_th, cos_th), lyapunov_V(sin_th, cos_th, thd, p.gains.k3),
            lyapunov_W(sin_th, thd, p.gains.k3, p.gains.k4), u1, u2)


def geometric_control(t, m, r, xc, cs, p):
    """The controller's hot law: (27)-(36) on the measurement, then the model's feedback (22)."""
    o = geometric_law(m[0], m[1], m[2], m[3], m[4], r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], p.gains,
                      cs[0], cs[1])
    u = model_feedback(m, o[0], o[1], p.model)
    return u, (), o


def geometric_initial(p):
    """Tracking mode, no held heading."""
    return 0.0, 0.0


@dataclass(frozen=True)
class GeometricController(ModelledController):
    """Hierarchical geometric position-tracking controller (Section 5), registered as ``geometric``.

    Parameters
    ----------
    gains : Gains
        k1 (scalar or 2x2), k2, k3, k4.
    model : AUVParams or VehicleModel
        The controller's model of the vehicle, used by the feedback (22). It may
        differ from the plant's parameters (robustness studies). A generated
        model (:meth:`nhtrack.vehicles.symbolic.codegen.CompiledModel.bind`) of
        a system whose reduced kinematics are the unicycle's works too.
    terminal : TerminalPolicy
        What to do at a constant reference: :class:`NoTerminal` (the law as
        printed) or :class:`TerminalHold`.

    Examples
    --------
    >>> ctrl = GeometricController()
    >>> s = ctrl.evaluate((0, 0, 0, 0, 0, 0), (5, -5, 0, 0, 0, 0, 0, 0))
    >>> [round(x, 3) for x in s["e1"]], round(s["v1r"], 4), round(s["q3r"], 4)
    ([-5.0, 5.0], 7.0711, -0.7854)
    """

    gains: Gains = DEFAULT_GAINS
    model: Any = field(default_factory=AUVParams)
    terminal: Any = field(default_factory=NoTerminal)
    name: ClassVar[str] = "geometric"
    n_state: ClassVar[int] = 0
    n_discrete: ClassVar[int] = 2
    diag_names: ClassVar[tuple[str, ...]] = DIAG_NAMES
    signal_names: ClassVar[tuple[str, ...]] = SIGNAL_NAMES
    series: ClassVar[dict[str, tuple[str, ...]]] = {"uhat": ("uhat1", "uhat2"), "u": ("u1", "u2")}
    requires_unicycle: ClassVar[bool] = True
    singular_at_target: ClassVar[bool] = True          # q3r = angle(w), w = -K1 e1 at a point
    heading_cosine: ClassVar[str] = "cos_th"           # cos(q3 - q3r): the metric visited_pi reads it
    heading_reference: ClassVar[tuple[str, ...]] = ("c3r", "s3r")   # q3r = angle(w) of (30): x0.theta0
    hot_initial = staticmethod(geometric_initial)

    def __post_init__(self) -> None:
        if not isinstance(self.gains, Gains):
            raise ParameterError("GeometricController.gains must be a Gains; build one with Gains(k1, k2, k3, k4)")
        self._adopt_model()
        if not isinstance(self.terminal, TerminalPolicy):
            raise ParameterError("GeometricController.terminal must be NoTerminal() or TerminalHold(...) "
                                 f"(got {type(self.terminal).__name__})")
        object.__setattr__(self, "_law", bind(geometric_control, model_feedback=self.model.hot_feedback))
        object.__setattr__(self, "_signals", bind(geometric_signals, model_physical=self.model.hot_physical))

    def hot_params(self):
        m = self.model.hot_params()
        return compound("GeometricParams", {"gains": GainsHot, "model": type(m), "terminal": TerminalHot})(
            self.gains.hot(), m, self.terminal.hot_params())

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def evaluate(self, m, r, cs=(0.0, 0.0)) -> dict[str, Any]:
        """The law's outputs at one instant (measurement ``m``, reference values ``r``), as named values:
        every diagnostic and signal, ``uhat`` and ``u`` as pairs, ``e1`` and ``ubar``."""
        p = self.hot_params()
        u, _dxc, o = self._law(0.0, tuple(m), tuple(r), (), tuple(cs), p)
        named = dict(zip(DIAG_NAMES + SIGNAL_NAMES, (float(v) for v in o + tuple(self._signals(o, u, p)))))
        groups = {k: [named[c] for c in cols] for k, cols in self.series.items()}
        return dict(named, **groups, e1=(named["e11"], named["e12"]), ubar=tuple(float(x) for x in u))
