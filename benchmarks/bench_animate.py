"""Rendering an animation: nhtrack's ``animate`` against matplotlib's stock way, side by side.

The run is the paper's circle, 20 s at 20 fps (401 frames), as a GIF. The peer is what the matplotlib
documentation shows: a :class:`~matplotlib.animation.FuncAnimation` whose update function moves the same
artists (a hull polygon, a thrust arrow, both trails, the time) and ``anim.save(..., writer=PillowWriter)``,
which draws the whole figure for every frame and lets Pillow choose each frame's colours. nhtrack draws the
background once, blits the moving artists and maps every frame to one palette (:mod:`nhtrack.app.animate`).

Usage::

    python benchmarks/bench_animate.py [--repeat 3]

Prints each side's median wall time over ``--repeat`` renders, the GIF sizes and the ratio.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _run():
    from nhtrack import CircleReference, GeometricController, ReducedPlant, simulate
    return simulate(ReducedPlant(), GeometricController(), CircleReference(), [0.0] * 5, 20.0, dt_out=0.01)


def _stock(track, times, out: Path) -> None:
    """The peer: FuncAnimation + PillowWriter, every frame drawn in full."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.figure import Figure
    from matplotlib.patches import FancyArrow, Polygon
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(5.5, 5.0), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    pad = 1.0
    ax.set_xlim(min(track.x.min(), track.ref_x.min()) - pad, max(track.x.max(), track.ref_x.max()) + pad)
    ax.set_ylim(min(track.y.min(), track.ref_y.min()) - pad, max(track.y.max(), track.ref_y.max()) + pad)
    ax.set_xlabel("q1 [m]")
    ax.set_ylabel("q2 [m]")
    trail, = ax.plot([], [], lw=1.5)
    ref_trail, = ax.plot([], [], "k--", lw=1)
    ref_dot, = ax.plot([], [], "r*", ms=10)
    hull = Polygon(np.zeros((5, 2)), closed=True, fc="lightblue", ec="C0")
    ax.add_patch(hull)
    label = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top")
    arrow = [None]
    shape = np.array([[0.5, 0.0], [0.3, 0.08], [-0.5, 0.08], [-0.5, -0.08], [0.3, -0.08]]) * 0.8

    def update(k):
        t = times[k]
        x, y = np.interp(t, track.t, track.x), np.interp(t, track.t, track.y)
        h = np.interp(t, track.t, np.unwrap(track.heading))
        c, s = np.cos(h), np.sin(h)
        hull.set_xy(shape @ np.array([[c, s], [-s, c]]) + [x, y])
        n = np.searchsorted(track.t, t, side="right")
        trail.set_data(track.x[:n], track.y[:n])
        ref_trail.set_data(track.ref_x[:n], track.ref_y[:n])
        ref_dot.set_data([np.interp(t, track.t, track.ref_x)], [np.interp(t, track.t, track.ref_y)])
        f1, f2 = np.interp(t, track.t, track.ubar1), np.interp(t, track.t, track.ubar2)
        if arrow[0] is not None:
            arrow[0].remove()
        arrow[0] = ax.add_patch(FancyArrow(x - 0.4 * c, y - 0.4 * s, 0.05 * (f1 * c - f2 * s),
                                           0.05 * (f1 * s + f2 * c), width=0.05, color="C1"))
        label.set_text(f"t = {t:.2f} s")
        return hull, trail, ref_trail, ref_dot, label

    anim = FuncAnimation(fig, update, frames=len(times), repeat=False)
    anim.save(str(out), writer=PillowWriter(fps=20))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from nhtrack.app.animate import animate, frame_times, track_of
    res = _run()
    track = track_of(res)
    times = frame_times(0.0, 20.0, 20.0)
    ours, peer = [], []
    with tempfile.TemporaryDirectory() as d:
        a, b = Path(d) / "nhtrack.gif", Path(d) / "stock.gif"
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            animate(track, a, fps=20.0)
            ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            _stock(track, times, b)
            peer.append(time.perf_counter() - t0)
        size_a, size_b = a.stat().st_size, b.stat().st_size
    mo, mp = statistics.median(ours), statistics.median(peer)
    print(f"circle, 20 s at 20 fps ({times.size} frames), GIF, median of {args.repeat}:")
    print(f"  nhtrack.animate          {mo:7.2f} s   {size_a / 1e3:8.0f} kB   (runs: {', '.join(f'{x:.2f}' for x in ours)})")
    print(f"  FuncAnimation + Pillow   {mp:7.2f} s   {size_b / 1e3:8.0f} kB   (runs: {', '.join(f'{x:.2f}' for x in peer)})")
    print(f"  ratio stock / nhtrack    {mp / mo:7.1f}x")


if __name__ == "__main__":
    main()
