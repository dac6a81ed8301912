"""The AUV's matrices (7), (10), (14), (16), and angle wrapping: the paper's forms the tests check the model against.

The matrix functions return nested tuples built from the module-level ``sin``
and ``cos``, so :func:`nhtrack.backend.rebind` evaluates them on SymPy symbols
(the tests check (15), (17) and (21) that way).

Examples
--------
>>> A = constraint_form(0.3); G = kernel_basis(0.3)
>>> abs(sum(A[i] * G[i][0] for i in range(3))) < 1e-15   # (17)
True
"""
from __future__ import annotations

from math import cos, pi, sin

import numpy as np


__all__ = ["rotation", "constraint_form", "kernel_basis", "control_matrix", "wrap_angle"]


def rotation(q3):
    """Body-to-inertial rotation R(q3) of Eq. (7)."""
    c, s = cos(q3), sin(q3)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def constraint_form(q3):
    """Constraint 1-form A(q) = [-sin q3, cos q3, 0] of Eq. (10)."""
    return (-sin(q3), cos(q3), 0.0)


def kernel_basis(q3):
    """Orthonormal basis G(q) of ker A(q), Eq. (16); columns G1, G2."""
    return ((cos(q3), 0.0), (sin(q3), 0.0), (0.0, 1.0))


def control_matrix(q3, p):
    """C(q) = [R B1, R B2] of Eq. (14), with B of (9)."""
    c, s = cos(q3), sin(q3)
    a1, a2, a3 = p.alpha1, p.alpha2, p.alpha3
    return ((a1 * c, -a2 * s), (a1 * s, a2 * c), (0.0, a3))


def wrap_angle(a):
    """Wrap an angle (array) to [-pi, pi).

    Examples
    --------
    >>> float(wrap_angle(3 * np.pi / 2))
    -1.5707963267948966
    """
    return (np.asarray(a) + pi) % (2 * pi) - pi
