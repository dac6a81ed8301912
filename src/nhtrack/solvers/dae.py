"""The DAE path: integrate (6) with lambda as an algebraic unknown, by SUNDIALS IDAS via CasADi.

The velocity constraint ``A(q) q' = 0`` has index 2 for IDAS. It is
differentiated once (docs/paper-notes.md §12), giving the index-1 system

    x' = f_x(t, x, lambda, u(t, x)),   0 = d/dt(A q') = g(x, lambda, u)

whose algebraic equation is solvable for lambda. The original constraint is
then an invariant, and its drift ``max |A q'|`` is reported.

Nothing is written twice for CasADi: the plant, the controller and the
reference are the loop's own hot functions
(:meth:`nhtrack.loop.compose.ClosedLoop.rebound`), evaluated on CasADi symbols
by :func:`nhtrack.backend.rebind`.

CasADi is the optional extra ``nhtrack[dae]``.
"""
from __future__ import annotations

import contextlib
import io
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy import optimize

from ..backend import require_casadi
from ..errors import ParameterError, SimulationError
from ..loop.options import PlantOptions
from ..results import SimResult, status_message
from ..validate import is_real
from ..status import RESOLUTION, Status

__all__ = ["IdasIntegrator", "run_dae"]


@dataclass(frozen=True)
class IdasIntegrator:
    """IDAS settings.

    Parameters
    ----------
    rtol, atol : float
        Tolerances (default 1e-8, 1e-10).
    max_num_steps : int
        Per call (one chunk); a run that needs more stops with status ``MAX_STEPS``.
    chunk : float
        Seconds of output per IDAS call; after a failure the chunk is run again one output interval at
        a time, so the samples before the failure are kept and ``t_stop`` is the last one reached.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    max_num_steps: int = 200_000
    chunk: float = 2.0

    def __post_init__(self) -> None:
        for k in ("rtol", "atol", "chunk"):
            v = getattr(self, k)
            if not (is_real(v) and math.isfinite(v) and v > 0):
                raise ParameterError(f"IdasIntegrator.{k} must be > 0 (got {v!r})")

    solves_dae: ClassVar[bool] = True
    #: the constant of the resolution stop (:data:`nhtrack.status.RESOLUTION`)
    resolution: ClassVar[float] = RESOLUTION["implicit"]

    def integrate(self, loop, x0, grid: np.ndarray, *, divergence_bound: float = 1e6, progress: bool = False,
                  meta: dict[str, Any] | None = None) -> SimResult:
        """One run by IDAS (the :class:`~nhtrack.protocols.Integrator` of :func:`nhtrack.simulate`)."""
        return run_dae(loop, x0, grid, self, divergence_bound=divergence_bound, meta=meta)

    def options(self) -> dict[str, Any]:
        return {"reltol": self.rtol, "abstol": self.atol, "max_num_steps": int(self.max_num_steps),
                "calc_ic": True, "disable_internal_warnings": True}


class _Builder:
    """CasADi integrators of the closed loop, one per terminal mode (the rest of the discrete state, the
    geometric law's held heading, is a parameter)."""

    def __init__(self, loop, integ: IdasIntegrator):
        ca = self.ca = require_casadi()
        plant, a = loop.plant, loop.args
        s = loop.sizes
        self.x, self.z = ca.SX.sym("x", loop.n_state), ca.SX.sym("z", plant.n_alg)
        self.t, self.cs_rest = ca.SX.sym("t"), ca.SX.sym("cs", max(loop.n_discrete - 1, 0))
        fns = loop.rebound("casadi")
        xs = [self.x[i] for i in range(loop.n_state)]
        r = fns["reference_eval"](self.t, a.reference)
        m = fns["plant_measure"](xs, a.plant)
        self.dae = {}
        for mode in (0.0, 1.0):
            u, dxc, _diag = fns["controller_law"](self.t, m, r, xs[s["NP"]:s["NP"] + s["NC"]], (mode, *ca.vertsplit(self.cs_rest)),
                                                  a.controller)
            ode, alg = plant.casadi_dae(ca, xs[:s["NP"]], self.z, u, a.plant)
            cx, cy = fns["loop_current"](self.t, xs, a)              # a current moves the inertial position
            ode = [ode[0] + cx, ode[1] + cy, *ode[2:]]
            self.dae[mode] = {"x": self.x, "z": self.z, "p": self.cs_rest, "t": self.t,
                              "ode": ca.vertcat(*ode, *dxc), "alg": alg}
        self.opts = integ.options()

    def run(self, cs: tuple[float, ...], t0: float, tout: np.ndarray, x0, z0):
        """IDAS from ``t0`` over the output times ``tout``; what SUNDIALS and CasADi print goes to
        :attr:`said` (a failure's message quotes it), not to the user's terminal."""
        mode, rest = (cs[0], list(cs[1:])) if cs else (0.0, [])
        said = io.StringIO()
        try:
            with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
                F = self.ca.integrator("F", "idas", self.dae[float(mode)], float(t0), [float(s) for s in tout],
                                       self.opts)
                r = F(x0=x0, z0=z0, p=rest)
        finally:
            self.said = said.getvalue()
        return np.array(r["xf"]).T, np.array(r["zf"]).T


def run_dae(loop, x0, grid: np.ndarray, integ: IdasIntegrator | None = None, *, divergence_bound: float = 1e6,
            meta: dict[str, Any] | None = None) -> SimResult:
    """Closed loop on a DAE plant (see :func:`nhtrack.simulate`, which calls this)."""
    from .scipy_ivp import _Run, _start_failure
    integ = integ or IdasIntegrator()
    if loop.options.replace(current=(0.0, 0.0)) != PlantOptions():
        raise ParameterError("plant options (limits, lag, noise) need an ODE plant, not the DAE plant (a current "
                             "it takes)")
    if not getattr(loop.options.current_field, "rebinds", True):
        raise ParameterError(f"the DAE path traces the current on CasADi symbols and cannot trace "
                             f"{type(loop.options.current_field).__name__} {loop.options.current_field.name!r}; give "
                             "it as formulas (ExpressionCurrent) or use ConstrainedPlant on the SciPy path or the engine")
    if not loop.controller.compilable:
        raise ParameterError(f"the DAE path cannot run controller {loop.controller.name!r} (it calls Python "
                             "objects); use ConstrainedPlant on the SciPy path")
    if not loop.reference.compilable:
        raise ParameterError(f"the DAE path needs a closed-form reference (a family, an ExpressionReference, a "
                             f"SplineReference or a NumbaReference); {loop.reference.name!r} is a Python callable, "
                             "which CasADi cannot trace: give it as formulas (ExpressionReference, --reference-expr), "
                             "or a callable that gives y through nhtrack.differentiate(func) (--differentiate)")
    run = _Run(loop, grid, loop.initial_state(x0))
    x = run.y0
    if run.guard(grid[0], x) <= 0:
        run.jump(float(grid[0]), x)
    try:
        z = _z0(run, x)
    except ZeroDivisionError as exc:
        raise SimulationError(_start_failure(loop, x, exc)) from None
    b = _Builder(loop, integ)
    Z = np.empty((grid.size, loop.plant.n_alg))
    run.CS[0], Z[0] = run.cs, z
    status, message, t_stop = Status.OK, "", float(grid[-1])
    k, t = 1, float(grid[0])
    sample_by_sample = -1.0                # up to this time, after a failed chunk: keep what IDAS reaches
    while k < grid.size:
        j = int(min(grid.size, np.searchsorted(grid, t + integ.chunk, side="right")))
        j = k + 1 if t < sample_by_sample else max(j, k + 1)
        try:
            Xc, Zc = b.run(run.cs, t, grid[k:j], x, z)
        except RuntimeError as exc:
            if j > k + 1:                  # the chunk again, one output interval at a time
                sample_by_sample = float(grid[j - 1])
                continue
            reason = _idas_reason(exc)
            status, t_stop = (Status.MAX_STEPS if reason == "IDA_TOO_MUCH_WORK" else Status.FAILED), t
            said = " ".join(b.said.split())[:200]
            message = f"IDAS failed in [{t:.6g}, {grid[j - 1]:.6g}]: {reason}" + (f" ({said})" if said else "")
            break
        bad = ~np.all(np.isfinite(Xc), axis=1) | (np.max(np.abs(Xc), axis=1) > divergence_bound)
        if bad.any():
            i = int(np.argmax(bad))
            run.X[k:k + i], Z[k:k + i], run.CS[k:k + i] = Xc[:i], Zc[:i], run.cs
            k += i
            status, t_stop = Status.DIVERGED, float(grid[k])
            message = f"state diverged at t={grid[k]:.6g} (bound {divergence_bound:g})"
            break
        g = np.array([run.guard(grid[k + i], Xc[i]) for i in range(len(Xc))])
        g_prev = np.r_[run.guard(t, x), g[:-1]]
        hit = np.flatnonzero((g_prev > 0) & (g <= 0))
        if hit.size:                                   # terminal event between two samples
            i = int(hit[0])
            ta = t if i == 0 else float(grid[k + i - 1])
            xa, za = (x, z) if i == 0 else (Xc[i - 1], Zc[i - 1])
            run.X[k:k + i], Z[k:k + i], run.CS[k:k + i] = Xc[:i], Zc[:i], run.cs
            k += i
            te, xe, ze = _locate(b, run, ta, xa, za, float(grid[k]))
            run.jump(te, xe)
            t, x, z = te, xe, ze
            continue
        done = next((i for i in range(len(Xc)) if run.resolved(grid[k + i], Xc[i], integ)), None)
        if done is not None:                           # a point's target reached to the solver's resolution
            run.X[k:k + done + 1], Z[k:k + done + 1], run.CS[k:k + done + 1] = Xc[:done + 1], Zc[:done + 1], run.cs
            k += done + 1
            status, t_stop = Status.REACHED, float(grid[k - 1])
            message = status_message(status, t_stop)
            break
        run.X[k:j], Z[k:j], run.CS[k:j] = Xc, Zc, run.cs
        k, t, x, z = j, float(grid[j - 1]), Xc[-1], Zc[-1]
    run.k = k
    res = run.finish(status, message, t_stop, meta)
    n = res.t.size
    res.signals["lam"] = Z[:n, 0].copy()                 # the solver's algebraic variable, not the formula
    res.meta["lam_all"] = Z[:n].copy()
    return res


def _idas_reason(exc: Exception) -> str:
    """The SUNDIALS flag in a CasADi error, e.g. IDA_TOO_MUCH_WORK, else the last clause."""
    text = " ".join(str(exc).split())
    for flag in ("IDA_TOO_MUCH_WORK", "IDA_ERR_FAIL", "IDA_CONV_FAIL", "IDA_TOO_MUCH_ACC", "IDA_LSETUP_FAIL",
                 "IDA_LSOLVE_FAIL", "IDA_RES_FAIL", "IDA_CONSTR_FAIL"):
        if flag in text:
            return flag
    return text.rsplit(":", 1)[-1].strip()[:160]


def _z0(run, x) -> np.ndarray:
    """A consistent algebraic start: the reaction force of the eliminated model under the law at t=0."""
    loop = run.loop
    a = loop.args
    s = loop.sizes
    xs = list(x)
    m = loop.plant.hot_measure(xs, a.plant)
    u, _dxc, _diag = loop.controller.hot_law(0.0, m, loop.reference.hot_eval(0.0, a.reference),
                                             xs[s["NP"]:s["NP"] + s["NC"]], run.cs, a.controller)
    return np.asarray(loop.plant.initial_algebraic(xs, u, a.plant), dtype=float)


def _locate(b: _Builder, run, ta, xa, za, tb):
    """Root of the terminal guard in ``(ta, tb]`` by Brent's method on short IDAS runs."""
    def state_at(s):
        if s <= ta:
            return xa, za
        Xs, Zs = b.run(run.cs, ta, np.array([s]), xa, za)
        return Xs[0], Zs[0]

    te = optimize.brentq(lambda s: run.guard(s, state_at(s)[0]), ta, tb, xtol=1e-12)
    xe, ze = state_at(te)
    return te, xe, ze
