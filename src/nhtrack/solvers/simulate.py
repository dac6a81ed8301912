"""``simulate``: where plant, controller, reference, loop options and integrator meet.

The integrator picks the path: a :class:`~nhtrack.solvers.scipy_ivp.ScipyIntegrator`
(the default for ODE plants), :class:`~nhtrack.solvers.compiled.EngineOptions`
(the compiled engine) or an :class:`~nhtrack.solvers.dae.IdasIntegrator` (the
default for DAE plants). All three integrate the same closed loop
(:func:`nhtrack.loop.compose.compose`) and return the same
:class:`~nhtrack.results.SimResult`.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ParameterError, SimulationError
from ..loop.compose import ClosedLoop, compose
from ..protocols import Integrator, reference_values
from ..references.user import as_reference
from ..results import SimResult
from .dae import IdasIntegrator
from .grid import MAX_SAMPLES, check_grid, output_grid
from .scipy_ivp import ScipyIntegrator

__all__ = ["simulate", "run"]


def run(loop: ClosedLoop, x0: Any, t_final: float | None = None, *, dt_out: float = 0.01,
        t_eval: np.ndarray | None = None, integrator: Any = None, divergence_bound: float = 1e6,
        raise_on_failure: bool = False, max_samples: int = MAX_SAMPLES, progress: bool = False,
        meta: dict[str, Any] | None = None) -> SimResult:
    """One run of a composed loop (see :func:`simulate` for the parameters)."""
    if not isinstance(loop, ClosedLoop):
        raise ParameterError(f"run needs a ClosedLoop (nhtrack.compose(...)); got {type(loop).__name__}")
    if t_eval is not None:
        grid = check_grid(t_eval)
    elif t_final is None:
        raise ParameterError("give t_final (or t_eval)")
    else:
        grid = output_grid(t_final, dt_out, max_samples=max_samples)
    y0 = loop.initial_state(x0)
    if np.max(np.abs(y0)) > divergence_bound:
        raise ParameterError(f"x0 is beyond the divergence bound {divergence_bound:g} (max |x_i| = "
                             f"{np.max(np.abs(y0)):.3g}); start nearer (or raise simulate's divergence_bound)")
    is_dae = loop.plant.is_dae
    if integrator is None:
        integrator = IdasIntegrator() if is_dae else ScipyIntegrator()
    if is_dae and not (isinstance(integrator, Integrator) and integrator.solves_dae):
        raise ParameterError("a DAE plant needs an IdasIntegrator (got "
                             f"{type(integrator).__name__}); pass integrator=IdasIntegrator(rtol, atol)")
    if not is_dae and not (isinstance(integrator, Integrator) and not integrator.solves_dae):
        raise ParameterError(f"plant {loop.plant.name!r} is an ODE: pass a ScipyIntegrator or EngineOptions "
                             f"(got {type(integrator).__name__})")
    res = integrator.integrate(loop, x0, grid, divergence_bound=divergence_bound, progress=progress, meta=meta)
    if not res.ok and loop.reference.compilable:
        res.message += _reference_trouble(loop.reference, res.t_stop, grid, divergence_bound)
    if raise_on_failure and not res.ok:
        raise SimulationError(f"{res.status.name}: {res.message}")
    return res


def _reference_trouble(reference: Any, t_stop: float, grid: np.ndarray, bound: float) -> str:
    """Why a failed run may have failed: its reference leaves its domain (or blows up) between the last
    sample reached and the next one; "" if the reference is finite and moderate there."""
    if not np.isfinite(t_stop):
        return ""
    after = grid[grid > t_stop]
    t_next = float(after[0]) if after.size else t_stop
    for t in np.linspace(t_stop, max(t_next, t_stop), 101):
        try:
            values = reference_values(reference, t)
        except (ValueError, ZeroDivisionError, OverflowError, ArithmeticError):
            values = (float("nan"),)
        if not all(math.isfinite(v) and abs(v) <= bound for v in values):
            return (f"; the reference {reference.name!r} is not finite (or beyond {bound:g}) near t={t:.6g}: it "
                    "may have left its domain there")
    return ""


def simulate(plant: Any, controller: Any, reference: Any, x0: Any, t_final: float | None = None, *,
             dt_out: float = 0.01, t_eval: np.ndarray | None = None, integrator: Any = None,
             plant_options: Any = None, divergence_bound: float = 1e6, raise_on_failure: bool = False,
             max_samples: int = MAX_SAMPLES, progress: bool = False,
             meta: dict[str, Any] | None = None) -> SimResult:
    """Simulate one closed loop from ``t = 0`` to ``t_final``.

    Parameters
    ----------
    plant : Plant
        The vehicle (its own parameters): an AUV plant, a generated plant of the
        symbolic toolkit, or any object implementing :class:`nhtrack.protocols.Plant`.
    controller : Controller
        The law, its model of the vehicle and its terminal policy.
    reference : Reference or callable
        ``t -> (y, y', y'', y''')`` (a Python callable runs on the SciPy path only).
    x0 : array_like
        ``(q1, q2, q3, v1, v2)``; the ``(q, eta)`` plants also accept ``(q, eta)``.
    t_final, dt_out : float
        Horizon and output spacing; or give ``t_eval`` (increasing, from 0).
    integrator : ScipyIntegrator, EngineOptions or IdasIntegrator
        The path and its tolerances (default: SciPy DOP853 at rtol 1e-9, atol
        1e-12; for a DAE plant, IDAS at rtol 1e-8, atol 1e-10).
    plant_options : PlantOptions
        Actuator limits and lag, measurement noise, a current.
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
        taken more than 2 s (SciPy path).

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
    loop = compose(plant, controller, as_reference(reference), plant_options)
    return run(loop, x0, t_final, dt_out=dt_out, t_eval=t_eval, integrator=integrator,
               divergence_bound=divergence_bound, raise_on_failure=raise_on_failure, max_samples=max_samples,
               progress=progress, meta=meta)
