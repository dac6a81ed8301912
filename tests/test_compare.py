"""``nhtrack compare`` on a tiny setting: the files, and numbers that agree with runs made without it."""
import csv

import numpy as np
import pytest

from nhtrack import ReducedPlant, ScipyIntegrator, simulate
from nhtrack.app.cli import main
from nhtrack.app.compare import CSV_COLUMNS, CompareSettings, _controller, _draws
from nhtrack.app.scenarios import get_scenario

pytest.importorskip("casadi")
ARGS = ["compare", "--controllers", "kanayama,nmpc", "--scenarios", "circle,point", "--mc-runs", "3",
        "--nmpc-mc-runs", "1", "--t-final", "4", "--t-transient", "2", "--workers", "2", "--no-progress"]


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp")
    assert main([*ARGS, "--out", str(out)]) == 0
    with open(out / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return out, rows


def test_compare_writes_the_table_the_csv_and_three_figures(table):
    out, rows = table
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.md", "compare_error.png",
                                                      "compare_paths.png", "compare_thrust.png"]
    assert tuple(rows[0]) == CSV_COLUMNS and len(rows) == 4
    assert [(r["controller"], r["scenario"]) for r in rows] == [("kanayama", "circle"), ("kanayama", "point"),
                                                               ("nmpc", "circle"), ("nmpc", "point")]
    md = (out / "compare.md").read_text()
    assert "## circle" in md and "## point" in md and md.count("not run") == 6      # no Monte-Carlo at the point
    assert "Solve time per sample" in md and "nmpc on circle" in md
    assert "{" not in md and "Wall time " in md and " worker(s)" in md            # every field formatted


def test_the_nominal_metrics_are_those_of_a_plain_run(table):
    _, rows = table
    sc = get_scenario("circle")
    res = simulate(ReducedPlant(), _controller("kanayama", sc.reference, CompareSettings()), sc.reference,
                   sc.start(5), 4.0, dt_out=0.05, integrator=ScipyIntegrator("DOP853", rtol=1e-9, atol=1e-12))
    m = res.metrics(2.0, 1e-2)
    row = rows[0]
    for k in ("final_e1", "rms_e1", "iae", "itae", "control_energy", "tv_u", "max_u1"):
        assert float(row[k]) == pytest.approx(m[k], rel=1e-12), k


def test_the_monte_carlo_median_is_that_of_the_same_vehicles_on_scipy(table):
    _, rows = table
    settings = CompareSettings(controllers=("kanayama",), scenarios=("circle",), mc_runs=3, t_final=4.0,
                               t_transient=2.0)
    sc = get_scenario("circle")
    rms = [simulate(ReducedPlant(p), _controller("kanayama", sc.reference, settings), sc.reference, sc.start(5),
                    4.0, dt_out=0.05, integrator=ScipyIntegrator(rtol=1e-11, atol=1e-13)).metrics(2.0, 1e-2)["rms_e1"]
           for p in _draws(settings, 3)]
    assert int(rows[0]["mc_runs"]) == 3 and int(rows[0]["mc_failed"]) == 0
    assert float(rows[0]["mc_median_rms_e1"]) == pytest.approx(np.median(rms), rel=1e-6)
    assert int(rows[2]["mc_runs"]) == 1                                 # NMPC: --nmpc-mc-runs of them


def test_what_each_law_does_at_the_point_is_in_the_table(table):
    _, rows = table
    point = {r["controller"]: r for r in rows if r["scenario"] == "point"}
    assert point["kanayama"]["verdict"].startswith("does not converge") and point["kanayama"]["status"] == "OK"
    assert float(point["nmpc"]["final_e1"]) < float(point["kanayama"]["final_e1"])
