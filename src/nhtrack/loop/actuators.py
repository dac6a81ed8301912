"""The loop options' hot functions: sensors (seeded noise) and actuators (limits of (8), first-order lag).

:class:`nhtrack.loop.compose.ClosedLoop` binds one ``sense_*`` and one
``actuate_*`` function, by the plant's measurement and its declared actuator
limit (``Plant.hot_limit``); whether noise,
limits and lag are on is read from the run's options ``p`` at run time, so a
batch may mix runs with and without them. Defaults leave the loop bitwise
unchanged: no noise adds nothing, no limit clips nothing.
"""
from __future__ import annotations

from math import inf, pi
from typing import Any

from ..slots import Slot
from .noise import noise6

# -- slots (nhtrack.slots): the plant's actuator limit, Plant.hot_limit; bound by compose --
plant_limit: Any = Slot("plant_limit")

__all__ = ["sense_none", "sense5", "sense6_sway", "sense6_no_sway", "actuate_none", "actuate_thrust",
           "actuate_thrust_lag"]


def has_noise(p):
    return p.noise_q + p.noise_theta + p.noise_v + p.noise_r > 0.0


def sense_none(t, m, p):
    """A measurement no noise applies to (plants whose measurement is not the unicycle's)."""
    return m


def sense5(t, m, p):
    """``(q1, q2, q3, v1, v2)`` plus the seeded noise of the options."""
    if has_noise(p):
        n = noise6(p.seed, t, p.noise_dt)
        return (m[0] + p.noise_q * n[0], m[1] + p.noise_q * n[1], m[2] + p.noise_theta * n[2],
                m[3] + p.noise_v * n[3], m[4] + p.noise_r * n[5])
    return m


def sense6_sway(t, m, p):
    """``(q1, q2, q3, v1, v2, eta2)`` plus noise; the sway speed is measured too."""
    if has_noise(p):
        n = noise6(p.seed, t, p.noise_dt)
        return (m[0] + p.noise_q * n[0], m[1] + p.noise_q * n[1], m[2] + p.noise_theta * n[2],
                m[3] + p.noise_v * n[3], m[4] + p.noise_r * n[5], m[5] + p.noise_v * n[4])
    return m


def sense6_no_sway(t, m, p):
    """As :func:`sense6_sway` for a plant without sway (the reduced plant): ``eta2`` stays 0."""
    if has_noise(p):
        n = noise6(p.seed, t, p.noise_dt)
        return (m[0] + p.noise_q * n[0], m[1] + p.noise_q * n[1], m[2] + p.noise_theta * n[2],
                m[3] + p.noise_v * n[3], m[4] + p.noise_r * n[5], m[5])
    return m


def limit(u, p):
    """The plant's limits (``Plant.hot_limit``: the AUV's thrust and deflection (8)) on the command, with the
    options' ``u_max`` and ``delta_max``; untouched when there are none."""
    if p.u_max < inf or p.delta_max < pi:
        return plant_limit(u[0], u[1], p.u_max, p.delta_max)
    return u[0], u[1]


def actuate_none(u, xa, p):
    """The plant gets the command (inputs without the thrust allocation (8))."""
    return u, ()


def actuate_thrust(u, xa, p):
    """The limited command, without lag states."""
    return limit(u, p), ()


def actuate_thrust_lag(u, xa, p):
    """Limited, then lagged: ``ubar_a' = (sat(ubar) - ubar_a) / tau`` on two states (``tau = 0``: no lag)."""
    s = limit(u, p)
    if p.tau > 0.0:
        return (xa[0], xa[1]), ((s[0] - xa[0]) / p.tau, (s[1] - xa[1]) / p.tau)
    return s, (0.0 * s[0], 0.0 * s[1])
