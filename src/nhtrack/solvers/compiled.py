"""Python API of the compiled engine: ``simulate_fast`` (one run) and ``simulate_batch`` (N runs).

Examples
--------
>>> from nhtrack import CircleReference, GeometricController, ReducedPlant
>>> res = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 20.0)
>>> res.status.name, bool(res.e1_norm[-1] < 1e-6)
('OK', True)
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..backend import jit
from ..control.geometric import GeometricController, lyapunov_V, lyapunov_W
from ..control.references import Reference
from ..control.terminal import NoTerminal, TerminalHold
from ..errors import ParameterError
from ..params import (G_K2, G_K3, G_K4, G_K11, G_K12, G_K21, G_K22, MAX_SEED, N_PACKED_GAINS, N_PACKED_OPTIONS,
                      N_PACKED_PARAMS, O_DMAX, O_NDT, O_NQ, O_NR, O_NTH, O_NV, O_SEED, O_TAU, O_UMAX, P_A1, P_A2,
                      P_A3, P_CSW, P_IA1, P_IA3, P_IM11, P_IM22, P_IM33, P_M11, P_M22, P_M33, AUVParams, Gains,
                      PlantOptions)
from . import engine
from .plants import ConstrainedPlant, ReducedPlant, UnconstrainedPlant
from .result import SimResult, Status
from .simulate import output_grid, real_number

__all__ = ["EngineOptions", "simulate_fast", "run_arrays", "simulate_batch", "BatchResult", "warm_up",
           "reference_kind"]

_K: dict[str, Any] = {}


def _kernels() -> dict[str, Any]:
    if not _K:
        _K["one"] = jit(engine.run_one)
        _K["batch"] = jit(engine.run_batch, parallel=True)
        _K["diag"] = jit(engine.diagnostics)
        _K["metrics"] = jit(engine.batch_metrics, parallel=True)
    return _K


def warm_up() -> float:
    """Compile (or load from the cache) every kernel; returns the seconds it took."""
    import time
    t0 = time.perf_counter()
    k = _kernels()
    for method in (0, 1):
        grid = np.array([0.0, 0.05, 0.1])
        X = np.empty((1, 3, 5))
        M = np.zeros((1, 3), np.int8)
        Q = np.zeros((1, 3))
        info = np.zeros((1, 6))
        nd = np.zeros(1, np.int64)
        PO = PlantOptions().to_array()[None]
        args = (method, np.zeros((1, 5)), 0, AUVParams().to_array()[None], AUVParams().to_array()[None],
                Gains().to_array()[None], 1, np.array([[0, 0, 5, 1, 0.0]]), PO, np.zeros(1), np.full(1, 10.0),
                grid, 1e-6, 1e-8, 0.01, 1000, 1e6, X, M, Q, info, nd)
        k["batch"](*args)
        k["one"](method, args[1][0], 0, args[3][0], args[4][0], args[5][0], 1, args[7][0], PO[0], 0.0, 10.0,
                 grid, 1e-6, 1e-8, 0.01, 1000, 1e6, X[0], M[0], Q[0], info[0])
    D = np.empty((3, len(engine.DIAG_COLUMNS)))
    k["diag"](X[0], grid, M[0], Q[0], 0, args[3][0], args[4][0], args[5][0], 1, args[7][0], PO[0], D)
    OUT = np.empty((1, len(engine.METRIC_COLUMNS)))
    k["metrics"](X, nd, info[:, 0].astype(np.int64), grid, M, Q, 0, args[3], args[4], args[5], 1, args[7], PO,
                 1.0, 1e-3, OUT)
    return time.perf_counter() - t0


@dataclass(frozen=True)
class EngineOptions:
    """Integrator of the compiled engine.

    Parameters
    ----------
    method : {"dp5", "rk4"}
        Adaptive Dormand-Prince 5(4) (SciPy RK45's error control) or fixed-step RK4.
    rtol, atol : float
        DP5 tolerances.
    h : float
        RK4 step (largest; shortened so that every output time is hit).
    max_steps : int
    bound : float
        Divergence bound on ``max |x_i|``.
    """

    method: str = "dp5"
    rtol: float = 1e-8
    atol: float = 1e-10
    h: float = 0.01
    max_steps: int = 2_000_000
    bound: float = 1e6

    def __post_init__(self) -> None:
        if self.method not in engine.METHODS:
            raise ParameterError(f"EngineOptions.method must be one of {sorted(engine.METHODS)} (got {self.method!r})")
        for k in ("rtol", "atol", "h", "bound"):
            v = getattr(self, k)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"EngineOptions.{k} must be a positive finite number (got {v!r})")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)) \
                or self.max_steps < 1:
            raise ParameterError(f"EngineOptions.max_steps must be an integer >= 1 (got {self.max_steps!r})")

    @property
    def method_id(self) -> int:
        return engine.METHODS[self.method]


def reference_kind(ref: Reference) -> tuple[int, np.ndarray]:
    """Engine code and parameter vector of a closed-form reference."""
    for name, code in engine.REF_KINDS.items():
        if getattr(ref, "name", None) == name and hasattr(ref, "params"):
            return code, np.asarray(ref.params, dtype=float)
    raise ParameterError("the compiled engine takes PointReference, CircleReference, LemniscateReference "
                         f"or SplineReference (got {type(ref).__name__})")


def _terminal(ctrl: GeometricController) -> tuple[float, float]:
    term = ctrl.terminal
    if isinstance(term, TerminalHold):
        return term.tol, term.release
    if isinstance(term, NoTerminal):
        return 0.0, 10.0
    raise ParameterError(f"the compiled engine supports NoTerminal and TerminalHold (got {type(term).__name__})")


def _plant_kind(plant) -> int:
    if type(plant) is ReducedPlant:
        return 0
    if type(plant) is UnconstrainedPlant:
        return 2
    if type(plant) is ConstrainedPlant:
        if plant.baumgarte:
            raise ParameterError("the compiled engine integrates the constrained plant without Baumgarte")
        return 1
    raise ParameterError("the compiled engine takes ReducedPlant, ConstrainedPlant or UnconstrainedPlant "
                         f"(got {type(plant).__name__})")


def _unwrap(plant, plant_options: PlantOptions | None):
    """A ShapedPlant runs on the engine as its base plant with its options."""
    from .actuated import ShapedPlant
    if isinstance(plant, ShapedPlant):
        if plant_options is not None:
            raise ParameterError("give the options on the ShapedPlant or as plant_options, not both")
        return plant.base, plant.options
    return plant, plant_options


def _options(plant, plant_options: PlantOptions | None) -> PlantOptions:
    """The engine's plant options; an UnconstrainedPlant's current and limits fill them in."""
    po = plant_options if plant_options is not None else PlantOptions()
    if not isinstance(po, PlantOptions):
        raise ParameterError(f"plant_options must be a PlantOptions (got {type(po).__name__})")
    if type(plant) is UnconstrainedPlant:
        own = (plant.u_max, plant.delta_max, plant.current)
        if own != (math.inf, math.pi, (0.0, 0.0)):
            if plant_options is not None and (po.u_max, po.delta_max, po.current) != own:
                raise ParameterError("give the current and thrust limits on UnconstrainedPlant or in "
                                     "plant_options, not both")
            po = po.replace(u_max=own[0], delta_max=own[1], current=own[2])
    return po


@functools.lru_cache(maxsize=64)
def _cached_grid(t_final: float, dt_out: float) -> np.ndarray:
    return output_grid(t_final, dt_out)


def _grid(t_final, dt_out, t_eval):
    if t_eval is not None:
        return np.asarray(t_eval, dtype=float)
    return _cached_grid(real_number("t_final", t_final), real_number("dt_out", dt_out))


def _plant_array(plant) -> np.ndarray:
    if "_pa" not in plant.__dict__:
        object.__setattr__(plant, "_pa", np.asarray(plant.p, dtype=float))
    return plant.__dict__["_pa"]


def _prepare(plant, controller: GeometricController, reference: Reference, plant_options):
    """Everything the kernels need besides the state: ``(plant, pk, rk, rp, tol, rel, po)``."""
    plant, plant_options = _unwrap(plant, plant_options)
    if not isinstance(controller.model, AUVParams):
        raise ParameterError("the compiled engine runs the AUV; generated models use simulate()")
    pk = _plant_kind(plant)
    rk, rp = reference_kind(reference)
    tol, rel = _terminal(controller)
    if tol > 0 and not reference.is_constant:
        raise ParameterError("TerminalHold needs a constant reference (a point)")
    return plant, pk, rk, rp, tol, rel, _options(plant, plant_options).to_array()


def _run(prep, controller: GeometricController, x0, grid: np.ndarray, options: EngineOptions):
    plant, pk, rk, rp, tol, rel, po = prep
    x = plant.initial_state(x0)
    if po[O_TAU] > 0:
        x = np.concatenate([x, np.zeros(2)])             # the lag states start at rest
    M = grid.size
    X = np.empty((M, x.size))
    MODE = np.zeros(M, np.int8)
    Q3H = np.zeros(M)
    info = np.zeros(len(engine.INFO_FIELDS))
    n = _kernels()["one"](options.method_id, x, pk, _plant_array(plant), controller.packed_model,
                          controller.packed_gains, rk, rp, po, tol, rel, grid, options.rtol, options.atol,
                          options.h, int(options.max_steps), options.bound, X, MODE, Q3H, info)
    return grid, X, MODE, Q3H, info, int(n)


def run_arrays(plant, controller: GeometricController, reference: Reference, x0, t_final: float, *,
               dt_out: float = 0.01, t_eval=None, options: EngineOptions = EngineOptions(),
               plant_options: PlantOptions | None = None):
    """The bare compiled run: ``(t, X, MODE, Q3H, info, n_done)``, no diagnostics."""
    prep = _prepare(plant, controller, reference, plant_options)
    return _run(prep, controller, x0, _grid(t_final, dt_out, t_eval), options)


def simulate_fast(plant, controller: GeometricController, reference: Reference, x0, t_final: float, *,
                  dt_out: float = 0.01, t_eval=None, options: EngineOptions = EngineOptions(),
                  plant_options: PlantOptions | None = None) -> SimResult:
    """Like :func:`nhtrack.sim.simulate`, on the compiled engine (AUV plants, closed-form references).

    ``plant_options`` adds thrust and deflection limits, actuator lag, seeded
    measurement noise and a current (:class:`~nhtrack.params.PlantOptions`).
    """
    prep = _prepare(plant, controller, reference, plant_options)
    grid, X, MODE, Q3H, info, n = _run(prep, controller, x0, _grid(t_final, dt_out, t_eval), options)
    plant, pk, rk, rp, _tol, _rel, po = prep
    return _to_result(grid[:n], X[:n], MODE[:n], Q3H[:n], info, pk, _plant_array(plant),
                      controller.packed_model, controller.packed_gains, rk, rp, po, plant.name)


_STATUS_TEXT = {Status.DIVERGED: "state diverged", Status.SINGULAR: "control law undefined (|w| = 0)",
                Status.MAX_STEPS: "step budget exhausted", Status.FAILED: "step size underflow"}


def _to_result(t, X, MODE, Q3H, info, pk, pp, pc, g, rk, rp, po, plant_name) -> SimResult:
    D = np.empty((t.size, len(engine.DIAG_COLUMNS)))
    _kernels()["diag"](X, t, MODE, Q3H, pk, pp, pc, g, rk, rp, po, D)
    shaped = po[O_TAU] > 0 or po[O_UMAX] < math.inf or po[O_DMAX] < math.pi
    q = X[:, :3]
    v = X[:, [3, 4]] if pk == 0 else X[:, [3, 5]]
    eta2 = np.zeros(t.size) if pk == 0 else X[:, 4]
    status = Status(int(info[engine.I_STATUS]))
    k3, k4 = g[5], g[6]
    sin_th, cos_th, thd = D[:, 9], D[:, 10], D[:, 11]
    ubar = D[:, 2:4]
    msg = "" if status == Status.OK else f"{_STATUS_TEXT[status]} at t={info[engine.I_TSTOP]:.6g}"
    return SimResult.finite(
        t=t.copy(), q=q.copy(), v=v.copy(), eta2=eta2.copy(), lam=D[:, 13].copy(), e1=D[:, 4:6].copy(),
        uhat=D[:, 0:2].copy(), ubar=ubar.copy(),
        u=np.column_stack([np.hypot(ubar[:, 0], ubar[:, 1]), np.arctan2(ubar[:, 1], ubar[:, 0])]),
        v1r=D[:, 6].copy(), q3r=np.arctan2(D[:, 8], D[:, 7]), theta=np.arctan2(sin_th, cos_th),
        theta_dot=thd.copy(), V=lyapunov_V(sin_th, cos_th, thd, k3), W=lyapunov_W(sin_th, thd, k3, k4),
        w_norm=D[:, 12].copy(), mode=MODE.astype(np.int64), constraint_error=eta2.copy(), status=status,
        ubar_applied=D[:, 14:16].copy() if shaped else None,
        message=msg, t_stop=float(info[engine.I_TSTOP]), n_steps=int(info[engine.I_NSTEPS]),
        n_rhs=int(info[engine.I_NRHS]), meta={"plant": plant_name, "engine": "numba"})


_PLANT_NAMES = {v: k for k, v in engine.PLANT_KINDS.items()}


def _option_rows(a: Any, N: int) -> np.ndarray:
    """Validated plant-option rows (1 or N, 11); infinite thrust limits are allowed."""
    a = _pack(a if a is not None else PlantOptions(), PlantOptions, N_PACKED_OPTIONS)
    arr = np.asarray(a, dtype=float)
    arr = arr[None, :] if arr.ndim == 1 else arr
    if arr.ndim != 2 or arr.shape[1] != N_PACKED_OPTIONS or arr.shape[0] not in (1, N):
        raise ParameterError(f"plant_options must have {N_PACKED_OPTIONS} columns and 1 or N = {N} rows "
                             f"(got shape {np.shape(a)}); build rows with PlantOptions.to_array()")
    fin = np.delete(arr, O_UMAX, axis=1)
    checks = (
        (np.all(np.isfinite(fin)), "must be finite except u_max"),
        (np.all(arr[:, O_UMAX] > 0), "u_max must be > 0"),
        (np.all((arr[:, O_DMAX] > 0) & (arr[:, O_DMAX] <= np.pi)), "delta_max must be in (0, pi]"),
        (np.all(arr[:, [O_TAU, O_NQ, O_NTH, O_NV, O_NR]] >= 0), "tau and the noise levels must be >= 0"),
        (np.all(arr[:, O_NDT] > 0), "noise_dt must be > 0"),
        (np.all((arr[:, O_SEED] >= 0) & (arr[:, O_SEED] <= MAX_SEED) & (arr[:, O_SEED] == np.floor(arr[:, O_SEED]))),
         "seed must be an integer in [0, 2**53)"),
    )
    for ok, what in checks:
        if not ok:
            raise ParameterError(f"plant_options: {what}")
    return arr


def _rows(name: str, a: Any, N: int | None, width: int) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be numbers, {width} per row (got {type(a).__name__})") from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ParameterError(f"{name} must have {width} columns (got shape {np.shape(a)})")
    if N is not None and arr.shape[0] not in (1, N):
        raise ParameterError(f"{name} has {arr.shape[0]} rows; give 1 (shared) or N = {N}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be finite")
    return arr


def _pack(obj: Any, cls: type, width: int) -> Any:
    if isinstance(obj, cls):
        return obj.to_array()
    if isinstance(obj, (list, tuple)) and obj and isinstance(obj[0], cls):
        return np.array([o.to_array() for o in obj])
    return obj


def _per_run(a: np.ndarray, N: int) -> np.ndarray:
    """A (1 or N, k) input as a contiguous (N, k) array, one row per run."""
    return np.ascontiguousarray(np.broadcast_to(a, (N, a.shape[1])))


@dataclass
class BatchResult:
    """N runs on one output grid. Arrays have the run as first axis.

    ``X`` (N, M, nx) states; ``status`` (N,) :class:`~nhtrack.sim.result.Status`
    values; ``t_stop``, ``n_steps``, ``n_rhs``, ``n_events``, ``t_event`` (N,);
    ``n_done`` (N,) samples written (the rest of a failed run's rows are unset).
    """

    t: np.ndarray
    X: np.ndarray
    mode: np.ndarray
    q3h: np.ndarray
    info: np.ndarray
    n_done: np.ndarray
    plant_kind: int
    inputs: dict[str, np.ndarray] = field(repr=False, default_factory=dict)

    @property
    def N(self) -> int:
        return self.X.shape[0]

    @property
    def status(self) -> np.ndarray:
        return self.info[:, engine.I_STATUS].astype(np.int64)

    @property
    def ok(self) -> np.ndarray:
        return self.status == Status.OK

    @property
    def t_stop(self) -> np.ndarray:
        return self.info[:, engine.I_TSTOP]

    @property
    def n_steps(self) -> np.ndarray:
        return self.info[:, engine.I_NSTEPS].astype(np.int64)

    @property
    def n_events(self) -> np.ndarray:
        return self.info[:, engine.I_NEV].astype(np.int64)

    def e1_norm(self) -> np.ndarray:
        """``|e1|`` (N, M) from the stored states and the references."""
        from ..control.references import ref_circle, ref_lemniscate, ref_point, ref_spline
        hot = (ref_point, ref_circle, ref_lemniscate, ref_spline)[self.inputs["ref_kind"]]
        RP = self.inputs["ref_params"]
        out = np.empty(self.X.shape[:2])
        for i in range(self.N):
            rp = RP[i if RP.shape[0] > 1 else 0]
            yr = np.array([hot(rp, float(s))[:2] for s in self.t])
            out[i] = np.hypot(self.X[i, :, 0] - yr[:, 0], self.X[i, :, 1] - yr[:, 1])
        return out

    def metrics(self, t_transient: float = 10.0, tol: float = 1e-3) -> dict[str, np.ndarray]:
        """Per-run metrics (:data:`nhtrack.sim.engine.METRIC_COLUMNS`), computed in parallel.

        Adds ``status`` and ``t_stop``; ``converged`` is a bool array.
        """
        full = lambda k: _per_run(self.inputs[k], self.N)  # noqa: E731
        OUT = np.empty((self.N, len(engine.METRIC_COLUMNS)))
        _kernels()["metrics"](self.X, self.n_done, self.status, self.t, self.mode, self.q3h, self.plant_kind,
                              full("plant_params"), full("controller_params"), full("gains"),
                              self.inputs["ref_kind"], full("ref_params"), full("plant_options"),
                              float(t_transient), float(tol), OUT)
        out = {name: OUT[:, j].copy() for j, name in enumerate(engine.METRIC_COLUMNS)}
        out["converged"] = out["converged"] > 0.5
        out["visited_pi"] = out["visited_pi"] > 0.5
        out["t_event"] = self.info[:, engine.I_TEV].copy()
        out["status"] = self.status.copy()
        out["t_stop"] = self.t_stop.copy()
        return out

    def run(self, i: int) -> SimResult:
        """Run ``i`` as a :class:`~nhtrack.sim.result.SimResult` (with all diagnostics)."""
        n = int(self.n_done[i])
        pick = lambda k: self.inputs[k][i if self.inputs[k].shape[0] > 1 else 0]  # noqa: E731
        return _to_result(self.t[:n], self.X[i, :n], self.mode[i, :n], self.q3h[i, :n], self.info[i],
                          self.plant_kind, pick("plant_params"), pick("controller_params"), pick("gains"),
                          self.inputs["ref_kind"], pick("ref_params"), pick("plant_options"),
                          _PLANT_NAMES[self.plant_kind])


#: default largest memory of a batch's stored samples (states, modes, held headings) [bytes]
MAX_BATCH_BYTES = 4 * 2**30


def _check_param_rows(name: str, P: np.ndarray) -> np.ndarray:
    """Packed AUV parameter rows (``AUVParams.to_array()``, layout ``P_*``) must describe a vehicle."""
    def rows(ok: np.ndarray, what: str) -> None:
        if not np.all(ok):
            i = int(np.argmin(ok))
            raise ParameterError(f"{name} row {i}: {what}; build rows with AUVParams(...).to_array()")
    rows(np.all(P[:, [P_M11, P_M22, P_M33, P_A1, P_A2, P_A3]] > 0, axis=1),
         "the inertias m11, m22, m33 and alpha1..3 (columns 0-5) must be > 0")
    rows(np.isin(P[:, P_CSW], (-1.0, 1.0)), "column 9 (sway Coriolis sign) must be +1 or -1")
    pairs = ((P_IM11, P_M11), (P_IM22, P_M22), (P_IM33, P_M33), (P_IA1, P_A1), (P_IA3, P_A3), (P_A1, P_M11),
             (P_A2, P_M22))
    for recip, base in pairs:
        rows(np.abs(P[:, recip] * P[:, base] - 1.0) <= 1e-9,
             f"column {recip} must be the reciprocal of column {base}")
    return P


def _check_gain_rows(name: str, G: np.ndarray) -> np.ndarray:
    """Packed gain rows (``Gains.to_array()``): K1 with a positive-definite symmetric part, k2..k4 > 0."""
    a, d = G[:, G_K11], G[:, G_K22]
    b = 0.5 * (G[:, G_K12] + G[:, G_K21])
    for ok, what in (((a > 0) & (a * d - b * b > 0), "K1 (columns 0-3) must have a positive-definite symmetric part"),
                     (np.all(G[:, [G_K2, G_K3, G_K4]] > 0, axis=1), "k2, k3, k4 (columns 4-6) must be > 0")):
        if not np.all(ok):
            raise ParameterError(f"{name} row {int(np.argmin(ok))}: {what}; build rows with Gains(...).to_array()")
    return G


def _tolerances(terminal_tol: Any, N: int) -> np.ndarray:
    try:
        tol = np.asarray(terminal_tol, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"terminal_tol must be a number or N = {N} numbers (got {terminal_tol!r})") from None
    if tol.ndim > 1 or (tol.ndim == 1 and tol.size not in (1, N)):
        raise ParameterError(f"terminal_tol must be a number or N = {N} numbers (got shape {tol.shape})")
    tol = np.broadcast_to(tol.ravel() if tol.ndim else tol, (N,)).copy()
    if np.any(tol < 0) or not np.all(np.isfinite(tol)):
        raise ParameterError("terminal_tol must be finite and >= 0 (0 disables the terminal hold)")
    return tol


def _check_size(N: int, M: int, nx: int, max_bytes: int) -> None:
    """Refuse a batch whose stored samples would exceed ``max_bytes`` (computed in Python ints)."""
    need = int(N) * int(M) * (8 * int(nx) + 9)
    if need > max_bytes:
        raise ParameterError(f"the batch would store {N} runs x {M} samples = {need / 2**30:.3g} GiB, above the "
                             f"limit of {max_bytes / 2**30:.3g} GiB; coarsen dt_out, split the batch, or raise "
                             "max_bytes")


def simulate_batch(x0, t_final: float, *, plant_params: Any = None, controller_params: Any = None,
                   gains: Any = None, reference: Reference | None = None, ref_params: Any = None,
                   terminal_tol: Any = 0.0, release: float = 10.0, plant: str = "reduced",
                   plant_options: Any = None, dt_out: float = 0.01, t_eval=None,
                   options: EngineOptions = EngineOptions(), max_bytes: int = MAX_BATCH_BYTES) -> BatchResult:
    """N closed-loop runs in parallel on the compiled engine.

    Parameters
    ----------
    x0 : array (N, 5)
        Initial states ``(q1, q2, q3, v1, v2)`` (on the constraint for the constrained plant).
    plant_params, controller_params : AUVParams, list of AUVParams, or array (1 or N, 15)
        Packed parameters (``AUVParams.to_array()``, 15 columns) of the plant
        and of the controller's model; default the paper's values for both.
        Rows are checked: positive inertias, consistent reciprocals.
    gains : Gains, list of Gains, or array (1 or N, 7)
        Packed gains (``Gains.to_array()``); K1 must have a positive-definite
        symmetric part and k2, k3, k4 must be positive.
    reference : Reference
        Fixes the family (point, circle, lemniscate, spline) and default parameters;
        ``ref_params`` (1 or N rows) overrides them per run.
    terminal_tol : float or array (N,)
        ``> 0`` enables TerminalHold with that tolerance (per run); 0 disables.
    plant : {"reduced", "constrained", "unconstrained"}
    plant_options : PlantOptions, list of PlantOptions, or array (1 or N, 11)
        Thrust limits, actuator lag, measurement noise (with its seed) and
        current per run (:meth:`PlantOptions.to_array` layout); default none.
    max_bytes : int
        Refuse (before any run) a batch whose stored samples would take more
        memory than this (default :data:`MAX_BATCH_BYTES`, 4 GiB).

    Returns
    -------
    BatchResult
        Never raises per run: each run has its status.
    """
    X0 = _rows("x0", x0, None, 5)
    N = X0.shape[0]
    if plant not in engine.PLANT_KINDS:
        raise ParameterError(f"plant must be one of {sorted(engine.PLANT_KINDS)} (got {plant!r})")
    pk = engine.PLANT_KINDS[plant]
    default = AUVParams().to_array()
    PP = _check_param_rows("plant_params", _rows("plant_params", _pack(
        plant_params if plant_params is not None else default, AUVParams, N_PACKED_PARAMS), N, N_PACKED_PARAMS))
    PC = _check_param_rows("controller_params", _rows("controller_params", _pack(
        controller_params if controller_params is not None else default, AUVParams, N_PACKED_PARAMS), N,
        N_PACKED_PARAMS))
    GG = _check_gain_rows("gains", _rows("gains", _pack(gains if gains is not None else Gains(), Gains,
                                                        N_PACKED_GAINS), N, N_PACKED_GAINS))
    if reference is None:
        raise ParameterError("simulate_batch needs a reference (it fixes the family)")
    rk, rp0 = reference_kind(reference)
    RP = _rows("ref_params", ref_params if ref_params is not None else rp0, N, rp0.size)
    TOL = _tolerances(terminal_tol, N)
    if np.any(TOL > 0) and rk != 0:
        raise ParameterError("terminal_tol > 0 needs a point reference")
    if isinstance(release, bool) or not isinstance(release, (int, float)) or not (math.isfinite(release)
                                                                                 and release > 1):
        raise ParameterError(f"release must be a number > 1 (got {release!r})")
    REL = np.full(N, float(release))
    PO = _option_rows(plant_options, N)
    grid = _grid(t_final, dt_out, t_eval)
    if pk >= 1:
        X0 = np.column_stack([X0[:, :4], np.zeros(N), X0[:, 4]])
    if np.any(PO[:, O_TAU] > 0):
        X0 = np.column_stack([X0, np.zeros((N, 2))])       # lag states start at rest
    nx = X0.shape[1]
    full = lambda a: _per_run(a, N)  # noqa: E731
    M = grid.size
    _check_size(N, M, nx, max_bytes)
    X = np.zeros((N, M, nx))
    MODE = np.zeros((N, M), np.int8)
    Q3H = np.zeros((N, M))
    INFO = np.zeros((N, len(engine.INFO_FIELDS)))
    NDONE = np.zeros(N, np.int64)
    _kernels()["batch"](options.method_id, X0, pk, full(PP), full(PC), full(GG), rk, full(RP), full(PO), TOL,
                        REL, grid,
                        options.rtol, options.atol, options.h, int(options.max_steps), options.bound,
                        X, MODE, Q3H, INFO, NDONE)
    inputs = {"x0": X0, "plant_params": PP, "controller_params": PC, "gains": GG, "ref_kind": rk,
              "ref_params": RP, "terminal_tol": TOL, "plant_options": PO}
    return BatchResult(grid, X, MODE, Q3H, INFO, NDONE, pk, inputs)
