"""Classic tracking laws for unicycle-type vehicles, carried to the reduced model ``v' = uhat``.

Each law reads the unicycle measurement ``(q1, q2, q3, v1, v2)`` (position,
heading, forward speed, turn rate) and the reference values ``r``, and
returns ``uhat``; the controller's vehicle model turns it into the plant's
inputs (for the AUV, the feedback (22), then the thrust (8)). So every law
here runs on every AUV plant, with the plant options, and on generated
systems whose reduced kinematics are the unicycle's (docs/baselines.md).

Shared notation (docs/baselines.md §1): the reference heading
``theta_r = angle(y_r')``, speed ``v_r = |y_r'|`` and turn rate
``omega_r = (y_r' x y_r'') / v_r^2``; the posture error in the vehicle frame
``e_x = c dx + s dy``, ``e_y = -s dx + c dy`` (``d = y_r - q``, ``c, s`` of
``q3``) and ``e_theta = wrap(theta_r - q3)``. Where the reference is at rest
(``v_r = 0``, a point) ``theta_r`` has no value: the laws then see
``e_theta = 0`` and ``omega_r = 0`` (a regularised ``1 / v_r``; exact for
``v_r`` above 0.07 m/s), and what each law does there is what Brockett's
condition allows a smooth time-invariant law to do (docs/compare.md).

The hot functions follow :mod:`nhtrack.protocols`: plain floats in, tuples
out, math names only (``fmax``, ``copysign``, ``sinc`` and ``dsinc`` of
:mod:`nhtrack.backend` where a law needs a branch), so they compile with
numba and rebind to CasADi.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from math import atan2, copysign, cos, hypot, sin  # noqa: F401  (rebound by the symbolic backends)
from typing import Any, ClassVar

import numpy as np

from ..backend import bind, dsinc, fmax, sinc  # noqa: F401  (hot math names)
from ..errors import ParameterError
from ..slots import Slot
from ..structs import compound, struct
from ..validate import finite, positive
from ..vehicles.auv.params import AUVParams
from .modelled import ModelledController
from .terminal import NoTerminal, TerminalHot

# -- slots (nhtrack.slots): the vehicle model's feedback and actuation, a subclass's law; bound in
#    LiftedController.__post_init__ --
law: Any = Slot("law")
model_feedback: Any = Slot("model_feedback")
model_physical: Any = Slot("model_physical")


__all__ = ["KanayamaController", "SamsonController", "DFLController", "BacksteppingController",
           "reference_motion", "posture_error", "BASELINE_DIAG_NAMES"]

#: below this reference speed [m/s] the reference heading is taken as the vehicle's own
V_EPS = 1e-9
#: the diagnostics every baseline reports first, in this order
BASELINE_DIAG_NAMES = ("uhat1", "uhat2", "ex", "ey", "etheta", "v_cmd", "w_cmd")


# -- shared hot math ------------------------------------------------------------------------------------
def reference_motion(yd1, yd2, ydd1, ydd2, yddd1, yddd2):
    """Heading, speed and turn rate of the reference, with their derivatives (docs/baselines.md §1).

    Returns ``(cos theta_r, sin theta_r, v_r, omega_r, v_r', omega_r')``. At
    rest the direction is ``(0, 0)`` and the rates are 0 (no division by zero).
    """
    vr = hypot(yd1, yd2)
    vreg = hypot(vr, V_EPS)                   # = vr exactly for vr > 0.07 m/s (relative 5e-19 / vr^2 below)
    ivr = 1.0 / vreg
    dot = yd1 * ydd1 + yd2 * ydd2
    crs = yd1 * ydd2 - yd2 * ydd1
    crs3 = yd1 * yddd2 - yd2 * yddd1
    iv2 = ivr * ivr
    return (yd1 * ivr, yd2 * ivr, vr, crs * iv2, dot * ivr,
            crs3 * iv2 - 2.0 * crs * dot * iv2 * iv2)


def posture_error(q1, q2, q3, yr1, yr2, cr, sr):
    """Kanayama's posture error ``(e_x, e_y, e_theta)`` in the vehicle frame; ``e_theta`` in (-pi, pi]."""
    c, s = cos(q3), sin(q3)
    dx, dy = yr1 - q1, yr2 - q2
    return c * dx + s * dy, -s * dx + c * dy, atan2(sr * c - cr * s, cr * c + sr * s)


def speed_loop(v1, v2, v_cmd, w_cmd, v_ff, w_ff, kv, kw):
    """A kinematic law's ``(v, omega)`` lifted to ``v' = uhat``: first-order loops with feedforward."""
    return v_ff + kv * (v_cmd - v1), w_ff + kw * (w_cmd - v2)


# -- Kanayama et al. 1990 ---------------------------------------------------------------------------------
def kanayama_law(m, r, g):
    """Kanayama, Kimura, Miyazaki, Noguchi (ICRA 1990), Eq. (9), lifted by :func:`speed_loop`.

    ``v = v_r cos e_theta + k_x e_x``, ``omega = omega_r + v_r (k_y e_y + k_theta sin e_theta)``.
    """
    cr, sr, vr, wr, vrd, wrd = reference_motion(r[2], r[3], r[4], r[5], r[6], r[7])
    ex, ey, eth = posture_error(m[0], m[1], m[2], r[0], r[1], cr, sr)
    v_cmd = vr * cos(eth) + g.kx * ex
    w_cmd = wr + vr * (g.ky * ey + g.ktheta * sin(eth))
    uh1, uh2 = speed_loop(m[3], m[4], v_cmd, w_cmd, vrd, wrd, g.kv, g.kw)
    return uh1, uh2, ex, ey, eth, v_cmd, w_cmd


# -- De Luca, Oriolo, Samson 1998 ---------------------------------------------------------------------------
def samson_law(m, r, g):
    """Samson's nonlinear law (De Luca, Oriolo, Samson 1998, Sect. 4.2.2), lifted by :func:`speed_loop`.

    ``v = v_r cos e_theta + k1 e_x``, ``omega = omega_r + k2 v_r sinc(e_theta) e_y + k3 e_theta``,
    scheduled ``k1 = k3 = 2 zeta sqrt(omega_r^2 + b v_r^2)``, ``k2 = b``.
    """
    cr, sr, vr, wr, vrd, wrd = reference_motion(r[2], r[3], r[4], r[5], r[6], r[7])
    ex, ey, eth = posture_error(m[0], m[1], m[2], r[0], r[1], cr, sr)
    k13 = 2.0 * g.zeta * hypot(wr, vr * g.sqrt_b)
    v_cmd = vr * cos(eth) + k13 * ex
    w_cmd = wr + g.b * vr * sinc(eth) * ey + k13 * eth
    uh1, uh2 = speed_loop(m[3], m[4], v_cmd, w_cmd, vrd, wrd, g.kv, g.kw)
    return uh1, uh2, ex, ey, eth, v_cmd, w_cmd


# -- Jiang & Nijmeijer 1997 -----------------------------------------------------------------------------------
def backstepping_law(m, r, g):
    """Backstepping (Jiang & Nijmeijer, Automatica 1997) through ``v' = uhat`` (docs/baselines.md §4).

    Kinematic step (their tracking law): ``v_d = v_r cos e_theta + c1 e_x``,
    ``omega_d = omega_r + gamma v_r e_y sinc(e_theta) + c2 e_theta`` make
    ``V1 = (e_x^2 + e_y^2)/2 + e_theta^2/(2 gamma)`` decrease. Dynamic step, on
    ``z1 = v1 - v_d``, ``z2 = v2 - omega_d``: ``uhat1 = v_d' + e_x - c3 z1``,
    ``uhat2 = omega_d' + e_theta - c4 z2``, so that ``V = V1 + z1^2/2 + z2^2/(2 gamma)`` has
    ``V' = -(c1 e_x^2 + c2 e_theta^2 / gamma + c3 z1^2 + c4 z2^2 / gamma)``.
    Returns the diagnostics and, last, ``V`` and ``-V'``.
    """
    cr, sr, vr, wr, vrd, wrd = reference_motion(r[2], r[3], r[4], r[5], r[6], r[7])
    ex, ey, eth = posture_error(m[0], m[1], m[2], r[0], r[1], cr, sr)
    v1, v2 = m[3], m[4]
    ce, se, sc = cos(eth), sin(eth), sinc(eth)
    v_d = vr * ce + g.c1 * ex
    w_d = wr + g.gamma * vr * ey * sc + g.c2 * eth
    ex_dot = v2 * ey - v1 + vr * ce
    ey_dot = -v2 * ex + vr * se
    eth_dot = wr - v2
    v_d_dot = vrd * ce - vr * se * eth_dot + g.c1 * ex_dot
    w_d_dot = (wrd + g.gamma * ((vrd * ey + vr * ey_dot) * sc + vr * ey * dsinc(eth) * eth_dot)
               + g.c2 * eth_dot)
    z1, z2 = v1 - v_d, v2 - w_d
    uh1 = v_d_dot + ex - g.c3 * z1
    uh2 = w_d_dot + eth - g.c4 * z2
    lyap = 0.5 * (ex * ex + ey * ey) + 0.5 * eth * eth / g.gamma + 0.5 * z1 * z1 + 0.5 * z2 * z2 / g.gamma
    decay = g.c1 * ex * ex + g.c2 * eth * eth / g.gamma + g.c3 * z1 * z1 + g.c4 * z2 * z2 / g.gamma
    return uh1, uh2, ex, ey, eth, v_d, w_d, lyap, decay


# -- Oriolo, De Luca, Vendittelli 2002 -------------------------------------------------------------------
def dfl_law(m, r, zeta, g):
    """Dynamic feedback linearization (Oriolo, De Luca, Vendittelli 2002) on ``v' = uhat``.

    ``zeta = uhat1`` is the controller's state and ``zeta' = a`` its new input.
    Then ``y''' = [[c, -v1 s], [s, v1 c]] (a, uhat2) + 2 zeta v2 (-s, c) - v1 v2^2 (c, s)``
    (docs/baselines.md §3), and ``y''' = y_r''' + k2 (y_r'' - y'') + k1 (y_r' - y') + k0 (y_r - y)``
    makes the error linear with the chosen poles. The matrix is singular at
    ``v1 = 0``: its ``v1`` is ``max(v1, v_min)`` (the law assumes forward
    motion; it stays bounded and continuous, and the error is linear where
    ``v1 >= v_min``). Returns the diagnostics, ``a`` and the low-speed flag.
    """
    c, s = cos(m[2]), sin(m[2])
    v1, v2 = m[3], m[4]
    yd1, yd2 = v1 * c, v1 * s
    ydd1 = zeta * c - v1 * v2 * s
    ydd2 = zeta * s + v1 * v2 * c
    mu1 = r[6] + g.k2 * (r[4] - ydd1) + g.k1 * (r[2] - yd1) + g.k0 * (r[0] - m[0])
    mu2 = r[7] + g.k2 * (r[5] - ydd2) + g.k1 * (r[3] - yd2) + g.k0 * (r[1] - m[1])
    b1 = mu1 + 2.0 * zeta * v2 * s + v1 * v2 * v2 * c
    b2 = mu2 - 2.0 * zeta * v2 * c + v1 * v2 * v2 * s
    v_safe = fmax(v1, g.v_min)                              # continuous: no sign flip at v1 = 0
    accel = c * b1 + s * b2
    uh2 = (-s * b1 + c * b2) / v_safe
    low = 0.5 + 0.5 * copysign(1.0, g.v_min - v1)           # 1 below v_min (branch-free: CasADi rebinds it)
    cr, sr, _vr, _wr, _vrd, _wrd = reference_motion(r[2], r[3], r[4], r[5], r[6], r[7])
    ex, ey, eth = posture_error(m[0], m[1], m[2], r[0], r[1], cr, sr)
    return zeta, uh2, ex, ey, eth, accel, low


# -- the controllers' hot interface -----------------------------------------------------------------------
def lifted_control(t, m, r, xc, cs, p):
    """A stateless law on the measurement, then the model's feedback (the name ``law`` is bound per class)."""
    o = law(m, r, p.gains)
    return model_feedback(m, o[0], o[1], p.model), (), o


def dfl_control(t, m, r, xc, cs, p):
    """The DFL law with its state ``zeta = xc[0]``; ``zeta' = a``."""
    o = dfl_law(m, r, xc[0], p.gains)
    return model_feedback(m, o[0], o[1], p.model), (o[5],), o


def lifted_signals(diag, u, p):
    """The physical actuation of the commanded inputs (for the AUV the thrust (8))."""
    return model_physical(u)


def lifted_initial(p):
    return (0.0,)


@dataclass(frozen=True)
class LiftedController(ModelledController):
    """A unicycle tracking law carried to ``v' = uhat`` and fed through a vehicle model.

    Subclasses give the gains as float fields, ``law`` (the hot law
    ``law(m, r, g)``, or ``control`` for a law with states) and their
    diagnostics. ``model`` is the controller's model of
    the vehicle (an :class:`~nhtrack.AUVParams` or a
    :class:`~nhtrack.protocols.VehicleModel`), as for the geometric law.
    """

    model: Any = field(default_factory=AUVParams, kw_only=True)
    terminal: Any = field(default_factory=NoTerminal, kw_only=True)
    n_state: ClassVar[int] = 0
    n_discrete: ClassVar[int] = 1
    signal_names: ClassVar[tuple[str, ...]] = ("u1", "u2")
    series: ClassVar[dict[str, tuple[str, ...]]] = {"uhat": ("uhat1", "uhat2"), "u": ("u1", "u2")}
    requires_unicycle: ClassVar[bool] = True
    hot_initial = staticmethod(lifted_initial)
    #: the hot law ``law(m, r, g)`` of a stateless subclass
    law: ClassVar[Any] = None
    control: ClassVar[Any] = staticmethod(lifted_control)
    #: fields that may take any finite value (the other gains must be > 0)
    signed: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in self.gain_names():
            v = getattr(self, f)
            object.__setattr__(self, f, finite(owner, f, v) if f in self.signed
                               else positive(owner, f, v, "pass a positive gain"))
        self._adopt_model()
        if not isinstance(self.terminal, NoTerminal):
            raise ParameterError(f"{type(self).__name__} has no terminal policy (got "
                                 f"{type(self.terminal).__name__}); TerminalHold belongs to the geometric law")
        names = {"model_feedback": self.model.hot_feedback}
        if self.law is not None:
            names["law"] = self.law
        object.__setattr__(self, "_law", bind(self.control, **names))
        object.__setattr__(self, "_signals", bind(lifted_signals, model_physical=self.model.hot_physical))

    @classmethod
    def gain_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls) if f.name not in ("model", "terminal"))

    @classmethod
    def gains_struct(cls) -> type:
        return struct(f"{cls.__name__}Gains", cls.hot_gain_names())

    @classmethod
    def hot_gain_names(cls) -> tuple[str, ...]:
        return cls.gain_names()

    def hot_gains(self) -> Any:
        return self.gains_struct()(*(float(getattr(self, f)) for f in self.gain_names()))

    def hot_params(self):
        m = self.model.hot_params()
        gains = self.hot_gains()
        return compound(f"{type(self).__name__}Params", {"gains": type(gains), "model": type(m),
                                                         "terminal": TerminalHot})(
            gains, m, self.terminal.hot_params())

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_state)

    def evaluate(self, m, r, xc=None) -> dict[str, float]:
        """The law's diagnostics and signals at one instant, by name."""
        p = self.hot_params()
        xc = tuple(self.initial_state() if xc is None else xc)
        u, _dxc, o = self._law(0.0, tuple(m), tuple(r), xc, (0.0,), p)
        names = tuple(self.diag_names) + tuple(self.signal_names)
        return dict(zip(names, (float(v) for v in tuple(o) + tuple(self._signals(o, u, p)))))


@dataclass(frozen=True)
class KanayamaController(LiftedController):
    """Kanayama et al., "A stable tracking control method for an autonomous mobile robot", ICRA 1990.

    Registered as ``kanayama``. Gains: ``kx`` [1/s], ``ky`` [1/m^2], ``ktheta``
    [1/m] of the kinematic law, ``kv``, ``kw`` [1/s] of the speed loops.
    Tuned (docs/baselines.md §5) so that the whole loop linearised on the
    paper's circle (``v_r = 5`` m/s, ``omega_r = 1``/s), speed loops included,
    has its slowest poles at ``-1.000 +- 1.458i``: ``kx = alpha``,
    ``ktheta = 2 alpha / v_r``, ``ky = alpha^2 / v_r^2`` with ``alpha = 1.247``;
    the speed loops as the
    geometric law's inner loops: surge at ``kv = 5``/s (its k2), turn rate at
    ``kw = 11``/s (the rate feedback ``1 + k4`` of its heading loop). With
    ``kw = 5`` a fifth of the vehicles of a +-30 % parameter Monte-Carlo
    diverge: the feedback (22) cancels a yaw damping of 24.9/s, and its error
    then outweighs a slower turn-rate loop (docs/compare.md).

    Examples
    --------
    >>> s = KanayamaController().evaluate((0, 0, 0, 5, 1, 0), (0, 0, 5, 0, 0, 5, -5, 0))
    >>> round(s["v_cmd"], 6), round(s["w_cmd"], 6), round(s["uhat1"], 6)
    (5.0, 1.0, 0.0)
    """

    kx: float = 1.247
    ky: float = 0.06219
    ktheta: float = 0.4988
    kv: float = 5.0
    kw: float = 11.0
    name: ClassVar[str] = "kanayama"
    diag_names: ClassVar[tuple[str, ...]] = BASELINE_DIAG_NAMES
    law: ClassVar[Any] = staticmethod(kanayama_law)


@dataclass(frozen=True)
class SamsonController(LiftedController):
    """Samson's nonlinear tracking law, as in De Luca, Oriolo, Samson, "Feedback control of a
    nonholonomic car-like robot" (1998), with their gain schedule.

    Registered as ``samson``. ``k1 = k3 = 2 zeta sqrt(omega_r^2 + b v_r^2)``,
    ``k2 = b``; the linearised error has poles ``-2 zeta a`` and
    ``a (-zeta +- sqrt(zeta^2 - 1))`` for the kinematic loop,
    ``a = sqrt(omega_r^2 + b v_r^2)``. Tuned (docs/baselines.md §5) with
    ``b = 0.04`` [1/m^2] and ``zeta = 0.565``, so that the whole loop
    linearised on the paper's circle, speed loops (as
    :class:`KanayamaController`'s) included, has its slowest poles at
    ``-1.000 +- 1.369i``. At a point ``a = 0``: every gain vanishes (see docs/compare.md).
    """

    zeta: float = 0.565
    b: float = 0.04
    kv: float = 5.0
    kw: float = 11.0
    name: ClassVar[str] = "samson"
    diag_names: ClassVar[tuple[str, ...]] = BASELINE_DIAG_NAMES
    law: ClassVar[Any] = staticmethod(samson_law)

    @classmethod
    def hot_gain_names(cls) -> tuple[str, ...]:
        return ("zeta", "b", "kv", "kw", "sqrt_b")

    def hot_gains(self) -> Any:
        return self.gains_struct()(self.zeta, self.b, self.kv, self.kw, float(np.sqrt(self.b)))


@dataclass(frozen=True)
class BacksteppingController(LiftedController):
    """Backstepping tracking, after Jiang & Nijmeijer, "Tracking control of mobile robots: a case study
    in backstepping", Automatica 33 (1997), carried through ``v' = uhat`` (:func:`backstepping_law`).

    Registered as ``backstepping``. Signals ``V`` and ``W = -V'`` (the Lyapunov
    function and its decrease along the reduced model). Tuned as Kanayama's
    law: ``c1 = alpha``, ``c2 = 2 alpha``, ``gamma = alpha^2 / v_r^2`` with
    ``alpha = 1.292``, ``c3 = 5``, ``c4 = 11``, so that the whole loop
    linearised on the circle has its slowest poles at ``-1.000 +- 1.197i``.
    """

    c1: float = 1.292
    c2: float = 2.584
    gamma: float = 0.06675
    c3: float = 5.0
    c4: float = 11.0
    name: ClassVar[str] = "backstepping"
    diag_names: ClassVar[tuple[str, ...]] = BASELINE_DIAG_NAMES + ("V", "W")
    law: ClassVar[Any] = staticmethod(backstepping_law)


@dataclass(frozen=True)
class DFLController(LiftedController):
    """Dynamic feedback linearization, after Oriolo, De Luca, Vendittelli, "WMR control via dynamic
    feedback linearization: design, implementation, and experimental validation", IEEE TCST 10 (2002).

    Registered as ``dfl``. The error ``e = y - y_r`` obeys
    ``e''' + k2 e'' + k1 e' + k0 e = 0`` with poles ``-p1, -p2, -p3``
    (default 1, 3, 5 /s: the outer pole at 1/s) wherever ``|v1| >= v_min``
    (:func:`dfl_law`). The state ``zeta`` (the commanded ``uhat1``) starts at
    ``zeta0``. The diagnostic ``low_speed`` is 1 where the singular ``v1 = 0``
    was regularised.
    """

    p1: float = 1.0
    p2: float = 3.0
    p3: float = 5.0
    v_min: float = 0.1
    zeta0: float = 0.0
    name: ClassVar[str] = "dfl"
    n_state: ClassVar[int] = 1
    diag_names: ClassVar[tuple[str, ...]] = BASELINE_DIAG_NAMES[:5] + ("accel", "low_speed")
    control: ClassVar[Any] = staticmethod(dfl_control)
    signed: ClassVar[tuple[str, ...]] = ("zeta0",)

    @classmethod
    def hot_gain_names(cls) -> tuple[str, ...]:
        return ("k0", "k1", "k2", "v_min")

    def hot_gains(self) -> Any:
        return self.gains_struct()(*self.coefficients(), self.v_min)

    def coefficients(self) -> tuple[float, float, float]:
        """``(k0, k1, k2)`` of ``(s + p1)(s + p2)(s + p3) = s^3 + k2 s^2 + k1 s + k0``."""
        p1, p2, p3 = self.p1, self.p2, self.p3
        return p1 * p2 * p3, p1 * p2 + p1 * p3 + p2 * p3, p1 + p2 + p3

    def initial_state(self) -> np.ndarray:
        return np.array([self.zeta0])
