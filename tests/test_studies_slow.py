"""The shipped studies end to end, with their headline findings (docs/studies.md). ``pytest -m slow``."""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyarrow", reason="studies need the optional extra nhtrack[study] (pyarrow)")

from nhtrack.studies.runner import run_study, save_study_figures  # noqa: E402
from nhtrack.studies.spec import StudySpec  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _run(name, tmp_path):
    res = run_study(StudySpec.from_toml(ROOT / "studies" / f"{name}.toml"), tmp_path / f"{name}.parquet")
    files = save_study_figures(res, tmp_path)
    assert files and all(f.stat().st_size > 10_000 for f in files)
    return res


def test_basin_point_fails_exactly_on_theta0_pi(tmp_path):
    r = _run("basin_point", tmp_path)
    at_pi = np.isclose(np.abs(r["x0.theta0"]), np.pi)
    assert r.n == 10_100
    assert r["converged"][~at_pi].all() and not r["converged"][at_pi].any()
    assert np.nanmax(r["settling_time"]) < 12.0


def test_basin_circle_converges_everywhere(tmp_path):
    r = _run("basin_circle", tmp_path)
    assert r.n == 10_100 and r["converged"].all()


def test_near_pi_delay_is_logarithmic(tmp_path):
    r = _run("near_pi", tmp_path)
    d = np.pi - r["x0.theta0"]
    ok = d > 0
    slope = np.polyfit(np.log10(d[ok]), r["settling_time"][ok], 1)[0]
    assert -1.7 < slope < -1.45 and r["status"][~ok].tolist() == ["DIVERGED"]


def test_monte_carlo_error_is_set_by_yaw_drag(tmp_path):
    r = _run("monte_carlo", tmp_path)
    assert r.n == 10_000 and (r["status"] == "OK").all()
    rms = r["rms_e1"]
    assert 0.35 < np.median(rms) < 0.42 and np.max(rms) < 0.9
    assert np.corrcoef(np.abs(r["plant.D_r"]), rms)[0, 1] > 0.97
    for k in ("m", "Izz", "X_udot", "Y_vdot", "N_rdot", "D_u", "D_v"):
        assert abs(np.corrcoef(np.abs(r[f"plant.{k}"]), rms)[0, 1]) < 0.05, k


def test_unconstrained_breaks_at_paper_damping_and_at_low_thrust(tmp_path):
    r = _run("unconstrained", tmp_path)
    dv, um, dm, cx = (r[k] for k in ("plant_value.D_v", "options.u_max", "options.delta_max", "options.current_x"))
    ok = r["status"] == "OK"
    paper = dv == -19.9
    assert not (ok[paper] & (r["rms_e1"][paper] < 1.0)).any()
    still = (dm == np.pi) & (cx == 0) & (um == np.inf)
    for d, err in ((-597.0, 0.041), (-1990.0, 0.012), (-19900.0, 0.0012)):
        s = still & (dv == d)
        assert np.allclose(r["rms_e1"][s], err, rtol=0.05)
    assert (r["rms_e1"][(um <= 10.0)] > 100).all()                   # lost below 15 N
