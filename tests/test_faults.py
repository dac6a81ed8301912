"""Faults while a command writes its files: after a SIGKILL at any step, a Ctrl-C or a full disk, the files
of one run are all old or all new, and the sidecar describes the CSV beside it.

Each command that writes more than one file (``simulate`` with its sidecar, ``--save-config`` and
``--animate``; ``compare``; ``reproduce``; ``study --plot``) runs in a child process with
``NHTRACK_FAULT=POINT:ACTION`` (:func:`nhtrack.fileio.fault_point`): ``stage-N`` is the N-th file's first
write, ``journal`` the commit point, ``rename-N`` the N-th rename, ``renamed`` the end of the renames;
ACTION is ``kill`` (SIGKILL), ``interrupt`` (Ctrl-C) or ``enospc`` (a full disk). A few runs are also
killed from outside at a time into the run. Then the folder is recovered as the next run would
(:func:`nhtrack.fileio.recover`), and the set is compared with the old files.
"""
import contextlib
import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from nhtrack.fileio import JOURNAL_PREFIX, TEMP_PREFIX, OutputSet, recover
from tests.support import slow

OLD = b"old file of an earlier run\n"


#: marks the processes a test starts, and their children (found by it in /proc after a kill)
TAG = f"nhtrack-test-{os.getpid()}"


def nhtrack(argv, fault=None, cwd=None, timeout=240, kill_after=None):
    """``python -m nhtrack ARGV`` with the fault; its return code and stderr. ``kill_after`` [s]: SIGKILL it
    from outside then (its own process only: its workers must end by themselves)."""
    env = dict(os.environ, NHTRACK_FAULT=fault or "", NHTRACK_TEST_TAG=TAG, PYTHONWARNINGS="ignore")
    p = subprocess.Popen([sys.executable, "-m", "nhtrack", *argv], cwd=cwd, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    if kill_after is not None:
        time.sleep(kill_after)
        with contextlib.suppress(ProcessLookupError):
            os.kill(p.pid, signal.SIGKILL)
    _, err = p.communicate(timeout=timeout)
    return p.returncode, err


def tagged_processes() -> list[int]:
    """The live processes that carry this test's tag in their environment (a worker left behind)."""
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError):
                if f"NHTRACK_TEST_TAG={TAG}".encode() in (d / "environ").read_bytes().split(b"\0"):
                    found.append(int(d.name))
    return found


def wait_for_no_workers(seconds=10.0) -> list[int]:
    end = time.monotonic() + seconds
    while (left := tagged_processes()) and time.monotonic() < end:
        time.sleep(0.2)
    return left


def plant_old(paths):
    for p in paths:
        p.write_bytes(OLD)


def state(paths, folder):
    """'old', 'new' or a description of a mixed set, after the folder is recovered as the next run would."""
    recover(folder)
    old = [p.read_bytes() == OLD if p.exists() else False for p in paths]
    new = [p.exists() and p.read_bytes() != OLD for p in paths]
    assert not list(folder.glob(JOURNAL_PREFIX + "*")), "a journal left after recovery"
    if all(old):
        return "old"
    if all(new):
        return "new"
    return "mixed: " + ", ".join(f"{p.name}={'old' if o else 'new' if n else 'absent'}"
                                 for p, o, n in zip(paths, old, new))


def no_temporaries(folder):
    return [p.name for p in folder.rglob(TEMP_PREFIX + "*")]


# -- simulate: the CSV, its sidecar, --save-config and --animate -------------------------------------------
def simulate_argv(d):
    return ["simulate", "--scenario", "circle", "--t-final", "2", "--out", str(d / "run.csv"), "--save-config",
            str(d / "run.toml"), "--animate", str(d / "run.gif"), "--fps", "10", "--no-progress"]


def simulate_files(d):
    return [d / "run.csv", d / "run.csv.toml", d / "run.toml", d / "run.gif"]


@pytest.mark.parametrize("fault, expect", [
    ("stage-1:kill", "old"), slow("stage-2:kill", "old"), slow("stage-4:kill", "old"),   # the first write of each
    ("journal:kill", "new"), slow("rename-2:kill", "new"), slow("renamed:kill", "new"),
    slow("stage-3:interrupt", "old"), ("rename-1:interrupt", "new"), ("stage-2:enospc", "old")])
def test_simulate_set_is_all_old_or_all_new(tmp_path, fault, expect):
    files = simulate_files(tmp_path)
    plant_old(files)
    code, err = nhtrack(simulate_argv(tmp_path), fault)
    action = fault.split(":")[1]
    assert code == {"kill": -signal.SIGKILL, "interrupt": 130, "enospc": 2}[action], err
    if action != "kill":
        assert err.strip().count("\n") == 0 and "Traceback" not in err, err
    assert state(files, tmp_path) == expect
    if expect == "new":                                  # the sidecar names the CSV's run, and its digest
        sidecar = (tmp_path / "run.csv.toml").read_text()
        rows = sum(1 for _ in (tmp_path / "run.csv").open()) - 1
        digest = hashlib.sha256((tmp_path / "run.csv").read_bytes()).hexdigest()
        assert f"rows = {rows}\n" in sidecar and f'csv_sha256 = "{digest}"' in sidecar
    rerun, err = nhtrack(simulate_argv(tmp_path))          # the next run cleans what the killed one left
    assert rerun == 0, err
    assert no_temporaries(tmp_path) == [] and state(files, tmp_path) == "new"


def test_a_ctrl_c_while_the_movie_is_drawn_writes_the_run_without_it(tmp_path):
    """The run is done when --animate draws it: Ctrl-C then writes the CSV, its sidecar and --save-config
    (the rows, as promised) and removes the old movie, which showed another run; exit 130, one line."""
    files = simulate_files(tmp_path)
    plant_old(files)
    code, err = nhtrack(simulate_argv(tmp_path), "stage-4:interrupt")
    assert code == 130 and err.count("\n") == 1 and "without" in err and "Traceback" not in err, err
    recover(tmp_path)
    assert all(p.read_bytes() != OLD for p in files[:3]) and not files[3].exists()
    assert no_temporaries(tmp_path) == []


@pytest.mark.parametrize("share", [0.35, 0.8])
def test_simulate_killed_from_outside_mid_run(tmp_path, share):
    """Killed at a time into the run (the integration, the drawing or the writing): all old or all new."""
    files = simulate_files(tmp_path)
    t0 = time.perf_counter()
    assert nhtrack(simulate_argv(tmp_path))[0] == 0
    wall = time.perf_counter() - t0
    plant_old(files)
    nhtrack(simulate_argv(tmp_path), kill_after=share * wall)
    assert state(files, tmp_path) in ("old", "new")


def test_simulate_on_a_full_disk_keeps_the_old_csv_and_its_sidecar(tmp_path):
    """A real full disk: a 64 KiB tmpfs holding an old run.csv and run.csv.toml (root only)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root); the injected ENOSPC above covers the case")
    try:
        files = [disk / "run.csv", disk / "run.csv.toml"]
        plant_old(files)
        code, err = nhtrack(["simulate", "--scenario", "circle", "--t-final", "20", "--out", str(disk / "run.csv"),
                             "--no-progress"])
        assert code == 2 and "run.csv" in err and "No space left" in err and err.count("\n") == 1, err
        assert state(files, disk) == "old" and no_temporaries(disk) == []
    finally:
        subprocess.run(["umount", str(disk)], check=False)


# -- compare, reproduce, study ------------------------------------------------------------------------
COMPARE_FILES = ("compare.md", "compare.csv", "compare_paths.png", "compare_error.png", "compare_thrust.png")


# each case runs compare (15-25 s): with -m slow; by default a real Ctrl-C in compare's write phase keeps
# its old set (below), and the simulate, reproduce and study sets are checked at every kind of fault
@pytest.mark.parametrize("fault, expect", [slow("stage-1:kill", "old"), slow("rename-3:kill", "new"),
                                           slow("stage-2:interrupt", "old"), slow("stage-5:enospc", "old")])
def test_compare_set_is_all_old_or_all_new(tmp_path, fault, expect):
    out = tmp_path / "cmp"
    out.mkdir()
    files = [out / n for n in COMPARE_FILES]
    plant_old(files)
    code, err = nhtrack(["compare", "--controllers", "geometric,kanayama", "--scenarios", "circle", "--mc-runs", "4",
                         "--workers", "2", "--no-progress", "--out", str(out)], fault)
    action = fault.split(":")[1]
    assert code == {"kill": -signal.SIGKILL, "interrupt": 130, "enospc": 2}[action], err
    if action != "kill":
        assert err.strip().count("\n") == 0 and "Traceback" not in err, err
    assert state(files, out) == expect
    assert wait_for_no_workers() == []                    # the workers and the resource tracker ended too


def test_compare_killed_from_outside_leaves_no_worker(tmp_path):
    """SIGKILL of compare itself, its two workers busy: they end with it (within a few seconds)."""
    code, _ = nhtrack(["compare", "--controllers", "geometric,kanayama", "--scenarios", "circle", "--mc-runs", "4",
                       "--workers", "2", "--no-progress", "--out", str(tmp_path / "cmp")], kill_after=6.0)
    assert code == -signal.SIGKILL
    assert wait_for_no_workers() == []


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """The names of the files reproduce writes (one run for the module)."""
    out = tmp_path_factory.mktemp("reproduced")
    assert nhtrack(["reproduce", "--out", str(out)])[0] == 0
    return sorted(p.name for p in out.iterdir() if not p.name.startswith("."))


@pytest.mark.parametrize("fault, expect", [slow("stage-1:kill", "old"), ("rename-4:kill", "new"),
                                           slow("stage-8:enospc", "old")])
def test_reproduce_set_is_all_old_or_all_new(tmp_path, reproduced, fault, expect):
    out = tmp_path / "figs"
    out.mkdir()
    files = [out / n for n in reproduced]
    assert len(files) >= 8
    plant_old(files)
    code, err = nhtrack(["reproduce", "--out", str(out)], fault)
    assert code == (-signal.SIGKILL if fault.endswith("kill") else 2), err
    assert state(files, out) == expect


STUDY = """[study]
name = "s"
design = "random"
n = 40
chunk = 20
t_final = 6.0
dt_out = 0.1
t_transient = 3.0
[scenario]
reference = "circle"
[vary]
"x0.q3" = { range = [-1.0, 1.0] }
[[plot]]
type = "histogram"
metric = "rms_e1"
file = "s_hist.png"
[[plot]]
type = "line"
x = "x0.q3"
metric = "rms_e1"
file = "s_line.png"
"""


@pytest.mark.parametrize("fault, expect", [("stage-1:kill", "old"), slow("stage-2:kill", "old"),
                                           ("rename-2:kill", "new"), slow("stage-3:enospc", "old"),
                                           slow("stage-2:interrupt", "old")])
def test_study_results_and_figures_are_one_set(tmp_path, fault, expect):
    spec = tmp_path / "s.toml"
    spec.write_text(STUDY)
    argv = ["study", str(spec), "--out", str(tmp_path / "s.parquet"), "--plot", "--no-progress"]
    files = [tmp_path / "s.parquet", tmp_path / "s_hist.png", tmp_path / "s_line.png"]
    plant_old(files[1:])                                  # a study to run, beside the figures of an old one
    code, err = nhtrack(argv, fault)
    action = fault.split(":")[1]
    assert code == {"kill": -signal.SIGKILL, "interrupt": 130, "enospc": 2}[action], err
    if action != "kill":
        assert err.strip().count("\n") == 0 and "Traceback" not in err, err
    recover(tmp_path)
    figures_old = [p.read_bytes() == OLD for p in files[1:]]
    if expect == "old":                                   # no results yet, the old figures as they were
        assert not files[0].exists() and all(figures_old)
    else:
        assert files[0].exists() and not any(figures_old)
    if fault == "stage-1:kill":                           # the study resumes from its chunks
        assert nhtrack(argv)[0] == 0
        assert files[0].exists() and not any(p.read_bytes() == OLD for p in files[1:])


# -- the output set itself --------------------------------------------------------------------------------
def test_a_set_left_without_commit_changes_nothing(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    plant_old([a, b])
    with pytest.raises(KeyboardInterrupt), OutputSet() as files:
        files.write(a, b"new")
        raise KeyboardInterrupt
    assert a.read_bytes() == b.read_bytes() == OLD and sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]


def test_a_commit_replaces_removes_and_leaves_no_journal(tmp_path):
    a, b, gone = tmp_path / "a", tmp_path / "sub" / "b", tmp_path / "gone"
    b.parent.mkdir()
    plant_old([a, b, gone])
    with OutputSet() as files:
        files.write(a, b"A")
        files.write(b, "B")
        files.remove(gone)
        files.commit()
    assert a.read_bytes() == b"A" and b.read_bytes() == b"B" and not gone.exists()
    assert not list(tmp_path.rglob(".nhtrack-*"))


def test_recover_completes_a_journal_and_is_idempotent(tmp_path):
    """A process killed between two renames of its set: the next recovery finishes the set, once."""
    a, b = tmp_path / "a", tmp_path / "b"
    plant_old([a, b])
    code = subprocess.run([sys.executable, "-c", "import sys; from nhtrack.fileio import OutputSet\n"
                           "with OutputSet() as f:\n    f.write(sys.argv[1], b'A'); f.write(sys.argv[2], b'B')\n"
                           "    f.commit()", str(a), str(b)], env=dict(os.environ, NHTRACK_FAULT="rename-2:kill"),
                          capture_output=True).returncode
    assert code == -signal.SIGKILL
    assert a.read_bytes() == b"A" and b.read_bytes() == OLD                  # a mixed set, with its journal
    assert len(list(tmp_path.glob(JOURNAL_PREFIX + "*"))) == 1
    assert recover(tmp_path) == 1 and b.read_bytes() == b"B" and recover(tmp_path) == 0
    assert not list(tmp_path.glob(".nhtrack-*"))


def test_staging_a_device_or_a_missing_folder_is_refused_by_the_users_path(tmp_path):
    from nhtrack.errors import ParameterError
    with OutputSet() as files:
        for target, named, says in (("/dev/full", "/dev/full", "character device"),
                                    (tmp_path / "no" / "x", tmp_path / "no", "does not exist"),
                                    (tmp_path, tmp_path, "is a directory")):
            with pytest.raises(ParameterError, match=says) as e:
                files.stage(target)
            assert f"'{named}'" in str(e.value) and TEMP_PREFIX not in str(e.value)


def test_a_full_disk_while_staging_names_the_users_file(tmp_path, monkeypatch):
    from nhtrack.errors import OutputError
    monkeypatch.setenv("NHTRACK_FAULT", "stage-1:enospc")
    import nhtrack.fileio as fileio
    monkeypatch.setattr(fileio, "_FIRED", set())
    with pytest.raises(OutputError) as e, OutputSet() as files:
        files.write(tmp_path / "x.csv", b"1")
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(tmp_path / "x.csv")
    assert isinstance(e.value, OSError) and list(tmp_path.iterdir()) == []


def test_a_real_ctrl_c_in_compares_write_phase_exits_130_in_one_line(tmp_path):
    """SIGINT to the whole process group (what a terminal's Ctrl-C sends) while compare writes its files:
    one line, exit 130 (0.4 died by the signal, -2), the old set kept, no worker left."""
    out = tmp_path / "cmp"
    out.mkdir()
    files = [out / n for n in COMPARE_FILES]
    plant_old(files)
    env = dict(os.environ, NHTRACK_FAULT="stage-2:pause", NHTRACK_TEST_TAG=TAG, PYTHONWARNINGS="ignore")
    p = subprocess.Popen([sys.executable, "-m", "nhtrack", "compare", "--controllers", "geometric,kanayama",
                          "--scenarios", "circle", "--mc-runs", "4", "--workers", "2", "--no-progress", "--out",
                          str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    assert "paused at stage-2" in p.stderr.readline()
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err.strip() == "nhtrack: interrupted", err
    assert state(files, out) == "old" and wait_for_no_workers() == []


def test_a_real_ctrl_c_mid_run_writes_the_rows_and_says_so_once(tmp_path):
    """SIGINT to the process group during a long SciPy run: the rows so far, one line, exit 130."""
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    p = subprocess.Popen([sys.executable, "-m", "nhtrack", "simulate", "--scenario", "lemniscate", "--t-final",
                          "10000", "--dt-out", "0.1", "--out", str(tmp_path / "r.csv"), "--no-progress"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(6.0)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err.count("\n") == 1 and err.startswith("nhtrack: interrupted at t="), err
    rows = sum(1 for _ in (tmp_path / "r.csv").open()) - 1
    assert rows > 10 and f"wrote {rows} rows" in err and 'status = "INTERRUPTED"' in (tmp_path / "r.csv.toml").read_text()


def test_a_study_on_a_local_cluster_leaves_no_worker_when_killed(tmp_path):
    spec = tmp_path / "s.toml"
    # 20,000 runs: with warm kernels 2,000 could finish inside the 7 s before the kill (seen once in CI)
    spec.write_text(STUDY.replace("n = 40", "n = 20000").replace("chunk = 20", "chunk = 100"))
    code, _ = nhtrack(["study", str(spec), "--out", str(tmp_path / "s.parquet"), "--local-cluster", "2",
                       "--no-progress"], kill_after=7.0)
    assert code == -signal.SIGKILL
    assert wait_for_no_workers(15.0) == []


# -- what a set must survive: relative paths, planted journals, a second writer, a partial commit ----------
def test_a_relative_set_is_recovered_from_another_folder(tmp_path, monkeypatch):
    work, other = tmp_path / "work", tmp_path / "other"
    work.mkdir(), other.mkdir()
    plant_old([work / "a.csv", work / "a.csv.toml", other / "a.csv.toml"])
    code = subprocess.run([sys.executable, "-c", "from nhtrack.fileio import OutputSet\n"
                           "with OutputSet() as f:\n    f.write('a.csv', b'A'); f.write('a.csv.toml', b'B')\n"
                           "    f.commit()"], cwd=work, env=dict(os.environ, NHTRACK_FAULT="rename-2:kill")).returncode
    assert code == -signal.SIGKILL
    monkeypatch.chdir(other)
    assert recover(work) == 1
    assert (work / "a.csv").read_bytes() == b"A" and (work / "a.csv.toml").read_bytes() == b"B"
    assert (other / "a.csv.toml").read_bytes() == OLD and not (other / "a.csv").exists()


def test_a_journal_nhtrack_did_not_write_is_left_alone(tmp_path):
    """A planted journal (a shared folder): nothing it names is removed or replaced, and it stays."""
    victim = tmp_path / "victim.txt"
    victim.write_bytes(OLD)
    for plan in ({"replace": [], "remove": [str(victim)], "journals": []},
                 {"replace": [[str(victim), str(tmp_path / "x.csv")]], "remove": [],
                  "journals": [str(tmp_path / f"{JOURNAL_PREFIX}0123456789abcdef.json")]},
                 {"replace": [], "remove": ["victim.txt"],
                  "journals": [str(tmp_path / f"{JOURNAL_PREFIX}0123456789abcdef.json")]}):
        journal = tmp_path / f"{JOURNAL_PREFIX}0123456789abcdef.json"
        journal.write_text(json.dumps(plan))
        assert recover(tmp_path) == 0 and victim.read_bytes() == OLD and journal.exists()


def test_a_second_writer_does_not_delete_a_live_writers_temporary(tmp_path):
    from nhtrack.fileio import check_output_path
    target = tmp_path / "out.csv"
    with OutputSet() as first:
        tmp = first.stage(target)
        tmp.write_bytes(b"A")
        check_output_path(target, "--out")               # a second command checks the same --out
        assert tmp.exists()
        first.commit()
    assert target.read_bytes() == b"A"


def test_a_commit_killed_between_its_journals_is_rolled_back(tmp_path):
    """A set over two folders, killed after the first journal: no folder is left mixed, both stay old."""
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir(), two.mkdir()
    plant_old([one / "a", two / "b"])
    code = subprocess.run([sys.executable, "-c", "import sys; from nhtrack.fileio import OutputSet\n"
                           "with OutputSet() as f:\n    f.write(sys.argv[1], b'A'); f.write(sys.argv[2], b'B')\n"
                           "    f.commit()", str(one / "a"), str(two / "b")],
                          env=dict(os.environ, NHTRACK_FAULT="journal-1:kill")).returncode
    assert code == -signal.SIGKILL
    recover(two)                                          # the folder without a journal: nothing to do there
    recover(one)                                          # the partial journal: rolled back
    assert (one / "a").read_bytes() == OLD and (two / "b").read_bytes() == OLD
    assert not list(tmp_path.rglob(".nhtrack-journal-*"))
    from nhtrack.fileio import check_output_path
    check_output_path(two / "b")                          # the next run there removes the orphan temporary
    assert no_temporaries(tmp_path) == []
