"""Example systems: the AUV of the paper and the classic nonholonomic benchmarks.

Each function returns a validated :class:`~nhtrack.vehicles.symbolic.system.NonholonomicSystem`.

Examples
--------
>>> from nhtrack.vehicles.symbolic.integrability import integrability
>>> s = knife_edge()
>>> integrability(s.A, s.q).verdict
'nonholonomic'
"""
from __future__ import annotations

import sympy as sp

from .system import NonholonomicSystem

__all__ = ["auv_system", "AUV_PARAM_SYMBOLS", "AUV_ETA", "unicycle", "knife_edge", "rolling_disc",
           "x_dy", "exact_form", "EXAMPLES"]

#: Parameter symbols of the symbolic AUV, named as the fields of
#: :data:`nhtrack.vehicles.auv.params.AUVHot`, so the generated functions read
#: ``AUVParams().hot()`` directly (by name; the reciprocals are not used).
AUV_PARAM_SYMBOLS = sp.symbols("m11 m22 m33 alpha1 alpha2 alpha3 d_u d_v d_r c_sw", real=True)
AUV_ETA = sp.symbols("eta1 eta2 eta3", real=True)


def auv_system() -> NonholonomicSystem:
    """The planar AUV (6)-(10), (42) in the body frame, converted to form (1).

    Drag enters as ``-d_i eta_i / m_ii`` (``d = |D|`` in the physical reading,
    ``d = D`` as printed), and ``c_sw = +1`` keeps the printed sway Coriolis sign.
    """
    q1, q2, q3 = sp.symbols("q1 q2 q3", real=True)
    m11, m22, m33, a1, a2, a3, du, dv, dr, csw = AUV_PARAM_SYMBOLS
    e1, e2, e3 = AUV_ETA
    c, s = sp.cos(q3), sp.sin(q3)
    R = sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])                          # (7)
    f = sp.Matrix([(m22 * e2 * e3 - du * e1) / m11,                             # (42)
                   (csw * m11 * e1 * e3 - dv * e2) / m22,
                   ((m11 - m22) * e1 * e2 - dr * e3) / m33])
    A = sp.Matrix([[-s, c, 0]])                                                  # (10)
    B = sp.Matrix([[a1, 0], [0, a2], [0, a3]])                                   # (9)
    u = sp.symbols("ubar1 ubar2", real=True)
    return NonholonomicSystem.from_body_frame([q1, q2, q3], R, f, A, B, eta=AUV_ETA, u=u, name="auv")


def unicycle() -> NonholonomicSystem:
    """Unit-mass unicycle: no sideways slip, a push along the heading and a turning torque."""
    x, y, th = sp.symbols("x y theta", real=True)
    c, s = sp.cos(th), sp.sin(th)
    return NonholonomicSystem([x, y, th], [[s, -c, 0]], [[c, 0], [s, 0], [0, 1]], name="unicycle")


def knife_edge() -> NonholonomicSystem:
    """Knife edge on an inclined plane (Bloch): gravity ``g sin(alpha)`` along x.

    ``m = J = 1``; the blade cannot slide sideways, ``x' sin(phi) - y' cos(phi) = 0``.
    """
    x, y, ph = sp.symbols("x y phi", real=True)
    g, al = sp.symbols("g alpha", positive=True)
    c, s = sp.cos(ph), sp.sin(ph)
    return NonholonomicSystem([x, y, ph], [[s, -c, 0]], [[c, 0], [s, 0], [0, 1]],
                              F=[g * sp.sin(al), 0, 0], name="knife_edge")


def rolling_disc() -> NonholonomicSystem:
    """Vertical rolling disc: position (x, y), rolling angle theta, heading phi.

    Rolls without slipping, ``x' = r theta' cos(phi)``, ``y' = r theta' sin(phi)``;
    mass matrix ``diag(m, m, I, J)``; torques on theta and phi.
    """
    x, y, th, ph = sp.symbols("x y theta phi", real=True)
    r, m, I, J = sp.symbols("r m I J", positive=True)
    A = [[1, 0, -r * sp.cos(ph), 0], [0, 1, -r * sp.sin(ph), 0]]
    return NonholonomicSystem([x, y, th, ph], A, [[0, 0], [0, 0], [1, 0], [0, 1]],
                              M=sp.diag(m, m, I, J), name="rolling_disc")


def x_dy() -> NonholonomicSystem:
    """``A = x dy`` on R^3: not exact, yet integrable (leaves y = const); docs/paper-notes.md §14."""
    x, y, z = sp.symbols("x y z", real=True)
    return NonholonomicSystem([x, y, z], [[0, x, 0]], [[1, 0], [0, 0], [0, 1]], name="x_dy")


def exact_form() -> NonholonomicSystem:
    """``A = d phi`` with ``phi = x^2 + y sin z``: holonomic."""
    x, y, z = sp.symbols("x y z", real=True)
    phi = x**2 + y * sp.sin(z)
    return NonholonomicSystem([x, y, z], [[sp.diff(phi, v) for v in (x, y, z)]],
                              [[1, 0], [0, 1], [0, 0]], name="exact_form")


EXAMPLES = {"auv": auv_system, "unicycle": unicycle, "knife_edge": knife_edge,
            "rolling_disc": rolling_disc, "x_dy": x_dy, "exact": exact_form}
