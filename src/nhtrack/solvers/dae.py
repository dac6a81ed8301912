"""The DAE path: integrate (6) with lambda as an algebraic unknown, by SUNDIALS IDAS via CasADi.

The velocity constraint ``A(q) q' = 0`` has index 2 for IDAS. It is
differentiated once (NOTES 12), giving the index-1 system

    x' = f_x(t, x, lambda, u(t, x)),   0 = d/dt(A q') = g(x, lambda, u)

whose algebraic equation is solvable for lambda. The original constraint is
then an invariant, and its drift ``max |A q'|`` is reported.

Nothing is written twice for CasADi: the plant, the controller and the
reference are the hot functions of :mod:`nhtrack.model.auv`,
:mod:`nhtrack.control.geometric` and :mod:`nhtrack.control.references` (or the
generated module of a symbolic system), evaluated on CasADi symbols by
:func:`nhtrack.backend.rebind`.

CasADi is the optional extra ``nhtrack[dae]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy import optimize

from ..backend import rebind
from ..control.geometric import MODE_HOLD, MODE_TRACK, ControllerState, GeometricController
from ..control.references import Reference
from ..errors import ParameterError, SimulationError
from ..model.auv import dae_residual, dae_rhs
from .plants import ConstrainedPlant, SymbolicConstrainedPlant
from .result import SimResult, Status

__all__ = ["IdasIntegrator", "DAEPlant", "SymbolicDAEPlant", "simulate_dae", "require_casadi"]


def require_casadi():
    """Import CasADi or fail with the install hint."""
    try:
        import casadi
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise ParameterError("the DAE path needs CasADi: pip install 'nhtrack[dae]'") from None
    return casadi


@dataclass(frozen=True)
class IdasIntegrator:
    """IDAS settings.

    Parameters
    ----------
    rtol, atol : float
        Tolerances (default 1e-8, 1e-10).
    max_num_steps : int
        Per call (one chunk).
    chunk : float
        Seconds of output per IDAS call; a failure is located to its chunk.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    max_num_steps: int = 200_000
    chunk: float = 2.0

    def __post_init__(self) -> None:
        for k in ("rtol", "atol", "chunk"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"IdasIntegrator.{k} must be > 0 (got {v!r})")

    def options(self) -> dict[str, Any]:
        return {"reltol": self.rtol, "abstol": self.atol, "max_num_steps": int(self.max_num_steps),
                "calc_ic": True, "disable_internal_warnings": True}


@dataclass(frozen=True)
class DAEPlant(ConstrainedPlant):
    """The AUV DAE (6): state ``(q, eta)``, algebraic ``lambda``, index reduced once.

    ``baumgarte`` gamma turns the algebraic equation into ``eta2' + gamma eta2 = 0``.
    """

    name: ClassVar[str] = "dae"
    is_dae: ClassVar[bool] = True
    n_alg: ClassVar[int] = 1

    def casadi_dae(self, ca, x, z, ubar):
        """ODE and algebraic residual on CasADi symbols."""
        p = self.p  # type: ignore[attr-defined]
        ode = rebind(dae_rhs, "casadi")(x[2], x[3], x[4], x[5], z[0], ubar[0], ubar[1], p)
        alg = rebind(dae_residual, "casadi")(x[3], x[4], x[5], z[0], ubar[1], p)
        return ca.vertcat(*ode), alg + self.baumgarte * x[4]        # eta2' + gamma eta2 = 0

    def qv_symbolic(self, x):
        return (x[0], x[1], x[2]), (x[3], x[5]), x[4]

    def reaction_vector(self, x, ubar):
        return [self.reaction(x, ubar)]


@dataclass(frozen=True)
class SymbolicDAEPlant(SymbolicConstrainedPlant):
    """A symbolic system's DAE (1): state ``(q, q')``, algebraic ``lambda`` (p of them).

    The algebraic equation is ``A q'' + A' q' + gamma A q' = 0`` (``baumgarte`` gamma).
    """

    name: ClassVar[str] = "symbolic-dae"
    is_dae: ClassVar[bool] = True

    @property
    def n_alg(self) -> int:
        return self.model.n - self.model.k

    def casadi_dae(self, ca, x, z, ubar):
        n, p = self.model.n, self.p  # type: ignore[attr-defined]
        q, qd = [x[i] for i in range(n)], [x[n + i] for i in range(n)]
        lam = [z[i] for i in range(self.n_alg)]
        qdd = rebind(self.model.module.accel, "casadi")(q, qd, lam, list(ubar), p)
        alg = rebind(self.model.module.constraint_acc, "casadi")(q, qd, qdd, p)
        if self.baumgarte:     # (A q')' + gamma A q' = 0
            cv = rebind(self.model.module.constraint, "casadi")(q, qd, p)
            alg = [a + self.baumgarte * c for a, c in zip(alg, cv)]
        return ca.vertcat(*qd, *qdd), ca.vertcat(*alg)

    def qv_symbolic(self, x):
        n, p = self.model.n, self.p  # type: ignore[attr-defined]
        q, qd = [x[i] for i in range(n)], [x[n + i] for i in range(n)]
        v = rebind(self.model.module.v_of_qd, "casadi")(q, qd, p)
        return q, v, 0.0


def _closed_form(ref: Reference):
    hot = getattr(ref, "hot", None)
    if hot is None:
        raise ParameterError("the DAE path needs a closed-form reference (PointReference, CircleReference, "
                             "LemniscateReference); a Python callable cannot be traced by CasADi")
    return hot, tuple(float(x) for x in ref.params)  # type: ignore[attr-defined]


class _Builder:
    """CasADi integrators of the closed loop, one per controller mode, cached per time grid."""

    def __init__(self, plant, controller: GeometricController, ref: Reference, integ: IdasIntegrator):
        ca = self.ca = require_casadi()
        n = plant.n_state
        self.x, self.z = ca.SX.sym("x", n), ca.SX.sym("z", plant.n_alg)
        self.t, self.q3h = ca.SX.sym("t"), ca.SX.sym("q3h")
        hot, prm = _closed_form(ref)
        refv = rebind(hot, "casadi")(prm, self.t)
        q, v, eta2 = plant.qv_symbolic(self.x)
        self.dae = {}
        for mode in (MODE_TRACK, MODE_HOLD):
            ub = controller.ubar_symbolic(q, v, eta2, refv, mode, self.q3h)
            ode, alg = plant.casadi_dae(ca, self.x, self.z, ub)
            self.dae[mode] = {"x": self.x, "z": self.z, "p": self.q3h, "t": self.t, "ode": ode, "alg": alg}
        self.opts = integ.options()

    def run(self, mode: int, q3h: float, t0: float, tout: np.ndarray, x0, z0):
        F = self.ca.integrator("F", "idas", self.dae[mode], float(t0), [float(s) for s in tout], self.opts)
        r = F(x0=x0, z0=z0, p=q3h)
        return np.array(r["xf"]).T, np.array(r["zf"]).T


def simulate_dae(plant, controller: GeometricController, ref: Reference, x0, grid: np.ndarray, *,
                 integrator: IdasIntegrator | None = None, divergence_bound: float = 1e6,
                 raise_on_failure: bool = False, meta: dict[str, Any] | None = None) -> SimResult:
    """Closed loop on a DAE plant (see :func:`nhtrack.sim.simulate`, which calls this)."""
    from .simulate import _finish, _Loop
    integ = integrator or IdasIntegrator()
    if not isinstance(integ, IdasIntegrator):
        raise ParameterError("a DAE plant needs an IdasIntegrator (got "
                             f"{type(integ).__name__}); pass integrator=IdasIntegrator(rtol, atol)")
    b = _Builder(plant, controller, ref, integ)
    loop = _Loop(plant, controller, ref)
    x = plant.initial_state(x0)
    X = np.empty((grid.size, x.size))
    Z = np.empty((grid.size, plant.n_alg))
    modes = np.zeros(grid.size, dtype=np.int64)
    holds = np.zeros(grid.size)
    status, message, t_stop, events = Status.OK, "", float(grid[-1]), []
    if loop.guard(grid[0], x, loop.state) <= 0:
        loop.state = controller.terminal.on_event(x[2], loop.state)
        events.append((float(grid[0]), loop.state.mode))
    z = _z0(plant, controller, ref, x, loop.state)
    X[0], Z[0], (modes[0], holds[0]) = x, z, loop.state
    k, t = 1, float(grid[0])
    while k < grid.size:
        j = int(min(grid.size, np.searchsorted(grid, t + integ.chunk, side="right")))
        j = max(j, k + 1)
        try:
            Xc, Zc = b.run(loop.state.mode, loop.state.q3_hold, t, grid[k:j], x, z)
        except RuntimeError as exc:
            status, t_stop = Status.FAILED, t
            message = f"IDAS failed in [{t:.6g}, {grid[j - 1]:.6g}]: {_idas_reason(exc)}"
            break
        bad = ~np.all(np.isfinite(Xc), axis=1) | (np.max(np.abs(Xc), axis=1) > divergence_bound)
        if bad.any():
            i = int(np.argmax(bad))
            X[k:k + i], Z[k:k + i] = Xc[:i], Zc[:i]
            modes[k:k + i], holds[k:k + i] = loop.state
            k += i
            status, t_stop = Status.DIVERGED, float(grid[k])
            message = f"state diverged at t={grid[k]:.6g} (bound {divergence_bound:g})"
            break
        g = np.array([loop.guard(grid[k + i], Xc[i], loop.state) for i in range(len(Xc))])
        g_prev = np.r_[loop.guard(t, x, loop.state), g[:-1]]
        hit = np.flatnonzero((g_prev > 0) & (g <= 0))
        if hit.size:                                   # terminal event between two samples
            i = int(hit[0])
            ta = t if i == 0 else float(grid[k + i - 1])
            xa, za = (x, z) if i == 0 else (Xc[i - 1], Zc[i - 1])
            X[k:k + i], Z[k:k + i] = Xc[:i], Zc[:i]
            modes[k:k + i], holds[k:k + i] = loop.state
            k += i
            te, xe, ze = _locate(b, loop, ta, xa, za, float(grid[k]))
            loop.state = controller.terminal.on_event(xe[2], loop.state)
            events.append((te, loop.state.mode))
            t, x, z = te, xe, ze
            continue
        X[k:j], Z[k:j] = Xc, Zc
        modes[k:j], holds[k:j] = loop.state
        k, t, x, z = j, float(grid[j - 1]), Xc[-1], Zc[-1]
    res = _finish(grid[:k], X[:k], modes[:k], holds[:k], plant, controller, ref, status, message, t_stop,
                  events, 0, loop, raise_on_failure, meta, lam=Z[:k, 0])
    res.meta["lam_all"] = Z[:k].copy()
    return res


def _idas_reason(exc: Exception) -> str:
    """The SUNDIALS flag in a CasADi error, e.g. IDA_TOO_MUCH_WORK, else the last clause."""
    text = " ".join(str(exc).split())
    for flag in ("IDA_TOO_MUCH_WORK", "IDA_ERR_FAIL", "IDA_CONV_FAIL", "IDA_TOO_MUCH_ACC", "IDA_LSETUP_FAIL",
                 "IDA_LSOLVE_FAIL", "IDA_RES_FAIL", "IDA_CONSTR_FAIL"):
        if flag in text:
            return flag
    return text.rsplit(":", 1)[-1].strip()[:160]


def _z0(plant, controller, ref, x, state: ControllerState):
    q, v, eta2 = plant.qv(x.tolist())
    try:
        ub = controller.ubar(q, v, eta2, ref.evaluate(0.0), state)
    except ZeroDivisionError as exc:
        from .simulate import _start_failure
        raise SimulationError(_start_failure(ref, x, exc)) from None
    return np.asarray(plant.reaction_vector(x, ub), dtype=float)


def _locate(b: _Builder, loop, ta, xa, za, tb):
    """Root of the terminal guard in ``(ta, tb]`` by Brent's method on short IDAS runs."""
    def state_at(s):
        if s <= ta:
            return xa, za
        Xs, Zs = b.run(loop.state.mode, loop.state.q3_hold, ta, np.array([s]), xa, za)
        return Xs[0], Zs[0]

    te = optimize.brentq(lambda s: loop.guard(s, state_at(s)[0], loop.state), ta, tb, xtol=1e-12)
    xe, ze = state_at(te)
    return te, xe, ze
