"""Reference output trajectories with three time derivatives: the closed-form families.

Every reference gives ``(y1, y2, y1', y2', y1'', y2'', y1''', y2''')`` at time t.
A family is a hot function ``ref_*(t, p)`` of its parameters (a
:mod:`nhtrack.structs` struct), so the SciPy path, the DAE path (on CasADi
symbols) and the compiled engine (single runs and batches, one parameter
record per run) evaluate the same source.

Examples
--------
>>> c = CircleReference(radius=5.0, omega=1.0)
>>> y, yd, ydd, yddd = c(0.0)
>>> y.tolist(), yd.tolist()
([5.0, 0.0], [-0.0, 5.0])
"""
from __future__ import annotations

from dataclasses import dataclass
from math import cos, sin
from typing import Any, ClassVar

import numpy as np

from .. import protocols
from ..errors import ParameterError
from ..structs import struct
from ..validate import finite

__all__ = ["Reference", "PointReference", "CircleReference", "LemniscateReference", "SquareReference",
           "SplineReference", "ref_point", "ref_circle", "ref_lemniscate", "ref_square", "ref_spline", "PointHot",
           "CircleHot", "LemniscateHot", "SquareHot"]

PointHot = struct("PointHot", ("x", "y"))
CircleHot = struct("CircleHot", ("cx", "cy", "r", "omega", "phase"))
LemniscateHot = struct("LemniscateHot", ("cx", "cy", "a", "omega", "phase"))
SquareHot = struct("SquareHot", ("cx", "cy", "h", "omega", "phase"))
#: odd harmonics 1, 3, .., 2 SQUARE_HARMONICS - 1 of the triangle waves that draw :class:`SquareReference`
SQUARE_HARMONICS = 4


def ref_point(t, p):
    """Constant point ``(p.x, p.y)``."""
    z = 0.0 * t
    return p.x + z, p.y + z, z, z, z, z, z, z


def ref_circle(t, p):
    """Circle ``c + r (cos s, sin s)``, ``s = omega t + phase``."""
    sa, ca = sin(p.omega * t + p.phase), cos(p.omega * t + p.phase)
    ro, ro2, ro3 = p.r * p.omega, p.r * p.omega * p.omega, p.r * p.omega * p.omega * p.omega
    return (p.cx + p.r * ca, p.cy + p.r * sa, -ro * sa, ro * ca,
            -ro2 * ca, -ro2 * sa, ro3 * sa, -ro3 * ca)


def ref_lemniscate(t, p):
    """Lemniscate of Gerono ``c + a (sin s, sin(2s)/2)``, ``s = omega t + phase``.

    Its velocity never vanishes (``cos s`` and ``cos 2s`` are never both zero),
    so every point of it is consistent in the sense of Assumption 2.
    """
    s = p.omega * t + p.phase
    s1, c1, s2, c2 = sin(s), cos(s), sin(2.0 * s), cos(2.0 * s)
    o1, o2, o3 = p.a * p.omega, p.a * p.omega * p.omega, p.a * p.omega * p.omega * p.omega
    return (p.cx + p.a * s1, p.cy + 0.5 * p.a * s2, o1 * c1, o1 * c2,
            -o2 * s1, -2.0 * o2 * s2, -o3 * c1, -4.0 * o3 * c2)


def triangle_wave(s):
    """The triangle wave of amplitude 1 (peak at pi/2) and its first three derivatives in ``s``, from its
    first :data:`SQUARE_HARMONICS` odd harmonics ``(8 / pi^2) sum (-1)^j sin(k s) / k^2``, ``k = 2j + 1``."""
    f = 0.0 * s
    d1 = 0.0 * s
    d2 = 0.0 * s
    d3 = 0.0 * s
    sign = 1.0
    for j in range(SQUARE_HARMONICS):
        k = 2.0 * j + 1.0
        w = sign * 0.8105694691387022 / (k * k)          # 8 / pi^2
        sk, ck = sin(k * s), cos(k * s)
        f = f + w * sk
        d1 = d1 + w * k * ck
        d2 = d2 - w * k * k * sk
        d3 = d3 - w * k * k * k * ck
        sign = -sign
    return f, d1, d2, d3


def ref_square(t, p):
    """A square of half-side ``h`` with rounded corners, ``s = omega t + phase``.

    The diamond ``(T(s), T(s - pi/2))`` of triangle waves ``T`` (:func:`triangle_wave`) turned by 45
    degrees: ``y = c + h (T(s) + T(s - pi/2), T(s - pi/2) - T(s))``; corners at ``c + (+-h, +-h)``.
    """
    s = p.omega * t + p.phase
    a0, a1, a2, a3 = triangle_wave(s)
    b0, b1, b2, b3 = triangle_wave(s - 1.5707963267948966)
    o1, o2, o3 = p.h * p.omega, p.h * p.omega * p.omega, p.h * p.omega * p.omega * p.omega
    return (p.cx + p.h * (a0 + b0), p.cy + p.h * (b0 - a0), o1 * (a1 + b1), o1 * (b1 - a1),
            o2 * (a2 + b2), o2 * (b2 - a2), o3 * (a3 + b3), o3 * (b3 - a3))


def _horner3(c, base, d, dt):
    """Value and first three derivatives of one quintic piece (coefficients highest first)."""
    p = c[base + d]
    d1 = 0.0 * dt
    d2 = 0.0 * dt
    d3 = 0.0 * dt
    for j in range(1, 6):
        d3 = d3 * dt + d2
        d2 = d2 * dt + d1
        d1 = d1 * dt + p
        p = p * dt + c[base + 2 * j + d]
    return p, d1, 2.0 * d2, 6.0 * d3


def ref_spline(t, p):
    """Piecewise-quintic reference: ``p.data = (t_0..t_n, coefficients)`` with ``n = p.n`` pieces.

    Outside ``[t_0, t_n]`` the end pieces are extrapolated.
    """
    c = p.data
    n = int(p.n)
    lo, hi = 0, n - 1
    while lo < hi:                       # last break <= t
        mid = (lo + hi + 1) // 2
        if c[mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    dt = t - c[lo]
    base = 1 + n + 12 * lo
    a0, a1, a2, a3 = _horner3(c, base, 0, dt)
    b0, b1, b2, b3 = _horner3(c, base, 1, dt)
    return a0, b0, a1, b1, a2, b2, a3, b3


class Reference(protocols.Reference):
    """A reference: a hot function ``hot_eval(t, p)`` of its parameters ``hot_params()``.

    ``evaluate(t)`` gives the 8 floats, ``__call__(t)`` four 2-arrays;
    ``compilable`` says whether the engine can compile it (a Python callable
    cannot). See :class:`nhtrack.protocols.Reference`.
    """

    is_constant: ClassVar[bool] = False
    compilable: ClassVar[bool] = True
    name: ClassVar[str] = "reference"

    def hot_params(self) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def hot_eval(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def evaluate(self, t: float) -> tuple[float, ...]:
        return tuple(float(v) for v in self.hot_eval(float(t), self.hot_params()))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r = np.asarray(self.evaluate(t), dtype=float).reshape(4, 2)
        return r[0], r[1], r[2], r[3]

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Values on a grid: array of shape (len(t), 4, 2)."""
        return np.array([np.reshape(self.evaluate(float(ti)), (4, 2)) for ti in np.ravel(t)])


def _vec(name: str, v: Any, n: int) -> tuple[float, ...]:
    try:
        items = list(v)
    except TypeError:
        items = [v]
    if len(items) != n:
        raise ParameterError(f"{name} must be {n} finite numbers (got {v!r})")
    owner, _, field = name.rpartition(".")
    return tuple(finite(owner, field, x) for x in items)


def _pos(name: str, v: Any) -> float:
    owner, _, field = name.rpartition(".")
    x = finite(owner, field, v)
    if not x > 0:
        raise ParameterError(f"{name} must be positive and finite (got {v})")
    return x


def _rate(name: str, v: Any) -> float:
    owner, _, field = name.rpartition(".")
    x = finite(owner, field, v)
    if x == 0:
        raise ParameterError(f"{name} must be finite and non-zero (got {v}); use PointReference for a constant "
                             "reference")
    return x


@dataclass(frozen=True)
class PointReference(Reference):
    """Constant reference, the paper's stabilization case ``(5, -5)``."""

    point: tuple[float, float] = (5.0, -5.0)
    is_constant: ClassVar[bool] = True
    name: ClassVar[str] = "point"
    hot_eval = staticmethod(ref_point)

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _vec("PointReference.point", self.point, 2))

    def hot_params(self):
        return PointHot(*self.point)


@dataclass(frozen=True)
class CircleReference(Reference):
    """Circle, the paper's tracking case ``(5 cos t, 5 sin t)`` by default."""

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 5.0
    omega: float = 1.0
    phase: float = 0.0
    name: ClassVar[str] = "circle"
    hot_eval = staticmethod(ref_circle)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec("CircleReference.center", self.center, 2))
        object.__setattr__(self, "radius", _pos("CircleReference.radius", self.radius))
        object.__setattr__(self, "omega", _rate("CircleReference.omega", self.omega))
        object.__setattr__(self, "phase", finite("CircleReference", "phase", self.phase))

    def hot_params(self):
        return CircleHot(*self.center, self.radius, self.omega, self.phase)


@dataclass(frozen=True)
class LemniscateReference(Reference):
    """Figure-eight (lemniscate of Gerono) of half-width ``a``."""

    center: tuple[float, float] = (0.0, 0.0)
    a: float = 5.0
    omega: float = 0.5
    phase: float = 0.0
    name: ClassVar[str] = "lemniscate"
    hot_eval = staticmethod(ref_lemniscate)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec("LemniscateReference.center", self.center, 2))
        object.__setattr__(self, "a", _pos("LemniscateReference.a", self.a))
        object.__setattr__(self, "omega", _rate("LemniscateReference.omega", self.omega))
        object.__setattr__(self, "phase", finite("LemniscateReference", "phase", self.phase))

    def hot_params(self):
        return LemniscateHot(*self.center, self.a, self.omega, self.phase)


@dataclass(frozen=True)
class SquareReference(Reference):
    """A square with rounded corners (:func:`ref_square`), one lap in ``2 pi / omega``; ``h`` sets its size
    (the corners' points at ``+-0.95 h``, the sides bulge to ``1.01 h``).

    Its corners are drawn by four odd harmonics, so the reference is smooth
    (three derivatives, as the laws need); the corners are rounded (the
    corner point is ``0.95 h`` from the centre along each axis) and the speed
    dips there: from 3.61 m/s on the sides to 2.07 m/s in the corners for the
    default ``h = 5`` m, ``omega = 0.5`` rad/s.

    Examples
    --------
    >>> y = SquareReference().evaluate(0.0)
    >>> round(y[0], 3), round(y[1], 3)
    (-4.748, -4.748)
    """

    center: tuple[float, float] = (0.0, 0.0)
    h: float = 5.0
    omega: float = 0.5
    phase: float = 0.0
    name: ClassVar[str] = "square"
    hot_eval = staticmethod(ref_square)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec("SquareReference.center", self.center, 2))
        object.__setattr__(self, "h", _pos("SquareReference.h", self.h))
        object.__setattr__(self, "omega", _rate("SquareReference.omega", self.omega))
        object.__setattr__(self, "phase", finite("SquareReference", "phase", self.phase))

    def hot_params(self):
        return SquareHot(*self.center, self.h, self.omega, self.phase)


@dataclass(frozen=True, eq=False)
class SplineReference(Reference):
    """A smooth reference through sampled points: a quintic interpolating spline.

    Quintic (C^4) so that the third derivative is continuous, as the law needs
    it. Built with :func:`scipy.interpolate.make_interp_spline` (k = 5,
    not-a-knot) and stored as a piecewise polynomial in one flat field of its
    parameters, so the compiled engine evaluates it like the closed-form
    families (a batch's splines share their number of pieces).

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
    name: ClassVar[str] = "spline"

    def __post_init__(self) -> None:
        from scipy.interpolate import PPoly, make_interp_spline
        try:
            t = np.asarray(self.t, dtype=float).ravel()
            y = np.asarray(self.y, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("SplineReference needs numbers: t of length >= 6 and y of shape (len(t), 2)") from None
        if t.ndim != 1 or t.size < 6 or y.shape != (t.size, 2):
            raise ParameterError("SplineReference needs t of length >= 6 and y of shape (len(t), 2)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y)) and np.all(np.diff(t) > 0)):
            raise ParameterError("SplineReference: t must be strictly increasing and t, y finite")
        pps = [PPoly.from_spline(make_interp_spline(t, y[:, d], k=5)) for d in (0, 1)]
        keep = np.flatnonzero(np.diff(pps[0].x) > 0)      # pieces between distinct breaks
        x = np.r_[pps[0].x[keep], pps[0].x[keep[-1] + 1]]
        c = np.stack([pp.c[:, keep] for pp in pps], axis=-1)        # (6, n, 2), highest power first
        coef = np.transpose(c, (1, 0, 2)).ravel()                   # segment, power, dim
        data = tuple(np.r_[x, coef].tolist())
        object.__setattr__(self, "_hot", struct("SplineHot", ("n", "data"), {"data": len(data)})(
            float(x.size - 1), data))

    def hot_params(self):
        return self._hot

    @property
    def hot_eval(self):
        return ref_spline
