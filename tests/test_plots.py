"""The paper's figures (plots.py, reproduce.paper_figures), inspected as objects."""
import numpy as np
import pytest

from nhtrack import DEFAULT_GAINS, AUVParams, GeometricController, NoTerminal, TerminalHold
from nhtrack.figures import U2_MASK_BELOW
from nhtrack.app.reproduce import MISMATCH, _run, paper_figures


@pytest.fixture(scope="module")
def runs():
    """The runs the figures need (about 0.5 s; the full reproduce runs once, in test_reproduce.py)."""
    p = AUVParams()
    printed = GeometricController(DEFAULT_GAINS, p, NoTerminal())
    hold = GeometricController(DEFAULT_GAINS, p, TerminalHold(tol=1e-3))
    out = {"point": _run("point", printed)[0], "point_hold_60": _run("point", hold, t_final=60.0)[0],
           "circle": _run("circle", printed)[0],
           "circle_mismatch": _run("circle", printed, plant_params=p.perturbed(MISMATCH))[0]}
    return out


@pytest.fixture(scope="module")
def figs(runs):
    return {name: fig for fig, name in paper_figures(runs)}


def _drawn(line) -> bool:
    """A line shows something: a marker at a point, or a line style through two points."""
    n = np.size(line.get_xdata())
    has_marker = line.get_marker() not in (None, "None", "none", "", " ")
    has_line = line.get_linestyle() not in ("None", "none", "", " ")
    return (has_marker and n >= 1) or (has_line and n >= 2)


def _legend_labels(ax) -> list[str]:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg is not None else []


def test_paper_figures_are_seven_with_fig5b(figs):
    assert sorted(figs) == sorted([
        "fig1_point_configuration.png", "fig2_point_output_error.png", "fig3_point_control.png",
        "fig4_circle_configuration.png", "fig5_circle_output_error.png",
        "fig5b_circle_mismatch_output_error.png", "fig6_circle_control.png"])


@pytest.mark.parametrize("name", ["fig1_point_configuration.png", "fig4_circle_configuration.png"])
def test_configuration_legends_list_only_what_is_drawn(figs, name):
    axp = figs[name].axes[1]
    drawn = {ln.get_label() for ln in axp.get_lines() if _drawn(ln)}
    labels = _legend_labels(axp)
    assert labels and all(lab in drawn for lab in labels), (labels, drawn)


def test_fig1_marks_the_target(figs):
    axp = figs["fig1_point_configuration.png"].axes[1]
    target = [ln for ln in axp.get_lines() if ln.get_label().startswith("target")]
    assert len(target) == 1 and _drawn(target[0])
    assert (float(target[0].get_xdata()[0]), float(target[0].get_ydata()[0])) == (5.0, -5.0)
    assert "reference" not in _legend_labels(axp)


def test_fig2_shows_the_60s_hold_on_a_panel_of_its_own(figs):
    fig = figs["fig2_point_output_error.png"]
    assert len(fig.axes) == 3
    _, axl, axh = fig.axes
    # the law as printed alone on its log panel: no coincident overlay
    assert [ln.get_label() for ln in axl.get_lines()] == ["$|e_1|$ (law as printed)"]
    hold = [ln for ln in axh.get_lines() if "terminal hold" in ln.get_label()]
    assert len(hold) == 1 and float(np.max(hold[0].get_xdata())) == 60.0
    assert axh.get_xlim()[1] == 60.0
    # the hold keeps falling past t = 20 s, where the printed-law panel ends: the panel shows the difference
    t, e = hold[0].get_xdata(), hold[0].get_ydata()
    assert e[t >= 40].max() < 1e-10 < float(np.min(axl.get_lines()[0].get_ydata()))
    assert any("hold switch" in lab for lab in _legend_labels(axh))


@pytest.mark.parametrize("name", ["fig3_point_control.png", "fig6_circle_control.png"])
def test_control_figures_give_each_quantity_its_axis_and_unit(figs, name):
    axes = figs[name].axes
    by_unit = {}
    for ax in axes:
        by_unit.setdefault(ax.get_ylabel(), []).append(ax)
    ylabels = sorted(by_unit)
    assert ylabels == sorted([r"$\hat u_1$ [m/s$^2$]", r"$\hat u_2$ [rad/s$^2$]", "$u_1$ [N]", "$u_2$ [rad]"])
    for ax in axes:   # one quantity per axis: a single data line each
        assert len([ln for ln in ax.get_lines() if np.size(ln.get_xdata()) > 2]) == 1


def test_fig3_masks_u2_where_the_thrust_is_rounding_noise(figs, runs):
    r = runs["point"]
    ax = next(a for a in figs["fig3_point_control.png"].axes if a.get_ylabel() == "$u_2$ [rad]")
    u2 = np.asarray(ax.get_lines()[0].get_ydata(), dtype=float)
    small = r.u[:, 0] < U2_MASK_BELOW
    assert small.any() and r.t[small][0] > 10         # the point run's thrust falls below 1e-5 N late
    assert np.isnan(u2[small]).all() and np.isfinite(u2[~small]).all()
    late = u2[(r.t > 10) & ~small]
    assert np.abs(np.diff(late)).max() < 1e-2        # no jitter left in what is drawn
    assert any(f"{U2_MASK_BELOW:g} N" in lab for lab in _legend_labels(ax))


def test_fig5b_shows_the_mismatch_steady_error_beside_the_exact_model(figs):
    axl = figs["fig5b_circle_mismatch_output_error.png"].axes[1]
    lines = {ln.get_label(): ln for ln in axl.get_lines()}
    mis = lines["$|e_1|$ (plant D_r +10 %)"]
    exact = lines["$|e_1|$ exact model (Fig. 5)"]
    t, e = mis.get_xdata(), mis.get_ydata()
    assert 0.2 < e[t >= 10].min() <= e[t >= 10].max() < 0.3
    assert exact.get_ydata()[-1] < 1e-6




def test_reproduce_writes_its_files_as_one_set(tmp_path, monkeypatch, runs):
    """reproduce's figures and summary are one output set: a failure while the last file is staged leaves
    the old files as they were (simulations stubbed: no second run); then all eight are written."""
    import nhtrack.app.reproduce as rp
    stub = {"point": runs["point"], "point_hold": runs["point"], "point_hold_60": runs["point_hold_60"],
            "circle": runs["circle"], "circle_mismatch": runs["circle_mismatch"],
            "point_fast": runs["point"], "point_fast_hold": runs["point"]}
    names = ["point", "point_hold", "point_hold_60", "circle", "circle_mismatch", "point_fast", "point_fast_hold"]
    calls = iter(names * 2)
    monkeypatch.setattr(rp, "_run", lambda *a, **k: (stub[next(calls)], 0.0))
    (tmp_path / "summary.md").write_text("old")
    monkeypatch.setattr(rp, "_summary_text", lambda *a: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        rp.reproduce(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.md"] and (tmp_path / "summary.md").read_text() == "old"
    monkeypatch.undo()
    monkeypatch.setattr(rp, "_run", lambda *a, **k: (stub[next(calls)], 0.0))
    rep = rp.reproduce(tmp_path)
    written = sorted(str(p) for p in tmp_path.iterdir())
    assert len(written) == 8 and sorted(map(str, [*rep.figures, rep.summary])) == written
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in rep.figures)