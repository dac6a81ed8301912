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
from ..errors import ParameterError, SimulationError
from .plants import ConstrainedPlant, ReducedPlant, SymbolicPlant
from .result import SimResult, Status

__all__ = ["simulate", "ScipyIntegrator", "output_grid"]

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
        Step budget; a run that exhausts it ends with ``Status.MAX_STEPS``.
    """

    method: str = "DOP853"
    rtol: float = 1e-9
    atol: float = 1e-12
    max_step: float = math.inf
    max_steps: int = 2_000_000

    def __post_init__(self) -> None:
        if self.method not in _SOLVERS:
            raise ParameterError(f"ScipyIntegrator.method {self.method!r} is unknown; "
                                 f"choose one of {', '.join(_SOLVERS)}")
        for name in ("rtol", "atol", "max_step"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0) or math.isnan(v):
                raise ParameterError(f"ScipyIntegrator.{name} must be > 0 (got {v!r})")
        if self.rtol < 1e-14:
            raise ParameterError(f"ScipyIntegrator.rtol must be >= 1e-14 (got {self.rtol}); "
                                 "tighter tolerances are below double precision")
        if int(self.max_steps) < 1:
            raise ParameterError(f"ScipyIntegrator.max_steps must be >= 1 (got {self.max_steps})")

    def solver(self, fun, t0: float, x0: np.ndarray, t_bound: float):
        return _SOLVERS[self.method](fun, t0, x0, t_bound, rtol=self.rtol, atol=self.atol,
                                     max_step=self.max_step)


def output_grid(t_final: float, dt_out: float, t0: float = 0.0) -> np.ndarray:
    """Uniform grid ``t0, t0 + dt, ..., t_final`` (t_final always included)."""
    if not (math.isfinite(t_final) and t_final > t0):
        raise ParameterError(f"t_final must be finite and > {t0} (got {t_final})")
    if not (math.isfinite(dt_out) and dt_out > 0):
        raise ParameterError(f"dt_out must be positive and finite (got {dt_out})")
    n = int(math.floor((t_final - t0) / dt_out + 1e-9))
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
    grid = output_grid(t_final, dt_out) if t_eval is None else _check_grid(t_eval)
    if getattr(plant, "is_dae", False):
        from .dae import simulate_dae
        return simulate_dae(plant, controller, ref, x0, grid, integrator=integrator,
                            divergence_bound=divergence_bound, raise_on_failure=raise_on_failure, meta=meta)
    if not isinstance(integrator, ScipyIntegrator):
        raise ParameterError(f"plant {plant.name!r} is an ODE: pass a ScipyIntegrator "
                             f"(got {type(integrator).__name__})")
    x = plant.initial_state(x0)
    loop = _Loop(plant, controller, ref)
    X = np.empty((grid.size, x.size))
    modes = np.zeros(grid.size, dtype=np.int64)
    holds = np.zeros(grid.size)
    X[0], k = x, 1
    t = float(grid[0])
    status, message, t_stop, events, n_steps = Status.OK, "", float(grid[-1]), [], 0

    if loop.guard(t, x, loop.state) <= 0:       # starts inside the terminal set
        loop.state = controller.terminal.on_event(loop.heading(t, x), loop.state)
        events.append((t, loop.state.mode))
    modes[0], holds[0] = loop.state
    try:
        solver = integrator.solver(loop, t, x, float(grid[-1]))
    except (ZeroDivisionError, FloatingPointError, OverflowError) as exc:
        return _finish(grid[:1], X[:1], modes[:1], holds[:1], plant, controller, ref,
                       Status.SINGULAR, f"law undefined at t={t:.6g}: {exc}", t, events, 0, loop,
                       raise_on_failure, meta)
    g_old = loop.guard(t, x, loop.state)
    while k < grid.size:
        t_old = solver.t
        try:
            step_msg = solver.step()
        except (ZeroDivisionError, FloatingPointError, OverflowError) as exc:
            status, t_stop = Status.SINGULAR, t_old
            message = f"control law undefined near t={t_old:.6g} (|w| = 0): {type(exc).__name__}"
            break
        n_steps += 1
        if solver.status == "failed":
            status, t_stop, message = Status.FAILED, t_old, f"integrator failed at t={t_old:.6g}: {step_msg}"
            break
        y_new = solver.y
        if not np.all(np.isfinite(y_new)) or np.max(np.abs(y_new)) > divergence_bound:
            status, t_stop = Status.DIVERGED, solver.t
            message = f"state diverged at t={solver.t:.6g} (bound {divergence_bound:g})"
            break
        dense = solver.dense_output()
        g_new = loop.guard(solver.t, y_new, loop.state)
        if g_old > 0 >= g_new:                   # terminal event inside this step
            te = optimize.brentq(lambda s: loop.guard(s, dense(s), loop.state), t_old, solver.t,
                                 xtol=1e-13, rtol=4 * np.finfo(float).eps)
            k = _fill(grid, k, te, dense, X, modes, holds, loop.state)
            xe = dense(te)
            loop.state = controller.terminal.on_event(loop.heading(te, xe), loop.state)
            events.append((te, loop.state.mode))
            solver = integrator.solver(loop, te, xe, float(grid[-1]))
            g_old = loop.guard(te, xe, loop.state)
            continue
        g_old = g_new
        k = _fill(grid, k, solver.t, dense, X, modes, holds, loop.state)
        if solver.status == "finished":
            break
        if n_steps >= integrator.max_steps:
            status, t_stop = Status.MAX_STEPS, solver.t
            message = f"step budget {integrator.max_steps} exhausted at t={solver.t:.6g}"
            break
    return _finish(grid[:k], X[:k], modes[:k], holds[:k], plant, controller, ref, status, message,
                   t_stop, events, n_steps, loop, raise_on_failure, meta)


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
    algebraic variable instead of the eliminated formula).
    """
    if status != Status.OK and raise_on_failure:
        raise SimulationError(f"{status.name}: {message}")
    n = t.size
    q, v, eta2 = plant.split(X)
    measure = getattr(plant, "measure", None)
    applied = np.empty((n, 2)) if hasattr(plant, "applied") else None
    cols = {k: np.empty((n, 2)) for k in ("e1", "uhat", "ubar", "u")}
    sc = {k: np.empty(n) for k in ("lam", "v1r", "q3r", "theta", "theta_dot", "V", "W", "w_norm")}
    for i in range(n):
        qm, vm, em = (q[i].tolist(), v[i].tolist(), float(eta2[i])) if measure is None else \
            measure(t[i], X[i].tolist())
        try:
            out = controller.evaluate(t[i], qm, vm, em, ref.evaluate(float(t[i])),
                                      ControllerState(int(modes[i]), float(holds[i])))
        except ZeroDivisionError:   # |w| = 0 exactly: the law is undefined here (status SINGULAR)
            for key in cols:
                cols[key][i] = np.nan
            for key in sc:
                sc[key][i] = np.nan
            r = ref.evaluate(float(t[i]))
            cols["e1"][i] = (q[i, 0] - r[0], q[i, 1] - r[1])
            continue
        for key in cols:
            cols[key][i] = getattr(out, key)
        if measure is not None:                 # the law saw the measurement; report the true error
            r = ref.evaluate(float(t[i]))
            cols["e1"][i] = (q[i, 0] - r[0], q[i, 1] - r[1])
        if applied is not None:
            applied[i] = plant.applied(X[i], out.ubar)
        for key in ("v1r", "q3r", "theta", "theta_dot", "V", "W", "w_norm"):
            sc[key][i] = getattr(out, key)
        sc["lam"][i] = plant.reaction(X[i], out.ubar) if lam is None else np.nan
    if lam is not None:
        sc["lam"] = np.asarray(lam, dtype=float)[:n].copy()
    return SimResult(t=t.copy(), q=q.copy(), v=v.copy(), eta2=np.array(eta2, dtype=float).copy(),
                     **cols, **sc, mode=modes.copy(), constraint_error=np.array(plant.constraint_error(X), dtype=float),
                     ubar_applied=applied, status=status, message=message,
                     t_stop=t_stop, events=events, n_steps=n_steps, n_rhs=getattr(loop, "n_rhs", 0),
                     meta=dict(meta or {}, plant=plant.name))
