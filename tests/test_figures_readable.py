"""The figures and tables as a reader checks them: no legend over a curve, axis labels with units, and
Markdown tables that every renderer shows as tables (matching cell counts, escaped pipes)."""
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from nhtrack import CircleReference, GeometricController, PointReference, ReducedPlant, ScipyIntegrator, simulate
from nhtrack.app import compare as cmp
from nhtrack.figures import fig_configuration, fig_control, fig_output_error, fig_study
from nhtrack.markdown import cells

ROOT = Path(__file__).resolve().parents[1]


def covered_points(fig) -> list[tuple[str, int]]:
    """For each legend of ``fig``: the axes' title and how many drawn points of any axes' lines lie inside
    the legend's box (points outside their axes' box are clipped away, so not counted), plus one for each
    axis label or title it overlaps."""
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    out = []
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        texts = [t for a in fig.axes for t in (a.xaxis.label, a.yaxis.label, a.title) if t.get_text()]
        hits = sum(1 for t in texts if box.overlaps(t.get_window_extent(renderer)))
        for other in fig.axes:
            frame = other.get_window_extent(renderer)
            for line in other.lines:
                xy = np.column_stack(line.get_data()).astype(float)
                xy = xy[np.all(np.isfinite(xy), axis=1)]
                if not xy.size:
                    continue
                px = other.transData.transform(xy)
                shown = ((px[:, 0] >= frame.x0) & (px[:, 0] <= frame.x1) & (px[:, 1] >= frame.y0)
                         & (px[:, 1] <= frame.y1))
                inside = ((px[:, 0] > box.x0) & (px[:, 0] < box.x1) & (px[:, 1] > box.y0) & (px[:, 1] < box.y1))
                hits += int(np.count_nonzero(shown & inside))
        out.append((ax.get_title(), hits))
    return out


@pytest.fixture(scope="module")
def runs():
    integ = ScipyIntegrator(rtol=1e-10, atol=1e-9)
    point = simulate(ReducedPlant(), GeometricController(), PointReference((5, -5)), [0] * 5, 20.0, integrator=integ)
    circle = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 20.0, integrator=integ)
    return point, circle


def test_paper_figures_have_no_legend_over_a_curve(runs):
    """Figs. 1-6 as reproduce draws them: before, Fig. 1's legend hid the q2 transient and Fig. 4's sat at the
    circle's centre over the start and the first metres of the path."""
    point, circle = runs
    ref = np.array([CircleReference().evaluate(t)[:2] for t in np.linspace(0, 20, 400)])
    figures = [fig_configuration(point, "Fig. 1", np.array([[5.0, -5.0]])), fig_configuration(circle, "Fig. 4", ref),
               fig_output_error(point, "Fig. 2", hold=point), fig_output_error(circle, "Fig. 5"),
               fig_control(point, "Fig. 3"), fig_control(circle, "Fig. 6")]
    for fig in figures:
        legends = covered_points(fig)
        assert legends and all(hits == 0 for _, hits in legends), legends


def test_compare_figures_have_no_legend_over_a_curve_and_no_floor_spike(runs):
    point, circle = runs
    settings = cmp.CompareSettings(controllers=("geometric",), scenarios=("circle", "point"), mc_runs=0)
    results = []
    for name, res in (("circle", circle), ("point", point)):
        series = {"t": res.t, "q1": res.q[:, 0], "q2": res.q[:, 1], "e1": res.e1_norm, "u1": res.u1}
        series["e1"][0] = 0.0                              # a run that starts on its reference (the lemniscate)
        results.append({"case": cmp.Case("geometric", name, "nominal", settings.params, settings), "series": series})
    from matplotlib.figure import Figure
    for name, draw in (("paths", cmp._draw_path), ("error", cmp._draw_error), ("thrust", cmp._draw_thrust)):
        fig = Figure(figsize=(8.4, 4.2), layout="constrained")
        for ax, r in zip(fig.subplots(1, 2), results):
            draw(ax, r["series"], "geometric")
            if name == "paths":
                cmp._draw_reference(ax, settings, cmp.get_scenario(r["case"].scenario))
            cmp.legend_outside(ax, "below", fontsize=6)
        assert all(hits == 0 for _, hits in covered_points(fig)), name
        if name == "error":                                # |e1| = 0 is not drawn at the axis' floor
            y = fig.axes[0].lines[0].get_ydata()
            assert np.isnan(y[0]) and np.nanmin(y) > 1e-12


def _study_table(n=40):
    rng = np.random.default_rng(0)
    return {"run": np.arange(n), "status": np.array(["OK"] * (n - 2) + ["DIVERGED", "REACHED"], dtype=object),
            "x0.q3": np.repeat(np.linspace(-1, 1, 8), n // 8), "plant.D_r": np.tile(np.linspace(-0.3, 0.3, 5), n // 5),
            "rms_e1": rng.uniform(1e-3, 1e-1, n), "settling_time": rng.uniform(2, 9, n),
            "converged": np.r_[np.ones(n - 2), 0.0, 1.0]}


UNITLESS = ("runs", "(0 or 1)", "relative error")


@pytest.mark.parametrize("plot", [{"type": "histogram", "metric": "rms_e1"},
                                  {"type": "histogram", "metric": "settling_time", "by": "plant.D_r"},
                                  {"type": "line", "x": "plant.D_r", "metric": "rms_e1", "by": "x0.q3"},
                                  {"type": "scatter", "x": "x0.q3", "metric": "settling_time"},
                                  {"type": "heatmap", "x": "x0.q3", "y": "plant.D_r", "metric": "settling_time"},
                                  {"type": "line", "x": "x0.q3", "metric": "converged", "agg": "fraction"}])
def test_study_figures_label_their_axes_with_units_and_keep_legends_clear(plot):
    fig = fig_study(_study_table(), plot, title="t")
    ax = fig.axes[0]
    for label in (ax.get_xlabel(), ax.get_ylabel()):
        assert re.search(r"\[[^\]]+\]", label) or any(w in label for w in UNITLESS), label
    assert "plant.D_r" not in (ax.get_xlabel(), ax.get_ylabel())           # the raw column name alone
    assert all(hits == 0 for _, hits in covered_points(fig))


def test_failed_counts_reached_as_a_success():
    from nhtrack.figures import study_metric
    assert study_metric(_study_table(), "failed").tolist()[-2:] == [1.0, 0.0]


_SEPARATOR = re.compile(r"\|?(\s*:?-{3,}:?\s*\|)+\s*(:?-{3,}:?)?\s*\|?")


def markdown_tables(text: str) -> list[list[str]]:
    """The tables of a Markdown text as a renderer finds them: a line with pipes, then a separator line
    (``|---|---|``), then the lines that start with a pipe. (A paragraph line that starts with ``|e1|`` is
    no table.)"""
    lines = text.splitlines() + [""]
    tables, i = [], 0
    while i < len(lines) - 1:
        if "|" in lines[i] and _SEPARATOR.fullmatch(lines[i + 1].strip()):
            j = i + 2
            while j < len(lines) and lines[j].lstrip().startswith("|"):
                j += 1
            tables.append(lines[i:j])
            i = j
        else:
            i += 1
    return tables


def check_tables(text: str, where: str) -> int:
    """Every table: a header, a separator of as many cells, rows of as many cells; returns the tables seen."""
    tables = markdown_tables(text)
    for t in tables:
        n = len(cells(t[0]))
        for line in t[1:]:
            assert len(cells(line)) == n, f"{where}: {len(cells(line))} cells, header {n}: {line[:100]}"
    return len(tables)


def test_every_markdown_table_we_ship_has_matching_cells():
    seen = 0
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        seen += check_tables(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    assert seen >= 10


def test_the_tables_compare_writes_parse(runs):
    point, circle = runs
    settings = cmp.CompareSettings(controllers=("geometric",), scenarios=("circle",), mc_runs=0)
    m = circle.metrics(10.0, 1e-2)
    row = {"controller": "geometric", "scenario": "circle", "plant": "reduced", "status": "OK", "converged": True,
           **{k: m[k] for k in cmp.NOMINAL_METRICS}, "mc_runs": 0, "mc_failed": 0, "mc_median_rms_e1": np.nan,
           "mc_p90_rms_e1": np.nan, "sway_status": "OK", "sway_rms_e1": 0.1, "current_status": "OK",
           "current_rms_e1": 0.2, "solve_ms_mean": np.nan, "real_time_factor": np.nan, "failed_solves": 0,
           "verdict": "tracks: |e1| < 0.01 m from t = 6 s"}
    text = cmp._markdown(settings, [row], 1.0, {"geometric": 1.0}, 1)
    assert check_tables(text, "compare.md") == 1
    assert r"final \|e1\| [m]" in text and r"tracks: \|e1\| < 0.01 m" in text


def test_the_summary_reproduce_writes_parses(tmp_path):
    from nhtrack.app.reproduce import reproduce
    rep = reproduce(tmp_path)
    assert check_tables(rep.summary.read_text(encoding="utf-8"), "summary.md") == 1
