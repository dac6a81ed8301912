"""One result type with named time series, a status and exports."""
from __future__ import annotations

import csv
import dataclasses
import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..fileio import atomic_write

__all__ = ["Status", "SimResult", "CSV_COLUMNS", "TrackingVerdict", "DEFAULT_TRACKING_TOL"]

#: |e1| [m] below which a run that reached its horizon counts as tracking (:meth:`SimResult.tracking`)
DEFAULT_TRACKING_TOL = 1e-2

#: Exact column order of :meth:`SimResult.to_csv` (relied upon by later tools).
CSV_COLUMNS = ("t", "q1", "q2", "q3", "v1", "v2", "eta2", "e1x", "e1y", "uhat1", "uhat2",
               "ubar1", "ubar2", "u1", "u2", "lambda", "theta", "V")


class Status(enum.IntEnum):
    """Outcome of a run. Batches store the integer value per run."""

    OK = 0
    DIVERGED = 1      # state left the divergence bound or became non-finite
    SINGULAR = 2      # the law is undefined (|w| = 0 in tracking mode)
    MAX_STEPS = 3     # step budget exhausted
    FAILED = 4        # the integrator gave up (step size underflow), or the reference failed


class TrackingVerdict(NamedTuple):
    """Did the vehicle track? Separate from :class:`Status`, which is about the integration.

    ``converged``: the run reached its horizon (status OK) and ended with
    ``|e1| < tol``; ``settling_time``: first time after which ``|e1|`` stays
    below ``tol`` (nan if it never does).
    """

    converged: bool
    final_e1: float
    tol: float
    settling_time: float

    def __str__(self) -> str:
        if self.converged:
            return (f"converged: final |e1| = {self.final_e1:.3g} m < {self.tol:g} m "
                    f"(settled at t = {self.settling_time:.4g} s)")
        return f"NOT converged: final |e1| = {self.final_e1:.3g} m (tolerance {self.tol:g} m)"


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

    @classmethod
    def finite(cls, **fields: Any) -> SimResult:
        """Build a result from its series, keeping only the samples where every series is finite.

        The first sample with a non-finite value (in the state or in any
        controller output) ends the result there: the run gets a failure status
        (``DIVERGED`` if the state is not finite, else ``SINGULAR``), a message
        naming the series, and ``t_stop`` at that sample. A result therefore
        never holds NaN or inf.
        """
        series = {f.name: fields[f.name] for f in dataclasses.fields(cls)
                  if isinstance(fields.get(f.name), np.ndarray) and fields[f.name].ndim >= 1}
        n = fields["t"].size
        bad_at, bad_name = n, ""
        for name, a in series.items():
            ok = np.isfinite(a) if a.ndim == 1 else np.all(np.isfinite(a), axis=tuple(range(1, a.ndim)))
            i = int(np.argmin(ok)) if not ok.all() else n
            if i < bad_at:
                bad_at, bad_name = i, name
        if bad_at == n:
            return cls(**fields)
        state = bad_name in ("q", "v", "eta2")
        t_bad = float(fields["t"][bad_at])
        out = {k: (v[:bad_at] if k in series else v) for k, v in fields.items()}
        if fields.get("status", Status.OK) == Status.OK:
            out["status"] = Status.DIVERGED if state else Status.SINGULAR
            what = "the state" if state else "the control law"
            out["message"] = f"{what} gave a non-finite {bad_name} at t={t_bad:.6g}"
            out["t_stop"] = t_bad
        return cls(**out)

    @property
    def ok(self) -> bool:
        return self.status == Status.OK

    def tracking(self, tol: float = DEFAULT_TRACKING_TOL) -> TrackingVerdict:
        """The tracking verdict at tolerance ``tol`` [m] (see :class:`TrackingVerdict`).

        Examples
        --------
        >>> from nhtrack import *
        >>> res = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 15.0)
        >>> v = res.tracking(); v.converged, round(v.settling_time, 1)
        (True, 6.2)
        """
        if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
            raise ValueError(f"tracking tol must be a positive length in m (got {tol!r})")
        from ..analysis.metrics import settling_time
        e = self.e1_norm
        if e.size == 0:
            return TrackingVerdict(False, float("nan"), float(tol), float("nan"))
        ts = settling_time(self.t, e, tol)
        return TrackingVerdict(bool(self.ok and e[-1] < tol), float(e[-1]), float(tol), ts)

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
        The file is replaced atomically: an interrupted write leaves the old
        file as it was.
        """
        path = Path(path)
        cols = self.columns()
        data = np.column_stack([cols[c] for c in CSV_COLUMNS])
        with atomic_write(path, "w", newline="") as fh:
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
