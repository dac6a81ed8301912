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
#: ``|e1| <= c eps max(1, |y_r|) / atol``. Measured on the paper's point (5, -5) and on (50, 20), gains
#: (1, 5, 25, 10) and (2, 8, 40, 14), rtol 1e-6 to 1e-11, atol 1e-12 to 1e-6 (benchmarks/bench_point.py):
#: the explicit Runge-Kutta methods need 3,000 steps to reach ``|e1| = 0.0032 eps |y_r| / atol`` (steps that
#: then shrink in proportion to |e1|), IDAS 5,000 per output chunk to reach ``0.2-0.4 eps |y_r| / atol``.
#: The stop comes at about 1,500 steps on the first, before IDAS's struggle on the second. "implicit" is
#: IDAS's, also taken for SciPy's Radau, BDF and LSODA (not measured there).
RESOLUTION = {"explicit": 0.005, "implicit": 1.0}
