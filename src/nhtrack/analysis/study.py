"""The study runner: chunks of batch runs, written as they finish, resumable, local or on Dask.

Needs the optional extra ``nhtrack[study]`` (pyarrow); ``nhtrack[dask]`` adds Dask.

Storage is Parquet (pyarrow). A study's results are one table, one row per
run: the run index, every varied input, the metrics and the failure reason.
Parquet suits that shape (columnar, typed, compressed, read by pandas, polars,
DuckDB and Spark without nhtrack), where NetCDF is made for gridded arrays and
would need HDF5 and an unlimited dimension to grow. A Parquet file's footer is
written when it closes, so a file being appended is unreadable after a
SIGKILL. nhtrack therefore writes each finished chunk as its own small Parquet
file, atomically (temporary name, fsync, rename), into ``OUT.parts/`` beside
the result. A chunk is either wholly there or absent; resuming skips the
chunks present. When all are in, they are merged into the single file ``OUT``
(again atomically) and the parts are removed. Every file carries the hash of
the study, so results of an edited study are never mixed with old ones.

Examples
--------
>>> import tempfile, pathlib
>>> spec = {"study": {"name": "doc", "t_final": 4.0, "dt_out": 0.1, "chunk": 2},
...         "scenario": {"reference": "circle"},
...         "vary": {"x0.q3": {"values": [0.0, 1.0, 2.0]}}}
>>> with tempfile.TemporaryDirectory() as d:
...     res = run_study(spec, pathlib.Path(d) / "doc.parquet")
...     again = run_study(spec, pathlib.Path(d) / "doc.parquet")       # complete: nothing re-run
>>> res.n_ran, again.n_ran, res["status"].tolist()
(3, 0, ['OK', 'OK', 'OK'])
"""
from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, NhtrackError
from ..sim.result import Status
from .spec import StudySpec, design, load_spec, run_inputs

__all__ = ["run_study", "run_chunk", "load_study", "save_study_figures", "StudyResult", "StudyConflictError"]

_META_SPEC, _META_HASH, _META_CHUNK, _META_DONE = (b"nhtrack.spec", b"nhtrack.digest", b"nhtrack.chunk",
                                                   b"nhtrack.complete")


#: seconds to wait for a Dask scheduler given by address
CONNECT_TIMEOUT = 30


class StudyConflictError(ConfigError):
    """Results on disk belong to a different version of the study."""


def run_chunk(spec_json: str, i: int) -> dict[str, np.ndarray]:
    """Run chunk ``i`` of a study (a pure function of the spec: what a Dask task executes)."""
    spec = load_spec(spec_json)
    return _chunk_table(spec, i, run_inputs(spec, *spec.chunk_range(i)))


def _chunk_table(spec: StudySpec, i: int, inputs: dict[str, Any]) -> dict[str, np.ndarray]:
    """Run chunk ``i`` from its batch inputs; one row per run: index, varied inputs, metrics."""
    from ..sim.fast import simulate_batch
    a, b = spec.chunk_range(i)
    res = simulate_batch(**inputs)
    m = res.metrics(spec.t_transient, spec.tol)
    cols: dict[str, np.ndarray] = {"run": np.arange(a, b, dtype=np.int64)}
    cols.update({k: np.asarray(v, dtype=float) for k, v in design(spec, a, b).items()})
    status = m.pop("status")
    names = np.array([Status(int(s)).name for s in status], dtype=object)
    reason = np.array(["" if s == Status.OK else f"{Status(int(s)).name.lower()} at t={t:.6g}"
                       for s, t in zip(status, m["t_stop"])], dtype=object)
    cols.update(status=names, reason=reason, n_steps=res.n_steps.astype(np.int64))
    for k, v in m.items():
        cols[k] = np.asarray(v)
    return cols


@dataclass
class StudyResult:
    """The table of a study (one row per run) and how it was obtained."""

    spec: StudySpec
    path: Path
    table: dict[str, np.ndarray]
    n_ran: int = 0
    wall: float = 0.0
    complete: bool = True
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.table[key]

    @property
    def n(self) -> int:
        return int(self.table["run"].size) if "run" in self.table else 0

    def to_pandas(self):
        """A :class:`pandas.DataFrame` indexed by run (needs pandas)."""
        import pandas as pd
        return pd.DataFrame({k: v for k, v in self.table.items()}).set_index("run")

    def summary(self) -> str:
        st = self.table["status"]
        conv = self.table["converged"]
        kinds = ", ".join(f"{s}: {int(np.sum(st == s))}" for s in sorted(set(st.tolist())))
        return (f"{self.spec.name}: {self.n} runs ({kinds}); converged {int(conv.sum())}/{self.n}; "
                f"{self.n_ran} run now in {self.wall:.1f} s -> {self.path}")


# -- storage ---------------------------------------------------------------------------------------
def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - the extra is in the test environment
        raise ConfigError("studies store their results as Parquet and need pyarrow: "
                          "pip install 'nhtrack[study]'") from None
    return pa, pq


def _to_table(cols: dict[str, np.ndarray], meta: dict[bytes, bytes]):
    pa, _ = _pa()
    t = pa.table({k: pa.array(v.tolist() if v.dtype == object else v) for k, v in cols.items()})
    return t.replace_schema_metadata(meta)


def _atomic_write(table, path: Path) -> None:
    _, pq = _pa()
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    pq.write_table(table, tmp)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict[bytes, bytes]]:
    _, pq = _pa()
    t = pq.read_table(path)
    cols = {}
    for name in t.column_names:
        a = t.column(name).to_numpy(zero_copy_only=False)
        cols[name] = a.astype(object) if a.dtype.kind in "OUS" else a
    return cols, dict(t.schema.metadata or {})


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def _part_path(parts: Path, i: int) -> Path:
    return parts / f"chunk-{i:06d}.parquet"


def _check_digest(meta: dict[bytes, bytes], spec: StudySpec, where: Path) -> None:
    got = meta.get(_META_HASH, b"").decode()
    if got != spec.digest:
        raise StudyConflictError(f"{where}: written by a different version of study {spec.name!r} "
                                 f"(digest {got or 'none'} != {spec.digest}); pass restart=True (--restart) "
                                 "to discard it, or choose another output path")


def _done_chunks(parts: Path, spec: StudySpec) -> set[int]:
    done = set()
    if not parts.is_dir():
        return done
    for f in parts.iterdir():
        if f.name.startswith("."):                     # a temporary left by a killed writer
            f.unlink(missing_ok=True)
            continue
        if not (f.name.startswith("chunk-") and f.suffix == ".parquet"):
            continue
        _, pq = _pa()
        meta = dict(pq.read_schema(f).metadata or {})
        _check_digest(meta, spec, f)
        done.add(int(meta[_META_CHUNK]))
    return done


def _merge(parts: Path, out: Path, spec: StudySpec, meta: dict[bytes, bytes]) -> dict[str, np.ndarray]:
    pieces = [_read(_part_path(parts, i))[0] for i in range(spec.n_chunks)]
    cols = {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
    runs = cols["run"]
    if runs.size != spec.n or not np.array_equal(runs, np.arange(spec.n)):
        raise NhtrackError(f"{parts}: the parts do not hold runs 0..{spec.n - 1} exactly once")  # pragma: no cover
    _atomic_write(_to_table(cols, {**meta, _META_DONE: b"1"}), out)
    for i in range(spec.n_chunks):
        _part_path(parts, i).unlink()
    parts.rmdir()
    return cols


def _clear(out: Path) -> None:
    out.unlink(missing_ok=True)
    parts = _parts_dir(out)
    if parts.is_dir():
        for f in parts.iterdir():
            f.unlink()
        parts.rmdir()


# -- execution -------------------------------------------------------------------------------------
def _client(scheduler: Any, n_workers: int | None, stack: contextlib.ExitStack):
    """A Dask client for an address, ``"local"`` or a given ``Client``; what we open, ``stack`` closes."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("distributed studies need Dask: pip install 'nhtrack[dask]'") from None
    if isinstance(scheduler, Client):
        return scheduler
    if scheduler == "local":
        cluster = stack.enter_context(LocalCluster(n_workers=n_workers or 2, threads_per_worker=1, processes=True,
                                                   dashboard_address=None))
        return stack.enter_context(Client(cluster))
    try:
        return stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT))
    except (OSError, TimeoutError, ValueError) as e:
        raise ConfigError(f"--scheduler {scheduler!r}: cannot reach the Dask scheduler ({e})") from None


def _chunks_local(spec: StudySpec, inputs: dict[int, dict[str, Any]]):
    """Chunks in this process, from inputs already built (and validated); each is dropped once run."""
    for i in list(inputs):
        yield i, _chunk_table(spec, i, inputs.pop(i))


def _chunks_dask(spec_json: str, pending: list[int], client):
    from dask.distributed import as_completed
    futures = [client.submit(run_chunk, spec_json, i, key=f"nhtrack-chunk-{i}-{spec_json.__hash__()}")
               for i in pending]
    order = {f.key: i for f, i in zip(futures, pending)}
    for fut in as_completed(futures):
        yield order[fut.key], fut.result()


def run_study(spec: Any, out: str | Path, *, restart: bool = False, progress: bool = False,
              scheduler: Any = None, n_workers: int | None = None) -> StudyResult:
    """Run (or resume, or just load) a study and return its table.

    Parameters
    ----------
    spec : StudySpec, mapping, or path to a TOML study file
    out : path
        The Parquet file of the results; finished chunks go to ``OUT.parts/``
        first, so an interrupted study resumes where it stopped.
    restart : bool
        Discard results of another version of the study instead of raising
        :class:`StudyConflictError`.
    progress : bool
        Show a tqdm progress bar (on stderr).
    scheduler : None, "local", an address, or a ``dask.distributed.Client``
        None runs in this process (numba threads over each chunk); ``"local"``
        starts a ``LocalCluster`` of ``n_workers`` processes; an address such as
        ``tcp://host:8786`` uses a running scheduler whose workers have nhtrack
        installed. One task per chunk; results are bitwise those of a local run.
    """
    spec = load_spec(spec)
    _pa()                                   # fail before any run if the storage extra is missing
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _lock(out):
        return _run_locked(spec, out, restart, progress, scheduler, n_workers)


@contextlib.contextmanager
def _lock(out: Path):
    """One runner per results file: a second process gets a clear error instead of racing the merge."""
    import fcntl
    path = out.with_name(f".{out.name}.lock")
    with open(path, "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(f"{out}: another process is running this study (lock {path.name}); "
                              "wait for it, or choose another output path") from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _run_locked(spec: StudySpec, out: Path, restart: bool, progress: bool, scheduler: Any,
                n_workers: int | None) -> StudyResult:
    spec_json = spec.to_json()
    meta = {_META_SPEC: spec_json.encode(), _META_HASH: spec.digest.encode()}
    t0 = time.perf_counter()
    if restart:
        _clear(out)
    if out.exists():
        cols, m = _read(out)
        _check_digest(m, spec, out)
        return StudyResult(spec, out, cols, 0, time.perf_counter() - t0)
    parts = _parts_dir(out)
    done = _done_chunks(parts, spec)
    pending = [i for i in range(spec.n_chunks) if i not in done]
    # every chunk's inputs are built now, so a bad value fails by its key before any run
    inputs = {i: run_inputs(spec, *spec.chunk_range(i)) for i in pending}
    parts.mkdir(exist_ok=True)
    from tqdm.auto import tqdm
    n_done = sum(b - a for a, b in map(spec.chunk_range, done))
    bar = tqdm(total=spec.n, initial=n_done, unit="run", desc=spec.name, disable=not progress)
    n_ran = 0
    with contextlib.ExitStack() as stack:
        stack.callback(bar.close)
        if scheduler is None:
            stream = _chunks_local(spec, inputs)
        else:
            inputs.clear()                  # workers rebuild their chunk's inputs from the spec
            stream = _chunks_dask(spec_json, pending, _client(scheduler, n_workers, stack))
        for i, cols in stream:
            _atomic_write(_to_table(cols, {**meta, _META_CHUNK: str(i).encode()}), _part_path(parts, i))
            k = int(cols["run"].size)
            n_ran += k
            bar.update(k)
    cols = _merge(parts, out, spec, meta)
    return StudyResult(spec, out, cols, n_ran, time.perf_counter() - t0)


def load_study(path: str | Path) -> StudyResult:
    """Read a study's results: the merged file, or the finished parts of an interrupted study."""
    path = Path(path)
    if path.exists():
        cols, meta = _read(path)
        return StudyResult(load_spec(meta[_META_SPEC].decode()), path, cols, complete=True)
    parts = _parts_dir(path)
    files = sorted(parts.glob("chunk-*.parquet")) if parts.is_dir() else []
    if not files:
        raise ConfigError(f"{path}: no study results here (neither the file nor {parts.name}/)")
    pieces = [_read(f) for f in files]
    spec = load_spec(pieces[0][1][_META_SPEC].decode())
    cols = {k: np.concatenate([p[0][k] for p in pieces]) for k in pieces[0][0]}
    order = np.argsort(cols["run"], kind="stable")
    return StudyResult(spec, path, {k: v[order] for k, v in cols.items()}, complete=False,
                       meta={"chunks": len(files)})


def spec_of(path: str | Path) -> dict[str, Any]:
    """The study mapping stored in a results file."""
    return json.loads(_read(Path(path))[1][_META_SPEC].decode())


def save_study_figures(res: StudyResult, out_dir: str | Path | None = None, dpi: int = 120) -> list[Path]:
    """Draw the study's ``[[plot]]`` figures as PNGs (default: beside the results file)."""
    from ..plots import fig_study
    out_dir = Path(out_dir) if out_dir is not None else res.path.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for i, p in enumerate(res.spec.plots):
        name = p.get("file") or f"{res.spec.name}_{i + 1}_{p['type']}.png"
        fig = fig_study(res.table, p, title=f"{res.spec.name} ({res.n} runs)")
        fig.savefig(out_dir / name, dpi=dpi)
        files.append(out_dir / name)
    return files
