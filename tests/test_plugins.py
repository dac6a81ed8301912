"""A user's package on every surface: the example plugin (examples/plugin) installed with its entry point.

It provides a pure-pursuit law (a LiftedController), a differential-drive robot from the symbolic toolkit
(wheel torques, drag) and a wave reference. It is installed with pip into a folder of its own (a
distribution with its entry point, as in a venv's site-packages) that the subprocesses put on their path,
so the test process's registry stays as it is.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nhtrack

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = ROOT / "examples" / "plugin"
PACKAGE_DIR = str(Path(nhtrack.__file__).resolve().parents[1])


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The plugin installed by pip (``--target``): its module and its ``.dist-info`` with the entry point."""
    target = tmp_path_factory.mktemp("site")
    build = tmp_path_factory.mktemp("build")
    shutil.copytree(PLUGIN, build / "plugin")
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                           str(target), str(build / "plugin")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "nhtrack.plugins" in next(target.glob("nhtrack_pursuit-*.dist-info")).joinpath(
        "entry_points.txt").read_text()
    return target


def run(argv, cwd, path=(), env=None, check=True):
    environ = dict(os.environ, PYTHONPATH=os.pathsep.join([*map(str, path), PACKAGE_DIR]))
    environ.pop("NHTRACK_PLUGINS", None)
    environ.update(env or {})
    proc = subprocess.run([sys.executable, "-m", "nhtrack", *argv], cwd=cwd, capture_output=True, text=True,
                          env=environ, timeout=600)
    if check:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def table(csv: Path) -> tuple[list[str], np.ndarray]:
    lines = csv.read_text().splitlines()
    return lines[0].split(","), np.loadtxt(lines[1:], delimiter=",")


def test_list_shows_the_plugins_components_with_their_origin(site, tmp_path):
    out = run(["list"], tmp_path, [site]).stdout
    for name in ("pursuit", "diffdrive", "wave"):
        line = next(ln for ln in out.splitlines() if ln.split()[:1] == [name])
        assert line.endswith("[from nhtrack-pursuit]"), line
    assert "wave" in out.splitlines()[-1]                        # a scenario: it builds with no field
    assert "[from" not in next(ln for ln in out.splitlines() if ln.split()[:1] == ["geometric"])


def test_the_robot_runs_the_pursuit_law_on_scipy_and_the_engine_in_its_own_names(site, tmp_path):
    base = ["simulate", "--controller", "pursuit", "--plant", "diffdrive", "--scenario", "wave", "--t-final", "10",
            "--dt-out", "0.05"]
    run([*base, "--out", "scipy.csv"], tmp_path, [site])
    run([*base, "--integrator", "engine", "--out", "engine.csv"], tmp_path, [site])
    names, a = table(tmp_path / "scipy.csv")
    names_e, b = table(tmp_path / "engine.csv")
    assert names == names_e and names[:4] == ["t", "x", "y", "theta"] and {"tau_R", "tau_L"} <= set(names)
    assert not {"q1", "ubar1", "eta2"} & set(names)
    assert a.shape == b.shape == (201, len(names)) and np.abs(a - b).max() < 1e-6
    e1 = np.hypot(a[:, names.index("e1x")], a[:, names.index("e1y")])
    # it follows: from rest on the wave's start, |e1| peaks at 0.20 m (t = 0.55 s) and is 0.071 m at 10 s
    assert 0.15 < e1.max() < 0.25 and e1[-1] < 0.4 * e1.max()
    # the sidecar repeats the run: the same bytes
    run(["simulate", "--config", "scipy.csv.toml", "--out", "again.csv"], tmp_path, [site])
    assert (tmp_path / "again.csv").read_bytes() == (tmp_path / "scipy.csv").read_bytes()


def test_options_the_law_does_not_take_are_refused(site, tmp_path):
    p = run(["simulate", "--controller", "pursuit", "--scenario", "wave", "--gains", "1,5,25,10", "--out", "x.csv"],
            tmp_path, [site], check=False)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "takes no gains" in p.stderr
    assert not (tmp_path / "x.csv").exists()
    p = run(["simulate", "--controller", "geometric", "--plant", "diffdrive", "--scenario", "wave", "--out", "x.csv"],
            tmp_path, [site], check=False)
    assert p.returncode == 2 and "commands ('ubar1', 'ubar2') but plant" in p.stderr and "Traceback" not in p.stderr


STUDY = """
plugins = ["nhtrack_pursuit"]
[study]
name = "pursuit_wave"
t_final = 6.0
dt_out = 0.1
chunk = 2
[scenario]
reference = "wave"
a = 1.5
controller = "pursuit"
plant = "diffdrive"
[base]
plant_scale = { m = 1.2 }
[vary]
"x0.theta" = { values = [-1.0, 0.0, 1.0] }
"""


def test_a_study_names_the_plugin_and_a_local_dask_cluster_gives_the_same_rows(tmp_path):
    """By ``plugins = [...]`` in the study file, the module beside it (no entry point): the workers of a
    local Dask cluster load it too."""
    pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")
    shutil.copy(PLUGIN / "nhtrack_pursuit.py", tmp_path)
    (tmp_path / "s.toml").write_text(STUDY)
    run(["study", "s.toml", "--out", "local.parquet", "--no-progress"], tmp_path)
    run(["study", "s.toml", "--out", "dask.parquet", "--no-progress", "--local-cluster", "1"], tmp_path)
    import pyarrow.parquet as pq                       # (load_study would import the plugin here: not in this process)
    a, b = pq.read_table(tmp_path / "local.parquet"), pq.read_table(tmp_path / "dask.parquet")
    assert a.num_rows == 3 and a.column_names == b.column_names and a["status"].to_pylist() == ["OK"] * 3
    assert a["x0.theta"].to_pylist() == [-1.0, 0.0, 1.0]             # the robot's own name for its heading
    for k in a.column_names:
        x, y = a[k].to_numpy(zero_copy_only=False), b[k].to_numpy(zero_copy_only=False)
        assert np.array_equal(x, y) if x.dtype == object else np.array_equal(x, y, equal_nan=True), k


def test_compare_takes_the_plugins_law_by_plugin_option(tmp_path):
    shutil.copy(PLUGIN / "nhtrack_pursuit.py", tmp_path)
    run(["compare", "--plugin", "nhtrack_pursuit", "--controllers", "geometric,pursuit", "--scenarios", "circle",
         "--mc-runs", "0", "--t-final", "8", "--t-transient", "4", "--workers", "1", "--no-progress", "--out", "cmp"], tmp_path)
    rows = (tmp_path / "cmp" / "compare.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]].count("pursuit") >= 1 and any(
        r.startswith("geometric,") for r in rows[1:])


def test_a_run_config_names_its_plugins(tmp_path):
    shutil.copy(PLUGIN / "nhtrack_pursuit.py", tmp_path)
    (tmp_path / "run.toml").write_text('plugins = ["nhtrack_pursuit"]\ncontroller = "pursuit"\nscenario = "wave"\n'
                                       't_final = 2.0\ndt_out = 0.1\nout = "run.csv"\n')
    run(["simulate", "--config", "run.toml"], tmp_path)
    assert 'plugins = [\n    "nhtrack_pursuit",\n]' in (tmp_path / "run.csv.toml").read_text() or \
        'plugins = ["nhtrack_pursuit"]' in (tmp_path / "run.csv.toml").read_text()


@pytest.mark.parametrize("how", ["env", "option"])
def test_a_plugin_that_fails_costs_one_line(tmp_path, how):
    (tmp_path / "broken.py").write_text("import nhtrack\nraise RuntimeError('no robot here')\n")
    if how == "env":                                  # found on its own: a warning, and the rest works
        p = run(["list"], tmp_path, env={"NHTRACK_PLUGINS": "broken"})
        warning = [ln for ln in p.stderr.splitlines() if ln]
        assert len(warning) == 1 and "broken" in warning[0] and "no robot here" in warning[0]
        assert "geometric" in p.stdout
    else:                                             # asked for by name: the run needs it, exit 2
        p = run(["simulate", "--plugin", "broken", "--scenario", "circle", "--out", "x.csv"], tmp_path, check=False)
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and "plugin 'broken' failed to load" in p.stderr
        assert "RuntimeError: no robot here" in p.stderr


def test_the_readme_shows_the_plugin_and_the_lifted_controller():
    readme = (ROOT / "README.md").read_text()
    assert "examples/plugin" in readme and '[project.entry-points."nhtrack.plugins"]' in readme
    assert "LiftedController" in readme and "--plugin" in readme
