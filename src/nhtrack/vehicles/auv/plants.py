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
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..model.auv import (constrained_rhs, reaction_force, reduced_rhs, saturate_thrust,
                         unconstrained_rhs)
from ..params import AUVParams

__all__ = ["ReducedPlant", "ConstrainedPlant", "UnconstrainedPlant", "SymbolicPlant", "SymbolicConstrainedPlant", "Plant"]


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

    @staticmethod
    def qv(x):
        """``(q, v, eta2)`` of one state, as the controller reads it."""
        return (x[0], x[1], x[2]), (x[3], x[4]), 0.0

    @staticmethod
    def constraint_error(X) -> np.ndarray:
        """Zero: the reduced coordinates satisfy the constraint by construction."""
        return np.zeros(np.asarray(X).shape[:-1])

    def reaction(self, x, ubar) -> float:
        """lambda the constrained plant would need at this state (``eta2 = 0``)."""
        return reaction_force(x[3], 0.0, x[4], ubar[1], self.p)  # type: ignore[attr-defined]

    def initial_state(self, x0) -> np.ndarray:
        x0 = _as_state(x0, (5,), "x0 for the reduced plant (q1,q2,q3,v1,v2)")
        return x0


@dataclass(frozen=True)
class _BodyVelocityPlant(_PlantBase):
    """Shared by the plants with state ``(q, eta)``: the controller reads ``v = (eta1, eta3)``."""

    n_state: ClassVar[int] = 6

    @staticmethod
    def split(x):
        x = np.asarray(x)
        return x[..., 0:3], x[..., [3, 5]], x[..., 4]

    @staticmethod
    def qv(x):
        return (x[0], x[1], x[2]), (x[3], x[5]), x[4]

    @staticmethod
    def constraint_error(X) -> np.ndarray:
        """``A(q) q' = eta2`` per sample: the sway speed, zero under the constraint (10)."""
        return np.asarray(X)[..., 4]

    def initial_state(self, x0) -> np.ndarray:
        a = np.asarray(x0, dtype=float).ravel()
        if a.size == 5:
            a = np.array([a[0], a[1], a[2], a[3], 0.0, a[4]])
        return _as_state(a, (6,), f"x0 for the {self.name} plant (q1,q2,q3,v1,v2[,...])")


@dataclass(frozen=True)
class ConstrainedPlant(_BodyVelocityPlant):
    """Full constrained model (6) as an ODE in ``(q, eta)``, lambda eliminated (NOTES 12).

    A 5-vector x0 ``(q1, q2, q3, v1, v2)`` starts on the constraint,
    ``eta = (v1, 0, v2)``; a 6-vector gives ``eta`` directly.

    Parameters
    ----------
    params : AUVParams
    baumgarte : float
        Baumgarte gain gamma >= 0: the reaction force becomes
        ``lambda - gamma eta2``, so a constraint error decays as
        ``eta2' = -gamma eta2``. With 0 (default) the constraint error of an
        exactly consistent start stays at rounding level, since ``eta2' = 0``
        holds identically.
    """

    baumgarte: float = 0.0
    name: ClassVar[str] = "constrained"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.baumgarte) and self.baumgarte >= 0):
            raise ParameterError(f"ConstrainedPlant.baumgarte must be >= 0 (got {self.baumgarte})")

    def rhs(self, t, x, ubar, p) -> np.ndarray:
        return np.array(constrained_rhs(x[2], x[3], x[4], x[5], ubar[0], ubar[1], p, self.baumgarte))

    def reaction(self, x, ubar) -> float:
        return reaction_force(x[3], x[4], x[5], ubar[1], self.p)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class UnconstrainedPlant(_BodyVelocityPlant):
    """The AUV without the ideal constraint: sway is only damped, in a constant current.

    State ``(q, eta_r)``, ``eta_r`` relative to the water; see
    :func:`nhtrack.model.auv.unconstrained_rhs`. The controller is the one
    designed on the constrained model; it reads ``v = (eta1, eta3)`` and the
    measured sway ``eta2``. ``constraint_error`` is the sway speed ``eta2``,
    how far the vehicle is from the paper's constraint; ``lambda`` is 0.

    Parameters
    ----------
    params : AUVParams
        Use the physical drag reading (the default): with the printed one the
        sway is *undamped*.
    current : (float, float)
        Constant ocean current in the inertial frame [m/s].
    u_max, delta_max : float
        Thrust limit ``u1 <= u_max`` [N] and deflection limit ``|u2| <= delta_max``
        [rad] of (8); the result's ``ubar`` is the *commanded* value.
    """

    current: tuple[float, float] = (0.0, 0.0)
    u_max: float = float("inf")
    delta_max: float = float(np.pi)
    name: ClassVar[str] = "unconstrained"

    def __post_init__(self) -> None:
        super().__post_init__()
        c = np.asarray(self.current, dtype=float).ravel()
        if c.size != 2 or not np.all(np.isfinite(c)):
            raise ParameterError(f"UnconstrainedPlant.current must be 2 finite numbers (got {self.current!r})")
        object.__setattr__(self, "current", (float(c[0]), float(c[1])))
        if not (self.u_max > 0):
            raise ParameterError(f"UnconstrainedPlant.u_max must be > 0 (got {self.u_max})")
        if not (0 < self.delta_max <= np.pi):
            raise ParameterError(f"UnconstrainedPlant.delta_max must be in (0, pi] (got {self.delta_max})")

    def rhs(self, t, x, ubar, p) -> np.ndarray:
        ub = saturate_thrust(ubar[0], ubar[1], self.u_max, self.delta_max)
        return np.array(unconstrained_rhs(x[2], x[3], x[4], x[5], ub[0], ub[1], p, *self.current))

    def reaction(self, x, ubar) -> float:
        return 0.0


@dataclass(frozen=True)
class SymbolicPlant:
    """Reduced model generated by the symbolic toolkit, ``x = (q, v)``.

    Parameters
    ----------
    model : CompiledModel
        From :func:`nhtrack.model.codegen.compile_model`.
    params : sequence or mapping
        Values of ``model.param_names``.

    Controllers of Section 5 read ``q[:3]`` and ``v[:2]``; they apply where the
    reduced kinematics are the unicycle's (``model.fits_unicycle``).
    """

    model: Any
    params: Any = None
    name: ClassVar[str] = "symbolic"

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", self.model.bind(self.params).p)

    @property
    def n_state(self) -> int:
        return self.model.n + self.model.k

    def rhs(self, t, x, ubar, p) -> np.ndarray:
        n = self.model.n
        return np.array(self.model.rhs(x[:n], x[n:], ubar, p))

    def qv(self, x):
        n = self.model.n
        return (x[0], x[1], x[2]), (x[n], x[n + 1]), 0.0

    def split(self, X):
        X = np.asarray(X)
        n = self.model.n
        return X[..., :n], X[..., n:], np.zeros(X.shape[:-1])

    def constraint_error(self, X) -> np.ndarray:
        return np.zeros(np.asarray(X).shape[:-1])

    def reaction(self, x, ubar) -> float:
        n = self.model.n
        q, v = list(x[:n]), list(x[n:])
        qd = self.model.kinematics(q, v, self.p)  # type: ignore[attr-defined]
        return self.model.lam(q, qd, ubar, self.p)[0]  # type: ignore[attr-defined]

    def initial_state(self, x0) -> np.ndarray:
        return _as_state(x0, (self.n_state,), f"x0 for the {self.model.name} plant (q, v)")


@dataclass(frozen=True)
class SymbolicConstrainedPlant:
    """A symbolic system's form (1) as an ODE in ``x = (q, q')``, lambda eliminated.

    ``lambda(q, q', u)`` comes from the differentiated constraint; ``baumgarte``
    gamma >= 0 subtracts ``gamma (A M^-1 A^T)^-1 A q'``, so that the constraint
    error obeys ``(A q')' = -gamma A q'``. A start ``(q, v)`` (n + k numbers)
    is lifted to ``q' = G(q) v``.
    """

    model: Any
    params: Any = None
    baumgarte: float = 0.0
    name: ClassVar[str] = "symbolic-constrained"

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", self.model.bind(self.params).p)
        if not (np.isfinite(self.baumgarte) and self.baumgarte >= 0):
            raise ParameterError(f"{type(self).__name__}.baumgarte must be >= 0 (got {self.baumgarte})")

    @property
    def n_state(self) -> int:
        return 2 * self.model.n

    def _lam(self, q, qd, ubar):
        lam = self.model.lam(q, qd, ubar, self.p)
        if self.baumgarte:
            st = self.model.lam_stab(q, qd, self.p)
            lam = tuple(a - self.baumgarte * b for a, b in zip(lam, st))
        return lam

    def rhs(self, t, x, ubar, p) -> np.ndarray:
        n = self.model.n
        q, qd = x[:n], x[n:]
        return np.concatenate([qd, self.model.accel(q, qd, self._lam(q, qd, ubar), ubar, p)])

    def qv(self, x):
        n = self.model.n
        v = self.model.v_of_qd(x[:n], x[n:], self.p)
        return (x[0], x[1], x[2]), (v[0], v[1]), 0.0

    def split(self, X):
        X = np.asarray(X)
        n = self.model.n
        V = np.array([self.model.v_of_qd(r[:n], r[n:], self.p) for r in X.reshape(-1, 2 * n)])
        return X[..., :n], V.reshape(X.shape[:-1] + (self.model.k,)), np.zeros(X.shape[:-1])

    def reaction_vector(self, x, ubar):
        n = self.model.n
        return list(self._lam(list(x[:n]), list(x[n:]), ubar))

    def reaction(self, x, ubar) -> float:
        return self.reaction_vector(x, ubar)[0]

    def constraint_error(self, X) -> np.ndarray:
        """``|A(q) q'|`` per sample."""
        n = self.model.n
        X = np.asarray(X).reshape(-1, 2 * n)
        return np.array([np.linalg.norm(self.model.constraint(r[:n], r[n:], self.p)) for r in X])

    def initial_state(self, x0) -> np.ndarray:
        n, k = self.model.n, self.model.k
        a = np.asarray(x0, dtype=float).ravel()
        if a.size == n + k:
            qd = np.asarray(self.model.kinematics(a[:n], a[n:], self.p), dtype=float)
            a = np.concatenate([a[:n], qd])
        return _as_state(a, (2 * n,), f"x0 for the {self.model.name} plant (q, v) or (q, q')")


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


Plant = ReducedPlant | ConstrainedPlant | SymbolicPlant | SymbolicConstrainedPlant
