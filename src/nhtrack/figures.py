"""Figures of the paper (Figs. 1-6), drawn headless with matplotlib's object API.

No ``pyplot`` and no ``show()``: every function returns a
:class:`matplotlib.figure.Figure`; :func:`png_bytes` renders one, for an
:class:`nhtrack.fileio.OutputSet` to write with the rest of its set.
"""
from __future__ import annotations

import io
import re
import textwrap

import numpy as np
from matplotlib.figure import Figure

from .results import SimResult
from .status import SUCCESS

__all__ = ["fig_configuration", "fig_output_error", "fig_control", "fig_study", "study_metric", "study_label", "png_bytes", "legend_outside",
           "U2_MASK_BELOW"]

#: u2 = atan2(ubar2, ubar1) is not drawn where the thrust u1 is below this [N]. In the paper's point
#: case u1 falls below it at t = 14.9 s; above it u2 stays within 4e-4 rad of pi, below it (u1 ~ 1e-6 N
#: at 17 s) it is the angle of rounding noise and jumps by radians.
U2_MASK_BELOW = 1e-5


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    """``fig`` rendered as PNG bytes (to stage in an :class:`~nhtrack.fileio.OutputSet`)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def legend_outside(ax, where: str = "right", **kw):
    """The legend beside the axes (``"right"``) or under them (``"below"``), never over a curve; the
    constrained layout makes room for it."""
    if where == "below":
        kw.setdefault("ncol", 3)
        return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.26), borderaxespad=0.0, **kw)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)


def _note(ax, lines: list[str]) -> None:
    """A boxed text note in the upper-left corner of ``ax`` (what the figure does not show, and why), its
    lines wrapped to stay within the axes."""
    if lines:
        text = "\n".join(textwrap.fill(line, 64) for line in lines)
        ax.text(0.02, 0.98, text, transform=ax.transAxes, ha="left", va="top", fontsize=8,
                bbox=dict(boxstyle="round", fc="white", ec="0.6", alpha=0.9))


def fig_configuration(res: SimResult, title: str, reference_xy: np.ndarray | None = None) -> Figure:
    """Configuration q(t) (Figs. 1 and 4), with the planar path beside it.

    ``reference_xy`` is the reference path (N, 2), drawn dashed; a single row
    is a target point and is drawn as a marker.
    """
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, axp = fig.subplots(1, 2, width_ratios=[1.6, 1])
    for i, lab in enumerate(("$q_1$ [m]", "$q_2$ [m]", "$q_3$ [rad]")):
        ax.plot(res.t, res.q[:, i], label=lab)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q(t)")
    legend_outside(ax, "below")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    axp.plot(res.q[:, 0], res.q[:, 1], label="vehicle")
    if reference_xy is not None:
        ref = np.atleast_2d(np.asarray(reference_xy, dtype=float))
        if ref.shape[0] == 1:
            axp.plot(ref[0, 0], ref[0, 1], "r*", ms=12, ls="none",
                     label=f"target ({ref[0, 0]:g}, {ref[0, 1]:g})")
        else:
            axp.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
    axp.plot(res.q[0, 0], res.q[0, 1], "go", label="start")
    axp.set_aspect("equal", adjustable="datalim")
    axp.set_xlabel("$q_1$ [m]")
    axp.set_ylabel("$q_2$ [m]")
    legend_outside(axp, "below", fontsize=8, ncol=2)
    axp.grid(alpha=0.3)
    axp.set_title("path")
    return fig


def _log_error(ax, res: SimResult, label: str, style: str = "-", **kw) -> None:
    ax.semilogy(res.t, np.maximum(res.e1_norm, 1e-300), style, label=label, **kw)


def fig_output_error(res: SimResult, title: str, extra: dict[str, SimResult] | None = None,
                     hold: SimResult | None = None) -> Figure:
    """Output error y - y_r (Figs. 2 and 5), linear and on a log scale.

    ``extra`` runs are overlaid (dashed) on the log panel. ``hold`` is a
    terminal-hold run drawn on a log panel of its own, on its own horizon,
    with the switch time marked.
    """
    fig = Figure(figsize=(15 if hold is not None else 10, 4), layout="constrained")
    axes = fig.subplots(1, 3 if hold is not None else 2)
    ax, axl = axes[0], axes[1]
    fig.suptitle(title)
    ax.plot(res.t, res.e1[:, 0], label="$y_1 - y_{1r}$")
    ax.plot(res.t, res.e1[:, 1], label="$y_2 - y_{2r}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("output error [m]")
    legend_outside(ax, "below", ncol=2)
    ax.grid(alpha=0.3)
    ax.set_title("output error " + res.meta.get("label", ""))
    _log_error(axl, res, "$|e_1|$ " + res.meta.get("label", ""))
    for lab, r in (extra or {}).items():
        _log_error(axl, r, f"$|e_1|$ {lab}", "--")
    axl.set_xlabel("t [s]")
    axl.set_ylabel("$|e_1|$ [m]")
    legend_outside(axl, "below", fontsize=8, ncol=2)
    axl.grid(alpha=0.3, which="both")
    axl.set_title("error norm, log scale")
    if hold is not None:
        axh = axes[2]
        axh.sharey(axl)
        _log_error(axh, hold, f"$|e_1|$ {hold.meta.get('label', 'terminal hold')}", color="C2")
        for k, (te, _mode) in enumerate(hold.events):
            axh.axvline(te, color="k", ls=":", lw=1, label=f"hold switch, t = {te:.2f} s" if k == 0 else None)
        tol = hold.meta.get("hold_tol")
        if tol is not None:
            axh.axhline(tol, color="0.5", ls="--", lw=1, label=f"hold tolerance {tol:g} m")
        axh.set_xlim(hold.t[0], hold.t[-1])
        axh.set_xlabel("t [s]")
        axh.set_ylabel("$|e_1|$ [m]")
        legend_outside(axh, "below", fontsize=8, ncol=2)
        axh.grid(alpha=0.3, which="both")
        axh.set_title(f"terminal hold, {hold.t[-1]:g} s (equal to the law as printed before the switch)",
                      fontsize=9)
    return fig


def fig_control(res: SimResult, title: str, u2_mask_below: float = U2_MASK_BELOW) -> Figure:
    """Control input uhat (Figs. 3 and 6), with the physical thrust (u1, u2) of (8), each on its own axis.

    uhat1 = v1' is an acceleration [m/s^2], uhat2 = v2' an angular
    acceleration [rad/s^2] (Eqs. (23)-(25)). u2 is unwrapped (braking gives
    u2 ~ +-pi) and not drawn where u1 < ``u2_mask_below`` [N], where it is the
    angle of rounding noise.
    """
    fig = Figure(figsize=(10, 6.5), layout="constrained")
    (a1, a2), (b1, b2) = fig.subplots(2, 2, sharex=True)
    fig.suptitle(title)
    a1.plot(res.t, res.uhat[:, 0], color="C0")
    a1.set_ylabel(r"$\hat u_1$ [m/s$^2$]")
    a1.set_title(r"$\hat u_1 = \dot v_1$ (surge acceleration)", fontsize=10)
    a2.plot(res.t, res.uhat[:, 1], color="C1")
    a2.set_ylabel(r"$\hat u_2$ [rad/s$^2$]")
    a2.set_title(r"$\hat u_2 = \dot v_2$ (yaw acceleration)", fontsize=10)
    b1.plot(res.t, res.u[:, 0], color="C2")
    b1.set_ylabel("$u_1$ [N]")
    b1.set_title("physical thrust (8): magnitude $u_1$", fontsize=10)
    keep = res.u[:, 0] >= u2_mask_below
    u2 = np.full(res.t.size, np.nan)
    u2[keep] = np.unwrap(res.u[keep, 1])
    b2.plot(res.t, u2, color="C3", label="$u_2$ (unwrapped)")
    n_masked = int(np.count_nonzero(~keep))
    if n_masked:
        # shade each run of masked samples; the legend says what and why
        edges = np.flatnonzero(np.diff(np.r_[0, (~keep).astype(np.int8), 0]))
        for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            b2.axvspan(res.t[a], res.t[b - 1], color="0.85", lw=0,
                       label=(f"not drawn: $u_1$ < {u2_mask_below:g} N ({n_masked} of {keep.size} samples),\n"
                              "there $u_2$ is atan2 of rounding noise") if k == 0 else None)
    b2.set_ylabel("$u_2$ [rad]")
    b2.set_title("physical thrust (8): angle $u_2$", fontsize=10)
    legend_outside(b2, "below", fontsize=8, ncol=1)
    for ax in (a1, a2, b1, b2):
        ax.grid(alpha=0.3)
    for ax in (b1, b2):
        ax.set_xlabel("t [s]")
    return fig


# -- study figures ---------------------------------------------------------------------------------
_AGG = {"median": np.nanmedian, "mean": np.nanmean, "max": np.nanmax, "min": np.nanmin,
        "fraction": lambda a: float(np.mean(np.asarray(a, dtype=float) > 0.5)) if len(a) else np.nan}


def study_metric(table: dict, name: str) -> np.ndarray:
    """A metric column of a study table; ``failed`` is derived from the status (a run that ended as it should,
    ``OK`` or ``REACHED``, did not fail)."""
    if name == "failed":
        return (~np.isin(np.asarray(table["status"]), [s.name for s in SUCCESS])).astype(float)
    return np.asarray(table[name], dtype=float)


#: what a study's metric columns are, with their units
METRIC_LABELS = {"final_e1": "final |e1| [m]", "rms_e1": "RMS |e1| after t_transient [m]",
                 "max_e1": "max |e1| after t_transient [m]", "max_u1": "peak thrust |ubar| [N]",
                 "max_u1_cmd": "peak commanded thrust |ubar| [N]", "sat_fraction": "share of samples saturated",
                 "visited_pi": "came within 0.1 rad of theta = pi (0 or 1)", "settling_time": "settling time [s]",
                 "converged": "converged (0 or 1)", "iae": "IAE = int |e1| dt [m s]", "ise": "ISE = int |e1|^2 dt [m^2 s]",
                 "itae": "ITAE = int t |e1| dt [m s^2]", "control_energy": "int |ubar|^2 dt [N^2 s]",
                 "tv_u": "total variation of ubar [N]", "failed": "failed (0 or 1)", "n_steps": "integrator steps",
                 "t_stop": "t_stop [s]"}
#: units of the initial state's components and of the loop options a study varies
_X0_UNITS = {"q1": "m", "q2": "m", "q3": "rad", "theta0": "rad", "v1": "m/s", "v2": "rad/s"}
_OPTION_UNITS = {"u_max": "N", "delta_max": "rad", "tau": "s", "current_x": "m/s", "current_y": "m/s",
                 "noise_q": "m", "noise_theta": "rad", "noise_v": "m/s", "noise_r": "rad/s", "noise_dt": "s"}


def _aggregate_label(agg: str, metric: str) -> str:
    """A line's y label: ``median of RMS |e1| ... [m]``, or for a fraction ``share of runs converged``."""
    if agg == "fraction":
        return f"share of runs {metric.replace('_', ' ')}"
    return f"{agg} of {study_label(metric)}"


def study_label(name: str) -> str:
    """An axis label for a study's column: the metric in words with its unit, or the varied key with what it
    is (``plant.D_r`` is a relative error, ``x0.q1`` an initial position in m)."""
    if name in METRIC_LABELS:
        return METRIC_LABELS[name]
    kind, _, field = name.partition(".")
    if kind == "x0" and field in _X0_UNITS:
        what = "initial heading error theta(0)" if field == "theta0" else f"initial {field}"
        return f"{name}: {what} [{_X0_UNITS[field]}]"
    if kind == "plant":
        return f"{name}: relative error of {field} (plant / model - 1)"
    if kind == "plant_value":
        return f"{name}: the plant's {field}"
    if kind == "plant_scale":
        return f"{name}: the plant's {field} / the model's"
    if kind == "options" and field in _OPTION_UNITS:
        return f"{name} [{_OPTION_UNITS[field]}]"
    if kind == "gains":
        return f"{name}: gain {field}"
    return name


def _bins(v: np.ndarray, max_levels: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Level index per row and the level centres: exact values on a grid, bins for samples."""
    u = np.unique(v)
    if u.size <= max_levels:
        return np.searchsorted(u, v), u
    edges = np.linspace(v.min(), v.max(), 31)
    idx = np.clip(np.digitize(v, edges) - 1, 0, 29)
    return idx, 0.5 * (edges[1:] + edges[:-1])


def _ticks(setter, levels: np.ndarray, most: int = 11) -> None:
    """At most ``most`` tick labels of the levels; a level within rounding of 0 (``4.44e-16`` from a range
    through 0) reads 0."""
    step = max(1, int(np.ceil(levels.size / most)))
    idx = np.arange(0, levels.size, step)
    tiny = 1e-9 * float(np.max(np.abs(levels))) if levels.size else 0.0
    setter(idx, [f"{0.0 if abs(levels[i]) <= tiny else levels[i]:.3g}" for i in idx])


def _aggregate(values: np.ndarray, groups: list[np.ndarray], shape: tuple[int, ...], agg: str) -> np.ndarray:
    out = np.full(shape, np.nan)
    flat = np.ravel_multi_index(tuple(groups), shape)
    order = np.argsort(flat, kind="stable")
    keys, starts = np.unique(flat[order], return_index=True)
    for k, a, b in zip(keys, starts, list(starts[1:]) + [flat.size]):
        vals = values[order[a:b]]
        if agg == "fraction" or np.any(np.isfinite(vals)):
            out.flat[k] = _AGG[agg](vals)
    return out


def fig_study(table: dict, plot: dict, title: str = "") -> Figure:
    """One figure of a study, described by a ``[[plot]]`` table of the study file.

    ``heatmap`` (x, y: varied keys; the metric aggregated over the other keys),
    ``histogram`` (the metric's distribution, percentiles marked, optionally
    one per value of ``by``), ``line`` (aggregate of the metric against x, one
    line per value of ``by``) and ``scatter`` (metric or key against x).
    """
    sel = np.ones(np.asarray(table["run"]).size, bool)
    for k, v in plot.get("where", {}).items():                  # a slice of the design
        sel &= np.asarray(table[k], float) == float(v)
    table = {k: np.asarray(c)[sel] for k, c in table.items()}
    kind, metric, agg = plot["type"], plot.get("metric", "rms_e1"), plot.get("agg", "median")
    log = bool(plot.get("log", False))
    fig = Figure(figsize=(7, 5), layout="constrained")
    ax = fig.subplots()
    m = study_metric(table, metric)
    label = study_label(metric) if kind == "histogram" else _aggregate_label(agg, metric)
    if kind == "heatmap":
        ix, xs = _bins(np.asarray(table[plot["x"]], float))
        iy, ys = _bins(np.asarray(table[plot["y"]], float))
        Z = _aggregate(m, [iy, ix], (ys.size, xs.size), agg)
        from matplotlib.colors import LogNorm
        pos = Z[np.isfinite(Z) & (Z > 0)]
        norm = LogNorm(vmin=pos.min(), vmax=pos.max()) if log and pos.size else None
        mesh = ax.pcolormesh(np.arange(xs.size), np.arange(ys.size), np.ma.masked_invalid(Z), shading="nearest",
                             norm=norm, cmap="viridis")                  # categorical axes: any spacing, inf
        fig.colorbar(mesh, ax=ax, label=label)
        _ticks(ax.set_xticks, xs)
        ax.tick_params(axis="x", labelrotation=30)
        _ticks(ax.set_yticks, ys)
        nan_cells = ~np.isfinite(Z)
        if nan_cells.any():
            yy, xx = np.nonzero(nan_cells)
            ax.plot(xx, yy, "rx", ms=5, label="no value (never settled / failed)")
            legend_outside(ax, fontsize=8)
        ax.set_xlabel(study_label(plot["x"]))
        ax.set_ylabel(study_label(plot["y"]))
    elif kind == "histogram":
        groups = [("all", np.ones(m.size, bool))]
        if "by" in plot:
            b = np.asarray(table[plot["by"]], float)
            groups = [(f"{plot['by']} = {v:g}", b == v) for v in np.unique(b)]
        shown = np.isfinite(m) & (m > 0) if log else np.isfinite(m)
        for name, sel in groups:
            v = m[sel & shown]
            if not v.size:
                continue
            bins = np.geomspace(v.min(), v.max(), 60) if log and v.max() > v.min() else 60
            ax.hist(v, bins=bins, histtype="step", lw=1.5, label=f"{name} (n={v.size})")
        v = m[shown]
        for q, ls in ((50, "-"), (90, "--"), (99, ":")):
            if v.size:
                ax.axvline(np.percentile(v, q), color="k", ls=ls, lw=1, label=f"p{q} = {np.percentile(v, q):.3g}")
        n_nonfinite = int(np.count_nonzero(~np.isfinite(m)))
        n_nonpos = int(np.count_nonzero(np.isfinite(m) & (m <= 0))) if log else 0
        if not v.size:
            what = "positive finite" if log and n_nonpos else "finite"
            _note(ax, [f"no {what} values of {metric} ({m.size} runs)"])
        else:
            notes = []
            if n_nonfinite:
                notes.append(f"{n_nonfinite} of {m.size} runs without a finite {metric} not shown")
            if n_nonpos:
                notes.append(f"{n_nonpos} of {m.size} runs with {metric} <= 0 not shown (log axis)")
            _note(ax, notes)
            if log:
                ax.set_xscale("log")
            legend_outside(ax, fontsize=8)
        ax.set_xlabel(study_label(metric))
        ax.set_ylabel("runs")
    else:
        x = np.asarray(table[plot["x"]], float)
        xlabel = study_label(plot["x"])
        if "x_offset" in plot:
            x = np.abs(x - float(plot["x_offset"]))
            unit = re.search(r"\[([^\]]+)\]$", xlabel)
            xlabel = f"|{plot['x']} - {float(plot['x_offset']):.6g}|" + (f" [{unit.group(1)}]" if unit else "")
        notes = []
        if plot.get("xlog", False):
            keep = x > 0
            if not keep.all():
                notes.append(f"{int(np.count_nonzero(~keep))} of {keep.size} runs with {xlabel} <= 0 "
                             "not shown (log x axis)")
            x, m = x[keep], m[keep]
            table = {k: np.asarray(c)[keep] for k, c in table.items()}
            if x.size:
                ax.set_xscale("log")
        if kind == "scatter":
            y = study_metric(table, plot.get("y", metric))
            if not np.isfinite(y).any():
                notes.append(f"no finite values of {plot.get('y', metric)} ({y.size} runs)")
            c = np.asarray(table[plot["by"]], float) if "by" in plot else None
            sc = ax.scatter(x, y, c=c, s=4 if x.size > 1000 else 16, cmap="viridis" if c is not None else None)
            if c is not None:
                fig.colorbar(sc, ax=ax, label=study_label(plot["by"]))
            ax.set_ylabel(study_label(plot.get("y", metric)))
        else:
            series = [("", np.ones(x.size, bool))]
            if "by" in plot:
                b = np.asarray(table[plot["by"]], float)
                series = [(f"{plot['by']} = {v:g}", b == v) for v in np.unique(b)]
            drawn = False
            for name, sel in series:
                if not sel.any():
                    continue
                ix, xs = _bins(x[sel])
                agg_y = _aggregate(m[sel], [ix], (xs.size,), agg)
                drawn |= bool(np.isfinite(agg_y).any())
                ax.plot(xs, agg_y, "o-", ms=3, label=name or None)
            if not drawn:
                notes.append(f"no finite values of {label} ({m.size} runs)")
            if "by" in plot and ax.get_legend_handles_labels()[0]:
                legend_outside(ax, fontsize=8)
            ax.set_ylabel(label)
            if agg == "fraction":                      # a share: the whole of [0, 1], not a zoom on 1.0
                ax.set_ylim(-0.02, 1.02)
        if log:
            ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        _note(ax, notes)
    ax.grid(alpha=0.3)
    ax.set_title(plot.get("title", title))
    return fig
