"""The AUV without the ideal constraint: sway damped only, currents, thrust limits."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nhtrack import (AUVParams, CircleReference, ConstrainedPlant, GeometricController, ParameterError, PlantOptions,
                     Status, UnconstrainedPlant, simulate)
from nhtrack.vehicles.auv.model import saturate_thrust, thrust_allocation


@pytest.fixture(scope="module")
def constrained():
    return simulate(ConstrainedPlant(), GeometricController(), CircleReference(), [0] * 5, 30.0, dt_out=0.05)


def test_strong_sway_damping_recovers_the_constrained_plant(constrained):
    errs = []
    for scale in (100.0, 1000.0):
        u = simulate(UnconstrainedPlant(AUVParams(D_v=-19.9 * scale)), GeometricController(), CircleReference(),
                     [0] * 5, 30.0, dt_out=0.05)
        assert u.ok
        errs.append(np.abs(u.q - constrained.q).max())
        assert u.drift > 0                                   # the vehicle does slip sideways
    assert errs[1] < 2e-3
    assert 7.0 < errs[0] / errs[1] < 13.0                    # first order in 1 / D_v


def test_paper_sway_damping_breaks_the_law_designed_on_the_constraint():
    u = simulate(UnconstrainedPlant(), GeometricController(), CircleReference(), [0] * 5, 30.0, dt_out=0.05)
    assert u.status == Status.DIVERGED and 5.0 < u.t_stop < 15.0


def test_current_leaves_a_steady_state_error(constrained):
    p = AUVParams(D_v=-19.9 * 100)
    calm = simulate(UnconstrainedPlant(p), GeometricController(), CircleReference(), [0] * 5, 30.0, dt_out=0.05)
    flow = simulate(UnconstrainedPlant(p), GeometricController(), CircleReference(), [0] * 5,
                    30.0, dt_out=0.05, plant_options=PlantOptions(current=(0.3, 0.0)))
    assert calm.ok and flow.ok
    assert flow.e1_norm[-100:].max() > 2 * calm.e1_norm[-100:].max()


def test_thrust_limit_where_tracking_breaks():
    """A 50 N limit only clips the start; at 20 N the law (no anti-windup) loses the circle."""
    p = AUVParams(D_v=-19.9 * 100)
    runs = {um: simulate(UnconstrainedPlant(p), GeometricController(), CircleReference(), [0] * 5,
                         40.0, dt_out=0.05, plant_options=PlantOptions(u_max=um)) for um in (math.inf, 50.0, 20.0)}
    assert runs[math.inf].u[:, 0].max() > 100.0              # unlimited, the start asks for 122 N
    assert runs[50.0].e1_norm[-1] == pytest.approx(runs[math.inf].e1_norm[-1], rel=1e-3)
    assert runs[20.0].e1_norm[-1] > 100.0                     # tracking lost (the state stays bounded)


@settings(max_examples=200, deadline=None)
@given(st.floats(-100, 100), st.floats(-100, 100), st.floats(0.1, 50), st.floats(0.05, math.pi))
def test_saturation_respects_limits(a, b, umax, dmax):
    s1, s2 = saturate_thrust(a, b, umax, dmax)
    u1, u2 = thrust_allocation(s1, s2)
    assert u1 <= umax * (1 + 1e-12) + 1e-12
    assert abs(u2) <= dmax + 1e-12 or u1 < 1e-12
    if math.hypot(a, b) <= umax and abs(math.atan2(b, a)) <= dmax:
        assert (s1, s2) == pytest.approx((a, b), abs=1e-9)


def test_unconstrained_validation():
    # the current and the thrust limits are loop options in 0.2 (PlantOptions), checked there
    with pytest.raises(ParameterError, match="current"):
        PlantOptions(current=(1.0,))
    with pytest.raises(ParameterError, match="u_max"):
        PlantOptions(u_max=0.0)
    with pytest.raises(ParameterError, match="delta_max"):
        PlantOptions(delta_max=4.0)
