"""The AUV's plants and its model for the controller, behind the :class:`nhtrack.protocols.Plant` interface.

* :class:`ReducedPlant` - the reduced state equations (18), (20) in
  ``x = (q1, q2, q3, v1, v2)``. With the controller's model equal to the
  plant's, (22) turns them into the chained form (24)-(25), ``v' = uhat``.
* :class:`ConstrainedPlant` - the full model (6) in ``x = (q, eta)`` with the
  reaction force lambda eliminated (docs/paper-notes.md §12); the sway speed
  ``eta2`` (the constraint error) and lambda are its outputs.
* :class:`UnconstrainedPlant` - the vehicle without the constraint: sway is
  only damped.
* :class:`AUVModel` - the controller's model of the vehicle: the feedback (22)
  and the thrust allocation (8).

Each plant takes the physical control ``ubar`` of (8)-(9), so the controller's
model may differ from the plant's; each is a set of hot functions of
:mod:`nhtrack.vehicles.auv.model` and its parameters, and runs on every path.

Examples
--------
>>> pl = ReducedPlant()
>>> pl.hot_rhs(0.0, (0.0, 0.0, 0.0, 1.0, 0.0), (0.0, 0.0), pl.hot_params())[:3]
(1.0, 0.0, 0.0)
"""
from __future__ import annotations


import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ...backend import rebind
from ...errors import ParameterError
from ...protocols import Plant, VehicleModel
from ...structs import struct
from ...validate import all_finite, finite, vector
from . import model
from .params import AUVHot, AUVParams

__all__ = ["ReducedPlant", "ConstrainedPlant", "UnconstrainedPlant", "DAEPlant", "AUVModel", "AUVBodyHot", "as_state", "as_states"]

#: the constrained plant's parameters: the AUV's and the Baumgarte gain gamma
AUVBodyHot = struct("AUVBodyHot", AUVHot._fields + ("baumgarte",))

MEASUREMENT = ("q1", "q2", "q3", "v1", "v2", "eta2")


def as_state(x0, n: int, what: str) -> np.ndarray:
    """``x0`` as ``n`` finite floats, or a one-line error naming ``what``."""
    a = vector(x0, what)
    if a.size != n:
        raise ParameterError(f"{what}: needs {n} numbers (got {a.size})")
    if not all_finite(a):
        raise ParameterError(f"{what}: must be finite (got {a.tolist()})")
    return a


def as_states(X0: np.ndarray, n: int, what: str) -> np.ndarray:
    """The rows of ``X0`` (N, n) as starts, checked at once: :func:`as_state` of each, the first bad row named."""
    if X0.shape[1] != n:
        raise ParameterError(f"{what}: needs {n} numbers per run (got {X0.shape[1]})")
    if not all_finite(X0):
        i = int(np.argmin(np.isfinite(X0).all(axis=1)))
        raise ParameterError(f"{what}: run {i} must be finite (got {X0[i].tolist()})")
    return np.array(X0, dtype=float)


@dataclass(frozen=True)
class AUVModel(VehicleModel):
    """The controller's model of the AUV: (22) with its own parameters, and the thrust allocation (8)."""

    params: AUVParams = field(default_factory=AUVParams)
    name: ClassVar[str] = "auv"
    input_names: ClassVar[tuple[str, ...]] = ("ubar1", "ubar2")
    requires: ClassVar[tuple[str, ...]] = MEASUREMENT
    hot_feedback = staticmethod(model.auv_feedback)
    hot_physical = staticmethod(model.thrust_of_inputs)
    #: the thrust and deflection limits of (8) (VehicleModel rule 5)
    hot_limit = staticmethod(model.saturate_thrust)

    def __post_init__(self) -> None:
        if not isinstance(self.params, AUVParams):
            raise ParameterError(f"AUVModel.params must be an AUVParams (got {type(self.params).__name__})")

    def hot_params(self):
        return self.params.hot()


@dataclass(frozen=True)
class _AUVPlant(Plant):
    params: AUVParams = field(default_factory=AUVParams)
    input_names: ClassVar[tuple[str, ...]] = ("ubar1", "ubar2")
    measurement_names: ClassVar[tuple[str, ...]] = MEASUREMENT
    q_names: ClassVar[tuple[str, ...]] = ("q1", "q2", "q3")
    v_names: ClassVar[tuple[str, ...]] = ("v1", "v2")
    output_names: ClassVar[tuple[str, ...]] = ("eta2", "lambda")
    constraint_output: ClassVar[str] = "eta2"
    unicycle: ClassVar[bool] = True
    measures_sway: ClassVar[bool] = True
    name: ClassVar[str] = ""

    def __post_init__(self) -> None:
        if not isinstance(self.params, AUVParams):
            raise ParameterError(f"{type(self).__name__}.params must be an AUVParams (got "
                                 f"{type(self.params).__name__})")

    @property
    def n_state(self) -> int:
        return len(self.state_names)  # type: ignore[attr-defined]

    #: the actuator limit of the loop options (Plant rule 6): the thrust and deflection limits of (8)
    hot_limit = staticmethod(model.saturate_thrust)

    @property
    def vehicle_model(self) -> AUVModel:
        """The model a controller of this plant uses for its feedback (22), from the plant's parameters."""
        return AUVModel(self.params)

    def hot_params(self):
        return self.params.hot()

    def parameters(self) -> dict[str, float]:
        """The named parameters (Plant rule 6): the numeric fields of :class:`AUVParams`."""
        return {f.name: getattr(self.params, f.name) for f in dataclasses.fields(self.params)
                if f.name not in ("drag_sign", "sway_coriolis")}

    def hot_params_with(self, values: Mapping[str, float]):
        """The struct with some of :meth:`parameters` replaced (checked again by :class:`AUVParams`)."""
        return dataclasses.replace(self, params=self.params.replace(**values)).hot_params()


@dataclass(frozen=True)
class ReducedPlant(_AUVPlant):
    """Reduced model (18), (20): ``q' = G(q) v``, ``v' = G^T F + G^T C ubar``."""

    name: ClassVar[str] = "reduced"
    state_names: ClassVar[tuple[str, ...]] = ("q1", "q2", "q3", "v1", "v2")
    measures_sway: ClassVar[bool] = False
    hot_rhs = staticmethod(model.reduced_plant_rhs)
    hot_measure = staticmethod(model.reduced_measure)
    hot_outputs = staticmethod(model.reduced_outputs)

    def initial_state(self, x0) -> np.ndarray:
        return as_state(x0, 5, "x0 for the reduced plant (q1,q2,q3,v1,v2)")

    def initial_states(self, X0: np.ndarray) -> np.ndarray:
        """:meth:`initial_state` of every row of ``X0`` at once (Plant rule 8)."""
        return as_states(X0, 5, "x0 for the reduced plant (q1,q2,q3,v1,v2)")


@dataclass(frozen=True)
class _BodyPlant(_AUVPlant):
    """Plants with state ``(q, eta)``; a 5-vector start ``(q1, q2, q3, v1, v2)`` is on the constraint."""

    state_names: ClassVar[tuple[str, ...]] = ("q1", "q2", "q3", "eta1", "eta2", "eta3")
    hot_measure = staticmethod(model.body_measure)

    def initial_state(self, x0) -> np.ndarray:
        a = vector(x0, f"x0 for the {self.name} plant (q1,q2,q3,v1,v2[,...])")
        if a.size == 5:
            a = np.array([a[0], a[1], a[2], a[3], 0.0, a[4]])
        return as_state(a if a.size == 6 else x0, 6, f"x0 for the {self.name} plant (q1,q2,q3,v1,v2[,...])")

    def initial_states(self, X0: np.ndarray) -> np.ndarray:
        """:meth:`initial_state` of every row of ``X0`` at once (Plant rule 8): rows of 5 are on the constraint."""
        if X0.shape[1] == 5:
            X0 = np.insert(X0, 4, 0.0, axis=1)
        return as_states(X0, 6, f"x0 for the {self.name} plant (q1,q2,q3,v1,v2[,...])")


@dataclass(frozen=True)
class ConstrainedPlant(_BodyPlant):
    """Full constrained model (6) as an ODE in ``(q, eta)``, lambda eliminated (docs/paper-notes.md §12).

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
    #: the sway speed is 0 by construction (the constraint): no sensor noise is added to it, as no sensor of a
    #: vehicle that cannot slip reads a sway that varies (the measured value is the constraint's drift, ~1e-16)
    measures_sway: ClassVar[bool] = False
    hot_rhs = staticmethod(model.constrained_plant_rhs)
    hot_outputs = staticmethod(model.constrained_outputs)

    def __post_init__(self) -> None:
        super().__post_init__()
        gamma = finite("ConstrainedPlant", "baumgarte", self.baumgarte)
        if gamma < 0:
            raise ParameterError(f"ConstrainedPlant.baumgarte must be >= 0 (got {self.baumgarte})")
        object.__setattr__(self, "baumgarte", gamma)

    def hot_params(self):
        return AUVBodyHot(*self.params.hot(), self.baumgarte)


@dataclass(frozen=True)
class UnconstrainedPlant(_BodyPlant):
    """The AUV without the ideal constraint: sway is only damped (by ``D_v``).

    State ``(q, eta_r)``, ``eta_r`` relative to the water; see
    :func:`nhtrack.vehicles.auv.model.unconstrained_rhs`. The controller is the
    one designed on the constrained model; it reads ``v = (eta1, eta3)`` and the
    measured sway ``eta2``. Its output ``eta2`` is how far the vehicle is from the
    paper's constraint; ``lambda`` is 0. A current and thrust limits are loop
    options (:class:`nhtrack.loop.options.PlantOptions`).

    Use the physical drag reading (the default): with the printed one the sway
    is *undamped*.
    """

    name: ClassVar[str] = "unconstrained"
    hot_rhs = staticmethod(model.unconstrained_plant_rhs)
    hot_outputs = staticmethod(model.unconstrained_outputs)


@dataclass(frozen=True)
class DAEPlant(ConstrainedPlant):
    """The AUV DAE (6): state ``(q, eta)``, algebraic ``lambda``, index reduced once (docs/paper-notes.md §12).

    ``baumgarte`` gamma turns the algebraic equation into ``eta2' + gamma eta2 = 0``.
    Integrated by IDAS (:mod:`nhtrack.solvers.dae`, extra ``nhtrack[dae]``).
    """

    name: ClassVar[str] = "dae"
    is_dae: ClassVar[bool] = True
    n_alg: ClassVar[int] = 1

    @staticmethod
    def casadi_dae(ca, x, z, u, p):
        """ODE and algebraic residual on CasADi symbols: the hot math of (6), rebound."""
        ode = rebind(model.dae_rhs, "casadi")(x[2], x[3], x[4], x[5], z[0], u[0], u[1], p)
        alg = rebind(model.dae_residual, "casadi")(x[3], x[4], x[5], z[0], u[1], p)
        return list(ode), alg + p.baumgarte * x[4]                 # eta2' + gamma eta2 = 0

    @staticmethod
    def initial_algebraic(x, u, p):
        return [model.reaction_force(x[3], x[4], x[5], u[1], p)]
