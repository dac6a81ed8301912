"""Plant options on the SciPy path: a plant behind real actuators and sensors.

:class:`ShapedPlant` wraps a reduced, constrained or unconstrained plant with
the :class:`~nhtrack.params.PlantOptions` of the compiled engine: thrust and
deflection limits, a first-order actuator lag (two more states), seeded
measurement noise and a constant current. It uses the same hot functions as
the engine (``saturate_thrust``, ``noise6``), wired by
:func:`nhtrack.sim.simulate` instead of the numba kernels, so the two paths
check each other.

Examples
--------
>>> from nhtrack import CircleReference, GeometricController, ReducedPlant, PlantOptions, simulate
>>> pl = ShapedPlant(ReducedPlant(), PlantOptions(tau=0.1, u_max=30.0))
>>> res = simulate(pl, GeometricController(), CircleReference(), [0] * 5, 10.0, dt_out=0.1)
>>> res.status.name, pl.n_state, bool(abs(res.ubar_applied).max() <= 30.0)
('OK', 7, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..model.auv import saturate_thrust
from ..params import PlantOptions
from .plants import ConstrainedPlant, ReducedPlant, UnconstrainedPlant

__all__ = ["ShapedPlant"]

_NOISE: list[Any] = []


def _noise6(seed: int, t: float, dt: float):
    """The engine's noise function, compiled (same bits as the engine)."""
    if not _NOISE:
        from ..backend import jit
        from .noise import noise6
        _NOISE.append(jit(noise6))
    return _NOISE[0](seed, t, dt)


@dataclass(frozen=True)
class ShapedPlant:
    """``base`` driven through limits and a lag, measured with noise, in a current.

    Parameters
    ----------
    base : ReducedPlant, ConstrainedPlant or UnconstrainedPlant
        The vehicle. An UnconstrainedPlant must leave its own current and
        limits at their defaults (give them here).
    options : PlantOptions
    """

    base: Any
    options: PlantOptions = field(default_factory=PlantOptions)
    name: ClassVar[str] = "shaped"

    def __post_init__(self) -> None:
        if type(self.base) not in (ReducedPlant, ConstrainedPlant, UnconstrainedPlant):
            raise ParameterError("ShapedPlant.base must be a ReducedPlant, ConstrainedPlant or UnconstrainedPlant "
                                 f"(got {type(self.base).__name__})")
        if not isinstance(self.options, PlantOptions):
            raise ParameterError(f"ShapedPlant.options must be a PlantOptions (got {type(self.options).__name__})")
        b = self.base
        if isinstance(b, UnconstrainedPlant) and (b.current != (0.0, 0.0) or b.u_max != math.inf
                                                  or b.delta_max != math.pi):
            raise ParameterError("ShapedPlant: give the current and limits in options, not on the UnconstrainedPlant")
        if isinstance(b, ConstrainedPlant) and b.baumgarte:
            raise ParameterError("ShapedPlant: the constrained base must not use Baumgarte (as on the engine)")
        object.__setattr__(self, "p", b.p)

    @property
    def nb(self) -> int:
        return self.base.n_state

    @property
    def n_state(self) -> int:
        return self.nb + (2 if self.options.tau > 0 else 0)

    # -- actuators ---------------------------------------------------------------------------------
    def limited(self, ubar):
        o = self.options
        if o.u_max < math.inf or o.delta_max < math.pi:
            return saturate_thrust(ubar[0], ubar[1], o.u_max, o.delta_max)
        return ubar[0], ubar[1]

    def applied(self, x, ubar):
        """The ubar the vehicle gets: the lag states, or the limited command."""
        if self.options.tau > 0:
            return x[self.nb], x[self.nb + 1]
        return self.limited(ubar)

    def rhs(self, t, x, ubar, p) -> np.ndarray:
        o, nb = self.options, self.nb
        a = self.applied(x, ubar)
        d = np.asarray(self.base.rhs(t, x[:nb], a, p), dtype=float)
        d[0] += o.current[0]
        d[1] += o.current[1]
        if o.tau <= 0:
            return d
        s = self.limited(ubar)
        return np.concatenate([d, [(s[0] - a[0]) / o.tau, (s[1] - a[1]) / o.tau]])

    # -- sensors -----------------------------------------------------------------------------------
    def measure(self, t, x):
        """``(q, v, eta2)`` as the controller sees them at time ``t``."""
        q, v, eta2 = self.base.qv(x[:self.nb])
        o = self.options
        if not o.has_noise:
            return q, v, eta2
        n = _noise6(o.seed, float(t), o.noise_dt)
        e2 = eta2 + o.noise_v * n[4] if self.nb == 6 else eta2
        return ((q[0] + o.noise_q * n[0], q[1] + o.noise_q * n[1], q[2] + o.noise_theta * n[2]),
                (v[0] + o.noise_v * n[3], v[1] + o.noise_r * n[5]), e2)

    # -- the plant protocol ------------------------------------------------------------------------
    def qv(self, x):
        return self.base.qv(x[:self.nb])

    def split(self, X):
        return self.base.split(np.asarray(X)[..., :self.nb])

    def constraint_error(self, X) -> np.ndarray:
        return self.base.constraint_error(np.asarray(X)[..., :self.nb])

    def reaction(self, x, ubar) -> float:
        return self.base.reaction(x[:self.nb], self.applied(x, ubar))

    def initial_state(self, x0) -> np.ndarray:
        x = self.base.initial_state(x0)
        return np.concatenate([x, np.zeros(2)]) if self.options.tau > 0 else x
