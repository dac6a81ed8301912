"""Terminal behaviour at a constant reference (point stabilization); docs/paper-notes.md §16.

For a constant reference ``w = -K1 e1 -> 0`` as the vehicle arrives, and the
heading reference ``q3r = angle(w)`` of (30) has no value at the target. From
rest the law as printed does not overshoot, but in floating point it cannot
hold the point: past ``|e1| ~ 1e-9`` the direction ``w/|w|`` is rounding noise,
and an arrival that does overshoot must pass ``w = 0``. :class:`NoTerminal` keeps
the law as printed.

:class:`TerminalHold` is nhtrack's terminal design, a two-mode hybrid law
whose discrete state ``cs = (mode, q3h)`` the engine carries explicitly:

* **track** (mode 0) - the law as printed, until ``|e1| <= tol`` with the
  vehicle slow through the water, ``|v1| <= speed_tol`` (``v1`` the fourth
  measured value, the forward speed of a unicycle-type plant). In a current
  the vehicle holds the point by swimming against it at the current's speed,
  where ``w = y_r' - c_hat - K1 e1`` of a current-aware law is far from 0 and
  the law as printed has its value; a frozen heading there would drift
  across the current. ``speed_tol = inf`` (the default) keeps the switch
  on ``|e1|`` alone;
* **hold** (mode 1) - at that instant the heading reference is frozen at the
  measured heading ``q3h``, and the speed reference becomes the *signed*
  projection ``v1r = (cos q3h, sin q3h) . w``. Reversing is allowed, so no
  turn-around is needed. The inner loops stay (34), (36) with ``q3r' = q3r'' = 0``.

In hold mode the error along the held axis obeys ``e_par' = -k1 e_par`` once
the inner loops settle; the error across it can only change through the
small heading deviation. If a disturbance pushes it above ``release * tol``,
the policy returns to *track*.

A policy is a frozen object with two hot functions (the :class:`nhtrack.protocols.TerminalPolicy`
interface): ``hot_guard(t, m, r, cs, p)``, whose zero crossing from above is
the event, and ``hot_jump(t, m, r, cs, p)``, the discrete state after it, on
the measurement ``m`` and the reference values ``r``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from math import cos, sin, sqrt
from typing import ClassVar

from ..errors import ParameterError
from ..protocols import TerminalPolicy
from ..structs import struct
from ..validate import finite

__all__ = ["NoTerminal", "TerminalHold", "TERMINAL_POLICIES", "hold_guard", "TerminalHot", "MODE_TRACK",
           "MODE_HOLD"]

MODE_TRACK = 0.0
MODE_HOLD = 1.0

#: a terminal policy's parameters as the hot functions read them (``tol <= 0``: never fires)
TerminalHot = struct("TerminalHot", ("tol", "release", "speed_tol"))


def hold_guard(e1x, e1y, speed, mode, q3h, p):
    """Guard of :class:`TerminalHold`: ``max(|e1| - tol, |speed| - speed_tol)`` while tracking,
    ``release tol - |e_cross|`` in hold.

    ``e_cross`` is the error across the held axis; ``tol <= 0`` disables the policy.
    """
    if not p.tol > 0.0:
        return 1.0
    if mode == MODE_HOLD:
        return p.release * p.tol - abs(-sin(q3h) * e1x + cos(q3h) * e1y)
    return max(sqrt(e1x * e1x + e1y * e1y) - p.tol, abs(speed) - p.speed_tol)


def hold_terminal_guard(t, m, r, cs, p):
    return hold_guard(m[0] - r[0], m[1] - r[1], m[3], cs[0], cs[1], p)


def hold_terminal_jump(t, m, r, cs, p):
    """Track -> hold freezes the measured heading; hold -> track releases it."""
    if cs[0] == MODE_HOLD:
        return MODE_TRACK, 0.0 * m[2]
    return MODE_HOLD, m[2]


def no_terminal_guard(t, m, r, cs, p):
    return 1.0


def no_terminal_jump(t, m, r, cs, p):
    return cs


@dataclass(frozen=True)
class NoTerminal(TerminalPolicy):
    """The law exactly as printed: no terminal logic.

    Examples
    --------
    >>> NoTerminal().hot_guard(0.0, (1e-9, 0.0, 0.0), (0.0,) * 8, (0.0, 0.0), NoTerminal().hot_params())
    1.0
    """

    requires_constant_reference: ClassVar[bool] = False
    hot_guard = staticmethod(no_terminal_guard)
    hot_jump = staticmethod(no_terminal_jump)

    def hot_params(self):
        return TerminalHot(0.0, 10.0, math.inf)


@dataclass(frozen=True)
class TerminalHold(TerminalPolicy):
    """Hold the point once ``|e1| <= tol`` (see the module docstring).

    Parameters
    ----------
    tol : float
        Switch to hold when ``|e1|`` falls to ``tol`` [m]. Default 1e-3.
    release : float
        Return to tracking if the error across the held axis exceeds
        ``release * tol``. Must be > 1.
    speed_tol : float
        Switch to hold only while the forward speed through the water is at
        most this [m/s] (``inf``, the default: at any speed). In a current a
        vehicle on station swims at the current's speed, so ``0.05`` keeps a
        current-aware law (``eso``, ``robust``) tracking there.

    Examples
    --------
    >>> pol = TerminalHold(tol=1e-3)
    >>> p, r = pol.hot_params(), (0.0,) * 8
    >>> pol.hot_guard(0.0, (2e-3, 0, 0, 0), r, (0.0, 0.0), p) > 0, pol.hot_guard(0.0, (5e-4, 0, 0, 0), r, (0.0, 0.0), p) < 0
    (True, True)
    >>> pol.hot_jump(0.0, (0, 0, 0.5), r, (0.0, 0.0), p)
    (1.0, 0.5)
    """

    tol: float = 1e-3
    release: float = 10.0
    speed_tol: float = math.inf
    requires_constant_reference: ClassVar[bool] = True
    holds_target: ClassVar[bool] = True
    hot_guard = staticmethod(hold_terminal_guard)
    hot_jump = staticmethod(hold_terminal_jump)

    def __post_init__(self) -> None:
        tol = finite("TerminalHold", "tol", self.tol)
        if not tol > 0:
            raise ParameterError(f"TerminalHold.tol must be a positive finite length (got {self.tol})")
        rel = finite("TerminalHold", "release", self.release)
        if not rel > 1:
            raise ParameterError(f"TerminalHold.release must be > 1 (got {self.release})")
        object.__setattr__(self, "tol", tol)
        object.__setattr__(self, "release", rel)
        try:
            v = math.nan if isinstance(self.speed_tol, bool) else float(self.speed_tol)
        except (TypeError, ValueError, OverflowError):
            v = math.nan
        if not v > 0:
            raise ParameterError(f"TerminalHold.speed_tol must be a positive speed in m/s or inf (got "
                                 f"{self.speed_tol!r})")
        object.__setattr__(self, "speed_tol", v)

    def hot_params(self):
        return TerminalHot(self.tol, self.release, self.speed_tol)


#: CLI names -> policy factories (the library itself never branches on these strings)
TERMINAL_POLICIES = {"none": NoTerminal, "hold": TerminalHold}
