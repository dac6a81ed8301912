"""A law sampled at a fixed rate with a zero-order hold, in Python: the twin of the exported C ``step``.

A :class:`SampledLaw` runs a controller as an embedded computer does: it reads
the measurement at ``t_k = t0 + k dt``, commands the inputs, and holds them
until ``t_{k+1}``. Its rules, which the C library of ``nhtrack export-c``
(:mod:`nhtrack.export.templates`) follows line for line:

1. ``start(t0, m0)`` sets the law's continuous states from the first
   measurement (``initial_state_from``; ``initial_state()`` for a law that
   does not start from one, or ``m0 = None``), its discrete state from
   ``hot_initial`` and the last guard to ``+1``.
2. ``step(m, r)`` at ``t = t0 + k dt`` (``r`` None: the built-in reference at
   ``t``): a non-finite ``m`` or ``r`` is :data:`ERR_INPUT`.
3. The terminal guard ``g``; if the last guard was positive and ``g <= 0``, the
   jump gives the new discrete state, and ``g`` is taken again with it.
4. The law gives ``(u, xc', diag)``; its continuous states advance over the
   sample by the classical RK4 (:func:`nhtrack.export.library.law_tableau`)
   with ``m``, ``r`` and the discrete state held.
5. A non-finite ``u``, diagnostic, new state or guard is :data:`ERR_NONFINITE`,
   and the law's state is left as it was; otherwise the state is committed and
   ``k`` advances.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..errors import ParameterError
from ..protocols import Controller, StartsFromMeasurement, check, reference_values
from ..solvers.tableaux import RK4

__all__ = ["SampledLaw", "OK", "ERR_INPUT", "ERR_NONFINITE", "STEP_ERRORS"]

OK, ERR_INPUT, ERR_NONFINITE = 0, 4, 5
#: what a failed step means, by its status (the C library's codes)
STEP_ERRORS = {ERR_INPUT: "the measurement or the reference is not finite",
               ERR_NONFINITE: "the law gives a non-finite value"}


class SampledLaw:
    """``controller`` sampled every ``sample_time`` seconds (the rules above), with ``reference`` built in
    (or None: each step is given its reference values)."""

    def __init__(self, controller: Any, reference: Any = None, sample_time: float = 0.01) -> None:
        check(controller, Controller, "controller")
        dt = math.nan if isinstance(sample_time, bool) else float(sample_time)
        if not (math.isfinite(dt) and dt > 0):
            raise ParameterError(f"the sample time must be a positive number of seconds (got {sample_time!r})")
        self.controller, self.reference, self.dt = controller, reference, dt
        self.has_reference = reference is not None
        self.p = controller.hot_params()
        self.tableau = RK4
        self.t0, self.k = 0.0, 0
        self.xc: tuple = ()
        self.cs: tuple = ()
        self.guard = 1.0

    def start(self, t0: float = 0.0, m0: Sequence[float] | None = None) -> None:
        c = self.controller
        if m0 is not None and isinstance(c, StartsFromMeasurement):
            xc = c.initial_state_from(tuple(float(v) for v in m0))
        else:
            xc = c.initial_state()
        self.t0, self.k = float(t0), 0
        self.xc = tuple(float(v) for v in xc)
        self.cs = tuple(float(v) for v in c.hot_initial(self.p))
        self.guard = 1.0

    @property
    def t(self) -> float:
        """The time of the next sample."""
        return self.t0 + float(self.k) * self.dt

    def step(self, m: Sequence[float], r: Sequence[float] | None = None) -> tuple[int, tuple, tuple]:
        """One sample: ``(status, u, diag)`` (``u`` and ``diag`` empty unless the status is :data:`OK`)."""
        t = self.t
        m = tuple(float(v) for v in m)
        r = reference_values(self.reference, t) if r is None else tuple(float(v) for v in r)
        if not all(math.isfinite(v) for v in m + r):
            return ERR_INPUT, (), ()
        try:
            return self._step(t, m, r)
        except (ZeroDivisionError, ValueError, OverflowError):     # Python's 1/0: C gives inf, the same status
            return ERR_NONFINITE, (), ()

    def _step(self, t: float, m: tuple, r: tuple) -> tuple[int, tuple, tuple]:
        c, p, cs = self.controller, self.p, self.cs
        g = c.terminal.hot_guard(t, m, r, cs, p.terminal)
        if self.guard > 0.0 and g <= 0.0:
            cs = tuple(float(v) for v in c.terminal.hot_jump(t, m, r, cs, p.terminal))
            g = c.terminal.hot_guard(t, m, r, cs, p.terminal)
        u, dxc, diag = c.hot_law(t, m, r, self.xc, cs, p)
        xn = self._advance(t, m, r, cs, dxc)
        values = tuple(u) + tuple(diag) + xn + (g,)
        if not all(math.isfinite(float(v)) for v in values):
            return ERR_NONFINITE, (), ()
        self.xc, self.cs, self.guard, self.k = xn, cs, float(g), self.k + 1
        return OK, tuple(float(v) for v in u), tuple(float(v) for v in diag)

    def _advance(self, t: float, m: tuple, r: tuple, cs: tuple, dxc: Sequence[float]) -> tuple:
        """The continuous states after one sample: the tableau's stages (the C step's order of operations)."""
        xc, dt, tb = self.xc, self.dt, self.tableau
        if not xc:
            return ()
        k = [tuple(dxc)]
        for i in range(1, tb.stages):
            coef = [(float(tb.A[i, j]), j) for j in range(i) if tb.A[i, j] != 0]
            xs = tuple(x + dt * _combine(coef, k, n) for n, x in enumerate(xc))
            k.append(tuple(self.controller.hot_law(t + float(tb.C[i]) * dt, m, r, xs, cs, self.p)[1]))
        coef = [(float(tb.B[j]), j) for j in range(tb.stages) if tb.B[j] != 0]
        return tuple(float(x + dt * _combine(coef, k, n)) for n, x in enumerate(xc))


def _combine(coef: list[tuple[float, int]], k: list[tuple], n: int) -> float:
    """``sum a_j k_j[n]`` left to right, as the C step writes it."""
    total = coef[0][0] * k[coef[0][1]][n]
    for a, j in coef[1:]:
        total = total + a * k[j][n]
    return total
