"""One-file runs: ``simulate --config``, ``--save-config`` and the CSV's sidecar.

The round trip is exact: a run, its ``--save-config``, and the run again from that file write the
same CSV byte for byte; so does a run from the CSV's sidecar.
"""
from __future__ import annotations

import tomllib

import pytest

import nhtrack
from nhtrack.app.cli import main
from tests.support import slow

ROBUST_PARAMS = """\
D_r = -1.6
[controller]
observer = { omega = 3.0 }
"""

VARIANTS = {
    "formula_noise_limits": ["--reference-expr", "a*sin(t/2); 3*sin(t)", "--reference-param", "a=4", "--u-max", "60",
                             "--noise", "0.01,0.001,0.01,0.001", "--seed", "7", "--t-final", "6"],
    "point_hold_model_error_engine": ["--scenario", "point", "--terminal", "hold", "--terminal-tol", "0.01", "--terminal-speed", "0.05",
                                      "--plant", "constrained", "--plant-params", "{dir}/plant.toml",
                                      "--integrator", "engine", "--t-final", "8"],
    "robust_controller_table": ["--scenario", "circle", "--controller", "robust", "--params", "{dir}/robust.toml",
                                "--x0", "1,-1,0.5,0,0", "--t-final", "6"],
    "formula_current_dae": ["--scenario", "circle", "--plant", "dae", "--current-expr", "0.1*sin(w*t); -0.05",
                            "--current-param", "w=0.5", "--t-final", "3"],
}


def _run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture
def files(tmp_path):
    (tmp_path / "plant.toml").write_text("D_r = -2.0\nm = 3.2\n")
    (tmp_path / "robust.toml").write_text(ROBUST_PARAMS)
    (tmp_path / "robust_plant.toml").write_text("D_u = -0.2\n")
    return tmp_path


#: every option of simulate at a value other than its default (the sources and flags that exclude these aside)
EVERY_OPTION = ["--reference-expr", "a*sin(t/2); 3*sin(t)", "--reference-param", "a=4", "--controller", "geometric",
                "--gains", "1,4,20,8", "--x0", "0.5,-0.5,0.2,0.1,0", "--t-final", "3", "--dt-out", "0.02",
                "--max-samples", "5000", "--plant", "constrained", "--params", "{dir}/plant.toml",
                "--plant-params", "{dir}/robust_plant.toml", "--terminal", "none", "--integrator", "scipy",
                "--rtol", "1e-8", "--atol", "1e-11", "--max-steps", "100000", "--tracking-tol", "0.02",
                "--u-max", "80", "--delta-max", "1.4", "--tau", "0.05", "--current", "0.1,0",
                "--noise", "0.001,0.0005,0.001,0.001", "--noise-dt", "0.02", "--seed", "3"]
VARIANTS["every_option"] = EVERY_OPTION
VARIANTS["sampled"] = ["--scenario", "circle", "--plant", "constrained", "--t-final", "2", "--sample-time", "0.01",
                       "--substeps", "2", "--controller", "eso"]


@pytest.mark.parametrize("variant", [slow(v) if v == "point_hold_model_error_engine" else v for v in sorted(VARIANTS)])
def test_a_saved_configuration_repeats_the_run_bit_for_bit(files, capsys, variant):
    argv = [a.format(dir=files) for a in VARIANTS[variant]]
    first, cfg = files / "a.csv", files / "cfg" / "run.toml"
    cfg.parent.mkdir()
    rc, _, err = _run(["simulate", *argv, "--out", str(first), "--save-config", str(cfg), "--no-progress"], capsys)
    assert rc == 0, err
    again = files / "b.csv"
    rc, _, err = _run(["simulate", "--config", str(cfg), "--out", str(again), "--no-progress"], capsys)
    assert rc == 0, err
    assert again.read_bytes() == first.read_bytes()
    saved = tomllib.loads(cfg.read_text())
    assert saved["out"] == "../a.csv"                                 # relative to the config's folder
    if variant == "every_option":                                     # the file holds every option given
        from nhtrack.app.runconfig import ANIMATION, CONFIG_FREE, _actions
        from nhtrack.app.cli import build_parser
        sub = build_parser()._subparsers._group_actions[0].choices["simulate"]      # noqa: SLF001
        other_sources = {"scenario", "reference", "differentiate", "terminal_tol", "terminal_speed", "plugins", "current_expr",
                         "current_param", "sample_time", "substeps", "sil"}      # the sampled loop: a variant of its own
        assert set(saved) - {"provenance"} == set(_actions(sub)) - set(CONFIG_FREE) - other_sources - set(ANIMATION)
        assert saved["dt_out"] == 0.02 and saved["noise_dt"] == 0.02 and saved["delta_max"] == 1.4
    assert "params" in saved and saved["params"]["l"] == nhtrack.AUVParams().l      # the parameters inline
    # the sidecar says the same, and repeats the run too
    side = tomllib.loads((files / "b.csv.toml").read_text())
    prov = side.pop("provenance")
    assert prov["nhtrack"] == nhtrack.__version__ and prov["status"] == "OK"
    assert prov["rows"] == len(again.read_text().splitlines()) - 1
    assert {k: v for k, v in side.items() if k != "out"} == {k: v for k, v in saved.items()
                                                               if k not in ("out", "provenance")}
    (files / "b.csv").rename(files / "c.csv")
    rc, _, err = _run(["simulate", "--config", str(files / "b.csv.toml"), "--no-progress"], capsys)
    assert rc == 0, err
    assert (files / "b.csv").read_bytes() == first.read_bytes()


def test_a_reference_param_on_the_command_line_keeps_the_files_others(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text('reference_expr = ["a*cos(t)", "b*sin(t)"]\nreference_param = { a = 2.0, b = 3.0 }\n'
                   't_final = 1.0\nout = "run.csv"\n')
    rc, _, err = _run(["simulate", "--config", str(cfg), "--reference-param", "a=5", "--save-config",
                       str(tmp_path / "eff.toml"), "--no-progress"], capsys)
    assert rc == 0, err
    assert tomllib.loads((tmp_path / "eff.toml").read_text())["reference_param"] == {"a": 5.0, "b": 3.0}


def test_a_refused_run_writes_no_configuration(tmp_path, capsys):
    """--save-config is written with the CSV, after the run: a run the engine refuses leaves nothing."""
    (tmp_path / "full.py").write_text("def path(t):\n    return (t, 0.0), (1.0, 0.0), (0.0, 0.0), (0.0, 0.0)\n")
    import sys
    sys.path.insert(0, str(tmp_path))
    try:
        rc, _, err = _run(["simulate", "--reference", "full:path", "--integrator", "engine", "--out",
                           str(tmp_path / "r.csv"), "--save-config", str(tmp_path / "s.toml"), "--no-progress"], capsys)
    finally:
        sys.path.remove(str(tmp_path))
    assert rc == 2 and "cannot run reference" in err and "--reference-expr" in err, err
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".pyc" and p.name != "__pycache__") == ["full.py"]


def test_the_command_line_overrides_the_file(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text('reference_expr = ["a*sin(t/2)", "3*sin(t)"]\nreference_param = { a = 4.0 }\n'
                   't-final = 3.0\ngains = [1, 5, 25, 10]\nout = "run.csv"\n')
    rc, _, err = _run(["simulate", "--config", str(cfg), "--gains", "2,5,25,10", "--save-config",
                       str(tmp_path / "eff.toml"), "--no-progress"], capsys)
    assert rc == 0, err
    eff = tomllib.loads((tmp_path / "eff.toml").read_text())
    assert eff["gains"] == [2.0, 5.0, 25.0, 10.0] and eff["t_final"] == 3.0 and eff["reference_param"] == {"a": 4.0}
    assert (tmp_path / "run.csv").is_file()                           # out from the file, beside it
    # a source on the command line replaces the file's, with its parameters
    rc, _, err = _run(["simulate", "--config", str(cfg), "--scenario", "circle", "--save-config",
                       str(tmp_path / "eff2.toml"), "--no-progress"], capsys)
    assert rc == 0, err
    eff2 = tomllib.loads((tmp_path / "eff2.toml").read_text())
    assert eff2["scenario"] == "circle" and "reference_expr" not in eff2 and "reference_param" not in eff2
    assert eff2["t_final"] == 3.0


@pytest.mark.parametrize("body, says", [
    ('gainz = [1, 5, 25, 10]', "unknown key 'gainz'"),
    ('no_progress = true', "'no_progress' (a command-line option)"),
    ('config = "other.toml"', "unknown key 'config'"),
    ('gains = [1, 2]', "run.toml: gains needs 4 comma-separated numbers"),
    ('gains = [1, true, 2, 3]', "run.toml: gains: must be a string, a number or a list of numbers"),
    ('t_final = -1.0', "run.toml: t_final: must be > 0"),
    ('t_final = 1.0\nt-final = 2.0', "given twice"),
    ('plant = "submarine"', "--plant: unknown plant 'submarine'"),
    ('scenario = "circle"', "scenario and reference_expr are both given"),
    ('differentiate = 1', "run.toml: differentiate: must be true or false"),
    ('reference_param = 3', "run.toml: reference_param: must be a table"),
    ('reference_param = { a = "x" }', "run.toml: reference_param: a: 'x' is not a number"),
    ('params = 3', "run.toml: params: must be a file name or a table"),
    ('params = "missing.toml"', "params file"),
    ('[params]\nm = -1.0', "run.toml [params]: AUVParams.m must be > 0"),
    ('[params]\nmass = 3.0', "run.toml [params]: unknown AUV parameter 'mass'"),
    ('x0 = "1,2"', "run.toml: x0 needs 5 comma-separated numbers"),
    ('u_max = "lots"', "run.toml: u_max: 'lots' is not a number"),
    ('gains = [1, 5, 25, 10', "is not valid TOML"),
])
def test_a_bad_configuration_is_one_line_and_writes_nothing(tmp_path, capsys, body, says):
    cfg = tmp_path / "run.toml"
    horizon = "" if "final" in body else "t_final = 1.0\n"
    cfg.write_text(f'reference_expr = "t; t"\nout = "run.csv"\n{horizon}{body}\n')
    rc, _, err = _run(["simulate", "--config", str(cfg), "--no-progress"], capsys)
    assert rc == 2 and says in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.toml"]


@pytest.mark.parametrize("argv, says", [
    (["--config", "{dir}/none.toml", "--out", "{dir}/x.csv"], "--config '"),
    (["--config", "{dir}/empty.toml", "--out", "{dir}/x.csv"], "give the reference: --scenario, --reference"),
    (["--config", "{dir}/empty.toml", "--scenario", "circle"], "--out: give the CSV to write"),
    (["--scenario", "circle"], "--out: give the CSV to write"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--save-config", "{dir}"], "--save-config"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--fps", "10"], "give --animate FILE.gif too"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--save-config", "{dir}/x.csv"],
     "--out and --save-config name the same file"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--save-config", "{dir}/x.csv.toml"],
     "the CSV's sidecar and --save-config name the same file"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--save-config", "{dir}/a.gif", "--animate", "{dir}/a.gif"],
     "--save-config and --animate name the same file"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--animate", "{dir}/a.gif", "--dpi", "10"],
     "--dpi must be an integer in [20, 400]"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--animate", "{dir}/a.gif", "--speed", "1e-6"],
     "more than 20000"),
    (["--scenario", "circle", "--out", "{dir}/x.csv", "--animate", "{dir}/a.gif", "--fps", "0.001"],
     "a GIF frame lasts at most 655.35 s"),
    (["--reference-expr", "", "--out", "{dir}/x.csv"], "two formulas separated by ';'"),
])
def test_missing_pieces_are_named(tmp_path, capsys, argv, says):
    (tmp_path / "empty.toml").write_text("")
    rc, _, err = _run(["simulate", *[a.format(dir=tmp_path) for a in argv], "--no-progress"], capsys)
    assert rc == 2 and says in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.toml"]       # nothing written


def test_the_sidecar_leaves_the_animation_out_and_quotes_the_command(tmp_path, capsys):
    """A rerun from a CSV's sidecar does not redraw (and replace) the run's GIF; --save-config keeps it."""
    argv = ["simulate", "--reference-expr", "4*sin(t/2); 3*sin(t)", "--t-final", "1", "--out", str(tmp_path / "r.csv"),
            "--animate", str(tmp_path / "r.gif"), "--fps", "10", "--save-config", str(tmp_path / "all.toml"),
            "--no-progress"]
    rc, _, err = _run(argv, capsys)
    assert rc == 0, err
    side = tomllib.loads((tmp_path / "r.csv.toml").read_text())
    full = tomllib.loads((tmp_path / "all.toml").read_text())
    assert not {"animate", "fps"} & set(side) and full["animate"] == "r.gif" and full["fps"] == 10.0
    assert "'4*sin(t/2); 3*sin(t)'" in side["provenance"]["command"]          # shell-quoted


def test_every_option_of_simulate_is_a_key(tmp_path):
    """The keys are derived from the parser: each option but --config, --save-config, --no-progress and
    --help has one (a new option is a key without a table to keep)."""
    from nhtrack.app.cli import build_parser
    from nhtrack.app.runconfig import CONFIG_FREE, _actions
    sub = build_parser()._subparsers._group_actions[0].choices["simulate"]     # noqa: SLF001
    options = {a.dest for a in sub._actions if a.option_strings}              # noqa: SLF001
    assert set(_actions(sub)) == options - set(CONFIG_FREE)


def test_the_command_lines_current_replaces_the_files(files, capsys):
    """A config's formula current and its parameters give way to --current, and one parameter to --current-param."""
    cfg = files / "cur.toml"
    cfg.write_text('scenario = "circle"\nt_final = 2.0\ncurrent_expr = ["a*sin(t)", "0"]\ncurrent_param = { a = 0.1 }\n')
    outs = {}
    for tag, extra in (("file", []), ("constant", ["--current", "0.1,0"]), ("param", ["--current-param", "a=0.3"])):
        saved = files / f"{tag}.toml"
        rc, _, err = _run(["simulate", "--config", str(cfg), *extra, "--out", str(files / f"{tag}.csv"),
                           "--save-config", str(saved), "--no-progress"], capsys)
        assert rc == 0, err
        outs[tag] = tomllib.loads(saved.read_text())
    assert outs["file"]["current_param"] == {"a": 0.1} and "current" not in outs["file"]
    assert outs["constant"]["current"] == [0.1, 0.0] and "current_expr" not in outs["constant"]
    assert outs["param"]["current_expr"] == "a*sin(t); 0" and outs["param"]["current_param"] == {"a": 0.3}
