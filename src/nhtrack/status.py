"""The one status enum of every path (SciPy, compiled single and batch, IDAS)."""
from __future__ import annotations

import enum

__all__ = ["Status", "OK", "DIVERGED", "SINGULAR", "MAX_STEPS", "FAILED", "REACHED", "STATUS_TEXT", "SUCCESS",
           "RESOLUTION"]


class Status(enum.IntEnum):
    """Outcome of a run. Batches store the integer value per run."""

    OK = 0
    DIVERGED = 1      # the state left the divergence bound or became non-finite
    SINGULAR = 2      # the law is undefined or gave a non-finite value (|w| = 0 for the geometric law)
    MAX_STEPS = 3     # the step budget was exhausted
    FAILED = 4        # the integrator gave up (step size underflow), or a component (a reference) failed
    REACHED = 5       # the target of a point reached to the solver's resolution, where the law has no value


#: the integer codes, as the compiled kernels use them
OK, DIVERGED, SINGULAR, MAX_STEPS, FAILED, REACHED = (int(s) for s in Status)

#: the statuses of a run that ended as it should: the horizon, or the target reached (``SimResult.ok``)
SUCCESS = frozenset({Status.OK, Status.REACHED})

#: what a status means, for messages
STATUS_TEXT = {Status.DIVERGED: "state diverged", Status.SINGULAR: "control law undefined or not finite",
               Status.MAX_STEPS: "step budget exhausted", Status.FAILED: "step size underflow",
               Status.REACHED: "target reached to within the solver's resolution"}

#: The constant ``c`` of the resolution stop (:func:`nhtrack.loop.hot.loop_resolved`): a run of a law that has
#: no value at the target of a point (the geometric law as printed) ends with ``REACHED`` once
#: ``|e1| <= c eps max(1, |y_r|) / atol``. Measured by benchmarks/bench_point.py on the points (5, -5) and
#: (50, 20), gains (1, 5, 25, 10) and (2, 8, 40, 14), rtol 1e-6 and 1e-9, atol 1e-12 to 1e-6: 3,000 steps of
#: the explicit Runge-Kutta methods reach 0.002-0.0045 of that unit (the steps shrink with ``|e1|``), 5,000 IDAS
#: steps per output chunk 0.14-2.0 of it. The stop comes before both: at 0.005 (about 2,300 steps for the
#: paper's point at the CLI's tolerances) and 3. "explicit" serves the engine's adaptive methods and SciPy's
#: RK45 and DOP853, "implicit" IDAS; SciPy's RK23, Radau, BDF and LSODA (not measured) and fixed steps (which
#: do not collapse) have no stop.
RESOLUTION = {"explicit": 0.005, "implicit": 3.0}
