"""The closed loop, written once: reference -> sensors -> controller -> actuators -> plant.

These functions leave open the names of the components; :class:`nhtrack.loop.compose.ClosedLoop`
binds them (:func:`nhtrack.backend.bind`) to one plant, one controller (with its
vehicle model and terminal policy), one reference and the loop options:

=========================================  =============================================================
name                                        the component's hot function
=========================================  =============================================================
``plant_rhs(t, x, u, p)``                   the plant's state derivative, a tuple of ``NP`` floats
``plant_measure(x, p)``                     what the plant's sensors read, a tuple of ``NM`` floats
``plant_outputs(x, u, p)``                  named plant outputs (sway speed, reaction force)
``reference_eval(t, p)``                    ``(y1, y2, y1', y2', y1'', y2'', y1''', y2''')``
``controller_law(t, m, r, xc, cs, p)``      ``(u, xc', diagnostics)``: tuples of ``NU``, ``NC``, ``ND``
``controller_initial(p)``                   the initial discrete state ``cs``, a tuple of ``NCS``
``controller_signals(diag, u, p)``          the controller's ``NS`` signals (output rows only)
``terminal_guard(t, m, r, cs, p)``          an event fires where it crosses zero from above
``terminal_jump(t, m, r, cs, p)``           the discrete state after the event
``sense(t, m, p)``                          the measurement with the sensors' noise
``actuate(u, xa, p)``                       ``(applied u, xa')``: limits and lag
``current_eval(t, x, y, p)``                the varying current ``(cx, cy)`` at ``(x, y)`` [m/s]
=========================================  =============================================================

and ``RESOLVES``, whether the loop's law has no value at its target (a constant reference, a law singular
there, a terminal policy that does not hold it: :func:`loop_resolved`), with the integrator's
``RESOLUTION`` (:data:`nhtrack.status.RESOLUTION`).

and the sizes ``NP``, ``NC``, ``NA`` (plant, controller and actuator states;
``NM`` the measurement's;
the loop state is ``y = (plant, controller, actuator)``), ``NU``, ``NPO``,
``ND``, ``NS`` and ``NOUT``. The loop's arguments ``a`` carry ``a.plant``,
``a.controller``, ``a.reference``, ``a.options`` and ``a.current`` (the varying current's).

The same bound functions are the SciPy path's right-hand side, the CasADi
expressions of the DAE path (through :func:`nhtrack.backend.rebind`) and,
compiled, the engine's.
"""
from __future__ import annotations

from math import sqrt
from typing import Any

from ..slots import Slot

# -- slots (nhtrack.slots): the components' hot functions, the loop's sensor and actuator models;
#    ClosedLoop binds them --
NA: Any = Slot("NA")
NC: Any = Slot("NC")
ND: Any = Slot("ND")
NM: Any = Slot("NM")
NP: Any = Slot("NP")
NPO: Any = Slot("NPO")
NS: Any = Slot("NS")
NU: Any = Slot("NU")
RESOLVES: Any = Slot("RESOLVES")
actuate: Any = Slot("actuate")
controller_initial: Any = Slot("controller_initial")
controller_law: Any = Slot("controller_law")
controller_signals: Any = Slot("controller_signals")
current_eval: Any = Slot("current_eval")
plant_measure: Any = Slot("plant_measure")
plant_outputs: Any = Slot("plant_outputs")
plant_rhs: Any = Slot("plant_rhs")
reference_eval: Any = Slot("reference_eval")
sense: Any = Slot("sense")
terminal_guard: Any = Slot("terminal_guard")
terminal_jump: Any = Slot("terminal_jump")


__all__ = ["loop_rhs", "loop_current", "loop_sample", "loop_held_rhs", "loop_sampled_row", "loop_guard", "loop_jump", "loop_outputs", "loop_initial_cs", "loop_error_states",
           "loop_thrust_limit", "loop_resolved", "EPS", "RESOLUTION_CAP", "RESOLUTION_CAP_M", "SETTLE_RATE"]

#: the spacing of doubles at 1.0
EPS = 2.220446049250313e-16
#: the resolution stop never fires farther from the target than this share of the position's scale, nor
#: than RESOLUTION_CAP_M [m] (the CLI's tracking tolerance): where rtol |y_r| rules the error control (a
#: target 1e6 m away), eps |y_r| / atol overstates what the solver cannot resolve
RESOLUTION_CAP = 1e-3
RESOLUTION_CAP_M = 1e-2
#: ... nor while the position moves faster than this rate [1/s] times |e1| (a pass, not an arrival; the
#: geometric law arrives at k1 |e1|, k1 = 1 by default)
SETTLE_RATE = 100.0


def loop_rhs(t, y, cs, a):
    """The closed loop's derivative at ``(t, y)`` with discrete state ``cs``: a tuple of ``NY`` floats."""
    m = sense(t, plant_measure(y, a.plant), a.options)
    r = reference_eval(t, a.reference)
    u, dxc, _diag = controller_law(t, m, r, controller_states(y), cs, a.controller)
    ua, dxa = actuate(u, actuator_states(y), a.options)
    dx = plant_rhs(t, y, ua, a.plant)
    cx, cy = loop_current(t, y, a)                       # a current moves the inertial position
    return (dx[0] + cx, dx[1] + cy) + dx[2:] + dxc + dxa


def loop_current(t, y, a):
    """The current at the vehicle: the options' constant plus the varying current at the true position
    (the plant's first two states)."""
    cx, cy = current_eval(t, y[0], y[1], a.current)
    return a.options.current_x + cx, a.options.current_y + cy


def controller_states(y):
    """The controller's states: a view of ``y`` (no view, an empty tuple, when it has none)."""
    if NC > 0:
        return y[NP:NP + NC]
    return ()


def actuator_states(y):
    if NA > 0:
        return y[NP + NC:NP + NC + NA]
    return ()


def loop_guard(t, y, cs, a):
    """The terminal policy's guard, on the measured state."""
    m = sense(t, plant_measure(y, a.plant), a.options)
    return terminal_guard(t, m, reference_eval(t, a.reference), cs, a.controller.terminal)


def loop_jump(t, y, cs, a):
    """The discrete state after a terminal event, from the measured state."""
    m = sense(t, plant_measure(y, a.plant), a.options)
    return terminal_jump(t, m, reference_eval(t, a.reference), cs, a.controller.terminal)


def loop_resolved(t, y, cs, a, resolution, atol):
    """Whether the target is reached to within the solver's resolution (loops with ``RESOLVES`` only), on
    the true position: ``|e1| atol <= resolution EPS max(1, |y_r|)``, ``|e1| <= RESOLUTION_CAP max(1, |y_r|)``,
    and the vehicle arriving, not passing: ``|d(q1, q2)/dt| <= SETTLE_RATE |e1|``.

    There the rounding of ``e1 = q - y_r`` (``EPS |y_r|``) is a share of ``|e1|`` that makes the
    geometric law's heading reference angle(w) noise, and an adaptive solver that holds the yaw rate to
    ``atol`` takes steps that shrink with ``|e1| atol``. ``resolution`` is the solver's constant (measured;
    nhtrack.status.RESOLUTION). A pass through the target at speed is no arrival: the law meets
    ``w = 0`` there, and the run goes on to whatever the solver makes of it."""
    if RESOLVES:
        m = plant_measure(y, a.plant)
        r = reference_eval(t, a.reference)
        e1x = m[0] - r[0]
        e1y = m[1] - r[1]
        e = sqrt(e1x * e1x + e1y * e1y)
        scale = max(1.0, max(abs(r[0]), abs(r[1])))
        if e * atol <= resolution * EPS * scale and e <= min(RESOLUTION_CAP * scale, RESOLUTION_CAP_M):
            d = loop_rhs(t, y, cs, a)
            return sqrt(d[0] * d[0] + d[1] * d[1]) <= SETTLE_RATE * e
    return False


def loop_initial_cs(a):
    return controller_initial(a.controller)


def loop_error_states(a):
    """States the error norm counts: the actuator's only when its lag is on (so a batch that mixes
    lagged and unlagged runs integrates each as it would alone)."""
    if NA > 0 and not a.options.tau > 0.0:
        return NP + NC
    return NP + NC + NA


def loop_thrust_limit(a):
    return a.options.u_max


def loop_outputs(t, y, cs, a, row):
    """One output row: ``e1`` (true), commanded ``u``, applied ``u``, plant outputs, controller diagnostics
    and signals, the true measurement."""
    x_true = plant_measure(y, a.plant)
    m = sense(t, x_true, a.options)
    r = reference_eval(t, a.reference)
    u, _dxc, diag = controller_law(t, m, r, controller_states(y), cs, a.controller)
    output_row(t, y, x_true, r, u, diag, a, row)


def loop_sampled_row(t, y, u, diag, a, row):
    """One output row of a sampled law: :func:`loop_outputs` with the command ``u`` and the diagnostics
    ``diag`` the law held."""
    output_row(t, y, plant_measure(y, a.plant), reference_eval(t, a.reference), u, diag, a, row)


def output_row(t, y, x_true, r, u, diag, a, row):
    """The row of :func:`loop_outputs` from the true measurement, the reference values, the commanded
    ``u`` and the law's diagnostics."""
    ua, _dxa = actuate(u, actuator_states(y), a.options)
    po = plant_outputs(y, ua, a.plant)
    row[0] = x_true[0] - r[0]
    row[1] = x_true[1] - r[1]
    for j in range(NU):
        row[2 + j] = u[j]
        row[2 + NU + j] = ua[j]
    if NPO > 0:
        for j in range(NPO):
            row[2 + 2 * NU + j] = po[j]
    if ND > 0:
        for j in range(ND):
            row[2 + 2 * NU + NPO + j] = diag[j]
    if NS > 0:
        sig = controller_signals(diag, u, a.controller)
        for j in range(NS):
            row[2 + 2 * NU + NPO + ND + j] = sig[j]
    for j in range(NM):                                  # the true measurement (q, v, ...)
        row[2 + 2 * NU + NPO + ND + NS + j] = x_true[j]


def loop_sample(t, y, a):
    """What a sampled law reads at ``t``: the measurement (with the sensors' noise) and the reference."""
    return sense(t, plant_measure(y, a.plant), a.options), reference_eval(t, a.reference)


def loop_held_rhs(t, y, u, a):
    """The loop's derivative between two samples of a sampled law: the plant and the actuators under the
    held command ``u``; the law's states (advanced by the law at its samples) stand still."""
    ua, dxa = actuate(u, actuator_states(y), a.options)
    dx = plant_rhs(t, y, ua, a.plant)
    cx, cy = loop_current(t, y, a)
    return (dx[0] + cx, dx[1] + cy) + dx[2:] + (0.0 * t,) * NC + dxa


# These are compiled once and called by the stepper, not inlined at each of its call sites (the
# stepper inlines loop_rhs at its one stage site, where the time goes).
for _f in (loop_guard, loop_jump, loop_outputs, loop_resolved):
    _f.inline = False
