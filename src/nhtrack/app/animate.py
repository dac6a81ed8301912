"""Animation of one run (``nhtrack animate RUN.csv --out RUN.gif``): the vehicle as an oriented hull with
its thrust, the reference point, and both trails, as a GIF or an MP4.

What a frame shows
------------------
* the hull, a torpedo outline centred on the centre of mass ``(q1, q2)``, nose along the heading ``q3``,
  ``hull_length`` long;
* the thrust ``ubar = (ubar1, ubar2)`` of the single vectored thruster, drawn at the stern as the force
  ``ubar1 b_x + ubar2 b_y`` in the world frame (``b_x`` the body's surge axis, ``b_y`` its lateral axis:
  (8) gives ``ubar1 = u1 cos u2``, ``ubar2 = u1 sin u2``, docs/paper-notes.md §13), its head on the
  stern, pushing; by default the 95th percentile of ``|ubar|`` over the run is drawn one hull length
  long (``thrust_per_hull``);
* the reference point ``y_r = q[:2] - e1`` and the path it has run, the vehicle's path, the time.

Frame timing
------------
The movie plays ``fps`` frames per second of wall time and ``speed`` seconds of simulated time per second
of wall time (2 = twice real time). Frame ``k`` shows the simulated time ``t0 + k speed / fps``,
interpolated linearly between the rows of the run (the heading unwrapped first), up to the final time,
which is always the last frame (:func:`frame_times`). ``every = N`` keeps every N-th of those frames
(and the last) and shows each ``N / fps`` s, so the movie lasts as long with N times fewer frames.

A GIF counts frame durations in hundredths of a second: each frame lasts ``every / fps`` s rounded to
10 ms (20 fps: 50 ms, exact; 30 fps: 30 ms, 11 % fast; prefer an fps that divides 100). Frames shorter
than 20 ms (``fps / every > 50``) are refused, since most viewers show them for 100 ms. An MP4 keeps the
exact rate.

Speed
-----
The axes, the labels and the legend are drawn once; each frame restores that background and draws
only the moving artists (blitting), about 4 ms a frame, and the GIF maps every frame to one palette of
:data:`GIF_COLOURS` colours made from a few sample frames. :class:`~matplotlib.animation.FuncAnimation`
drives the frames and a :class:`~matplotlib.animation.PillowWriter` (``.gif``) or
:class:`~matplotlib.animation.FFMpegWriter` (``.mp4``, the ffmpeg of the optional ``imageio-ffmpeg``)
writes them, each subclassed to take the frame already on the canvas. The stock writers draw the whole
figure twice a frame and PillowWriter quantizes each frame on its own: 32 s instead of about 3 s for a
20 s run at 20 fps.

The output is written to a temporary file beside ``out`` and renamed over it when complete: a failed
render leaves no partial file (:mod:`nhtrack.fileio`).

Examples
--------
>>> frame_times(0.0, 1.0, fps=4)                      # 0.25 s of the run per frame
array([0.  , 0.25, 0.5 , 0.75, 1.  ])
>>> frame_times(0.0, 1.0, fps=4, speed=2, every=2)    # of 0, 0.5, 1 every 2nd, each shown 0.5 s
array([0., 1.])
>>> frame_times(0.0, 1.1, fps=4)                      # the final time is the last frame
array([0.  , 0.25, 0.5 , 0.75, 1.  , 1.1 ])
"""
from __future__ import annotations

import contextlib
import csv
import errno
import io
import math
import os
import subprocess
import warnings
from array import array
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon
from PIL import Image

from ..errors import OutputError, ParameterError
from ..fileio import MAX_CSV_BYTES, atomic_path, check_output_path, read_limited
from ..results import SimResult
from ..validate import integer, positive

__all__ = ["RunTrack", "read_run_csv", "track_of", "frame_times", "animate", "check_animation_path", "FORMATS", "MAX_FRAMES",
           "GIF_MAX_BYTES", "FIGSIZE", "DEFAULT_DPI", "REQUIRED_COLUMNS", "HULL_SHARE", "HULL_MIN",
           "THRUST_PERCENTILE", "GIF_COLOURS"]

#: columns a run CSV must have (``nhtrack simulate`` writes them for every law)
REQUIRED_COLUMNS = ("t", "q1", "q2", "q3", "e1x", "e1y")
#: output suffixes and what writes them
FORMATS = {".gif": "GIF (Pillow)", ".mp4": "MP4, H.264 (ffmpeg of imageio-ffmpeg: pip install 'nhtrack[video]')"}
#: more frames than this are refused (raise speed or every)
MAX_FRAMES = 20000
#: a GIF's frames (one byte a pixel) are all held in memory until it is written: at most this many bytes
GIF_MAX_BYTES = 2 ** 30
#: figure size [in]; at :data:`DEFAULT_DPI` a frame is 440 x 400 pixels
FIGSIZE = (5.5, 5.0)
DEFAULT_DPI = 80
#: default hull length: this share of the larger span of the paths, and at least HULL_MIN [m]
HULL_SHARE, HULL_MIN = 0.08, 0.05
#: default thrust drawn one hull length long: this percentile of |ubar| over the run
THRUST_PERCENTILE = 95.0
#: the longest thrust arrow, in hull lengths (the start from rest commands ~17x the steady thrust)
ARROW_MAX_HULLS = 2.0
#: colours of a GIF's palette (one for all frames): 64 draws these figures as well as 256, in 60 % of the bytes
GIF_COLOURS = 64

#: where the thrust is read from, in this order (the first pair present)
_THRUST_COLUMNS = (("ubar1", "ubar2"), ("u1", "u2"))
_HINT = "nhtrack animate reads a CSV of nhtrack simulate"
_MP4_HINT = "writing .mp4 needs imageio-ffmpeg: pip install 'nhtrack[video]'"
#: a final time closer than this share of a frame step to the last regular frame replaces it
_SNAP = 0.01
#: colours the artists are drawn in (each kept exactly in a GIF's palette)
_DRAWN_IN = ("white", "black", "0.82", "tab:blue", "tab:orange", "tab:red", "tab:green", "#c6dbef", "#08519c")
#: GIF delays are counted in 1/100 s; most viewers show delays under 2/100 s as 1/10 s
_GIF_MIN_CS = 2
_GIF_MAX_CS = 65535                      # a GIF's frame delay is a 16-bit count of 10 ms


# -- the run ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunTrack:
    """What an animation shows of a run: read-only arrays of equal length N >= 2.

    Attributes
    ----------
    t : ndarray
        Times [s], strictly increasing.
    x, y, heading : ndarray
        Centre of mass ``(q1, q2)`` [m] and heading ``q3`` [rad].
    ref_x, ref_y : ndarray
        Reference point ``y_r = (q1 - e1x, q2 - e1y)`` [m].
    ubar1, ubar2 : ndarray or None
        Thrust [N] along the body's surge axis and its lateral axis (``ubar`` of (8)); None without
        thrust columns (then no arrow is drawn).
    name : str
        The run's name in messages (the CSV's path).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    ref_x: np.ndarray
    ref_y: np.ndarray
    ubar1: np.ndarray | None = None
    ubar2: np.ndarray | None = None
    name: str = "the run"

    @classmethod
    def from_columns(cls, columns: Mapping[str, Any], name: str = "the run", first_line: int | None = None
                     ) -> RunTrack:
        """The track of named columns (those of :meth:`SimResult.columns` or of a run CSV).

        Parameters
        ----------
        columns : mapping of str to array_like
            Needs :data:`REQUIRED_COLUMNS`; the thrust is read from ``ubar1, ubar2`` or, without them,
            from ``u1, u2`` taken as body-frame components (a model whose input is the force itself).
            In a CSV of the AUV ``u1, u2`` are the magnitude and angle of (8), and ``ubar1, ubar2`` are
            always there.
        name : str
            Names the run in error messages.
        first_line : int, optional
            The file line of the first row, so that messages name lines; else they name samples.

        Raises
        ------
        ParameterError
            A missing column, fewer than 2 rows, a non-finite value, ``t`` not strictly increasing.
        """
        for c in REQUIRED_COLUMNS:
            if c not in columns:
                raise ParameterError(f"{name} has no column {c!r}; {_HINT}")
        pair = next((p for p in _THRUST_COLUMNS if p[0] in columns and p[1] in columns), ())
        data = {c: _float_column(columns[c], c, name) for c in (*REQUIRED_COLUMNS, *pair)}
        n = data["t"].size
        short = next((c for c, a in data.items() if a.size != n), None)
        if short is not None:
            raise ParameterError(f"{name}: column {short!r} has {data[short].size} values, t has {n}")
        if n < 2:
            raise ParameterError(f"{name} has {n} row{'s' if n != 1 else ''} of data; an animation needs at least 2")
        where = (lambda i: f"line {first_line + i}") if first_line is not None else (lambda i: f"sample {i}")
        _check_finite(data, name, where)
        steps = np.diff(data["t"])
        if not np.all(steps > 0):
            k = int(np.argmin(steps > 0)) + 1
            raise ParameterError(f"{name}: t is not increasing at {where(k)} (t = {float(data['t'][k])!r} after "
                                 f"{float(data['t'][k - 1])!r}); {_HINT}")
        thrust = (data[pair[0]], data[pair[1]]) if pair else (None, None)
        return cls(data["t"], data["q1"], data["q2"], data["q3"], _frozen(data["q1"] - data["e1x"]),
                   _frozen(data["q2"] - data["e1y"]), *thrust, name=name)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _float_column(values: Any, column: str, name: str) -> np.ndarray:
    """A column as a new read-only 1-D float array, or an error naming the column."""
    try:
        a = np.array(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: column {column!r} is not numeric; {_HINT}") from None
    return _frozen(a)


def _check_finite(data: Mapping[str, np.ndarray], name: str, where: Callable[[int], str]) -> None:
    """Refuse the first row with a NaN or an infinity, naming the row and the column."""
    ok = np.column_stack([np.isfinite(a) for a in data.values()])
    if not ok.all():
        i = int(np.argmin(ok.all(axis=1)))
        column = list(data)[int(np.argmin(ok[i]))]
        raise ParameterError(f"{name} has a non-finite {column} at {where(i)}; the animation needs finite values")


def read_run_csv(path: str | os.PathLike[str]) -> RunTrack:
    """Read a run CSV written by ``nhtrack simulate`` (:meth:`SimResult.to_csv`).

    Parameters
    ----------
    path : str or path-like
        A CSV whose header has :data:`REQUIRED_COLUMNS` (``t, q1, q2, q3, e1x, e1y``); the thrust columns
        ``ubar1, ubar2`` are optional. Every law's CSV has them: the geometric law's exact columns
        :data:`~nhtrack.results.CSV_COLUMNS`, the others' ``t``, the states and the loop outputs.

    Returns
    -------
    RunTrack

    Raises
    ------
    ParameterError
        A one-line message naming the file: unreadable, not a text CSV, a missing column, a row of the
        wrong length, a value that is not a number, fewer than 2 rows, a non-finite value, ``t`` not
        strictly increasing.
    """
    name = str(path)
    raw = read_limited(Path(path), "run CSV", MAX_CSV_BYTES, ParameterError, _HINT)
    head, _, rest = raw.partition(b"\n")
    del raw
    try:
        header_line = head.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ParameterError(f"{name} is not a text CSV; {_HINT}") from None
    header = [h.strip() for h in _csv_line(header_line, name)]
    if not header_line.strip():
        raise ParameterError(f"{name} is empty; {_HINT}")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ParameterError(f"{name} has no column {missing[0]!r}; {_HINT}")
    index = {h: j for j, h in reversed(list(enumerate(header)))}       # the first of repeated names
    thrust = next((p for p in _THRUST_COLUMNS if p[0] in index and p[1] in index), ())
    wanted = [*REQUIRED_COLUMNS, *thrust]
    columns = _fast_columns(rest, header, [index[c] for c in wanted])
    if columns is None:                            # something is wrong: find the first bad line, row by row
        columns = _checked_columns(rest, header, [index[c] for c in wanted], name)
    contiguous = b"\n\n" not in rest and not rest.startswith(b"\n")
    return RunTrack.from_columns(dict(zip(wanted, columns)), name, first_line=2 if contiguous else None)


def _csv_line(line: str, name: str) -> list[str]:
    try:
        return next(csv.reader([line]), [])
    except csv.Error:
        raise ParameterError(f"{name} is not a text CSV; {_HINT}") from None


def _fast_columns(body: bytes, header: list[str], cols: list[int]) -> list[np.ndarray] | None:
    """The columns ``cols`` of a well-formed body, parsed in C (a run at the row limit in seconds, in about
    the memory of its floats); None if the body is not plain rows of numbers as wide as the header."""
    if not body.strip():
        return [np.zeros(0) for _ in cols]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = np.loadtxt(io.BytesIO(body), delimiter=",", dtype=float, ndmin=2, comments=None,
                              usecols=range(len(header)), encoding="utf-8")
    except (ValueError, UnicodeDecodeError):
        return None
    if data.shape[1] != len(header):
        return None
    return [np.ascontiguousarray(data[:, j]) for j in cols]


def _checked_columns(body: bytes, header: list[str], cols: list[int], name: str) -> list[np.ndarray]:
    """The columns ``cols``, row by row, or a one-line error naming the first line that is not a row of
    numbers as wide as the header (only the wanted columns are kept: 8 bytes a value)."""
    out = [array("d") for _ in cols]
    lines = io.TextIOWrapper(io.BytesIO(body), encoding="utf-8", newline="")
    try:
        for k, r in enumerate(csv.reader(lines), start=2):
            if not r:
                continue                           # blank lines carry nothing
            if len(r) != len(header):
                raise ParameterError(f"{name}: line {k} has {len(r)} fields, the header {len(header)}; {_HINT}")
            for a, j, c in zip(out, cols, (header[j] for j in cols)):
                try:
                    a.append(float(r[j]))
                except ValueError:
                    raise ParameterError(f"{name}: {c} = {r[j]!r} at line {k} is not a number; {_HINT}") from None
    except (csv.Error, UnicodeDecodeError):
        raise ParameterError(f"{name} is not a text CSV; {_HINT}") from None
    return [np.frombuffer(a, dtype=float) if len(a) else np.zeros(0) for a in out]


def track_of(source: RunTrack | SimResult | str | os.PathLike[str]) -> RunTrack:
    """A :class:`RunTrack` of a track, a :class:`~nhtrack.results.SimResult` (its :meth:`columns`) or a
    run CSV's path (:func:`read_run_csv`)."""
    if isinstance(source, RunTrack):
        return source
    if isinstance(source, SimResult):
        return RunTrack.from_columns(source.columns(), name=str(source.meta.get("label", "the run")))
    if isinstance(source, (str, os.PathLike)):
        return read_run_csv(source)
    raise ParameterError(f"animate needs a run CSV's path, a SimResult or a RunTrack (got {type(source).__name__})")


# -- the frames ------------------------------------------------------------------------------------------
def frame_times(t0: float, t_end: float, fps: float = 20.0, speed: float = 1.0, every: int = 1) -> np.ndarray:
    """The simulated times [s] the frames show (see the module's *Frame timing*).

    Frame ``k`` shows ``t0 + k speed / fps`` while that is at most ``t_end``, then ``t_end`` itself (a
    last regular frame within 1 % of a step of ``t_end`` shows ``t_end`` instead); of those, ``every``
    keeps the indices ``0, every, 2 every, ...`` and the last.

    Raises
    ------
    ParameterError
        ``fps`` or ``speed`` not finite and > 0, ``every`` not an integer >= 1, ``t_end <= t0``, or more
        than :data:`MAX_FRAMES` frames.
    """
    fps, speed, every = _timing(fps, speed, every)
    span = float(t_end) - float(t0)
    if not (math.isfinite(span) and span > 0):
        raise ParameterError(f"the run must span a positive time (t0 = {t0!r}, t_end = {t_end!r})")
    step = speed / fps
    k_last = math.floor(min(span / step, 1e18) + 1e-9)      # the last regular frame
    extra = span - k_last * step > _SNAP * step              # then t_end on a frame of its own
    n = k_last + 1 + extra
    n_kept = -(-n // every) + ((n - 1) % every != 0)
    if n_kept > MAX_FRAMES:
        raise ParameterError(f"{span:g} s at fps {fps:g}, speed {speed:g} and every {every} would make "
                             f"{n_kept} frames, more than {MAX_FRAMES}; raise the speed or every, or lower the fps "
                             "(--speed, --every, --fps)")
    times = t0 + step * np.arange(n, dtype=float)
    times[-1] = t_end
    kept = times[::every]
    return kept if kept[-1] == t_end else np.append(kept, t_end)


def _option(name: str, cli: bool) -> tuple[str, str]:
    """The owner and name an option's errors give: ``("", "--fps")`` on the command line, else
    ``("animate", "fps")``."""
    return ("", f"--{name}") if cli else ("animate", name)


def _timing(fps: Any, speed: Any, every: Any, cli: bool = False) -> tuple[float, float, int]:
    """``fps``, ``speed`` finite and > 0 and ``every`` an integer >= 1, or a one-line error naming the option
    (as the command line spells it when ``cli``)."""
    return (positive(*_option("fps", cli), fps, "pass frames per second of the movie, e.g. 20"),
            positive(*_option("speed", cli), speed, "pass the playback factor, e.g. 1 for real time"),
            integer(*_option("every", cli), every, 1))


@dataclass(frozen=True)
class _Poses:
    """The run at the frame times: the arrays the frames draw (world frame)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    ref_x: np.ndarray
    ref_y: np.ndarray
    fx: np.ndarray | None          # thrust, scaled to a length [m]
    fy: np.ndarray | None
    rows: np.ndarray               # rows of the run at or before each frame time


def _poses(track: RunTrack, times: np.ndarray, thrust_scale: float | None, longest: float = np.inf) -> _Poses:
    """Interpolate the track at ``times`` (heading unwrapped) and turn the thrust into the world frame, each
    arrow at most ``longest`` [m] long (:data:`ARROW_MAX_HULLS` hull lengths: the start's peak would cross
    the axes)."""
    def at(a: np.ndarray) -> np.ndarray:
        return np.interp(times, track.t, a)

    heading = at(np.unwrap(track.heading))
    fx = fy = None
    if thrust_scale is not None:
        b1, b2 = at(track.ubar1) * thrust_scale, at(track.ubar2) * thrust_scale
        c, s = np.cos(heading), np.sin(heading)
        fx, fy = c * b1 - s * b2, s * b1 + c * b2
        norm = np.hypot(fx, fy)
        shrink = np.where(norm > longest, longest / np.where(norm > 0, norm, 1.0), 1.0)
        fx, fy = fx * shrink, fy * shrink
    rows = np.searchsorted(track.t, times, side="right")
    return _Poses(times, at(track.x), at(track.y), heading, at(track.ref_x), at(track.ref_y), fx, fy, rows)


def _thrust_per_hull(track: RunTrack) -> float | None:
    """The thrust [N] drawn one hull length long by default: the :data:`THRUST_PERCENTILE` of ``|ubar|``
    over the rows (the peak if that is 0); None without thrust or with none at all."""
    if track.ubar1 is None or track.ubar2 is None:
        return None
    u = np.hypot(track.ubar1, track.ubar2)
    ref = float(np.percentile(u, THRUST_PERCENTILE)) or float(u.max())
    return ref if ref > 0 else None


def _default_hull_length(track: RunTrack) -> float:
    """:data:`HULL_SHARE` of the larger span of the vehicle's and the reference's paths, >= :data:`HULL_MIN`."""
    xs, ys = np.concatenate([track.x, track.ref_x]), np.concatenate([track.y, track.ref_y])
    return max(HULL_SHARE * max(np.ptp(xs), np.ptp(ys)), HULL_MIN)


def _hull_outline() -> np.ndarray:
    """A torpedo of length 1 in the body frame: nose at x = +1/2, stern and fins at x = -1/2."""
    r = 0.11
    a = np.linspace(0.0, np.pi / 2, 9)
    top = np.array([*zip(0.26 + 0.24 * np.cos(a), r * np.sin(a)),
                    (-0.28, r), (-0.36, 0.75 * r), (-0.46, 1.7 * r), (-0.50, 1.7 * r), (-0.50, 0.3 * r)])
    return np.vstack([top, (top[1:] * [1.0, -1.0])[::-1]])


def _time_format(times: np.ndarray) -> str:
    """``t = 3.20 s``, with more decimals when frames are closer than 0.01 s."""
    gap = float(np.min(np.diff(times))) if times.size > 1 else 1.0
    decimals = min(6, max(2, math.ceil(-math.log10(gap) - 1e-9)))
    return f"t = {{:.{decimals}f}} s"


# -- the figure ------------------------------------------------------------------------------------------
class _FrameCanvas(FigureCanvasAgg):
    """An Agg canvas whose ``draw_idle`` does nothing: :class:`_Scene` composes each frame itself.

    :meth:`FuncAnimation.save <matplotlib.animation.Animation.save>` asks for a full redraw after each
    frame; the frame is already complete on the canvas, and a full redraw would cost 25 ms.
    """

    def draw_idle(self, *args: Any, **kwargs: Any) -> None:
        pass


class _Scene:
    """The figure of one animation, and :meth:`render`, which composes frame ``k`` on its canvas."""

    def __init__(self, track: RunTrack, times: np.ndarray, hull_length: float, dpi: int,
                 thrust_per_hull: float | None) -> None:
        self.hull_length = hull_length
        self.thrust_per_hull = thrust_per_hull if track.ubar1 is not None else None
        self.thrust_scale = hull_length / self.thrust_per_hull if self.thrust_per_hull else None
        self.poses = _poses(track, times, self.thrust_scale, ARROW_MAX_HULLS * hull_length)
        self.track = track
        self.fig = Figure(figsize=FIGSIZE, dpi=dpi, layout="constrained")
        self.canvas = _FrameCanvas(self.fig)
        self.ax = self.fig.add_subplot()
        self._outline = _hull_outline() * hull_length
        self._time_text = _time_format(times)
        self._draw_static()
        self._moving = self._add_moving()
        self._background: Any = None
        self._laid_out = False
        self._size: tuple[int, int] = (0, 0)

    def _draw_static(self) -> None:
        """Limits, labels, grid, the whole reference path (faint), the start; and the legend."""
        ax, tr = self.ax, self.track
        xs, ys = np.concatenate([tr.x, tr.ref_x]), np.concatenate([tr.y, tr.ref_y])
        pad = 1.6 * self.hull_length + 0.04 * max(np.ptp(xs), np.ptp(ys))
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        ax.set_ylim(ys.min() - pad, ys.max() + pad)
        ax.set_xlabel("$q_1$ [m]")
        ax.set_ylabel("$q_2$ [m]")
        ax.grid(alpha=0.3)
        ax.plot(tr.ref_x, tr.ref_y, color="0.82", lw=0.8, ls=":")
        ax.plot(tr.x[0], tr.y[0], "o", color="tab:green", ms=4)
        handles = [Line2D([], [], color="tab:blue", lw=1.5, label="vehicle"),
                   Line2D([], [], color="k", ls="--", lw=1, marker="*", mfc="tab:red", mec="tab:red", ms=9,
                          label="reference $y_r$"),
                   Patch(fc="#c6dbef", ec="#08519c", label=f"hull, not to scale ({self.hull_length:.2g} m drawn)")]
        if self.thrust_per_hull is not None:
            handles.append(Line2D([], [], color="tab:orange", lw=2, marker=">", ms=5,
                                  label=f"thrust: 1 hull = {self.thrust_per_hull:.3g} N, cut at {ARROW_MAX_HULLS:g}"))
        ax.legend(handles=handles, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2, fontsize=8,
                  frameon=False, borderaxespad=0.2)

    def _add_moving(self) -> list[Artist]:
        """The artists each frame updates: trails, reference point, hull, thrust arrow, time."""
        ax = self.ax
        self._ref_trail, = ax.plot([], [], "k--", lw=1)
        self._trail, = ax.plot([], [], color="tab:blue", lw=1.5)
        self._hull = Polygon(self._outline, closed=True, fc="#c6dbef", ec="#08519c", lw=1, zorder=2.5)
        ax.add_patch(self._hull)
        self._ref_point, = ax.plot([], [], "*", color="tab:red", mec="white", mew=0.6, ms=10, zorder=4)
        moving: list[Artist] = [self._ref_trail, self._trail, self._hull, self._ref_point]
        if self.thrust_scale is not None:
            self._arrow = ax.quiver([0.0], [0.0], [0.0], [0.0], angles="xy", scale_units="xy", scale=1.0,
                                    pivot="tip", color="tab:orange", width=0.008, minlength=0.0, zorder=5)
            moving.append(self._arrow)
        self._clock = ax.text(0.02, 0.98, "", transform=ax.transAxes, ha="left", va="top", fontsize=9,
                              bbox=dict(boxstyle="round", fc="white", ec="0.6"), zorder=6)
        return [*moving, self._clock]

    def _cache_background(self) -> None:
        """Draw everything but the moving artists once (and fix the layout); keep the pixels."""
        for a in self._moving:
            a.set_visible(False)
        if not self._laid_out:                            # the first time: lay out, then fit the limits
            self.canvas.draw()
            self.fig.set_layout_engine("none")
            self._fit_limits_to_box()
            self._laid_out = True
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self._size = self.canvas.get_width_height()
        for a in self._moving:
            a.set_visible(True)

    def _fit_limits_to_box(self) -> None:
        """Widen the x or the y limits so that one metre is as long on both axes (equal aspect) while the
        axes keep the box the layout gave them."""
        ax = self.ax
        box = ax.get_window_extent()
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        w, h = x1 - x0, y1 - y0
        ratio = box.height / box.width
        if h < w * ratio:
            y0, y1 = 0.5 * (y0 + y1) - 0.5 * w * ratio, 0.5 * (y0 + y1) + 0.5 * w * ratio
        else:
            x0, x1 = 0.5 * (x0 + x1) - 0.5 * h / ratio, 0.5 * (x0 + x1) + 0.5 * h / ratio
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")

    def render(self, k: int) -> list[Artist]:
        """Compose frame ``k`` on the canvas: the background, then the moving artists at time ``t[k]``."""
        if self._background is None or self.canvas.get_width_height() != self._size:   # a writer resized it
            self._cache_background()
        self._update(k)
        self.canvas.restore_region(self._background)
        for a in self._moving:
            self.ax.draw_artist(a)
        return self._moving

    def _update(self, k: int) -> None:
        p, tr = self.poses, self.track
        x, y, h, i = p.x[k], p.y[k], p.heading[k], p.rows[k]
        self._trail.set_data(np.append(tr.x[:i], x), np.append(tr.y[:i], y))
        self._ref_trail.set_data(np.append(tr.ref_x[:i], p.ref_x[k]), np.append(tr.ref_y[:i], p.ref_y[k]))
        self._ref_point.set_data([p.ref_x[k]], [p.ref_y[k]])
        c, s = math.cos(h), math.sin(h)
        self._hull.set_xy(self._outline @ np.array([[c, s], [-s, c]]) + (x, y))
        if p.fx is not None:
            half = 0.5 * self.hull_length
            self._arrow.set_offsets([[x - half * c, y - half * s]])
            self._arrow.set_UVC([p.fx[k]], [p.fy[k]])
        self._clock.set_text(self._time_text.format(p.t[k]))

    def rgb(self) -> np.ndarray:
        """The canvas as an (H, W, 3) uint8 array (a copy)."""
        return np.array(self.canvas.buffer_rgba())[..., :3]


# -- the writers -----------------------------------------------------------------------------------------
class _ColourMap:
    """Maps RGBA pixels to the indices of a fixed palette: exactly for its colours, to the nearest for
    the others (remembered in a lookup table of every 24-bit colour).

    Pillow's ``quantize(palette=...)`` looks colours up at reduced precision (white becomes 252 grey).
    """

    _UNSET = 0xFFFF

    def __init__(self, colours: np.ndarray) -> None:
        self.colours = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
        self._lut = np.full(1 << 24, self._UNSET, dtype=np.uint16)
        self._lut[_keys(self.colours)] = np.arange(len(self.colours))

    def image(self, rgba: np.ndarray) -> Image.Image:
        """The (H, W, 4) uint8 frame as a "P" image of this palette."""
        keys = rgba.view("<u4")[..., 0] & 0xFFFFFF
        index = self._lut[keys]
        unknown = index == self._UNSET
        if unknown.any():
            self._learn(np.unique(keys[unknown]))
            index = self._lut[keys]
        im = Image.fromarray(index.astype(np.uint8), "P")
        im.putpalette(self.colours.tobytes())
        return im

    def _learn(self, keys: np.ndarray) -> None:
        rgb = np.column_stack([keys & 255, (keys >> 8) & 255, (keys >> 16) & 255]).astype(np.int32)
        d2 = ((rgb[:, None, :] - self.colours[None, :, :].astype(np.int32)) ** 2).sum(axis=2)
        self._lut[keys] = d2.argmin(axis=1)


def _keys(rgb: np.ndarray) -> np.ndarray:
    """24-bit keys ``R + G << 8 + B << 16`` of (N, 3) colours, as a little-endian RGBA pixel reads."""
    rgb = rgb.astype(np.uint32)
    return rgb[:, 0] | (rgb[:, 1] << 8) | (rgb[:, 2] << 16)


def _palette(scene: _Scene, n: int, size: int = GIF_COLOURS) -> _ColourMap:
    """The palette of every frame: the colours the artists are drawn in, then the commonest colours of a
    few frames (first, middle, last, ...), ``size`` in all."""
    keys = [_keys(np.array([to_rgb(c) for c in _DRAWN_IN]) * 255 + 0.5)]
    for k in sorted({round(x) for x in np.linspace(0, n - 1, min(n, 4))}):
        scene.render(k)
        keys.append(np.asarray(scene.canvas.buffer_rgba()).view("<u4").ravel() & 0xFFFFFF)
    colours, counts = np.unique(np.concatenate(keys[1:]), return_counts=True)
    common = colours[np.argsort(counts, kind="stable")[::-1]]
    chosen = list(dict.fromkeys([*keys[0].tolist(), *common.tolist()]))[:size]
    c = np.array(chosen, dtype=np.uint32)
    return _ColourMap(np.column_stack([c & 255, (c >> 8) & 255, (c >> 16) & 255]))


class _PaletteGifWriter(PillowWriter):
    """A PillowWriter that takes the frame already on the canvas and maps it to one shared palette."""

    def __init__(self, fps: float, colours: _ColourMap, frame_ms: int) -> None:
        super().__init__(fps=fps)
        self._colours, self._frame_ms = colours, frame_ms

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        self._frames.append(self._colours.image(np.asarray(self.fig.canvas.buffer_rgba())))

    def finish(self) -> None:
        self._frames[0].save(self.outfile, format="GIF", save_all=True, append_images=self._frames[1:],
                             duration=self._frame_ms, loop=0)


class _RawFFMpegWriter(FFMpegWriter):
    """An FFMpegWriter that pipes the frame already on the canvas to ffmpeg as raw RGBA."""

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        size = self.fig.canvas.get_width_height()
        if size != self.frame_size:
            raise RuntimeError(f"the canvas is {size} pixels but ffmpeg expects {self.frame_size}")
        self._proc.stdin.write(self.fig.canvas.buffer_rgba())


def _gif_centiseconds(fps: float, every: int, cli: bool = False) -> int:
    """A GIF frame's duration in 1/100 s, or an error if viewers would not honour it. The message names the
    option to change as the caller spells it (``--fps`` when ``cli``, else ``fps``): too short, the frame
    rate; too long, the thinning (``every``)."""
    fps_name, every_name = ("--fps", "--every") if cli else ("fps", "every")
    if 100.0 * every / fps < _GIF_MIN_CS - 1e-9:
        raise ParameterError(f"{fps_name + ': ' if cli else ''}GIF frames of {1000.0 * every / fps:.3g} ms (fps "
                             f"{fps:g}, every {every}) are too short: GIF counts 10 ms steps and most viewers show "
                             f"frames under 20 ms for 100 ms; use {fps_name} 50 or less, raise {every_name}, or "
                             "write .mp4")
    if 100.0 * every / fps > _GIF_MAX_CS:
        raise ParameterError(f"{every_name + ': ' if cli else ''}GIF frames of {every / fps:.3g} s (fps {fps:g}, "
                             f"every {every}) are too long: a GIF frame lasts at most {_GIF_MAX_CS / 100:g} s; "
                             f"lower {every_name} or raise {fps_name}")
    return round(100.0 * every / fps)


def _check_gif_memory(n_frames: int, dpi: int) -> None:
    """Refuse a GIF whose frames would not fit in :data:`GIF_MAX_BYTES` (Pillow writes them at the end)."""
    pixels = round(FIGSIZE[0] * dpi) * round(FIGSIZE[1] * dpi)
    if n_frames * pixels > GIF_MAX_BYTES:
        raise ParameterError(f"a GIF of {n_frames} frames of {pixels} pixels would hold "
                             f"{n_frames * pixels / 2 ** 30:.1f} GiB in memory while it is written; raise every "
                             "or speed, lower dpi (--every, --speed, --dpi), or write .mp4 (streamed)")


def _ffmpeg_exe() -> str:
    """The ffmpeg binary of imageio-ffmpeg, or the install hint."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ParameterError(_MP4_HINT) from None
    return imageio_ffmpeg.get_ffmpeg_exe()


def _suffix_of(out: Path) -> str:
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        what = repr(out.suffix) if out.suffix else "no suffix"
        raise ParameterError(f"cannot write {out.name!r} ({what}); an animation is {' or '.join(FORMATS)}")
    return suffix


@dataclass(frozen=True)
class _Plan:
    """The checked options of one animation."""

    out: Path
    suffix: str
    fps: float
    speed: float
    every: int
    dpi: int
    centiseconds: int          # of a GIF frame (0 for an MP4)
    ffmpeg: str                # the ffmpeg binary of an MP4 ("" for a GIF)


def _plan(out: str | os.PathLike[str], option: str | None, fps: Any, speed: Any, every: Any, dpi: Any,
          duration: float | None = None) -> _Plan:
    """The output path and every option checked (and, given the run's ``duration``, its frames). Errors about
    the file name ``option`` (the command line's output option) when given; errors about an option name that
    option (``--dpi`` on the command line, whenever ``option`` is given; ``animate dpi`` otherwise)."""
    out = check_output_path(out, option or "animate output")
    try:
        suffix = _suffix_of(out)
    except ParameterError as exc:
        raise ParameterError(f"{option}: {exc}" if option else str(exc)) from None
    cli = option is not None
    fps, speed, every = _timing(fps, speed, every, cli)
    dpi = integer(*_option("dpi", cli), dpi, 20, 400)
    centiseconds = _gif_centiseconds(fps, every, cli) if suffix == ".gif" else 0
    ffmpeg = _ffmpeg_exe() if suffix == ".mp4" else ""
    if duration is not None:
        n_frames = frame_times(0.0, duration, fps, speed, every).size
        if suffix == ".gif":
            _check_gif_memory(n_frames, dpi)
    return _Plan(out, suffix, fps, speed, every, dpi, centiseconds, ffmpeg)


def check_animation_path(out: str | os.PathLike[str], option: str = "animate output", *, fps: Any = 20.0,
                         speed: Any = 1.0, every: Any = 1, dpi: Any = DEFAULT_DPI,
                         duration: float | None = None) -> Path:
    """Check, before any work, what :func:`animate` would refuse: the path (a writable ``.gif``, or an
    ``.mp4`` with its ffmpeg) and the options; given the run's ``duration`` [s], its frames too
    (:data:`MAX_FRAMES`, a GIF's memory). Errors name ``option``."""
    return _plan(out, option, fps, speed, every, dpi, duration).out


# -- the animation ---------------------------------------------------------------------------------------
def animate(source: RunTrack | SimResult | str | os.PathLike[str], out: str | os.PathLike[str], *,
            fps: float = 20.0, speed: float = 1.0, every: int = 1, hull_length: float | None = None,
            thrust_per_hull: float | None = None, dpi: int = DEFAULT_DPI, progress: bool = False,
            in_place: bool = False) -> Path:
    """Render a run as a GIF or an MP4; return the path written.

    Parameters
    ----------
    source : RunTrack, SimResult, str or path-like
        The run: a track, a result, or the path of a run CSV (:func:`read_run_csv`).
    out : str or path-like
        The movie; its suffix picks the format: ``.gif`` or ``.mp4`` (needs ``imageio-ffmpeg``).
    fps : float
        Frames per second of wall time.
    speed : float
        Seconds of the run per second of wall time (2 = twice real time).
    every : int
        Keep every N-th frame, each shown N times as long (a smaller file, the same duration).
    hull_length : float, optional
        Length of the drawn hull [m]; default 8 % of the larger span of the paths (at least 0.05 m).
    thrust_per_hull : float, optional
        The thrust [N] drawn one hull length long; default the 95th percentile of ``|ubar|`` over the
        run. (The start from rest commands about 120 N for 0.1 s, the circle then needs 7 N: scaled to
        the peak, every later arrow would be a few pixels long; the start's arrows now run off the axes.)
        Pass the run's peak thrust to keep every arrow within the axes.
    dpi : int
        Pixels per inch of the :data:`FIGSIZE` figure: 80 gives 440 x 400 pixel frames.
    progress : bool
        Show a progress bar (tqdm, on stderr).
    in_place : bool
        Write ``out`` itself instead of a temporary renamed over it: ``out`` is already a temporary (of an
        :class:`~nhtrack.fileio.OutputSet`, which renames it with the rest of its set).

    Returns
    -------
    Path
        ``out``, written atomically: a failed render leaves no file (nor an old one changed).

    Raises
    ------
    ParameterError
        A bad option, suffix or run (see :func:`read_run_csv`, :func:`frame_times`), GIF frames under
        20 ms or over :data:`GIF_MAX_BYTES` in all, ``.mp4`` without imageio-ffmpeg, or an output path
        that cannot be written.
    """
    plan = _plan(out, None, fps, speed, every, dpi)
    if hull_length is not None:
        hull_length = positive("animate", "hull_length", hull_length, "pass the drawn hull's length in m")
    if thrust_per_hull is not None:
        thrust_per_hull = positive("animate", "thrust_per_hull", thrust_per_hull,
                                   "pass the thrust in N to draw one hull length long")
    track = track_of(source)
    times = frame_times(float(track.t[0]), float(track.t[-1]), plan.fps, plan.speed, plan.every)
    if plan.suffix == ".gif":
        _check_gif_memory(times.size, plan.dpi)
    scene = _Scene(track, times, hull_length or _default_hull_length(track), plan.dpi,
                   thrust_per_hull or _thrust_per_hull(track))
    rate = plan.fps / plan.every
    if plan.suffix == ".gif":
        writer: PillowWriter | FFMpegWriter = _PaletteGifWriter(rate, _palette(scene, times.size),
                                                                10 * plan.centiseconds)
    else:
        writer = _RawFFMpegWriter(fps=rate, codec="h264", extra_args=["-f", "mp4"])
    _save(scene, times.size, writer, plan.out, plan.ffmpeg, progress, in_place)
    return plan.out


def _save(scene: _Scene, n_frames: int, writer: PillowWriter | FFMpegWriter, out: Path, ffmpeg: str,
          progress: bool, in_place: bool = False) -> None:
    """Drive the frames through FuncAnimation into ``writer``: to a temporary file renamed over ``out``, or
    into ``out`` itself (``in_place``)."""
    from tqdm.auto import tqdm

    bar = tqdm(total=n_frames, unit="frame", desc=f"animate {out.name}", disable=not progress, leave=False)
    anim = FuncAnimation(scene.fig, scene.render, frames=range(n_frames), cache_frame_data=False, repeat=False)
    target = contextlib.nullcontext(out) if in_place else atomic_path(out)
    try:
        with target as tmp, rc_context({"animation.ffmpeg_path": ffmpeg or "ffmpeg"}):
            try:
                anim.save(str(tmp), writer=writer, dpi=scene.fig.dpi,
                          progress_callback=lambda i, n: bar.update(1))
            except subprocess.CalledProcessError as exc:     # ffmpeg gave up (a full disk, a codec)
                raise OutputError(errno.EIO, f"cannot write it (ffmpeg exited with {exc.returncode})",
                                  str(out)) from None
    finally:
        bar.close()
