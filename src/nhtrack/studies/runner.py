"""The study runner: chunks of batch runs, written as they finish, resumable, local or on Dask.

Needs the optional extra ``nhtrack[study]`` (pyarrow); ``nhtrack[dask]`` adds Dask.

Storage is Parquet (pyarrow). A study's results are one table, one row per
run: the run index, every varied input, the metrics and the failure reason.
Parquet suits that shape (columnar, typed, compressed, read by pandas, polars,
DuckDB and Spark without nhtrack), where NetCDF is made for gridded arrays and
would need HDF5 and an unlimited dimension to grow. A Parquet file's footer is
written when it closes, so a file being appended is unreadable after a
SIGKILL. nhtrack therefore writes each finished chunk as its own small Parquet
file, atomically (:func:`nhtrack.fileio.atomic_write`: a ``.nhtrack-tmp-``
temporary, fsync, rename), into ``OUT.parts/`` beside the result. A chunk is
either wholly there or absent; resuming skips the chunks present. When all are
in, they are streamed, one row group at a time, into the single file ``OUT``
(again atomically) and the parts are removed. Every file carries the hash of
the study, so results of an edited study are never mixed with old ones.

A chunk's inputs are built when it runs, so memory does not grow with the
number of runs. During a run the lock file ``.OUT.lock`` keeps a second runner
out; it is removed at the end. A run first removes the temporaries that killed
writers of this output left, and nothing else. A study leaves ``OUT`` (or,
unfinished, ``OUT.parts/``) and no other file; a rejected one leaves nothing.
``restart=True`` deletes only what nhtrack wrote: a results file with
nhtrack's metadata and a parts directory of chunk files.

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
import functools
import json
import logging
import os
import re
import signal
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import plugins
from ..errors import ConfigError, NhtrackError
from ..fileio import TEMP_PREFIX, OutputSet, atomic_write, check_output_dir, check_output_path
from ..status import Status
from ..workers import quiet_spawn
from .spec import StudySpec, design, load_spec, run_inputs

__all__ = ["run_study", "run_chunk", "load_study", "save_study_figures", "StudyResult", "StudyConflictError"]

_META_SPEC, _META_HASH, _META_CHUNK, _META_DONE = (b"nhtrack.spec", b"nhtrack.digest", b"nhtrack.chunk",
                                                   b"nhtrack.complete")


#: seconds to wait for a Dask scheduler given by address
CONNECT_TIMEOUT = 30
#: seconds a local cluster's workers get to stop (a worker deep in a chunk is then killed)
CLOSE_TIMEOUT = 3
#: chunks submitted to Dask at a time (at least two per worker thread): results wait in memory only that long
DASK_WINDOW = 64
#: rows per row group of the merged file; the merge holds about this many rows in memory
ROW_GROUP = 2**17

_PART_RE = re.compile(r"chunk-\d{6,}\.parquet")
_RAND = r"[a-z0-9_]{8}"                           # the random part of a tempfile.mkstemp name
_PART_TMP_RE = re.compile(rf"{re.escape(TEMP_PREFIX)}chunk-\d{{6,}}\.parquet\.{_RAND}"
                          r"|\.chunk-\d{6,}\.parquet\.tmp-\d+")            # the second: nhtrack <= 0.x temporaries


class StudyConflictError(ConfigError):
    """Results on disk belong to a different version of the study."""


@functools.lru_cache(maxsize=8)
def _spec_from_json(spec_json: str) -> StudySpec:
    return load_spec(spec_json)


def run_chunk(spec_json: str, i: int) -> dict[str, np.ndarray]:
    """Run chunk ``i`` of a study (a pure function of the spec: what a Dask task executes)."""
    spec = _spec_from_json(spec_json)
    return _chunk_table(spec, i, run_inputs(spec, *spec.chunk_range(i)))


def _chunk_table(spec: StudySpec, i: int, inputs: dict[str, Any]) -> dict[str, np.ndarray]:
    """Run chunk ``i`` from its batch inputs; one row per run: index, varied inputs, metrics."""
    from ..solvers.compiled import simulate_batch
    a, b = spec.chunk_range(i)
    res = simulate_batch(**inputs)
    m = res.metrics(spec.t_transient, spec.tol)
    cols: dict[str, np.ndarray] = {"run": np.arange(a, b, dtype=np.int64)}
    cols.update({k: np.asarray(v, dtype=float) for k, v in design(spec, a, b).items()})
    status = m.pop("status")
    names = np.array([Status(int(s)).name for s in status], dtype=object)
    # why a run ended before its horizon ("" for OK): a failure, or the target reached at the resolution
    reason = np.array(["" if s == Status.OK else f"{Status(int(s)).name.lower()} at t={t:.6g}"
                       for s, t in zip(status, m["t_stop"])], dtype=object)
    cols.update(status=names, reason=reason, n_steps=res.n_steps.astype(np.int64))
    for k, v in m.items():
        cols[k] = np.asarray(v)
    return cols


@dataclass
class StudyResult:
    """The table of a study (one row per run) and how it was obtained.

    ``table`` maps column names to arrays. For a results file, columns are read
    when first used, from the file as it was when the result was made, so a
    large study need not fit in memory to be summarised.
    """

    spec: StudySpec
    path: Path
    table: Mapping[str, np.ndarray]
    n_ran: int = 0
    wall: float = 0.0
    complete: bool = True
    meta: dict[str, Any] = field(default_factory=dict)
    #: the figures drawn with the results (``run_study(..., plot_dir=...)``)
    figures: list[Path] = field(default_factory=list)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.table[key]

    @property
    def n(self) -> int:
        return int(self.table["run"].size) if "run" in self.table else 0

    def to_pandas(self):
        """A :class:`pandas.DataFrame` indexed by run (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError('to_pandas needs pandas: pip install "nhtrack[pandas]"') from None
        return pd.DataFrame({k: v for k, v in self.table.items()}).set_index("run")

    def summary(self) -> str:
        st = self.table["status"]
        conv = self.table["converged"]
        kinds = ", ".join(f"{s}: {int(np.sum(st == s))}" for s in sorted(set(st.tolist())))
        return (f"{self.spec.name}: {self.n} runs ({kinds}); converged {int(conv.sum())}/{self.n}; "
                f"{self.n_ran} runs now in {self.wall:.1f} s -> {self.path}")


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


def _write_part(table, path: Path) -> None:
    """One chunk's file, atomically (a temporary beside it, fsync, rename)."""
    _, pq = _pa()
    with atomic_write(path, "wb") as fh:
        pq.write_table(table, fh)


def _numpy(column) -> np.ndarray:
    a = column.to_numpy(zero_copy_only=False)
    return a.astype(object) if a.dtype.kind in "OUS" else a


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict[bytes, bytes]]:
    _, pq = _pa()
    t = pq.read_table(path)
    return {name: _numpy(t.column(name)) for name in t.column_names}, dict(t.schema.metadata or {})


class _Columns(Mapping):
    """The columns of a results file, each read on first use and kept."""

    def __init__(self, path: Path):
        _, pq = _pa()
        self._file = pq.ParquetFile(path)          # holds the file open: later replacements do not show
        self._names = list(self._file.schema_arrow.names)
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._cache:
            if key not in self._names:
                raise KeyError(key)
            self._cache[key] = _numpy(self._file.read(columns=[key]).column(0))
        return self._cache[key]

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


_FIX_OUT = "choose another --out, or move the file away"
_FIX_RESTART = ("--restart deletes only results written by nhtrack, so nothing was deleted; move it away, "
                "or choose another --out")


def _study_meta(path: Path, fix: str = _FIX_OUT) -> dict[bytes, bytes]:
    """The nhtrack metadata of a results file; a one-line error if it is not one."""
    _, pq = _pa()
    try:
        meta = dict(pq.read_schema(path).metadata or {})
    except PermissionError:
        raise ConfigError(f"{path}: cannot be read (permission denied); {fix}") from None
    except (OSError, ValueError):                   # pyarrow.ArrowInvalid is a ValueError
        raise ConfigError(f"{path}: is not a study result (not a Parquet file); {fix}") from None
    if _META_HASH not in meta or _META_SPEC not in meta:
        raise ConfigError(f"{path}: is not a study result written by nhtrack (a Parquet file without nhtrack's "
                          f"metadata); {fix}")
    return meta


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def _part_path(parts: Path, i: int) -> Path:
    return parts / f"chunk-{i:06d}.parquet"


def _check_digest(meta: dict[bytes, bytes], spec: StudySpec, where: Path) -> None:
    got = meta.get(_META_HASH, b"").decode()
    if got != spec.digest:
        why = ""
        with contextlib.suppress(ValueError, KeyError):
            if json.loads(meta[_META_SPEC].decode()) == json.loads(spec.to_json()):
                why = ", the same study file drawn by an earlier nhtrack design"
        theirs = None
        with contextlib.suppress(ValueError, KeyError, TypeError, AttributeError):
            theirs = json.loads(meta[_META_SPEC].decode()).get("study", {}).get("name")
        if theirs and theirs != spec.name:
            raise StudyConflictError(f"{where}: holds the results of study {theirs!r}, not of {spec.name!r}; "
                                     "choose another --out, or pass restart=True (--restart) to replace them")
        raise StudyConflictError(f"{where}: written by a different version of study {spec.name!r} "
                                 f"(digest {got} != {spec.digest}{why}); pass restart=True (--restart) "
                                 "to discard it, or choose another output path")


def _temporaries(out: Path, parts: Path) -> list[Path]:
    """Temporaries of killed writers of this output only: the merge's beside ``out``, the chunks' in ``parts``."""
    mine = re.compile(rf"{re.escape(TEMP_PREFIX + out.name)}\.{_RAND}|\.{re.escape(out.name)}\.tmp-\d+")
    found = [p for p in out.parent.iterdir() if p.name.startswith(".") and mine.fullmatch(p.name)]
    if parts.is_dir():
        found += [p for p in parts.iterdir() if _PART_TMP_RE.fullmatch(p.name)]
    return found


def _remove_temporaries(out: Path, parts: Path) -> None:
    for p in _temporaries(out, parts):
        p.unlink(missing_ok=True)


def _remove_if_empty(parts: Path) -> None:
    with contextlib.suppress(OSError):                # missing, or holds files: kept
        parts.rmdir()


def _done_chunks(parts: Path, spec: StudySpec) -> set[int]:
    done: set[int] = set()
    if not parts.is_dir():
        return done
    for f in parts.iterdir():
        if _PART_RE.fullmatch(f.name):
            meta = _study_meta(f, "pass restart=True (--restart) to discard the study's parts")
            _check_digest(meta, spec, f)
            done.add(int(meta[_META_CHUNK]))
    return done


def _merge(parts: Path, out: Path, spec: StudySpec, meta: dict[bytes, bytes], files: OutputSet) -> Path:
    """Stream the parts, in run order, into ``out``'s temporary in ``files`` (the caller commits it, then
    :func:`_remove_parts`); return the temporary. Memory: one row group."""
    pa, pq = _pa()
    schema, buf, n_buf = None, [], 0
    staged = files.stage(out, "--out")
    with open(staged, "wb") as fh:
        writer = None
        try:
            for i in range(spec.n_chunks):
                t = pq.read_table(_part_path(parts, i)).replace_schema_metadata(None)
                a, b = spec.chunk_range(i)
                if not np.array_equal(t.column("run").to_numpy(), np.arange(a, b)):
                    raise NhtrackError(f"{_part_path(parts, i)}: does not hold runs {a}..{b - 1}; "  # pragma: no cover
                                       "pass restart=True (--restart) to run the study again")
                if schema is None:
                    schema = t.schema
                    writer = pq.ParquetWriter(fh, schema.with_metadata({**meta, _META_DONE: b"1"}))
                elif not t.schema.equals(schema):
                    t = t.cast(schema)
                buf.append(t)
                n_buf += t.num_rows
                if n_buf >= ROW_GROUP or i == spec.n_chunks - 1:
                    writer.write_table(pa.concat_tables(buf), row_group_size=max(n_buf, 1))
                    buf, n_buf = [], 0
        finally:
            if writer is not None:
                writer.close()
    return staged


def _remove_parts(parts: Path, out: Path, spec: StudySpec) -> None:
    """The chunks, once the merged file is in place."""
    for i in range(spec.n_chunks):
        _part_path(parts, i).unlink(missing_ok=True)
    _remove_temporaries(out, parts)
    _remove_if_empty(parts)


def _check_ours(out: Path, parts: Path) -> None:
    """What --restart would delete is nhtrack's: a results file with our metadata, a parts dir of our files."""
    if out.exists():
        _study_meta(out, _FIX_RESTART)
    if parts.exists():
        for f in parts.iterdir():
            if f.is_symlink() or not f.is_file() or not (_PART_RE.fullmatch(f.name) or _PART_TMP_RE.fullmatch(f.name)):
                raise ConfigError(f"{parts}: holds {f.name!r}, which is not a chunk file written by nhtrack; "
                                  f"{_FIX_RESTART}")


def _clear(out: Path, parts: Path) -> None:
    out.unlink(missing_ok=True)
    if parts.is_dir():
        for f in parts.iterdir():
            f.unlink()
        parts.rmdir()


# -- execution -------------------------------------------------------------------------------------
def _client(scheduler: Any, n_workers: int | None, stack: contextlib.ExitStack):
    """A Dask client for an address, ``"local"`` or a given ``Client``, its workers given this process's
    plugins (:func:`nhtrack.plugins.loaded`); what we open, ``stack`` closes."""
    client = _connect(scheduler, n_workers, stack)
    specs = plugins.loaded()
    if specs:
        client.run(plugins.load_all, specs)
    return client


def _connect(scheduler: Any, n_workers: int | None, stack: contextlib.ExitStack):
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1):
        raise ConfigError(f"n_workers must be an integer >= 1 (got {n_workers!r})")
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("distributed studies need Dask: pip install 'nhtrack[dask]'") from None
    if isinstance(scheduler, Client):
        return scheduler
    if scheduler == "local":
        # the workers ignore Ctrl-C (the client stops them) and log errors only (nhtrack.workers)
        with quiet_spawn(), _environ(DASK_LOGGING__DISTRIBUTED="error"):
            cluster = LocalCluster(n_workers=n_workers or 2, threads_per_worker=1, processes=True,
                                   dashboard_address=None, preload=["nhtrack.workers"])
        stack.push(lambda kind, exc, tb: _stop_cluster(cluster, failed=kind is not None))
        return stack.enter_context(Client(cluster))
    try:
        return stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT))
    except (OSError, TimeoutError, ValueError) as e:
        raise ConfigError(f"--scheduler {scheduler!r}: cannot reach the Dask scheduler ({e})") from None


@contextlib.contextmanager
def _environ(**values: str) -> Iterator[None]:
    """Environment variables set for the processes started in the block (then as they were)."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _stop_cluster(cluster, failed: bool) -> None:
    """Close a local cluster; after a failure or Ctrl-C its workers are killed first (what they were running
    is discarded anyway), so the study stops at once instead of waiting for their chunks."""
    loggers = [logging.getLogger(n) for n in ("distributed", "asyncio", "tornado")] if failed else []
    levels = [lg.level for lg in loggers]
    for lg in loggers:                    # the broken connections of killed workers are expected: not logged
        lg.setLevel(logging.CRITICAL)
    try:
        for nanny in list(cluster.workers.values()) if failed else ():
            pid = getattr(nanny, "pid", None)
            if pid:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            cluster.close(timeout=CLOSE_TIMEOUT)
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def _chunks_local(spec: StudySpec, pending: Iterator[int]):
    """Chunks in this process; each one's inputs are built when it runs, so memory does not grow with n."""
    for i in pending:
        yield i, _chunk_table(spec, i, run_inputs(spec, *spec.chunk_range(i)))


def _chunks_dask(spec: StudySpec, spec_json: str, pending: Iterator[int], client):
    """One task per chunk, at most a window of them submitted at a time; each result is dropped once yielded."""
    from dask.distributed import as_completed
    window = max(DASK_WINDOW, 2 * sum(client.nthreads().values()))
    flying: dict[str, tuple[int, Any]] = {}
    stream = as_completed()

    def submit() -> None:
        i = next(pending, None)
        if i is not None:
            fut = client.submit(run_chunk, spec_json, i, key=f"nhtrack-chunk-{i}-{spec.digest}")
            flying[fut.key] = (i, fut)
            stream.add(fut)

    for _ in range(window):
        submit()
    try:
        for fut in stream:
            i, _ = flying.pop(fut.key)
            cols = fut.result()
            del fut
            submit()
            yield i, cols
    finally:                                         # a failed study: stop what is still queued, in one call
        if flying:
            client.cancel([fut for _, fut in flying.values()])


def run_study(spec: Any, out: str | Path, *, restart: bool = False, progress: bool = False,
              scheduler: Any = None, n_workers: int | None = None, plot_dir: str | Path | None = None) -> StudyResult:
    """Run (or resume, or just load) a study and return its table.

    Parameters
    ----------
    spec : StudySpec, mapping, or path to a TOML study file
    out : path
        The Parquet file of the results; finished chunks go to ``OUT.parts/``
        first, so an interrupted study resumes where it stopped. Its directory
        must exist. A file already at ``out`` must be a result of this study.
    restart : bool
        Discard results of another version of the study instead of raising
        :class:`StudyConflictError`. Only files written by nhtrack are deleted:
        anything else at ``out`` or in ``OUT.parts/`` is refused, and kept.
    progress : bool
        Show a tqdm progress bar (on stderr).
    scheduler : None, "local", an address, or a ``dask.distributed.Client``
        None runs in this process (numba threads over each chunk); ``"local"``
        starts a ``LocalCluster`` of ``n_workers`` processes; an address such as
        ``tcp://host:8786`` uses a running scheduler whose workers have nhtrack
        installed. One task per chunk; results are bitwise those of a local run.
    plot_dir : path, optional
        Draw the study's ``[[plot]]`` figures into this folder (created if missing), as one set with the
        results file: after any failure or kill, the results and the figures are all old or all new.

    Every check that can fail (the spec, the output path, results already at
    ``out``, the first chunk's inputs) is made before any run. A rejected study
    leaves no file behind, and a study leaves only ``out`` (or, unfinished,
    ``OUT.parts/``).
    """
    spec = load_spec(spec)
    _pa()                                   # fail before any run if the storage extra is missing
    if not isinstance(out, (str, os.PathLike)):
        raise ConfigError(f"--out: the results file must be a path (got {type(out).__name__})")
    out = check_output_path(out, "--out")
    figures = None if plot_dir is None else check_output_dir(plot_dir, "--plot-dir")
    with _lock(out):
        return _run_locked(spec, out, restart, progress, scheduler, n_workers, figures)


@contextlib.contextmanager
def _lock(out: Path):
    """One runner per results file: a second process gets a clear error instead of racing the merge.

    The lock file is removed on the way out, while still locked. A runner that opened it just before
    that finds, once it holds the lock, that the name no longer points to its file, and starts again.
    """
    import fcntl
    path = out.with_name(f".{out.name}.lock")
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ConfigError(f"{out}: another process is running this study (lock {path.name}); "
                              "wait for it, or choose another output path") from None
        try:
            st, held = os.stat(path), os.fstat(fd)
            mine = (st.st_dev, st.st_ino) == (held.st_dev, held.st_ino)
        except FileNotFoundError:
            mine = False
        if mine:
            break
        os.close(fd)                         # removed by the runner that held it: take a fresh one
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)


def _run_locked(spec: StudySpec, out: Path, restart: bool, progress: bool, scheduler: Any,
                n_workers: int | None, figures: Path | None) -> StudyResult:
    t0 = time.perf_counter()
    parts = _parts_dir(out)
    if parts.exists() and (parts.is_symlink() or not parts.is_dir()):
        raise ConfigError(f"{parts}: is not a directory (nhtrack keeps a study's finished chunks under this name); "
                          "move it away, or choose another --out")
    if restart:
        _check_ours(out, parts)             # before anything is deleted
        _clear(out, parts)
    elif out.exists():
        return _complete(spec, out, parts, figures, t0)
    _remove_temporaries(out, parts)
    done = _done_chunks(parts, spec)
    meta = {_META_SPEC: spec.to_json().encode(), _META_HASH: spec.digest.encode()}
    n_ran = _run_chunks(spec, parts, done, meta, progress, scheduler, n_workers)
    with OutputSet() as files:              # the merged results and the figures: one set
        merged = StudyResult(spec, out, _Columns(_merge(parts, out, spec, meta, files)), n_ran)
        if figures is not None:
            merged.figures = _stage_figures(merged, figures, files)
        files.commit()
    _remove_parts(parts, out, spec)
    merged.wall = time.perf_counter() - t0
    return merged


def _complete(spec: StudySpec, out: Path, parts: Path, figures: Path | None, t0: float) -> StudyResult:
    """A study whose results are in place: checked, the leftovers of a killed merge removed, figures drawn."""
    _check_digest(_study_meta(out), spec, out)
    for f in (parts.iterdir() if parts.is_dir() else ()):    # left by a merge killed before it removed them
        with contextlib.suppress(ConfigError):
            if _PART_RE.fullmatch(f.name) and _study_meta(f).get(_META_HASH) == spec.digest.encode():
                f.unlink()
    _remove_temporaries(out, parts)
    _remove_if_empty(parts)
    res = StudyResult(spec, out, _Columns(out), 0, time.perf_counter() - t0)
    if figures is not None:
        res.figures = save_study_figures(res, figures)
    return res


def _run_chunks(spec: StudySpec, parts: Path, done: set[int], meta: dict[bytes, bytes], progress: bool,
                scheduler: Any, n_workers: int | None) -> int:
    """Run the chunks not ``done``, each written into ``parts`` as it finishes; the runs made. A failure
    keeps the chunks written (the message says where)."""
    from tqdm.auto import tqdm
    pending = (i for i in range(spec.n_chunks) if i not in done)
    n_ran = 0
    try:
        with contextlib.ExitStack() as stack:
            bar = tqdm(total=spec.n, initial=sum(b - a for a, b in map(spec.chunk_range, done)), unit="run",
                       desc=spec.name, disable=not progress)
            stack.callback(bar.close)
            stream = _stream(spec, pending, scheduler, n_workers, stack)
            stack.enter_context(contextlib.closing(stream))   # closed (its tasks cancelled) before the client
            for i, cols in stream:
                parts.mkdir(exist_ok=True)
                _write_part(_to_table(cols, {**meta, _META_CHUNK: str(i).encode()}), _part_path(parts, i))
                done.add(i)
                n_ran += int(cols["run"].size)
                bar.update(int(cols["run"].size))
    except ConfigError as e:
        _remove_if_empty(parts)
        if not done:
            raise
        raise type(e)(f"{e}; the {len(done)} finished chunk(s) are kept in {parts.name}/") from None
    except BaseException:
        _remove_if_empty(parts)
        raise
    return n_ran


def _stream(spec: StudySpec, pending: Iterator[int], scheduler: Any, n_workers: int | None,
            stack: contextlib.ExitStack):
    """The finished chunks ``(i, columns)``: in this process, or on Dask (the first chunk's inputs checked
    here, before workers build them)."""
    if scheduler is None:
        return _chunks_local(spec, pending)         # the first chunk's inputs are checked before it runs
    first = next(pending, None)
    if first is not None:
        run_inputs(spec, *spec.chunk_range(first))
        pending = _prepend(first, pending)
    return _chunks_dask(spec, spec.to_json(), pending, _client(scheduler, n_workers, stack))


def _prepend(first: int, rest: Iterator[int]) -> Iterator[int]:
    yield first
    yield from rest


def load_study(path: str | Path) -> StudyResult:
    """Read a study's results: the merged file, or the finished parts of an interrupted study."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory; give the results file of a study (NAME.parquet)")
    if path.exists():
        meta = _study_meta(path, "give the results file of a study")
        return StudyResult(load_spec(meta[_META_SPEC].decode()), path, _Columns(path), complete=True)
    parts = _parts_dir(path)
    files = sorted(f for f in parts.glob("chunk-*.parquet") if _PART_RE.fullmatch(f.name)) if parts.is_dir() else []
    if not files:
        raise ConfigError(f"{path}: no study results here (neither the file nor {parts.name}/)")
    pieces = [_read(f) for f in files]
    spec = load_spec(pieces[0][1][_META_SPEC].decode())
    cols = {k: np.concatenate([p[0][k] for p in pieces]) for k in pieces[0][0]}
    order = np.argsort(cols["run"], kind="stable")
    return StudyResult(spec, path, {k: v[order] for k, v in cols.items()}, complete=False,
                       meta={"chunks": len(files)})


def save_study_figures(res: StudyResult, out_dir: str | Path | None = None, dpi: int = 120) -> list[Path]:
    """Draw the study's ``[[plot]]`` figures as PNGs (default: beside the results file), as one set
    (:class:`~nhtrack.fileio.OutputSet`)."""
    out = check_output_dir(Path(out_dir) if out_dir is not None else res.path.parent, "--plot-dir")
    with OutputSet() as files:
        paths = _stage_figures(res, out, files, dpi)
        files.commit()
    return paths


def _stage_figures(res: StudyResult, out_dir: Path, files: OutputSet, dpi: int = 120) -> list[Path]:
    """Render the study's figures and stage them in ``files``; their paths."""
    from ..figures import fig_study
    paths = []
    for i, p in enumerate(res.spec.plots):
        name = p.get("file") or f"{res.spec.name}_{i + 1}_{p['type']}.png"
        fig = fig_study(res.table, p, title=f"{res.spec.name} ({res.n} runs)")
        with files.open(out_dir / name, "wb", "a figure") as fh:
            fig.savefig(fh, dpi=dpi, format=Path(name).suffix.lstrip(".") or "png")
        paths.append(out_dir / name)
    return paths
