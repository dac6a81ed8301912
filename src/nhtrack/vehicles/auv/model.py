"""The planar AUV of Sections 3-4 and 6 of the paper, as plain scalar functions: its hot math.

This module is the single source of the vehicle's equations. Every function
takes floats (and the parameters ``p``, an :data:`~nhtrack.vehicles.auv.params.AUVHot`
read by field name) and returns floats or tuples of floats. Only ``+ - * /``
and the module-level ``sin``, ``cos``, ``hypot`` and ``atan2`` are used, so numba
compiles the functions as they stand and :func:`nhtrack.backend.rebind`
evaluates them on SymPy or CasADi symbols (the tests check the paper's
identities on this very code).

State conventions
-----------------
* configuration ``q = (q1, q2, q3)``: centre-of-mass position and heading;
* body velocity ``eta = (eta1, eta2, eta3)``: surge, sway, yaw rate, Eq. (6);
* reduced velocity ``v = (v1, v2)`` of Eq. (18); on the constraint ``eta = (v1, 0, v2)``.

The plants' hot interface (``*_rhs(t, x, u, p)``, ``*_measure(x, p)``,
``*_outputs(x, u, p)``) is the one :mod:`nhtrack.loop.hot` composes; a
measurement is ``(q1, q2, q3, v1, v2, eta2)``.

Examples
--------
>>> from nhtrack.vehicles.auv.params import AUVParams
>>> p = AUVParams().hot()
>>> bool(body_force(1.0, 0.0, 0.0, p)[0] < 0)   # physical drag opposes surge
True
"""
from __future__ import annotations

from math import atan2, cos, hypot, sin  # noqa: F401  (rebound by the symbolic backends)

__all__ = ["body_force", "reaction_force", "constrained_rhs", "dae_rhs", "dae_residual", "reduced_rhs",
           "projected_drift", "feedback_linearization", "thrust_allocation", "thrust_of_inputs", "unconstrained_rhs",
           "saturate_thrust", "auv_feedback", "reduced_plant_rhs", "reduced_measure", "reduced_outputs",
           "constrained_plant_rhs", "body_measure", "constrained_outputs", "unconstrained_plant_rhs",
           "unconstrained_outputs"]


def body_force(eta1, eta2, eta3, p):
    """Drift forces f(q, eta) in the body frame, Eq. (42).

    With ``p.c_sw = +1`` the sway row is as printed, ``-1`` the standard form (docs/paper-notes.md §9).
    """
    f1 = (p.m22 * eta2 * eta3 - p.d_u * eta1) * p.inv_m11                 # (42) row 1
    f2 = (p.c_sw * p.m11 * eta1 * eta3 - p.d_v * eta2) * p.inv_m22        # (42) row 2
    f3 = ((p.m11 - p.m22) * eta1 * eta2 - p.d_r * eta3) * p.inv_m33       # (42) row 3
    return f1, f2, f3


def reaction_force(eta1, eta2, eta3, ubar2, p):
    """Constraint force lambda that keeps ``eta2' = 0`` (docs/paper-notes.md §12).

    ``R^T A^T = (0, 1, 0)``, so lambda enters only the sway row of (6), and
    differentiating ``eta2 = 0`` once gives ``lambda = -(f2 + alpha2 ubar2)``.
    """
    f2 = body_force(eta1, eta2, eta3, p)[1]
    return -(f2 + p.alpha2 * ubar2)


def dae_rhs(q3, eta1, eta2, eta3, lam, ubar1, ubar2, p):
    """The differential part of the DAE (6) with the reaction force lambda given.

    Returns ``(q1', q2', q3', eta1', eta2', eta3')``: ``q' = R eta`` and
    ``eta' = f + lambda R^T A^T + B ubar`` with ``R^T A^T = (0, 1, 0)``.
    """
    c, s = cos(q3), sin(q3)
    f1, f2, f3 = body_force(eta1, eta2, eta3, p)
    return (c * eta1 - s * eta2,                     # q' = R eta, (6)-(7)
            s * eta1 + c * eta2,
            eta3,
            f1 + p.alpha1 * ubar1,                   # eta' = f + lam R^T A^T + B ubar
            f2 + lam + p.alpha2 * ubar2,
            f3 + p.alpha3 * ubar2)


def dae_residual(eta1, eta2, eta3, lam, ubar2, p):
    """Index-1 algebraic equation of the DAE: ``d/dt (A q') = eta2' = 0`` (docs/paper-notes.md §12).

    The velocity constraint ``eta2 = 0`` has index 2; differentiated once it
    becomes ``f2 + lambda + alpha2 ubar2 = 0``, solvable for lambda.
    """
    return body_force(eta1, eta2, eta3, p)[1] + lam + p.alpha2 * ubar2


def constrained_rhs(q3, eta1, eta2, eta3, ubar1, ubar2, p, gamma=0.0):
    """Right-hand side of the constrained model (6) in ``(q, eta)``, lambda eliminated.

    ``gamma > 0`` adds Baumgarte stabilization: ``lambda - gamma eta2`` makes
    the constraint error obey ``eta2' = -gamma eta2`` instead of ``eta2' = 0``.
    """
    lam = reaction_force(eta1, eta2, eta3, ubar2, p) - gamma * eta2
    return dae_rhs(q3, eta1, eta2, eta3, lam, ubar1, ubar2, p)


def projected_drift(v1, eta2, v2, p):
    """``G^T F(q, q')`` of Eq. (20) for the AUV, with ``q' = R eta``.

    ``G^T R f = (f1, f3)`` and ``G^T R w^ R^T q' = (-eta2 eta3, 0)``; on the
    constraint (``eta2 = 0``) every gyroscopic product drops out
    (docs/paper-notes.md §11). ``G^T G' = 0`` for the G of (16) (§1).
    """
    f1, _f2, f3 = body_force(v1, eta2, v2, p)
    return f1 - eta2 * v2, f3


def reduced_rhs(q3, v1, v2, ubar1, ubar2, p):
    """Reduced state equations (18) and (20) driven by the physical ``ubar``.

    ``v' = G^T F + G^T C ubar`` with ``G^T C = diag(alpha1, alpha3)`` (21). Under
    the feedback (22) with the same parameters this is exactly (24)-(25):
    ``v' = uhat``.
    """
    d1, d2 = projected_drift(v1, 0.0, v2, p)
    return (v1 * cos(q3),                            # (24)
            v1 * sin(q3),
            v2,                                      # (25)
            d1 + p.alpha1 * ubar1,                   # (20)-(21)
            d2 + p.alpha3 * ubar2)


def feedback_linearization(v1, eta2, v2, uhat1, uhat2, p):
    """Static feedback (22): the ``ubar`` that gives ``v' = uhat`` under model ``p``."""
    d1, d2 = projected_drift(v1, eta2, v2, p)
    return (uhat1 - d1) * p.inv_alpha1, (uhat2 - d2) * p.inv_alpha3   # (22), G^T G' v = 0


def thrust_allocation(ubar1, ubar2):
    """Physical thrust (8): magnitude ``u1 = |ubar| >= 0`` and angle ``u2``.

    ``u2 = atan2(ubar2, ubar1)``; it is undefined where ``ubar = 0`` and returned
    as 0 there (docs/paper-notes.md §13).
    """
    return hypot(ubar1, ubar2), atan2(ubar2, ubar1)


def thrust_of_inputs(u):
    """:func:`thrust_allocation` of the input tuple ``u = (ubar1, ubar2)``: the model's ``hot_physical``."""
    return thrust_allocation(u[0], u[1])


def unconstrained_rhs(q3, eta1, eta2, eta3, ubar1, ubar2, p):
    """3-DOF vehicle without the sway constraint: ``q' = R eta_r``, ``eta_r' = f(eta_r) + B ubar``.

    ``eta_r`` is the velocity relative to the water (body frame); a constant,
    irrotational current adds to ``q'`` (the loop adds it, as for every plant).
    Sway is only damped, by ``d_v``: no lambda.
    """
    c, s = cos(q3), sin(q3)
    f1, f2, f3 = body_force(eta1, eta2, eta3, p)
    return (c * eta1 - s * eta2,
            s * eta1 + c * eta2,
            eta3,
            f1 + p.alpha1 * ubar1,
            f2 + p.alpha2 * ubar2,
            f3 + p.alpha3 * ubar2)


def saturate_thrust(ubar1, ubar2, u_max, delta_max):
    """Actuator limits on the physical thrust (8): ``u1 <= u_max``, ``|u2| <= delta_max``.

    The magnitude is clipped first, then the deflection angle; returns the
    applied ``ubar``. ``u_max = inf`` and ``delta_max >= pi`` mean no limit.
    """
    u1, u2 = thrust_allocation(ubar1, ubar2)
    if u1 > u_max:
        u1 = u_max
    if u2 > delta_max:
        u2 = delta_max
    elif u2 < -delta_max:
        u2 = -delta_max
    return u1 * cos(u2), u1 * sin(u2)


# -- the plants' hot interface (nhtrack.loop.hot) -------------------------------------------------------
def auv_feedback(m, uhat1, uhat2, p):
    """The controller's model of the AUV: (22) on a measurement ``(q1, q2, q3, v1, v2, eta2)``."""
    return feedback_linearization(m[3], m[5], m[4], uhat1, uhat2, p)


def reduced_plant_rhs(t, x, u, p):
    """The reduced plant (18), (20) on ``x = (q1, q2, q3, v1, v2)``."""
    return reduced_rhs(x[2], x[3], x[4], u[0], u[1], p)


def reduced_measure(x, p):
    """``(q1, q2, q3, v1, v2, eta2 = 0)``: the reduced coordinates satisfy the constraint."""
    return x[0], x[1], x[2], x[3], x[4], 0.0


def reduced_outputs(x, u, p):
    """``(eta2, lambda)``: lambda is the force the constrained plant would need here."""
    return 0.0, reaction_force(x[3], 0.0, x[4], u[1], p)


def constrained_plant_rhs(t, x, u, p):
    """The constrained plant (6) on ``x = (q, eta)``, lambda eliminated, with the Baumgarte gain ``p.baumgarte``."""
    return constrained_rhs(x[2], x[3], x[4], x[5], u[0], u[1], p, p.baumgarte)


def body_measure(x, p):
    """``(q1, q2, q3, v1 = eta1, v2 = eta3, eta2)`` of a ``(q, eta)`` plant."""
    return x[0], x[1], x[2], x[3], x[5], x[4]


def constrained_outputs(x, u, p):
    """``(eta2, lambda)``: the constraint error ``A(q) q' = eta2`` and the reaction force."""
    return x[4], reaction_force(x[3], x[4], x[5], u[1], p)


def unconstrained_plant_rhs(t, x, u, p):
    """The unconstrained plant on ``x = (q, eta_r)``."""
    return unconstrained_rhs(x[2], x[3], x[4], x[5], u[0], u[1], p)


def unconstrained_outputs(x, u, p):
    """``(eta2, lambda = 0)``: the sway speed, how far the vehicle is from the constraint."""
    return x[4], 0.0
