"""Nonlinear model-predictive tracking with CasADi's Opti and IPOPT (the ``[dae]`` extra brings CasADi).

At every sample ``t_k = k T_s`` the controller measures the state and solves::

    min  sum_{j=1..N} w_e |y_j - y_r(t_k + j T_s)|^2 + w_u (uhat1_{j-1} - v_r')^2 + w_turn (uhat2_{j-1} - omega_r')^2
         + w_N |y_N - y_r(t_k + N T_s)|^2

over the physical inputs ``ubar_0 .. ubar_N-1`` (held constant over each
sample: zero-order hold), subject to the reduced model ``q' = G(q) v``,
``v' = uhat(x, ubar)`` discretised by RK4 (``substeps`` steps per sample:
the AUV's yaw mode is fast, -24.9/s, and one RK4 step of 0.1 s mispredicts
v2 by 0.12 rad/s), and to the
thrust limits (8) ``|ubar| <= u_max`` and ``|atan2(ubar2, ubar1)| <= delta_max``
(``delta_max <= pi/2``: two linear constraints). ``uhat(x, ubar)`` inverts
the controller's vehicle model, whose feedback is affine in ``uhat`` (for the
AUV, (22)): ``uhat = J^-1 (ubar - feedback(x, 0))``, ``J`` its Jacobian in
``uhat``; ``(v_r', omega_r')`` is the reference's own acceleration at the
start of each sample (:func:`nhtrack.control.baselines.reference_motion`), so
that following the reference costs (almost) nothing. It applies ``ubar_0`` until the next sample, and starts the next
solve from the previous solution shifted by one sample (warm start).

The sampling is a discrete event of the closed loop (:class:`NMPCSampler`,
a :class:`~nhtrack.protocols.TerminalPolicy` whose guard is ``t_next - t``),
so the held input, the solve time and IPOPT's verdict are the controller's
discrete state, and the samples land exactly on ``t_k`` on the SciPy path.
The solver is Python, so the engine and the DAE path refuse it
(``compilable = False``).

Tuning (docs/baselines.md §6): for the double integrator ``y'' = a`` the LQ
cost ``|e|^2 + rho |a|^2`` gives poles ``rho^(-1/4) (-1 +- i) / sqrt 2``;
``w_u / w_e = 0.25`` puts their real part at -1/s, the outer bandwidth of
the other laws.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..backend import bind, rebind
from ..errors import ParameterError
from ..protocols import Reference, TerminalPolicy
from ..structs import compound
from ..validate import integer, positive
from ..vehicles.auv.params import AUVParams
from .baselines import lifted_signals, reference_motion
from .modelled import ModelledController
from .terminal import NoTerminal, TerminalHot

__all__ = ["NMPCController", "NMPCSampler", "NMPC_DIAG_NAMES"]

#: the discrete state: (mode, next sample time, held ubar1, ubar2, last solve [ms], IPOPT ok, total [ms], solves,
#: solves IPOPT did not finish)
NMPC_STATE = ("mode", "t_next", "hold1", "hold2", "solve_ms", "nmpc_ok", "solve_ms_total", "n_solves",
              "n_failed_solves")
NMPC_DIAG_NAMES = NMPC_STATE[4:]


def nmpc_law(t, m, r, xc, cs, p):
    """The held input (zero-order hold) and the solver's record, from the discrete state."""
    return (cs[2], cs[3]), (), (cs[4], cs[5], cs[6], cs[7], cs[8])


def nmpc_initial(p):
    """A solve is due at t = 0."""
    return 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0


@dataclass(frozen=True, eq=False)
class NMPCSampler(TerminalPolicy):
    """The sampling instants of an :class:`NMPCController`: the event ``t = t_next`` runs a solve."""

    controller: Any

    def hot_guard(self, t, m, r, cs, p):
        return cs[1] - t

    def hot_jump(self, t, m, r, cs, p):
        return self.controller.solve(t, m, cs)

    def hot_params(self):
        return NoTerminal().hot_params()


@dataclass(frozen=True)
class NMPCController(ModelledController):
    """Nonlinear MPC on the reduced model (see the module docstring); registered as ``nmpc``.

    Parameters
    ----------
    reference : Reference
        The trajectory it plans against (previewed over the horizon); it must
        be the loop's reference.
    model : AUVParams or VehicleModel
        The controller's model of the vehicle.
    sample_time : float
        ``T_s`` [s], default 0.1.
    horizon : int
        ``N`` samples, default 20 (2 s).
    substeps : int
        RK4 steps per sample in the prediction, default 5.
    u_max, delta_max : float
        Limits on the physical thrust (8): magnitude [N] and angle [rad]
        (``delta_max <= pi/2``, or ``pi`` for none). Default: none.
    w_e, w_u, w_turn, w_terminal : float
        Weights of the position error, of the surge and turn accelerations'
        departures from the reference's (``uhat1 - v_r'``, ``uhat2 - omega_r'``)
        and of the final error.
    max_iter, tol : int, float
        IPOPT's iteration limit and tolerance.

    Examples
    --------
    >>> from nhtrack import CircleReference, ReducedPlant, simulate
    >>> ref = CircleReference()
    >>> res = simulate(ReducedPlant(), NMPCController(ref), ref, [0, 0, 0, 0, 0], 1.0, dt_out=0.1)
    >>> res.status.name, int(res.n_solves[-1]), bool(res.e1_norm[-1] < res.e1_norm[0])
    ('OK', 10, True)
    """

    reference: Any = None
    model: Any = field(default_factory=AUVParams)
    sample_time: float = 0.1
    horizon: int = 20
    substeps: int = 5
    u_max: float = float("inf")
    delta_max: float = float(np.pi)
    w_e: float = 1.0
    w_u: float = 0.25
    w_turn: float = 0.01
    w_terminal: float = 10.0
    max_iter: int = 100
    tol: float = 1e-8
    name: ClassVar[str] = "nmpc"
    n_state: ClassVar[int] = 0
    n_discrete: ClassVar[int] = len(NMPC_STATE)
    diag_names: ClassVar[tuple[str, ...]] = NMPC_DIAG_NAMES
    signal_names: ClassVar[tuple[str, ...]] = ("u1", "u2")
    series: ClassVar[dict[str, tuple[str, ...]]] = {"u": ("u1", "u2")}
    requires_unicycle: ClassVar[bool] = True
    compilable: ClassVar[bool] = False
    hot_law = staticmethod(nmpc_law)
    hot_initial = staticmethod(nmpc_initial)

    def __post_init__(self) -> None:
        if not isinstance(self.reference, Reference):
            raise ParameterError("NMPCController needs the reference it tracks: NMPCController(reference, ...) "
                                 f"(got {type(self.reference).__name__})")
        if not self.reference.compilable:
            raise ParameterError("NMPCController previews a closed-form reference (a family or a "
                                 "SplineReference), not a Python callable")
        self._adopt_model()
        for f in ("sample_time", "w_e", "w_u", "w_turn", "w_terminal", "tol"):
            object.__setattr__(self, f, positive("NMPCController", f, getattr(self, f)))
        if not 1e-3 <= self.sample_time <= 10.0:
            raise ParameterError(f"NMPCController.sample_time must be in [0.001, 10] s (got {self.sample_time:g})")
        for f, lo, hi in (("horizon", 1, 500), ("substeps", 1, 100), ("max_iter", 1, 10_000)):
            object.__setattr__(self, f, integer("NMPCController", f, getattr(self, f), lo, hi))
        from ..backend import require_casadi
        require_casadi("the nmpc controller")              # refused now, not at the first sample
        self._check_limits()
        object.__setattr__(self, "terminal", NMPCSampler(self))
        object.__setattr__(self, "_signals", bind(lifted_signals, model_physical=self.model.hot_physical))
        object.__setattr__(self, "_solver", {})

    def _check_limits(self) -> None:
        u_max = float(self.u_max) if isinstance(self.u_max, (int, float, np.floating)) else np.nan
        delta = float(self.delta_max) if isinstance(self.delta_max, (int, float, np.floating)) else np.nan
        if isinstance(self.u_max, bool) or not u_max > 0:
            raise ParameterError(f"NMPCController.u_max must be > 0 [N], or inf for none (got {self.u_max!r})")
        if isinstance(self.delta_max, bool) or not (0 < delta <= np.pi / 2 or delta == float(np.pi)):
            raise ParameterError("NMPCController.delta_max must be in (0, pi/2] [rad] (a convex cone), or pi for "
                                 f"none (got {self.delta_max!r})")
        if (u_max < np.inf or delta < np.pi) and getattr(self.model, "hot_limit", None) is None:
            raise ParameterError("NMPCController.u_max and delta_max limit a vehicle's actuators, and model "
                                 f"{self.model.name!r} declares no limit (VehicleModel rule 5, hot_limit)")
        object.__setattr__(self, "u_max", u_max)
        object.__setattr__(self, "delta_max", delta)

    # -- the Controller interface --------------------------------------------------------------------------
    @property
    def preview(self):
        return self.reference

    def hot_params(self):
        m = self.model.hot_params()
        return compound("NMPCParams", {"model": type(m), "terminal": TerminalHot})(m, self.terminal.hot_params())

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    # -- the optimal control problem ---------------------------------------------------------------------
    def solve(self, t: float, m, cs) -> tuple[float, ...]:
        """One sample: solve from the measured state, hold the first input; the new discrete state.

        A solve that IPOPT does not finish (``nmpc_ok = 0``) still applies its
        last iterate if that is finite, else it keeps the held input.
        """
        fn, warm = self._problem()
        x0 = np.asarray(m[:5], dtype=float)
        ts = t + self.sample_time * np.arange(self.horizon + 1)
        y_ref = np.array([self._preview(s) for s in ts]).T
        if not warm or abs(t - warm["t"] - self.sample_time) > 1e-9 * max(1.0, abs(t)):
            # a cold start: rest, and a small forward thrust (U = 0 is the apex of the thrust cone, where
            # IPOPT can stall)
            warm.update(X=np.tile(x0[:, None], (1, self.horizon + 1)),
                        U=np.tile([[min(1.0, self.u_max / 10)], [0.0]], (1, self.horizon)))
        start = time.perf_counter()
        X, U = fn(x0, y_ref, warm["X"], warm["U"])
        elapsed = 1e3 * (time.perf_counter() - start)
        X, U = np.array(X), np.array(U)
        ok = float(fn.stats()["success"]) if np.all(np.isfinite(U)) else 0.0
        if np.all(np.isfinite(U)) and np.all(np.isfinite(X)):
            hold = self._project(float(U[0, 0]), float(U[1, 0]))
            warm.update(X=np.c_[X[:, 1:], X[:, -1:]], U=np.c_[U[:, 1:], U[:, -1:]])
        else:
            hold = (cs[2], cs[3])
        warm["t"] = t
        return (0.0, t + self.sample_time, *hold, elapsed, ok, cs[6] + elapsed, cs[7] + 1.0, cs[8] + (1.0 - ok))

    def _preview(self, t: float) -> tuple[float, float, float, float]:
        """The reference's position and acceleration ``(v_r', omega_r')`` at ``t``."""
        r = self.reference.evaluate(t)
        motion = reference_motion(*r[2:])
        return r[0], r[1], motion[4], motion[5]

    def _project(self, ubar1: float, ubar2: float) -> tuple[float, float]:
        """The solution onto the limits: IPOPT meets them to its tolerance, the plant gets them exactly."""
        if self.u_max == np.inf and self.delta_max == float(np.pi):
            return ubar1, ubar2
        return self.model.hot_limit(ubar1, ubar2, self.u_max, self.delta_max)

    def _problem(self):
        """The CasADi function ``(x0, y_ref, X_guess, U_guess) -> (X, U)`` (built once per controller)."""
        if "fn" not in self._solver:
            self._solver["fn"] = self._build()
            self._solver["warm"] = {}
        return self._solver["fn"], self._solver["warm"]

    def _dynamics(self, ca):
        """``x' = f(x, ubar)``: unicycle kinematics and the inverted model feedback."""
        feedback = rebind(self.model.hot_feedback, "casadi")
        p = self.model.hot_params()
        n_meas = len(self.model.requires)
        x, ubar, uhat = ca.SX.sym("x", 5), ca.SX.sym("ubar", 2), ca.SX.sym("uhat", 2)
        meas = [x[i] for i in range(5)] + [0.0] * (n_meas - 5)
        fb = ca.vertcat(*feedback(meas, uhat[0], uhat[1], p))
        J = ca.jacobian(fb, uhat)
        h = ca.substitute(fb, uhat, ca.DM.zeros(2))
        acc = ca.solve(J, ubar - h)
        rhs = ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), x[4], acc)
        return ca.Function("f", [x, ubar], [rhs, acc])

    def _build(self):
        from ..backend import require_casadi
        ca = require_casadi()
        f = self._dynamics(ca)
        N = self.horizon
        opti = ca.Opti()
        X, U = opti.variable(5, N + 1), opti.variable(2, N)
        x0, y_ref = opti.parameter(5), opti.parameter(4, N + 1)
        opti.subject_to(X[:, 0] == x0)
        cost = 0
        step = self._rk4(ca, f)
        for j in range(N):
            xj, uj = X[:, j], U[:, j]
            acc = f(xj, uj)[1]
            opti.subject_to(X[:, j + 1] == step(xj, uj))
            e = X[0:2, j + 1] - y_ref[0:2, j + 1]
            da = acc - y_ref[2:4, j]
            cost += self.w_e * ca.sumsqr(e) + self.w_u * da[0] ** 2 + self.w_turn * da[1] ** 2
            self._limits(ca, opti, uj)
        cost += self.w_terminal * ca.sumsqr(X[0:2, N] - y_ref[0:2, N])
        opti.minimize(cost)
        opti.solver("ipopt", {"print_time": False, "error_on_fail": False},
                    {"print_level": 0, "sb": "yes", "max_iter": self.max_iter, "tol": self.tol,
                     "warm_start_init_point": "yes"})
        return opti.to_function("nmpc", [x0, y_ref, X, U], [X, U])

    def _rk4(self, ca, f):
        """One sample of the held input: ``substeps`` RK4 steps, as a CasADi function."""
        x, u = ca.MX.sym("x", 5), ca.MX.sym("u", 2)
        h, y = self.sample_time / self.substeps, x
        for _ in range(self.substeps):
            k1 = f(y, u)[0]
            k2 = f(y + h / 2 * k1, u)[0]
            k3 = f(y + h / 2 * k2, u)[0]
            k4 = f(y + h * k3, u)[0]
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("rk4", [x, u], [y])

    def _limits(self, ca, opti, uj) -> None:
        if self.u_max < np.inf:
            opti.subject_to(ca.sumsqr(uj) <= self.u_max ** 2)
        if self.delta_max < np.pi:
            sd, cd = float(np.sin(self.delta_max)), float(np.cos(self.delta_max))
            opti.subject_to(uj[1] * cd <= uj[0] * sd)
            opti.subject_to(-uj[1] * cd <= uj[0] * sd)

    def timing(self, res) -> dict[str, float]:
        """A run's solves: their number, how many IPOPT did not finish, the mean and largest time [ms], and
        the real-time factor ``T_s / mean`` (above 1: faster than real time)."""
        from ..results import SimResult
        if not isinstance(res, SimResult) or "n_solves" not in res.signals:
            raise ParameterError("NMPCController.timing needs the result of a run of an NMPCController "
                                 f"(got {type(res).__name__} without its series n_solves)")
        n = float(res.n_solves[-1]) if res.t.size else 0.0
        if not n:
            return {"solves": 0.0, "failed": 0.0, "mean_ms": float("nan"), "max_ms": float("nan"),
                    "real_time_factor": float("nan")}
        mean = float(res.solve_ms_total[-1]) / n
        return {"solves": n, "failed": float(res.n_failed_solves[-1]), "mean_ms": mean,
                "max_ms": float(np.max(res.solve_ms)), "real_time_factor": 1e3 * self.sample_time / mean}
