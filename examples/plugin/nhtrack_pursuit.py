"""An nhtrack plugin: a pure-pursuit law, a differential-drive robot with wheel torques and drag, a wave.

Importing this module registers the three; nhtrack imports it through its entry point (``pip install .``
in this folder), through ``--plugin nhtrack_pursuit`` or ``plugins = ["nhtrack_pursuit"]`` in a run or
study file, or through ``NHTRACK_PLUGINS=nhtrack_pursuit``. Then::

    nhtrack simulate --controller pursuit --plant diffdrive --scenario wave --out run.csv

The law reads only what ``nhtrack.protocols.Controller`` declares; the robot is written once, symbolically,
and compiled by nhtrack's toolkit; the reference is a formula with three derivatives.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import atan2, cos, sin, sqrt
from typing import ClassVar

import sympy as sp

from nhtrack import NumbaReference, register_controller, register_plant, register_reference
from nhtrack.control.baselines import LiftedController
from nhtrack.vehicles.symbolic.codegen import compile_model
from nhtrack.vehicles.symbolic.plants import SymbolicPlant
from nhtrack.vehicles.symbolic.reduction import reduce
from nhtrack.vehicles.symbolic.system import NonholonomicSystem

# -- the robot: two wheels of radius r on an axle of half-length b, mass m, inertia J, drag d_v, d_w ----------
ROBOT_PARAMS = {"m": 10.0, "J": 0.5, "r": 0.1, "b": 0.25, "d_v": 2.0, "d_w": 0.5}


def diffdrive_system() -> NonholonomicSystem:
    """Wheel torques tau_R, tau_L push along the heading and turn; linear drag on speed and turn rate."""
    x, y, th = sp.symbols("x y theta", real=True)
    m, J, r, b, dv, dw = sp.symbols("m J r b d_v d_w", positive=True)
    c, s = sp.cos(th), sp.sin(th)
    tau = sp.symbols("tau_R tau_L", real=True)
    B = sp.Matrix([[c / r, c / r], [s / r, s / r], [b / r, -b / r]])
    xd, yd, thd = sp.symbols("x_dot y_dot theta_dot", real=True)
    drag = sp.Matrix([-dv * xd, -dv * yd, -dw * thd])
    return NonholonomicSystem([x, y, th], [[s, -c, 0]], B, F=drag, M=sp.diag(m, m, J), qd=(xd, yd, thd), u=tau,
                              name="diffdrive")


_MODEL: list = []


def robot_model():
    """The compiled robot (derived and generated once per process, then loaded from nhtrack's cache)."""
    if not _MODEL:
        _MODEL.append(compile_model(reduce(diffdrive_system())))
    return _MODEL[0]


def diffdrive(**params):
    """A differential-drive robot: wheel torques tau_R, tau_L, linear drag (the toolkit's model)."""
    values = {**ROBOT_PARAMS, **params}
    model = robot_model()
    return SymbolicPlant(model, tuple(values[n] for n in model.param_names))


# -- the law: a unicycle law on the measurement, carried to v' = uhat and fed through the vehicle's model ------
def pursuit_law(m, r, g):
    """Chase w = y_r' + k (y_r - y): the speed along the heading |w| cos(th), the heading to angle(w)."""
    w1 = r[2] + g.k * (r[0] - m[0])
    w2 = r[3] + g.k * (r[1] - m[1])
    psi = atan2(w2, w1)
    th = atan2(sin(m[2] - psi), cos(m[2] - psi))
    uh1 = g.kv * (sqrt(w1 * w1 + w2 * w2) * cos(th) - m[3])
    uh2 = -g.kh * sin(th) - g.kd * m[4]
    return uh1, uh2, th


@dataclass(frozen=True)
class PursuitController(LiftedController):
    """Pure pursuit of the reference for any unicycle-type vehicle, through its model's feedback."""

    k: float = 1.0
    kv: float = 4.0
    kh: float = 20.0
    kd: float = 6.0
    name: ClassVar[str] = "pursuit"
    diag_names: ClassVar[tuple] = ("uhat1", "uhat2", "heading_error")
    law: ClassVar[object] = staticmethod(pursuit_law)


def pursuit(vehicle, k: float = 1.0, kv: float = 4.0, kh: float = 20.0, kd: float = 6.0):
    """Pure pursuit of the reference (any unicycle-type vehicle, through its model's feedback)."""
    return PursuitController(k=k, kv=kv, kh=kh, kd=kd, model=vehicle)


# -- the reference ---------------------------------------------------------------------------------------------
def wave_formula(t, p):
    """(v t, a sin(w t)) and three derivatives."""
    s, c = sin(p.w * t), cos(p.w * t)
    return (p.v * t, p.a * s, p.v, p.a * p.w * c, 0.0, -p.a * p.w * p.w * s, 0.0, -p.a * p.w ** 3 * c)


def wave(v: float = 0.5, a: float = 1.0, w: float = 0.5):
    """A sine wave along x: (v t, a sin(w t))."""
    return NumbaReference(wave_formula, {"v": v, "a": a, "w": w}, name="wave")


register_plant("diffdrive", diffdrive)
register_controller("pursuit", pursuit)
register_reference("wave", wave, t_final=20.0)
