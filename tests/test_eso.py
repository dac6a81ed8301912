"""The eso and sideslip_eso laws (nhtrack.control.eso, sideslip.py) on every reference family, under a fixed error.

Short SciPy runs (DOP853, rtol 1e-6), 30 s from rest, steady RMS |e1| over [20, 30] s, the constrained plant
with every parameter the law assumes off (TRUE below). Bounds are the measured values (in the comments) times
about 2; the paper's law misses them by two orders. docs/robust.md §7 has the 1,000-vehicle studies.
"""
from __future__ import annotations

import numpy as np
import pytest

from nhtrack import (AUVParams, CircleReference, ConstrainedPlant, GeometricController, LemniscateReference,
                     ScipyIntegrator, SquareReference, UnconstrainedPlant, simulate)
from nhtrack.control.eso import ESOController
from nhtrack.control.sideslip import SideslipController, SideslipESOController
from nhtrack.loop.currents import ExpressionCurrent
from nhtrack.loop.options import PlantOptions
from nhtrack.references.expression import ExpressionReference

#: every parameter the law assumes off: masses, inertia, added masses, drags and the thruster's arm
TRUE = AUVParams().perturbed({"m": 0.25, "l": -0.2, "Izz": -0.2, "X_udot": 0.3, "Y_vdot": -0.3, "N_rdot": 0.2,
                              "D_u": -0.25, "D_v": 0.3, "D_r": 0.3})
REFERENCES = {"circle": CircleReference(), "lemniscate": LemniscateReference(), "square": SquareReference(),
              "slow": ExpressionReference("6*sin(0.25*t)", "3*sin(0.5*t)"),
              "fast": ExpressionReference("5*sin(0.7*t) + sin(2.1*t)", "5*cos(0.7*t) - cos(2.1*t)")}
#: RMS |e1| bound [m] over [20, 30] s (measured: circle 2.5e-9, the integrator's floor at rtol 1e-6; lemniscate
#: 1.5e-3, square 5.7e-3, slow 1.9e-4, fast 1.3e-2, still settling at 30 s)
BOUND = {"circle": 1e-8, "lemniscate": 3e-3, "square": 1.2e-2, "slow": 4e-4, "fast": 2.5e-2}
SCIPY = ScipyIntegrator(rtol=1e-6, atol=1e-8)


def steady(res, t0: float) -> float:
    e = np.hypot(*res.e1.T)[res.t >= t0]
    return float(np.sqrt(np.mean(e ** 2)))


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_every_reference_family_under_a_fixed_parameter_error(name):
    r = simulate(ConstrainedPlant(TRUE), ESOController(), REFERENCES[name], (0.0,) * 5, 30.0, dt_out=0.05,
                 integrator=SCIPY)
    assert r.ok
    assert steady(r, 20.0) < BOUND[name]


def test_the_paper_law_misses_those_bounds():
    r = simulate(ConstrainedPlant(TRUE), GeometricController(), LemniscateReference(), (0.0,) * 5, 30.0, dt_out=0.05,
                 integrator=SCIPY)
    assert steady(r, 20.0) > 100 * BOUND["lemniscate"]          # measured 0.76 m


def test_nominal_accuracy_on_the_circle():
    """The nominal target: final |e1| <= 1e-6 on the circle at 20 s (measured 1.1e-8 at rtol 1e-9)."""
    r = simulate(ConstrainedPlant(), ESOController(), CircleReference(), (0.0,) * 5, 20.0, dt_out=0.05,
                 integrator=ScipyIntegrator(rtol=1e-9, atol=1e-11))
    assert np.hypot(*r.e1[-1]) < 1e-6


@pytest.mark.parametrize("law", ["eso", "robust"])
def test_the_observers_follow_a_turning_current(law):
    """A 0.2 m/s current turning at 0.05 rad/s (|c'| = 0.01 m/s^2, |c''| = 5e-4 m/s^2). The eso law's
    current-and-rate observer lags by 3 |c''| / omega^2 = 3.75e-4 m/s at omega = 2 (measured max 3.75e-4 over
    [20, 30] s; tracking 4.7e-4 m RMS); the robust law's current observer by 2 |c'| / omega = 1e-2 m/s
    (measured 9.99e-3; tracking 1.28e-2 m)."""
    from nhtrack.control.robust import RobustController
    cur = ExpressionCurrent.parse("0.2*cos(0.05*t); 0.2*sin(0.05*t)")
    ctrl, lag, track = {"eso": (ESOController(), 3 * 5e-4 / 4, 1e-3), "robust": (RobustController(), 2 * 0.01 / 2,
                                                                             2e-2)}[law]
    r = simulate(ConstrainedPlant(), ctrl, CircleReference(), (0.0,) * 5, 30.0, dt_out=0.05,
                 plant_options=PlantOptions(current=cur), integrator=SCIPY)
    w = r.t >= 20.0
    true = np.array([cur.evaluate(t) for t in r.t[w]])
    err = np.hypot(*(r.c_hat[w] - true).T)
    assert 0.95 * lag < err.max() < 1.05 * lag
    assert steady(r, 20.0) < track


def test_sideslip_eso_tolerates_the_sway_model_error():
    """The unconstrained plant with D_v and Y_vdot off by 30 % (and the rest by 20 %): the hand-position law
    leaves 0.71 m; with its channel observers it tracks to about eps (measured 2.7e-2 m at eps = 0.03)."""
    true = AUVParams().perturbed({"D_v": 0.3, "Y_vdot": -0.3, "m": 0.2, "l": -0.2, "Izz": 0.2, "X_udot": -0.2,
                                  "N_rdot": 0.2, "D_u": 0.2, "D_r": -0.2})
    kw = dict(dt_out=0.05, integrator=ScipyIntegrator(rtol=1e-6, atol=1e-8))
    eso = simulate(UnconstrainedPlant(true), SideslipESOController(), CircleReference(), (0.0,) * 5, 30.0, **kw)
    old = simulate(UnconstrainedPlant(true), SideslipController(), CircleReference(), (0.0,) * 5, 30.0, **kw)
    assert eso.ok and steady(eso, 20.0) < 0.05
    assert steady(old, 20.0) > 0.3


def test_the_point_in_a_current_with_the_hold():
    """The point (5, -5) in a 0.2 m/s current: with the hold switching only when slow through the water
    (speed_tol 0.05 m/s), the vehicle faces the current and stays on the point (measured |e1(40)| = 1.8e-15 m, no
    switch); a hold that freezes the heading at any speed drifts across the current to release * tol (measured
    9.6e-3 m of the 1 cm)."""
    from nhtrack import PointReference, TerminalHold
    kw = dict(dt_out=0.05, plant_options=PlantOptions(current=(-0.16, 0.12)),
              integrator=ScipyIntegrator(rtol=1e-8, atol=1e-10))
    slow = simulate(ConstrainedPlant(), ESOController(terminal=TerminalHold(speed_tol=0.05)), PointReference(),
                    (0.0,) * 5, 40.0, **kw)
    frozen = simulate(ConstrainedPlant(), ESOController(terminal=TerminalHold()), PointReference(), (0.0,) * 5,
                      40.0, **kw)
    assert slow.ok and np.hypot(*slow.e1[-1]) < 2e-3 and not slow.mode.any()
    assert TerminalHold(speed_tol=np.float32(0.05)).speed_tol == pytest.approx(0.05)      # numpy numbers too
    e = np.hypot(*frozen.e1.T)[frozen.t >= 30.0]
    assert e.max() > 5e-3 and frozen.mode.any()
