"""The sampled loop: a law stepped at a fixed rate with a zero-order hold, the plant integrated between samples.

:class:`SampledIntegrator` is an :class:`~nhtrack.protocols.Integrator`
(``simulate(..., integrator=SampledIntegrator(0.01))``, the CLI's
``--sample-time``). At each sample ``t_k = k dt`` the law reads the
measurement (with the sensors' noise, if any) and commands the inputs
(:class:`~nhtrack.loop.sampled.SampledLaw`, or the exported C law of
:class:`~nhtrack.export.binding.CompiledLaw`: software in the loop); the
plant, its actuators and the current then run over ``[t_k, t_k+1]`` under the
held command, by ``substeps`` fixed steps of the classical RK4
(:data:`~nhtrack.solvers.tableaux.RK4`): a fixed method, so that two laws that
differ by rounding give runs that differ by rounding. The output grid must
be made of samples (``dt_out`` a multiple of the sample time).

A sampled law is an object with ``start(t0, m0)``, ``step(m, r) -> (status,
u, diag)``, its states ``xc`` and ``cs``, and ``has_reference`` (it evaluates
its own reference: the loop passes ``r = None``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..loop.sampled import STEP_ERRORS, SampledLaw
from ..status import Status
from .tableaux import RK4

__all__ = ["SampledIntegrator", "sample_indices"]


def sample_indices(grid: np.ndarray, dt: float) -> np.ndarray:
    """The sample number of each output time (``grid`` from 0 in multiples of ``dt``), or a one-line error."""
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
        The law to step in place of a :class:`~nhtrack.loop.sampled.SampledLaw` of the loop's controller:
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
        dt = math.nan if isinstance(self.sample_time, bool) else float(self.sample_time)
        if not (math.isfinite(dt) and dt > 0):
            raise ParameterError(f"SampledIntegrator.sample_time must be a positive number of seconds (got "
                                 f"{self.sample_time!r})")
        object.__setattr__(self, "sample_time", dt)
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise ParameterError(f"SampledIntegrator.substeps must be a whole number >= 1 (got {self.substeps!r})")

    def integrate(self, loop: Any, x0: Any, grid: np.ndarray, *, divergence_bound: float = 1e6,
                  progress: bool = False, meta: dict[str, Any] | None = None) -> Any:
        if loop.plant.is_dae:
            raise ParameterError("a sampled law drives an ODE plant; the DAE plant runs on IDAS only")
        ks = sample_indices(np.asarray(grid, dtype=float), self.sample_time)
        law = self.law if self.law is not None else SampledLaw(loop.controller, loop.reference, self.sample_time)
        return _SampledRun(loop, law, self, ks, grid).run(loop.initial_state(x0), divergence_bound, meta)


class _SampledRun:
    """One sampled run as it advances: the samples written so far."""

    def __init__(self, loop: Any, law: Any, options: SampledIntegrator, ks: np.ndarray, grid: np.ndarray) -> None:
        self.loop, self.law, self.options, self.ks, self.grid = loop, law, options, ks, grid
        self.fns, self.a = loop.python_functions(), loop.args
        n = grid.size
        self.X = np.empty((n, loop.n_state))
        self.CS = np.zeros((n, loop.n_discrete))
        self.OUT = np.empty((n, len(loop.output_names)))
        self.row = [0.0] * self.OUT.shape[1]
        self.j = 0
        self.n_rhs = 0

    def run(self, y0: np.ndarray, bound: float, meta: dict[str, Any] | None) -> Any:
        status, message, t_stop = self._advance(list(map(float, y0)), bound)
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
        self.fns.output_row(t, list(self.X[j]), u, diag, self.a, self.row)
        self.OUT[j] = self.row
        self.j += 1

    def _hold(self, t: float, y: list, u: tuple) -> list:
        """``y`` one sample later under the held ``u``: ``substeps`` steps of the tableau."""
        tb, n = RK4, self.options.substeps
        h = self.options.sample_time / n
        f, a = self.fns.held_rhs, self.a
        for i in range(n):
            ts = t + i * h
            k = [f(ts, y, u, a)]
            for s in range(1, tb.stages):
                ys = [yv + h * sum(float(tb.A[s, l]) * k[l][c] for l in range(s)) for c, yv in enumerate(y)]
                k.append(f(ts + float(tb.C[s]) * h, ys, u, a))
            y = [yv + h * sum(float(tb.B[l]) * k[l][c] for l in range(tb.stages)) for c, yv in enumerate(y)]
            self.n_rhs += tb.stages
        return y
