"""A sideslip-aware tracking law for the AUV without the constraint: the hand position, feedback-linearised.

The paper's law assumes that the vehicle cannot slip sideways (eta2 = 0). On
the unconstrained plant with the paper's sway damping it diverges
(docs/studies.md (c)). :class:`SideslipController` (registered as
``sideslip``) controls instead the point ``p = q + eps (cos q3, sin q3)`` a
distance ``eps`` ahead of the centre of mass (the "hand position"; Aguiar &
Hespanha use it for underactuated vehicles). With ``nu = eta2 + eps eta3``
(docs/robust.md §4):

    p'  = R(q3) (eta1, nu) + c
    p'' = R(q3) [ (f1 - eta3 nu, f2 + eps f3 + eta1 eta3) + diag(alpha1, alpha2 + eps alpha3) ubar ]

with ``f`` the drift (42). The matrix ``R diag(alpha1, alpha2 + eps alpha3)``
is invertible when ``alpha2 + eps alpha3 != 0`` (``eps != -0.052`` m for the
paper's vehicle), so ``ubar`` assigns ``p'' = a`` exactly, sideslip included:

    a = p_r'' - kd (R (eta1, nu) + c_hat - p_r') - kp (p - p_r)

(``c_hat`` from the current observer of :mod:`nhtrack.control.current`). The
hand point follows ``p_r = y_r + eps t_r``, ``t_r`` the reference's unit
tangent, so the centre of mass is off the reference only by
``eps |t_r - (cos q3, sin q3)|``, about ``eps |beta|`` for a crab angle
``beta``. What is left, the heading and the sway, is the internal dynamics
(docs/robust.md §4). For this vehicle the Munk moment ``(m11 - m22) eta1 eta2``
makes the straight run an unstable internal equilibrium above
``U_c = d_v l / (2 (m22 - m11))`` = 2.33 m/s,
for every ``eps > 0``; the internal dynamics then settle on the stable
crabbing equilibrium ``cos beta = U_c / U`` (1.085 rad at 5 m/s), where the
law still tracks, at the thrust that sideways motion costs.
``tests/test_robust.py`` checks both regimes on this code.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import atan2, cos, sin  # noqa: F401  (rebound by the symbolic backends)
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..protocols import StartsFromMeasurement
from ..structs import compound, struct
from ..validate import positive
from ..vehicles.auv.model import body_force, thrust_of_inputs
from ..vehicles.auv.params import AUVHot, AUVParams
from ..vehicles.auv.plants import AUVModel
from .baselines import reference_motion
from .current import CurrentObserver, CurrentRateObserver, ObserverHot, RateObserverHot, current_observer, rate_observer
from .eso import ChannelHot, ChannelObservers, channel_eso
from .modelled import ModelledController
from .terminal import NoTerminal, TerminalHot

__all__ = ["SideslipController", "SideslipESOController", "hand_point_law", "hand_point_eso_law",
           "SIDESLIP_DIAG_NAMES", "SIDESLIP_ESO_DIAG_NAMES"]

#: the law's diagnostics, in the order :func:`hand_point_law` returns them
SIDESLIP_DIAG_NAMES = ("ep1", "ep2", "a1", "a2", "beta", "c1_hat", "c2_hat")
#: the disturbance-observer law's: the same, then the two channels' disturbance estimates
SIDESLIP_ESO_DIAG_NAMES = SIDESLIP_DIAG_NAMES + ("sigma1", "sigma2")

#: the law's gains as the hot code reads them
SideslipGains = struct("SideslipGains", ("eps", "kp", "kd"))


def hand_point_law(m, r, xc, g, mdl, obs):
    """``ubar`` that gives the hand point ``p'' = a``, the observer's rates and the diagnostics.

    ``m = (q1, q2, q3, eta1, eta3, eta2)`` (the AUV's measurement), ``xc`` the
    observer's ``(q1_hat, q2_hat, c1_hat, c2_hat)``, ``g`` the gains, ``mdl``
    the model's :data:`~nhtrack.vehicles.auv.params.AUVHot`.
    """
    qhd1, qhd2, cd1, cd2, _cdd1, _cdd2 = current_observer(m, xc[0], xc[1], xc[2], xc[3], obs)
    ep1, ep2, a1, a2, ab1, ab2 = hand_point_acceleration(m, r, xc[2], xc[3], 0.0, 0.0, g)
    eps, u, rr, v = g.eps, m[3], m[4], m[5]
    nu = v + eps * rr
    f1, f2, f3 = body_force(u, v, rr, mdl)
    ubar1 = (ab1 - f1 + rr * nu) * mdl.inv_alpha1
    ubar2 = (ab2 - f2 - eps * f3 - u * rr) / (mdl.alpha2 + eps * mdl.alpha3)
    return (ubar1, ubar2), (qhd1, qhd2, cd1, cd2), (ep1, ep2, a1, a2, atan2(v, u), xc[2], xc[3])


def hand_point_acceleration(m, r, ch1, ch2, cd1, cd2, g):
    """The hand point's error ``p - p_r``, the acceleration ``a`` it is assigned and, in the body frame,
    ``R^T (a - c_hat')``: ``(ep1, ep2, a1, a2, ab1, ab2)``; ``c_hat`` enters the velocity error."""
    eps = g.eps
    c, s = cos(m[2]), sin(m[2])
    u, rr, v = m[3], m[4], m[5]                                  # surge, yaw rate, sway (body frame)
    cr, sr, _vr, wr, _vrd, wrd = reference_motion(r[2], r[3], r[4], r[5], r[6], r[7])
    pr1, pr2 = r[0] + eps * cr, r[1] + eps * sr                  # p_r = y_r + eps t_r
    prd1, prd2 = r[2] - eps * wr * sr, r[3] + eps * wr * cr
    prdd1 = r[4] - eps * (wrd * sr + wr * wr * cr)
    prdd2 = r[5] + eps * (wrd * cr - wr * wr * sr)
    nu = v + eps * rr
    ep1, ep2 = m[0] + eps * c - pr1, m[1] + eps * s - pr2        # p - p_r
    epd1 = c * u - s * nu + ch1 - prd1                           # p' - p_r', with the current estimate
    epd2 = s * u + c * nu + ch2 - prd2
    a1 = prdd1 - g.kd * epd1 - g.kp * ep1
    a2 = prdd2 - g.kd * epd2 - g.kp * ep2
    b1, b2 = a1 - cd1, a2 - cd2
    return ep1, ep2, a1, a2, c * b1 + s * b2, -s * b1 + c * b2


def hand_point_eso_law(m, r, xc, g, mdl, obs, ch):
    """:func:`hand_point_law` with the current-and-rate observer and an extended-state observer on each body
    channel of the hand point, ``eta1' = w1 + sigma1`` and ``nu' = w2 + sigma2`` (``w`` what the law asks of
    the model: the model's error in every drift and input gain, sway included, lands in ``sigma``).

    ``xc = (q_hat, c_hat, r_hat, v_hat1, sigma_hat1, dsigma_hat1, v_hat2, sigma_hat2, dsigma_hat2)``.
    """
    dxo, (cd1, cd2, _cdd1, _cdd2) = rate_observer(m, xc, obs)
    ep1, ep2, a1, a2, ab1, ab2 = hand_point_acceleration(m, r, xc[2], xc[3], cd1, cd2, g)
    eps, u, rr, v = g.eps, m[3], m[4], m[5]
    nu = v + eps * rr
    w1 = ab1 + rr * nu - xc[7]                                   # eta1' asked of the model
    w2 = ab2 - u * rr - xc[10]                                   # nu' asked of the model
    f1, f2, f3 = body_force(u, v, rr, mdl)
    ubar1 = (w1 - f1) * mdl.inv_alpha1
    ubar2 = (w2 - f2 - eps * f3) / (mdl.alpha2 + eps * mdl.alpha3)
    d1 = channel_eso(u, xc[6:9], w1, ch.k11, ch.k12, ch.k13)
    d2 = channel_eso(nu, xc[9:12], w2, ch.k21, ch.k22, ch.k23)
    return (ubar1, ubar2), dxo + d1 + d2, (ep1, ep2, a1, a2, atan2(v, u), xc[2], xc[3], xc[7], xc[10])


def sideslip_eso_control(t, m, r, xc, cs, p):
    """The disturbance-observer law's hot law: :func:`hand_point_eso_law` with its parameters."""
    return hand_point_eso_law(m, r, xc, p.gains, p.model, p.observer, p.channels)


def sideslip_control(t, m, r, xc, cs, p):
    """The controller's hot law: :func:`hand_point_law` with its parameters."""
    u, dxc, diag = hand_point_law(m, r, xc, p.gains, p.model, p.observer)
    return u, dxc, diag


def sideslip_signals(diag, u, p):
    """The physical thrust (8) of the commanded ``ubar``."""
    return thrust_of_inputs(u)


def sideslip_initial(p):
    return (0.0,)


@dataclass(frozen=True)
class SideslipController(ModelledController, StartsFromMeasurement):
    """Hand-position feedback linearization of the AUV with sway, registered as ``sideslip``.

    Parameters
    ----------
    eps : float
        Distance [m] of the controlled point ahead of the centre of mass, > 0.
        The centre of mass then runs about ``eps |beta|`` off the reference for
        a crab angle ``beta``; a smaller ``eps`` asks for more thrust (the
        sway-yaw input gain ``alpha2 + eps alpha3`` falls).
    p1, p2 : float
        Poles [1/s] of the hand point's error ``e'' + kd e' + kp e = 0``
        (``kd = p1 + p2``, ``kp = p1 p2``).
    observer : CurrentObserver
        The current observer (its estimate enters the velocity error).
    model : AUVParams
        The controller's model of the vehicle (its drift and input gains).

    Examples
    --------
    On the reference with the reference's heading and speed, and no slip, the
    law asks for the thrust the model needs to stay there:

    >>> ctrl = SideslipController()
    >>> s = ctrl.evaluate((5.0, 0.0, 1.5707963267948966, 5.0, 1.0, 0.0), (5, 0, 0, 5, -5, 0, 0, -5))
    >>> [round(x, 2) for x in s["ep"]]
    [0.0, 0.0]
    """

    eps: float = 0.03
    p1: float = 1.0
    p2: float = 2.0
    observer: CurrentObserver = field(default_factory=CurrentObserver)
    model: Any = field(default_factory=AUVParams)
    terminal: Any = field(default_factory=NoTerminal)
    name: ClassVar[str] = "sideslip"
    n_state: ClassVar[int] = 4
    n_discrete: ClassVar[int] = 1
    diag_names: ClassVar[tuple[str, ...]] = SIDESLIP_DIAG_NAMES
    signal_names: ClassVar[tuple[str, ...]] = ("u1", "u2")
    series: ClassVar[dict[str, tuple[str, ...]]] = {"ep": ("ep1", "ep2"), "u": ("u1", "u2"),
                                                    "c_hat": ("c1_hat", "c2_hat")}
    requires_unicycle: ClassVar[bool] = True
    observer_type: ClassVar[type] = CurrentObserver
    hot_initial = staticmethod(sideslip_initial)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        object.__setattr__(self, "eps", positive(owner, "eps", self.eps, "the controlled point must lie ahead of "
                                                 "the centre of mass (docs/robust.md §4)"))
        for f in ("p1", "p2"):
            object.__setattr__(self, f, positive(owner, f, getattr(self, f), "pass a pole rate in 1/s"))
        if not isinstance(self.observer, self.observer_type):
            raise ParameterError(f"{owner}.observer must be a {self.observer_type.__name__}(...) (got "
                                 f"{type(self.observer).__name__})")
        if isinstance(self.model, AUVParams):
            object.__setattr__(self, "model", AUVModel(self.model))
        if not isinstance(self.model, AUVModel):
            raise ParameterError(f"{owner}.model must be an AUVParams: the law inverts the AUV's sway-yaw "
                                 f"dynamics (42)-(43) (got {type(self.model).__name__})")
        if not isinstance(self.terminal, NoTerminal):
            raise ParameterError(f"{owner} has no terminal policy (got {type(self.terminal).__name__})")
        gain = self.model.params.alpha2 + self.eps * self.model.params.alpha3
        if not abs(gain) > 1e-9:
            raise ParameterError(f"{owner}.eps = {self.eps:g} makes alpha2 + eps alpha3 = 0: the law cannot "
                                 "invert the sway-yaw input; change eps")
        object.__setattr__(self, "_law", sideslip_control)
        object.__setattr__(self, "_signals", sideslip_signals)

    def gains(self) -> tuple[float, float, float]:
        """``(eps, kp, kd)``."""
        return self.eps, self.p1 * self.p2, self.p1 + self.p2

    def hot_params(self):
        return compound("SideslipParams", {"gains": SideslipGains, "model": AUVHot, "observer": ObserverHot,
                                           "terminal": TerminalHot})(
            SideslipGains(*self.gains()), self.model.hot_params(), self.observer.hot(), self.terminal.hot_params())

    def initial_state(self) -> np.ndarray:
        return np.zeros(4)

    def initial_state_from(self, m0) -> np.ndarray:
        """The observer at the measured start position, no current."""
        return np.array([float(m0[0]), float(m0[1]), 0.0, 0.0])

    def evaluate(self, m, r, xc=None) -> dict[str, Any]:
        """The law's diagnostics and thrust at one instant, by name (the observer at ``m``'s position)."""
        p = self.hot_params()
        xc = tuple(self.initial_state_from(m) if xc is None else xc)
        u, _dxc, o = self._law(0.0, tuple(m), tuple(r), xc, (0.0,), p)
        named = dict(zip(self.diag_names + self.signal_names,
                         (float(v) for v in tuple(o) + tuple(self._signals(o, u, p)))))
        return dict(named, ep=(named["ep1"], named["ep2"]), ubar=tuple(float(x) for x in u))


@dataclass(frozen=True)
class SideslipESOController(SideslipController):
    """The hand-position law with disturbance observers, registered as ``sideslip_eso`` (docs/robust.md §4).

    :class:`SideslipController` inverts the model's sway and yaw dynamics (42)-(43), so an error in
    ``D_v`` or ``Y_vdot`` lands in the hand point's acceleration, and the internal dynamics settle on another
    crab. This law adds an extended-state observer per body channel of the hand point
    (:func:`hand_point_eso_law`) and takes the current's rate from the current-and-rate observer.

    Parameters
    ----------
    eps, p1, p2, model
        As for :class:`SideslipController`.
    observer : CurrentRateObserver
        The current-and-rate observer.
    channels : ChannelObservers
        The body channels' observer rates (``omega_surge`` for ``eta1``, ``omega_yaw`` for ``nu``).
    """

    observer: Any = field(default_factory=CurrentRateObserver)
    channels: ChannelObservers = field(default_factory=lambda: ChannelObservers(20.0, 20.0))
    name: ClassVar[str] = "sideslip_eso"
    n_state: ClassVar[int] = 12
    diag_names: ClassVar[tuple[str, ...]] = SIDESLIP_ESO_DIAG_NAMES
    series: ClassVar[dict[str, tuple[str, ...]]] = {"ep": ("ep1", "ep2"), "u": ("u1", "u2"),
                                                    "c_hat": ("c1_hat", "c2_hat"), "sigma_hat": ("sigma1", "sigma2")}
    observer_type: ClassVar[type] = CurrentRateObserver

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.channels, ChannelObservers):
            raise ParameterError(f"SideslipESOController.channels must be a ChannelObservers(...) (got "
                                 f"{type(self.channels).__name__})")
        object.__setattr__(self, "_law", sideslip_eso_control)

    def hot_params(self):
        return compound("SideslipESOParams", {"gains": SideslipGains, "model": AUVHot, "observer": RateObserverHot,
                                              "channels": ChannelHot, "terminal": TerminalHot})(
            SideslipGains(*self.gains()), self.model.hot_params(), self.observer.hot(), self.channels.hot(),
            self.terminal.hot_params())

    def initial_state(self) -> np.ndarray:
        return np.zeros(12)

    def initial_state_from(self, m0) -> np.ndarray:
        """The observers at the measured start: position, ``eta1`` and ``nu``; no current, no disturbance."""
        x = np.zeros(12)
        x[0], x[1], x[6], x[9] = m0[0], m0[1], m0[3], m0[5] + self.eps * m0[4]
        return x
