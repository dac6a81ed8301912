"""``simulate``: where plant, controller, reference and integrator meet.

The reference integrator is SciPy's adaptive ``OdeSolver`` family (DOP853 by
default), stepped by hand so that

* the terminal policy's switching events are located on the dense output
  (root-finding with :func:`scipy.optimize.brentq`) and the solver restarted
  with the new controller state;
* a run that diverges, hits the singularity of the law or exhausts its step
  budget keeps every sample computed so far and reports *why* and *when*;
* the output lands on the user's grid through the solver's dense output.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import integrate, optimize

from ..control.geometric import ControllerState, GeometricController
from ..control.references import Reference, as_reference
from ..errors import InvalidReferenceError, ParameterError, SimulationError
from .plants import ConstrainedPlant, ReducedPlant, SymbolicPlant
from .result import SimResult, Status

__all__ = ["simulate", "ScipyIntegrator", "output_grid", "SimulationInterrupted", "MAX_SAMPLES",
           "DEFAULT_MAX_STEPS"]

#: default step budget of :class:`ScipyIntegrator` (and the CLI's ``--max-steps``)
DEFAULT_MAX_STEPS = 150_000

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
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and v > 0) or math.isnan(v):
                raise ParameterError(f"ScipyIntegrator.{name} must be > 0 (got {v!r})")
        if self.rtol < 1e-14:
            raise ParameterError(f"ScipyIntegrator.rtol must be >= 1e-14 (got {self.rtol}); "
                                 "tighter tolerances are below double precision")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)) \
                or self.max_steps < 1:
            raise ParameterError(f"ScipyIntegrator.max_steps must be an integer >= 1 (got {self.max_steps!r})")

    def solver(self, fun, t0: float, x0: np.ndarray, t_bound: float):
        return _SOLVERS[self.method](fun, t0, x0, t_bound, rtol=self.rtol, atol=self.atol,
                                     max_step=self.max_step)


#: seconds a run takes before its progress bar shows
PROGRESS_DELAY = 2.0

#: default largest number of output samples of one run (about 0.4 GB in memory, 0.4 GB of CSV)
MAX_SAMPLES = 1_000_000


def real_number(name: str, value: Any) -> float:
    """``value`` as a float; strings and booleans are refused with a message naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a real number (got {value!r})")
    return float(value)


def output_grid(t_final: float, dt_out: float, t0: float = 0.0, *, max_samples: int = MAX_SAMPLES) -> np.ndarray:
    """Uniform grid ``t0, t0 + dt, ..., t_final`` (t_final always included).

    The size is computed first, in Python integers: a grid of more than
    ``max_samples`` points is refused before anything is allocated.

    Examples
    --------
    >>> output_grid(1.0, 0.25).tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    >>> output_grid(1e12, 0.01)
    Traceback (most recent call last):
    ...
    nhtrack.errors.ParameterError: t_final / dt_out asks for 100000000000001 samples, above the limit of 1000000; raise max_samples (CLI --max-samples) or coarsen dt_out
    """
    t_final, dt_out = real_number("t_final", t_final), real_number("dt_out", dt_out)
    if not (math.isfinite(t_final) and t_final > t0):
        raise ParameterError(f"t_final must be finite and > {t0} (got {t_final})")
    if not (math.isfinite(dt_out) and dt_out > 0):
        raise ParameterError(f"dt_out must be positive and finite (got {dt_out})")
    n = int(math.floor((t_final - t0) / dt_out + 1e-9))
    if n + 1 > max_samples:
        raise ParameterError(f"t_final / dt_out asks for {n + 1} samples, above the limit of {max_samples}; "
                             "raise max_samples (CLI --max-samples) or coarsen dt_out")
    g = t0 + dt_out * np.arange(n + 1)
    if t_final - g[-1] > 1e-9 * dt_out:
        g = np.append(g, t_final)
    g[-1] = min(g[-1], t_final)
    return g


class _Loop:
    """Closed-loop right-hand side with the controller state held explicitly."""

    def __init__(self, plant, controller: GeometricController, ref: Reference) -> None:
        self.plant, self.ctrl, self.ref = plant, controller, ref
        self.state = controller.initial_state()
        self.n_rhs = 0
        self._p = plant.p
        measure = getattr(plant, "measure", None)      # plants with sensors (ShapedPlant)
        self.measure = measure if measure is not None else (lambda t, x: plant.qv(x))

    def __call__(self, t, x):
        self.n_rhs += 1
        r = self.ref.evaluate(float(t))
        x = x.tolist()           # Python floats: faster, and 1/0 raises instead of giving nan
        q, v, eta2 = self.measure(t, x)
        ub = self.ctrl.ubar(q, v, eta2, r, self.state)
        return self.plant.rhs(t, x, ub, self._p)

    def guard(self, t, x, state: ControllerState) -> float:
        """The terminal policy's guard on the measured position."""
        r = self.ref.evaluate(float(t))
        q = self.measure(t, x.tolist())[0]
        return self.ctrl.terminal.guard(q[0] - r[0], q[1] - r[1], state)

    def heading(self, t, x) -> float:
        """The measured heading (what a terminal hold freezes)."""
        return self.measure(t, list(x))[0][2]


def simulate(plant: ReducedPlant | ConstrainedPlant | SymbolicPlant, controller: GeometricController,
             reference: Any, x0: Any, t_final: float, *, dt_out: float = 0.01,
             t_eval: np.ndarray | None = None, integrator: ScipyIntegrator | None = None,
             divergence_bound: float = 1e6, raise_on_failure: bool = False,
             max_samples: int = MAX_SAMPLES, progress: bool = False,
             meta: dict[str, Any] | None = None) -> SimResult:
    """Simulate one closed loop from ``t = 0`` to ``t_final``.

    Parameters
    ----------
    plant : ReducedPlant or ConstrainedPlant
        The vehicle (its own parameters).
    controller : GeometricController
        Gains, the controller's model, the terminal policy.
    reference : Reference or callable
        ``t -> (y, y', y'', y''')``.
    x0 : array_like
        ``(q1, q2, q3, v1, v2)``; the constrained plant also accepts ``(q, eta)``.
    t_final, dt_out : float
        Horizon and output spacing; or give ``t_eval`` (increasing, from 0).
    integrator : ScipyIntegrator or IdasIntegrator
        Method and tolerances (default DOP853, rtol 1e-9, atol 1e-12; for a DAE
        plant, IDAS at rtol 1e-8, atol 1e-10).
    divergence_bound : float
        A state with ``max |x_i|`` above this ends the run as ``DIVERGED``.
    raise_on_failure : bool
        Raise :class:`~nhtrack.errors.SimulationError` instead of returning a
        result with a failure status.
    max_samples : int
        Refuse (:class:`~nhtrack.errors.ParameterError`, before any work) a
        grid of more output samples than this (default :data:`MAX_SAMPLES`).
    progress : bool
        Show a progress bar over simulated time on stderr once the run has
        taken more than 2 s.

    Returns
    -------
    SimResult
        Every sample is finite. A run that stops early (diverged, law
        undefined, step budget, a reference that fails) keeps the samples
        before the stop and says why in ``status``, ``message`` and ``t_stop``.

    Raises
    ------
    SimulationInterrupted
        On Ctrl-C; it carries the samples computed so far as ``.result``.

    Examples
    --------
    >>> from nhtrack import *
    >>> res = simulate(ReducedPlant(), GeometricController(), CircleReference(),
    ...                [0, 0, 0, 0, 0], 20.0, dt_out=0.1)
    >>> res.status.name, bool(res.e1_norm[-1] < 1e-6)
    ('OK', True)
    """
    if integrator is None and not getattr(plant, "is_dae", False):
        integrator = ScipyIntegrator()
    ref = as_reference(reference)
    if controller.terminal.requires_constant_reference and not ref.is_constant:
        raise ParameterError(f"terminal policy {type(controller.terminal).__name__} needs a constant "
                             "reference (a point); use NoTerminal for moving references")
    grid = output_grid(t_final, dt_out, max_samples=max_samples) if t_eval is None else _check_grid(t_eval)
    if getattr(plant, "is_dae", False):
        from .dae import simulate_dae
        return simulate_dae(plant, controller, ref, x0, grid, integrator=integrator,
                            divergence_bound=divergence_bound, raise_on_failure=raise_on_failure, meta=meta)
    if not isinstance(integrator, ScipyIntegrator):
        raise ParameterError(f"plant {plant.name!r} is an ODE: pass a ScipyIntegrator "
                             f"(got {type(integrator).__name__})")
    run = _Run(plant, controller, ref, grid, plant.initial_state(x0))
    from tqdm.auto import tqdm
    bar = tqdm(total=float(grid[-1]), unit="s", desc="simulate", delay=PROGRESS_DELAY, disable=not progress,
               bar_format="{l_bar}{bar}| t = {n:.3g} / {total:.3g} s [{elapsed}<{remaining}]")
    try:
        status, message, t_stop = run.integrate(integrator, divergence_bound, bar)
    except KeyboardInterrupt:
        partial = run.finish(Status.FAILED, f"interrupted at t={run.t:.6g}", run.t, False, meta)
        raise SimulationInterrupted(partial) from None
    finally:
        bar.close()
    return run.finish(status, message, t_stop, raise_on_failure, meta)


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`simulate`; ``result`` holds the samples computed before it."""

    def __init__(self, result: SimResult) -> None:
        super().__init__(f"simulation interrupted at t={result.t_stop:.6g}")
        self.result = result


class _Run:
    """One SciPy run as it advances: the samples written so far, the events, the steps."""

    def __init__(self, plant, controller: GeometricController, ref: Reference, grid: np.ndarray,
                 x: np.ndarray) -> None:
        self.loop = _Loop(plant, controller, ref)
        self.plant, self.ctrl, self.ref, self.grid, self.x0 = plant, controller, ref, grid, x
        self.X = np.empty((grid.size, x.size))
        self.modes = np.zeros(grid.size, dtype=np.int64)
        self.holds = np.zeros(grid.size)
        self.X[0], self.k, self.t = x, 1, float(grid[0])
        self.events: list[tuple[float, int]] = []
        self.n_steps = 0

    def finish(self, status: Status, message: str, t_stop: float, raise_on_failure: bool, meta) -> SimResult:
        k = self.k
        return _finish(self.grid[:k], self.X[:k], self.modes[:k], self.holds[:k], self.plant, self.ctrl,
                       self.ref, status, message, t_stop, self.events, self.n_steps, self.loop,
                       raise_on_failure, meta)

    def integrate(self, integrator: ScipyIntegrator, divergence_bound: float, bar) -> tuple[Status, str, float]:
        """Step to the end of the grid; returns ``(status, message, t_stop)``."""
        try:
            return self._integrate(integrator, divergence_bound, bar)
        except InvalidReferenceError as exc:       # a user reference failed: keep what was computed
            return Status.FAILED, str(exc), self.t

    def _integrate(self, integrator: ScipyIntegrator, divergence_bound: float, bar) -> tuple[Status, str, float]:
        loop, grid, x, t = self.loop, self.grid, self.x0, self.t
        if loop.guard(t, x, loop.state) <= 0:       # starts inside the terminal set
            loop.state = self.ctrl.terminal.on_event(loop.heading(t, x), loop.state)
            self.events.append((t, loop.state.mode))
        self.modes[0], self.holds[0] = loop.state
        try:
            solver = integrator.solver(loop, t, x, float(grid[-1]))
        except (ZeroDivisionError, FloatingPointError, OverflowError) as exc:
            self.k = 0
            return Status.SINGULAR, _start_failure(self.ref, x, exc), t
        g_old = loop.guard(t, x, loop.state)
        while self.k < grid.size:
            t_old = self.t = solver.t
            try:
                step_msg = solver.step()
            except (ZeroDivisionError, FloatingPointError, OverflowError) as exc:
                return (Status.SINGULAR, f"control law undefined near t={t_old:.6g} (|w| = 0): "
                        f"{type(exc).__name__}", t_old)
            self.n_steps += 1
            if solver.status == "failed":
                return Status.FAILED, f"integrator failed at t={t_old:.6g}: {step_msg}", t_old
            y_new = solver.y
            if not np.all(np.isfinite(y_new)) or np.max(np.abs(y_new)) > divergence_bound:
                return Status.DIVERGED, f"state diverged at t={solver.t:.6g} (bound {divergence_bound:g})", solver.t
            bar.update(solver.t - bar.n)
            dense = solver.dense_output()
            g_new = loop.guard(solver.t, y_new, loop.state)
            if g_old > 0 >= g_new:                   # terminal event inside this step
                te = optimize.brentq(lambda s: loop.guard(s, dense(s), loop.state), t_old, solver.t,
                                     xtol=1e-13, rtol=4 * np.finfo(float).eps)
                self.k = _fill(grid, self.k, te, dense, self.X, self.modes, self.holds, loop.state)
                xe = dense(te)
                loop.state = self.ctrl.terminal.on_event(loop.heading(te, xe), loop.state)
                self.events.append((te, loop.state.mode))
                solver = integrator.solver(loop, te, xe, float(grid[-1]))
                g_old = loop.guard(te, xe, loop.state)
                continue
            g_old = g_new
            self.k = _fill(grid, self.k, solver.t, dense, self.X, self.modes, self.holds, loop.state)
            self.t = solver.t
            if solver.status == "finished":
                break
            if self.n_steps >= integrator.max_steps:
                return (Status.MAX_STEPS, f"step budget {integrator.max_steps} exhausted at t={solver.t:.6g}; "
                        "raise max_steps (CLI --max-steps) or loosen the tolerances", solver.t)
        return Status.OK, "", float(grid[-1])


def _start_failure(ref: Reference, x: np.ndarray, exc: BaseException) -> str:
    """Why the law cannot be evaluated at the start, with the fix when it is the known case."""
    if ref.is_constant:
        y = ref.evaluate(0.0)
        if x[0] == y[0] and x[1] == y[1]:
            return ("the law as printed is undefined at the start: the vehicle starts on the target of a "
                    "constant reference, where w = 0 and the heading reference angle(w) has no value; "
                    "use a terminal policy (TerminalHold, CLI --terminal hold)")
    return (f"control law undefined at t=0 ({type(exc).__name__}): w = y_r' - K1 e1 vanishes at the start, "
            "so the heading reference angle(w) has no value; start elsewhere")


def _check_grid(t_eval) -> np.ndarray:
    g = np.asarray(t_eval, dtype=float).ravel()
    if g.size < 2 or not np.all(np.isfinite(g)) or np.any(np.diff(g) <= 0) or g[0] != 0.0:
        raise ParameterError("t_eval must be finite, strictly increasing, start at 0 and have >= 2 points")
    return g


def _fill(grid, k, t_hi, dense, X, modes, holds, state) -> int:
    """Write dense-output samples for grid points in ``(.., t_hi]``; return next index."""
    j = int(np.searchsorted(grid, t_hi, side="right"))
    if j > k:
        X[k:j] = dense(grid[k:j]).T
        modes[k:j], holds[k:j] = state
    return max(j, k)


def _finish(t, X, modes, holds, plant, controller, ref, status, message, t_stop, events, n_steps,
            loop, raise_on_failure, meta, lam=None) -> SimResult:
    """Evaluate the controller's series on the stored states and build the result.

    ``lam`` overrides the reaction force (the DAE path passes the solver's
    algebraic variable instead of the eliminated formula). A sample where the
    law or the reference cannot be evaluated, or gives a non-finite value,
    ends the result there (:meth:`SimResult.finite`): results never hold NaN.
    """
    n = t.size
    q, v, eta2 = plant.split(X)
    measure = getattr(plant, "measure", None)
    applied = np.empty((n, 2)) if hasattr(plant, "applied") else None
    cols = {k: np.empty((n, 2)) for k in ("e1", "uhat", "ubar", "u")}
    sc = {k: np.empty(n) for k in ("lam", "v1r", "q3r", "theta", "theta_dot", "V", "W", "w_norm")}
    for i in range(n):
        try:
            r = ref.evaluate(float(t[i]))
            qm, vm, em = (q[i].tolist(), v[i].tolist(), float(eta2[i])) if measure is None else \
                measure(t[i], X[i].tolist())
            out = controller.evaluate(t[i], qm, vm, em, r, ControllerState(int(modes[i]), float(holds[i])))
        except (ZeroDivisionError, OverflowError, InvalidReferenceError) as exc:
            if status == Status.OK or t[i] < t_stop:
                status, t_stop, message = _sample_failure(exc, float(t[i]))
            n = i
            break
        for key in cols:
            cols[key][i] = getattr(out, key)
        cols["e1"][i] = (q[i, 0] - r[0], q[i, 1] - r[1])     # the true error (the law may see noise)
        if applied is not None:
            applied[i] = plant.applied(X[i], out.ubar)
        for key in ("v1r", "q3r", "theta", "theta_dot", "V", "W", "w_norm"):
            sc[key][i] = getattr(out, key)
        sc["lam"][i] = plant.reaction(X[i], out.ubar) if lam is None else 0.0
    if lam is not None:
        sc["lam"] = np.asarray(lam, dtype=float)[:t.size].copy()
    ce = np.array(plant.constraint_error(X), dtype=float)
    keep = slice(0, n)
    res = SimResult.finite(
        t=t[keep].copy(), q=q[keep].copy(), v=v[keep].copy(), eta2=np.array(eta2, dtype=float)[keep].copy(),
        **{k: a[keep] for k, a in cols.items()}, **{k: a[keep] for k, a in sc.items()},
        mode=modes[keep].copy(), constraint_error=ce[keep],
        ubar_applied=None if applied is None else applied[keep], status=status, message=message,
        t_stop=t_stop, events=[e for e in events if e[0] <= t_stop], n_steps=n_steps,
        n_rhs=getattr(loop, "n_rhs", 0), meta=dict(meta or {}, plant=plant.name))
    if res.status != Status.OK and raise_on_failure:
        raise SimulationError(f"{res.status.name}: {res.message}")
    return res


def _sample_failure(exc: BaseException, t: float) -> tuple[Status, float, str]:
    """Status, time and message of a sample whose outputs cannot be evaluated."""
    if isinstance(exc, InvalidReferenceError):
        return Status.FAILED, t, str(exc)
    return Status.SINGULAR, t, f"control law undefined at t={t:.6g} (|w| = 0): {type(exc).__name__}"
