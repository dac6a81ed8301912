"""The hierarchical law made robust: a current observer in the outer loop, adaptation in the inner loops.

:class:`RobustController` (registered as ``robust``) keeps the geometric law
(27)-(36) as it stands, S^1 heading reference and all, and adds eight states
(docs/robust.md):

* a current observer (:mod:`nhtrack.control.current`, 4 states). The law runs
  on the reference as seen from the water: ``y_r' - c_hat`` and its
  derivatives. Once ``c_hat = c`` this is the paper's law in the water frame,
  and on the inner loops' manifold ``e1' = -K1 e1 - c~``.
* an input map per channel, ``u_i = kappa_i uhat_i + rho_i v_i``, fed to the
  controller's vehicle model (for the AUV the feedback (22)). A constant error
  of the drags, masses and added masses leaves the channel
  ``v_i' = b_i u_i + d_i v_i`` with ``b_i > 0`` (docs/robust.md §2), so an
  ideal ``(kappa_i, rho_i) = (1 / b_i, -d_i / b_i)`` exists. The estimates
  follow the gradient laws that cancel the cross terms of
  ``V_i = V (35) + z1^2 / 2 + sum_i b_i |theta~_i|^2_{Gamma_i^-1} / 2``::

      kappa1' = -g_k1 uhat1 (z1 + h s),  rho1' = -g_r1 v1 (z1 + h s),
      kappa2' = -g_k2 uhat2 s,           rho2' = -g_r2 v2 s,

  with ``z1 = v1 - v1r``, ``s = theta' + sin theta`` and
  ``h = (w x K1 (cos q3, sin q3)) / |w|^2`` (how a surge error reaches
  ``q3r''``). Then ``V_i' = -W - k2 z1^2 <= 0`` (W of (37)): checked
  symbolically on this code by ``tests/test_robust_lyapunov.py``.

Every estimate is kept in a box by a smooth projection
(:func:`~nhtrack.control.current.projected_rate`), the anti-windup: inside the
box less a boundary layer the rate is the gradient's; in the layer its
outward part fades to 0. With the true values inside the inner box the
projection only adds a term ``<= 0`` to ``V_i'``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import cos, sin  # noqa: F401  (rebound by the symbolic backends)
from typing import Any, ClassVar

import numpy as np

from ..backend import bind
from ..errors import ParameterError
from ..protocols import StartsFromMeasurement, TerminalPolicy
from ..slots import Slot
from ..structs import compound, struct
from ..validate import finite, positive
from ..vehicles.auv.params import AUVParams
from .current import CurrentObserver, ObserverHot, current_observer, projected_rate
from .gains import DEFAULT_GAINS, Gains, GainsHot
from .geometric import DIAG_NAMES, SIGNAL_NAMES, geometric_initial, geometric_law, geometric_signals
from .modelled import ModelledController
from .terminal import MODE_HOLD, NoTerminal, TerminalHot

# -- slots (nhtrack.slots): the vehicle model's feedback; bound in RobustController.__post_init__ --
model_feedback: Any = Slot("model_feedback")

__all__ = ["RobustController", "Adaptation", "robust_law", "ROBUST_DIAG_NAMES", "ESTIMATES"]

#: the controller's states, in order: the current estimate, then (kappa, rho) of surge and of yaw
ESTIMATES = ("c1_hat", "c2_hat", "kappa1", "rho1", "kappa2", "rho2")
#: the geometric law's diagnostics, then the estimates and the inner-loop errors z1 and s
ROBUST_DIAG_NAMES = DIAG_NAMES + ESTIMATES + ("z1", "s_theta")

#: the adaptation's parameters as the hot law reads them (docs/robust.md §3)
AdaptationHot = struct("AdaptationHot", ("gamma_k1", "gamma_r1", "gamma_k2", "gamma_r2", "kappa_min", "kappa_max",
                                         "rho_max", "layer_k", "layer_r"))


def robust_law(m, r, xc, cs, g, obs, a):
    """The robust hierarchical law: ``(uhat1, uhat2)`` of (27)-(36) on the water-frame reference, the
    adapted inputs ``(u1, u2)`` for the vehicle model, the estimates' rates and the diagnostics.

    ``xc = (q1_hat, q2_hat, c1_hat, c2_hat, kappa1, rho1, kappa2, rho2)``;
    ``g`` the geometric gains, ``obs`` the current observer's
    :data:`~nhtrack.control.current.ObserverHot`, ``a`` the :data:`AdaptationHot`.
    """
    qh1, qh2, ch1, ch2, k1h, r1h, k2h, r2h = xc[0], xc[1], xc[2], xc[3], xc[4], xc[5], xc[6], xc[7]
    c, s = cos(m[2]), sin(m[2])
    qhd1, qhd2, cd1, cd2, cdd1, cdd2 = current_observer(m, qh1, qh2, ch1, ch2, obs)
    o = geometric_law(m[0], m[1], m[2], m[3], m[4], r[0], r[1], r[2] - ch1, r[3] - ch2, r[4] - cd1, r[5] - cd2,
                      r[6] - cdd1, r[7] - cdd2, g, cs[0], cs[1])
    uh1, uh2, v1r, c3r, s3r, sin_th, thd = o[0], o[1], o[4], o[5], o[6], o[7], o[9]
    z1 = m[3] - v1r
    sig = thd + sin_th
    if cs[0] == MODE_HOLD:
        h = 0.0 * z1                                   # the held heading reference does not move
    else:
        h = (c3r * (g.k21 * c + g.k22 * s) - s3r * (g.k11 * c + g.k12 * s)) / o[10]
    es = z1 + h * sig
    dk1 = projected_rate(k1h, -a.gamma_k1 * uh1 * es, a.kappa_min, a.kappa_max, a.layer_k)
    dr1 = projected_rate(r1h, -a.gamma_r1 * m[3] * es, -a.rho_max, a.rho_max, a.layer_r)
    dk2 = projected_rate(k2h, -a.gamma_k2 * uh2 * sig, a.kappa_min, a.kappa_max, a.layer_k)
    dr2 = projected_rate(r2h, -a.gamma_r2 * m[4] * sig, -a.rho_max, a.rho_max, a.layer_r)
    u1 = k1h * uh1 + r1h * m[3]
    u2 = k2h * uh2 + r2h * m[4]
    return u1, u2, (qhd1, qhd2, cd1, cd2, dk1, dr1, dk2, dr2), o + (ch1, ch2, k1h, r1h, k2h, r2h, z1, sig)


def robust_control(t, m, r, xc, cs, p):
    """The controller's hot law: :func:`robust_law`, then the model's feedback (22) on the adapted inputs."""
    u1, u2, dxc, diag = robust_law(m, r, xc, cs, p.gains, p.observer, p.adapt)
    return model_feedback(m, u1, u2, p.model), dxc, diag


@dataclass(frozen=True)
class Adaptation:
    """Gains and bounds of the robust law's input maps (docs/robust.md §3).

    Parameters
    ----------
    gamma_k1, gamma_r1 : float
        Surge adaptation gains of ``kappa1`` (input gain) and ``rho1`` (drag), >= 0.
    gamma_k2, gamma_r2 : float
        Yaw adaptation gains of ``kappa2`` and ``rho2``, >= 0. 0 keeps that estimate at the model's value.
    kappa_min, kappa_max : float
        Box of ``kappa1, kappa2`` (1, where they start, is the model's own input gain).
    rho_max : float
        Bound [1/s] of ``|rho1|, |rho2|`` (0, where they start, is the model's own drag).
    layer : float
        The projection's boundary layer, a fraction in (0, 1) of each box's half-width.

    Notes
    -----
    The defaults adapt the drags only (``gamma_k = 0``). On the circle the
    regressor of the input gains, ``uhat``, is not persistently exciting: it
    is large at the start and near 0 afterwards, so the gradient moves them
    during the start and nothing brings them back (docs/robust.md §5). With
    ``gamma_r1 = 0.25`` the surge channel's error and drag estimate have a
    double pole at -2.5 (at ``v1 = 5``); with ``gamma_r2 = 100`` the yaw
    channel's slowest pole is -0.79 (at ``v2 = 1``).
    """

    gamma_k1: float = 0.0
    gamma_r1: float = 0.25
    gamma_k2: float = 0.0
    gamma_r2: float = 100.0
    kappa_min: float = 0.2
    kappa_max: float = 5.0
    rho_max: float = 50.0
    layer: float = 0.1

    def __post_init__(self) -> None:
        for f in ("gamma_k1", "gamma_r1", "gamma_k2", "gamma_r2"):
            v = finite("Adaptation", f, getattr(self, f))
            if v < 0:
                raise ParameterError(f"Adaptation.{f} must be >= 0 (got {v}); 0 keeps that estimate fixed")
            object.__setattr__(self, f, v)
        for f in ("kappa_min", "kappa_max", "rho_max", "layer"):
            object.__setattr__(self, f, positive("Adaptation", f, getattr(self, f), "pass a positive bound"))
        if not self.kappa_min < 1.0 < self.kappa_max:
            raise ParameterError(f"Adaptation needs kappa_min < 1 < kappa_max (got {self.kappa_min}, "
                                 f"{self.kappa_max}); kappa starts at 1, the model's own input gain")
        if not self.layer < 1.0:
            raise ParameterError(f"Adaptation.layer must be < 1 (got {self.layer}); it is a fraction of the "
                                 "half-width of each box")

    def hot(self):
        """The :data:`AdaptationHot` struct (the layers in each estimate's own units)."""
        return AdaptationHot(self.gamma_k1, self.gamma_r1, self.gamma_k2, self.gamma_r2, self.kappa_min,
                             self.kappa_max, self.rho_max, self.layer * 0.5 * (self.kappa_max - self.kappa_min),
                             self.layer * self.rho_max)


@dataclass(frozen=True)
class RobustController(ModelledController, StartsFromMeasurement):
    """The hierarchical law with a current estimate and adaptive input maps, registered as ``robust``.

    Parameters
    ----------
    gains : Gains
        The geometric law's k1..k4 (the same as :class:`~nhtrack.GeometricController`'s).
    observer : CurrentObserver
        The current observer's rate and bound.
    adaptation : Adaptation
        Adaptation gains and bounds.
    model : AUVParams or VehicleModel
        The controller's model of the vehicle (the feedback (22)).
    terminal : TerminalPolicy
        As for the geometric law.
    c0 : (float, float)
        The current estimate at t = 0 [m/s].

    Examples
    --------
    On the nominal model, at rest, the robust law commands what the paper's law does:

    >>> from nhtrack import GeometricController
    >>> m, r = (1, -1, 0.3, 0.5, 0.1, 0), (0, 0, 5, 0, 0, 5, -5, 0)
    >>> [round(x, 9) for x in RobustController().evaluate(m, r)["ubar"]] == \\
    ...     [round(x, 9) for x in GeometricController().evaluate(m, r)["ubar"]]
    True
    """

    gains: Gains = DEFAULT_GAINS
    observer: CurrentObserver = field(default_factory=CurrentObserver)
    adaptation: Adaptation = field(default_factory=Adaptation)
    model: Any = field(default_factory=AUVParams)
    terminal: Any = field(default_factory=NoTerminal)
    c0: tuple[float, float] = (0.0, 0.0)
    name: ClassVar[str] = "robust"
    n_state: ClassVar[int] = 8
    n_discrete: ClassVar[int] = 2
    diag_names: ClassVar[tuple[str, ...]] = ROBUST_DIAG_NAMES
    signal_names: ClassVar[tuple[str, ...]] = SIGNAL_NAMES
    series: ClassVar[dict[str, tuple[str, ...]]] = {"uhat": ("uhat1", "uhat2"), "u": ("u1", "u2"),
                                                    "c_hat": ("c1_hat", "c2_hat")}
    requires_unicycle: ClassVar[bool] = True
    heading_cosine: ClassVar[str] = "cos_th"           # the geometric law's cos(q3 - q3r), for visited_pi
    heading_reference: ClassVar[tuple[str, ...]] = ("c3r", "s3r")   # q3r = angle(w) of (30): x0.theta0
    hot_initial = staticmethod(geometric_initial)

    def __post_init__(self) -> None:
        if not isinstance(self.gains, Gains):
            raise ParameterError("RobustController.gains must be a Gains; build one with Gains(k1, k2, k3, k4)")
        if not isinstance(self.observer, CurrentObserver):
            raise ParameterError("RobustController.observer must be a CurrentObserver(...) (got "
                                 f"{type(self.observer).__name__})")
        if not isinstance(self.adaptation, Adaptation):
            raise ParameterError("RobustController.adaptation must be an Adaptation(...) (got "
                                 f"{type(self.adaptation).__name__})")
        self._adopt_model()
        if not isinstance(self.terminal, TerminalPolicy):
            raise ParameterError(f"RobustController.terminal must be NoTerminal() or TerminalHold(...) "
                                 f"(got {type(self.terminal).__name__})")
        try:
            c0 = tuple(finite("RobustController", "c0", v) for v in self.c0)
        except TypeError:
            raise ParameterError(f"RobustController.c0 must be two numbers [m/s] (got {self.c0!r})") from None
        if len(c0) != 2 or max(abs(v) for v in c0) > self.observer.c_max:
            raise ParameterError(f"RobustController.c0 must be two numbers within +-c_max = "
                                 f"{self.observer.c_max:g} m/s (got {self.c0!r})")
        object.__setattr__(self, "c0", c0)
        object.__setattr__(self, "_law", bind(robust_control, model_feedback=self.model.hot_feedback))
        object.__setattr__(self, "_signals", bind(geometric_signals, model_physical=self.model.hot_physical))

    def hot_params(self):
        m = self.model.hot_params()
        return compound("RobustParams", {"gains": GainsHot, "observer": ObserverHot, "adapt": AdaptationHot,
                                         "model": type(m), "terminal": TerminalHot})(
            self.gains.hot(), self.observer.hot(), self.adaptation.hot(), m, self.terminal.hot_params())

    def initial_state(self) -> np.ndarray:
        """``q_hat = 0``, ``c_hat = c0``, then ``kappa = 1, rho = 0`` per channel: the model as it is."""
        return np.array([0.0, 0.0, self.c0[0], self.c0[1], 1.0, 0.0, 1.0, 0.0])

    def initial_state_from(self, m0) -> np.ndarray:
        """:meth:`initial_state` with the observer at the measured start position (``q~(0) = 0``)."""
        return np.concatenate([np.asarray(m0[:2], dtype=float), self.initial_state()[2:]])

    def evaluate(self, m, r, xc=None, cs=(0.0, 0.0)) -> dict[str, Any]:
        """The law's outputs at one instant, by name (as :meth:`GeometricController.evaluate`), with the
        estimates' rates as ``d_<estimate>`` (by default the states the loop would start from at ``m``)."""
        p = self.hot_params()
        xc = tuple(self.initial_state_from(m) if xc is None else xc)
        u, dxc, o = self._law(0.0, tuple(m), tuple(r), xc, tuple(cs), p)
        named = dict(zip(ROBUST_DIAG_NAMES + SIGNAL_NAMES, (float(v) for v in o + tuple(self._signals(o, u, p)))))
        named.update({f"d_{k}": float(v) for k, v in zip(ESTIMATES, dxc)})
        return dict(named, e1=(named["e11"], named["e12"]), ubar=tuple(float(x) for x in u))
