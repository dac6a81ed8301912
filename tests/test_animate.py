"""The animation (nhtrack.app.animate): frames, timing, pixels and refusals, on 2 s runs (21 frames or fewer)."""
import csv
import math
import sys

import numpy as np
import pytest
from PIL import Image

from nhtrack import CircleReference, GeometricController, ReducedPlant, simulate
from nhtrack.app import animate as anim
from nhtrack.app.animate import FIGSIZE, MAX_FRAMES, RunTrack, animate, frame_times, read_run_csv
from nhtrack.errors import ParameterError
from nhtrack.registry import CONTROLLERS
from nhtrack.results import CSV_COLUMNS
from tests.support import listing, one_line

T_FINAL = 2.0


@pytest.fixture(scope="module")
def circle():
    """The paper's law on the circle for 2 s (201 rows)."""
    return simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, T_FINAL, dt_out=0.01)


@pytest.fixture(scope="module")
def run_csv(circle, tmp_path_factory):
    return circle.to_csv(tmp_path_factory.mktemp("run") / "run.csv")


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return path


def _frames(path):
    """Every frame of a GIF as an (H, W, 3) array, and each frame's duration [ms]."""
    frames, durations = [], []
    with Image.open(path) as im:
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
            durations.append(im.info["duration"])
    return frames, durations


def _expected_count(t_final, fps, speed, every):
    """The frame count, counted the long way: the times t0 + k speed / fps <= t_final, the final time if
    it is not one of them, then every N-th and the last."""
    step = speed / fps
    times = [k * step for k in range(int(t_final / step) + 2) if k * step <= t_final + 1e-9 * step]
    if t_final - times[-1] > 0.01 * step:
        times.append(t_final)
    kept = list(range(0, len(times), every))
    return len(kept) + (kept[-1] != len(times) - 1)


# -- the frames --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fps, speed, every, n", [(10, 1.0, 1, 21), (10, 2.0, 1, 11), (10, 1.0, 3, 8),
                                                  (10, 2.0, 3, 5), (8, 1.5, 2, 7)])
def test_gif_has_the_frames_the_timing_gives(run_csv, tmp_path, fps, speed, every, n):
    assert _expected_count(T_FINAL, fps, speed, every) == n
    out = animate(run_csv, tmp_path / "run.gif", fps=fps, speed=speed, every=every)
    assert out == tmp_path / "run.gif"
    frames, durations = _frames(out)
    assert len(frames) == n
    assert frames[0].shape == (FIGSIZE[1] * 80, FIGSIZE[0] * 80, 3)               # 440 x 400 at dpi 80
    assert set(durations) == {10 * round(100 * every / fps)}                     # every / fps, in 10 ms
    assert not np.array_equal(frames[0], frames[-1])
    assert all(not np.array_equal(a, b) for a, b in zip(frames, frames[1:]))     # the vehicle moves
    assert listing(tmp_path) == ["run.gif"]                                      # no temporary left


def test_the_movie_lasts_as_long_whatever_every(run_csv):
    for every in (1, 2, 3, 5):
        times = frame_times(0.0, T_FINAL, fps=10, speed=1.0, every=every)
        assert abs(times.size * every / 10 - T_FINAL) <= every / 10 + 0.1


def test_frame_times():
    assert np.allclose(frame_times(0.0, 1.0, fps=4), [0, 0.25, 0.5, 0.75, 1])
    assert np.allclose(frame_times(0.0, 1.1, fps=4), [0, 0.25, 0.5, 0.75, 1, 1.1])        # the end: a frame
    assert np.allclose(frame_times(0.0, 1.001, fps=4), [0, 0.25, 0.5, 0.75, 1.001])      # within 1 %: snapped
    assert np.allclose(frame_times(3.0, 4.0, fps=2, speed=0.5), [3, 3.25, 3.5, 3.75, 4])
    assert np.allclose(frame_times(0.0, 1.0, fps=4, every=3), [0, 0.75, 1])
    assert frame_times(0.0, 20.0, fps=20).size == 401
    assert frame_times(0.0, 20.0, fps=20)[-1] == 20.0


def test_frame_dimensions_follow_dpi(run_csv, tmp_path):
    frames, _ = _frames(animate(run_csv, tmp_path / "a.gif", fps=5, dpi=60))
    assert frames[0].shape == (300, 330, 3)


def test_a_result_renders_as_its_csv(circle, run_csv, tmp_path):
    a, _ = _frames(animate(circle, tmp_path / "a.gif", fps=5))
    b, _ = _frames(animate(run_csv, tmp_path / "b.gif", fps=5))
    assert len(a) == len(b) == 11
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_a_law_with_other_columns_renders(tmp_path):
    res = simulate(ReducedPlant(), CONTROLLERS.create("kanayama"), CircleReference(), [0] * 5, T_FINAL,
                   dt_out=0.01)
    path = res.to_csv(tmp_path / "kanayama.csv")
    header = _rows(path)[0]
    assert tuple(header) != CSV_COLUMNS and "ubar1_cmd" in header and "theta" not in header
    track = read_run_csv(path)
    assert track.ubar1 is not None
    assert np.array_equal(track.ubar1, res.columns()["ubar1"])
    frames, _ = _frames(animate(path, tmp_path / "kanayama.gif", fps=10, every=2))
    assert len(frames) == _expected_count(T_FINAL, 10, 1.0, 2) == 11


def test_without_thrust_columns_there_is_no_arrow(run_csv, tmp_path):
    rows = _rows(run_csv)
    keep = [rows[0].index(c) for c in anim.REQUIRED_COLUMNS]
    path = _write(tmp_path / "bare.csv", [[r[j] for j in keep] for r in rows])
    track = read_run_csv(path)
    assert track.ubar1 is None and track.ubar2 is None
    frames, _ = _frames(animate(path, tmp_path / "bare.gif", fps=5))
    orange = np.array([255, 127, 14])
    assert len(frames) == 11
    assert not any(np.all(f == orange, axis=2).any() for f in frames)
    with_arrow, _ = _frames(animate(run_csv, tmp_path / "full.gif", fps=5))
    assert np.all(with_arrow[0] == orange, axis=2).sum() > 20


# -- what is drawn where ------------------------------------------------------------------------------------
def test_the_reference_is_q_minus_e1(run_csv):
    track = read_run_csv(run_csv)
    ref = CircleReference().sample(track.t)[:, 0, :]
    assert np.max(np.abs(track.ref_x - ref[:, 0])) < 1e-12
    assert np.max(np.abs(track.ref_y - ref[:, 1])) < 1e-12
    assert track.name == str(run_csv)
    with pytest.raises(ValueError):
        track.x[0] = 1.0                                                         # read-only


def _centroid(rgb, colour, box, tol=4):
    """Mean pixel (column, row) of the pixels near ``colour`` inside the axes ``box`` (not the legend)."""
    near = np.abs(rgb.astype(int) - colour).sum(axis=2) < tol
    inside = np.zeros_like(near)
    h = rgb.shape[0]
    inside[int(h - box.y1) + 1:int(h - box.y0) - 1, int(box.x0) + 1:int(box.x1) - 1] = True
    rows, cols = np.nonzero(near & inside)
    return np.array([cols.mean(), rows.mean()]), near.sum()


def test_reference_point_and_hull_are_drawn_at_their_positions(run_csv):
    track = read_run_csv(run_csv)
    times = frame_times(track.t[0], track.t[-1], fps=10)
    scene = anim._Scene(track, times, 0.8, 80, None)
    height, box = scene.fig.bbox.height, scene.ax.get_window_extent()
    per_metre = scene.ax.transData.transform((1.0, 0.0))[0] - scene.ax.transData.transform((0.0, 0.0))[0]
    for k in (5, 20):
        scene.render(k)
        rgb, t = scene.rgb(), times[k]
        ref = np.interp(t, track.t, track.ref_x), np.interp(t, track.t, track.ref_y)
        com = np.interp(t, track.t, track.x), np.interp(t, track.t, track.y)
        heading = np.interp(t, track.t, track.heading)
        nose = np.add(com, 0.4 * np.array([math.cos(heading), math.sin(heading)]))
        assert np.allclose(scene._hull.get_xy()[0], nose)                         # the nose leads, 0.4 m ahead
        for colour, xy, tol in (((214, 39, 40), ref, 2.0), ((198, 219, 239), com, 0.2 * 0.8 * per_metre)):
            centre, n = _centroid(rgb, colour, box)
            px = scene.ax.transData.transform(xy)
            assert n > 10
            assert np.hypot(centre[0] - px[0], centre[1] - (height - px[1])) < tol, (k, colour)


def test_thrust_is_drawn_in_the_body_frame():
    """ubar1 along the heading, ubar2 to its left; scaled so that thrust_per_hull is one hull length."""
    t = np.array([0.0, 1.0])
    track = RunTrack(t, np.zeros(2), np.zeros(2), np.full(2, math.pi / 2), np.zeros(2), np.zeros(2),
                     np.array([2.0, 0.0]), np.array([0.0, 2.0]))
    poses = anim._poses(track, np.array([0.0, 1.0]), thrust_scale=0.5)
    assert np.allclose([poses.fx[0], poses.fy[0]], [0.0, 1.0])                  # surge thrust: north
    assert np.allclose([poses.fx[1], poses.fy[1]], [-1.0, 0.0])                 # lateral thrust: west


def test_headings_are_unwrapped_before_interpolation():
    t = np.array([0.0, 1.0])
    track = RunTrack(t, np.zeros(2), np.zeros(2), np.array([3.0, -3.0]), np.zeros(2), np.zeros(2))
    mid = anim._poses(track, np.array([0.5]), None).heading[0]
    assert abs(math.remainder(mid - math.pi, 2 * math.pi)) < 1e-12             # through pi, not through 0


def test_zero_thrust_draws(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    track = RunTrack(t, t, t, np.zeros(11), t, t, np.zeros(11), np.zeros(11))
    with np.errstate(all="raise"):
        frames, _ = _frames(animate(track, tmp_path / "still.gif", fps=5, thrust_per_hull=1.0))
    assert len(frames) == 6


# -- MP4 -------------------------------------------------------------------------------------------------
def test_mp4(run_csv, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = animate(run_csv, tmp_path / "run.mp4", fps=10, every=2)
    assert out.stat().st_size > 0
    n, _secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n == _expected_count(T_FINAL, 10, 1.0, 2) == 11
    assert listing(tmp_path) == ["run.mp4"]


def test_mp4_without_imageio_ffmpeg_says_what_to_install(run_csv, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)                     # import fails
    with pytest.raises(ParameterError) as e:
        animate(run_csv, tmp_path / "run.mp4")
    assert one_line(e) == "writing .mp4 needs imageio-ffmpeg: pip install 'nhtrack[video]'"
    assert listing(tmp_path) == []


# -- refusals ----------------------------------------------------------------------------------------------
def test_a_missing_column(run_csv, tmp_path):
    rows = _rows(run_csv)
    j = rows[0].index("q3")
    path = _write(tmp_path / "RUN.csv", [r[:j] + r[j + 1:] for r in rows])
    with pytest.raises(ParameterError) as e:
        read_run_csv(path)
    assert one_line(e) == f"{path} has no column 'q3'; nhtrack animate reads a CSV of nhtrack simulate"


@pytest.mark.parametrize("edit, says", [
    (lambda rows: rows[:2], "has 1 row of data; an animation needs at least 2"),
    (lambda rows: rows[:1], "has 0 rows of data"),
    (lambda rows: rows[:5] + [[*rows[5][:2], "nan", *rows[5][3:]]] + rows[6:], "has a non-finite q2 at line 6"),
    (lambda rows: rows[:5] + [[*rows[5][:3], "inf", *rows[5][4:]]] + rows[6:], "has a non-finite q3 at line 6"),
    (lambda rows: rows[:5] + [rows[3]] + rows[6:], "t is not increasing at line 6"),
    (lambda rows: rows[:5] + [["0.1", "x", *rows[5][2:]]] + rows[6:], "q1 = 'x' at line 6 is not a number"),
    (lambda rows: rows[:5] + [rows[5][:3]] + rows[6:], "line 6 has 3 fields, the header 18"),
])
def test_a_bad_csv(run_csv, tmp_path, edit, says):
    path = _write(tmp_path / "bad.csv", edit(_rows(run_csv)))
    with pytest.raises(ParameterError) as e:
        read_run_csv(path)
    assert says in one_line(e) and str(path) in one_line(e)
    with pytest.raises(ParameterError):
        animate(path, tmp_path / "bad.gif")
    assert not (tmp_path / "bad.gif").exists()


def test_files_that_are_not_run_csvs(tmp_path):
    binary = tmp_path / "image.csv"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    text = tmp_path / "notes.csv"
    text.write_text("# some notes\nnot, a, run\n")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    for path, says in ((binary, "is not a text CSV"), (text, "has no column 't'"), (empty, "is empty"),
                       (tmp_path / "missing.csv", "does not exist"), (tmp_path, "is a directory")):
        with pytest.raises(ParameterError) as e:
            read_run_csv(path)
        assert says in one_line(e) and str(path) in one_line(e)
        assert one_line(e).endswith("nhtrack animate reads a CSV of nhtrack simulate")


@pytest.mark.parametrize("kw, says", [
    ({"fps": 0}, "animate.fps must be > 0"),
    ({"fps": float("nan")}, "animate.fps must be finite"),
    ({"speed": -1}, "animate.speed must be > 0"),
    ({"speed": float("inf")}, "animate.speed must be finite"),
    ({"every": 0}, "animate.every must be an integer >= 1 (got 0)"),
    ({"every": 1.5}, "animate.every must be an integer >= 1 (got 1.5)"),
    ({"every": True}, "animate.every must be an integer >= 1"),
    ({"fps": "20"}, "animate.fps must be a real number"),
    ({"hull_length": 0}, "animate.hull_length must be > 0"),
    ({"thrust_per_hull": -2}, "animate.thrust_per_hull must be > 0"),
    ({"dpi": 5}, "animate.dpi must be an integer in [20, 400]"),
    ({"fps": 60}, "GIF frames of 16.7 ms"),
])
def test_bad_options(run_csv, tmp_path, kw, says):
    with pytest.raises(ParameterError) as e:
        animate(run_csv, tmp_path / "run.gif", **kw)
    assert says in one_line(e)
    assert listing(tmp_path) == []


@pytest.mark.parametrize("name", ["run.png", "run", "run.gif.bak"])
def test_a_bad_suffix(run_csv, tmp_path, name):
    with pytest.raises(ParameterError) as e:
        animate(run_csv, tmp_path / name)
    assert ".gif or .mp4" in one_line(e) and name in one_line(e)


def test_too_many_frames():
    with pytest.raises(ParameterError) as e:
        frame_times(0.0, 1e4, fps=20)
    assert f"more than {MAX_FRAMES}" in one_line(e)
    assert all(o in one_line(e) for o in ("--speed", "--every", "--fps"))
    with pytest.raises(ParameterError):
        frame_times(0.0, 1e4, fps=20, every=10)                                 # 20001 frames
    assert frame_times(0.0, 1e4, fps=20, every=20).size == 10001
    assert frame_times(0.0, 1e4, fps=20, speed=20).size == 10001


def test_a_gif_too_long_to_hold_in_memory(tmp_path):
    t = np.linspace(0.0, 400.0, 401)
    track = RunTrack(t, t, t, t, t, t)
    with pytest.raises(ParameterError) as e:
        animate(track, tmp_path / "long.gif")                                   # 8001 frames of 440 x 400
    assert "GiB in memory" in one_line(e) and "write .mp4" in one_line(e)
    assert listing(tmp_path) == []


def test_an_output_folder_that_does_not_exist(run_csv, tmp_path):
    with pytest.raises(ParameterError) as e:
        animate(run_csv, tmp_path / "nope" / "run.gif")
    assert "does not exist" in one_line(e)


def test_a_failed_render_leaves_the_old_file(run_csv, tmp_path, monkeypatch):
    out = tmp_path / "run.gif"
    out.write_bytes(b"old")

    def broken(self):
        raise OSError("disk full")

    monkeypatch.setattr(anim._PaletteGifWriter, "finish", broken)
    with pytest.raises(OSError, match="disk full"):
        animate(run_csv, out, fps=5)
    assert out.read_bytes() == b"old"
    assert listing(tmp_path) == ["run.gif"]


def test_nothing_is_printed(run_csv, tmp_path, capsys):
    animate(run_csv, tmp_path / "quiet.gif", fps=5)
    assert capsys.readouterr() == ("", "")
    animate(run_csv, tmp_path / "bar.gif", fps=5, progress=True)
    captured = capsys.readouterr()
    assert captured.out == "" and "frame" in captured.err


def test_the_cli_draws_a_run_as_it_goes_and_from_its_csv(tmp_path, capsys):
    """``simulate --animate`` and ``animate RUN.csv`` give the frames :func:`frame_times` says, and the
    options without ``--animate`` are refused before any work."""
    from nhtrack.app.cli import main
    run_csv, gif, gif2 = tmp_path / "run.csv", tmp_path / "run.gif", tmp_path / "again.gif"
    assert main(["simulate", "--scenario", "circle", "--t-final", "2", "--out", str(run_csv), "--animate", str(gif),
                 "--fps", "10", "--no-progress"]) == 0
    assert main(["animate", str(run_csv), "--out", str(gif2), "--fps", "10", "--every", "2", "--speed", "2",
                 "--no-progress"]) == 0
    with Image.open(gif) as a, Image.open(gif2) as b:
        assert a.n_frames == frame_times(0.0, 2.0, 10.0).size == 21
        assert b.n_frames == frame_times(0.0, 2.0, 10.0, 2.0, 2).size == 6 and b.info["duration"] == 200
    capsys.readouterr()
    for argv, says in ((["simulate", "--scenario", "circle", "--out", str(tmp_path / "x.csv"), "--every", "2"],
                        "give --animate FILE.gif too"),
                       (["simulate", "--scenario", "circle", "--out", str(tmp_path / "x.csv"), "--animate",
                         str(tmp_path / "x.gif"), "--fps", "100"], "--fps: GIF frames of 10 ms"),
                       (["reproduce", "--out", str(tmp_path / "figs"), "--dpi", "50"], "give --animate too"),
                       (["animate", str(run_csv), "--out", str(tmp_path / "x.webm")], "an animation is .gif or .mp4")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert says in err and err.count("\n") == 1, err
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "figs").exists()


def test_the_clis_animation_defaults_are_the_apis():
    import inspect
    from nhtrack.app.cli import ANIMATION_DEFAULTS
    params = inspect.signature(animate).parameters
    assert ANIMATION_DEFAULTS == {k: params[k].default for k in ANIMATION_DEFAULTS}
