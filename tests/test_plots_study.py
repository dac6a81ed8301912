"""Study figures (plots.fig_study): what a figure cannot show is said in it, with no warning; files are one set."""
import io
import types
import warnings

import numpy as np
import pytest

from nhtrack.figures import fig_study


def test_study_figures_are_written_as_one_set(tmp_path, monkeypatch):
    """A failure while the second figure renders leaves the old figures as they were and no temporary."""
    import nhtrack.figures as plots
    import nhtrack.studies.runner as study
    n = 12
    res = types.SimpleNamespace(
        spec=types.SimpleNamespace(name="s", plots=({"type": "histogram", "metric": "rms_e1", "file": "h.png"},
                                                    {"type": "line", "x": "a", "metric": "rms_e1", "file": "l.png"})),
        table={"run": np.arange(n), "status": np.array(["OK"] * n), "a": np.repeat([1.0, 2.0], n // 2),
               "rms_e1": np.linspace(0.1, 1, n)}, n=n, path=tmp_path / "s.parquet")
    for name in ("h.png", "l.png"):
        (tmp_path / name).write_bytes(b"old")
    real, calls = plots.fig_study, []

    def second_fails(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(plots, "fig_study", second_fails)
    with pytest.raises(OSError):
        study.save_study_figures(res, dpi=40)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.png", "l.png"]
    assert all((tmp_path / n).read_bytes() == b"old" for n in ("h.png", "l.png"))
    monkeypatch.undo()
    files = study.save_study_figures(res, dpi=40)
    assert [f.name for f in files] == ["h.png", "l.png"] and all(f.read_bytes()[:4] == b"\x89PNG" for f in files)


# -- study figures: what is not shown is said, and no warning ------------------------------------------
N = 20


def _table(**cols):
    t = {"run": np.arange(N), "status": np.array(["OK"] * N, dtype=object),
         "a": np.repeat([1.0, 2.0], N // 2), "b": np.tile(np.arange(10.0), 2) - 3}    # b <= 0 in 8 runs
    t.update(cols)
    return t


def _texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def _draw_strict(table, plot):
    """Build and render the figure with every warning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = fig_study(table, plot)
        fig.savefig(io.BytesIO(), format="png", dpi=30)
    return fig


@pytest.mark.parametrize("plot", [
    {"type": "histogram", "metric": "settling_time"},
    {"type": "histogram", "metric": "settling_time", "log": True},
    {"type": "histogram", "metric": "settling_time", "by": "a"},
])
def test_histogram_of_an_all_nan_metric_says_so(plot):
    fig = _draw_strict(_table(settling_time=np.full(N, np.nan)), plot)
    assert f"no finite values of settling_time ({N} runs)" in _texts(fig)


def test_log_histogram_says_what_it_drops():
    m = np.r_[np.full(3, np.nan), np.zeros(2), -np.ones(1), np.linspace(0.1, 1, N - 6)]
    fig = _draw_strict(_table(rms_e1=m), {"type": "histogram", "metric": "rms_e1", "log": True})
    (note,) = _texts(fig)
    assert f"3 of {N} runs without a finite rms_e1 not shown" in note
    assert f"3 of {N} runs with rms_e1 <= 0 not shown (log axis)" in note
    fig = _draw_strict(_table(rms_e1=-np.ones(N)), {"type": "histogram", "metric": "rms_e1", "log": True})
    assert _texts(fig) == [f"no positive finite values of rms_e1 ({N} runs)"]


@pytest.mark.parametrize("plot", [
    {"type": "scatter", "x": "b", "y": "rms_e1", "xlog": True},
    {"type": "line", "x": "b", "metric": "rms_e1", "xlog": True},
    {"type": "line", "x": "b", "metric": "rms_e1", "xlog": True, "by": "a"},
])
def test_xlog_says_how_many_runs_it_drops(plot):
    fig = _draw_strict(_table(rms_e1=np.linspace(0.1, 1, N)), plot)
    assert f"8 of {N} runs with b <= 0 not shown (log x axis)" in _texts(fig)
    assert fig.axes[0].get_xscale() == "log"


def test_xlog_with_nothing_positive_and_nan_metrics_say_so():
    fig = _draw_strict(_table(rms_e1=np.ones(N), b=-np.ones(N)),
                       {"type": "scatter", "x": "b", "y": "rms_e1", "xlog": True})
    assert f"{N} of {N} runs with b <= 0 not shown (log x axis)" in _texts(fig)[0]
    fig = _draw_strict(_table(settling_time=np.full(N, np.nan)),
                       {"type": "line", "x": "b", "metric": "settling_time", "log": True})
    assert _texts(fig) == [f"no finite values of median of settling time [s] ({N} runs)"]


def test_study_figures_without_gaps_carry_no_note():
    fig = _draw_strict(_table(rms_e1=np.linspace(0.1, 1, N)), {"type": "histogram", "metric": "rms_e1", "log": True})
    assert _texts(fig) == []
    fig = _draw_strict(_table(rms_e1=np.linspace(0.1, 1, N)), {"type": "scatter", "x": "a", "y": "rms_e1", "xlog": True})
    assert _texts(fig) == []
