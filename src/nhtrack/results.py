"""Results with named series, a status and exports: one run (:class:`SimResult`), N runs (:class:`BatchResult`).

Every path (SciPy, the compiled engine, IDAS) builds the same result through
its :class:`~nhtrack.loop.compose.ClosedLoop`.
"""
from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterator, Mapping, MutableMapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np

from .errors import ParameterError
from .fileio import atomic_path
from .status import STATUS_TEXT, SUCCESS, Status
from .validate import all_finite, finite, is_real, positive

__all__ = ["Status", "SimResult", "BatchResult", "Series", "CSV_COLUMNS", "TrackingVerdict", "DEFAULT_TRACKING_TOL"]

#: Exact column order of :meth:`SimResult.to_csv` for the AUV under the geometric law (relied upon by tools).
CSV_COLUMNS = ("t", "q1", "q2", "q3", "v1", "v2", "eta2", "e1x", "e1y", "uhat1", "uhat2",
               "ubar1", "ubar2", "u1", "u2", "lambda", "theta", "V")

#: the AUV's configuration: a run of a law of the geometric family on it writes :data:`CSV_COLUMNS`
AUV_CONFIGURATION = ("q1", "q2", "q3")

#: ``|e1|`` [m] below which a run that reached its horizon counts as tracking (:meth:`SimResult.tracking`)
DEFAULT_TRACKING_TOL = 1e-2


class TrackingVerdict(NamedTuple):
    """Did the vehicle track? Separate from :class:`Status`, which is about the integration.

    ``converged``: the run ended as it should (its horizon, or a point's target reached to the solver's
    resolution: :attr:`SimResult.ok`) with ``|e1| < tol``; ``settling_time``: first time after which ``|e1|`` stays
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

    ``rows`` may be ``None`` with ``fill`` given: the rows are then computed by
    ``fill()`` when a series of the layout is first read (the engine's lazy
    outputs), and ``on_fill(rows)`` is told once they are.
    """

    __slots__ = ("_rows", "_layout", "_own", "_fill", "_on_fill")

    def __init__(self, rows: np.ndarray | None, layout: Mapping[str, Any], own: dict[str, np.ndarray],
                 fill: Callable[[], np.ndarray] | None = None,
                 on_fill: Callable[[np.ndarray], None] | None = None) -> None:
        if rows is None and fill is None:
            raise ValueError("Series needs its rows or a fill() that computes them")
        self._rows, self._layout, self._own, self._fill, self._on_fill = rows, layout, own, fill, on_fill

    @property
    def pending(self) -> bool:
        """The rows are not computed yet."""
        return self._rows is None

    def when_filled(self, callback: Callable[[np.ndarray], None]) -> None:
        """Tell ``callback(rows)`` once the rows are computed (now, if they are)."""
        if self._rows is None:
            self._on_fill = callback
        else:
            callback(self._rows)

    def rows(self) -> np.ndarray:
        """The output rows (computed now if they are pending)."""
        if self._rows is None:
            self._rows = self._fill()
            on_fill, self._fill, self._on_fill = self._on_fill, None, None
            if on_fill is not None:
                on_fill(self._rows)
        return self._rows

    def __getitem__(self, name: str) -> np.ndarray:
        own = self._own
        if name not in own:
            own[name] = self.rows()[:, self._layout[name]]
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

    def __getstate__(self) -> tuple:
        return self.rows(), self._layout, self._own

    def __setstate__(self, state: tuple) -> None:
        self._rows, self._layout, self._own = state
        self._fill = self._on_fill = None

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` samples of every series, in place (a lazy result cut when its rows are read)."""
        self._rows = self.rows()[:n]
        self._own = {k: v[:n] for k, v in self._own.items()}

    def head(self, n: int) -> Series:
        """The first ``n`` samples of every series."""
        return Series(self.rows()[:n], self._layout, {k: v[:n] for k, v in self._own.items()})


def _first_non_finite(series: dict[str, np.ndarray], n: int, columns: dict[str, tuple[str, ...]]):
    """``(row, name)`` of the first sample with a non-finite value, or None; ``name`` is the series', or
    the column's where ``columns`` names them."""
    if n == 0:
        return None
    first = None
    for key, a in series.items():
        a = np.asarray(a, dtype=float)
        if all_finite(a):
            continue
        ok = np.isfinite(a.reshape(n, -1))
        if ok.all():
            continue
        row = int(np.argmin(ok.all(axis=1)))
        if first is None or row < first[0]:
            name = columns[key][int(np.argmin(ok[row]))] if key in columns else key
            first = (row, name)
    return first


def _cut_fields(fields: dict[str, Any], bad_at: int, bad_name: str) -> dict[str, Any]:
    """A result's fields cut before sample ``bad_at``, where series ``bad_name`` is not finite: a failure status
    (``DIVERGED`` for the state, else ``SINGULAR``) unless the run had one, with the message and ``t_stop``."""
    t = fields["t"]
    out = dict(fields, t=t[:bad_at], x=fields["x"][:bad_at])
    if "signals" in fields:
        signals = fields["signals"]
        out["signals"] = (signals.head(bad_at) if isinstance(signals, Series)
                          else {k: v[:bad_at] for k, v in signals.items()})
    if out.get("status", Status.OK) == Status.OK:
        state = bad_name in ("x", "q", "v") or bad_name.startswith("m:")
        what = "the state" if state else "the control law"
        out.update(status=Status.DIVERGED if state else Status.SINGULAR, t_stop=float(t[bad_at]),
                   message=f"{what} gave a non-finite {bad_name.removeprefix('out:')} at t={float(t[bad_at]):.6g}")
    return out


def _metric_args(owner: str, t_transient: Any, tol: Any) -> tuple[float, float]:
    """``t_transient`` [s] finite, ``tol`` [m] finite and > 0, or a one-line error naming the argument."""
    return (finite(owner, "t_transient", t_transient),
            positive(owner, "tol", tol, "pass the |e1| tolerance in m, e.g. 1e-3"))


def _running_sum(terms: np.ndarray) -> float:
    """The sum in sample order (``cumsum`` adds one term after the other, as the engine does); 0 if empty."""
    return float(np.cumsum(terms)[-1]) if terms.size else 0.0


def _trapezoid(t: np.ndarray, f: np.ndarray) -> float:
    """``int f dt`` by the trapezoid rule over the samples, summed in sample order (the engine's sums)."""
    return _running_sum(0.5 * np.diff(t) * (f[:-1] + f[1:]))


def _row_squares(u: np.ndarray) -> np.ndarray:
    """``|u_k|^2`` of each row, its columns added in order (the engine's order)."""
    out = np.zeros(u.shape[0])
    for j in range(u.shape[1]):
        out += u[:, j] * u[:, j]
    return out


def _tracking_metrics(t: np.ndarray, e: np.ndarray, ok: bool, t_transient: float, tol: float,
                      reached: bool = False) -> dict[str, float]:
    """``final_e1``, ``rms_e1``, ``max_e1``, ``settling_time`` and ``converged`` of |e1| samples ``e``; a run
    that ended REACHED before ``t_transient`` has its last |e1| for the window (it stays within the resolution)."""
    from .metrics import settling_time
    late = e[t >= t_transient]
    if reached and not late.size and e.size:
        late = e[-1:]
    settle = settling_time(t, e, tol) if e.size else math.nan
    return {"final_e1": float(e[-1]) if e.size else math.nan,
            "rms_e1": math.sqrt(_running_sum(late * late) / late.size) if late.size else math.nan,
            "max_e1": float(late.max(initial=0.0)) if late.size else math.nan,
            "settling_time": settle,
            "converged": 1.0 if (ok and not math.isnan(settle)) else 0.0}


def _input_metrics(cmd2: np.ndarray, applied2: np.ndarray, u_max: float) -> dict[str, float]:
    """``max_u1``, ``max_u1_cmd`` and ``sat_fraction`` from ``|ubar|^2`` applied and commanded."""
    cmd = np.sqrt(cmd2)
    return {"max_u1": float(np.sqrt(applied2).max(initial=0.0)), "max_u1_cmd": float(cmd.max(initial=0.0)),
            "sat_fraction": int(np.count_nonzero(cmd > u_max)) / cmd.size if cmd.size else 0.0}


def _integral_metrics(t: np.ndarray, e: np.ndarray, cmd: np.ndarray, cmd2: np.ndarray) -> dict[str, float]:
    """``iae``, ``ise``, ``itae``, ``control_energy`` (trapezoid rule from t = 0) and ``tv_u``."""
    return {"iae": _trapezoid(t, e), "ise": _trapezoid(t, e * e), "itae": _trapezoid(t, t * e),
            "control_energy": _trapezoid(t, cmd2),
            "tv_u": _running_sum(np.sqrt(_row_squares(np.diff(cmd, axis=0))))}


#: the fields of a result that a lazy result's outputs may change (they cut it where they are not finite): reading
#: one computes the outputs first; ``x`` and the counters do not wait
_CUT_BY_OUTPUTS = frozenset({"t", "status", "message", "t_stop", "events"})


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

    def __getattribute__(self, name: str) -> Any:
        if name in _CUT_BY_OUTPUTS:                     # a lazy result computes its outputs first (it may be cut)
            signals = object.__getattribute__(self, "__dict__").get("signals")
            if isinstance(signals, Series) and signals.pending:
                signals.rows()
        return object.__getattribute__(self, name)

    def __getattr__(self, name: str) -> Any:
        signals = self.__dict__.get("signals")
        if signals is not None and name in signals:
            return signals[name]
        raise AttributeError(f"SimResult has no series {name!r}; it has {sorted(signals or ())}")

    def __getstate__(self) -> dict[str, Any]:
        if isinstance(self.signals, Series):
            self.signals.rows()                          # (lazy outputs: computed, and the result cut, first)
        return self.__dict__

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
        first = _first_non_finite(series, t.size, source_columns or {})
        if first is not None:
            fields = _cut_fields(fields, *first)
        return cls(**fields)

    def with_lazy_outputs(self, columns: tuple[str, ...]) -> None:
        """Check the output rows when the lazy :class:`Series` computes them: on the first read of a series
        other than ``x``, or of ``t``, ``status``, ``message``, ``t_stop`` or ``events`` (what a cut changes),
        or when the result is pickled or copied. Where a row is not finite the result is cut there as
        :meth:`finite` cuts it, with status ``SINGULAR`` (``columns`` name the rows' columns for the message)."""
        def check(rows: np.ndarray) -> None:
            first = _first_non_finite({"out": rows[:self.t.size]}, self.t.size, {"out": columns})
            if first is not None:
                names = ("t", "x", "status", "t_stop", "message")
                for k, v in _cut_fields({k: getattr(self, k) for k in names}, *first).items():
                    setattr(self, k, v)
                self.signals.truncate(first[0])              # in place: the series being read is cut too
        self.signals.when_filled(check)

    @property
    def outputs_pending(self) -> bool:
        """The output rows are not computed yet (a lazy result of :func:`nhtrack.simulate_fast` of which only
        ``x`` was read)."""
        return isinstance(self.signals, Series) and self.signals.pending

    @property
    def ok(self) -> bool:
        """The run ended as it should: it reached its horizon (``OK``), or the target of a point to within
        the solver's resolution, where its law has no value (``REACHED``)."""
        return self.status in SUCCESS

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
            raise ParameterError(f"tracking tol must be a positive length in m (got {tol!r})")
        from .metrics import settling_time
        e = self.e1_norm
        if e.size == 0:
            return TrackingVerdict(False, float("nan"), float(tol), float("nan"))
        return TrackingVerdict(bool(self.ok and e[-1] < tol), float(e[-1]), float(tol), settling_time(self.t, e, tol))

    def metrics(self, t_transient: float = 10.0, tol: float = 1e-3, *,
                u_max: float | None = None) -> dict[str, float]:
        """The run's metrics: the columns :data:`~nhtrack.solvers.engine.METRIC_COLUMNS` of the compiled
        engine's metrics kernel (:meth:`BatchResult.metrics`), computed from this result's series.

        On the engine path the values are those of the kernel (the same sums in the same order).
        ``e`` is ``|e1|`` [m] (:attr:`e1_norm`), ``ubar`` the commanded input (the loop's ``*_cmd``
        outputs; N for the AUV), ``ubar_applied`` the input the plant received; sums and
        integrals run over the stored samples ``t_0 .. t_{n-1}`` from ``t = 0``:

        * ``final_e1`` [m]: ``e`` at the last sample (nan without samples);
        * ``rms_e1``, ``max_e1`` [m]: RMS and maximum of ``e`` over the samples with
          ``t >= t_transient`` (a run that ended REACHED before ``t_transient``: its last ``e``, within the
          resolution from then on; nan if it stopped before ``t_transient`` otherwise);
        * ``max_u1``, ``max_u1_cmd`` [N]: largest ``|ubar_applied|`` and ``|ubar|`` (the thrust u1 of (8));
        * ``sat_fraction``: share of samples with ``|ubar| > u_max``;
        * ``visited_pi``: 1.0 if the heading error came within 0.1 rad of pi (``cos_th`` below
          :data:`~nhtrack.solvers.engine.COS_NEAR_PI`, for controllers that report ``cos_th``), else 0.0;
        * ``settling_time`` [s]: first sample time after which ``e < tol`` holds (nan if the last does not);
        * ``converged``: 1.0 if the run ended as it should (:attr:`ok`: the horizon reached, or the target
          reached to the solver's resolution) and settled, else 0.0;
        * ``iae`` = int e dt [m s], ``ise`` = int e^2 dt [m^2 s], ``itae`` = int t e dt [m s^2],
          ``control_energy`` = ``int |ubar|^2 dt`` [N^2 s]: trapezoid rule over the samples;
        * ``tv_u`` [N]: total variation of the command, ``sum_k |ubar(t_k+1) - ubar(t_k)|``.

        ``u_max`` [N] is the thrust limit that ``sat_fraction`` counts commands above; by default the
        one the result records (``meta["u_max"]``, as :meth:`BatchResult.run` does), else ``inf`` for a
        run whose input was not shaped (no ``ubar_applied``).

        Examples
        --------
        >>> t = np.linspace(0.0, 2.0, 5)                     # |e1| = 5 t, ubar = (t, 1)
        >>> ramp = SimResult(t, np.zeros((5, 0)), {"e1": np.column_stack([3 * t, 4 * t]),
        ...                                        "ubar": np.column_stack([t, np.ones(5)])})
        >>> m = ramp.metrics(t_transient=1.0, tol=0.1)
        >>> m["iae"], m["ise"], m["tv_u"], m["max_e1"], m["settling_time"]
        (10.0, 68.75, 2.0, 10.0, nan)
        >>> from nhtrack import *
        >>> res = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 15.0)
        >>> m = res.metrics(); round(m["iae"], 3), m["settling_time"], m["converged"], m["sat_fraction"]
        (5.26, 8.55, 1.0, 0.0)
        """
        t_transient, tol = _metric_args("SimResult.metrics", t_transient, tol)
        u_max = self._thrust_limit(u_max)
        from .metrics import METRIC_COLUMNS
        t = np.asarray(self.t, dtype=float)
        e = self.e1_norm
        cmd = np.asarray(self.ubar, dtype=float).reshape(t.size, -1)
        applied = self.ubar_applied
        applied = cmd if applied is None else np.asarray(applied, dtype=float).reshape(t.size, -1)
        cmd2 = _row_squares(cmd)
        out = {**_tracking_metrics(t, e, self.ok, t_transient, tol, self.status == Status.REACHED),
               **_input_metrics(cmd2, _row_squares(applied), u_max),
               "visited_pi": self._visited_pi(), **_integral_metrics(t, e, cmd, cmd2)}
        return {name: out[name] for name in METRIC_COLUMNS}

    def _thrust_limit(self, u_max: Any) -> float:
        """The thrust limit [N] of ``sat_fraction``: the argument, the recorded one, or inf for a run without limits."""
        if u_max is None:
            if "u_max" in self.meta:
                return float(self.meta["u_max"])
            if self.ubar_applied is None:
                return math.inf
            raise ParameterError("SimResult.metrics: this run's thrust limit is not recorded (its input was "
                                 "limited or lagged); pass u_max=the PlantOptions.u_max of the run (inf for none)")
        if not (is_real(u_max) and float(u_max) > 0):           # (nan fails too)
            raise ParameterError(f"SimResult.metrics.u_max must be a thrust > 0 in N (got {u_max!r}); "
                                 "pass the PlantOptions.u_max of the run, inf for none")
        return float(u_max)

    def _visited_pi(self) -> float:
        """1.0 if the controller's declared heading cosine (``meta["heading_cosine"]``,
        ``Controller.heading_cosine``) went below ``cos(pi - 0.1)``, else 0.0 (also for a law without one)."""
        from .metrics import COS_NEAR_PI
        name = self.meta.get("heading_cosine", "")
        cos_th = self.signals.get(f"out:{name}", self.signals.get(name)) if name else None
        return 1.0 if cos_th is not None and bool(np.any(np.asarray(cos_th) < COS_NEAR_PI)) else 0.0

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
        """The CSV columns as a dict: :data:`CSV_COLUMNS` for a law of the geometric family on the AUV
        (:data:`AUV_CONFIGURATION`), else ``t``, the states and every loop output, by their own names."""
        s = self.signals
        if {"uhat", "u", "theta", "V"} <= s.keys() and tuple(self.state_names[:3]) == AUV_CONFIGURATION \
                and s["v"].shape[1] == 2:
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
        file as it was. ``path`` must be a regular file or a new path in an
        existing folder (a one-line :class:`~nhtrack.errors.ParameterError`
        otherwise); a failed write raises :class:`~nhtrack.errors.OutputError`
        naming ``path``.
        """
        with atomic_path(path, "to_csv path") as tmp, open(tmp, "w", newline="") as fh:
            self.write_csv(fh)
        return Path(path)

    def write_csv(self, fh: IO[str]) -> None:
        """Write the CSV of :meth:`to_csv` to the open text file ``fh`` (opened with ``newline=""``)."""
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([cols[c] for c in names]) if self.t.size else np.zeros((0, len(names)))
        w = csv.writer(fh)
        w.writerow(names)
        for row in data:
            w.writerow([repr(float(x)) for x in row])

    def to_pandas(self):
        """A :class:`pandas.DataFrame` indexed by t (needs pandas): the CSV columns and the other scalar series."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError('SimResult.to_pandas needs pandas: pip install "nhtrack[pandas]"') from None
        cols = self.columns()
        df = pd.DataFrame({k: v for k, v in cols.items() if k != "t"}, index=pd.Index(self.t, name="t"))
        for k, v in self.signals.items():
            if np.ndim(v) == 1 and k not in df and not k.startswith("out:"):
                df[k] = v
        df.attrs.update(status=self.status.name, message=self.message, **self.meta)
        return df

    def summary(self) -> str:
        """One line: status, horizon and final ``|e1|``."""
        e = self.e1_norm
        fin = f"{e[-1]:.3e}" if e.size else "n/a"
        return f"{self.status.name} t_end={self.t[-1] if self.t.size else 0:.3f} |e1|_final={fin} {self.message}".strip()


#: what a REACHED run's message adds: why it stopped there, and the ways on
REACHED_ADVICE = ("the law has no value at the target: its heading reference angle(w) is rounding noise "
                  "beyond, where the steps collapse; a terminal policy holds the point (TerminalHold, CLI "
                  "--terminal hold), a looser atol goes closer")


def status_message(status: Status, t_stop: float) -> str:
    """The message of a run's status (the compiled paths'; the SciPy and IDAS paths say the same)."""
    if status == Status.OK:
        return ""
    text = f"{STATUS_TEXT[status]} at t={t_stop:.6g}"
    return f"{text}: {REACHED_ADVICE}" if status == Status.REACHED else text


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
    method: str = "vern7"
    #: the compiled engine that ran them (:func:`nhtrack.solvers.compiled.kernels`): its outputs and metrics
    kernels: Any = None

    @property
    def N(self) -> int:
        return self.X.shape[0]

    @property
    def status(self) -> np.ndarray:
        return self.info[:, 0].astype(np.int64)

    @property
    def ok(self) -> np.ndarray:
        """Per run: it ended as it should (``OK`` or ``REACHED``, as :attr:`SimResult.ok`)."""
        return np.isin(self.status, [int(s) for s in SUCCESS])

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
        self.kernels.outputs_row(self.X[i], self.CS[i], self.t, n, self.args, i, OUT)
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

        Each run's are those of :meth:`SimResult.metrics` of :meth:`run` (which defines them). Adds
        ``status``, ``t_stop`` and ``t_event``; ``converged`` and ``visited_pi`` are bool arrays.
        """
        from .metrics import METRIC_COLUMNS
        t_transient, tol = _metric_args("BatchResult.metrics", t_transient, tol)
        OUT = np.empty((self.N, len(METRIC_COLUMNS)))
        self.kernels.metrics(self.X, self.CS, self.n_done, self.status, self.t, self.args, t_transient, tol, OUT)
        out = {name: OUT[:, j].copy() for j, name in enumerate(METRIC_COLUMNS)}
        out["converged"] = out["converged"] > 0.5
        out["visited_pi"] = out["visited_pi"] > 0.5
        out["t_event"] = self.info[:, 5].copy()
        out["status"] = self.status.copy()
        out["t_stop"] = self.t_stop.copy()
        return out

    def run(self, i: int) -> SimResult:
        """Run ``i`` as a :class:`SimResult`, with every series (``meta["u_max"]``: its thrust limit)."""
        n = int(self.n_done[i])
        st = Status(int(self.status[i]))
        info = self.info[i]
        return self.loop.result(self.t[:n].copy(), self.X[i, :n].copy(), self.CS[i, :n].copy(), self.outputs(i),
                                status=st, message=status_message(st, float(info[1])), t_stop=float(info[1]),
                                n_steps=int(info[2]), n_rhs=int(info[3]),
                                meta={"plant": self.loop.plant.name, "engine": f"numba {self.method}",
                                      "u_max": float(self.args[i]["options"]["u_max"])})
