"""Golden vectors: random states and references with the Python law's outputs, for the C law to match.

:func:`golden_text` writes ``golden.txt`` of an exported library (``nhtrack
export-c ... --golden N``); the library's ``test_golden.c`` reads it, runs the C
law, guard, jump and reference on each row and reports the largest relative
difference ``|c - py| / max(1, |py|)`` (``make check``).

The draws: ``t`` in [0, 60] s; every measurement and reference value uniform
in [-3, 3] (headings in [-3, 3] rad); the continuous states at the law's
start plus uniform [-0.5, 0.5]; the discrete state, half the rows the law's
start and half the jump's from it at another random measurement (a held
heading). Rows where the Python law has no value (a division by zero) are
drawn again.

Examples
--------
>>> from nhtrack import GeometricController, CircleReference
>>> from nhtrack.export.library import CLaw
>>> text = golden_text(CLaw(GeometricController(), CircleReference()), 3, seed=1)
>>> text.splitlines()[0]
'nhtrack-golden 1 6 0 2 2 11 1 3'
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..protocols import reference_values
from .library import CLaw

__all__ = ["golden_text", "golden_rows", "MAX_ROWS"]

#: the half-width of the uniform draws of the measurement and the reference
SPREAD = 3.0
#: the most rows a golden file holds (about 60 MB of text)
MAX_ROWS = 100_000


def golden_rows(lib: CLaw, n: int, seed: int = 0) -> list[tuple[list[float], list[float]]]:
    """``n`` rows ``(inputs, outputs)``: inputs ``t, m, r, xc, cs``; outputs ``u, xc', diag, guard, jump``
    and the reference at ``t`` (if the library has one)."""
    c, s = lib.controller, lib.sizes
    p = c.hot_params()
    rng = np.random.default_rng(seed)
    x_start = np.asarray(c.initial_state(), dtype=float).reshape(s["NC"])
    cs0 = tuple(float(v) for v in c.hot_initial(p))
    rows: list[tuple[list[float], list[float]]] = []
    tries = 0
    while len(rows) < n and tries < 20 * n + 100:
        tries += 1
        t = float(rng.uniform(0.0, 60.0))
        m = tuple(float(v) for v in rng.uniform(-SPREAD, SPREAD, s["NM"]))
        r = tuple(float(v) for v in rng.uniform(-SPREAD, SPREAD, 8))
        xc = tuple(float(v) for v in x_start + rng.uniform(-0.5, 0.5, s["NC"]))
        cs = cs0
        if rng.random() < 0.5:
            other = tuple(float(v) for v in rng.uniform(-SPREAD, SPREAD, s["NM"]))
            cs = tuple(float(v) for v in c.terminal.hot_jump(t, other, r, cs0, p.terminal))
        try:
            u, dxc, diag = c.hot_law(t, m, r, xc, cs, p)
            g = c.terminal.hot_guard(t, m, r, cs, p.terminal)
            jump = c.terminal.hot_jump(t, m, r, cs, p.terminal)
            ref = reference_values(lib.reference, t) if lib.reference is not None else ()
        except (ZeroDivisionError, ValueError, OverflowError):
            continue
        out = [float(v) for v in (*u, *dxc, *diag, g, *jump, *ref)]
        if all(math.isfinite(v) for v in out):
            rows.append(([t, *m, *r, *xc, *cs], out))
    return rows


def golden_text(lib: CLaw, n: int, seed: int = 0) -> str:
    """The golden file: a header line (format 1, the sizes, the row count), then two lines per row; a
    one-line error if fewer than ``n`` draws give the Python law (and the reference) finite values."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_ROWS:
        raise ParameterError(f"--golden: give a number of rows from 1 to {MAX_ROWS:,} (got {n!r})")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"--seed: the golden draws' seed is an integer >= 0 (got {seed!r})")
    s = lib.sizes
    rows = golden_rows(lib, n, seed)
    if len(rows) < n:
        raise ParameterError(f"--golden {n}: only {len(rows)} of {20 * n + 100} random draws give the Python law, "
                             "its terminal policy and its reference finite values (t in [0, 60] s, values in "
                             "[-3, 3]); the law or the reference has no value on most of that range")
    head = (f"nhtrack-golden 1 {s['NM']} {s['NC']} {s['NCS']} {s['NU']} {s['ND']} "
            f"{int(lib.reference is not None)} {len(rows)}")
    lines = [head]
    for ins, outs in rows:
        lines.append(" ".join(f"{v:.17g}" for v in ins))
        lines.append(" ".join(f"{v:.17g}" for v in outs))
    return "\n".join(lines) + "\n"
