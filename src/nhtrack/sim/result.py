"""One result type with named time series, a status and exports."""
from __future__ import annotations

import csv
import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Status", "SimResult", "CSV_COLUMNS"]

#: Exact column order of :meth:`SimResult.to_csv` (relied upon by later tools).
CSV_COLUMNS = ("t", "q1", "q2", "q3", "v1", "v2", "eta2", "e1x", "e1y", "uhat1", "uhat2",
               "ubar1", "ubar2", "u1", "u2", "lambda", "theta", "V")


class Status(enum.IntEnum):
    """Outcome of a run. Batches store the integer value per run."""

    OK = 0
    DIVERGED = 1      # state left the divergence bound or became non-finite
    SINGULAR = 2      # the law is undefined (|w| = 0 in tracking mode)
    MAX_STEPS = 3     # step budget exhausted
    FAILED = 4        # the integrator gave up (step size underflow)


@dataclass
class SimResult:
    """Named time series of one closed-loop run, on the output grid.

    Series (first axis is time): ``t``, ``q`` (N,3), ``v`` (N,2), ``eta2``,
    ``lam`` (reaction force), ``e1`` (N,2), ``uhat``, ``ubar``, ``u`` (N,2;
    ``u = (u1, u2)`` of (8)), ``v1r``, ``q3r``, ``theta``, ``theta_dot``, ``V``,
    ``W``, ``w_norm`` and ``mode`` (terminal mode per sample); ``ubar`` is the
    commanded value and ``ubar_applied`` what the actuator delivered (after
    the thrust limits and lag of :class:`~nhtrack.params.PlantOptions`). When the run
    stopped early the series end at the last good sample, ``status`` says why
    and ``t_stop`` when.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    eta2: np.ndarray
    lam: np.ndarray
    e1: np.ndarray
    uhat: np.ndarray
    ubar: np.ndarray
    u: np.ndarray
    v1r: np.ndarray
    q3r: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    V: np.ndarray
    W: np.ndarray
    w_norm: np.ndarray
    mode: np.ndarray
    constraint_error: np.ndarray | None = None   # A(q) q' per sample
    ubar_applied: np.ndarray | None = None       # (N,2) ubar after limits and lag, when they differ
    status: Status = Status.OK
    message: str = ""
    t_stop: float = float("nan")
    events: list[tuple[float, int]] = field(default_factory=list)
    n_steps: int = 0
    n_rhs: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == Status.OK

    @property
    def drift(self) -> float:
        """``max_t |A(q) q'|``: how far the run left the constraint (0 for reduced plants)."""
        ce = self.constraint_error
        return float(np.max(np.abs(ce))) if ce is not None and ce.size else 0.0

    @property
    def e1_norm(self) -> np.ndarray:
        """``|e1(t)|``."""
        return np.hypot(self.e1[:, 0], self.e1[:, 1])

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns as a dict, in :data:`CSV_COLUMNS` order."""
        return {
            "t": self.t, "q1": self.q[:, 0], "q2": self.q[:, 1], "q3": self.q[:, 2],
            "v1": self.v[:, 0], "v2": self.v[:, 1], "eta2": self.eta2,
            "e1x": self.e1[:, 0], "e1y": self.e1[:, 1],
            "uhat1": self.uhat[:, 0], "uhat2": self.uhat[:, 1],
            "ubar1": self.ubar[:, 0], "ubar2": self.ubar[:, 1],
            "u1": self.u[:, 0], "u2": self.u[:, 1], "lambda": self.lam,
            "theta": self.theta, "V": self.V,
        }

    def to_csv(self, path: str | Path) -> Path:
        """Write the series to CSV with the header :data:`CSV_COLUMNS`.

        Only the rows computed are written; check :attr:`status` for early stops.
        """
        path = Path(path)
        cols = self.columns()
        data = np.column_stack([cols[c] for c in CSV_COLUMNS])
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(CSV_COLUMNS)
            for row in data:
                w.writerow([repr(float(x)) for x in row])
        return path

    def to_pandas(self):
        """A :class:`pandas.DataFrame` indexed by t (needs pandas)."""
        import pandas as pd
        cols = self.columns()
        df = pd.DataFrame({k: v for k, v in cols.items() if k != "t"}, index=pd.Index(self.t, name="t"))
        df["theta_dot"], df["W"], df["v1r"], df["q3r"], df["mode"] = (
            self.theta_dot, self.W, self.v1r, self.q3r, self.mode)
        df.attrs.update(status=self.status.name, message=self.message, **self.meta)
        return df

    def summary(self) -> str:
        """One line: status, horizon and final |e1|."""
        e = self.e1_norm
        fin = f"{e[-1]:.3e}" if e.size else "n/a"
        return f"{self.status.name} t_end={self.t[-1] if self.t.size else 0:.3f} |e1|_final={fin} {self.message}".strip()
