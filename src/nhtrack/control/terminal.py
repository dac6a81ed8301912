"""Terminal behaviour at a constant reference (point stabilization).

For a constant reference ``w = -K1 e1 -> 0`` as the vehicle arrives, and the
heading reference ``q3r = angle(w)`` of (30) becomes undefined. The law as
printed then overshoots the target, ``w`` turns around, ``theta`` lands near
the unstable equilibrium pi and the vehicle drives away before it turns back
(NOTES, *A behaviour to know*). :class:`NoTerminal` keeps that behaviour.

:class:`TerminalHold` is nhtrack's terminal design, a two-mode hybrid law
whose discrete state (mode, held heading) is carried explicitly in
:class:`nhtrack.control.geometric.ControllerState`:

* **track** - the law as printed, until ``|e1| <= tol``;
* **hold** - at that instant the heading reference is frozen at the current
  heading ``q3h``, and the speed reference becomes the *signed* projection
  ``v1r = (cos q3h, sin q3h) . w``. Reversing is allowed, so no turn-around is
  needed. The inner loops stay (34), (36) with ``q3r' = q3r'' = 0``.

In hold mode the error along the held axis obeys ``e_par' = -k1 e_par`` once
the inner loops settle, and the error across it can only change through the
small heading deviation. Started at rest-like arrival speeds, ``|e1|`` stays at
or below its value at the switch: it is brought below ``tol`` and kept there,
the thrust is bounded, and the singular direction of ``w`` is never used. A
fast arrival overshoots along the held axis and comes back, reversing, with no
turn-around. Only the error *across* the held axis is out of reach of the hold,
so if a disturbance pushes it above ``release * tol``, the policy returns to
*track*.

Policies are plain frozen objects; the simulation asks them for a guard value
(an event fires when it crosses zero from above) and for the state after the
event. Nothing here picks a mode by string.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from ..errors import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from .geometric import ControllerState

__all__ = ["TerminalPolicy", "NoTerminal", "TerminalHold", "TERMINAL_POLICIES", "hold_guard"]


def hold_guard(e1x, e1y, mode, q3h, tol, release):
    """Guard of :class:`TerminalHold` as a hot function (shared with the compiled engine).

    In tracking mode (0): ``|e1| - tol``; in hold mode (1): ``release tol - |e_cross|``
    with ``e_cross`` the error across the held axis. An event fires where it
    crosses zero from above.
    """
    if mode == 1:
        return release * tol - abs(-math.sin(q3h) * e1x + math.cos(q3h) * e1y)
    return math.sqrt(e1x * e1x + e1y * e1y) - tol


class TerminalPolicy(Protocol):
    """Interface of a terminal policy."""

    requires_constant_reference: bool

    def guard(self, e1x: float, e1y: float, state: ControllerState) -> float:
        """Event function of the output error; an event fires where it crosses zero from above."""

    def on_event(self, q3: float, state: ControllerState) -> ControllerState:
        """Controller state right after the event."""


@dataclass(frozen=True)
class NoTerminal:
    """The law exactly as printed: no terminal logic.

    Examples
    --------
    >>> from nhtrack.control.geometric import ControllerState
    >>> NoTerminal().guard(1e-9, 0.0, ControllerState())
    inf
    """

    requires_constant_reference: bool = False

    def guard(self, e1x: float, e1y: float, state: ControllerState) -> float:
        return math.inf

    def on_event(self, q3: float, state: ControllerState) -> ControllerState:  # pragma: no cover
        return state


@dataclass(frozen=True)
class TerminalHold:
    """Hold the point once ``|e1| <= tol`` (see the module docstring).

    Parameters
    ----------
    tol : float
        Switch to hold when ``|e1|`` falls to ``tol`` [m]. Default 1e-3.
    release : float
        Return to tracking if the error across the held axis exceeds
        ``release * tol``. Must be > 1.

    Examples
    --------
    >>> from nhtrack.control.geometric import ControllerState, MODE_HOLD
    >>> pol = TerminalHold(tol=1e-3)
    >>> pol.guard(2e-3, 0.0, ControllerState()) > 0, pol.guard(5e-4, 0.0, ControllerState()) < 0
    (True, True)
    >>> pol.on_event(0.5, ControllerState()).mode == MODE_HOLD
    True
    """

    tol: float = 1e-3
    release: float = 10.0
    requires_constant_reference: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tol) and self.tol > 0):
            raise ParameterError(f"TerminalHold.tol must be a positive finite length (got {self.tol})")
        if not (math.isfinite(self.release) and self.release > 1):
            raise ParameterError(f"TerminalHold.release must be > 1 (got {self.release})")

    def guard(self, e1x: float, e1y: float, state: ControllerState) -> float:
        return hold_guard(e1x, e1y, state.mode, state.q3_hold, self.tol, self.release)

    def on_event(self, q3: float, state: ControllerState) -> ControllerState:
        from .geometric import MODE_HOLD, MODE_TRACK, ControllerState
        if state.mode == MODE_HOLD:
            return ControllerState(MODE_TRACK, 0.0)
        return ControllerState(MODE_HOLD, float(q3))


# CLI names -> policy factories (the library itself never branches on these strings)
TERMINAL_POLICIES = {"none": NoTerminal, "hold": TerminalHold}
