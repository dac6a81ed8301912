"""Reference output trajectories with three time derivatives.

Every reference gives ``y_r, y_r', y_r'', y_r'''`` at time t. The closed-form
families (point, circle, lemniscate) are hot scalar functions of a parameter
vector, ``ref_*(prm, t) -> 8 floats``, so a batch engine can draw a whole
family from parameter arrays. Any user callable can be wrapped too.

Examples
--------
>>> c = CircleReference(radius=5.0, omega=1.0)
>>> y, yd, ydd, yddd = c(0.0)
>>> y.tolist(), yd.tolist()
([5.0, 0.0], [-0.0, 5.0])
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import cos, sin
from typing import Any

import numpy as np

from ..errors import InvalidReferenceError, ParameterError

__all__ = ["Reference", "PointReference", "CircleReference", "LemniscateReference", "SplineReference",
           "CallableReference", "ref_point", "ref_circle", "ref_lemniscate", "ref_spline", "as_reference"]


def ref_point(prm, t):
    """Constant point ``prm = (x, y)``."""
    z = 0.0 * t
    return prm[0] + z, prm[1] + z, z, z, z, z, z, z


def ref_circle(prm, t):
    """Circle ``prm = (cx, cy, r, omega, phase)``: ``c + r (cos s, sin s)``, ``s = omega t + phase``."""
    cx, cy, r, om, ph = prm[0], prm[1], prm[2], prm[3], prm[4]
    sa, ca = sin(om * t + ph), cos(om * t + ph)
    ro, ro2, ro3 = r * om, r * om * om, r * om * om * om
    return (cx + r * ca, cy + r * sa, -ro * sa, ro * ca,
            -ro2 * ca, -ro2 * sa, ro3 * sa, -ro3 * ca)


def ref_lemniscate(prm, t):
    """Lemniscate of Gerono ``prm = (cx, cy, a, omega, phase)``: ``c + a (sin s, sin(2s)/2)``.

    Its velocity never vanishes (``cos s`` and ``cos 2s`` are never both zero),
    so every point of it is consistent in the sense of Assumption 2.
    """
    cx, cy, a, om, ph = prm[0], prm[1], prm[2], prm[3], prm[4]
    s = om * t + ph
    s1, c1, s2, c2 = sin(s), cos(s), sin(2.0 * s), cos(2.0 * s)
    o1, o2, o3 = a * om, a * om * om, a * om * om * om
    return (cx + a * s1, cy + 0.5 * a * s2, o1 * c1, o1 * c2,
            -o2 * s1, -2.0 * o2 * s2, -o3 * c1, -4.0 * o3 * c2)


def _horner3(prm, base, d, dt):
    """Value and first three derivatives of one quintic piece (coefficients highest first)."""
    p = prm[base + d]
    d1 = 0.0 * dt
    d2 = 0.0 * dt
    d3 = 0.0 * dt
    for j in range(1, 6):
        d3 = d3 * dt + d2
        d2 = d2 * dt + d1
        d1 = d1 * dt + p
        p = p * dt + prm[base + 2 * j + d]
    return p, d1, 2.0 * d2, 6.0 * d3


def ref_spline(prm, t):
    """Piecewise-quintic reference; ``prm = [n, t_0..t_n, coefficients]`` (see :class:`SplineReference`).

    Outside ``[t_0, t_n]`` the end pieces are extrapolated.
    """
    n = int(prm[0])
    lo, hi = 0, n - 1
    while lo < hi:                       # last break <= t
        mid = (lo + hi + 1) // 2
        if prm[1 + mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    dt = t - prm[1 + lo]
    base = 2 + n + 12 * lo
    a0, a1, a2, a3 = _horner3(prm, base, 0, dt)
    b0, b1, b2, b3 = _horner3(prm, base, 1, dt)
    return a0, b0, a1, b1, a2, b2, a3, b3


class Reference:
    """Base class: ``evaluate(t)`` gives 8 floats, ``__call__(t)`` four 2-arrays."""

    is_constant: bool = False
    name: str = "reference"

    def evaluate(self, t: float) -> tuple[float, ...]:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r = np.asarray(self.evaluate(t), dtype=float).reshape(4, 2)
        return r[0], r[1], r[2], r[3]

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Values on a grid: array of shape (len(t), 4, 2)."""
        return np.array([np.reshape(self.evaluate(float(ti)), (4, 2)) for ti in np.ravel(t)])


def _vec(name: str, v: Any, n: int) -> tuple[float, ...]:
    a = np.asarray(v, dtype=float).ravel()
    if a.size != n or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be {n} finite numbers (got {v!r})")
    return tuple(float(x) for x in a)


def _pos(name: str, v: float) -> float:
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name} must be positive and finite (got {v})")
    return float(v)


@dataclass(frozen=True)
class _Family(Reference):
    """A closed-form family: ``hot(params, t)`` is its scalar source function."""

    @property
    def params(self) -> np.ndarray:
        """Parameter vector of the family (a cached array, do not modify)."""
        if "_params" not in self.__dict__:
            object.__setattr__(self, "_params", np.asarray(self._prm(), dtype=float))
        return self.__dict__["_params"]

    @property
    def hot(self):
        """The hot function ``ref_*(prm, t)`` of this family (rebindable, compilable)."""
        return type(self)._hot

    def _prm(self) -> tuple[float, ...]:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class PointReference(_Family):
    """Constant reference, the paper's stabilization case ``(5, -5)``."""

    point: tuple[float, float] = (5.0, -5.0)
    is_constant = True
    name = "point"
    _hot = staticmethod(ref_point)

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _vec("PointReference.point", self.point, 2))

    def _prm(self):
        return self.point

    def evaluate(self, t):
        return ref_point(self.point, t)


@dataclass(frozen=True)
class CircleReference(_Family):
    """Circle, the paper's tracking case ``(5 cos t, 5 sin t)`` by default."""

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 5.0
    omega: float = 1.0
    phase: float = 0.0
    name = "circle"
    _hot = staticmethod(ref_circle)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec("CircleReference.center", self.center, 2))
        _pos("CircleReference.radius", self.radius)
        if not math.isfinite(self.omega) or self.omega == 0:
            raise ParameterError(f"CircleReference.omega must be finite and non-zero (got {self.omega}); "
                                 "use PointReference for a constant reference")
        if not math.isfinite(self.phase):
            raise ParameterError("CircleReference.phase must be finite")

    def _prm(self):
        return (*self.center, self.radius, self.omega, self.phase)

    def evaluate(self, t):
        return ref_circle(self._prm(), t)


@dataclass(frozen=True)
class LemniscateReference(_Family):
    """Figure-eight (lemniscate of Gerono) of half-width ``a``."""

    center: tuple[float, float] = (0.0, 0.0)
    a: float = 5.0
    omega: float = 0.5
    phase: float = 0.0
    name = "lemniscate"
    _hot = staticmethod(ref_lemniscate)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec("LemniscateReference.center", self.center, 2))
        _pos("LemniscateReference.a", self.a)
        if not math.isfinite(self.omega) or self.omega == 0:
            raise ParameterError(f"LemniscateReference.omega must be finite and non-zero (got {self.omega})")
        if not math.isfinite(self.phase):
            raise ParameterError("LemniscateReference.phase must be finite")

    def _prm(self):
        return (*self.center, self.a, self.omega, self.phase)

    def evaluate(self, t):
        return ref_lemniscate(self._prm(), t)


@dataclass(frozen=True, eq=False)
class SplineReference(_Family):
    """A smooth reference through sampled points: a quintic interpolating spline.

    Quintic (C^4) so that the third derivative is continuous, as the law needs
    it. Built with :func:`scipy.interpolate.make_interp_spline` (k = 5,
    not-a-knot) and stored as a piecewise polynomial in one flat parameter
    vector, so the compiled engine evaluates it like the closed-form families.

    Examples
    --------
    >>> import numpy as np
    >>> ts = np.linspace(0, 10, 41)
    >>> ref = SplineReference(ts, np.c_[5 * np.cos(0.5 * ts), 5 * np.sin(0.5 * ts)])
    >>> bool(abs(ref.evaluate(3.3)[0] - 5 * np.cos(1.65)) < 1e-5)
    True
    """

    t: Any = None
    y: Any = None
    name = "spline"
    _hot = staticmethod(ref_spline)

    def __post_init__(self) -> None:
        from scipy.interpolate import PPoly, make_interp_spline
        t = np.asarray(self.t, dtype=float).ravel()
        y = np.asarray(self.y, dtype=float)
        if t.ndim != 1 or t.size < 6 or y.shape != (t.size, 2):
            raise ParameterError("SplineReference needs t of length >= 6 and y of shape (len(t), 2)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y)) and np.all(np.diff(t) > 0)):
            raise ParameterError("SplineReference: t must be strictly increasing and t, y finite")
        pps = [PPoly.from_spline(make_interp_spline(t, y[:, d], k=5)) for d in (0, 1)]
        keep = np.flatnonzero(np.diff(pps[0].x) > 0)      # pieces between distinct breaks
        x = np.r_[pps[0].x[keep], pps[0].x[keep[-1] + 1]]
        c = np.stack([pp.c[:, keep] for pp in pps], axis=-1)        # (6, n, 2), highest power first
        coef = np.transpose(c, (1, 0, 2)).ravel()                   # segment, power, dim
        object.__setattr__(self, "_flat", tuple(np.r_[float(x.size - 1), x, coef].tolist()))

    def _prm(self):
        return self._flat

    def evaluate(self, t):
        return ref_spline(self._flat, t)


class CallableReference(Reference):
    """Wrap a user callable ``t -> (y, y', y'', y''')``, each of length 2.

    Every value is checked: a wrong shape or a non-finite entry raises
    :class:`~nhtrack.errors.InvalidReferenceError` naming t.

    Examples
    --------
    >>> ref = CallableReference(lambda t: ((t, 0), (1, 0), (0, 0), (0, 0)))
    >>> ref.evaluate(2.0)[:3]
    (2.0, 0.0, 1.0)
    >>> CallableReference(lambda t: ((float("nan"), 0), (1, 0), (0, 0), (0, 0))).evaluate(0.5)
    Traceback (most recent call last):
    ...
    nhtrack.errors.InvalidReferenceError: reference 'lambda' returned a non-finite value at t=0.5; it must give finite y, y', y'', y'''
    """

    def __init__(self, func: Callable[[float], Sequence[Sequence[float]]], *,
                 is_constant: bool = False, name: str | None = None) -> None:
        if not callable(func):
            raise ParameterError(f"reference must be callable (got {type(func).__name__})")
        self.func = func
        self.is_constant = bool(is_constant)
        self.name = name or getattr(func, "__name__", "callable").strip("<>")

    def evaluate(self, t: float) -> tuple[float, ...]:
        try:
            a = np.asarray(self.func(t), dtype=float)
        except InvalidReferenceError:
            raise
        except (Exception, SystemExit) as exc:  # a user callable may raise anything, even sys.exit()
            raise InvalidReferenceError(
                f"reference {self.name!r} raised {type(exc).__name__} at t={t}: {exc}") from exc
        if a.shape != (4, 2):
            raise InvalidReferenceError(
                f"reference {self.name!r} must return four length-2 sequences y, y', y'', y''' "
                f"(got shape {a.shape} at t={t})")
        if not np.all(np.isfinite(a)):
            raise InvalidReferenceError(
                f"reference {self.name!r} returned a non-finite value at t={t}; "
                "it must give finite y, y', y'', y'''")
        return tuple(a.ravel().tolist())


def as_reference(obj: Any) -> Reference:
    """Accept a :class:`Reference` or a callable."""
    if isinstance(obj, Reference):
        return obj
    return CallableReference(obj)
