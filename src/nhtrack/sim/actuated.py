"""Plant options on the SciPy path: a plant behind real actuators and sensors.

:class:`ShapedPlant` wraps a reduced, constrained or unconstrained plant with
the :class:`~nhtrack.params.PlantOptions` of the compiled engine: thrust and
deflection limits, a first-order actuator lag (two more states), seeded
measurement noise and a constant current. The sensor and actuator math is the
engine's own (:func:`nhtrack.sim.engine.measure` and
:func:`~nhtrack.sim.engine.applied`); what differs is the wiring and the
integrator (:func:`nhtrack.sim.simulate` and SciPy instead of the numba
kernels), so the two paths check each other.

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
from ..params import PlantOptions
from . import engine
from .plants import ConstrainedPlant, ReducedPlant, UnconstrainedPlant

__all__ = ["ShapedPlant"]

_MEASURE: list[Any] = []


def _measure():
    """The engine's sensor model, compiled (it evaluates the counter-based noise)."""
    if not _MEASURE:
        from ..backend import jit
        _MEASURE.append(jit(engine.measure))
    return _MEASURE[0]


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
        object.__setattr__(self, "_po", tuple(self.options.to_array().tolist()))    # the engine's packing
        object.__setattr__(self, "_pk", 0 if type(b) is ReducedPlant else 1)           # 0: no sway to measure

    @property
    def nb(self) -> int:
        return self.base.n_state

    @property
    def n_state(self) -> int:
        return self.nb + (2 if self.options.tau > 0 else 0)

    # -- actuators ---------------------------------------------------------------------------------
    def applied(self, x, ubar):
        """The ubar the vehicle gets: the lag states, or the limited command."""
        return engine.applied(x, self._pk, ubar, self._po)[:2]       # lag states after the plant's, as there

    def rhs(self, t, x, ubar, p) -> np.ndarray:
        o, nb = self.options, self.nb
        a1, a2, s1, s2 = engine.applied(x, self._pk, ubar, self._po)
        d = np.asarray(self.base.rhs(t, x[:nb], (a1, a2), p), dtype=float)
        d[0] += o.current[0]
        d[1] += o.current[1]
        if o.tau <= 0:
            return d
        return np.concatenate([d, [(s1 - a1) / o.tau, (s2 - a2) / o.tau]])

    # -- sensors -----------------------------------------------------------------------------------
    def measure(self, t, x):
        """``(q, v, eta2)`` as the controller sees them at time ``t``."""
        q, v, eta2 = self.base.qv(x[:self.nb])
        m = _measure()(float(t), q[0], q[1], q[2], v[0], float(eta2), v[1], self._pk, self._po)
        return (m[0], m[1], m[2]), (m[3], m[5]), m[4]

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
