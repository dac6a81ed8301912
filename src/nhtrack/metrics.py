"""Metrics of a run: their names, fitted convergence rates, settling times (what results, solvers and studies share)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: columns of :func:`nhtrack.solvers.engine.metrics_batch` and of its Python twin
#: :meth:`nhtrack.results.SimResult.metrics`
METRIC_COLUMNS = ("final_e1", "rms_e1", "max_e1", "max_u1", "max_u1_cmd", "sat_fraction", "visited_pi",
                  "settling_time", "converged", "iae", "ise", "itae", "control_energy", "tv_u")

#: ``cos(pi - 0.1)``: a heading error whose cosine is below this came within 0.1 rad of pi
COS_NEAR_PI = -0.9950041652780258

__all__ = ["RateFit", "fit_exponential_rate", "settling_time"]


class RateFit(NamedTuple):
    rate: float       # fitted decay rate [1/s]; |e| ~ exp(-rate t)
    r2: float         # coefficient of determination of the log-linear fit
    t_start: float
    t_end: float
    n: int


def fit_exponential_rate(t, err, lo: float = 1e-7, hi: float = 1e-1) -> RateFit:
    """Fit ``log|err| = a - rate t`` on the first stretch where ``lo <= |err| <= hi``.

    The window starts where the error first drops below ``hi`` and ends where it
    first drops below ``lo`` (or at the end), so later floors and overshoots are
    excluded.

    Examples
    --------
    >>> t = np.linspace(0, 10, 201)
    >>> round(fit_exponential_rate(t, 3 * np.exp(-1.5 * t)).rate, 6)
    1.5
    """
    t = np.asarray(t, dtype=float)
    e = np.abs(np.asarray(err, dtype=float))
    below_hi = np.flatnonzero(e <= hi)
    if below_hi.size == 0:
        return RateFit(float("nan"), float("nan"), float("nan"), float("nan"), 0)
    i0 = below_hi[0]
    below_lo = np.flatnonzero(e[i0:] < lo)
    i1 = i0 + below_lo[0] if below_lo.size else e.size
    sl = slice(i0, i1)
    if i1 - i0 < 3:
        return RateFit(float("nan"), float("nan"), float("nan"), float("nan"), i1 - i0)
    y = np.log(e[sl])
    A = np.column_stack([np.ones(i1 - i0), t[sl]])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(resid @ resid) / ss if ss > 0 else 1.0
    return RateFit(float(-coef[1]), r2, float(t[i0]), float(t[i1 - 1]), i1 - i0)


def settling_time(t, err, tol: float) -> float:
    """First time after which ``|err|`` stays below ``tol`` (nan if never).

    Examples
    --------
    >>> settling_time([0, 1, 2, 3], [1.0, 0.1, 0.5, 0.01], 0.2)
    3.0
    """
    t = np.asarray(t, dtype=float)
    e = np.abs(np.asarray(err, dtype=float))
    above = np.flatnonzero(e >= tol)
    if above.size == 0:
        return float(t[0])
    if above[-1] == e.size - 1:
        return float("nan")
    return float(t[above[-1] + 1])
