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


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--scenario", "nope", "--out", "x.csv"], "invalid choice"),
    (["simulate", "--scenario", "circle"], "--out"),
    (["simulate", "--out", "x.csv"], "--scenario"),
    (["simulate", "--scenario", "circle", "--gains", "1,2,3", "--out", "x.csv"], "--gains needs 4"),
    (["simulate", "--scenario", "circle", "--gains", "1,-5,25,10", "--out", "x.csv"], "Gains.k2"),
    (["simulate", "--scenario", "circle", "--x0", "a,b,c,d,e", "--out", "x.csv"], "--x0"),
    (["simulate", "--scenario", "circle", "--t-final", "0", "--out", "x.csv"], "--t-final"),
    (["simulate", "--scenario", "circle", "--rtol", "abc", "--out", "x.csv"], "--rtol"),
    (["simulate", "--scenario", "circle", "--plant", "magic", "--out", "x.csv"], "invalid choice"),
    (["simulate", "--scenario", "circle", "--terminal", "hold", "--out", "x.csv"], "constant reference"),
    (["simulate", "--scenario", "circle", "--params", "/no/such.toml", "--out", "x.csv"], "not found"),
    (["simulate", "--reference", "nomodule_xyz:f", "--out", "x.csv"], "cannot import"),
    (["simulate", "--reference", "justtext", "--out", "x.csv"], "MODULE:CALLABLE"),
    (["simulate", "--scenario", "circle", "--out", "/no/such/dir/x.csv"], "does not exist"),
    (["frobnicate"], "invalid choice"),
    ([], "required"),
])
def test_bad_arguments_one_line_exit_2(argv, needle, capsys):
    rc, so, se = run(argv, capsys)
    assert rc == 2
    assert needle in se
    assert se.count("\n") == 1 and se.startswith("nhtrack: error:")
    assert "Traceback" not in se


def test_bad_toml_key_is_named(tmp_path, capsys):
    p = tmp_path / "p.toml"
    p.write_text("mass = 3\n")
    rc, so, se = run(["simulate", "--scenario", "circle", "--params", str(p), "--out", str(tmp_path / "x.csv")],
                     capsys)
    assert rc == 2 and "'mass'" in se


def test_failed_simulation_exit_3(tmp_path, capsys):
    out = tmp_path / "s.csv"
    rc, so, se = run(["simulate", "--scenario", "point", "--x0", "5,-5,0,0,0", "--out", str(out)], capsys)
    assert rc == 3 and "SINGULAR" in se
    assert len(out.read_text().splitlines()) == 2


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
