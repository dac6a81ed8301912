"""Output grids: sized before anything is allocated, checked at the boundary."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..validate import is_real, vector

__all__ = ["output_grid", "check_grid", "real_number", "MAX_SAMPLES"]

#: default largest number of output samples of one run (about 0.4 GB in memory, 0.4 GB of CSV)
MAX_SAMPLES = 1_000_000


def real_number(name: str, value: Any) -> float:
    """``value`` as a float; strings and booleans are refused with a message naming ``name``."""
    if not is_real(value):
        raise ParameterError(f"{name} must be a real number (got {value!r})")
    return float(value)


def output_grid(t_final: float, dt_out: float, t0: float = 0.0, *, max_samples: int = MAX_SAMPLES,
                fix: str = "raise max_samples (CLI --max-samples) or coarsen dt_out") -> np.ndarray:
    """Uniform grid ``t0, t0 + dt, ..., t_final`` (t_final always included).

    The size is computed first, in Python integers: a grid of more than
    ``max_samples`` points is refused before anything is allocated.

    Examples
    --------
    >>> output_grid(1.0, 0.25).tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    >>> output_grid(1e12, 0.01)
    Traceback (most recent call last):
    ...
    nhtrack.errors.ParameterError: t_final / dt_out asks for 100000000000001 samples, above the limit of 1000000; raise max_samples (CLI --max-samples) or coarsen dt_out
    """
    t_final, dt_out = real_number("t_final", t_final), real_number("dt_out", dt_out)
    if not (math.isfinite(t_final) and t_final > t0):
        raise ParameterError(f"t_final must be finite and > {t0} (got {t_final})")
    if not (math.isfinite(dt_out) and dt_out > 0):
        raise ParameterError(f"dt_out must be positive and finite (got {dt_out})")
    ratio = (t_final - t0) / dt_out
    if not ratio + 1 <= max_samples:
        asked = f"{int(ratio) + 1}" if ratio < 1e15 else f"{ratio:.3g}"
        raise ParameterError(f"t_final / dt_out asks for {asked} samples, above the limit of {max_samples}; "
                             f"{fix}")
    n = int(math.floor(ratio + 1e-9))
    g = t0 + dt_out * np.arange(n + 1)
    if t_final - g[-1] > 1e-9 * dt_out:
        g = np.append(g, t_final)
    g[-1] = min(g[-1], t_final)
    return g


def check_grid(t_eval) -> np.ndarray:
    """``t_eval`` as an output grid: finite, strictly increasing, from 0 (it replaces t_final and dt_out)."""
    g = vector(t_eval, "t_eval")
    if g.size < 2 or not np.all(np.isfinite(g)) or np.any(np.diff(g) <= 0) or g[0] != 0.0:
        raise ParameterError("t_eval must be finite, strictly increasing, start at 0 and have >= 2 points")
    return g
