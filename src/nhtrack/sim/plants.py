"""Plants: what the controller drives. Each right-hand side is pure, ``f(t, x, ubar, p)``.

* :class:`ReducedPlant` - the reduced state equations (18), (20) in
  ``x = (q1, q2, q3, v1, v2)``. With the controller's model equal to the
  plant's, (22) turns them into the chained form (24)-(25), ``v' = uhat``.
* :class:`ConstrainedPlant` - the full model (6) in ``x = (q, eta)`` with the
  reaction force lambda eliminated (NOTES 12); ``eta2`` and lambda are carried
  in the result.

Both plants take the physical control ``ubar`` of (8)-(9), so the controller's
model may differ from the plant's.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..errors import ParameterError
from ..model.auv import constrained_rhs, reaction_force, reduced_rhs
from ..params import AUVParams

__all__ = ["ReducedPlant", "ConstrainedPlant", "PLANTS", "Plant"]


@dataclass(frozen=True)
class _PlantBase:
    params: AUVParams = field(default_factory=AUVParams)
    name: ClassVar[str] = ""
    n_state: ClassVar[int] = 0

    def __post_init__(self) -> None:
        if not isinstance(self.params, AUVParams):
            raise ParameterError(f"{type(self).__name__}.params must be an AUVParams")
        object.__setattr__(self, "p", tuple(self.params.to_array().tolist()))

    def initial_state(self, x0) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class ReducedPlant(_PlantBase):
    """Reduced model (18), (20): ``q' = G(q) v``, ``v' = G^T F + G^T C ubar``.

    Examples
    --------
    >>> import numpy as np
    >>> pl = ReducedPlant()
    >>> pl.rhs(0.0, np.array([0, 0, 0, 1.0, 0]), (0.0, 0.0), pl.p)[:3].tolist()
    [1.0, 0.0, 0.0]
    """

    name: ClassVar[str] = "reduced"
    n_state: ClassVar[int] = 5

    @staticmethod
    def rhs(t, x, ubar, p) -> np.ndarray:
        return np.array(reduced_rhs(x[2], x[3], x[4], ubar[0], ubar[1], p))

    @staticmethod
    def split(x):
        """``(q, v, eta2)`` views of a state or a stack of states."""
        x = np.asarray(x)
        return x[..., 0:3], x[..., 3:5], np.zeros(x.shape[:-1])

    def reaction(self, x, ubar) -> float:
        """lambda the constrained plant would need at this state (``eta2 = 0``)."""
        return reaction_force(x[3], 0.0, x[4], ubar[1], self.p)  # type: ignore[attr-defined]

    def initial_state(self, x0) -> np.ndarray:
        x0 = _as_state(x0, (5,), "x0 for the reduced plant (q1,q2,q3,v1,v2)")
        return x0


@dataclass(frozen=True)
class ConstrainedPlant(_PlantBase):
    """Full constrained model (6), lambda from the constraint (NOTES 12).

    A 5-vector x0 ``(q1, q2, q3, v1, v2)`` starts on the constraint,
    ``eta = (v1, 0, v2)``; a 6-vector gives ``eta`` directly.
    """

    name: ClassVar[str] = "constrained"
    n_state: ClassVar[int] = 6

    @staticmethod
    def rhs(t, x, ubar, p) -> np.ndarray:
        return np.array(constrained_rhs(x[2], x[3], x[4], x[5], ubar[0], ubar[1], p))

    @staticmethod
    def split(x):
        x = np.asarray(x)
        return x[..., 0:3], x[..., [3, 5]], x[..., 4]

    def reaction(self, x, ubar) -> float:
        return reaction_force(x[3], x[4], x[5], ubar[1], self.p)  # type: ignore[attr-defined]

    def initial_state(self, x0) -> np.ndarray:
        a = np.asarray(x0, dtype=float).ravel()
        if a.size == 5:
            a = np.array([a[0], a[1], a[2], a[3], 0.0, a[4]])
        return _as_state(a, (6,), "x0 for the constrained plant (q1,q2,q3,v1,v2[,...])")


def _as_state(x0, shape, what: str) -> np.ndarray:
    try:
        a = np.asarray(x0, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{what}: not numeric (got {x0!r})") from None
    if a.shape != shape:
        raise ParameterError(f"{what}: needs {shape[0]} numbers (got {a.size})")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{what}: must be finite (got {a.tolist()})")
    return a


Plant = ReducedPlant | ConstrainedPlant
PLANTS: dict[str, type] = {"reduced": ReducedPlant, "constrained": ConstrainedPlant}
