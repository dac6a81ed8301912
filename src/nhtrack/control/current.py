"""Current observers: the estimate of an irrotational ocean current that the robust laws use.

:func:`current_observer` (the ``robust`` and ``sideslip`` laws) assumes a constant current;
:func:`rate_observer` (``eso``, ``sideslip_eso``) estimates its rate too, for currents that vary.

The plant's velocity states are relative to the water, and a current ``c`` adds
to the inertial position: ``q' = R(q3) eta + c`` (:mod:`nhtrack.loop.hot`). The
position is measured, and so is ``eta``, so the observer (docs/robust.md §1)

    q_hat' = R(q3) (eta1, eta2) + c_hat + l_q (q - q_hat),    c_hat' = l_c (q - q_hat)

has, for a constant ``c``, the linear error dynamics ``q~' = -l_q q~ - c~``,
``c~' = l_c q~`` (``q~ = q - q_hat``, ``c~ = c_hat - c``): with
``l_q = 2 omega``, ``l_c = omega^2`` a double pole at ``-omega``, and
``V = l_c |q~|^2 / 2 + |c~|^2 / 2`` has ``V' = -l_c l_q |q~|^2``. It starts at
the measured position, so ``q~(0) = 0``, and it is independent of the tracking
error: a large start error does not wind it up. Each component of ``c_hat``
stays in ``[-c_max, c_max]`` (:func:`projected_rate`).
"""
from __future__ import annotations

from dataclasses import dataclass
from math import cos, sin  # noqa: F401  (rebound by the symbolic backends)

from ..backend import fmax  # noqa: F401  (hot math name)
from ..errors import ParameterError
from ..structs import struct
from ..validate import positive

__all__ = ["CurrentObserver", "ObserverHot", "current_observer", "projected_rate", "unit_clip",
           "CurrentRateObserver", "RateObserverHot", "rate_observer"]

#: the observer as the hot laws read it: its gains, the bound of c_hat and the projection's layer [m/s]
ObserverHot = struct("ObserverHot", ("l_q", "l_c", "c_max", "layer"))
#: the current-and-rate observer as the hot laws read it: its three gains
RateObserverHot = struct("RateObserverHot", ("l1", "l2", "l3"))


def unit_clip(x):
    """``x`` clipped to [0, 1] (branch-free on the symbolic backends)."""
    return fmax(0.0, -fmax(-x, -1.0))


def projected_rate(x, rate, lo, hi, layer):
    """A smooth projection: ``rate``, with its outward part faded to 0 over the ``layer`` inside [lo, hi].

    Continuous in ``x`` and ``rate``. An estimate that starts in [lo, hi] stays
    there; if the true value lies in ``[lo + layer, hi - layer]``, the estimate
    error times ``(projected - rate)`` is never positive, so the projection
    only adds a term ``<= 0`` to a gradient law's Lyapunov derivative.
    """
    up = unit_clip((x - hi) / layer + 1.0)            # exactly 1 at x = hi: no outward rate at the bound
    down = unit_clip((lo - x) / layer + 1.0)
    return rate - up * fmax(rate, 0.0) + down * fmax(-rate, 0.0)


def current_observer(m, qh1, qh2, ch1, ch2, o):
    """The observer's rates and the estimate's derivatives: ``(q_hat1', q_hat2', c_hat1', c_hat2', c_hat1'',
    c_hat2'')`` on a measurement ``m = (q1, q2, q3, v1, v2, eta2)``.

    ``c_hat''`` is the certainty-equivalent ``-l_q c_hat'`` (exact once ``c~ = 0``).
    """
    c, s = cos(m[2]), sin(m[2])
    qt1, qt2 = m[0] - qh1, m[1] - qh2
    qhd1 = m[3] * c - m[5] * s + ch1 + o.l_q * qt1
    qhd2 = m[3] * s + m[5] * c + ch2 + o.l_q * qt2
    cd1 = projected_rate(ch1, o.l_c * qt1, -o.c_max, o.c_max, o.layer)
    cd2 = projected_rate(ch2, o.l_c * qt2, -o.c_max, o.c_max, o.layer)
    return qhd1, qhd2, cd1, cd2, -o.l_q * cd1, -o.l_q * cd2


@dataclass(frozen=True)
class CurrentObserver:
    """The current observer's rate and bound.

    Parameters
    ----------
    omega : float
        Rate [1/s] of the observer: its error has a double pole at ``-omega``.
    c_max : float
        Bound [m/s] of each component of the estimate (anti-windup).
    layer : float
        The projection's boundary layer, a fraction of ``c_max`` in (0, 1).

    Examples
    --------
    >>> CurrentObserver().hot()
    ObserverHot(l_q=4.0, l_c=4.0, c_max=2.0, layer=0.2)
    """

    omega: float = 2.0
    c_max: float = 2.0
    layer: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", positive("CurrentObserver", "omega", self.omega, "pass a rate in 1/s"))
        object.__setattr__(self, "c_max", positive("CurrentObserver", "c_max", self.c_max, "pass a bound in m/s"))
        object.__setattr__(self, "layer", positive("CurrentObserver", "layer", self.layer, "pass a fraction in (0, 1)"))
        if not self.layer < 1.0:
            raise ParameterError(f"CurrentObserver.layer must be < 1 (got {self.layer}); it is a fraction of c_max")

    def hot(self):
        """The :data:`ObserverHot` struct."""
        return ObserverHot(2.0 * self.omega, self.omega ** 2, self.c_max, self.layer * self.c_max)


def rate_observer(m, xo, o):
    """The current-and-rate observer: its six rates and the estimate's derivatives ``(c_hat1', c_hat2',
    c_hat1'', c_hat2'')``, on a measurement ``m = (q1, q2, q3, v1, v2, eta2)``.

    ``xo = (q_hat1, q_hat2, c_hat1, c_hat2, r_hat1, r_hat2)``, ``r_hat`` the estimate of the current's rate::

        q_hat' = R(q3) (v1, eta2) + c_hat + l1 q~,   c_hat' = r_hat + l2 q~,   r_hat' = l3 q~

    With ``c~ = c_hat - c``, ``r~ = r_hat - c'``: ``q~' = -l1 q~ - c~``, ``c~' = l2 q~ + r~``,
    ``r~' = l3 q~ - c''``, a linear system of characteristic polynomial ``s^3 + l1 s^2 + l2 s + l3``
    driven by the current's second derivative ``c''`` alone: it is ISS in ``c''``, exact for a constant
    current and for one that changes at a constant rate. ``c_hat''`` is taken as ``r_hat' = l3 q~``, the
    rate estimate's own rate: under a steady ``c''`` the errors settle, ``q~ = c'' / l3``, and it is ``c''``
    exactly (the certainty-equivalent ``(l3 - l1 l2) q~`` would be ``-8 c''`` there).
    """
    c, s = cos(m[2]), sin(m[2])
    qt1, qt2 = m[0] - xo[0], m[1] - xo[1]
    qhd1 = m[3] * c - m[5] * s + xo[2] + o.l1 * qt1
    qhd2 = m[3] * s + m[5] * c + xo[3] + o.l1 * qt2
    cd1, cd2 = xo[4] + o.l2 * qt1, xo[5] + o.l2 * qt2
    rd1, rd2 = o.l3 * qt1, o.l3 * qt2
    return (qhd1, qhd2, cd1, cd2, rd1, rd2), (cd1, cd2, rd1, rd2)


@dataclass(frozen=True)
class CurrentRateObserver:
    """The current-and-rate observer's rate (:func:`rate_observer`).

    Parameters
    ----------
    omega : float
        Rate [1/s]: the observer's error has a triple pole at ``-omega``
        (``l1 = 3 omega``, ``l2 = 3 omega^2``, ``l3 = omega^3``). Its steady
        current error under a constant ``c''`` is ``3 c'' / omega^2``.

    Examples
    --------
    >>> CurrentRateObserver().hot()
    RateObserverHot(l1=6.0, l2=12.0, l3=8.0)
    """

    omega: float = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", positive("CurrentRateObserver", "omega", self.omega,
                                                   "pass a rate in 1/s"))

    def hot(self):
        """The :data:`RateObserverHot` struct."""
        w = self.omega
        return RateObserverHot(3.0 * w, 3.0 * w * w, w ** 3)
