"""Figures of the paper (Figs. 1-6), drawn headless with matplotlib's object API.

No ``pyplot`` and no ``show()``: every function returns a
:class:`matplotlib.figure.Figure` that the caller saves.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .sim.result import SimResult

__all__ = ["fig_configuration", "fig_output_error", "fig_control"]


def fig_configuration(res: SimResult, title: str, reference_xy: np.ndarray | None = None) -> Figure:
    """Configuration q(t) (Figs. 1 and 4), with the planar path beside it."""
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, axp = fig.subplots(1, 2, width_ratios=[1.6, 1])
    for i, lab in enumerate(("$q_1$ [m]", "$q_2$ [m]", "$q_3$ [rad]")):
        ax.plot(res.t, res.q[:, i], label=lab)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q(t)")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title(title)
    axp.plot(res.q[:, 0], res.q[:, 1], label="vehicle")
    if reference_xy is not None:
        axp.plot(reference_xy[:, 0], reference_xy[:, 1], "k--", lw=1, label="reference")
    axp.plot(res.q[0, 0], res.q[0, 1], "go", label="start")
    axp.set_aspect("equal", adjustable="datalim")
    axp.set_xlabel("$q_1$ [m]")
    axp.set_ylabel("$q_2$ [m]")
    axp.legend(fontsize=8)
    axp.grid(alpha=0.3)
    axp.set_title("path")
    return fig


def fig_output_error(res: SimResult, title: str, extra: dict[str, SimResult] | None = None) -> Figure:
    """Output error y - y_r (Figs. 2 and 5), linear and on a log scale."""
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, axl = fig.subplots(1, 2)
    ax.plot(res.t, res.e1[:, 0], label="$y_1 - y_{1r}$")
    ax.plot(res.t, res.e1[:, 1], label="$y_2 - y_{2r}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("output error [m]")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title(title)
    axl.semilogy(res.t, np.maximum(res.e1_norm, 1e-300), label="$|e_1|$ " + res.meta.get("label", ""))
    for lab, r in (extra or {}).items():
        axl.semilogy(r.t, np.maximum(r.e1_norm, 1e-300), "--", label=f"$|e_1|$ {lab}")
    axl.set_xlabel("t [s]")
    axl.set_ylabel("$|e_1|$ [m]")
    axl.legend(fontsize=8)
    axl.grid(alpha=0.3, which="both")
    axl.set_title("error norm, log scale")
    return fig


def fig_control(res: SimResult, title: str) -> Figure:
    """Control input uhat (Figs. 3 and 6), with the physical thrust u1 of (8)."""
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, axu = fig.subplots(1, 2)
    ax.plot(res.t, res.uhat[:, 0], label=r"$\hat u_1$")
    ax.plot(res.t, res.uhat[:, 1], label=r"$\hat u_2$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\hat u$")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title(title)
    axu.plot(res.t, res.u[:, 0], label="$u_1$ (thrust) [N]")
    # u2 = atan2(ubar2, ubar1) jumps by 2 pi when braking (ubar1 < 0, ubar2 ~ 0): unwrap to show it
    axu.plot(res.t, np.unwrap(res.u[:, 1]), label="$u_2$ (angle, unwrapped) [rad]")
    axu.set_xlabel("t [s]")
    axu.legend()
    axu.grid(alpha=0.3)
    axu.set_title("physical thrust (8)")
    return fig
