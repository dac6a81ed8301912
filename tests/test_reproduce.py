"""`nhtrack reproduce`: the paper's figures and the summary (one full run, in a real subprocess)."""
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nhtrack import DEFAULT_GAINS, AUVParams
from nhtrack.app.reproduce import MISMATCH

SRC = Path(__file__).resolve().parents[1] / "src"

DASH = "\u2013"
FIGURES = ["fig1_point_configuration.png", "fig2_point_output_error.png", "fig3_point_control.png",
           "fig4_circle_configuration.png", "fig5_circle_output_error.png",
           "fig5b_circle_mismatch_output_error.png", "fig6_circle_control.png"]
COLUMNS = ["run", "status", "T", "final", "min", "rms10", "max10", "rate", "r2", "window", "max_u1", "theta",
           "steps", "wall"]


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """The console script's module (nhtrack.app.cli:main), in a real subprocess on this checkout's src/:
    the one full reproduce of the test suite."""
    d = tmp_path_factory.mktemp("reproduce")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(SRC), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.run([sys.executable, "-m", "nhtrack.app.cli", "reproduce", "--out", str(d), "--animate",
                           "--every", "4"],
                          capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr
    return d


@pytest.fixture(scope="module")
def summary(out):
    return (out / "summary.md").read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def rows(summary):
    table = [ln for ln in summary.splitlines() if ln.startswith("| ") and not ln.startswith("| run |")]
    parsed = [dict(zip(COLUMNS, (c.strip() for c in ln.strip("|").split(" | ")))) for ln in table]
    assert all(len(r) == len(COLUMNS) for r in parsed)
    return {r["run"]: r for r in parsed}


def test_console_script_reproduce_writes_seven_figures(out):
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == sorted(FIGURES)
    assert all((out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (out / p).stat().st_size > 20_000
               for p in pngs)
    assert not [p for p in out.iterdir() if p.name.startswith(".nhtrack-tmp-")]   # atomic writes left nothing


def test_reproduce_animates_the_point_and_the_circle(out):
    from PIL import Image
    from nhtrack.app.animate import frame_times
    for name in ("point", "circle"):
        with Image.open(out / f"{name}.gif") as im:
            assert im.n_frames == frame_times(0.0, 20.0, 20.0, 1.0, 4).size == 101
            assert im.size == (440, 400) and im.info["duration"] == 200      # every 4th frame of 20 fps


def test_summary_rows(rows):
    assert rows["circle (Figs. 4-6)"]["status"] == "OK"
    assert rows["point, law as printed (Figs. 1-3)"]["status"] == "OK"
    assert len(rows) == 7


def test_summary_T_has_enough_digits(rows):
    fast = rows["fast arrival (0.1 m, 1 m/s), law as printed"]
    assert fast["status"] == "MAX_STEPS"        # it passes through the target at speed: no arrival, no value
    assert 0.14 < float(fast["T"]) < 0.15        # stops at t = 0.147 s, not "T = 0"
    assert float(rows["point, law as printed (Figs. 1-3)"]["T"]) == 20.0
    assert float(rows["point, terminal hold tol=0.001, 60 s (Fig. 2, right)"]["T"]) == 60.0


def test_summary_has_no_rate_for_a_short_fit_window(rows, summary):
    fast = rows["fast arrival (0.1 m, 1 m/s), law as printed"]
    assert fast["window"] == "[0.00, 0.14]"           # the window is shown, the fit over it is not
    assert fast["rate"] == DASH and fast["r2"] == DASH
    assert fast["rms10"] == DASH and fast["max10"] == DASH     # shorter than the 10 s window
    hold = rows["fast arrival, terminal hold"]
    assert float(hold["rate"]) > 0.9 and float(hold["r2"]) > 0.99
    assert "shorter than 1 s or 10 samples" in summary


def _predicted_mismatch_error(p: AUVParams, rel: float, k1: float, k3: float, k4: float,
                              radius: float = 5.0, omega: float = 1.0) -> float:
    """Steady |e1| on the circle when the plant's yaw drag is (1 + rel) times the model's.

    The uncancelled drag is a yaw-acceleration disturbance delta = -rel |D_r| omega / m33 at the yaw rate
    omega; the heading loop (36) settles where (k3 + k4) sin(theta) = delta. The outer loop then moves
    along R(theta) w: in the frame turning with the reference, e1 = E e^{i omega t} with
    E (i omega + k1 e^{i theta}) = i omega r (e^{i theta} - 1).
    """
    delta = -rel * abs(p.D_r) * omega / p.m33
    theta = math.asin(delta / (k3 + k4))
    z = complex(0, omega) + k1 * complex(math.cos(theta), math.sin(theta))
    return radius * omega * abs(complex(math.cos(theta) - 1, math.sin(theta))) / abs(z)


def test_summary_mismatch_row_has_the_steady_error(rows):
    r = rows["circle, plant D_r +10 % (Fig. 5b)"]
    assert r["status"] == "OK"
    rms, emax = float(r["rms10"]), float(r["max10"])
    g = DEFAULT_GAINS
    expected = _predicted_mismatch_error(AUVParams(), MISMATCH["D_r"], g.outer_rate(), g.k3, g.k4)
    assert expected == pytest.approx(0.2606, abs=1e-4)
    assert rms == pytest.approx(expected, rel=1e-3) and emax == pytest.approx(expected, rel=1e-3)
    assert rms <= emax < 1.01 * rms                    # a constant error, not a decaying one
    assert r["rate"] == DASH                           # |e1| never falls below 0.1 m
    exact = rows["circle (Figs. 4-6)"]
    assert float(exact["final"]) < 1e-6 and float(exact["rate"]) == pytest.approx(1.0, abs=1e-3)


def test_summary_explains_the_steady_error(summary):
    assert "slight steady state error" in summary
    assert "cancels f exactly, leaving v' = u_hat" in summary
    assert "abs(theta) = 0.0711 rad" in summary
    assert "u1 < 1e-05 N" in summary
