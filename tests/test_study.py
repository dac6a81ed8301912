"""Study runner: spec validation, designs, equivalence with the batch engine, resume, Dask."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyarrow", reason="studies need the optional extra nhtrack[study] (pyarrow)")

from nhtrack import simulate_batch  # noqa: E402
from nhtrack.app.cli import main  # noqa: E402
from nhtrack.figures import _aggregate  # noqa: E402
from nhtrack.errors import ConfigError  # noqa: E402
from nhtrack.studies.runner import StudyConflictError, load_study, run_chunk, run_study  # noqa: E402
from nhtrack.studies.spec import StudySpec, design, run_inputs  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def small(**over):
    d = {"study": {"name": "small", "design": "grid", "t_final": 6.0, "dt_out": 0.1, "chunk": 4, "tol": 0.05},
         "scenario": {"reference": "circle", "plant": "constrained"},
         "vary": {"x0.theta0": {"range": [-3.0, 3.0], "n": 3}, "plant.D_r": {"values": [-0.3, 0.0, 0.3]}}}
    for k, v in over.items():
        d[k] = {**d.get(k, {}), **v} if isinstance(v, dict) else v
    return d


def assert_tables_equal(a, b):
    assert a.table.keys() == b.table.keys()
    for k in a.table:
        x, y = a[k], b[k]
        same = np.array_equal(x, y) if x.dtype == object else np.array_equal(x, y, equal_nan=True)
        assert same, k


BAD = [
    ({"stuff": {}}, "top level: unknown key 'stuff'"),
    ({"study": {"name": "x", "t_final": 5, "horizon": 3}}, "[study]: unknown key 'horizon'"),
    ({"study": {"t_final": 5}}, "[study] name"),
    ({"study": {"name": "x"}}, "[study] t_final"),
    ({"study": {"name": "x", "t_final": -1}}, "[study] t_final"),
    ({"study": {"name": "x", "t_final": 5, "design": "sobol"}}, "[study] design"),
    ({"study": {"name": "x", "t_final": 5, "design": "random"}}, "[study] n"),
    ({"study": {"name": "x", "t_final": 5, "chunk": 2.5}}, "[study] chunk"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"q3": {"values": [1]}}}, "[vary] key 'q3'"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"gain.k1": {"values": [1]}}}, "unknown group 'gain'"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"plant.mass": {"values": [1]}}}, "unknown field 'mass'"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"x0.q1": {"range": [1, 0], "n": 2}}}, "'x0.q1'.range"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"x0.q1": {"range": [0, 1]}}}, "needs n"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"x0.q1": {"normal": [0, 1]}}}, "'x0.q1'.normal"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"x0.q1": {"values": []}}}, "'x0.q1'.values"),
    ({"study": {"name": "x", "t_final": 5}, "vary": {"x0.q1": {"values": [1], "step": 2}}}, "unknown key 'step'"),
    ({"study": {"name": "x", "t_final": 5}, "scenario": {"reference": "spiral"}}, "[scenario] reference"),
    ({"study": {"name": "x", "t_final": 5}, "scenario": {"plant": "dae"}}, "[scenario] plant"),
    ({"study": {"name": "x", "t_final": 5}, "scenario": {"reference": "circle", "point": [1, 2]}},
     "unknown key 'point'"),
    ({"study": {"name": "x", "t_final": 5}, "engine": {"rtol": -1}}, "[engine]"),
    ({"study": {"name": "x", "t_final": 5}, "model": {"mass": 3}}, "[model]"),
    ({"study": {"name": "x", "t_final": 5}, "base": {"x0": [0, 0]}}, "[base] x0"),
    ({"study": {"name": "x", "t_final": 5}, "base": {"options": {"u_max": -3}}}, "[base] options"),
    ({"study": {"name": "x", "t_final": 5}, "plot": [{"type": "pie"}]}, "[[plot]] #1 type"),
    ({"study": {"name": "x", "t_final": 5}, "plot": [{"type": "histogram", "metric": "speed"}]},
     "[[plot]] #1 metric"),
    ({"study": {"name": "x", "t_final": 5}, "plot": [{"type": "heatmap", "x": "x0.q1", "y": "x0.q2"}]},
     "[[plot]] #1 x"),
]


@pytest.mark.parametrize("data, key", BAD)
def test_malformed_study_names_the_key(data, key):
    with pytest.raises(ConfigError) as e:
        StudySpec.from_mapping(data)
    assert key in str(e.value) and "\n" not in str(e.value)


def test_bad_values_of_a_dimension_fail_when_the_study_is_read_by_key_and_value():
    with pytest.raises(ConfigError, match=r"\[vary\] key 'gains.k2'.*at gains.k2 = -1\)$"):
        StudySpec.from_mapping(small(vary={"gains.k2": {"values": [5.0, -1.0]}}))
    with pytest.raises(ConfigError, match=r"\[vary\] key 'plant.m'.*invalid plant"):
        StudySpec.from_mapping(small(vary={"plant.m": {"values": [-1.5]}}))
    with pytest.raises(ConfigError, match=r"\[vary\] key 'options.delta_max'"):
        StudySpec.from_mapping(small(vary={"options.delta_max": {"range": [1.0, 4.0], "n": 2}}))


# each value is valid on its own; m = 3.04 * 0.5 < X_udot = 2.5 together (runs 2 and 3 only)
JOINT = {"plant_value.X_udot": {"values": [-0.3852, 2.5]}, "plant.m": {"values": [0.0, -0.5]}}


def test_bad_combinations_found_when_building_runs_name_the_keys_and_runs():
    spec = StudySpec.from_mapping({**small(), "vary": JOINT})
    assert run_inputs(spec, 0, 2)["args"]["plant"].shape[0] == 2       # one plant record per run
    with pytest.raises(ConfigError, match=r"plant.m, plant_value.X_udot: gives an invalid plant.*in runs 2..3$"):
        run_inputs(spec, 2, 4)


def test_toml_errors_are_one_line(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('[study]\nname = "x"\nt_final = 5\n[vary]\n"x0.q9" = { values = [1] }\n')
    assert main(["study", str(f), "--out", str(tmp_path / "o.parquet")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'x0.q9'" in err and "bad.toml" in err
    f.write_text("[study\n")
    assert main(["study", str(f)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_grid_design_is_the_cartesian_product_first_key_slowest():
    spec = StudySpec.from_mapping(small())
    d = design(spec)
    assert spec.n == 9
    assert d["x0.theta0"].tolist() == [-3.0] * 3 + [0.0] * 3 + [3.0] * 3
    assert d["plant.D_r"].tolist() == [-0.3, 0.0, 0.3] * 3
    part = design(spec, 4, 7)
    assert all(np.array_equal(part[k], d[k][4:7]) for k in d)


def test_random_design_is_seeded_and_chunk_independent():
    data = {"study": {"name": "r", "design": "random", "n": 50, "seed": 3, "t_final": 1.0},
            "vary": {"plant.m": {"range": [-0.3, 0.3]}, "x0.q1": {"normal": [0, 2]},
                     "options.u_max": {"values": [10.0, float("inf")]}, "gains.k2": {"range": [1, 10], "log": True}}}
    a, b = design(StudySpec.from_mapping(data)), design(StudySpec.from_mapping(data))
    c = design(StudySpec.from_mapping({**data, "study": {**data["study"], "seed": 4}}))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["plant.m"], c["plant.m"])
    assert a["plant.m"].min() >= -0.3 and a["plant.m"].max() <= 0.3
    assert set(a["options.u_max"].tolist()) == {10.0, float("inf")}
    assert a["gains.k2"].min() >= 1 and a["gains.k2"].max() <= 10
    spec = StudySpec.from_mapping(data)
    assert np.array_equal(design(spec, 10, 20)["x0.q1"], a["x0.q1"][10:20])


@pytest.mark.slow        # runs a study (20 s): with -m slow; the runs' start headings are checked against (29)-(30)
                         # without running (tests/test_study_names.py)
def test_theta0_sets_the_initial_heading_error():
    spec = StudySpec.from_mapping(small(vary={"plant.D_r": {"values": [0.0]}}))
    kw = run_inputs(spec, 0, spec.n)
    b = simulate_batch(**{**kw, "t_final": 0.1})
    for i, th0 in enumerate(design(spec)["x0.theta0"]):
        assert abs(b.run(i).theta[0] - th0) < 1e-12


def test_study_table_equals_the_batch_engine(tmp_path):
    spec = StudySpec.from_mapping(small(study={"t_final": 30.0, "t_transient": 20.0}))
    res = run_study(spec, tmp_path / "s.parquet")
    b = simulate_batch(**run_inputs(spec, 0, spec.n))
    m = b.metrics(spec.t_transient, spec.tol)
    from nhtrack.solvers.engine import METRIC_COLUMNS
    for k in METRIC_COLUMNS:                            # every metric is a column of the table
        assert np.array_equal(res[k], m[k], equal_nan=True), k
    assert res["run"].tolist() == list(range(9))
    assert np.array_equal(res["plant.D_r"], design(spec)["plant.D_r"])
    # the steady error grows with the yaw-drag error, and vanishes without it
    assert res["rms_e1"][res["plant.D_r"] == 0].max() < 1e-3 < res["rms_e1"][res["plant.D_r"] != 0].min()


def test_chunking_does_not_change_results(tmp_path):
    a = run_study(small(), tmp_path / "a.parquet")
    b = run_study(small(study={"chunk": 2}), tmp_path / "b.parquet")
    assert_tables_equal(a, b)


def test_changed_study_conflicts_and_restart_discards(tmp_path):
    out = tmp_path / "s.parquet"
    run_study(small(), out)
    with pytest.raises(StudyConflictError, match="different version"):
        run_study(small(study={"t_final": 7.0}), out)
    r = run_study(small(study={"t_final": 7.0}), out, restart=True)
    assert r.n_ran == 9
    assert run_study(small(study={"t_final": 7.0}, plot=[{"type": "histogram"}]), out).n_ran == 0     # figures do not count


def test_failures_are_rows_with_a_reason(tmp_path):
    spec = small(scenario={"plant": "unconstrained"}, study={"t_final": 20.0},
                 vary={"plant.D_r": {"values": [0.0]}, "plant_value.D_v": {"values": [-19.9, -1990.0]}})
    spec["vary"] = {"plant_value.D_v": {"values": [-19.9, -1990.0]}}
    res = run_study(spec, tmp_path / "f.parquet")
    assert res["status"].tolist() == ["DIVERGED", "OK"]
    assert res["reason"][0].startswith("diverged at t=") and res["reason"][1] == ""
    assert not res["converged"][0] and np.isnan(res["settling_time"][0])


STUDY_TOML = """
[study]
name = "killme"
design = "grid"
chunk = 8
t_final = 10.0
dt_out = 0.1
[scenario]
reference = "circle"
[engine]
method = "rk4"
h = 0.0005
[vary]
"x0.theta0" = { range = [-3.0, 3.0], n = 40 }
"x0.q1" = { values = [0.0, 2.0] }
"""


def test_sigkill_mid_study_then_resume_loses_and_duplicates_nothing(tmp_path):
    f = tmp_path / "killme.toml"
    f.write_text(STUDY_TOML)
    warm = run_inputs(StudySpec.from_toml(f), 0, 1)     # compile this study's kernels here (a short run and
    simulate_batch(**{**warm, "t_final": 0.1}).metrics()   # its metrics): the child then loads them from the cache
    out = tmp_path / "killme.parquet"
    parts = tmp_path / "killme.parquet.parts"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT / "src"),
                                                                      os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen([sys.executable, "-m", "nhtrack", "study", str(f), "--out", str(out), "--no-progress"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if parts.is_dir() and len(list(parts.glob("chunk-*.parquet"))) >= 2:
            break
        time.sleep(0.005)
    assert proc.poll() is None, f"the study ended before it could be killed: {proc.stderr.read()}"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    before = sorted(p.name for p in parts.glob("chunk-*.parquet"))
    partial = load_study(out)
    assert 2 <= len(before) < 10 and not partial.complete
    assert np.unique(partial["run"]).size == partial["run"].size == 8 * len(before)
    res = run_study(StudySpec.from_toml(f), out)
    assert res.n_ran == 80 - 8 * len(before)
    assert res["run"].tolist() == list(range(80))
    assert not parts.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["killme.parquet", "killme.toml"]   # the kill's lock too
    fresh = run_study(StudySpec.from_toml(f), tmp_path / "fresh.parquet")
    assert_tables_equal(res, fresh)
    for name in before:                                   # finished chunks were kept as they were
        i = int(name[6:12])
        assert np.array_equal(partial["final_e1"][partial["run"] // 8 == i], res["final_e1"][8 * i:8 * i + 8])


@pytest.mark.slow        # a local cluster of two processes (50-70 s under load): with -m slow; by default the
                         # plugin study on a local cluster (tests/test_plugins.py) checks its rows equal the local run
def test_dask_local_cluster_equals_local_run_bitwise(tmp_path, monkeypatch):
    distributed = pytest.importorskip("dask.distributed", reason="needs the optional extra nhtrack[dask]")
    import nhtrack.studies.runner as study_mod
    spec = small(study={"chunk": 2})
    local = run_study(spec, tmp_path / "local.parquet")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        by_address = run_study(spec, tmp_path / "addr.parquet", scheduler=cluster.scheduler_address)
        monkeypatch.setattr(study_mod, "DASK_WINDOW", 1)          # 4 in flight (2 per thread) of 5 chunks: refills
        by_window = run_study(spec, tmp_path / "window.parquet", scheduler=client)
        by_client = run_study(small(study={"chunk": 3}), tmp_path / "client.parquet", scheduler=client)
        workers = client.run(os.getpid)
        tasks = client.run(lambda dask_worker: len(dask_worker.data) + dask_worker.state.executed_count)
    assert len(set(workers.values())) == 2 and os.getpid() not in workers.values()
    assert all(n > 0 for n in tasks.values())                  # both workers ran chunks
    assert by_address.n_ran == by_client.n_ran == by_window.n_ran == 9
    assert_tables_equal(local, by_address)
    assert_tables_equal(local, by_window)
    assert_tables_equal(local, by_client)


def test_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    pytest.importorskip("dask.distributed", reason="needs the optional extra nhtrack[dask]")
    import nhtrack.studies.runner as study_mod
    monkeypatch.setattr(study_mod, "CONNECT_TIMEOUT", 2)
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler"):
        run_study(small(), tmp_path / "x.parquet", scheduler="tcp://127.0.0.1:1")


@pytest.mark.slow                           # compiles a batch loop of its own (25-45 s cold): with -m slow
def test_noisy_study_is_seeded_per_run_and_chunk_independent(tmp_path):
    spec = {"study": {"name": "noisy", "design": "random", "n": 6, "seed": 11, "t_final": 20.0, "dt_out": 0.1,
                      "t_transient": 10.0, "chunk": 2},
            "scenario": {"reference": "circle"},
            "base": {"options": {"noise_q": 0.02, "noise_dt": 0.05}},
            "vary": {"x0.theta0": {"range": [-0.1, 0.1]}}}
    a = run_study(spec, tmp_path / "a.parquet")
    b = run_study({**spec, "study": {**spec["study"], "chunk": 4}}, tmp_path / "b.parquet")
    assert_tables_equal(a, b)
    kw = run_inputs(StudySpec.from_mapping(spec), 0, 6)
    seeds = kw["args"]["options"]["seed"]
    assert np.unique(seeds).size == 6 and np.all(seeds == np.floor(seeds))
    assert np.all(a["rms_e1"] > 2e-3) and np.unique(a["rms_e1"]).size == 6     # noise drives a steady error
    quiet = run_study({**spec, "base": {}}, tmp_path / "c.parquet")
    assert np.all(quiet["rms_e1"] < 1e-4)


def test_a_bad_value_anywhere_fails_before_any_run(tmp_path):
    spec = small(vary={"gains.k2": {"values": [5.0, 4.0, 3.0, -1.0]}}, study={"chunk": 1})
    with pytest.raises(ConfigError, match="gains.k2"):
        run_study(spec, tmp_path / "bad.parquet")
    assert not (tmp_path / "bad.parquet.parts").exists() or not any((tmp_path / "bad.parquet.parts").iterdir())


def test_run_chunk_is_pure():
    spec = StudySpec.from_mapping(small())
    a, b = run_chunk(spec.to_json(), 1), run_chunk(spec.to_json(), 1)
    assert a["run"].tolist() == [4, 5, 6, 7]
    assert np.array_equal(a["rms_e1"], b["rms_e1"])


def test_cli_study_writes_results_and_figures(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("""[study]\nname = "cli"\nt_final = 4.0\ndt_out = 0.1\n[scenario]\nreference = "circle"\n
[vary]\n"x0.theta0" = { range = [-2.0, 2.0], n = 3 }\n"x0.q1" = { values = [0.0, 1.0] }\n
[[plot]]\ntype = "heatmap"\nx = "x0.theta0"\ny = "x0.q1"\nmetric = "final_e1"\nagg = "max"\n
[[plot]]\ntype = "histogram"\nmetric = "rms_e1"\n""")
    out = tmp_path / "cli.parquet"
    assert main(["study", str(f), "--out", str(out), "--plot", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "cli: 6 runs (OK: 6)" in text
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == ["cli_1_heatmap.png", "cli_2_histogram.png"]
    assert all((tmp_path / p).stat().st_size > 10_000 for p in pngs)


def test_heatmap_aggregation():
    vals = np.array([1.0, 2.0, 3.0, np.nan, 5.0, 7.0])
    gx = np.array([0, 0, 1, 1, 2, 2])
    gy = np.array([0, 0, 0, 0, 0, 0])
    assert np.array_equal(_aggregate(vals, [gy, gx], (1, 3), "max"), [[2.0, 3.0, 7.0]])
    assert np.array_equal(_aggregate(vals, [gy, gx], (1, 3), "median"), [[1.5, 3.0, 6.0]])
    assert np.array_equal(_aggregate(np.array([1.0, 0, 0, 0, 1, 1]), [gy, gx], (1, 3), "fraction"),
                          [[0.5, 0.0, 1.0]])


@pytest.mark.parametrize("name", ["basin_point", "basin_circle", "near_pi", "monte_carlo", "unconstrained"])
def test_shipped_studies_parse(name):
    spec = StudySpec.from_toml(ROOT / "studies" / f"{name}.toml")
    assert spec.name == name and spec.plots
    kw = run_inputs(spec, 0, min(spec.n, 20))
    assert kw["x0"].shape[0] == min(spec.n, 20)


def test_a_second_runner_on_the_same_file_is_refused(tmp_path):
    import fcntl
    out = tmp_path / "s.parquet"
    with open(tmp_path / ".s.parquet.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)          # as another process running it would
        with pytest.raises(ConfigError, match="another process"):
            run_study(small(), out)
    assert run_study(small(), out).n_ran == 9                   # free again


def test_load_study_without_results_names_the_path(tmp_path):
    with pytest.raises(ConfigError, match="no study results"):
        load_study(tmp_path / "none.parquet")
