"""The compiled engine's Python side: :class:`EngineOptions`, one run, and N runs in parallel.

Examples
--------
>>> from nhtrack import CircleReference, GeometricController, ReducedPlant
>>> res = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 20.0)
>>> res.status.name, bool(res.e1_norm[-1] < 1e-6)
('OK', True)
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..backend import bind_used, jit
from ..errors import ParameterError
from ..loop.compose import ClosedLoop, compose
from ..loop.options import MAX_SEED
from ..results import BatchResult, SimResult, status_message
from ..validate import integer, is_real, real_array
from . import engine
from .engine import INFO_FIELDS
from ..status import Status
from .grid import check_grid, output_grid
from .tableaux import Tableau, method_tableau

__all__ = ["EngineOptions", "Kernels", "kernels", "simulate_fast", "run_compiled", "Runner", "one_record", "simulate_batch", "MAX_BATCH_BYTES",
           "SERIAL_RUNS"]

#: default largest memory of a batch's stored samples (states and discrete states) [bytes]
MAX_BATCH_BYTES = 4 * 2**30


@dataclass(frozen=True)
class EngineOptions:
    """The compiled engine's integrator.

    Parameters
    ----------
    method : {"vern7", "dp5", "dop853", "rk4", "tsit5"} or Tableau
        A method of :data:`nhtrack.solvers.tableaux.TABLEAUX`: adaptive
        Verner 7(6) (the default: the fewest evaluations at error 1e-6 and below on the circle's
        batches, benchmarks/bench_peers.py), Dormand-Prince 5(4) (SciPy RK45's error control),
        adaptive DOP853, fixed-step RK4, or adaptive Tsitouras 5(4); or a
        :class:`~nhtrack.solvers.tableaux.Tableau` of your own (it checks itself when built; its
        kernels compile anew).
    rtol, atol : float
        Tolerances of the adaptive methods.
    h : float
        The fixed method's step (the largest; shortened so that every output
        time is hit). For the adaptive methods: the largest step (default inf).
    max_steps : int
    bound : float
        Divergence bound on ``max |y_i|``.
    """

    method: str = "vern7"
    rtol: float = 1e-8
    atol: float = 1e-10
    h: float | None = None
    max_steps: int = 2_000_000
    bound: float = 1e6

    def __post_init__(self) -> None:
        method_tableau(self.method)
        for k in ("rtol", "atol", "bound"):
            v = getattr(self, k)
            if not (is_real(v) and math.isfinite(v) and v > 0):
                raise ParameterError(f"EngineOptions.{k} must be a positive finite number (got {v!r})")
        if self.h is not None and not (is_real(self.h) and math.isfinite(self.h) and self.h > 0):
            raise ParameterError(f"EngineOptions.h must be a positive finite step in s (got {self.h!r})")
        integer("EngineOptions", "max_steps", self.max_steps)
        if self.max_steps > 2**62:
            raise ParameterError(f"EngineOptions.max_steps must be at most 2**62 (got {self.max_steps})")
        if self.rtol >= 1:
            raise ParameterError(f"EngineOptions.rtol must be < 1 (got {self.rtol}); it is a relative error")

    solves_dae: ClassVar[bool] = False

    def integrate(self, loop: ClosedLoop, x0, grid: np.ndarray, *, divergence_bound: float = 1e6,
                  progress: bool = False, meta: dict[str, Any] | None = None) -> SimResult:
        """One run on the compiled engine (the :class:`~nhtrack.protocols.Integrator` of :func:`nhtrack.simulate`)."""
        res = run_compiled(loop, x0, grid, self.replace_bound(divergence_bound))
        res.meta.update(meta or {})
        return res

    def replace_bound(self, bound: float) -> EngineOptions:
        """These options with the divergence bound of :func:`nhtrack.simulate` (its own default is 1e6)."""
        return self if bound == self.bound else dataclasses.replace(self, bound=float(bound))

    @property
    def h_max(self) -> float:
        if self.h is not None:
            return float(self.h)
        return math.inf if self.tableau.adaptive else 0.01

    @property
    def tableau(self) -> Tableau:
        """The method's :class:`~nhtrack.solvers.tableaux.Tableau` (``method`` is a name or one)."""
        return method_tableau(self.method)


@functools.lru_cache(maxsize=64)
def _cached_grid(t_final: float, dt_out: float) -> np.ndarray:
    return output_grid(t_final, dt_out)             # (writable, as every grid the kernels see: one typing)


def _grid(t_final, dt_out, t_eval) -> np.ndarray:
    if t_eval is not None:
        return check_grid(t_eval)
    from .grid import real_number
    return _cached_grid(real_number("t_final", t_final), real_number("dt_out", dt_out))


#: a batch of at most this many runs runs them one after the other on the single-run kernel (the very machine
#: code the parallel kernel calls, so bitwise the same): threads gain a few ms on so few runs, and compiling the
#: parallel kernels costs 3-5 s per loop
SERIAL_RUNS = 4


@dataclass(frozen=True)
class Kernels:
    """The engine compiled for one loop and one method (each compiled at its first call)."""

    integrate: Any
    integrate_row: Any
    integrate_batch: Any
    outputs_row: Any
    metrics_batch: Any
    run_metrics: Any

    def batch(self, Y0, A, grid, options, X, CS, INFO, NDONE) -> None:
        """Every run of a batch: in parallel, or one after the other for :data:`SERIAL_RUNS` runs or fewer."""
        steps = (options.rtol, options.atol, options.h_max, int(options.max_steps), options.bound)
        if Y0.shape[0] > SERIAL_RUNS:
            self.integrate_batch(Y0, A, grid, *steps, X, CS, INFO, NDONE)
            return
        for i in range(Y0.shape[0]):
            NDONE[i] = self.integrate_row(Y0[i], A, i, grid, *steps, X[i], CS[i], INFO[i])

    def metrics(self, X, CS, NDONE, STATUS, grid, A, t_transient, tol, OUT) -> None:
        """Every run's metrics, in parallel or (as :meth:`batch`) one after the other."""
        if X.shape[0] > SERIAL_RUNS:
            self.metrics_batch(X, CS, NDONE, STATUS, grid, A, t_transient, tol, OUT)
            return
        for i in range(X.shape[0]):
            self.run_metrics(X[i], CS[i], NDONE[i], STATUS[i], grid, A[i], t_transient, tol, OUT[i])


def kernels(loop: ClosedLoop, method: str | Tableau = "vern7") -> Kernels:
    """The engine for ``loop`` and ``method`` (a name of :data:`nhtrack.solvers.tableaux.TABLEAUX`, or a
    :class:`~nhtrack.solvers.tableaux.Tableau`): the kernels of :mod:`nhtrack.solvers.engine` with the loop's
    names (:meth:`ClosedLoop.kernel_names`) and the method's tableau bound, compiled once per process and
    cached on disk (a tableau's numbers are compiled in, so another tableau compiles anew)."""
    cache = loop.__dict__.setdefault("_kernels", {})
    tab = method_tableau(method, "the method")
    key = tab.fingerprint
    if key not in cache:
        names = dict(loop.kernel_names(), **tab.constants(),
                     RESOLVES=loop.resolves and tab.adaptive)     # a fixed step does not collapse
        cache[key] = Kernels(jit(bind_used(engine.integrate, names)), jit(bind_used(engine.integrate_row, names)),
                             jit(bind_used(engine.integrate_batch, names), parallel=True),
                             jit(bind_used(engine.outputs_row, names)),
                             jit(bind_used(engine.metrics_batch, names), parallel=True),
                             jit(bind_used(engine.run_metrics, names)))
    return cache[key]


def run_compiled(loop: ClosedLoop, x0, grid: np.ndarray, options: EngineOptions = EngineOptions(),
                 a: Any = None, lazy: bool = False) -> SimResult:
    """One run of ``loop`` on the compiled engine, as a :class:`SimResult`; ``lazy``: its output rows are
    computed when a series other than ``x`` is first read (:meth:`SimResult.with_lazy_outputs`)."""
    _check_engine_options(options, "run_compiled")
    A = loop.record_row if a is None else one_record(loop, a, "run_compiled")
    return _run(loop, kernels(loop, options.method), loop.initial_state(x0), A, grid, options, lazy)


def one_record(loop: ClosedLoop, args: Any, owner: str) -> np.ndarray:
    """``args`` (a row of ``loop.args_for(...)``, or a one-row ``loop.records(...)``) as the one-row record array
    the single-run kernels take, its options checked as a batch's are; a one-line error otherwise."""
    if isinstance(args, loop.Args):
        A = loop.records([args])
    elif isinstance(args, np.ndarray) and args.dtype == loop.Args.dtype and args.size == 1:
        A = np.array(args.reshape(1))
    else:
        raise ParameterError(f"{owner}: args must be a row of loop.args_for(...) or a one-row loop.records(...) of "
                             f"this loop (got {type(args).__name__})")
    _check_options(loop, A["options"])
    return A


def _check_loop(loop: Any, owner: str) -> None:
    if not isinstance(loop, ClosedLoop):
        raise ParameterError(f"{owner} needs a ClosedLoop (nhtrack.compose(plant, controller, reference)); "
                             f"got {type(loop).__name__}")


def _check_horizon(t_final: Any, t_eval: Any, owner: str) -> None:
    if t_final is None and t_eval is None:
        raise ParameterError(f"{owner} needs t_final (or t_eval)")


def _check_engine_options(options: Any, owner: str) -> None:
    if not isinstance(options, EngineOptions):
        raise ParameterError(f"{owner}: options must be EngineOptions(...) (got {type(options).__name__}); "
                             "the method goes in EngineOptions(method=...)")


def _run(loop: ClosedLoop, k: Kernels, y0: np.ndarray, A: np.ndarray, grid: np.ndarray, options: EngineOptions,
         lazy: bool) -> SimResult:
    """One run with the parameters of the one-row record array ``A``."""
    M = grid.size
    X = np.empty((M, y0.size))
    CS = np.zeros((M, loop.n_discrete))
    info = np.zeros(len(INFO_FIELDS))
    n = int(k.integrate_row(y0, A, 0, grid, options.rtol, options.atol, options.h_max, int(options.max_steps),
                            options.bound, X, CS, info))
    Xo = X[:n].copy() if lazy else X                     # the states the outputs read (a user may edit res.x)

    def outputs() -> np.ndarray:
        OUT = np.empty((n, len(loop.output_names)))
        k.outputs_row(Xo, CS, grid, n, A, 0, OUT)
        return OUT
    st = Status(int(info[0]))
    return loop.result(grid[:n].copy(), X[:n], CS[:n], None if lazy else outputs(), fill=outputs, status=st,
                       message=status_message(st, float(info[1])), t_stop=float(info[1]), n_steps=int(info[2]),
                       n_rhs=int(info[3]), meta={"plant": loop.plant.name, "engine": f"numba {options.tableau.name}"})


class Runner:
    """A loop composed once and run many times on the compiled engine: ``Runner(loop, t_final)(x0)``.

    The kernels, the output grid and the loop's record are looked up once; each call is
    :func:`simulate_fast` on ``loop`` (bitwise the same result, lazy outputs) without them.

    Parameters
    ----------
    loop : ClosedLoop
    t_final, dt_out, t_eval :
        The output grid, as in :func:`simulate_fast`.
    options : EngineOptions

    Examples
    --------
    >>> from nhtrack import CircleReference, GeometricController, ReducedPlant, compose
    >>> run = Runner(compose(ReducedPlant(), GeometricController(), CircleReference()), 20.0, dt_out=0.1)
    >>> [bool(abs(run([0, 0, h, 0, 0]).e1[-1]).max() < 1e-6) for h in (0.0, 1.0, 3.0)]
    [True, True, True]
    """

    def __init__(self, loop: ClosedLoop, t_final: float | None = None, *, dt_out: float = 0.01, t_eval=None,
                 options: EngineOptions = EngineOptions()) -> None:
        _check_loop(loop, "Runner")
        _check_horizon(t_final, t_eval, "Runner")
        _check_engine_options(options, "Runner")
        self.loop, self.options = loop, options
        self.grid = np.array(_grid(t_final, dt_out, t_eval))     # its own: a t_eval edited later changes nothing
        self.kernels = kernels(loop, options.method)

    def __call__(self, x0, args: Any = None) -> SimResult:
        """One run from ``x0`` (the plant's form), with the loop's parameters or the row ``args``
        (``loop.args_for(...)``)."""
        A = self.loop.record_row if args is None else one_record(self.loop, args, "Runner")
        return _run(self.loop, self.kernels, self.loop.initial_state(x0), A, self.grid, self.options, True)


def simulate_fast(plant, controller, reference, x0, t_final: float, *, dt_out: float = 0.01, t_eval=None,
                  options: EngineOptions = EngineOptions(), plant_options=None) -> SimResult:
    """:func:`nhtrack.simulate` on the compiled engine: any plant, controller and compilable reference.

    ``plant_options`` adds thrust and deflection limits, actuator lag, seeded
    measurement noise and a current (:class:`~nhtrack.loop.options.PlantOptions`).

    The result's outputs (every series but ``x``: the law's diagnostics, ``e1``, ``q``, ...) are computed
    when one is first read, bitwise those :func:`nhtrack.simulate` computes at once; a run whose outputs are
    never read costs the integration alone. Where they are not finite at a sample (the law singular
    exactly at an output time), reading one cuts the result there with status ``SINGULAR``, as
    :func:`nhtrack.simulate` would have at once (:attr:`SimResult.outputs_pending` tells whether they
    are computed).
    """
    _check_engine_options(options, "simulate_fast")
    loop = compose(plant, controller, reference, plant_options)
    return run_compiled(loop, x0, _grid(t_final, dt_out, t_eval), options, lazy=True)


def _check_size(N: int, M: int, nx: int, ncs: int, max_bytes: int) -> None:
    """Refuse a batch whose stored samples would exceed ``max_bytes`` (computed in Python ints)."""
    need = int(N) * int(M) * 8 * (int(nx) + int(ncs))
    if need > max_bytes:
        raise ParameterError(f"the batch would store {N} runs x {M} samples = {need / 2**30:.3g} GiB, above the "
                             f"limit of {max_bytes / 2**30:.3g} GiB; coarsen dt_out, split the batch, or raise "
                             "max_bytes")


def _check_options(loop: ClosedLoop, O: np.ndarray) -> None:
    """Every run's options are values :class:`PlantOptions` accepts, and ones the loop is built for.

    Records edited field by field skip :meth:`ClosedLoop.args_for`'s checks; the
    options are checked here, the plant's and controller's fields are derived
    values and are not (build rows with ``args_for`` to have them checked).
    """
    finite = {f: np.isfinite(O[f]) for f in O.dtype.names}
    checks = [("u_max", O["u_max"] > 0, "> 0"), ("delta_max", (O["delta_max"] > 0) & (O["delta_max"] <= np.pi),
                                                  "in (0, pi]"),
              *((f, finite[f] & (O[f] >= 0), "finite and >= 0") for f in ("tau", "noise_q", "noise_theta",
                                                                         "noise_v", "noise_r")),
              ("noise_dt", finite["noise_dt"] & (O["noise_dt"] > 0), "finite and > 0"),
              ("seed", (O["seed"] >= 0) & (O["seed"] <= MAX_SEED) & (O["seed"] == np.floor(O["seed"])),
               "an integer in [0, 2**53)"),
              ("current_x", finite["current_x"], "finite"), ("current_y", finite["current_y"], "finite")]
    for f, ok, what in checks:
        if not np.all(ok):
            i = int(np.argmin(ok))
            raise ParameterError(f"args['options']['{f}'] of run {i} must be {what} (got {float(O[f][i])!r}), "
                                 f"as in PlantOptions")
    noisy = sum(O[f] for f in ("noise_q", "noise_theta", "noise_v", "noise_r")) > 0
    limited = (O["u_max"] < np.inf) | (O["delta_max"] < np.pi)
    for flag, on in (("lag", O["tau"] > 0), ("noise", noisy), ("limits", limited)):
        if np.any(on) and not getattr(loop, flag):
            raise ParameterError(f"args['options'] of run {int(np.argmax(on))} asks for {flag}, which the loop "
                                 f"is not built with: compose(..., {flag}=True)")


def _initial_states(loop: ClosedLoop, x0) -> np.ndarray:
    rows = real_array(x0, "x0 (one row of numbers per run)")
    if rows.ndim != 2 or rows.shape[0] < 1:
        raise ParameterError(f"x0 must be a 2-D array, one row per run (got shape {rows.shape})")
    return np.ascontiguousarray(loop.initial_states(rows))


def simulate_batch(loop: ClosedLoop, x0, t_final: float | None = None, *, args: Any = None, dt_out: float = 0.01,
                   t_eval=None, options: EngineOptions = EngineOptions(),
                   max_bytes: int = MAX_BATCH_BYTES) -> BatchResult:
    """N runs of ``loop`` in parallel on the compiled engine (``prange`` over runs).

    Parameters
    ----------
    loop : ClosedLoop
        The composition (:func:`nhtrack.compose`); its components fix the
        structure, the runs vary their parameters.
    x0 : array (N, n)
        Initial states, one row per run (the plant's form, as in :func:`nhtrack.simulate`).
    args : structured array (N,) or list, optional
        The runs' parameters: ``loop.records(rows)`` with rows from
        ``loop.args_for(plant=..., controller=..., reference=..., options=...)``,
        or such a list of rows; fields may be edited in place as
        struct-of-arrays (``args["controller"]["gains"]["k3"] = ...``).
        Default: the loop's own parameters for every run.
    max_bytes : int
        Refuse (before any run) a batch whose stored samples would take more
        memory than this (default :data:`MAX_BATCH_BYTES`, 4 GiB).

    Returns
    -------
    BatchResult
        Never raises per run: each run has its status.
    """
    _check_loop(loop, "simulate_batch")
    _check_engine_options(options, "simulate_batch")
    Y0 = _initial_states(loop, x0)
    N = Y0.shape[0]
    if args is None:
        A = loop.records(n=N)
    elif isinstance(args, np.ndarray) and args.dtype == loop.Args.dtype:
        A = np.ascontiguousarray(np.broadcast_to(args, (N,)) if args.shape in ((), (1,)) else args)
    elif isinstance(args, (list, tuple)):
        for i, row in enumerate(args):
            if not isinstance(row, loop.Args):
                raise ParameterError(f"args[{i}] must be a row of loop.args_for(...) of this loop (got "
                                     f"{type(row).__name__})")
        A = loop.records(list(args))
    else:
        raise ParameterError("args must be loop.records(...) or a list of loop.args_for(...) rows")
    if A.shape != (N,):
        raise ParameterError(f"args has {A.shape[0] if A.ndim else 1} rows for N = {N} runs")
    _check_options(loop, A["options"])
    _check_horizon(t_final, t_eval, "simulate_batch")
    grid = _grid(t_final, dt_out, t_eval)
    _check_size(N, grid.size, Y0.shape[1], loop.n_discrete, max_bytes)
    k = kernels(loop, options.method)
    X = np.zeros((N, grid.size, Y0.shape[1]))
    CS = np.zeros((N, grid.size, loop.n_discrete))
    INFO = np.zeros((N, len(INFO_FIELDS)))
    NDONE = np.zeros(N, np.int64)
    k.batch(Y0, A, grid, options, X, CS, INFO, NDONE)
    return BatchResult(grid.copy(), X, CS, INFO, NDONE, loop, A, options.tableau.name, k)   # (the grid is cached)
