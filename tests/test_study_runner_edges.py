"""Study runner at scale and at its edges (issue 10): chunks built when they run, a streaming merge, clear
messages about --out, --restart deleting only what nhtrack wrote, and no litter."""
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow", reason="studies need the optional extra nhtrack[study] (pyarrow)")
import pyarrow.parquet as pq  # noqa: E402

import nhtrack.studies.runner as study_mod  # noqa: E402
from nhtrack.app.cli import main  # noqa: E402
from nhtrack.studies.runner import StudyConflictError, load_study, run_chunk, run_study  # noqa: E402
from nhtrack.studies.spec import StudySpec  # noqa: E402
from nhtrack.errors import ConfigError, ParameterError  # noqa: E402
from tests.support import listing, one_line, tiny  # noqa: E402








def old_digest(raw) -> str:
    """The digest before DESIGN_VERSION: what results written by the first random design carry."""
    d = {k: v for k, v in raw.items() if k != "plot"}
    if "study" in d:
        d["study"] = {k: v for k, v in d["study"].items() if k != "description"}
    return hashlib.sha256(json.dumps(d, default=str).encode()).hexdigest()[:16]


def test_results_of_the_old_random_design_are_never_mixed_with_new_ones(tmp_path):
    rnd = {"study": {"name": "r", "design": "random", "n": 4, "seed": 1, "chunk": 2, "t_final": 2.0, "dt_out": 0.1},
           "scenario": {"reference": "circle"}, "vary": {"x0.theta0": {"range": [-1.0, 1.0]}}}
    spec = StudySpec.from_mapping(rnd)
    assert spec.digest != old_digest(spec.raw)
    grid = StudySpec.from_mapping(tiny())
    assert grid.digest == old_digest(grid.raw)                  # grid values are unchanged: old grids still resume
    out = tmp_path / "r.parquet"
    parts = tmp_path / "r.parquet.parts"
    parts.mkdir()
    old_meta = {b"nhtrack.spec": spec.to_json().encode(), b"nhtrack.digest": old_digest(spec.raw).encode(),
                b"nhtrack.chunk": b"0"}
    study_mod._write_part(study_mod._to_table(run_chunk(spec.to_json(), 0), old_meta), parts / "chunk-000000.parquet")
    with pytest.raises(StudyConflictError, match="earlier nhtrack design") as e:
        run_study(rnd, out)
    one_line(e)
    assert run_study(rnd, out, restart=True).n_ran == 4


def test_a_chunks_inputs_are_built_when_it_runs(tmp_path, monkeypatch):
    log = []
    real_inputs, real_table = study_mod.run_inputs, study_mod._chunk_table
    monkeypatch.setattr(study_mod, "run_inputs", lambda s, a, b: log.append(("build", a)) or real_inputs(s, a, b))
    monkeypatch.setattr(study_mod, "_chunk_table", lambda s, i, kw: log.append(("run", s.chunk_range(i)[0]))
                        or real_table(s, i, kw))
    run_study(tiny(vary={"x0.theta0": {"values": [-1.0, -0.5, 0.0, 0.5, 1.0, 1.5]}}), tmp_path / "s.parquet")
    assert log == [("build", 0), ("run", 0), ("build", 2), ("run", 2), ("build", 4), ("run", 4)]


JOINT = {"plant_value.X_udot": {"values": [-0.3852, 2.5]}, "plant.m": {"values": [0.0, -0.5]}}


def test_a_later_chunk_that_cannot_be_built_stops_by_key_and_keeps_the_chunks_written(tmp_path):
    out = tmp_path / "j.parquet"
    with pytest.raises(ConfigError) as e:
        run_study(tiny(vary=JOINT, scenario={"plant": "constrained"}), out)
    msg = one_line(e)
    assert "plant.m, plant_value.X_udot: gives an invalid plant" in msg and "runs 2..3" in msg
    assert "1 finished chunk(s) are kept in j.parquet.parts/" in msg
    assert listing(tmp_path) == ["j.parquet.parts", "j.parquet.parts/chunk-000000.parquet"]
    assert load_study(out)["run"].tolist() == [0, 1]


def test_the_merge_streams_the_parts_in_bounded_row_groups(tmp_path, monkeypatch):
    spec = tiny(vary={"x0.theta0": {"range": [-2.0, 2.0], "n": 9}})
    whole = run_study({**spec, "study": {**spec["study"], "chunk": 9}}, tmp_path / "whole.parquet")
    monkeypatch.setattr(study_mod, "ROW_GROUP", 4)
    res = run_study(spec, tmp_path / "s.parquet")
    f = pq.ParquetFile(tmp_path / "s.parquet")
    assert [f.metadata.row_group(i).num_rows for i in range(f.metadata.num_row_groups)] == [4, 4, 1]
    assert f.schema_arrow.metadata[b"nhtrack.complete"] == b"1"
    for k in whole.table:
        assert np.array_equal(res[k], whole[k]) if res[k].dtype == object else \
            np.array_equal(res[k], whole[k], equal_nan=True), k
    assert sorted(os.listdir(tmp_path)) == ["s.parquet", "whole.parquet"]


def test_out_that_is_a_directory_is_named_plainly_before_any_run(tmp_path, capsys):
    (tmp_path / "d").mkdir()
    with pytest.raises(ParameterError, match=r"--out: '.*/d' is a directory; give a file path") as e:
        run_study(tiny(), tmp_path / "d")
    assert "digest" not in one_line(e)
    f = tmp_path / "s.toml"
    f.write_text('[study]\nname = "s"\nt_final = 2.0\n')
    assert main(["study", str(f), "--out", str(tmp_path / "d"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is a directory" in err and "digest" not in err
    assert listing(tmp_path) == ["d", "s.toml"]


def test_a_file_at_out_that_is_not_a_study_result_is_said_so_and_kept(tmp_path):
    txt = tmp_path / "notes.parquet"
    txt.write_text("my notes\n")
    with pytest.raises(ConfigError, match=r"is not a study result \(not a Parquet file\)") as e:
        run_study(tiny(), txt)
    assert "digest" not in one_line(e)
    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"a": [1, 2]}), other)
    with pytest.raises(ConfigError, match="not a study result written by nhtrack") as e:
        run_study(tiny(), other)
    assert "digest" not in one_line(e)
    assert txt.read_text() == "my notes\n" and pq.read_table(other).num_rows == 2
    assert listing(tmp_path) == ["notes.parquet", "other.parquet"]
    with pytest.raises(ConfigError, match="not a study result"):
        load_study(txt)


def test_wrong_types_given_to_run_study_are_one_line(tmp_path):
    with pytest.raises(ConfigError, match=r"a study is a StudySpec, a mapping .* \(got int\)$") as e:
        run_study(42, tmp_path / "x.parquet")
    one_line(e)
    with pytest.raises(ConfigError, match=r"--out: the results file must be a path \(got int\)"):
        run_study(tiny(), 42)
    with pytest.raises(ConfigError, match="not valid JSON"):
        run_study("{not json", tmp_path / "x.parquet")
    with pytest.raises(ConfigError, match="top level: must be a table"):
        StudySpec.from_mapping([1, 2])
    assert listing(tmp_path) == []


def test_cli_out_in_a_missing_directory_and_a_study_file_that_is_a_directory(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('[study]\nname = "s"\nt_final = 2.0\n')
    assert main(["study", str(f), "--out", str(tmp_path / "no" / "such" / "s.parquet"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "does not exist" in err and "no/such" in err
    assert not (tmp_path / "no").exists()                          # was created silently
    assert main(["study", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is a directory, not a regular file" in err
    assert listing(tmp_path) == ["s.toml"]


def test_restart_refuses_a_file_that_is_not_a_study_and_deletes_nothing(tmp_path, capsys):
    txt = tmp_path / "mine.parquet"
    txt.write_text("precious\n")
    with pytest.raises(ConfigError, match="nothing was deleted") as e:
        run_study(tiny(), txt, restart=True)
    assert "not a study result" in one_line(e)
    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"a": [1]}), plain)
    with pytest.raises(ConfigError, match="written by nhtrack.*nothing was deleted"):
        run_study(tiny(), plain, restart=True)
    f = tmp_path / "s.toml"
    f.write_text('[study]\nname = "s"\nt_final = 2.0\n')
    assert main(["study", str(f), "--out", str(txt), "--restart", "--no-progress"]) == 2
    assert "nothing was deleted" in capsys.readouterr().err
    assert txt.read_text() == "precious\n" and pq.read_table(plain).num_rows == 1
    assert listing(tmp_path) == ["mine.parquet", "plain.parquet", "s.toml"]


@pytest.mark.parametrize("intruder", ["notes.txt", "subdir", "chunk-000001.parquet.bak"])
def test_restart_refuses_a_parts_directory_holding_anything_else(tmp_path, intruder):
    out = tmp_path / "s.parquet"
    run_study(tiny(), out)
    parts = tmp_path / "s.parquet.parts"
    parts.mkdir()
    (parts / intruder).mkdir() if intruder == "subdir" else (parts / intruder).write_text("mine")
    with pytest.raises(ConfigError, match=rf"holds '{intruder}', which is not a chunk file.*nothing was deleted"):
        run_study(tiny(study={"t_final": 3.0}), out, restart=True)
    assert listing(tmp_path) == ["s.parquet", "s.parquet.parts", f"s.parquet.parts/{intruder}"]
    assert load_study(out).spec.t_final == 2.0


def test_a_study_leaves_only_its_results_and_a_rejected_one_leaves_nothing(tmp_path):
    out = tmp_path / "s.parquet"
    run_study(tiny(), out)
    assert listing(tmp_path) == ["s.parquet"]                    # no .s.parquet.lock
    run_study(tiny(), out)                                       # complete: loaded
    assert listing(tmp_path) == ["s.parquet"]
    with pytest.raises(StudyConflictError):
        run_study(tiny(study={"t_final": 3.0}), out)
    with pytest.raises(ConfigError):
        run_study(tiny(study={"horizon": 3.0}), tmp_path / "bad.parquet")
    with pytest.raises(ConfigError):
        run_study(tiny(vary=JOINT, study={"chunk": 4}), tmp_path / "joint.parquet")   # first chunk: before any run
    assert listing(tmp_path) == ["s.parquet"]
    run_study(tiny(study={"t_final": 3.0}), out, restart=True)
    assert listing(tmp_path) == ["s.parquet"]


def test_stale_temporaries_of_this_output_are_removed_and_nothing_else(tmp_path):
    out = tmp_path / "s.parquet"
    parts = tmp_path / "s.parquet.parts"
    parts.mkdir()
    ours = [".nhtrack-tmp-s.parquet.ab3_x9zq", ".s.parquet.tmp-4242",
            "s.parquet.parts/.nhtrack-tmp-chunk-000001.parquet.k2j4h5g6",
            "s.parquet.parts/.chunk-000000.parquet.tmp-77"]
    others = [".nhtrack-tmp-other.parquet.ab3_x9zq", ".nhtrack-tmp-s.parquet.x.ab3_x9zq", ".nhtrack-tmp-s.parquet.keep",
              "s.parquet.tmp-1", ".s.parquet.tmp-12a"]
    for name in ours + others:
        (tmp_path / name).write_text("x")
    run_study(tiny(), out)
    assert listing(tmp_path) == sorted(["s.parquet"] + others)


def test_a_failed_study_leaves_no_empty_parts_directory(tmp_path, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt
    with monkeypatch.context() as m:
        m.setattr(study_mod, "_chunk_table", interrupted)
        with pytest.raises(KeyboardInterrupt):
            run_study(tiny(), tmp_path / "s.parquet")
    assert listing(tmp_path) == []

    def unreachable(*a, **k):
        raise ConfigError("--scheduler 'tcp://x:1': cannot reach the Dask scheduler (refused)")
    monkeypatch.setattr(study_mod, "_client", unreachable)
    with pytest.raises(ConfigError, match="cannot reach"):
        run_study(tiny(), tmp_path / "s.parquet", scheduler="tcp://x:1")
    assert listing(tmp_path) == []


def test_leftover_parts_of_a_finished_merge_are_removed(tmp_path):
    out = tmp_path / "s.parquet"
    spec = StudySpec.from_mapping(tiny())
    run_study(spec, out)
    parts = tmp_path / "s.parquet.parts"
    parts.mkdir()
    meta = {b"nhtrack.spec": spec.to_json().encode(), b"nhtrack.digest": spec.digest.encode(), b"nhtrack.chunk": b"1"}
    study_mod._write_part(study_mod._to_table(run_chunk(spec.to_json(), 1), meta), parts / "chunk-000001.parquet")
    assert run_study(spec, out).n_ran == 0
    assert listing(tmp_path) == ["s.parquet"]


def test_the_lock_is_removed_yet_a_second_runner_is_refused(tmp_path):
    out = tmp_path / "s.parquet"
    with study_mod._lock(out):
        assert (tmp_path / ".s.parquet.lock").exists()
        with pytest.raises(ConfigError, match="another process is running this study") as e:
            run_study(tiny(), out)
        one_line(e)
        assert listing(tmp_path) == [".s.parquet.lock"]
    assert listing(tmp_path) == []
    assert run_study(tiny(), out).n_ran == 3


def test_a_runner_that_locks_a_removed_lock_file_takes_a_fresh_one(tmp_path, monkeypatch):
    """The race of removing the lock file: B opens it, A removes it, B locks the removed file."""
    out = tmp_path / "s.parquet"
    lock = tmp_path / ".s.parquet.lock"
    real_open, opened = os.open, []

    def racing_open(path, flags, *a):
        fd = real_open(path, flags, *a)
        if Path(path) == lock:
            opened.append(fd)
            if len(opened) == 1:                 # the holder removes it between our open and our flock
                os.unlink(lock)
        return fd
    monkeypatch.setattr(study_mod.os, "open", racing_open)
    with study_mod._lock(out):
        assert len(opened) == 2 and lock.exists()
        assert os.fstat(opened[1]).st_ino == os.stat(lock).st_ino
    assert not lock.exists()
