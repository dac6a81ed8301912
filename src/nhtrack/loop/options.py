"""Loop options: what separates a real vehicle from the ideal plant (limits, lag, noise, current)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..protocols import Current, check
from ..structs import struct
from ..validate import finite
from .currents import NO_CURRENT

__all__ = ["PlantOptions", "OptionsHot", "MAX_SEED"]

#: seeds are carried exactly in a float64 field
MAX_SEED = 2**53 - 1

#: the options as the loop's hot functions read them
OptionsHot = struct("OptionsHot", ("u_max", "delta_max", "tau", "current_x", "current_y", "noise_q", "noise_theta",
                                   "noise_v", "noise_r", "noise_dt", "seed"))


@dataclass(frozen=True)
class PlantOptions:
    """What separates a real vehicle from the ideal plant: limits, lag, noise, current.

    Parameters
    ----------
    u_max : float
        Thrust limit ``u1 <= u_max`` [N] of (8); ``inf`` (default) for none.
    delta_max : float
        Thruster deflection limit ``|u2| <= delta_max`` [rad], in (0, pi]; pi for none.
    tau : float
        Time constant [s] of a first-order actuator lag on the applied ``ubar``
        (``ubar_a' = (sat(ubar) - ubar_a) / tau``, starting at rest); 0 for none.
    current : (float, float) or Current
        Irrotational ocean current in the inertial frame [m/s]: a constant
        ``(cx, cy)``, or a current that varies in time and space
        (:class:`~nhtrack.loop.currents.ExpressionCurrent`,
        :class:`~nhtrack.loop.currents.FunctionCurrent`, or any
        :class:`nhtrack.protocols.Current`). The plant's velocity states are
        then relative to the water.
    noise_q, noise_theta, noise_v, noise_r : float
        Standard deviations of the measurement noise on the position [m], the
        heading [rad], the body speeds [m/s] and the yaw rate [rad/s]. The
        controller sees ``x + n(t)`` (its terminal switch too); metrics use
        the true state. ``noise_v`` adds to the surge speed ``eta1`` on every
        unicycle-type plant, and to the sway speed ``eta2`` only where the
        plant measures a sway that varies (``Plant.measures_sway``: the
        unconstrained plant); the reduced and constrained plants have
        ``eta2 = 0`` by construction and no noise on it.
    noise_dt : float
        Knot spacing [s] of the noise: i.i.d. Gaussian knots every ``noise_dt``,
        linear in between, so that the closed loop stays an ODE.
    seed : int
        Seed of the noise, in ``[0, 2**53)``. The same seed gives the same noise.

    Examples
    --------
    >>> PlantOptions(u_max=20.0).hot()[:3]
    (20.0, 3.141592653589793, 0.0)
    >>> PlantOptions(tau=-1)
    Traceback (most recent call last):
    ...
    nhtrack.errors.ParameterError: PlantOptions.tau must be >= 0 (got -1.0); 0 means no actuator lag
    """

    u_max: float = math.inf
    delta_max: float = math.pi
    tau: float = 0.0
    current: tuple[float, float] | Current = (0.0, 0.0)
    noise_q: float = 0.0
    noise_theta: float = 0.0
    noise_v: float = 0.0
    noise_r: float = 0.0
    noise_dt: float = 0.01
    seed: int = 0

    def __post_init__(self) -> None:
        c = "PlantOptions"
        u = math.nan if isinstance(self.u_max, (bool, np.bool_)) or not isinstance(
            self.u_max, (int, float, np.integer, np.floating)) else float(self.u_max)
        if not (u > 0):
            raise ParameterError(f"{c}.u_max must be > 0 (got {self.u_max!r}); use inf for no thrust limit")
        object.__setattr__(self, "u_max", u)
        d = finite(c, "delta_max", self.delta_max)
        if not (0 < d <= math.pi):
            raise ParameterError(f"{c}.delta_max must be in (0, pi] (got {d}); pi means no deflection limit")
        object.__setattr__(self, "delta_max", d)
        for f, why in (("tau", "0 means no actuator lag"), ("noise_q", "0 means no noise"),
                       ("noise_theta", "0 means no noise"), ("noise_v", "0 means no noise"),
                       ("noise_r", "0 means no noise")):
            v = finite(c, f, getattr(self, f))
            if v < 0:
                raise ParameterError(f"{c}.{f} must be >= 0 (got {v}); {why}")
            object.__setattr__(self, f, v)
        ndt = finite(c, "noise_dt", self.noise_dt)
        if ndt <= 0:
            raise ParameterError(f"{c}.noise_dt must be > 0 (got {ndt}); pass the noise knot spacing in s")
        object.__setattr__(self, "noise_dt", ndt)
        object.__setattr__(self, "current", _current(self.current))
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not (0 <= int(s) <= MAX_SEED):
            raise ParameterError(f"{c}.seed must be an integer in [0, 2**53) (got {s!r})")
        object.__setattr__(self, "seed", int(s))

    @property
    def current_field(self) -> Any:
        """The varying current (:class:`nhtrack.protocols.Current`): the one given, or still water when the
        current is a constant (which :meth:`hot` carries as ``current_x``, ``current_y``)."""
        return NO_CURRENT if isinstance(self.current, tuple) else self.current

    @property
    def constant_current(self) -> tuple[float, float]:
        """The constant part of the current [m/s]: ``current`` if it is a pair, else (0, 0)."""
        return self.current if isinstance(self.current, tuple) else (0.0, 0.0)

    @property
    def has_noise(self) -> bool:
        return self.noise_q + self.noise_theta + self.noise_v + self.noise_r > 0

    def hot(self) -> OptionsHot:
        """The options as the loop reads them (:data:`OptionsHot`)."""
        cx, cy = self.constant_current
        return OptionsHot(self.u_max, self.delta_max, self.tau, cx, cy, self.noise_q,
                          self.noise_theta, self.noise_v, self.noise_r, self.noise_dt, float(self.seed))

    def replace(self, **changes: Any) -> PlantOptions:
        return dataclasses.replace(self, **changes)


def _current(value: Any) -> Any:
    """A current as the options keep it: a pair of finite floats, or an object of the Current protocol."""
    if hasattr(value, "hot_eval") or hasattr(value, "hot_params"):
        check(value, Current, "PlantOptions.current")
        code = getattr(getattr(value.hot_eval, "py_func", value.hot_eval), "__code__", None)
        if code is None or code.co_argcount != 4 or not hasattr(value.hot_params(), "_fields"):
            raise ParameterError(f"PlantOptions.current: {type(value).__name__} is not a current: its hot_eval must "
                                 "be f(t, x, y, p) -> (cx, cy) on the struct p = hot_params() (a reference is no "
                                 "current; see nhtrack.protocols.Current)")
        return value
    try:
        cur = tuple(finite("PlantOptions", "current", x) for x in value)
    except (TypeError, ParameterError):
        cur = ()
    if len(cur) != 2:
        raise ParameterError(f"PlantOptions.current must be two finite numbers (cx, cy) or a current object "
                             f"(ExpressionCurrent, FunctionCurrent; got {value!r})")
    return cur


