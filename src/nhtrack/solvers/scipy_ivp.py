"""The SciPy path: the reference integrator, on the closed loop's own hot functions.

SciPy's adaptive ``OdeSolver`` family (DOP853 by default) is stepped by hand so that

* the terminal policy's switching events are located on the dense output
  (:func:`scipy.optimize.brentq`) and the solver restarted with the new
  discrete state;
* a run that diverges, hits the singularity of the law, exhausts its step
  budget or meets a failing reference keeps every sample computed so far and
  reports *why* and *when*;
* the output lands on the user's grid through the solver's dense output.

The right-hand side is :attr:`nhtrack.loop.compose.ClosedLoop.rhs`, the same
bound functions the engine compiles, run here as plain Python over floats
(so ``1/0`` raises, which is how the law's singularity is seen).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy import integrate, optimize

from ..errors import InvalidReferenceError, ParameterError
from ..protocols import reference_values
from ..results import SimResult, status_message
from ..validate import integer, is_real
from ..status import RESOLUTION, Status

__all__ = ["ScipyIntegrator", "run_scipy", "SimulationInterrupted", "DEFAULT_MAX_STEPS", "PROGRESS_DELAY"]

#: default step budget of :class:`ScipyIntegrator` (and the CLI's ``--max-steps``)
DEFAULT_MAX_STEPS = 150_000

#: seconds a run takes before its progress bar shows
PROGRESS_DELAY = 2.0

#: the methods whose resolution constant was measured (benchmarks/bench_point.py: the engine's twins)
_MEASURED = ("RK45", "DOP853")
_SOLVERS = {"RK23": integrate.RK23, "RK45": integrate.RK45, "DOP853": integrate.DOP853,
            "Radau": integrate.Radau, "BDF": integrate.BDF, "LSODA": integrate.LSODA}


@dataclass(frozen=True)
class ScipyIntegrator:
    """Adaptive SciPy integrator settings.

    Parameters
    ----------
    method : str
        A SciPy ``OdeSolver``: RK23, RK45, DOP853 (default), Radau, BDF, LSODA.
    rtol, atol : float
        Error tolerances (default 1e-9 and 1e-12).
    max_step : float
        Largest step [s].
    max_steps : int
        Step budget; a run that exhausts it ends with ``Status.MAX_STEPS``. The
        default, 150,000, ends a hopeless (stiff or chattering) run in about a
        minute on one core, while the paper's 20 s circle needs about 450 steps.
    """

    method: str = "DOP853"
    rtol: float = 1e-9
    atol: float = 1e-12
    max_step: float = math.inf
    max_steps: int = DEFAULT_MAX_STEPS

    def __post_init__(self) -> None:
        if self.method not in _SOLVERS:
            raise ParameterError(f"ScipyIntegrator.method {self.method!r} is unknown; "
                                 f"choose one of {', '.join(_SOLVERS)}")
        for name in ("rtol", "atol", "max_step"):
            v = getattr(self, name)
            if not (is_real(v) and v > 0) or math.isnan(v):
                raise ParameterError(f"ScipyIntegrator.{name} must be > 0 (got {v!r})")
        if self.rtol >= 1:
            raise ParameterError(f"ScipyIntegrator.rtol must be < 1 (got {self.rtol}); it is a relative error")
        if self.rtol < 1e-14:
            raise ParameterError(f"ScipyIntegrator.rtol must be >= 1e-14 (got {self.rtol}); "
                                 "tighter tolerances are below double precision")
        integer("ScipyIntegrator", "max_steps", self.max_steps)

    solves_dae: ClassVar[bool] = False

    @property
    def resolution(self) -> float | None:
        """The constant of the resolution stop (:data:`nhtrack.status.RESOLUTION`) of this method;
        None (no stop) for the methods where it was not measured: RK23, Radau, BDF, LSODA."""
        return RESOLUTION["explicit"] if self.method in _MEASURED else None

    def integrate(self, loop, x0, grid: np.ndarray, *, divergence_bound: float = 1e6, progress: bool = False,
                  meta: dict[str, Any] | None = None) -> SimResult:
        """One run by this SciPy solver (the :class:`~nhtrack.protocols.Integrator` of :func:`nhtrack.simulate`)."""
        return run_scipy(loop, x0, grid, self, divergence_bound=divergence_bound, progress=progress, meta=meta)

    def solver(self, fun, t0: float, x0: np.ndarray, t_bound: float):
        return _SOLVERS[self.method](fun, t0, x0, t_bound, rtol=self.rtol, atol=self.atol,
                                     max_step=self.max_step)


#: seconds a run takes before its progress bar shows


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``result`` holds the samples computed before it."""

    def __init__(self, result: SimResult) -> None:
        super().__init__(f"simulation interrupted at t={result.t_stop:.6g}")
        self.result = result


class _Run:
    """One SciPy run as it advances: the samples written so far, the events, the steps."""

    def __init__(self, loop, grid: np.ndarray, y0: np.ndarray) -> None:
        self.loop, self.grid, self.y0 = loop, grid, y0
        self.fns = loop.python_functions()
        self.a = loop.args
        self.cs = loop.initial_cs()
        self.X = np.empty((grid.size, y0.size))
        self.CS = np.zeros((grid.size, loop.n_discrete))
        self.X[0], self.k, self.t = y0, 1, float(grid[0])
        self.events: list[tuple[float, int]] = []
        self.n_steps = 0
        self.n_rhs = 0

    def rhs(self, t, y):
        """The loop's derivative; an undefined or non-finite value raises FloatingPointError, which ends the
        run with a status (SciPy would otherwise step on NaN, or never finish its step)."""
        self.n_rhs += 1
        try:
            d = np.array(self.fns.rhs(t, y.tolist(), self.cs, self.a))   # Python floats: 1/0 raises
        except InvalidReferenceError:
            raise
        except (ValueError, OverflowError) as exc:           # math domain error, overflow
            raise FloatingPointError(str(exc)) from None
        if not np.all(np.isfinite(d)):
            raise FloatingPointError(f"a non-finite derivative at t={t:.6g}")
        return d

    def resolved(self, t, y, integrator) -> bool:
        """The target of a point reached to this solver's resolution, where the law has no value
        (:func:`nhtrack.loop.hot.loop_resolved`)."""
        if not self.loop.resolves or integrator.resolution is None:
            return False
        try:
            return bool(self.loop.resolved(t, list(y), self.cs, self.a, integrator.resolution, integrator.atol))
        except (ZeroDivisionError, ValueError, OverflowError):    # the law undefined there: no arrival
            return False

    def guard(self, t, y) -> float:
        return self.fns.guard(t, list(y), self.cs, self.a)

    def jump(self, t, y) -> None:
        self.cs = tuple(float(v) for v in self.fns.jump(t, list(y), self.cs, self.a))
        self.events.append((float(t), int(self.cs[0]) if self.cs else 0))

    def fill(self, t_hi: float, dense) -> None:
        """Write the dense output's samples for grid points in ``(.., t_hi]``."""
        j = int(np.searchsorted(self.grid, t_hi, side="right"))
        if j > self.k:
            self.X[self.k:j] = dense(self.grid[self.k:j]).T
            self.CS[self.k:j] = self.cs
        self.k = max(j, self.k)

    def integrate(self, integrator: ScipyIntegrator, bound: float, bar) -> tuple[Status, str, float]:
        """Step to the end of the grid; returns ``(status, message, t_stop)``."""
        try:
            return self._integrate(integrator, bound, bar)
        except InvalidReferenceError as exc:       # a user reference failed: keep what was computed
            return Status.FAILED, str(exc), self.t

    def _integrate(self, integrator: ScipyIntegrator, bound: float, bar) -> tuple[Status, str, float]:
        grid, y, t = self.grid, self.y0, self.t
        if self.guard(t, y) <= 0:                   # starts inside the terminal set
            self.jump(t, y)
        self.CS[0] = self.cs
        try:
            solver = integrator.solver(self.rhs, t, y, float(grid[-1]))
        except (ZeroDivisionError, FloatingPointError, OverflowError) as exc:
            self.k = 0
            return Status.SINGULAR, _start_failure(self.loop, y, exc), t
        g_old = self.guard(t, y)
        while self.k < grid.size:
            t_old = self.t = solver.t
            try:
                step_msg = solver.step()
            except (ZeroDivisionError, FloatingPointError, OverflowError) as exc:
                return Status.SINGULAR, f"the closed loop is undefined near t={t_old:.6g} ({_why(exc)})", t_old
            self.n_steps += 1
            if solver.status == "failed":
                return Status.FAILED, f"integrator failed at t={t_old:.6g}: {step_msg}", t_old
            y_new = solver.y
            if not np.all(np.isfinite(y_new)) or np.max(np.abs(y_new)) > bound:
                return Status.DIVERGED, f"state diverged at t={solver.t:.6g} (bound {bound:g})", solver.t
            bar.update(solver.t - bar.n)
            dense = solver.dense_output()
            g_new = self.guard(solver.t, y_new)
            if g_old > 0 >= g_new:                   # terminal event inside this step
                te = optimize.brentq(lambda s: self.guard(s, dense(s)), t_old, solver.t,
                                     xtol=1e-13, rtol=4 * np.finfo(float).eps)
                self.fill(te, dense)
                xe = dense(te)
                self.jump(te, xe)
                solver = integrator.solver(self.rhs, te, xe, float(grid[-1]))
                g_old = self.guard(te, xe)
                continue
            g_old = g_new
            self.fill(solver.t, dense)
            self.t = solver.t
            if self.resolved(solver.t, y_new, integrator):
                return Status.REACHED, status_message(Status.REACHED, solver.t), solver.t
            if solver.status == "finished":
                break
            if self.n_steps >= integrator.max_steps:
                return (Status.MAX_STEPS, f"step budget {integrator.max_steps} exhausted at t={solver.t:.6g}; "
                        "raise max_steps (CLI --max-steps) or loosen the tolerances", solver.t)
        return Status.OK, "", float(grid[-1])

    def finish(self, status: Status, message: str, t_stop: float, meta) -> SimResult:
        """Evaluate the loop's outputs on the stored samples and build the result.

        A sample where the law or the reference cannot be evaluated ends the
        result there (:meth:`SimResult.finite` ends it at a non-finite value):
        results never hold NaN.
        """
        n = self.k
        OUT = np.empty((n, len(self.loop.output_names)))
        row = [0.0] * OUT.shape[1]
        for i in range(n):
            try:
                self.fns.outputs(float(self.grid[i]), self.X[i].tolist(), tuple(self.CS[i]), self.a, row)
            except (ZeroDivisionError, OverflowError, InvalidReferenceError) as exc:
                if status == Status.OK or self.grid[i] < t_stop:
                    status, t_stop, message = _sample_failure(exc, float(self.grid[i]))
                n = i
                break
            OUT[i] = row
        return self.loop.result(self.grid[:n].copy(), self.X[:n].copy(), self.CS[:n].copy(), OUT[:n],
                                status=status, message=message, t_stop=t_stop,
                                events=[e for e in self.events if e[0] <= t_stop], n_steps=self.n_steps,
                                n_rhs=self.n_rhs, meta=dict(meta or {}, plant=self.loop.plant.name))


def run_scipy(loop, x0, grid: np.ndarray, integrator: ScipyIntegrator, *, divergence_bound: float = 1e6,
              progress: bool = False, meta: dict[str, Any] | None = None) -> SimResult:
    """One run of ``loop`` by a SciPy solver (see :func:`nhtrack.simulate`)."""
    run = _Run(loop, grid, loop.initial_state(x0))
    from tqdm.auto import tqdm
    bar = tqdm(total=float(grid[-1]), unit="s", desc="simulate", delay=PROGRESS_DELAY, disable=not progress,
               bar_format="{l_bar}{bar}| t = {n:.3g} / {total:.3g} s [{elapsed}<{remaining}]")
    try:
        with np.errstate(all="ignore"):            # the run checks its own values; no warnings from SciPy
            status, message, t_stop = run.integrate(integrator, divergence_bound, bar)
    except KeyboardInterrupt:
        raise SimulationInterrupted(run.finish(Status.FAILED, f"interrupted at t={run.t:.6g}", run.t, meta)) from None
    finally:
        bar.close()
    return run.finish(status, message, t_stop, meta)


def _why(exc: BaseException) -> str:
    """What an exception of the loop means, in the user's terms."""
    if isinstance(exc, ZeroDivisionError):
        return "|w| = 0: the heading reference angle(w) has no value"
    return str(exc) or type(exc).__name__


def _start_failure(loop, y: np.ndarray, exc: BaseException) -> str:
    """Why the law cannot be evaluated at the start, with the fix when it is the known case."""
    ref = loop.reference
    if ref.is_constant:
        r = reference_values(ref, 0.0)
        m = loop.plant.hot_measure(list(y), loop.args.plant)
        if m[0] == r[0] and m[1] == r[1]:
            return ("the law as printed is undefined at the start: the vehicle starts on the target of a "
                    "constant reference, where w = 0 and the heading reference angle(w) has no value; "
                    "use a terminal policy (TerminalHold, CLI --terminal hold)")
    if isinstance(exc, ZeroDivisionError):
        return ("control law undefined at t=0: w = y_r' - K1 e1 vanishes at the start, so the heading reference "
                "angle(w) has no value; start elsewhere")
    return (f"the closed loop cannot be evaluated at t=0 ({_why(exc)}); check the magnitudes of the parameters, "
            "the gains, x0 and the reference")


def _sample_failure(exc: BaseException, t: float) -> tuple[Status, float, str]:
    """Status, time and message of a sample whose outputs cannot be evaluated."""
    if isinstance(exc, InvalidReferenceError):
        return Status.FAILED, t, str(exc)
    return Status.SINGULAR, t, f"the closed loop is undefined at t={t:.6g} ({_why(exc)})"
