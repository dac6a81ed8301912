"""The sampled loop: a law stepped at a fixed rate with a zero-order hold, the plant integrated between samples.

:class:`SampledIntegrator` is an :class:`~nhtrack.protocols.Integrator`
(``simulate(..., integrator=SampledIntegrator(0.01))``, the CLI's
``--sample-time``). At each sample ``t_k = k dt`` the law reads the
measurement (with the sensors' noise, if any) and commands the inputs
(:class:`~nhtrack.solvers.sampled.SampledLaw`, or the exported C law of
:class:`~nhtrack.export.binding.CompiledLaw`: software in the loop); the
plant, its actuators and the current then run over ``[t_k, t_k+1]`` under the
held command, by ``substeps`` fixed steps of the classical RK4
(:data:`~nhtrack.solvers.tableaux.RK4`): a fixed method, so that two laws that
differ by rounding give runs that differ by rounding. The output grid must
be made of samples (``dt_out`` a multiple of the sample time).

A sampled law is an object with ``start(t0, m0)``, ``step(m, r) -> (status,
u, diag)``, its states ``xc`` and ``cs``, and ``has_reference`` (it evaluates
its own reference: the loop passes ``r = None``).

**The sampled law.** A :class:`SampledLaw` runs a controller as an embedded computer does: it reads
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
   sample by the classical RK4 (:func:`law_tableau`)
   with ``m``, ``r`` and the discrete state held.
5. A non-finite ``u``, diagnostic, new state or guard is :data:`ERR_NONFINITE`,
   and the law's state is left as it was; otherwise the state is committed and
   ``k`` advances.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..protocols import Controller, StartsFromMeasurement, check, reference_values
from ..status import Status
from ..validate import integer, positive
from .scipy_ivp import SimulationInterrupted
from .tableaux import RK4, Tableau

__all__ = ["SampledIntegrator", "SampledLaw", "sample_indices", "check_work", "law_tableau", "STATUS_CODES", "STEP_ERRORS", "OK", "rk_step",
           "ERR_INPUT", "ERR_NONFINITE"]

#: the status codes every function returns (0 is success), the C library's and this module's
STATUS_CODES = (("OK", 0, "done"),
                ("ERR_NULL", 1, "a pointer argument is NULL (or no reference: the library has none built in)"),
                ("ERR_NOT_READY", 2, "step before a successful init"),
                ("ERR_PARAMS", 3, "a parameter is NaN, or the sample time is not positive"),
                ("ERR_INPUT", 4, "the measurement or the reference is not finite"),
                ("ERR_NONFINITE", 5, "the law gives a non-finite value here (its state is left unchanged)"))


_CODES = {name: code for name, code, _ in STATUS_CODES}
OK, ERR_INPUT, ERR_NONFINITE = _CODES["OK"], _CODES["ERR_INPUT"], _CODES["ERR_NONFINITE"]
#: what a failed step means, by its status
STEP_ERRORS = {code: why for _, code, why in STATUS_CODES if code}


def law_tableau() -> Tableau:
    """The fixed-step method of a sampled law's continuous states: the classical RK4 at the sample time."""
    return RK4


class SampledLaw:
    """``controller`` sampled every ``sample_time`` seconds (the rules above), with ``reference`` built in
    (or None: each step is given its reference values)."""

    def __init__(self, controller: Any, reference: Any = None, sample_time: float = 0.01) -> None:
        check(controller, Controller, "controller")
        dt = positive("SampledLaw", "sample_time", sample_time, "the law's period in seconds")
        self.controller, self.reference, self.dt = controller, reference, dt
        self.has_reference = reference is not None
        self.p = controller.hot_params()
        self.tableau = law_tableau()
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
        """The continuous states after one sample, ``m``, ``r`` and ``cs`` held (the C step's order of
        operations)."""
        if not self.xc:
            return ()

        def rates(ts, xs):
            return self.controller.hot_law(ts, m, r, xs, cs, self.p)[1]

        return rk_step(rates, t, self.xc, self.dt, self.tableau, dxc)


def rk_step(f: Any, t: float, y: Sequence[float], h: float, tb: Tableau, k0: Sequence[float]) -> tuple:
    """One step of the explicit tableau ``tb`` from ``(t, y)``, with ``k0 = f(t, y)`` given: the stages
    ``f(t + c_i h, y + h sum a_ij k_j)``, then ``y + h sum b_j k_j``; the nonzero coefficients only, left to
    right, as the exported C step writes it."""
    k = [tuple(k0)]
    for i in range(1, tb.stages):
        coef = [(float(tb.A[i, j]), j) for j in range(i) if tb.A[i, j] != 0]
        ys = tuple(x + h * _combine(coef, k, n) for n, x in enumerate(y))
        k.append(tuple(f(t + float(tb.C[i]) * h, ys)))
    coef = [(float(tb.B[j]), j) for j in range(tb.stages) if tb.B[j] != 0]
    return tuple(float(x + h * _combine(coef, k, n)) for n, x in enumerate(y))


def _combine(coef: list[tuple[float, int]], k: list[tuple], n: int) -> float:
    """``sum a_j k_j[n]`` left to right, as the C step writes it."""
    total = coef[0][0] * k[coef[0][1]][n]
    for a, j in coef[1:]:
        total = total + a * k[j][n]
    return total



#: the most plant steps per sample, and in a run (samples times substeps: about an hour of Python)
MAX_SUBSTEPS = 1000
MAX_PLANT_STEPS = 20_000_000


def check_work(samples: float, substeps: int) -> None:
    """Refuse (one line) a sampled run of more than :data:`MAX_PLANT_STEPS` plant steps."""
    if samples * substeps > MAX_PLANT_STEPS:
        raise ParameterError(f"{samples:.3g} samples of {substeps} plant steps each exceed {MAX_PLANT_STEPS:,}: give "
                             "a longer sample time or fewer substeps (--substeps)")


def sample_indices(grid: np.ndarray, dt: float) -> np.ndarray:
    """The sample number of each output time (``grid`` from 0 in multiples of ``dt``), or a one-line error."""
    if dt > grid[-1]:
        raise ParameterError(f"the sample time {dt:g} s is longer than the run ({grid[-1]:g} s): give a shorter one")
    if grid[-1] / dt > 2.0 ** 52:
        raise ParameterError(f"the sample time {dt:g} s is too short for a run of {grid[-1]:g} s")
    k = np.rint(grid / dt)
    if grid[0] != 0.0 or np.any(np.abs(k * dt - grid) > 1e-9 * np.maximum(1.0, np.abs(grid))):
        raise ParameterError(f"the output times must be samples: give an output spacing (--dt-out) that is a "
                             f"multiple of the sample time {dt:g} s")
    return k.astype(np.int64)


@dataclass(frozen=True)
class SampledIntegrator:
    """The loop with its law sampled every ``sample_time`` seconds (zero-order hold).

    Parameters
    ----------
    sample_time : float
        The law's period [s].
    substeps : int
        RK4 steps of the plant per sample (default 4).
    law : sampled law, optional
        The law to step in place of a :class:`~nhtrack.solvers.sampled.SampledLaw` of the loop's controller:
        a :class:`~nhtrack.export.binding.CompiledLaw` (the exported C) or an FMU's.

    Examples
    --------
    >>> from nhtrack import simulate, ReducedPlant, GeometricController, CircleReference
    >>> res = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0, 0, 0, 0, 0], 10.0,
    ...                integrator=SampledIntegrator(0.01))
    >>> res.status.name, bool(res.e1_norm[-1] < 1e-3)
    ('OK', True)
    """

    sample_time: float = 0.01
    substeps: int = 4
    law: Any = None
    solves_dae: ClassVar[bool] = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "sample_time", positive("SampledIntegrator", "sample_time", self.sample_time,
                                                         "the law's period in seconds"))
        object.__setattr__(self, "substeps", integer("SampledIntegrator", "substeps", self.substeps, 1, MAX_SUBSTEPS))

    def integrate(self, loop: Any, x0: Any, grid: np.ndarray, *, divergence_bound: float = 1e6,
                  progress: bool = False, meta: dict[str, Any] | None = None) -> Any:
        if loop.plant.is_dae:
            raise ParameterError("a sampled law drives an ODE plant; the DAE plant runs on IDAS only")
        ks = sample_indices(np.asarray(grid, dtype=float), self.sample_time)
        check_work(float(ks[-1]), self.substeps)
        law = self.law if self.law is not None else SampledLaw(loop.controller, loop.reference, self.sample_time)
        return _SampledRun(loop, law, self, ks, grid).run(loop.initial_state(x0), divergence_bound, meta)


class _SampledRun:
    """One sampled run as it advances: the samples written so far."""

    def __init__(self, loop: Any, law: Any, options: SampledIntegrator, ks: np.ndarray, grid: np.ndarray) -> None:
        self.loop, self.law, self.options, self.ks, self.grid = loop, law, options, ks, grid
        self.fns, self.a = loop.python_functions(("sample", "held_rhs", "sampled_row")), loop.args
        n = grid.size
        self.X = np.empty((n, loop.n_state))
        self.CS = np.zeros((n, loop.n_discrete))
        self.OUT = np.empty((n, len(loop.output_names)))
        self.row = [0.0] * self.OUT.shape[1]
        self.j = 0
        self.n_rhs = 0

    def run(self, y0: np.ndarray, bound: float, meta: dict[str, Any] | None) -> Any:
        try:
            status, message, t_stop = self._advance(list(map(float, y0)), bound)
        except KeyboardInterrupt:                           # Ctrl-C: the rows so far, as the SciPy path
            t = float(self.grid[self.j - 1]) if self.j else 0.0
            raise SimulationInterrupted(self._result(Status.FAILED, f"interrupted at t={t:.6g}", t, meta)) from None
        return self._result(status, message, t_stop, meta)

    def _result(self, status: Status, message: str, t_stop: float, meta: dict[str, Any] | None) -> Any:
        j = self.j
        return self.loop.result(self.grid[:j].copy(), self.X[:j].copy(), self.CS[:j].copy(), self.OUT[:j],
                                status=status, message=message, t_stop=t_stop, events=[],
                                n_steps=int(self.ks[-1]), n_rhs=self.n_rhs,
                                meta=dict(meta or {}, plant=self.loop.plant.name,
                                          sample_time=self.options.sample_time))

    def _advance(self, y: list, bound: float) -> tuple[Status, str, float]:
        dt, law, a = self.options.sample_time, self.law, self.a
        m, r = self.fns.sample(0.0, y, a)
        law.start(0.0, m)
        for k in range(int(self.ks[-1]) + 1):
            t = float(k) * dt
            if k:
                m, r = self.fns.sample(t, y, a)
            xc = tuple(law.xc)
            status, u, diag = law.step(m, None if law.has_reference else r)
            if status:
                return Status.SINGULAR, f"the sampled law stopped at t={t:.6g}: {STEP_ERRORS.get(status, status)}", t
            if k == self.ks[self.j]:
                self._store(t, y, xc, u, diag)
                if self.j == self.ks.size:
                    break
            y = self._hold(t, y, u)
            if not all(math.isfinite(v) for v in y) or max(abs(v) for v in y) > bound:
                return Status.DIVERGED, f"state diverged at t={t + dt:.6g} (bound {bound:g})", t + dt
        return Status.OK, "", float(self.grid[-1])

    def _store(self, t: float, y: list, xc: tuple, u: tuple, diag: tuple) -> None:
        j, nc0 = self.j, self.loop.sizes["NP"]
        self.X[j] = y
        self.X[j, nc0:nc0 + len(xc)] = xc
        self.CS[j] = self.law.cs
        self.fns.sampled_row(t, list(self.X[j]), u, diag, self.a, self.row)
        self.OUT[j] = self.row
        self.j += 1

    def _hold(self, t: float, y: list, u: tuple) -> list:
        """``y`` one sample later under the held ``u``: ``substeps`` steps of the tableau."""
        tb, n = RK4, self.options.substeps
        h = self.options.sample_time / n
        held, a = self.fns.held_rhs, self.a

        def f(ts, ys):
            return held(ts, ys, u, a)

        for i in range(n):
            ts = t + i * h
            y = rk_step(f, ts, y, h, tb, f(ts, y))
            self.n_rhs += tb.stages
        return list(y)
