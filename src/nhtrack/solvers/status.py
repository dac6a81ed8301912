"""The one status enum of every path (SciPy, compiled single and batch, IDAS)."""
from __future__ import annotations

import enum

__all__ = ["Status", "OK", "DIVERGED", "SINGULAR", "MAX_STEPS", "FAILED", "STATUS_TEXT"]


class Status(enum.IntEnum):
    """Outcome of a run. Batches store the integer value per run."""

    OK = 0
    DIVERGED = 1      # the state left the divergence bound or became non-finite
    SINGULAR = 2      # the law is undefined or gave a non-finite value (|w| = 0 for the geometric law)
    MAX_STEPS = 3     # the step budget was exhausted
    FAILED = 4        # the integrator gave up (step size underflow), or a component (a reference) failed


#: the integer codes, as the compiled kernels use them
OK, DIVERGED, SINGULAR, MAX_STEPS, FAILED = (int(s) for s in Status)

#: what a status means, for messages
STATUS_TEXT = {Status.DIVERGED: "state diverged", Status.SINGULAR: "control law undefined or not finite",
               Status.MAX_STEPS: "step budget exhausted", Status.FAILED: "step size underflow"}
