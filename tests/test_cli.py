"""The CLI: names, CSV contract, one-line errors with exit code 2."""
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from nhtrack.cli import main
from nhtrack.sim.result import CSV_COLUMNS


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_simulate_writes_csv(tmp_path, capsys):
    out = tmp_path / "c.csv"
    rc, so, se = run(["simulate", "--scenario", "circle", "--t-final", "5", "--dt-out", "0.1",
                      "--plant", "constrained", "--out", str(out)], capsys)
    assert rc == 0, se
    header = out.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS)
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (51, 18)
    assert np.all(np.isfinite(data))


def test_simulate_point_hold_and_params(tmp_path, capsys):
    p = tmp_path / "p.toml"
    p.write_text("[auv]\nIzz = 0.08\n")
    out = tmp_path / "p.csv"
    rc, so, se = run(["simulate", "--scenario", "point", "--terminal", "hold", "--terminal-tol", "1e-2",
                      "--params", str(p), "--t-final", "30", "--gains", "1,5,25,10", "--rtol", "1e-8",
                      "--atol", "1e-9", "--out", str(out)], capsys)
    assert rc == 0, se
    d = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.hypot(d[-1, 7], d[-1, 8]) < 1e-2


def test_simulate_user_reference(tmp_path, capsys, monkeypatch):
    (tmp_path / "myref.py").write_text(textwrap.dedent("""
        import math
        def line(t):
            return (t, 1.0), (1.0, 0.0), (0.0, 0.0), (0.0, 0.0)
        def bad(t):
            return (float('nan'), 0), (1, 0), (0, 0), (0, 0)
    """))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    rc, so, se = run(["simulate", "--reference", "myref:line", "--x0", "0,0,0,1,0", "--t-final", "10",
                      "--out", "l.csv"], capsys)
    assert rc == 0, se
    d = np.loadtxt(tmp_path / "l.csv", delimiter=",", skiprows=1)
    assert abs(d[-1, 7]) < 1e-3 and abs(d[-1, 8]) < 1e-3
    rc, so, se = run(["simulate", "--reference", "myref:bad", "--out", "b.csv"], capsys)
    assert rc == 2 and "non-finite" in se and se.count("\n") == 1


def test_start_on_the_target_is_refused_with_the_fix(tmp_path, capsys):
    """The law as printed has no value at its target: exit 2, a pointer to the hold, nothing written."""
    out = tmp_path / "s.csv"
    rc, so, se = run(["simulate", "--scenario", "point", "--x0", "5,-5,0,0,0", "--out", str(out)], capsys)
    assert rc == 2 and "--terminal hold" in se and se.count("\n") == 1
    assert not out.exists()
    rc, so, se = run(["simulate", "--scenario", "point", "--x0", "5,-5,0,0,0", "--terminal", "hold",
                      "--t-final", "2", "--out", str(out)], capsys)
    assert rc == 0, se


def test_simulate_with_plant_options(tmp_path):
    out = tmp_path / "sat.csv"
    rc = main(["simulate", "--scenario", "circle", "--plant", "constrained", "--u-max", "30", "--tau", "0.05",
               "--current", "0.1,0", "--noise", "0.01,0.005,0.01,0.01", "--seed", "3", "--t-final", "10",
               "--dt-out", "0.1", "--rtol", "1e-8", "--atol", "1e-10", "--out", str(out)])
    assert rc == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data.size == 101 and np.all(np.isfinite(data["q1"]))


@pytest.mark.parametrize("args, key", [(["--u-max", "-1"], "--u-max"), (["--current", "1"], "--current"),
                                       (["--noise", "0.1,0.1"], "--noise"), (["--delta-max", "4"], "delta_max")])
def test_bad_plant_options_on_the_cli(tmp_path, capsys, args, key):
    rc = main(["simulate", "--scenario", "circle", *args, "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and key in err and err.count("\n") == 1


def test_plant_options_refuse_the_dae_plant(tmp_path, capsys):
    rc = main(["simulate", "--scenario", "circle", "--plant", "dae", "--tau", "0.1", "--out", str(tmp_path / "x.csv")])
    assert rc == 2 and "--plant dae" in capsys.readouterr().err


# -- issue 10: output integrity ----------------------------------------------------------------------
REFS = textwrap.dedent("""
    def fails(t):
        if t > 2.0:
            raise RuntimeError("boom")
        return (5.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)
    def nan_late(t):
        return (float("nan") if t > 2.0 else 5.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)
    def interrupt(t):
        if t > 1.0:
            raise KeyboardInterrupt
        return (5.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)
""")


@pytest.fixture
def refs_dir(tmp_path, monkeypatch):
    (tmp_path / "userrefs.py").write_text(REFS)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_non_finite_outputs_never_reach_the_csv(tmp_path, capsys):
    """m = 1e300 overflows the thrust (8): once a status OK with u1 = inf in every row."""
    p = tmp_path / "big.toml"
    p.write_text("m = 1e300\n")
    out = tmp_path / "big.csv"
    rc, so, se = run(["simulate", "--scenario", "circle", "--params", str(p), "--t-final", "2", "--out", str(out)],
                     capsys)
    assert rc == 2 and "non-finite u" in se and not out.exists()


@pytest.mark.parametrize("ref", ["fails", "nan_late"])
def test_a_reference_failing_mid_run_keeps_the_rows(refs_dir, capsys, ref):
    rc, so, se = run(["simulate", "--reference", f"userrefs:{ref}", "--t-final", "5", "--out", "r.csv"], capsys)
    assert rc == 3 and "FAILED" in se and "t=2" in se and se.count("\n") == 1
    d = np.loadtxt(refs_dir / "r.csv", delimiter=",", skiprows=1)
    assert 1.5 < d[-1, 0] <= 2.0 and np.all(np.isfinite(d)) and d.shape[1] == len(CSV_COLUMNS)


def test_ctrl_c_writes_the_rows_so_far(refs_dir, capsys):
    rc, so, se = run(["simulate", "--reference", "userrefs:interrupt", "--t-final", "5", "--out", "i.csv"], capsys)
    assert rc == 130 and "interrupted at t=" in se and "study" not in se
    d = np.loadtxt(refs_dir / "i.csv", delimiter=",", skiprows=1)
    assert 0.5 < d[-1, 0] <= 1.0 and np.all(np.isfinite(d))


def test_an_interrupted_csv_write_leaves_the_old_file(tmp_path, monkeypatch, capsys):
    """The CSV goes through a temporary file and a rename: a write that dies leaves the old file whole."""
    import csv as csv_module
    real_writer = csv_module.writer
    out = tmp_path / "c.csv"
    out.write_text("old,file\n1,2\n")

    class Dying:
        def __init__(self, fh):
            self.w, self.n = real_writer(fh), 0

        def writerow(self, row):
            self.n += 1
            if self.n > 10:
                raise KeyboardInterrupt           # as a kill mid-write would
            self.w.writerow(row)

    monkeypatch.setattr("nhtrack.sim.result.csv.writer", Dying)
    from nhtrack import CircleReference, GeometricController, ReducedPlant, simulate
    res = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 1.0)
    with pytest.raises(KeyboardInterrupt):
        res.to_csv(out)
    assert out.read_text() == "old,file\n1,2\n"
    assert [p.name for p in tmp_path.iterdir()] == ["c.csv"]          # no temporary left


def test_the_tracking_verdict_is_reported(tmp_path, capsys):
    rc, so, se = run(["simulate", "--scenario", "circle", "--plant", "unconstrained", "--u-max", "1",
                      "--t-final", "10", "--dt-out", "0.1", "--out", str(tmp_path / "u.csv")], capsys)
    assert rc == 0 and "tracking NOT converged" in se and "final |e1|" in se
    rc, so, se = run(["simulate", "--scenario", "circle", "--t-final", "20", "--dt-out", "0.1",
                      "--out", str(tmp_path / "c.csv")], capsys)
    assert rc == 0 and "tracking converged" in se


def test_the_step_budget_stops_a_run_with_its_rows(tmp_path, capsys):
    out = tmp_path / "m.csv"
    rc, so, se = run(["simulate", "--scenario", "circle", "--max-steps", "20", "--out", str(out)], capsys)
    assert rc == 3 and "MAX_STEPS" in se and "--max-steps" in se
    assert 2 < len(out.read_text().splitlines()) < 2001


def test_negative_numbers_are_values(tmp_path, capsys):
    out = tmp_path / "n.csv"
    rc, so, se = run(["simulate", "--scenario", "circle", "--x0", "-1,-0.5,-.25,0,0", "--current", "-0.1,0",
                      "--t-final", "1", "--dt-out", "0.5", "--out", str(out)], capsys)
    assert rc == 0, se
    first = np.loadtxt(out, delimiter=",", skiprows=1)[0]
    assert first[1:4].tolist() == [-1.0, -0.5, -0.25]


def test_progress_bar_after_the_delay(monkeypatch, capsys):
    import importlib
    sim = importlib.import_module("nhtrack.sim.simulate")      # the module, not the function it exports
    monkeypatch.setattr(sim, "PROGRESS_DELAY", 0.0)
    from nhtrack import CircleReference, GeometricController, ReducedPlant
    sim.simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 2.0, progress=True)
    assert "simulate" in capsys.readouterr().err
    sim.simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 2.0)
    assert capsys.readouterr().err == ""


# -- issue 10: help ----------------------------------------------------------------------------------
def test_help_shows_defaults_units_exit_codes(capsys):
    from nhtrack import __version__
    from nhtrack.cli import build_parser
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"nhtrack {__version__}"
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices
    for name, cmd in sub.items():
        for action in cmd._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"
    text = sub["simulate"].format_help()
    assert "(default: 0.01)" in text and "unconstrained" in text and "exit codes" in text
    assert "40 for lemniscate" in text
    assert "nhtrack.analysis.spec" in sub["study"].format_help()
    assert "NonholonomicSystem" in sub["derive"].format_help()


def test_the_study_format_in_the_help_is_a_valid_study():
    import tomllib
    from nhtrack.analysis.spec import StudySpec
    from nhtrack.cli import STUDY_FORMAT
    body = "\n".join(line[2:] for line in STUDY_FORMAT.splitlines() if line.startswith("  "))
    spec = StudySpec.from_mapping(tomllib.loads(body))
    assert spec.n == 1000 and {d.key for d in spec.dims} == {"plant.D_r", "x0.q3"}
