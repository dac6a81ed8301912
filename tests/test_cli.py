"""The CLI: names, CSV contract, one-line errors with exit code 2."""
import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from nhtrack.app.cli import main
from nhtrack.registry import CONTROLLERS, PLANTS, REFERENCES
from nhtrack.results import CSV_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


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


def test_a_vehicle_whose_thrust_would_overflow_is_refused_before_the_run(tmp_path, capsys, recwarn):
    """A mass of 5.075e306 puts |ubar(0)| of the circle above the largest double (0.2 wrote u1 = inf, 0.3 ended
    the result at the first non-finite output): since 0.4.1 a parameter beyond 1e9 in SI units is refused
    at the boundary, in one line, and nothing is written. (A non-finite output of a law still ends a result
    at that sample: tests/test_simulate.py.)"""
    p = tmp_path / "big.toml"
    m = 5.075e306
    p.write_text(f"m = {m!r}\nIzz = {m * 0.5**2 / 12!r}\n")
    out = tmp_path / "big.csv"
    rc, so, se = run(["simulate", "--scenario", "circle", "--params", str(p), "--t-final", "2", "--out", str(out)],
                     capsys)
    assert rc == 2 and "AUVParams.m" in se and "1e+09" in se and se.count("\n") == 1 and not out.exists()
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]     # the one line is all stderr gets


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

    monkeypatch.setattr("nhtrack.results.csv.writer", Dying)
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
    import nhtrack.solvers.scipy_ivp as scipy_path                # where the SciPy path's bar is made
    monkeypatch.setattr(scipy_path, "PROGRESS_DELAY", 0.0)
    from nhtrack import CircleReference, GeometricController, ReducedPlant, simulate
    simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 2.0, progress=True)
    assert "simulate" in capsys.readouterr().err
    simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 2.0)
    assert capsys.readouterr().err == ""


# -- issue 10: help ----------------------------------------------------------------------------------
def test_help_shows_defaults_units_exit_codes(capsys):
    from nhtrack import __version__
    from nhtrack.app.cli import build_parser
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
    assert "nhtrack.studies.spec" in sub["study"].format_help()
    assert "NonholonomicSystem" in sub["derive"].format_help()


def test_the_study_format_in_the_help_is_a_valid_study():
    import tomllib
    from nhtrack.app.cli import STUDY_FORMAT
    from nhtrack.studies.spec import StudySpec
    body = "\n".join(line[2:] for line in STUDY_FORMAT.splitlines() if line.startswith("  "))
    spec = StudySpec.from_mapping(tomllib.loads(body))
    assert spec.n == 1000 and {d.key for d in spec.dims} == {"plant.D_r", "x0.q3"}


# -- 0.2: components by name (--controller, nhtrack list, study files), the console script ------------
def _listed(text):
    """``nhtrack list``'s output as {heading: [first word of each line under it]}."""
    out, head = {}, None
    for line in text.splitlines():
        if line.endswith(":") and not line.startswith(" "):
            head = line[:-1]
            out[head] = []
        elif line.startswith("  ") and head is not None:
            out[head].append(line.split()[0])
    return out


def test_list_prints_each_registered_component_on_its_own_line(capsys):
    rc, so, se = run(["list"], capsys)
    assert rc == 0 and se == ""
    listed = _listed(so)
    for head, reg in (("controllers", CONTROLLERS), ("references", REFERENCES), ("plants", PLANTS)):
        assert sorted(listed[head]) == sorted(reg) and len(reg) > 0, head      # each name once, nothing else
        for name in reg:
            (line,) = [ln for ln in so.splitlines() if ln.split()[:1] == [name]]
            assert reg[name].summary and reg[name].summary in line           # with its one-line summary
    assert {"geometric"} <= set(listed["controllers"])
    assert {"point", "circle", "lemniscate"} <= set(listed["references"])
    assert {"reduced", "constrained", "unconstrained", "dae"} <= set(listed["plants"])


@pytest.fixture
def my_controller(monkeypatch):
    """A controller registered by user code (the registry is restored afterwards): the geometric law with a
    slower outer loop, k1 = 0.5."""
    from nhtrack import Gains, GeometricController, register_controller
    monkeypatch.setattr(CONTROLLERS, "_entries", dict(CONTROLLERS._entries))

    def slow(gains=None, model=None, terminal=None, **_):
        """the geometric law with k1 = 0.5"""
        kw = {k: v for k, v in (("model", model), ("terminal", terminal)) if v is not None}
        return GeometricController(gains=Gains(k1=0.5), **kw)
    register_controller("slow_geometric", slow)
    return "slow_geometric"


def test_a_registered_controller_is_listed_and_simulated_by_name(tmp_path, capsys, my_controller):
    rc, so, se = run(["list"], capsys)
    assert rc == 0 and my_controller in _listed(so)["controllers"] and "k1 = 0.5" in so
    out, ref = tmp_path / "mine.csv", tmp_path / "geo.csv"
    base = ["simulate", "--scenario", "circle", "--t-final", "3", "--dt-out", "0.1"]
    assert run([*base, "--controller", my_controller, "--out", str(out)], capsys)[0] == 0
    assert run([*base, "--out", str(ref)], capsys)[0] == 0
    mine, geo = (np.loadtxt(f, delimiter=",", skiprows=1) for f in (out, ref))
    assert mine.shape == geo.shape == (31, len(CSV_COLUMNS))
    assert not np.array_equal(mine, geo)                                  # another law ran


def test_simulate_controller_geometric_is_the_default(tmp_path, capsys):
    base = ["simulate", "--scenario", "circle", "--plant", "constrained", "--t-final", "3", "--dt-out", "0.1"]
    named, default = tmp_path / "named.csv", tmp_path / "default.csv"
    rc, so, se = run([*base, "--controller", "geometric", "--out", str(named)], capsys)
    assert rc == 0, se
    assert run([*base, "--out", str(default)], capsys)[0] == 0
    assert named.read_text().splitlines()[0] == ",".join(CSV_COLUMNS)
    assert named.read_bytes() == default.read_bytes()


def test_an_unknown_controller_exits_2_naming_the_choices(tmp_path, capsys):
    out = tmp_path / "x.csv"
    out.write_text("keep\n")
    rc, so, se = run(["simulate", "--scenario", "circle", "--controller", "pid", "--out", str(out)], capsys)
    assert rc == 2 and se.startswith("nhtrack: error:") and se.count("\n") == 1, se
    assert "--controller" in se and "'pid'" in se and all(f"'{n}'" in se for n in CONTROLLERS)
    assert out.read_text() == "keep\n"


STUDY_WITH_CONTROLLER = """[study]
name = "named"
t_final = 4.0
dt_out = 0.1
[scenario]
reference = "circle"
controller = "{controller}"
[vary]
"x0.theta0" = {{ values = [-1.0, 0.0, 1.0] }}
"""


def test_a_study_file_names_its_controller(tmp_path, capsys):
    pytest.importorskip("pyarrow", reason="studies need the optional extra nhtrack[study] (pyarrow)")
    from nhtrack.studies.runner import load_study
    f = tmp_path / "named.toml"
    f.write_text(STUDY_WITH_CONTROLLER.format(controller="geometric"))
    rc, so, se = run(["study", str(f), "--out", str(tmp_path / "named.parquet"), "--no-progress"], capsys)
    assert rc == 0, se
    assert "named: 3 runs (OK: 3)" in so
    res = load_study(tmp_path / "named.parquet")
    assert res.spec.controller == "geometric" and (res["status"] == "OK").all()
    plain = tmp_path / "plain.toml"                              # the same study without the key: the same runs
    plain.write_text(STUDY_WITH_CONTROLLER.format(controller="geometric").replace('controller = "geometric"\n', ""))
    assert run(["study", str(plain), "--out", str(tmp_path / "plain.parquet"), "--no-progress"], capsys)[0] == 0
    other = load_study(tmp_path / "plain.parquet")
    assert np.array_equal(res["final_e1"], other["final_e1"]) and np.array_equal(res["rms_e1"], other["rms_e1"])


def test_a_study_file_with_an_unknown_controller_fails_naming_the_key(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(STUDY_WITH_CONTROLLER.format(controller="pid"))
    rc, so, se = run(["study", str(f), "--out", str(tmp_path / "bad.parquet"), "--no-progress"], capsys)
    assert rc == 2 and se.startswith("nhtrack: error:") and se.count("\n") == 1, se
    assert "[scenario] controller" in se and "'pid'" in se and "geometric" in se and "bad.toml" in se
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_a_study_file_runs_a_registered_controller(tmp_path, capsys, my_controller):
    pytest.importorskip("pyarrow", reason="studies need the optional extra nhtrack[study] (pyarrow)")
    f = tmp_path / "mine.toml"
    f.write_text(STUDY_WITH_CONTROLLER.format(controller=my_controller).replace('"named"', '"mine"'))
    rc, so, se = run(["study", str(f), "--out", str(tmp_path / "mine.parquet"), "--no-progress"], capsys)
    assert rc == 0, se
    assert "mine: 3 runs (OK: 3)" in so
    f.write_text(f.read_text() + '"gains.k1" = { values = [1.0, 2.0] }\n')     # the gains are the geometric law's
    rc, so, se = run(["study", str(f), "--out", str(tmp_path / "mine2.parquet"), "--no-progress"], capsys)
    assert rc == 2 and "gains" in se and my_controller in se and se.count("\n") == 1, se


def test_the_console_script_is_the_cli_of_this_package():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    import nhtrack
    import nhtrack.app.cli
    assert meta["scripts"]["nhtrack"] == "nhtrack_cli:program" and nhtrack.app.cli.main is main
    assert meta["version"] == nhtrack.__version__ == "0.8.0"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(SRC), os.environ.get("PYTHONPATH")]))}
    outs = []
    for argv in (["-m", "nhtrack", "list"], ["-m", "nhtrack.app.cli", "list"], ["-m", "nhtrack", "--version"]):
        proc = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120, env=env)
        assert proc.returncode == 0, proc.stderr
        outs.append(proc.stdout)
    assert outs[0] == outs[1] and "geometric" in _listed(outs[0])["controllers"]
    assert outs[2].strip() == "nhtrack 0.8.0"


def test_main_called_from_python_leaves_the_callers_ctrl_c_alone(tmp_path):
    """Only the program takes over SIGINT (main(program=True)); a Python caller keeps its own handler."""
    import signal
    before = signal.getsignal(signal.SIGINT)
    assert main(["simulate", "--scenario", "circle", "--t-final", "1", "--out", str(tmp_path / "c.csv"),
                 "--no-progress"]) == 0
    assert signal.getsignal(signal.SIGINT) is before
