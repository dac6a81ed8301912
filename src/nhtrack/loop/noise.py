"""Seeded measurement noise as a pure function of time (hot math, numba-compilable).

The noise of a run is a deterministic function ``n(seed, t)``: i.i.d. standard
Gaussian knots at ``t_j = j * dt``, linear in between. Knot values come from a
counter-based generator (SplitMix64 over ``(seed, j, pair)``, then Box-Muller),
so a run needs no generator state, any thread can evaluate any time, the
adaptive integrator may step back and forth, and the same seed always gives
the same signal. Linear interpolation keeps the closed loop an ODE.

Examples
--------
In plain Python (the engine compiles them) the 64-bit products wrap with a
warning that is expected:

>>> with np.errstate(over="ignore"):
...     a = knot_gaussians(7, 3, 0)
...     a == knot_gaussians(7, 3, 0), a == knot_gaussians(8, 3, 0)
(True, False)
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["splitmix64", "knot_gaussians", "noise6"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0            # 2**-53
TWO_PI = 2.0 * math.pi


def splitmix64(z):
    """One SplitMix64 output for the 64-bit counter ``z`` (wrap-around arithmetic)."""
    z = z + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def knot_gaussians(seed, j, pair):
    """Two independent N(0, 1) values for knot ``j`` and channel pair ``pair`` (Box-Muller)."""
    key = splitmix64(np.uint64(seed)) ^ splitmix64(np.uint64(j) * np.uint64(4) + np.uint64(pair))
    a = splitmix64(key)
    b = splitmix64(a)
    u1 = (float(a >> _S11) + 1.0) * _INV53          # in (0, 1]
    u2 = float(b >> _S11) * _INV53                  # in [0, 1)
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(TWO_PI * u2), r * math.sin(TWO_PI * u2)


def noise6(seed, t, dt):
    """Unit-variance noise at ``t >= 0`` on six channels, linear between knots."""
    s = t / dt
    jf = math.floor(s)
    f = s - jf
    j = int(jf)
    a0, a1 = knot_gaussians(seed, j, 0)
    a2, a3 = knot_gaussians(seed, j, 1)
    a4, a5 = knot_gaussians(seed, j, 2)
    b0, b1 = knot_gaussians(seed, j + 1, 0)
    b2, b3 = knot_gaussians(seed, j + 1, 1)
    b4, b5 = knot_gaussians(seed, j + 1, 2)
    g = 1.0 - f
    return (g * a0 + f * b0, g * a1 + f * b1, g * a2 + f * b2, g * a3 + f * b3, g * a4 + f * b4,
            g * a5 + f * b5)
