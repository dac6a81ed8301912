"""Results with named series, a status and exports: one run (:class:`SimResult`), N runs (:class:`BatchResult`).

Every path (SciPy, the compiled engine, IDAS) builds the same result through
its :class:`~nhtrack.loop.compose.ClosedLoop`.
"""
from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Mapping, MutableMapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .fileio import atomic_write
from .solvers.status import STATUS_TEXT, Status

__all__ = ["Status", "SimResult", "BatchResult", "Series", "CSV_COLUMNS", "TrackingVerdict", "DEFAULT_TRACKING_TOL"]

#: Exact column order of :meth:`SimResult.to_csv` for the AUV under the geometric law (relied upon by tools).
CSV_COLUMNS = ("t", "q1", "q2", "q3", "v1", "v2", "eta2", "e1x", "e1y", "uhat1", "uhat2",
               "ubar1", "ubar2", "u1", "u2", "lambda", "theta", "V")

#: |e1| [m] below which a run that reached its horizon counts as tracking (:meth:`SimResult.tracking`)
DEFAULT_TRACKING_TOL = 1e-2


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



class Series(MutableMapping):
    """The named series of a run: columns of its output rows, each a view made when first read.

    ``layout`` maps a name to its columns of ``rows`` (an index, a slice or a
    list); ``own`` holds series of their own (and whatever is assigned).
    Building it costs nothing per series, which matters for a 0.2 ms run.
    """

    __slots__ = ("_rows", "_layout", "_own")

    def __init__(self, rows: np.ndarray, layout: Mapping[str, Any], own: dict[str, np.ndarray]) -> None:
        self._rows, self._layout, self._own = rows, layout, own

    def __getitem__(self, name: str) -> np.ndarray:
        own = self._own
        if name not in own:
            own[name] = self._rows[:, self._layout[name]]
        return own[name]

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        self._own[name] = value

    def __delitem__(self, name: str) -> None:
        raise TypeError("a run's series are read-only views of its output rows; assign to replace one")

    def __iter__(self) -> Iterator[str]:
        return iter(dict.fromkeys([*self._layout, *self._own]))

    def __len__(self) -> int:
        return len(set(self._layout) | set(self._own))

    def __contains__(self, name: object) -> bool:
        return name in self._own or name in self._layout

    def __repr__(self) -> str:
        return f"Series({sorted(self)})"

    def head(self, n: int) -> Series:
        """The first ``n`` samples of every series."""
        return Series(self._rows[:n], self._layout, {k: v[:n] for k, v in self._own.items()})


def _first_non_finite(series: dict[str, np.ndarray], n: int, columns: dict[str, tuple[str, ...]]):
    """``(row, name)`` of the first sample with a non-finite value, or None; ``name`` is the series', or
    the column's where ``columns`` names them."""
    if n == 0:
        return None
    first = None
    for key, a in series.items():
        ok = np.isfinite(np.asarray(a, dtype=float).reshape(n, -1))
        if ok.all():
            continue
        row = int(np.argmin(ok.all(axis=1)))
        if first is None or row < first[0]:
            name = columns[key][int(np.argmin(ok[row]))] if key in columns else key
            first = (row, name)
    return first

@dataclass
class SimResult:
    """Named time series of one closed-loop run, on the output grid.

    ``t`` and ``x`` (the loop's states, columns ``state_names``) come with
    ``signals``, the named series a user reads as attributes: ``q`` (N,3),
    ``v`` (N,2), ``e1`` (N,2), ``ubar`` (the commanded input), ``eta2``,
    ``lam`` (reaction force), ``constraint_error`` and ``mode``, then what the
    controller reports (for the geometric law: ``uhat``, ``u`` = (u1, u2) of
    (8), ``v1r``, ``q3r``, ``theta``, ``theta_dot``, ``V``, ``W``, ``w_norm``),
    ``ubar_applied`` when actuators shape the input, and every loop output as
    ``out:NAME``. When the run stopped early the series end at the last good
    sample; ``status`` says why and ``t_stop`` when. Every sample is finite.
    """

    t: np.ndarray
    x: np.ndarray
    signals: MutableMapping[str, np.ndarray] = field(default_factory=dict)
    state_names: tuple[str, ...] = ()
    status: Status = Status.OK
    message: str = ""
    t_stop: float = float("nan")
    events: list[tuple[float, int]] = field(default_factory=list)
    n_steps: int = 0
    n_rhs: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        signals = self.__dict__.get("signals")
        if signals is not None and name in signals:
            return signals[name]
        raise AttributeError(f"SimResult has no series {name!r}; it has {sorted(signals or ())}")

    @property
    def ubar_applied(self) -> np.ndarray | None:
        """The input the plant received (after limits and lag), or None when it is the command."""
        return self.signals.get("ubar_applied")

    @classmethod
    def finite(cls, *, sources: dict[str, np.ndarray] | None = None,
               source_columns: dict[str, tuple[str, ...]] | None = None, **fields: Any) -> SimResult:
        """Build a result, keeping only the samples where every series is finite.

        ``sources``, when given, are the arrays every series is a view of (the
        states, the output rows): the scan runs over them alone, and
        ``source_columns`` names their columns for the message.

        The first sample with a non-finite value (in the state or in any
        output) ends the result there: the run gets a failure status
        (``DIVERGED`` if the state is not finite, else ``SINGULAR``), a message
        naming the series, and ``t_stop`` at that sample. A result therefore
        never holds NaN or inf.
        """
        t = fields["t"]
        series = sources if sources is not None else {"x": fields["x"], **fields.get("signals", {})}
        n = t.size
        first = _first_non_finite(series, n, source_columns or {})
        if first is not None:
            bad_at, bad_name = first
            signals = fields.get("signals", {})
            signals = (signals.head(bad_at) if isinstance(signals, Series)
                       else {k: v[:bad_at] for k, v in signals.items()})
            fields = dict(fields, t=t[:bad_at], x=fields["x"][:bad_at], signals=signals)
            if fields.get("status", Status.OK) == Status.OK:
                state = bad_name in ("x", "q", "v") or bad_name.startswith("m:")
                what = "the state" if state else "the control law"
                name = bad_name.removeprefix("out:")
                fields.update(status=Status.DIVERGED if state else Status.SINGULAR, t_stop=float(t[bad_at]),
                              message=f"{what} gave a non-finite {name} at t={float(t[bad_at]):.6g}")
        return cls(**fields)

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
        from .studies.metrics import settling_time
        e = self.e1_norm
        if e.size == 0:
            return TrackingVerdict(False, float("nan"), float(tol), float("nan"))
        return TrackingVerdict(bool(self.ok and e[-1] < tol), float(e[-1]), float(tol), settling_time(self.t, e, tol))

    @property
    def drift(self) -> float:
        """``max_t |A(q) q'|``: how far the run left the constraint (0 for reduced plants)."""
        ce = self.signals.get("constraint_error")
        return float(np.max(np.abs(ce))) if ce is not None and ce.size else 0.0

    @property
    def e1_norm(self) -> np.ndarray:
        """``|e1(t)|``."""
        return np.hypot(self.e1[:, 0], self.e1[:, 1])

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns as a dict: :data:`CSV_COLUMNS` for the geometric law on the AUV, else
        ``t``, the states and every loop output."""
        s = self.signals
        if {"uhat", "u", "theta", "V"} <= s.keys() and s["q"].shape[1] == 3 and s["v"].shape[1] == 2:
            return {
                "t": self.t, "q1": s["q"][:, 0], "q2": s["q"][:, 1], "q3": s["q"][:, 2],
                "v1": s["v"][:, 0], "v2": s["v"][:, 1], "eta2": s["eta2"],
                "e1x": s["e1"][:, 0], "e1y": s["e1"][:, 1],
                "uhat1": s["uhat"][:, 0], "uhat2": s["uhat"][:, 1],
                "ubar1": s["ubar"][:, 0], "ubar2": s["ubar"][:, 1],
                "u1": s["u"][:, 0], "u2": s["u"][:, 1], "lambda": s["lam"],
                "theta": s["theta"], "V": s["V"],
            }
        cols = {"t": self.t}
        cols.update({n: self.x[:, j] for j, n in enumerate(self.state_names)})
        cols.update({k[4:]: v for k, v in s.items() if k.startswith("out:")})
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write the series to CSV (header: the :meth:`columns`).

        Only the rows computed are written; check :attr:`status` for early stops.
        The file is replaced atomically: an interrupted write leaves the old
        file as it was.
        """
        path = Path(path)
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([cols[c] for c in names]) if self.t.size else np.zeros((0, len(names)))
        with atomic_write(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            for row in data:
                w.writerow([repr(float(x)) for x in row])
        return path

    def to_pandas(self):
        """A :class:`pandas.DataFrame` indexed by t (needs pandas): the CSV columns and the other scalar series."""
        import pandas as pd
        cols = self.columns()
        df = pd.DataFrame({k: v for k, v in cols.items() if k != "t"}, index=pd.Index(self.t, name="t"))
        for k, v in self.signals.items():
            if np.ndim(v) == 1 and k not in df and not k.startswith("out:"):
                df[k] = v
        df.attrs.update(status=self.status.name, message=self.message, **self.meta)
        return df

    def summary(self) -> str:
        """One line: status, horizon and final |e1|."""
        e = self.e1_norm
        fin = f"{e[-1]:.3e}" if e.size else "n/a"
        return f"{self.status.name} t_end={self.t[-1] if self.t.size else 0:.3f} |e1|_final={fin} {self.message}".strip()


def status_message(status: Status, t_stop: float) -> str:
    """The message of a compiled run's status."""
    return "" if status == Status.OK else f"{STATUS_TEXT[status]} at t={t_stop:.6g}"


@dataclass
class BatchResult:
    """N runs of one closed loop on one output grid. Arrays have the run as first axis.

    ``X`` (N, M, n) states; ``CS`` (N, M, n_discrete) discrete states;
    ``status`` (N,) :class:`Status` values; ``t_stop``, ``n_steps``, ``n_rhs``,
    ``n_events``, ``t_event`` (N,); ``n_done`` (N,) samples written (a failed
    run's later rows are unset). ``args`` holds the runs' parameter records.
    """

    t: np.ndarray
    X: np.ndarray
    CS: np.ndarray
    info: np.ndarray
    n_done: np.ndarray
    loop: Any
    args: np.ndarray
    method: str = "dp5"

    @property
    def N(self) -> int:
        return self.X.shape[0]

    @property
    def status(self) -> np.ndarray:
        return self.info[:, 0].astype(np.int64)

    @property
    def ok(self) -> np.ndarray:
        return self.status == Status.OK

    @property
    def t_stop(self) -> np.ndarray:
        return self.info[:, 1]

    @property
    def n_steps(self) -> np.ndarray:
        return self.info[:, 2].astype(np.int64)

    @property
    def n_events(self) -> np.ndarray:
        return self.info[:, 4].astype(np.int64)

    @property
    def mode(self) -> np.ndarray:
        return self.CS[:, :, 0].astype(np.int64) if self.CS.shape[2] else np.zeros(self.X.shape[:2], np.int64)

    def outputs(self, i: int) -> np.ndarray:
        """Run ``i``'s output rows (:attr:`ClosedLoop.output_names`), from the compiled outputs kernel."""
        n = int(self.n_done[i])
        OUT = np.empty((n, len(self.loop.output_names)))
        self.loop.kernels(self.method).outputs(self.X[i], self.CS[i], self.t, n, self.args[i], OUT)
        return OUT

    def e1_norm(self) -> np.ndarray:
        """``|e1|`` (N, M); nan after a run's last sample."""
        out = np.full(self.X.shape[:2], np.nan)
        for i in range(self.N):
            o = self.outputs(i)
            out[i, :o.shape[0]] = np.hypot(o[:, 0], o[:, 1])
        return out

    def metrics(self, t_transient: float = 10.0, tol: float = 1e-3) -> dict[str, np.ndarray]:
        """Per-run metrics (:data:`nhtrack.solvers.engine.METRIC_COLUMNS`), computed in parallel.

        Adds ``status``, ``t_stop`` and ``t_event``; ``converged`` and ``visited_pi`` are bool arrays.
        """
        from .solvers.engine import METRIC_COLUMNS
        OUT = np.empty((self.N, len(METRIC_COLUMNS)))
        self.loop.kernels(self.method).metrics_batch(self.X, self.CS, self.n_done, self.status, self.t, self.args,
                                                     float(t_transient), float(tol), OUT)
        out = {name: OUT[:, j].copy() for j, name in enumerate(METRIC_COLUMNS)}
        out["converged"] = out["converged"] > 0.5
        out["visited_pi"] = out["visited_pi"] > 0.5
        out["t_event"] = self.info[:, 5].copy()
        out["status"] = self.status.copy()
        out["t_stop"] = self.t_stop.copy()
        return out

    def run(self, i: int) -> SimResult:
        """Run ``i`` as a :class:`SimResult`, with every series."""
        n = int(self.n_done[i])
        st = Status(int(self.status[i]))
        info = self.info[i]
        return self.loop.result(self.t[:n].copy(), self.X[i, :n].copy(), self.CS[i, :n].copy(), self.outputs(i),
                                status=st, message=status_message(st, float(info[1])), t_stop=float(info[1]),
                                n_steps=int(info[2]), n_rhs=int(info[3]),
                                meta={"plant": self.loop.plant.name, "engine": f"numba {self.method}"})
