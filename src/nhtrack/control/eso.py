"""The hierarchical law with extended-state observers: robust on every reference, in currents that vary.

:class:`ESOController` (registered as ``eso``) keeps the geometric law
(27)-(36) as it stands, S^1 heading reference and all, and replaces the
adaptation of ``robust`` (:mod:`nhtrack.control.robust`), which needs a
persistently exciting reference, by observers that need none
(docs/robust.md §6):

* a current-and-rate observer (:func:`~nhtrack.control.current.rate_observer`,
  6 states). The law runs on the reference as seen from the water:
  ``y_r' - c_hat``, ``y_r'' - c_hat'``, ``y_r''' - c_hat''``. Its error is
  driven by the current's second derivative alone.
* an extended-state observer per inner channel (3 states each). Whatever the
  vehicle is, each channel reads ``v_i' = u_i + sigma_i`` with ``u_i`` the
  acceleration the law asks of the controller's model (the feedback (22)) and
  ``sigma_i`` the lumped disturbance: parameter error in every term, input
  gain included, and anything else. The third-order observer ::

      v_hat' = u + sigma_hat + k1 v~,   sigma_hat' = dsigma_hat + k2 v~,   dsigma_hat' = k3 v~

  (``v~ = v - v_hat``) estimates it, and the law commands ``u_i = uhat_i - sigma_hat_i``. With
  ``e_i = sigma_i - sigma_hat_i`` the inner loops' function
  ``V_i = V (35) + z1^2 / 2`` has, exactly (``tests/test_eso_lyapunov.py``),

      V_i' = -W - k2 z1^2 + (z1 + h s) e_1 + s e_2

  (W of (37), ``h`` how a surge error reaches ``q3r''``), so the inner loops
  are input-to-state stable in the observers' errors on every set where
  ``theta`` stays away from pi, and the observers' errors are ISS in the
  disturbances' second derivatives (``sigma_i''``, ``c''``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..backend import bind
from ..errors import ParameterError
from ..protocols import StartsFromMeasurement, TerminalPolicy
from ..slots import Slot
from ..structs import compound, struct
from ..validate import finite, positive
from ..vehicles.auv.params import AUVParams
from .current import CurrentRateObserver, RateObserverHot, rate_observer
from .gains import DEFAULT_GAINS, Gains, GainsHot
from .geometric import DIAG_NAMES, SIGNAL_NAMES, geometric_initial, geometric_law, geometric_signals
from .modelled import ModelledController
from .terminal import NoTerminal, TerminalHot

# -- slots (nhtrack.slots): the vehicle model's feedback; bound in ESOController.__post_init__ --
model_feedback: Any = Slot("model_feedback")

__all__ = ["ESOController", "ChannelObservers", "ChannelHot", "eso_law", "channel_eso",
           "ESO_DIAG_NAMES", "ESO_ESTIMATES", "ESO_STATES"]

#: the controller's states, in order: the current observer's (q_hat, c_hat, r_hat), then (v_hat, sigma_hat,
#: sigma_hat's rate) of surge and of yaw
ESO_STATES = ("q1_hat", "q2_hat", "c1_hat", "c2_hat", "r1_hat", "r2_hat", "v1_hat", "sigma1", "dsigma1", "v2_hat",
              "sigma2", "dsigma2")
#: the estimates among the diagnostics
ESO_ESTIMATES = ("c1_hat", "c2_hat", "r1_hat", "r2_hat", "sigma1", "sigma2")
#: the geometric law's diagnostics, then the estimates and the inner-loop errors z1 and s
ESO_DIAG_NAMES = DIAG_NAMES + ESO_ESTIMATES + ("z1", "s_theta")

#: the channel observers' gains as the hot law reads them
ChannelHot = struct("ChannelHot", ("k11", "k12", "k13", "k21", "k22", "k23"))


def channel_eso(v, xe, u, k1, k2, k3):
    """One channel's extended-state observer ``xe = (v_hat, sigma_hat, dsigma_hat)`` for the model
    ``v' = u + sigma``: its three rates."""
    vt = v - xe[0]
    return u + xe[1] + k1 * vt, xe[2] + k2 * vt, k3 * vt


def eso_law(m, r, xc, cs, g, obs, ch):
    """The law's inputs ``(u1, u2)`` for the vehicle model, the observers' rates and the diagnostics.

    ``xc`` the states of :data:`ESO_STATES`; ``g`` the geometric gains, ``obs`` the
    :data:`~nhtrack.control.current.RateObserverHot`, ``ch`` the :data:`ChannelHot`.
    """
    dxo, (cd1, cd2, cdd1, cdd2) = rate_observer(m, xc, obs)
    ch1, ch2 = xc[2], xc[3]
    o = geometric_law(m[0], m[1], m[2], m[3], m[4], r[0], r[1], r[2] - ch1, r[3] - ch2, r[4] - cd1, r[5] - cd2,
                      r[6] - cdd1, r[7] - cdd2, g, cs[0], cs[1])
    u1, u2 = o[0] - xc[7], o[1] - xc[10]
    d1 = channel_eso(m[3], xc[6:9], u1, ch.k11, ch.k12, ch.k13)
    d2 = channel_eso(m[4], xc[9:12], u2, ch.k21, ch.k22, ch.k23)
    z1 = m[3] - o[4]
    sig = o[9] + o[7]
    return u1, u2, dxo + d1 + d2, o + (ch1, ch2, xc[4], xc[5], xc[7], xc[10], z1, sig)


def eso_control(t, m, r, xc, cs, p):
    """The controller's hot law: :func:`eso_law`, then the model's feedback (22) on its inputs."""
    u1, u2, dxc, diag = eso_law(m, r, xc, cs, p.gains, p.observer, p.channels)
    return model_feedback(m, u1, u2, p.model), dxc, diag


@dataclass(frozen=True)
class ChannelObservers:
    """The rates of the inner channels' extended-state observers (docs/robust.md §6).

    Parameters
    ----------
    omega_surge, omega_yaw : float
        Rate [1/s] of each channel's observer: with the model right its error
        has a triple pole at ``-omega`` (``k1 = 3 omega``, ``k2 = 3 omega^2``,
        ``k3 = omega^3``); with the true input gain ``b`` times the model's,
        the characteristic polynomial is ``s^3 + k1 s^2 + b k2 s + b k3``,
        Hurwitz for every ``b > 0``. The steady error is about
        ``3 f'' / (b omega^2)``, ``f`` the lumped disturbance.

    Examples
    --------
    >>> ChannelObservers().hot()
    ChannelHot(k11=120.0, k12=4800.0, k13=64000.0, k21=120.0, k22=4800.0, k23=64000.0)
    """

    omega_surge: float = 40.0
    omega_yaw: float = 40.0

    def __post_init__(self) -> None:
        for f in ("omega_surge", "omega_yaw"):
            object.__setattr__(self, f, positive("ChannelObservers", f, getattr(self, f), "pass a rate in 1/s"))

    def hot(self):
        """The :data:`ChannelHot` struct."""
        a, b = self.omega_surge, self.omega_yaw
        return ChannelHot(3.0 * a, 3.0 * a * a, a ** 3, 3.0 * b, 3.0 * b * b, b ** 3)


@dataclass(frozen=True)
class ESOController(ModelledController, StartsFromMeasurement):
    """The hierarchical law with a current-and-rate observer and channel disturbance observers (``eso``).

    Parameters
    ----------
    gains : Gains
        The geometric law's k1..k4 (the same as :class:`~nhtrack.GeometricController`'s).
    observer : CurrentRateObserver
        The current-and-rate observer's rate.
    channels : ChannelObservers
        The inner channels' observer rates.
    model : AUVParams or VehicleModel
        The controller's model of the vehicle (the feedback (22)).
    terminal : TerminalPolicy
        As for the geometric law.
    c0 : (float, float)
        The current estimate at t = 0 [m/s].

    Examples
    --------
    On the nominal model, at rest, the law commands what the paper's law does:

    >>> from nhtrack import GeometricController
    >>> m, r = (1, -1, 0.3, 0.5, 0.1, 0), (0, 0, 5, 0, 0, 5, -5, 0)
    >>> [round(x, 9) for x in ESOController().evaluate(m, r)["ubar"]] == \\
    ...     [round(x, 9) for x in GeometricController().evaluate(m, r)["ubar"]]
    True
    """

    gains: Gains = DEFAULT_GAINS
    observer: CurrentRateObserver = field(default_factory=CurrentRateObserver)
    channels: ChannelObservers = field(default_factory=ChannelObservers)
    model: Any = field(default_factory=AUVParams)
    terminal: Any = field(default_factory=NoTerminal)
    c0: tuple[float, float] = (0.0, 0.0)
    name: ClassVar[str] = "eso"
    n_state: ClassVar[int] = len(ESO_STATES)
    n_discrete: ClassVar[int] = 2
    diag_names: ClassVar[tuple[str, ...]] = ESO_DIAG_NAMES
    signal_names: ClassVar[tuple[str, ...]] = SIGNAL_NAMES
    series: ClassVar[dict[str, tuple[str, ...]]] = {"uhat": ("uhat1", "uhat2"), "u": ("u1", "u2"),
                                                    "c_hat": ("c1_hat", "c2_hat"), "sigma_hat": ("sigma1", "sigma2")}
    requires_unicycle: ClassVar[bool] = True
    heading_cosine: ClassVar[str] = "cos_th"
    heading_reference: ClassVar[tuple[str, ...]] = ("c3r", "s3r")
    hot_initial = staticmethod(geometric_initial)

    def __post_init__(self) -> None:
        own = "ESOController"
        if not isinstance(self.gains, Gains):
            raise ParameterError(f"{own}.gains must be a Gains; build one with Gains(k1, k2, k3, k4)")
        for f, cls in (("observer", CurrentRateObserver), ("channels", ChannelObservers)):
            if not isinstance(getattr(self, f), cls):
                raise ParameterError(f"{own}.{f} must be a {cls.__name__}(...) (got {type(getattr(self, f)).__name__})")
        self._adopt_model()
        if not isinstance(self.terminal, TerminalPolicy):
            raise ParameterError(f"{own}.terminal must be NoTerminal() or TerminalHold(...) "
                                 f"(got {type(self.terminal).__name__})")
        try:
            c0 = tuple(finite(own, "c0", v) for v in self.c0)
        except TypeError:
            raise ParameterError(f"{own}.c0 must be two numbers [m/s] (got {self.c0!r})") from None
        if len(c0) != 2:
            raise ParameterError(f"{own}.c0 must be two numbers [m/s] (got {self.c0!r})")
        object.__setattr__(self, "c0", c0)
        object.__setattr__(self, "_law", bind(eso_control, model_feedback=self.model.hot_feedback))
        object.__setattr__(self, "_signals", bind(geometric_signals, model_physical=self.model.hot_physical))

    def hot_params(self):
        m = self.model.hot_params()
        return compound("ESOParams", {"gains": GainsHot, "observer": RateObserverHot, "channels": ChannelHot,
                                      "model": type(m), "terminal": TerminalHot})(
            self.gains.hot(), self.observer.hot(), self.channels.hot(), m, self.terminal.hot_params())

    def initial_state(self) -> np.ndarray:
        """The observers at zero position and speed, ``c_hat = c0``, no rate and no disturbance."""
        return np.array([0.0, 0.0, self.c0[0], self.c0[1]] + [0.0] * 8)

    def initial_state_from(self, m0) -> np.ndarray:
        """:meth:`initial_state` with the observers at the measured start (``q~(0) = 0``, ``v~(0) = 0``)."""
        x = self.initial_state()
        x[0], x[1], x[6], x[9] = m0[0], m0[1], m0[3], m0[4]
        return x

    def evaluate(self, m, r, xc=None, cs=(0.0, 0.0)) -> dict[str, Any]:
        """The law's outputs at one instant, by name, with the observers' rates as ``d_<state>`` (by default
        the states the loop would start from at ``m``)."""
        p = self.hot_params()
        xc = tuple(self.initial_state_from(m) if xc is None else xc)
        u, dxc, o = self._law(0.0, tuple(m), tuple(r), xc, tuple(cs), p)
        named = dict(zip(ESO_DIAG_NAMES + SIGNAL_NAMES, (float(v) for v in o + tuple(self._signals(o, u, p)))))
        named.update({f"d_{k}": float(v) for k, v in zip(ESO_STATES, dxc)})
        return dict(named, e1=(named["e11"], named["e12"]), ubar=tuple(float(x) for x in u))
